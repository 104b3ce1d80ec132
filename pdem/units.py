"""Units of the diagnostics record and of the per-snapshot ridge table (CF strings).

A leaf of the import graph: pdem.diagnostics (which makes the records) and pdem.output
(which labels them in the file) both read these tables, and neither imports the other.
"""

from __future__ import annotations

from pdem.walls import SIDES

__all__ = ["RIDGE_UNITS", "UNITS", "WALL_FORCES"]

#: Units of the diagnostics record (CF-style strings), pdem.diagnostics.record.
UNITS = {
    "time": "s",
    "step": "1",
    "dt": "s",
    "kinetic_energy": "J",
    "kinetic_energy_translational": "J",
    "kinetic_energy_rotational": "J",
    "n_contacts": "1",
    "n_wall_contacts": "1",
    "n_land_contacts": "1",
    "n_ridges": "1",
    "n_yielding": "1",
    "normal_force": "N",
    "viscoelastic_force": "N",
    "ridging_force": "N",
    "contact_power": "W",
    "ridge_length": "m",
    "n_bonds": "1",
    "n_broken_bonds": "1",
    "n_leads": "1",
    "lead_length": "m",
    "n_lead_segments": "1",
    "bond_energy": "J",
    "bond_stress_ratio": "1",
    "n_unstable_steps": "1",
    "ice_volume": "m3",
    "ridged_overlap_volume": "m3",
    # thermo.enabled: the ice volume budget (pdem.thermo.Thermodynamics.record)
    "thermo_time": "s",
    "thermo_growth": "m3",
    "thermo_melt": "m3",
    "thermo_lateral_melt": "m3",
    "thermo_removed": "m3",
    "thermo_removed_area": "m2",
    "thermo_n_removed": "1",
}

#: The force the floes exert on the wall of each side (N, x and y; 0 where there is
#: no wall), pdem.mechanics.ContactMechanics.wall_partials.
WALL_FORCES = tuple(f"wall_force_{c}_{side}" for side in SIDES for c in ("x", "y"))
UNITS.update(dict.fromkeys(WALL_FORCES, "N"))

#: Units of the per-snapshot ridge table (pdem.mechanics.ContactMechanics.ridges).
RIDGE_UNITS = {"gid_a": "1", "gid_b": "1", "x": "m", "y": "m", "nx": "1", "ny": "1",
               "length": "m", "width": "m"}
