"""ParaView files (pdem.vtkhdf): a run converted into VTKHDF reads back with VTK's own
reader, vtkHDFReader, with every floe at its world vertices and its fields, at every
snapshot; the land beside it holds the land's area (shapely as the oracle)."""

import shutil

import h5py
import numpy as np
import pytest
import shapely
from small_runs import ISLAND, run_file

from pdem import vtkhdf
from pdem.output import open_bonds, open_output, open_table, table_at
from pdem.plotting import floe_polygons

vtk = pytest.importorskip("vtk")
from vtk.util.numpy_support import vtk_to_numpy  # noqa: E402


@pytest.fixture(scope="module")
def land_run(tmp_path_factory):
    return run_file(tmp_path_factory, "land")


@pytest.fixture(scope="module")
def ridged_run(tmp_path_factory):
    return run_file(tmp_path_factory, "ridged")


def read_steps(path):
    """Every time step of a VTKHDF file: (time values, [dataset of each step])."""
    r = vtk.vtkHDFReader()
    r.SetFileName(str(path))
    r.Update()
    times, out = [], []
    for k in range(r.GetNumberOfSteps()):
        r.SetStep(k)
        r.Update()
        times.append(r.GetTimeValue())
        d = r.GetOutput().NewInstance()
        d.DeepCopy(r.GetOutput())
        out.append(d)
    return np.array(times), out


def cell(d, name):
    return vtk_to_numpy(d.GetCellData().GetArray(name))


def points(d):
    return vtk_to_numpy(d.GetPoints().GetData())


def cells_of(d):
    """Point ids of every cell."""
    ids = vtk.vtkIdList()
    out = []
    for c in range(d.GetNumberOfCells()):
        d.GetCellPoints(c, ids)
        out.append([ids.GetId(i) for i in range(ids.GetNumberOfIds())])
    return out


@pytest.mark.parametrize("kind", ["land", "ridged"])
def test_every_snapshot_holds_every_floe_at_its_world_vertices_with_its_fields(
        kind, land_run, ridged_run, tmp_path):
    run = land_run if kind == "land" else ridged_run
    out = vtkhdf.convert(run, tmp_path / "floes.vtkhdf")
    ds = open_output(run)
    times, steps = read_steps(out)
    np.testing.assert_array_equal(times, ds["time"].values)
    assert len(steps) == 4
    n = ds.sizes["floe"]
    for k, d in enumerate(steps):
        assert d.IsA("vtkPolyData") and d.GetNumberOfCells() == n
        polys = floe_polygons(ds, k)  # R(theta) (v - shift) + (x, y), floe by floe
        p = points(d)
        assert np.all(p[:, 2] == 0.0)
        for i, ids in enumerate(cells_of(d)):
            np.testing.assert_allclose(p[ids, :2], polys[i], rtol=1e-12, atol=1e-12 * 3e4)
        h = ds["ice_thickness"].values[k] if "ice_thickness" in ds else ds["thickness"].values
        np.testing.assert_array_equal(cell(d, "thickness"), h)
        vel = np.stack([ds["u"].values[k], ds["v"].values[k], np.zeros(n)], axis=1)
        np.testing.assert_array_equal(cell(d, "velocity"), vel)
        np.testing.assert_array_equal(cell(d, "omega"), ds["omega"].values[k])
        np.testing.assert_array_equal(cell(d, "gid"), np.arange(n))
        np.testing.assert_array_equal(cell(d, "floe_id"), ds["floe_id"].values)
    if kind == "ridged":
        assert not np.array_equal(cell(steps[-1], "thickness"), ds["thickness"].values)


def test_broken_and_intact_bonds_per_floe_follow_the_bond_tables(land_run, tmp_path):
    out = vtkhdf.convert(land_run, tmp_path / "floes.vtkhdf")
    bonds = open_bonds(land_run)
    ga, gb = bonds["gid_a"].values, bonds["gid_b"].values
    table = open_table(land_run, "broken_bond")
    _, steps = read_steps(out)
    seen_broken = 0
    for k, d in enumerate(steps):
        broken = np.zeros(d.GetNumberOfCells(), dtype=np.int64)
        held = np.zeros_like(broken)
        failed = set(table_at(table, k)["bond"].values.tolist())
        for b in range(len(ga)):  # bond by bond: both of its floes
            for g in (ga[b], gb[b]):
                (broken if b in failed else held)[g] += 1
        np.testing.assert_array_equal(cell(d, "broken_bonds"), broken)
        np.testing.assert_array_equal(cell(d, "intact_bonds"), held)
        seen_broken = max(seen_broken, int(broken.sum()))
    assert seen_broken > 0, "no bond failed: the test does not exercise broken bonds"


def test_ridges_per_floe_follow_the_ridge_table(ridged_run, tmp_path):
    out = vtkhdf.convert(ridged_run, tmp_path / "floes.vtkhdf", every=2)
    table = open_table(ridged_run, "ridge")
    times, steps = read_steps(out)
    np.testing.assert_array_equal(times, open_output(ridged_run)["time"].values[::2])
    total = 0
    for i, d in enumerate(steps):
        rows = table_at(table, 2 * i)
        expect = np.zeros(d.GetNumberOfCells(), dtype=np.int64)
        for a, b in zip(rows["gid_a"].values, rows["gid_b"].values, strict=True):
            expect[a] += 1
            if b >= 0:  # a floe, not a wall or land
                expect[b] += 1
        np.testing.assert_array_equal(cell(d, "ridges"), expect)
        total += int(expect.sum())
    assert total > 0, "no ridges: the test does not exercise them"


def test_prisms_are_wedges_holding_each_floe_times_its_thickness(ridged_run, tmp_path):
    """Each floe's prism: n - 2 wedges of positive volume, summing to the drawn polygon's
    area (shapely) times the floe's thickness, bottom at z = 0 and top at z = h."""
    out = vtkhdf.convert(ridged_run, tmp_path / "prisms.vtkhdf", prisms=True)
    ds = open_output(ridged_run)
    counts = np.diff(ds["vertex_offset"].values)
    _, steps = read_steps(out)
    assert len(steps) == 4
    for k, d in enumerate(steps):
        assert d.IsA("vtkUnstructuredGrid") and d.GetNumberOfCells() == int((counts - 2).sum())
        assert {d.GetCellType(c) for c in range(d.GetNumberOfCells())} == {vtk.VTK_WEDGE}
        q = vtk.vtkMeshQuality()
        q.SetInputData(d)
        q.SetWedgeQualityMeasureToVolume()
        q.Update()
        vol = vtk_to_numpy(q.GetOutput().GetCellData().GetArray("Quality"))
        assert np.all(vol > 0)
        gid = cell(d, "gid")
        h = ds["ice_thickness"].values[k]
        area = np.array([shapely.Polygon(p).area for p in floe_polygons(ds, k)])
        np.testing.assert_allclose(np.bincount(gid, weights=vol), area * h, rtol=1e-9)
        np.testing.assert_array_equal(cell(d, "thickness"), h[gid])
        z = points(d)[:, 2]
        tops = z > 0
        assert np.all((z == 0) | tops) and tops.sum() == len(z) // 2
        np.testing.assert_array_equal(np.unique(z[tops]), np.unique(h))


def test_land_goes_beside_the_floes_with_the_land_pieces_area(land_run, tmp_path):
    out = tmp_path / "run.vtkhdf"
    assert vtkhdf.main([str(land_run), "-o", str(out), "--every", "3"]) == 0
    times, _ = read_steps(out)
    np.testing.assert_array_equal(times, open_output(land_run)["time"].values[::3])
    land_file = vtkhdf.land_path(out)
    assert land_file == tmp_path / "run_land.vtkhdf"
    r = vtk.vtkHDFReader()
    r.SetFileName(str(land_file))
    r.Update()
    d = r.GetOutput()
    with h5py.File(land_run) as f:
        off = f["land/piece_offset"][()]
        xy = np.stack([f["land/vertex_x"][()], f["land/vertex_y"][()]], axis=1)
        body = f["land/body"][()]
    pieces = [shapely.Polygon(xy[off[i]:off[i + 1]]) for i in range(len(off) - 1)]
    assert d.GetNumberOfCells() == len(pieces) > 1
    p = points(d)
    read = [shapely.Polygon(p[ids, :2]) for ids in cells_of(d)]
    np.testing.assert_allclose([a.area for a in read], [a.area for a in pieces], rtol=1e-12)
    side = ISLAND[2]
    assert shapely.union_all(read).area == pytest.approx(side * side, rel=1e-12)
    np.testing.assert_array_equal(cell(d, "body"), body)


def test_a_floe_missing_from_a_snapshot_is_left_out_of_that_step(land_run, tmp_path):
    run = tmp_path / "gap.h5"
    shutil.copy(land_run, run)
    with h5py.File(run, "r+") as f:
        f["snapshot/x"][2, 5] = np.nan  # floe 5 not written in snapshot 2
    _, steps = read_steps(vtkhdf.convert(run))
    n = open_output(run).sizes["floe"]
    assert [d.GetNumberOfCells() for d in steps] == [n, n, n - 1, n]
    assert 5 not in cell(steps[2], "gid") and 5 in cell(steps[3], "gid")
    assert (tmp_path / "gap.vtkhdf").exists() and (tmp_path / "gap_land.vtkhdf").exists()


def test_bad_input_is_refused_naming_the_file(land_run, tmp_path, capsys):
    with pytest.raises(FileNotFoundError, match=r"nowhere\.h5"):
        vtkhdf.convert(tmp_path / "nowhere.h5")
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = 1.0
    with pytest.raises(ValueError, match=r"other\.h5 is not a pdem output"):
        vtkhdf.convert(other)
    with pytest.raises(ValueError, match=r"every = 0"):
        vtkhdf.convert(land_run, tmp_path / "a.vtkhdf", every=0)
    with pytest.raises(ValueError, match="replace the run's own file"):
        vtkhdf.convert(land_run, land_run)
    assert vtkhdf.main([str(other)]) == 2
    assert "other.h5 is not a pdem output" in capsys.readouterr().err
    assert not list(tmp_path.glob("*.vtkhdf*"))


def test_a_failed_conversion_leaves_the_earlier_file_and_no_partial(land_run, tmp_path):
    out = vtkhdf.convert(land_run, tmp_path / "run.vtkhdf")
    before = out.read_bytes()
    bad = tmp_path / "bad.h5"
    shutil.copy(land_run, bad)
    with h5py.File(bad, "r+") as f:
        f["broken_bond/time"][2] += 1.0  # the table no longer matches snapshot 2
    with pytest.raises(ValueError, match=r"bad\.h5: /broken_bond has no rows for the "
                                         r"snapshot at t = .* \(snapshot 2\)"):
        vtkhdf.convert(bad, out)
    assert out.read_bytes() == before
    assert not list(tmp_path.glob("*.partial"))
