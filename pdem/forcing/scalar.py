"""A gridded scalar field (a sea-ice thickness) read from a CF/netCDF file and
sampled once at points of the model plane.

The file is read as pdem.forcing.reader reads wind and current: the axes
(latitude/longitude, or projected x/y with a CF grid_mapping or ``grid_crs``),
a CF time axis (the field at geo.start_date, linear in time between the slices
that bracket it) and the units; pdem.forcing.grid.Grid places the basin on the
grid (geo.crs, geo.origin_lonlat), and the values are bilinear in the grid
coordinates (pdem.kernels.interp). Errors name the file, the variable and the
point: a point outside the grid, a missing (NaN) value in its stencil, a value
that is not positive.
"""

from __future__ import annotations

import numpy as np

from pdem.forcing.grid import Grid
from pdem.forcing.reader import (
    LAT_NAMES,
    LON_NAMES,
    TIME_NAMES,
    X_NAMES,
    Y_NAMES,
    FieldFiles,
    ForcingError,
    _dim_of,
    _seconds,
    _text,
    expand_paths,
)
from pdem.kernels.interp import OK, OUTSIDE_GRID, bilinear_in_time, locate_box

__all__ = ["THICKNESS_NAMES", "open_scalar", "sample_scalar"]

#: CF standard name, then common names, of a sea-ice thickness variable.
THICKNESS_STANDARD_NAME = "sea_ice_thickness"
THICKNESS_NAMES = ("sithick", "sit", "hi", "hice", "ice_thickness", "thickness", "SIT")

#: Length units pdem reads, with their factor to m.
LENGTH_UNITS = {"m": 1.0, "meter": 1.0, "meters": 1.0, "metre": 1.0, "metres": 1.0,
                "cm": 0.01, "mm": 0.001}

_AXIS_UNITS = {"km": 1e3, "m": 1.0, "meter": 1.0, "metre": 1.0, "meters": 1.0, "metres": 1.0}


def _find(ds, path, variable: str, spec=None) -> str:
    what, standard, common, key = spec or ("thickness", THICKNESS_STANDARD_NAME,
                                           THICKNESS_NAMES, "ice.thickness_variable")
    names = list(ds.data_vars)
    if variable:
        if variable not in ds.data_vars:
            raise ForcingError(f"{path}: variable {variable!r} ({key}) not "
                               f"found; the file has {', '.join(names) or 'no variables'}",
                               path=str(path), variable=variable)
        return variable
    for n in names:
        if _text(ds[n].attrs.get("standard_name")) == standard:
            return n
    for n in common:
        if n in ds.data_vars:
            return n
    raise ForcingError(f"{path}: no {what} variable found: looked for standard_name "
                       f"{standard} and the names {', '.join(common)}; "
                       f"the file has {', '.join(names) or 'no variables'} (set "
                       f"{key})", path=str(path), variable=None)


def open_scalar(path, variable: str = "", *, start_date: str, quantity=None) -> FieldFiles:
    """The thickness variable of one netCDF file (found by name or standard_name
    sea_ice_thickness when ``variable`` is empty), as a FieldFiles whose two
    components are that variable (in m). Raises ForcingError naming the file.
    quantity: another scalar (pdem.forcing.thermal.QUANTITIES): (what, standard_name,
    common names, variable key, file key, units -> factor, units in words)."""
    import xarray as xr

    what, standard, common, key, file_key, units_table, unit_words = quantity or (
        "thickness", THICKNESS_STANDARD_NAME, THICKNESS_NAMES, "ice.thickness_variable",
        "ice.thickness_file", LENGTH_UNITS, "a length")
    try:
        paths = expand_paths(str(path))
    except ForcingError as e:
        raise ForcingError(f"{e.path}: no such {what} file ({file_key})",
                           path=e.path) from None
    if len(paths) != 1:
        raise ForcingError(f"{path}: names {len(paths)} files; a {what} field is one file",
                           path=str(path))
    p = paths[0]
    try:
        ds = xr.open_dataset(p, decode_times=False, mask_and_scale=True, cache=False)
    except (OSError, ValueError) as e:
        raise ForcingError(f"{p}: cannot open as netCDF: {e}", path=str(p)) from e
    name = _find(ds, p, variable, (what, standard, common, key))
    da = ds[name]
    if da.dtype.kind not in "iuf":
        raise ForcingError(f"{p}: variable {name!r} holds {da.dtype} values, not numbers",
                           path=str(p), variable=name)
    units = str(da.attrs.get("units", "")).strip()
    if units not in units_table:
        raise ForcingError(f"{p}: variable {name!r} has units {units!r}, not {unit_words} "
                           f"pdem knows ({', '.join(units_table)})", path=str(p),
                           variable=name, value=units)
    tdim = _dim_of(da, TIME_NAMES, "time", "T")
    lat = _dim_of(da, LAT_NAMES, "latitude", None)
    lon = _dim_of(da, LON_NAMES, "longitude", None)
    geographic = lat is not None and lon is not None
    if geographic:
        row, col = lat, lon
    else:
        row = _dim_of(da, Y_NAMES, "projection_y_coordinate", "Y")
        col = _dim_of(da, X_NAMES, "projection_x_coordinate", "X")
        if row is None or col is None:
            raise ForcingError(f"{p}: {name} has dims {da.dims}: found no latitude/longitude "
                               f"nor projected x/y axes", path=str(p), variable=name)
    others = set(da.dims) - {row, col, tdim}
    if others:
        raise ForcingError(f"{p}: {name} has dims {da.dims}; pdem does not know what to do "
                           f"with {sorted(others)} (select one level or category first)",
                           path=str(p), variable=name)
    try:
        axis_a = np.asarray(ds[col].values, dtype=np.float64)
        axis_b = np.asarray(ds[row].values, dtype=np.float64)
    except (KeyError, ValueError, TypeError) as e:
        raise ForcingError(f"{p}: axes {row!r}/{col!r} have no numeric coordinate values",
                           path=str(p), variable=name) from e
    if not geographic:
        scale = _AXIS_UNITS.get(str(ds[col].attrs.get("units", "m")))
        if scale is None:
            raise ForcingError(f"{p}: projected axis {col!r} has units "
                               f"{ds[col].attrs.get('units')!r}, expected m or km",
                               path=str(p), variable=col)
        axis_a, axis_b = axis_a * scale, axis_b * scale
    for n, ax in ((col, axis_a), (row, axis_b)):
        if ax.ndim != 1 or ax.size < 2 or not np.all(np.isfinite(ax)):
            raise ForcingError(f"{p}: axis {n!r} needs at least 2 finite values", path=str(p),
                               variable=n)
    crs_attrs = {}
    gm = _text(da.attrs.get("grid_mapping"))
    if gm and gm in ds.variables:
        crs_attrs = dict(ds[gm].attrs)
    times, slices, dates = None, [], []
    if tdim is not None:
        if tdim not in ds.variables:
            raise ForcingError(f"{p}: time axis {tdim!r} has no values", path=str(p),
                               variable=tdim)
        times, dd = _seconds(ds[tdim].values, ds[tdim].attrs, p, tdim, start_date)
        if times.size > 1 and not np.all(np.diff(times) > 0):
            raise ForcingError(f"{p}: time axis {tdim!r} is not increasing", path=str(p),
                               variable=tdim)
        slices = [(0, k) for k in range(times.size)]
        dates = list(dd)
    return FieldFiles(paths=[p], u_name=name, v_name=name, kind=what, dims=(row, col),
                      axis_a=axis_a, axis_b=axis_b, geographic=geographic, frame="grid",
                      factor=units_table[units], times=times, slices=slices, time_dim=tdim,
                      depth_dim=None, depth_index=0, crs_attrs=crs_attrs, datasets=[ds],
                      dates=dates)


def sample_scalar(path, variable: str, x, y, *, crs: str = "auto",
                  origin_lonlat: tuple[float, float] = (0.0, 80.0),
                  start_date: str = "2000-01-01T00:00:00", grid_crs: str = "") -> np.ndarray:
    """The thickness (m) of the file's field at the model-plane points (x, y) (m):
    bilinear in the grid's coordinates, at t = 0 (start_date; linear in time
    between the bracketing slices). ``crs``, ``origin_lonlat``: geo.crs and
    geo.origin_lonlat. Raises ForcingError naming the file and the variable when a
    point lies outside the grid or its time range, has a missing value in its
    stencil, or gets a value that is not positive."""
    ff = open_scalar(path, variable, start_date=start_date)
    try:
        return _sample(ff, x, y, crs, tuple(origin_lonlat), grid_crs)
    finally:
        ff.close()


def _sample(ff: FieldFiles, x, y, crs, origin, grid_crs) -> np.ndarray:
    label, name = ff.label, ff.u_name
    if not ff.geographic and not ff.crs_attrs and not grid_crs:
        raise ForcingError(f"{label}: {name} is on a projected grid without a CRS (no CF "
                           f"grid_mapping variable): add one to the file", path=label,
                           variable=name)
    grid = Grid.from_field(ff, crs=crs, origin_lonlat=origin, grid_crs=grid_crs)
    x = np.ascontiguousarray(x, dtype=np.float64).ravel()
    y = np.ascontiguousarray(y, dtype=np.float64).ravel()
    n = x.size
    if n == 0:
        return np.zeros(0)
    a, b = np.empty(n), np.empty(n)
    grid.to_grid(x, y, a, b)
    k0, k1, wt = 0, 0, 0.0
    if ff.times is not None:
        t = ff.times
        if not (t[0] <= 0.0 <= t[-1]):
            raise ForcingError(f"{label}: {name} covers {ff.dates[0]} .. {ff.dates[-1]}, not "
                               f"geo.start_date (t = 0)", path=label, variable=name)
        if t.size > 1:
            k0 = min(max(int(np.searchsorted(t, 0.0, side="right")) - 1, 0), t.size - 2)
            wt = (0.0 - t[k0]) / (t[k0 + 1] - t[k0])
            k1 = k0 + 1 if wt > 0.0 else k0
    i0, _, jk, _ = locate_box(grid.axis_a, grid.axis_b, a, b, n)
    if i0 < 0:
        raise ForcingError(f"{label}: the {name} field does not cover the floes: a floe at "
                           f"{_where(grid, x, y, a, b, jk)} lies outside the grid "
                           f"({ff.dims[1]} {grid.axis_a[0]:.6g} .. {grid.axis_a[-1]:.6g}, "
                           f"{ff.dims[0]} {grid.axis_b[0]:.6g} .. {grid.axis_b[-1]:.6g}; check "
                           f"geo.origin_lonlat, geo.crs and domain.size)", path=label,
                           variable=name)
    f0 = _slice(ff, grid, k0)
    f1 = f0 if k1 == k0 else _slice(ff, grid, k1)
    out, scratch = np.empty(n), np.empty(n)
    ia, ib = grid.inverse_spacing
    code = bilinear_in_time(grid.axis_a, grid.axis_b, ia, ib, 0, 0, f0, f0, f1, f1, wt, a, b,
                            n, out, scratch)
    if code == OUTSIDE_GRID:  # not expected: locate_box found every point inside
        raise ForcingError(f"{label}: the {name} field does not cover the floes", path=label,
                           variable=name)
    if code != OK:
        raise ForcingError(f"{label}: missing value (NaN) of {name} under a floe at "
                           f"{_where(grid, x, y, a, b, code)}: the field does not cover the "
                           f"floes there (land, or no data)", path=label, variable=name)
    bad = np.flatnonzero(~(out > 0.0))
    if bad.size:
        k = int(bad[0])
        raise ForcingError(f"{label}: {name} = {out[k]:.6g} m under a floe at "
                           f"{_where(grid, x, y, a, b, k)}: a thickness must be positive",
                           path=label, variable=name, value=float(out[k]))
    return out


def _slice(ff: FieldFiles, grid: Grid, k: int) -> np.ndarray:
    """Time slice k of the whole field (m), rows and columns in the grid's ascending
    order; non-finite values as NaN."""
    v, _ = ff.read(k, slice(None), slice(None))
    v = np.ascontiguousarray(v[np.ix_(grid.index_b, grid.index_a)])
    v[~np.isfinite(v)] = np.nan
    return v


def _where(grid: Grid, x, y, a, b, k: int) -> str:
    unit = "deg" if grid.geographic else "m"
    names = ("lon", "lat") if grid.geographic else ("x", "y")
    return (f"model (x, y) = ({x[k]:.6g}, {y[k]:.6g}) m, grid {names[0]} = {a[k]:.6g} {unit}, "
            f"{names[1]} = {b[k]:.6g} {unit}")
