"""pdem: a polyhedral discrete element model of polar sea ice.

The model follows Li, Wang, Wang & Ji (2024); see README.md and docs/.
"""

__version__ = "0.1.0"

from pdem.output import open_bonds, open_diagnostics, open_output, open_table, table_at
from pdem.simulation import IterationInterval, Simulation, TimeInterval

__all__ = [
    "IterationInterval",
    "Simulation",
    "TimeInterval",
    "__version__",
    "open_bonds",
    "open_diagnostics",
    "open_output",
    "open_table",
    "table_at",
]
