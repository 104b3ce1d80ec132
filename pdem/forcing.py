"""Air and water velocity fields sampled at floe positions.

The simulation holds one :class:`Flow` for the wind and one for the ocean current and,
every step, asks each for the fluid velocity at the floe centroids::

    wind.sample(floes.x, floes.y, t, u_air, v_air)   # writes into u_air, v_air

The interface is deliberately small and array-based (positions in m, time in s,
velocities in m/s, preallocated output arrays) so that a gridded reader (reanalysis
fields on xarray grids, interpolated by a Numba kernel) can implement it later without
the time loop changing. The synthetic fields here are steady and analytic:

* :class:`UniformFlow` — the same velocity everywhere;
* :class:`ZeroFlow` — no flow;
* :class:`ShearFlow` — a velocity along a fixed direction whose magnitude varies
  linearly in y from ``-speed`` at ``y0`` to ``+speed`` at ``y1`` (the paper's §3.3),
  clamped to ``±speed`` outside ``[y0, y1]``.

:func:`flow_from_config` builds one from a ``[wind]`` or ``[current]`` section of the
configuration. Conventions and formulas: ``docs/forcing.md``.
"""

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from numbers import Real

import numpy as np

__all__ = ["Flow", "ShearFlow", "UniformFlow", "ZeroFlow", "flow_from_config", "unit_vector"]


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
class UniformFlow(Flow):
    """The same velocity ``(u, v)`` (m/s) everywhere and at all times."""

    u: float
    v: float

    def __post_init__(self):
        object.__setattr__(self, "u", _finite(self.u, "u"))
        object.__setattr__(self, "v", _finite(self.v, "v"))

    @classmethod
    def from_speed(cls, speed: float, direction_deg: float = 0.0) -> "UniformFlow":
        """Speed ``speed`` >= 0 (m/s) toward ``direction_deg`` (counter-clockwise from +x).

        0 deg is toward +x, 90 toward +y, 270 toward -y.
        """
        s = _speed(speed)
        c, sn = unit_vector(direction_deg)
        return UniformFlow(s * c, s * sn)

    def sample(self, x, y, t, u_out, v_out) -> None:
        _check(x, y, u_out, v_out)
        u_out.fill(self.u)
        v_out.fill(self.v)

    def max_speed(self) -> float:
        return math.hypot(self.u, self.v)

    def describe(self) -> str:
        s = self.max_speed()
        if s == 0.0:
            return "uniform flow: none (0 m/s)"
        d = math.degrees(math.atan2(self.v, self.u)) % 360.0
        return (f"uniform flow: {_fmt(s)} m/s toward {_fmt(d)} deg "
                f"(u = {_fmt(self.u)} m/s, v = {_fmt(self.v)} m/s)")


class ZeroFlow(UniformFlow):
    """No flow: zero velocity everywhere."""

    def __init__(self):
        super().__init__(0.0, 0.0)

    def __repr__(self) -> str:
        return "ZeroFlow()"


@dataclass(frozen=True)
class ShearFlow(Flow):
    """A linear shear in y along the direction ``direction_deg``.

    With ``e = (cos d, sin d)`` the unit vector of the direction and
    ``s(y) = speed * clip((2 y - y0 - y1) / (y1 - y0), -1, 1)``, the velocity is
    ``s(y) e``: ``-speed e`` at ``y = y0`` (and below), zero on the centre line,
    ``+speed e`` at ``y = y1`` (and above). The field does not depend on x or t.
    """

    speed: float
    y0: float
    y1: float
    direction_deg: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "speed", _speed(self.speed))
        object.__setattr__(self, "y0", _finite(self.y0, "y0"))
        object.__setattr__(self, "y1", _finite(self.y1, "y1"))
        object.__setattr__(self, "direction_deg", _finite(self.direction_deg, "direction_deg"))
        if not self.y1 > self.y0:
            raise ValueError(f"ShearFlow needs y1 > y0, got y0 = {self.y0!r}, y1 = {self.y1!r}")
        c, s = unit_vector(self.direction_deg)
        object.__setattr__(self, "_e", (c, s))
        object.__setattr__(self, "_yc", 0.5 * (self.y0 + self.y1))
        object.__setattr__(self, "_k", 2.0 / (self.y1 - self.y0))

    def sample(self, x, y, t, u_out, v_out) -> None:
        _check(x, y, u_out, v_out)
        c, s = self._e
        # the normalised profile in u_out, then v_out from it, then u_out scaled in place:
        # reads y once, allocates nothing
        np.subtract(y, self._yc, out=u_out)
        np.multiply(u_out, self._k, out=u_out)
        np.clip(u_out, -1.0, 1.0, out=u_out)
        np.multiply(u_out, self.speed * s, out=v_out)
        np.multiply(u_out, self.speed * c, out=u_out)

    def max_speed(self) -> float:
        return self.speed

    def describe(self) -> str:
        return (f"shear flow: toward {_fmt(self.direction_deg % 360.0)} deg, "
                f"-{_fmt(self.speed)} m/s at y = {_fmt(self.y0)} m to "
                f"+{_fmt(self.speed)} m/s at y = {_fmt(self.y1)} m, linear in y, "
                f"constant beyond")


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


def flow_from_config(section, domain_size) -> Flow:
    """The field of a ``[wind]`` or ``[current]`` section (a :class:`pdem.config.Flow`).

    ``uniform``: ``speed`` toward ``direction_deg`` (a :class:`ZeroFlow` when the speed
    is 0). ``shear``: :class:`ShearFlow` from ``y0 = 0`` (bottom edge) to ``y1 = Ly``
    (top edge) of the basin ``[0, Lx] x [0, Ly]`` with ``(Lx, Ly) = domain_size``.
    With ``ramp_time > 0`` the field is a :class:`RampedFlow` (switched on linearly).
    """
    try:
        kind, speed, direction = section.kind, section.speed, section.direction_deg
    except AttributeError as e:
        raise ValueError(f"flow_from_config: expected a config.Flow section, got "
                         f"{section!r}") from e
    try:
        lx, ly = domain_size
    except (TypeError, ValueError) as e:
        raise ValueError(f"flow_from_config: domain_size must be (Lx, Ly), got "
                         f"{domain_size!r}") from e
    lx, ly = _finite(lx, "Lx"), _finite(ly, "Ly")
    if lx <= 0 or ly <= 0:
        raise ValueError(f"flow_from_config: domain_size must be positive, got {domain_size!r}")
    ramp = float(getattr(section, "ramp_time", 0.0) or 0.0)
    if kind == "uniform":
        flow = UniformFlow.from_speed(speed, direction)
        if flow.max_speed() == 0.0:
            return ZeroFlow()
        return RampedFlow(flow, ramp) if ramp > 0.0 else flow
    if kind == "shear":
        flow = ShearFlow(speed, 0.0, ly, direction)
        return RampedFlow(flow, ramp) if ramp > 0.0 else flow
    raise ValueError(f"flow_from_config: unknown flow kind {kind!r}; known: uniform, shear")
