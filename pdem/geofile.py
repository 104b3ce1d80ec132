"""Polygon features from GeoJSON, shapefile or GeoPackage, in the model plane.

`read_layer` reads a file's Polygon and MultiPolygon features with their
properties and settles the CRS of its coordinates (docs/geo.md):

- the ``crs`` argument (a config key) when given: ``"model"`` for model-plane
  metres, else anything pyproj knows; it may not contradict a CRS the file names;
- else the CRS the file names (a legacy top-level GeoJSON ``crs`` member, a
  shapefile's .prj, a GeoPackage layer's SRS);
- else, for GeoJSON, RFC 7946's longitude/latitude (WGS 84); any other format
  without a CRS is an error.

`to_model` projects the features onto a `pdem.geo.ModelPlane` vertex by vertex
(edges are straight in the model plane) after the guard against misread units:
coordinates that look like degrees (every |x| <= 360, |y| <= 90) under a CRS in
metres, or coordinates outside the longitude/latitude range under a geographic
CRS, are an error naming the file. GeoJSON is parsed here (RFC 7946 and the
legacy crs member); every other format is read through pyogrio (GDAL).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from pdem.geo import MODEL, ModelPlane, degree_like, resolve_crs
from pdem.geometry import GeometryError

__all__ = ["GEOJSON_SUFFIXES", "Layer", "read_layer", "to_model"]

#: File name endings read as GeoJSON (everything else goes through pyogrio).
GEOJSON_SUFFIXES = (".geojson", ".json")
#: A model-plane file is taken for degrees when its coordinates look like degrees and
#: the basin is more than this many times larger than the coordinates' extent.
MODEL_GUARD_RATIO = 100.0


@dataclass
class Layer:
    """The polygon features of one file: ``geometries`` (shapely Polygon or
    MultiPolygon, 2-D, in the file's coordinates), ``properties`` (one dict per
    feature), ``crs`` (pyproj CRS of the coordinates, None: model-plane metres) and
    ``crs_from`` (where the CRS comes from, for messages: the config key, "the file"
    or "RFC 7946 default"); ``members``: a GeoJSON file's other top-level members
    (e.g. ``coverage_lonlat``, docs/geo.md)."""

    source: str
    geometries: list[Any]
    properties: list[dict[str, Any]]
    crs: Any
    crs_from: str
    members: dict[str, Any] = field(default_factory=dict)

    def crs_name(self) -> str:
        """The CRS in words, e.g. 'EPSG:3413 (from the file)'."""
        if self.crs is None:
            return f"the model plane (from {self.crs_from})"
        auth = self.crs.to_authority()
        name = ":".join(auth) if auth else self.crs.name
        return f"{name} (from {self.crs_from})"


def _err(source: str, k: Any, problem: str) -> GeometryError:
    return GeometryError(source, k, problem, "feature")


# --------------------------------------------------------------------------- GeoJSON


def _legacy_crs(member: Any, source: str) -> tuple[Any, bool]:
    """(CRS, named) of a GeoJSON 2008 top-level crs member; (None, False) when absent."""
    if member is None:
        return None, False
    if not isinstance(member, dict):
        raise _err(source, None, f"crs member {member!r} is not an object")
    props = member.get("properties") or {}
    kind = member.get("type")
    if kind == "name" and props.get("name"):
        spec = props["name"]
    elif kind == "EPSG" and props.get("code") is not None:
        spec = f"EPSG:{props['code']}"
    else:
        raise _err(source, None, f"unknown CRS: crs member {json.dumps(member)} (only "
                                 f"'name' and 'EPSG' members are understood; set the CRS "
                                 f"in the config instead)")
    try:
        return resolve_crs(spec, source), True
    except ValueError as e:
        raise _err(source, None, f"unknown CRS {spec!r} in the crs member ({e})") from None


def _read_geojson(path: Path, source: str) -> tuple[list, list, Any, bool, dict]:
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise _err(source, None, f"cannot read GeoJSON ({exc})") from None
    if not isinstance(data, dict) or data.get("type") != "FeatureCollection":
        raise _err(source, None, "not a GeoJSON FeatureCollection")
    if "crs" in data and data["crs"] is None:
        crs, named = None, True  # GeoJSON 2008: "crs": null means the CRS is unknown
    else:
        crs, named = _legacy_crs(data.get("crs"), source)
    feats = data.get("features")
    if not isinstance(feats, list):
        raise _err(source, None, "'features' is not an array")
    geoms, props = [], []
    for k, feat in enumerate(feats):
        if not isinstance(feat, dict) or feat.get("type") != "Feature":
            raise _err(source, k, "not a GeoJSON Feature")
        g = feat.get("geometry")
        if not g:
            raise _err(source, k, "empty geometry (null)")
        if not isinstance(g, dict) or g.get("type") not in ("Polygon", "MultiPolygon"):
            gt = g.get("type") if isinstance(g, dict) else g
            raise _err(source, k, f"geometry type {gt!r} is not Polygon or MultiPolygon")
        try:
            geom = shapely.geometry.shape(g)
        except (TypeError, ValueError, AttributeError, IndexError,
                shapely.errors.ShapelyError) as exc:
            raise _err(source, k, f"malformed {g['type']} coordinates ({exc})") from None
        geoms.append(geom)
        p = feat.get("properties")
        props.append(p if isinstance(p, dict) else {})
    members = {k: v for k, v in data.items() if k not in ("type", "features", "crs")}
    return geoms, props, crs, named, members


# --------------------------------------------------------------------------- pyogrio


def _read_ogr(path: Path, source: str) -> tuple[list, list, Any, bool, dict]:
    import pyogrio
    import pyogrio.raw
    from pyogrio import errors as ogr

    try:
        layers = pyogrio.list_layers(path)
        if len(layers) > 1:
            names = ", ".join(str(n) for n in layers[:, 0])
            raise _err(source, None, f"{len(layers)} layers ({names}); give a file with one")
        meta, _, wkb, data = pyogrio.raw.read(path, force_2d=True)
    except (ogr.DataSourceError, ogr.DataLayerError, ogr.FeatureError, ogr.FieldError,
            ogr.GeometryError, ogr.CRSError, OSError) as exc:
        raise _err(source, None, f"cannot read the file ({exc})") from None
    crs, named = None, False
    if meta.get("crs"):
        try:
            crs, named = resolve_crs(meta["crs"], source), True
        except ValueError as e:
            raise _err(source, None, f"unknown CRS {meta['crs']!r} ({e})") from None
    names = [str(n) for n in meta["fields"]]
    geoms, props = [], []
    for k in range(0 if wkb is None else len(wkb)):
        if wkb[k] is None:
            raise _err(source, k, "empty geometry (null)")
        try:
            geom = shapely.from_wkb(wkb[k])
        except shapely.errors.ShapelyError as exc:
            raise _err(source, k, f"unreadable geometry ({exc})") from None
        if not isinstance(geom, shapely.Polygon | shapely.MultiPolygon):
            raise _err(source, k, f"geometry type {geom.geom_type!r} is not Polygon or "
                                  f"MultiPolygon")
        geoms.append(geom)
        props.append({n: _plain(col[k]) for n, col in zip(names, data, strict=True)})
    return geoms, props, crs, named, {}


def _plain(v: Any) -> Any:
    """A field value as a Python scalar; None for NULL (and NaN floats)."""
    if v is None:
        return None
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and math.isnan(v):
        return None
    return v


# --------------------------------------------------------------------------- CRS


def read_layer(path: str | Path, crs: str = "", key: str = "crs") -> Layer:
    """The polygon features of ``path`` (GeoJSON, shapefile, GeoPackage) and the CRS
    of their coordinates (see the module docstring). ``crs``: the config's CRS
    (empty: from the file; ``"model"``: model-plane metres); ``key`` names that
    config key in messages. GeometryError naming the file (and the feature index)
    for an unreadable file, an unknown or contradicting CRS, a format without a CRS,
    and empty or non-polygon geometries. No feature at all is an error."""
    p = Path(path)
    source = str(path)
    if not p.exists():
        raise _err(source, None, "cannot read the file (no such file)")
    is_json = p.suffix.lower() in GEOJSON_SUFFIXES
    geoms, props, fcrs, named, members = (_read_geojson if is_json else _read_ogr)(p, source)
    if not geoms:
        raise _err(source, None, "no features")
    geoms = [shapely.force_2d(g) for g in geoms]
    for k, g in enumerate(geoms):
        if g.is_empty:
            raise _err(source, k, f"empty geometry ({g.geom_type} without coordinates)")
    where = f"{key} = {crs!r}"
    if crs == MODEL:
        if fcrs is not None:
            raise _err(source, None, f"{where} says model-plane metres but the file names "
                                     f"the CRS {_auth(fcrs)}; leave {key} empty to use it")
        return Layer(source, geoms, props, None, key, members)
    if crs:
        try:
            ccrs = resolve_crs(crs, key)
        except ValueError as e:
            raise _err(source, None, str(e)) from None
        if fcrs is not None and not fcrs.equals(ccrs, ignore_axis_order=True):
            raise _err(source, None, f"{where} contradicts the file's CRS {_auth(fcrs)}; "
                                     f"leave {key} empty to use the file's")
        return Layer(source, geoms, props, ccrs, key, members)
    if fcrs is not None:
        return Layer(source, geoms, props, fcrs, "the file", members)
    if named or not is_json:
        hint = (" and the coordinates look like degrees: if they are longitude/latitude "
                f"set {key} = \"EPSG:4326\"") if degree_like(*_xy(geoms)) else ""
        raise _err(source, None, f"no CRS: the file names none{hint}; name the CRS of its "
                                 f"coordinates in {key} (\"model\" for model-plane metres)")
    return Layer(source, geoms, props, resolve_crs("OGC:CRS84", source), "RFC 7946 default",
                 members)


def _auth(crs: Any) -> str:
    auth = crs.to_authority()
    return ":".join(auth) if auth else crs.name


def _xy(geoms: list[Any]) -> tuple[np.ndarray, np.ndarray]:
    c = shapely.get_coordinates(np.asarray(geoms, dtype=object))
    return c[:, 0], c[:, 1]


# --------------------------------------------------------------------------- projection


def _check_units(layer: Layer, basin: tuple[float, float, float, float] | None) -> None:
    x, y = _xy(layer.geometries)
    src = layer.source
    rng = f"x in [{x.min():.6g}, {x.max():.6g}], y in [{y.min():.6g}, {y.max():.6g}]"
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise _err(src, None, "non-finite coordinates")
    if layer.crs is None:
        if basin is None or not degree_like(x, y):
            return
        ext = max(float(x.max() - x.min()), float(y.max() - y.min()))
        side = max(basin[2] - basin[0], basin[3] - basin[1])
        if side > MODEL_GUARD_RATIO * ext:
            raise _err(src, None, f"coordinates look like degrees ({rng}) but are read as "
                                  f"model-plane metres ({layer.crs_name()}), a field "
                                  f"{ext:.3g} m across in a basin {side:.3g} m across: for "
                                  f"longitude/latitude set {layer.crs_from} = \"EPSG:4326\"")
        return
    if layer.crs.is_geographic:
        if not (np.all(np.abs(x) <= 540.0) and np.all(np.abs(y) <= 90.0)):
            raise _err(src, None, f"coordinates outside the longitude/latitude range ({rng}) "
                                  f"for the geographic CRS {layer.crs_name()}: projected "
                                  f"metres? name their CRS in the config")
        return
    if degree_like(x, y):
        raise _err(src, None, f"coordinates look like degrees ({rng}) but the CRS "
                              f"{layer.crs_name()} is in metres: for longitude/latitude "
                              f"name EPSG:4326 (or drop the crs)")


def to_model(layer: Layer, plane: ModelPlane | None,
             basin: tuple[float, float, float, float] | None = None) -> list[Any]:
    """The layer's geometries in the model plane (m): each vertex projected with
    pyproj (always_xy), after the units guard (see the module docstring; ``basin``
    (xmin, ymin, xmax, ymax), m, sizes the guard for model-plane files). ``plane``
    may be None only for a model-plane layer. GeometryError naming the file and the
    feature for a point the projection cannot take."""
    _check_units(layer, basin)
    if layer.crs is None:
        return list(layer.geometries)
    if plane is None:
        raise ValueError(f"{layer.source}: coordinates in {layer.crs_name()} need a model plane")
    arr = np.asarray(layer.geometries, dtype=object)
    out = shapely.transform(arr, lambda x, y: plane.to_model(x, y, layer.crs), interleaved=False)
    c, idx = shapely.get_coordinates(out, return_index=True)
    bad = ~np.isfinite(c).all(axis=1)
    if bad.any():
        k = int(idx[np.flatnonzero(bad)[0]])
        raise _err(layer.source, k, f"a vertex lies outside the model plane "
                                    f"{plane.crs.name} (the projection gives inf)")
    return list(out)
