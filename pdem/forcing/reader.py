"""Open gridded wind and current files (CF/netCDF) with xarray, lazily.

:func:`open_field` finds the two velocity components (CF standard_name first,
then common names, or the names the config gives), the time axis (CF-decoded
with cftime, any common name), a depth axis (reduced to one level) and the two
horizontal axes, checks units and consistency, and returns a
:class:`FieldFiles` that reads one time slice of one box at a time. Nothing is
read in full: a month of hourly ERA5 costs only its coordinates until a slice
is asked for.
"""

from __future__ import annotations

import glob
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

__all__ = ["COMPONENT_NAMES", "FieldFiles", "ForcingError", "open_field"]


class ForcingError(ValueError):
    """A bad forcing file or setting; ``path``, ``variable`` and ``value`` say which."""

    def __init__(self, message, *, path=None, variable=None, value=None):
        super().__init__(message)
        self.path, self.variable, self.value = path, variable, value


#: CF standard names, then common names, of the (eastward, northward) components.
COMPONENT_NAMES = {
    "wind": (("eastward_wind", "northward_wind"), ("x_wind", "y_wind"),
             [("u10", "v10"), ("uas", "vas"), ("u", "v"), ("U10", "V10"), ("uwnd", "vwnd")]),
    "current": (("eastward_sea_water_velocity", "northward_sea_water_velocity"),
                ("sea_water_x_velocity", "sea_water_y_velocity"),
                [("uo", "vo"), ("water_u", "water_v"), ("u", "v"), ("uoces", "voces"),
                 ("vozocrtx", "vomecrty"), ("ssu", "ssv")]),
}

#: Velocity units pdem reads, with their factor to m/s.
VELOCITY_UNITS = {
    "m s-1": 1.0, "m s**-1": 1.0, "m/s": 1.0, "m.s-1": 1.0, "m s^-1": 1.0, "ms-1": 1.0,
    "meter second-1": 1.0, "meters second-1": 1.0, "metre second-1": 1.0,
    "meters/second": 1.0, "meter/second": 1.0, "metres/second": 1.0, "m sec-1": 1.0,
    "cm s-1": 0.01, "cm/s": 0.01, "cm s**-1": 0.01, "knots": 1852.0 / 3600.0, "kt": 1852.0 / 3600.0,
}
TIME_NAMES = ("time", "valid_time", "Time", "t", "ocean_time", "time_counter", "date")
DEPTH_NAMES = ("depth", "lev", "level", "deptht", "depthu", "depthv", "z", "s_rho", "height")
LAT_NAMES = ("latitude", "lat", "nav_lat", "y_lat", "LATITUDE", "XLAT")
LON_NAMES = ("longitude", "lon", "nav_lon", "x_lon", "LONGITUDE", "XLONG")
X_NAMES = ("x", "xc", "X", "projection_x_coordinate", "easting")
Y_NAMES = ("y", "yc", "Y", "projection_y_coordinate", "northing")


def expand_paths(pattern: str) -> list[Path]:
    """The files a path or glob names, sorted; a ForcingError when there are none."""
    if not pattern:
        raise ForcingError("no forcing file given (set path in the [wind] or [current] "
                           "section)", path=pattern)
    hits = sorted(glob.glob(pattern)) if any(c in pattern for c in "*?[") else [pattern]
    paths = [Path(h) for h in hits]
    if not paths or not all(p.is_file() for p in paths):
        missing = next((str(p) for p in paths if not p.is_file()), pattern)
        raise ForcingError(f"{missing}: no such forcing file", path=missing)
    return paths


def _text(value):
    """An attribute's value if it is text, else None (attributes may be numbers or arrays)."""
    return value if isinstance(value, str) else None


def _find_variable(ds, path, kind, u_name, v_name):
    names = list(ds.data_vars)
    if u_name or v_name:
        for n in (u_name, v_name):
            if n not in ds.data_vars:
                raise ForcingError(f"{path}: variable {n!r} (set in the config) not found; the "
                                   f"file has {', '.join(names) or 'no variables'}",
                                   path=path, variable=n)
        return u_name, v_name, "east_north"
    std_en, std_xy, common = COMPONENT_NAMES[kind]
    by_std = {_text(ds[n].attrs.get("standard_name")): n for n in names}
    if std_en[0] in by_std and std_en[1] in by_std:
        return by_std[std_en[0]], by_std[std_en[1]], "east_north"
    if std_xy[0] in by_std and std_xy[1] in by_std:
        return by_std[std_xy[0]], by_std[std_xy[1]], "grid"
    for u, v in common:
        if u in ds.data_vars and v in ds.data_vars:
            return u, v, None
    raise ForcingError(
        f"{path}: no {kind} components found: looked for standard_name "
        f"{std_en[0]}/{std_en[1]} and for the names "
        f"{', '.join(a + '/' + b for a, b in common)}; the file has "
        f"{', '.join(names) or 'no variables'} (set {kind}.u_variable and v_variable)",
        path=path, variable=None)


def _dim_of(da, names, std=None, axis=None):
    for d in da.dims:
        if d in names:
            return d
        c = da.coords.get(d)
        if c is not None and ((std and _text(c.attrs.get("standard_name")) == std)
                              or (axis and _text(c.attrs.get("axis")) == axis)):
            return d
    return None


def _units_factor(da, path, name):
    units = str(da.attrs.get("units", "")).strip()
    if units not in VELOCITY_UNITS:
        raise ForcingError(f"{path}: variable {name!r} has units {units!r}, not a velocity "
                           f"pdem knows ({', '.join(sorted(VELOCITY_UNITS))})",
                           path=path, variable=name, value=units)
    return VELOCITY_UNITS[units]


def _seconds(raw, attrs, path, tname, start_date):
    """Seconds since start_date of the CF time values raw (cftime decoding)."""
    import cftime

    units = attrs.get("units")
    calendar = str(attrs.get("calendar", "standard"))
    if not isinstance(units, str) or "since" not in units:
        raise ForcingError(f"{path}: time axis {tname!r} has no CF units ('<unit> since "
                           f"<date>'), got {units!r}", path=path, variable=tname, value=units)
    try:
        dates = cftime.num2date(np.asarray(raw), units, calendar=calendar,
                                only_use_cftime_datetimes=True)
        s = datetime.fromisoformat(start_date.replace("Z", ""))  # as config.validate
        if s.tzinfo is not None:
            s = s.astimezone(UTC).replace(tzinfo=None)
        start = cftime.datetime(s.year, s.month, s.day, s.hour, s.minute, s.second,
                                s.microsecond, calendar=calendar)
        sec = cftime.date2num(dates, f"seconds since {start.isoformat()}", calendar=calendar)
    except (ValueError, TypeError, KeyError, OverflowError) as e:  # cftime raises all four
        raise ForcingError(f"{path}: cannot decode time axis {tname!r} (units {units!r}, "
                           f"calendar {calendar!r}, start {start_date!r}): {e}", path=path,
                           variable=tname, value=units) from e
    return np.asarray(sec, dtype=np.float64).reshape(-1), dates


@dataclass
class FieldFiles:
    """The components of one field across one or more files, read slice by slice.

    ``axis_a``/``axis_b``: the raw horizontal coordinates (longitude/latitude in
    degrees, or x/y in m) as stored; ``times``: seconds since the run's start of
    every time slice (None for a steady field); ``frame``: "east_north" or "grid"
    (the axes the components are given along); ``depth_index``: the level used.
    """

    paths: list[Path]
    u_name: str
    v_name: str
    kind: str
    dims: tuple[str, str]  # (row dim, column dim)
    axis_a: np.ndarray  # column coordinate
    axis_b: np.ndarray  # row coordinate
    geographic: bool
    frame: str | None
    factor: float
    times: np.ndarray | None
    slices: list[tuple[int, int]]  # per time slice: (file index, index in that file)
    time_dim: str | None
    depth_dim: str | None
    depth_index: int
    crs_attrs: dict = field(default_factory=dict)
    datasets: list = field(default_factory=list, repr=False)
    dates: list = field(default_factory=list, repr=False)

    @property
    def label(self) -> str:
        return str(self.paths[0]) if len(self.paths) == 1 else (
            f"{self.paths[0]} (+{len(self.paths) - 1} more)")

    def path_of(self, k: int) -> Path:
        return self.paths[self.slices[k][0]] if self.slices else self.paths[0]

    def read(self, k: int, rows: slice, cols) -> tuple[np.ndarray, np.ndarray]:
        """Components (m/s, float64, shape (rows, cols), NaN where missing) of time
        slice k over the given row slice and column index array (raw file order)."""
        fi, ti = self.slices[k] if self.slices else (0, None)
        ds = self.datasets[fi]
        out = []
        for name in (self.u_name, self.v_name):
            da = ds[name]
            sel = {}
            if self.time_dim is not None:
                sel[self.time_dim] = ti
            if self.depth_dim is not None:
                sel[self.depth_dim] = self.depth_index
            if sel:
                da = da.isel(sel)
            da = da.transpose(*self.dims)
            try:
                a = np.asarray(da.isel({self.dims[0]: rows, self.dims[1]: cols}).values,
                               dtype=np.float64)
            except (OSError, RuntimeError) as e:  # a damaged file (netCDF: HDF error)
                path = self.paths[fi]
                raise ForcingError(f"{path}: cannot read {name} (time slice {k}): {e}",
                                   path=str(path), variable=name) from e
            if self.factor != 1.0:
                a = a * self.factor
            out.append(a)
        return out[0], out[1]

    def close(self) -> None:
        for ds in self.datasets:
            ds.close()


def open_field(pattern, kind: str, *, start_date: str, u_name: str = "", v_name: str = "",
               depth: float = 0.0) -> FieldFiles:
    """Open the wind or current (kind) of the file(s) `pattern` (a path or glob), or of
    an in-memory xarray Dataset of the same layout (the synthetic fields).

    Times are seconds since start_date (ISO 8601). Files of a glob are concatenated
    along time; they must share the grid. Raises ForcingError naming the file and
    what is wrong: no file, no recognisable components, unknown units, u and v on
    different grids, no horizontal axes, non-monotonic or duplicated times.
    """
    import xarray as xr

    if isinstance(pattern, xr.Dataset):
        paths = [Path(pattern.attrs.get("title", "<in-memory dataset>"))]
    else:
        paths = expand_paths(str(pattern))
    datasets, times, slices, dates = [], [], [], []
    first = None
    for fi, path in enumerate(paths):
        if isinstance(pattern, xr.Dataset):
            ds = pattern
        else:
            try:
                ds = xr.open_dataset(path, decode_times=False, mask_and_scale=True, cache=False)
            except (OSError, ValueError) as e:
                raise ForcingError(f"{path}: cannot open as netCDF: {e}", path=str(path)) from e
        datasets.append(ds)
        un, vn, frame = _find_variable(ds, path, kind, u_name, v_name)
        u, v = ds[un], ds[vn]
        if u.dims != v.dims or u.shape != v.shape:
            raise ForcingError(f"{path}: {un} has dims {dict(u.sizes)} but {vn} has "
                               f"{dict(v.sizes)}: u and v must share one grid",
                               path=str(path), variable=vn)
        for d in u.dims:
            cu, cv = u.coords.get(d), v.coords.get(d)
            if cu is not None and cv is not None and not np.array_equal(cu.values, cv.values):
                raise ForcingError(f"{path}: {un} and {vn} have different {d!r} coordinates: "
                                   f"u and v must share one grid", path=str(path), variable=vn)
        for n, da in ((un, u), (vn, v)):
            if da.dtype.kind not in "iuf":
                raise ForcingError(f"{path}: variable {n!r} holds {da.dtype} values, not "
                                   f"numbers", path=str(path), variable=n)
        factor = _units_factor(u, path, un)
        if _units_factor(v, path, vn) != factor:
            raise ForcingError(f"{path}: {un} and {vn} have different units "
                               f"({u.attrs.get('units')!r}, {v.attrs.get('units')!r})",
                               path=str(path), variable=vn)
        tdim = _dim_of(u, TIME_NAMES, "time", "T")
        zdim = _dim_of(u, DEPTH_NAMES, "depth", "Z")
        lat = _dim_of(u, LAT_NAMES, "latitude", None)
        lon = _dim_of(u, LON_NAMES, "longitude", None)
        geographic = lat is not None and lon is not None
        if geographic:
            row, col = lat, lon
        else:
            row = _dim_of(u, Y_NAMES, "projection_y_coordinate", "Y")
            col = _dim_of(u, X_NAMES, "projection_x_coordinate", "X")
            if row is None or col is None:
                raise ForcingError(f"{path}: {un} has dims {u.dims}: found no latitude/"
                                   f"longitude nor projected x/y axes", path=str(path),
                                   variable=un)
        others = set(u.dims) - {row, col, tdim, zdim}
        if others:
            raise ForcingError(f"{path}: {un} has dims {u.dims}; pdem does not know what "
                               f"to do with {sorted(others)} (drop or select them first, "
                               f"e.g. with forcing/era5_to_pdem.py)", path=str(path),
                               variable=un)
        try:
            axis_a = np.asarray(ds[col].values, dtype=np.float64) if col in ds.coords else None
            axis_b = np.asarray(ds[row].values, dtype=np.float64) if row in ds.coords else None
        except (ValueError, TypeError) as e:  # text or dates as coordinates
            raise ForcingError(f"{path}: axes {row!r}/{col!r} are not numbers: {e}",
                               path=str(path), variable=un) from e
        if axis_a is None or axis_b is None:
            raise ForcingError(f"{path}: axes {row!r}/{col!r} have no coordinate values",
                               path=str(path), variable=un)
        if not geographic:
            scale = {"km": 1e3, "m": 1.0, "meter": 1.0, "metre": 1.0, "meters": 1.0,
                     "metres": 1.0}.get(str(ds[col].attrs.get("units", "m")))
            if scale is None:
                raise ForcingError(f"{path}: projected axis {col!r} has units "
                                   f"{ds[col].attrs.get('units')!r}, expected m or km",
                                   path=str(path), variable=col)
            axis_a, axis_b = axis_a * scale, axis_b * scale
        if frame is None:
            frame = "east_north" if geographic else "grid"
        crs_attrs = {}
        gm = _text(u.attrs.get("grid_mapping"))
        if gm and gm in ds.variables:
            crs_attrs = dict(ds[gm].attrs)
        depth_index = 0
        if zdim is not None:
            try:
                levels = np.abs(np.asarray(ds[zdim].values, dtype=np.float64)) \
                    if zdim in ds.coords else np.arange(u.sizes[zdim], dtype=np.float64)
            except (ValueError, TypeError) as e:
                raise ForcingError(f"{path}: depth axis {zdim!r} is not numbers: {e}",
                                   path=str(path), variable=zdim) from e
            depth_index = int(np.argmin(np.abs(levels - depth)))
        if tdim is not None and tdim in ds.variables:
            sec, dd = _seconds(ds[tdim].values, ds[tdim].attrs, path, tdim, start_date)
            times.append(sec)
            dates.extend(list(dd))
            slices.extend((fi, i) for i in range(len(sec)))
        elif tdim is not None:
            raise ForcingError(f"{path}: time axis {tdim!r} has no values", path=str(path),
                               variable=tdim)
        this = (un, vn, (row, col), axis_a, axis_b, geographic, frame, factor, tdim, zdim,
                depth_index, crs_attrs)
        if first is None:
            first = this
        else:
            same = (this[2] == first[2] and np.array_equal(this[3], first[3])
                    and np.array_equal(this[4], first[4]) and (tdim is None) == (first[8] is None))
            if not same:
                raise ForcingError(f"{path}: its grid differs from that of {paths[0]}: files of "
                                   f"one field must share the grid", path=str(path), variable=un)
    un, vn, dims, axis_a, axis_b, geographic, frame, factor, tdim, zdim, depth_index, crs = first
    t = None
    if tdim is not None:
        t = np.concatenate(times)
        step = np.diff(t)
        if np.any(step <= 0):
            k = int(np.flatnonzero(step <= 0)[0])
            what = "duplicated" if step[k] == 0 else "not increasing"
            raise ForcingError(
                f"{paths[slices[k + 1][0]]}: time is {what} at {dates[k + 1]} (after "
                f"{dates[k]}): times must increase strictly across the files",
                path=str(paths[slices[k + 1][0]]), variable=tdim, value=str(dates[k + 1]))
        if not np.all(np.isfinite(t)):
            raise ForcingError(f"{paths[0]}: non-finite time values", path=str(paths[0]),
                               variable=tdim)
    for name, ax in ((dims[1], axis_a), (dims[0], axis_b)):
        if ax.size < 2 or not np.all(np.isfinite(ax)):
            raise ForcingError(f"{paths[0]}: axis {name!r} needs at least 2 finite values",
                               path=str(paths[0]), variable=name)
    return FieldFiles(paths=paths, u_name=un, v_name=vn, kind=kind, dims=dims, axis_a=axis_a,
                      axis_b=axis_b, geographic=geographic, frame=frame, factor=factor,
                      times=t, slices=slices if t is not None else [], time_dim=tdim,
                      depth_dim=zdim, depth_index=depth_index, crs_attrs=crs, datasets=datasets,
                      dates=dates)

