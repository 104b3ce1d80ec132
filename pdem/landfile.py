"""Land (coastlines and islands) from a GeoJSON, shapefile or GeoPackage file.

`read_land` gives clean land polygons in the model plane (docs/geo.md): read and
projected as the floe files are (pdem.geofile: the CRS rules and the units
guard), each invalid feature repaired with ``shapely.make_valid`` (reported),
all features merged into disjoint polygons (holes allowed, concave, any number
of vertices), clipped to the basin rectangle, exteriors counter-clockwise.
The contact mechanics and the convex decomposition are pdem.land's.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import shapely

from pdem.geo import ModelPlane
from pdem.geofile import read_layer, to_model
from pdem.geometry import GeometryError

__all__ = ["COVER_TOL", "read_land"]

#: Land covering more than 1 - COVER_TOL of the basin, or basin area outside the
#: file's coverage_lonlat box above COVER_TOL of the basin, is an error.
COVER_TOL = 1e-6
#: Polygons left with an area below this fraction of the basin are dropped (slivers
#: of the clip or of make_valid; counted in the report).
SLIVER = 1e-12


def _polygons(g: Any) -> list[Any]:
    parts = shapely.get_parts(g)
    return [p for p in parts if isinstance(p, shapely.Polygon) and not p.is_empty]


def _coverage(box: Any, plane: ModelPlane | None, source: str) -> Any:
    """The model-plane polygon of a coverage_lonlat box [west, south, east, north]."""
    try:
        w, s, e, n = (float(x) for x in box)
    except (TypeError, ValueError):
        raise GeometryError(source, None, f"coverage_lonlat = {box!r} is not "
                                          f"[west, south, east, north]") from None
    if plane is None:
        raise GeometryError(source, None, "coverage_lonlat needs a model plane")
    t = np.linspace(0.0, 1.0, 201)[:-1]
    lon = np.concatenate([w + (e - w) * t, np.full(200, e), e + (w - e) * t, np.full(200, w)])
    lat = np.concatenate([np.full(200, s), s + (n - s) * t, np.full(200, n), n + (s - n) * t])
    x, y = plane.to_model(lon, lat)
    return shapely.make_valid(shapely.Polygon(np.stack([x, y], axis=1)))


def read_land(path: str | Path, plane: ModelPlane | None,
              basin_bounds: tuple[float, float, float, float],
              crs: str = "") -> tuple[list[Any], dict[str, Any]]:
    """Land polygons of ``path`` in the model ``plane`` (m), clipped to the basin
    ``basin_bounds`` (xmin, ymin, xmax, ymax), m, and a report.

    ``crs`` (the config's land.crs): the CRS of the coordinates when the file names
    none, or to confirm it ("model": model-plane metres; empty: the file's, or RFC
    7946 longitude/latitude for GeoJSON). Returns (polygons, report): shapely
    Polygons, disjoint, valid, exteriors counter-clockwise, holes kept; report keys
    ``source``, ``crs``, ``features``, ``repaired`` (list of (feature index, reason,
    area before, area after), m^2), ``dropped`` (non-polygon parts and slivers),
    ``polygons``, ``vertices``, ``land_area`` (m^2), ``land_fraction`` (of the
    basin), ``clipped`` (land cut by the basin edge), ``uncovered_fraction`` (basin
    outside the file's coverage_lonlat box; None without one). GeometryError naming
    the file for: no CRS, degree-like coordinates under a metre CRS, empty or
    non-polygon geometry, land covering the whole basin, no land inside the basin,
    a basin reaching outside the file's coverage box.
    """
    layer = read_layer(path, crs, "land.crs")
    source = layer.source
    x0, y0, x1, y1 = (float(b) for b in basin_bounds)
    basin = shapely.box(x0, y0, x1, y1)
    basin_area = float(basin.area)
    geoms = to_model(layer, plane, (x0, y0, x1, y1))
    repaired: list[tuple[int, str, float, float]] = []
    dropped = 0
    parts: list[Any] = []
    for k, g in enumerate(geoms):
        if not g.is_valid:
            reason = shapely.is_valid_reason(g)
            fixed = shapely.make_valid(g)
            polys = _polygons(fixed)
            dropped += len(shapely.get_parts(fixed)) - len(polys)
            after = float(sum(p.area for p in polys))
            repaired.append((k, reason, float(shapely.area(g)), after))
            if not polys:
                raise GeometryError(source, k, f"no polygon left after repair ({reason})",
                                    "feature")
            parts.extend(polys)
        else:
            parts.extend(_polygons(g))
    land = shapely.union_all(np.asarray(parts, dtype=object))
    clipped = not shapely.covered_by(land, basin)
    inside = shapely.intersection(land, basin)
    polys = _polygons(inside)
    small = [p for p in polys if p.area <= SLIVER * basin_area]
    dropped += len(shapely.get_parts(inside)) - len(polys) + len(small)
    polys = [p for p in polys if p.area > SLIVER * basin_area]
    if not polys:
        lb = shapely.bounds(land)
        raise GeometryError(source, None, f"no land inside the basin [{x0:g}, {x1:g}] x "
                                          f"[{y0:g}, {y1:g}] m (the land's model-plane box "
                                          f"x in [{lb[0]:.6g}, {lb[2]:.6g}], y in "
                                          f"[{lb[1]:.6g}, {lb[3]:.6g}]; CRS "
                                          f"{layer.crs_name()}): check geo.origin_lonlat")
    land_area = float(sum(p.area for p in polys))
    if land_area >= (1.0 - COVER_TOL) * basin_area:
        raise GeometryError(source, None, f"land covers the whole basin [{x0:g}, {x1:g}] x "
                                          f"[{y0:g}, {y1:g}] m ({land_area / basin_area:.9g} "
                                          f"of it): no sea left; check geo.origin_lonlat, "
                                          f"domain.size and the CRS {layer.crs_name()}")
    uncovered = None
    if "coverage_lonlat" in layer.members:
        cover = _coverage(layer.members["coverage_lonlat"], plane, source)
        uncovered = float(shapely.difference(basin, cover).area) / basin_area
        if uncovered > COVER_TOL:
            w, s, e, n = layer.members["coverage_lonlat"]
            raise GeometryError(source, None, f"{uncovered:.3%} of the basin lies outside "
                                              f"the file's coverage (lon {w:g}..{e:g}, lat "
                                              f"{s:g}..{n:g}): land there is missing; move "
                                              f"the basin (geo.origin_lonlat, domain.size) "
                                              f"or extract a larger region")
    tol = 1e-9 * max(x1 - x0, y1 - y0)
    polys = [shapely.orient_polygons(shapely.remove_repeated_points(p, tol), exterior_cw=False)
             for p in polys]
    report = dict(source=source, crs=layer.crs_name(), features=len(geoms), repaired=repaired,
                  dropped=dropped, polygons=len(polys),
                  vertices=int(sum(shapely.get_num_coordinates(p) for p in polys)),
                  land_area=land_area, land_fraction=land_area / basin_area, clipped=clipped,
                  uncovered_fraction=uncovered)
    return polys, report
