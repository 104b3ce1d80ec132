"""Breakable floes (issue 19): every floe a cluster of bonded convex grains.

:func:`grain_floes` tessellates each floe of a FloeSet (from any source: the Voronoi
field, a floe file, the Fram Strait case) into convex grains: the Voronoi cells of a
jittered square lattice of seeds at ``grains.grain_size``, clipped to the floe's convex
pieces. :func:`grain_bonds` freezes the grains of one floe together along their
shared faces with the paper's bonds (pdem.bonds.freeze; with ``bond.enabled`` the
faces between floes too, as for any cover). :func:`floe_labels` gives the floe each
grain belongs to now: the connected components of the intact bonds, labelled by their
smallest global id (the same on any number of ranks). The formulation is in
docs/lifecycle.md, "Breakable floes".
"""

from __future__ import annotations

import math

import numpy as np
import shapely

from pdem.bonds import BondNetwork, freeze
from pdem.config import Config, ConfigError
from pdem.floes import FloeSet
from pdem.geometry import FloeField, GeometryError, csr_from_list
from pdem.kernels import bonds as kb
from pdem.kernels.grains import clip_convex_polygon, component_labels
from pdem.periodic import periods

__all__ = ["MARGIN", "floe_labels", "grain_bonds", "grain_floes", "lattice_seeds"]

#: Seeds closer than MARGIN × the lattice spacing to their piece's boundary are dropped:
#: with a jitter of at most a quarter spacing, every grain holds a disc of radius
#: MARGIN × spacing about its seed (no slivers, no tiny time steps).
MARGIN = 0.25
#: Vertices of a grain closer than EPS × the lattice spacing are merged.
EPS = 1e-9


def _check_tiling(grains: FloeSet, src: np.ndarray, floes: FloeSet, source: str) -> None:
    """GeometryError naming the first floe whose grains do not add up to the area of
    their piece (to 1e-9 relative) or that has a grain without positive area: a
    tessellation gone wrong."""
    total = np.bincount(src, weights=grains.area, minlength=floes.n)
    bad = np.flatnonzero(np.abs(total - floes.area) > 1e-9 * floes.area)
    bad = np.union1d(bad, src[grains.area <= 0.0])
    if len(bad):
        i = int(bad[0])
        raise GeometryError(source, int(floes.floe_id[i]), f"its grains cover "
                            f"{total[i]:.12g} m^2 of its piece {i} of {floes.area[i]:.12g} "
                            f"m^2", "floe")


def lattice_seeds(bounds: tuple[float, float, float, float], grain_size: float,
                  jitter: float, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """Seeds (k, 2) (m) of a square-ish lattice over bounds (xmin, ymin, xmax, ymax):
    round(W / grain_size) x round(H / grain_size) cells (at least 1 x 1) at the
    cells' centres, each moved by up to jitter × the cell side along each axis (uniform,
    drawn from rng); also the smaller cell side (m)."""
    x0, y0, x1, y1 = bounds
    nx = max(1, round((x1 - x0) / grain_size))
    ny = max(1, round((y1 - y0) / grain_size))
    sx, sy = (x1 - x0) / nx, (y1 - y0) / ny
    gx, gy = np.meshgrid(x0 + (np.arange(nx) + 0.5) * sx, y0 + (np.arange(ny) + 0.5) * sy)
    d = rng.uniform(-jitter, jitter, (nx * ny, 2)) * np.array([sx, sy])
    return np.stack([gx.ravel(), gy.ravel()], axis=1) + d, min(sx, sy)


def _piece_grains(piece: np.ndarray, seeds: np.ndarray, eps: float) -> list[np.ndarray]:
    """The Voronoi cells of seeds (all inside the convex CCW piece (k, 2), m) cut by it
    (pdem.kernels.grains.clip_convex_polygon: a convex cell cut by a convex piece is
    convex), in seed order; the piece itself for fewer than two seeds. eps (m): vertices
    closer are merged."""
    if len(seeds) < 2:
        return [piece]
    box = shapely.box(*piece.min(axis=0), *piece.max(axis=0))
    cells = shapely.voronoi_polygons(shapely.multipoints(seeds), extend_to=box, ordered=True)
    bx, by = np.ascontiguousarray(piece[:, 0]), np.ascontiguousarray(piece[:, 1])
    out = []
    for cell in cells.geoms:
        c = np.asarray(cell.exterior.coords)[:-1]
        if not shapely.is_ccw(cell.exterior):
            c = c[::-1]
        size = len(c) + len(piece) + 1
        px, py, qx, qy = (np.empty(size) for _ in range(4))
        m = clip_convex_polygon(np.ascontiguousarray(c[:, 0]), np.ascontiguousarray(c[:, 1]),
                                len(c), bx, by, len(piece), eps, px, py, qx, qy)
        if m >= 3:  # a cell holds its seed, MARGIN x spacing inside the piece
            out.append(np.stack([px[:m], py[:m]], axis=1))
    return out


def grain_floes(floes: FloeSet, grain_size: float, *, seed: int = 0, jitter: float = 0.25,
                max_grains: int | None = None, source: str = "grains") -> FloeSet:
    """The floes as clusters of convex grains (gid 0..n-1 in floe order).

    Each floe (the convex pieces of floes that share a floe_id) gets the seeds of
    lattice_seeds over its bounding box, from a generator keyed by (seed, floe id);
    a seed is kept in the piece that holds it when it lies at least MARGIN × the
    lattice spacing inside that piece; every piece is cut into the Voronoi cells of
    its seeds (a piece with fewer than two becomes one grain). A grain takes its
    piece's thickness, floe_id and rigid-body velocity at the grain's centroid
    (u - omega (y - y_p), v + omega (x - x_p), omega); it starts at theta = 0. The grains
    of a piece tile it: their areas sum to the piece's. max_grains: a ConfigError
    (key grains.max_grains) when the floes would make more grains. grain_size (m),
    jitter (fraction of the spacing, in [0, 0.25])."""
    if not (grain_size > 0 and math.isfinite(grain_size)):
        raise ConfigError(f"{source}: grains.grain_size = {grain_size!r} must be positive "
                          f"and finite (m)", key="grains.grain_size", value=grain_size,
                          source=source)
    if not 0.0 <= jitter <= 0.25:
        raise ConfigError(f"{source}: grains.jitter = {jitter!r} must lie in [0, 0.25]",
                          key="grains.jitter", value=jitter, source=source)
    verts = floes.world_vertices()
    rings = [verts[floes.offsets[i]:floes.offsets[i + 1]] for i in range(floes.n)]
    pieces = np.array([shapely.Polygon(r) for r in rings], dtype=object)
    if max_grains is not None:
        expected = float(np.sum(floes.area)) / grain_size ** 2
        if expected > max_grains:
            raise ConfigError(
                f"{source}: grains.grain_size = {grain_size:g} m would cut the "
                f"{floes.n} floe pieces ({np.sum(floes.area):.4g} m^2) into about "
                f"{expected:.3g} grains, more than grains.max_grains = {max_grains}",
                key="grains.max_grains", value=max_grains, source=source)
    polys: list[np.ndarray] = []
    src: list[int] = []
    fids, first = np.unique(floes.floe_id, return_index=True)
    for fid in fids[np.argsort(first, kind="stable")]:  # floes in the order they come
        rows = np.flatnonzero(floes.floe_id == fid)
        b = shapely.bounds(pieces[rows])
        box = (b[:, 0].min(), b[:, 1].min(), b[:, 2].max(), b[:, 3].max())
        rng = np.random.default_rng([int(seed), int(fid), 0x6772])  # "gr"
        seeds, spacing = lattice_seeds(box, grain_size, jitter, rng)
        pts = shapely.points(seeds)
        for i in rows.tolist():
            inner = shapely.buffer(pieces[i], -MARGIN * spacing)
            keep = shapely.contains(inner, pts) if not inner.is_empty else \
                np.zeros(len(seeds), dtype=bool)
            grains = _piece_grains(rings[i], seeds[keep], EPS * spacing)
            polys.extend(grains)
            src.extend([i] * len(grains))
    offsets, gv = csr_from_list(polys)
    b = shapely.bounds(pieces)
    field = FloeField(bounds=(b[:, 0].min(), b[:, 1].min(), b[:, 2].max(), b[:, 3].max()),
                      offsets=offsets, verts=gv, thickness=floes.h[np.asarray(src)],
                      floe_id=np.arange(len(polys)), source=source)
    s = np.asarray(src, dtype=np.int64)  # each grain's source piece
    out = FloeSet.from_field(field, density=floes.density)
    _check_tiling(out, s, floes, source)
    out.floe_id[:] = floes.floe_id[s]
    out.omega[:] = floes.omega[s]
    out.u[:] = floes.u[s] - floes.omega[s] * (out.y - floes.y[s])
    out.v[:] = floes.v[s] + floes.omega[s] * (out.x - floes.x[s])
    return out


def grain_bonds(grains: FloeSet, cfg: Config) -> BondNetwork:
    """The bonds of breakable floes: pdem.bonds.freeze of the grains with the [bond]
    tolerance, Weibull modulus and domain.seed, across periodic seams too; without
    bond.enabled only the bonds between grains of one floe (the same floe_id) are kept
    (bond ids renumbered in order), with it every touching pair (a frozen cover)."""
    b = cfg.bond
    net = freeze(grains, b.freeze_tolerance, b.weibull_modulus, cfg.domain.seed,
                 periods(cfg))
    if b.enabled or net.n == 0:
        return net
    order = np.argsort(grains.gid, kind="stable")
    sorted_gid = grains.gid[order]
    fa = grains.floe_id[order[np.searchsorted(sorted_gid, net.gid_a)]]
    fb = grains.floe_id[order[np.searchsorted(sorted_gid, net.gid_b)]]
    keep = fa == fb
    rows = net.rows[keep].copy()
    rows[:, kb.BID] = np.arange(len(rows))
    return BondNetwork(gid_a=net.gid_a[keep].copy(), gid_b=net.gid_b[keep].copy(), rows=rows,
                       vertex_xy=net.vertex_xy)


def floe_labels(network: BondNetwork, failed_ids: np.ndarray, n: int) -> np.ndarray:
    """The floe of each of the n grains (global ids 0..n-1) now: the smallest global id
    of its connected component over the network's bonds less those failed (bond ids
    failed_ids). int64 (n,)."""
    intact = np.ones(network.n, dtype=np.int8)
    intact[np.asarray(failed_ids, dtype=np.int64)] = 0
    out = np.empty(int(n), dtype=np.int64)
    component_labels(int(n), network.gid_a, network.gid_b, intact, out)
    return out
