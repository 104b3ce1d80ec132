"""Where a configuration's relative data paths are found: forcing and land files.

The presets name their sample files relative to the repository
(``forcing/era5_wind_fram.nc``, ``land/fram_strait_gshhs_i.geojson``); the package
carries them as package data under ``pdem/data/`` (pdem/data/README.md), so a preset
runs from any directory, in a checkout or from an installed pdem. A relative path
is looked up in this order (:func:`search_path`):

1. the working directory;
2. each folder of the environment variable ``PDEM_DATA`` (``:``-separated);
3. the repository root, when pdem runs from a checkout (``pyproject.toml`` beside
   the package);
4. the package data, ``pdem/data/``.

Absolute paths and globs (``*?[``, several forcing files) are taken as they are.
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

from pdem.config import Config, ConfigError

__all__ = ["DATA_DIR", "REPO_ROOT", "find", "preset_files", "resolve", "search_path"]

#: The package data: the presets' forcing samples and land files.
DATA_DIR = Path(__file__).resolve().parent / "data"
#: The folder above the package: the repository root in a checkout.
REPO_ROOT = Path(__file__).resolve().parents[1]


def _is_checkout(root: Path) -> bool:
    return (root / "pyproject.toml").is_file() and (root / "pdem" / "__init__.py").is_file()


def search_path(root: Path | None = REPO_ROOT) -> list[Path]:
    """The folders a relative data path is looked up in, in order (see the module
    docstring); root: the repository root to try (None: none)."""
    folders = [Path.cwd()]
    folders += [Path(p) for p in os.environ.get("PDEM_DATA", "").split(os.pathsep) if p]
    if root is not None and (root != REPO_ROOT or _is_checkout(root)):
        folders.append(Path(root))
    folders.append(DATA_DIR)
    return folders


def _plain(path: str) -> bool:
    return bool(path) and not Path(path).is_absolute() and not any(c in path for c in "*?[")


def find(path: str, root: Path | None = REPO_ROOT) -> Path | None:
    """The file a relative data path names (the first folder of search_path that holds
    it; the path itself when it exists from the working directory), else None."""
    if not _plain(path):
        return Path(path) if path and Path(path).exists() else None
    if Path(path).exists():
        return Path(path)
    for folder in search_path(root)[1:]:
        if (folder / path).exists():
            return folder / path
    return None


#: The thermo section's gridded files (air temperature, ocean heat flux).
THERMO_FILES = ("air_temperature_file", "ocean_heat_flux_file")


def preset_files() -> set[str]:
    """The relative data paths the presets of pdem.config name (the package data)."""
    from pdem import config

    files = set()
    for name in config.PRESETS:
        c = config.preset(name)
        files |= {f.path for f in (c.wind, c.current) if f.kind == "file" and f.path}
        files |= {c.land.path} if c.land.path else set()
        files |= {getattr(c.thermo, k) for k in THERMO_FILES if getattr(c.thermo, k)}
    return files


def _missing(key: str, path: str, root) -> ConfigError:
    where = ", ".join(str(f) for f in search_path(root))
    if path in preset_files():
        fix = (f"pdem's copy of this preset file is missing (looked in {where}): reinstall "
               f"pdem (pip install . puts the presets' files into pdem/data/), set PDEM_DATA "
               f"to a folder that holds {path}, or pass another file with --set {key}=PATH")
        if path.startswith("forcing/"):
            fix += "; in a pdem checkout, python forcing/make_samples.py writes the samples"
    else:
        fix = (f"no such file (looked in {where}): give an existing file, or set PDEM_DATA "
               f"to the folder that holds {path}")
    return ConfigError(f"{key} = {path!r}: {fix}", key=key, value=path, source=key)


def _located(key: str, path: str, root, strict: bool) -> str | None:
    """The file (find) that a relative data path names when it does not exist from the
    working directory; None to leave the path as it is (absolute, a glob, empty,
    present here, or found nowhere and not strict: then ConfigError naming key)."""
    if not _plain(path) or Path(path).exists():
        return None
    found = find(path, root)
    if found is None and strict:
        raise _missing(key, path, root)
    return None if found is None else str(found)


def resolve(cfg: Config, root: Path | None = REPO_ROOT, *, strict: bool = False) -> Config:
    """cfg with each relative forcing path (wind/current of kind "file", no glob, and
    the thermo files) and land.path that does not exist from the working directory
    replaced by the file :func:`find` gives. strict: a relative path found nowhere
    raises ConfigError (naming the key, the folders searched and what to do); else it
    is left as is."""
    changes = {}
    for sec in ("wind", "current"):
        flow = getattr(cfg, sec)
        if flow.kind == "file":
            found = _located(f"{sec}.path", flow.path, root, strict)
            if found is not None:
                changes[sec] = replace(flow, path=found)
    thermo = {}
    for key in THERMO_FILES:
        found = _located(f"thermo.{key}", getattr(cfg.thermo, key), root, strict)
        if found is not None:
            thermo[key] = found
    if thermo:
        changes["thermo"] = replace(cfg.thermo, **thermo)
    found = _located("land.path", cfg.land.path, root, strict)
    if found is not None:
        changes["land"] = replace(cfg.land, path=found)
    return replace(cfg, **changes) if changes else cfg
