"""A winter Fram Strait run with breakable floes and refreezing (issue 19, the case of it all).

The ``fram_winter`` preset (pdem.config): the ``fram_strait`` case (the GSHHS coasts,
floes seeded at 85 % with n(A) ~ A^-1.75 on [6, 1000] km^2, Coriolis, the field
stiffness rule) in a 300 km x 300 km box along the NE Greenland coast under the
winter sample forcing (forcing/era5_winter_fram.nc: two lows in turn and a 2 m air
temperature; five days of current), every floe a cluster of 2 km grains bonded by the
paper's law that also crush in compression (bond.compressive_strength, pdem.grains,
docs/lifecycle.md), contacts that last refreezing into bonds at the forcing's air
temperature (pdem.welding, docs/refreezing.md), the contact stiffness rule taken for
the grains (2 km), 3 days from 2024-03-01T00:00 UTC.

Prints the grains, floes and bonds, the bonds broken and welded, and the floe-size
distribution (pdem.lifecycle.floe_size_distribution: the number of floes and the
fitted exponent at the first and last snapshots, its mean and spread over the run),
and writes ``<output>.h5`` and the figures ``<output>_fsd.png`` (the distribution and
its exponent over time, pdem.lifecycle.plot_fsd) and ``<output>_split.png`` (the
grains coloured by the floe they form at the start and at the end, over the coast:
the whole box and the window along the coast where most floes split).

``--seeds N`` runs an ensemble of N floe fields (``domain.seed``, +1, ...; the members
side by side on groups of ranks, outputs ``<output>_seed<s>.h5``): the floe-size
exponent's mean and spread over the members at every snapshot, how many members
saw it fall, and the figure ``<output>_ensemble.png``.

    mpirun -n 2 python -m mpi4py drivers/fram_winter.py [--t-end 259200] [--seeds N]
        [--set ...]
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mpi4py import MPI

from pdem import cli, config, log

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


def split_grains(first: np.ndarray, last: np.ndarray) -> np.ndarray:
    """Per grain: whether the floe it formed at the start (label `first`) is divided
    among two or more floes at the end (labels `last`): the grains of split floes (a
    floe that only grew by welding is not split)."""
    _, f = np.unique(first, return_inverse=True)
    pairs = np.unique(np.stack([f, last]), axis=1)  # (start floe, end floe) present
    pieces = np.bincount(pairs[0], minlength=f.max() + 1 if len(f) else 0)
    return pieces[f] > 1


def split_window(ds, first: np.ndarray, last: np.ndarray, size: tuple[float, float],
                 window: float = WINDOW) -> tuple[float, float]:
    """The lower-left corner (m) of the window x window square, on a grid of half
    windows, that holds the most grains of split floes (split_grains) at the end."""
    x, y = ds["x"].values[-1], ds["y"].values[-1]
    split = split_grains(first, last) & np.isfinite(x)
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
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.colors import hsv_to_rgb
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    from pdem import open_output
    from pdem.lifecycle import floe_size_distribution, plot_fsd
    from pdem.output import open_land
    from pdem.plotting import cover_segments, draw_land, floe_polygons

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
    rng = np.random.default_rng(0)  # a saturated colour per label (labels are grain gids)
    colour = hsv_to_rgb(np.stack([rng.random(len(first)), rng.uniform(0.45, 0.9, len(first)),
                                  rng.uniform(0.7, 1.0, len(first))], axis=1))

    def draw(ax, k, labels, box=None):
        live = np.isfinite(ds["x"].values[k])
        polys = [p / 1e3 for p in floe_polygons(ds, k)]
        pc = PolyCollection(polys, facecolors=colour[labels[live]], edgecolors="k",
                            linewidths=0.05 if box is None else 0.15)
        ax.add_collection(pc)
        draw_land(ax, land, 1e-3)
        if box is not None:  # the cracks: the grains' bonds broken so far
            leads = cover_segments(path, k)["leads"]
            if len(leads):
                ax.add_collection(LineCollection(leads / 1e3, colors="k", linewidths=1.0))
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
    fig.suptitle("Grains coloured by the floe they form (connected components of intact "
                 "bonds, welds included); the red window at the start and the end, broken "
                 "bonds in black",
                 fontsize=10)
    p2 = figure_path(output, "split")
    fig.savefig(p2, dpi=110)
    return [p1, p2]


def summary(cfg, path: Path, rec: list[dict], wall: float, n_ranks: int) -> str:
    from pdem.lifecycle import floe_size_distribution
    from pdem.output import open_table, table_at

    sizes = floe_size_distribution(path)
    alpha = sizes.exponent[np.isfinite(sizes.exponent)]
    try:  # the last snapshot's table: every bond welded so far
        w = table_at(open_table(path, "welded_bond"), -1)
        welded = int(w.sizes["row"])
        healed = int(np.count_nonzero(np.isnan(w["time_broken"].values)))
    except (KeyError, ValueError):
        welded = healed = 0
    last = rec[-1]
    first, final = labels_at(path, 0), labels_at(path, -1)
    n_grains = len(first)
    split = split_grains(first, final)
    n_split = len(np.unique(first[split]))
    return "\n".join([
        "Winter Fram Strait:",
        f"  {n_grains} grains of {cfg.grains.grain_size:g} m forming {sizes.n_floes[0]} floes "
        f"at the start, {sizes.n_floes[-1]} after {last['time'] / 3600:.1f} h",
        f"  bonds {last['n_bonds']} (welded ones included), broken {last['n_broken_bonds']}; "
        f"welded {welded} ({healed} intact at the end); floes of the start split by the end "
        f"{n_split} ({int(split.sum())} grains)",
        f"  floe-size exponent (A >= {sizes.min_area / 1e6:.3g} km^2): "
        f"{sizes.exponent[0]:.3f} at the start, {sizes.exponent[-1]:.3f} at the end; over the "
        f"{len(alpha)} snapshots mean {alpha.mean() if len(alpha) else np.nan:.3f}, "
        f"std {alpha.std() if len(alpha) else np.nan:.3f}, range "
        f"[{alpha.min() if len(alpha) else np.nan:.3f}, "
        f"{alpha.max() if len(alpha) else np.nan:.3f}]",
        f"  {last['step']} steps in {wall:.0f} s on {n_ranks} rank(s)"])


def ensemble_exponents(paths: list[Path]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per member (rows) and snapshot (columns, to the shortest member): the snapshot
    times (s, the first member's), the fitted floe-size exponents and the floe counts
    (pdem.lifecycle.floe_size_distribution of each output)."""
    from pdem.lifecycle import floe_size_distribution

    sizes = [floe_size_distribution(p) for p in paths]
    k = min(len(z.time) for z in sizes)
    alpha = np.array([z.exponent[:k] for z in sizes])
    floes = np.array([z.n_floes[:k] for z in sizes])
    return sizes[0].time[:k], alpha, floes


def _mean_std(x: np.ndarray) -> str:
    return f"{x.mean():.3f} +- {x.std(ddof=1) if len(x) > 1 else 0.0:.3f}"


def ensemble_summary(seeds: list[int], time: np.ndarray, alpha: np.ndarray,
                     floes: np.ndarray) -> list[str]:
    """The ensemble's lines: the exponent and the floe count at the start and the end
    (mean +- sample standard deviation over the members), its change with the standard
    error of the mean, and in how many members it fell."""
    d = alpha[:, -1] - alpha[:, 0]
    n = len(seeds)
    sem = d.std(ddof=1) / np.sqrt(n) if n > 1 else 0.0
    return [f"ensemble of {n} seeds ({seeds[0]}-{seeds[-1]}) to {time[-1] / 3600:.1f} h:",
            f"  floe-size exponent {_mean_std(alpha[:, 0])} at the start, "
            f"{_mean_std(alpha[:, -1])} at the end; change {d.mean():+.3f} +- {sem:.3f} "
            f"(standard error), fell in {int(np.count_nonzero(d < 0))} of {n}",
            f"  floes {_mean_std(floes[:, 0].astype(float))} at the start, "
            f"{_mean_std(floes[:, -1].astype(float))} at the end"]


def ensemble_figure(seeds: list[int], time: np.ndarray, alpha: np.ndarray,
                    floes: np.ndarray, output: Path) -> Path:
    """The exponent and the number of floes over time: each member, and the ensemble
    mean with its standard deviation."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10.0, 4.0), layout="constrained")
    ax, bx = fig.subplots(1, 2)
    t = time / 3600.0
    for axis, y, label in ((ax, alpha, "fitted floe-size exponent alpha"),
                           (bx, floes.astype(float), "number of floes")):
        for k, seed in enumerate(seeds):
            axis.plot(t, y[k], "-", lw=0.8, alpha=0.7, label=f"seed {seed}")
        m = y.mean(axis=0)
        sd = y.std(axis=0, ddof=1) if len(seeds) > 1 else np.zeros_like(m)
        axis.fill_between(t, m - sd, m + sd, color="k", alpha=0.15, lw=0)
        axis.plot(t, m, "k-", lw=2.0, label="mean +- std")
        axis.set_xlabel("time (h)")
        axis.set_ylabel(label)
    ax.legend(fontsize=7)
    fig.suptitle(f"Winter Fram Strait, an ensemble of {len(seeds)} floe fields", fontsize=10)
    path = figure_path(output, "ensemble")
    fig.savefig(path, dpi=110)
    return path


def _ensemble(cfg, args, world, fields) -> int:
    """--seeds N: the members side by side (cli.split_members), then on rank 0 each
    member's summary, the ensemble's and its figure."""
    from pdem.ensemble import seed_path, seeds_of

    seeds = seeds_of(cfg.domain.seed, args.seeds)
    paths = {s: seed_path(args.output, s) for s in seeds}
    status = cli.check_members(paths.values(), args, prog="fram_winter", what="--seeds",
                               comm=world)
    if status:
        return status
    comm, mine, groups = cli.split_members(seeds, world)
    results, walls = {}, {}
    for seed in mine:
        case = config.apply_overrides(cfg, [f"domain.seed={seed}"], source="fram_winter")
        quiet = args.quiet or comm.Get_rank() != 0
        restart = cli.case_restart(paths[seed], case, args.restart, comm)
        rec, walls[seed], status = cli.run_case(
            case, output=paths[seed], args=args, driver="fram_winter", comm=comm,
            label=f"fram_winter, seed {seed}", fields=fields, quiet=quiet, restart=restart)
        if status:
            return status
        results[seed] = (rec[-1], comm.Get_size())
    merged = cli.gather_members(world, comm, groups, results, walls)
    if merged is None:
        return 0
    results, walls = merged
    for seed in seeds:
        last, ranks = results[seed]
        _log.info(summary(cfg, paths[seed], [last], walls[seed], ranks) + f" [seed {seed}]")
    time, alpha, floes = ensemble_exponents([paths[s] for s in seeds])
    for line in ensemble_summary(seeds, time, alpha, floes):
        _log.info(line)
    for p in paths.values():
        cli.announce_output(p)
    cli.announce_output(ensemble_figure(seeds, time, alpha, floes, args.output))
    return 0


def main(argv: list[str] | None = None, *, name: str | None = None) -> int:
    """Run the winter Fram Strait case, say the summary, draw the figures; name: the
    program and default output name (default: the script's)."""
    def extra(p):
        p.add_argument("--seeds", type=int, default=1, metavar="N",
                       help="an ensemble: N floe fields (domain.seed, +1, ...) side by side; "
                            "the exponent's mean and spread in the summary and a figure")

    args, cfg = cli.parse(__doc__.splitlines()[0], preset="fram_winter", argv=argv,
                          name=name, data=True, add_arguments=extra)
    comm = MPI.COMM_WORLD
    status = cli.check_seeds(args, prog="fram_winter", comm=comm)
    if status:
        return status
    if comm.Get_rank() == 0 and not args.quiet:
        _log.info(f"winter Fram Strait on {comm.Get_size()} rank(s), t_end "
                  f"{cfg.time.t_end:g} s -> {args.output}"
                  + (f", {args.seeds} seeds" if args.seeds > 1 else ""))

    def fields(rec):
        return (f"contacts {rec['n_contacts']:5d}  bonds {rec['n_bonds']:6d}  broken "
                f"{rec['n_broken_bonds']:5d}")

    if args.seeds > 1:
        return _ensemble(cfg, args, comm, fields)
    return cli.run_and_report(
        cfg, args=args, driver="fram_winter", comm=comm, fields=fields,
        report=lambda rec, wall: (summary(cfg, args.output, rec, wall, comm.Get_size()),
                                  figures(cfg, args.output, args.output)))
