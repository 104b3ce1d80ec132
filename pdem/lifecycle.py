"""The floe-size distribution of a run, from its output file (issue 19, breakable floes).

A floe at a snapshot is a connected component of grains over the intact bonds: the
grains that share a /snapshot/floe_id (pdem.grains.floe_labels). Its area is the sum
of its grains' areas (/floe/area, or /snapshot/ice_area where ridged ice into thickness
changes it). :func:`floe_size_distribution` gives the areas of every snapshot and the
exponent alpha of n(A) ~ A^-alpha fitted by maximum likelihood (pdem.fsd.fit_power_law)
to the areas from a cutoff up to the largest floe; :func:`plot_fsd` draws them;
``pdem fsd RUN.h5`` prints them and writes the figure. A file without
/snapshot/floe_id (floes that do not break) counts the parent floes of /floe/floe_id
(the convex pieces of one concave floe together). docs/lifecycle.md, "Breakable floes".
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pdem.fsd import SeedingError, fit_power_law
from pdem.output import FLOE_LABEL, _open

__all__ = ["FloeSizes", "floe_size_distribution", "main", "plot_fsd"]

#: The default cutoff of the fit: floes of at least this many grains' area
#: (grains.fsd_min_area unset: MIN_GRAINS × grains.grain_size^2).
MIN_GRAINS = 4.0


@dataclass
class FloeSizes:
    """The floe-size distribution of every snapshot of a run.

    time (k,) (s); areas: k arrays of the floes' areas (m^2), largest first;
    n_floes (k,); exponent (k,): the fitted alpha of n(A) ~ A^-alpha on
    [min_area, the largest area] (NaN with fewer than two floes in it); min_area (m^2).
    """

    time: np.ndarray
    areas: list[np.ndarray]
    n_floes: np.ndarray
    exponent: np.ndarray
    min_area: float


def _default_min_area(f: Any) -> float:
    """grains.fsd_min_area of the run's config, else MIN_GRAINS × grains.grain_size^2."""
    from pdem.config import Config, ConfigError, loads

    try:
        g = loads(str(f.attrs.get("config", "")), "output config").grains
    except (ConfigError, ValueError):
        g = Config().grains
    return float(g.fsd_min_area) if g.fsd_min_area else MIN_GRAINS * g.grain_size ** 2


def _exponent(a: np.ndarray, lo: float) -> float:
    if len(a) < 2 or not a[0] > lo:
        return float("nan")
    try:
        return fit_power_law(a, lo, float(a[0]))
    except SeedingError:  # fewer than two in range, or all at one end
        return float("nan")


def floe_size_distribution(path: str | os.PathLike,
                           min_area: float | None = None) -> FloeSizes:
    """The floe areas and fitted exponent of every snapshot of the output file at path
    (module docstring). min_area (m^2): the fit's cutoff (default: the run's
    grains.fsd_min_area, else 4 grain_size^2)."""
    with _open(path, ("snapshot/time", "floe/area", "floe/floe_id")) as f:
        s = f["snapshot"]
        time = s["time"][()]
        static_area = f["floe/area"][()]
        parent = f["floe/floe_id"][()]
        lo = float(min_area) if min_area is not None else _default_min_area(f)
        if not lo > 0:
            raise ValueError(f"{path}: min_area = {lo!r} must be positive (m^2)")
        areas, n, alpha = [], [], []
        for k in range(len(time)):
            labels = s[FLOE_LABEL][k] if FLOE_LABEL in s else parent
            a = s["ice_area"][k] if "ice_area" in s else static_area
            live = (labels >= 0) & np.isfinite(a) & np.isfinite(s["x"][k])
            _, inverse = np.unique(labels[live], return_inverse=True)
            sums = np.sort(np.bincount(inverse, weights=a[live]))[::-1]
            areas.append(sums)
            n.append(len(sums))
            alpha.append(_exponent(sums, lo))
    return FloeSizes(time=time, areas=areas, n_floes=np.asarray(n, dtype=np.int64),
                     exponent=np.asarray(alpha), min_area=lo)


def _truncated_count(a: np.ndarray, lo: float, hi: float, alpha: float, n: int) -> np.ndarray:
    """N(>= a) of n floes drawn from n(A) ~ A^-alpha on [lo, hi]."""
    if abs(alpha - 1.0) < 1e-12:
        return n * np.log(hi / a) / np.log(hi / lo)
    e = 1.0 - alpha
    return n * (a ** e - hi ** e) / (lo ** e - hi ** e)


def plot_fsd(fig: Any, sizes: FloeSizes, title: str = "") -> None:
    """Two panels on a matplotlib Figure: the number of floes of area >= A against A
    (km^2, log-log) at the first, middle and last snapshots, with the fitted law of the
    last over its range (the truncated law's N(>= A)); and the exponent and the number
    of floes over time (s, or h for runs of two hours or more)."""
    ax, bx = fig.subplots(1, 2)
    hours = len(sizes.time) and sizes.time[-1] >= 7200.0
    scale, unit = (3600.0, "h") if hours else (1.0, "s")
    k_all = sorted({0, len(sizes.time) // 2, len(sizes.time) - 1})
    for k in k_all:
        a = sizes.areas[k][::-1] / 1e6  # ascending: N(>= A) = len(a) - j on (a[j-1], a[j]]
        ax.plot(a, np.arange(len(a), 0, -1), "o-", ms=3, drawstyle="steps-pre",
                label=f"t = {sizes.time[k] / scale:.4g} {unit} ({len(a)} floes)")
    k = k_all[-1]
    alpha, a = sizes.exponent[k], sizes.areas[k]
    if np.isfinite(alpha):
        lo, hi = sizes.min_area, float(a[0])
        fit = np.geomspace(max(lo, float(a[a >= lo][-1])), hi, 40)[:-1]
        count = _truncated_count(fit, lo, hi, alpha, int(np.count_nonzero(a >= lo)))
        ax.plot(fit / 1e6, count, "k--", label=f"fit, alpha = {alpha:.3g}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("floe area A (km$^2$)")
    ax.set_ylabel("floes of area >= A")
    ax.legend(fontsize=8)
    t = sizes.time / scale
    bx.plot(t, sizes.exponent, "o-", color="C3", ms=3)
    bx.set_xlabel(f"time ({unit})")
    bx.set_ylabel(f"fitted exponent alpha (A >= {sizes.min_area:.3g} m$^2$)", color="C3")
    cx = bx.twinx()
    cx.plot(t, sizes.n_floes, "s-", color="C0", ms=3)
    cx.set_ylabel("number of floes", color="C0")
    if title:
        fig.suptitle(title, fontsize=10)


def main(argv: list[str] | None = None) -> int:
    """``pdem fsd RUN.h5 [-o PNG] [--min-area A]``: the floe-size distribution of a run:
    one line per snapshot on stdout and a figure. Exit status 0, or 2 with one line on
    stderr for a bad file or option."""
    p = argparse.ArgumentParser(
        prog="pdem fsd", description="The floe-size distribution of a run: per snapshot the "
        "number of floes (connected grains of breakable floes), the largest and the "
        "power-law exponent fitted above a cutoff (docs/lifecycle.md).")
    p.add_argument("run", metavar="RUN.h5", help="pdem output file")
    p.add_argument("-o", "--output", metavar="PNG",
                   help="the figure (default: <RUN stem>_fsd.png beside RUN)")
    p.add_argument("--min-area", type=float, metavar="A",
                   help="cutoff of the fit in m^2 (default: grains.fsd_min_area of the run, "
                   "else 4 grain_size^2)")
    args = p.parse_args(argv)
    try:
        sizes = floe_size_distribution(args.run, args.min_area)
    except (OSError, ValueError) as e:
        print(f"pdem fsd: {e}", file=sys.stderr)
        return 2
    print(f"# {args.run}: floes per snapshot; exponent fitted on A >= {sizes.min_area:g} m^2")
    print("time_s n_floes largest_m2 exponent")
    for t, n, a, x in zip(sizes.time, sizes.n_floes, sizes.areas, sizes.exponent,
                          strict=True):
        print(f"{t:g} {n} {a[0] if len(a) else 0.0:.6g} {x:.4g}")
    out = Path(args.output) if args.output else Path(args.run).with_name(
        f"{Path(args.run).stem}_fsd.png")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10.0, 4.0), layout="constrained")
    plot_fsd(fig, sizes, title=Path(args.run).name)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130)
    print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
