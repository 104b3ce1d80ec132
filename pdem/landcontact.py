"""LandContacts: the floe–land contacts of one step, with their persistent state.

Pipeline (kernels in pdem.kernels.land): the owned floes' bounding circles against a
static grid of the rank's land pieces → clipping per (floe, piece) → one contact per
floe and connected part of a body (the pieces' sums) → state carried by key → the
force law of floe–wall contacts (pdem.kernels.forces.contact_forces with an
immovable partner) → per-floe sums. The state table is keyed (floe gid, body *
COMPONENTS + k) and holds, beyond the pair state, each contact's point (m) that the
next step matches its contacts to (docs/model.md §4, "Land").
"""

from __future__ import annotations

import numpy as np

from pdem.kernels.broadphase import list_still_valid
from pdem.kernels.contact import NCOL
from pdem.kernels.forces import NFCOL, VPN, accumulate, contact_forces, summarize
from pdem.kernels.land import (
    NRAW,
    grid_build,
    land_approach_list,
    land_candidates,
    land_contacts,
    land_geometry,
    land_touching,
    set_points,
)
from pdem.land import COMPONENTS, LAND_KEY, Land
from pdem.pairs import DSX, DSY, STATE, VP, VRC, ContactTable
from pdem.workspace import Workspace

#: State columns of a land contact: the pair state, then its contact point (m).
LAND_STATE = (*STATE, "point_x", "point_y")
PX, PY = len(STATE), len(STATE) + 1


class LandIndex:
    """A rank's land pieces and their static structures: a uniform grid of the
    pieces' bounding circles (cell about twice the largest radius) and the shared
    faces between pieces of one body as CSR, both directions."""

    def __init__(self, land: Land) -> None:
        self.land = land
        n = land.n
        self.body = np.ascontiguousarray(land.body)
        ne = len(land.edge_i)
        a = np.concatenate([land.edge_i, land.edge_j])
        b = np.concatenate([land.edge_j, land.edge_i])
        p0 = np.concatenate([land.edge_p0, land.edge_p0]).reshape(-1, 2)
        p1 = np.concatenate([land.edge_p1, land.edge_p1]).reshape(-1, 2)
        order = np.lexsort((b, a)) if 2 * ne else np.zeros(0, dtype=np.int64)
        self.adj_piece = np.ascontiguousarray(b[order], dtype=np.int64)
        self.adj_p0 = np.ascontiguousarray(p0[order])
        self.adj_p1 = np.ascontiguousarray(p1[order])
        self.adj_start = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(a, minlength=n)[:n], out=self.adj_start[1:])
        self.max_radius = float(land.radius.max()) if n else 0.0
        if n:
            x0 = float((land.cx - land.radius).min())
            y0 = float((land.cy - land.radius).min())
            x1 = float((land.cx + land.radius).max())
            y1 = float((land.cy + land.radius).max())
            cell = max(2.0 * self.max_radius, 1e-9 * max(x1 - x0, y1 - y0, 1.0))
            # at most a few cells per piece
            while (int((x1 - x0) / cell) + 1) * (int((y1 - y0) / cell) + 1) > 4 * n + 64:
                cell *= 2.0
            ncx, ncy = int((x1 - x0) / cell) + 1, int((y1 - y0) / cell) + 1
        else:
            x0 = y0 = 0.0
            cell, ncx, ncy = 1.0, 1, 1
        self.grid = (x0, y0, cell, ncx, ncy)
        start = np.zeros(ncx * ncy + 1, dtype=np.int64)
        total = grid_build(land.cx, land.cy, land.radius, n, x0, y0, cell, ncx, ncy, start,
                           np.zeros(0, dtype=np.int64))
        items = np.zeros(total, dtype=np.int64)
        grid_build(land.cx, land.cy, land.radius, n, x0, y0, cell, ncx, ncy, start, items)
        self.start, self.items = start, items
        self.stamp = np.zeros(n, dtype=np.int64)


class LandContacts:
    """Floe–land contacts of the owned floes (pdem.mechanics.ContactMechanics calls
    forces() after the walls).

    The (floe, piece) candidates are kept across steps like the floes' VerletList: the
    list holds the pairs whose bounding circles come within a skin s of each other
    (s = skin_fraction × the largest floe radius at the build, m), and stays valid
    while the owned floes are those of the build (same n, gids and ownership) and none
    has moved more than s (the land does not move). Each step filters it to exactly the
    pairs a fresh search gives, in the same order: the same bits for any skin;
    skin_fraction = 0 searches afresh every step."""

    def __init__(self, land: Land, skin_fraction: float = 0.0) -> None:
        if not skin_fraction >= 0.0:
            raise ValueError(f"skin_fraction must be >= 0, got {skin_fraction!r}")
        self.index = LandIndex(land)
        self.pairs = ContactTable(ncol=len(LAND_STATE))
        self.buf = Workspace()
        self.skin_fraction = float(skin_fraction)
        self.n = 0  # contacts of the last step
        self.nc = 0  # (floe, piece) candidates of the last step
        self.na = 0  # rows of the approach list
        self.builds = 0  # candidate lists built so far
        self._list_n = -1  # floes (local view) of the candidate list's build; -1: none
        self._list_m = 0

    def set_land(self, land: Land) -> None:
        """Hold other pieces from now on (after a re-cut of the basin); the contact
        state stays (its keys do not name pieces)."""
        self.index = LandIndex(land)
        self._list_n = -1

    def _search(self, f, owned: np.ndarray, radius: np.ndarray, prefix: str) -> int:
        """land_candidates of the owned floes with bounding radii `radius` into the
        buffers prefix+"f", prefix+"p"; returns their number."""
        ix = self.index
        land = ix.land
        x0, y0, cell, ncx, ncy = ix.grid
        cap = max(2 * f.n, 16)
        while True:
            cf = self.buf.get(prefix + "f", cap, dtype=np.int64)
            cp = self.buf.get(prefix + "p", cap, dtype=np.int64)
            nc = land_candidates(f.n, f.x, f.y, radius, owned, x0, y0, cell, ncx, ncy,
                                 ix.start, ix.items, land.cx, land.cy, land.radius, ix.stamp,
                                 cf, cp)
            if nc <= len(cf):
                return nc
            cap = nc

    def _list_valid(self, f, owned: np.ndarray) -> bool:
        n = f.n
        b = self.buf
        return n == self._list_n and list_still_valid(
            f.x, f.y, f.gid, b.get("x0", n), b.get("y0", n), b.get("gid0", n, dtype=np.int64),
            n, self._skin * (1 - 1e-9), owned, b.get("owned0", n, dtype=owned.dtype))

    def _candidates(self, f, owned: np.ndarray) -> tuple[np.ndarray, ...]:
        """This step's (floe, piece) candidates: (floes, pieces, their slots in the kept
        list or -1, number)."""
        if self.skin_fraction == 0.0:
            nc = self._search(f, owned, f.radius, "c")
            cq = self.buf.get("cq", max(nc, 1), dtype=np.int64)
            cq[:nc] = -1
            return self.buf.get("cf", nc, dtype=np.int64), self.buf.get(
                "cp", nc, dtype=np.int64), cq, nc
        n = f.n
        if not self._list_valid(f, owned):
            self._skin = self.skin_fraction * (float(f.radius[:n].max()) if n else 0.0)
            r_skin = self.buf.get("r_skin", n)[:n]
            np.add(f.radius[:n], self._skin, out=r_skin)
            self._list_m = self._search(f, owned, r_skin, "l")
            self.buf.get("sep", self._list_m, dtype=np.int64)[: self._list_m] = -1
            self.buf.get("x0", n)[:n] = f.x[:n]
            self.buf.get("y0", n)[:n] = f.y[:n]
            self.buf.get("gid0", n, dtype=np.int64)[:n] = f.gid[:n]
            self.buf.get("owned0", n, dtype=owned.dtype)[:n] = owned[:n]
            self._list_n = n
            self.builds += 1
        m = self._list_m
        cf, cp, cq = (self.buf.get(k, max(m, 1), dtype=np.int64) for k in ("cf", "cp", "cq"))
        ix = self.index
        nc = land_touching(self.buf.get("lf", m, dtype=np.int64),
                           self.buf.get("lp", m, dtype=np.int64), m, f.x, f.y, f.radius,
                           ix.land.cx, ix.land.cy, ix.land.radius, cf, cp, cq)
        return cf, cp, cq, nc

    def forces(self, mech, f, verts: np.ndarray, owned: np.ndarray, fx: np.ndarray,
               fy: np.ndarray, mz: np.ndarray, stats) -> None:
        """Add the land contact forces of the owned floes of f (local view; verts: its
        world vertices) to fx, fy, mz and count them in stats (pdem.mechanics.
        ContactStats: n_land_contacts, n_ridges, n_yielding, dt_critical)."""
        ix = self.index
        land = ix.land
        self.n = self.nc = self.na = 0
        if land.n == 0:
            self.pairs.update(self.pairs.key_a, self.pairs.key_b, 0)
            return
        cf, cp, cq, nc = self._candidates(f, owned)
        self.nc = nc
        raw = self.buf.get("raw", nc, cols=NRAW)
        hit = self.buf.get("hit", nc, dtype=np.int64)
        sep = self.buf.get("sep", 1, dtype=np.int64)  # the kept list's separating edges
        land_geometry(f.offsets, verts, f.x, f.y, f.u, f.v, f.omega, f.h, f.radius, land.offsets,
                      land.verts, land.cx, land.cy, cf, cp, cq, sep, nc, raw, hit)
        t = self.pairs
        ia = self.buf.get("ia", nc, dtype=np.int64)
        kb = self.buf.get("kb", nc, dtype=np.int64)
        ga = self.buf.get("ga", nc, dtype=np.int64)
        geom = self.buf.get("geom", nc, cols=NCOL)
        work = [self.buf.get(k, nc, dtype=np.int64) for k in ("parent", "root", "ord")]
        used = self.buf.get("used", max(t.n, 1), dtype=np.int64)
        n = land_contacts(cf, cp, nc, raw, hit, ix.body, ix.adj_start, ix.adj_piece,
                          ix.adj_p0, ix.adj_p1, f.offsets, verts, f.x, f.y, f.h, f.gid,
                          COMPONENTS, t.key_a, t.key_b, t.state, t.n, PX, PY, *work, used,
                          ia, kb, geom)
        if n < 0:
            raise RuntimeError(f"a floe touches one land body in more than {COMPONENTS} "
                               f"separate places")
        ga[:n] = f.gid[ia[:n]]
        t.update(ga, kb, n)
        set_points(geom, n, t.state, PX, PY)
        self.n, self.geom, self.ia, self.kb = n, geom, ia, kb
        ib = self.buf.get("ib", n, dtype=np.int64)
        ib[:n] = -1
        self.ib = ib
        out = self.buf.get("force", n, cols=NFCOL)
        # land does not move: the partner velocity of every row is zero
        self._still = self.buf.get("still", max(n, 1))
        self._still[:] = 0.0
        st = t.state
        k_ne, k_np, k_r, eta, m, mu, kappa, k_s, ridging, ell, law, modulus = mech.params
        contact_forces(geom, n, ia, ib, f.x, f.y, f.u, f.v, f.omega, f.mass, f.inertia,
                       st[:, VP], st[:, DSX], st[:, DSY], st[:, VRC], k_ne, k_np, k_r, eta, m,
                       mu, kappa, k_s, ridging, ell, law, modulus, *mech._steps,
                       mech.yield_weight, self._still, self._still, out)
        nfl = f.n
        count = mech.buf.get("count", nfl, dtype=np.int32)
        start = mech.buf.get("start", nfl + 1, dtype=np.int32)
        entry = mech.buf.get("entry", 2 * n, dtype=np.int32)
        accumulate(nfl, ia, ib, n, out, geom, f.x, f.y, count, start, entry, fx, fy, mz)
        ridges, yielding, counted, dtc = summarize(out, n, ia, owned)
        self.force = out
        stats.n_land_contacts = counted
        stats.n_ridges += ridges
        stats.n_yielding += yielding
        stats.dt_critical = min(stats.dt_critical, dtc)
        af = self.buf.get("af", max(nc, 1), dtype=np.int64)
        at = self.buf.get("at", max(nc, 1), dtype=np.int64)
        self.na = land_approach_list(cf, nc, ia, n, af, at)
        self.approach = (af, at)

    def partner(self, k: int) -> int:
        """The reported partner id of contact row k: LAND_KEY - body."""
        return LAND_KEY - int(self.kb[k]) // COMPONENTS

    def ridge_rows(self) -> np.ndarray:
        """Mask of this step's contacts with a ridged volume (rows of forces())."""
        return self.force[: self.n, VPN] > 0.0
