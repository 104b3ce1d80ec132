"""Global diagnostics of a simulation: energies, counts and force sums.

Every quantity is a sum over the floes or contacts a rank owns, reduced over
all ranks, so the record is the same on every rank. Kinetic energies use the
half-step velocities of the leapfrog integrator.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from pdem.simulation import Simulation

#: Units of the diagnostics record (CF-style strings).
UNITS = {
    "time": "s",
    "step": "1",
    "dt": "s",
    "kinetic_energy": "J",
    "kinetic_energy_translational": "J",
    "kinetic_energy_rotational": "J",
    "n_contacts": "1",
    "n_wall_contacts": "1",
    "n_ridges": "1",
    "n_yielding": "1",
    "normal_force": "N",
    "viscoelastic_force": "N",
    "ridging_force": "N",
    "contact_power": "W",
}


def kinetic_energy(floes) -> tuple[float, float]:
    """Translational and rotational kinetic energy (J) of the floes."""
    f = floes
    trans = 0.5 * float(np.dot(f.mass, f.u * f.u + f.v * f.v))
    rot = 0.5 * float(np.dot(f.inertia, f.omega * f.omega))
    return trans, rot


def record(sim: Simulation) -> dict[str, float | int]:
    """The diagnostics of the current state, reduced over the simulation's ranks."""
    trans, rot = kinetic_energy(sim.owned_floes)
    st = sim.contact_stats
    sums = [trans, rot, st.normal_force, st.viscoelastic_force, st.ridging_force,
            st.contact_power]
    counts = [st.n_contacts, st.n_wall_contacts, st.n_ridges, st.n_yielding]
    sums = sim.reduce_sum(sums)
    counts = sim.reduce_sum(counts)
    return {
        "time": sim.time,
        "step": sim.iteration,
        "dt": sim.dt,
        "kinetic_energy": sums[0] + sums[1],
        "kinetic_energy_translational": sums[0],
        "kinetic_energy_rotational": sums[1],
        "n_contacts": int(counts[0]),
        "n_wall_contacts": int(counts[1]),
        "n_ridges": int(counts[2]),
        "n_yielding": int(counts[3]),
        "normal_force": sums[2],
        "viscoelastic_force": sums[3],
        "ridging_force": sums[4],
        "contact_power": sums[5],
    }
