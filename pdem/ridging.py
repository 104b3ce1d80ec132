"""Ridged ice is ice: the ridged volume of each contact moves into its floes' thickness.

With ``contact.ridged_ice = "thickness"`` every step that a contact ridges, the
ridged volume V_p it holds as overlap (eq 15, m^3) leaves the overlap: both floes
are cut back along the contact (pdem.kernels.ridging) so that their overlap holds
only the contact's elastic volume, and each floe keeps its mass over the smaller
footprint, so its thickness grows (h' = m / (ρ A')). The ridged volume moved so far
stays in the pair table (``consolidated_volume``) and keeps hardening the contact
(F_y = k_r h S + k_np (V_p + V_c)). Ice volume Σ h A = Σ m / ρ is then exact at
every step and no ice is counted twice; docs/model.md §2, "Ridged ice".

Each rank cuts the floes it owns; the cut depth of a contact is computed from the
same floes on every rank that holds it, so the cuts, and the run, are the same
bits on any number of ranks.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from pdem.kernels.forces import VPN
from pdem.kernels.ridging import apply_cuts, cut_depths, overlap_partials, recentre, volume_partials
from pdem.pairs import VP, VRC
from pdem.workspace import Workspace

if TYPE_CHECKING:
    from pdem.floes import FloeSet
    from pdem.mechanics import ContactMechanics

_NO_MASK = np.zeros(0, dtype=np.int8)


class RidgingState(Protocol):
    """What ridging reads and changes of a running simulation (pdem.simulation.Simulation
    is one; this module does not import it): the owned floes, this step's local view and
    owned mask, the contact mechanics of the step, the exchange told of changed
    geometry, and the step count."""

    mechanics: ContactMechanics
    floes: FloeSet
    iteration: int
    exchange: Any  # pdem.parallel.exchange.FloeExchange, None on one rank
    ridged_ice: RidgedIce | None
    _local: FloeSet  # owned floes and ghosts, by gid (pdem.parallel.exchange)
    _owned: np.ndarray | None  # int8 mask of the owned in _local (None: all owned)

    @property
    def owned_floes(self) -> FloeSet: ...


class RidgedIce:
    """Moves each step's ridged overlap into the thickness of the owned floes."""

    def __init__(self) -> None:
        self.buf = Workspace()
        self.n_cut = 0  # floes cut in the last step on this rank
        self.step = -1  # the step (sim.iteration after it) whose contacts `held` covers

    def consolidate(self, sim: RidgingState, fx: np.ndarray, fy: np.ndarray,
                    mz: np.ndarray) -> int:
        """Cut this step's ridging contacts (after the forces, before the drift); fx,
        fy (N) and mz (N m) are the owned floes' forces, the moments moved to the new
        centroids. Returns the number of owned floes cut."""
        mech = sim.mechanics
        local = sim._local
        self.step = sim.iteration + 1
        lowned = sim._owned
        f = sim.floes
        rho = f.density
        # the world vertices the contact geometry of this step was computed on (the
        # floes have not moved since ContactMechanics.forces)
        verts = mech.buf.get("verts", local.offsets[-1], cols=2)

        def owned_rows(local_ids):
            """(mask of the owned among local_ids, their rows in sim.floes)."""
            mine = (np.ones(len(local_ids), dtype=bool) if lowned is None
                    else lowned[local_ids] != 0)
            # owned floes and the local view are both sorted by gid
            return mine, np.searchsorted(f.gid, local.gid[local_ids[mine]])

        wl = mech.walls
        floes, nxs, nys, ds, keys = [], [], [], [], []
        row0 = 0
        for table, n, geom, ia, ib, wall in (
                (mech.pairs, mech.n, getattr(mech, "geom", None), getattr(mech, "ia", None),
                 getattr(mech, "ib", None), False),
                (mech.wall_pairs, mech.nw, getattr(mech, "wgeom", None),
                 getattr(mech, "wia", None), getattr(mech, "wgb", None), True)):
            if not n:
                continue
            st = table.state
            vp = np.ascontiguousarray(st[:n, VP])
            out = self.buf.get("wall_out" if wall else "out", n, cols=7)
            seam = (None, None) if wall else (mech.shx, mech.shy)  # domain.periodic
            cut_depths(geom, n, ia, ib, vp, local.offsets, verts, local.x, local.y,
                       local.mass, local.area, rho, wl.px, wl.py, wl.nx, wl.ny, wall, out,
                       *seam)
            done = np.flatnonzero(out[:n, 0] == 1.0)
            held = self.buf.get("wall_held" if wall else "held", n)
            held[:n] = vp  # the ridged volume left as overlap (m^3)
            held[done] = 0.0
            if not len(done):
                row0 += n
                continue
            st[done, VRC] += out[done, 6]
            st[done, VP] -= out[done, 6]
            mine, rows = owned_rows(ia[done])
            floes.append(rows)
            nxs.append(out[done[mine], 2])
            nys.append(out[done[mine], 3])
            ds.append(out[done[mine], 4])
            keys.append(row0 + done[mine])
            if not wall:
                mine, rows = owned_rows(ib[done])
                floes.append(rows)
                nxs.append(-out[done[mine], 2])
                nys.append(-out[done[mine], 3])
                ds.append(out[done[mine], 5])
                keys.append(row0 + done[mine])
            row0 += n
        self.n_cut = 0
        if not floes:
            return 0
        cut_floe = np.concatenate(floes).astype(np.int64)
        if not len(cut_floe):
            return 0
        # each floe's cuts in table order: the same order on every rank that owns it
        order = np.lexsort((np.concatenate(keys), cut_floe))
        cut_floe = np.ascontiguousarray(cut_floe[order])
        cut_nx = np.ascontiguousarray(np.concatenate(nxs)[order])
        cut_ny = np.ascontiguousarray(np.concatenate(nys)[order])
        cut_d = np.ascontiguousarray(np.concatenate(ds)[order])
        new_off = self.buf.get("offsets", f.n + 1, dtype=np.int64)[: f.n + 1]
        new_body = self.buf.get("body", len(f.body_verts), cols=2)
        changed = self.buf.get("changed", f.n, dtype=np.int8)[: f.n]
        total = apply_cuts(f.offsets, f.body_verts, f.theta, cut_floe, cut_nx, cut_ny, cut_d,
                           len(cut_floe), new_off, new_body, changed)
        n_cut = int(changed.sum())
        if not n_cut:
            return 0
        if total == len(f.body_verts) and np.array_equal(new_off, f.offsets):
            f.body_verts[:] = new_body[:total]
        else:
            f.offsets = new_off.copy()
            f.body_verts = new_body[:total].copy()
        recentre(f.offsets, f.body_verts, changed, f.theta, rho, f.x, f.y, f.u, f.v, f.omega,
                 f.mass, f.area, f.h, f.inertia, f.radius, f.shift_x, f.shift_y, fx, fy, mz)
        mech.cells.n = -1  # the broad phase's list was built for the old radii
        if sim.exchange is not None:
            sim.exchange.geometry_changed()
        self.n_cut = n_cut
        return n_cut


def volume_sums(sim: RidgingState, p: np.ndarray, cnt: np.ndarray, q: int) -> None:
    """Rows q, q + 1 of the exact expansions p += the ice volume Σ h A of the owned
    floes and the ridged volume still held as overlap, Σ V_p over the contacts (with
    walls and land too) whose floe A this rank owns (m^3, pdem.diagnostics)."""
    f = sim.owned_floes
    volume_partials(f.n, f.h, f.area, _NO_MASK, p, cnt, q)
    mech = sim.mechanics
    owned = getattr(sim, "_owned", None)
    owned = _NO_MASK if owned is None else owned
    ice = sim.ridged_ice
    for n, geom, ia, force, held in (
            (mech.n, getattr(mech, "geom", None), getattr(mech, "ia", None),
             getattr(mech, "force", None), "held"),
            (mech.nw, getattr(mech, "wgeom", None), getattr(mech, "wia", None),
             getattr(mech, "wforce", None), "wall_held")):
        if n:
            # the rows of the force step (a migration may merge table rows after it);
            # after the cuts the ridged volume left as overlap is that of the contacts
            # not cut (a cut contact's V_p is what ridged beyond the overlap)
            vp = (ice.buf.get(held, n)[:n] if ice is not None and ice.step == sim.iteration
                  else np.ascontiguousarray(force[:n, VPN]))
            overlap_partials(vp, geom, n, ia, owned, p, cnt, q + 1)
    lc = mech.land  # land contacts (never cut: ridged ice into thickness refuses land)
    if lc is not None and lc.n:
        overlap_partials(np.ascontiguousarray(lc.force[: lc.n, VPN]), lc.geom, lc.n, lc.ia,
                         owned, p, cnt, q + 1)
