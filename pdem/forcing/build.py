"""Build the wind or current of a run from its config section."""

from __future__ import annotations

from pdem.forcing.flow import Flow, RampedFlow, _finite
from pdem.forcing.grid import Grid
from pdem.forcing.gridded import GriddedFlow
from pdem.forcing.reader import open_field
from pdem.forcing.synthetic import ShearFlow, UniformFlow, ZeroFlow, synthetic_dataset

__all__ = ["flow_from_config", "gridded"]


def gridded(flow: Flow, name: str = "synthetic") -> GriddedFlow:
    """The analytic `flow` as a gridded field on an in-memory Dataset (the file path)."""
    ds = synthetic_dataset(flow, name)
    field = open_field(ds, "wind", start_date="2000-01-01T00:00:00")
    return GriddedFlow(field, Grid.from_field(field, crs="auto", origin_lonlat=(0.0, 90.0)),
                       name=name, analytic=flow)


def flow_from_config(section, domain_size, geo=None, name: str = "wind") -> Flow:
    """The field of a ``[wind]`` or ``[current]`` section (a :class:`pdem.config.Flow`).

    ``uniform``: ``speed`` toward ``direction_deg``; ``shear``: the linear shear of
    :class:`ShearFlow` from ``y0 = 0`` (bottom edge) to ``y1 = Ly`` (top edge) of the
    basin ``[0, Lx] x [0, Ly]`` with ``(Lx, Ly) = domain_size``. Both become in-memory
    Datasets read by :class:`GriddedFlow`, as files are (a calm field is a
    :class:`ZeroFlow`). ``file``: the netCDF file(s) ``path``, placed on the Earth and
    in time by ``geo`` (a :class:`pdem.config.Geo`; name: "wind" or "current").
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
        analytic = UniformFlow.from_speed(speed, direction)
        if analytic.max_speed() == 0.0:
            return ZeroFlow()
        flow = gridded(analytic, name)
    elif kind == "shear":
        flow = gridded(ShearFlow(speed, 0.0, ly, direction), name)
    elif kind == "file":
        if geo is None:
            from pdem.config import Geo

            geo = Geo()
        kind_name = "current" if name == "current" else "wind"
        field = open_field(section.path, kind_name, start_date=geo.start_date,
                           u_name=section.u_variable, v_name=section.v_variable,
                           depth=section.depth)
        grid = Grid.from_field(field, crs=geo.crs, origin_lonlat=tuple(geo.origin_lonlat),
                               grid_crs=section.grid_crs)
        flow = GriddedFlow(field, grid, missing=section.missing, name=name)
    else:
        raise ValueError(f"flow_from_config: unknown flow kind {kind!r}; known: uniform, "
                         f"shear, file")
    return RampedFlow(flow, ramp) if ramp > 0.0 else flow
