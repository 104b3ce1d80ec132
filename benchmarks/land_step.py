"""The cost of land (issue 16): the step time of a field with land against the same field
without it.

The field: the ``ridging`` preset (§3.2: Voronoi floes under a wind toward -y), its
bottom wall replaced by a coast (land y in [-5 km, 0] along the whole basin) and three
round islands in the basin (64-gons, 3-6 km radius), the floes that would overlap land
removed. Without land: the same floes, the bottom wall back at y = 0, no islands. Both
runs take the same number of steps on one rank after a warm-up (Numba compilation),
stepped in turn;
the script prints the wall time per step of each, their ratio (the issue's aim: at
most 1.2), the share of the step spent in the land contacts (pdem.landcontact), the
land pieces, the (floe, piece) candidates and the land contacts per step.

    python benchmarks/land_step.py [--floes 1000] [--size 100e3] [--steps 400]
        [--piece 5000] [--set KEY=VALUE ...]

``--case fram_strait`` times the ``fram_strait`` preset's field instead (drivers/
fram_strait.py: the GSHHS coasts, the seeded floes, the wide sample forcing) against
the same floes and forcing with no land at all (open sides), after ``--spin-up``
untimed seconds of model time, so that the floes have reached the coast; then the land
run's floes in their state after that (on the coast), stepped on with their land and
with the land removed: the same field at the same moment, whose floe–floe contacts
differ only by what the coast holds in place over the timed steps.
"""

import argparse
import time

import numpy as np
import shapely
from shapely import STRtree

from pdem import cases, config
from pdem.forcing import flow_from_config
from pdem.land import Land
from pdem.landcontact import LandContacts
from pdem.simulation import Simulation


def field(n_floes: int, size: float, piece: float, items: list[str]):
    """(config, land, the floes clear of the land)."""
    wind = 5.0 * (100e3 / size) ** 0.5
    cfg = config.apply_overrides(config.preset("ridging"), [
        f"domain.n_floes={n_floes}", f"domain.size=[{size!r}, {size!r}]",
        f"wind.speed={wind!r}", 'domain.walls=["left", "right", "top"]', *items])
    polys = [shapely.box(-5e3, -5e3, size + 5e3, 0.0)]
    for fx, fy, r in ((0.25, 0.3, 0.06), (0.6, 0.2, 0.04), (0.75, 0.65, 0.03)):
        polys.append(shapely.Point(fx * size, fy * size).buffer(r * size, 16))
    land = Land.from_polygons(polys, max_piece_size=piece, source="land_step")
    floes = cases.initial_floes(cfg)
    shapes = np.array([shapely.Polygon(floes.polygon(i)) for i in range(floes.n)])
    tree = STRtree([shapely.Polygon(p) for p in land.polygons()])
    i, j = tree.query(shapes, predicate="intersects")
    over = shapely.area(shapely.intersection(shapes[i], tree.geometries[j])) > 0.0
    keep = np.ones(floes.n, dtype=bool)
    keep[i[over]] = False
    floes = floes.take(keep)
    floes.gid[:] = np.arange(floes.n)
    return cfg, land, floes


def land_watch(sim: Simulation) -> dict:
    """Time LandContacts.forces of sim (s, summed) and count its candidates and contacts."""
    stats = {"land_s": 0.0, "candidates": 0, "contacts": 0}
    lc = sim.mechanics.land
    inner = LandContacts.forces

    def forces(self, *a, **kw):
        t = time.perf_counter()
        inner(self, *a, **kw)
        stats["land_s"] += time.perf_counter() - t
        stats["candidates"] += self.nc
        stats["contacts"] += self.n

    lc.forces = forces.__get__(lc)
    return stats


def timed(sims: list[Simulation], steps: int, warm: int) -> list[float]:
    """Wall time per step (s) of each simulation over `steps` steps after `warm` untimed
    ones, the simulations stepped in turn (so that a load on the machine from elsewhere
    costs them alike)."""
    for _ in range(warm):
        for s in sims:
            s.step()
    wall = [0.0] * len(sims)
    for _ in range(steps):
        for k, s in enumerate(sims):
            t0 = time.perf_counter()
            s.step()
            wall[k] += time.perf_counter() - t0
    return [w / steps for w in wall]


def compared(with_land: Simulation, without: Simulation, untimed: int,
             steps: int) -> tuple[float, float, dict]:
    """Step both `untimed` steps, then time `steps` in turn: (s a step with land,
    without, the land contacts' stats of the timed steps)."""
    for _ in range(untimed):
        with_land.step()
        without.step()
    st = land_watch(with_land)
    t_land, t_none = timed([with_land, without], steps, 0)
    return t_land, t_none, st


def report(t_land: float, t_none: float, st: dict, steps: int, without: str) -> None:
    """Print the two step times (s), their ratio and the land contacts' share."""
    print(f"step with land    {1e3 * t_land:8.3f} ms")
    print(f"step without land {1e3 * t_none:8.3f} ms ({without})")
    print(f"ratio             {t_land / t_none:8.3f}  (aim <= 1.2)")
    print(f"land contacts     {1e3 * st['land_s'] / steps:8.3f} ms a step, "
          f"{st['land_s'] / (t_land * steps):.1%} of the step; "
          f"{st['candidates'] / steps:.0f} (floe, piece) candidates and "
          f"{st['contacts'] / steps:.1f} contacts a step")


def floe_contacts(with_land: Simulation, without: Simulation) -> None:
    """Print the floe–floe contacts of both runs at the end: the runs differ by more than
    the land's own work when the floes held on the coast touch more floes."""
    n_with, n_without = (s.diagnostics()["n_contacts"] for s in (with_land, without))
    print(f"floe-floe contacts {n_with} with land, {n_without} without")


def fram_strait(a) -> None:
    """The fram_strait field with and without its land (see the module docstring)."""
    from pdem.cli import repo_paths

    cfg = repo_paths(config.apply_overrides(config.preset("fram_strait"), a.set))
    land, polygons, _ = cases.land_from_config(cfg)
    floes = cases.initial_floes(cfg, land=polygons)
    flows = {k: flow_from_config(getattr(cfg, k), cfg.domain.size, cfg.geo, k)
             for k in ("wind", "current")}
    with_land = Simulation(floes.copy(), cfg, walls=cases.basin_walls(cfg), land=land,
                           **flows)
    without = Simulation(floes.copy(), cfg, walls=cases.basin_walls(cfg), **flows)
    spin = max(int(a.spin_up / with_land.dt), a.warm)
    t_land, t_none, st = compared(with_land, without, spin, a.steps)
    print(f"fram_strait: {floes.n} floes, {land.n} land pieces (land.max_piece_size "
          f"{cfg.land.max_piece_size:g} m), {a.steps} steps after {spin} "
          f"({spin * with_land.dt:g} s of model time)")
    report(t_land, t_none, st, a.steps, "no land, open sides")
    floe_contacts(with_land, without)
    # the same field in the same state: the land run's floes after the spin-up and the
    # timed steps, stepped on from there with their land and without it
    same_land = Simulation(with_land.floes.copy(), cfg, walls=cases.basin_walls(cfg),
                           land=land, **flows)
    same_none = Simulation(with_land.floes.copy(), cfg, walls=cases.basin_walls(cfg), **flows)
    for s in (same_land, same_none):
        s.time = with_land.time
    t_land, t_none, st = compared(same_land, same_none, a.warm, a.steps)
    print(f"the same floes in the same state (the land run's after {spin + a.steps} steps), "
          f"{a.warm} steps then {a.steps} timed:")
    report(t_land, t_none, st, a.steps, "the land removed")
    floe_contacts(same_land, same_none)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--floes", type=int, default=1000)
    ap.add_argument("--size", type=float, default=100e3, help="basin side (m)")
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--warm", type=int, default=50)
    ap.add_argument("--piece", type=float, default=5000.0, help="land.max_piece_size (m)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--case", choices=("islands", "fram_strait"), default="islands")
    ap.add_argument("--spin-up", type=float, default=3600.0,
                    help="fram_strait: untimed model time first (s)")
    a = ap.parse_args(argv)
    if a.case == "fram_strait":
        fram_strait(a)
        return
    cfg, land, floes = field(a.floes, a.size, a.piece, a.set)
    wind = flow_from_config(cfg.wind, cfg.domain.size)
    with_land = Simulation(floes.copy(), cfg, walls=cases.basin_walls(cfg), wind=wind,
                           land=land)
    bottom = config.apply_overrides(cfg, ['domain.walls=["left", "right", "bottom", "top"]'])
    without = Simulation(floes.copy(), bottom, walls=cases.basin_walls(bottom), wind=wind)
    t_land, t_none, st = compared(with_land, without, a.warm, a.steps)
    print(f"field: {floes.n} floes in a {a.size / 1e3:g} km basin (ridging preset), "
          f"{land.n} land pieces (land.max_piece_size {a.piece:g} m, {land.n_bodies} "
          f"bodies), {a.steps} steps after {a.warm}")
    report(t_land, t_none, st, a.steps, "bottom wall at y = 0")


if __name__ == "__main__":
    main()
