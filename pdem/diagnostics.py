"""Global diagnostics of a simulation: energies, counts and force sums.

Every quantity is a sum over the floes or contacts a rank owns, reduced over
all ranks, so the record is the same on every rank. Kinetic energies use the
half-step velocities of the leapfrog integrator. Float sums are exact: each rank
keeps its terms as Shewchuk expansions (pdem.kernels.exactsum), the expansions of
all ranks are gathered and rounded once (math.fsum), so every sum is the
correctly rounded sum of its terms and has the same bits on any number of ranks.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from pdem.kernels.exactsum import new_partials, weighted_square, weighted_squares
from pdem.mechanics import ContactMechanics
from pdem.ridging import RidgingState, volume_sums
from pdem.units import RIDGE_UNITS, UNITS, WALL_FORCES

if TYPE_CHECKING:
    from pdem.bonds import BondMechanics, BondStats
    from pdem.land import Land
    from pdem.mechanics import ContactStats

__all__ = ["RIDGE_UNITS", "SUMS", "UNITS", "WALL_FORCES", "DiagnosticsState", "exact_sums",
           "failed_bonds", "lead_segments", "lead_statistics", "record", "sum_over_ranks"]


class DiagnosticsState(RidgingState, Protocol):
    """What the diagnostics read of a running simulation (pdem.simulation.Simulation is
    one; this module does not import it): model time, step and dt, the communicator,
    the last step's contact and bond statistics, the contact and bond mechanics (their
    exact partial sums), the land, and what ridging reads (RidgingState)."""

    time: float
    dt: float
    comm: Any  # an mpi4py communicator, None: one process
    bonds: BondMechanics | None
    land: Land | None
    contact_stats: ContactStats
    bond_stats: BondStats

    @property
    def n_unstable_steps(self) -> int: ...

    def reduce_sum(self, values: list[float]) -> list[float]: ...


#: The float sums of the record, in the row order of exact_sums.
SUMS = ("kinetic_energy_translational", "kinetic_energy_rotational", *ContactMechanics.SUMS,
        "bond_energy", "ice_volume", "ridged_overlap_volume", *WALL_FORCES)

_NO_MASK = np.zeros(0, dtype=np.int8)


def _kinetic_partials(floes, p, cnt) -> None:
    """Rows 0 and 1 += the translational and rotational kinetic energy (J)."""
    f = floes
    weighted_squares(f.n, f.mass, f.u, f.v, _NO_MASK, p, cnt, 0)
    weighted_square(f.n, f.inertia, f.omega, _NO_MASK, p, cnt, 1)


def sum_over_ranks(p: np.ndarray, cnt: np.ndarray, comm=None) -> list[float]:
    """The correctly rounded totals of the expansions (p, cnt) of every rank of comm
    (None or one rank: this rank's): the same bits for any split of the terms."""
    rows = [p[q, : cnt[q]].copy() for q in range(len(cnt))]
    if comm is not None and comm.Get_size() > 1:
        every = comm.allgather(rows)
        rows = [np.concatenate([r[q] for r in every]) for q in range(len(cnt))]
    return [math.fsum(r) if np.isfinite(r).all() else float(np.sum(r)) for r in rows]


def exact_sums(sim: DiagnosticsState) -> dict[str, float]:
    """The float sums of the record (SUMS: J, J, N, N, N, W, m, J, m3, m3, N...) over
    every rank."""
    p, cnt = new_partials(len(SUMS))
    _kinetic_partials(sim.owned_floes, p, cnt)
    sim.mechanics.partials(p, cnt, 2)
    if sim.bonds is not None:
        sim.bonds.partials(p, cnt, SUMS.index("bond_energy"))
    volume_sums(sim, p, cnt, SUMS.index("ice_volume"))
    sim.mechanics.wall_partials(p, cnt, SUMS.index(WALL_FORCES[0]))
    return dict(zip(SUMS, sum_over_ranks(p, cnt, sim.comm), strict=True))


def failed_bonds(sim: DiagnosticsState) -> tuple[np.ndarray, np.ndarray]:
    """Ids and failure times (s) of every bond failed so far, over all ranks, sorted
    by id (each failure is recorded once, by the rank that owned floe A)."""
    b = sim.bonds
    if b is None:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    ids = np.asarray(b.failed_ids, dtype=np.int64)
    times = np.asarray(b.failed_times, dtype=np.float64)
    if sim.comm is not None and sim.comm.Get_size() > 1:
        ids = np.concatenate(sim.comm.allgather(ids))
        times = np.concatenate(sim.comm.allgather(times))
    order = np.argsort(ids, kind="stable")
    return ids[order], times[order]


def lead_statistics(network, failed_ids: np.ndarray) -> tuple[int, float]:
    """Number of leads and their total length (m): a lead is a connected chain of
    failed bonds, joined where they share a face end (a Voronoi vertex)."""
    if len(failed_ids) == 0:
        return 0, 0.0
    from pdem.kernels.bonds import count_components

    v0 = np.ascontiguousarray(network.vertex_0[failed_ids])
    v1 = np.ascontiguousarray(network.vertex_1[failed_ids])
    parent = np.zeros(len(network.vertex_xy) + 1, dtype=np.int64)
    n = count_components(v0, v1, len(v0), parent)
    return int(n), float(network.length[failed_ids].sum())


def lead_segments(network, failed_ids: np.ndarray) -> int:
    """Number of lead segments: the leads split at their junctions, i.e. maximal
    chains of failed bonds whose inner vertices join exactly two failed bonds (a
    junction of three or more, or a free end, ends a segment). This is how
    linear-kinematic-feature detection counts leads (docs/model.md §9)."""
    if len(failed_ids) == 0:
        return 0
    from pdem.kernels.bonds import count_segments

    v0 = np.ascontiguousarray(network.vertex_0[failed_ids])
    v1 = np.ascontiguousarray(network.vertex_1[failed_ids])
    nv = len(network.vertex_xy) + 1
    degree = np.zeros(nv, dtype=np.int64)
    first = np.zeros(nv, dtype=np.int64)
    parent = np.zeros(len(v0), dtype=np.int64)
    return int(count_segments(v0, v1, len(v0), degree, first, parent))


def record(sim: DiagnosticsState) -> dict[str, float | int]:
    """The diagnostics of the current state, reduced over the simulation's ranks."""
    st = sim.contact_stats
    bs = sim.bond_stats
    sums = exact_sums(sim)
    land = getattr(sim, "land", None) is not None
    counts = [st.n_contacts, st.n_wall_contacts, st.n_ridges, st.n_yielding, bs.n_bonds]
    if land:
        counts.append(st.n_land_contacts)
    counts = sim.reduce_sum(counts)
    ratio = bs.max_stress_ratio
    if sim.comm is not None and sim.comm.Get_size() > 1:
        from mpi4py import MPI

        ratio = sim.comm.allreduce(ratio, op=MPI.MAX)
    ids, _ = failed_bonds(sim)
    n_leads, lead_length = (lead_statistics(sim.bonds.network, ids) if sim.bonds is not None
                            else (0, 0.0))
    n_segments = lead_segments(sim.bonds.network, ids) if sim.bonds is not None else 0
    rec = {
        "time": sim.time,
        "step": sim.iteration,
        "dt": sim.dt,
        "kinetic_energy": sums["kinetic_energy_translational"]
        + sums["kinetic_energy_rotational"],
        "kinetic_energy_translational": sums["kinetic_energy_translational"],
        "kinetic_energy_rotational": sums["kinetic_energy_rotational"],
        "n_contacts": int(counts[0]),
        "n_wall_contacts": int(counts[1]),
        "n_ridges": int(counts[2]),
        "n_yielding": int(counts[3]),
        "normal_force": sums["normal_force"],
        "viscoelastic_force": sums["viscoelastic_force"],
        "ridging_force": sums["ridging_force"],
        "contact_power": sums["contact_power"],
        "ridge_length": sums["ridge_length"],
        "n_bonds": int(counts[4]),
        "n_broken_bonds": len(ids),
        "n_leads": n_leads,
        "lead_length": lead_length,
        "n_lead_segments": n_segments,
        "bond_energy": sums["bond_energy"],
        "bond_stress_ratio": ratio,
        # steps so far whose fixed time.dt exceeded the stability bound (only with
        # time.allow_unstable_dt; otherwise such a step stops the run)
        "n_unstable_steps": sim.n_unstable_steps,
        # Σ h A of the floes, and the ridged volume still held as overlap (counted in
        # both floes): with contact.ridged_ice = thickness the second is 0 and the
        # first the floes' mass over rho_i at every step (pdem.ridging)
        "ice_volume": sums["ice_volume"],
        "ridged_overlap_volume": sums["ridged_overlap_volume"],
        **{k: sums[k] for k in WALL_FORCES},
    }
    if land:  # only in a run with land: the records of other runs keep their names
        rec["n_land_contacts"] = int(counts[5])
    thermo = getattr(sim, "thermo", None)
    if thermo is not None:  # thermo.enabled: the ice volume budget (pdem.thermo)
        rec.update(thermo.record(sim))
    return rec
