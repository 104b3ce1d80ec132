# make: python forcing/make_samples.py
"""Write the small synthetic forcing files in ``forcing/`` (deterministic, no network).

Four CF-1.8 netCDF-4 files, each laid out like the real product it stands in for, so
that the gridded reader meets the same quirks it will meet in real downloads:

``era5_wind_fram.nc``
    ERA5-like hourly 10 m wind (``u10``, ``v10``) over Fram Strait / Greenland Sea on
    the 0.25 degree ERA5 grid, dims ``(valid_time, latitude, longitude)``; latitude
    descending (84 -> 74), longitude in 0..360 crossing the Greenwich seam (340 ..
    359.75 then 0 .. 20), packed int16 with ``scale_factor``/``add_offset`` and
    ``_FillValue = -32767`` as in the netCDF files of the old CDS.
``cmems_current_fram.nc``
    CMEMS-like daily surface current (``uo``, ``vo``), dims ``(time, depth, latitude,
    longitude)``, three depth levels, latitude ascending, longitude in -180..180,
    float32 with ``NaN`` over land (a "Svalbard" box and a strip along Greenland).
``projected_wind_3413.nc``
    6-hourly wind (``uas``, ``vas``) on a 25 km x/y grid in EPSG:3413 (NSIDC polar
    stereographic north) with a CF ``crs`` grid-mapping variable; the components are
    along the grid x/y axes, not eastward/northward.
``uniform_wind_3413.nc``
    The same layout with a uniform, steady wind u = 6.0, v = -8.0 m/s, exact in
    float64, for the test that compares a file-driven run with an in-memory field.

The wind pattern of the first and third files is the same analytic field: a
cyclonic low (about 15 m/s at its radius of maximum wind) moving east along 78 N
from 15 W to 15 E over the 48 h, on top of an 8 m/s northerly jet along the strait.

Run it from anywhere; it writes next to itself and prints the sizes. Running it again
gives the same bytes: no history or date attributes, fixed compression settings.
"""

import datetime
import math
from pathlib import Path

import numpy as np
import pyproj
import xarray as xr

HERE = Path(__file__).resolve().parent
T0 = "2024-03-01 00:00:00"
DAY0_1950 = float((datetime.date(2024, 3, 1) - datetime.date(1950, 1, 1)).days)  # 27088

# Region of the samples (degrees): Fram Strait and the Greenland Sea.
LON_W, LON_E, LAT_S, LAT_N = -20.0, 20.0, 74.0, 84.0

EARTH_RADIUS = 6_371_000.0  # m, only for the analytic field (a sphere is plenty)
LOW_LAT, LOW_LON0, LOW_LON1 = 78.0, -15.0, 15.0  # track of the low, deg, over 48 h
LOW_RADIUS = 300_000.0  # m, radius of maximum wind
LOW_VMAX = 15.0  # m/s at LOW_RADIUS
JET_SPEED, JET_LON, JET_WIDTH = 8.0, -3.0, 10.0  # northerly jet along the strait (deg)
TRACK_HOURS = 48.0

COMPRESS = {"zlib": True, "complevel": 4, "shuffle": True}


# --------------------------------------------------------------------------- field
def synoptic_wind(lon_deg, lat_deg, hours):
    """Eastward and northward 10 m wind (m/s) of the analytic pattern.

    ``lon_deg`` in any convention, ``hours`` since 2024-03-01 00:00; arrays broadcast.
    """
    lon = (np.asarray(lon_deg, dtype=float) + 180.0) % 360.0 - 180.0
    lat = np.asarray(lat_deg, dtype=float)
    h = np.asarray(hours, dtype=float)
    lon_c = LOW_LON0 + (LOW_LON1 - LOW_LON0) * h / TRACK_HOURS
    # local east/north distances (m) from the centre of the low
    dx = EARTH_RADIUS * np.cos(np.radians(LOW_LAT)) * np.radians(lon - lon_c)
    dy = EARTH_RADIUS * np.radians(lat - LOW_LAT)
    # stream function psi = -A exp(-r^2 / 2L^2): counter-clockwise (cyclonic) flow
    # with speed A r / L^2 exp(-r^2 / 2L^2), largest (LOW_VMAX) at r = L
    a = LOW_VMAX * LOW_RADIUS * math.exp(0.5)
    g = a / LOW_RADIUS**2 * np.exp(-(dx**2 + dy**2) / (2.0 * LOW_RADIUS**2))
    u = -dy * g
    v = dx * g - JET_SPEED * np.exp(-(((lon - JET_LON) / JET_WIDTH) ** 2))
    return u, v


# --------------------------------------------------------------------------- helpers
def _time(dim, values, units, dtype, calendar="proleptic_gregorian", **attrs):
    """A CF time coordinate stored as given, already encoded (letting xarray encode
    datetimes would rewrite the units string, e.g. drop the " 00:00:00")."""
    return (dim, np.asarray(values).astype(dtype),
            {"standard_name": "time", "units": units, "calendar": calendar, **attrs})


def _no_fill(ds, names):
    for name in names:
        ds[name].encoding["_FillValue"] = None


def _pack_int16(data):
    """ERA5-style int16 packing: ``scale_factor``, ``add_offset``; -32767 is the fill."""
    lo, hi = float(np.min(data)), float(np.max(data))
    offset = 0.5 * (lo + hi)
    scale = (hi - lo) / (2 * 32766) or 1.0
    return {"dtype": "int16", "scale_factor": scale, "add_offset": offset,
            "_FillValue": np.int16(-32767), **COMPRESS}


def _write(ds, name):
    path = HERE / name
    ds.to_netcdf(path, format="NETCDF4", engine="netcdf4")
    return path


# --------------------------------------------------------------------------- 1: ERA5
#: ERA5's attributes of the variables the samples carry (GRIB parameter ids as the CDS).
ERA5_ATTRS = {
    "u10": {"long_name": "10 metre U wind component", "units": "m s**-1",
            "standard_name": "eastward_wind", "GRIB_paramId": 165, "GRIB_shortName": "10u"},
    "v10": {"long_name": "10 metre V wind component", "units": "m s**-1",
            "standard_name": "northward_wind", "GRIB_paramId": 166, "GRIB_shortName": "10v"},
    "t2m": {"long_name": "2 metre temperature", "units": "K",
            "standard_name": "air_temperature", "GRIB_paramId": 167, "GRIB_shortName": "2t"},
}


def _era5_lat_lon(region):
    """ERA5's 0.25 degree grid over region: latitude descending, longitudes in 0..360
    crossing the Greenwich seam (360 + west .. 359.75, then 0 .. east)."""
    lon_w, lon_e, lat_s, lat_n = region
    lat = np.linspace(lat_n, lat_s, round((lat_n - lat_s) / 0.25) + 1)
    lon = np.concatenate([np.arange(360.0 + lon_w, 360.0, 0.25),
                          np.arange(0.0, lon_e + 1e-9, 0.25)])
    return lat, lon


def _era5_write(filename, lat, lon, hours, data, title, comment):
    """An ERA5-like file: the variables of `data` (name -> (time, lat, lon) array, with
    ERA5_ATTRS) packed int16 as the old CDS's netCDF, dims (valid_time, latitude,
    longitude), hours since T0."""
    dims = ("valid_time", "latitude", "longitude")
    ds = xr.Dataset(
        {name: (dims, values, ERA5_ATTRS[name]) for name, values in data.items()},
        coords={
            "valid_time": _time("valid_time", hours, f"hours since {T0}", "int64",
                                long_name="time"),
            "latitude": ("latitude", lat, {"units": "degrees_north", "standard_name": "latitude",
                                           "long_name": "latitude",
                                           "stored_direction": "decreasing"}),
            "longitude": ("longitude", lon, {"units": "degrees_east",
                                             "standard_name": "longitude",
                                             "long_name": "longitude"}),
        },
        attrs={
            "Conventions": "CF-1.8",
            "institution": "European Centre for Medium-Range Weather Forecasts",
            "source": "synthetic ERA5-like sample made by forcing/make_samples.py",
            "title": title,
            "comment": comment,
        },
    )
    _no_fill(ds, ["valid_time", "latitude", "longitude"])
    for name, values in data.items():
        ds[name].encoding.update(_pack_int16(values))
        ds[name].encoding["chunksizes"] = (1, lat.size, lon.size)
    return _write(ds, filename)


def era5_wind(region=(LON_W, LON_E, LAT_S, LAT_N), every_hours=1, filename="era5_wind_fram.nc",
              title="ERA5-like hourly 10 m wind, Fram Strait (synthetic)"):
    lon_w, lon_e = region[0], region[1]
    lat, lon = _era5_lat_lon(region)
    hours = np.arange(0, 48, every_hours, dtype=float)
    u, v = synoptic_wind(lon[None, None, :], lat[None, :, None], hours[:, None, None])
    assert np.all(np.abs(u) < 25) and np.all(np.abs(v) < 25)
    return _era5_write(filename, lat, lon, hours, {"u10": u, "v10": v}, title,
                       "Analytic field: a cyclonic low moving east along 78N plus an 8 m/s "
                       f"northerly jet; 0.25 deg grid, longitudes {360 + lon_w:g}..359.75 "
                       f"then 0..{lon_e:g}.")


# --------------------------------------------------------------------------- 2: CMEMS
def cmems_current(region=(LON_W, LON_E, LAT_S, LAT_N), filename="cmems_current_fram.nc",
                  n_days=3):
    lon_w, lon_e, lat_s, lat_n = region
    lat = np.linspace(lat_s, lat_n, round((lat_n - lat_s) / 0.5) + 1)  # ascending, 0.5 deg
    lon = np.linspace(lon_w, lon_e, round((lon_e - lon_w) / 0.5) + 1)  # -180..180
    depth = np.array([0.494, 5.078, 10.0])  # m
    days = np.arange(n_days, dtype=float)
    la, lo = lat[None, None, :, None], lon[None, None, None, :]
    dz = depth[None, :, None, None]
    day = days[:, None, None, None]
    decay = np.exp(-dz / 50.0)
    # East Greenland Current: ~0.3 m/s southward near 12 W, slightly stronger each day
    egc = 0.3 * (1.0 + 0.05 * day) * np.exp(-(((lo + 12.0) / 4.0) ** 2))
    # West Spitsbergen Current: ~0.1 m/s northward near 8 E
    wsc = 0.1 * np.exp(-(((lo - 8.0) / 3.0) ** 2)) * (la < 80.5)
    vo = (-egc + wsc) * decay
    # weak eastward drift varying with latitude
    uo = (0.03 * np.sin(np.radians(18.0 * (la - 74.0))) + 0.01 * day) * decay + 0.0 * lo
    vo = vo + 0.0 * la
    land = ((la >= 76.5) & (la <= 80.0) & (lo >= 12.0) & (lo <= 20.0)) | (
        (lo < -17.0) & (la < 80.0))
    land = np.broadcast_to(land, uo.shape)
    uo = np.where(land, np.nan, uo).astype(np.float32)
    vo = np.where(land, np.nan, vo).astype(np.float32)
    dims = ("time", "depth", "latitude", "longitude")
    common = {"units": "m s-1", "unit_long": "Meters per second",
              "valid_min": np.float32(-5.0), "valid_max": np.float32(5.0)}
    ds = xr.Dataset(
        {
            "uo": (dims, uo, {"standard_name": "eastward_sea_water_velocity",
                              "long_name": "Eastward velocity", **common}),
            "vo": (dims, vo, {"standard_name": "northward_sea_water_velocity",
                              "long_name": "Northward velocity", **common}),
        },
        coords={
            "time": _time("time", DAY0_1950 + days, "days since 1950-01-01", "float64",
                          calendar="gregorian", long_name="Time", axis="T"),
            "depth": ("depth", depth.astype(np.float32),
                      {"standard_name": "depth", "long_name": "Depth", "units": "m",
                       "positive": "down", "axis": "Z"}),
            "latitude": ("latitude", lat.astype(np.float32),
                         {"standard_name": "latitude", "long_name": "Latitude",
                          "units": "degrees_north", "axis": "Y", "step": np.float32(0.5)}),
            "longitude": ("longitude", lon.astype(np.float32),
                          {"standard_name": "longitude", "long_name": "Longitude",
                           "units": "degrees_east", "axis": "X", "step": np.float32(0.5)}),
        },
        attrs={
            "Conventions": "CF-1.8",
            "institution": "Mercator Ocean International",
            "source": "synthetic CMEMS-like sample made by forcing/make_samples.py",
            "title": "CMEMS-like daily mean surface current, Fram Strait (synthetic)",
            "comment": "Analytic field: southward East Greenland Current near 12W, weak "
                       "northward West Spitsbergen Current near 8E, exp(-z/50 m) decay; "
                       "NaN over land (Svalbard box, strip along Greenland).",
        },
    )
    _no_fill(ds, ["time", "depth", "latitude", "longitude"])
    for name in ("uo", "vo"):
        ds[name].encoding.update({"dtype": "float32", "_FillValue": np.float32(np.nan),
                                  **COMPRESS})
    return _write(ds, filename)


# --------------------------------------------------------------------------- 3, 4: EPSG:3413
CRS_3413 = pyproj.CRS("EPSG:3413")
LON0_3413 = -45.0  # straight_vertical_longitude_from_pole


def _crs_variable():
    attrs = {
        "grid_mapping_name": "polar_stereographic",
        "straight_vertical_longitude_from_pole": LON0_3413,
        "latitude_of_projection_origin": 90.0,
        "standard_parallel": 70.0,
        "false_easting": 0.0,
        "false_northing": 0.0,
        "semi_major_axis": 6378137.0,
        "inverse_flattening": 298.257223563,
        "long_name": "NSIDC Sea Ice Polar Stereographic North",
        "crs_wkt": CRS_3413.to_wkt(),
        "epsg_code": "EPSG:3413",
    }
    return xr.DataArray(np.int32(0), attrs=attrs)


def _region_box_3413(step=25_000.0):
    """EPSG:3413 x/y box (m, multiples of ``step``) that covers the lon/lat region."""
    to_xy = pyproj.Transformer.from_crs("EPSG:4326", CRS_3413, always_xy=True)
    s = np.linspace(0.0, 1.0, 201)
    edge_lon = np.concatenate([LON_W + (LON_E - LON_W) * s, np.full_like(s, LON_E),
                               LON_E - (LON_E - LON_W) * s, np.full_like(s, LON_W)])
    edge_lat = np.concatenate([np.full_like(s, LAT_S), LAT_S + (LAT_N - LAT_S) * s,
                               np.full_like(s, LAT_N), LAT_N - (LAT_N - LAT_S) * s])
    x, y = to_xy.transform(edge_lon, edge_lat)
    return (math.floor(x.min() / step) * step, math.ceil(x.max() / step) * step,
            math.floor(y.min() / step) * step, math.ceil(y.max() / step) * step)


def _xy_coords(x, y):
    return {
        "x": ("x", x, {"standard_name": "projection_x_coordinate", "long_name": "x",
                       "units": "m", "axis": "X"}),
        "y": ("y", y, {"standard_name": "projection_y_coordinate", "long_name": "y",
                       "units": "m", "axis": "Y"}),
    }


GRID_COMMENT = ("Components along the EPSG:3413 grid x and y axes (not eastward/northward): "
                "uas is the component along +x, vas along +y.")


def _grid_wind_dataset(x, y, hours, uas, vas, dtype, title, comment, extra_coords=None):
    dims = ("time", "y", "x")
    var_attrs = {"units": "m s-1", "grid_mapping": "crs", "comment": GRID_COMMENT}
    coords = {"time": _time("time", hours, f"hours since {T0}", "int32", long_name="time",
                            axis="T"),
              **_xy_coords(x, y), **(extra_coords or {})}
    ds = xr.Dataset(
        {
            "uas": (dims, uas.astype(dtype),
                    {"long_name": "near-surface wind component along grid x", **var_attrs}),
            "vas": (dims, vas.astype(dtype),
                    {"long_name": "near-surface wind component along grid y", **var_attrs}),
            "crs": _crs_variable(),
        },
        coords=coords,
        attrs={"Conventions": "CF-1.8",
               "source": "synthetic sample made by forcing/make_samples.py",
               "title": title, "comment": comment},
    )
    if extra_coords:
        for name in ("uas", "vas"):
            ds[name].attrs["coordinates"] = " ".join(extra_coords)
    _no_fill(ds, ["time", "x", "y", *(extra_coords or {})])
    for name in ("uas", "vas"):
        ds[name].encoding.update({"dtype": dtype, "_FillValue": None, **COMPRESS})
    return ds


def projected_wind():
    x0, x1, y0, y1 = _region_box_3413()
    x = np.arange(x0, x1 + 1.0, 25_000.0)
    y = np.arange(y0, y1 + 1.0, 25_000.0)
    hours = np.arange(0.0, 48.0 + 1.0, 6.0)
    to_ll = pyproj.Transformer.from_crs(CRS_3413, "EPSG:4326", always_xy=True)
    lon2, lat2 = to_ll.transform(*np.meshgrid(x, y))
    ue, vn = synoptic_wind(lon2[None], lat2[None], hours[:, None, None])
    # EPSG:3413: x = rho sin(lon - lon0), y = -rho cos(lon - lon0), so the unit vectors
    # are east = (cos a, sin a), north = (-sin a, cos a) with a = lon - lon0 (conformal:
    # meridians are straight lines through the pole, the ellipsoid does not change this)
    a = np.radians(lon2 - LON0_3413)[None]
    uas = ue * np.cos(a) - vn * np.sin(a)
    vas = ue * np.sin(a) + vn * np.cos(a)
    latlon = {
        "lat": (("y", "x"), lat2.astype(np.float32),
                {"standard_name": "latitude", "long_name": "latitude", "units": "degrees_north"}),
        "lon": (("y", "x"), lon2.astype(np.float32),
                {"standard_name": "longitude", "long_name": "longitude",
                 "units": "degrees_east"}),
    }
    ds = _grid_wind_dataset(
        x, y, hours, uas, vas, "float32",
        "6-hourly near-surface wind on the EPSG:3413 25 km grid, Fram Strait (synthetic)",
        "The analytic pattern of era5_wind_fram.nc (a low moving east along 78N plus an "
        "8 m/s northerly jet) evaluated at the grid points and rotated onto the grid axes. "
        f"Grid box computed with pyproj from lon {LON_W:g}..{LON_E:g}, lat {LAT_S:g}..{LAT_N:g}.",
        extra_coords=latlon,
    )
    return _write(ds, "projected_wind_3413.nc")


def uniform_wind():
    # 21 x 21 points, 25 km spacing (a 500 km square) around the default basin origin
    # geo.origin_lonlat = (0 E, 80 N) -> (786 km, -786 km), also covering Fram Strait
    x = np.arange(600_000.0, 1_100_000.0 + 1.0, 25_000.0)
    y = np.arange(-1_000_000.0, -500_000.0 + 1.0, 25_000.0)
    hours = np.arange(0.0, 48.0 + 1.0, 6.0)
    shape = (hours.size, y.size, x.size)
    ds = _grid_wind_dataset(
        x, y, hours, np.full(shape, 6.0), np.full(shape, -8.0), "float64",
        "Uniform steady wind u = 6, v = -8 m/s on a small EPSG:3413 grid (synthetic)",
        "Spatially and temporally uniform: uas = 6.0, vas = -8.0 m/s exactly (float64, no "
        "packing), for the test comparing a file-driven run with an in-memory uniform field.",
    )
    return _write(ds, "uniform_wind_3413.nc")


#: The wider region of the `fram_strait` case (drivers/fram_strait.py): both coasts of
#: the strait, NE Greenland west of 20 W and all of Svalbard, 3-hourly wind.
WIDE = (-35.0, 35.0, 72.0, 86.0)


# --------------------------------------------------------------------------- 5: winter
#: The fram_winter case's forcing (issue 19, drivers/fram_winter.py): 10 m wind and 2 m
#: air temperature over the NE Greenland coast, 3-hourly for four days. Two lows in
#: turn, each growing and fading as sin^2 over its life (hours, latitude, start and end
#: longitude of its track): the first along 78 N brings easterlies over the box and
#: presses the pack on the coast, the second along 80.5 N westerlies that open it.
WINTER = (-32.0, 4.0, 75.0, 83.0)
WINTER_HOURS = 96.0
WINTER_LOWS = ((0.0, 60.0, 78.0, -25.0, 5.0), (36.0, 96.0, 80.5, -30.0, 0.0))
#: Air temperature: -22 degC at 78 N, 1 K colder per degree north, and 0.5 K per m/s
#: of southerly wind (warm air advected from the south), so -34 .. -12 degC: freezing
#: throughout (sea water freezes at -1.8 degC).
WINTER_T0_C, WINTER_T_LAT, WINTER_T_ADVECT = -22.0, 1.0, 0.5


def winter_wind(lon_deg, lat_deg, hours):
    """Eastward and northward 10 m wind (m/s) of the winter sample: the lows of
    WINTER_LOWS (the synoptic_wind low, weighted sin^2 over each one's life) and the
    northerly jet of synoptic_wind."""
    lon = (np.asarray(lon_deg, dtype=float) + 180.0) % 360.0 - 180.0
    lat = np.asarray(lat_deg, dtype=float)
    h = np.asarray(hours, dtype=float)
    u = np.zeros(np.broadcast_shapes(lon.shape, lat.shape, h.shape))
    v = np.zeros_like(u)
    a = LOW_VMAX * LOW_RADIUS * math.exp(0.5)
    for t0, t1, lat_c, lon0, lon1 in WINTER_LOWS:
        s = np.clip((h - t0) / (t1 - t0), 0.0, 1.0)
        weight = np.sin(np.pi * s) ** 2
        lon_c = lon0 + (lon1 - lon0) * s
        dx = EARTH_RADIUS * np.cos(np.radians(lat_c)) * np.radians(lon - lon_c)
        dy = EARTH_RADIUS * np.radians(lat - lat_c)
        g = weight * a / LOW_RADIUS**2 * np.exp(-(dx**2 + dy**2) / (2.0 * LOW_RADIUS**2))
        u = u - dy * g
        v = v + dx * g
    v = v - JET_SPEED * np.exp(-(((lon - JET_LON) / JET_WIDTH) ** 2))
    return u, v


def winter_temperature(lat_deg, v_north):
    """2 m air temperature (K) of the winter sample from latitude and northward wind."""
    return 273.15 + WINTER_T0_C - WINTER_T_LAT * (np.asarray(lat_deg) - 78.0) + (
        WINTER_T_ADVECT * np.asarray(v_north))


def era5_winter(filename="era5_winter_fram.nc"):
    """ERA5-like 3-hourly u10, v10 and t2m, as era5_wind lays them out (int16 packed,
    latitude descending, longitudes 328..359.75 then 0..4)."""
    lat, lon = _era5_lat_lon(WINTER)
    hours = np.arange(0.0, WINTER_HOURS + 1.0, 3.0)
    u, v = winter_wind(lon[None, None, :], lat[None, :, None], hours[:, None, None])
    t2m = winter_temperature(lat[None, :, None], v)
    assert np.all(np.abs(u) < 25) and np.all(np.abs(v) < 25)
    assert np.all(t2m < 273.15 - 1.8 - 5.0)  # freezing everywhere, always
    return _era5_write(
        filename, lat, lon, hours, {"u10": u, "v10": v, "t2m": t2m},
        "ERA5-like 3-hourly 10 m wind and 2 m temperature, NE Greenland winter (synthetic)",
        "Analytic field: two lows in turn (along 78N, hours 0-60; along 80.5N, hours "
        "36-96) and an 8 m/s northerly jet; t2m -22 degC at 78N, -1 K per degree north, "
        "+0.5 K per m/s of southerly wind.")


def winter_samples():
    """The fram_winter case's files: era5_winter_fram.nc and five days of current."""
    return [era5_winter(), cmems_current(WINTER, "cmems_current_fram_winter.nc", n_days=5)]


def main():
    paths = [era5_wind(), cmems_current(), projected_wind(), uniform_wind(),
             era5_wind(WIDE, 3, "era5_wind_fram_wide.nc",
                       "ERA5-like 3-hourly 10 m wind, Fram Strait wide (synthetic)"),
             cmems_current(WIDE, "cmems_current_fram_wide.nc"), *winter_samples()]
    total = 0
    for p in paths:
        size = p.stat().st_size
        total += size
        print(f"{p.name:28s} {size / 1024:8.1f} KiB")
    print(f"{'total':28s} {total / 1024:8.1f} KiB")


if __name__ == "__main__":
    main()
