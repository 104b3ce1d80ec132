"""Speed of full time steps of Simulation on one rank (one core), split by stage.

For a packed 1,000- and 16,000-floe Voronoi field (10 km^2 mean floe area, so a
basin of side sqrt(n * 10e6) m, walls on all four sides) under the ridging
preset with a uniform 5 m/s wind toward the bottom wall, this times `--steps`
steps of `Simulation.step` `--repeat` times (fixed time step `--dt`, so the
work per step is steady) and prints the median floe-steps per second (compare
../shared/PEERS.md).

Floes are nudged and turned a little so that neighbours overlap, as in a
compressed pack (x, y += N(0, 0.01 sqrt(10e6)) m, theta += N(0, 0.01), less for
sliver cells and their neighbours: benchmarks/fields.py nudge_scale), and
given small random velocities (u, v ~ N(0, 0.05) m/s); a few warm-up steps
compile the Numba kernels before timing.

The split of a step comes from a second set of repeats (alternating with the
plain ones) in which every Numba kernel in the modules the pipeline looks its
kernels up in (pdem.mechanics, pdem.contact, pdem.pairs, pdem.simulation) is
replaced there by a timing wrapper (nothing in pdem is changed; the wrappers
are removed afterwards). Only the kernels a step calls are reported:

  broad phase      csr_to_world (world vertices), grid_extent + cell_list_pairs
                   (CellList), orient_pairs
  narrow phase     pair_geometry (GJK + clipping)
  contact forces   compact_contacts + carry_state (pair tables), contact_forces,
                   accumulate, summarize (ContactStats counts), wall_candidates +
                   wall_geometry (walls), approach_time_step (critical step)
  drag             add_drag
  integration      leapfrog
  other kernels    any kernel a step calls that is not named above (new ones)
  Python overhead  the step time minus the sum of the above: the interpreter,
                   ContactStats, table bookkeeping, flow sampling, numpy glue

A kernel's time includes Numba's dispatch (argument unboxing). The wrappers' own
cost, measured on an empty function, is subtracted from the kernel times and
from the step time; the plain (unwrapped) step time is printed next to the
corrected one to show that the correction is sound.

Memory per floe: the tracemalloc peak of the allocations made during a few
steps (numpy and Python heaps; Numba's own work arrays are not traced), plus
the bytes of the state arrays (FloeSet, the Simulation's force and flow
arrays, ContactMechanics buffers and cell list, the pair tables), divided by
the floe count. The process peak RSS is shown for reference.

    .venv/bin/python benchmarks/step.py [--sizes 1000 16000] [--steps 50] [--repeat 5]
                                        [--dt 1e-4]
"""

import argparse
import platform
import resource
import statistics
import time
import tracemalloc
from dataclasses import dataclass, field

import numpy as np
from fields import MEAN_AREA, packed_floes
from numba.core.dispatcher import Dispatcher

import pdem.contact
import pdem.mechanics
import pdem.pairs
import pdem.simulation
from pdem import config, walls
from pdem.forcing import UniformFlow
from pdem.kernels.pairtable import orient_pairs
from pdem.simulation import Simulation

WARMUP_STEPS = 3
MEMORY_STEPS = 5
AIM_RATE, AIM_RATE_SIZE = 1e6, 16000  # floe-steps/s/core at 16,000 floes
AIM_OVERHEAD, AIM_OVERHEAD_SIZE = 0.10, 1000  # fraction of a step at 1,000 floes

STAGES = ("broad phase", "narrow phase", "contact forces", "drag", "integration")
OTHER = "other kernels"  # kernels a step calls that STAGE_OF does not name
OVERHEAD = "Python overhead"

#: The modules in which the step pipeline looks up the Numba kernels it calls.
PIPELINE_MODULES = (pdem.mechanics, pdem.contact, pdem.pairs, pdem.simulation)

#: The stage of each kernel the pipeline calls, by name.
STAGE_OF = {
    "csr_to_world": "broad phase",
    "grid_extent": "broad phase",
    "cell_list_pairs": "broad phase",
    "orient_pairs": "broad phase",
    "pair_geometry": "narrow phase",
    "compact_contacts": "contact forces",
    "carry_state": "contact forces",
    "contact_forces": "contact forces",
    "accumulate": "contact forces",
    "summarize": "contact forces",
    "wall_candidates": "contact forces",
    "wall_geometry": "contact forces",
    "approach_time_step": "contact forces",
    "add_drag": "drag",
    "leapfrog": "integration",
}


# ------------------------------------------------------------------- set-up


def make_simulation(n: int, dt: float) -> Simulation:
    """The ridging preset with a fixed step, walls on all four sides, wind toward -y."""
    side = float(np.sqrt(n * MEAN_AREA))
    cfg = config.apply_overrides(config.preset("ridging"), [f"time.dt={dt!r}"])
    return Simulation(packed_floes(n), cfg, walls=walls.box((0.0, 0.0, side, side)),
                      wind=UniformFlow(0.0, -5.0))


def run_steps(sim: Simulation, steps: int) -> float:
    """Wall seconds of `steps` calls of sim.step()."""
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step()
    return time.perf_counter() - t0


# ------------------------------------------------------------------ timers


class KernelTimers:
    """Timing wrappers around every Numba kernel of the pipeline's modules, installed in
    those modules (so the step's own calls are timed); slots keyed "module.kernel"."""

    def __init__(self) -> None:
        self.targets = [(m, name, fn) for m in PIPELINE_MODULES for name, fn in vars(m).items()
                        if isinstance(fn, Dispatcher)]
        self.slots = {self.key(m, name): [0.0, 0] for m, name, _ in self.targets}  # s, calls
        self._installed = False

    @staticmethod
    def key(module, name: str) -> str:
        return f"{module.__name__.removeprefix('pdem.')}.{name}"

    @staticmethod
    def wrap(fn, slot):
        clock = time.perf_counter

        def timed(*args):
            t0 = clock()
            result = fn(*args)
            slot[0] += clock() - t0
            slot[1] += 1
            return result

        return timed

    def install(self) -> None:
        for module, name, fn in self.targets:
            setattr(module, name, self.wrap(fn, self.slots[self.key(module, name)]))
        self._installed = True

    def remove(self) -> None:
        if self._installed:
            for module, name, fn in self.targets:
                setattr(module, name, fn)
            self._installed = False

    def reset(self) -> None:
        for slot in self.slots.values():
            slot[0], slot[1] = 0.0, 0

    def __enter__(self):
        self.install()
        return self

    def __exit__(self, *exc) -> None:
        self.remove()


def wrapper_cost(calls: int = 200_000) -> tuple[float, float]:
    """(cost added to a step, cost added to the recorded kernel time) per wrapped call (s),
    measured on an empty function taking 14 arguments, as the kernels do."""

    def empty(*args):
        return None

    args = tuple(range(14))
    slot = [0.0, 0]
    timed = KernelTimers.wrap(empty, slot)
    best_direct = best_wrapped = best_inside = np.inf
    for _ in range(5):
        slot[0] = 0.0
        t0 = time.perf_counter()
        for _ in range(calls):
            empty(*args)
        t1 = time.perf_counter()
        for _ in range(calls):
            timed(*args)
        t2 = time.perf_counter()
        best_direct = min(best_direct, (t1 - t0) / calls)
        best_wrapped = min(best_wrapped, (t2 - t1) / calls)
        best_inside = min(best_inside, slot[0] / calls)
    return max(best_wrapped - best_direct, 0.0), max(best_inside - best_direct, 0.0)


# ------------------------------------------------------------------ memory


def _root(a: np.ndarray) -> np.ndarray:
    while isinstance(a.base, np.ndarray):
        a = a.base
    return a


def state_nbytes(sim: Simulation) -> dict[str, int]:
    """Bytes of the arrays that make up the step's state, by owner (views counted once)."""
    mech = sim.mechanics
    groups = {
        "floes": list(vars(sim.floes).values()),
        "simulation work arrays": list(vars(sim).values()),
        "mechanics buffers": [*mech.buf._a.values(), *vars(mech.cells).values(),
                              *vars(mech.cells.cells).values(), *vars(mech).values()],
        "pair tables": [*vars(mech.pairs).values(), *vars(mech.wall_pairs).values()],
    }
    seen: set[int] = set()
    out = {}
    for group, items in groups.items():
        total = 0
        for a in items:
            if isinstance(a, np.ndarray):
                r = _root(a)
                if id(r) not in seen:
                    seen.add(id(r))
                    total += r.nbytes
        out[group] = total
    return out


def transient_peak(sim: Simulation, steps: int) -> int:
    """Peak bytes allocated (and traced by tracemalloc) during `steps` steps."""
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        run_steps(sim, steps)
        return tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()


def peak_rss_bytes() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # KiB on Linux


# --------------------------------------------------------------- benchmark


@dataclass
class Trial:
    """One wrapped repeat, per step (s), with the wrappers' cost removed."""

    total: float
    raw: float  # as measured, wrappers' cost included
    kernels: dict[str, tuple[float, float]]  # "module.kernel" -> (s/step, calls/step)

    def stages(self) -> dict[str, float]:
        out = {s: 0.0 for s in (*STAGES, OTHER)}
        for key, (t, _) in self.kernels.items():
            out[stage_of(key)] += t
        out[OVERHEAD] = self.total - sum(out.values())
        return out


def stage_of(key: str) -> str:
    return STAGE_OF.get(key.rpartition(".")[2], OTHER)


@dataclass
class Result:
    n: int
    pairs: int
    contacts: int
    wall_contacts: int
    dt_critical: float
    steps: int
    plain: list[float]  # s per step of each plain repeat
    trials: list[Trial]
    sorted_pairs: bool
    state: dict[str, int] = field(default_factory=dict)
    transient: int = 0
    rss: int = 0

    @property
    def step_time(self) -> float:
        return statistics.median(self.plain)

    @property
    def rate(self) -> float:
        return self.n / self.step_time

    @property
    def wrapped(self) -> float:
        return statistics.median(t.total for t in self.trials)

    @property
    def wrapped_raw(self) -> float:
        return statistics.median(t.raw for t in self.trials)

    def kernels(self) -> dict[str, tuple[float, float]]:
        """Median s per step and calls per step of each kernel a step called (wrapped
        repeats), in pipeline order."""
        called = {k for t in self.trials for k in t.kernels}
        rank = {name: i for i, name in enumerate(STAGE_OF)}
        keys = sorted(called, key=lambda k: (rank.get(k.rpartition(".")[2], len(rank)), k))
        return {k: (statistics.median(t.kernels.get(k, (0.0, 0.0))[0] for t in self.trials),
                    statistics.median(t.kernels.get(k, (0.0, 0.0))[1] for t in self.trials))
                for k in keys}

    def stage_times(self) -> dict[str, float]:
        """Median s per step of each stage and of the Python overhead (wrapped repeats)."""
        per = [t.stages() for t in self.trials]
        return {k: statistics.median(p[k] for p in per) for k in per[0]}

    def shares(self) -> dict[str, float]:
        st = self.stage_times()
        total = sum(st.values())
        return {k: v / total for k, v in st.items()}


def bench(n: int, steps: int, repeat: int, dt: float, cost: tuple[float, float]) -> Result:
    sim = make_simulation(n, dt)
    run_steps(sim, WARMUP_STEPS)

    # Plain and wrapped repeats alternate, so that both see the same drift of the state
    # and of the machine's load.
    per_call_step, per_call_kernel = cost
    timers = KernelTimers()
    plain, trials = [], []
    for _ in range(repeat):
        plain.append(run_steps(sim, steps) / steps)
        timers.reset()
        with timers:
            raw = run_steps(sim, steps)
        calls = sum(c for _, c in timers.slots.values())
        kernels = {k: ((t - c * per_call_kernel) / steps, c / steps)
                   for k, (t, c) in timers.slots.items() if c}
        trials.append(Trial((raw - calls * per_call_step) / steps, raw / steps, kernels))

    st = sim.contact_stats
    f = sim.floes
    pi, pj = sim.mechanics.cells.pairs(f.x, f.y, f.radius, f.gid)
    res = Result(
        n=n, pairs=len(pi), contacts=st.n_contacts, wall_contacts=st.n_wall_contacts,
        dt_critical=st.dt_critical, steps=steps, plain=plain, trials=trials,
        sorted_pairs=bool(orient_pairs(f.gid, pi.copy(), pj.copy(), len(pi))),
    )
    res.state = state_nbytes(sim)
    res.transient = transient_peak(sim, MEMORY_STEPS)
    res.rss = peak_rss_bytes()
    return res


# ------------------------------------------------------------------ report


def report(r: Result, repeat: int, dt: float) -> None:
    us = 1e6
    print(f"\n== {r.n} floes: {r.pairs} candidate pairs, {r.contacts} floe-floe + "
          f"{r.wall_contacts} wall contacts, dt {dt:g} s (critical step {r.dt_critical:.3g} s)")
    if dt > r.dt_critical:
        print(f"   warning: dt exceeds the contacts' critical step {r.dt_critical:.3g} s")
    print(f"   {r.steps} steps x {repeat} repeats: median {us * r.step_time:.1f} us/step "
          f"(best {us * min(r.plain):.1f}), {r.rate:.3g} floe-steps/s")

    print(f"   {'stage':<16} {'us/step':>10} {'share':>7}")
    shares = r.shares()
    for name, t in r.stage_times().items():
        if name == OTHER and t == 0.0:
            continue
        print(f"   {name:<16} {us * t:>10.1f} {100 * shares[name]:>6.1f}%")
    print(f"   {'step (wrapped)':<16} {us * r.wrapped:>10.1f}   (as measured "
          f"{us * r.wrapped_raw:.1f}; plain median {us * r.step_time:.1f})")

    print(f"   {'kernel':<30} {'stage':<15} {'calls/step':>10} {'us/step':>10} "
          f"{'ns/floe':>8}")
    for key, (t, c) in r.kernels().items():
        print(f"   {key:<30} {stage_of(key):<15} {c:>10.2f} {us * t:>10.1f} "
              f"{1e9 * t / r.n:>8.1f}")
    if not r.sorted_pairs:
        print("   note: the broad phase's pairs are not in gid order, so each step also "
              "lexsorts them (Python overhead)")

    state = sum(r.state.values())
    parts = ", ".join(f"{k} {v / r.n:.0f}" for k, v in r.state.items())
    print(f"   memory per floe: {(state + r.transient) / r.n:.0f} B = state arrays "
          f"{state / r.n:.0f} B ({parts}) + transient peak {r.transient / r.n:.0f} B "
          f"(tracemalloc over {MEMORY_STEPS} steps)")
    print(f"   process peak RSS so far: {r.rss / 2**20:.1f} MiB")


def summary(rows: list[Result]) -> None:
    labels = {"broad phase": "broad", "narrow phase": "narrow", "contact forces": "forces",
              "drag": "drag", "integration": "integrate", OTHER: "other", OVERHEAD: "Python"}
    if not any(r.stage_times()[OTHER] for r in rows):
        del labels[OTHER]
    print(f"\n{'floes':>7} {'contacts':>9} {'steps':>6} {'floe-steps/s':>13} {'us/step':>10} "
          + " ".join(f"{s:>10}" for s in labels.values()) + f" {'B/floe':>7}")
    for r in rows:
        mem = (sum(r.state.values()) + r.transient) / r.n
        shares = r.shares()
        print(f"{r.n:>7} {r.contacts:>9} {r.steps:>6} {r.rate:>13.3g} "
              f"{1e6 * r.step_time:>10.1f} "
              + " ".join(f"{100 * shares[s]:>9.1f}%" for s in labels)
              + f" {mem:>7.0f}")

    by_n = {r.n: r for r in rows}
    print("\naim: >= 1e6 floe-steps/s/core at 16,000 floes; "
          "Python overhead < 10 % of a step at 1,000 floes")
    r = by_n.get(AIM_RATE_SIZE)
    if r is None:
        print(f"  floe-steps/s at {AIM_RATE_SIZE} floes: not run")
    else:
        ok = "met" if r.rate >= AIM_RATE else f"not met ({AIM_RATE / r.rate:.1f}x short)"
        print(f"  floe-steps/s at {AIM_RATE_SIZE} floes: {r.rate:.3g} vs aim {AIM_RATE:.0e}: {ok}")
    r = by_n.get(AIM_OVERHEAD_SIZE)
    if r is None:
        print(f"  Python overhead at {AIM_OVERHEAD_SIZE} floes: not run")
    else:
        share = r.shares()[OVERHEAD]
        ok = "met" if share < AIM_OVERHEAD else "not met"
        print(f"  Python overhead at {AIM_OVERHEAD_SIZE} floes: {100 * share:.1f} % "
              f"vs aim < {100 * AIM_OVERHEAD:.0f} %: {ok}")


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return f"{platform.machine()} {platform.processor()}".strip()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 16000],
                    help="floe counts (default 1000 16000)")
    ap.add_argument("--steps", type=int, default=50, help="steps per timed repeat (default 50)")
    ap.add_argument("--repeat", type=int, default=5, help="timed repeats (default 5)")
    ap.add_argument("--dt", type=float, default=1e-4, help="fixed time step, s (default 1e-4)")
    args = ap.parse_args()
    if args.steps < 1 or args.repeat < 1 or not args.dt > 0:
        ap.error("--steps and --repeat must be >= 1 and --dt > 0")

    cost = wrapper_cost()
    print(f"machine: {cpu_name()}, one rank (one core); "
          f"median of {args.repeat} x {args.steps} steps after {WARMUP_STEPS} warm-up steps")
    print(f"timing wrapper: {1e9 * cost[0]:.0f} ns per call added to a step, "
          f"{1e9 * cost[1]:.0f} ns to the kernel's time (both subtracted)")
    rows = []
    for n in args.sizes:
        rows.append(bench(n, args.steps, args.repeat, args.dt, cost))
        report(rows[-1], args.repeat, args.dt)
    summary(rows)


if __name__ == "__main__":
    main()
