"""Paper §3.2: ridging of a packed field driven by a uniform wind against the lower wall.

A 100 km basin with walls on all four sides, 1,000 Voronoi floes of 1 m ice that
fill it (the Voronoi cut of the square, as Table 2's 1,000 x 10 km^2), no current,
a uniform 5 m/s wind toward the lower wall (direction 270 deg), 14,000 s, with
§3.2's floe-scale contact calibration of the ``ridging`` preset (docs/model.md §7:
contact.energy_length = 30 m, contact.k_r = 1e3 N/m^3, a ridging pressure of 1 kPa
below the wind's 1.6 kN/m load over the basin, and contact.k_np = k_r/16 as in
Table 2). A ridge is a contact (floe-floe or floe-wall) with a ridged volume
V_p > 0.

Writes ``<output>.h5`` and the figures ``<output>_fig9.png`` (Fig. 9: the cover
with its ridges at 1,000, 5,000, 10,000 and 14,000 s, or the snapshots nearest
those times; red line width proportional to the ridge width W_r) and
``<output>_fig10.png`` (Fig. 10: ridge count against time), with
``--set contact.ridged_ice=thickness`` also ``<output>_thickness.png`` (the floes'
thickness at the end and the distribution of ice area over thickness), and prints a
summary.
``--seeds N`` runs N fields (domain.seed, +1, ...) side by side on sub-communicators
(``<output>_seed<s>.h5``); the summary adds the ensemble means with their spread and
Fig. 10 draws the mean with a band (Fig. 9 shows the first seed).

    mpirun -n 2 python drivers/uniaxial.py [--t-end 14000] [--seeds 5] [--set ...]
"""

from pathlib import Path

import numpy as np
from mpi4py import MPI

from pdem import cli, config, log

_log = log.get(__name__)

PAPER_TIMES = (1000.0, 5000.0, 10000.0, 14000.0)  # s, the panels of Fig. 9


def figure_path(output: Path, fig: str) -> Path:
    """``<output stem>_<fig>.png`` next to the output file."""
    return output.with_name(f"{output.stem}_{fig}.png")


def wanted_times(t_end: float) -> list[float]:
    """The paper's Fig. 9 times up to t_end, and t_end itself if it is not one of them."""
    times = [t for t in PAPER_TIMES if t <= t_end * (1 + 1e-12)]
    if not times or times[-1] < t_end * (1 - 1e-12):
        times.append(float(t_end))
    return times


def nearest_snapshots(snapshot_times: np.ndarray, times: list[float]) -> list[int]:
    """For each wanted time, the index of the snapshot closest to it."""
    st = np.asarray(snapshot_times, dtype=float)
    return [int(np.argmin(np.abs(st - t))) for t in times]


def progress_fields(rec: dict) -> str:
    """What a progress line shows: contacts and ridges so far."""
    return (f"contacts {rec['n_contacts']:4d} + {rec['n_wall_contacts']:3d} wall"
            f"  ridges {rec['n_ridges']:4d} ({rec['ridge_length'] / 1e3:6.1f} km)")


def growth_rate(rec: list[dict], t0: float, t1: float) -> float:
    """Ridges gained per 1000 s between model times t0 and t1 (linear interpolation)."""
    t = np.array([r["time"] for r in rec])
    n = np.array([r["n_ridges"] for r in rec], dtype=float)
    if t1 <= t0:
        return float("nan")
    return float((np.interp(t1, t, n) - np.interp(t0, t, n)) / (t1 - t0) * 1000.0)


def ridge_statistics(path: Path, size: tuple[float, float]) -> dict:
    """Ridge counts per snapshot and where the final snapshot's ridges lie."""
    from pdem.output import open_table, table_at

    table = open_table(path, "ridge")
    final = table_at(table, -1)
    y = final["y"].values
    n = len(y)
    ly = size[1]
    return {
        "time": table["time"].values,
        "count": table["row_size"].values.astype(int),
        "final_time": float(table["time"].values[-1]),
        "final_n": n,
        "final_wall": int(np.sum(final["gid_b"].values < 0)),
        "lower": float(np.mean(y < 0.25 * ly)) if n else float("nan"),
        "upper": float(np.mean(y > 0.75 * ly)) if n else float("nan"),
    }


def figures(path: Path, output: Path, times: list[float], size: tuple[float, float],
            ensemble=None) -> list[Path]:
    """Figs 9 and 10 from the output file (rank 0); ensemble: a pdem.ensemble.
    EnsembleSeries of n_ridges to draw in Fig. 10 instead (mean and spread)."""
    import h5py
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter

    from pdem import open_diagnostics
    from pdem.output import open_table
    from pdem.plotting import plot_cover, plot_ensemble, plot_series

    snaps = nearest_snapshots(open_table(path, "ridge")["time"].values, times)
    n = len(snaps)
    ncols = 2 if n == 4 else n
    nrows = -(-n // ncols)
    fig = Figure(figsize=(4.2 * ncols + 0.5, 4.4 * nrows + 0.4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, ncols)).ravel()
    km = FuncFormatter(lambda v, _: f"{v / 1e3:g}")
    pad = 0.01 * max(size)  # so that ridges along a wall are not hidden by the frame
    for ax, k in zip(axes, snaps, strict=False):
        seg = plot_cover(ax, path, k, floes=True, leads=False, ridges=True, title="")
        ax.set_xlim(-pad, size[0] + pad)
        ax.set_ylim(-pad, size[1] + pad)
        ax.xaxis.set_major_formatter(km)
        ax.yaxis.set_major_formatter(km)
        ax.set_xlabel("x (km)")
        ax.set_ylabel("y (km)")
        ax.set_title(f"t = {seg['time']:.0f} s: {len(seg['ridge_width'])} ridges", fontsize=10)
    for ax in axes[n:]:
        ax.set_visible(False)
    fig.suptitle("Fig. 9: ridges (red, width ∝ W_r) under a uniform wind toward the lower wall")
    p9 = figure_path(output, "fig9")
    fig.savefig(p9, dpi=130)

    fig = Figure(figsize=(6.5, 4.2), layout="constrained")
    ax = fig.subplots()
    if ensemble is None:
        plot_series(ax, {"ridging": open_diagnostics(path)}, "n_ridges",
                    ylabel="number of ridges")
    else:
        plot_ensemble(ax, {"ridging": ensemble}, ylabel="number of ridges")
    ax.set_title("Fig. 10: number of ridges against time")
    p10 = figure_path(output, "fig10")
    fig.savefig(p10, dpi=130)
    made = [p9, p10]
    with h5py.File(path, "r") as h5:
        thickened = "ice_thickness" in h5["snapshot"]  # contact.ridged_ice = thickness
    if thickened:
        from pdem.plotting import plot_thickness

        fig = Figure(figsize=(11, 4.4), layout="constrained")
        axes = fig.subplots(1, 2)
        th = plot_thickness(axes, path)
        axes[0].xaxis.set_major_formatter(km)
        axes[0].yaxis.set_major_formatter(km)
        axes[0].set_xlabel("x (km)")
        axes[0].set_ylabel("y (km)")
        fig.suptitle(f"t = {th['time']:.0f} s: ridged ice moved into thickness, "
                     f"{th['h_min']:.3f}–{th['h_max']:.3f} m (lee wall at y = 0)")
        pt = figure_path(output, "thickness")
        fig.savefig(pt, dpi=130)
        made.append(pt)
    return made


def summary(rec: list[dict], stats: dict, times: list[float], wall: float, n_floes: int,
            n_ranks: int) -> str:
    """The printed summary of the run."""
    snaps = nearest_snapshots(stats["time"], times)
    lines = ["uniaxial compression against the lower wall (paper §3.2):"]
    for t, k in zip(times, snaps, strict=True):
        lines.append(f"  ridges at t = {t:7.0f} s: {stats['count'][k]:5d}"
                     f"  (snapshot at {stats['time'][k]:.0f} s)")
    lines.append(f"  final snapshot ({stats['final_time']:.0f} s): {stats['final_n']} ridges"
                 f" ({stats['final_wall']} against a wall); in the lower quarter of the basin"
                 f" {100 * stats['lower']:.1f} %, in the upper quarter"
                 f" {100 * stats['upper']:.1f} %")
    t_end = rec[-1]["time"]
    a, b = t_end / 3, 2 * t_end / 3
    lines.append(f"  ridge growth: {growth_rate(rec, 0.0, a):.3g} per 1000 s over the first third"
                 f" (0-{a:.0f} s), {growth_rate(rec, b, t_end):.3g} per 1000 s over the last"
                 f" third ({b:.0f}-{t_end:.0f} s)")
    steps = rec[-1]["step"]
    lines.append(f"  {steps} steps in {wall:.0f} s on {n_ranks} rank(s),"
                 f" {steps * n_floes / max(wall, 1e-9):.3g} floe-steps/s")
    return "\n".join(lines)


def ensemble_summary(seeds: list[int], records: dict, stats: dict) -> str:
    """Means ± standard deviations over the seeds: the final ridge count, the share in
    the lowest quarter, the growth over the first and last thirds."""
    from pdem.ensemble import series

    e = series([records[s] for s in seeds], "n_ridges")
    lower = np.array([stats[s]["lower"] for s in seeds])
    t_end = records[seeds[0]][-1]["time"]
    first = np.array([growth_rate(records[s], 0.0, t_end / 3) for s in seeds])
    last = np.array([growth_rate(records[s], 2 * t_end / 3, t_end) for s in seeds])

    def ms(a, scale=1.0, fmt=".1f"):
        return f"{scale * np.mean(a):{fmt}} ± {scale * np.std(a, ddof=1):{fmt}}"

    return "\n".join([
        f"ensemble of {len(seeds)} seeds ({seeds[0]}-{seeds[-1]}), mean ± std:",
        f"  ridges at {t_end:.0f} s: {e.mean[-1]:.1f} ± {e.std[-1]:.1f}; in the lower quarter "
        f"{ms(lower, 100)} %",
        f"  ridge growth per 1000 s: first third {ms(first)}, last third {ms(last)}"])


def main(argv: list[str] | None = None, *, name: str | None = None) -> int:
    """Run the §3.2 case, write the output file and Figs 9-10, say the summary; name:
    the program and default output name (default: the script's)."""
    def extra(p):
        p.add_argument("--seeds", type=int, default=1, metavar="N",
                       help="an ensemble: N fields (domain.seed, +1, ...) side by side; "
                            "means and spread in the summary and Fig. 10")

    args, cfg = cli.parse(__doc__.splitlines()[0], preset="ridging", argv=argv,
                          add_arguments=extra, name=name)
    world = MPI.COMM_WORLD
    status = cli.check_seeds(args, prog="uniaxial", comm=world)
    if status:
        return status
    from pdem.ensemble import seed_path, seeds_of, series

    seeds = seeds_of(cfg.domain.seed, args.seeds)
    several = len(seeds) > 1
    paths = {s: seed_path(args.output, s) if several else args.output for s in seeds}
    status = cli.check_members(paths.values(), args, prog="uniaxial", what="--seeds",
                               member="seed", comm=world)
    if status:
        return status
    comm, mine, groups = cli.split_members(seeds, world)
    records, walls = {}, {}
    for seed in mine:
        case = config.apply_overrides(cfg, [f"domain.seed={seed}"], source="uniaxial")
        label = f"ridging, seed {seed}" if several else "ridging"
        if comm.Get_rank() == 0 and not args.quiet:
            _log.info(f"[{label}] {case.domain.n_floes} floes on {comm.Get_size()} rank(s), "
                      f"t_end {case.time.t_end:g} s, snapshots every "
                      f"{case.output.snapshot_interval:g} s -> {paths[seed]}")
        restart = cli.case_restart(paths[seed], case, args.restart, comm) if several \
            else args.restart
        rec, walls[seed], status = cli.run_case(
            case, output=paths[seed], args=args, driver="uniaxial", comm=comm, label=label,
            fields=progress_fields, quiet=args.quiet or comm.Get_rank() != 0, restart=restart)
        if status:
            return status
        records[seed] = rec
    merged = cli.gather_members(world, comm, groups, records, walls)
    if merged is None:
        return 0
    records, walls = merged
    times = wanted_times(cfg.time.t_end)
    stats = {s: ridge_statistics(paths[s], cfg.domain.size) for s in seeds}
    ens = series([records[s] for s in seeds], "n_ridges") if several else None
    written = figures(paths[seeds[0]], args.output, times, cfg.domain.size, ens)
    for s in seeds:
        text = summary(records[s], stats[s], times, walls[s], cfg.domain.n_floes,
                       world.Get_size() // groups)
        _log.info(text.replace("(paper §3.2):", f"(paper §3.2), seed {s}:") if several else text)
    if several:
        _log.info(ensemble_summary(seeds, records, stats))
    for p in paths.values():
        cli.announce_output(p)
    for p in written:
        cli.announce_output(p)
    return 0

