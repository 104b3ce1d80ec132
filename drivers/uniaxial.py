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
``<output>_fig10.png`` (Fig. 10: ridge count against time), and prints a summary.

    mpirun -n 2 python drivers/uniaxial.py [--t-end 14000] [--set ...]
"""

import sys
from pathlib import Path

import numpy as np
from mpi4py import MPI

import pdem.catch_signals  # noqa: F401  (first: hold a stop signal from the start)
from pdem import cli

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


def figures(path: Path, output: Path, times: list[float], size: tuple[float, float]
            ) -> list[Path]:
    """Figs 9 and 10 from the output file (rank 0)."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter

    from pdem import open_diagnostics
    from pdem.output import open_table
    from pdem.plotting import plot_cover, plot_series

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
    plot_series(ax, {"ridging": open_diagnostics(path)}, "n_ridges", ylabel="number of ridges")
    ax.set_title("Fig. 10: number of ridges against time")
    p10 = figure_path(output, "fig10")
    fig.savefig(p10, dpi=130)
    return [p9, p10]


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


def main(argv: list[str] | None = None) -> int:
    """Run the §3.2 case, write the output file and Figs 9-10, print the summary."""
    args, cfg = cli.parse(__doc__.splitlines()[0], preset="ridging", argv=argv)
    world = MPI.COMM_WORLD
    rank0 = world.Get_rank() == 0
    if rank0 and not args.quiet:
        print(f"[ridging] {cfg.domain.n_floes} floes on {world.Get_size()} rank(s), "
              f"t_end {cfg.time.t_end:g} s, snapshots every {cfg.output.snapshot_interval:g} s"
              f" -> {args.output}", flush=True)
    rec, wall, status = cli.run_case(cfg, output=args.output, args=args, driver="uniaxial",
                                     comm=world, label="ridging", fields=progress_fields,
                                     quiet=args.quiet or not rank0)
    if status:
        return status
    if not rank0:
        return 0
    times = wanted_times(cfg.time.t_end)
    stats = ridge_statistics(args.output, cfg.domain.size)
    written = figures(args.output, args.output, times, cfg.domain.size)
    print(summary(rec, stats, times, wall, cfg.domain.n_floes, world.Get_size()))
    cli.announce_output(args.output)
    for p in written:
        cli.announce_output(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
