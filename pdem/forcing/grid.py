"""Grid geometry: ascending axes, the map from the model plane to grid coordinates,
and the rotation of vector components into the model's x/y axes.

The model plane is a projected CRS (``geo.crs``; ``auto``: NSIDC polar
stereographic, EPSG:3413 in the north, EPSG:3976 in the south) shifted so that
the basin's lower-left corner ``geo.origin_lonlat`` is at x = y = 0. A grid is
either latitude/longitude (degrees; descending latitude, 0..360 longitudes and
the dateline or Greenwich seam are all unwrapped into ascending axes) or
projected x/y in metres with its own CRS. pyproj maps floe positions to the
grid; vector components given east/north (or along another CRS's axes) are
rotated at the grid nodes into model x/y.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pdem.forcing.reader import FieldFiles, ForcingError

__all__ = ["MODEL_PLANE", "Grid", "model_crs"]

#: crs_attrs marker of a grid given directly in model-plane coordinates (synthetic fields).
MODEL_PLANE = "pdem_model_plane"


def model_crs(name: str, origin_lat: float) -> str:
    """The model plane's CRS: name, or for "auto" EPSG:3413 (north) / EPSG:3976 (south)."""
    if name == "auto":
        return "EPSG:3413" if origin_lat >= 0.0 else "EPSG:3976"
    return name


def _resolve_crs(spec, label):
    from pyproj import CRS
    from pyproj.exceptions import CRSError

    try:
        if isinstance(spec, dict):
            for key in ("crs_wkt", "spatial_ref"):
                if spec.get(key):
                    return CRS.from_wkt(str(spec[key]))
            if spec.get("epsg_code"):
                return CRS.from_user_input(str(spec["epsg_code"]))
            return CRS.from_cf(spec)
        return CRS.from_user_input(spec)
    except (CRSError, TypeError, ValueError, KeyError) as e:
        raise ForcingError(f"{label}: cannot resolve the CRS {spec!r}: {e}", path=label,
                           value=str(spec)) from e


def _ascending(raw: np.ndarray, name: str, label: str, periodic_lon: bool):
    """(axis, raw_index): an ascending axis and, per entry, the raw index it comes from."""
    ax = raw.astype(np.float64)
    if periodic_lon:
        ax = np.unwrap(ax, period=360.0)
    idx = np.arange(ax.size)
    if ax[-1] < ax[0]:
        ax, idx = ax[::-1].copy(), idx[::-1].copy()
    if not np.all(np.diff(ax) > 0):
        raise ForcingError(f"{label}: axis {name!r} is not monotonic", path=label, variable=name)
    if periodic_lon:
        d = float(np.median(np.diff(ax)))
        if ax[-1] - ax[0] > 360.0 + 1e-9:
            raise ForcingError(f"{label}: longitudes span more than 360 degrees", path=label,
                               variable=name)
        if abs(ax[-1] + d - (ax[0] + 360.0)) < 1e-6 * max(d, 1e-12):
            # global: two turns and the closing node, so that any window of 360
            # degrees is one ascending run (see Grid.lon_min)
            ax = np.concatenate([ax, ax + 360.0, [ax[0] + 720.0]])
            idx = np.concatenate([idx, idx, [idx[0]]])
    return ax, idx


def _fast_inverse(mcrs, to_grid):
    """Parameters of the Numba polar stereographic inverse for the model CRS, or None
    (another projection, or a kernel that disagrees with pyproj by > 1e-9 degree)."""
    from pdem.kernels.projection import (
        polar_stereographic_inverse,
        scale_constant,
        series_coefficients,
    )

    try:
        cf = mcrs.to_cf()
    except Exception:  # pyproj raises various errors for exotic CRSs
        return None
    if cf.get("grid_mapping_name") != "polar_stereographic":
        return None
    a = float(cf.get("semi_major_axis", 6378137.0))
    inv_f = float(cf.get("inverse_flattening", 298.257223563))
    f = 1.0 / inv_f if inv_f else 0.0
    e = float(np.sqrt(2 * f - f * f))
    lat_ts = cf.get("standard_parallel")
    lat_ts = None if lat_ts is None else float(np.ravel(lat_ts)[0])
    lat0 = float(cf.get("latitude_of_projection_origin",
                        -90.0 if lat_ts is not None and lat_ts < 0 else 90.0))
    k0 = float(cf.get("scale_factor_at_projection_origin", 1.0))
    lon0 = float(cf.get("straight_vertical_longitude_from_pole",
                        cf.get("longitude_of_projection_origin", 0.0)))
    params = (scale_constant(a, e, lat_ts, k0), lon0, lat0 < 0.0,
              float(cf.get("false_easting", 0.0)), float(cf.get("false_northing", 0.0)),
              *series_coefficients(e))
    rng = np.random.default_rng(0)
    x = rng.uniform(-3e6, 3e6, 256)
    y = rng.uniform(-3e6, 3e6, 256)
    lon, lat = np.empty(256), np.empty(256)
    polar_stereographic_inverse(x, y, 256, 0.0, 0.0, -180.0, *params, lon, lat)
    ref_lon, ref_lat = to_grid.transform(x, y)
    dlon = np.abs((lon - np.asarray(ref_lon) + 180.0) % 360.0 - 180.0)
    if max(float(dlon.max()), float(np.abs(lat - np.asarray(ref_lat)).max())) > 1e-9:
        return None
    return params


@dataclass
class Grid:
    """Ascending axes of a field's grid and the map from the model plane onto it."""

    axis_a: np.ndarray  # columns: longitude (deg) or x (m), ascending
    axis_b: np.ndarray  # rows: latitude (deg) or y (m), ascending
    index_a: np.ndarray  # raw column index of each axis_a entry
    index_b: np.ndarray
    geographic: bool
    identity: bool  # the grid is the model plane shifted by (shift_x, shift_y): no pyproj
    shift_x: float
    shift_y: float
    rotate: bool  # components must be rotated into model x/y
    lon_min: float = 0.0  # floe longitudes are mapped into [lon_min, lon_min + 360)
    _to_grid: object = None  # pyproj Transformer model -> grid
    _to_model: object = None  # pyproj Transformer grid -> model
    _fast: tuple | None = None  # Numba polar stereographic inverse (kernels.projection)

    @classmethod
    def from_field(cls, ff: FieldFiles, *, crs: str, origin_lonlat: tuple[float, float],
                   grid_crs: str = "") -> Grid:
        from pyproj import CRS, Transformer

        label = ff.label
        a, ia = _ascending(ff.axis_a, ff.dims[1], label, ff.geographic)
        b, ib = _ascending(ff.axis_b, ff.dims[0], label, False)
        if ff.geographic and (b[0] < -90.0 or b[-1] > 90.0):
            raise ForcingError(f"{label}: latitudes outside [-90, 90]", path=label,
                               variable=ff.dims[0])
        if MODEL_PLANE in ff.crs_attrs:
            return cls(a, b, ia, ib, False, True, 0.0, 0.0, False)
        lon0, lat0 = origin_lonlat
        lon_min = float(a[0])
        if ff.geographic and a[-1] - a[0] > 360.0:  # a global ring: centre the window
            lon_min = float(a[0] + np.mod(lon0 - 180.0 - a[0], 360.0))
        mcrs = _resolve_crs(model_crs(crs, lat0), "geo.crs")
        if not mcrs.is_projected:
            raise ForcingError(f"geo.crs: the model plane must be a projected CRS (metres), "
                               f"got {mcrs.name}", path="geo.crs", value=crs)
        geo = CRS.from_epsg(4326)
        x0, y0 = Transformer.from_crs(geo, mcrs, always_xy=True).transform(lon0, lat0)
        if not (np.isfinite(x0) and np.isfinite(y0)):
            raise ForcingError(f"geo.origin_lonlat = {origin_lonlat}: not on the model plane "
                               f"{mcrs.name}", path="geo.origin_lonlat", value=origin_lonlat)
        if ff.geographic:
            gcrs = geo
        else:
            spec = grid_crs or ff.crs_attrs
            if not spec:
                raise ForcingError(f"{label}: projected grid without a CRS: the variables have "
                                   f"no grid_mapping; set grid_crs in the config", path=label)
            gcrs = _resolve_crs(spec, label if not grid_crs else "grid_crs")
        if not ff.geographic and gcrs == mcrs:
            return cls(a, b, ia, ib, False, True, float(x0), float(y0), False, lon_min)
        to_grid = Transformer.from_crs(mcrs, gcrs, always_xy=True)
        to_model = Transformer.from_crs(gcrs, mcrs, always_xy=True)
        fast = _fast_inverse(mcrs, to_grid) if ff.geographic else None
        return cls(a, b, ia, ib, ff.geographic, False, float(x0), float(y0), True, lon_min,
                   to_grid, to_model, fast)

    def to_grid(self, x: np.ndarray, y: np.ndarray, a_out: np.ndarray, b_out: np.ndarray) -> None:
        """Grid coordinates of model-plane points (m) into a_out, b_out (in place)."""
        if self._fast is not None:
            from pdem.kernels.projection import polar_stereographic_inverse

            polar_stereographic_inverse(x, y, a_out.shape[0], self.shift_x, self.shift_y,
                                        self.lon_min, *self._fast, a_out, b_out)
            return
        np.add(x, self.shift_x, out=a_out)
        np.add(y, self.shift_y, out=b_out)
        if self.identity:
            return
        self._to_grid.transform(a_out, b_out, inplace=True)
        if self.geographic:  # into [lon_min, lon_min + 360)
            lo = self.lon_min
            np.subtract(a_out, lo, out=a_out)
            np.mod(a_out, 360.0, out=a_out)
            np.add(a_out, lo, out=a_out)

    @property
    def inverse_spacing(self) -> tuple[float, float]:
        """1/spacing of each axis when it is uniform to 1e-9 of a step, else 0 (the
        interpolation kernel then guesses cells directly; results are identical)."""
        out = []
        for ax in (self.axis_a, self.axis_b):
            d = np.diff(ax)
            mean = (ax[-1] - ax[0]) / (ax.size - 1)
            out.append(1.0 / mean if np.all(np.abs(d - mean) <= 1e-9 * mean) else 0.0)
        return out[0], out[1]

    def same_map(self, other: Grid) -> bool:
        """True when `other` maps model positions to the same grid coordinates."""
        return (self.geographic == other.geographic and self.identity == other.identity
                and self.shift_x == other.shift_x and self.shift_y == other.shift_y
                and self.lon_min == other.lon_min and self._fast == other._fast
                and (self._fast is not None or self.identity))

    def model_xy(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Model-plane positions (m) of grid points (for plots)."""
        if self.identity:
            return a - self.shift_x, b - self.shift_y
        x, y = self._to_model.transform(a, b)
        return np.asarray(x) - self.shift_x, np.asarray(y) - self.shift_y

    def rotation(self, i0: int, i1: int, j0: int, j1: int) -> tuple[np.ndarray, ...]:
        """Unit vectors (ex, ey), (nx, ny) in the model plane of the grid's component
        directions (east and north, or the grid CRS's x and y) at the nodes of rows
        j0..j1 and columns i0..i1 (each (rows, cols))."""
        a = self.axis_a[i0:i1 + 1]
        b = self.axis_b[j0:j1 + 1]
        aa, bb = np.meshgrid(a, b)
        if self.geographic:
            bb = np.clip(bb, -89.999, 89.999)
            da, db = 1e-4, 1e-4
        else:
            da = db = 1.0
        x0, y0 = self._to_model.transform(aa, bb)
        xe, ye = self._to_model.transform(aa + da, bb)
        xn, yn = self._to_model.transform(aa, bb + db)
        ex, ey = np.asarray(xe) - x0, np.asarray(ye) - y0
        nx, ny = np.asarray(xn) - x0, np.asarray(yn) - y0
        le, ln = np.hypot(ex, ey), np.hypot(nx, ny)
        return ex / le, ey / le, nx / ln, ny / ln
