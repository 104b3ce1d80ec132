"""Paper §3.1 under each reading of contact.elastic: Figs 5-7 side by side, and a table.

Runs the collision preset (two 20 km squares, 1 m thick, closing at 2 m/s, Table 1)
with contact.elastic = energy, linear and youngs: both of the paper's k_np (10 and
5e5 N/m^3, Figs 5 and 6), their kinetic energy (Fig. 7), and the viscoelastic branch
alone (contact.ridging = false: eq 14's pulse). Prints a markdown table (peak force,
contact time, plastic stage, kinetic energy kept) and writes one figure, a column per
reading (docs/figures/collision_elastic.png, docs/model.md §6). Serial, ~2 minutes.

    python drivers/collision_elastic.py [--output docs/figures/collision_elastic.png]
"""

import argparse
import math
from pathlib import Path

import numpy as np

from pdem import config, datafiles, log
from pdem.experiments import run

READINGS = ("energy", "linear", "youngs")
CASES = ((10.0, True), (5e5, True), (10.0, False))  # (k_np, ridging)
T_END = 40.0  # s: every contact over by then (youngs, k_np = 10: 19 s)
INTERVAL = 0.02  # s between records
#: (t_end, interval) of the energy law's eq-14 impact, which lasts milliseconds
IMPACT = (0.5, 2e-4)

_log = log.get(__name__)


def case_config(reading: str, k_np: float, ridging: bool) -> config.Config:
    """The collision preset with one reading, k_np (N/m^3) and ridging switch."""
    impact = reading == "energy" and not ridging
    t_end, interval = IMPACT if impact else (T_END, INTERVAL)
    return config.apply_overrides(config.preset("collision"), [
        f"contact.elastic={reading}", f"contact.k_np={k_np!r}",
        f"contact.ridging={'true' if ridging else 'false'}", f"time.t_end={t_end!r}",
        f"time.diagnostics_interval={interval!r}"])


def series(reading: str, k_np: float, ridging: bool) -> dict[str, np.ndarray]:
    """The diagnostics records of one run, as arrays."""
    rec = run(case_config(reading, k_np, ridging))
    return {k: np.array([r[k] for r in rec]) for k in rec[0]}


def metrics(s: dict[str, np.ndarray]) -> dict[str, float]:
    """Peak applied and viscoelastic force (N), contact time (s, first to last record
    with a normal force), end of the plastic stage (s) and kinetic energy kept (1)."""
    t, fn = s["time"], s["normal_force"]
    on = fn > 0
    plastic = s["n_yielding"] > 0
    return dict(peak=fn.max(), peak_ve=s["viscoelastic_force"].max(),
                duration=float(np.ptp(t[on])) if on.any() else 0.0,
                plastic_end=float(t[plastic].max()) if plastic.any() else math.nan,
                kept=s["kinetic_energy"][-1] / s["kinetic_energy"][0])


def table(results: dict) -> str:
    """Markdown table of metrics(), one row per reading and case."""
    lines = ["| reading | case | peak applied F_n (N) | peak F_ve (N) | contact (s) | "
             "plastic until (s) | KE kept | restitution √KE |", "|---" * 8 + "|"]
    for (reading, k_np, ridging), s in results.items():
        m = metrics(s)
        case = f"k_np = {k_np:g}" if ridging else "eq 14 alone"
        lines.append(f"| {reading} | {case} | {m['peak']:.3g} | {m['peak_ve']:.3g} | "
                     f"{m['duration']:.3g} | {m['plastic_end']:.3g} | {m['kept']:.3g} | "
                     f"{math.sqrt(m['kept']):.3g} |")
    return "\n".join(lines)


def _force_panel(ax, s: dict[str, np.ndarray], log: bool) -> None:
    t = s["time"]
    on = s["normal_force"] > 0
    keep = t <= (t[on].max() * 1.25 if on.any() else t[-1])
    plot = ax.semilogy if log else ax.plot
    floor = 1.0 if log else 0.0
    plot(t[keep], np.maximum(s["viscoelastic_force"][keep], floor), "k-", lw=1.2,
         label="viscoelastic (14)")
    if s["n_yielding"].any() or s["ridging_force"].any():
        plot(t[keep], np.maximum(s["ridging_force"][keep], floor), "r-", lw=1.2,
             label="ridging (15)")
    plot(t[keep], np.maximum(s["normal_force"][keep], floor), "b--", lw=1.5, label="applied")
    if log:
        ax.set_ylim(1e9, None)
    ax.grid(True, which="both", alpha=0.3)


def figure(results: dict, path: Path) -> None:
    """Rows: Fig. 5 (k_np = 10), Fig. 6 (k_np = 5e5), Fig. 7 (kinetic energy), eq 14
    alone; a column per reading."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 10), layout="constrained")
    axes = fig.subplots(4, len(READINGS))
    for j, reading in enumerate(READINGS):
        for i, (k_np, title) in enumerate(((10.0, "Fig. 5, k_np = 10"),
                                           (5e5, "Fig. 6, k_np = 5e5"))):
            _force_panel(axes[i, j], results[(reading, k_np, True)], log=True)
            axes[i, j].set_title(f"{reading}: {title}", fontsize=9)
        ax = axes[2, j]
        t_end = 0.0
        for k_np, style in ((10.0, "r-"), (5e5, "k-")):
            s = results[(reading, k_np, True)]
            ax.plot(s["time"], s["kinetic_energy"], style, label=f"k_np = {k_np:g}")
            t_end = max(t_end, s["time"][s["normal_force"] > 0].max() * 1.25)
        ax.set_xlim(0, t_end)
        ax.set_title(f"{reading}: Fig. 7, kinetic energy (J)", fontsize=9)
        ax.grid(True, alpha=0.3)
        _force_panel(axes[3, j], results[(reading, 10.0, False)], log=False)
        axes[3, j].set_title(f"{reading}: eq 14 alone (no ridging)", fontsize=9)
        axes[3, j].set_xlabel("time (s)")
    for i in (0, 1, 3):
        axes[i, 0].set_ylabel("normal force (N)")
    axes[0, 0].legend(fontsize=7)
    axes[2, 0].legend(fontsize=7)
    fig.savefig(path, dpi=70)


def default_output() -> Path:
    """docs/figures/collision_elastic.png of the checkout, else
    output/collision_elastic.png (an installed pdem has no docs/)."""
    figures = datafiles.REPO_ROOT / "docs" / "figures"
    return figures / "collision_elastic.png" if figures.is_dir() else \
        Path("output") / "collision_elastic.png"


def main(argv: list[str] | None = None, *, name: str | None = None) -> int:
    """Run the nine cases, say the table, draw the figure; name: the program name."""
    parser = argparse.ArgumentParser(prog=name, description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=default_output())
    parser.add_argument("--log-level", choices=log.LEVELS, type=str.upper, metavar="LEVEL",
                        help="the messages printed (default INFO; pdem.log)")
    args = parser.parse_args(argv)
    log.configure(args.log_level)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    results = {(r, k, rg): series(r, k, rg) for r in READINGS for k, rg in CASES}
    _log.info(table(results))
    figure(results, args.output)
    _log.info(f"figure written to {args.output}")
    return 0

