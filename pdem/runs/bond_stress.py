"""Why the §3.3 cover breaks as it does: the strength its bonds would need.

Runs the `shear` case with unbreakable bonds (bond.sigma_n = 1e12) and records,
every `--every` seconds, the normal strength each intact bond would need to
survive its load (pdem.bonds.BondMechanics.needed_strength: (19) with the
preset's stress scale, cohesion and friction). If the cover responded to the
wind alone, a strength sigma would break the bonds whose need ever exceeded it:
the fraction printed and plotted against the paper's five strengths. It is run
for each bond damping ratio given (default: 0, the paper's undamped bonds, and
1, the preset's), since undamped bonds ring and their ringing adds to the need.

Writes ``<output>.png``: left, the fraction of bonds whose need exceeds sigma at
a few times (the distribution of the need); right, the fraction whose need has
ever exceeded each paper strength, against time. One rank, ~1 min per damping
ratio for the default 1,600 s.

    python drivers/bond_stress.py [--t-end 1600] [--damping 0 1] [--set KEY=VALUE]
"""

import argparse
from pathlib import Path

import numpy as np

from pdem import cases, config, log
from pdem.bonds import freeze
from pdem.forcing import flow_from_config
from pdem.simulation import Simulation, TimeInterval

PAPER_STRENGTHS = (30e3, 50e3, 70e3, 90e3, 110e3)  # Pa
FLOOR = 1e-5  # fractions are drawn on a log axis from 1e-4: none is drawn below it

_log = log.get(__name__)


def needs_over_time(cfg: config.Config, t_end: float, every: float):
    """Times (s), the needed strength (Pa) per bond at each time, and its running
    maximum, for the shear case cfg with unbreakable bonds."""
    cfg = config.apply_overrides(cfg, ["bond.sigma_n=1e12", f"time.t_end={t_end!r}"])
    floes = cases.initial_floes(cfg)
    b = cfg.bond
    sim = Simulation(floes, cfg, walls=cases.basin_walls(cfg),
                     wind=flow_from_config(cfg.wind, cfg.domain.size, cfg.geo, "wind"),
                     current=flow_from_config(cfg.current, cfg.domain.size, cfg.geo,
                                              "current"),
                     bonds=freeze(floes, b.freeze_tolerance, b.weibull_modulus,
                                  cfg.domain.seed))
    times, needs, peak = [], [], None

    def sample(s: Simulation) -> None:
        _, need = s.bonds.needed_strength()
        if len(need) == 0:
            return
        nonlocal peak
        peak = need.copy() if peak is None else np.maximum(peak, need)
        times.append(s.time)
        needs.append((need, peak.copy()))

    sim.add_callback(sample, TimeInterval(every))
    sim.run(t_end, progress=False)
    return np.array(times), needs


def main(argv: list[str] | None = None, *, name: str | None = None) -> int:
    """Run the cover with unbreakable bonds per damping ratio, say the fractions, draw
    the figure; name: the program name (default bond_stress)."""
    ap = argparse.ArgumentParser(prog=name or "bond_stress",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=1600.0, help="simulated time (s)")
    ap.add_argument("--every", type=float, default=10.0, help="sampling interval (s)")
    ap.add_argument("--damping", type=float, nargs="+", default=[0.0, 1.0],
                    help="bond damping ratios to compare")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a parameter of the shear preset (repeatable)")
    ap.add_argument("--output", type=Path, default=Path("output/bond_stress"),
                    help="figure path without .png")
    ap.add_argument("--log-level", choices=log.LEVELS, type=str.upper, metavar="LEVEL",
                    help="the messages printed (default INFO; pdem.log)")
    args = ap.parse_args(argv)
    log.configure(args.log_level)
    base = config.apply_overrides(config.preset("shear"), args.set)
    runs = {}
    for zeta in args.damping:
        cfg = config.apply_overrides(base, [f"bond.damping_ratio={zeta!r}"])
        t, needs = needs_over_time(cfg, args.t_end, args.every)
        runs[zeta] = (t, needs)
        ever = needs[-1][1]
        _log.info(f"bond.damping_ratio = {zeta:g}: the need of {len(ever)} bonds over "
                  f"{t[-1]:.0f} s (stress scale {cfg.bond.stress_scale:g})")
        _log.info("  strength (kPa)     " + "".join(f"{s / 1e3:8.0f}" for s in PAPER_STRENGTHS))
        for k in np.searchsorted(t, [200.0, 800.0, t[-1]]).clip(0, len(t) - 1):
            now = needs[k][0]
            _log.info(f"  need > it at {t[k]:5.0f} s" + "".join(
                    f"{(now > s).mean():8.3f}" for s in PAPER_STRENGTHS))
        _log.info("  ever, by the end   " + "".join(f"{(ever > s).mean():8.3f}"
                                                    for s in PAPER_STRENGTHS))
    figure(runs, args.output.with_suffix(".png"))
    _log.info(f"figure: {args.output.with_suffix('.png')}")
    return 0


def figure(runs: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12, 4.5))
    grid = np.linspace(0.0, 150e3, 301)
    styles = ["-", "--", ":", "-."]
    for (zeta, (t, needs)), ls in zip(runs.items(), styles, strict=False):
        for k, color in zip(np.searchsorted(t, [200.0, 800.0, t[-1]]).clip(0, len(t) - 1),
                            ("C0", "C1", "C2"), strict=True):
            now = needs[k][0]
            ax0.plot(grid / 1e3, [max((now > g).mean(), FLOOR) for g in grid], ls, color=color,
                     label=f"ζ = {zeta:g}, t = {t[k]:.0f} s")
        for s, color in zip(PAPER_STRENGTHS, ("C0", "C1", "C2", "C3", "C4"), strict=True):
            ax1.plot(t, [max((p > s).mean(), FLOOR) for _, p in needs], ls, color=color,
                     label=f"{s / 1e3:.0f} kPa, ζ = {zeta:g}")
    for s in PAPER_STRENGTHS:
        ax0.axvline(s / 1e3, color="0.8", lw=0.8, zorder=0)
    ax0.set(xlabel="strength σ̄_n (kPa)", ylabel="fraction of bonds that need more",
            yscale="log", ylim=(1e-4, 1.0), title="need of the intact cover's bonds")
    ax1.set(xlabel="time (s)", ylabel="fraction whose need ever exceeded it",
            yscale="log", ylim=(1e-4, 1.0), title="bonds a strength would break (no cascade)")
    ax0.legend(fontsize=7)
    ax1.legend(fontsize=6, ncol=2)
    for ax in (ax0, ax1):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

