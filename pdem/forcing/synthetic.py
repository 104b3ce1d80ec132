"""Analytic synthetic fields: uniform, zero and linear shear (paper §3.3).

They serve as oracles in tests and as the source of the in-memory Datasets that
:func:`synthetic_dataset` builds, so that synthetic and file forcing go through the
same gridded code path (:class:`pdem.forcing.gridded.GriddedFlow`).
"""

import math
from dataclasses import dataclass

import numpy as np

from pdem.forcing.flow import Flow, _check, _finite, _fmt, _speed, unit_vector

__all__ = ["ShearFlow", "UniformFlow", "ZeroFlow", "synthetic_dataset"]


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




#: Half-width (m) of the synthetic grids: far beyond any basin.
FAR = 1e9


def synthetic_dataset(flow: Flow, name: str = "synthetic"):
    """An in-memory xarray Dataset, on a model-plane x/y grid (m), that bilinear
    interpolation turns back into `flow` exactly (up to rounding): a uniform flow on
    2 x 2 nodes; a shear on nodes at y0 - FAR, y0, y1, y1 + FAR (the clamp outside
    [y0, y1] is linear between equal nodes). Steady: no time axis."""
    import xarray as xr

    from pdem.forcing.grid import MODEL_PLANE

    if isinstance(flow, UniformFlow):
        ys = np.array([-FAR, FAR])
        u = np.full((2, 2), flow.u)
        v = np.full((2, 2), flow.v)
    elif isinstance(flow, ShearFlow):
        ys = np.array([flow.y0 - FAR, flow.y0, flow.y1, flow.y1 + FAR])
        c, s = flow._e
        p = np.array([-1.0, -1.0, 1.0, 1.0])[:, None] * np.ones((1, 2))
        u = p * (flow.speed * c)
        v = p * (flow.speed * s)
    else:
        raise TypeError(f"synthetic_dataset: no grid form of {type(flow).__name__}")
    xs = np.array([-FAR, FAR])
    attrs = {"units": "m s-1", "grid_mapping": "crs"}
    return xr.Dataset(
        {"u": (("y", "x"), u, dict(attrs, long_name=f"{name} x component")),
         "v": (("y", "x"), v, dict(attrs, long_name=f"{name} y component")),
         "crs": ((), 0, {MODEL_PLANE: 1, "comment": "the pdem model plane"})},
        coords={"x": ("x", xs, {"units": "m", "standard_name": "projection_x_coordinate"}),
                "y": ("y", ys, {"units": "m", "standard_name": "projection_y_coordinate"})},
        attrs={"title": f"<{flow.describe()}>"})
