"""Communication volume per rank per step: bytes and messages sent, counted, not timed.

Two modes, on the field of benchmarks/scaling.py (packed_floes, ridging preset, fixed
dt, walls, wind toward -y; parallel.halo_skin = --skin m):

    mpirun -n P .venv/bin/python -m mpi4py benchmarks/comm_volume.py --n 64000 \\
        --dims 1d|2d [--steps 3]
        counted: after one warm-up step, --steps steps with FloeExchange.traffic
        (ghost view, migration, a re-cut's alltoall) reset before them, and the
        Simulation's communicator wrapped to count its collectives (allreduce,
        Allreduce, allgather: one message per call; bytes = the pickled or buffer
        size of this rank's contribution).
    .venv/bin/python benchmarks/comm_volume.py --derive --n 1000000 --ranks 2 4 8 16
        derived, on one process: the decomposition that P ranks would use, and for
        every rank its ghost counts k per neighbour; a steady step (no floe
        migrates, the same ghost selection as last step) sends each neighbour one
        view message of 8 (2 + 6 k) bytes (the flag, the state marker, the six state
        arrays) and no migration (skipped when the step's reduction says no floe
        changes owner). The collectives per step are those counted (one 40-byte
        Allreduce at fixed dt, at any size; --collectives).

``--dims 1d`` cuts the basin in P slabs along x (parallel.dims = [P, 1]); ``2d``
takes MPI_Dims_create's grid. Printed on rank 0: per rank per step, mean and max
over ranks, of messages and bytes, neighbour (view + migrate) and collectives.
"""

import argparse
import pickle
import sys

import numpy as np
from fields import MEAN_AREA, packed_floes
from mpi4py import MPI

from pdem import config, walls
from pdem.forcing import UniformFlow
from pdem.parallel.decomposition import choose_decomposition, choose_dims
from pdem.parallel.setup import decompose, halo_width
from pdem.simulation import Simulation

FLAG = 8  # bytes: the float64 flag that leads every neighbour message


def configuration(n: int, dt: float, skin: float, dims: tuple[int, int]):
    side = float(np.sqrt(n * MEAN_AREA))
    cfg = config.apply_overrides(config.preset("ridging"), [
        f"time.dt={dt!r}", f"domain.size=[{side!r}, {side!r}]",
        f"parallel.halo_skin={skin!r}", f"parallel.dims=[{dims[0]}, {dims[1]}]"])
    return cfg, side


def grid(dims: str, size: int) -> tuple[int, int]:
    return (size, 1) if dims == "1d" else choose_dims(size)


def _size(obj) -> int:
    nbytes = getattr(obj, "nbytes", None)
    return int(nbytes) if nbytes is not None else len(pickle.dumps(obj, -1))


class CountingComm:
    """The Simulation's communicator with its collectives counted: ``counts[name] =
    [calls, bytes of this rank's contribution]``; every other attribute is the
    communicator's own."""

    def __init__(self, comm) -> None:
        self._comm = comm
        self.counts: dict[str, list[int]] = {}
        for name in ("allreduce", "Allreduce", "allgather", "bcast"):
            setattr(self, name, self._counted(name, getattr(comm, name)))

    def _counted(self, name, fn):
        def counted(*args, **kw):
            data = args[0]
            if data is MPI.IN_PLACE:
                data = args[1]  # MPI.IN_PLACE: the buffer is the second argument
            c = self.counts.setdefault(name, [0, 0])
            c[0] += 1
            c[1] += _size(data)
            return fn(*args, **kw)
        return counted

    def __getattr__(self, name):
        return getattr(self._comm, name)


def counted(n: int, dims: str, steps: int, dt: float, skin: float) -> None:
    comm = MPI.COMM_WORLD
    size = comm.Get_size()
    cfg, side = configuration(n, dt, skin, grid(dims, size))
    owned, exchange = decompose(packed_floes(n), cfg, comm)
    sim = Simulation(owned, cfg, walls=walls.box((0.0, 0.0, side, side)),
                     wind=UniformFlow(0.0, -5.0), exchange=exchange)
    sim.step()  # warm-up: the first view sends full floe records
    exchange.reset_traffic()
    counting = CountingComm(sim.comm)
    sim.comm = counting
    for _ in range(steps):
        sim.step()
    sim.comm = counting._comm
    t = exchange.traffic
    nbr_msgs = sum(v[0] for v in t.values()) / steps
    nbr_bytes = sum(v[1] for v in t.values()) / steps
    col_msgs = sum(v[0] for v in counting.counts.values()) / steps
    col_bytes = sum(v[1] for v in counting.counts.values()) / steps
    row = (nbr_msgs, nbr_bytes, col_msgs, col_bytes, len(exchange.neighbours), sim.floes.n)
    rows = comm.gather(row, root=0)
    calls = comm.gather(counting.counts, root=0)
    if comm.Get_rank() == 0:
        a = np.array(rows, dtype=float)
        print(f"counted n={n} P={size} dims={exchange.decomposition.dims} steps={steps} "
              f"collectives/step={ {k: v[0] / steps for k, v in calls[0].items()} }")
        print(table_row(n, size, exchange.decomposition.dims, a, "counted"))


def table_row(n, size, dims, a, how) -> str:
    """a: one row per rank (neighbour messages, bytes, collective calls, bytes,
    neighbours, owned)."""
    return (f"| {n:,} | {size} | {dims[0]} x {dims[1]} | {a[:, 4].max():.0f} | "
            f"{a[:, 0].mean():.1f} / {a[:, 0].max():.0f} | "
            f"{a[:, 1].mean() / 1e3:.1f} / {a[:, 1].max() / 1e3:.1f} | "
            f"{a[:, 2].max():.0f} | {a[:, 3].max():.0f} | {how} |")


def derived(n: int, ranks: list[int], dims: str, dt: float, skin: float,
            collectives: tuple[float, float]) -> None:
    floes = packed_floes(n)
    for size in ranks:
        cfg, side = configuration(n, dt, skin, grid(dims, size))
        halo = halo_width(floes, cfg)
        dec = choose_decomposition((0.0, 0.0, side, side), size, floes.x, floes.y, halo,
                                   dims=cfg.parallel.dims)
        owner = dec.owner(floes.x, floes.y)
        rows = []
        for r in range(size):
            mine = owner == r
            x, y = floes.x[mine], floes.y[mine]
            nbrs = dec.neighbours(r)
            ks = [int(dec.ghost_mask(q, x, y, halo).sum()) for q in nbrs]
            nbytes = sum(FLAG + 8 * (1 + 6 * k) for k in ks)
            rows.append((len(nbrs), nbytes, collectives[0], collectives[1], len(nbrs),
                         int(mine.sum())))
        print(table_row(n, size, dec.dims, np.array(rows, dtype=float), "derived"))
        sys.stdout.flush()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=64000, help="floes (default 64000)")
    ap.add_argument("--dims", choices=("1d", "2d"), default="2d")
    ap.add_argument("--steps", type=int, default=3, help="counted steps (default 3)")
    ap.add_argument("--dt", type=float, default=1e-4, help="fixed time step, s")
    ap.add_argument("--skin", type=float, default=100.0, help="parallel.halo_skin, m")
    ap.add_argument("--derive", action="store_true", help="derive, on one process")
    ap.add_argument("--ranks", type=int, nargs="+", default=[2, 4, 8, 16])
    ap.add_argument("--collectives", type=float, nargs=2, default=(1.0, 40.0),
                    metavar=("CALLS", "BYTES"), help="collectives per step (derived mode)")
    a = ap.parse_args()
    if a.derive:
        derived(a.n, a.ranks, a.dims, a.dt, a.skin, tuple(a.collectives))
    else:
        counted(a.n, a.dims, a.steps, a.dt, a.skin)


if __name__ == "__main__":
    main()
