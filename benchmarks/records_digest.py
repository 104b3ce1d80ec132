"""A digest of a preset's diagnostics records: the check that a change keeps the bits.

Runs the preset for --t-end seconds of model time (after an untimed short run that
compiles the kernels) and prints the wall time, the steps, the broken bonds and
ridges at the end, and the first 16 hex digits of the SHA-256 of the records' repr:
two commits give the same digest only when every record is the same, bit for bit.
Under mpirun it runs on all the ranks (the records are the same on every rank, and
on any rank count: the same digest as one rank) and rank 0 prints.

    .venv/bin/python benchmarks/records_digest.py [--preset shear] [--t-end 1500]
        [--set KEY=VALUE ...]
    mpirun -n 2 .venv/bin/python -m mpi4py benchmarks/records_digest.py [...]

The shear preset to 1,500 s gave 617259128be38550 from 24f8359 to the end of
2026-12-20's work (issue 18: every speed and memory change kept it).
"""

import argparse
import hashlib
import time

from pdem import config, experiments


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="shear")
    ap.add_argument("--t-end", type=float, default=1500.0, help="model time (s)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    a = ap.parse_args(argv)
    from mpi4py import MPI

    comm = MPI.COMM_WORLD if MPI.COMM_WORLD.Get_size() > 1 else None
    experiments.run(config.apply_overrides(config.preset(a.preset), [*a.set, "time.t_end=50"]),
                    comm=comm)
    cfg = config.apply_overrides(config.preset(a.preset), [*a.set, f"time.t_end={a.t_end!r}"])
    t0 = time.perf_counter()
    rec = experiments.run(cfg, comm=comm)
    wall = time.perf_counter() - t0
    digest = hashlib.sha256(repr(rec).encode()).hexdigest()[:16]
    last = rec[-1]
    if comm is not None and comm.Get_rank() != 0:
        return
    ranks = "" if comm is None else f" on {comm.Get_size()} ranks"
    print(f"{a.preset} to {a.t_end:g} s{ranks}: {wall:.1f} s wall, {last['step']} steps, "
          f"broken bonds {last.get('n_broken_bonds', 0)}, ridges {last['n_ridges']}, "
          f"digest {digest}")


if __name__ == "__main__":
    main()
