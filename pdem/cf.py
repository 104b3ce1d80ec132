"""CF metadata of pdem's files: the time units and the model plane's grid mapping.

pdem's output is HDF5 written through h5py and, with dimension scales on every
dataset (pdem.output), a netCDF-4 file too. This module holds the parts of the
CF conventions that do not depend on the layout: ``time`` counted in seconds
from ``geo.start_date``, and the model plane (pdem.geo.ModelPlane) as a
projected CRS whose coordinates are the model's x, y (m), written as a CF grid
mapping (``grid_mapping_name`` and its parameters where CF has them, and
``crs_wkt``). docs/output.md, "netCDF and CF".
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

__all__ = ["DEFAULT_START_DATE", "NOT_A_VARIABLE", "grid_mapping", "plane_crs", "time_attrs",
           "time_units"]

#: geo.start_date's default (pdem.config.Geo): t = 0 of a run that does not set it.
DEFAULT_START_DATE = "2000-01-01T00:00:00"

#: NAME of an HDF5 dimension scale that is a netCDF dimension without a coordinate
#: variable (the convention of netCDF-C, followed by h5netcdf).
NOT_A_VARIABLE = "This is a netCDF dimension but not a netCDF variable."

# the (easting, northing) parameter pairs that shift a projection's origin, by EPSG
# code: false easting/northing, easting/northing at false origin, at projection centre
_SHIFT_PARAMETERS = ((8806, 8807), (8826, 8827), (8816, 8817))


def time_units(start_date: str = DEFAULT_START_DATE) -> str:
    """CF units of model time (s, t = 0 at ``start_date``): ``seconds since
    YYYY-MM-DD hh:mm:ss`` (UTC). start_date: ISO 8601, read as config.validate does
    (a trailing Z or an offset is UTC); ValueError naming geo.start_date otherwise."""
    try:
        d = datetime.fromisoformat(str(start_date).replace("Z", ""))
    except ValueError:
        raise ValueError(f"geo.start_date = {start_date!r}: not an ISO 8601 date and time, "
                         f"e.g. 2024-03-01T00:00:00") from None
    if d.tzinfo is not None:
        d = d.astimezone(UTC).replace(tzinfo=None)
    frac = f".{d.microsecond:06d}" if d.microsecond else ""
    return (f"seconds since {d.year:04d}-{d.month:02d}-{d.day:02d} "
            f"{d.hour:02d}:{d.minute:02d}:{d.second:02d}{frac}")


def time_attrs(start_date: str = DEFAULT_START_DATE, long_name: str = "model time"
               ) -> dict[str, str]:
    """Attributes of a CF time coordinate counted in seconds from ``start_date``."""
    return {"units": time_units(start_date), "calendar": "standard", "standard_name": "time",
            "axis": "T", "long_name": long_name}


def _factor(unit: Any) -> float:
    """Metres per unit of a PROJJSON unit ("metre" or a LinearUnit object)."""
    if isinstance(unit, dict):
        return float(unit.get("conversion_factor", 1.0))
    return 1.0


def plane_crs(plane: Any) -> Any:
    """The projected CRS (pyproj) in which the model plane's x, y (m) are the
    coordinates: ``plane.crs`` with its false easting/northing (or the easting/northing
    at the false origin or projection centre) lowered by the origin's coordinates
    (plane.x0, plane.y0), so that ``geo.origin_lonlat`` lies at (0, 0). Everything else
    (ellipsoid, projection, axes) is the plane's CRS. ValueError when the CRS's
    projection has no such parameters (then the shift cannot be stated in a CRS)."""
    from pyproj import CRS

    d = plane.crs.to_json_dict()
    conv = d.get("conversion", {})
    by_code = {p.get("id", {}).get("code"): p for p in conv.get("parameters", [])}
    pair = next(((by_code[e], by_code[n]) for e, n in _SHIFT_PARAMETERS
                 if e in by_code and n in by_code), None)
    if pair is None:
        raise ValueError(f"geo.crs = {plane.crs.name!r}: its projection "
                         f"({conv.get('method', {}).get('name', '?')}) has no false "
                         f"easting/northing, so the model plane's shift cannot be written "
                         f"as a CRS; use a projection that has them, or output.lonlat = false")
    axes = d["coordinate_system"]["axis"]
    # axis order may be (northing, easting): x is the easting-like axis (always_xy)
    east = next((a for a in axes if a.get("abbreviation", "").upper() in ("E", "X")), axes[0])
    axis_factor = _factor(east.get("unit", "metre"))
    for p, shift in zip(pair, (plane.x0, plane.y0), strict=True):
        p["value"] = float(p["value"]) - shift * axis_factor / _factor(p.get("unit", "metre"))
    d.pop("id", None)
    conv.pop("id", None)
    lon, lat = plane.origin_lonlat
    d["name"] = f"{d['name']}, shifted: (lon, lat) = ({lon}, {lat}) at x = y = 0"
    conv["name"] = f"{conv.get('name', 'conversion')}, shifted"
    return CRS.from_json_dict(d)


def grid_mapping(plane: Any) -> dict[str, Any]:
    """Attributes of a CF grid mapping variable for the model plane: pyproj's
    ``CRS.to_cf()`` of plane_crs (``grid_mapping_name`` and its parameters where CF
    knows the projection, always ``crs_wkt``, WKT2) and a long_name."""
    cf = plane_crs(plane).to_cf()
    return {**cf, "long_name": "model plane: x, y (m) are this CRS's coordinates"}
