"""The velocity-field interface (wind or ocean current) and field wrappers.

The simulation holds one :class:`Flow` for the wind and one for the ocean current and,
every step, asks each for the fluid velocity at the floe centroids::

    wind.sample(floes.x, floes.y, t, u_air, v_air)   # writes into u_air, v_air

Positions in m (model plane), time in s since the run's start, velocities in m/s,
preallocated output arrays. Conventions: ``docs/forcing.md``.
"""

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from numbers import Real

import numpy as np

__all__ = ["Flow", "RampedFlow", "unit_vector"]


def _finite(value, name: str) -> float:
    """``value`` as a float, or a ValueError naming ``name`` if it is not a finite number."""
    if isinstance(value, bool) or not isinstance(value, Real | np.floating | np.integer):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return x


def _speed(value, name: str = "speed") -> float:
    x = _finite(value, name)
    if x < 0:
        raise ValueError(f"{name} must be >= 0 (reverse the direction instead), got {value!r}")
    return x


def unit_vector(direction_deg: float) -> tuple[float, float]:
    """(cos, sin) of a direction in degrees counter-clockwise from +x.

    Exact (0, ±1, no rounding residue such as 6e-17) at multiples of 90 degrees, so a
    field blowing along an axis has exactly zero velocity across it.
    """
    d = _finite(direction_deg, "direction_deg") % 360.0
    exact = {0.0: (1.0, 0.0), 90.0: (0.0, 1.0), 180.0: (-1.0, 0.0), 270.0: (0.0, -1.0)}
    if d in exact:
        return exact[d]
    r = math.radians(d)
    return math.cos(r), math.sin(r)


def _fmt(x: float) -> str:
    return f"{x:.6g}"


class Flow(ABC):
    """A fluid velocity field (wind or ocean current) over the model plane.

    Implementations must not allocate arrays of the size of ``x`` in :meth:`sample`;
    the time loop calls it every step.
    """

    @abstractmethod
    def sample(self, x: np.ndarray, y: np.ndarray, t: float,
               u_out: np.ndarray, v_out: np.ndarray) -> None:
        """Write the velocity (m/s) at points ``(x, y)`` (m) and time ``t`` (s).

        ``u_out`` and ``v_out`` are preallocated float arrays of the shape of ``x`` and
        are overwritten in place; nothing is returned. They may alias ``x`` or ``y``
        (the inputs are then overwritten too) but not each other.
        """

    @abstractmethod
    def max_speed(self) -> float:
        """An upper bound of the speed |(u, v)| over the basin and the run, m/s."""

    @abstractmethod
    def describe(self) -> str:
        """One line describing the field, for logs."""

    def check(self, x: np.ndarray, y: np.ndarray, t_start: float, t_end: float) -> None:
        """Raise a clear error now if the field cannot serve points (x, y) (m) over
        [t_start, t_end] (s); called once before the first step. Default: nothing."""
        return None

    # A convenience for tests, plots and drivers; not for the time loop (it allocates).
    def evaluate(self, x, y, t: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """New arrays (u, v) of the velocity at ``(x, y)``, time ``t``."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        x, y = np.broadcast_arrays(x, y)
        u, v = np.empty(x.shape), np.empty(x.shape)
        self.sample(x, y, float(t), u, v)
        return u, v

    def __str__(self) -> str:
        return self.describe()


def _check(x, y, u_out, v_out) -> None:
    """Cheap consistency checks of the arguments of ``sample`` (no allocation)."""
    shape = np.shape(x)
    for name, a in (("y", y), ("u_out", u_out), ("v_out", v_out)):
        if np.shape(a) != shape:
            raise ValueError(f"sample: {name} has shape {np.shape(a)}, x has shape {shape}")
    for name, a in (("u_out", u_out), ("v_out", v_out)):
        if not isinstance(a, np.ndarray) or a.dtype.kind != "f":
            raise ValueError(f"sample: {name} must be a float numpy array, "
                             f"got {type(a).__name__} of {getattr(a, 'dtype', '?')}")
    if u_out is v_out:
        raise ValueError("sample: u_out and v_out must be different arrays")

@dataclass(frozen=True)
class RampedFlow(Flow):
    """``flow`` switched on linearly over ``ramp_time`` (s): the velocity is
    ``min(1, t / ramp_time)`` times that of ``flow`` (zero at t = 0)."""

    flow: Flow
    ramp_time: float

    def __post_init__(self):
        object.__setattr__(self, "ramp_time", _finite(self.ramp_time, "ramp_time"))
        if not self.ramp_time > 0.0:
            raise ValueError(f"RampedFlow needs ramp_time > 0 s, got {self.ramp_time!r}")

    def check(self, x, y, t_start: float, t_end: float) -> None:
        self.flow.check(x, y, t_start, t_end)

    def factor(self, t: float) -> float:
        """The ramp factor at time t (s), between 0 and 1."""
        return min(1.0, max(0.0, t / self.ramp_time))

    def sample(self, x, y, t, u_out, v_out) -> None:
        self.flow.sample(x, y, t, u_out, v_out)
        a = self.factor(t)
        if a < 1.0:
            np.multiply(u_out, a, out=u_out)
            np.multiply(v_out, a, out=v_out)

    def max_speed(self) -> float:
        return self.flow.max_speed()

    def describe(self) -> str:
        return f"{self.flow.describe()}, ramped up linearly over {_fmt(self.ramp_time)} s"


