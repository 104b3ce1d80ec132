"""Power (Laguerre) diagrams in a box with land, cells of given ocean areas, and the
convex floes they hold (for pdem.seeding; docs/seeding.md §2).

The power cell of site p_i with weight w_i (m^2) is {x : |x - p_i|^2 - w_i <=
|x - p_j|^2 - w_j for all j}: convex, and the cells tile the box. Land is the
part of the box outside the (wet) ocean; it is held as small tiles in an STRtree
so that every shapely operation stays local.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import shapely
from shapely import STRtree

from pdem import log
from pdem.fsd import SeedingError
from pdem.geometry import csr_from_list, csr_mass_properties, csr_take
from pdem.kernels import polygon as kp
from pdem.kernels import seeding as ks

__all__ = ["Bases", "Dry", "PowerDiagram", "capacity_diagram"]

_log = log.get(__name__)

#: Most sites in a leaf of the kd-tree of a power diagram's sites.
LEAF = 8
#: Newton iterations of capacity_diagram, at most.
CAPACITY_ITERATIONS = 40
#: Most half-planes cut from one coastal cell before it is given up as open water.
MAX_COAST_CUTS = 64


def polygonal(g: Any) -> Any:
    """The polygonal part of a geometry (a GeometryCollection may hold lines)."""
    if shapely.get_type_id(g) in (3, 6):
        return g
    parts = [p for p in shapely.get_parts(g) if shapely.get_type_id(p) in (3, 6)]
    return shapely.union_all(parts) if parts else shapely.Polygon()


def polygons_of(offsets: np.ndarray, verts: np.ndarray, idx: Any) -> np.ndarray:
    """shapely Polygons of the CSR polygons idx."""
    idx = np.asarray(idx, dtype=np.int64)
    if len(idx) == 0:
        return np.empty(0, dtype=object)
    counts = np.diff(offsets)[idx]
    start = np.cumsum(counts) - counts
    src = np.repeat(offsets[idx] - start, counts) + np.arange(int(counts.sum()))
    rings = shapely.linearrings(verts[src], indices=np.repeat(np.arange(len(idx)), counts))
    return shapely.polygons(rings)


def _cells(px, py, w, box, tree, first: int, step: int) -> tuple:
    """The power cells first, first + step, ... of the sites (ks.power_cells with
    room grown until they fit): (offsets, verts, label, area, cx, cy, dadw), one row
    per cell computed."""
    n = len(range(first, len(px), step))
    x0, y0, x1, y1 = box
    offsets = np.zeros(n + 1, dtype=np.int64)
    area, cx, cy, dadw = (np.empty(n) for _ in range(4))
    cap = 8 * n
    while True:
        verts = np.empty((cap, 2))
        label = np.empty(cap, dtype=np.int64)
        code = ks.power_cells(px, py, w, x0, y0, x1, y1, *tree, offsets, verts, label,
                              area, cx, cy, dadw, first, step)
        if code != ks.OUT_OF_SPACE:
            break
        cap *= 2
    if code != ks.OK:
        raise SeedingError(f"a power cell has more than {ks.MAX_CELL_VERTS} vertices: "
                           f"the floe areas span too wide a range (lower max_area or "
                           f"raise min_area)")
    return offsets, verts[: offsets[-1]], label[: offsets[-1]], area, cx, cy, dadw


class PowerDiagram:
    """The power diagram of sites (px, py) (m) with weights w (m^2) clipped to the
    box (xmin, ymin, xmax, ymax): CSR cells (CCW; empty cells have no vertices),
    per edge the neighbour across it (-1: the box), per cell the area (m^2),
    centroid (m) and dA/dw (1). comm (MPI; None: alone): the ranks that all build
    this diagram share its cells (the same bits on each)."""

    def __init__(self, px: np.ndarray, py: np.ndarray, w: np.ndarray, box,
                 comm: Any = None) -> None:
        n = len(px)
        self.px, self.py, self.w = px, py, w
        tree = ks.build_kdtree(px, py, w, LEAF)
        if not _shares(comm, n):
            (self.offsets, self.verts, self.label, self.area, self.cx, self.cy,
             self.dadw) = _cells(px, py, w, box, tree, 0, 1)
            return
        # comm: rank r computes the cells r, r + P, ...; each cell comes out the same
        # bits as in the whole diagram, and the parts are put back in cell order
        size, rank = comm.Get_size(), comm.Get_rank()
        parts = comm.allgather(_cells(px, py, w, box, tree, rank, size))
        counts = np.zeros(n, dtype=np.int64)
        for r, part in enumerate(parts):
            counts[r::size] = np.diff(part[0])
        self.offsets = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(counts, out=self.offsets[1:])
        self.verts = np.empty((int(self.offsets[-1]), 2))
        self.label = np.empty(int(self.offsets[-1]), dtype=np.int64)
        self.area, self.cx, self.cy, self.dadw = (np.empty(n) for _ in range(4))
        for r, (off, verts, label, area, cx, cy, dadw) in enumerate(parts):
            cells = np.arange(r, n, size)
            k = np.diff(off)
            dest = np.repeat(self.offsets[cells], k) + np.arange(len(verts)) - np.repeat(
                off[:-1], k)
            self.verts[dest] = verts
            self.label[dest] = label
            for a, b in ((self.area, area), (self.cx, cx), (self.cy, cy), (self.dadw, dadw)):
                a[cells] = b

    @property
    def n(self) -> int:
        return len(self.area)

    def polygons(self, idx: Any) -> np.ndarray:
        """shapely Polygons of the cells idx (non-empty ones)."""
        return polygons_of(self.offsets, self.verts, idx)

    def faces(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every face between two cells, listed from both sides: (i, j, start
        vertex index, end vertex index) with the edge start -> end in cell i."""
        counts = np.diff(self.offsets)
        owner = np.repeat(np.arange(self.n), counts)
        nxt = np.arange(len(self.label)) + 1
        full = counts > 0
        nxt[self.offsets[1:][full] - 1] = self.offsets[:-1][full]
        m = self.label >= 0
        return owner[m], self.label[m], np.flatnonzero(m), nxt[m]


#: Fewest items a rank takes in a shared query (share_items; fewer: each rank does
#: them all, the messages would cost more).
MIN_SHARE = 64


def _shares(comm: Any, n: int) -> bool:
    """Whether n items are dealt out over the ranks of comm (at least MIN_SHARE each)."""
    return comm is not None and comm.Get_size() > 1 and n >= MIN_SHARE * comm.Get_size()


def share_items(comm: Any, query, items: np.ndarray) -> np.ndarray:
    """query(items) (one result per item, a 1-D array, each depending on its item
    alone) computed by the ranks of comm together: rank r takes items r, r + P, ...,
    and every rank gets all the results in order, the very array one rank alone
    would compute. comm None or of one rank, or fewer than MIN_SHARE items a rank:
    query(items) here."""
    if not _shares(comm, len(items)):
        return query(items)
    size, rank = comm.Get_size(), comm.Get_rank()
    parts = comm.allgather(query(items[rank::size]))
    out = np.empty(len(items), dtype=parts[0].dtype)
    for r, part in enumerate(parts):
        out[r::size] = part
    return out


class Dry:
    """The land of a box (shapely, polygonal), cut into tiles of side ``tile`` (m)
    for local queries.

    comm (an MPI communicator, or None): when every rank of it builds the same field
    (pdem.seeding on several ranks), the per-polygon queries (boxes_meet, meets,
    overlap_area, overlap_length) are shared (share_items: rank r takes items r, r + P,
    ...; neighbours in a list, often alike in cost, go to different ranks), so every
    rank gets the very array one rank alone would compute (each polygon's result
    depends on it alone)."""

    def __init__(self, dry: Any, box, tile: float, comm: Any = None) -> None:
        self.comm = comm
        x0, y0, x1, y1 = box
        nx = max(math.ceil((x1 - x0) / tile), 1)
        ny = max(math.ceil((y1 - y0) / tile), 1)
        xs = x0 + (x1 - x0) * np.arange(nx + 1) / nx
        ys = y0 + (y1 - y0) * np.arange(ny + 1) / ny
        gx, gy = np.meshgrid(np.arange(nx), np.arange(ny))
        gx, gy = gx.ravel(), gy.ravel()
        tiles = shapely.box(xs[gx], ys[gy], xs[gx + 1], ys[gy + 1])
        shapely.prepare(dry)
        tiles = tiles[shapely.intersects(dry, tiles)]
        pieces = []
        for g in shapely.intersection(dry, tiles):
            pieces.extend(p for p in shapely.get_parts(g)
                          if shapely.get_type_id(p) == 3 and p.area > 0)
        self.geometry = dry
        self.pieces = np.array(pieces, dtype=object)
        self.tree = STRtree(self.pieces)

    def pairs(self, polys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(polygon index, piece index) of the pairs whose boxes overlap, sorted."""
        if len(polys) == 0 or len(self.pieces) == 0:
            e = np.zeros(0, dtype=np.int64)
            return e, e.copy()
        a, b = self.tree.query(polys)
        order = np.lexsort((b, a))
        return a[order].astype(np.int64), b[order].astype(np.int64)

    def boxes_meet(self, b: np.ndarray) -> np.ndarray:
        """True for the boxes b (rows xmin, ymin, xmax, ymax, m) that overlap a land
        piece's box (shared over comm)."""
        return share_items(self.comm, self._boxes_meet, b)

    def _boxes_meet(self, b: np.ndarray) -> np.ndarray:
        if len(b) == 0 or len(self.pieces) == 0:
            return np.zeros(len(b), dtype=bool)
        a, _ = self.tree.query(shapely.box(b[:, 0], b[:, 1], b[:, 2], b[:, 3]))
        out = np.zeros(len(b), dtype=bool)
        out[a] = True
        return out

    def meets(self, polys: np.ndarray) -> np.ndarray:
        """True for the polygons that touch or overlap land (shared over comm)."""
        return share_items(self.comm, self._meets, polys)

    def overlap_area(self, polys: np.ndarray) -> np.ndarray:
        """Area (m^2) of each polygon on land (shared over comm)."""
        return share_items(self.comm, self._overlap_area, polys)

    def overlap_length(self, lines: np.ndarray) -> np.ndarray:
        """Length (m) of each line on land (shared over comm)."""
        return share_items(self.comm, self._overlap_length, lines)

    def _meets(self, polys: np.ndarray) -> np.ndarray:
        a, b = self.pairs(polys)
        out = np.zeros(len(polys), dtype=bool)
        if len(a):
            hit = shapely.intersects(polys[a], self.pieces[b])
            out[a[hit]] = True
        return out

    def _overlap_area(self, polys: np.ndarray) -> np.ndarray:
        a, b = self.pairs(polys)
        if len(a) == 0:
            return np.zeros(len(polys))
        return np.bincount(a, shapely.area(shapely.intersection(polys[a], self.pieces[b])),
                           minlength=len(polys))

    def _overlap_length(self, lines: np.ndarray) -> np.ndarray:
        a, b = self.pairs(lines)
        if len(a) == 0:
            return np.zeros(len(lines))
        return np.bincount(a, shapely.length(shapely.intersection(lines[a], self.pieces[b])),
                           minlength=len(lines))

    def local(self, polys: np.ndarray) -> list:
        """For each polygon, the union of the land pieces near it (or None)."""
        a, b = self.pairs(polys)
        out: list = [None] * len(polys)
        if len(a) == 0:
            return out
        cut = np.flatnonzero(np.r_[True, a[1:] != a[:-1]])
        for s, e in zip(cut, np.r_[cut[1:], len(a)], strict=True):
            out[int(a[s])] = shapely.union_all(self.pieces[b[s:e]])
        return out


def ocean_areas(pd: PowerDiagram, dry: Dry | None) -> tuple[np.ndarray, np.ndarray]:
    """Per cell: the area of its ocean part (m^2), and whether it meets land."""
    o = pd.area.copy()
    coastal = np.zeros(pd.n, dtype=bool)
    if dry is None:
        return o, coastal
    live = np.flatnonzero(pd.area > 0)
    b = np.empty((len(live), 4))
    kp.csr_bounds(*csr_take(pd.offsets, pd.verts, live), b)
    near = live[dry.boxes_meet(b)]
    if len(near) == 0:
        return o, coastal
    polys = pd.polygons(near)
    hit = dry.meets(polys)
    coastal[near[hit]] = True
    o[near[hit]] -= dry.overlap_area(polys[hit])
    return np.maximum(o, 0.0), coastal


def components(n: int, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Connected-component label (its smallest member) of each of n nodes joined
    by the edges (i, j), by min-label propagation with pointer jumping."""
    lab = np.arange(n)
    while True:
        new = lab.copy()
        np.minimum.at(new, i, lab[j])
        np.minimum.at(new, j, lab[i])
        new = new[new]
        if np.array_equal(new, lab):
            return lab
        lab = new


def newton_direction(pd: PowerDiagram, rhs: np.ndarray, coastal: np.ndarray,
                     dry: Dry | None) -> np.ndarray:
    """The weight change dw (m^2) with J dw = rhs (m^2). J, the Jacobian of the
    cells' ocean areas in the weights, is the graph Laplacian with coefficients
    l_ij / (2 d_ij): l_ij the length of face ij in the ocean, d_ij the distance of
    the sites. J's null space is a constant shift of the weights on each connected
    group of cells, so rhs is first made to sum to zero on each."""
    i, j, a, b = pd.faces()
    ev = pd.verts[b] - pd.verts[a]
    length = np.hypot(ev[:, 0], ev[:, 1])
    wet = coastal[i] | coastal[j]
    if dry is not None and wet.any():
        k = np.flatnonzero(wet)
        segs = shapely.linestrings(np.stack([pd.verts[a[k]], pd.verts[b[k]]], axis=1))
        length[k] = np.maximum(length[k] - dry.overlap_length(segs), 0.0)
    keep = length > 0
    i, j, length = i[keep], j[keep], length[keep]
    coef = length / (2.0 * np.hypot(pd.px[j] - pd.px[i], pd.py[j] - pd.py[i]))
    comp = components(pd.n, i, j)
    mean = np.bincount(comp, rhs, minlength=pd.n) / np.maximum(np.bincount(comp, minlength=pd.n),
                                                                 1)
    rhs = rhs - mean[comp]
    x = np.zeros(pd.n)
    eps = 1e-9 * float(coef.mean()) if len(coef) else 1.0
    ks.laplacian_cg(pd.n, i.astype(np.int64), j.astype(np.int64), coef, eps, rhs, x, 1e-6,
                    4 * pd.n + 100)
    return x


def capacity_diagram(px, py, w, box, share, dry: Dry | None, tol: float, comm: Any = None):
    """The power diagram whose cells' ocean parts hold ``share`` (m^2) each, to the
    relative error tol: damped Newton steps on the weights (Kitagawa, Mérigot and
    Thibert 2019); a step is halved until no cell's ocean part falls below half
    the smallest share (or the smallest part) and the error norm falls by t/2.
    Returns (max relative error, diagram, ocean areas, coastal mask, weights). comm:
    the ranks that all compute it, sharing the diagrams' cells (PowerDiagram)."""
    return _newton(px, py, w, box, share, dry, tol, comm)


def _newton(px, py, w, box, share, dry, tol, comm=None):
    start = time.perf_counter()
    pd = PowerDiagram(px, py, w, box, comm)
    o, coastal = ocean_areas(pd, dry)
    floor = 0.5 * float(share.min())
    res = float(np.linalg.norm(o - share))
    err = float(np.max(np.abs(o - share) / share))
    steps = 0
    for _ in range(CAPACITY_ITERATIONS):
        if err < tol:
            break
        step = newton_direction(pd, share - o, coastal, dry)
        t = 1.0
        while t > 1e-3:
            w_new = w + t * step
            pd_new = PowerDiagram(px, py, w_new, box, comm)
            o_new, coastal_new = ocean_areas(pd_new, dry)
            res_new = float(np.linalg.norm(o_new - share))
            if o_new.min() >= min(floor, float(o.min())) and res_new <= (1 - 0.5 * t) * res:
                break
            t *= 0.5
        else:
            break
        w, pd, o, coastal, res = w_new, pd_new, o_new, coastal_new, res_new
        err = float(np.max(np.abs(o - share) / share))
        steps += 1
        _log.debug("capacity diagram: Newton step %d (length %g), largest cell error %.3g "
                   "(tol %g)", steps, t, err, tol)
    _log.info(f"seeding: the power diagram of {len(px):,} cells holds their shares of the "
              f"ocean to {100 * err:.2g} % after {steps} Newton steps "
              f"({time.perf_counter() - start:.1f} s)")
    return err, pd, o, coastal, w


class Bases:
    """The convex polygon each floe is shrunk from: its cell, or for a cell that
    meets land the part of it clear of land (clear_of_land). CSR, with the cell it
    comes from, its area (m^2) and centroid (m)."""

    def __init__(self, pd: PowerDiagram, coastal: np.ndarray, dry: Dry | None) -> None:
        live = np.flatnonzero(pd.area > 0)
        inner = live[~coastal[live]]
        shore = live[coastal[live]]
        polys = [pd.verts[pd.offsets[k]:pd.offsets[k + 1]] for k in inner]
        cell = list(inner)
        if len(shore):
            for k, v in zip(shore, clear_of_land(pd, shore, dry), strict=True):
                if v is not None:
                    polys.append(v)
                    cell.append(k)
        order = np.argsort(np.asarray(cell, dtype=np.int64), kind="stable")
        self.cell = np.asarray(cell, dtype=np.int64)[order]
        self.offsets, self.verts = csr_from_list([polys[k] for k in order])
        p = csr_mass_properties(self.offsets, self.verts)
        self.area = p["area"]
        self.centre = np.stack([p["cx"], p["cy"]], axis=1)

    def shrunk(self, target: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each base scaled about its centroid to the area min(target, base area)
        (target per base, m^2): (offsets, verts, areas)."""
        lam = np.sqrt(np.clip(target / self.area, 0.0, 1.0))
        counts = np.diff(self.offsets)
        rid = np.repeat(np.arange(len(counts)), counts)
        c = self.centre[rid]
        return self.offsets, c + lam[rid, None] * (self.verts - c), lam * lam * self.area


def clear_of_land(pd: PowerDiagram, idx: np.ndarray, dry: Dry) -> list:
    """For each cell idx that meets land: a convex polygon inside it and clear of
    land ((n, 2) CCW, or None where no ocean is left). From the centre q of the
    largest circle in the cell's largest ocean part, the cell is cut by the line
    normal to q -> p through p (p the land point in it nearest q), moved toward q
    by 1e-9 of the cell's size, until no land is left in it."""
    polys = pd.polygons(idx)
    local = dry.local(polys)
    q = np.full((len(idx), 2), np.nan)
    for k, g in enumerate(polys):
        wet = g if local[k] is None else shapely.difference(g, local[k])
        pieces = [p for p in shapely.get_parts(wet) if shapely.get_type_id(p) == 3]
        if pieces:
            big = max(pieces, key=lambda p: p.area)
            mic = shapely.maximum_inscribed_circle(big, tolerance=1e-3 * math.sqrt(big.area))
            q[k] = shapely.get_coordinates(mic)[0]
    land = np.array([shapely.Polygon() if g is None else g for g in local], dtype=object)
    size = np.sqrt(pd.area[idx])
    todo = np.flatnonzero(np.isfinite(q[:, 0]))
    for _ in range(MAX_COAST_CUTS):
        todo = todo[shapely.intersects(land[todo], polys[todo])]
        if len(todo) == 0:
            break
        near = shapely.shortest_line(shapely.points(q[todo]),
                                     shapely.intersection(polys[todo], land[todo]))
        p = shapely.get_coordinates(near)[1::2]
        nrm = p - q[todo]
        dist = np.hypot(nrm[:, 0], nrm[:, 1])
        ok = dist > 0
        nrm[ok] /= dist[ok, None]
        edge = p - (1e-9 * size[todo])[:, None] * nrm
        tang = np.stack([-nrm[:, 1], nrm[:, 0]], axis=1)
        big = (4.0 * size[todo] + dist)[:, None]
        half = np.stack([edge + big * tang, edge + big * tang - 2 * big * nrm,
                         edge - big * tang - 2 * big * nrm, edge - big * tang], axis=1)
        cut = shapely.intersection(polys[todo], shapely.polygons(half))
        polys[todo] = cut
        dead = ~ok | (shapely.get_type_id(cut) != 3) | shapely.is_empty(cut)
        q[todo[dead]] = np.nan
        todo = todo[~dead]
    out: list = []
    for k, g in enumerate(polys):
        if (not np.isfinite(q[k, 0]) or shapely.get_type_id(g) != 3 or g.is_empty
                or shapely.intersects(land[k], g)):
            out.append(None)
            continue
        v = shapely.get_coordinates(g.exterior)[:-1]
        out.append(v if shapely.is_ccw(g.exterior) else v[::-1].copy())
    return out
