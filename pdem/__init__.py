"""pdem: a polyhedral discrete element model of polar sea ice.

The model follows Li, Wang, Wang & Ji (2024); see README.md and docs/.

The names below are loaded on first use (PEP 562), so that ``import pdem.stop``
(what a driver does first, to catch a stop signal from the start) imports nothing
heavy.
"""

from importlib import import_module

__version__ = "0.1.0"

_LAZY = {
    "IterationInterval": "pdem.simulation",
    "Simulation": "pdem.simulation",
    "TimeInterval": "pdem.simulation",
    "open_bonds": "pdem.output",
    "open_diagnostics": "pdem.output",
    "open_output": "pdem.output",
    "open_table": "pdem.output",
    "table_at": "pdem.output",
}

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


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'pdem' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
