"""Initial floe fields of the paper's experiments, built from a configuration."""

from collections.abc import Sequence
from typing import Any

import numpy as np

from pdem.config import Config, ConfigError
from pdem.floes import FloeSet
from pdem.geometry import FloeField, field_from_polygons, voronoi_field
from pdem.land import Land
from pdem.periodic import periodic_land, periods
from pdem.seeding import basin_ocean, lognormal_thickness, ocean_field
from pdem.walls import Walls, box


def two_squares(cfg: Config) -> FloeSet:
    """§3.1: two squares of side domain.floe_size, side by side along x at the basin's
    centre, touching, each moving toward the other at domain.initial_speed (m/s)."""
    d = cfg.domain
    lx, ly = d.size
    a = d.floe_size
    x0, y0 = lx / 2 - a, ly / 2 - a / 2
    sq = np.array([[0.0, 0.0], [a, 0.0], [a, a], [0.0, a]])
    field = field_from_polygons([sq + np.array([x0, y0]), sq + np.array([x0 + a, y0])],
                                thickness=cfg.ice.thickness,
                                source="two_squares")
    floes = FloeSet.from_field(field, density=cfg.ice.rho_i)
    floes.u[:] = [d.initial_speed, -d.initial_speed]
    return floes


def file_floes(cfg: Config) -> FloeSet:
    """The floes of domain.floe_file (docs/geo.md) in the model plane of cfg.geo, with
    the file's thickness (default ice.thickness) and u, v properties; the basin
    [0, Lx] x [0, Ly] is the field's domain."""
    from pdem.floefile import field_from_file
    from pdem.geo import ModelPlane

    d = cfg.domain
    plane = None if d.floe_crs == "model" else ModelPlane.from_config(cfg.geo)
    lx, ly = d.size
    ff = field_from_file(d.floe_file, plane, crs=d.floe_crs, thickness=cfg.ice.thickness,
                         bounds=(0.0, 0.0, lx, ly))
    return ff.floes(density=cfg.ice.rho_i)


def initial_floes(cfg: Config, land: Sequence[Any] | None = None, comm: Any = None
                  ) -> FloeSet:
    """The floe field named by domain.layout.

    voronoi: with domain.concentration unset and no land, voronoi_field's cover of
    the basin (n_floes cells, shrink); else pdem.seeding.ocean_field in the ocean,
    the basin [0, Lx] x [0, Ly] minus ``land`` (shapely polygons in the model
    plane), at domain.concentration with domain.size_law. The thickness follows
    ice.thickness_law (floe_thickness). comm (MPI; None: alone): the ranks that all
    build this field, which then share the seeding's work near land (the same bits,
    pdem.seeding.ocean_field)."""
    d = cfg.domain
    if d.layout == "two_squares":
        if land:
            raise ConfigError('domain.layout = "two_squares" takes no land',
                              key="domain.layout", value=d.layout)
        return two_squares(cfg)
    if d.layout == "file":
        return file_floes(cfg)
    if d.concentration is None and not land:
        field = voronoi_field(domain=d.size, n_floes=d.n_floes, thickness=cfg.ice.thickness,
                              seed=d.seed, shrink=d.shrink)
    else:
        field = seeded_field(cfg, land, comm)
    if cfg.ice.thickness_law != "constant":
        p = field.mass_properties()
        field.thickness = floe_thickness(cfg, p["cx"], p["cy"])
    return FloeSet.from_field(field, density=cfg.ice.rho_i)


def builds_in_parts(cfg: Config, land: Any = None) -> bool:
    """Whether a run of cfg on several ranks builds its initial field in parts
    (initial_part; parallel.field_parts): a Voronoi cover of the basin (domain.layout
    "voronoi", no domain.concentration), with no land (neither land.path nor a Land
    given) and no bonds or grains to freeze (bond.enabled, grains.enabled: the
    network is frozen on the whole field). Anything else builds the whole field on
    every rank (initial_floes)."""
    d = cfg.domain
    return bool(cfg.parallel.field_parts and d.layout == "voronoi"
                and d.concentration is None and land is None and not cfg.land.path
                and not cfg.bond.enabled and not cfg.grains.enabled)


def initial_part(cfg: Config, rank: int, n_ranks: int) -> FloeSet:
    """Rank ``rank``'s part of initial_floes(cfg) for a field builds_in_parts accepts:
    the floes whose centroids lie in its x slab of n_ranks, each bit for bit the whole
    field's (thickness by ice.thickness_law included), gid = its index in the field
    (pdem.parallel.field_parts.voronoi_part; pdem.parallel.setup.decompose_parts hands
    them to their owners). A rank tessellates about 1/n_ranks of the basin and its
    margins instead of all of it."""
    from pdem.parallel.field_parts import voronoi_part

    d = cfg.domain
    n = int(d.n_floes)

    def cell_thickness(field: FloeField) -> np.ndarray:
        p = field.mass_properties()
        return floe_thickness(cfg, p["cx"], p["cy"], index=field.floe_id, n_total=n)

    floes, _field, mine = voronoi_part(
        rank, n_ranks, d.size, n, seed=d.seed, thickness=cfg.ice.thickness,
        density=cfg.ice.rho_i, shrink=d.shrink,
        cell_thickness=None if cfg.ice.thickness_law == "constant" else cell_thickness)
    return floes.take(mine)


def seeded_field(cfg: Config, land: Sequence[Any] | None = None, comm: Any = None
                 ) -> FloeField:
    """pdem.seeding.ocean_field in the basin minus ``land`` at domain.concentration:
    domain.size_law "uniform" with domain.n_floes floes, or "power_law" with
    domain.fsd_exponent, min_floe_area and max_floe_area (docs/seeding.md); comm: the
    ranks that share its work (ocean_field)."""
    d = cfg.domain
    if d.concentration is None:
        raise ConfigError("domain.concentration is unset: a basin with land needs it (the "
                          "ice concentration of the ocean, in (0, 1))",
                          key="domain.concentration", value=None)
    lx, ly = d.size
    bounds = (0.0, 0.0, float(lx), float(ly))
    ocean = basin_ocean(bounds, land)
    if d.size_law == "power_law":
        return ocean_field(ocean, d.concentration, size_law="power_law",
                           exponent=d.fsd_exponent, min_area=d.min_floe_area,
                           max_area=d.max_floe_area, seed=d.seed, thickness=cfg.ice.thickness,
                           bounds=bounds, comm=comm)
    return ocean_field(ocean, d.concentration, size_law="uniform", n_floes=d.n_floes,
                       seed=d.seed, thickness=cfg.ice.thickness, bounds=bounds, comm=comm)


def floe_thickness(cfg: Config, x: np.ndarray, y: np.ndarray,
                   index: np.ndarray | None = None, n_total: int | None = None) -> np.ndarray:
    """Thickness (m) of the floes whose centroids are (x, y) (m) by ice.thickness_law:
    constant (ice.thickness); lognormal (mean ice.thickness, standard deviation
    ice.thickness_std, from the seed domain.seed, pdem.seeding.lognormal_thickness);
    file (ice.thickness_file sampled at the centroids, placed by [geo],
    pdem.forcing.scalar.sample_scalar; a ForcingError naming the file when it does
    not cover a floe). index, n_total: the floes are those of the given indices in a
    field of n_total floes (a rank's part, initial_part): lognormal draws the whole
    field's n_total values and takes theirs, the same bits as for the whole field."""
    ice = cfg.ice
    n = len(x)
    if ice.thickness_law == "constant":
        return np.full(n, float(ice.thickness))
    if ice.thickness_law == "lognormal":
        if index is None:
            return lognormal_thickness(n, ice.thickness, ice.thickness_std, cfg.domain.seed)
        return lognormal_thickness(int(n_total), ice.thickness, ice.thickness_std,
                                   cfg.domain.seed)[index]
    from pdem.forcing.scalar import sample_scalar

    g = cfg.geo
    return sample_scalar(ice.thickness_file, ice.thickness_variable, x, y, crs=g.crs,
                         origin_lonlat=tuple(g.origin_lonlat), start_date=g.start_date)


def basin_walls(cfg: Config) -> Walls:
    """The walls named by domain.walls around the basin [0, Lx] x [0, Ly], moving at
    domain.wall_velocity_<side> (m/s)."""
    lx, ly = cfg.domain.size
    return box((0.0, 0.0, lx, ly), sides=cfg.domain.walls,
               velocities=cfg.domain.wall_velocities())


#: The elastic-contact energy cases of docs/model.md §5 (issue 15): 30 km squares,
#: 0.25 m thick.
ENERGY_CASES = ("headon", "offset", "three")


def energy_collision(kind: str, gap: float, side: float = 30e3) -> FloeSet:
    """The floes of an elastic-contact energy case (docs/model.md §5, tests/test_energy.py,
    benchmarks/contact_energy.py), `gap` m between the faces at t = 0. headon: two
    squares closing at u = 0.15 and -0.10 m/s (v = 0.02 m/s for both); offset: the
    same with B raised by 0.6 of a side (a contact off the line of centres: both floes
    spin); three: B at rest between A (0.15 m/s) and C (-0.10 m/s), raised by 0.1 and
    0.2 of a side (B is struck, squeezed and struck again)."""
    a = side

    def square(x0: float, y0: float) -> np.ndarray:
        return np.array([[x0, y0], [x0 + a, y0], [x0 + a, y0 + a], [x0, y0 + a]])

    if kind == "headon":
        polys, u = [square(0, 0), square(a + gap, 0)], [0.15, -0.10]
    elif kind == "offset":
        polys, u = [square(0, 0), square(a + gap, 0.6 * a)], [0.15, -0.10]
    elif kind == "three":
        polys = [square(0, 0), square(a + gap, 0.1 * a), square(2 * (a + gap), 0.2 * a)]
        u = [0.15, 0.0, -0.10]
    else:
        raise ValueError(f"energy_collision: unknown case {kind!r}; one of {ENERGY_CASES}")
    f = FloeSet.from_field(field_from_polygons(polys, thickness=0.25), density=920.0)
    f.u[:] = u
    f.v[:] = 0.02
    return f


def land_polygons(cfg: Config) -> tuple[list, dict]:
    """The land of land.path in the model plane of cfg.geo, clipped to the basin
    [0, Lx] x [0, Ly]: (shapely Polygons, the reader's report; pdem.landfile)."""
    from pdem.geo import ModelPlane
    from pdem.landfile import read_land

    plane = None if cfg.land.crs == "model" else ModelPlane.from_config(cfg.geo)
    lx, ly = cfg.domain.size
    return read_land(cfg.land.path, plane, (0.0, 0.0, lx, ly), crs=cfg.land.crs)


def land_from_config(cfg: Config) -> tuple[Land | None, list, dict]:
    """(pdem.land.Land of land.path in pieces of land.max_piece_size, its polygons, the
    reader's report); (None, [], {}) without land.path. Along a periodic axis
    (domain.periodic) the land is continued across the seam (pdem.periodic.
    periodic_land), and so are the polygons returned."""
    if not cfg.land.path:
        return None, [], {}
    polygons, report = land_polygons(cfg)
    polygons = periodic_land(polygons, periods(cfg))
    land = Land.from_polygons(polygons, cfg.land.max_piece_size, source=cfg.land.path)
    return land, polygons, report


#: Parts of a clipped floe smaller than this fraction of the floe are dropped (slivers
#: along the coast that would set a tiny time step).
CLIP_KEEP_FRACTION = 1e-3


def clip_to_ocean(floes: FloeSet, polygons: list, source: str) -> tuple[FloeSet, dict]:
    """The floes with the land polygons cut out of them (land.initial_floes = "clip"):
    a floe clear of land stays as it is, a floe on land becomes the convex pieces of
    its ocean part (pdem.geometry.field_from_polygons; parts below CLIP_KEEP_FRACTION
    of the floe dropped), each with the floe's thickness and velocity, at rest in
    rotation; floe ids and gids are renumbered in order. Returns (floes, report: the
    floes clipped and removed, the area removed in m^2)."""
    import shapely

    from pdem.geometry import field_from_polygons

    report = {"clipped": 0, "removed": 0, "area_removed": 0.0}
    if not polygons or floes.n == 0:
        return floes, report
    land = shapely.union_all(polygons)
    shapely.prepare(land)
    verts = floes.world_vertices()
    shapes = [shapely.Polygon(verts[floes.offsets[i]:floes.offsets[i + 1]])
              for i in range(floes.n)]
    hit = shapely.intersects(land, shapes)
    parts, owner = [], []
    for i, poly in enumerate(shapes):
        if not hit[i] or shapely.area(shapely.intersection(land, poly)) <= 0.0:
            parts.append(poly)
            owner.append(i)
            continue
        ocean = shapely.difference(poly, land)
        kept = [g for g in getattr(ocean, "geoms", [ocean]) if isinstance(g, shapely.Polygon)
                and g.area > CLIP_KEEP_FRACTION * poly.area]
        report["clipped"] += 1
        report["removed"] += not kept
        report["area_removed"] += poly.area - sum(g.area for g in kept)
        for g in kept:
            parts.append(shapely.Polygon(g.exterior))  # a floe holding an islet: filled
            owner.append(i)
    owner = np.asarray(owner, dtype=np.int64)
    field = field_from_polygons(parts, thickness=floes.h[owner], source=source)
    out = FloeSet.from_field(field, density=floes.density)
    src = owner[field.floe_id]  # floe_id: the input polygon of each convex piece
    out.u[:] = floes.u[src]
    out.v[:] = floes.v[src]
    return out, report


def check_clear_of_land(floes: FloeSet, polygons: list, source: str,
                        tolerance: float = 1e-9) -> None:
    """GeometryError naming ``source`` and the first floe whose footprint overlaps the
    land polygons by more than ``tolerance`` of its area (initial floes must lie in
    the ocean; the seeded fields do by construction)."""
    if not polygons or floes.n == 0:
        return
    import shapely

    from pdem.geometry import GeometryError

    land = shapely.union_all(polygons)
    shapely.prepare(land)
    verts = floes.world_vertices()
    polys = [shapely.Polygon(verts[floes.offsets[i]:floes.offsets[i + 1]])
             for i in range(floes.n)]
    hit = np.flatnonzero(shapely.intersects(land, polys))
    for i in hit:
        share = shapely.area(shapely.intersection(land, polys[i])) / floes.area[i]
        if share > tolerance:
            raise GeometryError(source, int(floes.gid[i]),
                                f"lies {share:.3g} of its area on land (land.path = "
                                f"{source!r}; move the floes or seed the ocean only, with "
                                f"domain.concentration)", "floe")
