"""Ice area flux through a gate: a straight segment across a strait (issue 16).

A floe crosses the gate between two snapshots when the segment its centroid moved
along crosses the gate segment. The crossing counts its footprint area, positive
when it goes from the gate's left side to its right side (looking from the gate's
first end to its second), negative the other way; the area flux is the counted
area over the time between the snapshots (m^2/s), the cumulative flux its sum (m^2).
This is how Fram Strait area export is counted from drifting-buoy and floe-tracking
data (the area of the ice that passes the gate; e.g. Kwok, Cunningham & Pang 2004,
JGR 109, C01009), with the floes' own areas in place of a concentration field.
Snapshots must be close enough that no floe crosses the gate twice between two
of them (a floe moving less than the gate's distance to its turning points).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["GateFlux", "crossings", "gate_flux", "gate_flux_from_output"]


def _side(ax: float, ay: float, bx: float, by: float, px: np.ndarray,
          py: np.ndarray) -> np.ndarray:
    """Twice the signed area of (a, b, p): > 0 where p lies left of a → b."""
    return (bx - ax) * (py - ay) - (by - ay) * (px - ax)


def crossings(gate: tuple[float, float, float, float], x0: np.ndarray, y0: np.ndarray,
              x1: np.ndarray, y1: np.ndarray) -> np.ndarray:
    """Per floe: +1 if its centroid's move (x0, y0) → (x1, y1) crosses the gate
    (ax, ay, bx, by) (m) from left to right, −1 right to left, 0 otherwise. A centroid
    that ends exactly on the gate line has not crossed yet; one that starts on it
    counts by the side it goes to."""
    ax, ay, bx, by = (float(c) for c in gate)
    s0 = _side(ax, ay, bx, by, x0, y0)
    s1 = _side(ax, ay, bx, by, x1, y1)
    changed = ((s0 >= 0.0) & (s1 < 0.0)) | ((s0 < 0.0) & (s1 > 0.0))
    # and the gate's ends on opposite sides of the floe's move (or on it)
    ta = (x1 - x0) * (ay - y0) - (y1 - y0) * (ax - x0)
    tb = (x1 - x0) * (by - y0) - (y1 - y0) * (bx - x0)
    within = ta * tb <= 0.0
    sign = np.where(s1 < 0.0, 1, -1)
    return np.where(changed & within, sign, 0).astype(np.int64)


@dataclass(frozen=True)
class GateFlux:
    """Area flux through a gate between consecutive snapshots."""

    time: np.ndarray  # s, the end of each interval
    flux: np.ndarray  # m^2/s, area crossing left → right per second over the interval
    cumulative: np.ndarray  # m^2, the net area crossed since the first snapshot
    n_crossings: np.ndarray  # floes that crossed in the interval (both ways)


def gate_flux(gate: tuple[float, float, float, float], time: np.ndarray, x: np.ndarray,
              y: np.ndarray, area: np.ndarray) -> GateFlux:
    """Area flux through gate (ax, ay, bx, by) (m) from snapshots: time (T,) s,
    centroids x, y (T, N) m (NaN: floe absent, never counted) and areas (N,) or
    (T, N) m^2 (the area at the interval's start counts)."""
    time = np.asarray(time, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    area = np.asarray(area, dtype=np.float64)
    if x.ndim != 2 or x.shape != y.shape or x.shape[0] != len(time):
        raise ValueError(f"gate_flux: x and y must be (T, N) with T = {len(time)} "
                         f"snapshots, got {x.shape} and {y.shape}")
    if area.ndim == 1:
        area = np.broadcast_to(area, x.shape)
    n = len(time) - 1
    flux = np.zeros(n)
    count = np.zeros(n, dtype=np.int64)
    for k in range(n):
        ok = np.isfinite(x[k]) & np.isfinite(x[k + 1])
        c = crossings(gate, x[k][ok], y[k][ok], x[k + 1][ok], y[k + 1][ok])
        flux[k] = np.dot(c, area[k][ok]) / (time[k + 1] - time[k])
        count[k] = int(np.count_nonzero(c))
    dt = np.diff(time)
    return GateFlux(time[1:], flux, np.cumsum(flux * dt), count)


def gate_flux_from_output(path: str | Path, gate: tuple[float, float, float, float]) -> GateFlux:
    """gate_flux of a pdem output file's snapshots (the footprint areas /floe/area, or
    /snapshot/ice_area where ridging changes them)."""
    import h5py

    with h5py.File(path, "r") as f:
        snap = f["snapshot"]
        area = snap["ice_area"][()] if "ice_area" in snap else f["floe/area"][()]
        return gate_flux(gate, snap["time"][()], snap["x"][()], snap["y"][()], area)
