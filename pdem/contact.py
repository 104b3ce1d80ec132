"""Contact detection between floes: broad phase, GJK, clipping, and the contact geometry.

`CellList` finds candidate pairs; `contact_geometry` is the public, one-pair
entry point to the narrow-phase kernels (for tests, notebooks and users). The
simulation calls the batch kernel `pdem.kernels.contact.pair_geometry` directly.
"""

from dataclasses import dataclass

import numpy as np

from pdem.kernels.bonds import drop_bonded
from pdem.kernels.broadphase import (
    cell_list_pairs,
    grid_extent,
    list_still_valid,
    moved_since,
    same_filters,
    touching_pairs,
)
from pdem.kernels.contact import (
    AREA,
    CPX,
    CPY,
    DVDT,
    GN,
    MOTION_MARGIN,
    NCOL,
    SX,
    SY,
    VOL,
    pair_geometry,
)
from pdem.kernels.contact import clip_pair as _clip_pair
from pdem.kernels.pairtable import keep_owned_pairs, orient_pairs


class CellList:
    """Reusable broad phase: owns its work arrays and grows them when needed."""

    def __init__(self, capacity: int = 1024) -> None:
        # floe indices as int32 (half the memory; a rank holds far fewer than 2^31 floes)
        self.start = np.empty(0, dtype=np.int32)
        self.cell_of = np.empty(0, dtype=np.int32)
        self.sidx = np.empty(0, dtype=np.int32)
        self.sxyr = np.empty((3, 0))
        self.pair_i = np.empty(capacity, dtype=np.int32)
        self.pair_j = np.empty(capacity, dtype=np.int32)

    def pairs(
        self, x: np.ndarray, y: np.ndarray, r: np.ndarray, n: int | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Candidate pairs (i < j, sorted) among the first n floes; views into owned arrays."""
        n = len(x) if n is None else n
        if n < 2:
            return self.pair_i[:0], self.pair_j[:0]
        xmin, ymin, xmax, ymax, rmax = grid_extent(x, y, r, n)
        # Cells of half the largest radius: floe i scans a box of side
        # 2 (r_i + r_max) + cell, a third of the 3x3 stencil of 2 r_max cells.
        cell = max(0.5 * rmax, 1e-12 * max(xmax - xmin, ymax - ymin, 1.0))
        ncx = int((xmax - xmin) / cell) + 1
        ncy = int((ymax - ymin) / cell) + 1
        # Keep the grid no larger than ~4 cells per floe (a few far-flung floes
        # must not blow up memory); wider cells only cost more distance checks.
        while ncx * ncy > 4 * n + 16:
            cell *= 1.5
            ncx = int((xmax - xmin) / cell) + 1
            ncy = int((ymax - ymin) / cell) + 1
        if self.start.shape[0] < ncx * ncy + 1:
            self.start = np.empty(ncx * ncy + ncx * ncy // 8 + 1, dtype=np.int32)
        if self.sidx.shape[0] < n:
            cap = n + n // 8
            self.cell_of = np.empty(cap, dtype=np.int32)
            self.sidx = np.empty(cap, dtype=np.int32)
            self.sxyr = np.empty((3, cap))
        sx, sy, sr = self.sxyr
        while True:
            count = cell_list_pairs(
                x, y, r, n, rmax, xmin, ymin, cell, ncx, ncy, self.start, self.cell_of,
                sx, sy, sr, self.sidx, self.pair_i, self.pair_j,
            )
            if count <= self.pair_i.shape[0]:
                return self.pair_i[:count], self.pair_j[:count]
            # an eighth spare, as pdem.workspace (the count drifts little from call to call)
            self.pair_i = np.empty(count + count // 8, dtype=np.int32)
            self.pair_j = np.empty(count + count // 8, dtype=np.int32)


#: The bond keys of a field without bonds: (key_a, key_b, count).
NO_BONDS = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), 0)


def filter_pairs(pi: np.ndarray, pj: np.ndarray, n: int, gid: np.ndarray, owned: np.ndarray,
                 key_a: np.ndarray, key_b: np.ndarray, nkey: int) -> int:
    """Orient the candidate pairs pi, pj[:n] in place (gid[i] < gid[j]), sort them by
    (gid[i], gid[j]), keep those with an owned floe and not in the sorted bond keys
    key_a, key_b[:nkey]; returns their number (the contact step's candidates,
    pdem.mechanics)."""
    if not orient_pairs(gid, pi, pj, n):
        order = np.lexsort((gid[pj[:n]], gid[pi[:n]]))
        pi[:n] = pi[:n][order]
        pj[:n] = pj[:n][order]
    n = keep_owned_pairs(pi, pj, n, owned)
    if nkey:
        n = drop_bonded(gid, pi, pj, n, key_a, key_b, nkey)
    return n


class VerletList:
    """Candidate pairs kept across steps (a Verlet list with a skin).

    The list holds the pairs whose bounding circles come within a skin s of each
    other, s = skin_fraction × the largest bounding radius at the build (m), found
    by a CellList over radii r + s/2. While no floe has moved more than s/2 since
    the build and the floe set (n and the gid order) is the same, every pair that
    touches now is in the list, and each step filters it to exactly the pairs a
    fresh CellList would give, in the same (i, j) order: the results are the same
    bits for any skin. skin_fraction = 0: a fresh CellList every step.
    """

    def __init__(self, skin_fraction: float = 0.0) -> None:
        if not skin_fraction >= 0.0:
            raise ValueError(f"skin_fraction must be >= 0, got {skin_fraction!r}")
        self.skin_fraction = float(skin_fraction)
        self.skin = 0.0
        self.cells = CellList()
        self.n = -1
        self.m = 0
        self.builds = 0
        self.gid0 = np.empty(0, dtype=np.int64)
        self.x0 = np.empty(0)
        self.y0 = np.empty(0)
        self.r_skin = np.empty(0)
        self.list_i = np.empty(0, dtype=np.int32)
        self.list_j = np.empty(0, dtype=np.int32)
        self.out_i = np.empty(0, dtype=np.int32)
        self.out_j = np.empty(0, dtype=np.int32)
        # radii may grow between builds (ridged ice into thickness re-centres floes):
        # then the list is rebuilt when any radius exceeds its value at the build
        self.watch_radius = False
        self.r0 = np.empty(0)
        # contact_pairs: the list oriented, sorted and filtered (owned, not bonded) in
        # place, with the owned mask and the bond keys it was filtered with
        self.filtered = False
        self.owned0 = np.empty(0, dtype=np.int8)
        self.key_a0 = np.empty(0, dtype=np.int64)
        self.key_b0 = np.empty(0, dtype=np.int64)
        self.nkey0 = 0
        # track_motion: contact_pairs with theta also gives a motion bound for the narrow
        # phase (motion): the list, each entry's slack and how far each floe moved
        # since the build (pdem.kernels.contact.pair_geometry)
        self.track_motion = False
        self.theta0 = np.empty(0)
        self.slack = np.empty(0, dtype=np.float32)
        self.moved = np.empty(0, dtype=np.float32)
        self.motion = None

    def _valid(self, x: np.ndarray, y: np.ndarray, r: np.ndarray, gid: np.ndarray,
               n: int) -> bool:
        if self.watch_radius and n == self.n and np.any(r[:n] > self.r0[:n]):
            return False
        return n == self.n and list_still_valid(x, y, gid, self.x0, self.y0, self.gid0, n,
                                                0.5 * self.skin * (1 - 1e-9))

    def _build(self, x: np.ndarray, y: np.ndarray, r: np.ndarray, gid: np.ndarray,
               n: int, theta: np.ndarray | None = None) -> None:
        if self.x0.shape[0] < n:
            cap = n + n // 8
            self.gid0 = np.empty(cap, dtype=np.int64)
            self.x0, self.y0, self.r_skin = np.empty(cap), np.empty(cap), np.empty(cap)
        self.skin = self.skin_fraction * float(r[:n].max())
        self.gid0[:n] = gid[:n]
        self.x0[:n] = x[:n]
        self.y0[:n] = y[:n]
        if theta is not None:
            if self.theta0.shape[0] < n:
                self.theta0 = np.empty(self.x0.shape[0])
                self.moved = np.empty(self.x0.shape[0], dtype=np.float32)
            self.theta0[:n] = theta[:n]
        np.add(r[:n], 0.5 * self.skin, out=self.r_skin[:n])
        if self.watch_radius:
            self.r0 = r[:n].copy()
        # the list is the CellList's own output (views, no copy: the CellList is only
        # called here, at a build)
        self.list_i, self.list_j = self.cells.pairs(self.x0[:n], self.y0[:n],
                                                    self.r_skin[:n], n)
        m = len(self.list_i)
        if self.out_i.shape[0] < m:
            cap = m + m // 8
            self.out_i, self.out_j = (np.empty(cap, dtype=np.int32) for _ in range(2))
        if theta is not None and self.slack.shape[0] < m:
            self.slack = np.empty(m + m // 8, dtype=np.float32)
        self.n, self.m = n, m
        self.builds += 1
        self.filtered = False

    def pairs(self, x: np.ndarray, y: np.ndarray, r: np.ndarray,
              gid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Candidate pairs (i < j, sorted) of the floes with centres x, y (m), bounding
        radii r (m) and global ids gid: the CellList pairs, as views into arrays the
        caller may overwrite until the next call."""
        n = len(x)
        if self.skin_fraction == 0.0 or n < 2:
            return self.cells.pairs(x, y, r, n)
        if self.filtered or not self._valid(x, y, r, gid, n):
            self._build(x, y, r, gid, n)
        k = touching_pairs(self.list_i, self.list_j, self.m, x, y, r, self.out_i, self.out_j)
        return self.out_i[:k], self.out_j[:k]

    def contact_pairs(self, x: np.ndarray, y: np.ndarray, r: np.ndarray, gid: np.ndarray,
                      owned: np.ndarray, bonded: tuple[np.ndarray, np.ndarray, int] | None,
                      theta: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray] | None:
        """The pairs of :meth:`pairs` oriented (gid[i] < gid[j]), sorted by (gid[i],
        gid[j]), with an owned floe (owned[i] != 0 or owned[j] != 0) and not in the
        sorted bond keys bonded = (key_a, key_b, count): what the contact step makes of
        :meth:`pairs` (pdem.mechanics), the same pairs in the same order. The
        orientation, sort and filters run on the list when it is built, and it is
        built again when the owned mask or the bond keys differ from those it was
        filtered with (a bond failed or formed, a floe migrated); each step only
        keeps the listed pairs that touch, with the test of :meth:`pairs` (symmetric
        in i and j, so orienting first selects the same pairs). None without a skin
        (then the caller filters a fresh CellList's pairs itself).

        theta (rad; with track_motion): the headings, for the narrow phase's motion
        bound: self.motion is then (the list's i, j, of which the pairs returned are
        a subsequence, slack per entry, moved per floe), pair_geometry's listed_i,
        listed_j, slack, moved (float32; slack -1 after each build: no pair is skipped
        until found apart), else None. The floes' shapes must not change while a list
        lives (ridging and growth rebuild it: cells.n = -1)."""
        n = len(x)
        if self.skin_fraction == 0.0 or n < 2:
            return None
        keys = NO_BONDS if bonded is None else bonded
        if not (self.filtered and self._valid(x, y, r, gid, n)
                and same_filters(owned, self.owned0, n, keys[0], keys[1], keys[2],
                                 self.key_a0, self.key_b0, self.nkey0)):
            self._build(x, y, r, gid, n, theta if self.track_motion else None)
            self.m = filter_pairs(self.list_i, self.list_j, self.m, gid, owned, *keys)
            self._keep_filters(owned, n, keys)
            self.filtered = True
            if self.track_motion and theta is not None:
                self.slack[: self.m] = -1.0
        k = touching_pairs(self.list_i, self.list_j, self.m, x, y, r, self.out_i, self.out_j)
        self.motion = None
        if self.track_motion and theta is not None:
            moved_since(x, y, theta, r, self.x0, self.y0, self.theta0, n, MOTION_MARGIN,
                        self.moved)
            self.motion = (self.list_i[: self.m], self.list_j[: self.m], self.slack,
                           self.moved[:n])
        return self.out_i[:k], self.out_j[:k]

    def _keep_filters(self, owned: np.ndarray, n: int, keys) -> None:
        """Copies of the owned mask and bond keys the list was filtered with (grown by
        an eighth, never shrunk)."""
        ka, kb, nk = keys
        if self.owned0.shape[0] < n:
            self.owned0 = np.empty(n + n // 8, dtype=np.int8)
        self.owned0[:n] = owned[:n]
        if self.key_a0.shape[0] < nk:
            self.key_a0 = np.empty(nk + nk // 8, dtype=np.int64)
            self.key_b0 = np.empty(nk + nk // 8, dtype=np.int64)
        self.key_a0[:nk] = ka[:nk]
        self.key_b0[:nk] = kb[:nk]
        self.nkey0 = nk


@dataclass(frozen=True)
class ContactGeometry:
    """Geometry of the contact of two prisms A and B (paper eqs 7-13).

    overlap: the overlap polygon (k, 2) in m, CCW; on_a: True for each edge
    k -> k+1 that lies on A's boundary (else on B's); area: a_c (m^2);
    volume: V_c = a_c min(h_A, h_B) (m^3, eq 11); s_n: the contact-surface
    vector (m^2, eqs 7/12), pointing from A into B; normal: n = S_n/|S_n| (eq 8);
    g_n: the moment of S_n about the origin (m^3, eqs 10/13); contact_point:
    on the line of action x × S_n = G_n, nearest the overlap centroid (m, eq 9);
    ridge_length: L_r = |S_n|/h (m); ridge_width: W_r = V_c/(h L_r) (m);
    dvdt: dV_c/dt from the rigid velocities (m^3/s).
    """

    overlap: np.ndarray
    on_a: np.ndarray
    area: float
    volume: float
    s_n: np.ndarray
    normal: np.ndarray
    g_n: float
    contact_point: np.ndarray
    ridge_length: float
    ridge_width: float
    dvdt: float

    @property
    def in_contact(self) -> bool:
        """True when the prisms overlap with positive volume."""
        return self.area > 0.0


def _centroid(p: np.ndarray) -> np.ndarray:
    x, y = p[:, 0] - p[0, 0], p[:, 1] - p[0, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cr = x * y1 - x1 * y
    a = cr.sum()
    return p[0] + np.array([((x + x1) * cr).sum(), ((y + y1) * cr).sum()]) / (3.0 * a)


def _as_polygon(poly, name: str) -> np.ndarray:
    p = np.ascontiguousarray(np.asarray(poly, dtype=np.float64))
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 3:
        raise ValueError(f"{name}: expected an (n >= 3, 2) vertex array, got shape {p.shape}")
    x, y = p[:, 0], p[:, 1]
    if (x * np.roll(y, -1) - np.roll(x, -1) * y).sum() <= 0.0:
        raise ValueError(f"{name}: vertices must be counter-clockwise with positive area")
    return p


def contact_geometry(
    poly_a,
    poly_b,
    h_a: float,
    h_b: float,
    vel_a: tuple[float, float, float] | None = None,
    vel_b: tuple[float, float, float] | None = None,
) -> ContactGeometry:
    """Contact geometry of two convex prisms of thickness h_a, h_b (m).

    poly_a, poly_b: (n, 2) CCW convex vertices (m). vel_a, vel_b: rigid
    velocity (u m/s, v m/s, omega rad/s) about each polygon's centroid; None is rest.
    """
    a = _as_polygon(poly_a, "poly_a")
    b = _as_polygon(poly_b, "poly_b")
    verts = np.concatenate([a, b])
    offsets = np.array([0, len(a), len(a) + len(b)], dtype=np.int64)
    ca, cb = _centroid(a), _centroid(b)
    va = np.zeros(3) if vel_a is None else np.asarray(vel_a, dtype=np.float64)
    vb = np.zeros(3) if vel_b is None else np.asarray(vel_b, dtype=np.float64)
    out = np.zeros((1, NCOL))
    count = np.zeros(1, dtype=np.int64)
    one = np.zeros(1, dtype=np.int64)
    pair_geometry(
        offsets, verts, np.array([ca[0], cb[0]]), np.array([ca[1], cb[1]]),
        np.array([va[0], vb[0]]), np.array([va[1], vb[1]]), np.array([va[2], vb[2]]),
        np.array([h_a, h_b], dtype=np.float64), one, one + 1, 1, False, out, count,
    )
    # The overlap polygon itself, in the caller's coordinates.
    xy = np.empty((len(a) + len(b) + 1, 2))
    tag = np.empty(len(a) + len(b) + 1, dtype=np.int64)
    m = _clip_pair(a - ca, b - ca, xy, tag)
    row = out[0]
    s_n = np.array([row[SX], row[SY]])
    ss = float(np.hypot(*s_n))
    h = min(h_a, h_b)
    length = ss / h if h > 0 else 0.0
    return ContactGeometry(
        overlap=xy[:m] + ca if count[0] else np.empty((0, 2)),
        on_a=tag[:m] < len(a) if count[0] else np.empty(0, dtype=bool),
        area=float(row[AREA]),
        volume=float(row[VOL]),
        s_n=s_n,
        normal=s_n / ss if ss > 0 else np.zeros(2),
        g_n=float(row[GN]),
        contact_point=np.array([row[CPX], row[CPY]]),
        ridge_length=length,
        ridge_width=float(row[VOL]) / (h * length) if length > 0 else 0.0,
        dvdt=float(row[DVDT]),
    )
