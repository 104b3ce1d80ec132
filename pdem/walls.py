"""Fixed boundaries: half-plane walls that use the floes' contact model.

A wall is the region (r - p)·n >= 0 beyond a line through p with unit normal
n pointing out of the basin; a floe that crosses the line overlaps the wall
and is pushed back by the same normal, ridging and friction forces as a floe
(the wall has infinite mass and does not move).
"""

from dataclasses import dataclass

import numpy as np

SIDES = ("left", "right", "bottom", "top")


@dataclass(frozen=True)
class Walls:
    """Half-plane walls: names, points p (m) and outward unit normals n."""

    names: tuple[str, ...]
    px: np.ndarray
    py: np.ndarray
    nx: np.ndarray
    ny: np.ndarray

    @property
    def n(self) -> int:
        return len(self.names)


def box(bounds: tuple[float, float, float, float], sides=SIDES) -> Walls:
    """Walls on the given sides of the rectangle (xmin, ymin, xmax, ymax) (m)."""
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
    if unknown:
        raise ValueError(f"walls.box: unknown side(s) {unknown}; choose from {SIDES}")
    rows = [geometry[s] for s in SIDES if s in sides]
    arr = np.array(rows, dtype=np.float64).reshape(-1, 4)
    return Walls(tuple(s for s in SIDES if s in sides), *(np.ascontiguousarray(c) for c in arr.T))


def none() -> Walls:
    """No walls."""
    return box((0.0, 0.0, 1.0, 1.0), sides=())
