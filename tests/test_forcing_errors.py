"""Bad forcing files and settings give clear errors, naming the file and what is wrong.

Each test writes a small valid netCDF file (a latitude/longitude grid around the
basin placed at geo.origin_lonlat = (0, 80), or a projected EPSG:3413 grid),
spoils one thing, and checks the error; positive checks on the valid files make
sure the tests can fail. The last test runs a file-forced case on one rank and
decomposed and compares the bits.
"""

import numpy as np
import pytest
import xarray as xr
from mpi4py import MPI
from pyproj import CRS, Transformer

from pdem import config
from pdem.config import ConfigError
from pdem.forcing import ForcingError, Grid, GriddedFlow, flow_from_config, open_field

START = "2000-01-01T00:00:00"
TIME_UNITS = "seconds since 2000-01-01 00:00:00"
ORIGIN = (0.0, 80.0)  # (lon, lat) of the basin's lower-left corner
LON = np.linspace(-1.0, 3.0, 17)  # 0.25 deg
LAT = np.linspace(79.5, 80.5, 11)  # 0.1 deg
TIMES = np.array([0.0, 3600.0, 7200.0])
TO_3413 = Transformer.from_crs("EPSG:4326", "EPSG:3413", always_xy=True)
X0, Y0 = TO_3413.transform(*ORIGIN)  # the model plane's origin in EPSG:3413
PX = X0 + np.arange(-10e3, 30.1e3, 2e3)
PY = Y0 + np.arange(-10e3, 30.1e3, 2e3)
DIMS = ("time", "latitude", "longitude")


def east(lon, lat, t):
    """Eastward wind (m/s) of the latitude/longitude files: linear in lon, lat and t."""
    return 5.0 + 2.0 * lon + 3.0 * (lat - 80.0) + t / 3600.0


def north(lon, lat, t):
    return -1.0 + 0.5 * lon - 2.0 * (lat - 80.0) - 0.5 * t / 3600.0


def grid_u(x, y, t):
    """Grid-x wind (m/s) of the projected files (x, y in EPSG:3413 metres)."""
    return 3.0 + (x - X0) / 1e4 + 0.5 * (y - Y0) / 1e4 + t / 3600.0


def grid_v(x, y, t):
    return -2.0 + 0.25 * (x - X0) / 1e4 - (y - Y0) / 1e4


def time_coord(times):
    return ("time", np.asarray(times, dtype=np.float64), {"units": TIME_UNITS,
                                                          "calendar": "standard"})


def latlon_dataset(times=TIMES, lon=LON, lat=LAT, names=("u10", "v10"), units="m s-1"):
    """A valid wind file's Dataset on a latitude/longitude grid covering the basin."""
    t, b, a = np.meshgrid(np.asarray(times, dtype=np.float64), lat, lon, indexing="ij")
    return xr.Dataset(
        {names[0]: (DIMS, east(a, b, t), {"units": units}),
         names[1]: (DIMS, north(a, b, t), {"units": units})},
        coords={"time": time_coord(times),
                "latitude": ("latitude", lat, {"units": "degrees_north"}),
                "longitude": ("longitude", lon, {"units": "degrees_east"})})


def projected_dataset(times=TIMES, grid_mapping=True):
    """A valid wind file's Dataset on an EPSG:3413 x/y grid (m) covering the basin."""
    t, y, x = np.meshgrid(np.asarray(times, dtype=np.float64), PY, PX, indexing="ij")
    attrs = {"units": "m/s", **({"grid_mapping": "crs"} if grid_mapping else {})}
    ds = xr.Dataset(
        {"u": (("time", "y", "x"), grid_u(x, y, t), attrs),
         "v": (("time", "y", "x"), grid_v(x, y, t), dict(attrs))},
        coords={"time": time_coord(times),
                "x": ("x", PX, {"units": "m", "standard_name": "projection_x_coordinate"}),
                "y": ("y", PY, {"units": "m", "standard_name": "projection_y_coordinate"})})
    if grid_mapping:
        ds["crs"] = xr.DataArray(np.int32(0), attrs={
            "grid_mapping_name": "polar_stereographic", "crs_wkt": CRS("EPSG:3413").to_wkt()})
    return ds


def write(ds, path):
    ds.to_netcdf(path)
    return path


def flow_of(path, *, missing="error", crs="auto", grid_crs="", kind="wind", start=START, **kw):
    field = open_field(path, kind, start_date=start, **kw)
    grid = Grid.from_field(field, crs=crs, origin_lonlat=ORIGIN, grid_crs=grid_crs)
    return GriddedFlow(field, grid, missing=missing)


def model_xy(lon, lat):
    """Model-plane position (m) of a longitude/latitude, independently of pdem."""
    x, y = TO_3413.transform(np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64))
    return np.atleast_1d(x - X0), np.atleast_1d(y - Y0)


def sample(flow, x, y, t=0.0):
    x = np.atleast_1d(np.asarray(x, dtype=np.float64))
    y = np.atleast_1d(np.asarray(y, dtype=np.float64))
    u, v = np.empty_like(x), np.empty_like(x)
    flow.sample(x, y, t, u, v)
    return u, v


def check_names(excinfo, path):
    msg = str(excinfo.value)
    assert str(path) in msg, msg
    assert excinfo.value.path is not None and str(path) in str(excinfo.value.path)


def east_north_in_model(lon, lat):
    """Model-plane unit vectors of east and north at (lon, lat), by finite differences."""
    x, y = model_xy(lon, lat)
    xe, ye = model_xy(lon + 1e-6, lat)
    xn, yn = model_xy(lon, lat + 1e-6)
    e = np.array([xe[0] - x[0], ye[0] - y[0]])
    n = np.array([xn[0] - x[0], yn[0] - y[0]])
    return e / np.hypot(*e), n / np.hypot(*n)


# ------------------------------------------------------------------ valid files


@pytest.mark.parametrize("t", [0.0, 1800.0, 3600.0, 7200.0])
def test_latlon_file_gives_the_node_value_rotated_into_the_model_plane(tmp_path, t):
    path = write(latlon_dataset(), tmp_path / "wind.nc")
    flow = flow_of(path)
    lon, lat = 0.5, 80.0  # a node (LON[6], LAT[5]), inside the basin
    x, y = model_xy(lon, lat)
    u, v = sample(flow, x, y, t)
    e, n = east_north_in_model(lon, lat)
    expect = east(lon, lat, t) * e + north(lon, lat, t) * n
    np.testing.assert_allclose([u[0], v[0]], expect, rtol=1e-5, atol=1e-5)
    # Speed is kept (to the finite-difference rotation's ~1e-6 rad).
    assert np.hypot(u[0], v[0]) == pytest.approx(np.hypot(east(lon, lat, t),
                                                          north(lon, lat, t)), rel=1e-6)
    # Between nodes and times (the field is linear in lon, lat and t): close to exact.
    lon2, lat2 = np.array([0.1, 0.8, 1.4]), np.array([79.93, 80.02, 80.11])
    u2, v2 = sample(flow, *model_xy(lon2, lat2), t + 100.0 if t < 7200.0 else t)
    assert np.all(np.isfinite(u2)) and np.all(np.isfinite(v2))
    speed = np.hypot(east(lon2, lat2, t), north(lon2, lat2, t))
    np.testing.assert_allclose(np.hypot(u2, v2), speed, rtol=0.02)


def test_projected_file_with_grid_mapping_gives_the_node_value(tmp_path):
    path = write(projected_dataset(), tmp_path / "wind_3413.nc")
    flow = flow_of(path)
    assert flow.field.frame == "grid" and not flow.field.geographic
    xn, yn = PX[7], PY[8]
    u, v = sample(flow, xn - X0, yn - Y0, 1800.0)
    assert u[0] == pytest.approx(grid_u(xn, yn, 1800.0), rel=1e-12)
    assert v[0] == pytest.approx(grid_v(xn, yn, 1800.0), rel=1e-12)
    # A projected grid without grid_mapping is fine once grid_crs is given.
    path2 = write(projected_dataset(grid_mapping=False), tmp_path / "no_mapping.nc")
    u2, v2 = sample(flow_of(path2, grid_crs="EPSG:3413"), xn - X0, yn - Y0, 1800.0)
    assert (u2[0], v2[0]) == pytest.approx((u[0], v[0]), rel=1e-12)


def test_forcing_error_is_a_value_error_with_path_variable_value(tmp_path):
    path = write(latlon_dataset(units="furlongs/fortnight"), tmp_path / "furlongs.nc")
    with pytest.raises(ValueError) as excinfo:
        open_field(path, "wind", start_date=START)
    err = excinfo.value
    assert isinstance(err, ForcingError)
    assert str(err.path) == str(path)
    assert err.variable == "u10" and err.value == "furlongs/fortnight"


# ------------------------------------------------------------- 1. missing variable


def test_no_recognisable_components(tmp_path):
    ds = latlon_dataset(names=("temperature", "pressure"))
    path = write(ds, tmp_path / "no_wind.nc")
    with pytest.raises(ForcingError, match="no wind components found") as excinfo:
        open_field(path, "wind", start_date=START)
    check_names(excinfo, path)
    assert "temperature" in str(excinfo.value) and "u_variable" in str(excinfo.value)
    # u10/v10 are wind names, not current names.
    path2 = write(latlon_dataset(), tmp_path / "wind_only.nc")
    with pytest.raises(ForcingError, match="no current components found") as excinfo:
        open_field(path2, "current", start_date=START)
    check_names(excinfo, path2)
    # Only one of the two components is no pair either.
    path3 = write(latlon_dataset().drop_vars("v10"), tmp_path / "u_only.nc")
    with pytest.raises(ForcingError, match="no wind components found") as excinfo:
        open_field(path3, "wind", start_date=START)
    check_names(excinfo, path3)


def test_configured_variable_that_does_not_exist(tmp_path):
    path = write(latlon_dataset(), tmp_path / "wind.nc")
    with pytest.raises(ForcingError, match=r"variable 'uwind' \(set in the config\) not "
                       r"found; the file has u10, v10") as excinfo:
        open_field(path, "wind", start_date=START, u_name="uwind", v_name="v10")
    check_names(excinfo, path)
    assert excinfo.value.variable == "uwind"
    # The same through the config section.
    cfg = config.apply_overrides(config.Config(), [
        'wind.kind="file"', f'wind.path="{path}"', 'wind.u_variable="u10"',
        'wind.v_variable="vwind"'])
    with pytest.raises(ForcingError, match="'vwind'") as excinfo:
        flow_from_config(cfg.wind, cfg.domain.size, cfg.geo, "wind")
    check_names(excinfo, path)
    # Named explicitly, other names are fine.
    renamed = write(latlon_dataset(names=("wu", "wv")), tmp_path / "renamed.nc")
    flow = flow_of(renamed, u_name="wu", v_name="wv")
    u, v = sample(flow, *model_xy(0.5, 80.0))
    assert np.hypot(u[0], v[0]) == pytest.approx(np.hypot(east(0.5, 80.0, 0.0),
                                                           north(0.5, 80.0, 0.0)), rel=1e-6)


# ---------------------------------------------------------------- 2. unknown units


def test_unknown_units(tmp_path):
    path = write(latlon_dataset(units="furlongs/fortnight"), tmp_path / "furlongs.nc")
    with pytest.raises(ForcingError, match=r"'u10' has units 'furlongs/fortnight', not a "
                       r"velocity pdem knows") as excinfo:
        open_field(path, "wind", start_date=START)
    check_names(excinfo, path)
    ds = latlon_dataset()
    del ds["u10"].attrs["units"]
    path2 = write(ds, tmp_path / "no_units.nc")
    with pytest.raises(ForcingError, match="has units '', not a velocity") as excinfo:
        open_field(path2, "wind", start_date=START)
    check_names(excinfo, path2)
    ds = latlon_dataset()
    ds["v10"].attrs["units"] = "cm s-1"
    path3 = write(ds, tmp_path / "mixed_units.nc")
    with pytest.raises(ForcingError, match="different units") as excinfo:
        open_field(path3, "wind", start_date=START)
    check_names(excinfo, path3)


def test_known_units_are_converted(tmp_path):
    ds = latlon_dataset()
    ds["u10"] = ds["u10"] / 0.01
    ds["v10"] = ds["v10"] / 0.01
    ds["u10"].attrs["units"] = ds["v10"].attrs["units"] = "cm/s"
    path = write(ds, tmp_path / "cm.nc")
    ref = write(latlon_dataset(), tmp_path / "m.nc")
    x, y = model_xy(np.array([0.3, 1.1]), np.array([79.95, 80.07]))
    np.testing.assert_allclose(sample(flow_of(path), x, y, 900.0),
                               sample(flow_of(ref), x, y, 900.0), rtol=1e-12)


# ------------------------------------------------- 3. non-monotonic, duplicated time


@pytest.mark.parametrize(("times", "what"), [([0.0, 7200.0, 3600.0], "not increasing"),
                                             ([0.0, 3600.0, 3600.0], "duplicated")])
def test_bad_time_axis(tmp_path, times, what):
    path = write(latlon_dataset(times=times), tmp_path / "bad_time.nc")
    with pytest.raises(ForcingError, match=f"time is {what} at 2000-01-01 01:00:00") as excinfo:
        open_field(path, "wind", start_date=START)
    check_names(excinfo, path)
    assert excinfo.value.variable == "time"


def test_time_duplicated_across_the_files_of_a_glob(tmp_path):
    a = write(latlon_dataset(times=[0.0, 3600.0]), tmp_path / "wind_a.nc")
    b = write(latlon_dataset(times=[3600.0, 7200.0]), tmp_path / "wind_b.nc")
    with pytest.raises(ForcingError, match="time is duplicated at 2000-01-01 01:00:00 "
                       r"\(after 2000-01-01 01:00:00\)") as excinfo:
        open_field(str(tmp_path / "wind_*.nc"), "wind", start_date=START)
    assert excinfo.value.path == str(b)  # the second file, where the repeat is
    assert str(excinfo.value).startswith(str(b))
    assert str(a) not in str(excinfo.value)


def test_files_of_a_glob_out_of_order(tmp_path):
    write(latlon_dataset(times=[7200.0, 10800.0]), tmp_path / "wind_a.nc")
    b = write(latlon_dataset(times=[0.0, 3600.0]), tmp_path / "wind_b.nc")
    with pytest.raises(ForcingError, match="not increasing") as excinfo:
        open_field(str(tmp_path / "wind_*.nc"), "wind", start_date=START)
    check_names(excinfo, b)


def test_glob_concatenates_along_time_and_interpolates_across_files(tmp_path):
    write(latlon_dataset(times=[0.0, 3600.0]), tmp_path / "wind_a.nc")
    write(latlon_dataset(times=[7200.0, 10800.0]), tmp_path / "wind_b.nc")
    flow = flow_of(str(tmp_path / "wind_*.nc"))
    np.testing.assert_array_equal(flow.field.times, [0.0, 3600.0, 7200.0, 10800.0])
    lon, lat = 0.5, 80.0
    e, n = east_north_in_model(lon, lat)
    for t in (5400.0, 10800.0):  # between the files, and the last time of the second
        u, v = sample(flow, *model_xy(lon, lat), t)
        np.testing.assert_allclose([u[0], v[0]], east(lon, lat, t) * e + north(lon, lat, t) * n,
                                   rtol=1e-5, atol=1e-5)


def test_files_of_a_glob_on_different_grids(tmp_path):
    write(latlon_dataset(times=[0.0, 3600.0]), tmp_path / "wind_a.nc")
    b = write(latlon_dataset(times=[7200.0], lon=LON + 0.1), tmp_path / "wind_b.nc")
    with pytest.raises(ForcingError, match="its grid differs from that of") as excinfo:
        open_field(str(tmp_path / "wind_*.nc"), "wind", start_date=START)
    check_names(excinfo, b)


# ------------------------------------------------------ 4. NaN under an ice floe


def nan_file(tmp_path, lon=0.5, lat=80.0):
    ds = latlon_dataset()
    u = ds["u10"].values.copy()
    u[:, int(np.argmin(abs(LAT - lat))), int(np.argmin(abs(LON - lon)))] = np.nan
    ds["u10"] = (DIMS, u, ds["u10"].attrs)
    return write(ds, tmp_path / "land.nc")


def test_nan_under_a_floe_is_an_error_at_sample_time(tmp_path):
    path = nan_file(tmp_path)
    flow = flow_of(path, missing="error")  # opening reads no values: no error yet
    x, y = model_xy(np.array([0.1, 0.6]), np.array([79.95, 80.05]))  # 2nd: in a NaN cell
    with pytest.raises(ForcingError, match=r"missing value \(NaN\) of u10/v10 under an ice "
                       r"floe at .*missing = 'zero'") as excinfo:
        sample(flow, x, y, 1800.0)
    check_names(excinfo, path)
    assert "lon = 0.6 deg" in str(excinfo.value)
    # A NaN in the box but not under a floe is no error.
    u, v = sample(flow, x[:1], y[:1], 1800.0)
    assert np.isfinite(u[0]) and np.isfinite(v[0])


@pytest.mark.parametrize(("value", "shown"), [(np.inf, "+inf"), (-np.inf, "-inf")])
@pytest.mark.parametrize("component", ["u10", "v10"])
def test_infinite_value_under_a_floe_is_reported_as_infinite(tmp_path, value, shown,
                                                             component):
    """An inf in the file is no NaN: the message says which value and component it is."""
    ds = latlon_dataset()
    a = ds[component].values.copy()
    a[2, int(np.argmin(abs(LAT - 80.0))), int(np.argmin(abs(LON - 0.5)))] = value  # t = 2 h
    ds[component] = (DIMS, a, ds[component].attrs)
    path = write(ds, tmp_path / "inf.nc")
    flow = flow_of(path, missing="error")
    x, y = model_xy(np.array([0.1, 0.6]), np.array([79.95, 80.05]))  # 2nd: in the inf cell
    u_ok, v_ok = sample(flow, x, y, 1800.0)  # slices 0 and 1 are finite: no error
    with pytest.raises(ForcingError, match=rf"non-finite value \{shown} of {component} under "
                       r"an ice floe at .*time 2000-01-01 02:00:00.*missing = 'zero'") as excinfo:
        sample(flow, x, y, 5400.0)  # between 1 h and 2 h: the inf has weight
    check_names(excinfo, path)
    msg = str(excinfo.value)
    assert "NaN" not in msg and "lon = 0.6 deg" in msg
    assert excinfo.value.variable == component and excinfo.value.value == value
    with pytest.warns(UserWarning, match=r"missing or infinite values \(1 \+-inf\) of u10/v10"):
        sample(flow_of(path, missing="zero"), x, y, 5400.0)
    # before the inf has weight the values are those of the clean file, bit for bit
    ref_u, ref_v = sample(flow_of(write(latlon_dataset(), tmp_path / "ok.nc")), x, y, 1800.0)
    assert u_ok.tobytes() == ref_u.tobytes() and v_ok.tobytes() == ref_v.tobytes()


def test_nan_under_a_floe_reads_as_zero_with_a_warning(tmp_path):
    path = nan_file(tmp_path)
    flow = flow_of(path, missing="zero")
    node = model_xy(0.5, 80.0)
    x = np.concatenate([model_xy(0.6, 80.05)[0], node[0]])
    y = np.concatenate([model_xy(0.6, 80.05)[1], node[1]])
    with pytest.warns(UserWarning, match=f"{path}: .*missing values of u10/v10.*taken as 0 m/s"):
        u, v = sample(flow, x, y, 0.0)
    assert np.all(np.isfinite(u)) and np.all(np.isfinite(v))
    assert np.hypot(u[1], v[1]) < 1e-6  # at the NaN node itself: 0 m/s
    assert np.hypot(u[0], v[0]) > 1.0


# ---------------------------------------------------- 5. domain not covered by the grid


def test_floes_outside_the_grid(tmp_path):
    path = write(latlon_dataset(lon=LON[7:]), tmp_path / "east_only.nc")  # lon 0.75 .. 3
    flow = flow_of(path)
    x, y = model_xy(np.array([1.0, 0.1]), np.array([80.0, 80.0]))  # the 2nd is west of it
    with pytest.raises(ForcingError, match=r"lies outside the grid .*does not cover the "
                       r"domain") as excinfo:
        sample(flow, x, y)  # the first sample of the run
    check_names(excinfo, path)
    assert "model (x, y) = (1339" in str(excinfo.value)  # the floe at lon 0.1
    u, v = sample(flow, x[:1], y[:1])  # inside: fine
    assert np.isfinite(u[0]) and np.isfinite(v[0])


def test_floe_drifting_out_of_the_grid(tmp_path):
    path = write(latlon_dataset(), tmp_path / "wind.nc")
    flow = flow_of(path)
    sample(flow, *model_xy(0.5, 80.0))
    # Later: one floe inside the grid but outside the held box, one beyond the grid.
    x, y = model_xy(np.array([2.8, 3.5]), np.array([80.0, 80.0]))
    with pytest.raises(ForcingError, match="lies outside the grid") as excinfo:
        sample(flow, x, y)
    check_names(excinfo, path)
    assert "lon = 3.5 deg" in str(excinfo.value)
    with pytest.raises(ForcingError, match="lies outside the grid"):  # north of the grid
        sample(flow, *model_xy(0.5, 80.6))


def test_basin_outside_the_grid_from_the_config(tmp_path):
    path = write(latlon_dataset(), tmp_path / "wind.nc")
    cfg = config.apply_overrides(config.Config(), [
        'wind.kind="file"', f'wind.path="{path}"', "geo.origin_lonlat=[20.0, 80.0]"])
    flow = flow_from_config(cfg.wind, cfg.domain.size, cfg.geo, "wind")
    with pytest.raises(ForcingError, match="does not cover the domain") as excinfo:
        sample(flow, [50e3], [50e3])
    check_names(excinfo, path)


# ------------------------------------------------------------ 6. u and v grids differ


def test_u_and_v_on_transposed_grids(tmp_path):
    ds = latlon_dataset()
    ds["v10"] = ds["v10"].transpose("time", "longitude", "latitude")
    path = write(ds, tmp_path / "transposed.nc")
    with pytest.raises(ForcingError, match="u and v must share one grid") as excinfo:
        open_field(path, "wind", start_date=START)
    check_names(excinfo, path)
    assert excinfo.value.variable == "v10"


def test_u_and_v_on_different_latitudes(tmp_path):
    ds = latlon_dataset()
    lat2 = np.linspace(79.5, 80.5, 21)
    t, b, a = np.meshgrid(TIMES, lat2, LON, indexing="ij")
    ds = ds.drop_vars("v10").assign_coords(lat2=("lat2", lat2))
    ds["v10"] = (("time", "lat2", "longitude"), north(a, b, t), {"units": "m s-1"})
    path = write(ds, tmp_path / "two_latitudes.nc")
    with pytest.raises(ForcingError, match="u and v must share one grid") as excinfo:
        open_field(path, "wind", start_date=START)
    check_names(excinfo, path)
    assert "lat2" in str(excinfo.value)


# ------------------------------------------------------------------- 7. CRS


def test_projected_grid_without_a_crs(tmp_path):
    path = write(projected_dataset(grid_mapping=False), tmp_path / "no_mapping.nc")
    field = open_field(path, "wind", start_date=START)
    with pytest.raises(ForcingError, match=r"projected grid without a CRS.*grid_crs") as excinfo:
        Grid.from_field(field, crs="auto", origin_lonlat=ORIGIN)
    check_names(excinfo, path)


def test_unresolvable_crs(tmp_path):
    path = write(projected_dataset(grid_mapping=False), tmp_path / "no_mapping.nc")
    field = open_field(path, "wind", start_date=START)
    with pytest.raises(ForcingError, match="grid_crs: cannot resolve the CRS 'EPSG:999999'"):
        Grid.from_field(field, crs="auto", origin_lonlat=ORIGIN, grid_crs="EPSG:999999")
    # A grid_mapping in the file that pyproj cannot read: the error names the file.
    ds = projected_dataset()
    ds["crs"].attrs = {"grid_mapping_name": "no_such_projection"}
    bad = write(ds, tmp_path / "bad_mapping.nc")
    with pytest.raises(ForcingError, match="cannot resolve the CRS") as excinfo:
        flow_of(bad)
    check_names(excinfo, bad)
    # The model plane: unknown, or not projected.
    latlon = write(latlon_dataset(), tmp_path / "wind.nc")
    with pytest.raises(ForcingError, match=r"geo\.crs: cannot resolve the CRS 'EPSG:999999'"):
        flow_of(latlon, crs="EPSG:999999")
    with pytest.raises(ForcingError, match=r"geo\.crs: the model plane must be a projected CRS"):
        flow_of(latlon, crs="EPSG:4326")
    cfg = config.apply_overrides(config.Config(), [
        'wind.kind="file"', f'wind.path="{latlon}"', 'geo.crs="not a crs"'])
    with pytest.raises(ForcingError, match=r"geo\.crs: cannot resolve the CRS 'not a crs'"):
        flow_from_config(cfg.wind, cfg.domain.size, cfg.geo, "wind")


# ----------------------------------------------------------- 8. time outside the file


@pytest.mark.parametrize("t", [7200.5, 1e6, -1.0])
def test_time_outside_the_file_is_an_error_not_an_extrapolation(tmp_path, t):
    path = write(latlon_dataset(), tmp_path / "wind.nc")
    flow = flow_of(path)
    x, y = model_xy(0.5, 80.0)
    sample(flow, x, y, 7200.0)  # the last time itself is inside
    with pytest.raises(ForcingError, match=r"outside the file's time range 2000-01-01 "
                       r"00:00:00 \.\. 2000-01-01 02:00:00 \(0 \.\. 7200 s after "
                       r"geo.start_date\): pdem does not extrapolate") as excinfo:
        sample(flow, x, y, t)
    check_names(excinfo, path)
    assert excinfo.value.value == t


def test_start_date_shifts_the_time_axis(tmp_path):
    """Every ISO 8601 form that config validation accepts is read the same way."""
    path = write(latlon_dataset(), tmp_path / "wind.nc")
    for start, shift in [("2000-01-01T01:00:00", 3600.0), ("2000-01-01T01", 3600.0),
                         ("2000-01-01 01:00", 3600.0), ("2000-01-01T00:00:00Z", 0.0),
                         ("2000-01-01T02:00:00+01:00", 3600.0), ("2000-01-01", 0.0),
                         ("2000-01-01T00:00:00.5", 0.5)]:
        config.apply_overrides(config.Config(), [f'geo.start_date="{start}"'])  # valid
        field = open_field(path, "wind", start_date=start)
        np.testing.assert_allclose(field.times, TIMES - shift, atol=1e-6, err_msg=start)
    flow = flow_of(path, start="2000-01-01T01:00:00")
    with pytest.raises(ForcingError, match="outside the file's time range"):
        sample(flow, *model_xy(0.5, 80.0), 3601.0)


# --------------------------------------------------------------------- 9. config


def test_file_kind_needs_a_path():
    with pytest.raises(ConfigError, match=r"wind\.path") as excinfo:
        config.apply_overrides(config.Config(), ['wind.kind="file"'])
    assert excinfo.value.key == "wind.path"
    with pytest.raises(ConfigError, match=r"current\.path"):
        config.apply_overrides(config.Config(), ['current.kind="file"'])


@pytest.mark.parametrize("start", ["next tuesday", "2000-13-01T00:00:00", "01/02/2000", ""])
def test_bad_start_date(start):
    with pytest.raises(ConfigError, match=r"geo\.start_date") as excinfo:
        config.apply_overrides(config.Config(), [f'geo.start_date="{start}"'])
    assert excinfo.value.key == "geo.start_date"


def test_forcing_file_that_does_not_exist(tmp_path):
    missing = tmp_path / "no_such_wind.nc"
    cfg = config.apply_overrides(config.Config(), ['wind.kind="file"', f'wind.path="{missing}"'])
    with pytest.raises(ForcingError, match="no such forcing file") as excinfo:
        flow_from_config(cfg.wind, cfg.domain.size, cfg.geo, "wind")
    check_names(excinfo, missing)
    pattern = str(tmp_path / "era5_*.nc")  # a glob that matches nothing
    with pytest.raises(ForcingError, match="no such forcing file") as excinfo:
        open_field(pattern, "wind", start_date=START)
    assert pattern in str(excinfo.value)
    not_netcdf = tmp_path / "wind.nc"
    not_netcdf.write_text("not a netCDF file\n")
    with pytest.raises(ForcingError, match="cannot open as netCDF") as excinfo:
        open_field(not_netcdf, "wind", start_date=START)
    check_names(excinfo, not_netcdf)


def test_file_forcing_from_the_config(tmp_path):
    path = write(latlon_dataset(), tmp_path / "wind.nc")
    cfg = config.apply_overrides(config.Config(), [
        'wind.kind="file"', f'wind.path="{path}"', "domain.size=[20e3, 20e3]"])
    flow = flow_from_config(cfg.wind, cfg.domain.size, cfg.geo, "wind")
    x, y = np.array([0.0, 10e3, 20e3]), np.array([0.0, 10e3, 20e3])
    np.testing.assert_array_equal(sample(flow, x, y, 1000.0), sample(flow_of(path), x, y, 1000.0))


# ------------------------------------------------------------------------ MPI


def write_run_wind(path):
    """A wind over the 20 km basin at (0, 80): varying in space and time, 15-25 m/s."""
    times = np.array([0.0, 150.0, 300.0, 450.0])
    t, b, a = np.meshgrid(times, LAT, LON, indexing="ij")
    u = 18.0 + 4.0 * (a - 0.75) + 30.0 * (b - 80.0) + 6.0 * t / 300.0
    v = -8.0 + 3.0 * (a - 0.75) - 10.0 * (b - 80.0) - 4.0 * t / 300.0
    ds = xr.Dataset({"u10": (DIMS, u, {"units": "m s-1"}), "v10": (DIMS, v, {"units": "m s-1"})},
                    coords={"time": time_coord(times), "latitude": LAT, "longitude": LON})
    return write(ds, path)


STATE = ("x", "y", "theta", "u", "v", "omega")


@pytest.mark.mpi
def test_file_forced_run_is_bitwise_the_same_on_any_number_of_ranks(comm, mpi_tmp_path):
    import pdem
    from pdem import experiments

    rank = comm.Get_rank()
    wind = mpi_tmp_path / "wind.nc"
    if rank == 0:
        write_run_wind(wind)
    comm.Barrier()
    cfg = config.apply_overrides(config.Config(), [
        "domain.n_floes=60", "domain.size=[20e3, 20e3]", "domain.shrink=0.05",
        'domain.walls=["left", "right", "bottom", "top"]', 'wind.kind="file"',
        f'wind.path="{wind}"', "geo.origin_lonlat=[0.0, 80.0]", 'geo.crs="auto"',
        "time.t_end=300", "time.dt=1.0", "time.diagnostics_interval=50",
        "output.snapshot_interval=300", "parallel.debug=true"])
    one = mpi_tmp_path / f"one_rank_{rank}.h5"
    rec_one = experiments.run(cfg, comm=MPI.COMM_SELF, output=one, overwrite=True)
    many = mpi_tmp_path / "decomposed.h5"
    rec_many = experiments.run(cfg, comm=comm, output=many, overwrite=True)
    comm.Barrier()
    a, b = pdem.open_output(one), pdem.open_output(many)
    assert a.attrs["n_ranks"] == 1 and b.attrs["n_ranks"] == comm.Get_size()
    np.testing.assert_array_equal(a.time.values, [0.0, 300.0])
    np.testing.assert_array_equal(b.time.values, a.time.values)
    for name in STATE:
        np.testing.assert_array_equal(b[name].values, a[name].values, err_msg=name)
    for r1, rp in zip(rec_one, rec_many, strict=True):
        for key in ("time", "step", "dt", "n_contacts", "n_wall_contacts"):
            assert rp[key] == r1[key], key
        assert rp["kinetic_energy"] == pytest.approx(r1["kinetic_energy"], rel=1e-12)
    # The wind did move the floes, and by different amounts (it varies in space).
    drift = np.hypot(a.x.values[-1] - a.x.values[0], a.y.values[-1] - a.y.values[0])
    assert drift.min() > 5.0, drift.min()
    assert drift.max() - drift.min() > 1.0
    assert rec_one[-1]["kinetic_energy"] > 0.0
    comm.Barrier()
