"""Refreezing (welding): floes that stay in contact under freezing air bond (docs/refreezing.md).

Every step, after the contact forces, :class:`Welding` runs a freezing clock for every
floe–floe contact of the step (a table keyed by (gid A, gid B), carried by key from
the contact table as pdem.pairs.ContactTable carries contact state, and dropped when
the contact ends). The clock runs at the freezing rate r = 1 (``weld.air_temperature =
"none"``) or r = (T_f − T_air)/ΔT_ref (``"constant"``; ``"forcing"``: T_air per contact
from thermo.air_temperature_file, pdem.forcing.thermal); a contact whose clock reaches
``weld.freezing_time_s`` becomes a bond of the paper's (17)–(19) along its overlap
chord (pdem.kernels.welding.weld_rows), with strength factor ``weld.strength_initial``
on σ̄_n and C, which then grows with the time frozen (``weld.strength_law``).

New bonds get ids and vertex ids after those of the network so far, in (gid A, gid B)
order within a step: the rank owning floe A builds the row, one allgather gives every
rank every new bond (the network, the same everywhere, grows), and each rank keeps
in its BondTable the new bonds with a floe it owns. So the bond tables are the same
bits on any number of ranks.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from pdem.bonds import BondNetwork
from pdem.config import Config
from pdem.kernels import bonds as kb
from pdem.kernels import welding as kw
from pdem.pairs import ContactTable
from pdem.workspace import Workspace

if TYPE_CHECKING:
    from pdem.bonds import BondMechanics
    from pdem.floes import FloeSet
    from pdem.mechanics import ContactMechanics

__all__ = ["WELD_COLUMNS", "Welding", "empty_network", "freezing_rate"]

#: Columns of the record of welded bonds (Welding.record; the output's welded_bond table).
WELD_COLUMNS = ("bond", "gid_a", "gid_b", "time_welded", "x0", "y0", "x1", "y1")


def empty_network() -> BondNetwork:
    """A bond network without bonds (refreezing without a frozen cover at t = 0)."""
    return BondNetwork(gid_a=np.zeros(0, np.int64), gid_b=np.zeros(0, np.int64),
                       rows=np.zeros((0, kb.NBCOL)), vertex_xy=np.zeros((0, 2)))


def freezing_rate(config: Config) -> float:
    """The freezing clock's rate (1): 1 for weld.air_temperature = "none", else
    (T_f − T_air)/ΔT_ref (0 at or above the freezing point); "forcing": 0 (the rate is
    per contact, from Welding.air)."""
    w = config.weld
    if w.air_temperature == "none":
        return 1.0
    if w.air_temperature == "forcing":
        return 0.0
    return max(0.0, (w.freezing_point_c - w.air_temperature_c) / w.reference_cooling_k)


class Welding:
    """The freezing clocks of one rank's contacts and the bonds they weld.

    first_id: the first bond id of a welded bond (the frozen network's size at t = 0);
    only those bonds strengthen with time. comm: the run's communicator (None: one
    process)."""

    def __init__(self, config: Config, first_id: int, comm=None) -> None:
        w = config.weld
        self.freezing_time = float(w.freezing_time_s)
        self.rate = freezing_rate(config)
        self.s0 = float(w.strength_initial)
        self.tau = float(w.strength_time_s)
        self.law = kw.STRENGTH_LAWS[w.strength_law]
        self.first_id = int(first_id)
        self.comm = comm if comm is not None and comm.Get_size() > 1 else None
        #: freezing clock (s) of each contact, keyed by (gid A, gid B)
        self.clock = ContactTable(ncol=1)
        #: every bond welded so far (the same on every rank): WELD_COLUMNS
        self.record: dict[str, list] = {c: [] for c in WELD_COLUMNS}
        self._buf = Workspace()
        #: the air temperature (K) where a field gives it: any object with sample(x, y,
        #: t, out) (out[:] = T_air at the points (x, y), m, at time t, s; the same value
        #: for the same point on every rank, as pdem.forcing's gridded fields are); None:
        #: weld.air_temperature's constant rate. With it the clocks and the strengths
        #: run at r = max(0, T_f − T_air)/ΔT_ref, T_air the mean of the pair's centroids.
        self.air = None
        if w.air_temperature == "forcing":  # the thermodynamics' reader of t2m (K)
            from pdem.forcing.thermal import scalar_from_config

            self.air = scalar_from_config(config.thermo, config.geo, "air_temperature")
        self.t_freeze_k = float(w.freezing_point_c) + 273.15
        self.cooling = float(w.reference_cooling_k)
        #: weld.contact_force = "kept": a welded pair's contact keeps acting (the
        #: contact table then holds welded pairs, whose clocks wait while they hold)
        self.contact_kept = w.contact_force == "kept"

    def step(self, time: float, dt: float, local: FloeSet, owned: np.ndarray | None,
             mech: ContactMechanics, bonds: BondMechanics) -> int:
        """After this step's forces (s: time t, step dt): strengthen the welded bonds,
        advance the clocks of the step's contacts (mech: their rows, on the local floes
        `local`, `owned` int8 per floe or None: all) and weld those that are due into
        `bonds` (network and table). Collective on several ranks. Returns the number
        of bonds welded (all ranks)."""
        inc = self.rate * dt
        t = bonds.table
        pairs, n = mech.pairs, mech.n
        self.clock.update(pairs.key_a, pairs.key_b, n)
        due = self._buf.get("due", n, np.int64)
        if self.air is not None:  # a rate per pair and per bond from the air's field
            nf = local.n
            temp = self._buf.get("temp", nf)
            self.air.sample(local.x[:nf], local.y[:nf], time, temp[:nf])
            if t.n:
                lookup, size = bonds._gid_lookup(local)
                incs = self._buf.get("incs", t.n)
                kw.bond_increments(t.key_a, t.key_b, t.n, lookup, size, temp, self.t_freeze_k,
                                   self.cooling, dt, incs)
                kw.grow_strength(t.state, t.n, self.first_id, 0.0, self.tau, self.s0,
                                 self.law, incs)
            m = kw.tick_field(self.clock.state[:, 0], n, mech.ia, mech.ib, temp,
                              self.t_freeze_k, self.cooling, dt, self.freezing_time, due)
        else:
            if t.n and inc > 0.0:
                kw.grow_strength(t.state, t.n, self.first_id, inc, self.tau, self.s0,
                                 self.law)
            m = kw.tick(self.clock.state[:, 0], n, inc, self.freezing_time, due) \
                if inc > 0 else 0
        held = self.contact_kept and t.n > 0  # a pair whose weld holds waits at 0
        if held:
            kw.reset_clocks(pairs.key_a, pairs.key_b, n, self.clock.state[:, 0], t.key_a,
                            t.key_b, t.n)
        if m and (held or owned is not None):
            due_m = due[:m]
            if held:  # a due clock is past weld.freezing_time_s > 0: the held ones are 0
                due_m = due_m[self.clock.state[due_m, 0] > 0.0]
            if owned is not None:  # the rank owning floe A builds the bond
                due_m = due_m[owned[mech.ia[due_m]] != 0]
            m = len(due_m)
            due[:m] = due_m
        if m == 0 and self.comm is None:
            return 0
        rows = np.zeros((m, kb.NBCOL))
        ends = np.zeros((m, 4))
        if m:
            shx, shy = mech.shx, mech.shy
            kw.weld_rows(mech.geom, due, m, mech.ia, mech.ib, local.x, local.y, local.theta,
                         local.shift_x, local.shift_y, local.h, shx, shy, self.s0, rows, ends)
        ga = pairs.key_a[due[:m]].copy()
        gb = pairs.key_b[due[:m]].copy()
        face = rows[:, kb.LENGTH] > 0.0
        ga, gb, rows, ends = ga[face], gb[face], rows[face], ends[face]
        if self.comm is not None:
            parts = self.comm.allgather((ga, gb, rows, ends))
            ga = np.concatenate([p[0] for p in parts])
            gb = np.concatenate([p[1] for p in parts])
            rows = np.concatenate([p[2] for p in parts])
            ends = np.concatenate([p[3] for p in parts])
        if not len(ga):
            return 0
        order = np.lexsort((gb, ga))
        ga, gb, rows, ends = ga[order], gb[order], rows[order], ends[order]
        self._add(time, ga, gb, rows, ends, local, owned, bonds)
        return len(ga)

    def _add(self, time, ga, gb, rows, ends, local, owned, bonds) -> None:
        """Number the new bonds after the network's, grow the network (every rank) and
        put into the table the bonds with a floe this rank owns."""
        net = bonds.network
        k = len(ga)
        ids = net.n + np.arange(k)
        nv = len(net.vertex_xy)
        rows[:, kb.BID] = ids
        rows[:, kb.BV0] = nv + 2 * np.arange(k)
        rows[:, kb.BV1] = nv + 2 * np.arange(k) + 1
        net.gid_a = np.concatenate([net.gid_a, ga])
        net.gid_b = np.concatenate([net.gid_b, gb])
        net.rows = np.concatenate([net.rows, rows])
        net.vertex_xy = np.concatenate([net.vertex_xy, ends.reshape(-1, 2)])
        for name, v in zip(WELD_COLUMNS, (ids, ga, gb, np.full(k, float(time)), ends[:, 0],
                                          ends[:, 1], ends[:, 2], ends[:, 3]), strict=True):
            self.record[name].extend(v.tolist())
        gid = local.gid[: local.n]
        if owned is None:
            mine = np.ones(k, dtype=bool)
        else:
            own = gid[owned[: local.n] != 0]
            mine = (np.isin(ga, gid) & np.isin(gb, gid)
                    & (np.isin(ga, own) | np.isin(gb, own)))
        if mine.any():
            bonds.add_bonds(ga[mine], gb[mine], rows[mine])
        # the welded pairs' clocks restart (a bond that fails at once starts again)
        c = self.clock
        kw.reset_clocks(c.key_a, c.key_b, c.n, c.state[:, 0], ga, gb, k)

    def restore(self, clock: dict[str, np.ndarray], welded: dict[str, np.ndarray],
                own: np.ndarray) -> None:
        """Continue from a checkpoint's weld_clock and welded_bond tables (own: the gids
        this rank owns; it keeps the clocks of their contacts)."""
        mine = np.isin(clock["key_a"], own) | np.isin(clock["key_b"], own)
        self.clock.load(clock["key_a"][mine], clock["key_b"][mine],
                        clock["clock"][mine].reshape(-1, 1))
        self.record = {c: np.asarray(welded[c]).tolist() for c in WELD_COLUMNS}
        if len(welded["bond"]):  # the network read back holds the welded bonds too
            self.first_id = int(np.min(welded["bond"]))

    def table(self, failed_ids: np.ndarray | None = None,
              failed_times: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The welded bonds so far (WELD_COLUMNS; ids, gids int64, the rest float64), and
        with the failed bonds' ids and times (s; pdem.diagnostics.failed_bonds) a column
        time_broken (s; NaN: intact)."""
        out = {}
        for c in WELD_COLUMNS:
            dtype = np.int64 if c in ("bond", "gid_a", "gid_b") else np.float64
            out[c] = np.asarray(self.record[c], dtype=dtype)
        if failed_ids is not None:
            broken = np.full(len(out["bond"]), np.nan)
            at = np.asarray(failed_ids, dtype=np.int64) - self.first_id
            ok = (at >= 0) & (at < len(broken))
            broken[at[ok]] = np.asarray(failed_times)[ok]
            out["time_broken"] = broken
        return out
