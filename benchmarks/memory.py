"""Peak memory of a run's set-up and first steps, the calibration of pdem.memory.

    .venv/bin/python benchmarks/memory.py [--sizes 2000 16000 65536 262144]
        [--presets shear ridging] [--steps 2] [--warm] [--mpi 2 --mpi-sizes 65536]

Each measurement is a fresh subprocess that does what pdem.experiments.run does
before its time loop: import pdem, numpy, numba, mpi4py and h5py, build the
preset's field with `domain.n_floes = n` (pdem.cases.initial_floes; the basin
stays the preset's 100 km square, so floes get smaller as n grows), freeze the
bonds where the preset has them (pdem.bonds.freeze; shear), decompose it when
there are several ranks (pdem.parallel.setup.decompose), build the Simulation
(walls, wind, current) and take --steps steps. It reports from
/proc/self/status, in MiB:

  base      VmRSS after the imports (the interpreter and the libraries)
  setup     VmHWM after the field and the bonds are built (every rank builds the
            whole field today)
  peak      VmHWM after the steps = ru_maxrss, the run's peak so far
  rss       VmRSS after the steps
  live      VmRSS after the steps and malloc_trim(0) (the freed heap handed back
            to the kernel: what the run really keeps)

Every child gets an empty NUMBA_CACHE_DIR (the kernels are compiled in it, as on
a fresh install: the compiler's memory is part of the peak) unless --warm is
given. Then the script fits lines a + b * n (least squares over all sizes of a
preset) to the set-up, the peak and the live memory, the figures behind the
coefficients of pdem.memory, and prints pdem.memory.estimate next to the peaks.
With --mpi P the --mpi-sizes are run again under `mpirun -n P` (one node) and
the largest per-rank peak is printed next to pdem.memory.estimate for P ranks.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MIB = 2.0**20


def status() -> dict[str, int]:
    """VmRSS and VmHWM of this process (bytes)."""
    out = {}
    with open("/proc/self/status") as f:
        for line in f:
            key, _, val = line.partition(":")
            if key in ("VmRSS", "VmHWM"):
                out[key] = int(val.split()[0]) * 1024
    return out


def child(preset: str, n: int, steps: int) -> None:
    """One measurement (in this process); prints one JSON line on rank 0."""
    import resource

    import h5py  # noqa: F401  (the output layer's import cost is part of the base)
    import numba  # noqa: F401
    from mpi4py import MPI

    from pdem import cases
    from pdem.bonds import freeze
    from pdem.config import apply_overrides
    from pdem.config import preset as get_preset
    from pdem.forcing import flow_from_config
    from pdem.output import OutputFile  # noqa: F401
    from pdem.simulation import Simulation

    comm = MPI.COMM_WORLD
    base = status()["VmRSS"]
    cfg = apply_overrides(get_preset(preset), [f"domain.n_floes={n}"])
    floes = cases.initial_floes(cfg)
    b = cfg.bond
    bonds = (freeze(floes, b.freeze_tolerance, b.weibull_modulus, cfg.domain.seed)
             if b.enabled else None)
    setup = status()["VmHWM"]
    exchange = None
    if comm.Get_size() > 1:
        from pdem.parallel.setup import decompose

        floes, exchange = decompose(floes, cfg, comm)
    sim = Simulation(floes, cfg, walls=cases.basin_walls(cfg),
                     wind=flow_from_config(cfg.wind, cfg.domain.size, cfg.geo, "wind"),
                     current=flow_from_config(cfg.current, cfg.domain.size, cfg.geo, "current"),
                     comm=comm if comm.Get_size() > 1 else None, exchange=exchange, bonds=bonds)
    for _ in range(steps):
        sim.step()
    st = status()
    live = st["VmRSS"]
    try:  # hand the freed heap back to the kernel: what the run really keeps
        import ctypes

        ctypes.CDLL("libc.so.6").malloc_trim(0)
        live = status()["VmRSS"]
    except (OSError, AttributeError):
        pass
    row = {"preset": preset, "n": n, "ranks": comm.Get_size(), "owned": sim.floes.n,
           "base": base, "setup": setup, "peak": st["VmHWM"], "rss": st["VmRSS"], "live": live,
           "maxrss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
           "n_bonds": 0 if bonds is None else bonds.n}
    rows = comm.gather(row, root=0)
    if comm.Get_rank() == 0:
        print(json.dumps(rows), flush=True)


def measure(preset: str, n: int, steps: int, warm: bool, ranks: int = 1) -> list[dict]:
    """Run child() in a fresh process (under mpirun for ranks > 1); its rows."""
    cmd = [sys.executable, "-m", "mpi4py", str(Path(__file__).resolve()),
           "--child", preset, str(n), str(steps)]
    if ranks > 1:
        cmd = ["mpirun", "--allow-run-as-root", "--oversubscribe", "-n", str(ranks), *cmd]
    env = dict(os.environ)
    with tempfile.TemporaryDirectory(prefix="pdem-numba-") as cache:
        if not warm:
            env["NUMBA_CACHE_DIR"] = cache
        p = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"{preset} n={n}: exit {p.returncode}\n{p.stderr[-3000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def fit(xs: list[float], ys: list[float]) -> tuple[float, float]:
    """Least-squares line y = a + b x."""
    import numpy as np

    b, a = np.polyfit(np.asarray(xs, float), np.asarray(ys, float), 1)
    return float(a), float(b)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[2000, 16000, 65536, 262144])
    ap.add_argument("--presets", nargs="+", default=["shear", "ridging"])
    ap.add_argument("--steps", type=int, default=2)
    ap.add_argument("--warm", action="store_true", help="keep the Numba cache (no compile)")
    ap.add_argument("--mpi", type=int, default=0, metavar="P")
    ap.add_argument("--mpi-sizes", type=int, nargs="+", default=[65536])
    ap.add_argument("--json", type=Path, help="also write the rows here")
    a = ap.parse_args(argv)

    rows = []
    print(f"{'preset':8} {'floes':>8} {'bonds':>8} {'base MiB':>9} {'setup MiB':>10} "
          f"{'peak MiB':>9} {'rss MiB':>8} {'live MiB':>9}", flush=True)
    for preset in a.presets:
        for n in a.sizes:
            r = measure(preset, n, a.steps, a.warm)[0]
            rows.append(r)
            print(f"{preset:8} {n:8d} {r['n_bonds']:8d} {r['base'] / MIB:9.0f} "
                  f"{r['setup'] / MIB:10.0f} {r['peak'] / MIB:9.0f} {r['rss'] / MIB:8.0f} "
                  f"{r['live'] / MIB:9.0f}", flush=True)
    print()
    for preset in a.presets:
        sel = [r for r in rows if r["preset"] == preset]
        if len(sel) < 2:
            continue
        ns = [r["n"] for r in sel]
        c0, c1 = fit(ns, [r["peak"] for r in sel])
        s0, s1 = fit(ns, [r["setup"] for r in sel])
        d0, d1 = fit(ns, [r["live"] for r in sel])
        print(f"{preset}: set-up = {s0 / MIB:.0f} MiB + {s1:.0f} B/floe; "
              f"peak = {c0 / MIB:.0f} MiB + {c1:.0f} B/floe; "
              f"live = {d0 / MIB:.0f} MiB + {d1:.0f} B/floe; "
              f"base {min(r['base'] for r in sel) / MIB:.0f}-"
              f"{max(r['base'] for r in sel) / MIB:.0f} MiB")

    from pdem.config import apply_overrides
    from pdem.config import preset as get_preset
    from pdem.memory import estimate

    print("\npdem.memory.estimate (1 rank) / measured peak:")
    for r in rows:
        cfg = apply_overrides(get_preset(r["preset"]), [f"domain.n_floes={r['n']}"])
        e = estimate(cfg, 1, 1)
        print(f"  {r['preset']:8} {r['n']:8d}  {e['peak_per_rank'] / MIB:8.0f} MiB / "
              f"{r['peak'] / MIB:6.0f} MiB = {e['peak_per_rank'] / r['peak']:.2f}")
    if a.mpi > 1:
        print(f"\nunder mpirun -n {a.mpi} (one node): largest per-rank peak, estimate")
        for preset in a.presets:
            for n in a.mpi_sizes:
                try:
                    rs = measure(preset, n, a.steps, a.warm, ranks=a.mpi)
                except RuntimeError as exc:
                    print(f"  {preset:8} {n:8d}  failed: {str(exc).splitlines()[0]}")
                    continue
                rows.extend(rs)
                cfg = apply_overrides(get_preset(preset), [f"domain.n_floes={n}"])
                e = estimate(cfg, a.mpi, a.mpi)
                pk = max(r["peak"] for r in rs)
                print(f"  {preset:8} {n:8d}  peak/rank {pk / MIB:6.0f} MiB "
                      f"(estimate {e['peak_per_rank'] / MIB:.0f}), "
                      f"{max(r['live'] for r in rs) / MIB:.0f} MiB live (steady estimate "
                      f"{e['steady_per_rank'] / MIB:.0f}), owned {[r['owned'] for r in rs]}")
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "--child":
        child(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]))
    else:
        main()
