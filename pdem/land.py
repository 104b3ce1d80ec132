"""Land: immovable coastlines and islands as convex pieces that floes touch.

A land polygon (a *body*: concave, with holes, thousands of vertices) is split
into convex pieces small enough for the contact kernels: shapely's constrained
Delaunay triangles, merged greedily across diagonals while the union stays convex,
within ``max_piece_size`` of its centroid and at most MAX_PIECE_VERTICES corners
(Hertel–Mehlhorn), and pieces still too large halved across their longest extent.
The pieces partition the body (their areas sum to its area to round-off).

Pieces are CSR (``offsets``, CCW world vertices ``verts``, m) with per piece the
``body`` it belongs to, its global index ``piece``, centroid, bounding radius and
area; pieces of one body that share a face are listed as ``edge_i, edge_j`` with
the shared segment ``edge_p0 -> edge_p1``, from which a floe's contact with one
body is grouped into connected parts (pdem.landcontact, docs/model.md §4, "Land").

Land never moves (infinite mass, zero velocity) and never migrates: each rank holds
the pieces within its halo of the region it owns (:meth:`Land.select`).
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from shapely.geometry.polygon import orient

from pdem.geometry import GeometryError, csr_from_list, csr_mass_properties, shared_edges
from pdem.kernels import polygon as kp

#: Partner ids of land in reports (ridge table, fault messages): LAND_KEY - body;
#: walls are -1 - wall index, so the two ranges never meet.
LAND_KEY = -(2**31)
#: Contacts of one floe with one body are keyed (floe gid, body * COMPONENTS + k),
#: k numbering the body's separately touched parts of the floe (a fjord's two sides).
COMPONENTS = 2**16
#: Largest corner count of a merged piece (the clipping costs grow with it).
MAX_PIECE_VERTICES = 32
#: Relative tolerance (times the land's extent) of shared faces between pieces.
_REL_FACE_TOL = 1e-9


@dataclass(frozen=True)
class Land:
    """Convex land pieces (world frame, m); see the module docstring.

    offsets (n+1,) int64, verts (V, 2) float64: CCW pieces; body (n,) int64: the
    land polygon of each piece (index into the polygons given); piece (n,) int64:
    the piece's global index (a selection keeps it); cx, cy, radius, area (n,):
    centroid (m), bounding radius about it (m), area (m^2); edge_i < edge_j (E,):
    pieces of one body sharing a face, edge_p0, edge_p1 (E, 2): that face (m);
    n_bodies: how many land polygons; max_piece_size (m); source: where it came from.
    """

    offsets: np.ndarray
    verts: np.ndarray
    body: np.ndarray
    piece: np.ndarray
    cx: np.ndarray
    cy: np.ndarray
    radius: np.ndarray
    area: np.ndarray
    edge_i: np.ndarray
    edge_j: np.ndarray
    edge_p0: np.ndarray
    edge_p1: np.ndarray
    n_bodies: int
    max_piece_size: float
    source: str = "<polygons>"

    @property
    def n(self) -> int:
        """Number of pieces."""
        return len(self.offsets) - 1

    @classmethod
    def from_polygons(cls, polygons: Sequence[Any], max_piece_size: float = 5000.0,
                      source: str = "<polygons>") -> Land:
        """Land from shapely Polygons or MultiPolygons in the model plane (m), one body
        each (the parts of a MultiPolygon are one body); pieces of bounding radius at
        most max_piece_size (m). Deterministic: the same pieces, bit for bit, from the
        same input. Raises GeometryError naming ``source`` and the polygon index for an
        empty, invalid or zero-area polygon, ValueError for a bad max_piece_size."""
        size = float(max_piece_size)
        if not (np.isfinite(size) and size > 0):
            raise ValueError(f"{source}: land.max_piece_size = {max_piece_size!r} must be a "
                             f"positive length (m)")
        items = list(polygons)
        parts = [_parts(g, source, k) for k, g in enumerate(items)]
        bounds = np.array([p.bounds for ps in parts for p in ps]).reshape(-1, 4)
        origin = (float(bounds[:, 0].min()), float(bounds[:, 1].min())) if len(bounds) else (
            0.0, 0.0)
        pieces: list[np.ndarray] = []
        body: list[int] = []
        for k, ps in enumerate(parts):
            for part in ps:
                cut = _convex_pieces(part, size, origin)
                for pv in cut:
                    if len(pv) < 3 or not kp.poly_is_convex_ccw(pv, 0, len(pv), _tol(pv)):
                        raise GeometryError(source, k, "could not split into convex pieces",
                                            "land polygon")
                pieces.extend(cut)
                body.extend([k] * len(cut))
        offsets, verts = csr_from_list(pieces)
        return cls.from_pieces(offsets, verts, np.array(body, dtype=np.int64), len(items),
                               size, source)

    @classmethod
    def from_pieces(cls, offsets: np.ndarray, verts: np.ndarray, body: np.ndarray,
                    n_bodies: int, max_piece_size: float, source: str = "<pieces>",
                    piece: np.ndarray | None = None) -> Land:
        """Land from convex CCW pieces as they are (e.g. read back from a file or a
        checkpoint): mass properties and shared faces recomputed."""
        offsets = np.ascontiguousarray(offsets, dtype=np.int64)
        verts = np.ascontiguousarray(verts, dtype=np.float64).reshape(-1, 2)
        body = np.ascontiguousarray(body, dtype=np.int64)
        n = len(offsets) - 1
        if n == 0:
            z = np.zeros(0)
            zi = np.zeros(0, dtype=np.int64)
            return cls(offsets, verts, body, zi.copy(), z, z.copy(), z.copy(), z.copy(), zi.copy(),
                       zi.copy(), np.zeros((0, 2)), np.zeros((0, 2)), int(n_bodies),
                       float(max_piece_size), source)
        p = csr_mass_properties(offsets, verts)
        ext = float(np.max(verts.max(axis=0) - verts.min(axis=0)))
        ei, ej, p0, p1 = shared_edges(offsets, verts, _REL_FACE_TOL * ext)
        same = body[ei] == body[ej]
        return cls(offsets, verts, body,
                   np.arange(n, dtype=np.int64) if piece is None else
                   np.ascontiguousarray(piece, dtype=np.int64),
                   p["cx"], p["cy"], p["radius"], p["area"], ei[same], ej[same], p0[same],
                   p1[same], int(n_bodies), float(max_piece_size), source)

    def polygon(self, i: int) -> np.ndarray:
        """World vertices (n_i, 2) (m) of piece i."""
        return self.verts[self.offsets[i]:self.offsets[i + 1]]

    def polygons(self) -> list[np.ndarray]:
        """Every piece's world vertices (m)."""
        return [self.polygon(i) for i in range(self.n)]

    def digest(self) -> str:
        """SHA-256 of the pieces (offsets, vertices, bodies): the same land, the same
        digest, on every machine (a checkpoint refuses a restart on other land)."""
        h = hashlib.sha256()
        for a in (self.offsets, self.verts, self.body):
            h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()

    def select(self, region: tuple[float, float, float, float], margin: float) -> Land:
        """The pieces whose bounding circle comes within ``margin`` (m) of the rectangle
        ``region`` (xmin, ymin, xmax, ymax; infinite sides allowed), in their global
        order, with their shared faces: every piece a floe whose centroid lies in the
        region and whose bounding radius is at most margin can touch."""
        x0, y0, x1, y1 = (float(v) for v in region)
        dx = np.maximum(np.maximum(x0 - self.cx, self.cx - x1), 0.0)
        dy = np.maximum(np.maximum(y0 - self.cy, self.cy - y1), 0.0)
        reach = self.radius + float(margin)
        keep = dx * dx + dy * dy <= reach * reach
        idx = np.flatnonzero(keep)
        counts = np.diff(self.offsets)[idx]
        off = np.zeros(len(idx) + 1, dtype=np.int64)
        np.cumsum(counts, out=off[1:])
        src = np.repeat(self.offsets[idx] - off[:-1], counts) + np.arange(off[-1])
        local = np.full(self.n, -1, dtype=np.int64)
        local[idx] = np.arange(len(idx))
        both = keep[self.edge_i] & keep[self.edge_j]
        return Land(off, np.ascontiguousarray(self.verts[src]), self.body[idx].copy(),
                    self.piece[idx].copy(), self.cx[idx].copy(), self.cy[idx].copy(),
                    self.radius[idx].copy(), self.area[idx].copy(),
                    local[self.edge_i[both]], local[self.edge_j[both]],
                    self.edge_p0[both].copy(), self.edge_p1[both].copy(), self.n_bodies,
                    self.max_piece_size, self.source)


def owned_region(decomposition: Any, rank: int) -> tuple[float, float, float, float]:
    """The region whose floes rank owns (pdem.parallel.decomposition): its box, without
    limit across every side on the basin boundary (ownership clamps a centroid outside
    the basin onto the nearest edge subdomain)."""
    x0, y0, x1, y1 = decomposition.box(rank)
    bx0, by0, bx1, by1 = decomposition.bounds
    return (-np.inf if x0 <= bx0 else x0, -np.inf if y0 <= by0 else y0,
            np.inf if x1 >= bx1 else x1, np.inf if y1 >= by1 else y1)


# ------------------------------------------------------------------- splitting


def _tol(v: np.ndarray) -> float:
    """Convexity tolerance (m): round-off of the coordinates, not a model length."""
    return 64.0 * np.finfo(float).eps * float(np.abs(v).max() + 1.0)


def _parts(g: Any, source: str, k: int) -> list[Any]:
    """The valid, CCW polygon parts of input k."""
    if isinstance(g, np.ndarray | list | tuple):
        g = shapely.Polygon(g)
    if not isinstance(g, shapely.Polygon | shapely.MultiPolygon):
        raise GeometryError(source, k, f"not a Polygon or MultiPolygon ({type(g).__name__})",
                            "land polygon")
    if g.is_empty:
        raise GeometryError(source, k, "empty geometry", "land polygon")
    if not g.is_valid:
        raise GeometryError(source, k, f"invalid geometry ({shapely.is_valid_reason(g)}); "
                            f"repair it first (shapely.make_valid)", "land polygon")
    parts = [orient(p, 1.0) for p in shapely.get_parts(g)]
    for p in parts:
        if not p.area > 0.0:
            raise GeometryError(source, k, "zero area", "land polygon")
    return parts


def _convex_pieces(poly: Any, size: float, origin: tuple[float, float]) -> list[np.ndarray]:
    """Convex CCW pieces of one polygon (holes allowed), each of bounding radius <= size:
    the polygon cut by a square grid of side size anchored at origin (a convex set in
    such a cell lies within 0.943 size of its centroid), each cell's part split by
    _cell_pieces."""
    out: list[np.ndarray] = []
    x0, y0 = origin
    bx0, by0, bx1, by1 = poly.bounds
    i0, j0 = int(np.floor((bx0 - x0) / size)), int(np.floor((by0 - y0) / size))
    i1 = max(int(np.ceil((bx1 - x0) / size)), i0 + 1)
    j1 = max(int(np.ceil((by1 - y0) / size)), j0 + 1)
    for part in _grid_parts(poly, x0, y0, size, i0, i1, j0, j1):
        out.extend(_cell_pieces(part, size))
    return out


def _grid_parts(g: Any, x0: float, y0: float, s: float, i0: int, i1: int, j0: int,
                j1: int) -> list[Any]:
    """The polygon parts of g in each grid cell of the index ranges [i0, i1) x [j0, j1),
    by recursive halving along grid lines (each level touches every vertex once)."""
    if g.is_empty:
        return []
    if i1 - i0 == 1 and j1 - j0 == 1:
        return [orient(p, 1.0) for p in shapely.get_parts(g)
                if isinstance(p, shapely.Polygon) and p.area > 1e-14 * s * s]
    bx0, by0, bx1, by1 = g.bounds
    pad = s
    if i1 - i0 >= j1 - j0:
        m = (i0 + i1) // 2
        xm = x0 + m * s
        lo = shapely.box(bx0 - pad, by0 - pad, xm, by1 + pad)
        hi = shapely.box(xm, by0 - pad, bx1 + pad, by1 + pad)
        return (_grid_parts(_polygonal(g.intersection(lo)), x0, y0, s, i0, m, j0, j1)
                + _grid_parts(_polygonal(g.intersection(hi)), x0, y0, s, m, i1, j0, j1))
    m = (j0 + j1) // 2
    ym = y0 + m * s
    lo = shapely.box(bx0 - pad, by0 - pad, bx1 + pad, ym)
    hi = shapely.box(bx0 - pad, ym, bx1 + pad, by1 + pad)
    return (_grid_parts(_polygonal(g.intersection(lo)), x0, y0, s, i0, i1, j0, m)
            + _grid_parts(_polygonal(g.intersection(hi)), x0, y0, s, i0, i1, m, j1))


def _polygonal(g: Any) -> Any:
    """The polygons of an overlay result (lines and points where it touched dropped)."""
    if isinstance(g, shapely.Polygon | shapely.MultiPolygon):
        return g
    parts = [p for p in shapely.get_parts(g) if isinstance(p, shapely.Polygon)]
    return shapely.MultiPolygon(parts) if parts else shapely.Polygon()


def _cell_pieces(poly: Any, size: float) -> list[np.ndarray]:
    """Convex pieces of one polygon: constrained Delaunay triangles merged greedily
    (Hertel–Mehlhorn, _merge), pieces still beyond size halved (_halve_until)."""
    rings = [poly.exterior, *poly.interiors]
    v = np.concatenate([np.asarray(r.coords)[:-1] for r in rings])
    index: dict[tuple[float, float], int] = {}
    for k, (x, y) in enumerate(v):
        index.setdefault((float(x), float(y)), k)
    tris = shapely.get_parts(shapely.constrained_delaunay_triangles(poly))
    pieces: dict[int, list[int]] = {}
    owner: dict[tuple[int, int], int] = {}
    for t, tri in enumerate(tris):
        ids = []
        for x, y in np.asarray(tri.exterior.coords)[:3]:
            key = (float(x), float(y))
            if key not in index:  # not expected: CDT adds no points
                index[key] = len(v)
                v = np.vstack([v, [key]])
            ids.append(index[key])
        a = _area2(v[ids])
        if a == 0.0:
            continue
        if a < 0.0:
            ids.reverse()
        pieces[t] = ids
        for e in range(3):
            owner[(ids[e], ids[(e + 1) % 3])] = t
    diag = sorted({(min(a, b), max(a, b)) for (a, b) in owner if (b, a) in owner},
                  key=lambda e: (-float(np.hypot(*(v[e[0]] - v[e[1]]))), e))
    tol = _tol(v)
    for bound in (-tol, tol):  # strictly convex unions first, then collinear corners
        _merge(v, diag, pieces, owner, bound, size)
    out: list[np.ndarray] = []
    for key in sorted(pieces):
        out.extend(_halve_until(_dedup(v[pieces[key]]), size))
    return out


def _area2(v: np.ndarray) -> float:
    x, y = v[:, 0] - v[0, 0], v[:, 1] - v[0, 1]
    return float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _radius(v: np.ndarray) -> float:
    return float(kp.poly_mass_properties(np.ascontiguousarray(v), 0, len(v))[4])


def _merge(v, diag, pieces, owner, tol, size) -> None:
    """One Hertel–Mehlhorn pass: drop a diagonal where the union of the two pieces on
    either side is convex within tol (negative: strictly), has at most
    MAX_PIECE_VERTICES corners and a bounding radius of at most size."""
    for a, b in diag:
        p = owner.get((a, b))
        q = owner.get((b, a))
        if p is None or q is None or p == q:
            continue
        pp, qq = pieces[p], pieces[q]
        if len(pp) + len(qq) - 2 > MAX_PIECE_VERTICES:
            continue
        ip = pp.index(a)
        iq = qq.index(b)
        merged = pp[ip + 1:] + pp[:ip + 1] + (qq[iq + 1:] + qq[:iq + 1])[1:-1]
        mv = np.ascontiguousarray(v[merged])
        if not kp.poly_is_convex_ccw(mv, 0, len(merged), tol) or _radius(mv) > size:
            continue
        pieces[p] = merged
        del pieces[q]
        for e in range(len(merged)):
            owner[(merged[e], merged[(e + 1) % len(merged)])] = p
        owner.pop((a, b), None)
        owner.pop((b, a), None)


def _dedup(v: np.ndarray) -> np.ndarray:
    """Drop vertices equal to their predecessor (exactly)."""
    same = np.all(v == np.roll(v, 1, axis=0), axis=1)
    return np.ascontiguousarray(v[~same])


def _halve_until(v: np.ndarray, size: float, depth: int = 0) -> list[np.ndarray]:
    """v, or its halves across its longest extent until each is within size of its
    centroid (the cut points are shared by both halves: the halves partition v)."""
    if _radius(v) <= size:
        return [v]
    if depth > 60:
        raise RuntimeError("land: a piece could not be split below land.max_piece_size")
    d2 = ((v[:, None, :] - v[None, :, :]) ** 2).sum(axis=2)
    i, j = np.unravel_index(int(np.argmax(d2)), d2.shape)
    d = v[j] - v[i]
    s = v @ d
    mid = 0.5 * (s.max() + s.min())
    halves: list[list[np.ndarray]] = [[], []]
    n = len(v)
    for k in range(n):
        a, b = v[k], v[(k + 1) % n]
        sa, sb = s[k] - mid, s[(k + 1) % n] - mid
        if sa <= 0.0:
            halves[0].append(a)
        if sa >= 0.0:
            halves[1].append(a)
        if (sa < 0.0 < sb) or (sb < 0.0 < sa):
            c = a + (sa / (sa - sb)) * (b - a)
            halves[0].append(c)
            halves[1].append(c)
    out: list[np.ndarray] = []
    for h in halves:
        out.extend(_halve_until(_dedup(np.array(h)), size, depth + 1))
    return out
