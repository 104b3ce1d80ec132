"""Initial floes from a GeoJSON, shapefile or GeoPackage file (docs/geo.md).

Each Polygon feature is a floe; each part of a MultiPolygon feature is a floe of
its own, all with the feature as ``parent``. Concave floes are split into convex
elements (pdem.geometry) that share the floe's floe_id. Per-feature properties,
all optional: ``thickness`` (m; default: the ``thickness`` argument), ``u`` and
``v`` (m/s, both or neither; default 0) along the axes of the file's CRS: east and
north for longitude/latitude, the CRS's x and y for a projected file, the model's
x and y for a model-plane file. They are rotated into the model's x/y axes at each
floe's centroid with the projection's local rotation (pdem.geo.ModelPlane.axes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from pdem.floes import FloeSet
from pdem.geo import ModelPlane
from pdem.geofile import read_layer, to_model
from pdem.geometry import FloeField, GeometryError, _build_field

__all__ = ["FloeFile", "field_from_file"]


@dataclass
class FloeFile:
    """A floe field read from a file and the initial velocity of each element
    (``u``, ``v``: m/s along the model's x and y); ``crs``: the file's CRS in words."""

    field: FloeField
    u: np.ndarray
    v: np.ndarray
    crs: str

    def floes(self, density: float = 920.0) -> FloeSet:
        """The elements as a FloeSet (kg/m^3 ``density``) moving at (u, v), no spin."""
        f = FloeSet.from_field(self.field, density=density)
        f.u[:] = self.u
        f.v[:] = self.v
        return f


def _number(props: dict, name: str, source: str, k: int) -> float | None:
    x = props.get(name)
    if x is None:
        return None
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
        raise GeometryError(source, k, f"property {name} = {x!r} is not a finite number",
                            "feature")
    return float(x)


def field_from_file(
    path: str | Path,
    plane: ModelPlane | None,
    crs: str = "",
    thickness: float = 1.0,
    bounds: tuple[float, float, float, float] | None = None,
    tol: float | None = None,
    key: str = "domain.floe_crs",
) -> FloeFile:
    """The floes of ``path`` in the model ``plane`` (see the module docstring).

    ``crs``: the CRS of the coordinates when the file names none or to confirm it
    ("model": model-plane metres, empty: the file's, or RFC 7946 longitude/latitude
    for GeoJSON; pdem.geofile.read_layer); ``key`` names it in messages.
    ``bounds`` (xmin, ymin, xmax, ymax), m: the basin; a floe entirely outside it
    is an error (a wrong geo.origin_lonlat or CRS). ``tol`` as in
    pdem.geometry.field_from_polygons. GeometryError naming the file and feature
    for every bad input: holes, overlaps, bad properties, the units guard.
    """
    layer = read_layer(path, crs, key)
    source = layer.source
    geoms = to_model(layer, plane, bounds)
    items: list[Any] = []
    names: list[Any] = []
    parents: list[int] = []
    ths: list[float] = []
    uv: list[tuple[float, float]] = []
    for k, g in enumerate(geoms):
        parts = [g] if isinstance(g, shapely.Polygon) else list(g.geoms)
        props = layer.properties[k]
        th = _number(props, "thickness", source, k)
        u = _number(props, "u", source, k)
        v = _number(props, "v", source, k)
        if (u is None) != (v is None):
            raise GeometryError(source, k, f"property {'u' if v is None else 'v'} given "
                                           f"without {'v' if v is None else 'u'}", "feature")
        for j, part in enumerate(parts):
            items.append(part)
            names.append(k if len(parts) == 1 else f"{k} (part {j})")
            parents.append(k)
            ths.append(thickness if th is None else th)
            uv.append((0.0, 0.0) if u is None else (u, v))
    if bounds is not None:
        b = shapely.bounds(np.asarray(items, dtype=object))
        out = ((b[:, 2] < bounds[0]) | (b[:, 0] > bounds[2])
               | (b[:, 3] < bounds[1]) | (b[:, 1] > bounds[3]))
        if out.any():
            i = int(np.flatnonzero(out)[0])
            raise GeometryError(source, names[i], f"lies entirely outside the basin "
                                f"[{bounds[0]:g}, {bounds[2]:g}] x [{bounds[1]:g}, "
                                f"{bounds[3]:g}] m (its model-plane box x in [{b[i, 0]:.6g}, "
                                f"{b[i, 2]:.6g}], y in [{b[i, 1]:.6g}, {b[i, 3]:.6g}]; "
                                f"CRS {layer.crs_name()}): check geo.origin_lonlat and the "
                                f"CRS", "feature")
    field = _build_field(items, np.array(ths), source, "feature", bounds, tol, names, parents)
    u_item = np.array([a for a, _ in uv])
    v_item = np.array([b for _, b in uv])
    moving = np.any((u_item != 0.0) | (v_item != 0.0))
    if layer.crs is not None and moving and not plane.same_crs(layer.crs):
        c = shapely.centroid(np.asarray(items, dtype=object))
        cx, cy = plane.from_model(shapely.get_x(c), shapely.get_y(c), layer.crs)
        u_item, v_item = plane.vectors_to_model(cx, cy, u_item, v_item, layer.crs)
    return FloeFile(field, u_item[field.floe_id].copy(), v_item[field.floe_id].copy(),
                    layer.crs_name())
