"""Geo-referenced floe input (issue 16): the model plane, polygon files in
longitude/latitude or any CRS, the units guard, MultiPolygon parents, per-feature
thickness and velocity, shapefile and GeoPackage, and domain.layout = "file".

Oracles: pyproj and shapely directly (areas, positions), the forcing's Grid (the
same plane), the analytic meridian convergence of polar stereographic projections.
"""

import json
from pathlib import Path

import numpy as np
import pyogrio.raw
import pyproj
import pytest
import shapely
from mpi4py import MPI
from pyproj import CRS, Transformer

from pdem import cases
from pdem import config as C
from pdem.floefile import field_from_file
from pdem.forcing.grid import Grid
from pdem.forcing.reader import open_field
from pdem.geo import ModelPlane
from pdem.geometry import FloeField, GeometryError, field_from_geojson

ROOT = Path(__file__).resolve().parents[1]
ORIGIN = (-6.0, 77.0)  # the reanalysis preset's
BASIN = (0.0, 0.0, 150e3, 150e3)


def plane(origin=ORIGIN, crs="auto"):
    return ModelPlane.from_config(C.Geo(crs=crs, origin_lonlat=origin))


def oracle_xy(lon, lat, origin=ORIGIN, crs="EPSG:3413"):
    """Model-plane x, y by pyproj alone."""
    t = Transformer.from_crs(CRS.from_epsg(4326), CRS(crs), always_xy=True)
    x0, y0 = t.transform(*origin)
    x, y = t.transform(np.asarray(lon, float), np.asarray(lat, float))
    return np.asarray(x) - x0, np.asarray(y) - y0


def write_geojson(path, geoms, props=None, **members):
    feats = [{"type": "Feature", "properties": (props[k] if props else {}),
              "geometry": g} for k, g in enumerate(geoms)]
    path.write_text(json.dumps({"type": "FeatureCollection", **members, "features": feats}))
    return path


def ring(lon0, lat0, dlon=0.1, dlat=0.05):
    return [[lon0, lat0], [lon0 + dlon, lat0], [lon0 + dlon, lat0 + dlat], [lon0, lat0 + dlat],
            [lon0, lat0]]


def lonlat_floes():
    """Three floes near the basin centre (-1.7 E, 77.06 N): a quadrilateral, a concave
    L (split into convex elements) and a MultiPolygon of two parts."""
    sq = ring(-2.0, 77.0)
    ell = [[-1.8, 77.0], [-1.6, 77.0], [-1.6, 77.1], [-1.7, 77.1], [-1.7, 77.05],
           [-1.8, 77.05], [-1.8, 77.0]]
    multi = [[ring(-1.5, 77.0, 0.05, 0.03)], [ring(-1.4, 77.05, 0.08, 0.02)]]
    return [{"type": "Polygon", "coordinates": [sq]},
            {"type": "Polygon", "coordinates": [ell]},
            {"type": "MultiPolygon", "coordinates": multi}]


PROPS = [{"thickness": 2.0, "u": 0.1, "v": 0.0}, {"name": "L"}, {"thickness": 0.5, "u": 0.0,
                                                                  "v": -0.2}]


def floe_areas(field: FloeField) -> np.ndarray:
    return np.bincount(field.floe_id, weights=field.areas())


# ------------------------------------------------------------------ the model plane


def test_plane_is_the_forcing_grids_plane_to_the_bit():
    """Same geo settings: the plane's x/y are the forcing Grid's, lat/lon grid and
    projected grid, and its axes are the Grid's rotation at the nodes."""
    wind = open_field(str(ROOT / "forcing/era5_wind_fram.nc"), "wind",
                      start_date="2024-03-01T00:00:00")
    grid = Grid.from_field(wind, crs="auto", origin_lonlat=ORIGIN)
    p = plane()
    assert (p.x0, p.y0) == (grid.shift_x, grid.shift_y)
    lon, lat = np.meshgrid(grid.axis_a[10:20], grid.axis_b[5:12])
    gx, gy = grid.model_xy(lon, lat)
    px, py = p.to_model(lon, lat)
    np.testing.assert_array_equal(px, gx)
    np.testing.assert_array_equal(py, gy)
    ex, ey, nx, ny = grid.rotation(10, 19, 5, 11)
    for mine, ref in zip(p.axes(lon, lat), (ex, ey, nx, ny), strict=True):
        np.testing.assert_array_equal(mine, ref)
    # and back: the grid's map of model points is the plane's inverse
    a, b = np.empty(px.size), np.empty(px.size)
    grid.to_grid(px.ravel(), py.ravel(), a, b)
    lo, la = p.to_lonlat(px.ravel(), py.ravel())
    np.testing.assert_allclose(a, np.mod(lo - grid.lon_min, 360) + grid.lon_min, atol=1e-9)
    np.testing.assert_allclose(b, la, atol=1e-9)

    proj = open_field(str(ROOT / "forcing/projected_wind_3413.nc"), "wind",
                      start_date="2024-03-01T00:00:00")
    pgrid = Grid.from_field(proj, crs="auto", origin_lonlat=ORIGIN)
    xg, yg = np.meshgrid(pgrid.axis_a[:5], pgrid.axis_b[:4])
    gx, gy = pgrid.model_xy(xg, yg)
    px, py = p.to_model(xg, yg, "EPSG:3413")
    np.testing.assert_array_equal(px, gx)
    np.testing.assert_array_equal(py, gy)


@pytest.mark.parametrize("origin, crs, name", [((-6.0, 77.0), "auto", "EPSG:3413"),
                                               ((140.0, -66.0), "auto", "EPSG:3976"),
                                               ((10.0, 75.0), "EPSG:3995", "EPSG:3995")])
def test_plane_maps_lonlat_as_pyproj_and_back(origin, crs, name):
    p = plane(origin, crs)
    assert p.crs == CRS(name)
    lon = origin[0] + np.linspace(-3, 3, 7)
    lat = origin[1] + np.linspace(-1, 1, 7)
    x, y = p.to_model(lon, lat)
    ox, oy = oracle_xy(lon, lat, origin, name)
    np.testing.assert_array_equal(x, ox)
    np.testing.assert_array_equal(y, oy)
    assert p.to_model(*origin) == (0.0, 0.0)
    lo, la = p.to_lonlat(x, y)
    np.testing.assert_allclose(lo, lon, atol=1e-9)
    np.testing.assert_allclose(la, lat, atol=1e-9)


def test_east_and_north_turn_with_the_meridian_convergence():
    """Polar stereographic north (lon0 = -45): north points to the pole, at angle
    -(lon - lon0) from +y; east is north turned clockwise by 90 degrees."""
    p = plane()
    lon = np.array([-45.0, -6.0, 20.0, 100.0])
    lat = np.array([70.0, 77.0, 80.0, 85.0])
    ex, ey, nx, ny = p.axes(lon, lat)
    d = np.radians(lon + 45.0)
    np.testing.assert_allclose(nx, -np.sin(d), atol=1e-6)
    np.testing.assert_allclose(ny, np.cos(d), atol=1e-6)
    np.testing.assert_allclose(ex, np.cos(d), atol=1e-6)
    np.testing.assert_allclose(ey, np.sin(d), atol=1e-6)
    u, v = p.vectors_to_model(lon, lat, np.full(4, 0.3), np.full(4, 0.4))
    # the forcing's one-sided step of 1e-4 degree: axes orthogonal to ~4e-7
    np.testing.assert_allclose(np.hypot(u, v), 0.5, rtol=1e-6)


def test_plane_config_errors():
    with pytest.raises(C.ConfigError, match=r"geo.crs.*unknown CRS"):
        plane(crs="EPSG:999999")
    with pytest.raises(C.ConfigError, match=r"geo.crs.*must be a projected CRS"):
        plane(crs="EPSG:4326")


# ------------------------------------------------------------------ floes from lon/lat


def test_lonlat_floe_areas_are_those_of_pyproj_and_shapely(tmp_path):
    path = write_geojson(tmp_path / "floes.geojson", lonlat_floes(), PROPS)
    ff = field_from_file(path, plane(), bounds=BASIN)
    f = ff.field
    oracle = []
    for g in lonlat_floes():
        polys = [g["coordinates"]] if g["type"] == "Polygon" else g["coordinates"]
        for rings in polys:
            lon, lat = np.asarray(rings[0]).T
            oracle.append(shapely.Polygon(np.stack(oracle_xy(lon, lat), axis=1)))
    areas = floe_areas(f)
    assert len(areas) == 4
    np.testing.assert_allclose(areas, [q.area for q in oracle], rtol=1e-9, atol=0)
    # 0.1 deg x 0.05 deg at 77 N: its geodesic area on WGS 84 (pyproj.Geod) times the
    # plane's areal scale there (pyproj's projection factors; true scale at 70 N), about
    # 13.5 km^2, not the 0.005 m^2 of degrees read as metres
    lon, lat = np.asarray(lonlat_floes()[0]["coordinates"][0]).T
    geodesic = abs(pyproj.Geod(ellps="WGS84").polygon_area_perimeter(lon, lat)[0])
    scale = pyproj.Proj("EPSG:3413").get_factors(lon[:4].mean(), lat[:4].mean()).areal_scale
    assert areas[0] == pytest.approx(geodesic * scale, rel=1e-4)
    for k, q in enumerate(oracle):
        w = f.areas()[f.floe_id == k]
        cx = np.sum(f.mass_properties()["cx"][f.floe_id == k] * w) / w.sum()
        assert cx == pytest.approx(q.centroid.x, rel=1e-9)
    assert (np.bincount(f.floe_id) > 1)[1]  # the concave L is split into convex pieces
    assert f.bounds == BASIN


def test_multipolygon_parts_are_floes_of_one_parent(tmp_path):
    path = write_geojson(tmp_path / "floes.geojson", lonlat_floes(), PROPS)
    f = field_from_file(path, plane(), bounds=BASIN).field
    assert f.n_floes == 4
    per_floe_parent = {int(i): int(p) for i, p in zip(f.floe_id, f.parent, strict=True)}
    assert per_floe_parent == {0: 0, 1: 1, 2: 2, 3: 2}
    assert FloeField((0, 0, 1, 1), [0, 3], [[0, 0], [1, 0], [0, 1]], 1.0, [0]).parent[0] == 0


def test_thickness_and_velocity_properties(tmp_path):
    path = write_geojson(tmp_path / "floes.geojson", lonlat_floes(), PROPS)
    p = plane()
    ff = field_from_file(path, p, thickness=1.25, bounds=BASIN)
    f = ff.field
    assert list(np.unique(f.thickness[f.floe_id == 0])) == [2.0]
    assert list(np.unique(f.thickness[f.floe_id == 1])) == [1.25]
    assert list(np.unique(f.thickness[f.parent == 2])) == [0.5]
    # u east, v north rotated into model axes at each floe's centroid: the analytic
    # polar stereographic rotation by lon + 45 degrees
    c = shapely.centroid(shapely.polygons([f.polygon(i) for i in range(f.n)]))
    for i in range(f.n):
        k = f.floe_id[i]
        sel = f.floe_id == k
        cx = np.sum(shapely.get_x(c)[sel] * f.areas()[sel]) / f.areas()[sel].sum()
        cy = np.sum(shapely.get_y(c)[sel] * f.areas()[sel]) / f.areas()[sel].sum()
        lon, _ = p.to_lonlat(cx, cy)
        d = np.radians(lon + 45.0)
        ue, vn = PROPS[f.parent[i]].get("u", 0.0), PROPS[f.parent[i]].get("v", 0.0)
        assert ff.u[i] == pytest.approx(ue * np.cos(d) - vn * np.sin(d), abs=1e-7)
        assert ff.v[i] == pytest.approx(ue * np.sin(d) + vn * np.cos(d), abs=1e-7)
    assert ff.u[f.floe_id == 1].tolist() == [0.0] * int((f.floe_id == 1).sum())
    floes = ff.floes(density=900.0)
    np.testing.assert_array_equal(floes.u, ff.u)
    np.testing.assert_array_equal(floes.mass, 900.0 * f.areas() * f.thickness)


def test_projected_and_model_plane_files(tmp_path):
    """A file in the model's own CRS: positions shifted, velocities unrotated. A
    model-plane file: today's field_from_geojson, bit for bit."""
    p = plane()
    xy = np.array([[20e3, 30e3], [25e3, 30e3], [25e3, 36e3], [20e3, 36e3]])
    g = {"type": "Polygon", "coordinates": [(xy + np.array([p.x0, p.y0])).tolist()]}
    legacy = {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::3413"}}
    path = write_geojson(tmp_path / "proj.geojson", [g], [{"u": 0.2, "v": 0.1}], crs=legacy)
    ff = field_from_file(path, p, bounds=BASIN)
    assert "EPSG:3413 (from the file)" in ff.crs
    np.testing.assert_allclose(ff.field.verts, xy, rtol=0, atol=1e-9)
    assert ff.u.tolist() == [0.2] and ff.v.tolist() == [0.1]
    # the same coordinates named by the config instead of the file
    path2 = write_geojson(tmp_path / "proj2.geojson", [g], [{}])
    ff2 = field_from_file(path2, p, crs="EPSG:3413", bounds=BASIN)
    np.testing.assert_array_equal(ff2.field.verts, ff.field.verts)

    sq = [[0, 0], [10, 0], [10, 10], [0, 10], [0, 0]]
    ell = [[10, 0], [30, 0], [30, 20], [20, 20], [20, 10], [10, 10], [10, 0]]
    model = write_geojson(tmp_path / "model.geojson",
                          [{"type": "Polygon", "coordinates": [r]} for r in (sq, ell)],
                          [{"thickness": 2.5, "u": 1.0, "v": 2.0}, {}])
    old = field_from_geojson(model, thickness=1.5)
    new = field_from_file(model, None, crs="model", thickness=1.5)
    for name in ("offsets", "verts", "thickness", "floe_id", "edge_i", "edge_j", "edge_p0",
                 "edge_p1"):
        np.testing.assert_array_equal(getattr(new.field, name), getattr(old, name))
    assert new.u[new.field.floe_id == 0].tolist() == [1.0]


# ------------------------------------------------------------------ the units guard


def test_degrees_read_as_metres_are_refused(tmp_path):
    geoms = lonlat_floes()
    legacy = {"type": "EPSG", "properties": {"code": 3413}}
    path = write_geojson(tmp_path / "deg_in_3413.geojson", geoms, crs=legacy)
    with pytest.raises(GeometryError, match=r"deg_in_3413.geojson: coordinates look like "
                                            r"degrees .* EPSG:3413 \(from the file\) is in "
                                            r"metres"):
        field_from_file(path, plane(), bounds=BASIN)
    path = write_geojson(tmp_path / "deg.geojson", geoms)
    with pytest.raises(GeometryError, match=r"deg.geojson: coordinates look like degrees .* "
                                            r"EPSG:3413 \(from domain.floe_crs\)"):
        field_from_file(path, plane(), crs="EPSG:3413", bounds=BASIN)
    with pytest.raises(GeometryError, match=r"deg.geojson: coordinates look like degrees .*"
                                            r"model-plane metres .* in a basin 1.5e\+05 m"):
        field_from_file(path, None, crs="model", bounds=BASIN)
    # the reverse: projected metres in a file without a crs member (RFC 7946: lon/lat)
    p = plane()
    xy = np.array([[20e3, 30e3], [25e3, 30e3], [25e3, 36e3], [20e3, 36e3], [20e3, 30e3]])
    shifted = (xy + np.array([p.x0, p.y0])).tolist()
    metres = write_geojson(tmp_path / "metres.geojson",
                           [{"type": "Polygon", "coordinates": [shifted]}])
    with pytest.raises(GeometryError, match=r"metres.geojson: coordinates outside the "
                                            r"longitude/latitude range .*RFC 7946 default"):
        field_from_file(metres, p, bounds=BASIN)


def test_a_shapefile_without_crs_is_refused(tmp_path):
    path = tmp_path / "noprj.shp"
    geoms = [shapely.Polygon(ring(-2.0, 77.0)[:-1])]
    with pytest.warns(UserWarning, match="'crs' was not provided"):
        pyogrio.raw.write(path, shapely.to_wkb(np.asarray(geoms, dtype=object)),
                          [np.array([1.0])], ["thickness"], driver="ESRI Shapefile",
                          geometry_type="Polygon")
    with pytest.raises(GeometryError, match=r"noprj.shp: no CRS: the file names none and the "
                                            r"coordinates look like degrees"):
        field_from_file(path, plane(), bounds=BASIN)
    ff = field_from_file(path, plane(), crs="EPSG:4326", bounds=BASIN)
    assert ff.field.n == 1


# ------------------------------------------------------------------ shapefile, GeoPackage


@pytest.mark.parametrize("driver, suffix", [("ESRI Shapefile", ".shp"), ("GPKG", ".gpkg")])
def test_shapefile_and_geopackage_give_the_geojson_field(tmp_path, driver, suffix):
    src = write_geojson(tmp_path / "floes.geojson", lonlat_floes(), PROPS)
    ref = field_from_file(src, plane(), bounds=BASIN)
    geoms = [shapely.geometry.shape(g) for g in lonlat_floes()]
    cols = [np.array([p.get(k, np.nan) for p in PROPS]) for k in ("thickness", "u", "v")]
    cols[1][1] = cols[2][1] = np.nan  # the L has no velocity: NULL
    path = tmp_path / f"floes{suffix}"
    pyogrio.raw.write(path, shapely.to_wkb(np.asarray(geoms, dtype=object)), cols,
                      ["thickness", "u", "v"], driver=driver, crs="EPSG:4326",
                      geometry_type="MultiPolygon", promote_to_multi=True)
    got = field_from_file(path, plane(), bounds=BASIN)
    assert got.crs.startswith("EPSG:4326 (from the file)")
    f, r = got.field, ref.field
    np.testing.assert_allclose(floe_areas(f), floe_areas(r), rtol=1e-12)
    np.testing.assert_array_equal(np.unique(f.parent), np.unique(r.parent))
    for k in range(r.n_floes):
        assert f.thickness[f.floe_id == k][0] == r.thickness[r.floe_id == k][0]
        assert f.parent[f.floe_id == k][0] == r.parent[r.floe_id == k][0]
        assert got.u[f.floe_id == k][0] == pytest.approx(ref.u[r.floe_id == k][0], abs=1e-15)
        assert got.v[f.floe_id == k][0] == pytest.approx(ref.v[r.floe_id == k][0], abs=1e-15)


def test_a_geopackage_of_two_layers_is_refused(tmp_path):
    path = tmp_path / "two.gpkg"
    wkb = shapely.to_wkb(np.asarray([shapely.Polygon(ring(-2.0, 77.0)[:-1])], dtype=object))
    for layer in ("a", "b"):
        pyogrio.raw.write(path, wkb, [], [], driver="GPKG", crs="EPSG:4326", layer=layer,
                          geometry_type="Polygon", append=layer == "b")
    with pytest.raises(GeometryError, match=r"two.gpkg: 2 layers \(a, b\)"):
        field_from_file(path, plane(), bounds=BASIN)


# ------------------------------------------------------------------ bad input


def bad_cases():
    ok = {"type": "Polygon", "coordinates": [ring(-2.0, 77.0)]}
    return [
        ([ok, None], {}, r"feature 1: empty geometry"),
        ([ok, {"type": "Polygon", "coordinates": []}], {}, r"feature 1: empty geometry"),
        ([{"type": "LineString", "coordinates": [[-2, 77], [-1, 77]]}], {},
         r"feature 0: geometry type 'LineString' is not Polygon or MultiPolygon"),
        ([{"type": "Point", "coordinates": [-2, 77]}], {}, r"feature 0: geometry type 'Point'"),
        ([ok, {"type": "Polygon", "coordinates": [ring(-2.0, 77.0), ring(-1.98, 77.01, 0.01,
                                                                         0.01)]}],
         {}, r"feature 1: polygon has 1 hole"),
        ([ok, {"type": "Polygon", "coordinates": [ring(-1.95, 77.0)]}], {},
         r"feature 0: overlaps feature 1"),
        ([{"type": "MultiPolygon", "coordinates": [[ring(-1.5, 77.0)], [ring(-1.45, 77.0)]]}],
         {}, r"feature 0 \(part 0\): overlaps feature 0 \(part 1\)"),
        ([ok], {"crs": {"type": "name", "properties": {"name": "EPSG:999999"}}},
         r"unknown CRS 'EPSG:999999'"),
        ([ok], {"crs": {"type": "link", "properties": {"href": "x"}}}, r"unknown CRS: crs member"),
        ([ok], {"crs": None}, r"no CRS: the file names none and the coordinates look like "
                              r"degrees"),
        ([{"type": "Polygon", "coordinates": [ring(40.0, 60.0)]}], {},
         r"feature 0: lies entirely outside the basin \[0, 150000\] x \[0, 150000\] m"),
        ([], {}, r"no features"),
    ]


@pytest.mark.parametrize("k", range(len(bad_cases())))
def test_bad_files_name_the_file_and_feature(tmp_path, k):
    geoms, members, msg = bad_cases()[k]
    path = write_geojson(tmp_path / f"bad{k}.geojson", geoms, **members)
    with pytest.raises(GeometryError, match=rf"bad{k}\.geojson: .*{msg}"):
        field_from_file(path, plane(), bounds=BASIN)


def test_bad_properties_and_unreadable_files(tmp_path):
    g = [{"type": "Polygon", "coordinates": [ring(-2.0, 77.0)]}]
    for props, msg in (({"thickness": "thick"}, "property thickness = 'thick' is not a finite"),
                       ({"thickness": -1.0}, "thickness must be positive"),
                       ({"u": 0.1}, "property u given without v"),
                       ({"v": True}, "property v = True is not a finite number")):
        path = write_geojson(tmp_path / "props.geojson", g, [props])
        with pytest.raises(GeometryError, match=rf"props.geojson: feature 0: {msg}"):
            field_from_file(path, plane(), bounds=BASIN)
    (tmp_path / "broken.geojson").write_text("{not json")
    with pytest.raises(GeometryError, match=r"broken\.geojson: cannot read GeoJSON"):
        field_from_file(tmp_path / "broken.geojson", plane())
    (tmp_path / "broken.shp").write_bytes(b"not a shapefile")
    with pytest.raises(GeometryError, match=r"broken\.shp: cannot read the file"):
        field_from_file(tmp_path / "broken.shp", plane())
    with pytest.raises(GeometryError, match=r"missing\.gpkg: cannot read the file"):
        field_from_file(tmp_path / "missing.gpkg", plane())
    path = write_geojson(tmp_path / "both.geojson", g,
                         crs={"type": "name", "properties": {"name": "EPSG:4326"}})
    with pytest.raises(GeometryError, match=r"both.geojson: domain.floe_crs = 'EPSG:3413' "
                                            r"contradicts the file's CRS EPSG:4326"):
        field_from_file(path, plane(), crs="EPSG:3413")
    with pytest.raises(GeometryError, match=r"both.geojson: domain.floe_crs = 'model' says "
                                            r"model-plane metres but the file names"):
        field_from_file(path, plane(), crs="model")
    assert field_from_file(path, plane(), crs="EPSG:4326", bounds=BASIN).field.n == 1


# ------------------------------------------------------------------ the config


def file_config(path, *more):
    return C.apply_overrides(C.preset("reanalysis"), ["domain.layout=file",
                                                      f"domain.floe_file={path}", *more])


def test_layout_file_through_set_and_initial_floes(tmp_path):
    path = write_geojson(tmp_path / "floes.geojson", lonlat_floes(), PROPS)
    cfg = file_config(path, "ice.thickness=0.8")
    assert cfg.domain.layout == "file" and cfg.domain.floe_crs == ""
    floes = cases.initial_floes(cfg)
    ref = field_from_file(path, plane(), thickness=0.8, bounds=BASIN)
    np.testing.assert_array_equal(floes.area, ref.field.areas())
    np.testing.assert_array_equal(floes.u, ref.u)
    np.testing.assert_array_equal(floes.v, ref.v)
    assert floes.h[floes.floe_id == 1][0] == 0.8
    assert floes.mass.tolist() == (cfg.ice.rho_i * floes.area * floes.h).tolist()
    # the CRS from the config: the same file as metres is refused by the guard
    with pytest.raises(GeometryError, match="look like degrees"):
        cases.initial_floes(file_config(path, "domain.floe_crs=EPSG:3413"))


def test_layout_file_config_errors(tmp_path):
    with pytest.raises(C.ConfigError, match=r'domain.floe_file = "" .*non-empty when '
                                            r'domain.layout = "file"'):
        C.apply_overrides(C.Config(), ["domain.layout=file"])
    with pytest.raises(C.ConfigError, match=r'domain.floe_crs = "EPSG:999999" is out of range'):
        C.apply_overrides(C.Config(), ["domain.floe_crs=EPSG:999999"])
    with pytest.raises(C.ConfigError, match=r"needs contact.design_floe_size"):
        C.apply_overrides(C.preset("reanalysis_soft"), ["domain.layout=file",
                                                        "domain.floe_file=x.geojson"])
    cfg = C.apply_overrides(C.Config(), ["domain.layout=file", "domain.floe_file=f.shp",
                                         "domain.floe_crs=model"])
    assert C.loads(C.dump(cfg)) == cfg


def test_a_bad_floe_file_is_bad_input_exit_2(tmp_path, capsys):
    from pdem.cli import guarded

    path = write_geojson(tmp_path / "floes.geojson", lonlat_floes(),
                         crs={"type": "EPSG", "properties": {"code": 3413}})
    cfg = file_config(path)
    value, status = guarded(lambda: cases.initial_floes(cfg), prog="pdem")
    assert (value, status) == (None, 2)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "floes.geojson: coordinates look like degrees" in err[0]


@pytest.mark.mpi
def test_floes_from_lonlat_move_the_same_on_any_number_of_ranks(comm, mpi_tmp_path):
    """A field of lon/lat floes with file velocities, colliding: 1 rank and P ranks
    give the same bits."""
    from pdem.experiments import run

    path = mpi_tmp_path / "grid.geojson"
    if comm.Get_rank() == 0:
        geoms, props = [], []
        for i in range(6):
            for j in range(4):
                geoms.append({"type": "Polygon",
                              "coordinates": [ring(-2.2 + 0.1 * i, 76.96 + 0.05 * j, 0.09,
                                                   0.045)]})
                props.append({"u": 0.3 if i % 2 == 0 else -0.3, "v": 0.0})
        write_geojson(path, geoms, props)
    comm.Barrier()
    cfg = C.apply_overrides(C.preset("reanalysis_soft"), [
        "domain.layout=file", f"domain.floe_file={path}", "contact.design_floe_size=3000",
        "wind.kind=uniform", "current.kind=uniform", "time.t_end=1200",
        "time.diagnostics_interval=200"])
    ref = run(cfg, comm=MPI.COMM_SELF)
    got = run(cfg, comm=comm)
    assert max(r["n_contacts"] for r in ref) > 0, "no collision: the test exercises nothing"
    assert got == ref
