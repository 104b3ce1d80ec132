"""Simulation: the time loop that runs the model, with scheduled output and callbacks.

One step is an explicit, ordered pipeline (no physics in this module):
contacts (detection, forces, pair state) → drag → integration (leapfrog with
Coriolis) → finiteness check → the next time step. Callbacks and output
writers run on schedules (`TimeInterval`, `IterationInterval`).

    sim = Simulation(floes, cfg, walls=walls.box(bounds), wind=UniformFlow(0, -5))
    sim.add_callback(recorder, TimeInterval(10.0))
    sim.run(t_end=14_000.0)
"""

from __future__ import annotations

import copy
import math
import os
import sys
import time as wallclock
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pdem import diagnostics
from pdem import stop as pdem_stop
from pdem.bonds import BondMechanics, BondNetwork, BondStats, BondTable, freeze
from pdem.config import Config
from pdem.diagnostics import RIDGE_UNITS, failed_bonds
from pdem.fields import ridged_series
from pdem.floes import FloeSet
from pdem.forcing import Flow, ZeroFlow
from pdem.forcing.gridded import sample_pair
from pdem.kernels.contact import VOL
from pdem.kernels.drag import add_drag
from pdem.kernels.faults import largest_move, largest_overlap
from pdem.kernels.integrate import leapfrog
from pdem.land import LAND_KEY, Land, owned_region
from pdem.mechanics import ContactMechanics, ContactStats
from pdem.periodic import check_length, periods, wrap_floes
from pdem.ridging import RidgedIce
from pdem.walls import Walls
from pdem.walls import none as no_walls


def _is_terminal(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def _mpi_lor():
    from mpi4py import MPI

    return MPI.LOR


class NumericalFaultError(RuntimeError):
    """A step went wrong (non-finite state, a floe jumping too far); the message names
    the step, the floes and the likely cause, and the faulty checkpoint if one was
    written."""


class NonFiniteStateError(NumericalFaultError):
    """The state became NaN or infinite; the message names the step, floes and likely cause."""


class UnstableStepError(NumericalFaultError):
    """A fixed time.dt exceeds the stability bound of the contacts or bonds present."""


class CopiesOnRanksError(RuntimeError):
    """A Simulation (or pdem.experiments.run) without a communicator on a process of a
    job of several MPI ranks: every rank would run the whole basin."""


#: Environment variables in which MPI launchers give the number of processes started.
_LAUNCH_SIZE = ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE")


def check_one_process(comm, what: str = "Simulation") -> None:
    """CopiesOnRanksError when comm is None and this process is one of several MPI
    ranks (MPI.COMM_WORLD, or a launcher's process count before mpi4py is imported):
    N ranks would run N copies of the whole basin (and collide on their output file).
    A decomposed run passes its communicator (pdem.experiments.run(cfg, output=...,
    comm=MPI.COMM_WORLD)); copies on purpose pass comm=MPI.COMM_SELF."""
    if comm is not None:
        return
    if "mpi4py.MPI" not in sys.modules and not any(
            os.environ.get(v, "1").isdigit() and int(os.environ.get(v, "1")) > 1
            for v in _LAUNCH_SIZE):
        return
    from mpi4py import MPI

    world = MPI.COMM_WORLD
    if world.Get_size() > 1:
        raise CopiesOnRanksError(
            f"{what} without a communicator on rank {world.Get_rank()} of the "
            f"{world.Get_size()} ranks of this job: every rank would run the whole basin "
            f"(and collide on the output file). For one run over the ranks use "
            f"pdem.experiments.run(cfg, output=..., comm=MPI.COMM_WORLD), which decomposes "
            f"the basin (docs/parallel.md); for a copy per rank on purpose pass "
            f"comm=MPI.COMM_SELF")


@dataclass(frozen=True)
class TimeInterval:
    """Every `interval` seconds of simulated time (and at the start)."""

    interval: float

    def __post_init__(self) -> None:
        if not (self.interval > 0 and math.isfinite(self.interval)):
            raise ValueError(f"TimeInterval needs a positive interval, got {self.interval!r}")


@dataclass(frozen=True)
class IterationInterval:
    """Every `interval` steps (and at the start)."""

    interval: int

    def __post_init__(self) -> None:
        if int(self.interval) < 1:
            raise ValueError(f"IterationInterval needs interval >= 1, got {self.interval!r}")


class _Scheduled:
    """A callback and the next time (s) or iteration at which it is due; at_end: also
    called at the end of the run when it did not fire at that moment."""

    def __init__(self, fn: Callable[[Simulation], None], schedule, at_end: bool = True) -> None:
        self.fn = fn
        self.schedule = schedule
        self.by_time = isinstance(schedule, TimeInterval)
        self.next = 0.0
        self.at_end = at_end
        self.last = -1  # the iteration at which it last fired

    def _now(self, sim: Simulation) -> float:
        # A relative tolerance so that a time reached by summing steps counts as on time.
        return sim.time * (1 + 1e-12) if self.by_time else float(sim.iteration)

    def fire_if_due(self, sim: Simulation) -> None:
        now = self._now(sim)
        if now >= self.next:
            self.fn(sim)
            self.last = sim.iteration
            while self.next <= now:
                self.next += self.schedule.interval

    def fire_at_end(self, sim: Simulation) -> None:
        """Fire now unless it already did at this step (its schedule is kept: a run
        extended from here carries on with the same due times)."""
        if self.at_end and self.last != sim.iteration:
            self.fn(sim)
            self.last = sim.iteration


def check_land(ckpt, land: Land | None) -> None:
    """Refuse (CheckpointError) a checkpoint written with other land than `land`, or
    with land where there is none, or none where there is."""
    from pdem.checkpoint import CheckpointError

    theirs = getattr(ckpt, "land", None)
    if theirs is None and land is None:
        return
    if theirs is not None and land is not None and theirs.digest() == land.digest():
        return
    mine = "no land" if land is None else f"the land of {land.source}"
    what = "no land" if theirs is None else f"other land ({theirs.source})"
    raise CheckpointError(f"{ckpt.path}: written by a run with {what} than this one "
                          f"({mine}): restart with the land it was written with",
                          path=ckpt.path)


class Simulation:
    """Floes, their pair state, forcing and walls, advanced in time.

    floes: the FloeSet (owned by this rank); config: the parameter tree;
    walls: fixed boundaries (default none); wind, current: velocity fields
    (default still); comm: an MPI communicator for global reductions (None:
    this process alone; refused, CopiesOnRanksError, on a process of a job of several
    ranks: pass MPI.COMM_SELF for a copy per rank, or run decomposed through
    pdem.experiments.run(cfg, comm=...) or pdem.parallel.setup.decompose); exchange:
    a pdem.parallel.exchange.FloeExchange when the basin is split over ranks (then
    `floes` are this rank's owned floes, ghosts are refreshed and floes migrate every
    step); bonds: the frozen bonds of the whole run (pdem.bonds.freeze of all floes;
    with bond.enabled and no bonds given, the floes passed here are frozen, which needs
    a single rank);
    land: immovable land (pdem.land.Land: all of it, the same on every rank; each rank
    keeps the pieces within its halo, Land.select, again after every re-cut).
    """

    def __init__(self, floes: FloeSet, config: Config, *, walls: Walls | None = None,
                 wind: Flow | None = None, current: Flow | None = None, comm=None,
                 exchange=None, bonds: BondNetwork | None = None,
                 land: Land | None = None) -> None:
        self.floes = floes
        self.exchange = exchange
        if exchange is not None and comm is None:
            comm = exchange.comm
        check_one_process(comm)
        from pdem import jit

        jit.notice()
        self.config = config
        self.walls = walls if walls is not None else no_walls()
        self.wind = wind if wind is not None else ZeroFlow()
        self.current = current if current is not None else ZeroFlow()
        self.comm = comm
        # domain.periodic: (Lx, Ly) of the periodic axes (0: not periodic); positions
        # are kept wrapped, pairs across the seam are computed in one frame (pdem.periodic)
        self.periods = periods(config)
        if any(self.periods):
            self._check_periodic(floes)
        self.land = land
        if land is not None and config.contact.ridged_ice == "thickness" and \
                config.contact.ridging:
            from pdem.config import ConfigError

            raise ConfigError(
                f'{land.source}: contact.ridged_ice = "thickness" with land: land is not cut '
                f'and the cut of a floe against it is not implemented; take "overlap"',
                key="contact.ridged_ice", value="thickness", source=land.source)
        self.mechanics = ContactMechanics(config, self.walls, self._land_here())
        self._local_gid, self._owned = floes.gid, None
        self._local = floes
        # contact.ridged_ice = thickness: the ridged overlap moves into the floes (pdem.ridging)
        thicken = config.contact.ridged_ice == "thickness" and config.contact.ridging
        self.ridged_ice = RidgedIce() if thicken else None
        self.bond_stats = BondStats()
        self.bonds = self._bond_mechanics(bonds)
        # thermo.enabled: growth and melt at its own interval (pdem.thermo)
        self.thermo = None
        if config.thermo.enabled:
            from pdem.thermo import Thermodynamics

            self.thermo = Thermodynamics(config)
        self.welding = self._welding()  # weld.enabled: refreezing (pdem.welding)
        d = config.drag
        self.c_air = 0.5 * d.c_a * d.rho_a if d.enabled else 0.0
        self.c_water = 0.5 * d.c_w * d.rho_w if d.enabled else 0.0
        lat = math.radians(d.latitude_deg)
        self.f_coriolis = 2.0 * d.omega_earth * math.sin(lat) if d.coriolis else 0.0
        self._work: dict[str, np.ndarray] = {}
        self.time = 0.0
        self.iteration = 0
        self.contact_stats = ContactStats()
        self._callbacks: list[_Scheduled] = []
        self.rebalance_log: list[dict] = []
        self._ckpt: dict | None = None
        self._outputs: list = []  # attached output files, flushed before a checkpoint
        self._agreed = (0, False)
        self._leaving = False  # this rank has a floe whose owner changed (step)
        self._agreed_leaving = False  # some rank has one: migrate this step
        self._unstable = (0.0, 0)  # (largest dt / critical step seen, steps above it)
        self._warned_unstable = False
        self._move = (-1, 0.0)
        self._overlap = (-1, -1, 0.0)
        self._verlet = config.time.integrator == "verlet"
        # time.land_on_schedule: the step the run would have taken when this one was
        # shortened to land on a schedule (None: not shortened); the bound on the next
        # step (twice it) and the Verlet lists' reach follow it
        self._dt_base: float | None = None
        self.dt = self._first_dt()
        # The last step taken (s). A step's kick is ½ (dt_prev + dt) (pdem.kernels.
        # integrate); the initial velocities count as those of a drift of the first
        # step's length, as for a fixed step.
        self.dt_prev = self.dt

    # ----------------------------------------------------------------- set-up

    def _check_periodic(self, floes: FloeSet) -> None:
        """A periodic axis must be longer than twice the halo (pdem.periodic.check_length,
        the largest radius over all ranks), and the floes lie wrapped in the basin."""
        r = float(floes.radius.max()) if floes.n else 0.0
        if self.comm is not None and self.comm.Get_size() > 1:
            from mpi4py import MPI

            r = self.comm.allreduce(r, op=MPI.MAX)
        check_length(self.config, r)
        if self.exchange is None:
            wrap_floes(floes, self.periods)

    def _land_here(self) -> Land | None:
        """The land pieces this rank holds: all on one rank, else those within the halo
        of the region it owns (every piece an owned floe can touch)."""
        if self.land is None or self.exchange is None:
            return self.land
        ex = self.exchange
        return self.land.select(owned_region(ex.decomposition, ex.rank), ex.halo)

    @property
    def owned_floes(self) -> FloeSet:
        """The floes this rank owns (all of them on one rank)."""
        return self.floes

    @property
    def n_unstable_steps(self) -> int:
        """Steps so far whose fixed time.dt exceeded the stability bound (only with
        time.allow_unstable_dt; otherwise such a step stops the run)."""
        return int(self._unstable[1])

    def _bond_mechanics(self, network: BondNetwork | None) -> BondMechanics | None:
        grains = self.config.grains.enabled  # breakable floes: bonded grains (pdem.grains)
        if not (self.config.bond.enabled or grains or self.config.weld.enabled):
            return None
        if network is None and not (self.config.bond.enabled or grains):  # refreezing alone
            from pdem.welding import empty_network

            network = empty_network()
        if network is None:
            if self.exchange is not None:
                raise ValueError("with bond.enabled on several ranks, pass bonds= (pdem.bonds."
                                 "freeze of the whole floe field, before decomposing)")
            b = self.config.bond
            if grains:  # the floes passed are the grains (pdem.grains.grain_floes)
                from pdem.grains import grain_bonds

                network = grain_bonds(self.floes, self.config)
            else:
                network = freeze(self.floes, b.freeze_tolerance, b.weibull_modulus,
                                 self.config.domain.seed, self.periods)
        mech = BondMechanics(self.config, network, BondTable.select(network, self.floes.gid))
        self.bond_stats = BondStats(n_bonds=int(np.isin(network.gid_a, self.floes.gid).sum()))
        return mech

    def _welding(self):
        """weld.enabled: the refreezing of this rank's contacts (pdem.welding.Welding)."""
        if not self.config.weld.enabled:
            return None
        from pdem.welding import Welding

        return Welding(self.config, self.bonds.network.n, self.comm)

    def config_text(self) -> str:
        """The run's configuration as TOML (pdem.config.dump)."""
        from pdem.config import dump

        return dump(self.config)

    def restore(self, ckpt) -> None:
        """Continue from a checkpoint (pdem.checkpoint.read_checkpoint) whose floes
        this simulation was built from: model time, step count, next dt, the pair
        state of the pairs with a floe this rank owns, the failed bonds, and the
        callbacks' due times (add the callbacks first, in the order of the run that
        wrote the checkpoint)."""
        from pdem.checkpoint import CheckpointError
        from pdem.kernels.bonds import BOND_COLUMNS
        from pdem.landcontact import LAND_STATE
        from pdem.pairs import STATE

        if len(ckpt.schedules) != len(self._callbacks):
            raise CheckpointError(
                f"{ckpt.path}: it holds {len(ckpt.schedules)} schedules, this run has "
                f"{len(self._callbacks)} callbacks: restart with the driver and options "
                f"that wrote it", path=ckpt.path)
        for cb, (by_time, nxt) in zip(self._callbacks, ckpt.schedules, strict=True):
            if cb.by_time != by_time:
                raise CheckpointError(f"{ckpt.path}: the schedules differ from this run's",
                                      path=ckpt.path)
            cb.next = nxt
        self.time, self.iteration, self.dt = ckpt.time, ckpt.iteration, ckpt.dt
        # A checkpoint written before dt_prev was stored: take the next step's length.
        self.dt_prev = ckpt.dt if ckpt.dt_prev is None else ckpt.dt_prev
        self._unstable = (0.0, int(getattr(ckpt, "n_unstable_steps", 0)))
        for cb in self._callbacks:
            cb.last = self.iteration  # they fired at this moment in the run that wrote it
        self._anchor_checkpoints()
        own = self.floes.gid
        tables = [("contact", self.mechanics.pairs, False),
                  ("wall_contact", self.mechanics.wall_pairs, True)]
        check_land(ckpt, self.land)
        if self.mechanics.land is not None:
            tables.append(("land_contact", self.mechanics.land.pairs, True))
        for name, table, wall in tables:
            if name == "land_contact" and name not in ckpt.tables:
                continue
            t = ckpt.tables[name]
            mine = np.isin(t["key_a"], own)
            if not wall:
                mine |= np.isin(t["key_b"], own)
            # A column missing from an older checkpoint (onset_speed) restarts at zero.
            names = LAND_STATE if name == "land_contact" else STATE
            cols = [t[c][mine] if c in t else np.zeros(int(mine.sum())) for c in names]
            table.load(t["key_a"][mine], t["key_b"][mine],
                       np.stack(cols, axis=1).reshape(-1, len(names)))
        if self.bonds is not None:
            from pdem.bonds import BondTable

            t = ckpt.tables["bond_state"]
            mine = np.isin(t["key_a"], own) | np.isin(t["key_b"], own)
            rows = np.stack([t[c][mine] for c in BOND_COLUMNS], axis=1).reshape(
                -1, len(BOND_COLUMNS))
            self.bonds.table = BondTable(t["key_a"][mine], t["key_b"][mine], rows)
            fb = ckpt.tables["failed_bond"]
            rank0 = self.comm is None or self.comm.Get_rank() == 0
            self.bonds.failed_ids = [int(i) for i in fb["bond"]] if rank0 else []
            self.bonds.failed_times = [float(x) for x in fb["time_broken"]] if rank0 else []
        if self.welding is not None and "weld_clock" in ckpt.tables:  # refreezing
            self.welding.restore(ckpt.tables["weld_clock"], ckpt.tables["welded_bond"], own)
        if self.thermo is not None:  # the removed floes and the volume budget so far
            self._restore_thermo(ckpt)

    def _restore_thermo(self, ckpt) -> None:
        """The thermodynamics' removed floes and budget sums of a checkpoint (one written
        before they were stored: none removed, the sums from zero)."""
        rank0 = self.comm is None or self.comm.Get_rank() == 0
        gone = ckpt.tables.get("removed_floe", {"gid": np.zeros(0, dtype=np.int64),
                                                "time_removed": np.zeros(0)})
        budget = ckpt.tables.get("thermo_budget", {"quantity": np.zeros(0, dtype=np.int64),
                                                   "partial": np.zeros(0)})
        self.thermo.restore(gone["gid"], gone["time_removed"], budget["quantity"],
                            budget["partial"], rank0)

    def add_callback(self, fn: Callable[[Simulation], None], schedule, *,
                     at_end: bool = True) -> None:
        """Call fn(sim) at the start, then on the schedule, and (at_end) at the end of
        run() when the end is not one of the schedule's times, so that the state at
        t_end is always recorded."""
        self._callbacks.append(_Scheduled(fn, schedule, at_end))

    def add_output(self, out, *, snapshots=None, diagnostics=None, keep: list | None = None,
                   static: bool = True) -> None:
        """Write to `out` (a pdem.output.OutputFile): the static floe data now (unless
        static is False: a resumed file has them), floe states on the `snapshots`
        schedule, diagnostics records on the `diagnostics` schedule (each record is
        also appended to `keep`, when given)."""
        f = self.owned_floes
        self._outputs.append(out)
        if static:
            out.write_static(f.gid, f.h, f.area, f.mass, f.inertia, f.offsets, f.body_verts,
                             f.floe_id)
            if self.bonds is not None:
                out.write_bonds(self.bonds.network)
            if self.land is not None:
                out.write_land(self.land)

        def snapshot(sim: Simulation) -> None:
            g = sim.owned_floes
            extra = None
            if sim.ridged_ice is not None or sim.thermo is not None:
                # ridged ice, growth and melt change thickness and footprint
                extra = ridged_series(g)  # ice_thickness, ice_area, shift_x, shift_y
            out.write_snapshot(sim.time, g.gid, g.x, g.y, g.theta, g.u, g.v, g.omega, extra)
            out.write_table("ridge", sim.time, sim.ridge_table(), RIDGE_UNITS)
            if sim.bonds is not None:
                ids, times = failed_bonds(sim)
                failed_ids = ids  # every failed bond, frozen or welded (floe labels)
                welded = None
                if sim.welding is not None:  # /broken_bond: the bonds of /bond (frozen)
                    frozen = ids < sim.welding.first_id
                    welded = (ids[~frozen], times[~frozen])
                    ids, times = ids[frozen], times[frozen]
                out.write_table("broken_bond", sim.time, {"bond": ids, "time_broken": times},
                                {"time_broken": "s"})
                if welded is not None:  # refreezing: every bond welded so far, when broken
                    out.write_table("welded_bond", sim.time, sim.welding.table(*welded),
                                    {"time_welded": "s", "time_broken": "s", "x0": "m",
                                     "y0": "m", "x1": "m", "y1": "m"})
            if sim.config.grains.enabled:  # breakable floes: the floe of every grain now
                from pdem.grains import floe_labels

                labels = floe_labels(sim.bonds.network, failed_ids, out.n_floes)
                out.write_floe_labels(g.gid, labels[g.gid])
            if sim.thermo is not None:  # the floes removed so far (their snapshots read NaN)
                out.write_table("removed_floe", sim.time, {"gid": sim.thermo.removed_gid,
                                                           "time_removed":
                                                           sim.thermo.removed_time},
                                {"time_removed": "s"})

        def record(sim: Simulation) -> None:
            rec = sim.diagnostics()
            out.write_diagnostics(rec)
            if keep is not None:
                keep.append(rec)

        if snapshots is not None:
            self.add_callback(snapshot, snapshots)
        if diagnostics is not None:
            self.add_callback(record, diagnostics)

    def ridge_table(self) -> dict[str, np.ndarray]:
        """The ridges of the last step over all ranks (pdem.mechanics.ContactMechanics.
        ridges), sorted by (gid_a, gid_b): the same on every rank."""
        owned = getattr(self, "_owned", None)
        t = self.mechanics.ridges(self._local_gid, owned)
        if self.comm is not None and self.comm.Get_size() > 1:
            parts = self.comm.allgather(t)
            t = {k: np.concatenate([p[k] for p in parts]) for k in t}
        order = np.lexsort((t["gid_b"], t["gid_a"]))
        return {k: v[order] for k, v in t.items()}

    def reduce_sum(self, values: list[float]) -> list[float]:
        """Element-wise sum over ranks (identity on one process)."""
        if self.comm is None or self.comm.Get_size() == 1:
            return list(values)
        return list(self.comm.allreduce(np.asarray(values, dtype=np.float64)))

    def _reduce_min(self, value: float) -> float:
        if self.comm is None or self.comm.Get_size() == 1:
            return value
        from mpi4py import MPI

        return self.comm.allreduce(value, op=MPI.MIN)

    # ------------------------------------------------------------- time step

    def _first_dt(self) -> float:
        """The first step: the contact forces of a zero-length step give the limits."""
        t = self.config.time
        if t.dt:
            return float(t.dt)
        held = self.mechanics.land
        probe = ContactMechanics(self.config, self.walls,
                                 None if held is None else held.index.land)
        bonds = self.bonds
        if bonds is not None:  # a throw-away copy: the probe must not change bond state
            table = copy.deepcopy(bonds.table)
            bonds = BondMechanics(self.config, bonds.network, table)
        *_, stats, bstats = self._forces(1e-300, None, probe, bonds)
        crit = min(stats.dt_critical, bstats.dt_critical)
        return self._reduce_min(min(t.dt_max, t.dt_safety * crit))

    def _next_dt(self) -> float:
        """This rank's bound on the next step: dt_safety × the smallest critical step
        of the contacts and of the contacts that candidate pairs could form (see
        pdem.kernels.forces), at most dt_max and at most twice the last step. The
        minimum over ranks rides on the step's one flag reduction (_check)."""
        t = self.config.time
        if t.dt:  # a fixed step: report the stability bound of the contacts and bonds present
            return min(self.contact_stats.dt_contacts, self.bond_stats.dt_critical)
        crit = min(self.contact_stats.dt_critical, self.bond_stats.dt_critical)
        base = self.dt if self._dt_base is None else self._dt_base
        return min(t.dt_max, t.dt_safety * crit, 2.0 * base)

    # ------------------------------------------------------------------ step

    def _array(self, name: str, n: int) -> np.ndarray:
        """A work array of length n (grown, never shrunk, so steps do not allocate)."""
        a = self._work.get(name)
        if a is None or a.shape[0] < n:
            a = np.zeros(max(n + n // 4, 8))
            self._work[name] = a
        return a[:n]

    def _forces(self, dt: float, kick: float | None = None,
                mechanics: ContactMechanics | None = None, bonds: BondMechanics | None = None):
        """Bond and contact forces on the owned floes: (fx, fy, mz) of length floes.n,
        the contact stats and the bond stats. Bonds act first (a bond that fails this
        step lets its pair interact by contact at once); intact bonded pairs feel no
        contact force. dt: the step about to be taken (s); kick: the velocity update
        the forces act over (s; default dt), for the dashpots."""
        kick = dt if kick is None else kick
        dt_prev = self.dt_prev if mechanics is None and self._verlet else dt
        mech = self.mechanics if mechanics is None else mechanics
        bonds = self.bonds if mechanics is None else bonds
        f = self.floes
        if self.exchange is None:
            local, owned = f, None
        else:
            local, owned = self.exchange.view(f)
        if mechanics is None:  # the state the ridge table refers to
            self._local_gid, self._owned, self._local = local.gid, owned, local
        if mech.periodic is not None and self.exchange is not None:  # the rank's part
            ex = self.exchange
            mech.periodic.region = ex.decomposition.region(ex.rank)
        lfx, lfy, lmz = (self._array(k, local.n) for k in ("lfx", "lfy", "lmz"))
        lfx[:] = 0.0
        lfy[:] = 0.0
        lmz[:] = 0.0
        bstats = BondStats()
        bonded = None
        if bonds is not None:
            bstats = bonds.forces(local, self.time, lfx, lfy, lmz, owned, kick)
            w = self.welding  # weld.contact_force = "kept": welded pairs keep contact
            bonded = bonds.pair_keys(w.first_id if w is not None and w.contact_kept
                                     else None)
        t = self.config.time
        if t.dt:
            reach = float(t.dt)
        elif mechanics is not None:  # the first-step probe: any step up to dt_max
            reach = float(t.dt_max)
        else:  # the next step is at most twice this one (before a landing shortened it)
            reach = min(float(t.dt_max), 2.0 * (dt if self._dt_base is None else
                                                self._dt_base))
        mech.walls.at_time(self.time)  # moving walls: their lines at t
        stats = mech.forces(local, dt, lfx, lfy, lmz, owned, bonded, reach, kick, dt_prev)
        if mechanics is None:
            self._overlap = self._largest_overlap(mech, local)
        if owned is None:
            return lfx, lfy, lmz, stats, bstats
        idx = np.flatnonzero(owned)
        return lfx[idx], lfy[idx], lmz[idx], stats, bstats

    @staticmethod
    def _largest_overlap(mech: ContactMechanics, local: FloeSet) -> tuple[int, int, float]:
        """(gid A, gid B or -1 - wall index or LAND_KEY - land body, ratio) of the deepest
        contact of this step: overlap area over the smaller floe's area (floe A's for a
        wall or land)."""
        worst = (-1, -1, 0.0)
        if mech.n:
            k, ratio = largest_overlap(mech.geom, mech.n, mech.ia, mech.ib, local.h,
                                       local.area, VOL)
            if k >= 0:
                worst = (int(local.gid[mech.ia[k]]), int(local.gid[mech.ib[k]]), ratio)
        if mech.nw:
            k, ratio = largest_overlap(mech.wgeom, mech.nw, mech.wia, mech.wib, local.h,
                                       local.area, VOL)
            if k >= 0 and ratio > worst[2]:
                worst = (int(local.gid[mech.wia[k]]), -1 - int(mech.wgb[k]), ratio)
        lc = mech.land
        if lc is not None and lc.n:
            k, ratio = largest_overlap(lc.geom, lc.n, lc.ia, lc.ib, local.h, local.area, VOL)
            if k >= 0 and ratio > worst[2]:
                worst = (int(local.gid[lc.ia[k]]), lc.partner(k), ratio)
        return worst

    def step(self) -> None:
        """Advance the state by one time step of length self.dt."""
        dt = self.dt
        # The kick spans the middle of the last drift to the middle of this one
        # (pdem.kernels.integrate): ½ (dt_prev + dt), exactly dt for a fixed step.
        kick = 0.5 * (self.dt_prev + dt) if self._verlet else dt
        if self.thermo is not None:  # growth and melt when an interval has passed
            self.thermo.step_if_due(self)
        fx, fy, mz, self.contact_stats, self.bond_stats = self._forces(dt, kick)
        if self.welding is not None:  # refreezing: long contacts become bonds
            self.welding.step(self.time, dt, self._local, self._owned, self.mechanics,
                              self.bonds)
        if self.ridged_ice is not None:
            self.ridged_ice.consolidate(self, fx, fy, mz)
        f = self.floes
        if self.c_air or self.c_water:
            ua, va, uw, vw = (self._array(k, f.n) for k in ("ua", "va", "uw", "vw"))
            sample_pair(self.wind, self.current, f.x, f.y, self.time, ua, va, uw, vw)
            add_drag(f.n, f.area, f.u, f.v, f.omega, ua, va, uw, vw, self.c_air, self.c_water,
                     fx, fy, mz)
        bad = leapfrog(f.n, dt, kick, self.f_coriolis, f.mass, f.inertia, fx, fy, mz,
                       f.x, f.y, f.theta, f.u, f.v, f.omega)
        if self.periods[0] or self.periods[1]:  # a floe across the seam comes back
            wrap_floes(f, self.periods)
        fast, ratio = largest_move(f.n, dt, f.u, f.v, f.omega, f.radius)
        self._move = (fast, ratio)
        t = self.config.time
        if bad < 0 and self._overlap[2] > t.fault_overlap_fraction:
            bad = -3  # floes overlap too deeply
        elif bad < 0 and ratio > t.fault_move_fraction:
            bad = -2  # a floe moved too far
        dest = None
        if self.exchange is not None:  # each floe's owner after the drift
            dest = self.exchange.owners(f)
            self._leaving = bool((dest != self.exchange.rank).any())
        dt_next = self._check(bad, fx, mz, self._next_dt())
        if t.dt:  # the global bound of this step's contacts and bonds; the step stays fixed
            self._check_fixed_step(dt, dt_next)
            dt_next = float(t.dt)
        self.time += dt
        self.iteration += 1
        self.dt_prev = dt
        if self.exchange is not None:
            recut = self._rebalance_if_due()
            if recut or self._agreed_leaving:  # else no rank has a floe to send
                self.floes = self.exchange.migrate(self.floes, self._pair_tables(),
                                                   anywhere=recut,
                                                   dest=None if recut else dest)
            if self.config.parallel.debug:
                self.exchange.count_check(self.floes)
        self.dt = dt_next
        self._dt_base = None

    def _pair_tables(self) -> list:
        """The pair-state tables whose rows travel with a migrating floe, each with
        whether its key_b is a wall or land body (pdem.parallel.exchange.migrate)."""
        m = self.mechanics
        tables = [(m.pairs, False), (m.wall_pairs, True)]
        if self.bonds is not None:
            tables.append((self.bonds.table, False))
        if m.land is not None:
            tables.append((m.land.pairs, True))
        if self.welding is not None:
            tables.append((self.welding.clock, False))
        return tables

    def _rebalance_if_due(self) -> bool:
        """Every parallel.rebalance_every steps, re-cut the basin when the owned floe
        counts are out of balance by more than parallel.imbalance_threshold; the record
        (imbalance before and after, the decision, the cuts) goes to self.rebalance_log
        and, on rank 0, to the "pdem.parallel" logger (DEBUG: --log-level DEBUG shows
        it). Returns True after a re-cut (floes may then change owner by more than one
        subdomain)."""
        p = self.config.parallel
        if p.rebalance_every <= 0 or self.iteration % p.rebalance_every:
            return False
        import logging

        from pdem.parallel import allgather_centroids, format_rebalance, rebalance

        ex = self.exchange
        gx, gy, _ = allgather_centroids(self.comm, self.floes.x, self.floes.y)
        new, record = rebalance(ex.decomposition, gx, gy, p.imbalance_threshold,
                                min_width=ex.halo)
        record["step"] = self.iteration
        self.rebalance_log.append(record)
        if self.comm.Get_rank() == 0:
            logging.getLogger("pdem.parallel").debug("step %d: %s", self.iteration,
                                                     format_rebalance(record))
        if record["rebalanced"]:
            ex.redecompose(new)
            if self.land is not None:  # land never migrates: select the new region's
                self.mechanics.set_land(self._land_here())
        return bool(record["rebalanced"])

    def _check(self, bad: int, fx: np.ndarray, mz: np.ndarray, dt_next: float) -> float:
        """Stop every rank when any rank's state became non-finite. The same reduction
        agrees on a pending stop signal, a due wall-clock checkpoint, the next time
        step (the minimum of the ranks' dt_next, returned) and whether any floe
        changes owner (else the migration is skipped): one collective per step for
        all five."""
        ck = self._ckpt
        wall_due = bool(ck and ck["wall"] and wallclock.perf_counter() - ck["last_wall"]
                        >= ck["wall"])
        # fault kinds, the most severe wins: 3 non-finite, 2 overlap, 1 moved too far
        kind = 3 if bad >= 0 else {-3: 2, -2: 1}.get(bad, 0)
        # all small integers or a negated step: exact in float64, and MAX of -dt is -min dt
        flags = np.array([kind, pdem_stop.pending(), wall_due, -dt_next, self._leaving],
                         dtype=np.float64)
        if self.comm is not None and self.comm.Get_size() > 1:
            from mpi4py import MPI

            self.comm.Allreduce(MPI.IN_PLACE, flags, op=MPI.MAX)
        self._agreed = (int(flags[1]), bool(flags[2]))
        self._agreed_leaving = bool(flags[4])
        if flags[0] == 1:
            self._fail_move(bad)
        if flags[0] == 2:
            self._fail_overlap()
        if flags[0]:
            self._fail(bad, fx, mz)
        return float(-flags[3])

    def _check_fixed_step(self, dt: float, bound: float) -> None:
        """A fixed time.dt above the stability bound (the smallest critical step 2/omega
        of the contacts and bonds present, over all ranks): stop the run naming the
        step, the bound and the pair it comes from, or with time.allow_unstable_dt warn
        once and count the step (diagnostics n_unstable_steps)."""
        if not dt > bound:
            return
        ratio, count = self._unstable
        self._unstable = (max(ratio, dt / bound), count + 1)
        if self.config.time.allow_unstable_dt:
            rank0 = self.comm is None or self.comm.Get_rank() == 0
            if not self._warned_unstable:
                where = self._stiffest_words(bound)  # collective: on every rank
            if not self._warned_unstable and rank0:
                import warnings

                warnings.warn(f"step {self.iteration + 1} (t = {self.time:g} s): the fixed step "
                              f"time.dt = {dt:g} s exceeds the stability bound {bound:.3g} s of "
                              f"{where}; running on because "
                              f"time.allow_unstable_dt = true (the results are not those of a "
                              f"stable step; steps above the bound are counted in "
                              f"n_unstable_steps)", RuntimeWarning, stacklevel=2)
            self._warned_unstable = True
            return
        where = self._stiffest_words(bound)
        raise UnstableStepError(
            f"numerical fault at step {self.iteration + 1} (t = {self.time:g} s): unstable time "
            f"step: the fixed step time.dt = {dt:g} s exceeds the stability bound "
            f"{bound:.3g} s (2/omega of the stiffest spring, leapfrog) of {where}: unset "
            f"time.dt for the adaptive step (time.dt_safety x the bound), or set time.dt "
            f"below {bound:.3g} s; time.allow_unstable_dt = true runs on regardless"
            f"{self._faulty_checkpoint()}")

    def _stiffest_words(self, bound: float) -> str:
        """Which contact or bond sets the bound (collective: every rank calls it)."""
        a, b, dtc = self.mechanics.stiffest(self._local_gid)
        kind = "contact"
        if self.bonds is not None:
            ba, bb, bdtc = self.bonds.stiffest()
            if bdtc < dtc:
                a, b, dtc, kind = ba, bb, bdtc, "bond"
        mine = (dtc, kind, a, b)
        if self.comm is not None and self.comm.Get_size() > 1:
            mine = min(self.comm.allgather(mine))
        dtc, kind, a, b = mine
        if not np.isfinite(dtc):
            return "the contacts and bonds"
        if kind == "contact" and b <= LAND_KEY:
            return f"the contact of floe {a} with land body {LAND_KEY - b}"
        if kind == "contact" and b < 0:
            return f"the contact of floe {a} with wall {-1 - b}"
        return f"the {kind} between floes {a} and {b}"

    # ------------------------------------------------------------ checkpoints

    def enable_checkpoints(self, output: str | os.PathLike, *, interval: float | None = None,
                           wall_interval: float | None = None, keep: int = 3,
                           signals: bool = True, steps: int = 0, run_id: str = "",
                           resumed_from: str | os.PathLike | None = None) -> None:
        """Write checkpoints (pdem.checkpoint) beside `output`: every `interval` s of
        model time, every `steps` steps and/or every `wall_interval` s of wall time
        (agreed by all ranks), keeping the last `keep`; on a numerical fault (marked
        faulty); and, with signals, when SIGTERM or SIGINT arrives: every rank
        finishes its step, writes a checkpoint and run() raises RunInterrupted (a
        second signal exits at once, status 128 + signal; pdem.stop). A signal that
        arrived before the first step stops the run there: a fresh run writes the
        checkpoint of step 0, a restarted one (resumed_from: its checkpoint) has
        nothing new to save. run_id (pdem.runfiles): the run's id, in every
        checkpoint; retention deletes only this run's older checkpoints."""
        self._ckpt = {"output": Path(output), "interval": interval, "wall": wall_interval,
                      "steps": int(steps),
                      "keep": int(keep), "signals": bool(signals), "run_id": str(run_id),
                      "resumed_from": None if resumed_from is None else Path(resumed_from),
                      "next": math.inf, "last_wall": wallclock.perf_counter(), "written": []}
        self._anchor_checkpoints()

    def _anchor_checkpoints(self) -> None:
        """The next interval checkpoint: the first multiple of the interval after now
        (a restarted run does not checkpoint again the moment it restarts from)."""
        ck = self._ckpt
        if ck is None or not ck["interval"]:
            return
        iv = ck["interval"]
        k = math.floor(self.time * (1 + 1e-12) / iv) + 1
        ck["next"] = k * iv

    def write_checkpoint(self, *, faulty: bool = False) -> Path:
        """Write a checkpoint now (collective); returns its path."""
        from pdem.checkpoint import checkpoint_path, write_checkpoint

        ck = self._ckpt
        if ck is None:
            raise RuntimeError("enable_checkpoints() first")
        for out in self._outputs:  # all records up to now are on disk before the
            out.flush()            # checkpoint that says they were written
        path = checkpoint_path(ck["output"], self.iteration)
        if faulty:
            path = path.with_name(path.stem + ".faulty.h5")
        write_checkpoint(self, path, keep=0 if faulty else ck["keep"], faulty=faulty,
                         output=ck["output"], run_id=ck["run_id"])
        ck["last_wall"] = wallclock.perf_counter()
        ck["written"].append(path)
        return path

    def _checkpoint_if_due(self) -> None:
        ck = self._ckpt
        stop, wall_due = self._agreed
        due = (wall_due or self.time >= ck["next"] * (1 - 1e-12)
               or (ck["steps"] and self.iteration % ck["steps"] == 0))
        if due or stop:
            path = self.write_checkpoint()
            while ck["next"] <= self.time * (1 + 1e-12):
                ck["next"] += ck["interval"]
            if stop:
                from pdem.checkpoint import RunInterrupted

                pdem_stop.clear()
                raise RunInterrupted(path, stop)

    def _fail(self, first: int, fx: np.ndarray, mz: np.ndarray) -> None:
        f = self.floes
        ok = (np.isfinite(f.x) & np.isfinite(f.y) & np.isfinite(f.u) & np.isfinite(f.v)
              & np.isfinite(f.omega) & np.isfinite(f.theta))
        gids = f.gid[~ok][:10].tolist()
        if first >= 0 and (not np.isfinite(fx[first]) or not np.isfinite(mz[first])) and \
                self._drag_step(first) >= self.dt:
            cause = ("a contact or drag force became non-finite: check contact.k_ne, "
                     "contact.m and contact.eta, the forcing values, and that no floes "
                     "start deeply overlapped")
        else:
            cause = self._likely_cause(first)
        where = self._faulty_checkpoint()
        raise NonFiniteStateError(
            f"non-finite floe state at step {self.iteration + 1} (t = {self.time:g} s), "
            f"floe gid(s) {gids}: {cause}{where}")

    def _critical_words(self) -> str:
        crit = min(self.contact_stats.dt_critical, self.bond_stats.dt_critical)
        if not crit < 1e299:
            return "no contact or bond limits the step"
        return f"the contacts and bonds allow {crit:.3g} s"

    def _drag_step(self, i: int) -> float:
        """The explicit drag's stability bound (s) for owned floe i at the forcing's
        speeds: m / (A (c_air |u_a| + c_water |u_w|)), the step beyond which the drag of
        a floe starting from rest overshoots (inf without drag, or when i is not a floe
        of this rank). The floe's own velocity is left out: after a fault it is the
        symptom, not the cause."""
        f = self.floes
        if not (0 <= i < f.n) or not (self.c_air or self.c_water) or "ua" not in self._work:
            return math.inf
        ua, va, uw, vw = (self._work[k] for k in ("ua", "va", "uw", "vw"))
        rate = f.area[i] * (self.c_air * math.hypot(ua[i], va[i])
                            + self.c_water * math.hypot(uw[i], vw[i]))
        return float(f.mass[i] / rate) if rate > 0 else math.inf

    def _likely_cause(self, i: int) -> str:
        """The likely cause of a fault at owned floe i (-1: unknown here), in words with
        the keys to change: a fixed step above the critical one, explicit drag on thin
        ice, or an adaptive step too large for the forces."""
        t = self.config.time
        f = self.floes
        words = self._critical_words()
        crit = min(self.contact_stats.dt_critical, self.bond_stats.dt_critical)
        if t.dt and crit < t.dt:
            return (f"the fixed step time.dt = {self.dt:g} s exceeds the critical step "
                    f"{crit:.3g} s of the contacts and bonds: unset time.dt for the "
                    f"adaptive step, or set it below {crit:.3g} s")
        drag = self._drag_step(i)
        if drag < self.dt:
            wa = math.hypot(self._work["ua"][i], self._work["va"][i])
            ww = math.hypot(self._work["uw"][i], self._work["vw"][i])
            fix = "set time.dt below it" if t.dt else "lower time.dt_max below it"
            return (f"the air and water drag on floe {int(f.gid[i])} ({f.h[i]:.3g} m thick, "
                    f"{f.mass[i] / f.area[i]:.3g} kg/m2 of ice; wind {wa:.3g} m/s, current "
                    f"{ww:.3g} m/s) relaxes its velocity in {drag:.3g} s, less than the step "
                    f"dt = {self.dt:g} s of the explicit drag: {fix}, or check the ice "
                    f"thickness and the forcing speeds")
        if t.dt:
            return (f"the fixed step time.dt = {self.dt:g} s is too large for the forces on "
                    f"this floe ({words}): lower time.dt, or unset it for the adaptive step")
        return (f"the adaptive step dt = {self.dt:g} s (time.dt_safety = {t.dt_safety:g} of "
                f"the critical step, at most time.dt_max = {t.dt_max:g} s; {words}) is too "
                f"large for the forces on this floe: lower time.dt_safety or time.dt_max")

    def _faulty_checkpoint(self) -> str:
        if self._ckpt is None:
            return ""
        return f"; the state of this step is in {self.write_checkpoint(faulty=True)}"

    def _local_index(self, gid: int) -> int:
        f = self.floes
        k = int(np.searchsorted(f.gid[: f.n], gid))
        return k if k < f.n and f.gid[k] == gid else -1

    def _fail_overlap(self) -> None:
        """Two floes overlap by more than time.fault_overlap_fraction of their size."""
        frac = self.config.time.fault_overlap_fraction
        a, b, ratio = self._overlap
        if ratio <= frac:
            who = "two floes on another rank overlap too deeply"
        elif b <= LAND_KEY:
            who = f"floe {a} overlaps land body {LAND_KEY - b} over {ratio:.3g} of its area"
        elif b < 0:
            who = f"floe {a} overlaps wall {-1 - b} over {ratio:.3g} of its area"
        else:
            who = f"floes {a} and {b} overlap over {ratio:.3g} of the smaller floe's area"
        cause = self._likely_cause(self._local_index(a) if ratio > frac else -1)
        raise NumericalFaultError(
            f"numerical fault at step {self.iteration + 1} (t = {self.time:g} s): {who} "
            f"(time.fault_overlap_fraction = {frac:g}) with dt = {self.dt:g} s; likely cause: "
            f"{cause}; or a contact law too soft for the loads (contact.k_ne, "
            f"contact.energy_length){self._faulty_checkpoint()}")

    def _fail_move(self, code: int) -> None:
        """A floe moved more than time.fault_move_fraction of its size in one step."""
        f = self.floes
        frac = self.config.time.fault_move_fraction
        i, ratio = self._move
        gid = int(f.gid[i]) if 0 <= i < f.n and ratio > frac else None
        who = (f"floe gid {gid} moved {ratio:.3g} of its bounding radius "
               f"({f.radius[i]:.4g} m) at {np.hypot(f.u[i], f.v[i]):.3g} m/s, "
               f"{abs(f.omega[i]):.3g} rad/s" if gid is not None else "a floe on another rank")
        cause = self._likely_cause(i if gid is not None else -1)
        raise NumericalFaultError(
            f"numerical fault at step {self.iteration + 1} (t = {self.time:g} s): {who} "
            f"in one step of dt = {self.dt:g} s (time.fault_move_fraction = {frac:g}); likely "
            f"cause: {cause}{self._faulty_checkpoint()}")

    # ------------------------------------------------------------------- run

    def _fire(self) -> None:
        for cb in self._callbacks:
            cb.fire_if_due(self)

    def run(self, t_end: float | None = None, *, progress: bool | None = None) -> None:
        """Step until time t_end (s; default config.time.t_end), firing the schedules;
        the callbacks (snapshots, diagnostics) fire at t_end too, on schedule or not.

        progress: a tqdm bar on rank 0 (default: when stderr is a terminal).
        """
        t_end = self.config.time.t_end if t_end is None else float(t_end)
        rank0 = self.comm is None or self.comm.Get_rank() == 0
        if progress is None:
            progress = _is_terminal(sys.stderr)
        bar = None
        if progress and rank0:
            from tqdm import tqdm

            bar = tqdm(total=t_end, initial=self.time, unit="s", unit_scale=True,
                       desc="simulated", dynamic_ncols=True)
        if self.c_air or self.c_water:  # bad forcing fails here, before the first step
            f = self.floes
            self.wind.check(f.x[: f.n], f.y[: f.n], self.time, t_end)
            self.current.check(f.x[: f.n], f.y[: f.n], self.time, t_end)
        if self.thermo is not None:  # bad thermodynamic forcing fails here too
            self.thermo.check(self, t_end)
        air = self.welding.air if self.welding is not None else None
        if hasattr(air, "check"):  # and the weld's air temperature (weld.air_temperature)
            f = self.floes
            air.check(f.x[: f.n], f.y[: f.n], self.time, t_end)
        handlers = self._install_signals()
        try:
            self._fire()
            self._stop_before_first_step()
            t0 = wallclock.perf_counter()
            self._loop(t_end, bar, t0, self.iteration)
        finally:
            pdem_stop.restore(handlers)
        if bar is not None:
            bar.close()

    def _stop_before_first_step(self) -> None:
        """A stop signal received while the run was set up (pdem.stop; collective): a
        fresh run saves step 0 and stops, a restarted one stops with nothing new."""
        ck = self._ckpt
        if ck is None or not pdem_stop.agree(self.comm):
            return
        if ck["resumed_from"] is not None and not ck["written"]:
            pdem_stop.raise_if_pending(self.comm, "before the first step",
                                       path=ck["resumed_from"])
        path = self.write_checkpoint()
        pdem_stop.raise_if_pending(self.comm, "before the first step", path=path)

    def _install_signals(self) -> dict:
        """Catch SIGTERM and SIGINT during the run (pdem.stop) when checkpoints can be
        written; returns the handlers to put back after it."""
        ck = self._ckpt
        if not ck or not ck["signals"]:
            return {}
        return pdem_stop.install()

    def _next_due(self) -> float:
        """The next due time (s) of the time schedules (inf: none)."""
        due = [cb.next for cb in self._callbacks if cb.by_time]
        return min(due) if due else math.inf

    def _loop(self, t_end, bar, t0, steps0) -> None:
        land = self.config.time.land_on_schedule
        while self.time < t_end * (1 - 1e-12):
            landed = None
            if land:  # time.land_on_schedule: the step lands on the next record's time
                due = self._next_due()
                if self.time * (1 + 1e-12) < due < self.time + self.dt:
                    self._dt_base = self.dt
                    self.dt = due - self.time
                    landed = due
            if self.time + self.dt > t_end:
                self.dt = t_end - self.time
                landed = None
            before = self.time
            self.step()
            if landed is not None:  # exactly on the schedule, not a rounding off it
                self.time = landed
            self._fire()
            if self.time >= t_end * (1 - 1e-12):
                for cb in self._callbacks:  # the state at t_end is always recorded
                    cb.fire_at_end(self)
            if self._ckpt is not None:
                self._checkpoint_if_due()
            elif self._agreed[0]:  # a signal caught elsewhere (pdem.stop.install)
                pdem_stop.raise_if_pending(self.comm, "at a step boundary (no checkpoints "
                                           "in a run without an output file)")
            if bar is not None:
                bar.update(self.time - before)
                rate = (self.iteration - steps0) / max(wallclock.perf_counter() - t0, 1e-9)
                bar.set_postfix_str(f"{rate:.0f} steps/s, dt {self.dt:.3g} s", refresh=False)

    def diagnostics(self) -> dict[str, float | int]:
        """The current diagnostics record (see pdem.diagnostics). Collective on a
        decomposed run: every rank must call it (the sums and counts are reduced
        over the ranks), or the ranks' collectives stop matching and the run hangs."""
        return diagnostics.record(self)
