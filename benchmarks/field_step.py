"""Field steps of seconds (issue 15 part 6): the reanalysis case stiff against soft.

Runs the ``reanalysis`` preset (today's contact law, steps of 0.03-5 s) and the
``reanalysis_soft`` preset (the field stiffness rule of pdem.stiffness, 1 % overlap
at 0.3 m/s, dt_max 10 s) for a few floe fields (domain.seed), one run at a time on
one rank, and prints per run and as mean ± sample std over the seeds: the steps
taken and their range, the wall time of the stepping (after the set-up, with a
per-step watch that costs both alike a few microseconds a step), the simulated time
per wall time, and the drift statistics: the rms drift speed at the end and averaged
over the diagnostics records, the mean displacement of the floes, the distinct floe
pairs that touched, the time spent in contact (pair-hours), the distinct pairs that
ridged, the ridges at the end, and the deepest overlap width V/|S_n| as a fraction of
the smaller floe's size sqrt(area). docs/model.md §5 has the results.

    python benchmarks/field_step.py [--seeds 1 2 3 4 5] [--t-end 21600]
        [--presets reanalysis reanalysis_soft] [--set KEY=VALUE ...]
"""

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from pdem import cases, config
from pdem.forcing import flow_from_config
from pdem.kernels.contact import SX, SY, VOL
from pdem.kernels.forces import VPN
from pdem.simulation import IterationInterval, Simulation, TimeInterval

ROOT = Path(__file__).resolve().parents[1]


def case_config(preset: str, seed: int, t_end: float, items: list[str]) -> config.Config:
    """The preset for one seed, forcing paths from the repository root."""
    cfg = config.apply_overrides(config.preset(preset),
                                 [f"domain.seed={seed}", f"time.t_end={t_end!r}", *items])
    changes = {}
    for sec in ("wind", "current"):
        flow = getattr(cfg, sec)
        if flow.kind == "file" and not Path(flow.path).is_absolute():
            changes[sec] = dataclasses.replace(flow, path=str(ROOT / flow.path))
    return dataclasses.replace(cfg, **changes)


class Watch:
    """Per-step statistics of a run (a Simulation callback on every step)."""

    def __init__(self) -> None:
        self.dt_min, self.dt_max = np.inf, 0.0
        self.pairs: set[tuple[int, int]] = set()
        self.ridged: set[tuple[int, int]] = set()
        self.contact_time = 0.0  # s, summed over contacts
        self.overlap = 0.0  # deepest V/|S_n| over sqrt(smaller area)
        self.rms: list[float] = []

    def step(self, s: Simulation) -> None:
        if s.iteration == 0:
            return
        dt = s.dt_prev
        self.dt_min, self.dt_max = min(self.dt_min, dt), max(self.dt_max, dt)
        mech = s.mechanics
        n = mech.n
        if not n:
            return
        f = s.floes
        g = mech.geom[:n]
        ia, ib = mech.ia[:n], mech.ib[:n]
        ga, gb = f.gid[ia], f.gid[ib]
        self.pairs.update(zip(ga.tolist(), gb.tolist(), strict=True))
        ridged = mech.force[:n, VPN] > 0.0
        if ridged.any():
            self.ridged.update(zip(ga[ridged].tolist(), gb[ridged].tolist(), strict=True))
        self.contact_time += n * dt
        width = g[:, VOL] / np.hypot(g[:, SX], g[:, SY])
        size = np.sqrt(np.minimum(f.area[ia], f.area[ib]))
        self.overlap = max(self.overlap, float(np.max(width / size)))

    def record(self, s: Simulation) -> None:
        f = s.floes
        self.rms.append(float(np.sqrt(np.mean(f.u[: f.n] ** 2 + f.v[: f.n] ** 2))))


def run_one(cfg: config.Config) -> dict:
    """One run: its step, timing and drift statistics."""
    floes = cases.initial_floes(cfg)
    n0 = floes.n
    x0 = {g: (floes.x[k], floes.y[k]) for k, g in enumerate(floes.gid[:n0].tolist())}
    sim = Simulation(floes, cfg, walls=cases.basin_walls(cfg),
                     wind=flow_from_config(cfg.wind, cfg.domain.size, cfg.geo, "wind"),
                     current=flow_from_config(cfg.current, cfg.domain.size, cfg.geo, "current"))
    w = Watch()
    sim.add_callback(w.step, IterationInterval(1))
    sim.add_callback(w.record, TimeInterval(cfg.time.diagnostics_interval))
    t0 = time.perf_counter()
    sim.run(progress=False)
    wall = time.perf_counter() - t0
    f = sim.floes
    n = f.n
    disp = [np.hypot(f.x[k] - x0[g][0], f.y[k] - x0[g][1])
            for k, g in enumerate(f.gid[:n].tolist())]
    return dict(steps=sim.iteration, mean_dt=sim.time / sim.iteration, dt_min=w.dt_min,
                dt_max=w.dt_max, wall=wall, speedup=sim.time / wall,
                rms_end=float(np.sqrt(np.mean(f.u[:n] ** 2 + f.v[:n] ** 2))),
                rms_mean=float(np.mean(w.rms[1:])) if len(w.rms) > 1 else float("nan"),
                disp_km=float(np.mean(disp)) / 1e3, pairs=len(w.pairs),
                contact_h=w.contact_time / 3600.0, ridged=len(w.ridged),
                ridges_end=int(sim.contact_stats.n_ridges), overlap=w.overlap)


COLUMNS = (("steps", "steps", "{:.0f}"), ("mean_dt", "mean dt (s)", "{:.3g}"),
           ("wall", "wall (s)", "{:.3g}"), ("speedup", "sim s / wall s", "{:.4g}"),
           ("rms_end", "rms drift end (m/s)", "{:.4f}"),
           ("rms_mean", "rms drift mean (m/s)", "{:.4f}"),
           ("disp_km", "mean displacement (km)", "{:.3f}"),
           ("pairs", "pairs touched", "{:.3g}"), ("contact_h", "contact (pair-h)", "{:.3g}"),
           ("ridged", "pairs ridged", "{:.3g}"), ("ridges_end", "ridges at end", "{:.3g}"),
           ("overlap", "max overlap / size", "{:.3g}"))


def table(rows: dict[str, list[dict]]) -> str:
    """Markdown: one row per preset, mean ± std over its runs."""
    head = "| preset | " + " | ".join(c[1] for c in COLUMNS) + " |"
    lines = [head, "|---" * (len(COLUMNS) + 1) + "|"]
    for name, runs in rows.items():
        cells = []
        for key, _, fmt in COLUMNS:
            v = np.array([r[key] for r in runs], dtype=float)
            sd = v.std(ddof=1) if len(v) > 1 else 0.0
            cells.append(f"{fmt.format(v.mean())} ± {fmt.format(sd)}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    p.add_argument("--t-end", type=float, default=21600.0, dest="t_end")
    p.add_argument("--presets", nargs="+", default=["reanalysis", "reanalysis_soft"])
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = p.parse_args(argv)
    # compile (or load the cached) kernels before anything is timed
    run_one(case_config(args.presets[0], args.seeds[0], 10.0, args.set))
    rows: dict[str, list[dict]] = {}
    for preset in args.presets:
        for seed in args.seeds:
            r = run_one(case_config(preset, seed, args.t_end, args.set))
            rows.setdefault(preset, []).append(r)
            print(f"{preset} seed {seed}: " + ", ".join(
                f"{key} {fmt.format(r[key])}" for key, _, fmt in COLUMNS)
                + f", dt {r['dt_min']:.3g}-{r['dt_max']:.3g} s", flush=True)
    print()
    print(table(rows))
    for preset, runs in rows.items():
        print(f"{preset}: dt range {min(r['dt_min'] for r in runs):.3g}-"
              f"{max(r['dt_max'] for r in runs):.3g} s")


if __name__ == "__main__":
    main()
