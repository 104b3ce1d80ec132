"""Set-up time, step rate and memory of a large packed field (a million floes and more).

    mpirun -n P .venv/bin/python -m mpi4py benchmarks/million.py [--sizes 1048576]
        [--steps 3] [--dt 1e-4] [--skin 100] [--whole]

The field and the Simulation are those of benchmarks/scaling.py (ridging preset,
walls, wind toward -y; the packed Voronoi field of benchmarks/fields.py). On one
rank the whole field is built; on several each rank builds only its part
(as benchmarks/fields.packed_part: the Voronoi cells of its x slab and a ring, bit for
bit the whole field's, tests/test_field_parts.py), then
pdem.parallel.setup.decompose_parts cuts the basin from all centroids and hands the
floes to their owners; with --whole every rank builds the whole field and
pdem.parallel.setup.decompose keeps its part (as before). Printed on rank 0, max
over ranks: the set-up split into Voronoi generation (pdem.geometry.voronoi_field;
with parts also FloeSet.from_field), FloeSet.from_field + the nudges, decompose and
the Simulation's construction, the first step (Numba compilation included unless
the cache is warm), in wall seconds and in the CPU seconds of the process (which
a machine shared with other work does not inflate); then the steps/s of --steps
timed steps; and per rank, from /proc/self/status: VmHWM (peak RSS) after the
set-up and after the steps, VmRSS after malloc_trim(0), and the bytes per owned
floe of the step's state arrays (benchmarks/step.py state_nbytes: floes, mechanics
buffers, pair tables).
"""

import argparse
import ctypes
import gc
import time

import numpy as np
from fields import MEAN_AREA, nudge, nudge_scale
from memory import status
from mpi4py import MPI
from step import state_nbytes

from pdem import config, walls
from pdem.floes import FloeSet
from pdem.forcing import UniformFlow
from pdem.geometry import voronoi_field
from pdem.parallel.field_parts import voronoi_part
from pdem.parallel.setup import decompose, decompose_parts
from pdem.simulation import Simulation

MIB = 2.0**20


def bench(n: int, steps: int, dt: float, skin: float, comm, whole: bool = False) -> dict:
    """Build, step once, time `steps` steps; this rank's figures."""
    side = float(np.sqrt(n * MEAN_AREA))
    cfg = config.apply_overrides(config.preset("ridging"), [
        f"time.dt={dt!r}", f"domain.size=[{side!r}, {side!r}]", f"parallel.halo_skin={skin!r}"])
    clock = time.perf_counter
    size, rank = comm.Get_size(), comm.Get_rank()
    cpu: dict[str, float] = {}

    def mark(name: str) -> None:  # wall and this process's CPU seconds at a phase's end
        t[name] = clock()
        cpu[name] = time.process_time()

    t: dict[str, float] = {}
    mark("start")
    exchange = None
    if size > 1 and not whole:
        floes, field, mine = voronoi_part(rank, size, (side, side), n, seed=1)
        mark("voronoi")
        scale = nudge_scale(field, floes)[mine]
        del field
        floes = nudge(floes.take(mine), scale, n_total=n)
        mark("floes")
        floes, exchange = decompose_parts(floes, cfg, comm, n)
    else:
        field = voronoi_field(domain=(side, side), n_floes=n, seed=1)
        mark("voronoi")
        floes = FloeSet.from_field(field)
        nudge(floes, nudge_scale(field, floes))
        del field
        mark("floes")
        if size > 1:
            floes, exchange = decompose(floes, cfg, comm)
    gc.collect()
    mark("decompose")
    sim = Simulation(floes, cfg, walls=walls.box((0.0, 0.0, side, side)),
                     wind=UniformFlow(0.0, -5.0), exchange=exchange,
                     comm=comm if comm.Get_size() > 1 else None)
    mark("simulation")
    setup_hwm = status()["VmHWM"]
    sim.step()
    mark("first step")
    comm.Barrier()
    t0 = clock()
    for _ in range(steps):
        sim.step()
    comm.Barrier()
    wall = clock() - t0
    st = status()
    ctypes.CDLL("libc.so.6").malloc_trim(0)
    live = status()["VmRSS"]
    state = state_nbytes(sim)
    keys = list(t)
    out = {k: t[b] - t[a] for a, b, k in zip(keys, keys[1:], keys[1:], strict=False)}
    out["cpu"] = {k: cpu[b] - cpu[a] for a, b, k in zip(keys, keys[1:], keys[1:], strict=False)}
    out.update(wall=wall, setup_hwm=setup_hwm, hwm=st["VmHWM"], live=live,
               owned=sim.floes.n, state=sum(state.values()), parts=state,
               contacts=sim.contact_stats.n_contacts)
    if exchange is not None:
        exchange.close()
    return out


def main() -> None:
    comm = MPI.COMM_WORLD
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1048576])
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--dt", type=float, default=1e-4)
    ap.add_argument("--skin", type=float, default=100.0)
    ap.add_argument("--whole", action="store_true",
                    help="every rank builds the whole field (the set-up before parts)")
    a = ap.parse_args()
    for n in a.sizes:
        rows = comm.gather(bench(n, a.steps, a.dt, a.skin, comm, a.whole), root=0)
        if comm.Get_rank() != 0:
            continue
        mx = {k: max(r[k] for r in rows) for k in
              ("voronoi", "floes", "decompose", "simulation", "first step", "wall")}
        setup = sum(mx[k] for k in ("voronoi", "floes", "decompose", "simulation", "first step"))
        contacts = sum(r["contacts"] for r in rows)
        cpu = {k: max(r["cpu"][k] for r in rows) for k in rows[0]["cpu"]}
        print(f"== {n} floes on {len(rows)} rank(s): set-up {setup:.1f} s = Voronoi "
              f"{mx['voronoi']:.1f} + FloeSet {mx['floes']:.1f} + decompose "
              f"{mx['decompose']:.1f} + Simulation {mx['simulation']:.1f} + first step "
              f"{mx['first step']:.1f}; {a.steps} steps in {mx['wall']:.2f} s = "
              f"{a.steps / mx['wall']:.3g} steps/s, {n * a.steps / mx['wall']:.3g} floe-steps/s;"
              f" {contacts / n:.3f} contacts/floe", flush=True)
        print("   CPU s (per phase the most of any rank; load does not inflate it): set-up "
              f"{sum(cpu.values()):.1f} = Voronoi {cpu['voronoi']:.1f} + FloeSet "
              f"{cpu['floes']:.1f} + decompose {cpu['decompose']:.1f} + Simulation "
              f"{cpu['simulation']:.1f} + first step {cpu['first step']:.1f}", flush=True)
        for i, r in enumerate(rows):
            parts = ", ".join(f"{k} {v / r['owned']:.0f}" for k, v in r["parts"].items())
            print(f"   rank {i}: {r['owned']} owned; VmHWM set-up {r['setup_hwm'] / MIB:.0f} MiB,"
                  f" after steps {r['hwm'] / MIB:.0f} MiB, live {r['live'] / MIB:.0f} MiB; "
                  f"state {r['state'] / r['owned']:.0f} B/owned floe ({parts})", flush=True)


if __name__ == "__main__":
    main()
