"""Paper §3.1: two 20 km square floes collide head-on; ridging force and kinetic energy.

Two 1 m thick squares approach each other at 1 m/s each, without drag, with
the Table 1 parameters. By default both of the paper's plastic stiffnesses
are run, k_np = 10 and 5e5 N/m^3 (``--set contact.k_np=...`` runs one case).
Writes one HDF5 file per case and the figures of the paper's Figs 5-7:
``<output>_knp<k>.h5``, ``<output>_fig5.png`` (forces, k_np = 10),
``<output>_fig6.png`` (forces, k_np = 5e5) and ``<output>_fig7.png``
(kinetic energy of both). Stopped by a signal (status 75) it continues with
``--restart latest`` (each case from its own checkpoint; a finished case is not rerun).

    mpirun -n 1 python drivers/collision.py [--t-end 40] [--set contact.k_np=10] [--quiet]
"""

from pathlib import Path

import numpy as np
from mpi4py import MPI

from pdem import cli, config, log

_log = log.get(__name__)

PAPER_KNP = (10.0, 5e5)


def case_path(output: Path, k_np: float) -> Path:
    return output.with_name(f"{output.stem}_knp{k_np:g}{output.suffix or '.h5'}")


def figure_path(output: Path, fig: str) -> Path:
    return output.with_name(f"{output.stem}_{fig}.png")


def series(records: list[dict], name: str) -> np.ndarray:
    return np.array([r[name] for r in records])


def force_figure(records: list[dict], k_np: float, path: Path, fig_no: int) -> None:
    """Both branches of the normal force and the force applied, against time (log scale)."""
    from matplotlib.figure import Figure

    t = series(records, "time")
    applied = series(records, "normal_force")
    touching = applied > 0
    t_end = t[touching].max() * 1.25 if touching.any() else t[-1]
    keep = t <= t_end
    fig = Figure(figsize=(7, 4.5), layout="constrained")
    ax = fig.subplots()
    ax.semilogy(t[keep], np.maximum(series(records, "viscoelastic_force")[keep], 1.0), "k-",
                label="viscoelastic branch, eq (14)")
    ax.semilogy(t[keep], np.maximum(series(records, "ridging_force")[keep], 1.0), "r-",
                label="ridging branch, eq (15)")
    ax.semilogy(t[keep], np.maximum(applied[keep], 1.0), "b--", lw=2,
                label="applied: the smaller, ≥ 0")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("normal contact force (N)")
    ax.set_ylim(1e9, None)
    ax.set_title(f"Fig. {fig_no}: two-floe collision, k_np = {k_np:g} N/m³")
    ax.legend(loc="best")
    ax.grid(True, which="both", alpha=0.3)
    fig.savefig(path, dpi=120)


def energy_figure(results: dict[float, list[dict]], path: Path) -> None:
    """Total kinetic energy against time for each case (paper Fig. 7)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 4.5), layout="constrained")
    ax = fig.subplots()
    styles = {10.0: "r-", 5e5: "k-"}
    t_end = 0.0
    for k_np, rec in results.items():
        t = series(rec, "time")
        t_end = max(t_end, t[series(rec, "normal_force") > 0].max() * 1.25)
        ax.plot(t, series(rec, "kinetic_energy"), styles.get(k_np, "-"),
                label=f"k_np = {k_np:g} N/m³")
    ax.set_xlim(0, t_end)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("total kinetic energy (J)")
    ax.set_title("Fig. 7: kinetic energy of the two floes")
    ax.legend()
    ax.grid(True, alpha=0.3)
    fig.savefig(path, dpi=120)


def progress_fields(rec: dict) -> str:
    """What a progress line shows: the contact force and the kinetic energy."""
    return (f"normal force {rec['normal_force']:.3e} N  kinetic energy "
            f"{rec['kinetic_energy']:.4e} J")


def summary(k_np: float, rec: list[dict]) -> str:
    t = series(rec, "time")
    fn = series(rec, "normal_force")
    ke = series(rec, "kinetic_energy")
    yielding = series(rec, "n_yielding") > 0
    on = fn > 0
    return (f"  k_np = {k_np:<8g} contact {t[on].min():.2f}-{t[on].max():.2f} s, "
            f"yielding until {t[yielding].max():.2f} s, force {fn[yielding][0]:.3e} -> "
            f"{fn[yielding][-1]:.3e} N, kinetic energy {ke[0]:.3e} -> {ke[-1]:.3e} J "
            f"({100 * (1 - ke[-1] / ke[0]):.4f} % lost)")


def main(argv: list[str] | None = None, *, name: str | None = None) -> int:
    """Run both k_np cases (or the one set), write their files and Figs 5-7, say the
    summary; name: the program and default output name (default: the script's)."""
    args, cfg = cli.parse(__doc__.splitlines()[0], preset="collision", argv=argv, name=name)
    chosen = any(item.split("=", 1)[0].strip() == "contact.k_np" for item in args.set)
    cases = [cfg.contact.k_np] if chosen else list(PAPER_KNP)
    status = cli.check_members([case_path(args.output, k) for k in cases], args,
                               prog="collision", what="both k_np cases", member="case",
                               comm=MPI.COMM_WORLD)
    if status:
        return status
    results = {}
    for k_np in cases:
        case = config.apply_overrides(cfg, [f"contact.k_np={k_np!r}"], source="collision")
        path = case_path(args.output, k_np)
        restart = cli.case_restart(path, case, args.restart, MPI.COMM_WORLD)
        rec, _wall, status = cli.run_case(case, output=path, args=args, driver="collision",
                                          comm=MPI.COMM_WORLD, label=f"k_np = {k_np:g}",
                                          fields=progress_fields, quiet=args.quiet,
                                          restart=restart)
        if status:
            return status
        results[k_np] = rec
        cli.announce_output(path)
    if MPI.COMM_WORLD.Get_rank() != 0:
        return 0
    if not args.quiet:
        _log.info("two-floe collision (paper §3.1):")
        for k_np, rec in results.items():
            _log.info(summary(k_np, rec))
    for fig_no, k_np in ((5, 10.0), (6, 5e5)):
        if k_np in results:
            path = figure_path(args.output, f"fig{fig_no}")
            force_figure(results[k_np], k_np, path, fig_no)
            cli.announce_output(path)
    if len(results) > 1 or not chosen:
        path = figure_path(args.output, "fig7")
        energy_figure(results, path)
        cli.announce_output(path)
    return 0

