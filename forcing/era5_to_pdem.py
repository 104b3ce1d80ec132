"""Convert ERA5 10 m wind downloads (netCDF) into one compact file pdem reads.

    python forcing/era5_to_pdem.py IN.nc [IN2.nc ...] -o OUT.nc \\
        [--bbox LON_MIN LON_MAX LAT_MIN LAT_MAX] [--start ISO] [--end ISO]

Reads one or many ERA5 single-level netCDF files (``reanalysis-era5-single-levels``),
in either CDS layout:

* old CDS (until 2024): dims ``(time, latitude, longitude)``, ``u10``/``v10`` packed
  as int16 with ``scale_factor``/``add_offset``; files mixing ERA5 and ERA5T have an
  extra ``expver`` dimension, merged here (first non-missing value along it);
* new CDS (2024-): dims ``(valid_time, latitude, longitude)``, float32, with
  ``number`` and ``expver`` coordinates (dropped; a ``number`` dimension of size 1 is
  squeezed).

It keeps ``u10`` and ``v10``, cuts the longitude/latitude box and the time range,
merges the files along time (sorted; a time present in several files is taken from
the first file given), and writes a CF-1.8 netCDF-4 file: dims ``(time, latitude,
longitude)``, latitude ascending, longitude ascending and continuous (starting at
LON_MIN wrapped to [-180, 180), so a box across Greenwich comes out as e.g.
-20 .. 20 whatever the input convention), ``u10``/``v10`` float32 zlib-compressed,
one chunk per time step, time as ``hours since 1900-01-01 00:00:00``.

The box runs eastward from LON_MIN to LON_MAX (any convention: ``340 20`` and
``-20 20`` are the same box; ``170 -170`` crosses the date line) and is inclusive
at all four edges. ``--start``/``--end`` are inclusive ISO 8601 times (UTC); a date
alone is its 00:00. Nothing is downloaded: see forcing/README.md for the cdsapi
request. Data are read and written a block of time steps at a time, so a month of
hourly Arctic wind needs little memory.
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

TIME_NAMES = ("valid_time", "time")
LAT_NAMES = ("latitude", "lat")
LON_NAMES = ("longitude", "lon")
COMPONENTS = {
    "u10": {"long_name": "10 metre U wind component", "standard_name": "eastward_wind"},
    "v10": {"long_name": "10 metre V wind component", "standard_name": "northward_wind"},
}
TIME_UNITS = "hours since 1900-01-01 00:00:00"
TIME_REF = np.datetime64("1900-01-01T00:00:00", "ns")
EPS = 1e-6  # degrees, tolerance at the box edges
BLOCK = 48  # time steps read and written at once


class ConversionError(Exception):
    """Something wrong with an input file or an argument; the message says what."""


# --------------------------------------------------------------------------- input
@dataclass
class Source:
    """One input file, normalised: names of its axes and the selected indices."""

    path: Path
    ds: object  # xarray.Dataset
    time_dim: str
    lat_dim: str
    lon_dim: str
    expver_dim: str | None
    squeeze: dict  # dims of size 1 to drop, e.g. {"number": 0}
    times: np.ndarray  # datetime64[ns], all times of the file
    lat: np.ndarray
    lon: np.ndarray
    lat_idx: np.ndarray | None = None  # selected rows, in output order
    lon_idx: np.ndarray | None = None  # selected columns, in output order


def _sniff(path: Path) -> None:
    if not path.is_file():
        raise ConversionError(f"{path}: no such file")
    with path.open("rb") as f:
        magic = f.read(8)
    if magic.startswith(b"PK\x03\x04"):
        raise ConversionError(f"{path}: is a zip archive (the new CDS zips several netCDF "
                              f"files together); unzip it and pass the .nc files, or request "
                              f"download_format 'unarchived'")
    if magic.startswith(b"GRIB"):
        raise ConversionError(f"{path}: is GRIB, not netCDF; request data_format 'netcdf'")
    if not (magic.startswith(b"CDF\x01") or magic.startswith(b"CDF\x02")
            or magic.startswith(b"CDF\x05") or magic.startswith(b"\x89HDF")):
        raise ConversionError(f"{path}: is not a netCDF file (starts with {magic[:4]!r})")


def _pick(names, candidates):
    return next((n for n in candidates if n in names), None)


def open_source(path: Path) -> Source:
    """Open one ERA5 file lazily and work out its layout (old or new CDS)."""
    import xarray as xr

    _sniff(path)
    try:
        ds = xr.open_dataset(path, mask_and_scale=True, decode_times=True, cache=False)
    except (OSError, ValueError, RuntimeError) as e:
        raise ConversionError(f"{path}: cannot open as netCDF: {e}") from e
    found = ", ".join(map(str, ds.data_vars)) or "no data variables"
    for name in COMPONENTS:
        if name not in ds.data_vars:
            raise ConversionError(f"{path}: no variable {name!r} "
                                  f"({COMPONENTS[name]['long_name']}); the file has {found}. "
                                  f"Request 10m_u_component_of_wind and "
                                  f"10m_v_component_of_wind")
    u, v = ds["u10"], ds["v10"]
    if u.dims != v.dims or u.shape != v.shape:
        raise ConversionError(f"{path}: u10 has dims {dict(u.sizes)} but v10 has "
                              f"{dict(v.sizes)}; they must share one grid")
    lat_dim, lon_dim = _pick(u.dims, LAT_NAMES), _pick(u.dims, LON_NAMES)
    if lat_dim is None or lon_dim is None:
        raise ConversionError(f"{path}: u10 has dims {u.dims}; expected latitude and "
                              f"longitude dimensions (a regular lat/lon grid)")
    time_dim = _pick(u.dims, TIME_NAMES)
    if time_dim is None:  # a single time stored as a scalar coordinate
        scalar = _pick(ds.coords, TIME_NAMES)
        if scalar is None or ds[scalar].ndim != 0:
            raise ConversionError(f"{path}: u10 has dims {u.dims}; found no time axis "
                                  f"(valid_time or time)")
        ds = ds.expand_dims(scalar)
        time_dim = scalar
    expver_dim = "expver" if "expver" in ds["u10"].dims else None
    squeeze = {}
    for d in ds["u10"].dims:
        if d in (time_dim, lat_dim, lon_dim, expver_dim):
            continue
        if ds.sizes[d] == 1:
            squeeze[d] = 0
        else:
            what = ("ensemble members; select one, the reanalysis has a single member"
                    if d == "number" else "pdem needs the single-level 10 m wind")
            raise ConversionError(f"{path}: u10 has a dimension {d!r} of size "
                                  f"{ds.sizes[d]}: {what}")
    times = ds[time_dim].values
    if not np.issubdtype(times.dtype, np.datetime64):
        raise ConversionError(f"{path}: time axis {time_dim!r} did not decode to dates "
                              f"(units {ds[time_dim].attrs.get('units')!r}, calendar "
                              f"{ds[time_dim].attrs.get('calendar')!r}); ERA5 uses the "
                              f"proleptic Gregorian calendar")
    lat = np.asarray(ds[lat_dim].values, dtype=np.float64)
    lon = np.asarray(ds[lon_dim].values, dtype=np.float64)
    for name, ax in ((lat_dim, lat), (lon_dim, lon)):
        if ax.size == 0 or not np.all(np.isfinite(ax)):
            raise ConversionError(f"{path}: coordinate {name!r} is empty or not finite")
    return Source(path, ds, time_dim, lat_dim, lon_dim, expver_dim, squeeze,
                  times.astype("datetime64[ns]"), lat, lon)


# --------------------------------------------------------------------------- selection
def wrap180(lon):
    return (np.asarray(lon, dtype=np.float64) + 180.0) % 360.0 - 180.0


def _unwrap_from(lon: np.ndarray, start: float, width: float | None):
    """Indices of ``lon`` within ``width`` degrees east of ``start`` (all if None),
    ordered eastward, and their values shifted by multiples of 360 to run from
    ``start`` continuously."""
    offset = (lon - start) % 360.0
    offset = np.where(offset > 360.0 - EPS, 0.0, offset)  # start itself, after rounding
    keep = np.flatnonzero(offset <= width + EPS) if width is not None else np.arange(lon.size)
    keep = keep[np.argsort(offset[keep], kind="stable")]
    out = lon[keep] + 360.0 * np.round((start + offset[keep] - lon[keep]) / 360.0)
    # a grid that repeats a meridian (e.g. -180 and 180) would give it twice
    first = np.concatenate([[True], np.diff(out) > EPS]) if out.size else np.zeros(0, bool)
    return keep[first], out[first]


def select_lon(lon: np.ndarray, lon_min: float | None, lon_max: float | None):
    """(indices, output longitudes) of the box, eastward from lon_min to lon_max."""
    if lon_min is None:
        if lon.size < 2 or np.all(np.diff(lon) > 0):
            return np.arange(lon.size), lon.copy()
        # a grid rolled across a seam (e.g. 340..359.75, 0..20): start after the widest gap
        s = np.sort(lon % 360.0)
        gaps = np.diff(np.concatenate([s, [s[0] + 360.0]]))
        start = float(s[(int(np.argmax(gaps)) + 1) % s.size])
        return _unwrap_from(lon, float(wrap180(start)), None)
    start = float(wrap180(lon_min))
    width = None if lon_max - lon_min >= 360.0 - EPS else float((lon_max - lon_min) % 360.0)
    if width is not None and width > 360.0 - EPS:
        width = 0.0
    return _unwrap_from(lon, start, width)


def select_lat(lat: np.ndarray, lat_min: float | None, lat_max: float | None):
    """(indices, output latitudes) in the band, ascending."""
    lo = -np.inf if lat_min is None else lat_min - EPS
    hi = np.inf if lat_max is None else lat_max + EPS
    keep = np.flatnonzero((lat >= lo) & (lat <= hi))
    keep = keep[np.argsort(lat[keep], kind="stable")]
    return keep, lat[keep]


def parse_time(text: str | None, what: str):
    if text is None:
        return None
    import pandas as pd

    try:
        ts = pd.Timestamp(text)
    except (ValueError, TypeError) as e:
        raise ConversionError(f"--{what} {text!r} is not an ISO 8601 date/time: {e}") from e
    if ts is pd.NaT:
        raise ConversionError(f"--{what} {text!r} is not an ISO 8601 date/time")
    if ts.tzinfo is not None:
        ts = ts.tz_convert("UTC").tz_localize(None)
    return np.datetime64(ts.to_datetime64(), "ns")


def _fmt_time(t) -> str:
    return str(np.datetime_as_string(t, unit="m"))


def _fmt_box(b) -> str:
    return f"lon {b[0]:g}..{b[1]:g}, lat {b[2]:g}..{b[3]:g}"


# --------------------------------------------------------------------------- output
def _component_attrs(src: Source, name: str) -> dict:
    attrs = {"units": "m s**-1", **COMPONENTS[name]}
    for key in ("units", "long_name"):
        if key in src.ds[name].attrs:
            attrs[key] = str(src.ds[name].attrs[key])
    attrs["standard_name"] = COMPONENTS[name]["standard_name"]
    return attrs


def _read_block(src: Source, name: str, tidx, lat_idx, lon_idx) -> np.ndarray:
    """Decoded values (float32, (time, lat, lon)) of one block of one file."""
    da = src.ds[name]
    if src.squeeze:
        da = da.isel(src.squeeze)
    sel = {src.time_dim: tidx, src.lat_dim: lat_idx, src.lon_dim: lon_idx}
    if src.expver_dim is None:
        da = da.transpose(src.time_dim, src.lat_dim, src.lon_dim)
        return np.asarray(da.isel(sel).values, dtype=np.float32)
    da = da.transpose(src.time_dim, src.expver_dim, src.lat_dim, src.lon_dim)
    a = np.asarray(da.isel(sel).values, dtype=np.float32)
    out = a[:, 0]
    for k in range(1, a.shape[1]):  # ERA5 where present, else ERA5T (or the reverse)
        out = np.where(np.isnan(out), a[:, k], out)
    return out


def write_output(out: Path, sources, entries, lat, lon, attrs, history) -> int:
    """Write the file; ``entries`` is a time-sorted list of (time, source index, index).
    Returns the number of missing (NaN) values written."""
    import netCDF4

    times = np.array([e[0] for e in entries], dtype="datetime64[ns]")
    hours = (times - TIME_REF) / np.timedelta64(1, "h")
    integral = np.all(hours == np.round(hours))
    tmp = out.with_name(out.name + ".part")
    nan = 0
    try:
        with netCDF4.Dataset(tmp, "w", format="NETCDF4") as nc:
            nc.setncatts({
                "Conventions": "CF-1.8",
                "title": "ERA5 hourly 10 m wind for pdem",
                "institution": "European Centre for Medium-Range Weather Forecasts",
                "source": "ERA5 hourly data on single levels (reanalysis-era5-single-levels), "
                          "Copernicus Climate Change Service (C3S) Climate Data Store",
                "references": "Hersbach et al. (2020), https://doi.org/10.1002/qj.3803",
                "history": history,
                "comment": "Subset and merged by forcing/era5_to_pdem.py: latitude ascending, "
                           "longitude ascending and continuous from the box's west edge, "
                           "float32 (unpacked).",
            })
            nc.createDimension("time", len(entries))
            nc.createDimension("latitude", lat.size)
            nc.createDimension("longitude", lon.size)
            vt = nc.createVariable("time", "i8" if integral else "f8", ("time",))
            vt.setncatts({"standard_name": "time", "long_name": "time", "axis": "T",
                          "units": TIME_UNITS, "calendar": "proleptic_gregorian"})
            vt[:] = np.round(hours).astype(np.int64) if integral else hours
            vy = nc.createVariable("latitude", "f8", ("latitude",))
            vy.setncatts({"standard_name": "latitude", "long_name": "latitude",
                          "units": "degrees_north", "axis": "Y",
                          "stored_direction": "increasing"})
            vy[:] = lat
            vx = nc.createVariable("longitude", "f8", ("longitude",))
            vx.setncatts({"standard_name": "longitude", "long_name": "longitude",
                          "units": "degrees_east", "axis": "X"})
            vx[:] = lon
            var = {}
            for name in COMPONENTS:
                var[name] = nc.createVariable(
                    name, "f4", ("time", "latitude", "longitude"), zlib=True, complevel=4,
                    shuffle=True, chunksizes=(1, lat.size, lon.size), fill_value=np.nan)
                var[name].setncatts(attrs[name])
            for b0 in range(0, len(entries), BLOCK):
                block = entries[b0:b0 + BLOCK]
                k = 0
                while k < len(block):  # runs of consecutive entries from one file
                    si = block[k][1]
                    j = k
                    while j < len(block) and block[j][1] == si:
                        j += 1
                    src = sources[si]
                    tidx = np.array([e[2] for e in block[k:j]])
                    for name in COMPONENTS:
                        a = _read_block(src, name, tidx, src.lat_idx, src.lon_idx)
                        nan += int(np.isnan(a).sum())
                        var[name][b0 + k:b0 + j] = a
                    k = j
        os.replace(tmp, out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return nan


# --------------------------------------------------------------------------- main
def convert(inputs, output, bbox=None, start=None, end=None, log=print) -> Path:
    """Convert ``inputs`` (paths) into ``output``; returns the output path."""
    out = Path(output)
    paths = [Path(p) for p in inputs]
    if not paths:
        raise ConversionError("no input file given")
    if any(p.resolve() == out.resolve() for p in paths if p.exists()):
        raise ConversionError(f"{out}: the output would overwrite an input file")
    if not out.parent.is_dir():
        raise ConversionError(f"{out}: directory {out.parent} does not exist")
    lon_min = lon_max = lat_min = lat_max = None
    if bbox is not None:
        lon_min, lon_max, lat_min, lat_max = map(float, bbox)
        if not all(np.isfinite([lon_min, lon_max, lat_min, lat_max])):
            raise ConversionError(f"--bbox {bbox}: all four values must be finite")
        if not -90.0 <= lat_min <= lat_max <= 90.0:
            raise ConversionError(f"--bbox: need -90 <= LAT_MIN <= LAT_MAX <= 90, got "
                                  f"LAT_MIN {lat_min:g}, LAT_MAX {lat_max:g}")
    t0, t1 = parse_time(start, "start"), parse_time(end, "end")
    if t0 is not None and t1 is not None and t1 < t0:
        raise ConversionError(f"--end {end} is before --start {start}")

    sources, entries = [], []
    lat_out = lon_out = None
    try:
        for si, path in enumerate(paths):
            src = open_source(path)
            sources.append(src)
            lat_idx, lat_vals = select_lat(src.lat, lat_min, lat_max)
            lon_idx, lon_vals = select_lon(src.lon, lon_min, lon_max)
            if lat_idx.size == 0 or lon_idx.size == 0:
                box = _fmt_box((lon_min, lon_max, lat_min, lat_max))
                _, ext = select_lon(src.lon, None, None)
                raise ConversionError(
                    f"{path}: the box ({box}) is empty on this grid: "
                    f"{'latitude' if lat_idx.size == 0 else 'longitude'} has no point in it "
                    f"(the file has latitude {src.lat.min():g}..{src.lat.max():g}, "
                    f"longitude {ext[0]:g}..{ext[-1]:g} eastward, {src.lon.size} values; "
                    f"the box runs eastward from LON_MIN to LON_MAX)")
            if lat_idx.size < 2 or lon_idx.size < 2:
                raise ConversionError(
                    f"{path}: the box ({_fmt_box((lon_min, lon_max, lat_min, lat_max))}) holds "
                    f"only {lat_idx.size} latitude(s) x {lon_idx.size} longitude(s); pdem "
                    f"interpolates bilinearly and needs at least 2 along each axis: widen it")
            src.lat_idx, src.lon_idx = lat_idx, lon_idx
            if lat_out is None:
                lat_out, lon_out = lat_vals, lon_vals
            elif (lat_vals.shape != lat_out.shape or lon_vals.shape != lon_out.shape
                  or not np.allclose(lat_vals, lat_out, atol=EPS)
                  or not np.allclose(lon_vals, lon_out, atol=EPS)):
                raise ConversionError(f"{path}: its grid in the box differs from that of "
                                      f"{paths[0]} ({lat_vals.size} x {lon_vals.size} points vs "
                                      f"{lat_out.size} x {lon_out.size}); all files must share "
                                      f"one grid")
            keep = np.ones(src.times.size, bool)
            if t0 is not None:
                keep &= src.times >= t0
            if t1 is not None:
                keep &= src.times <= t1
            entries.extend((src.times[i], si, int(i)) for i in np.flatnonzero(keep))
        if not entries:
            ranges = "; ".join(f"{s.path}: {_fmt_time(s.times.min())} .. "
                               f"{_fmt_time(s.times.max())}" for s in sources if s.times.size)
            raise ConversionError(f"the time range {start or '-'} .. {end or '-'} is empty: no "
                                  f"time of the input falls in it ({ranges or 'no times'})")
        entries.sort(key=lambda e: (e[0], e[1]))  # stable: the first file wins a tie
        unique = [e for k, e in enumerate(entries) if k == 0 or e[0] != entries[k - 1][0]]
        if len(unique) < len(entries):
            log(f"note: {len(entries) - len(unique)} duplicated time step(s) across the "
                f"files; kept those of the first file given")
        step = np.diff(np.array([e[0] for e in unique], dtype="datetime64[ns]"))
        if step.size and np.unique(step).size > 1:
            log(f"note: the time step is not uniform ({np.unique(step).size} distinct steps, "
                f"largest {step.max() / np.timedelta64(1, 'h'):g} h): gaps between files?")
        attrs = {name: _component_attrs(sources[0], name) for name in COMPONENTS}
        args = [p.name for p in paths] + ["-o", out.name]
        if bbox is not None:
            args += ["--bbox", *(f"{v:g}" for v in (lon_min, lon_max, lat_min, lat_max))]
        args += [f"--{k} {v}" for k, v in (("start", start), ("end", end)) if v]
        history = "forcing/era5_to_pdem.py " + " ".join(args)
        nan = write_output(out, sources, unique, lat_out, lon_out, attrs, history)
    finally:
        for s in sources:
            s.ds.close()
    log(f"wrote {out}: {len(unique)} times {_fmt_time(unique[0][0])} .. "
        f"{_fmt_time(unique[-1][0])}, latitude {lat_out[0]:g}..{lat_out[-1]:g} "
        f"({lat_out.size}), longitude {lon_out[0]:g}..{lon_out[-1]:g} ({lon_out.size}), "
        f"{out.stat().st_size / 2**20:.2f} MiB")
    if nan:
        log(f"warning: {nan} missing (NaN) values in the output")
    return out


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="era5_to_pdem.py",
        description="Subset and merge ERA5 10 m wind netCDF files (old or new CDS layout) "
                    "into one compact CF netCDF file for pdem. Downloads nothing.")
    p.add_argument("inputs", nargs="+", metavar="IN.nc", help="ERA5 single-level netCDF files")
    p.add_argument("-o", "--output", required=True, metavar="OUT.nc", help="file to write")
    p.add_argument("--bbox", nargs=4, type=float,
                   metavar=("LON_MIN", "LON_MAX", "LAT_MIN", "LAT_MAX"),
                   help="box to keep, degrees, inclusive; eastward from LON_MIN to LON_MAX in "
                        "any longitude convention (340 20 = -20 20, across Greenwich)")
    p.add_argument("--start", metavar="ISO", help="first time to keep (inclusive, UTC)")
    p.add_argument("--end", metavar="ISO", help="last time to keep (inclusive, UTC)")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        convert(args.inputs, args.output, args.bbox, args.start, args.end)
    except ConversionError as e:
        print(f"era5_to_pdem.py: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
