"""Issue 16, seeded floe fields: the power-law field of tests/test_seeding.py and its
area distribution, and the time ocean_field takes.

The basin of the tests (200 km square less an island and a concave coast with a
fjord) is filled at C = 0.8 with floe areas n(A) ~ A^-1.75 on [0.5, 500] km^2
(pdem.seeding.ocean_field, seed 1). Printed: the floe count, the fitted exponent
(pdem.fsd.fit_power_law), the concentration, the time; then, for the timing, the
same basin with about 10^4 and 2 x 10^4 floes (A_min chosen for the count,
A_max = 1000 A_min, C = 0.85). The figure (--figure) shows the field over the land
and the floe areas' number density (log bins) with the asked and fitted laws.

    python benchmarks/seeding.py [--figure docs/figures/seeding_power_law.png]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import shapely

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pdem.fsd import fit_power_law, power_law_mean  # noqa: E402
from pdem.geometry import plot_field  # noqa: E402
from pdem.seeding import basin_ocean, ocean_field  # noqa: E402

L = 200e3
ISLAND = shapely.Polygon([(60e3, 60e3), (95e3, 55e3), (110e3, 85e3), (85e3, 110e3),
                          (55e3, 95e3)])
COAST = shapely.Polygon([(140e3, 200e3), (140e3, 150e3), (170e3, 120e3), (200e3, 130e3),
                         (200e3, 200e3), (175e3, 200e3), (170e3, 160e3), (155e3, 200e3)])
ALPHA, A_MIN, A_MAX, C = 1.75, 5e5, 5e8, 0.8


def build(alpha, a_min, a_max, c, seed=1):
    ocean = basin_ocean((0.0, 0.0, L, L), [ISLAND, COAST])
    t0 = time.perf_counter()
    field = ocean_field(ocean, c, size_law="power_law", exponent=alpha, min_area=a_min,
                        max_area=a_max, seed=seed, bounds=(0.0, 0.0, L, L))
    return ocean, field, time.perf_counter() - t0


def figure(path: Path, ocean, field, alpha_fit: float) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 5.2))
    ax, hx = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    plot_field(field, ax=ax, linewidth=0.15, show_domain=True)
    for g in shapely.get_parts(shapely.box(0, 0, L, L).difference(ocean)):
        ax.fill(*g.exterior.xy, color="peru", lw=0)
    ax.set_title(f"{field.n} floes, C = {field.areas().sum() / ocean.area:.4f}", fontsize=9)
    ax.set_xticks(ax.get_xticks(), [f"{v / 1e3:g}" for v in ax.get_xticks()])
    ax.set_yticks(ax.get_yticks(), [f"{v / 1e3:g}" for v in ax.get_yticks()])
    ax.set_xlim(0, L)
    ax.set_ylim(0, L)
    ax.set_xlabel("x (km)")
    ax.set_ylabel("y (km)")
    a = field.areas()
    edges = np.geomspace(A_MIN, A_MAX, 31)
    counts, _ = np.histogram(a, edges)
    width = np.diff(edges)
    mid = np.sqrt(edges[:-1] * edges[1:])
    keep = counts > 0
    dens = counts / width / len(a)
    err = np.sqrt(counts) / width / len(a)
    hx.errorbar(mid[keep] / 1e6, dens[keep] * 1e6, yerr=err[keep] * 1e6, fmt="o", ms=3,
                color="k", label="floes (± sqrt of the count)")
    grid = np.geomspace(A_MIN, A_MAX, 200)
    for al, style, lab in ((ALPHA, "C0-", f"asked: alpha = {ALPHA:g}"),
                           (alpha_fit, "C3--", f"fitted: alpha = {alpha_fit:.3f}")):
        norm = (al - 1.0) / (A_MIN ** (1 - al) - A_MAX ** (1 - al))
        hx.plot(grid / 1e6, norm * grid ** -al * 1e6, style, label=lab)
    hx.set_xscale("log")
    hx.set_yscale("log")
    hx.set_xlabel("floe area A (km²)")
    hx.set_ylabel("probability density n(A) (1/km²)")
    hx.set_title(f"n(A) ~ A^-alpha on [{A_MIN / 1e6:g}, {A_MAX / 1e6:g}] km², mean "
                 f"{power_law_mean(ALPHA, A_MIN, A_MAX) / 1e6:.2f} km²", fontsize=9)
    hx.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--figure", type=Path, default=None)
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args(argv)
    build(ALPHA, A_MIN, A_MAX, C, seed=0)  # compile the kernels (cached afterwards)
    ocean, field, dt = build(ALPHA, A_MIN, A_MAX, C, seed=args.seed)
    a = field.areas()
    fit = fit_power_law(a, A_MIN, A_MAX)
    print(f"test basin: {field.n} floes, alpha fitted {fit:.4f} (asked {ALPHA}), "
          f"C = {a.sum() / ocean.area:.5f} (asked {C}), {dt:.2f} s")
    for n in (1e4, 2e4):
        lo = 0.85 * ocean.area / n / 14.0  # the law's mean is ~14 A_min for alpha 1.75
        _, f, dt = build(ALPHA, lo, 1e3 * lo, 0.85)
        fa = f.areas()
        print(f"{f.n} floes: alpha fitted {fit_power_law(fa, lo, 1e3 * lo):.4f}, "
              f"C = {fa.sum() / ocean.area:.5f}, {dt:.2f} s")
    if args.figure is not None:
        figure(args.figure, ocean, field, fit)
        print(f"wrote {args.figure}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
