"""Convex polygons, floe fields and prisms.

Polygons are float64 arrays (n, 2) in metres, convex, counter-clockwise (CCW),
without a repeated closing vertex. A set of polygons is CSR: ``offsets``
(int64, N+1) and ``verts`` (float64, (offsets[-1], 2)). See docs/geometry.md.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely import STRtree

from pdem.kernels import polygon as kp

#: Relative tolerance: vertices closer than REL_TOL * L (L the extent of the
#: field) are merged, vertices within it of the line through their neighbours
#: are dropped, faces within it of each other are shared.
REL_TOL = 1e-9
#: Relative area below which a polygon counts as degenerate (times its bbox diagonal^2).
REL_MIN_AREA = 1e-10
#: Relative overlap area (of the smaller polygon) above which two inputs overlap.
REL_OVERLAP = 1e-9


class GeometryError(ValueError):
    """Bad input geometry; names the source, the polygon/feature index and the problem."""

    def __init__(self, source: str, index: Any, problem: str, label: str = "polygon"):
        self.source = source
        self.index = index
        self.problem = problem
        where = f"{label} {index}: " if index is not None else ""
        super().__init__(f"{source}: {where}{problem}")


# ----------------------------------------------------------------------------
# single-polygon helpers


def _one(poly: Any) -> tuple[np.ndarray, np.ndarray]:
    v = np.ascontiguousarray(poly, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 1:
        raise ValueError(f"polygon must be an (n, 2) array, got shape {v.shape}")
    return np.array([0, v.shape[0]], dtype=np.int64), v


def _mass(poly: Any) -> tuple[float, float, float, float, float]:
    off, v = _one(poly)
    return kp.poly_mass_properties(v, off[0], off[1])


def signed_area(poly: Any) -> float:
    """Signed area (m^2), positive for a CCW polygon."""
    return float(_mass(poly)[0])


def polygon_area(poly: Any) -> float:
    """Area (m^2) of a simple polygon, either orientation."""
    return abs(signed_area(poly))


def polygon_centroid(poly: Any) -> np.ndarray:
    """Centroid (m) of a simple polygon, shape (2,)."""
    _, cx, cy, _, _ = _mass(poly)
    return np.array([cx, cy])


def polygon_polar_moment(poly: Any) -> float:
    """Polar second moment of area about the centroid, J = ∫(x²+y²)dA (m^4).

    Per unit areal density: a prism of density rho and thickness h has moment
    of inertia rho * h * J about its vertical centroid axis.
    """
    return abs(float(_mass(poly)[3]))


def bounding_radius(poly: Any, center: Any = None) -> float:
    """Largest vertex distance (m) from ``center`` (default: the centroid)."""
    v = np.asarray(poly, dtype=np.float64)
    c = polygon_centroid(v) if center is None else np.asarray(center, dtype=np.float64)
    return float(np.sqrt(((v - c) ** 2).sum(axis=1).max()))


def _default_tol(v: np.ndarray) -> float:
    ext = float(np.max(v.max(axis=0) - v.min(axis=0))) if len(v) else 0.0
    return REL_TOL * ext


def is_ccw(poly: Any) -> bool:
    """True when the polygon winds counter-clockwise (positive signed area)."""
    return signed_area(poly) > 0.0


def is_convex(poly: Any, tol: float | None = None) -> bool:
    """True when the polygon is convex (either orientation), allowing vertices
    within ``tol`` (m; default 1e-9 times its extent) of collinear."""
    v = orient_ccw(poly)
    t = _default_tol(v) if tol is None else float(tol)
    return bool(kp.poly_is_convex_ccw(v, 0, v.shape[0], t))


def orient_ccw(poly: Any) -> np.ndarray:
    """A copy of the polygon in counter-clockwise order (float64 (n, 2))."""
    v = np.array(poly, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 2:
        raise ValueError(f"polygon must be an (n, 2) array, got shape {v.shape}")
    if len(v) >= 3 and signed_area(v) < 0.0:
        v = v[::-1].copy()
    return v


# ----------------------------------------------------------------------------
# CSR helpers


def csr_from_list(polys: Sequence[Any]) -> tuple[np.ndarray, np.ndarray]:
    """CSR (offsets, verts) from a list of (n_i, 2) arrays."""
    counts = np.array([len(p) for p in polys], dtype=np.int64)
    offsets = np.zeros(len(polys) + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    if len(polys):
        verts = np.ascontiguousarray(np.concatenate([np.asarray(p, float) for p in polys]))
    else:
        verts = np.zeros((0, 2))
    return offsets, verts.reshape(-1, 2).astype(np.float64)


def csr_take(offsets: np.ndarray, verts: np.ndarray, indices: Any) -> tuple[np.ndarray, np.ndarray]:
    """The polygons ``indices`` (int array or boolean mask) of a CSR set, as a new CSR set."""
    offsets = np.asarray(offsets, dtype=np.int64)
    idx = np.arange(len(offsets) - 1)[indices] if np.asarray(indices).dtype == bool else indices
    idx = np.asarray(idx, dtype=np.int64).reshape(-1)
    counts = np.diff(offsets)[idx]
    new_off = np.zeros(len(idx) + 1, dtype=np.int64)
    np.cumsum(counts, out=new_off[1:])
    src = np.repeat(offsets[idx] - new_off[:-1], counts) + np.arange(new_off[-1])
    return new_off, np.ascontiguousarray(np.asarray(verts)[src])


def _csr_counts_ids(offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    counts = np.diff(offsets)
    return counts, np.repeat(np.arange(len(counts)), counts)


def csr_mass_properties(offsets: np.ndarray, verts: np.ndarray) -> dict[str, np.ndarray]:
    """Per polygon: ``area`` (m^2), ``cx``, ``cy`` (m), ``J`` (m^4, about the
    centroid), ``radius`` (m, bounding radius about the centroid)."""
    n = len(offsets) - 1
    out = {k: np.empty(n) for k in ("area", "cx", "cy", "J", "radius")}
    kp.csr_mass_properties(
        np.asarray(offsets, dtype=np.int64),
        np.ascontiguousarray(verts, dtype=np.float64),
        out["area"],
        out["cx"],
        out["cy"],
        out["J"],
        out["radius"],
    )
    return out


def _csr_orient_clean(
    offsets: np.ndarray, verts: np.ndarray, eps: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Orient every polygon CCW and drop near-duplicate and collinear vertices.

    Returns (offsets, verts, kept_count_before_rebuild) where polygons that
    collapsed below 3 vertices keep their count (< 3) for the caller to report.
    """
    n = len(offsets) - 1
    props = csr_mass_properties(offsets, verts)
    counts, pid = _csr_counts_ids(offsets)
    rev = props["area"] < 0.0
    idx = np.arange(len(verts))
    local = idx - offsets[pid]
    src = np.where(rev[pid], offsets[pid] + counts[pid] - 1 - local, idx)
    v = np.ascontiguousarray(verts[src])
    keep = np.ones(len(v), dtype=np.bool_)
    kept = np.empty(n, dtype=np.int64)
    kp.csr_clean_mask(offsets, v, float(eps), keep, kept)
    new_off = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(kept, out=new_off[1:])
    return new_off, np.ascontiguousarray(v[keep]), kept


# ----------------------------------------------------------------------------
# shared edges


def shared_edges(
    offsets: np.ndarray, verts: np.ndarray, tol: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Faces shared by pairs of convex CCW polygons with disjoint interiors.

    Two polygons i < j share a face when an edge of j lies within ``tol`` (m)
    of the line of an edge of i, runs the opposite way, and the two overlap by
    more than ``tol``; a pair touching at a point shares nothing. Candidates come
    from an STRtree of the bounding boxes grown by ``tol`` (O(N)).

    Returns ``edge_i, edge_j`` (int64, sorted by (i, j)) and ``p0, p1`` ((E, 2),
    m): the overlap segment, traversed along i's CCW boundary (i on the left,
    j on the right). Each endpoint is a vertex of i, or of j where i has none
    within ``tol``; for Voronoi neighbours both are the common vertices.
    """
    offsets = np.asarray(offsets, dtype=np.int64)
    verts = np.ascontiguousarray(verts, dtype=np.float64)
    n = len(offsets) - 1
    empty = np.zeros(0, dtype=np.int64)
    if n < 2:
        return empty, empty.copy(), np.zeros((0, 2)), np.zeros((0, 2))
    b = np.empty((n, 4))
    kp.csr_bounds(offsets, verts, b)
    boxes = shapely.box(b[:, 0] - tol, b[:, 1] - tol, b[:, 2] + tol, b[:, 3] + tol)
    qi, qj = STRtree(boxes).query(boxes)
    m = qi < qj
    qi = qi[m].astype(np.int64)
    qj = qj[m].astype(np.int64)
    order = np.lexsort((qj, qi))
    qi = np.ascontiguousarray(qi[order])
    qj = np.ascontiguousarray(qj[order])
    found = np.zeros(len(qi), dtype=np.bool_)
    p0 = np.zeros((len(qi), 2))
    p1 = np.zeros((len(qi), 2))
    kp.csr_shared_edges(offsets, verts, qi, qj, float(tol), found, p0, p1)
    return qi[found], qj[found], p0[found], p1[found]


# ----------------------------------------------------------------------------
# floe field


def _empty_i() -> np.ndarray:
    return np.zeros(0, dtype=np.int64)


def _empty_p() -> np.ndarray:
    return np.zeros((0, 2), dtype=np.float64)


@dataclass
class FloeField:
    """A set of convex floe elements in world coordinates (m), CSR.

    bounds: (xmin, ymin, xmax, ymax) of the domain (m). thickness (m) and
    floe_id (the floe a convex piece belongs to) are per element. The shared
    edges ``edge_i < edge_j`` with endpoints ``edge_p0 -> edge_p1`` (m) are the
    faces that freeze into bonds (for a shrunk Voronoi field: the faces of
    the unshrunk tessellation). ``tol`` (m) is the tolerance used to clean
    vertices and find the shared edges; ``seed`` the generator seed, if any.
    ``parent`` (int64, per element; default: floe_id) is the input feature a floe
    comes from: the parts of a MultiPolygon feature are floes of one parent.
    """

    bounds: tuple[float, float, float, float]
    offsets: np.ndarray
    verts: np.ndarray
    thickness: np.ndarray
    floe_id: np.ndarray
    edge_i: np.ndarray = field(default_factory=_empty_i)
    edge_j: np.ndarray = field(default_factory=_empty_i)
    edge_p0: np.ndarray = field(default_factory=_empty_p)
    edge_p1: np.ndarray = field(default_factory=_empty_p)
    seed: int | None = None
    tol: float = 0.0
    source: str = "<field>"
    parent: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.bounds = tuple(float(b) for b in self.bounds)
        self.offsets = np.ascontiguousarray(self.offsets, dtype=np.int64)
        self.verts = np.ascontiguousarray(self.verts, dtype=np.float64).reshape(-1, 2)
        n = len(self.offsets) - 1
        self.thickness = np.ascontiguousarray(
            np.broadcast_to(np.asarray(self.thickness, dtype=np.float64), (n,))
        )
        self.floe_id = np.ascontiguousarray(self.floe_id, dtype=np.int64)
        self.edge_i = np.ascontiguousarray(self.edge_i, dtype=np.int64)
        self.edge_j = np.ascontiguousarray(self.edge_j, dtype=np.int64)
        self.edge_p0 = np.ascontiguousarray(self.edge_p0, dtype=np.float64).reshape(-1, 2)
        self.edge_p1 = np.ascontiguousarray(self.edge_p1, dtype=np.float64).reshape(-1, 2)
        if self.offsets[0] != 0 or self.offsets[-1] != len(self.verts):
            raise ValueError("offsets must start at 0 and end at len(verts)")
        if np.any(np.diff(self.offsets) < 3):
            raise ValueError("every polygon needs at least 3 vertices")
        if self.floe_id.shape != (n,):
            raise ValueError(f"floe_id must have shape ({n},), got {self.floe_id.shape}")
        self.parent = np.ascontiguousarray(
            self.floe_id if self.parent is None else self.parent, dtype=np.int64).copy()
        if self.parent.shape != (n,):
            raise ValueError(f"parent must have shape ({n},), got {self.parent.shape}")
        e = len(self.edge_i)
        if not (self.edge_j.shape == (e,) and self.edge_p0.shape == (e, 2) == self.edge_p1.shape):
            raise ValueError("edge_i, edge_j, edge_p0, edge_p1 must have matching lengths")

    @property
    def n(self) -> int:
        """Number of convex elements."""
        return len(self.offsets) - 1

    @property
    def n_floes(self) -> int:
        """Number of distinct floes (floe_id values)."""
        return len(np.unique(self.floe_id))

    @property
    def domain(self) -> tuple[float, float]:
        """Domain size (Lx, Ly) (m)."""
        x0, y0, x1, y1 = self.bounds
        return (x1 - x0, y1 - y0)

    @property
    def origin(self) -> tuple[float, float]:
        """Lower-left corner of the domain (m)."""
        return (self.bounds[0], self.bounds[1])

    @property
    def n_edges(self) -> int:
        """Number of shared edges."""
        return len(self.edge_i)

    def polygon(self, i: int) -> np.ndarray:
        """Vertices (n, 2) (m) of element i (a view)."""
        return self.verts[self.offsets[i] : self.offsets[i + 1]]

    def to_shapely(self) -> np.ndarray:
        """The elements as an object array of shapely Polygons."""
        _, pid = _csr_counts_ids(self.offsets)
        rings = shapely.linearrings(self.verts, indices=pid)
        return shapely.polygons(rings)

    def mass_properties(self) -> dict[str, np.ndarray]:
        """``csr_mass_properties`` of the elements."""
        return csr_mass_properties(self.offsets, self.verts)

    def areas(self) -> np.ndarray:
        """Element areas (m^2)."""
        return self.mass_properties()["area"]

    def concentration(self) -> float:
        """Ice concentration: total element area over domain area (0..1)."""
        lx, ly = self.domain
        return float(self.areas().sum() / (lx * ly))

    def edge_lengths(self) -> np.ndarray:
        """Lengths of the shared edges (m)."""
        return np.hypot(*(self.edge_p1 - self.edge_p0).T)

    def edge_same_floe(self) -> np.ndarray:
        """True for shared edges between pieces of one (concave) floe."""
        return self.floe_id[self.edge_i] == self.floe_id[self.edge_j]


def _check_domain(domain: Any, origin: Any) -> tuple[float, float, float, float]:
    lx, ly = (float(d) for d in domain)
    x0, y0 = (float(o) for o in origin)
    if not (np.isfinite([lx, ly, x0, y0]).all() and lx > 0 and ly > 0):
        raise ValueError(f"domain must be positive and finite, got {domain!r}, origin {origin!r}")
    return lx, ly, x0, y0


def _serpentine_order(pts: np.ndarray, x0: float, y0: float, row: float) -> np.ndarray:
    """Order of points along rows of height ``row`` (m), alternately left-right and right-left."""
    r = np.floor((pts[:, 1] - y0) / row)
    x = np.where(r % 2 == 0, pts[:, 0] - x0, x0 - pts[:, 0])
    return np.lexsort((x, r))


#: Clip every Voronoi cell with the domain (shapely.intersection), not only those that
#: cross its boundary (the reference for tests; same vertices, slower).
_CLIP_ALL = False


def _clip_cells(parts: np.ndarray, rect) -> tuple[np.ndarray, np.ndarray]:
    """The Voronoi cells clipped to the rectangle rect, and which lay inside it (these
    are not clipped: a cell's bounds inside the rectangle leave it as it is)."""
    if _CLIP_ALL:
        return shapely.intersection(parts, rect), np.zeros(len(parts), dtype=bool)
    x0, y0, x1, y1 = shapely.bounds(rect)
    b = shapely.bounds(parts)
    inside = (b[:, 0] >= x0) & (b[:, 1] >= y0) & (b[:, 2] <= x1) & (b[:, 3] <= y1)
    cells = parts.copy()
    cross = ~inside
    cells[cross] = shapely.intersection(parts[cross], rect)
    return cells, inside


def _as_clipped(coords: np.ndarray, offsets: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """The open rings (CSR) of the cells left unclipped, each started at its second
    vertex, as shapely.intersection (GEOS) writes a polygon it leaves whole, so the
    vertices are those of clipping every cell (tests/test_benchmark_fields.py)."""
    counts = np.diff(offsets)
    start = np.repeat(offsets[:-1], counts)
    k = np.arange(len(coords)) - start
    shift = np.repeat(inside.astype(np.int64), counts)
    src = start + (k + shift) % np.repeat(counts, counts)
    return coords[src]


#: voronoi_field(region=...): the seed points within this many mean floe widths of the
#: region or of the domain's boundary are tessellated (tests/test_field_parts.py).
PART_MARGIN = 8.0


def voronoi_field(
    domain: tuple[float, float] = (1000.0, 1000.0),
    n_floes: int | None = None,
    mean_area: float | None = None,
    thickness: float | np.ndarray = 1.0,
    seed: int = 0,
    shrink: float = 0.0,
    origin: tuple[float, float] = (0.0, 0.0),
    region: tuple[float, float, float, float] | None = None,
) -> FloeField:
    """A Voronoi tessellation of the rectangle origin + [0, Lx] x [0, Ly] (m).

    Seed points are uniform in the rectangle from ``numpy.random.default_rng(seed)``
    (same seed: bit-identical polygons), then numbered along serpentine rows about
    one mean floe width high, so floes close in number are close in space (memory
    locality in the contact kernels); cell i belongs to the i-th point in that order. Give
    exactly one of ``n_floes`` or ``mean_area`` (m^2; n = round(Lx*Ly/mean_area)).
    ``thickness`` (m): scalar or one per cell.

    ``shrink`` = s in [0, 1): every cell is scaled by (1 - s) about its
    centroid, so the concentration is (1 - s)^2 (for a target concentration C
    take s = 1 - sqrt(C)). The shared edges are those of the unshrunk tessellation.

    ``region`` = (x0, y0, x1, y1) (m): only the cells whose seed points lie in it
    (closed), in the whole field's order, each with the vertices of the whole field
    bit for bit and its index there as floe_id; the shared edges are those among
    them. All n seed points are drawn (cheap), but only those within PART_MARGIN
    mean floe widths of the region's x range (at any y) or of the domain's boundary
    are tessellated: a cell is made of the triangles about its seed (within a few
    widths), but GEOS's cells (where each ring starts) also depend on the order it
    built the triangulation in, by x, which needs every point of the x range, and on
    the hull and the frame of all the points, which the boundary's points fix
    (tests/test_field_parts.py checks the bits). A region of the full height costs
    its share of the whole build; a shorter one costs its x range's.
    """
    lx, ly, x0, y0 = _check_domain(domain, origin)
    if (n_floes is None) == (mean_area is None):
        raise ValueError("give exactly one of n_floes and mean_area")
    if mean_area is not None:
        if not (np.isfinite(mean_area) and mean_area > 0):
            raise ValueError(f"mean_area must be positive, got {mean_area!r}")
        n = round(lx * ly / float(mean_area))
    else:
        n = int(n_floes)
    if n < 1:
        raise ValueError(f"the field needs at least one floe, got n = {n}")
    s = float(shrink)
    if not (0.0 <= s < 1.0):
        raise ValueError(f"shrink must be in [0, 1), got {shrink!r}")
    th = np.broadcast_to(np.asarray(thickness, dtype=np.float64), (n,)).copy()
    if not (np.isfinite(th).all() and (th > 0).all()):
        raise ValueError("thickness must be positive and finite")

    rng = np.random.default_rng(seed)
    pts = rng.random((n, 2)) * np.array([lx, ly]) + np.array([x0, y0])
    pts = pts[_serpentine_order(pts, x0, y0, np.sqrt(lx * ly / n))]
    ids = np.arange(n, dtype=np.int64)  # the cells built, by index in the whole field
    support = None  # the seed points tessellated (None: all)
    if region is not None:
        rx0, ry0, rx1, ry1 = (float(v) for v in region)
        if not (np.isfinite([rx0, ry0, rx1, ry1]).all() and rx0 <= rx1 and ry0 <= ry1):
            raise ValueError(f"region must be finite (x0, y0, x1, y1) with x0 <= x1, y0 <= y1, "
                             f"got {region!r}")
        px, py = pts[:, 0], pts[:, 1]
        ids = np.flatnonzero((px >= rx0) & (px <= rx1) & (py >= ry0) & (py <= ry1))
        w = PART_MARGIN * np.sqrt(lx * ly / n)
        near = (px >= rx0 - w) & (px <= rx1 + w)  # the whole height: see the docstring
        near |= (px < x0 + w) | (px > x0 + lx - w) | (py < y0 + w) | (py > y0 + ly - w)
        del px, py
        if not near.all():
            support = np.flatnonzero(near)
        del near
    rect = shapely.box(x0, y0, x0 + lx, y0 + ly)
    sites = pts if support is None else pts[support]
    del pts
    if len(sites) == 1:
        cells, inside = np.array([rect])[ids], np.zeros(len(ids), dtype=bool)
    else:
        # the points as one line string: GEOS takes the (unique) coordinates of any
        # geometry, and builds no point objects for them (the cells are the same)
        vor = shapely.voronoi_polygons(shapely.linestrings(sites), extend_to=rect, ordered=True)
        parts = shapely.get_parts(vor)
        del vor  # the parts are copies: one set of cells held at a time
        if len(parts) != len(sites):
            raise RuntimeError(f"Voronoi tessellation gave {len(parts)} cells for "
                               f"{len(sites)} seeds")
        if region is not None:
            parts = parts[ids if support is None else np.searchsorted(support, ids)]
        cells, inside = _clip_cells(parts, rect)
        del parts
    del sites
    m = len(ids)
    th = th[ids]
    if len(cells) != m or not (shapely.get_type_id(cells) == 3).all():
        raise RuntimeError(f"Voronoi tessellation gave {len(cells)} cells for {m} seeds")
    coords, ring = shapely.get_coordinates(cells, return_index=True)  # no holes: the rings
    del cells
    # Drop each ring's closing vertex.
    last = np.r_[ring[1:] != ring[:-1], True]
    coords = coords[~last]
    ring = ring[~last]
    offsets = np.zeros(m + 1, dtype=np.int64)
    np.cumsum(np.bincount(ring, minlength=m), out=offsets[1:])
    if inside.any():
        coords = _as_clipped(coords, offsets, inside)
    tol = REL_TOL * max(lx, ly)
    offsets, verts, kept = _csr_orient_clean(offsets, np.ascontiguousarray(coords), tol)
    if np.any(kept < 3):
        bad = int(ids[np.flatnonzero(kept < 3)[0]])
        raise RuntimeError(f"Voronoi cell {bad} degenerated below 3 vertices")
    ei, ej, p0, p1 = shared_edges(offsets, verts, tol)
    if s > 0.0:
        props = csr_mass_properties(offsets, verts)
        _, pid = _csr_counts_ids(offsets)
        c = np.stack([props["cx"], props["cy"]], axis=1)[pid]
        verts = c + (1.0 - s) * (verts - c)
    return FloeField(
        bounds=(x0, y0, x0 + lx, y0 + ly),
        offsets=offsets,
        verts=verts,
        thickness=th,
        floe_id=ids,
        edge_i=ei,
        edge_j=ej,
        edge_p0=p0,
        edge_p1=p1,
        seed=seed,
        tol=tol,
        source=f"voronoi(seed={seed})",
    )


# ----------------------------------------------------------------------------
# user polygons


def _ring_from_input(item: Any, err: Any) -> np.ndarray:
    """Exterior ring (m, 2) without closing vertex, from a shapely Polygon or coordinates."""
    if isinstance(item, shapely.Geometry):
        if not isinstance(item, shapely.Polygon):
            raise err(f"geometry type {item.geom_type} is not a Polygon")
        if item.is_empty:
            raise err("empty polygon")
        if len(item.interiors) > 0:
            raise err(f"polygon has {len(item.interiors)} hole(s); holes are not supported")
        v = np.asarray(item.exterior.coords, dtype=np.float64)[:, :2]
    else:
        try:
            v = np.asarray(item, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise err(f"not a coordinate array ({exc})") from None
        if v.ndim != 2 or v.shape[1] < 2 or v.shape[0] == 0:
            raise err(f"coordinates must have shape (n, 2), got {v.shape}")
        v = v[:, :2]
    if not np.isfinite(v).all():
        raise err("non-finite coordinates")
    if len(v) > 1 and np.array_equal(v[0], v[-1]):
        v = v[:-1]
    return np.ascontiguousarray(v)


def _split_convex(v: np.ndarray, tol: float) -> list[np.ndarray]:
    """Convex pieces of a simple CCW polygon: constrained Delaunay triangles
    merged greedily across diagonals while the union stays convex (Hertel–Mehlhorn)."""
    tris = shapely.get_parts(shapely.constrained_delaunay_triangles(shapely.Polygon(v)))
    index = {(float(x), float(y)): k for k, (x, y) in enumerate(v)}
    pieces: dict[int, list[int]] = {}
    owner: dict[tuple[int, int], int] = {}
    for t, tri in enumerate(tris):
        c = np.asarray(tri.exterior.coords)[:3]
        ids = []
        for x, y in c:
            k = index.get((float(x), float(y)))
            if k is None:  # not expected: CDT adds no points; take the nearest vertex
                k = int(np.argmin(((v - (x, y)) ** 2).sum(axis=1)))
            ids.append(k)
        if signed_area(v[ids]) < 0.0:
            ids.reverse()
        pieces[t] = ids
        for a in range(3):
            owner[(ids[a], ids[(a + 1) % 3])] = t
    diag = sorted(
        {(min(a, b), max(a, b)) for (a, b) in owner if (b, a) in owner},
        key=lambda e: (-float(np.hypot(*(v[e[0]] - v[e[1]]))), e),
    )
    # Pass 1 merges only into strictly convex pieces (no 180-degree vertices,
    # which would leave T-junctions); pass 2 allows collinear vertices.
    for strict in (True, False):
        _merge_pass(v, diag, pieces, owner, -tol if strict else tol)
    out = []
    for key in sorted(pieces):
        _, pv, _ = _csr_orient_clean(
            np.array([0, len(pieces[key])], dtype=np.int64), v[pieces[key]], tol
        )
        out.append(pv)
    return out


def _merge_pass(
    v: np.ndarray,
    diag: list[tuple[int, int]],
    pieces: dict[int, list[int]],
    owner: dict[tuple[int, int], int],
    tol: float,
) -> None:
    """One Hertel–Mehlhorn pass over the diagonals: merge the two pieces on
    either side when the union is convex within ``tol`` (negative: strictly)."""
    for a, b in diag:
        p = owner.get((a, b))
        q = owner.get((b, a))
        if p is None or q is None or p == q:
            continue
        pp, qq = pieces[p], pieces[q]
        ip = pp.index(a)
        iq = qq.index(b)
        pr = pp[ip + 1 :] + pp[: ip + 1]  # b ... a
        qr = qq[iq + 1 :] + qq[: iq + 1]  # a ... b
        merged = pr + qr[1:-1]
        mv = np.ascontiguousarray(v[merged])
        if not kp.poly_is_convex_ccw(mv, 0, len(merged), tol):
            continue
        pieces[p] = merged
        del pieces[q]
        del owner[(a, b)]
        del owner[(b, a)]
        for k in range(len(qq)):
            e = (qq[k], qq[(k + 1) % len(qq)])
            if e in owner:
                owner[e] = p


def _build_field(
    items: Sequence[Any],
    thickness: Sequence[float],
    source: str,
    label: str,
    bounds: Any,
    tol: float | None,
    names: Sequence[Any] | None = None,
    parents: Sequence[int] | None = None,
) -> FloeField:
    """The field of ``items``; ``names`` (default: the item indices) name the items
    in errors, ``parents`` (default: the item indices) are their parent indices."""

    def name(k: int) -> Any:
        return k if names is None else names[k]

    def err_for(k: int) -> Any:
        return lambda problem: GeometryError(source, name(k), problem, label)

    if len(items) == 0:
        raise GeometryError(source, None, "no polygons given")
    rings = []
    for k, item in enumerate(items):
        err = err_for(k)
        v = _ring_from_input(item, err)
        if len(np.unique(v, axis=0)) < 3:
            raise err(f"fewer than 3 distinct vertices ({len(np.unique(v, axis=0))})")
        diag2 = float(((v.max(axis=0) - v.min(axis=0)) ** 2).sum())
        sv = np.linalg.svd(v - v.mean(axis=0), compute_uv=False)
        if sv[1] <= np.sqrt(REL_MIN_AREA) * sv[0]:
            raise err(f"zero or tiny area (vertices collinear: spread {sv[1]:.3g} m across)")
        poly = shapely.Polygon(v)
        if not poly.is_valid:
            raise err(f"self-intersecting or otherwise invalid: {shapely.is_valid_reason(poly)}")
        a = abs(signed_area(v))
        if not a > REL_MIN_AREA * diag2:
            raise err(f"zero or tiny area ({a:.3g} m^2)")
        th = float(thickness[k])
        if not (np.isfinite(th) and th > 0):
            raise err(f"thickness must be positive and finite, got {th!r}")
        rings.append(v)

    polys = np.empty(len(rings), dtype=object)
    polys[:] = [shapely.Polygon(r) for r in rings]
    qi, qj = STRtree(polys).query(polys, predicate="intersects")
    m = qi < qj
    qi, qj = qi[m], qj[m]
    if len(qi):
        order = np.lexsort((qj, qi))
        qi, qj = qi[order], qj[order]
        inter = shapely.area(shapely.intersection(polys[qi], polys[qj]))
        ref = np.minimum(shapely.area(polys[qi]), shapely.area(polys[qj]))
        bad = np.flatnonzero(inter > REL_OVERLAP * ref)
        if len(bad):
            i, j = int(qi[bad[0]]), int(qj[bad[0]])
            raise GeometryError(
                source,
                name(i),
                f"overlaps {label} {name(j)} (intersection area {inter[bad[0]]:.6g} m^2)",
                label,
            )

    allv = np.concatenate(rings)
    lo, hi = allv.min(axis=0), allv.max(axis=0)
    if tol is None:
        tol = REL_TOL * float(np.max(hi - lo))
    if bounds is None:
        bounds = (lo[0], lo[1], hi[0], hi[1])

    pieces: list[np.ndarray] = []
    fid: list[int] = []
    th_out: list[float] = []
    for k, v in enumerate(rings):
        _, cv, kept = _csr_orient_clean(np.array([0, len(v)], dtype=np.int64), v, tol)
        if kept[0] < 3:
            raise err_for(k)(f"fewer than 3 vertices after merging those within {tol:.3g} m")
        if kp.poly_is_convex_ccw(cv, 0, len(cv), tol):
            parts = [cv]
        else:
            parts = _split_convex(cv, tol)
            for piece in parts:
                if len(piece) < 3 or not kp.poly_is_convex_ccw(piece, 0, len(piece), tol):
                    raise err_for(k)("could not split into convex pieces")
        pieces.extend(parts)
        fid.extend([k] * len(parts))
        th_out.extend([float(thickness[k])] * len(parts))

    offsets, verts = csr_from_list(pieces)
    ei, ej, p0, p1 = shared_edges(offsets, verts, tol)
    fid_a = np.array(fid, dtype=np.int64)
    return FloeField(
        bounds=tuple(bounds),
        offsets=offsets,
        verts=verts,
        thickness=np.array(th_out),
        floe_id=fid_a,
        edge_i=ei,
        edge_j=ej,
        edge_p0=p0,
        edge_p1=p1,
        seed=None,
        tol=float(tol),
        source=source,
        parent=None if parents is None else np.asarray(parents, dtype=np.int64)[fid_a],
    )


def field_from_polygons(
    polygons: Sequence[Any],
    thickness: float | Sequence[float] = 1.0,
    source: str = "<polygons>",
    bounds: tuple[float, float, float, float] | None = None,
    tol: float | None = None,
) -> FloeField:
    """A floe field from shapely Polygons or (n, 2) coordinate arrays (m).

    Convex polygons are used as given (oriented CCW, cleaned); a concave one is
    split into convex pieces that share its index as floe_id. ``thickness`` (m):
    scalar or one per input polygon. ``bounds`` (xmin, ymin, xmax, ymax): the
    domain (default: the polygons' bounding box). ``tol`` (m, default 1e-9 times
    the extent) merges vertices and finds shared edges.
    Raises GeometryError naming ``source`` and the polygon index for: holes,
    non-polygons, fewer than 3 distinct vertices, zero or tiny area,
    self-intersection, overlap with another input polygon.
    """
    items = list(polygons)
    th = np.broadcast_to(np.asarray(thickness, dtype=np.float64), (len(items),))
    return _build_field(items, th, source, "polygon", bounds, tol)


def field_from_geojson(
    path: str | Path, thickness: float = 1.0, tol: float | None = None
) -> FloeField:
    """A floe field from a GeoJSON FeatureCollection of Polygon features.

    Coordinates are metres in the model plane. A feature's property
    ``thickness`` (m) overrides the default. Errors name the file and the
    feature index (see ``field_from_polygons``).
    """
    source = str(path)
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise GeometryError(source, None, f"cannot read GeoJSON ({exc})") from None
    if not isinstance(data, dict) or data.get("type") != "FeatureCollection":
        raise GeometryError(source, None, "not a GeoJSON FeatureCollection")
    feats = data.get("features") or []
    items: list[Any] = []
    ths: list[float] = []
    for k, feat in enumerate(feats):
        geom = (feat or {}).get("geometry") or {}
        gtype = geom.get("type")
        if gtype != "Polygon":
            raise GeometryError(source, k, f"geometry type {gtype!r} is not Polygon", "feature")
        rings = geom.get("coordinates") or []
        if len(rings) == 0:
            raise GeometryError(source, k, "no coordinates", "feature")
        if len(rings) > 1:
            raise GeometryError(
                source,
                k,
                f"polygon has {len(rings) - 1} hole(s); holes are not supported",
                "feature",
            )
        try:
            ring = np.asarray(rings[0], dtype=np.float64)
        except (TypeError, ValueError):
            raise GeometryError(source, k, "ragged or non-numeric coordinates", "feature") from None
        items.append(ring)
        props = feat.get("properties") or {}
        t = props.get("thickness", thickness)
        try:
            ths.append(float(t))
        except (TypeError, ValueError):
            raise GeometryError(source, k, f"thickness {t!r} is not a number", "feature") from None
    return _build_field(items, np.array(ths), source, "feature", None, tol)


# ----------------------------------------------------------------------------
# prisms


def prism_surface(poly: Any, h: float, z0: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Closed triangulated surface of the prism of a convex CCW polygon (m).

    The prism spans z0 <= z <= z0 + h (default z0 = 0; for a floe floating in
    hydrostatic balance pass z0 = -h*rho_i/rho_w). Vertices (2n, 3): bottom ring
    0..n-1 then top ring n..2n-1, in the polygon's order. Triangles (4n-4, 3)
    int64: bottom fan, top fan, then two per side; all wound counter-clockwise
    seen from outside (outward normals).
    """
    v = np.asarray(poly, dtype=np.float64)
    n = len(v)
    if n < 3:
        raise ValueError("a prism needs a polygon with at least 3 vertices")
    zb = 0.0 if z0 is None else float(z0)
    verts = np.empty((2 * n, 3))
    verts[:n, :2] = v
    verts[n:, :2] = v
    verts[:n, 2] = zb
    verts[n:, 2] = zb + float(h)
    return verts, _prism_triangles(n)


def _prism_triangles(n: int) -> np.ndarray:
    k = np.arange(1, n - 1)
    bottom = np.stack([np.zeros_like(k), k + 1, k], axis=1)
    top = np.stack([np.full_like(k, n), n + k, n + k + 1], axis=1)
    i = np.arange(n)
    i1 = (i + 1) % n
    side1 = np.stack([i, i1, n + i1], axis=1)
    side2 = np.stack([i, n + i1, n + i], axis=1)
    sides = np.stack([side1, side2], axis=1).reshape(-1, 3)
    return np.concatenate([bottom, top, sides]).astype(np.int64)


def csr_prisms(
    offsets: np.ndarray, verts: np.ndarray, h: Any, z0: Any = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Prism surfaces of a CSR polygon set with thickness ``h`` (m, scalar or per
    polygon) and base ``z0`` (m, scalar or per polygon, default 0).

    Returns (vert_offsets (N+1,), vertices (2*V, 3), tri_offsets (N+1,),
    triangles (T, 3) int64 indexing the concatenated vertices).
    """
    offsets = np.asarray(offsets, dtype=np.int64)
    n = len(offsets) - 1
    hh = np.broadcast_to(np.asarray(h, dtype=np.float64), (n,))
    zz = np.broadcast_to(np.asarray(0.0 if z0 is None else z0, dtype=np.float64), (n,))
    counts = np.diff(offsets)
    voff = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(2 * counts, out=voff[1:])
    toff = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(4 * counts - 4, out=toff[1:])
    pv = np.empty((voff[-1], 3))
    tris = np.empty((toff[-1], 3), dtype=np.int64)
    cache: dict[int, np.ndarray] = {}
    for i in range(n):
        m = int(counts[i])
        v, _ = prism_surface(verts[offsets[i] : offsets[i + 1]], hh[i], zz[i])
        if m not in cache:
            cache[m] = _prism_triangles(m)
        pv[voff[i] : voff[i + 1]] = v
        tris[toff[i] : toff[i + 1]] = cache[m] + voff[i]
    return voff, pv, toff, tris


def field_prisms(
    field: FloeField, z0: Any = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``csr_prisms`` of every element of a field with its thickness."""
    return csr_prisms(field.offsets, field.verts, field.thickness, z0)


# ----------------------------------------------------------------------------
# plotting

#: Face colour of land in the figures (pdem.plotting.LAND_COLOR).
LAND_COLOR = "0.55"


def draw_land(ax, land, scale: float = 1.0) -> Any:
    """Fill the pieces of a pdem.land.Land grey on a matplotlib Axes (edges in the face
    colour, so the joints do not show), coordinates times ``scale`` (1e-3: axes in
    km); returns the collection, None without land (pdem.plotting.draw_land)."""
    from matplotlib.collections import PolyCollection

    if land is None or land.n == 0:
        return None
    polys = land.polygons() if scale == 1.0 else [p * scale for p in land.polygons()]
    pc = PolyCollection(polys, facecolors=LAND_COLOR, edgecolors=LAND_COLOR,
                        linewidths=0.3, zorder=0.5)
    ax.add_collection(pc)
    return pc


def plot_field(
    field: FloeField,
    ax: Any = None,
    color_by: str | None = "floe_id",
    cmap: str = "tab20",
    show_edges: bool = False,
    edge_color: str = "k",
    show_domain: bool = True,
    alpha: float = 0.9,
    linewidth: float = 0.3,
    land: Any = None,
) -> Any:
    """Draw the field on a matplotlib Axes (created on an Agg-safe Figure if
    none given); colour by ``floe_id`` or ``thickness``; optionally draw the
    shared edges and ``land`` (a pdem.land.Land, filled grey). Returns the Axes."""
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.figure import Figure

    if ax is None:
        ax = Figure(figsize=(6, 6)).add_subplot(1, 1, 1)
    polys = [field.polygon(i) for i in range(field.n)]
    coll = PolyCollection(polys, edgecolors="0.2", linewidths=linewidth, alpha=alpha)
    if color_by == "floe_id":
        import matplotlib as mpl

        cm = mpl.colormaps[cmap]
        coll.set_facecolor(cm(field.floe_id % cm.N))
    elif color_by == "thickness":
        coll.set_array(field.thickness)
        coll.set_cmap(cmap)
    elif color_by is None:
        coll.set_facecolor("0.85")
    else:
        raise ValueError(f"color_by must be 'floe_id', 'thickness' or None, got {color_by!r}")
    ax.add_collection(coll)
    if land is not None:
        draw_land(ax, land)
    if show_edges and field.n_edges:
        segs = np.stack([field.edge_p0, field.edge_p1], axis=1)
        ax.add_collection(LineCollection(segs, colors=edge_color, linewidths=1.5 * linewidth + 0.5))
    if show_domain:
        x0, y0, x1, y1 = field.bounds
        ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="k", lw=0.8)
    x0, y0, x1, y1 = field.bounds
    ax.set_xlim(min(x0, field.verts[:, 0].min()), max(x1, field.verts[:, 0].max()))
    ax.set_ylim(min(y0, field.verts[:, 1].min()), max(y1, field.verts[:, 1].max()))
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return ax


def __getattr__(name: str) -> Any:
    # ``pdem.geometry.contact_geometry`` is an alias of ``pdem.contact.contact_geometry``
    # (imported lazily: the contact layer sits beside, not below, this module).
    if name == "contact_geometry":
        from pdem.contact import contact_geometry

        return contact_geometry
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "LAND_COLOR",
    "REL_TOL",
    "FloeField",
    "GeometryError",
    "bounding_radius",
    "csr_from_list",
    "csr_mass_properties",
    "csr_prisms",
    "csr_take",
    "draw_land",
    "field_from_geojson",
    "field_from_polygons",
    "field_prisms",
    "is_ccw",
    "is_convex",
    "orient_ccw",
    "plot_field",
    "polygon_area",
    "polygon_centroid",
    "polygon_polar_moment",
    "prism_surface",
    "shared_edges",
    "signed_area",
    "voronoi_field",
]
