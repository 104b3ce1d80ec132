"""Periodic boundaries (domain.periodic): wrapped positions and pairs across the seam.

A periodic axis joins the basin's two sides along it: a floe that leaves across
x = Lx is back at x = 0 (and y), with all its state, and floes on either side of
the seam touch and stay bonded across it. Floes are kept once, at wrapped
positions in [0, L); a pair across the seam is computed in one canonical frame
(floe A, the smaller global id, where it is; floe B shifted by a whole period next
to it), so it is the same computation, with the same bits, on every rank that
holds it and on any number of ranks (docs/parallel.md, docs/model.md §4).

:class:`PeriodicPairs` finds the candidate pairs of a step through image points;
:func:`check_length` refuses a periodic axis too short for the halo.
"""

from __future__ import annotations

import math

import numpy as np

from pdem.config import Config, ConfigError
from pdem.floes import FloeSet
from pdem.kernels.periodic import (
    canonical_pairs,
    image_points,
    merge_pairs,
    minimum_image,
    wrap_into,
    wrap_positions,
)
from pdem.workspace import Workspace

__all__ = ["PeriodicPairs", "check_length", "periodic_land", "periods", "wrap", "wrap_floes"]


def periods(cfg: Config) -> tuple[float, float]:
    """(Lx, Ly) (m) of the periodic axes of cfg, 0.0 for an axis that is not periodic."""
    lx, ly = cfg.domain.size
    p = cfg.domain.periodic
    return (float(lx) if "x" in p else 0.0, float(ly) if "y" in p else 0.0)


def wrap_floes(floes: FloeSet, lengths: tuple[float, float]) -> int:
    """Wrap the centroids of floes into [0, L) along the periodic axes (lengths from
    :func:`periods`); returns how many coordinates moved."""
    lx, ly = lengths
    if not (lx or ly):
        return 0
    return int(wrap_positions(floes.n, floes.x, floes.y, lx, ly))


def wrap(v: np.ndarray, length: float) -> np.ndarray:
    """A copy of positions v (m) moved into [0, length) by whole periods (length 0:
    unchanged)."""
    v = np.array(v, dtype=np.float64)
    if length:
        wrap_into(v, v.size, float(length))
    return v


def periodic_land(polygons: list, lengths: tuple[float, float]) -> list:
    """The land polygons of a basin (shapely, model plane, m; clipped to it) continued
    across its periodic sides: the union of the land and its copies one period away
    along each periodic axis ((Lx, Ly) m, 0: not periodic), cut to a quarter period
    beyond each periodic side, one polygon per connected body. Land cut by a seam is
    one body again, so a floe on the seam meets one coast (no joint there), and a
    floe near a side meets the land across the seam (a floe's bounding radius is
    below a quarter period, check_length)."""
    import shapely
    from shapely.affinity import translate

    lx, ly = (float(v) for v in lengths)
    if not polygons or not (lx or ly):
        return list(polygons)
    land = shapely.union_all(list(polygons))
    copies = [translate(land, sx * lx, sy * ly)
              for sx in ((-1, 0, 1) if lx else (0,)) for sy in ((-1, 0, 1) if ly else (0,))]
    whole = shapely.union_all(copies)
    x0, y0, x1, y1 = land.bounds
    box = shapely.box(-0.25 * lx if lx else x0, -0.25 * ly if ly else y0,
                      1.25 * lx if lx else x1, 1.25 * ly if ly else y1)
    return [g for g in shapely.get_parts(shapely.intersection(whole, box))
            if g.geom_type == "Polygon" and g.area > 0.0]


def check_length(cfg: Config, r_max: float) -> None:
    """Raise ConfigError when a periodic axis is shorter than twice the halo, 2 (2 r_max
    + parallel.halo_skin) (m; r_max the largest floe bounding radius): then a floe
    could meet two images of one floe, or its own."""
    lx, ly = periods(cfg)
    halo = 2.0 * float(r_max) + cfg.parallel.halo_skin
    for axis, length in (("x", lx), ("y", ly)):
        if length and not length > 2.0 * halo:
            size = ", ".join(f"{v:g}" for v in cfg.domain.size)
            raise ConfigError(
                f"domain.size = [{size}] is too short along {axis} for domain.periodic = "
                f"{list(cfg.domain.periodic)}: a periodic axis must be longer than twice "
                f"the halo, 2 x (2 x {r_max:.6g} m, the largest floe bounding radius, + "
                f"parallel.halo_skin = {cfg.parallel.halo_skin:g} m) = {2 * halo:.6g} m, so "
                f"that no floe meets two images of one floe; make the basin longer, the "
                f"floes smaller or parallel.halo_skin smaller", key="domain.size",
                value=cfg.domain.size)


class PeriodicPairs:
    """Candidate floe pairs of a step on a periodic basin, in their canonical frames.

    lengths: (Lx, Ly) (m), 0 for an axis that is not periodic. ``region``: the part of
    the plane whose floes this rank owns, (x0, y0, x1, y1) (m, infinite for an open
    side): the whole basin on one rank (the default), else the rank's subdomain
    (pdem.parallel.decomposition.Decomposition.region). The broad phase runs over the
    floes and their images near the region; a pair is kept when one floe is owned
    and the bounding circles touch in the canonical frame.
    """

    def __init__(self, lengths: tuple[float, float]) -> None:
        self.lx, self.ly = (float(v) for v in lengths)
        if not (self.lx or self.ly):
            raise ValueError("PeriodicPairs needs a periodic axis")
        inf = math.inf
        self.region = (0.0 if self.lx else -inf, 0.0 if self.ly else -inf,
                       self.lx if self.lx else inf, self.ly if self.ly else inf)
        # radius margin of the points: the canonical test differs from the test on
        # the points by a few roundings of coordinates of the basin's size
        self.grow = 64.0 * float(np.spacing(max(self.lx, self.ly)))
        self.buf = Workspace()
        self.n_points = 0

    def _points(self, f: FloeSet, owned: np.ndarray) -> tuple[int, int]:
        n = f.n
        rmax = float(f.radius[:n].max()) if n else 0.0
        reach = 2.0 * (rmax + 2.0 * self.grow)
        x0, y0, x1, y1 = self.region
        cap = 2 * n + 16
        while True:
            b = self.buf
            arrays = tuple(a[:cap] for a in (
                b.get("px", cap), b.get("py", cap), b.get("pr", cap),
                b.get("pid", cap, dtype=np.int64), b.get("prow", cap, dtype=np.int64),
                b.get("psx", cap, dtype=np.int64), b.get("psy", cap, dtype=np.int64)))
            count, nreal = image_points(n, f.x, f.y, f.radius, f.gid, owned, self.lx,
                                        self.ly, x0, y0, x1, y1, reach, self.grow, *arrays)
            if count <= cap:
                return count, nreal
            cap = count + count // 4

    def pairs(self, f: FloeSet, owned: np.ndarray, cells,
              bonded: tuple[np.ndarray, np.ndarray, int] | None = None):
        """(pi, pj, sx, sy, n): the candidate pairs of floes f (sorted by gid) with an
        owned floe (owned: int8 per floe), floe pi (A) before pj (B), sorted by (gid A,
        gid B), each once, bonded pairs (sorted keys) left out; sx, sy (m): B's shift
        into A's frame. cells: the broad phase (pdem.contact.VerletList) over the
        points."""
        npts, nreal = self._points(f, owned)
        self.n_points = npts
        b = self.buf
        px, py, pr = (b.get(k, npts)[:npts] for k in ("px", "py", "pr"))
        pid, prow, psx, psy = (b.get(k, npts, dtype=np.int64)[:npts]
                               for k in ("pid", "prow", "psx", "psy"))
        pp, pq = cells.pairs(px, py, pr, pid)
        m = len(pp)
        a1, b1, a2, b2 = (b.get(k, m, dtype=np.int64) for k in ("a1", "b1", "a2", "b2"))
        sx2, sy2 = b.get("sx2", m), b.get("sy2", m)
        n1, n2 = canonical_pairs(pp, pq, m, nreal, prow, psx, psy, f.gid, f.x, f.y, f.radius,
                                 owned, self.lx, self.ly, a1, b1, a2, b2, sx2, sy2)
        # the image pairs are a few along the seams: sort them by (gid A, gid B)
        order2 = np.lexsort((f.gid[b2[:n2]], f.gid[a2[:n2]])).astype(np.int64)
        ka, kb, nb = bonded if bonded is not None else (_NO_KEY, _NO_KEY, 0)
        out_a, out_b = (b.get(k, n1 + n2, dtype=np.int64) for k in ("oa", "ob"))
        out_sx, out_sy = b.get("osx", n1 + n2), b.get("osy", n1 + n2)
        k = merge_pairs(f.gid, a1, b1, n1, a2, b2, sx2, sy2, order2, n2, ka, kb, nb,
                        out_a, out_b, out_sx, out_sy)
        return out_a[:k], out_b[:k], out_sx[:k], out_sy[:k], k

    def bond_shifts(self, ia: np.ndarray, ib: np.ndarray, n: int, f: FloeSet,
                    sx: np.ndarray, sy: np.ndarray) -> None:
        """sx, sy[:n] (m) = the shift of floe ib[k] into floe ia[k]'s frame (minimum
        image: bonded floes are far closer than half a period)."""
        minimum_image(ia, ib, n, f.x, f.y, self.lx, self.ly, sx, sy)


_NO_KEY = np.zeros(0, dtype=np.int64)
