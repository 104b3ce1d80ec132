"""MPI scaling of full time steps of Simulation over P ranks (strong and weak).

Run under MPI (works on one rank too):

    mpirun -n P .venv/bin/python -m mpi4py benchmarks/scaling.py [--sizes 16000 64000]
        [--weak N ...] [--steps 20] [--warmup 3] [--dt 1e-4] [--skin 100]
        [--baseline FLOE_STEPS_PER_S]

For each field size (strong scaling: --sizes, total floes; weak scaling: --weak N,
N floes per rank, so N * P floes) every rank builds the same packed Voronoi field
as benchmarks/step.py does (10 km^2 mean floe area, basin of side sqrt(n * 10e6)
m, walls on all four sides, centroids nudged by N(0, 0.01 sqrt(10e6)) m, angles by
N(0, 0.01) (less for sliver cells and their neighbours: fields.nudge_scale),
velocities u, v ~ N(0, 0.05) m/s, ridging preset, uniform 5 m/s wind toward -y,
fixed time step --dt so the work per step is steady). The field is
split with pdem.parallel.setup.decompose (parallel.halo_skin = --skin m), a few
warm-up steps compile the Numba kernels, then --steps steps are timed between
two comm.Barrier() calls with time.perf_counter.

Reported on rank 0:

  floe-steps/s   total floes * steps / wall time of the timed steps
  us/step        wall time per step
  comm us/step   time inside FloeExchange.view (the ghost exchange and the
                 incremental local view) + FloeExchange.migrate + the
                 Simulation's allreduce calls (the exchange instance's methods and
                 the Simulation's communicator are wrapped by timers during the
                 timed steps), max over ranks; it includes the time a rank waits
                 for slower neighbours (load imbalance), not just transfers
  comm share     comm us/step / us/step
  owned          owned floes per rank after the timed steps, min/max
  ghosts         ghosts per rank (last timed step), min/max

Parallel efficiency: efficiency(P) = (floe-steps/s at P) / (P * floe-steps/s at 1)
for the same field size (strong) or the same floes per rank (weak). A P-rank run
does not know the 1-rank figure; pass it with --baseline to have it printed.
"""

import argparse
import time

import numpy as np
from fields import MEAN_AREA, packed_floes
from mpi4py import MPI

from pdem import config, walls
from pdem.forcing import UniformFlow
from pdem.parallel.setup import decompose
from pdem.simulation import Simulation

# ------------------------------------------------------------------- set-up


def make_simulation(n: int, dt: float, skin: float, comm, sets: tuple[str, ...] = ()
                    ) -> Simulation:
    """The ridging preset with a fixed step, walls on all four sides, wind toward -y,
    the field split over the ranks of comm; sets: further KEY=VALUE overrides."""
    side = float(np.sqrt(n * MEAN_AREA))
    cfg = config.apply_overrides(config.preset("ridging"), [
        f"time.dt={dt!r}", f"domain.size=[{side!r}, {side!r}]",
        f"parallel.halo_skin={skin!r}", *sets])
    owned, exchange = decompose(packed_floes(n), cfg, comm)
    return Simulation(owned, cfg, walls=walls.box((0.0, 0.0, side, side)),
                      wind=UniformFlow(0.0, -5.0), exchange=exchange)


# ------------------------------------------------------------------ timers


class Timer:
    """Accumulated seconds and calls of the wrapped callables."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self.calls = 0
        self.last = None  # the last call's result

    def wrap(self, fn):
        clock = time.perf_counter

        def timed(*args, **kw):
            t0 = clock()
            result = fn(*args, **kw)
            self.seconds += clock() - t0
            self.calls += 1
            self.last = result
            return result

        return timed


class TimedComm:
    """A stand-in for the Simulation's communicator whose allreduce is timed; every
    other attribute is the communicator's own."""

    def __init__(self, comm, timer: Timer) -> None:
        self._comm = comm
        self.allreduce = timer.wrap(comm.allreduce)

    def __getattr__(self, name):
        return getattr(self._comm, name)


class StepTimers:
    """Timers on the exchange's view / migrate and the Simulation's allreduce
    calls, installed on the instances (nothing in pdem is changed)."""

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim
        self.view, self.migrate, self.allreduce = Timer(), Timer(), Timer()

    def __enter__(self):
        ex, sim = self.sim.exchange, self.sim
        ex.view = self.view.wrap(type(ex).view.__get__(ex))
        ex.migrate = self.migrate.wrap(type(ex).migrate.__get__(ex))
        self._comm = sim.comm
        sim.comm = TimedComm(sim.comm, self.allreduce)
        return self

    def __exit__(self, *exc) -> None:
        ex = self.sim.exchange
        for name in ("view", "migrate"):
            vars(ex).pop(name, None)
        self.sim.comm = self._comm

    @property
    def comm_seconds(self) -> float:
        return self.view.seconds + self.migrate.seconds + self.allreduce.seconds


# --------------------------------------------------------------- benchmark


def bench(n: int, steps: int, warmup: int, dt: float, skin: float, comm,
          sets: tuple[str, ...] = ()) -> dict:
    """Build, warm up and time one field; the figures gathered on every rank."""
    t0 = time.perf_counter()
    sim = make_simulation(n, dt, skin, comm, sets)
    setup = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    for _ in range(warmup):
        sim.step()

    with StepTimers(sim) as timers:
        comm.Barrier()
        t0 = time.perf_counter()
        for _ in range(steps):
            sim.step()
        comm.Barrier()
        wall = time.perf_counter() - t0
    wall = comm.allreduce(wall, op=MPI.MAX)

    last = timers.view.last  # (local view, owned mask) of the last step
    n_ghost = 0 if last is None else int(len(last[1]) - last[1].sum())
    mine = (sim.floes.n, n_ghost, timers.comm_seconds,
            timers.view.seconds, timers.migrate.seconds, timers.allreduce.seconds,
            timers.allreduce.calls, sim.contact_stats.n_contacts)
    rows = comm.allgather(mine)
    owned, nghost, comm_s, gh_s, mig_s, red_s, red_calls, contacts = map(
        np.asarray, zip(*rows, strict=True))
    if int(owned.sum()) != n:
        raise RuntimeError(f"owned floes sum to {int(owned.sum())}, not {n}")
    sim.exchange.close()
    return {
        "n": n, "ranks": comm.Get_size(), "steps": steps, "setup": setup, "wall": wall,
        "rate": n * steps / wall, "step": wall / steps,
        "comm": comm_s.max() / steps, "view_t": gh_s.max() / steps,
        "migrate_t": mig_s.max() / steps, "allreduce_t": red_s.max() / steps,
        "allreduce_calls": red_calls.max() / steps,
        "owned": (int(owned.min()), int(owned.max())),
        "ghosts": (int(nghost.min()), int(nghost.max())),
        "contacts": int(contacts.sum()),
        "dims": tuple(sim.exchange.decomposition.dims),
    }


# ------------------------------------------------------------------ report


def report(r: dict) -> None:
    us = 1e6
    dims = f", grid {r['dims'][0]} x {r['dims'][1]}"
    print(f"\n== {r['n']} floes on {r['ranks']} rank(s){dims}: set-up {r['setup']:.1f} s, "
          f"{r['steps']} timed steps in {r['wall']:.2f} s, {r['contacts']} contacts")
    print(f"   {r['rate']:.3g} floe-steps/s, {us * r['step']:.0f} us/step; communication "
          f"{us * r['comm']:.0f} us/step ({100 * r['comm'] / r['step']:.1f} %) = view "
          f"{us * r['view_t']:.0f} + migrate {us * r['migrate_t']:.0f} + allreduce "
          f"{us * r['allreduce_t']:.0f} ({r['allreduce_calls']:.0f} calls/step) "
          f"(each max over ranks)")
    print(f"   owned floes per rank {r['owned'][0]}..{r['owned'][1]} "
          f"(imbalance max/mean {r['owned'][1] * r['ranks'] / r['n']:.3f}), "
          f"ghosts per rank {r['ghosts'][0]}..{r['ghosts'][1]}")


def summary(rows: list[dict], baseline: float | None) -> None:
    head = (f"{'floes':>7} {'ranks':>5} {'steps':>5} {'floe-steps/s':>12} {'us/step':>10} "
            f"{'comm us':>9} {'comm %':>6} {'owned min':>9} {'owned max':>9} "
            f"{'ghost min':>9} {'ghost max':>9}")
    if baseline:
        head += f" {'efficiency':>10}"
    print("\n" + head)
    for r in rows:
        line = (f"{r['n']:>7} {r['ranks']:>5} {r['steps']:>5} {r['rate']:>12.3g} "
                f"{1e6 * r['step']:>10.0f} {1e6 * r['comm']:>9.0f} "
                f"{100 * r['comm'] / r['step']:>5.1f}% {r['owned'][0]:>9} {r['owned'][1]:>9} "
                f"{r['ghosts'][0]:>9} {r['ghosts'][1]:>9}")
        if baseline:
            line += f" {r['rate'] / (r['ranks'] * baseline):>10.3f}"
        print(line)
    print("\nefficiency(P) = (floe-steps/s at P) / (P * floe-steps/s at 1), same floe count "
          "(strong) or same floes per rank (weak); run on 1 rank for the baseline and pass "
          "it with --baseline FLOE_STEPS_PER_S")


def main() -> None:
    comm = MPI.COMM_WORLD
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[16000, 64000],
                    help="total floe counts, strong scaling (default 16000 64000)")
    ap.add_argument("--weak", type=int, nargs="+", default=None, metavar="N",
                    help="floes per rank, weak scaling (N * P floes); replaces --sizes")
    ap.add_argument("--steps", type=int, default=20, help="timed steps (default 20)")
    ap.add_argument("--warmup", type=int, default=3, help="warm-up steps (default 3)")
    ap.add_argument("--dt", type=float, default=1e-4, help="fixed time step, s (default 1e-4)")
    ap.add_argument("--skin", type=float, default=100.0,
                    help="parallel.halo_skin, m (default 100)")
    ap.add_argument("--baseline", type=float, default=None, metavar="FLOE_STEPS_PER_S",
                    help="1-rank floe-steps/s of the same field, to print the efficiency")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a parameter of the field, e.g. --set contact.verlet_skin=0 "
                         "(repeatable)")
    args = ap.parse_args()
    if args.steps < 1 or args.warmup < 1 or not args.dt > 0:
        ap.error("--steps and --warmup must be >= 1 and --dt > 0")

    p = comm.Get_size()
    sizes = [w * p for w in args.weak] if args.weak else args.sizes
    rank0 = comm.Get_rank() == 0
    if rank0:
        kind = (f"weak scaling, {' '.join(map(str, args.weak))} floes per rank" if args.weak
                else "strong scaling")
        lib = " ".join(MPI.Get_library_version().split()[:3]).rstrip(",")
        print(f"{p} rank(s), {MPI.Get_processor_name()}, {lib}"
              f"; {kind}; {args.warmup} warm-up + {args.steps} timed steps, dt {args.dt:g} s, "
              f"halo skin {args.skin:g} m" + "".join(f"; {kv}" for kv in args.set), flush=True)
    rows = []
    for n in sizes:
        rows.append(bench(n, args.steps, args.warmup, args.dt, args.skin, comm, tuple(args.set)))
        if rank0:
            report(rows[-1])
    if rank0:
        summary(rows, args.baseline)


if __name__ == "__main__":
    main()
