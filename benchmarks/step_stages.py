"""Where a preset's time step goes, per rank: wall time per step of each stage.

Runs a preset (default the main job's, shear) to --t-end s of model time on the
ranks of the launch, after an untimed short run that compiles the kernels, with
timers around the stages of Simulation.step (nothing in pdem is changed; the
wrappers are methods set on the classes for this process only), and prints per
rank the mean wall time per step (ms) of:

  step      the whole Simulation.step
  bonds     BondMechanics.forces (bond stresses, fracture, forces, their sums)
  contacts  ContactMechanics.forces (broad and narrow phase, forces, approach bound)
  view      FloeExchange.view (ghost selection, exchange, local view)
  migrate   FloeExchange.migrate (only on the steps where a floe changes owner)
  exchange  FloeExchange._exchange (the messages of view and migrate, waits included)
  check     Simulation._check (the step's one reduction: waits for the slowest rank)

and the rest of the step (drag, integration, owners, glue). The waits in check and
exchange are what the other rank's longer step costs this one.

    mpirun -n 2 .venv/bin/python -m mpi4py benchmarks/step_stages.py [--t-end 2000]
        [--preset shear] [--set KEY=VALUE ...]
"""

import argparse
import time
from collections import defaultdict

from mpi4py import MPI

from pdem import bonds, config, experiments, mechanics, simulation
from pdem.parallel import exchange

STAGES = (
    ("step", simulation.Simulation, "step"),
    ("bonds", bonds.BondMechanics, "forces"),
    ("contacts", mechanics.ContactMechanics, "forces"),
    ("view", exchange.FloeExchange, "view"),
    ("migrate", exchange.FloeExchange, "migrate"),
    ("exchange", exchange.FloeExchange, "_exchange"),
    ("check", simulation.Simulation, "_check"),
)


def timed(seconds: dict, label: str, fn):
    """fn with its wall time added to seconds[label]."""
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            seconds[label] += time.perf_counter() - t0
    return wrapper


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="shear")
    ap.add_argument("--t-end", type=float, default=2000.0, help="model time (s)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    a = ap.parse_args(argv)
    comm = MPI.COMM_WORLD
    experiments.run(config.apply_overrides(config.preset(a.preset), [*a.set, "time.t_end=20"]),
                    comm=comm)
    seconds: dict[str, float] = defaultdict(float)
    saved = [(cls, name, getattr(cls, name)) for _, cls, name in STAGES]
    for label, cls, name in STAGES:
        setattr(cls, name, timed(seconds, label, getattr(cls, name)))
    steps = [0]
    step = simulation.Simulation.step

    def counted(self):
        steps[0] += 1
        step(self)
    simulation.Simulation.step = counted
    cfg = config.apply_overrides(config.preset(a.preset), [*a.set, f"time.t_end={a.t_end!r}"])
    t0 = time.perf_counter()
    experiments.run(cfg, comm=comm)
    wall = time.perf_counter() - t0
    for cls, name, fn in saved:
        setattr(cls, name, fn)
    n = max(steps[0], 1)
    ms = {k: 1e3 * v / n for k, v in seconds.items()}
    inner = ("bonds", "contacts", "view", "check")  # migrate's messages are in exchange
    ms["rest"] = ms.get("step", 0.0) - sum(ms.get(k, 0.0) for k in inner) - ms.get(
        "migrate", 0.0)
    rows = comm.gather((comm.Get_rank(), wall, n, ms), root=0)
    if comm.Get_rank() == 0:
        print(f"{a.preset} to {a.t_end:g} s on {comm.Get_size()} rank(s): ms per step")
        cols = [k for k, *_ in STAGES] + ["rest"]
        print("rank  wall s   steps  " + "  ".join(f"{c:>8s}" for c in cols))
        for rank, w, steps_, m in rows:
            print(f"{rank:4d} {w:7.1f} {steps_:7d}  "
                  + "  ".join(f"{m.get(c, 0.0):8.3f}" for c in cols))


if __name__ == "__main__":
    main()
