"""The cost of breakable floes (issue 19, "A case that uses it all"): the step of the
``fram_winter`` case with its floes cut into bonded grains against the same floes whole.

The field: the ``fram_winter`` preset's seeded floes between the GSHHS coasts (built
once), then for each grain size of ``--grain-sizes`` the floes cut into grains
(pdem.grains), and once without grains (the same floes, the same welding, forcing and
land). Each case is stepped on one rank: ``--warm-up`` untimed steps (Numba
compilation, the first contacts), then ``--steps`` timed steps. The script prints per
case the floes (grains), grains per floe, bonds per grain, the mean step (s) and the
steps a day of model time takes, the CPU time per step (time.thread_time: a shared
machine inflates the wall time, which is printed beside it), the CPU time of the bond
step (BondMechanics.forces) per step and per bond, and, from the extra cost per grain,
how many grains per floe a one-day run affords in ``--budget`` CPU seconds on
``--ranks`` ranks (assuming ideal division over the ranks).

    python benchmarks/lifecycle_cost.py [--grain-sizes 8000 4000 2000] [--steps 200]
        [--warm-up 50] [--budget 3600] [--ranks 2] [--set KEY=VALUE ...]
"""

import argparse
import time

import numpy as np

from pdem import cases, config
from pdem.experiments import _grains
from pdem.forcing import flow_from_config
from pdem.simulation import Simulation


def build(cfg, floes, land, grain_size):
    """A one-rank Simulation of the floes (grain_size None: whole floes)."""
    if grain_size is None:
        c = config.apply_overrides(cfg, ["grains.enabled=false"])
        f, bonds = floes.take(np.ones(floes.n, dtype=bool)), None
    else:
        c = config.apply_overrides(cfg, [f"grains.grain_size={grain_size!r}"])
        f, bonds = _grains(c, floes)
    sim = Simulation(f, c, walls=cases.basin_walls(c),
                     wind=flow_from_config(c.wind, c.domain.size, c.geo, "wind"),
                     current=flow_from_config(c.current, c.domain.size, c.geo, "current"),
                     bonds=bonds, land=land)
    return sim, len(np.unique(f.floe_id)) if grain_size is not None else f.n


def timed(sim, warm_up, steps):
    """(CPU s per step, wall s per step, bond CPU s per step, mean dt, mean bonds)."""
    bond_cpu = [0.0]
    forces = sim.bonds.forces if sim.bonds is not None else None
    if forces is not None:
        def clocked(*a, **k):
            t0 = time.thread_time()
            try:
                return forces(*a, **k)
            finally:
                bond_cpu[0] += time.thread_time() - t0
        sim.bonds.forces = clocked
    for _ in range(warm_up):
        sim.step()
    bond_cpu[0] = 0.0
    t_start, c0, w0 = sim.time, time.thread_time(), time.perf_counter()
    n_bonds = 0
    for _ in range(steps):
        sim.step()
        n_bonds += sim.bonds.table.n if sim.bonds is not None else 0
    cpu, wall = time.thread_time() - c0, time.perf_counter() - w0
    return cpu / steps, wall / steps, bond_cpu[0] / steps, (sim.time - t_start) / steps, \
        n_bonds / steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grain-sizes", type=float, nargs="+", default=[8000.0, 4000.0, 2000.0])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--warm-up", type=int, default=50)
    ap.add_argument("--budget", type=float, default=3600.0, help="CPU s per rank for a day")
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--set", nargs="*", default=[], dest="sets")
    a = ap.parse_args()
    cfg = config.apply_overrides(config.preset("fram_winter"), a.sets)
    c0 = time.process_time()
    land, polygons, _ = cases.land_from_config(cfg)
    floes = cases.initial_floes(cfg, land=polygons)
    if cfg.land.initial_floes == "clip":
        floes, _ = cases.clip_to_ocean(floes, polygons, cfg.land.path)
    print(f"fram_winter field: {floes.n} floes, {len(land.polygons())} land pieces "
          f"({time.process_time() - c0:.1f} s CPU to build); {a.warm_up} warm-up + "
          f"{a.steps} timed steps per case, one rank")
    print(f"{'grain (m)':>9} {'grains':>7} {'per floe':>8} {'bonds/gr':>8} {'dt (s)':>7} "
          f"{'CPU ms/st':>9} {'wall ms/st':>10} {'bond ms/st':>10} {'us/bond':>7}")
    rows = []
    for g in [None, *a.grain_sizes]:
        c1 = time.process_time()
        sim, n_parent = build(cfg, floes, land, g)
        setup = time.process_time() - c1
        cpu, wall, bond, dt, nb = timed(sim, a.warm_up, a.steps)
        n = sim.floes.n
        rows.append((g, n, n / n_parent, nb / n, dt, cpu, wall, bond, setup))
        per_bond = 1e6 * bond / nb if nb else float("nan")
        print(f"{'whole' if g is None else f'{g:.0f}':>9} {n:7d} {n / n_parent:8.2f} "
              f"{nb / n:8.2f} {dt:7.3f} {1e3 * cpu:9.2f} {1e3 * wall:10.2f} "
              f"{1e3 * bond:10.3f} {per_bond:7.3f}   (set-up {setup:.1f} s CPU)")
    base = rows[0]
    n0 = base[1]
    print("extra CPU per step of breakable floes against whole floes (one rank):")
    per_grain = []
    for g, n, k, _, dt, cpu, _, bond, _ in rows[1:]:
        extra = cpu - base[5]
        per_grain.append(cpu / n)
        print(f"  g = {g:.0f} m: {k:.2f} grains per floe, +{1e3 * extra:.2f} ms/step "
              f"({cpu / base[5]:.2f}x), of it bonds {1e3 * bond:.2f} ms; "
              f"{cpu / n * 1e6:.2f} us per grain-step; a day: {86400 / dt:.0f} steps, "
              f"{86400 / dt * cpu / a.ranks:.0f} CPU s per rank")
    # affordable grains per floe for one day: CPU per grain-step (the finest grains'),
    # the step the bonds allow at that grain size scaling as dt ~ g ~ k^-1/2
    g, n, k, _, dt, cpu, *_ = rows[-1]
    c_grain = cpu / n
    # a day at k' grains per floe: n0 k' grains, dt' = dt (k / k')^(1/2) (capped by the
    # whole floes' step)
    best = 0.0
    for kk in np.geomspace(1.0, 1e4, 400):
        dtk = min(base[4], dt * (k / kk) ** 0.5)
        if 86400 / dtk * c_grain * n0 * kk / a.ranks <= a.budget:
            best = kk
    print(f"one day in {a.budget:.0f} CPU s per rank on {a.ranks} ranks affords about "
          f"{best:.0f} grains per floe ({best * n0:.0f} grains; from {c_grain * 1e6:.2f} us "
          f"per grain-step at g = {g:.0f} m and dt ~ g)")


if __name__ == "__main__":
    main()
