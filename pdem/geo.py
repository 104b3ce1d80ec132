"""The model plane: where the basin lies on the Earth (docs/geo.md).

The model plane is a projected CRS (``geo.crs``; ``auto``: NSIDC polar
stereographic, EPSG:3413 north of the equator, EPSG:3976 south of it) shifted so
that ``geo.origin_lonlat`` lies at x = y = 0 (m). It is the plane the gridded
forcing uses (pdem.forcing.grid.Grid): for the same ``geo`` settings both give the
same x/y to the bit. `ModelPlane` maps points from longitude/latitude (WGS 84) or
from any pyproj CRS into it and back, and rotates vector components given along a
CRS's axes (east/north for longitude/latitude) into the model's x/y axes.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pdem.forcing.grid import model_crs

__all__ = ["MODEL", "ModelPlane", "degree_like", "resolve_crs"]

#: CRS name of coordinates already in the model plane (metres from the basin's corner).
MODEL = "model"


def resolve_crs(spec: Any, label: str) -> Any:
    """pyproj CRS of ``spec`` (an EPSG code, "EPSG:n", WKT, PROJ string, URN, a CRS);
    ValueError naming ``label`` when pyproj does not know it."""
    from pyproj import CRS
    from pyproj.exceptions import CRSError

    try:
        return CRS.from_user_input(spec)
    except (CRSError, TypeError, ValueError) as e:
        raise ValueError(f"{label}: unknown CRS {spec!r}: {e}") from e


def degree_like(x: np.ndarray, y: np.ndarray) -> bool:
    """True when every point could be a longitude/latitude in degrees:
    |x| <= 360 and |y| <= 90 (the rule of the degrees-as-metres guard, docs/geo.md)."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    return bool(x.size) and bool(np.all(np.abs(x) <= 360.0) and np.all(np.abs(y) <= 90.0))


class ModelPlane:
    """The shifted projected plane of the model (m): ``crs`` (pyproj CRS, projected)
    with ``origin_lonlat`` (deg) at x = y = 0; ``x0``, ``y0`` (m) are the origin's
    coordinates in ``crs``. Transformers are made once per source CRS (always_xy)."""

    def __init__(self, crs: Any, origin_lonlat: tuple[float, float]):
        from pyproj import CRS, Transformer

        self.crs = crs
        self.origin_lonlat = (float(origin_lonlat[0]), float(origin_lonlat[1]))
        self._wgs84 = CRS.from_epsg(4326)
        x0, y0 = Transformer.from_crs(self._wgs84, crs, always_xy=True).transform(
            *self.origin_lonlat)
        if not (np.isfinite(x0) and np.isfinite(y0)):
            raise ValueError(f"geo.origin_lonlat = {self.origin_lonlat}: not on the model "
                             f"plane {crs.name}")
        self.x0, self.y0 = float(x0), float(y0)
        self._to: dict[Any, Any] = {}
        self._back: dict[Any, Any] = {}

    @classmethod
    def from_config(cls, geo: Any) -> ModelPlane:
        """The plane of a config's ``geo`` section (pdem.config.Geo); ConfigError for a
        CRS that pyproj does not know or that is not projected, or an origin off it."""
        from pdem.config import ConfigError

        name = model_crs(geo.crs, float(geo.origin_lonlat[1]))
        try:
            crs = resolve_crs(name, "geo.crs")
        except ValueError as e:
            raise ConfigError(str(e), key="geo.crs", value=geo.crs) from None
        if not crs.is_projected:
            raise ConfigError(f"geo.crs = {geo.crs!r}: the model plane must be a projected "
                              f"CRS (metres), got {crs.name}", key="geo.crs", value=geo.crs)
        try:
            return cls(crs, tuple(geo.origin_lonlat))
        except ValueError as e:
            raise ConfigError(str(e), key="geo.origin_lonlat",
                              value=geo.origin_lonlat) from None

    def _source(self, crs: Any) -> Any:
        return self._wgs84 if crs is None else crs if not isinstance(crs, str | int) \
            else resolve_crs(crs, "crs")

    def _transformer(self, crs: Any, inverse: bool) -> Any:
        from pyproj import Transformer

        src = self._source(crs)
        cache = self._back if inverse else self._to
        key = src.to_wkt()
        if key not in cache:
            cache[key] = (Transformer.from_crs(self.crs, src, always_xy=True) if inverse
                          else Transformer.from_crs(src, self.crs, always_xy=True))
        return cache[key]

    def to_model(self, x: Any, y: Any, crs: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Model-plane x, y (m) of points given in ``crs`` (default: longitude/latitude,
        WGS 84, degrees; x is the longitude). Points the projection cannot take are inf."""
        px, py = self._transformer(crs, False).transform(np.asarray(x, dtype=np.float64),
                                                         np.asarray(y, dtype=np.float64))
        return np.asarray(px) - self.x0, np.asarray(py) - self.y0

    def from_model(self, x: Any, y: Any, crs: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Coordinates in ``crs`` (default: lon, lat in degrees) of model-plane points (m)."""
        px = np.asarray(x, dtype=np.float64) + self.x0
        py = np.asarray(y, dtype=np.float64) + self.y0
        a, b = self._transformer(crs, True).transform(px, py)
        return np.asarray(a), np.asarray(b)

    def to_lonlat(self, x: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
        """Longitude, latitude (deg, WGS 84) of model-plane points (m)."""
        return self.from_model(x, y, None)

    def axes(self, x: Any, y: Any, crs: Any = None) -> tuple[np.ndarray, ...]:
        """Unit vectors (ex, ey), (nx, ny) in the model plane of the axes of ``crs``
        (east and north for longitude/latitude) at points given in ``crs``: a step of
        1e-4 degree (latitudes clipped to +-89.999) or 1 unit along each axis, as
        pdem.forcing.grid.Grid.rotation does for the forcing's vectors."""
        src = self._source(crs)
        a = np.asarray(x, dtype=np.float64)
        b = np.asarray(y, dtype=np.float64)
        if src.is_geographic:
            b = np.clip(b, -89.999, 89.999)
            da = db = 1e-4
        else:
            da = db = 1.0
        t = self._transformer(src, False)
        x0, y0 = t.transform(a, b)
        xe, ye = t.transform(a + da, b)
        xn, yn = t.transform(a, b + db)
        ex, ey = np.asarray(xe) - x0, np.asarray(ye) - y0
        nx, ny = np.asarray(xn) - x0, np.asarray(yn) - y0
        le, ln = np.hypot(ex, ey), np.hypot(nx, ny)
        return ex / le, ey / le, nx / ln, ny / ln

    def vectors_to_model(self, x: Any, y: Any, u: Any, v: Any,
                         crs: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Model x/y components of vectors (u, v) given along the axes of ``crs``
        (east/north for longitude/latitude) at points (x, y) given in ``crs``:
        u e + v n with the unit axes of `axes` (for a conformal projection such as
        the polar stereographic planes, a rotation by the local meridian convergence)."""
        u = np.asarray(u, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        ex, ey, nx, ny = self.axes(x, y, crs)
        return u * ex + v * nx, u * ey + v * ny

    def same_crs(self, crs: Any) -> bool:
        """True when ``crs`` is the model plane's projected CRS (axis order ignored)."""
        return bool(self._source(crs).equals(self.crs, ignore_axis_order=True))
