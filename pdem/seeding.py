"""Initial floe fields that fill the ocean part of a basin (basin minus land).

:func:`ocean_field` tessellates the ocean with a power (Laguerre) diagram and
shrinks each cell about its centroid to its floe's area: floe areas follow a
truncated power law (number density n(A) ~ A^-alpha on [A_min, A_max],
pdem.fsd) or the uniform-site Voronoi field of pdem.geometry.voronoi_field, at a
target concentration (total floe area over ocean area). Every floe is one convex
polygon inside its own cell and clear of land, so no floe overlaps another or
land. :func:`fit_power_law` is the maximum-likelihood exponent of the same law;
:func:`lognormal_thickness` draws thicknesses. Model and references:
docs/seeding.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import shapely

from pdem.fsd import (
    SeedingError,
    check_law,
    fit_power_law,
    inverse_cdf,
    power_law_mean,
    power_law_sample,
)
from pdem.geometry import (
    REL_TOL,
    FloeField,
    _csr_orient_clean,
    _serpentine_order,
    csr_from_list,
    csr_mass_properties,
    csr_take,
    shared_edges,
)
from pdem.kernels import seeding as ks
from pdem.laguerre import Bases, Dry, PowerDiagram, capacity_diagram, ocean_areas, polygonal

__all__ = [
    "SIZE_LAWS",
    "SeedingError",
    "basin_ocean",
    "fit_power_law",
    "lognormal_thickness",
    "ocean_field",
    "power_law_mean",
    "power_law_sample",
]

SIZE_LAWS = ("uniform", "power_law")

#: Relative tolerance on the concentration: the generator gets within it or fails.
CONCENTRATION_TOL = 2e-3
#: Disc area of the first placement, as a fraction of its cell's share of the ocean.
DISC_FILL = 0.7
#: Relative error to which each cell's ocean part holds its share: (1 - C) / 2,
#: within these bounds (every cell then holds its floe, A_i <= C share_i / C_eff).
CAPACITY_TOL = (0.005, 0.05)
#: Most raster centres of the disc placement.
MAX_RASTER = 3_000_000
#: Field builds (each with the areas drawn to make up the last one's shortfall), at most.
MAX_PASSES = 4
#: Uniform law: floes smaller than this fraction of the mean floe area are dropped.
UNIFORM_SCRAP = 0.01


# ----------------------------------------------------------------------------
# thickness


def lognormal_thickness(n: int, mean: float, std: float, seed: int) -> np.ndarray:
    """n thicknesses (m) from the lognormal law of the given mean and standard
    deviation (m): sigma^2 = log(1 + std^2/mean^2), mu = log(mean) - sigma^2/2,
    drawn from numpy.random.default_rng([seed, 1]) (a stream apart from the
    field's geometry)."""
    m, s = float(mean), float(std)
    if not (math.isfinite(m) and m > 0):
        raise SeedingError(f"thickness mean = {mean!r}: must be positive and finite (m)")
    if not (math.isfinite(s) and s > 0):
        raise SeedingError(f"thickness std = {std!r}: must be positive and finite (m)")
    sigma2 = math.log1p((s / m) ** 2)
    mu = math.log(m) - 0.5 * sigma2
    return np.random.default_rng([int(seed), 1]).lognormal(mu, math.sqrt(sigma2), int(n))


# ----------------------------------------------------------------------------
# the ocean


def basin_ocean(bounds: Sequence[float], land: Sequence[Any] | None = None) -> Any:
    """The ocean: the basin box (xmin, ymin, xmax, ymax) (m) minus the union of the
    land polygons (shapely Polygons or MultiPolygons in the model plane; invalid
    ones repaired with shapely.make_valid): a Polygon or MultiPolygon, islands as
    holes. Raises SeedingError when the land covers the whole basin."""
    x0, y0, x1, y1 = (float(b) for b in bounds)
    basin = shapely.box(x0, y0, x1, y1)
    if not land:
        return basin
    parts = []
    for k, g in enumerate(land):
        if not isinstance(g, shapely.Geometry) or shapely.get_type_id(g) not in (3, 6):
            raise SeedingError(f"land {k}: {type(g).__name__} is not a shapely Polygon or "
                               f"MultiPolygon")
        parts.append(g if g.is_valid else polygonal(shapely.make_valid(g)))
    ocean = polygonal(shapely.difference(basin, shapely.union_all(parts)))
    if ocean.is_empty or ocean.area <= REL_TOL * basin.area:
        raise SeedingError(f"land covers the whole basin {(x0, y0, x1, y1)}: no ocean left")
    return ocean


def _check_ocean(ocean: Any, bounds: Any) -> tuple[Any, tuple[float, float, float, float]]:
    if not isinstance(ocean, shapely.Geometry) or shapely.get_type_id(ocean) not in (3, 6):
        raise SeedingError(f"ocean: {type(ocean).__name__} is not a shapely Polygon or "
                           f"MultiPolygon")
    if not ocean.is_valid:
        ocean = polygonal(shapely.make_valid(ocean))
    if ocean.is_empty or not ocean.area > 0:
        raise SeedingError("ocean: empty or of zero area")
    box = tuple(float(b) for b in (ocean.bounds if bounds is None else bounds))
    x0, y0, x1, y1 = box
    if not (np.isfinite(box).all() and x1 > x0 and y1 > y0):
        raise SeedingError(f"bounds = {bounds!r}: must be finite (xmin, ymin, xmax, ymax)")
    if shapely.area(shapely.difference(ocean, shapely.box(*box))) > REL_TOL * ocean.area:
        raise SeedingError(f"ocean: extends beyond the bounds {box}")
    return ocean, box


def _rings_csr(ocean: Any) -> tuple[np.ndarray, np.ndarray]:
    rings = [shapely.get_coordinates(r)[:-1] for p in shapely.get_parts(ocean)
             for r in shapely.get_rings(p)]
    return csr_from_list(rings)


def _wet_parts(ocean: Any, box, x: np.ndarray, y: np.ndarray, comm: Any = None):
    """Which connected part of the ocean holds each site; the union of the parts
    that hold one (the wet ocean: a part without a site stays open water); the land
    of the box around it (a Dry, or None; its queries shared over comm); the parts'
    areas (m^2)."""
    parts = [p for p in shapely.get_parts(ocean) if shapely.get_type_id(p) == 3]
    comp = np.full(len(x), -1)
    for k, p in enumerate(parts):
        comp[(comp < 0) & shapely.contains_xy(p, x, y)] = k
    if (comp < 0).any():  # on a part's edge at the raster's precision: the nearest part
        pts = shapely.points(x[comp < 0], y[comp < 0])
        comp[comp < 0] = np.argmin(np.stack([shapely.distance(p, pts) for p in parts]), axis=0)
    held = np.unique(comp)
    wet = ocean if len(held) == len(parts) else shapely.union_all([parts[k] for k in held])
    dry = polygonal(shapely.difference(shapely.box(*box), wet))
    tile = 2.0 * math.sqrt((box[2] - box[0]) * (box[3] - box[1]) / len(x))
    dry = None if dry.is_empty or dry.area <= 0 else Dry(dry, box, tile, comm)
    part_area = np.array([parts[k].area if k in held else 0.0 for k in range(len(parts))])
    return comp, wet, dry, part_area


# ----------------------------------------------------------------------------
# sites


def _raster(ocean: Any, box, spacing: float, cap: float):
    """The free distance (m) of the centres of a raster of the box to the coast,
    capped at cap (-1 off the ocean); its spacing (at least `spacing`), nx, ny."""
    x0, y0, x1, y1 = box
    s = max(spacing, math.sqrt((x1 - x0) * (y1 - y0) / MAX_RASTER))
    nx = max(math.ceil((x1 - x0) / s), 1)
    ny = max(math.ceil((y1 - y0) / s), 1)
    roff, rverts = _rings_csr(ocean)
    inside = np.empty(nx * ny, dtype=np.bool_)
    ks.raster_inside(roff, rverts, x0, y0, s, nx, ny, inside)
    free = np.full(nx * ny, float(cap))
    ks.raster_coast_distance(roff, rverts, x0, y0, s, nx, ny, float(cap), free)
    free[~inside] = -1.0
    return free, s, nx, ny


def _uniform_points(ocean: Any, n: int, rng: np.random.Generator) -> np.ndarray:
    """n points uniform in the ocean (m), by rejection from its bounding box."""
    x0, y0, x1, y1 = ocean.bounds
    shapely.prepare(ocean)
    frac = ocean.area / ((x1 - x0) * (y1 - y0))
    out = np.empty((0, 2))
    while len(out) < n:
        m = int((n - len(out)) / frac * 1.2) + 16
        p = rng.random((m, 2)) * np.array([x1 - x0, y1 - y0]) + np.array([x0, y0])
        out = np.concatenate([out, p[shapely.contains_xy(ocean, p[:, 0], p[:, 1])]])
    return out[:n]


# ----------------------------------------------------------------------------
# the generator


def ocean_field(
    ocean: Any,
    concentration: float,
    *,
    size_law: str = "uniform",
    n_floes: int | None = None,
    mean_floe_area: float | None = None,
    exponent: float = 1.75,
    min_area: float | None = None,
    max_area: float | None = None,
    seed: int = 0,
    thickness: float | Callable[[np.ndarray, np.ndarray], Any] = 1.0,
    bounds: tuple[float, float, float, float] | None = None,
    comm: Any = None,
) -> FloeField:
    """A field of convex floes filling ``ocean`` (a shapely Polygon or MultiPolygon
    in m; holes are islands) at ``concentration`` C in (0, 1): total floe area over
    ocean area, met to 0.2 % (else a SeedingError).

    ``size_law = "uniform"``: the Voronoi cells of sites uniform in the ocean, all
    shrunk by one factor (pdem.geometry.voronoi_field's field, with land): give
    ``n_floes`` or ``mean_floe_area`` (m^2 of ice: n = C A_ocean / mean).
    ``"power_law"``: floe areas drawn from n(A) ~ A^-exponent on [min_area,
    max_area] (m^2; pdem.fsd) until they add up to C A_ocean; sites placed as
    discs, largest first, without overlap; the power diagram whose weights give
    each cell the share A_i / C of the ocean; each floe its cell shrunk to A_i.

    A cell that meets land gives its part clear of land (cut by lines along the
    coast, pdem.laguerre.clear_of_land); a floe that cannot reach its area there
    comes out smaller, and the field is rebuilt with more floes until the
    concentration is met. Details, choices and references: docs/seeding.md.

    Same ``seed``: the same bits. ``thickness`` (m): a number, or a function of the
    floe centroids (x, y arrays, m) giving one thickness per floe. ``bounds``: the
    domain (default: the ocean's bounding box). Floes are numbered along serpentine
    rows (as voronoi_field); floe_id = element index.

    ``comm`` (an MPI communicator; None: this process alone): every rank of it calls
    this with the same arguments and gets the same field, bit for bit the one-rank
    field; the power diagrams' cells and the shapely work on the cells near land,
    most of the set-up, are shared among the ranks (pdem.laguerre.PowerDiagram, Dry).
    """
    ocean, box = _check_ocean(ocean, bounds)
    c = float(concentration)
    if not (math.isfinite(c) and 0.0 < c < 1.0):
        raise SeedingError(f"concentration = {concentration!r}: must be in (0, 1)")
    if size_law not in SIZE_LAWS:
        raise SeedingError(f"size_law = {size_law!r}: must be one of {', '.join(SIZE_LAWS)}")
    shapely.prepare(ocean)
    a_ocean = float(ocean.area)
    ss_area, ss_place = np.random.SeedSequence(int(seed)).spawn(2)
    if size_law == "uniform":
        offsets, verts = _uniform(ocean, box, a_ocean, c, n_floes, mean_floe_area, ss_place,
                                  comm)
    else:
        if min_area is None or max_area is None:
            raise SeedingError("size_law = 'power_law' needs min_area and max_area (m^2)")
        alpha, lo, hi = check_law(exponent, min_area, max_area)
        if hi > c * a_ocean:
            raise SeedingError(f"max_area = {hi:g} m^2 exceeds the ice area C A_ocean = "
                               f"{c * a_ocean:g} m^2")
        offsets, verts = _power(ocean, box, a_ocean, c, alpha, lo, hi, ss_area, ss_place,
                                comm)
    tol = REL_TOL * max(box[2] - box[0], box[3] - box[1])
    offsets, verts, kept = _csr_orient_clean(offsets, verts, tol)
    if np.any(kept < 3):
        offsets, verts = csr_take(offsets, verts, kept >= 3)
    n = len(offsets) - 1
    if n == 0:
        raise SeedingError("no floe fits in the ocean")
    p = csr_mass_properties(offsets, verts)
    order = _serpentine_order(np.stack([p["cx"], p["cy"]], axis=1), box[0], box[1],
                              math.sqrt(a_ocean / n))
    offsets, verts = csr_take(offsets, verts, order)
    cx, cy = p["cx"][order], p["cy"][order]
    if callable(thickness):
        th = np.asarray(thickness(cx.copy(), cy.copy()), dtype=np.float64)
        if th.shape != (n,):
            raise SeedingError(f"thickness function gave shape {th.shape}, expected ({n},)")
    else:
        th = np.full(n, float(thickness))
    if not (np.isfinite(th).all() and (th > 0).all()):
        raise SeedingError("thickness must be positive and finite")
    ei, ej, p0, p1 = shared_edges(offsets, verts, tol)
    return FloeField(bounds=box, offsets=offsets, verts=verts, thickness=th,
                     floe_id=np.arange(n, dtype=np.int64), edge_i=ei, edge_j=ej, edge_p0=p0,
                     edge_p1=p1, seed=int(seed), tol=tol,
                     source=f"ocean_field({size_law}, seed={int(seed)})")


def _check_concentration(s: float, total: float, c: float) -> None:
    if abs(s - total) > CONCENTRATION_TOL * total:
        raise SeedingError(f"concentration = {c:g}: reached only {c * s / total:.5g} (the "
                           f"coasts or the largest floes leave too little room; take a "
                           f"lower concentration or smaller floes)")


def _uniform(ocean, box, a_ocean, c, n_floes, mean_floe_area, ss, comm=None):
    """The uniform law: Voronoi cells of uniform sites, shrunk by one factor f on
    their ocean areas, f set (secant steps) so that the floes add up to C A_ocean."""
    if (n_floes is None) == (mean_floe_area is None):
        raise SeedingError("size_law = 'uniform' needs exactly one of n_floes and "
                           "mean_floe_area")
    if mean_floe_area is not None:
        m = float(mean_floe_area)
        if not (math.isfinite(m) and m > 0):
            raise SeedingError(f"mean_floe_area = {mean_floe_area!r}: must be positive (m^2)")
        n = max(round(c * a_ocean / m), 1)
    else:
        n = int(n_floes)
        if n < 1:
            raise SeedingError(f"n_floes = {n_floes!r}: must be at least 1")
    pts = _uniform_points(ocean, n, np.random.default_rng(ss))
    x, y = pts[:, 0].copy(), pts[:, 1].copy()
    _, _, dry, _ = _wet_parts(ocean, box, x, y, comm)
    pd = PowerDiagram(x, y, np.zeros(n), box, comm)
    o, coastal = ocean_areas(pd, dry)
    bases = Bases(pd, coastal, dry)
    share = o[bases.cell]
    total = c * a_ocean
    scrap = UNIFORM_SCRAP * total / n
    f = c
    for _ in range(20):
        off, verts, got = bases.shrunk(f * share)
        keep = got >= scrap
        s = float(got[keep].sum())
        if abs(s - total) <= 0.1 * CONCENTRATION_TOL * total:
            break
        room = float(got[keep & (got < bases.area)].sum())
        if room <= 0:
            break
        f *= 1.0 + (total - s) / room
    _check_concentration(s, total, c)
    return csr_take(off, verts, keep)


def _draw_areas(ss, total, alpha, lo, hi):
    """Areas drawn in turn (chunks of 4096 from one Generator: the first k are the
    same whatever the total) until they add up to `total`; the last is cut to the
    remainder when that is at least `lo`, else left out."""
    rng = np.random.default_rng(ss)
    chunks = []
    s = 0.0
    while s < total:
        a = inverse_cdf(rng.random(4096), alpha, lo, hi)
        chunks.append(a)
        s += float(a.sum())
    a = np.concatenate(chunks)
    cum = np.cumsum(a)
    k = int(np.searchsorted(cum, total))
    rest = total - (cum[k - 1] if k > 0 else 0.0)
    return np.concatenate([a[:k], [rest]]) if rest >= lo else a[:k].copy()


def _power(ocean, box, a_ocean, c, alpha, lo, hi, ss_area, ss_place, comm=None):
    """The power law: areas drawn, placed as discs, a capacity-constrained power
    diagram, each cell shrunk to its area; rebuilt with the shortfall added to the
    areas drawn until the concentration is met (MAX_PASSES builds at most)."""
    total = c * a_ocean
    r_small = math.sqrt(DISC_FILL * lo / (c * math.pi))
    r_big = math.sqrt(DISC_FILL * hi / (c * math.pi))
    raster = _raster(ocean, box, 0.5 * r_small, 1.05 * r_big)
    want = total
    best = None
    for _ in range(MAX_PASSES):
        areas = _draw_areas(ss_area, want, alpha, lo, hi)
        areas = areas[np.argsort(-areas, kind="stable")]
        rng = np.random.default_rng(ss_place)
        radii = np.sqrt(DISC_FILL * areas * (a_ocean / areas.sum()) / math.pi)
        x, y, r = _place(radii, raster, box, ocean, rng)
        comp, _, dry, part_area = _wet_parts(ocean, box, x, y, comm)
        share = areas * (part_area[comp] / np.bincount(comp, areas)[comp])
        tol = min(max(0.5 * (1.0 - c), CAPACITY_TOL[0]), CAPACITY_TOL[1])
        _, pd, _, coastal, _ = capacity_diagram(x, y, r * r, box, share, dry, tol, comm)
        bases = Bases(pd, coastal, dry)
        off, verts, got = bases.shrunk(areas[bases.cell])
        keep = got >= lo
        s = float(got[keep].sum())
        if best is None or abs(s - total) < abs(best[0] - total):
            best = (s, *csr_take(off, verts, keep))
        if abs(s - total) <= CONCENTRATION_TOL * total:
            break
        want += total - s
    s, off, verts = best
    _check_concentration(s, total, c)
    return off, verts


def _place(radii, raster, box, ocean, rng):
    """Disc centres (m) placed largest first (radii sorted descending) on the raster
    (pdem.kernels.seeding.place_discs), and the radii they got (m)."""
    free0, s, nx, ny = raster
    free = free0.copy()
    n = len(radii)
    u = rng.random(max(64 * n, 4096))
    x, y, r = np.empty(n), np.empty(n), np.empty(n)
    ks.place_discs(radii, free, box[0], box[1], s, nx, ny, u, 2000, x, y, r)
    lost = r < 0
    if lost.any():  # no room left anywhere: any ocean point, weight 0
        pts = _uniform_points(ocean, int(lost.sum()), rng)
        x[lost], y[lost], r[lost] = pts[:, 0], pts[:, 1], 0.0
    return x, y, r
