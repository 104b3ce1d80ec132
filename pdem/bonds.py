"""Freeze–fracture bonds between floes (paper §2.4): freezing, the bond table, one step.

Freezing (:func:`freeze`) bonds every pair of floes whose faces touch — the
shared edges of a Voronoi cover, of the convex pieces of a concave floe, or any
two faces within ``bond.freeze_tolerance`` — and numbers the bonds and the face
end points (a vertex id is shared by the bonds that meet at a Voronoi vertex,
so cracks can be followed from bond to bond). :class:`BondTable` keeps the
intact bonds sorted by (gid A, gid B), like the contact tables, so it crosses
ranks with the same migration code. :class:`BondMechanics` applies (17)–(19)
every step and records the bonds that fail (the raw material of leads, see
pdem.diagnostics).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

from pdem.config import Config
from pdem.floes import FloeSet
from pdem.geometry import csr_take, shared_edges
from pdem.kernels import bonds as kb
from pdem.kernels.contact import NCOL
from pdem.kernels.exactsum import column_sums
from pdem.kernels.forces import NFCOL, accumulate
from pdem.kernels.periodic import minimum_image
from pdem.periodic import periods
from pdem.stiffness import resolve as resolve_stiffness
from pdem.workspace import Workspace

__all__ = ["BondMechanics", "BondNetwork", "BondStats", "BondTable", "freeze"]

_ENERGY = np.array([kb.ENERGY], dtype=np.int64)  # the bond-result column summed exactly


@dataclass
class BondNetwork:
    """Every bond frozen at the start (global, the same on every rank).

    rows: (n_bonds, NBCOL) initial bond rows (pdem.kernels.bonds layout), sorted
    by (gid_a, gid_b); vertex_xy: (n_vertices, 2) positions (m) of the face end
    points at freezing; the bond id is the row index.
    """

    gid_a: np.ndarray
    gid_b: np.ndarray
    rows: np.ndarray
    vertex_xy: np.ndarray

    @property
    def n(self) -> int:
        """Number of bonds frozen."""
        return len(self.gid_a)

    @property
    def vertex_0(self) -> np.ndarray:
        return self.rows[:, kb.BV0].astype(np.int64)

    @property
    def vertex_1(self) -> np.ndarray:
        return self.rows[:, kb.BV1].astype(np.int64)

    @property
    def length(self) -> np.ndarray:
        """Face length of each bond (m)."""
        return self.rows[:, kb.LENGTH]


def _vertex_ids(points: np.ndarray, tol: float) -> np.ndarray:
    """Ids of the points after merging those within tol (m) of each other."""
    n = len(points)
    tree = shapely.STRtree(shapely.points(points))
    qi, qj = tree.query(shapely.points(points), predicate="dwithin", distance=tol)
    parent = np.arange(n)

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, j in zip(qi.tolist(), qj.tolist(), strict=True):
        ri, rj = find(i), find(j)
        if ri != rj:
            parent[max(ri, rj)] = min(ri, rj)
    roots = np.array([find(i) for i in range(n)])
    _, ids = np.unique(roots, return_inverse=True)
    return ids.astype(np.int64)


def _rotate(px: np.ndarray, py: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c, s = np.cos(theta), np.sin(theta)
    return c * px - s * py, s * px + c * py


def mohr_coulomb_compressive_strength(cohesion: float, tan_theta: float) -> float:
    """Uniaxial compressive strength (Pa) on the Mohr–Coulomb line τ = C + σ tanφ of
    (19) with tanφ = tan_theta and cohesion C (Pa): σ_c = 2C cosφ / (1 − sinφ), the
    compression whose Mohr circle (centre σ_c/2, radius σ_c/2) touches the line.
    A value for bond.compressive_strength that keeps to the bond's own strengths."""
    phi = math.atan(tan_theta)
    return 2.0 * cohesion * math.cos(phi) / (1.0 - math.sin(phi))


def strength_factors(n: int, weibull_modulus: float, seed: int) -> np.ndarray:
    """Per-bond strength factors (mean 1) of n bonds in bond-id order: all 1 for
    weibull_modulus = 0 (the paper), else Weibull with that modulus, scaled to mean
    1, drawn from a generator seeded by `seed` (so every rank draws the same)."""
    if weibull_modulus <= 0.0 or n == 0:
        return np.ones(n)
    rng = np.random.default_rng([int(seed), 0x626F6E64])  # "bond"
    w = rng.weibull(weibull_modulus, n)
    return w / math.gamma(1.0 + 1.0 / weibull_modulus)


def _seam_edges(floes: FloeSet, verts: np.ndarray, tol: float,
                period: tuple[float, float]):
    """shared_edges of the floes and of their images one period back along each
    periodic axis ((Lx, Ly) m, 0: not periodic), for the floes near the far side: the
    faces shared across the seam too. Returns (edge_i, edge_j, p0, p1, shift_j), i, j
    floe indices and shift_j (E, 2) (m) the shift of j into i's frame (p0, p1 are
    there); each pair once."""
    lx, ly = period
    hi = np.maximum.reduceat(verts, floes.offsets[:-1], axis=0)  # each floe's upper corner
    src, shifts = [np.arange(floes.n)], [np.zeros((floes.n, 2))]
    for length, axis in ((lx, 0), (ly, 1)):
        if length:
            near = np.flatnonzero(hi[:, axis] >= length - 4.0 * tol - 1e-9 * length)
            sh = np.zeros((len(near), 2))
            sh[:, axis] = -length
            src.append(near)
            shifts.append(sh)
    src_i, shift = np.concatenate(src), np.concatenate(shifts)
    off, body = csr_take(floes.offsets, verts, src_i)
    world = body + np.repeat(shift, np.diff(off), axis=0)
    ei, ej, p0, p1 = shared_edges(off, world, tol)
    fi, fj = src_i[ei], src_i[ej]
    real_i, real_j = ei < floes.n, ej < floes.n
    keep = (real_i | real_j) & (fi != fj)
    # the shift of j into i's frame: i's image shift removed from both
    sj = shift[ej] - shift[ei]
    p0 = p0 - shift[ei]
    p1 = p1 - shift[ei]
    ei, ej, p0, p1, sj = fi[keep], fj[keep], p0[keep], p1[keep], sj[keep]
    order = np.lexsort((floes.gid[np.maximum(ei, ej)], floes.gid[np.minimum(ei, ej)]))
    ei, ej, p0, p1, sj = ei[order], ej[order], p0[order], p1[order], sj[order]
    a, b = np.minimum(ei, ej), np.maximum(ei, ej)
    first = np.ones(len(a), dtype=bool)
    first[1:] = (a[1:] != a[:-1]) | (b[1:] != b[:-1])
    return ei[first], ej[first], p0[first], p1[first], sj[first]


def freeze(floes: FloeSet, tol: float, weibull_modulus: float = 0.0,
           seed: int = 0, period: tuple[float, float] = (0.0, 0.0)) -> BondNetwork:
    """Bond every pair of floes (all floes of the run, any order) whose faces lie
    within tol (m) of each other and overlap by more than tol. Strengths: the
    configured ones times strength_factors(n, weibull_modulus, seed). period: (Lx,
    Ly) (m) of the periodic axes (0: not periodic; pdem.periodic.periods), whose
    floes are bonded across the seam as well (the face in floe A's frame)."""
    verts = floes.world_vertices()
    sj = None
    if period[0] or period[1]:
        ei, ej, p0, p1, sj = _seam_edges(floes, verts, tol, period)
    else:
        ei, ej, p0, p1 = shared_edges(floes.offsets, verts, tol)
    ga, gb = floes.gid[ei], floes.gid[ej]
    d = p1 - p0
    length = np.hypot(d[:, 0], d[:, 1])
    # p0 -> p1 runs along i's CCW boundary: i on the left, so i -> j is the right normal.
    nrm = np.stack([d[:, 1], -d[:, 0]], axis=1) / length[:, None]
    swap = ga > gb
    ia = np.where(swap, ej, ei)
    ib = np.where(swap, ei, ej)
    nrm[swap] *= -1.0
    ga, gb = floes.gid[ia], floes.gid[ib]
    order = np.lexsort((gb, ga))
    ia, ib, ga, gb = ia[order], ib[order], ga[order], gb[order]
    p0, p1, nrm, length = p0[order], p1[order], nrm[order], length[order]
    # each floe's centroid in the frame of the face (i's): j's shifted across a seam
    cx = {"a": floes.x[ia], "b": floes.x[ib]}
    cy = {"a": floes.y[ia], "b": floes.y[ib]}
    ends = np.concatenate([p0, p1])
    if sj is not None:
        sj = sj[order]
        for side, moved in (("a", swap[order]), ("b", ~swap[order])):  # j is b unless swapped
            cx[side] = cx[side] + np.where(moved, sj[:, 0], 0.0)
            cy[side] = cy[side] + np.where(moved, sj[:, 1], 0.0)
        # one id for a face end wherever the seam puts it: ends within tol of a
        # periodic side taken a period back (ids only; the positions stay)
        ends = ends.copy()
        for axis, length_ax in enumerate(period):
            if length_ax:
                e = np.mod(ends[:, axis], length_ax)
                ends[:, axis] = np.where(e > length_ax - 2.0 * tol, e - length_ax, e)
    vid = _vertex_ids(ends, tol) if len(p0) else np.zeros(0, np.int64)
    nb = len(ga)
    rows = np.zeros((nb, kb.NBCOL))
    rows[:, kb.BID] = np.arange(nb)
    rows[:, kb.BV0] = vid[:nb]
    rows[:, kb.BV1] = vid[nb:]
    for side, idx, col in (("a", ia, kb.AX0), ("b", ib, kb.BX0)):
        sx, sy, th = cx[side], cy[side], floes.theta[idx]
        for e, pt in enumerate((p0, p1)):
            bx, by = _rotate(pt[:, 0] - sx, pt[:, 1] - sy, -th)
            rows[:, col + 2 * e] = bx
            rows[:, col + 2 * e + 1] = by
        nx, ny = _rotate(nrm[:, 0], nrm[:, 1], -th)
        ncol = kb.NAX if side == "a" else kb.NBX
        rows[:, ncol] = nx
        rows[:, ncol + 1] = ny
    lever = (np.abs((cx["a"] - p0[:, 0]) * nrm[:, 0] + (cy["a"] - p0[:, 1]) * nrm[:, 1])
             + np.abs((cx["b"] - p0[:, 0]) * nrm[:, 0]
                      + (cy["b"] - p0[:, 1]) * nrm[:, 1]))
    rows[:, kb.LEVER] = lever
    rows[:, kb.LENGTH] = length
    rows[:, kb.THICK] = np.minimum(floes.h[ia], floes.h[ib])
    rows[:, kb.INT0] = 2.0
    rows[:, kb.INT1] = 2.0
    rows[:, kb.STRENGTH] = strength_factors(nb, weibull_modulus, seed)
    xy = np.zeros((int(vid.max()) + 1 if len(vid) else 0, 2))
    if len(vid):
        xy[vid] = np.concatenate([p0, p1])
    return BondNetwork(gid_a=ga.astype(np.int64), gid_b=gb.astype(np.int64), rows=rows,
                       vertex_xy=xy)


class BondTable:
    """The intact bonds a rank needs: keys (gid_a < gid_b) and rows, sorted by key.

    Same attributes as pdem.pairs.ContactTable (n, key_a, key_b, state), so
    pdem.parallel.exchange migrates its rows with the floes.
    """

    def __init__(self, key_a: np.ndarray, key_b: np.ndarray, rows: np.ndarray) -> None:
        n = len(key_a)
        cap = max(n, 16)
        self.n = n
        self.key_a = np.zeros(cap, dtype=np.int64)
        self.key_b = np.zeros(cap, dtype=np.int64)
        self.state = np.zeros((cap, kb.NBCOL))
        self.key_a[:n] = key_a
        self.key_b[:n] = key_b
        self.state[:n] = rows

    @classmethod
    def select(cls, network: BondNetwork, gids: np.ndarray) -> BondTable:
        """The bonds of the network that involve one of the floes gids."""
        m = np.isin(network.gid_a, gids) | np.isin(network.gid_b, gids)
        return cls(network.gid_a[m], network.gid_b[m], network.rows[m])

    def keep(self, mask: np.ndarray) -> None:
        """Keep the rows where mask (length n) is true, in order."""
        k = int(mask.sum())
        if k == self.n:
            return
        self.key_a[:k] = self.key_a[: self.n][mask]
        self.key_b[:k] = self.key_b[: self.n][mask]
        self.state[:k] = self.state[: self.n][mask]
        self.n = k

    # -- refreezing (pdem.welding): bonds added during the run ------------------------
    def insert(self, key_a: np.ndarray, key_b: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Merge new bonds (keys not in the table) into it, sorted by key; returns the
        mask over the merged rows of those that were there before."""
        n = self.n
        ka = np.concatenate([self.key_a[:n], key_a])
        kb_ = np.concatenate([self.key_b[:n], key_b])
        st = np.concatenate([self.state[:n], rows])
        order = np.lexsort((kb_, ka))
        old = order < n
        m = len(ka)
        if m > self.key_a.shape[0]:
            cap = max(m + m // 2, 16)
            self.key_a = np.zeros(cap, dtype=np.int64)
            self.key_b = np.zeros(cap, dtype=np.int64)
            self.state = np.zeros((cap, kb.NBCOL))
        self.key_a[:m] = ka[order]
        self.key_b[:m] = kb_[order]
        self.state[:m] = st[order]
        self.n = m
        return old


def _widen(before: np.ndarray, old: np.ndarray) -> np.ndarray:
    """The mask `before` (over the rows before an insert) carried onto the merged rows
    (`old`: which merged rows were there before)."""
    out = np.zeros(len(old), dtype=bool)
    out[np.flatnonzero(old)] = before
    return out


@dataclass
class BondStats:
    """One step's bond summary on this rank (bonds counted where floe A is owned)."""

    n_bonds: int = 0
    n_failed: int = 0
    max_stress_ratio: float = 0.0
    dt_critical: float = np.inf


class BondMechanics:
    """Bond forces, fracture and the record of failed bonds for one rank."""

    def __init__(self, config: Config, network: BondNetwork, table: BondTable) -> None:
        b, ice = config.bond, resolve_stiffness(config).ice  # the field rule, if on
        e, nu = ice.youngs_modulus, ice.poisson_ratio
        self.e_n = e * (1 - nu) / ((1 + nu) * (1 - 2 * nu))  # eq (17)
        self.e_s = e / (2 * (1 + nu))  # eq (18)
        self.sigma_n = b.sigma_n
        self.cohesion = b.cohesion_ratio * b.sigma_n
        self.tan_theta = b.tan_theta
        self.sigma_c = b.compressive_strength  # 0: no crushing (the paper)
        self.stress_mode = 0 if b.shear_strength == "strength" else 1
        self.scale = b.stress_scale
        self.damping = b.damping_ratio
        self.network = network
        self.table = table
        #: Failed bonds recorded here (floe A owned at failure): bond ids and times (s).
        self.failed_ids: list[int] = []
        self.failed_times: list[float] = []
        self._buf = Workspace()
        self._get = self._buf.get
        self._last: tuple[int, np.ndarray | None] = (0, None)
        self._lookup_gid: np.ndarray | None = None
        self._lookup_size = 1
        # domain.periodic: a bond across the seam sees B's image next to A
        self.periods = periods(config)
        # refreezing: which rows of the table the last step's results refer to, after
        # bonds were welded in since (None: all; add_bonds)
        self._old_rows: np.ndarray | None = None

    def _gid_lookup(self, f: FloeSet) -> tuple[np.ndarray, int]:
        """A dense map gid -> index in the local floes f (-1: absent), rebuilt only
        when f's gid array is a new one (the view changed)."""
        if f.gid is not self._lookup_gid:
            size = int(f.gid[: f.n].max()) + 1 if f.n else 1
            lookup = self._get("lookup", size, np.int64)
            lookup[:size] = -1
            lookup[f.gid[: f.n]] = np.arange(f.n)
            self._lookup_gid, self._lookup_size = f.gid, size
        return self._get("lookup", self._lookup_size, np.int64), self._lookup_size

    def partials(self, p: np.ndarray, cnt: np.ndarray, q: int) -> None:
        """Add the elastic energy (J) of the last step's bonds whose floe A this rank
        owns, as an exact expansion, to row q of p (pdem.kernels.exactsum)."""
        n, owned = self._last
        if n:
            res, ia = self._get("res", n, cols=kb.NBOUT), self._get("ia", n, np.int64)
            column_sums(res, n, _ENERGY, ia, owned, p, cnt, q)

    def needed_strength(self) -> tuple[np.ndarray, np.ndarray]:
        """Ids of the intact bonds of the last step whose floe A this rank owns, and the
        normal strength σ̄_n (Pa) each would need to survive its present load: the
        smallest σ̄_n for which (19) does not hold, from the bond's largest tensile and
        shear corner stresses (an upper bound where they sit at different ends), with
        its strength factor, C = cohesion_ratio σ̄_n and the configured shear-strength
        reading. A bond breaks at a strength below its need."""
        n, owned = self._last
        t = self.table
        if n == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(0)
        res = self._get("res", n, cols=kb.NBOUT)[:n]
        ia = self._get("ia", n, np.int64)[:n]
        intact = res[:, kb.FAILED] == 0  # the rows the table kept, in its order
        mine = (owned[ia] != 0)[intact]
        r = res[intact][mine]
        rows = t.state[: t.n] if self._old_rows is None else t.state[: t.n][self._old_rows]
        ids = rows[:, kb.BID][mine].astype(np.int64)
        f = rows[:, kb.STRENGTH][mine]
        tension = np.maximum(r[:, kb.SIG_N], 0.0) * self.scale
        shear = r[:, kb.SIG_S] * self.scale
        ratio = self.cohesion / self.sigma_n  # C = ratio σ̄_n
        if self.stress_mode == 0:  # σ̄_s = (ratio - tanθ) σ̄_n: (19) is a circle
            return ids, np.hypot(tension, shear / (ratio - self.tan_theta)) / f
        lo, hi = np.zeros_like(tension), 2.0 * (tension + shear) / f + 1.0
        normal = r[:, kb.SIG_N] * self.scale
        for _ in range(80):  # bisection on the monotone failure test
            mid = 0.5 * (lo + hi)
            s_bar = f * ratio * mid - self.tan_theta * normal
            fails = (s_bar <= 0.0) & (shear > 0.0)
            with np.errstate(divide="ignore", invalid="ignore"):
                crit = (tension / (f * mid)) ** 2 + np.where(s_bar > 0, (shear / s_bar) ** 2, 0.0)
            fails |= crit >= 1.0
            lo = np.where(fails, mid, lo)
            hi = np.where(fails, hi, mid)
        return ids, hi

    def stiffest(self) -> tuple[int, int, float]:
        """(gid A, gid B, critical step s) of the intact bond of the last step with the
        smallest critical step ((-1, -1, inf) without bonds)."""
        n = getattr(self, "_rows_before_failure", 0)
        if not n:
            return (-1, -1, np.inf)
        res = self._get("res", n, cols=kb.NBOUT)[:n]
        intact = res[:, kb.FAILED] == 0  # the rows the table kept, in order
        dtc = res[intact, kb.BDTC]
        if not len(dtc):
            return (-1, -1, np.inf)
        k = j = int(np.argmin(dtc))
        t = self.table
        if self._old_rows is not None:  # bonds welded since: where the step's row j is
            k = int(np.flatnonzero(self._old_rows)[j])
        return (int(t.key_a[k]), int(t.key_b[k]), float(dtc[j]))

    def add_bonds(self, key_a: np.ndarray, key_b: np.ndarray, rows: np.ndarray) -> None:
        """Refreezing (pdem.welding): merge bonds formed after this step's forces into
        the table; the step's results (needed_strength, stiffest) keep to the old rows."""
        old = self.table.insert(key_a, key_b, rows)
        self._old_rows = old if self._old_rows is None else _widen(self._old_rows, old)

    def pair_keys(self, first_weld_id: int | None = None) -> tuple[np.ndarray, np.ndarray,
                                                                    int]:
        """Sorted keys of the intact bonds whose pairs feel no contact force: all of them,
        or with first_weld_id (weld.contact_force = "kept") those frozen at t = 0 only
        (ids below it), so that a welded pair's contact keeps acting."""
        t = self.table
        if first_weld_id is None:
            return t.key_a, t.key_b, t.n
        ka = self._get("frozen_a", t.n, np.int64)
        kb_ = self._get("frozen_b", t.n, np.int64)
        m = kb.frozen_keys(t.key_a, t.key_b, t.state, t.n, float(first_weld_id), ka, kb_)
        return ka, kb_, m

    def forces(self, floes: FloeSet, time: float, fx: np.ndarray, fy: np.ndarray,
               mz: np.ndarray, owned: np.ndarray | None = None, dt: float = 0.0) -> BondStats:
        """Fracture and bond forces of this step, added to fx, fy (N) and mz (N m).

        floes: the local floes sorted by gid; time (s): now, recorded with failures;
        owned: int8 per floe (None: all); dt (s): the step (the dashpot's decay)."""
        f = floes
        t = self.table
        self._old_rows = None
        ia = self._get("ia", t.n, np.int64)
        ib = self._get("ib", t.n, np.int64)
        lookup, size = self._gid_lookup(f)
        kb.locate_dense(lookup, size, t.key_a, t.n, ia)
        kb.locate_dense(lookup, size, t.key_b, t.n, ib)
        if owned is None:  # one rank: every bonded floe is local and owned
            owned = self._get("owned", f.n, np.int8)
            owned[: f.n] = 1
        elif t.n:  # prune the rows whose floes this rank no longer owns
            keep = self._get("keep", t.n, np.bool_)[: t.n]
            kept, orphan = kb.prune_rows(ia, ib, t.n, owned, keep)
            if orphan >= 0:
                raise RuntimeError(
                    f"bond ({t.key_a[orphan]}, {t.key_b[orphan]}): a bonded partner of an "
                    f"owned floe is missing from the halo (halo too narrow for the bonded "
                    f"floes)")
            if kept < t.n:
                t.keep(keep)
        n = t.n
        self._last = (n, owned)  # the rows of `res` and `ia` that partials() sums
        self._rows_before_failure = 0
        stats = BondStats()
        if n == 0:
            return stats
        fout = self._get("fout", 2 * n, cols=NFCOL)
        pout = self._get("pout", 2 * n, cols=NCOL)
        res = self._get("res", n, cols=kb.NBOUT)
        cos_t, sin_t = self._get("cos", f.n), self._get("sin", f.n)
        kb.headings(f.theta, f.n, cos_t, sin_t)
        shx = shy = shx2 = shy2 = None
        if any(self.periods):  # B's shift into A's frame, each end's too
            shx, shy = self._get("shx", n), self._get("shy", n)
            minimum_image(ia, ib, n, f.x, f.y, *self.periods, shx, shy)
            shx2, shy2 = self._get("shx2", 2 * n), self._get("shy2", 2 * n)
            for a, b in ((shx2, shx), (shy2, shy)):
                a[0 : 2 * n : 2] = b[:n]
                a[1 : 2 * n : 2] = b[:n]
        kb.bond_forces(t.state, n, ia, ib, f.x, f.y, cos_t, sin_t, f.shift_x, f.shift_y,
                       f.u, f.v, f.omega, f.mass, f.inertia, self.e_n, self.e_s, self.sigma_n,
                       self.cohesion, self.tan_theta, self.sigma_c, self.stress_mode,
                       self.scale,
                       self.damping, dt, fout, pout, res, shx, shy)
        ia2 = self._get("ia2", 2 * n, np.int64)
        ib2 = self._get("ib2", 2 * n, np.int64)
        ia2[0 : 2 * n : 2] = ia[:n]
        ia2[1 : 2 * n : 2] = ia[:n]
        ib2[0 : 2 * n : 2] = ib[:n]
        ib2[1 : 2 * n : 2] = ib[:n]
        nfl = f.n
        accumulate(nfl, ia2, ib2, 2 * n, fout, pout, f.x, f.y,
                   self._get("count", nfl, np.int64), self._get("start", nfl + 1, np.int64),
                   self._get("entry", 4 * n, np.int64), fx, fy, mz, shx2, shy2)
        (stats.n_failed, stats.n_bonds, stats.max_stress_ratio, stats.dt_critical,
         any_failed) = kb.summarize_bonds(res, n, ia, owned, self.scale, self.sigma_n)
        self._rows_before_failure = n
        if any_failed:
            failed = res[:n, kb.FAILED] != 0
            for k in np.flatnonzero(failed & (owned[ia[:n]] != 0)).tolist():
                self.failed_ids.append(int(t.state[k, kb.BID]))
                self.failed_times.append(float(time))
            t.keep(~failed)
        return stats
