"""ContactMechanics: contact detection and contact forces for one step.

Pipeline per step (kernels in pdem.kernels, no physics here beyond the order):
world vertices → broad phase → orient pairs by global id → GJK + clipping →
keep overlapping pairs → carry pair state by key → force law → the same for
walls → the same for land (pdem.landcontact, when given) → per-floe sums in
partner-id order.
"""

from dataclasses import dataclass

import numpy as np

from pdem.config import Config
from pdem.contact import NO_BONDS, VerletList, filter_pairs
from pdem.floes import FloeSet
from pdem.kernels.contact import AREA, CPX, CPY, NCOL, SX, SY, VOL, pair_geometry, wall_geometry
from pdem.kernels.forces import (
    DTC,
    ELASTIC_LAWS,
    NFCOL,
    VPN,
    accumulate,
    approach_time_step,
    contact_forces,
    contact_partials,
    mass_terms,
    plane_strain_modulus,
    summarize,
    wall_force_partials,
)
from pdem.kernels.pairtable import (
    collect_separated,
    compact_contacts,
    count_separated,
    mark_pairs,
    wall_candidates,
)
from pdem.kernels.periodic import compact_shifts
from pdem.kernels.polygon import csr_to_world
from pdem.land import COMPONENTS, LAND_KEY, Land
from pdem.landcontact import LandContacts
from pdem.pairs import DSX, DSY, ONSET, VP, VRC, ContactTable
from pdem.periodic import PeriodicPairs, periods, wrap
from pdem.stiffness import resolve as resolve_stiffness
from pdem.walls import Walls
from pdem.workspace import Workspace

#: The narrow phase's per-candidate edge codes (pdem.kernels.sat: < the two floes'
#: vertex counts together) and overlap vertex counts, in 16 bits (memory, issue 18):
#: a floe may then have at most MAX_VERTICES vertices.
CODE_DTYPE = np.int16
MAX_VERTICES = 16383


@dataclass
class ContactStats:
    """Counts of one step's contacts on this rank (a pair counted where its floe A is
    owned) and the smallest critical step. Force sums: ContactMechanics.partials."""

    n_contacts: int = 0
    n_wall_contacts: int = 0
    n_land_contacts: int = 0
    n_ridges: int = 0
    n_yielding: int = 0
    dt_critical: float = np.inf
    dt_contacts: float = np.inf  # the same, of the contacts present only (no approach bound)
    counted: int = 0  # contacts of the table counted here (floe A owned)


class ContactMechanics:
    """Floe–floe, floe–wall and floe–land contacts with persistent state (paper
    §2.2–2.3). land: the pieces this rank holds (pdem.land.Land.select; None: no land)."""

    def __init__(self, config: Config, walls: Walls, land: Land | None = None) -> None:
        config = resolve_stiffness(config)  # contact.allowed_overlap: the field rule
        c = config.contact
        # time.integrator = verlet: pairs in contact hold their closing speed in the
        # approach bound (pdem.kernels.forces._held_speed); leapfrog: today's bound
        self.hold = config.time.integrator == "verlet"
        # contact.yield_dashpot: the dashpot's weight in the yield test (forces.py)
        self.yield_weight = 0.5 if c.yield_dashpot == "midpoint" else 1.0
        # contact.elastic: the reading of the elastic force, an int for the kernels,
        # and the modulus of its youngs reading (pdem.kernels.forces._law)
        self.params = (c.k_ne, c.k_np, c.k_r, c.eta, c.m, c.mu, c.mindlin_kappa, c.k_s,
                       bool(c.ridging), float(c.energy_length or 0.0), ELASTIC_LAWS[c.elastic],
                       plane_strain_modulus(config.ice.youngs_modulus, config.ice.poisson_ratio))
        self.walls = walls
        self.cells = VerletList(c.verlet_skin)
        self.cells.watch_radius = c.ridged_ice == "thickness"
        # domain.periodic: pairs across the seam in their canonical frames (pdem.periodic)
        lengths = periods(config)
        self.periodic = PeriodicPairs(lengths) if any(lengths) else None
        # the narrow phase's motion bound on the Verlet list (pdem.kernels.contact), where
        # shapes change only with a rebuild: not with ridged ice moved into ghosts'
        # thickness on another rank, nor across periodic seams (their own pairs)
        self.cells.track_motion = (c.motion_bound and not self.cells.watch_radius
                                   and self.periodic is None)
        self.shx = self.shy = None  # B's shift of each contact row (periodic only)
        self.pairs = ContactTable()
        self.wall_pairs = ContactTable()
        self.buf = Workspace()
        # separating edges of the last step's apart pairs (gid_a, gid_b as int32, code, n)
        self._sep = (np.zeros(1, dtype=np.int32),) * 2 + (np.zeros(1, dtype=CODE_DTYPE), 0)
        self._offsets_checked = None  # the offsets whose vertex counts were checked
        self.n = 0  # floe–floe contacts of the last step
        self._nwc = 0  # floe–wall candidates of the last step
        self.nw = 0
        self.land = None if land is None else LandContacts(land, c.verlet_skin)

    def set_land(self, land: Land) -> None:
        """Hold these land pieces from now on (after a re-cut of the basin)."""
        self.land.set_land(land)

    def forces(self, floes: FloeSet, dt: float, fx: np.ndarray, fy: np.ndarray,
               mz: np.ndarray, owned: np.ndarray | None = None,
               bonded: tuple[np.ndarray, np.ndarray, int] | None = None,
               reach_dt: float = 0.0, kick: float | None = None,
               dt_prev: float | None = None) -> ContactStats:
        """Add this step's contact forces (N) and moments (N m) to fx, fy, mz.

        owned (int8 per floe, None: all): the floes this rank owns; the others are
        ghosts. Only pairs with an owned floe are computed, wall contacts only for
        owned floes, and the statistics count a pair where its floe A is owned.
        bonded: sorted keys (gid_a, gid_b, count) of intact bonds; those pairs feel
        no contact force and are skipped. reach_dt (s): the longest next step; a
        contact that could form within it bounds dt_critical (0: the energy bound
        alone, pdem.kernels.forces._approach_step). kick, dt_prev (s; default dt): the
        velocity update the forces act over and the last step (pdem.kernels.forces.
        contact_forces).
        """
        f = floes
        nf = f.n
        self._steps = (float(dt), float(dt if kick is None else kick),
                       float(dt if dt_prev is None else dt_prev))
        if owned is None:
            owned = self.buf.get("owned", nf, dtype=np.int8)
            owned[:nf] = 1
        self._owned = owned
        verts = self.buf.get("verts", f.offsets[-1], cols=2)
        csr_to_world(f.offsets, f.body_verts, f.x, f.y, f.theta, verts)
        shx = shy = None
        motion = (None,) * 4  # the Verlet list's motion bound, when it gives one
        if self.periodic is not None:  # oriented, sorted, owned, not bonded
            pi, pj, shx, shy, npair = self.periodic.pairs(f, owned, self.cells, bonded)
        else:  # oriented, sorted, owned, not bonded: filtered on the Verlet list
            kept = self.cells.contact_pairs(f.x, f.y, f.radius, f.gid, owned, bonded,
                                            f.theta)
            if kept is not None:
                pi, pj = kept
                npair = len(pi)
                motion = self.cells.motion or motion
            else:  # no skin: a fresh CellList's pairs, filtered here
                pi, pj = self.cells.pairs(f.x, f.y, f.radius, f.gid)
                npair = filter_pairs(pi, pj, len(pi), f.gid, owned,
                                     *(NO_BONDS if bonded is None else bonded))
        self._check_vertex_counts(f)
        cnt = self.buf.get("cnt", npair, dtype=CODE_DTYPE)  # overlap vertex counts
        known = self.buf.get("known", npair, dtype=np.int8)
        sep_in, sep_out = self._separated(f.gid, pi, pj, npair, known)
        # the contacts' geometry rows only (compact): room for last step's count and an
        # eighth; short of room, the kernel counts them all and runs again with room
        geom = self.buf.get("geom", self.n + self.n // 8, cols=NCOL)
        while True:
            nc = pair_geometry(f.offsets, verts, f.x, f.y, f.u, f.v, f.omega, f.h, pi, pj,
                               npair, True, geom, cnt, known, shx, shy, sep_in, sep_out,
                               f.radius, True, *motion)
            if nc <= geom.shape[0]:
                break
            geom = self.buf.get("geom", nc, cols=NCOL)
            # again with what this call found apart (the motion bound now skips pairs it
            # found apart, which then keep their sep_in)
            sep_in[:npair] = sep_out[:npair]
        self._keep_separated(f.gid, pi, pj, npair, sep_out)
        ia = self.buf.get("pia", nc, dtype=np.int64)
        ib = self.buf.get("pib", nc, dtype=np.int64)
        ga = self.buf.get("pga", nc, dtype=np.int64)
        gb = self.buf.get("pgb", nc, dtype=np.int64)
        self.n = compact_contacts(pi, pj, npair, cnt, None, f.gid, False, ia, ib, ga, gb, None)
        self.pairs.update(ga, gb, self.n)
        self.geom, self.ia, self.ib = geom, ia, ib
        if shx is not None:
            self.shx, self.shy = (self.buf.get(k, npair) for k in ("pshx", "pshy"))
            compact_shifts(cnt, npair, shx, shy, self.shx, self.shy)
        stats = ContactStats()
        self.force = self._apply("p", self.pairs, self.n, self.geom, self.ia, self.ib, f,
                                 fx, fy, mz, stats, owned)
        stats.n_contacts = stats.counted

        wl = self.walls
        nwc = 0
        # room for last step's candidates and an eighth; short of room, again with room
        wf = self.buf.get("wf", self._nwc + self._nwc // 8, dtype=np.int64)
        ww = self.buf.get("ww", self._nwc + self._nwc // 8, dtype=np.int64)
        while wl.n:
            nwc = wall_candidates(nf, f.x, f.y, f.radius, wl.px, wl.py, wl.nx, wl.ny, owned,
                                  wf, ww)
            self._nwc = nwc
            if nwc <= wf.shape[0]:
                break
            wf = self.buf.get("wf", nwc, dtype=np.int64)
            ww = self.buf.get("ww", nwc, dtype=np.int64)
        wcnt = self.buf.get("wcnt", max(nwc, 1), dtype=np.int64)  # one per candidate
        if wl.n:
            wgeom = self.buf.get("wgeom", nwc, cols=NCOL)
            wall_geometry(f.offsets, verts, f.x, f.y, f.u, f.v, f.omega, f.h, wl.px, wl.py,
                          wl.nx, wl.ny, wl.u, wl.v, wf, ww, nwc, wgeom, wcnt)
            self.nw, self.wgeom, self.wia, self.wib, self.wgb = self._wall_table(
                self.wall_pairs, wf, ww, nwc, wcnt, wgeom, f.gid)
            wstats = ContactStats()
            self.wforce = self._apply("w", self.wall_pairs, self.nw, self.wgeom, self.wia,
                                      self.wib, f, fx, fy, mz, wstats, owned, self.wgb)
            stats.n_wall_contacts = wstats.counted
            for name in ("n_ridges", "n_yielding"):
                setattr(stats, name, getattr(stats, name) + getattr(wstats, name))
            stats.dt_critical = min(stats.dt_critical, wstats.dt_critical)
        if self.land is not None:
            self.land.forces(self, f, verts, owned, fx, fy, mz, stats)
        stats.dt_contacts = stats.dt_critical
        k_ne, _k_np, k_r, _eta, m, _mu, kappa, k_s, ridging, ell, law, modulus = self.params
        # Pairs in contact take their held speed (pdem.kernels.forces._held_speed): the
        # contact rows and table rows are the touching candidates in candidate order.
        wforce, wtable = (self.wforce, self.wall_pairs) if nwc else (self.force, self.pairs)
        inv_mass, rot = (self.buf.get(k, nf) for k in ("inv_mass", "rot"))
        mass_terms(nf, f.mass, f.inertia, f.radius, inv_mass, rot)
        dt_app = approach_time_step(pi, pj, npair, wf, ww, nwc, wl.u, wl.v, cnt, wcnt,
                                    self.force, wforce,
                                    self.pairs.state[:, ONSET], wtable.state[:, ONSET],
                                    self.hold, f.h,
                                    f.mass, f.inertia, f.radius, f.u, f.v, f.omega, k_ne, k_r,
                                    m, kappa, k_s, ridging, ell, law, modulus,
                                    float(reach_dt), inv_mass, rot)
        stats.dt_critical = min(stats.dt_critical, dt_app)
        lc = self.land
        if lc is not None and lc.na:  # floes near land, as the walls' part of the bound
            af, at = lc.approach
            # land does not move: every floe near it takes partner 0 of a still "wall"
            lw = self.buf.get("land_ww", lc.na, dtype=np.int64)
            lw[:] = 0
            still = self.buf.get("land_still", 1)
            still[:] = 0.0
            dt_land = approach_time_step(pi, pj, 0, af, lw, lc.na, still, still, cnt, at,
                                         self.force, lc.force,
                                         self.pairs.state[:, ONSET], lc.pairs.state[:, ONSET],
                                         self.hold, f.h, f.mass, f.inertia, f.radius, f.u, f.v,
                                         f.omega, k_ne, k_r, m, kappa, k_s, ridging, ell, law,
                                         modulus, float(reach_dt), inv_mass, rot)
            stats.dt_critical = min(stats.dt_critical, dt_land)
        return stats

    def _check_vertex_counts(self, f: FloeSet) -> None:
        """Raise when a floe has more than MAX_VERTICES vertices (the 16-bit edge codes
        and overlap counts of the narrow phase); checked once for each offsets array."""
        if f.offsets is self._offsets_checked:
            return
        counts = np.diff(f.offsets)
        if len(counts) and counts.max() > MAX_VERTICES:
            k = int(np.argmax(counts))
            raise ValueError(f"floe gid {int(f.gid[k])} has {int(counts[k])} vertices: the "
                             f"contact kernels keep edge codes and overlap vertex counts in "
                             f"16 bits, so a floe may have at most {MAX_VERTICES} (simplify "
                             f"its polygon)")
        self._offsets_checked = f.offsets

    def _separated(self, gid, pi, pj, npair, known):
        """(sep_in, sep_out) of pair_geometry: the last step's separating edge of each
        candidate pair (-1: none known), and the array for this step's; known[p] = 1
        for the pairs in contact at the last step (pdem.kernels.pairtable.mark_pairs)."""
        sep_in = self.buf.get("sep_in", npair, dtype=CODE_DTYPE)  # edge codes
        a, b, code, n = self._sep
        t = self.pairs
        mark_pairs(gid, pi, pj, npair, t.key_a, t.key_b, t.n, known, a, b, code, n, sep_in)
        return sep_in, self.buf.get("sep_out", npair, dtype=CODE_DTYPE)

    def _keep_separated(self, gid, pi, pj, npair, sep_out):
        """Keep this step's separating edges, keyed by global ids, for the next step
        (the table is a cache of speed only: any content gives the same rows)."""
        # one table suffices: the last step's was read into sep_in before the geometry
        tag = "sep"
        nsep = count_separated(sep_out, npair)  # the table holds only those pairs
        # gids < 2^31 (pdem.kernels.pairtable.KEY_BITS, checked by mark_pairs)
        a, b = (self.buf.get(tag + k, nsep, dtype=np.int32) for k in "ab")
        code = self.buf.get(tag + "c", nsep, dtype=CODE_DTYPE)
        self._sep = (a, b, code, collect_separated(gid, pi, pj, npair, sep_out, a, b, code))

    def _wall_table(self, table, wf, ww, nwc, cnt, geom, gid):
        """Compact the floe–wall candidates in contact and carry their state: (n, geometry
        rows, local ids of the floes, -1 for B, the wall indices). (Floe–floe rows are
        compact already: pair_geometry's compact mode in forces.)"""
        nkeep = int(np.count_nonzero(cnt[:nwc]))  # the rows compact_contacts keeps
        ia, ib, ga, gb = (self.buf.get("w" + k, nkeep, dtype=np.int64)
                          for k in ("ia", "ib", "ga", "gb"))
        cgeom = self.buf.get("wcgeom", nkeep, cols=NCOL)
        n = compact_contacts(wf, ww, nwc, cnt, geom, gid, True, ia, ib, ga, gb, cgeom)
        table.update(ga, gb, n)
        return n, cgeom, ia, ib, gb

    def _apply(self, tag, table, n, geom, ia, ib, f, fx, fy, mz, stats, owned, wall=None):
        """Forces of the n contacts of table (wall: the wall index of each row, for
        floe–wall contacts, whose walls may move)."""
        out = self.buf.get(tag + "force", n, cols=NFCOL)
        # the velocities of a row's fixed partner (a wall), read for wall rows only
        rows = max(n, 1) if wall is not None else 1
        fixed_u = self.buf.get(tag + "fixed_u", rows)
        fixed_v = self.buf.get(tag + "fixed_v", rows)
        if wall is not None:
            np.take(self.walls.u, wall[:n], out=fixed_u[:n])
            np.take(self.walls.v, wall[:n], out=fixed_v[:n])
        st = table.state
        k_ne, k_np, k_r, eta, m, mu, kappa, k_s, ridging, ell, law, modulus = self.params
        shx, shy = (self.shx, self.shy) if tag == "p" else (None, None)
        contact_forces(geom, n, ia, ib, f.x, f.y, f.u, f.v, f.omega, f.mass, f.inertia,
                       st[:, VP], st[:, DSX], st[:, DSY], st[:, VRC], k_ne, k_np, k_r, eta, m,
                       mu, kappa, k_s, ridging, ell, law, modulus, *self._steps,
                       self.yield_weight, fixed_u, fixed_v, out, shx, shy)
        nfl = f.n
        count = self.buf.get("count", nfl, dtype=np.int32)
        start = self.buf.get("start", nfl + 1, dtype=np.int32)
        entry = self.buf.get("entry", 2 * n, dtype=np.int32)
        accumulate(nfl, ia, ib, n, out, geom, f.x, f.y, count, start, entry, fx, fy, mz,
                   shx, shy)
        (stats.n_ridges, stats.n_yielding, stats.counted,
         stats.dt_critical) = summarize(out, n, ia, owned)
        return out

    def stiffest(self, gid: np.ndarray) -> tuple[int, int, float]:
        """(gid A, gid B or -1 - wall index or LAND_KEY - land body, critical step s) of
        the contact of the last step with the smallest critical step ((-1, -1, inf)
        without contacts); gid: the global ids of the floes the step was computed on."""
        best = (-1, -1, np.inf)
        if self.n:
            k = int(np.argmin(self.force[: self.n, DTC]))
            best = (int(gid[self.ia[k]]), int(gid[self.ib[k]]), float(self.force[k, DTC]))
        if self.nw:
            k = int(np.argmin(self.wforce[: self.nw, DTC]))
            if self.wforce[k, DTC] < best[2]:
                best = (int(gid[self.wia[k]]), -1 - int(self.wgb[k]),
                        float(self.wforce[k, DTC]))
        lc = self.land
        if lc is not None and lc.n:
            k = int(np.argmin(lc.force[: lc.n, DTC]))
            if lc.force[k, DTC] < best[2]:
                best = (int(gid[lc.ia[k]]), lc.partner(k), float(lc.force[k, DTC]))
        return best

    #: The sums of partials(), in row order (units N, N, N, W, m).
    SUMS = ("normal_force", "viscoelastic_force", "ridging_force", "contact_power",
            "ridge_length")

    def partials(self, p: np.ndarray, cnt: np.ndarray, q0: int = 0) -> None:
        """Add the last step's contact sums (SUMS: ΣF_n, ΣF_ve, ΣF_rg in N, the contact
        power in W, the ridge length Σ L_r in m; floe–floe, floe–wall and floe–land
        contacts whose floe A this rank owns) as exact expansions to rows q0.. of p
        (pdem.kernels.exactsum), so their global sum is independent of the ranks."""
        rows = p[q0:q0 + len(self.SUMS)]
        counts = cnt[q0:q0 + len(self.SUMS)]
        if self.n:
            contact_partials(self.force, self.geom, self.n, self.ia,
                             self._owned, rows, counts)
        if self.nw:
            contact_partials(self.wforce, self.wgeom, self.nw,
                             self.wia, self._owned, rows, counts)
        lc = self.land
        if lc is not None and lc.n:
            contact_partials(lc.force, lc.geom, lc.n, lc.ia, self._owned, rows, counts)

    def wall_partials(self, p: np.ndarray, cnt: np.ndarray, q0: int = 0) -> None:
        """Add the force the floes exert on each wall in the last step (N; x and y per
        side of pdem.walls.SIDES, rows q0.. q0 + 7; floe A owned) as exact expansions,
        so that the global sums do not depend on the ranks."""
        if self.nw:
            wall_force_partials(self.wforce, self.nw, self.wia, self.wgb, self.walls.slot(),
                                self._owned, p, cnt, q0)

    def ridges(self, gid: np.ndarray, owned: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """This step's ridges (contacts with a ridged volume, floe A owned), paper §3.2:
        position (m), unit normal, length L_r = |S_n|/h and width W_r = V_c/(h L_r) (m),
        the floe pair (gid_b = -1 - wall index for a wall, LAND_KEY - body for land)."""
        parts = []
        lc = self.land
        for n, geom, ia, ib, force, wall in (
                (self.n, getattr(self, "geom", None), getattr(self, "ia", None),
                 getattr(self, "ib", None), getattr(self, "force", None), False),
                (self.nw, getattr(self, "wgeom", None), getattr(self, "wia", None),
                 getattr(self, "wgb", None), getattr(self, "wforce", None), True),
                (lc.n if lc is not None else 0, getattr(lc, "geom", None),
                 getattr(lc, "ia", None), getattr(lc, "kb", None), getattr(lc, "force", None),
                 "land")):
            if not n:
                continue
            g = geom[:n]
            a = ia[:n]
            m = force[:n, VPN] > 0.0  # the ridged volume of this step (rows, not table)
            if owned is not None:
                m &= owned[a] != 0
            g = g[m]
            s = np.hypot(g[:, SX], g[:, SY])
            h = g[:, VOL] / g[:, AREA]
            if wall == "land":
                gb = LAND_KEY - ib[:n][m] // COMPONENTS
            else:
                gb = (-1 - ib[:n][m]) if wall else gid[ib[:n][m]]
            cx, cy = g[:, CPX], g[:, CPY]
            if self.periodic is not None:  # the ridge where it is in the basin
                cx, cy = wrap(cx, self.periodic.lx), wrap(cy, self.periodic.ly)
            parts.append(dict(gid_a=gid[a[m]], gid_b=gb, x=cx, y=cy,
                              nx=g[:, SX] / s, ny=g[:, SY] / s, length=s / h,
                              width=g[:, VOL] / s))
        keys = ("gid_a", "gid_b", "x", "y", "nx", "ny", "length", "width")
        if not parts:
            return {k: np.zeros(0, dtype=np.int64 if k.startswith("gid") else np.float64)
                    for k in keys}
        return {k: np.concatenate([p[k] for p in parts]) for k in keys}
