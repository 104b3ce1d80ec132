"""Paper §3.3, the main job: leads and ridges in a frozen cover under a shear wind.

A 100 km cover of 1 m ice, 1,000 Voronoi floes frozen together along every
shared face, walls on the left and right, no current, a wind along x that
varies linearly in y from +10 m/s at the top to -10 m/s at the bottom, 10,000 s.
Default: one run with the normal bond strength bond.sigma_n = 50 kPa
(C = 2 sigma_n, tan(theta) = 0.3). ``--sweep`` runs the paper's five strengths
30, 50, 70, 90 and 110 kPa; on P >= 2 ranks the ranks split into groups that run
the strengths side by side (an ensemble on sub-communicators).

Writes ``<output>.h5`` (or ``<output>_<k>kPa.h5`` per strength with ``--sweep``)
and the figures ``<output>_cover.png`` (Fig. 12: the cover with its leads and
ridges at the end), ``<output>_leads.png`` (Fig. 13: lead count against time)
and ``<output>_ridges.png`` (Fig. 14: ridge count against time). ``--seeds N``
runs N floe fields (domain.seed, +1, ...) of each strength, side by side on
sub-communicators (``<output>[_<k>kPa]_seed<s>.h5``): the summary gives the
ensemble means with their spread, how often "the weaker, the more" holds on the
means, and Figs 13-14 draw the means with bands (pdem.ensemble).

    mpirun -n 2 python drivers/shear.py [--sweep] [--seeds 5] [--t-end 10000]
        [--set bond.sigma_n=70e3]
"""

from pathlib import Path

import numpy as np
from mpi4py import MPI

from pdem import cli, config, log
from pdem.ensemble import seed_path

_log = log.get(__name__)

PAPER_STRENGTHS = (30e3, 50e3, 70e3, 90e3, 110e3)  # Pa


def case_path(output: Path, sigma_n: float, sweep: bool, seed: int | None = None) -> Path:
    """The output of one member: ``<output>``, ``_<k>kPa`` with --sweep, ``_seed<s>``
    in an ensemble (seed given)."""
    tags = f"_{sigma_n / 1e3:g}kPa" if sweep else ""
    if seed is not None:
        return seed_path(output, seed, tags)
    if not tags:
        return output
    return output.with_name(f"{output.stem}{tags}{output.suffix or '.h5'}")


def figure_path(output: Path, fig: str) -> Path:
    return output.with_name(f"{output.stem}_{fig}.png")


def progress_fields(rec: dict) -> str:
    """What a progress line shows: fracture and ridging so far."""
    return (f"broken bonds {rec['n_broken_bonds']:5d}  leads {rec['n_leads']:4d}"
            f" ({rec['n_lead_segments']:4d} segments)  ridges {rec['n_ridges']:4d}")


def first_time(rec: list[dict], name: str) -> float:
    t = [r["time"] for r in rec if r[name] > 0]
    return t[0] if t else float("nan")


def effective(sigma: float, scale: float) -> str:
    """The strength the bonds meet, σ̄_n / s (bond.stress_scale multiplies the stresses,
    which is the same as dividing the strengths; docs/model.md §8)."""
    return f"{sigma / scale / 1e3:.3g} kPa"


def summary(sigma: float, rec: list[dict], wall: float, n_floes: int,
            scale: float = 1.0) -> str:
    last = rec[-1]
    steps = last["step"]
    t_fracture = first_time(rec, "n_broken_bonds")
    eff = f" (effective {effective(sigma, scale)})" if scale != 1.0 else ""
    return (f"  sigma_n = {sigma / 1e3:5.0f} kPa{eff}: first fracture {t_fracture:7.0f} s,"
            f" first ridge {first_time(rec, 'n_ridges'):7.0f} s; at {last['time']:.0f} s:"
            f" {last['n_leads']} leads in {last['n_lead_segments']} segments"
            f" ({last['n_broken_bonds']} broken bonds,"
            f" {last['lead_length'] / 1e3:.0f} km), {last['n_ridges']} ridges"
            f" ({last['ridge_length'] / 1e3:.0f} km); {steps} steps in {wall:.0f} s,"
            f" {steps * n_floes / max(wall, 1e-9):.3g} floe-steps/s")


def ensemble_summary(strengths, seeds, results) -> list[str]:
    """Ensemble lines: per strength the mean ± standard deviation over the seeds at
    the end, then how often "the weaker, the more" holds on the means."""
    from pdem.ensemble import fraction_decreasing, series

    lines = [f"ensemble of {len(seeds)} seeds ({seeds[0]}-{seeds[-1]}), mean ± std at the end:"]
    names = ("n_broken_bonds", "n_lead_segments", "n_ridges")
    ens = {name: {} for name in names}
    for sigma in strengths:
        runs = [results[(sigma, s)] for s in seeds]
        words = []
        for name in names:
            e = series(runs, name)
            ens[name][sigma] = e
            words.append(f"{name[2:].replace('_', ' ')} {e.mean[-1]:.1f} ± {e.std[-1]:.1f}")
        lines.append(f"  sigma_n = {sigma / 1e3:5.0f} kPa: " + ", ".join(words))
    if len(strengths) > 1:
        shares = [f"{name[2:].replace('_', ' ')} {100 * fraction_decreasing(ens[name]):.1f} %"
                  for name in names]
        lines.append("  the weaker the cover, the more (ensemble means, share of the records "
                     "with any): " + ", ".join(shares))
    return lines


def figures(paths: dict, output: Path, scale: float = 1.0,
            results: dict | None = None) -> list[Path]:
    """Figs 12-14 from the output files (rank 0); paths: {(sigma_n, seed): file}.
    scale: bond.stress_scale, whose effective strengths σ̄_n / s the labels show beside
    the nominal ones. With several seeds (results: their records), Fig. 12 shows the
    first seed of each strength and Figs 13-14 the ensemble means with bands."""
    from pdem.ensemble import series
    from pdem.plotting import plot_ensemble

    strengths = sorted({k[0] for k in paths})
    seeds = sorted({k[1] for k in paths})
    first = {sigma: paths[(sigma, seeds[0])] for sigma in strengths}
    if len(seeds) > 1 and results is not None:
        return _figures(first, output, scale, lambda ax, name, what: plot_ensemble(
            ax, {_label(s, scale): series([results[(s, k)] for k in seeds], name)
                 for s in strengths}, ylabel=f"number of {what}"))
    return _figures(first, output, scale, None)


def _label(sigma: float, scale: float) -> str:
    return f"{sigma / 1e3:g} kPa" + (f" ({effective(sigma, scale)})" if scale != 1.0 else "")


def _figures(paths: dict[float, Path], output: Path, scale: float, draw) -> list[Path]:
    from matplotlib.figure import Figure

    from pdem import open_diagnostics
    from pdem.plotting import plot_cover, plot_series

    written = []
    n = len(paths)
    fig = Figure(figsize=(4.2 * n + 0.5, 4.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, n))
    for ax, (sigma, path) in zip(axes, paths.items(), strict=True):
        seg = plot_cover(ax, path, -1, title="")
        eff = f" (σn/s = {effective(sigma, scale)})" if scale != 1.0 else ""
        ax.set_title(f"σn = {sigma / 1e3:g} kPa{eff}, t = {seg['time']:.0f} s\n"
                     f"blue: leads, red: ridges", fontsize=9)
    fig.suptitle("Fig. 12: leads and ridges under a shear wind", fontsize=10)
    p = figure_path(output, "cover")
    fig.savefig(p, dpi=130)
    written.append(p)
    diags = {_label(s, scale): open_diagnostics(path) for s, path in paths.items()}
    panels = {"leads": (13, [("n_leads", "leads (connected components)"),
                             ("n_lead_segments", "lead segments (split at junctions)")]),
              "ridges": (14, [("n_ridges", "ridges")])}
    for label, (fig_no, series) in panels.items():
        fig = Figure(figsize=(6.0 * len(series) + 0.5, 4.2), layout="constrained")
        axes = np.atleast_1d(fig.subplots(1, len(series)))
        for ax, (name, what) in zip(axes, series, strict=True):
            if draw is None:
                plot_series(ax, diags, name, ylabel=f"number of {what}")
            else:
                draw(ax, name, what)
        fig.suptitle(f"Fig. {fig_no}: number of {label} against time", fontsize=10)
        p = figure_path(output, label)
        fig.savefig(p, dpi=130)
        written.append(p)
    return written


def main(argv: list[str] | None = None, *, name: str | None = None) -> int:
    """Run the §3.3 case (or --sweep, --seeds), write the files and Figs 12-14, say the
    summary; name: the program and default output name (default: the script's)."""
    def extra(p):
        p.add_argument("--sweep", action="store_true",
                       help="run the paper's five bond strengths 30-110 kPa")
        p.add_argument("--seeds", type=int, default=1, metavar="N",
                       help="an ensemble: N floe fields (domain.seed, +1, ...) per strength, "
                            "side by side; means and spread in the summary and figures")

    args, cfg = cli.parse(__doc__.splitlines()[0], preset="shear", argv=argv,
                          add_arguments=extra, name=name)
    world = MPI.COMM_WORLD
    status = cli.check_seeds(args, prog="shear", comm=world)
    if status:
        return status
    from pdem.ensemble import seeds_of

    strengths = list(PAPER_STRENGTHS) if args.sweep else [cfg.bond.sigma_n]
    seeds = seeds_of(cfg.domain.seed, args.seeds)
    ensemble = len(seeds) > 1
    members = [(sigma, seed) for sigma in strengths for seed in seeds]
    paths = {m: case_path(args.output, m[0], args.sweep, m[1] if ensemble else None)
             for m in members}
    several = len(members) > 1
    status = cli.check_members(paths.values(), args, prog="shear", what="--sweep or --seeds",
                               comm=world)
    if status:
        return status
    comm, mine, groups = cli.split_members(members, world)
    results, walls = {}, {}
    for member in mine:
        sigma, seed = member
        sets = [f"bond.sigma_n={sigma!r}", f"domain.seed={seed}"]
        case = config.apply_overrides(cfg, sets, source="shear")
        label = f"{sigma / 1e3:g} kPa" + (f", seed {seed}" if ensemble else "")
        quiet = args.quiet or comm.Get_rank() != 0
        if comm.Get_rank() == 0 and not args.quiet:
            if case.bond.stress_scale != 1.0:
                _log.info(f"[{label}] bond.stress_scale = {case.bond.stress_scale:g}: the bonds "
                          f"meet an effective strength sigma_n / s = "
                          f"{effective(sigma, case.bond.stress_scale)}")
            _log.info(f"[{label}] {case.domain.n_floes} floes on {comm.Get_size()} rank(s), "
                      f"t_end {case.time.t_end:g} s -> {paths[member]}")
        # several members: each continues, reruns nothing (complete) or starts
        restart = cli.case_restart(paths[member], case, args.restart, comm) if several \
            else args.restart
        rec, walls[member], status = cli.run_case(
            case, output=paths[member], args=args, driver="shear", comm=comm, label=label,
            fields=progress_fields, quiet=quiet, restart=restart)
        if status:
            return status
        results[member] = rec
    merged = cli.gather_members(world, comm, groups, results, walls)
    if merged is None:
        return 0
    results, walls = merged
    _log.info("frozen cover under a shear wind (paper §3.3):")
    for member in members:
        line = summary(member[0], results[member], walls[member], cfg.domain.n_floes,
                       cfg.bond.stress_scale)
        _log.info(line + (f" [seed {member[1]}]" if ensemble else ""))
    if ensemble:
        for line in ensemble_summary(strengths, seeds, results):
            _log.info(line)
    for p in paths.values():
        cli.announce_output(p)
    for p in figures(paths, args.output, cfg.bond.stress_scale, results):
        cli.announce_output(p)
    return 0

