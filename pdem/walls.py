"""Boundaries: half-plane walls that use the floes' contact model.

A wall is the region (r - p)·n >= 0 beyond a line through p with unit normal
n pointing out of the basin; a floe that crosses the line overlaps the wall
and is pushed back by the same normal, ridging and friction forces as a floe.
A wall has infinite mass. It may move at a constant velocity (u, v) (m/s): its
line is then p(t) = p(0) + (u, v) t, the overlap's rate of change and the
friction see the wall's velocity, and the diagnostics record the force the floes
exert on each wall (docs/model.md §4, "Moving walls").
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

SIDES = ("left", "right", "bottom", "top")


@dataclass(frozen=True)
class Walls:
    """Half-plane walls: names, points p (m, at time t after ``at_time``), outward
    unit normals n and velocities (u, v) (m/s; zero: fixed)."""

    names: tuple[str, ...]
    px: np.ndarray
    py: np.ndarray
    nx: np.ndarray
    ny: np.ndarray
    u: np.ndarray = field(default=None)  # type: ignore[assignment]
    v: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        for name in ("u", "v"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.zeros(len(self.names)))
        # whether any wall moves: the velocities are fixed when the walls are made
        object.__setattr__(self, "_moving",
                           bool(np.any(self.u != 0.0) or np.any(self.v != 0.0)))
        # the lines at t = 0, from which at_time moves them
        object.__setattr__(self, "px0", self.px.copy())
        object.__setattr__(self, "py0", self.py.copy())

    @property
    def n(self) -> int:
        return len(self.names)

    @property
    def moving(self) -> bool:
        """Whether any wall moves (its velocity, fixed when the walls were made, is
        not zero)."""
        return self._moving

    def at_time(self, t: float) -> None:
        """Put every wall's line where it is at time t (s): p(t) = p(0) + (u, v) t.
        Fixed walls keep their points exactly."""
        if self.moving:
            np.add(self.px0, self.u * t, out=self.px)
            np.add(self.py0, self.v * t, out=self.py)

    def slot(self) -> np.ndarray:
        """Index in SIDES of each wall (int64), for the per-side wall forces."""
        return np.array([SIDES.index(s) for s in self.names], dtype=np.int64)


def box(bounds: tuple[float, float, float, float], sides: Sequence[str] = SIDES,
        velocities: Mapping[str, tuple[float, float]] | None = None) -> Walls:
    """Walls on the given sides of the rectangle (xmin, ymin, xmax, ymax) (m);
    velocities: (u, v) in m/s per side name (missing: fixed)."""
    xmin, ymin, xmax, ymax = (float(b) for b in bounds)
    if not (xmax > xmin and ymax > ymin):
        raise ValueError(f"walls.box: empty rectangle {bounds!r}")
    geometry = {
        "left": (xmin, ymin, -1.0, 0.0),
        "right": (xmax, ymin, 1.0, 0.0),
        "bottom": (xmin, ymin, 0.0, -1.0),
        "top": (xmin, ymax, 0.0, 1.0),
    }
    unknown = [s for s in sides if s not in geometry]
    velocities = dict(velocities or {})
    unknown += [s for s in velocities if s not in geometry]
    if unknown:
        raise ValueError(f"walls.box: unknown side(s) {unknown}; choose from {SIDES}")
    names = tuple(s for s in SIDES if s in sides)
    rows = [geometry[s] for s in names]
    arr = np.array(rows, dtype=np.float64).reshape(-1, 4)
    vel = np.array([velocities.get(s, (0.0, 0.0)) for s in names],
                   dtype=np.float64).reshape(-1, 2)
    return Walls(names, *(np.ascontiguousarray(c) for c in arr.T),
                 u=np.ascontiguousarray(vel[:, 0]), v=np.ascontiguousarray(vel[:, 1]))


def none() -> Walls:
    """No walls."""
    return box((0.0, 0.0, 1.0, 1.0), sides=())
