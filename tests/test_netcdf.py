"""The output file is netCDF-4 and CF: named dimensions, decoded time, grid mapping, lon/lat.

Oracles: xarray with both netCDF back ends (h5netcdf, netCDF-C through netCDF4-python)
read every group; pyproj places the centroids independently of pdem's ModelPlane.
"""

import types
import warnings
from pathlib import Path

import h5py
import netCDF4
import numpy as np
import pytest
import xarray as xr
from pyproj import CRS, Transformer

import pdem
from pdem import cf, config
from pdem import geometry as g
from pdem.checkpoint import _checkpoints
from pdem.experiments import run
from pdem.floes import FloeSet
from pdem.geo import ModelPlane
from pdem.kernels import bonds as kb
from pdem.land import Land
from pdem.output import OutputFile, centroid_lonlat, open_output

N = 12
STATE = ("x", "y", "theta", "u", "v", "omega")
START = "2024-03-01T06:30:00"
GEO = config.Geo(origin_lonlat=(-6.0, 77.0), start_date=START)
TIMES = (0.0, 90.0, 3600.5)
ENGINES = ("h5netcdf", "netcdf4")
# every dataset's netCDF dimensions, by group (the table groups: TABLE)
DIMS = {
    "floe": {"thickness": ("floe",), "area": ("floe",), "mass": ("floe",),
             "inertia": ("floe",), "floe_id": ("floe",), "vertex_offset": ("floe_offset",),
             "vertex_xy": ("vertex", "xy")},
    "snapshot": {**{n: ("time", "floe") for n in (*STATE, "lon", "lat", "ice_thickness")},
                 "time": ("time",), "crs": ()},
    "diagnostics": {"time": ("time",), "step": ("time",), "kinetic_energy": ("time",),
                    "ice_volume": ("time",)},
    "bond": {**{n: ("bond",) for n in ("gid_a", "gid_b", "vertex_0", "vertex_1", "length",
                                        "lever", "thickness", "strength", "a_x0", "a_y0",
                                        "a_x1", "a_y1")},
             "vertex_x": ("vertex",), "vertex_y": ("vertex",)},
    "land": {"piece_offset": ("piece_offset",), "vertex_x": ("vertex",),
             "vertex_y": ("vertex",), "body": ("piece",)},
    "ridge": {"time": ("time",), "row_size": ("time",), "gid_a": ("row",), "x": ("row",)},
    "broken_bond": {"time": ("time",), "row_size": ("time",), "bond": ("row",),
                    "time_broken": ("row",)},
    "floe_radius": {"value": ("floe",)},
}


@pytest.fixture(scope="module")
def floes():
    return FloeSet.from_field(g.voronoi_field((3000.0, 2000.0), n_floes=N, seed=3,
                                              thickness=np.linspace(0.5, 2.0, N)))


@pytest.fixture(scope="module")
def plane():
    return ModelPlane.from_config(GEO)


def state(k):
    rng = np.random.default_rng(7 + k)
    s = {name: rng.normal(size=N) for name in STATE}
    s["x"], s["y"] = rng.uniform(-2e4, 8e4, N), rng.uniform(-2e4, 8e4, N)
    return s


def network(n_bonds):
    rng = np.random.default_rng(11)
    rows = rng.normal(size=(n_bonds, kb.NBCOL))
    rows[:, kb.BV0], rows[:, kb.BV1] = np.arange(n_bonds), np.arange(n_bonds) + 1
    gid_a = np.arange(n_bonds, dtype=np.int64) % (N - 1)
    return types.SimpleNamespace(gid_a=gid_a, gid_b=gid_a + 1, rows=rows,
                                 vertex_xy=rng.normal(size=(n_bonds + 1, 2)))


def land():
    sq = np.array([[0.0, 0.0], [1e3, 0.0], [1e3, 1e3], [0.0, 1e3]])
    return Land.from_pieces(np.array([0, 4, 8]), np.concatenate([sq, sq + np.array([1e3, 0.0])]),
                            np.array([0, 0]), 1, 2e3, "test")


def owned_by(rank, size, how="blocks"):
    gid = np.arange(N)
    if how == "modulo":
        return gid[gid % size == rank]
    if how == "rank0":  # the other ranks own nothing
        return gid if rank == 0 else gid[:0]
    return np.array_split(gid, size)[rank]


def write_file(path, fs, owned, comm=None, *, n_bonds=5, ridges=(0, 3, 2), times=TIMES,
               **kw):
    """Static data, bonds, land, per-floe values, snapshots with an extra series and the
    two tables, diagnostics: every group the writer makes, for the floes ``owned``."""
    off, verts = g.csr_take(fs.offsets, fs.body_verts, owned)
    kw = {"start_date": START, **kw}
    with OutputFile(path, n_floes=N, comm=comm, attrs={"config": config.dump(
            config.Config(geo=GEO))}, **kw) as w:
        w.write_static(fs.gid[owned], fs.h[owned], fs.area[owned], fs.mass[owned],
                       fs.inertia[owned], off, verts, fs.floe_id[owned])
        w.write_bonds(network(n_bonds))
        w.write_land(land())
        w.write_floe_values("floe_radius", fs.gid[owned], fs.radius[owned], "m")
        for k, t in enumerate(times):
            s = state(k)
            w.write_snapshot(t, fs.gid[owned], *(s[n][owned] for n in STATE),
                             {"ice_thickness": (fs.h[owned] + k, "m", "floe thickness")})
            r = ridges[k]
            w.write_table("ridge", t, {"gid_a": np.arange(r), "x": np.linspace(0, 1, r)},
                          {"x": "m"})
            w.write_table("broken_bond", t, {"bond": np.arange(k), "time_broken": np.full(k, t)},
                          {"time_broken": "s"})
            for j in range(2):  # one row at the snapshot, one after it
                w.write_diagnostics({"time": t + 0.25 * j, "step": 2 * k + j,
                                     "kinetic_energy": 1.0 / (k + 1), "ice_volume": 5.0})


@pytest.fixture(scope="module")
def path(tmp_path_factory, floes, plane):
    p = tmp_path_factory.mktemp("nc") / "run.h5"
    write_file(p, floes, np.arange(N), plane=plane)
    return p


def groups(path):
    with h5py.File(path, "r") as f:
        return sorted(f)


def open_group(path, group, engine):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no SerializationWarning, no phony dimensions
        with xr.open_dataset(path, group=group, engine=engine) as ds:
            return ds.load()


# -- netCDF: every group, both back ends ----------------------------------------------


@pytest.mark.parametrize("engine", ENGINES)
def test_every_group_has_named_dimensions_and_decoded_time(path, engine):
    assert groups(path) == sorted(DIMS)
    start = np.datetime64(START)
    for group, dims in DIMS.items():
        ds = open_group(path, group, engine)
        assert not [d for d in ds.dims if str(d).startswith("phony_dim")], group
        for name, want in dims.items():
            assert ds[name].dims == want, (group, name)
        if "time" in ds:
            assert ds["time"].dtype.kind == "M", group  # datetime64
            seconds = (ds["time"].values - start) / np.timedelta64(1, "ms") / 1e3
            with h5py.File(path, "r") as f:
                np.testing.assert_array_equal(seconds, f[group]["time"][()])
    snap = open_group(path, "snapshot", engine)
    assert snap.sizes == {"time": len(TIMES), "floe": N}
    assert set(snap.coords) == {"time", "lon", "lat"}  # the coordinates attribute
    assert snap["time"].values[-1] == start + np.timedelta64(3600500, "ms")


def test_netcdf4_python_reads_every_variable_as_stored(path):
    """netCDF-C sees the same dims (time and row unlimited), shapes and bits as h5py."""
    with netCDF4.Dataset(path) as nc, h5py.File(path, "r") as f:
        assert sorted(nc.groups) == sorted(DIMS) and not nc.variables
        assert nc.Conventions == "CF-1.10" and "group=\"snapshot\"" in nc.comment
        for group, dims in DIMS.items():
            ng = nc.groups[group]
            unlimited = {k for k, d in ng.dimensions.items() if d.isunlimited()}
            assert unlimited == ({"time", "row"} & set(ng.dimensions) if group in
                                 ("ridge", "broken_bond") else {"time"} & set(ng.dimensions))
            assert {n: v.dimensions for n, v in ng.variables.items() if n in dims} == dims
            assert set(ng.variables) == {n for n in f[group] if not pdem.output.is_dimension(
                f[group][n])}
            for name, v in ng.variables.items():
                v.set_auto_mask(False)
                raw = f[group][name][()]
                assert v.shape == raw.shape and np.asarray(v[...]).tobytes() == raw.tobytes(), \
                    (group, name)
                assert v.units if name != "crs" else v.crs_wkt, (group, name)
        assert nc["snapshot/time"].units == "seconds since 2024-03-01 06:30:00"
        assert nc["snapshot/time"].calendar == "standard"
        assert nc["snapshot/x"].grid_mapping == "crs"
        assert nc["snapshot/u"].standard_name == "sea_ice_x_velocity"
        assert nc["diagnostics/ice_volume"].standard_name == "sea_ice_volume"


def test_open_output_has_the_files_dimensions(path):
    ds = open_output(path)
    for group in ("snapshot", "floe"):
        nc = open_group(path, group, "h5netcdf")
        for name in nc.variables:
            if name in ds.variables:
                assert ds[name].dims == nc[name].dims, (group, name)
                if name != "time":  # decoded by xarray, seconds in open_output
                    assert ds[name].values.tobytes() == nc[name].values.tobytes(), name
    assert ds.vertex_x.dims == ("vertex",) and ds.crs.attrs["crs_wkt"]
    assert ds.time.attrs["units"] == "seconds since 2024-03-01 06:30:00"  # not decoded


def test_empty_tables_and_no_bonds_are_valid_dimensions(tmp_path, floes):
    p = tmp_path / "empty.h5"
    write_file(p, floes, np.arange(N), n_bonds=0, ridges=(0, 0), times=TIMES[:2])
    for engine in ENGINES:
        assert open_group(p, "bond", engine).sizes == {"bond": 0, "vertex": 1}
        assert open_group(p, "ridge", engine).sizes == {"time": 2, "row": 0}
        ds = open_group(p, "snapshot", engine)
        assert "crs" not in ds and "lon" not in ds  # no plane given: no georeference
        assert "grid_mapping" not in ds["x"].attrs


# -- where the plane lies: grid mapping and lon/lat -----------------------------------


def test_grid_mapping_is_the_shifted_plane(path, plane):
    with netCDF4.Dataset(path) as nc:
        attrs = {k: nc["snapshot/crs"].getncattr(k) for k in nc["snapshot/crs"].ncattrs()}
    crs = CRS.from_wkt(attrs["crs_wkt"])
    assert crs == cf.plane_crs(plane) and CRS.from_cf(attrs) == crs
    assert attrs["grid_mapping_name"] == "polar_stereographic"
    assert attrs["straight_vertical_longitude_from_pole"] == -45.0
    # an independent oracle: EPSG:3413 shifted by the origin's own coordinates
    x0, y0 = Transformer.from_crs(4326, 3413, always_xy=True).transform(-6.0, 77.0)
    lon, lat = np.array([-6.0, 5.0, -20.0]), np.array([77.0, 79.5, 75.0])
    ex, ey = Transformer.from_crs(4326, 3413, always_xy=True).transform(lon, lat)
    mx, my = Transformer.from_crs(4326, crs, always_xy=True).transform(lon, lat)
    np.testing.assert_allclose(mx, ex - x0, rtol=0, atol=1e-6)
    np.testing.assert_allclose(my, ey - y0, rtol=0, atol=1e-6)
    assert abs(mx[0]) < 1e-6 and abs(my[0]) < 1e-6  # geo.origin_lonlat at x = y = 0


def test_lonlat_are_pyprojs_transform_of_the_centroids(path, plane):
    ds = open_output(path)
    with netCDF4.Dataset(path) as nc:
        crs = CRS.from_wkt(nc["snapshot/crs"].crs_wkt)
    to_ll = Transformer.from_crs(crs, 4326, always_xy=True)
    x0, y0 = Transformer.from_crs(4326, 3413, always_xy=True).transform(-6.0, 77.0)
    from_3413 = Transformer.from_crs(3413, 4326, always_xy=True)
    for k in range(len(TIMES)):
        s = state(k)
        np.testing.assert_array_equal(ds.x.values[k], s["x"])
        for oracle in (to_ll.transform(s["x"], s["y"]),
                       from_3413.transform(s["x"] + x0, s["y"] + y0)):
            np.testing.assert_allclose(ds.lon.values[k], oracle[0], rtol=0, atol=1e-9)
            np.testing.assert_allclose(ds.lat.values[k], oracle[1], rtol=0, atol=1e-9)
    assert ds.lon.attrs["units"] == "degrees_east" and ds.lat.attrs["standard_name"] == "latitude"
    # the one-liner for any file gives the same bits as the stored series
    lon, lat = centroid_lonlat(ds)
    assert lon.dims == ("time", "floe")
    assert lon.values.tobytes() == ds.lon.values.tobytes()
    assert lat.values.tobytes() == ds.lat.values.tobytes()


def test_centroid_lonlat_of_a_file_without_lonlat_and_unwritten_floes(tmp_path, floes, plane):
    p = tmp_path / "few.h5"
    keep = np.array([0, 3, 4, 9])
    with OutputFile(p, n_floes=N, attrs={"config": config.dump(config.Config(geo=GEO))}) as w:
        w.write_static(floes.gid, floes.h, floes.area, floes.mass, floes.inertia,
                       floes.offsets, floes.body_verts, floes.floe_id)
        s = state(0)
        w.write_snapshot(0.0, keep, *(s[n][keep] for n in STATE))
    ds = open_output(p)
    assert "lon" not in ds
    lon, lat = centroid_lonlat(ds)
    want = plane.to_lonlat(s["x"][keep], s["y"][keep])
    assert lon.values[0, keep].tobytes() == np.asarray(want[0]).tobytes()
    assert lat.values[0, keep].tobytes() == np.asarray(want[1]).tobytes()
    assert np.isnan(np.delete(lon.values[0], keep)).all()
    with pytest.raises(ValueError, match="no 'config' attribute"):
        centroid_lonlat(ds.drop_attrs())


def test_cf_time_units_and_a_plane_without_a_false_origin():
    assert cf.time_units() == "seconds since 2000-01-01 00:00:00"
    assert cf.time_units(config.Geo().start_date) == cf.time_units()
    assert cf.time_units("2024-03-01T01:00:00+01:00") == "seconds since 2024-03-01 00:00:00"
    assert cf.time_units("2024-03-01T00:00:00Z") == "seconds since 2024-03-01 00:00:00"
    assert cf.time_units("2024-03-01") == "seconds since 2024-03-01 00:00:00"
    assert cf.time_units("0850-01-02T03:04:05.25") == "seconds since 0850-01-02 03:04:05.250000"
    with pytest.raises(ValueError, match=r"geo\.start_date = 'March'"):
        cf.time_units("March")
    with pytest.raises(ValueError, match=r"geo\.start_date"):
        OutputFile(Path("unused.h5"), n_floes=1, start_date="March")
    bertin = types.SimpleNamespace(crs=CRS("+proj=bertin1953 +datum=WGS84"), x0=0.0, y0=0.0,
                                   origin_lonlat=(0.0, 0.0))
    with pytest.raises(ValueError, match=r"no false easting/northing.*output\.lonlat"):
        cf.plane_crs(bertin)
    # a CRS with axes (northing, easting) and an easting at the false origin (LCC 2SP)
    lcc = ModelPlane.from_config(config.Geo(crs="EPSG:3034", origin_lonlat=(10.0, 50.0)))
    x, y = Transformer.from_crs(4326, cf.plane_crs(lcc), always_xy=True).transform(
        [10.0, 12.0], [50.0, 51.0])
    want = lcc.to_model([10.0, 12.0], [50.0, 51.0])
    np.testing.assert_allclose(x, want[0], rtol=0, atol=1e-6)
    np.testing.assert_allclose(y, want[1], rtol=0, atol=1e-6)


# -- restarts -------------------------------------------------------------------------


def test_a_resumed_file_keeps_valid_dimensions(tmp_path, floes, plane, path):
    """Written to 3600.5 s, resumed at 90.25 s (the records after it dropped) and continued: the
    same file as one written straight through, netCDF dims and all."""
    p = tmp_path / "resumed.h5"
    write_file(p, floes, np.arange(N), plane=plane, times=TIMES)
    with OutputFile(p, n_floes=N, resume_at=TIMES[1] + 0.25, start_date=START, plane=plane) as w:
        continue_file(w, floes, np.arange(N))
    assert_same_netcdf(p, path)


def continue_file(w, fs, owned):
    """Write_file's last snapshot, its table rows and diagnostics, to a resumed w."""
    s = state(2)
    w.write_snapshot(TIMES[2], fs.gid[owned], *(s[n][owned] for n in STATE),
                     {"ice_thickness": (fs.h[owned] + 2, "m", "floe thickness")})
    w.write_table("ridge", TIMES[2], {"gid_a": np.arange(2), "x": np.linspace(0, 1, 2)},
                  {"x": "m"})
    w.write_table("broken_bond", TIMES[2], {"bond": np.arange(2),
                                            "time_broken": np.full(2, TIMES[2])})
    for j in range(2):
        w.write_diagnostics({"time": TIMES[2] + 0.25 * j, "step": 4 + j,
                             "kinetic_energy": 1 / 3, "ice_volume": 5.0})


def assert_same_netcdf(p, q):
    """Every group of two files reads the same through netCDF-C: dims, values, attrs."""
    for group in groups(q):
        a, b = open_group(p, group, "netcdf4"), open_group(q, group, "netcdf4")
        assert a.sizes == b.sizes, group
        assert not [d for d in a.dims if str(d).startswith("phony_dim")], group
        assert sorted(a.variables) == sorted(b.variables), group
        for name in a.variables:
            assert a[name].dims == b[name].dims, (group, name)
            assert a[name].values.tobytes() == b[name].values.tobytes(), (group, name)
            assert a[name].attrs == b[name].attrs, (group, name)


def strip_netcdf(path):
    """Make ``path`` a file of the layout before netCDF (no dimension scales, time in s)."""
    with h5py.File(path, "r+") as f:
        for group in f.values():
            pure = [n for n in group if pdem.output.is_dimension(group[n])]
            for d in group.values():
                for i in range(d.ndim):
                    for s in list(d.dims[i].values()):
                        d.dims[i].detach_scale(s)
            for name in pure:
                del group[name]
            for d in group.values():
                for k in ("CLASS", "NAME", "REFERENCE_LIST", "DIMENSION_LIST", "calendar", "axis",
                          "standard_name", "grid_mapping", "coordinates"):
                    if k in d.attrs:
                        del d.attrs[k]
            if "time" in group:
                group["time"].attrs["units"] = "s"


def test_a_restart_makes_a_file_from_before_netcdf_one(tmp_path, floes, plane, path):
    p = tmp_path / "old.h5"
    write_file(p, floes, np.arange(N), times=TIMES[:2])  # no plane: no lon/lat yet
    strip_netcdf(p)
    ds = open_output(p)  # the readers do not need the dimension scales
    assert ds.sizes["time"] == 2 and ds.time.attrs["units"] == "s"
    with OutputFile(p, n_floes=N, resume_at=TIMES[1] + 0.25, start_date=START, plane=plane) as w:
        s = state(2)
        w.write_snapshot(TIMES[2], floes.gid, *(s[n] for n in STATE),
                         {"ice_thickness": (floes.h + 2, "m", "floe thickness")})
    for engine in ENGINES:
        for group in groups(p):
            ds = open_group(p, group, engine)
            assert not [d for d in ds.dims if str(d).startswith("phony_dim")], group
    snap = open_group(p, "snapshot", "netcdf4")
    assert snap["time"].dtype.kind == "M" and snap.sizes == {"time": 3, "floe": N}
    assert np.isnan(snap["lon"].values[:2]).all()  # lon/lat from the restart on
    ref = open_group(path, "snapshot", "netcdf4")
    assert snap["lon"].values[2].tobytes() == ref["lon"].values[2].tobytes()


# -- a real run -----------------------------------------------------------------------


def tiny(*sets):
    return config.apply_overrides(config.preset("shear"), [
        "domain.n_floes=20", "domain.size=[10e3,10e3]", "bond.sigma_n=3e3",
        "output.snapshot_interval=10", "time.diagnostics_interval=5",
        "geo.start_date=2024-03-01T00:00:00", *sets])


def test_a_run_writes_netcdf_and_a_restart_keeps_it(tmp_path):
    ref = tmp_path / "ref.h5"
    run(tiny("time.t_end=30"), output=ref)
    for engine in ENGINES:
        for group in groups(ref):
            ds = open_group(ref, group, engine)
            assert not [d for d in ds.dims if str(d).startswith("phony_dim")], group
            if "time" in ds:
                assert str(ds["time"].values[0]).startswith("2024-03-01T00:00:00"), group
    snap = xr.open_dataset(ref, group="snapshot", engine="h5netcdf")  # left open
    assert {"lon", "lat"} <= set(snap.coords) and "crs" in snap
    lon, _ = centroid_lonlat(pdem.open_output(ref))  # with xarray's handle still open
    assert lon.values.tobytes() == snap["lon"].values.tobytes()
    snap.close()
    out = tmp_path / "run.h5"
    run(tiny("time.t_end=20", "output.checkpoint_interval=12"), output=out)
    first = _checkpoints(out)[0]
    run(tiny("time.t_end=30"), output=out, restart=first)
    assert_same_netcdf(out, ref)
    off = tmp_path / "off.h5"
    run(tiny("time.t_end=10", "output.lonlat=false"), output=off)
    snap = open_group(off, "snapshot", "netcdf4")
    assert "lon" not in snap and "crs" not in snap and snap["time"].dtype.kind == "M"


# -- many ranks -----------------------------------------------------------------------


@pytest.mark.mpi
@pytest.mark.parametrize("how", ["modulo", "rank0"])
def test_a_collective_file_reads_as_the_one_rank_file(comm, mpi_tmp_path, floes, plane, how):
    rank, size = comm.Get_rank(), comm.Get_size()
    par, ref = mpi_tmp_path / f"par-{how}.h5", mpi_tmp_path / f"ref-{how}.h5"
    write_file(par, floes, owned_by(rank, size, how), comm=comm, plane=plane)
    if rank == 0:
        write_file(ref, floes, np.arange(N), plane=plane)
    comm.Barrier()
    assert_same_netcdf(par, ref)
    with netCDF4.Dataset(par) as nc:
        assert nc.n_ranks == size
    comm.Barrier()
    # resumed collectively (the scales made anew by every rank) and continued
    mine = owned_by(rank, size, how)
    with OutputFile(par, n_floes=N, comm=comm, resume_at=TIMES[1] + 0.25, start_date=START,
                    plane=plane) as w:
        continue_file(w, floes, mine)
    comm.Barrier()
    assert_same_netcdf(par, ref)
    comm.Barrier()
