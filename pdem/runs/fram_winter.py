"""A winter Fram Strait run with breakable floes and refreezing (issue 19, the case of it all).

The ``fram_winter`` preset (pdem.config): the ``fram_strait`` case (the GSHHS coasts,
floes seeded at 85 % with n(A) ~ A^-1.75 on [6, 1000] km^2, the wide sample forcing,
Coriolis, the field stiffness rule) in a 300 km x 300 km box along the NE Greenland
coast, every floe a cluster of 2 km grains bonded by the paper's law (pdem.grains,
docs/lifecycle.md), contacts that last refreezing into bonds at a constant -20 degC
(pdem.welding, docs/refreezing.md), 45 h from 2024-03-01T00:00 UTC (all the sample
forcing covers).

Prints the grains, floes and bonds, the bonds broken and welded, and the floe-size
distribution (pdem.lifecycle.floe_size_distribution: the number of floes and the
fitted exponent at the first and last snapshots, its mean and spread over the run),
and writes ``<output>.h5`` and the figures ``<output>_fsd.png`` (the distribution and
its exponent over time, pdem.lifecycle.plot_fsd) and ``<output>_split.png`` (the
grains coloured by the floe they form at the start and at the end, over the coast:
the whole box and the window along the coast where most floes split).

    mpirun -n 2 python -m mpi4py drivers/fram_winter.py [--t-end 162000] [--set ...]
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mpi4py import MPI

from pdem import cli, log

_log = log.get(__name__)

#: Side (m) of the window of the split figure's close-up.
WINDOW = 60e3


def figure_path(output: Path, fig: str) -> Path:
    return output.with_name(f"{output.stem}_{fig}.png")


def labels_at(path: Path, k: int) -> np.ndarray:
    """The floe label (/snapshot/floe_id) of every grain at snapshot k (int64)."""
    import h5py

    with h5py.File(path, "r") as f:
        return f["snapshot/floe_id"][k]


def split_window(ds, first: np.ndarray, last: np.ndarray, size: tuple[float, float],
                 window: float = WINDOW) -> tuple[float, float]:
    """The lower-left corner (m) of the window x window square, on a grid of half
    windows, that holds the most grains whose floe split between the two label arrays
    (a grain whose floe at the end is smaller than its floe at the start), at the end."""
    x, y = ds["x"].values[-1], ds["y"].values[-1]
    n0 = np.bincount(np.unique(first, return_inverse=True)[1])[
        np.unique(first, return_inverse=True)[1]]
    n1 = np.bincount(np.unique(last, return_inverse=True)[1])[
        np.unique(last, return_inverse=True)[1]]
    split = (n1 < n0) & np.isfinite(x)
    best, corner = -1, (0.0, 0.0)
    for x0 in np.arange(0.0, size[0] - window + 1.0, window / 2):
        for y0 in np.arange(0.0, size[1] - window + 1.0, window / 2):
            m = split & (x >= x0) & (x < x0 + window) & (y >= y0) & (y < y0 + window)
            c = int(np.count_nonzero(m))
            if c > best:
                best, corner = c, (float(x0), float(y0))
    return corner


def figures(cfg, path: Path, output: Path) -> list[Path]:
    """The floe-size distribution and the split floes (rank 0)."""
    from matplotlib.collections import PolyCollection
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    from pdem import open_output
    from pdem.lifecycle import floe_size_distribution, plot_fsd
    from pdem.output import open_land
    from pdem.plotting import draw_land, floe_polygons

    sizes = floe_size_distribution(path)
    fig = Figure(figsize=(10.0, 4.2), layout="constrained")
    plot_fsd(fig, sizes, title=f"Winter Fram Strait: floes of {cfg.grains.grain_size / 1e3:g} "
             f"km grains, exponent fitted above {sizes.min_area / 1e6:.3g} km$^2$")
    p1 = figure_path(output, "fsd")
    fig.savefig(p1, dpi=110)

    ds = open_output(path)
    land = open_land(path)
    times = ds["time"].values
    first, last = labels_at(path, 0), labels_at(path, -1)
    x0, y0 = split_window(ds, first, last, cfg.domain.size)
    rng = np.random.default_rng(0)
    colour = rng.random(len(first))  # a colour per label (labels are grain gids)

    def draw(ax, k, labels, box=None):
        live = np.isfinite(ds["x"].values[k])
        polys = [p / 1e3 for p in floe_polygons(ds, k)]
        pc = PolyCollection(polys, array=colour[labels[live]], cmap="tab20", clim=(0, 1),
                            edgecolors="k", linewidths=0.05 if box is None else 0.2)
        ax.add_collection(pc)
        draw_land(ax, land, 1e-3)
        lx, ly = cfg.domain.size
        if box is None:
            ax.set_xlim(0, lx / 1e3)
            ax.set_ylim(0, ly / 1e3)
        else:
            ax.set_xlim(box[0] / 1e3, (box[0] + WINDOW) / 1e3)
            ax.set_ylim(box[1] / 1e3, (box[1] + WINDOW) / 1e3)
        ax.set_aspect("equal")
        ax.set_xlabel("x (km)")
        ax.set_ylabel("y (km)")
        n = len(np.unique(labels[live]))
        ax.set_title(f"t = {times[k] / 3600:.0f} h: {n} floes", fontsize=9)

    fig = Figure(figsize=(13.0, 4.4), layout="constrained")
    a, b, c = fig.subplots(1, 3)
    draw(a, len(times) - 1, last)
    a.add_patch(Rectangle((x0 / 1e3, y0 / 1e3), WINDOW / 1e3, WINDOW / 1e3, fill=False,
                          ec="r", lw=1.0))
    draw(b, 0, first, (x0, y0))
    draw(c, len(times) - 1, last, (x0, y0))
    fig.suptitle("Grains coloured by the floe they form (the connected components of "
                 "intact bonds); right: the window in red, at the start and the end",
                 fontsize=10)
    p2 = figure_path(output, "split")
    fig.savefig(p2, dpi=110)
    return [p1, p2]


def summary(cfg, path: Path, rec: list[dict], wall: float, n_ranks: int) -> str:
    from pdem.lifecycle import floe_size_distribution
    from pdem.output import open_table

    sizes = floe_size_distribution(path)
    alpha = sizes.exponent[np.isfinite(sizes.exponent)]
    try:
        welded = int(open_table(path, "welded_bond")["bond"].sizes.get("row", 0))
    except (KeyError, ValueError):
        welded = 0
    last = rec[-1]
    n_grains = len(labels_at(path, 0))
    return "\n".join([
        "Winter Fram Strait:",
        f"  {n_grains} grains of {cfg.grains.grain_size:g} m forming {sizes.n_floes[0]} floes "
        f"at the start, {sizes.n_floes[-1]} after {last['time'] / 3600:.1f} h",
        f"  bonds {last['n_bonds']} (welded ones included), broken {last['n_broken_bonds']}; "
        f"welded-bond records {welded}",
        f"  floe-size exponent (A >= {sizes.min_area / 1e6:.3g} km^2): "
        f"{sizes.exponent[0]:.3f} at the start, {sizes.exponent[-1]:.3f} at the end; over the "
        f"{len(alpha)} snapshots mean {alpha.mean() if len(alpha) else np.nan:.3f}, "
        f"std {alpha.std() if len(alpha) else np.nan:.3f}, range "
        f"[{alpha.min() if len(alpha) else np.nan:.3f}, "
        f"{alpha.max() if len(alpha) else np.nan:.3f}]",
        f"  {last['step']} steps in {wall:.0f} s on {n_ranks} rank(s)"])


def main(argv: list[str] | None = None, *, name: str | None = None) -> int:
    """Run the winter Fram Strait case, say the summary, draw the figures; name: the
    program and default output name (default: the script's)."""
    args, cfg = cli.parse(__doc__.splitlines()[0], preset="fram_winter", argv=argv,
                          name=name, data=True)
    comm = MPI.COMM_WORLD
    if comm.Get_rank() == 0 and not args.quiet:
        _log.info(f"winter Fram Strait on {comm.Get_size()} rank(s), t_end "
                  f"{cfg.time.t_end:g} s -> {args.output}")

    def fields(rec):
        return (f"contacts {rec['n_contacts']:5d}  bonds {rec['n_bonds']:6d}  broken "
                f"{rec['n_broken_bonds']:5d}")

    return cli.run_and_report(
        cfg, args=args, driver="fram_winter", comm=comm, fields=fields,
        report=lambda rec, wall: (summary(cfg, args.output, rec, wall, comm.Get_size()),
                                  figures(cfg, args.output, args.output)))
