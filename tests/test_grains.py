"""Breakable floes (issue 19): floes as clusters of bonded convex grains that split
where their bonds fail; /snapshot/floe_id; the floe-size distribution (pdem.lifecycle).

The load of the splitting tests (docs/lifecycle.md, "Breakable floes"): one 2 km x
1 km floe of 1 m ice at rest under a stretching wind v_a(y) = U (2 y / Ly - 1) (the
shear wind blowing along y, switched on over 10 s). Its air drag pulls the two halves
apart: across the mid-line y = Ly/2 the bonds carry the drag of the upper half,
F = sum over grains above it of c_air A_i v_a |v_a|, on a section at least Lx long, so
a floe whose bond strength is sigma_n > F / (h Lx) (load ratio below 1) holds, and one
below it splits.
"""

from collections import deque

import h5py
import numpy as np
import pytest
import shapely
from mpi4py import MPI

from pdem import cases, config, experiments
from pdem.config import ConfigError
from pdem.floes import FloeSet
from pdem.geometry import field_from_polygons
from pdem.grains import floe_labels, grain_bonds, grain_floes
from pdem.lifecycle import floe_size_distribution
from pdem.lifecycle import main as fsd_main
from pdem.simulation import Simulation

LX, LY, GRAIN, WIND = 2000.0, 1000.0, 250.0, 20.0
BASE = [f"domain.size=[{LX}, {LY}]", "domain.n_floes=1", "domain.walls=[]",
        "grains.enabled=true", f"grains.grain_size={GRAIN}", "wind.kind=shear",
        f"wind.speed={WIND}", "wind.direction_deg=90", "wind.ramp_time=10",
        "bond.damping_ratio=1", "time.t_end=15", "output.snapshot_interval=5",
        "time.diagnostics_interval=5"]


def stretch_config(load_ratio: float, *extra: str) -> config.Config:
    """The stretched floe with its bond strength set so that the mid-line load over the
    strength of a straight section, F / (sigma_n h Lx), is load_ratio."""
    cfg = config.apply_overrides(config.Config(), [*BASE, *extra])
    g = grain_floes(cases.initial_floes(cfg), GRAIN)
    va = WIND * (2.0 * g.y / LY - 1.0)
    c_air = 0.5 * cfg.drag.c_a * cfg.drag.rho_a
    force = float(np.sum((c_air * g.area * va * np.abs(va))[g.y > LY / 2]))
    sigma = force / (cfg.ice.thickness * LX) / load_ratio
    return config.apply_overrides(cfg, [f"bond.sigma_n={sigma!r}"])


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The floe below (load ratio 0.5) and above (2) its strength, run to 15 s (it
    splits between 5 and 10 s)."""
    d = tmp_path_factory.mktemp("grains")
    out = {}
    for name, ratio in (("below", 0.5), ("above", 2.0)):
        out[name] = d / f"{name}.h5"
        experiments.run(stretch_config(ratio, "output.checkpoint_interval=5"),
                        output=out[name], comm=MPI.COMM_SELF)
    return out


def shapes(f: FloeSet) -> list:
    return [shapely.Polygon(f.polygon(i)) for i in range(f.n)]


def components(n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Oracle: the smallest node of each node's component, by breadth-first search."""
    nbr = [[] for _ in range(n)]
    for i, j in zip(a.tolist(), b.tolist(), strict=True):
        nbr[i].append(j)
        nbr[j].append(i)
    label = np.full(n, -1)
    for s in range(n):  # s is the smallest unlabelled node: its component's minimum
        if label[s] >= 0:
            continue
        label[s] = s
        todo = deque([s])
        while todo:
            for j in nbr[todo.popleft()]:
                if label[j] < 0:
                    label[j] = s
                    todo.append(j)
    return label


# ---------------------------------------------------------------- the grains


def test_grains_tile_every_floe_with_convex_pieces():
    ell = [(0, 0), (3000, 0), (3000, 1000), (1000, 1000), (1000, 3000), (0, 3000)]
    c, s = np.cos(0.4), np.sin(0.4)
    sq = np.array([[0, 0], [1500, 0], [1500, 1500], [0, 1500]]) @ np.array([[c, s], [-s, c]])
    sq = sq + np.array([4000.0, 500.0])
    tiny = [(6000, 0), (6200, 0), (6100, 150)]  # smaller than a grain: one grain
    polys = [shapely.Polygon(ell), shapely.Polygon(sq), shapely.Polygon(tiny)]
    floes = FloeSet.from_field(field_from_polygons(polys, thickness=[1.0, 2.0, 0.5]))
    floes.u[:], floes.v[:], floes.omega[:] = 0.1, -0.05, 2e-4
    g = grain_floes(floes, 300.0, seed=3)
    cells = shapes(g)
    for k, poly in enumerate(polys):
        mine = np.flatnonzero(g.floe_id == k)
        area = sum(cells[i].area for i in mine)
        assert abs(area - poly.area) <= 1e-12 * poly.area
        assert abs(g.area[mine].sum() - poly.area) <= 1e-12 * poly.area
        union = shapely.union_all([cells[i] for i in mine])
        assert shapely.symmetric_difference(union, poly).area <= 1e-9 * poly.area
        assert np.all(g.h[mine] == floes.h[floes.floe_id == k][0])
    for cell in cells:
        assert cell.is_valid and abs(cell.convex_hull.area - cell.area) <= 1e-12 * cell.area
    a, b = shapely.STRtree(cells).query(cells, predicate="intersects")
    m = a < b
    overlap = shapely.area(shapely.intersection(np.array(cells)[a[m]], np.array(cells)[b[m]]))
    assert overlap.sum() <= 1e-9 * sum(p.area for p in polys)
    assert np.count_nonzero(g.floe_id == 2) == 1
    n_big = np.count_nonzero(g.floe_id < 2)
    expected = (polys[0].area + polys[1].area) / 300.0 ** 2
    assert 0.7 * expected < n_big < 1.3 * expected
    # each grain moves with its floe's rigid motion: u - omega (y - y_p), v + omega (x - x_p)
    src = np.array([int(np.flatnonzero(floes.floe_id == k)[0]) for k in g.floe_id])
    k = int(np.argmax(g.floe_id == 1))
    assert g.u[k] == pytest.approx(0.1 - 2e-4 * (g.y[k] - floes.y[src[k]]), rel=1e-14)
    assert g.v[k] == pytest.approx(-0.05 + 2e-4 * (g.x[k] - floes.x[src[k]]), rel=1e-14)
    assert np.all(g.omega == 2e-4)
    again = grain_floes(floes, 300.0, seed=3)
    assert np.array_equal(again.body_verts, g.body_verts) and np.array_equal(again.x, g.x)
    other = grain_floes(floes, 300.0, seed=4)
    assert not (other.n == g.n and np.array_equal(other.x, g.x))


def test_grain_bonds_join_the_grains_of_one_floe_and_freeze_covers_only_with_bonds():
    two = FloeSet.from_field(field_from_polygons(
        [shapely.box(0, 0, 1000, 1000), shapely.box(1000, 0, 2000, 1000)]))
    g = grain_floes(two, 250.0)
    cfg = config.Config()
    net = grain_bonds(g, cfg)
    assert np.all(g.floe_id[net.gid_a] == g.floe_id[net.gid_b])
    assert np.array_equal(net.rows[:, 0], np.arange(net.n))  # bond ids renumbered
    labels = floe_labels(net, np.zeros(0, np.int64), g.n)
    assert len(np.unique(labels)) == 2
    on = config.apply_overrides(cfg, ["grains.enabled=true", "grains.grain_size=250"])
    sim = Simulation(g, on)  # given the grains alone, it bonds them as grain_bonds does
    assert np.array_equal(sim.bonds.network.rows, net.rows)
    frozen = grain_bonds(g, config.apply_overrides(cfg, ["bond.enabled=true"]))
    assert np.any(g.floe_id[frozen.gid_a] != g.floe_id[frozen.gid_b])
    assert len(np.unique(floe_labels(frozen, np.zeros(0, np.int64), g.n))) == 1
    # every shared face of two grains of one floe is bonded: face lengths add up to the
    # internal edges (the grains' perimeters less the floes' outlines, halved)
    perimeter = sum(p.length for p in shapes(g))
    assert net.length.sum() == pytest.approx((perimeter - 2 * 4000.0) / 2, rel=1e-9)


def test_every_floe_of_a_voronoi_cover_keeps_its_area_and_stays_a_floe_of_its_own():
    cfg = config.apply_overrides(config.Config(), ["domain.size=[20000, 20000]",
                                                   "domain.n_floes=200"])
    floes = cases.initial_floes(cfg)
    g = grain_floes(floes, 1000.0)
    assert g.n > 1.5 * floes.n
    areas = np.bincount(g.floe_id, weights=g.area)
    assert np.all(np.abs(areas - floes.area) <= 1e-12 * floes.area)
    labels = floe_labels(grain_bonds(g, cfg), np.zeros(0, np.int64), g.n)
    assert len(np.unique(labels)) == floes.n
    assert np.array_equal(np.unique(g.floe_id[np.unique(labels)]), np.arange(floes.n))


def test_floe_labels_are_the_connected_components_of_the_intact_bonds():
    cfg = config.apply_overrides(config.Config(), ["domain.size=[3000, 2000]",
                                                   "domain.n_floes=3"])
    g = grain_floes(cases.initial_floes(cfg), 200.0, seed=1)
    net = grain_bonds(g, cfg)
    failed = np.random.default_rng(5).choice(net.n, net.n // 3, replace=False)
    labels = floe_labels(net, failed, g.n)
    keep = np.ones(net.n, bool)
    keep[failed] = False
    assert np.array_equal(labels, components(g.n, net.gid_a[keep], net.gid_b[keep]))
    assert len(np.unique(labels)) > 3


def test_bad_grain_settings_are_refused_naming_the_key():
    with pytest.raises(ConfigError, match=r"grains\.grain_size") as e:
        config.apply_overrides(config.Config(), ["grains.enabled=true", "grains.grain_size=10"])
    assert e.value.key == "grains.grain_size"
    with pytest.raises(ConfigError, match=r"grains\.jitter"):
        config.apply_overrides(config.Config(), ["grains.jitter=0.4"])
    floes = cases.initial_floes(config.apply_overrides(config.Config(), [
        "domain.size=[2000, 1000]", "domain.n_floes=1"]))
    with pytest.raises(ConfigError, match=r"grains\.max_grains") as e:
        grain_floes(floes, 10.0, max_grains=1000)
    assert e.value.key == "grains.max_grains"


# ---------------------------------------------------------------- splitting


def read(path):
    with h5py.File(path, "r") as f:
        return {"floe_id": f["snapshot/floe_id"][()], "x": f["snapshot/x"][()],
                "y": f["snapshot/y"][()], "area": f["floe/area"][()],
                "gid_a": f["bond/gid_a"][()], "gid_b": f["bond/gid_b"][()],
                "broken": f["broken_bond/bond"][()], "rows": f["broken_bond/row_size"][()],
                "time": f["snapshot/time"][()]}


def test_a_floe_under_a_load_below_its_strength_stays_whole(runs):
    r = read(runs["below"])
    assert len(r["time"]) == 4 and len(r["area"]) == 32
    assert len(r["broken"]) == 0
    assert np.all(r["floe_id"] == 0)  # one floe, labelled by its smallest gid


def test_above_its_strength_the_floe_splits_into_pieces_that_keep_its_area(runs):
    r = read(runs["above"])
    labels = r["floe_id"]
    assert len(np.unique(labels[-1])) >= 2
    assert np.all(labels[0] == 0)  # whole at t = 0
    sizes = floe_size_distribution(runs["above"])
    assert sizes.n_floes[-1] == len(np.unique(labels[-1])) and sizes.n_floes[0] == 1
    for areas in sizes.areas:
        assert abs(areas.sum() - LX * LY) <= 1e-12 * LX * LY
    # the pieces are the components of the file's bonds less those broken by then
    start = np.concatenate([[0], np.cumsum(r["rows"])])
    for k in range(len(r["time"])):
        keep = np.ones(len(r["gid_a"]), bool)
        keep[r["broken"][start[k]:start[k + 1]]] = False
        oracle = components(len(r["area"]), r["gid_a"][keep], r["gid_b"][keep])
        assert np.array_equal(labels[k], oracle)


def test_the_floe_size_distribution_command_writes_a_table_and_a_figure(runs, tmp_path,
                                                                        capsys):
    png = tmp_path / "fsd.png"
    assert fsd_main([str(runs["above"]), "-o", str(png), "--min-area", "1e4"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1] == "time_s n_floes largest_m2 exponent" and len(lines) == 2 + 4 + 1
    assert lines[2].split()[:3] == ["0", "1", "2e+06"]
    assert png.stat().st_size > 10_000
    sizes = floe_size_distribution(runs["above"], min_area=1e4)
    assert np.isnan(sizes.exponent[0])  # one floe: nothing to fit
    assert np.isfinite(sizes.exponent[-1]) or sizes.n_floes[-1] < 3
    assert fsd_main([str(tmp_path / "missing.h5")]) == 2


def test_a_restart_continues_the_pieces_with_the_same_bits(runs):
    path = runs["above"]
    before = read(path)["floe_id"]
    after = sorted(path.parent.glob("above.ckpt-*.h5"))[1]  # t = 10 s: 42 bonds broken
    cfg = stretch_config(2.0, "output.checkpoint_interval=5")
    experiments.run(cfg, output=path, restart=after, comm=MPI.COMM_SELF)
    assert np.array_equal(read(path)["floe_id"], before)
    assert len(np.unique(before[-1])) > len(np.unique(before[2]))  # it broke after 10 s


@pytest.mark.mpi
def test_the_pieces_are_the_same_on_any_number_of_ranks(runs, comm, mpi_tmp_path):
    experiments.run(stretch_config(2.0), output=mpi_tmp_path / "many.h5", comm=comm)
    one, many = read(runs["above"]), read(mpi_tmp_path / "many.h5")  # 1 rank, comm's
    assert len(np.unique(one["floe_id"][-1])) >= 2
    for key in ("floe_id", "x", "y", "broken", "rows"):
        assert np.array_equal(one[key], many[key]), key
