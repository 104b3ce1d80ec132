"""Issue 15 part 1, the field check: ridging must not depend on the time step.

For each experiment, scheme and time.dt_safety in (0.5, 0.25, 0.125), an ensemble
of seeds (domain.seed 1-5); at the end time the ridge count (n_ridges), the ridge
length (ridge_length, km), the broken bonds (n_broken_bonds, shear only) and the
number of steps, as mean ± sample standard deviation and the standard error of the
mean std/sqrt(n) (docs/model.md §5).

Experiments:

* ``shear``: the ``shear`` preset's main job (1,000 floes, 50 kPa), 2,500 s;
* ``uniaxial``: the ``ridging`` preset made small as in tests/test_uniaxial.py
  (150 floes on a 40 km basin, the wind raised to 5 sqrt(100/40) m/s so that its
  load over the basin is the full basin's), 3,000 s.

Schemes: ``defaults`` (contact.yield_dashpot = implicit, time.integrator =
leapfrog) and ``new`` (midpoint, verlet).

Every member is its own single-rank process (``nice -n 5``), so a member has the
bits a single run of that seed gives (the drivers' ``--seeds`` members on one rank
each are the same bits). ``--jobs`` of them run at a time; each writes
``<out>/<experiment>_<scheme>_dts<dt_safety>_seed<s>.h5`` and a ``.json`` beside it
(the last diagnostics record and the wall time). A member whose ``.json`` exists is
not rerun (``--rerun`` reruns it).

    python benchmarks/field_convergence.py [--out /tmp/fc] [--jobs 2]
        [--experiments uniaxial shear] [--schemes defaults new]
        [--dt-safety 0.5 0.25 0.125] [--seeds 5] [--figure docs/figures/field_convergence.png]
    python benchmarks/field_convergence.py --table-only [--figure ...]
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

UNIAXIAL_SIZE = 40e3
UNIAXIAL_WIND = 5.0 * math.sqrt(100e3 / UNIAXIAL_SIZE)

#: experiment -> (preset, end time (s), overrides)
EXPERIMENTS = {
    "shear": ("shear", 2500.0, []),
    "uniaxial": ("ridging", 3000.0, [
        "domain.n_floes=150", f"domain.size=[{UNIAXIAL_SIZE!r}, {UNIAXIAL_SIZE!r}]",
        f"wind.speed={UNIAXIAL_WIND!r}"]),
}

SCHEMES = {
    "defaults": ["contact.yield_dashpot=implicit", "time.integrator=leapfrog"],
    "new": ["contact.yield_dashpot=midpoint", "time.integrator=verlet"],
}
SCHEME_LABEL = {"defaults": "implicit, leapfrog (defaults)", "new": "midpoint, verlet"}

DT_SAFETY = (0.5, 0.25, 0.125)

#: the end-of-run quantities: (record name, column title, scale, experiments)
QUANTITIES = (("n_ridges", "ridges", 1.0, ("shear", "uniaxial")),
              ("ridge_length", "ridge length (km)", 1e-3, ("shear", "uniaxial")),
              ("n_broken_bonds", "broken bonds", 1.0, ("shear",)))


def member_name(experiment: str, scheme: str, dts: float, seed: int) -> str:
    return f"{experiment}_{scheme}_dts{dts:g}_seed{seed}"


def member_config(experiment: str, scheme: str, dts: float, seed: int):
    from pdem import config

    preset, t_end, sets = EXPERIMENTS[experiment]
    sets = [*sets, *SCHEMES[scheme], f"time.dt_safety={dts!r}", f"time.t_end={t_end!r}",
            f"domain.seed={seed}"]
    return config.apply_overrides(config.preset(preset), sets, source="field_convergence")


def run_member(experiment: str, scheme: str, dts: float, seed: int, out: Path) -> None:
    """One member in this process (one rank): the output file and its .json."""
    from pdem.experiments import run

    cfg = member_config(experiment, scheme, dts, seed)
    path = out / f"{member_name(experiment, scheme, dts, seed)}.h5"
    t0 = time.perf_counter()
    rec = run(cfg, output=path, overwrite=True, driver="field_convergence")
    wall = time.perf_counter() - t0
    last = rec[-1]
    import numpy as np

    keep = {k: (int(v) if isinstance(v, (int, np.integer)) else float(v))
            for k, v in last.items() if isinstance(v, (int, float, np.integer, np.floating))}
    path.with_suffix(".json").write_text(json.dumps(
        {"experiment": experiment, "scheme": scheme, "dt_safety": dts, "seed": seed,
         "wall_s": wall, "last": keep}, indent=1))
    print(f"{path.stem}: {last['step']} steps, {last['n_ridges']} ridges, "
          f"{last.get('n_broken_bonds', 0)} broken bonds, {wall:.0f} s", flush=True)


def run_all(members: list[tuple], out: Path, jobs: int) -> None:
    """The members, `jobs` single-rank processes at a time, in the order given."""
    queue = list(members)
    running: list[tuple] = []
    t0 = time.perf_counter()
    while queue or running:
        while queue and len(running) < jobs:
            m = queue.pop(0)
            name = member_name(*m)
            log = open(out / f"{name}.log", "w")
            cmd = ["nice", "-n", "5", sys.executable, str(Path(__file__).resolve()),
                   "--member", m[0], m[1], repr(m[2]), str(m[3]), "--out", str(out)]
            running.append((m, subprocess.Popen(cmd, cwd=ROOT, stdout=log,
                                                stderr=subprocess.STDOUT), log))
            print(f"[{time.perf_counter() - t0:6.0f} s] start {name}", flush=True)
        time.sleep(1.0)
        for item in list(running):
            m, proc, log = item
            if proc.poll() is not None:
                log.close()
                running.remove(item)
                tail = (out / f"{member_name(*m)}.log").read_text().strip().splitlines()
                print(f"[{time.perf_counter() - t0:6.0f} s] done  rc {proc.returncode}: "
                      f"{tail[-1] if tail else ''}", flush=True)


def load(out: Path) -> dict:
    """{(experiment, scheme, dt_safety, seed): the member's .json} for those present."""
    found = {}
    for p in sorted(out.glob("*.json")):
        d = json.loads(p.read_text())
        found[(d["experiment"], d["scheme"], float(d["dt_safety"]), int(d["seed"]))] = d
    return found


def stats(values: list[float]) -> tuple[float, float, float, int]:
    """mean, sample std, standard error, n."""
    n = len(values)
    mean = sum(values) / n
    std = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else 0.0
    return mean, std, std / math.sqrt(n), n


def fmt(x: float) -> str:
    return f"{x:,.0f}" if abs(x) >= 100 else f"{x:.1f}"


def tables(found: dict, seeds: list[int]) -> tuple[list[str], dict]:
    """Markdown tables (one per experiment) and the ensemble statistics
    {(experiment, scheme, dts, quantity): (mean, std, sem, n)}."""
    lines, ens = [], {}
    for exp in EXPERIMENTS:
        qs = [q for q in QUANTITIES if exp in q[3]]
        rows = []
        for scheme in SCHEMES:
            for dts in DT_SAFETY:
                got = [found[(exp, scheme, dts, s)] for s in seeds
                       if (exp, scheme, dts, s) in found]
                if not got:
                    continue
                cells = []
                for name, _, scale, _ in qs:
                    st = stats([scale * g["last"][name] for g in got])
                    ens[(exp, scheme, dts, name)] = st
                    cells.append(f"{fmt(st[0])} ± {fmt(st[1])} ({fmt(st[2])})")
                steps = " / ".join(f"{g['last']['step']:,}" for g in got)
                wall = sum(g["wall_s"] for g in got)
                seeds_got = [g["seed"] for g in got]
                tag = "" if len(got) == len(seeds) else f" [seeds {seeds_got}]"
                rows.append(f"| {SCHEME_LABEL[scheme]}{tag} | {dts:g} | " + " | ".join(cells)
                            + f" | {steps} | {wall:,.0f} |")
        if not rows:
            continue
        lines.append(f"{exp} (t_end {EXPERIMENTS[exp][1]:,.0f} s; mean ± std (standard error)):")
        lines.append("")
        lines.append("| yield dashpot, integrator | dt_safety | "
                     + " | ".join(q[1] for q in qs)
                     + " | steps (seeds) | wall, sum of members (s) |")
        lines.append("|---|---|" + "---|" * len(qs) + "---|---|")
        lines.extend(rows)
        lines.append("")
    return lines, ens


def table_rows():
    """(experiment, scheme, quantity name, title, scale) of every line of the reports."""
    for exp in EXPERIMENTS:
        for scheme in SCHEMES:
            for name, title, scale, exps in QUANTITIES:
                if exp in exps:
                    yield exp, scheme, name, title, scale


def agreement(ens: dict) -> list[str]:
    """Per experiment, scheme and quantity: each dt_safety's mean against 0.5's and
    0.125's against 0.25's, as the difference over the combined standard error."""
    lines = ["difference of the means / combined standard error sqrt(se1^2 + se2^2):"]
    for exp, scheme, name, title, _ in table_rows():
        words = []
        for a, b in ((0.5, 0.25), (0.25, 0.125), (0.5, 0.125)):
            if (exp, scheme, a, name) in ens and (exp, scheme, b, name) in ens:
                ma, _, sa, _ = ens[(exp, scheme, a, name)]
                mb, _, sb, _ = ens[(exp, scheme, b, name)]
                se = math.hypot(sa, sb)
                d = mb - ma
                words.append(f"{a:g}->{b:g}: {d:+.1f} / {se:.1f} = "
                             f"{d / se if se else float('nan'):+.2f}")
        if words:
            lines.append(f"  {exp:8s} {scheme:8s} {title:18s} " + "; ".join(words))
    return lines


def paired(found: dict, seeds: list[int]) -> list[str]:
    """The sharper test the seeds allow: per seed, the value at each dt_safety minus
    that at the smallest, mean ± standard error of those differences (the seed's
    field is the same at every step, so its spread cancels)."""
    lines = ["paired, per seed (value at dt_safety minus value at the smallest), "
             "mean ± standard error of the differences:"]
    ref = min(DT_SAFETY)
    for exp, scheme, name, title, scale in table_rows():
        words = []
        for dts in DT_SAFETY:
            if dts == ref:
                continue
            keys = [(exp, scheme, dts, s) for s in seeds]
            refs = [(exp, scheme, ref, s) for s in seeds]
            if not all(k in found for k in keys + refs):
                continue
            d = [scale * (found[k]["last"][name] - found[r]["last"][name])
                 for k, r in zip(keys, refs, strict=True)]
            m, _, se, _ = stats(d)
            words.append(f"{dts:g}: {m:+.1f} ± {se:.1f}")
        if words:
            lines.append(f"  {exp:8s} {scheme:8s} {title:18s} " + "; ".join(words))
    return lines


def figure(ens: dict, path: Path, found: dict | None = None,
           seeds: list[int] | None = None) -> None:
    """Per experiment, ridges (and broken bonds) against dt_safety: the ensemble mean
    with its standard error, both schemes side by side; the members as dots."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    panels = [(exp, name, title) for exp in EXPERIMENTS
              for name, title, _, exps in QUANTITIES
              if exp in exps and name != "ridge_length"]
    fig = Figure(figsize=(3.1 * len(panels), 3.0), layout="constrained")
    axes = fig.subplots(1, len(panels))
    for ax, (exp, name, title) in zip(axes, panels, strict=True):
        for k, (scheme, colour) in enumerate((("defaults", "C0"), ("new", "C3"))):
            pts = [(dts, *ens[(exp, scheme, dts, name)][:3]) for dts in DT_SAFETY
                   if (exp, scheme, dts, name) in ens]
            if not pts:
                continue
            shift = 1.04 if k else 0.96  # side by side
            x = [p[0] * shift for p in pts]
            if found is not None:
                mx = [dts * shift * 1.03 for dts in DT_SAFETY for s in seeds
                      if (exp, scheme, dts, s) in found]
                my = [found[(exp, scheme, dts, s)]["last"][name] for dts in DT_SAFETY
                      for s in seeds if (exp, scheme, dts, s) in found]
                ax.plot(mx, my, ".", color=colour, ms=3, alpha=0.35)
            ax.errorbar(x, [p[1] for p in pts], yerr=[p[3] for p in pts], fmt="o-",
                        color=colour, capsize=3, ms=4, label=SCHEME_LABEL[scheme])
        ax.set_xscale("log", base=2)
        ax.set_xticks(DT_SAFETY, [f"{d:g}" for d in DT_SAFETY])
        ax.minorticks_off()
        ax.set_xlabel("time.dt_safety")
        ax.set_title(f"{exp}: {title}", fontsize=9)
        ax.tick_params(labelsize=8)
    for ax in axes:
        if ax.get_lines():
            ax.legend(fontsize=7)
            break
    n = len(seeds) if seeds else 5
    fig.suptitle(f"end of run: mean of {n} seeds ± standard error (dots: the seeds)",
                 fontsize=9)
    fig.savefig(path, dpi=90)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("/tmp/fc"))
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--experiments", nargs="+", default=list(EXPERIMENTS),
                   choices=list(EXPERIMENTS))
    p.add_argument("--schemes", nargs="+", default=list(SCHEMES), choices=list(SCHEMES))
    p.add_argument("--dt-safety", nargs="+", type=float, default=list(DT_SAFETY))
    p.add_argument("--seeds", type=int, default=5, help="seeds 1..N")
    p.add_argument("--run-seeds", nargs="+", type=int, default=None,
                   help="run only these of the seeds (the table still takes 1..N)")
    p.add_argument("--rerun", action="store_true", help="rerun members already done")
    p.add_argument("--table-only", action="store_true", help="only read back and print")
    p.add_argument("--figure", type=Path, default=None)
    p.add_argument("--member", nargs=4, metavar=("EXPERIMENT", "SCHEME", "DT_SAFETY", "SEED"),
                   help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.member:
        exp, scheme, dts, seed = args.member
        run_member(exp, scheme, float(dts), int(seed), args.out)
        return 0
    seeds = list(range(1, args.seeds + 1))
    if not args.table_only:
        done = load(args.out)
        todo = [(e, s, d, k) for e in args.experiments for d in args.dt_safety
                for s in args.schemes for k in (args.run_seeds or seeds)
                if args.rerun or (e, s, d, k) not in done]
        t0 = time.perf_counter()
        run_all(todo, args.out, args.jobs)
        print(f"{len(todo)} members in {time.perf_counter() - t0:.0f} s wall "
              f"({args.jobs} at a time)")
    lines, ens = tables(load(args.out), seeds)
    print("\n".join(lines))
    print("\n".join(agreement(ens)))
    print("\n".join(paired(load(args.out), seeds)))
    if args.figure is not None:
        figure(ens, args.figure, load(args.out), seeds)
        print(f"wrote {args.figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
