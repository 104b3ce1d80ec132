"""The per-floe arrays of pdem.floes.FloeSet, declared once.

Each entry says what the array is (name, dtype, units, long_name, CF standard_name)
and where it goes; the lists of pdem.floes (the FloeSet's arrays and their dtypes),
pdem.output (the /floe and /snapshot datasets), pdem.checkpoint (what a checkpoint
saves) and pdem.parallel.exchange (the halo's columns) are derived from this table,
in its order. By ``kind``:

- ``id`` (gid): the global id. No dataset: it is the index of the ``floe`` dimension
  of every file.
- ``state`` (x, y, theta, u, v, omega): advanced by every step. A /snapshot series of
  the output and of a checkpoint; the only arrays the halo sends at a step where a
  neighbour's ghosts are the same floes as at the last (exchange.STATE).
- ``static`` (h, area, mass, inertia, floe_id): fixed when the floes are built. A
  /floe dataset (named ``file_name``) written once per output file and per
  checkpoint (which holds the current values: ridged ice into thickness changes h,
  area and inertia, pdem.ridging).
- ``derived`` (radius, shift_x, shift_y): follow from the polygon and its ridging
  history. Not in /floe; a checkpoint stores each as /floe_<name>/value, so that a
  restart has their bits.

Every array travels whole when a floe migrates or first becomes a ghost
(exchange.pack_floes, in table order). ``ridged``: the /snapshot series written when
``contact.ridged_ice = "thickness"`` changes the array during the run (with
``units`` and ``long_name``). The polygons (offsets, body_verts: CSR in the body
frame) and the density (one number) are FloeSet's too, but not per-floe arrays of
this table.

(``FloeArray``, not FloeField: pdem.geometry.FloeField is a field of polygons.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["DERIVED", "FLOE_ARRAYS", "INT64", "KINDS", "PER_FLOE", "RIDGED", "STATE",
           "STATIC", "FloeArray", "by_name", "ridged_series"]

#: The kinds of per-floe array (module docstring).
KINDS = ("id", "state", "static", "derived")


@dataclass(frozen=True)
class FloeArray:
    """One per-floe array of FloeSet: its name there, numpy dtype, CF units, long_name
    and standard_name ("" where CF has none), kind (KINDS), the name of its dataset in
    the files (file_name, "" = name), the /snapshot series with ridged ice into
    thickness (ridged, "" = none), the long_name of its checkpoint dataset when it
    differs (checkpoint_long_name, "" = long_name), and the value a FloeSet built
    without it gets (default; None = required; then absent from older checkpoints
    too)."""

    name: str
    dtype: type
    units: str
    long_name: str
    kind: str
    standard_name: str = ""
    file_name: str = ""
    ridged: str = ""
    checkpoint_long_name: str = ""
    default: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"FloeArray {self.name}: kind {self.kind!r} is not one of {KINDS}")
        if self.dtype not in (np.float64, np.int64):
            raise ValueError(f"FloeArray {self.name}: dtype {self.dtype!r} is not float64 or "
                             f"int64 (the halo sends every array as float64)")

    @property
    def stored(self) -> str:
        """The dataset name in the files (file_name, else name)."""
        return self.file_name or self.name

    @property
    def saved_long_name(self) -> str:
        """The long_name of the checkpoint's dataset."""
        return self.checkpoint_long_name or self.long_name


F8, I8 = np.float64, np.int64

#: Every per-floe array of FloeSet, in FloeSet's order (the halo's wire order).
FLOE_ARRAYS: tuple[FloeArray, ...] = (
    FloeArray("gid", I8, "1", "global floe id", "id"),
    FloeArray("x", F8, "m", "centroid x", "state", "projection_x_coordinate"),
    FloeArray("y", F8, "m", "centroid y", "state", "projection_y_coordinate"),
    FloeArray("theta", F8, "rad", "heading, counter-clockwise", "state"),
    FloeArray("u", F8, "m s-1", "velocity x", "state", "sea_ice_x_velocity"),
    FloeArray("v", F8, "m s-1", "velocity y", "state", "sea_ice_y_velocity"),
    FloeArray("omega", F8, "rad s-1", "angular velocity, counter-clockwise", "state"),
    FloeArray("h", F8, "m", "floe thickness", "static", "sea_ice_thickness",
              file_name="thickness", ridged="ice_thickness"),
    FloeArray("area", F8, "m2", "floe area", "static", ridged="ice_area"),
    FloeArray("mass", F8, "kg", "floe mass", "static"),
    FloeArray("inertia", F8, "kg m2", "moment of inertia about the centroid", "static"),
    FloeArray("radius", F8, "m", "bounding radius", "derived"),
    FloeArray("floe_id", I8, "1", "parent floe id", "static"),
    FloeArray("shift_x", F8, "m", "centroid x in the build-time body frame (place "
              "/floe/vertex_xy at x + R(theta)(vertex - shift))", "derived", ridged="shift_x",
              checkpoint_long_name="centroid in the build-time body frame", default=0.0),
    FloeArray("shift_y", F8, "m", "centroid y in the build-time body frame", "derived",
              ridged="shift_y", checkpoint_long_name="centroid in the build-time body frame",
              default=0.0),
)

#: FloeSet's per-floe array names, in order.
PER_FLOE = tuple(a.name for a in FLOE_ARRAYS)
#: The int64 arrays (the others are float64).
INT64 = tuple(a.name for a in FLOE_ARRAYS if a.dtype is np.int64)
#: The arrays a step changes (/snapshot; the halo's per-step columns).
STATE = tuple(a.name for a in FLOE_ARRAYS if a.kind == "state")
#: The /floe datasets, in the order they are written.
STATIC = tuple(a for a in FLOE_ARRAYS if a.kind == "static")
#: The arrays only a checkpoint stores (as /floe_<name>/value).
DERIVED = tuple(a for a in FLOE_ARRAYS if a.kind == "derived")
#: The arrays written as /snapshot series with ridged ice into thickness.
RIDGED = tuple(a for a in FLOE_ARRAYS if a.ridged)


def by_name(name: str) -> FloeArray:
    """The entry of FloeSet array ``name`` (KeyError naming the known ones)."""
    for a in FLOE_ARRAYS:
        if a.name == name:
            return a
    raise KeyError(f"no per-floe array {name!r}; FloeSet has {', '.join(PER_FLOE)}")


def ridged_series(floes: Any) -> dict[str, tuple[Any, str, str]]:
    """The extra /snapshot series of a run with ridged ice into thickness:
    name -> (the floes' values, units, long_name), for pdem.output's write_snapshot."""
    return {a.ridged: (getattr(floes, a.name), a.units, a.long_name) for a in RIDGED}
