"""Gridded (Eulerian) fields (issue 17): pdem.gridding.

Floes are clipped exactly against cells and summed exactly, so: the ice area on the
grid is the sum of the floe areas to 1e-12, per cell as shapely intersects (also on a
target grid in EPSG:3413); a uniform translation gives that velocity in every
ice-covered cell and no strain; a rigid rotation gives vorticity 2ω and no
divergence or shear; the open water of a broken bond is its face length times the
normal opening; 1 and 2 ranks give the same bits; the file reads with xarray and
netCDF4 as CF; bad inputs name the file, field or value.
"""

import math

import netCDF4
import numpy as np
import pytest
import shapely
import xarray as xr
from mpi4py import MPI
from pyproj import CRS, Transformer
from shapely.affinity import translate

from pdem import cases, config, experiments
from pdem.bonds import freeze
from pdem.floes import FloeSet
from pdem.geo import ModelPlane
from pdem.geometry import csr_take, field_from_polygons
from pdem.gridding import (
    FIELDS,
    SUMS,
    Cover,
    Grid,
    GriddingError,
    cell_sums,
    fields_from_sums,
    grid_cover,
    grid_output,
    lead_polygons,
    main,
)
from pdem.kernels import bonds as kb
from pdem.kernels.raster import keyed_partials, keyed_sums, strain_rates

A, VOL, MU, MV, MX, MY, LEAD, RIDGE = range(len(SUMS))


def floe_field(*sets, n=40, size=20e3):
    cfg = config.apply_overrides(config.preset("shear"), [
        f"domain.n_floes={n}", f"domain.size=[{size}, {size}]", *sets])
    return cfg, cases.initial_floes(cfg)


def turned(f, seed=3):
    """The floes each turned by a random heading about its centroid."""
    f = f.copy()
    f.theta[:] = np.random.default_rng(seed).uniform(-np.pi, np.pi, f.n)
    return f


def cover(f, u, v, omega):
    n = f.n
    return Cover(f.offsets, f.world_vertices(), f.x, f.y, np.broadcast_to(u, n),
                 np.broadcast_to(v, n), np.broadcast_to(omega, n), f.h)


def shapes(f):
    return [shapely.Polygon(f.polygon(i)) for i in range(f.n)]


def boxes(grid):
    ny, nx = grid.shape
    return [[shapely.box(grid.x_edges[i], grid.y_edges[j], grid.x_edges[i + 1],
                         grid.y_edges[j + 1]) for i in range(nx)] for j in range(ny)]


@pytest.fixture(scope="module")
def voronoi():
    return floe_field()


def test_exact_sums_are_correctly_rounded_and_do_not_depend_on_the_split():
    rng = np.random.default_rng(1)
    n = 5000
    keys = rng.integers(0, 30, n)
    vals = rng.normal(size=n) * 10.0 ** rng.integers(-12, 12, n)
    whole = np.zeros(30)
    keyed_sums(keys, vals, np.argsort(keys, kind="stable"), whole)
    assert np.array_equal(whole, [math.fsum(vals[keys == k]) for k in range(30)])
    parts = []  # three "ranks" send their expansions, in another order
    for sl in (slice(0, 1000), slice(3000, n), slice(1000, 3000)):
        k, v = keys[sl], vals[sl]
        ko, vo = np.empty(len(k), dtype=np.int64), np.empty(len(k))
        m = keyed_partials(k, v, np.argsort(k, kind="stable"), ko, vo)
        parts.append((ko[:m], vo[:m]))
    k = np.concatenate([p[0] for p in parts])
    v = np.concatenate([p[1] for p in parts])
    split = np.zeros(30)
    keyed_sums(k, v, np.argsort(k, kind="stable"), split)
    assert np.array_equal(split, whole)


def test_the_total_ice_area_on_the_grid_is_the_sum_of_the_floe_areas(voronoi):
    _, f = voronoi
    f = turned(f)  # turned floes overlap and stick out of the basin: the grid is larger
    grid = Grid.regular(-4.1e3, -3.7e3, 2.9e3, 3.3e3, 10, 9)
    s = cell_sums(grid, cover(f, 0.0, 0.0, 0.0))
    areas = np.array([p.area for p in shapes(f)])
    lo, hi = f.world_vertices().min(axis=0), f.world_vertices().max(axis=0)
    assert lo.min() < 0 and hi.max() > 20e3  # beyond the basin, inside the grid:
    assert np.all(lo > [-4.1e3, -3.7e3]) and np.all(hi < [24.9e3, 26e3])
    assert s[A].sum() == pytest.approx(areas.sum(), rel=1e-12, abs=0)
    assert s[VOL].sum() == pytest.approx((f.h * areas).sum(), rel=1e-12, abs=0)
    # every cell against shapely's intersections
    ref = np.array([[sum(p.intersection(b).area for p in shapes(f)) for b in row]
                    for row in boxes(grid)])
    np.testing.assert_allclose(s[A], ref, rtol=0, atol=1e-12 * grid.cell_area.max())


def test_a_floe_straddling_cells_is_cut_as_shapely_cuts_it():
    hexagon = np.array([[0, 0], [5.2e3, -0.8e3], [8.9e3, 2.1e3], [8.1e3, 6.3e3],
                        [2.7e3, 7.4e3], [-1.3e3, 3.9e3]]) + np.array([1.3e3, 1.1e3])
    f = FloeSet.from_field(field_from_polygons([hexagon], thickness=1.7))
    assert f.n == 1
    f.theta[0] = 0.61
    grid = Grid.regular(-2e3, -2e3, 2.5e3, 2e3, 7, 8)
    s = cell_sums(grid, cover(f, 0.0, 0.0, 0.0))
    poly = shapes(f)[0]
    assert ((s[A] > 0).sum()) >= 12  # it straddles many cells
    for j, row in enumerate(boxes(grid)):
        for i, b in enumerate(row):
            piece = poly.intersection(b)
            assert s[A, j, i] == pytest.approx(piece.area, rel=1e-12, abs=1e-6)
            if piece.area > 1.0:  # the piece's centroid, from the area-weighted sums
                assert s[MX, j, i] / s[A, j, i] == pytest.approx(piece.centroid.x, abs=1e-6)
                assert s[MY, j, i] / s[A, j, i] == pytest.approx(piece.centroid.y, abs=1e-6)
    assert s[VOL].sum() == pytest.approx(1.7 * poly.area, rel=1e-12)


def test_a_uniform_translation_gives_a_uniform_velocity_in_every_ice_covered_cell():
    _, f = floe_field("domain.shrink=0.3", "bond.enabled=false")  # open water between
    grid = Grid.regular(0.0, 0.0, 1.7e3, 1.7e3, 12, 12)
    fl = grid_cover(grid, cover(turned(f), 0.31, -0.17, 0.0))
    ice = fl["concentration"] > 0
    assert ice.sum() > 100 and (~ice).sum() > 0
    np.testing.assert_allclose(fl["u"][ice], 0.31, rtol=1e-15)
    np.testing.assert_allclose(fl["v"][ice], -0.17, rtol=1e-15)
    assert np.all(np.isnan(fl["u"][~ice]))
    strain = np.isfinite(fl["divergence"])
    assert strain.sum() > 50
    for name in ("divergence", "shear", "vorticity"):
        assert np.abs(fl[name][strain]).max() < 1e-18  # 0.3 m/s over km: round-off only


@pytest.mark.parametrize("sets", [(), ("domain.shrink=0.3", "bond.enabled=false")],
                         ids=["closed cover", "open cover"])
def test_a_rigid_rotation_gives_vorticity_two_omega_and_no_divergence_or_shear(sets):
    _, f = floe_field(*sets)
    omega, xr0, yr0 = 2.3e-5, 7.1e3, 4.4e3  # every floe turning about (xr0, yr0)
    c = cover(f, -omega * (f.y - yr0), omega * (f.x - xr0), omega)
    grid = Grid.regular(0.0, 0.0, 1.6e3, 1.6e3, 12, 12)
    fl = grid_cover(grid, c)
    ok = np.isfinite(fl["vorticity"])
    assert ok.sum() >= 60  # the interior of the cover
    np.testing.assert_allclose(fl["vorticity"][ok], 2 * omega, rtol=1e-10)
    assert np.abs(fl["divergence"][ok]).max() < 1e-10 * omega
    assert np.abs(fl["shear"][ok]).max() < 1e-10 * omega
    # and the gridded velocity is that of the rotation at each cell's ice centroid
    s = cell_sums(grid, c)
    ice = s[A] > 0
    np.testing.assert_allclose(fl["u"][ice], -omega * (s[MY][ice] / s[A][ice] - yr0),
                               rtol=1e-12, atol=1e-12 * omega * 20e3)


def test_a_periodic_axis_keeps_the_ice_that_crosses_the_seam():
    cfg, f = floe_field("domain.periodic=['x']", "domain.walls=['bottom', 'top']",
                        "bond.enabled=false")
    grid = Grid.from_basin(cfg, 3e3)
    assert grid.periods == (20e3, 0.0) and grid.shape == (7, 7)
    f = f.copy()
    f.x[:] = np.mod(f.x + 4.4e3, 20e3)  # floes now straddle x = 20 km
    polys = shapes(f)
    assert sum(p.bounds[2] > 20e3 for p in polys) >= 3
    c = cover(f, 0.2, 0.0, 0.0)
    s = cell_sums(grid, c)
    assert s[A].sum() == pytest.approx(sum(p.area for p in polys), rel=1e-12)
    wrapped = [shapely.union_all([p, translate(p, -20e3), translate(p, 20e3)])
               for p in polys]
    ref = np.array([[sum(p.intersection(b).area for p in wrapped) for b in row]
                    for row in boxes(grid)])
    np.testing.assert_allclose(s[A], ref, rtol=0, atol=1e-9 * grid.cell_area.max())
    fl = fields_from_sums(grid, s)
    np.testing.assert_allclose(fl["u"][fl["concentration"] > 0], 0.2, rtol=1e-15)
    seam = np.isfinite(fl["vorticity"][:, [0, -1]])
    assert seam.sum() >= 8  # the cells at the seam have their neighbours across it
    # Green's theorem across the seam: u = γ y (the same at x and x + Lx) has vorticity -γ
    gamma, ny, nx = 1e-5, *grid.shape
    u = gamma * grid.centre_y
    div, shear, vort = (np.empty(grid.shape) for _ in range(3))
    strain_rates(grid.centre_x, grid.centre_y, u, np.zeros_like(u), np.ones(grid.shape, np.int8),
                 grid.centre_x, grid.centre_y, ny, nx, True, False, 20e3, 0.0, 0.25, div,
                 shear, vort)
    np.testing.assert_allclose(vort[1:-1], -gamma, rtol=1e-9)
    np.testing.assert_allclose(shear[1:-1], gamma, rtol=1e-9)
    assert np.abs(div[1:-1]).max() < 1e-9 * gamma


# -- a target grid: EPSG:3413 on a plane of another polar stereographic projection --------

PLANE_CRS = "+proj=stere +lat_0=90 +lat_ts=70 +lon_0=0 +datum=WGS84"  # 45° from 3413


def target_file(path, plane, nx=8, ny=7, d=5e3, km=False, mapping=True):
    """An NSIDC-like grid file in EPSG:3413 around the basin: y descending."""
    to3413 = Transformer.from_crs(CRS.from_epsg(4326), CRS.from_epsg(3413), always_xy=True)
    cx, cy = to3413.transform(*plane.to_lonlat(10e3, 10e3))
    x = cx + d * (np.arange(nx) - (nx - 1) / 2)
    y = cy - d * (np.arange(ny) - (ny - 1) / 2)
    scale = 1e-3 if km else 1.0
    crs_attrs = CRS.from_epsg(3413).to_cf()
    ds = xr.Dataset(
        {"ice_conc": (("y", "x"), np.zeros((ny, nx)), {"grid_mapping": "crs"} if mapping
                      else {}),
         "crs": ((), 0, crs_attrs)},
        coords={"x": ("x", x * scale, {"units": "km" if km else "m",
                                       "standard_name": "projection_x_coordinate"}),
                "y": ("y", y * scale, {"units": "km" if km else "m",
                                       "standard_name": "projection_y_coordinate"})})
    if not mapping:
        ds = ds.drop_vars("crs")
    ds.to_netcdf(path)
    return x, y


def test_a_target_grid_in_epsg_3413_is_cut_as_shapely_cuts_its_cells(tmp_path):
    cfg, f = floe_field("bond.enabled=false", f"geo.crs='{PLANE_CRS}'",
                        "geo.origin_lonlat=[-6.0, 78.0]")
    plane = ModelPlane.from_config(cfg.geo)
    x, y = target_file(tmp_path / "nsidc.nc", plane, km=True)
    grid = Grid.from_netcdf(tmp_path / "nsidc.nc", plane)
    assert grid.shape == (7, 8)
    np.testing.assert_allclose(grid.x, x)
    # the oracle: each cell's corners taken onto the model plane by pyproj directly
    mcrs = CRS.from_user_input(PLANE_CRS)
    ox, oy = Transformer.from_crs(CRS.from_epsg(4326), mcrs, always_xy=True).transform(
        -6.0, 78.0)
    to_plane = Transformer.from_crs(CRS.from_epsg(3413), mcrs, always_xy=True)
    xe = np.concatenate([[x[0] - 2.5e3], 0.5 * (x[1:] + x[:-1]), [x[-1] + 2.5e3]])
    ye = np.concatenate([[y[0] + 2.5e3], 0.5 * (y[1:] + y[:-1]), [y[-1] - 2.5e3]])
    polys = shapes(turned(f))
    c = cover(turned(f), 0.25, 0.1, 0.0)
    s = cell_sums(grid, c, plane=plane)
    ref = np.zeros(grid.shape)
    for j in range(7):
        for i in range(8):
            qx, qy = to_plane.transform(xe[[i, i + 1, i + 1, i]], ye[[j, j, j + 1, j + 1]])
            quad = shapely.Polygon(np.stack([np.asarray(qx) - ox, np.asarray(qy) - oy], 1))
            assert quad.area == pytest.approx(grid.cell_area[j, i], rel=1e-12)
            ref[j, i] = sum(p.intersection(quad).area for p in polys)
    np.testing.assert_allclose(s[A], ref, rtol=0, atol=1e-11 * grid.cell_area.max())
    assert s[A].sum() == pytest.approx(sum(p.area for p in polys), rel=1e-12)  # all inside
    # velocities along the target grid's axes: the model-plane motion seen in EPSG:3413
    fl = fields_from_sums(grid, s)
    ice = fl["concentration"] > 0.05
    to3413 = Transformer.from_crs(mcrs, CRS.from_epsg(3413), always_xy=True)
    cx, cy = grid.centre_x[ice] + ox, grid.centre_y[ice] + oy
    x1, y1 = to3413.transform(cx, cy)
    x2, y2 = to3413.transform(cx + 0.25, cy + 0.1)  # one second of the motion
    np.testing.assert_allclose(fl["u"][ice], np.asarray(x2) - x1, rtol=1e-6)
    np.testing.assert_allclose(fl["v"][ice], np.asarray(y2) - y1, rtol=1e-6)
    assert np.abs(fl["u"][ice] - 0.25).max() > 0.05  # they were rotated (by ~45°)


# -- leads -----------------------------------------------------------------------------------


def two_squares():
    side = 1e3
    sq = [np.array([[x0, 0], [x0 + side, 0], [x0 + side, side], [x0, side]])
          for x0 in (0.0, side)]
    f = FloeSet.from_field(field_from_polygons(sq))
    net = freeze(f, 1.0)
    assert net.n == 1
    return f, net, side


def pose(f, i):
    return np.array([[f.x[i], f.y[i], f.theta[i], f.shift_x[i], f.shift_y[i]]])


def leads(f, net):
    r = net.rows
    return lead_polygons(r[:, kb.AX0:kb.AY1 + 1], r[:, kb.BX0:kb.BY1 + 1], pose(f, 0),
                         pose(f, 1))


def test_a_broken_bond_opens_its_face_length_times_the_normal_opening():
    f, net, side = two_squares()
    f.x[1] += 7.0  # pulled apart by 7 m ...
    f.y[1] += 60.0  # ... and slid along the face by 60 m: no open water from sliding
    off, verts = leads(f, net)
    assert len(off) == 2
    assert shapely.Polygon(verts).area == pytest.approx(side * 7.0, rel=1e-12)
    grid = Grid.regular(-500.0, -500.0, 700.0, 700.0, 5, 4)
    c = Cover(f.offsets[:1], np.zeros((0, 2)), *np.zeros((6, 0)))
    c.lead_offsets, c.lead_verts = off, verts
    fl = grid_cover(grid, c, ["lead_fraction"])
    assert (fl["lead_fraction"] * grid.cell_area).sum() == pytest.approx(7e3, rel=1e-12)
    assert (fl["lead_fraction"] > 0).sum() == 3  # the lead crosses three cells
    f.x[1] -= 12.0  # pressed 5 m into A: no open water
    assert len(leads(f, net)[0]) == 1
    f.x[1] += 5.0
    f.theta[1] = 0.004  # turned about its centre: the lower end opens, the upper closes
    off, verts = leads(f, net)
    d0 = 0.5 * side * (1 - math.cos(0.004) + math.sin(0.004))  # the lower end's opening
    assert shapely.Polygon(verts).area == pytest.approx(0.5 * side * d0, rel=1e-9)


# -- a run: the run-time path, its file and the post-processing of its output -------------------


def bonded_run(tmp, comm=None, name="run", t_end=40):
    cfg = config.apply_overrides(config.preset("shear"), [
        "domain.n_floes=60", "domain.size=[15e3, 15e3]", "bond.sigma_n=300",
        f"time.t_end={t_end}", "output.snapshot_interval=20", "time.diagnostics_interval=20",
        "grid.enabled=true", "grid.dx=3e3", "grid.interval=20",
        "geo.start_date=2024-03-01T06:00:00"])
    out = tmp / f"{name}.h5"
    recs = experiments.run(cfg, output=out, overwrite=True, comm=comm)
    return cfg, out, tmp / f"{name}_grid.nc", recs


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return bonded_run(tmp_path_factory.mktemp("grid"), MPI.COMM_SELF)


def test_the_file_reads_with_xarray_and_netcdf4_as_cf(run):
    _, _, path, recs = run
    assert recs[-1]["n_broken_bonds"] > 10  # leads opened
    ds = xr.open_dataset(path)
    with netCDF4.Dataset(path) as nc:
        seconds = np.asarray(nc["time"][:])
    assert seconds[0] == 0.0 and seconds[-1] == 40.0 and len(seconds) == 3
    start = np.datetime64("2024-03-01T06:00:00", "ns")
    late = ds.time.values - (start + np.round(seconds * 1e9).astype("timedelta64[ns]"))
    assert np.abs(late.astype(np.int64)).max() <= 1000  # decoded to the microsecond
    assert ds.lon.dims == ("y", "x") and ds.lat.dims == ("y", "x")
    assert ds.lon.attrs["standard_name"] == "longitude" and ds.lat.attrs["units"] == \
        "degrees_north"
    assert ds.x.attrs["standard_name"] == "projection_x_coordinate"
    for name in FIELDS:
        var = ds[name]
        assert var.dims == ("time", "y", "x")
        assert var.attrs["grid_mapping"] == "crs" and "lon" in var.coords
        assert var.attrs["units"] and var.attrs["cell_methods"]
    assert ds.concentration.attrs["standard_name"] == "sea_ice_area_fraction"
    assert ds.u.attrs["standard_name"] == "sea_ice_x_velocity"
    # the crs variable puts x/y where lon/lat say
    crs = CRS.from_wkt(ds.crs.attrs["crs_wkt"])
    px, py = Transformer.from_crs(CRS.from_epsg(4326), crs, always_xy=True).transform(
        ds.lon.values, ds.lat.values)
    mx, my = np.meshgrid(ds.x.values, ds.y.values)
    assert np.abs(px - mx).max() < 1e-6 and np.abs(py - my).max() < 1e-6
    assert float(ds.lead_fraction.isel(time=-1).max()) > 0
    area = float((ds.concentration.isel(time=0) * ds.cell_area).sum())
    assert area == pytest.approx(15e3 * 15e3, rel=1e-12)  # a closed cover of the basin
    with netCDF4.Dataset(path) as nc:
        assert nc["time"].units == "seconds since 2024-03-01 06:00:00"
        assert nc.Conventions == "CF-1.10"
        np.testing.assert_array_equal(nc["concentration"][:].filled(np.nan),
                                      ds.concentration.values)


def test_gridding_the_output_file_gives_the_run_time_grid(run, tmp_path):
    _, out, path, _ = run
    post = grid_output(out, tmp_path / "post.nc", dx=3e3)
    a, b = xr.open_dataset(path), xr.open_dataset(post)
    for name in FIELDS:
        if name == "lead_fraction":  # B's anchors are derived from the first snapshot
            np.testing.assert_allclose(b[name].values, a[name].values, rtol=0, atol=1e-12)
        else:
            np.testing.assert_array_equal(b[name].values, a[name].values, err_msg=name)
    few = grid_output(out, tmp_path / "few.nc", dx=5e3, every=2, fields=["u", "thickness"])
    c = xr.open_dataset(few)
    assert c.sizes == {"time": 2, "y": 3, "x": 3}
    assert set(c.data_vars) == {"u", "thickness", "crs", "cell_area"}


def test_the_output_file_gives_back_the_bond_anchors_of_floe_b(run):
    from pdem.gridsource import RunFile

    cfg, out, _, _ = run
    network = freeze(cases.initial_floes(cfg), cfg.bond.freeze_tolerance)
    f = RunFile(out)
    try:
        np.testing.assert_allclose(f.anchors_b((0.0, 0.0)), network.rows[:, kb.BX0:kb.BY1 + 1],
                                   rtol=0, atol=1e-9)
    finally:
        f.close()


def raw_records(path):
    """Every record variable of a grid file as stored (float64 bits as uint64)."""
    with netCDF4.Dataset(path) as ds:
        ds.set_auto_mask(False)
        return {n: np.asarray(ds[n][:]).view(np.uint64) for n in ("time", *FIELDS)}


def test_a_restart_keeps_the_records_up_to_its_checkpoint_and_no_source_is_written(
        run, tmp_path):
    import shutil

    from pdem.geo import ModelPlane
    from pdem.gridfile import GridFile
    from pdem.gridsource import _prepare

    cfg, _, path, _ = run
    grid = Grid.from_basin(cfg, cfg.grid.dx)
    plane = ModelPlane.from_config(cfg.geo)
    final, partial = tmp_path / "g.nc", tmp_path / "g.nc.partial"
    resume = tmp_path / "g.nc.resume"

    def restart_at(t):
        _prepare(final, grid, plane, list(FIELDS), cfg, False, t, "test").close()
        return raw_records(partial)

    ref = raw_records(path)
    shutil.copy(path, final)
    before = final.read_bytes()
    a = restart_at(20.2)  # a finished file: only read, its records up to 20.2 s copied
    assert final.read_bytes() == before
    assert list(a["time"]) == list(ref["time"][:2])
    for name in FIELDS:  # the stored bits, NaN included
        np.testing.assert_array_equal(a[name], ref[name][:2], err_msg=name)
    b = restart_at(0.0)  # the interrupted run's .partial is preferred, and consumed
    assert list(b["time"]) == [0.0] and not resume.exists() and final.read_bytes() == before
    shutil.copy(path, resume)  # a restart killed while copying: .resume is the source,
    partial.write_bytes(b"half a copy")  # the .partial it made is incomplete
    c = restart_at(40.0)
    assert len(c["time"]) == 3 and not resume.exists()
    for name in FIELDS:
        np.testing.assert_array_equal(c[name], ref[name], err_msg=name)
    resume.write_bytes(b"killed in a record")  # damaged: named, and kept
    with pytest.raises(GriddingError, match=r"g\.nc\.resume: cannot continue the "
                       r"interrupted run's grid file"):
        restart_at(40.0)
    assert resume.read_bytes() == b"killed in a record" and final.read_bytes() == before
    resume.unlink()
    with pytest.raises(FileExistsError, match=r"g\.nc exists"):
        _prepare(final, grid, plane, list(FIELDS), cfg, False, None, "test")
    final.unlink()
    with pytest.raises(FileExistsError, match=r"g\.nc\.partial holds the gridded fields of an "
                       r"interrupted run"):
        _prepare(final, grid, plane, list(FIELDS), cfg, False, None, "test")
    _prepare(final, grid, plane, list(FIELDS), cfg, True, None, "test").close()
    assert GridFile.times(partial).size == 0 and not final.exists()


# -- ranks ---------------------------------------------------------------------------------------


@pytest.mark.mpi
def test_one_and_two_ranks_give_the_same_bits(comm, voronoi):
    _, f = voronoi
    f = turned(f)
    rng = np.random.default_rng(5)
    u, v, w = rng.normal(0, 0.1, f.n), rng.normal(0, 0.1, f.n), rng.normal(0, 1e-4, f.n)
    whole = cover(f, u, v, w)
    whole.ridge_x, whole.ridge_y = rng.uniform(0, 20e3, (2, 25))
    grid = Grid.regular(-4e3, -4e3, 1.9e3, 2.1e3, 15, 14)
    ref = cell_sums(grid, whole, MPI.COMM_SELF)
    mine = np.flatnonzero(f.gid % comm.Get_size() == comm.Get_rank())[::-1]  # any order
    off, verts = csr_take(whole.offsets, whole.verts, mine)
    part = Cover(off, verts, f.x[mine], f.y[mine], u[mine], v[mine], w[mine], f.h[mine])
    if comm.Get_rank() == 0:
        part.ridge_x, part.ridge_y = whole.ridge_x, whole.ridge_y
    got = cell_sums(grid, part, comm)
    np.testing.assert_array_equal(got, ref)
    hist, _, _ = np.histogram2d(whole.ridge_y, whole.ridge_x, [grid.y_edges, grid.x_edges])
    np.testing.assert_array_equal(ref[RIDGE], hist)  # each ridge counted in its cell
    assert ref[RIDGE].sum() == 25
    a, b = fields_from_sums(grid, got), fields_from_sums(grid, ref)
    for name in FIELDS:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


@pytest.mark.mpi
def test_the_run_time_grid_is_the_same_on_any_number_of_ranks(comm, mpi_tmp_path):
    *_, path, recs = bonded_run(mpi_tmp_path, comm, "par", t_end=20)
    assert recs[-1]["n_broken_bonds"] > 0
    if comm.Get_rank() == 0:
        *_, ref, _ = bonded_run(mpi_tmp_path, MPI.COMM_SELF, "ref", t_end=20)
        a, b = xr.open_dataset(path), xr.open_dataset(ref)
        assert a.sizes["time"] == 2 and float(a.lead_fraction[-1].max()) > 0
        for name in FIELDS:
            np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
    comm.Barrier()


# -- bad inputs ------------------------------------------------------------------------------------


def test_bad_inputs_name_the_file_field_or_value(run, tmp_path, capsys):
    cfg, out, _, _ = run
    with pytest.raises(FileNotFoundError, match=r"nope\.h5"):
        grid_output(tmp_path / "nope.h5", tmp_path / "a.nc")
    with pytest.raises(GriddingError, match="'sea_ice_cover'"):
        grid_output(out, tmp_path / "a.nc", fields=["concentration", "sea_ice_cover"])
    with pytest.raises(GriddingError, match="dx = -3"):
        grid_output(out, tmp_path / "a.nc", dx=-3.0)
    with pytest.raises(GriddingError, match="every = 0"):
        grid_output(out, tmp_path / "a.nc", every=0)
    with pytest.raises(GriddingError, match="dx = 0"):
        Grid.regular(0, 0, 0.0, 1.0, 2, 2)
    plane = ModelPlane.from_config(cfg.geo)
    xr.Dataset({"conc": (("row", "col"), np.zeros((2, 3)))},
               coords={"lat": ("row", [1.0, 2.0])}).to_netcdf(tmp_path / "noxy.nc")
    with pytest.raises(GriddingError, match=r"noxy.nc: no x coordinate"):
        Grid.from_netcdf(tmp_path / "noxy.nc", plane)
    target_file(tmp_path / "nomap.nc", plane, mapping=False)
    with pytest.raises(GriddingError, match=r"nomap\.nc: no grid_mapping"):
        grid_output(out, tmp_path / "a.nc", target=tmp_path / "nomap.nc")
    done = grid_output(out, tmp_path / "a.nc", target=tmp_path / "nomap.nc",
                       target_crs="EPSG:3413", fields=["concentration"])
    assert xr.open_dataset(done).concentration.sizes == {"time": 3, "y": 7, "x": 8}
    with pytest.raises(FileExistsError, match=r"a\.nc exists"):
        grid_output(out, tmp_path / "a.nc", dx=5e3)
    assert main([str(tmp_path / "gone.h5"), "-o", str(tmp_path / "b.nc")]) == 2
    assert "gone.h5: no such run output file" in capsys.readouterr().err
    assert main([str(out), "-o", str(tmp_path / "b.nc"), "--fields", "vorticity,u"]) == 0
    assert set(xr.open_dataset(tmp_path / "b.nc").data_vars) >= {"vorticity", "u"}
    with pytest.raises(config.ConfigError, match=r"grid\.fields"):
        config.apply_overrides(cfg, ["grid.fields=['ice']"])
