"""Ensembles of seeds: the statistics a statement about a chaotic run is judged on.

A run of the §3.2 or §3.3 field is chaotic: a change of the seed of the Voronoi
field (or of the last bit of the wind) changes which bonds break first and where
ridges form. The drivers' ``--seeds N`` run N fields (``domain.seed``, +1, ...) side
by side; this module turns their diagnostics into ensemble means with their spread
and measures how often a statement holds on the means.

Every member records its diagnostics on the same schedule (``time.diagnostics_
interval``), so record k of every member is the same moment up to a step; the
ensemble time of record k is the members' mean.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["EnsembleSeries", "fraction_decreasing", "seed_path", "seeds_of", "series"]


def seeds_of(base: int, n: int) -> list[int]:
    """The seeds of an ensemble of n members: base, base + 1, ..., base + n - 1."""
    if n < 1:
        raise ValueError(f"an ensemble needs at least one member, got {n}")
    return [int(base) + k for k in range(int(n))]


def seed_path(output, seed: int, tags: str = ""):
    """The output of the member of seed `seed`: ``<stem><tags>_seed<s><suffix or .h5>``
    next to `output` (a pathlib.Path); tags: the driver's own before the seed's."""
    return output.with_name(f"{output.stem}{tags}_seed{seed}{output.suffix or '.h5'}")


@dataclass(frozen=True)
class EnsembleSeries:
    """One diagnostic over an ensemble: per record the time (s), the mean, the sample
    standard deviation (0 for one member), the standard error of the mean and the
    smallest and largest member."""

    time: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    sem: np.ndarray
    low: np.ndarray
    high: np.ndarray
    members: int


def series(runs: Sequence[Sequence[dict]], name: str) -> EnsembleSeries:
    """The ensemble statistics of diagnostic `name` over the members' records (each a
    list of pdem.diagnostics records), record by record, to the shortest member."""
    if not runs:
        raise ValueError("series: no members")
    n = min(len(r) for r in runs)
    values = np.array([[float(rec[name]) for rec in r[:n]] for r in runs])
    times = np.array([[float(rec["time"]) for rec in r[:n]] for r in runs])
    m = len(runs)
    std = values.std(axis=0, ddof=1) if m > 1 else np.zeros(n)
    return EnsembleSeries(time=times.mean(axis=0), mean=values.mean(axis=0), std=std,
                          sem=std / np.sqrt(m), low=values.min(axis=0),
                          high=values.max(axis=0), members=m)


def fraction_decreasing(by_strength: dict[float, EnsembleSeries]) -> float:
    """How often "the weaker, the more": the fraction of the records, among those where
    any ensemble mean is non-zero, at which the mean of each strength exceeds that of
    the next stronger one, or both are zero (covers too strong to ridge at all tie at
    zero); 1.0 when no record has a non-zero mean."""
    order = sorted(by_strength)
    if len(order) < 2:
        raise ValueError("fraction_decreasing needs at least two strengths")
    n = min(len(by_strength[s].mean) for s in order)
    means = np.array([by_strength[s].mean[:n] for s in order])
    active = np.any(means > 0, axis=0)
    if not active.any():
        return 1.0
    weak, strong = means[:-1], means[1:]
    holds = np.all((weak > strong) | ((weak == 0) & (strong == 0)), axis=0)
    return float(holds[active].mean())
