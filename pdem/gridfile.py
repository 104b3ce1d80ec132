"""netCDF side of the gridded fields (pdem.gridding): target grids in, CF files out.

``read_target`` reads the 1-D projected x/y coordinates and the CRS of a target grid
(a satellite product's grid, say NSIDC's 25 km polar stereographic one).
``GridFile`` writes the CF-1.10 file of gridded fields: dims (time, y, x), 1-D
projection coordinates, 2-D lon/lat, a ``crs`` grid_mapping with crs_wkt, ``time``
in ``seconds since <geo.start_date>``, ``cell_area`` and one variable per field.
``plane_crs`` is the model plane as a CRS of its own (pdem.cf.plane_crs: the projection
with its false easting/northing moved so that geo.origin_lonlat lies at x = y = 0).
"""

from __future__ import annotations

import os
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from pdem import cf
from pdem.cf import time_units

__all__ = ["GridFile", "GriddingError", "plane_crs", "read_target", "time_units"]


class GriddingError(ValueError):
    """Bad gridding input; ``path``, ``key`` and ``value`` say which file, field or
    setting and what it held."""

    def __init__(self, message: str, *, path: Any = None, key: str | None = None,
                 value: Any = None) -> None:
        super().__init__(message)
        self.path, self.key, self.value = path, key, value


def plane_crs(plane: Any) -> Any:
    """The model plane (pdem.geo.ModelPlane) as a pyproj CRS (pdem.cf.plane_crs, the
    output file's grid mapping), or a GriddingError naming geo.crs."""
    try:
        return cf.plane_crs(plane)
    except ValueError as e:
        raise GriddingError(str(e), key="geo.crs", value=plane.crs.name) from None


_METRES = {"m": 1.0, "meter": 1.0, "meters": 1.0, "metre": 1.0, "metres": 1.0,
           "km": 1e3, "kilometer": 1e3, "kilometers": 1e3, "kilometre": 1e3,
           "kilometres": 1e3}


def _axis(ds: Any, which: str, path: Path) -> str:
    """Name of the 1-D x or y coordinate of an open target file."""
    std = f"projection_{which}_coordinate"
    names = [n for n in ds.variables if ds[n].ndim == 1]
    for rule in (lambda v: v.attrs.get("standard_name") == std,
                 lambda v: str(v.attrs.get("axis", "")).upper() == which.upper()
                 and v.attrs.get("standard_name") not in ("longitude", "latitude"),
                 lambda v: v.name in ((which, f"{which}c", f"{which}gc"))):
        hits = [n for n in names if rule(ds[n])]
        if hits:
            return hits[0]
    raise GriddingError(
        f"{path}: no {which} coordinate: looked for a 1-D variable with standard_name "
        f"{std}, axis {which.upper()} or named {which} / {which}c", path=path, key=which)


def _target_crs(ds: Any, path: Path, crs: Any) -> Any:
    from pyproj import CRS
    from pyproj.exceptions import CRSError

    if crs is not None:
        from pdem.geo import resolve_crs

        try:
            return resolve_crs(crs, f"{path}: crs")
        except ValueError as e:
            raise GriddingError(str(e), path=path, key="crs", value=crs) from None
    names = [str(ds[v].attrs["grid_mapping"]).split(":")[0].split()[0] for v in ds.variables
             if "grid_mapping" in ds[v].attrs]
    names += [n for n in ds.variables if "grid_mapping_name" in ds[n].attrs]
    names = [n for n in names if n in ds.variables]
    if not names:
        raise GriddingError(f"{path}: no grid_mapping variable (CF): give the grid's CRS "
                            f"(crs=..., --target-crs EPSG:3413)", path=path, key="grid_mapping")
    attrs = dict(ds[names[0]].attrs)
    try:
        for key in ("crs_wkt", "spatial_ref"):
            if attrs.get(key):
                return CRS.from_wkt(str(attrs[key]))
        return CRS.from_cf(attrs)
    except (CRSError, TypeError, ValueError, KeyError) as e:
        raise GriddingError(f"{path}: grid_mapping variable {names[0]!r}: not a CRS pyproj "
                            f"knows ({e})", path=path, key=names[0]) from None


def read_target(path: str | os.PathLike, crs: Any = None) -> tuple:
    """(x, y, crs) of a target grid file: the 1-D cell-centre coordinates (m, in the
    file's order; km are converted) and the pyproj CRS (``crs`` when given, else the
    file's CF grid_mapping). GriddingError naming the file and the variable for a
    missing or unusable coordinate or CRS."""
    import xarray as xr

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such target grid file")
    try:
        ds = xr.open_dataset(path, decode_times=False, decode_coords=False)
    except (OSError, ValueError) as e:
        raise GriddingError(f"{path}: not a netCDF file ({e})", path=path) from None
    with ds:
        out = []
        for which in ("x", "y"):
            name = _axis(ds, which, path)
            var = ds[name]
            units = str(var.attrs.get("units", "m")).strip().lower()
            if units not in _METRES:
                raise GriddingError(f"{path}: {which} coordinate {name!r} has units "
                                    f"{units!r}: need metres or km (a projected grid)",
                                    path=path, key=name, value=units)
            v = np.asarray(var.values, dtype=np.float64) * _METRES[units]
            d = np.diff(v)
            if v.size < 2 or not np.all(np.isfinite(v)) or not (np.all(d > 0)
                                                                 or np.all(d < 0)):
                raise GriddingError(f"{path}: {which} coordinate {name!r} must be finite, "
                                    f"strictly monotonic, with at least 2 values",
                                    path=path, key=name)
            out.append(v)
        gcrs = _target_crs(ds, path, crs)
    if not gcrs.is_projected:
        raise GriddingError(f"{path}: the grid's CRS {gcrs.name!r} is not projected (x/y "
                            f"in metres)", path=path, key="crs", value=gcrs.name)
    return out[0], out[1], gcrs


def _cf_attrs(crs: Any) -> dict[str, Any]:
    cf = crs.to_cf()
    out = {k: v for k, v in cf.items() if isinstance(v, str | int | float) and v is not None}
    out["crs_wkt"] = crs.to_wkt()
    return out


class GridFile:
    """A CF netCDF file of gridded fields, written by one process (netCDF4-python).

    path: the file; grid: pdem.gridding.Grid; lon, lat: (ny, nx) cell-centre
    longitude/latitude (deg); crs: the grid's pyproj CRS; specs: the fields to write,
    name -> pdem.gridding.FieldSpec; units: the CF time units; attrs: global
    attributes. The file stays open until ``close()`` (a context manager); ``append``
    adds one record (time in s since t = 0) and syncs it to the file, so a process
    killed later finds every record appended before (a kill during an append can
    damage the file: write to a ``.partial`` and rename it when complete).
    """

    def __init__(self, path: str | os.PathLike, grid: Any, lon: np.ndarray, lat: np.ndarray,
                 crs: Any, specs: dict[str, Any], units: str,
                 attrs: dict[str, Any] | None = None) -> None:
        import netCDF4

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.names = list(specs)
        ny, nx = grid.shape
        ds = netCDF4.Dataset(self.path, "w", format="NETCDF4")
        try:
            ds.setncatts({"Conventions": "CF-1.10",
                          "title": "pdem gridded sea-ice fields",
                          "history": f"{datetime.now(UTC):%Y-%m-%dT%H:%M:%SZ} written by pdem",
                          **(attrs or {})})
            ds.createDimension("time", None)
            ds.createDimension("y", ny)
            ds.createDimension("x", nx)
            t = ds.createVariable("time", "f8", ("time",))
            t.setncatts({"units": units, "calendar": "standard", "standard_name": "time",
                         "long_name": "model time", "axis": "T"})
            for name, vals in (("x", grid.x), ("y", grid.y)):
                v = ds.createVariable(name, "f8", (name,))
                v.setncatts({"units": "m", "standard_name": f"projection_{name}_coordinate",
                             "long_name": f"{name} of the cell centre", "axis": name.upper()})
                v[:] = vals
            c = ds.createVariable("crs", "i4", ())
            c.setncatts(_cf_attrs(crs))
            for name, vals, unit in (("lon", lon, "degrees_east"),
                                     ("lat", lat, "degrees_north")):
                v = ds.createVariable(name, "f8", ("y", "x"))
                std = "longitude" if name == "lon" else "latitude"
                v.setncatts({"units": unit, "standard_name": std,
                             "long_name": f"{std} of the cell centre"})
                v[:] = vals
            a = ds.createVariable("cell_area", "f8", ("y", "x"))
            a.setncatts({"units": "m2", "standard_name": "cell_area",
                         "long_name": "cell area in the model plane", "grid_mapping": "crs",
                         "coordinates": "lon lat", "cell_methods": "area: sum"})
            a[:] = grid.cell_area
            for name, spec in specs.items():
                v = ds.createVariable(name, "f8", ("time", "y", "x"), fill_value=np.nan,
                                      compression="zlib", complevel=1,
                                      chunksizes=(1, ny, nx))
                att = {"units": spec.units, "long_name": spec.long_name}
                if spec.standard_name:
                    att["standard_name"] = spec.standard_name
                att.update(grid_mapping="crs", coordinates="lon lat",
                           cell_methods=spec.cell_methods, cell_measures="area: cell_area")
                if spec.comment:
                    att["comment"] = spec.comment
                v.setncatts(att)
            ds.sync()
        except BaseException:
            ds.close()
            raise
        self._ds = ds

    @classmethod
    def existing(cls, path: str | os.PathLike, names: list[str]) -> GridFile:
        """A writer that appends the fields ``names`` to a file made by GridFile (opened
        now, until close())."""
        import netCDF4

        self = cls.__new__(cls)
        self.path, self.names = Path(path), list(names)
        self._ds = netCDF4.Dataset(self.path, "a")
        return self

    @property
    def n_records(self) -> int:
        """Records written so far."""
        return self._open.dimensions["time"].size

    @property
    def _open(self) -> Any:
        if self._ds is None:
            raise ValueError(f"{self.path}: the grid file is closed")
        return self._ds

    def append(self, time: float, values: dict[str, np.ndarray]) -> None:
        """Add the record at model time ``time`` (s): every field of the file; synced
        to the file before it returns."""
        ds = self._open
        k = ds.dimensions["time"].size
        for name in self.names:
            ds[name][k] = values[name]
        ds["time"][k] = float(time)  # last: the record counts once its data are in
        ds.sync()

    def close(self, fsync: bool = False) -> None:
        """Close the file (fsync: and force it onto the disk, before a rename)."""
        if self._ds is None:
            return
        self._ds.close()
        self._ds = None
        if fsync:
            with open(self.path, "rb") as fh:
                os.fsync(fh.fileno())

    def __enter__(self) -> GridFile:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    @staticmethod
    def times(path: str | os.PathLike) -> np.ndarray:
        """The record times (s) of an existing file."""
        import netCDF4

        with netCDF4.Dataset(path, "r") as ds:
            return np.asarray(ds["time"][:], dtype=np.float64)

    def copy_records(self, source: str | os.PathLike, n: int) -> None:
        """Append the first n records of another file with the same fields, bit for bit
        (the values as stored, NaN included)."""
        import netCDF4

        with netCDF4.Dataset(source, "r") as src:
            src.set_auto_mask(False)
            for k in range(n):
                self.append(float(src["time"][k]), {name: src[name][k] for name in self.names})
