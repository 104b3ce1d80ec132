"""The experiments that ship with pdem: one module each, run by ``pdem run`` and drivers/.

Every module has ``main(argv: list[str] | None = None, *, name: str | None = None) ->
int``: the experiment's command line (its options, output files, figures, printed
summary and exit status). ``drivers/<module>.py`` is a thin script that calls it;
``pdem run <preset>`` calls the module that runs that preset (:data:`PRESET_RUNS`),
``pdem run <module>`` the module itself, ``pdem run FILE.toml`` the module of the
file's ``preset`` key (pdem.runs.case for a file without one). ``name`` is the
program name in messages and the default output ``output/<name>.h5`` (default: the
script's stem, as for the drivers).
"""

from __future__ import annotations

from importlib import import_module
from types import ModuleType

__all__ = ["EXPERIMENTS", "PRESET_RUNS", "experiment", "targets"]

#: Each preset of pdem.config.PRESETS: (the module that runs it, the arguments that
#: select it in that module's command line).
PRESET_RUNS: dict[str, tuple[str, tuple[str, ...]]] = {
    "collision": ("collision", ()),
    "ridging": ("uniaxial", ()),
    "shear": ("shear", ()),
    "reanalysis": ("reanalysis", ()),
    "reanalysis_soft": ("reanalysis", ("--preset", "reanalysis_soft")),
    "fram_strait": ("fram_strait", ()),
    "channel": ("channel", ()),
    "fram_winter": ("fram_winter", ()),
}

#: The experiment modules and what each runs (the first line of their docstrings is
#: the same in longer words).
EXPERIMENTS: dict[str, str] = {
    "collision": "paper §3.1: two floes collide head-on (Figs 5-7)",
    "collision_elastic": "§3.1 under each reading of contact.elastic",
    "uniaxial": "paper §3.2: a packed field ridges under a uniform wind (Figs 9-10)",
    "shear": "paper §3.3, the main job: leads and ridges in a frozen cover (Figs 12-14)",
    "bond_stress": "the strength the bonds of the §3.3 cover would need",
    "reanalysis": "floes in Fram Strait under gridded ERA5-/CMEMS-like forcing",
    "fram_strait": "floes between the real coasts of NE Greenland and Svalbard",
    "channel": "Subzero.jl's tutorial channel: periodic, two islands, a shear current",
    "fram_winter": "winter Fram Strait with breakable floes and refreezing (issue 19)",
    "field_demo": "build a Voronoi floe field and look at it",
    "case": "any configuration file: run it, write its output",
}


def targets() -> list[str]:
    """What ``pdem run`` takes by name: the presets, then the modules that are not
    preset names (``case`` needs a file, so it is not among them)."""
    mods = [m for m in EXPERIMENTS if m not in PRESET_RUNS and m != "case"]
    return [*PRESET_RUNS, *mods]


def experiment(target: str) -> tuple[ModuleType, tuple[str, ...]]:
    """The module that runs `target` (a preset or a module name) and the arguments that
    select it; KeyError for an unknown target."""
    if target in PRESET_RUNS:
        module, argv = PRESET_RUNS[target]
    elif target in EXPERIMENTS:
        module, argv = target, ()
    else:
        raise KeyError(target)
    return import_module(f"pdem.runs.{module}"), argv
