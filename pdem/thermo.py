"""Growth and melt: the thermodynamic step of the floes (thermo.enabled; issue 19).

Every ``thermo.interval`` of model time, at the start of the first step at or after
it, each rank updates the floes it owns (pdem.kernels.thermo.thermo_step): basal
growth or melt of a zero-layer slab (Semtner 1976), surface melt, lateral melt that
shrinks each polygon about its centroid; thickness, area, mass, inertia and
bounding radius follow. Floes below ``thermo.min_area`` or ``thermo.min_thickness``
are removed: every rank learns their gids (one allgather per thermodynamic step),
breaks their bonds (recorded as failed by the rank that owns floe A, at this time)
and drops their contact rows; the halo then sends full floe records. The removed
gids and times are kept on every rank (removed_gid, removed_time): the output's
/removed_floe table and the checkpoints (pdem.checkpoint) hold them.

The ice volume budget (growth, melt, lateral melt, removed volume and area) is kept
per rank as exact expansions (pdem.kernels.exactsum), cumulative over the run, and
summed over the ranks once per diagnostics record: the same bits on any number of
ranks, and Σ h A now − Σ h A at t = 0 = growth − melt − removed to round-off. A
checkpoint stores them as one exact expansion per row (budget_partials) and a restart
continues them (restore): the records of a restarted run are the same bits.
Formulation and reference: docs/thermodynamics.md.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from pdem.forcing.thermal import ScalarField, scalar_from_config
from pdem.kernels.exactsum import grow, new_partials
from pdem.kernels.thermo import (
    GROWTH,
    LATERAL,
    MELT,
    N_ROWS,
    REMOVED,
    REMOVED_AREA,
    thermo_step,
)
from pdem.workspace import Workspace

if TYPE_CHECKING:
    from pdem.config import Config
    from pdem.floes import FloeSet
    from pdem.mechanics import ContactMechanics

__all__ = ["ThermoState", "Thermodynamics", "lateral_melt_rate"]

_TOL = 1e-12  # a time reached by summing steps counts as on the interval


class ThermoState(Protocol):
    """What the thermodynamic step reads and changes of a running simulation
    (pdem.simulation.Simulation is one; this module does not import it)."""

    floes: FloeSet
    time: float
    dt_prev: float
    comm: Any
    exchange: Any
    mechanics: ContactMechanics
    bonds: Any  # pdem.bonds.BondMechanics or None


def lateral_melt_rate(thermo) -> float:
    """w_lat (m/s) of a [thermo] section: the constant, or m1 dT^m2 (Maykut and
    Perovich 1987) with dT = water_temperature_excess."""
    if thermo.lateral_melt == "perovich":
        return float(thermo.lateral_m1 * thermo.water_temperature_excess ** thermo.lateral_m2)
    return float(thermo.lateral_melt_rate)


def _intervals(t: float, interval: float) -> int:
    """The number of whole intervals in t (s), with a relative tolerance."""
    return math.floor(t * (1 + _TOL) / interval) if t > 0 else 0


class Thermodynamics:
    """The thermodynamic step of one rank and its cumulative volume budget.

    config: the run's Config (its [thermo], ice.rho_i through the floes' density,
    [geo] for the forcing files); air, ocean: the air temperature (K) and ocean heat
    flux (W m-2) fields (default: from the config)."""

    def __init__(self, config: Config, air: ScalarField | None = None,
                 ocean: ScalarField | None = None) -> None:
        t = config.thermo
        self.cfg = t
        self.interval = float(t.interval)
        self.w_lat = lateral_melt_rate(t)
        self.air = air if air is not None else scalar_from_config(t, config.geo,
                                                                  "air_temperature")
        self.ocean = ocean if ocean is not None else scalar_from_config(t, config.geo,
                                                                        "ocean_heat_flux")
        self.p, self.cnt = new_partials(N_ROWS)
        self.n_removed = 0  # floes removed on this rank so far
        self.n_removed_all = 0  # floes removed on every rank so far (the same on all)
        # every floe removed so far, the same on every rank: gids (sorted) and the model
        # time (s) of the step that removed each (in checkpoints: pdem.checkpoint)
        self.removed_gid = np.zeros(0, dtype=np.int64)
        self.removed_time = np.zeros(0)
        self.buf = Workspace()

    def check(self, sim: ThermoState, t_end: float) -> None:
        """Bad forcing files fail here, before the first step (ForcingError)."""
        f = sim.floes
        for field in (self.air, self.ocean):
            field.check(f.x[: f.n], f.y[: f.n], sim.time, t_end)

    def due(self, sim: ThermoState) -> int:
        """The intervals to integrate at the step that starts now: those that ended
        since the start of the last step (stateless: a restart decides as the run
        that wrote the checkpoint did)."""
        if sim.time <= 0.0:
            return 0
        before = _intervals(sim.time - sim.dt_prev, self.interval)
        return _intervals(sim.time, self.interval) - before

    def step_if_due(self, sim: ThermoState) -> int:
        """The thermodynamic step, when due (collective: every rank at the same step).
        Returns the number of floes removed over all ranks (0 when not due)."""
        k = self.due(sim)
        if k <= 0:
            return 0
        return self.step(sim, k * self.interval)

    def step(self, sim: ThermoState, dt: float) -> int:
        """Integrate dt (s) on the owned floes, then remove those below the minimum
        size on every rank (collective). Returns the number removed over all ranks."""
        t = self.cfg
        f = sim.floes
        n = f.n
        t_air = self.buf.get("t_air", n)[:n]
        f_oc = self.buf.get("f_ocean", n)[:n]
        self.air.sample(f.x[:n], f.y[:n], sim.time, t_air)
        self.ocean.sample(f.x[:n], f.y[:n], sim.time, f_oc)
        remove = self.buf.get("remove", n, dtype=np.int8)[:n]
        thermo_step(n, float(dt), f.density, t_air, f_oc, t.k_i, t.latent_heat, t.t_freeze,
                    t.t_melt, t.surface_exchange, self.w_lat, t.min_area, t.min_thickness,
                    f.offsets, f.body_verts, f.h, f.area, f.mass, f.inertia, f.radius,
                    remove, self.p, self.cnt)
        gone = f.gid[remove != 0].copy()
        self.n_removed += len(gone)
        if sim.comm is not None and sim.comm.Get_size() > 1:
            gone_all = np.concatenate(sim.comm.allgather(gone))
        else:
            gone_all = gone
        self.n_removed_all += len(gone_all)
        if len(gone):
            sim.floes = f.take(remove == 0)
        if len(gone_all):
            gone_all = np.sort(gone_all)
            self._forget(sim, f.gid, gone_all)
            gid = np.concatenate((self.removed_gid, gone_all))
            order = np.argsort(gid, kind="stable")
            self.removed_gid = gid[order]
            self.removed_time = np.concatenate(
                (self.removed_time, np.full(len(gone_all), float(sim.time))))[order]
            ex = sim.exchange
            if ex is not None and getattr(ex, "n_total", None) is not None:
                ex.n_total -= len(gone_all)  # the floes owned in all, for count_check
        sim.mechanics.cells.n = -1  # radii changed: the broad phase's list is rebuilt
        if sim.exchange is not None:
            sim.exchange.geometry_changed()
        return len(gone_all)

    @staticmethod
    def _forget(sim: ThermoState, owned_before: np.ndarray, gone: np.ndarray) -> None:
        """Break the bonds of the removed floes gone (gids, sorted; the bond is recorded
        as failed by the rank that owned floe A) and drop their contact rows."""
        mech = sim.mechanics
        tables = [(mech.pairs, False), (mech.wall_pairs, True)]
        if mech.land is not None:
            tables.append((mech.land.pairs, True))
        for table, wall in tables:
            n = table.n
            hit = np.isin(table.key_a[:n], gone)
            if not wall:
                hit |= np.isin(table.key_b[:n], gone)
            if hit.any():
                keep = ~hit
                k = int(keep.sum())
                table.key_a[:k] = table.key_a[:n][keep]
                table.key_b[:k] = table.key_b[:n][keep]
                table.state[:k] = table.state[:n][keep]
                table.n = k
        b = sim.bonds
        if b is None or not b.table.n:
            return
        from pdem.kernels.bonds import BID

        bt = b.table
        n = bt.n
        hit = np.isin(bt.key_a[:n], gone) | np.isin(bt.key_b[:n], gone)
        if not hit.any():
            return
        mine = hit & np.isin(bt.key_a[:n], owned_before)
        for k in np.flatnonzero(mine).tolist():
            b.failed_ids.append(int(bt.state[k, BID]))
            b.failed_times.append(float(sim.time))
        bt.keep(~hit)

    def budget_partials(self, comm: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """The budget of every rank as one exact expansion per row (collective):
        (row, partial) pairs, rows ascending (GROWTH ...), whose exact sum per row is
        the exact sum of the rows of all ranks: what a checkpoint holds, so that a
        restarted run's records have the bits of the uninterrupted run's."""
        rows = [self.p[q, : self.cnt[q]].copy() for q in range(N_ROWS)]
        if comm is not None and comm.Get_size() > 1:
            every = comm.allgather(rows)
            rows = [np.concatenate([r[q] for r in every]) for q in range(N_ROWS)]
        p, cnt = new_partials(N_ROWS)
        for q in range(N_ROWS):
            for x in rows[q].tolist():
                grow(p, cnt, q, x)
        row = np.concatenate([np.full(cnt[q], q, dtype=np.int64) for q in range(N_ROWS)])
        return row, np.concatenate([p[q, : cnt[q]] for q in range(N_ROWS)])

    def restore(self, removed_gid: np.ndarray, removed_time: np.ndarray, row: np.ndarray,
                partial: np.ndarray, rank0: bool) -> None:
        """Continue from a checkpoint's removed floes (gids, times in s) and budget
        expansions (budget_partials): rank 0 holds the budget and the count so far,
        the other ranks start from zero (the records sum over the ranks)."""
        self.removed_gid = np.asarray(removed_gid, dtype=np.int64).copy()
        self.removed_time = np.asarray(removed_time, dtype=np.float64).copy()
        self.n_removed_all = len(self.removed_gid)
        self.n_removed = self.n_removed_all if rank0 else 0
        self.p, self.cnt = new_partials(N_ROWS)
        if rank0:
            for q, x in zip(np.asarray(row).tolist(), np.asarray(partial).tolist(),
                            strict=True):
                grow(self.p, self.cnt, int(q), float(x))

    def record(self, sim: ThermoState) -> dict[str, float | int]:
        """The budget so far over every rank (collective): thermo_time (s, the time
        integrated), growth, melt (of which lateral), removed volume (m3), removed area
        (m2), number removed."""
        from pdem.diagnostics import sum_over_ranks

        sums = sum_over_ranks(self.p, self.cnt, sim.comm)
        n = self.n_removed
        if sim.comm is not None and sim.comm.Get_size() > 1:
            n = sim.comm.allreduce(n)
        # the intervals integrated by the start of the last step (stateless, as due)
        done = _intervals(sim.time - sim.dt_prev, self.interval) if sim.time > 0 else 0
        return {
            "thermo_time": done * self.interval,
            "thermo_growth": sums[GROWTH],
            "thermo_melt": sums[MELT],
            "thermo_lateral_melt": sums[LATERAL],
            "thermo_removed": sums[REMOVED],
            "thermo_removed_area": sums[REMOVED_AREA],
            "thermo_n_removed": int(n),
        }
