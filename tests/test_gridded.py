"""Gridded forcing from files: interpolation, grids, vector rotation, free drift.

The bad inputs and the 2-rank identity with file forcing are in
tests/test_forcing_errors.py.
"""

import math

import numpy as np
import pytest
import xarray as xr
from pyproj import CRS, Transformer

from pdem import config
from pdem.floes import FloeSet
from pdem.forcing import Grid, GriddedFlow, UniformFlow, flow_from_config, open_field
from pdem.geometry import field_from_polygons
from pdem.simulation import Simulation

START = "2024-03-01T00:00:00"
HOURS = np.arange(0, 13, 3.0)  # 0 .. 12 h


def linear(a, b, t, c=(1.5, 0.02, -0.03, 2e-5)):
    """A field linear in the grid coordinates and time."""
    return c[0] + c[1] * a + c[2] * b + c[3] * t


def write_lonlat(path, lon, lat, *, names=("u10", "v10"), seam_unwrap=None, packed=False):
    """u = linear(lon_unwrapped, lat, t), v = another linear field; hourly-ish times."""
    lon_u = np.unwrap(np.asarray(lon, float), period=360.0) if seam_unwrap is None \
        else seam_unwrap
    aa, bb = np.meshgrid(lon_u, lat)
    t = HOURS * 3600.0
    u = np.stack([linear(aa, bb, tk) for tk in t])
    v = np.stack([linear(aa, bb, tk, (-2.0, -0.01, 0.05, 1e-5)) for tk in t])
    attrs = {"units": "m s**-1"}
    ds = xr.Dataset(
        {names[0]: (("valid_time", "latitude", "longitude"), u, attrs),
         names[1]: (("valid_time", "latitude", "longitude"), v, attrs)},
        coords={"valid_time": ("valid_time", HOURS,
                               {"units": "hours since 2024-03-01 00:00:00",
                                "calendar": "proleptic_gregorian"}),
                "latitude": ("latitude", np.asarray(lat, float), {"units": "degrees_north"}),
                "longitude": ("longitude", np.asarray(lon, float), {"units": "degrees_east"})})
    enc = {"valid_time": {"dtype": "int64"}}
    if packed:
        for n in names:
            enc[n] = {"dtype": "int16", "scale_factor": 1e-3, "add_offset": 0.0,
                      "_FillValue": -32767}
    ds.to_netcdf(path, encoding=enc)
    return path


def flow_at(path, origin, *, native=True, crs="auto", kind="wind"):
    field = open_field(str(path), kind, start_date=START)
    grid = Grid.from_field(field, crs=crs, origin_lonlat=origin)
    return GriddedFlow(field, grid, native=native)


def lonlat_of(x, y, origin, crs="EPSG:3413"):
    """Independent oracle: model-plane points to (lon, lat) with pyproj."""
    to = Transformer.from_crs(CRS.from_epsg(4326), CRS(crs), always_xy=True)
    back = Transformer.from_crs(CRS(crs), CRS.from_epsg(4326), always_xy=True)
    x0, y0 = to.transform(*origin)
    lon, lat = back.transform(np.asarray(x) + x0, np.asarray(y) + y0)
    return np.asarray(lon), np.asarray(lat)


@pytest.mark.parametrize("case", ["descending_0_360_dateline", "greenwich_seam", "ascending"])
def test_interpolation_is_exact_for_linear_fields_on_lat_lon(tmp_path, case):
    if case == "descending_0_360_dateline":
        lon = np.arange(160.0, 200.01, 0.5)  # 0..360 convention across the dateline
        lat = np.arange(80.0, 70.0 - 0.01, -0.25)  # descending, as ERA5
        origin = (175.0, 74.0)
    elif case == "greenwich_seam":
        lon = np.concatenate([np.arange(340.0, 360.0, 0.5), np.arange(0.0, 20.01, 0.5)])
        lat = np.arange(84.0, 74.0 - 0.01, -0.25)
        origin = (-8.0, 77.0)
    else:
        lon = np.arange(-30.0, 30.01, 1.0)
        lat = np.arange(70.0, 85.01, 0.5)
        origin = (-5.0, 76.0)
    path = write_lonlat(tmp_path / "w.nc", lon, lat)
    flow = flow_at(path, origin)
    rng = np.random.default_rng(3)
    x = rng.uniform(0.0, 150e3, 500)
    y = rng.uniform(0.0, 150e3, 500)
    lo, la = lonlat_of(x, y, origin)
    lon_u = np.unwrap(lon, period=360.0)
    lo = lon_u.min() + np.mod(lo - lon_u.min(), 360.0)  # onto the file's unwrapped axis
    for t in (0.0, 1234.5, 3 * 3600.0, 12 * 3600.0):
        u, v = flow.evaluate(x, y, t)
        np.testing.assert_allclose(u, linear(lo, la, t), rtol=0, atol=1e-12)
        np.testing.assert_allclose(v, linear(lo, la, t, (-2.0, -0.01, 0.05, 1e-5)), rtol=0,
                                   atol=1e-12)


def write_projected(path, x, y, *, crs="EPSG:3413", names=("uas", "vas")):
    aa, bb = np.meshgrid(x, y)
    t = HOURS * 3600.0
    c_u, c_v = (0.5, 2e-6, -3e-6, 1e-5), (-1.0, -1e-6, 4e-6, -2e-5)
    u = np.stack([linear(aa, bb, tk, c_u) for tk in t])
    v = np.stack([linear(aa, bb, tk, c_v) for tk in t])
    cf = CRS(crs).to_cf()
    attrs = {"units": "m s-1", "grid_mapping": "crs"}
    ds = xr.Dataset(
        {names[0]: (("time", "y", "x"), u, attrs), names[1]: (("time", "y", "x"), v, attrs),
         "crs": ((), 0, cf)},
        coords={"time": ("time", HOURS, {"units": "hours since 2024-03-01"}),
                "x": ("x", np.asarray(x, float), {"units": "m",
                                                  "standard_name": "projection_x_coordinate"}),
                "y": ("y", np.asarray(y, float), {"units": "m",
                                                  "standard_name": "projection_y_coordinate"})})
    ds.to_netcdf(path)
    return c_u, c_v


@pytest.mark.parametrize("crs", ["EPSG:3413", "EPSG:3995"])
def test_interpolation_is_exact_for_linear_fields_on_projected_grids(tmp_path, crs):
    origin = (0.0, 80.0)
    to = Transformer.from_crs(CRS.from_epsg(4326), CRS(crs), always_xy=True)
    cx, cy = to.transform(*origin)
    gx = np.arange(cx - 400e3, cx + 400e3, 25e3)
    gy = np.arange(cy + 400e3, cy - 400e3, -25e3)  # descending y, as many polar files
    c_u, c_v = write_projected(tmp_path / "p.nc", gx, gy, crs=crs)
    flow = flow_at(tmp_path / "p.nc", origin)
    assert flow.grid.identity == (crs == "EPSG:3413")  # same CRS: no pyproj per step
    rng = np.random.default_rng(5)
    x = rng.uniform(0.0, 200e3, 400)
    y = rng.uniform(0.0, 200e3, 400)
    m2g = Transformer.from_crs(CRS("EPSG:3413"), CRS(crs), always_xy=True)
    x0, y0 = Transformer.from_crs(CRS.from_epsg(4326), CRS("EPSG:3413"),
                                  always_xy=True).transform(*origin)
    a, b = m2g.transform(x + x0, y + y0)
    for t in (0.0, 777.0, 12 * 3600.0):
        u, v = flow.evaluate(x, y, t)
        np.testing.assert_allclose(u, linear(a, b, t, c_u), rtol=0, atol=1e-12)
        np.testing.assert_allclose(v, linear(a, b, t, c_v), rtol=0, atol=1e-12)


def test_packed_int16_fields_are_decoded(tmp_path):
    lon = np.arange(-10.0, 10.01, 1.0)
    lat = np.arange(82.0, 74.0 - 0.01, -0.5)
    path = write_lonlat(tmp_path / "packed.nc", lon, lat, packed=True)
    raw = xr.open_dataset(path, mask_and_scale=False)
    assert raw["u10"].dtype == np.int16
    flow = flow_at(path, (-2.0, 77.0))
    x = np.linspace(0.0, 50e3, 20)
    lo, la = lonlat_of(x, x, (-2.0, 77.0))
    u, _ = flow.evaluate(x, x, 0.0)
    np.testing.assert_allclose(u, linear(lo, la, 0.0), atol=1e-3)  # the packing's resolution


def uniform_east_file(path, lon, lat, speed=10.0):
    aa, _ = np.meshgrid(lon, lat)
    ds = xr.Dataset(
        {"u10": (("time", "latitude", "longitude"), np.full((2, *aa.shape), speed),
                 {"units": "m s-1", "standard_name": "eastward_wind"}),
         "v10": (("time", "latitude", "longitude"), np.zeros((2, *aa.shape)),
                 {"units": "m s-1", "standard_name": "northward_wind"})},
        coords={"time": ("time", [0.0, 48.0], {"units": "hours since 2024-03-01"}),
                "latitude": ("latitude", lat), "longitude": ("longitude", lon)})
    ds.to_netcdf(path)
    return path


@pytest.mark.parametrize("lon0, direction", [(45.0, (0.0, 1.0)), (-45.0, (1.0, 0.0)),
                                             (-135.0, (0.0, -1.0)), (135.0, (-1.0, 0.0))])
def test_an_eastward_wind_is_rotated_into_model_axes(tmp_path, lon0, direction):
    """EPSG:3413 has its central meridian at 45 W (pointing to -y from the pole). At
    45 E the model's x axis points south, so east is +y; at 45 W east is +x; at 135 W
    (x points north) east is -y; at 135 E east is -x."""
    lon = np.arange(lon0 - 10.0, lon0 + 10.01, 0.5)
    lat = np.arange(70.0, 85.01, 0.25)
    path = uniform_east_file(tmp_path / "east.nc", lon, lat)
    flow = flow_at(path, (lon0, 78.0), native=False)
    u, v = flow.evaluate(np.array([0.0, 5e3]), np.array([0.0, 5e3]), 0.0)
    # rotated at the nodes, then interpolated: |u| is 10 m/s to ~cos(half a cell of
    # meridian convergence) (docs/forcing.md)
    np.testing.assert_allclose(np.hypot(u, v), 10.0, rtol=1e-4)
    np.testing.assert_allclose(u[0] / 10.0, direction[0], atol=2e-3)
    np.testing.assert_allclose(v[0] / 10.0, direction[1], atol=2e-3)
    # ... and a free floe there drifts along that model direction.
    cfg = config.apply_overrides(config.preset("ridging"), [
        "drag.coriolis=false", "time.dt_max=5.0", "domain.walls=[]"])
    sq = np.array([[0.0, 0.0], [2e3, 0.0], [2e3, 2e3], [0.0, 2e3]])
    floes = FloeSet.from_field(field_from_polygons([sq], thickness=1.0))
    sim = Simulation(floes, cfg, wind=flow)
    sim.run(3000.0, progress=False)
    d = np.array([floes.u[0], floes.v[0]]) / math.hypot(floes.u[0], floes.v[0])
    np.testing.assert_allclose(d, direction, atol=5e-3)


def test_a_uniform_wind_file_gives_the_in_memory_trajectories(tmp_path):
    x = np.arange(-200e3, 400e3, 50e3)
    origin = (0.0, 80.0)
    x0, y0 = Transformer.from_crs(CRS.from_epsg(4326), CRS("EPSG:3413"),
                                  always_xy=True).transform(*origin)
    gx, gy = x + x0, x + y0
    shape = (len(HOURS), gy.size, gx.size)
    attrs = {"units": "m s-1", "grid_mapping": "crs"}
    ds = xr.Dataset({"uas": (("time", "y", "x"), np.full(shape, 6.0), attrs),
                     "vas": (("time", "y", "x"), np.full(shape, -8.0), attrs),
                     "crs": ((), 0, CRS("EPSG:3413").to_cf())},
                    coords={"time": ("time", HOURS, {"units": "hours since 2024-03-01"}),
                            "x": ("x", gx, {"units": "m"}), "y": ("y", gy, {"units": "m"})})
    ds.to_netcdf(tmp_path / "uni.nc")
    cfg = config.apply_overrides(config.preset("ridging"), [
        "domain.n_floes=60", "domain.size=[30e3,30e3]", "domain.shrink=0.05", "time.t_end=600",
        "wind.kind=file", f"wind.path={tmp_path / 'uni.nc'}", "wind.speed=0",
        f"geo.start_date={START}", "geo.origin_lonlat=[0.0,80.0]"])
    from pdem import cases

    def trajectory(wind):
        floes = cases.initial_floes(cfg)
        sim = Simulation(floes, cfg, walls=cases.basin_walls(cfg), wind=wind)
        sim.run(600.0, progress=False)
        return floes

    a = trajectory(flow_from_config(cfg.wind, cfg.domain.size, cfg.geo, "wind"))
    b = trajectory(UniformFlow(6.0, -8.0))
    for name in ("x", "y", "u", "v", "theta", "omega"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-12)
    assert np.max(np.hypot(a.u, a.v)) > 0.03  # the wind did move the floes


def test_free_drift_from_a_file_matches_the_analytic_speed(tmp_path):
    lon = np.arange(-50.0, -39.99, 0.5)
    lat = np.arange(85.0, 74.99, -0.5)
    path = uniform_east_file(tmp_path / "east.nc", lon, lat, speed=10.0)
    cfg = config.apply_overrides(config.preset("ridging"), [
        "drag.coriolis=false", "time.dt_max=5.0", "wind.kind=file", f"wind.path={path}",
        "geo.origin_lonlat=[-45.0,80.0]", f"geo.start_date={START}"])
    wind = flow_from_config(cfg.wind, cfg.domain.size, cfg.geo, "wind")
    sq = np.array([[0.0, 0.0], [2e3, 0.0], [2e3, 2e3], [0.0, 2e3]])
    floes = FloeSet.from_field(field_from_polygons([sq], thickness=1.0))
    sim = Simulation(floes, cfg, wind=wind)
    sim.run(40_000.0, progress=False)
    d = cfg.drag
    r = math.sqrt(d.rho_a * d.c_a / (d.rho_w * d.c_w))
    speed = math.hypot(floes.u[0], floes.v[0])
    assert speed == pytest.approx(10.0 * r / (1 + r), rel=5e-3)
    assert floes.u[0] / speed == pytest.approx(1.0, abs=1e-3)  # at 45 W, east is +x


def test_each_rank_box_holds_two_time_slices_of_its_floes_only(tmp_path):
    lon = np.arange(-40.0, 40.01, 0.25)
    lat = np.arange(86.0, 70.0 - 0.01, -0.25)
    path = write_lonlat(tmp_path / "big.nc", lon, lat)
    flow = flow_at(path, (0.0, 78.0))
    x = np.linspace(0.0, 50e3, 30)
    flow.evaluate(x, x, 100.0)
    i0, i1, j0, j1 = flow.box
    cells = (i1 - i0 + 1) * (j1 - j0 + 1)
    assert cells < 0.02 * lon.size * lat.size  # a small box around the floes
    assert len(flow._slices) == 2 and flow.reads == 2
    assert flow.held_bytes == 2 * 2 * 8 * cells  # two slices of u and v, float64
    flow.evaluate(x, x, 200.0)  # the same bracket: nothing read
    assert flow.reads == 2
    flow.evaluate(x, x, 4 * 3600.0)  # the next bracket (3 h, 6 h): the 3 h slice is kept
    assert flow.reads == 3 and len(flow._slices) == 2
    far = x + 300e3  # floes that left the box: it is read again around them
    flow.evaluate(far, far, 4 * 3600.0)
    assert flow.box != (i0, i1, j0, j1) and len(flow._slices) == 2


@pytest.mark.parametrize("crs, origin, fast", [("EPSG:3413", (-6.0, 77.0), True),
                                               ("EPSG:3976", (20.0, -68.0), True),
                                               ("EPSG:3995", (10.0, 80.0), True),
                                               ("EPSG:32633", (15.0, 70.0), False)])
def test_the_numba_polar_stereographic_inverse_agrees_with_pyproj(tmp_path, crs, origin, fast):
    lon = np.arange(-180.0, 180.0, 1.0)  # a global grid: the seam column is closed
    lat = np.arange(-89.5, 90.0, 1.0)
    path = write_lonlat(tmp_path / "g.nc", lon, lat)
    flow = flow_at(path, origin, crs=crs)
    assert (flow.grid._fast is not None) == fast  # UTM falls back to pyproj
    assert flow.grid.axis_a[-1] == 540.0  # a global ring: two turns and the closing node
    rng = np.random.default_rng(9)
    x = rng.uniform(-500e3, 500e3, 2000)
    y = rng.uniform(-500e3, 500e3, 2000)
    a, b = np.empty(2000), np.empty(2000)
    flow.grid.to_grid(x, y, a, b)
    lo, la = lonlat_of(x, y, origin, crs)
    dlon = (a - lo + 180.0) % 360.0 - 180.0
    assert np.abs(dlon).max() < 1e-9 and np.abs(b - la).max() < 1e-9
    lo_win = flow.grid.lon_min  # a 360-degree window centred on the basin
    assert lo_win == pytest.approx(origin[0] - 180.0 + 360.0 * (origin[0] - 180.0 < -180.0))
    assert np.all((a >= lo_win) & (a < lo_win + 360.0))
    u, v = flow.evaluate(x, y, 3600.0)  # the seam interpolates like any other cell
    assert np.all(np.isfinite(u)) and np.all(np.isfinite(v))


def test_wind_and_current_on_one_map_share_the_position_map(tmp_path):
    from pdem.forcing.gridded import sample_pair

    lon = np.arange(-20.0, 20.01, 0.5)
    lat = np.arange(84.0, 74.0 - 0.01, -0.25)
    wind = flow_at(write_lonlat(tmp_path / "w.nc", lon, lat), (-5.0, 77.0), native=False)
    current = flow_at(write_lonlat(tmp_path / "c.nc", lon, lat, names=("uo", "vo")),
                      (-5.0, 77.0), native=False, kind="current")
    assert wind.grid.same_map(current.grid)
    x = np.linspace(0.0, 100e3, 50)
    out = [np.empty(50) for _ in range(4)]
    sample_pair(wind, current, x, x[::-1].copy(), 5000.0, *out)
    np.testing.assert_array_equal(out[0], wind.evaluate(x, x[::-1], 5000.0)[0])
    np.testing.assert_array_equal(out[3], current.evaluate(x, x[::-1], 5000.0)[1])


def test_a_global_grid_box_around_greenwich_stays_small(tmp_path):
    lon = np.arange(0.0, 360.0, 1.0)
    lat = np.arange(60.0, 90.01, 1.0)
    flow = flow_at(write_lonlat(tmp_path / "g.nc", lon, lat), (-8.0, 77.0))
    x = np.linspace(0.0, 400e3, 100)
    u, _ = flow.evaluate(x, x, 0.0)
    i0, i1, _, _ = flow.box
    assert i1 - i0 < 40  # a few tens of degrees, not the whole ring
    assert np.all(np.isfinite(u))


def test_the_uniform_axis_shortcut_finds_the_same_cells_as_binary_search():
    from pdem.kernels.interp import OK, bilinear_in_time

    rng = np.random.default_rng(2)
    ax = -20.0 + 0.25 * np.arange(161)  # uniform, with rounding in the values
    ay = np.arange(74.0, 84.0001, 0.25)
    u0, v0, u1, v1 = (rng.normal(size=(ay.size, ax.size)) for _ in range(4))
    a = np.concatenate([rng.uniform(ax[0], ax[-1], 5000), ax, [ax[-1]]])  # nodes and edges
    b = np.concatenate([rng.uniform(ay[0], ay[-1], 5000), np.resize(ay, ax.size), [ay[-1]]])
    out = []
    for inv in ((0.0, 0.0), (4.0, 4.0)):
        uo, vo = np.empty(a.size), np.empty(a.size)
        assert bilinear_in_time(ax, ay, *inv, 0, 0, u0, v0, u1, v1, 0.3, a, b, a.size,
                                uo, vo) == OK
        out.append((uo, vo))
    np.testing.assert_array_equal(out[0][0], out[1][0])
    np.testing.assert_array_equal(out[0][1], out[1][1])
