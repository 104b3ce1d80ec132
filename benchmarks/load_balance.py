"""Load balance on a strongly non-uniform field: floes jammed against a coast, open
water elsewhere, on 4 ranks (1-D 4 x 1 and 2-D 2 x 2 grids).

    .venv/bin/python benchmarks/load_balance.py [--n 8000] [--side 300e3] [--skin 100]
    mpirun -n 4 .venv/bin/python -m mpi4py benchmarks/load_balance.py --run 30

Fields (a Voronoi cover of --n floes of the jammed region, in a --side m basin):
  strip   jammed against the west coast: x < 0.3 side (all y), open water east of it;
  corner  jammed into the south-west corner against a diagonal coast: the floes of a
          Voronoi cover of the 0.6 side square with x + y < 0.6 side (a triangle).
For each field and grid, the rebalancer (pdem.parallel.rebalance, min_width = the halo
2 R_max + skin, threshold parallel.imbalance_threshold = 0.1) re-cuts the uniform
decomposition from the global centroids, as Simulation does at a rebalance step;
printed: max/mean of the owned floe counts before and after, with the rebalancer's
jagged cuts (x cuts, then each column at its own y quantiles: the default) and with
one set of y cuts for all columns (jagged=False, the per-axis cuts of before). With --run STEPS
(under mpirun -n 4) the fields are also run that many steps on 4 ranks with
parallel.rebalance_every = 10 (the ridging preset, fixed dt 1e-4 s, no wind, walls),
and the max/mean after the run is printed.
"""

import argparse

import numpy as np

from pdem import config, walls
from pdem.floes import FloeSet
from pdem.geometry import voronoi_field
from pdem.parallel import Decomposition, rebalance

COAST = 0.3  # strip: jammed west of COAST * side
BAY = 0.6  # corner: jammed where x + y < BAY * side


def field(kind: str, n: int, side: float, seed: int = 1) -> FloeSet:
    if kind == "strip":
        return FloeSet.from_field(voronoi_field(domain=(COAST * side, side), n_floes=n,
                                                seed=seed))
    m = 2 * n  # the triangle is half the square
    f = FloeSet.from_field(voronoi_field(domain=(BAY * side, BAY * side), n_floes=m,
                                         seed=seed))
    keep = np.flatnonzero(f.x + f.y < BAY * side)
    f = f.take(keep)
    f.gid[:] = np.arange(f.n)
    return f


def ratio(loads) -> float:
    loads = np.asarray(loads, dtype=float)
    return float(loads.max() / loads.mean())


def static(kind: str, n: int, side: float, skin: float) -> None:
    f = field(kind, n, side)
    halo = 2.0 * float(f.radius.max()) + skin
    for dims in ((4, 1), (2, 2)):
        d = Decomposition.uniform((0.0, 0.0, side, side), dims)
        new, _ = rebalance(d, f.x, f.y, 0.1, min_width=halo)
        axis, _ = rebalance(d, f.x, f.y, 0.1, min_width=halo, jagged=False)
        print(f"| {kind} | {f.n:,} | {dims[0]} x {dims[1]} | {ratio(d.loads(f.x, f.y)):.2f} | "
              f"{ratio(new.loads(f.x, f.y)):.3f} | {ratio(axis.loads(f.x, f.y)):.3f} | "
              f"{halo / 1e3:.2f} km |")


def run(kind: str, n: int, side: float, skin: float, steps: int) -> None:
    from mpi4py import MPI

    from pdem.parallel.exchange import FloeExchange
    from pdem.simulation import Simulation

    comm = MPI.COMM_WORLD
    cfg = config.apply_overrides(config.preset("ridging"), [
        "time.dt=1e-4", f"domain.size=[{side!r}, {side!r}]", f"parallel.halo_skin={skin!r}",
        "parallel.rebalance_every=10", "wind.speed=0"])
    f = field(kind, n, side)
    halo = 2.0 * float(f.radius.max()) + skin
    for dims in ((4, 1), (2, 2)):
        ex = FloeExchange(comm, Decomposition.uniform((0.0, 0.0, side, side), dims), halo,
                          n_total=f.n)
        sim = Simulation(ex.scatter_initial(f), cfg, walls=walls.box((0.0, 0.0, side, side)),
                         exchange=ex, comm=comm)
        for _ in range(steps):
            sim.step()
        counts = comm.allgather(sim.floes.n)
        if comm.Get_rank() == 0:
            log = [(r["step"], round(r["imbalance_before"], 3), round(r["imbalance_after"], 3))
                   for r in sim.rebalance_log]
            print(f"run {kind} {dims}: {steps} steps, owned {counts}, max/mean "
                  f"{ratio(counts):.3f}; log (step, before, after) {log}; jagged "
                  f"{sim.exchange.decomposition.jagged}")
        ex.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=8000)
    ap.add_argument("--side", type=float, default=300e3)
    ap.add_argument("--skin", type=float, default=100.0)
    ap.add_argument("--run", type=int, default=0, metavar="STEPS")
    a = ap.parse_args()
    if a.run:
        for kind in ("strip", "corner"):
            run(kind, a.n, a.side, a.skin, a.run)
        return
    print("| field | floes | grid | max/mean, uniform cuts | max/mean, rebalanced (jagged) | "
          "max/mean, rebalanced per axis | halo |")
    print("|---|---|---|---|---|---|---|")
    for kind in ("strip", "corner"):
        static(kind, a.n, a.side, a.skin)


if __name__ == "__main__":
    main()
