"""Floe fields seeded in the ocean of a basin with land (issue 16, pdem.seeding).

A 200 km square basin minus an island (a pentagon) and a concave coast (a block in
the upper right with a fjord that cuts an ocean pocket off at the top edge) is
filled at a target concentration: the floe areas' fitted power-law exponent is the
asked one to 0.05 and the concentration the asked one to 1 %, no floe overlaps land
or another floe (shapely, the oracle), every floe is convex, the seed gives the
bits. The fit recovers the exponent of plain samples; lognormal thickness has the
asked mean and standard deviation; a gridded thickness file (lon/lat or projected,
written here) is sampled at the centroids to the analytic value of a linear field,
and a file that does not cover the floes is an error naming it.
"""

import math

import numpy as np
import pytest
import shapely
import xarray as xr
from pyproj import CRS, Transformer

from pdem import cases, config
from pdem.forcing import ForcingError
from pdem.forcing.scalar import sample_scalar
from pdem.fsd import SeedingError, fit_power_law, power_law_mean, power_law_sample
from pdem.geometry import voronoi_field
from pdem.kernels.polygon import csr_is_convex_ccw
from pdem.seeding import basin_ocean, lognormal_thickness, ocean_field

L = 200e3
ISLAND = shapely.Polygon([(60e3, 60e3), (95e3, 55e3), (110e3, 85e3), (85e3, 110e3),
                          (55e3, 95e3)])
COAST = shapely.Polygon([(140e3, 200e3), (140e3, 150e3), (170e3, 120e3), (200e3, 130e3),
                         (200e3, 200e3), (175e3, 200e3), (170e3, 160e3), (155e3, 200e3)])
LAND = [ISLAND, COAST]
OCEAN = basin_ocean((0.0, 0.0, L, L), LAND)
DRY = shapely.union_all(LAND)
# the power law of the checks: alpha 1.75 on [0.5, 500] km^2: ~3,900 floes at C = 0.8
ALPHA, A_MIN, A_MAX = 1.75, 5e5, 5e8


def overlaps(field):
    """Largest overlap (m^2) of two floes, and whether any floe meets land."""
    polys = field.to_shapely()
    i, j = shapely.STRtree(polys).query(polys, predicate="intersects")
    m = i < j
    inter = shapely.area(shapely.intersection(polys[i[m]], polys[j[m]])) if m.any() else [0.0]
    return float(np.max(inter)), bool(shapely.intersects(DRY, polys).any())


def all_convex(field):
    out = np.zeros(field.n, dtype=np.bool_)
    csr_is_convex_ccw(field.offsets, field.verts, field.tol, out)
    return bool(out.all())


@pytest.fixture(scope="module")
def power_fields():
    return {seed: ocean_field(OCEAN, 0.8, size_law="power_law", exponent=ALPHA,
                              min_area=A_MIN, max_area=A_MAX, seed=seed, bounds=(0, 0, L, L))
            for seed in (1, 2)}


def test_the_ocean_is_the_basin_less_the_land():
    assert OCEAN.area == pytest.approx(L * L - DRY.area, rel=1e-12)
    assert len(shapely.get_parts(OCEAN)) == 2  # the fjord's pocket is cut off
    with pytest.raises(SeedingError, match="covers the whole basin"):
        basin_ocean((0, 0, 10.0, 10.0), [shapely.box(-1, -1, 11, 11)])


@pytest.mark.parametrize("seed", [1, 2])
def test_power_law_field_has_the_asked_exponent_and_concentration(power_fields, seed):
    f = power_fields[seed]
    a = f.areas()
    assert f.n > 3000
    assert a.min() >= A_MIN * (1 - 1e-9) and a.max() <= A_MAX * (1 + 1e-9)
    assert abs(fit_power_law(a, A_MIN, A_MAX) - ALPHA) < 0.05
    c = a.sum() / OCEAN.area
    assert abs(c - 0.8) < 0.01 * 0.8
    biggest, on_land = overlaps(f)
    assert not on_land
    assert biggest <= 1e-9 * A_MIN
    assert all_convex(f)
    # every floe lies in the ocean (shapely's area of the parts on land is 0)
    assert shapely.area(shapely.intersection(f.to_shapely(), DRY)).max() == 0.0


def test_power_law_field_at_high_concentration_and_a_steeper_law():
    f = ocean_field(OCEAN, 0.9, size_law="power_law", exponent=2.1, min_area=1e6,
                    max_area=1e9, seed=7, bounds=(0, 0, L, L))
    a = f.areas()
    assert f.n > 3000
    assert abs(fit_power_law(a, 1e6, 1e9) - 2.1) < 0.05
    assert abs(a.sum() / OCEAN.area - 0.9) < 0.01 * 0.9
    biggest, on_land = overlaps(f)
    assert not on_land and biggest <= 1e-9 * 1e6
    assert all_convex(f)


def test_same_seed_same_bits_and_another_seed_another_field():
    ocean = basin_ocean((0, 0, 60e3, 60e3), [shapely.Point(30e3, 30e3).buffer(8e3, 8)])
    kw = dict(size_law="power_law", exponent=1.9, min_area=2e5, max_area=5e7)
    a = ocean_field(ocean, 0.7, seed=3, **kw)
    b = ocean_field(ocean, 0.7, seed=3, **kw)
    c = ocean_field(ocean, 0.7, seed=4, **kw)
    np.testing.assert_array_equal(a.offsets, b.offsets)
    np.testing.assert_array_equal(a.verts, b.verts)
    np.testing.assert_array_equal(a.thickness, b.thickness)
    assert a.n != c.n or not np.array_equal(a.verts, c.verts)
    u1 = ocean_field(ocean, 0.7, size_law="uniform", n_floes=300, seed=3)
    u2 = ocean_field(ocean, 0.7, size_law="uniform", n_floes=300, seed=3)
    u3 = ocean_field(ocean, 0.7, size_law="uniform", n_floes=300, seed=5)
    np.testing.assert_array_equal(u1.verts, u2.verts)
    assert not np.array_equal(u1.verts, u3.verts)


def test_uniform_law_has_the_asked_mean_area_and_concentration():
    mean = 8e6
    f = ocean_field(OCEAN, 0.75, size_law="uniform", mean_floe_area=mean, seed=11,
                    bounds=(0, 0, L, L))
    a = f.areas()
    n_asked = round(0.75 * OCEAN.area / mean)
    assert f.n >= 0.99 * n_asked  # at most 1 % of coastal scraps dropped
    assert abs(a.mean() / mean - 1.0) < 0.01  # stated tolerance: 1 %
    assert abs(a.sum() / OCEAN.area - 0.75) < 0.01 * 0.75
    biggest, on_land = overlaps(f)
    assert not on_land and biggest <= 1e-9 * a.min()
    assert all_convex(f)
    # interior floes are their Voronoi cells shrunk by one factor: sqrt(C) in length
    # when no coast is near (the factor is set on the whole ocean, so slightly above)
    assert np.median(a) < mean


def test_bad_parameters_are_errors_naming_them():
    with pytest.raises(SeedingError, match=r"concentration = 1\.2"):
        ocean_field(OCEAN, 1.2, n_floes=10)
    with pytest.raises(SeedingError, match="min_area and max_area"):
        ocean_field(OCEAN, 0.5, size_law="power_law")
    with pytest.raises(SeedingError, match="max_area = 1e\\+11"):
        ocean_field(OCEAN, 0.5, size_law="power_law", min_area=1e6, max_area=1e11)
    with pytest.raises(SeedingError, match="exactly one of n_floes and mean_floe_area"):
        ocean_field(OCEAN, 0.5)
    with pytest.raises(SeedingError, match="not a shapely Polygon"):
        ocean_field(shapely.Point(0, 0), 0.5, n_floes=3)


# ----------------------------------------------------------------------------- the fit


@pytest.mark.parametrize("alpha", [1.0, 1.5, 1.75, 2.0, 2.5, 3.0])
def test_the_fit_recovers_the_exponent_of_samples(alpha):
    rng = np.random.default_rng(int(alpha * 100))
    lo, hi, n = 1e4, 1e8, 20000
    a = power_law_sample(rng, n, alpha, lo, hi)
    assert a.min() >= lo and a.max() <= hi
    # the standard error of the MLE: 1 / sqrt(n Var[log A]) (Fisher information)
    t = np.log(a)
    se = 1.0 / math.sqrt(n * float(np.var(t)))
    assert abs(fit_power_law(a, lo, hi) - alpha) < 4 * se
    # the law's mean against the samples' (its spread: std / sqrt(n))
    assert abs(a.mean() - power_law_mean(alpha, lo, hi)) < 5 * a.std() / math.sqrt(n)


def test_the_fit_is_the_likelihood_maximum_and_ignores_areas_out_of_range():
    rng = np.random.default_rng(5)
    lo, hi = 1e3, 1e7
    a = power_law_sample(rng, 5000, 1.8, lo, hi)
    alpha = fit_power_law(a, lo, hi)

    def loglik(al):  # eq. 3 of docs/seeding.md
        norm = (al - 1) / (lo ** (1 - al) - hi ** (1 - al))
        return len(a) * math.log(norm) - al * float(np.log(a).sum())

    for d in (1e-3, -1e-3):
        assert loglik(alpha) > loglik(alpha + d)
    assert fit_power_law(np.r_[a, 1.0, 1e9], lo, hi) == alpha
    with pytest.raises(SeedingError, match="needs at least 2"):
        fit_power_law([5e3, 0.1], lo, hi)


# ----------------------------------------------------------------------------- thickness


def lognormal_moments(mean, std):
    """Mean, std and the 4th central moment of the lognormal law."""
    s2 = math.log1p((std / mean) ** 2)
    excess = math.exp(4 * s2) + 2 * math.exp(3 * s2) + 3 * math.exp(2 * s2) - 6
    return mean, std, std ** 4 * (excess + 3)


def test_lognormal_thickness_has_the_asked_mean_and_std():
    mean, std, n = 1.5, 0.6, 20000
    h = lognormal_thickness(n, mean, std, seed=9)
    _, _, mu4 = lognormal_moments(mean, std)
    assert abs(h.mean() - mean) < 4 * std / math.sqrt(n)
    se_std = math.sqrt((mu4 - std ** 4) / (4 * std ** 2 * n))  # delta method on s^2
    assert abs(h.std(ddof=1) - std) < 4 * se_std
    np.testing.assert_array_equal(h, lognormal_thickness(n, mean, std, seed=9))
    assert not np.array_equal(h, lognormal_thickness(n, mean, std, seed=10))


def test_initial_floes_take_the_lognormal_law_per_floe():
    cfg = config.apply_overrides(config.Config(), [
        "domain.n_floes=3000", "ice.thickness=2.0", "ice.thickness_law=lognormal",
        "ice.thickness_std=0.5"])
    floes = cases.initial_floes(cfg)
    assert floes.n == 3000
    _, _, mu4 = lognormal_moments(2.0, 0.5)
    assert abs(floes.h.mean() - 2.0) < 4 * 0.5 / math.sqrt(3000)
    assert abs(floes.h.std(ddof=1) - 0.5) < 4 * math.sqrt((mu4 - 0.5 ** 4) / (4 * 0.25 * 3000))
    np.testing.assert_allclose(floes.mass, cfg.ice.rho_i * floes.area * floes.h, rtol=1e-15)


ORIGIN = (-6.0, 77.0)
START = "2024-03-01T00:00:00"


def linear(a, b):
    return 1.2 + 0.03 * a + 0.05 * (b - 75.0)


def write_lonlat(path, lon, lat, name="sithick", units="m", nan_box=None):
    aa, bb = np.meshgrid(lon, lat)
    h = linear(aa, bb)
    if nan_box is not None:
        (lo0, lo1), (la0, la1) = nan_box
        h[(aa >= lo0) & (aa <= lo1) & (bb >= la0) & (bb <= la1)] = np.nan
    xr.Dataset({name: (("time", "lat", "lon"), h[None], {"units": units,
                                                         "standard_name": "sea_ice_thickness"})},
               coords={"time": ("time", [0.0], {"units": "hours since 2024-03-01"}),
                       "lat": ("lat", lat, {"units": "degrees_north"}),
                       "lon": ("lon", lon, {"units": "degrees_east"})}).to_netcdf(path)
    return path


def lonlat_of(x, y, crs="EPSG:3413"):
    """Oracle: model-plane points to (lon, lat) with pyproj."""
    to = Transformer.from_crs(CRS.from_epsg(4326), CRS(crs), always_xy=True)
    back = Transformer.from_crs(CRS(crs), CRS.from_epsg(4326), always_xy=True)
    x0, y0 = to.transform(*ORIGIN)
    lon, lat = back.transform(np.asarray(x) + x0, np.asarray(y) + y0)
    return np.asarray(lon), np.asarray(lat)


def file_cfg(path, *sets):
    return config.apply_overrides(config.Config(), [
        "domain.size=[100e3, 100e3]", "domain.n_floes=400", "domain.concentration=0.7",
        "ice.thickness_law=file", f"ice.thickness_file={str(path)!r}",
        f"geo.origin_lonlat=[{ORIGIN[0]}, {ORIGIN[1]}]", f"geo.start_date={START}", *sets])


def test_a_lonlat_thickness_file_is_sampled_at_the_centroids(tmp_path):
    # descending latitude, as many products store it; linear in lon and lat, so
    # bilinear interpolation is exact
    path = write_lonlat(tmp_path / "h.nc", np.arange(-20.0, 20.01, 0.25),
                        np.arange(85.0, 70.0 - 0.01, -0.1))
    floes = cases.initial_floes(file_cfg(path))
    lon, lat = lonlat_of(floes.x, floes.y)
    np.testing.assert_allclose(floes.h, linear(lon, lat), rtol=1e-9, atol=0)
    assert np.ptp(floes.h) > 0.1  # the field varies across the basin


def test_a_projected_thickness_file_is_sampled_at_the_centroids(tmp_path):
    # a grid in EPSG:3413 metres (a CF grid_mapping), h linear in grid x and y
    to = Transformer.from_crs(CRS.from_epsg(4326), CRS("EPSG:3413"), always_xy=True)
    x0, y0 = to.transform(*ORIGIN)
    gx = x0 + np.arange(-50e3, 150e3, 5e3)
    gy = y0 + np.arange(-50e3, 150e3, 4e3)
    xx, yy = np.meshgrid(gx, gy)
    h = 1.0 + 2e-6 * (xx - x0) + 3e-6 * (yy - y0)
    gm = CRS("EPSG:3413").to_cf()
    xr.Dataset({"sit": (("y", "x"), h * 100.0, {"units": "cm", "grid_mapping": "crs"}),
                "crs": ((), 0, gm)},
               coords={"x": ("x", gx / 1e3, {"units": "km", "axis": "X"}),
                       "y": ("y", gy / 1e3, {"units": "km", "axis": "Y"})}
               ).to_netcdf(tmp_path / "p.nc")
    rng = np.random.default_rng(1)
    x, y = rng.random(500) * 100e3, rng.random(500) * 100e3
    got = sample_scalar(tmp_path / "p.nc", "sit", x, y, crs="auto", origin_lonlat=ORIGIN)
    np.testing.assert_allclose(got, 1.0 + 2e-6 * x + 3e-6 * y, rtol=1e-12)


def test_a_thickness_file_that_does_not_cover_the_floes_is_an_error_naming_it(tmp_path):
    small = write_lonlat(tmp_path / "small.nc", np.arange(-7.0, -5.5, 0.25),
                         np.arange(76.5, 77.5, 0.1))
    with pytest.raises(ForcingError, match=r"small\.nc: the sithick field does not cover"):
        cases.initial_floes(file_cfg(small))
    holey = write_lonlat(tmp_path / "holey.nc", np.arange(-20.0, 20.01, 0.25),
                         np.arange(85.0, 70.0 - 0.01, -0.1), nan_box=((-5.0, -4.0), (77.0, 78.0)))
    with pytest.raises(ForcingError, match=r"holey\.nc: missing value \(NaN\) of sithick"):
        cases.initial_floes(file_cfg(holey))
    with pytest.raises(ForcingError, match=r"holey\.nc: variable 'hi' \(ice.thickness_variable"):
        cases.initial_floes(file_cfg(holey, "ice.thickness_variable=hi"))
    with pytest.raises(ForcingError, match=r"nope\.nc: no such thickness file"):
        cases.initial_floes(file_cfg(tmp_path / "nope.nc"))


# ----------------------------------------------------------------------------- the case


def test_initial_floes_keep_todays_field_when_concentration_is_unset():
    cfg = config.apply_overrides(config.Config(), ["domain.n_floes=200", "domain.shrink=0.1"])
    floes = cases.initial_floes(cfg)
    field = voronoi_field(domain=cfg.domain.size, n_floes=200, seed=cfg.domain.seed,
                          shrink=0.1)
    np.testing.assert_array_equal(floes.offsets, field.offsets)
    np.testing.assert_array_equal(floes.x, field.mass_properties()["cx"])
    np.testing.assert_array_equal(floes.h, 1.0)


def test_initial_floes_seed_the_ocean_around_land():
    cfg = config.apply_overrides(config.Config(), [
        "domain.size=[200e3, 200e3]", "domain.concentration=0.8", "domain.size_law=power_law",
        f"domain.min_floe_area={2 * A_MIN!r}", f"domain.max_floe_area={A_MAX!r}",
        "domain.seed=2"])
    floes = cases.initial_floes(cfg, land=LAND)
    assert floes.area.sum() / OCEAN.area == pytest.approx(0.8, rel=0.01)
    counts = np.diff(floes.offsets)
    world = floes.body_verts + np.repeat(np.stack([floes.x, floes.y], axis=1), counts, axis=0)
    polys = shapely.polygons(shapely.linearrings(world, indices=np.repeat(np.arange(floes.n),
                                                                          counts)))
    assert not shapely.intersects(DRY, polys).any()
    with pytest.raises(config.ConfigError, match=r"domain\.concentration is unset"):
        cases.initial_floes(config.Config(), land=LAND)
    with pytest.raises(SeedingError, match="covers the whole basin"):
        cases.initial_floes(cfg, land=[shapely.box(-1, -1, 3e5, 3e5)])


# ----------------------------------------------------------------------------- ranks


def seeded_run_cfg():
    size = 40e3
    return config.apply_overrides(config.preset("ridging"), [
        f"domain.size=[{size!r}, {size!r}]", "domain.concentration=0.75",
        "domain.size_law=power_law", "domain.min_floe_area=1e6",
        "domain.max_floe_area=5e7", "domain.fsd_exponent=1.6", "domain.seed=5",
        "ice.thickness_law=lognormal", "ice.thickness_std=0.3", "wind.speed=10.0"])


@pytest.mark.mpi
def test_a_seeded_field_is_the_same_on_every_rank(comm):
    import hashlib

    island = shapely.Point(20e3, 20e3).buffer(5e3, 6)
    floes = cases.initial_floes(seeded_run_cfg(), land=[island])
    digest = hashlib.sha256(b"".join(np.ascontiguousarray(a).tobytes() for a in (
        floes.x, floes.y, floes.h, floes.body_verts, floes.offsets))).hexdigest()
    assert len(set(comm.allgather(digest))) == 1
    assert floes.n > 100


def test_every_step_th_power_cell_is_the_whole_diagrams_cell():
    """power_cells(first, step) computes the cells first, first + step, ...: each the
    same bits as in the whole diagram (how ranks share a diagram, PowerDiagram)."""
    from pdem.kernels import seeding as ks
    from pdem.laguerre import LEAF, _cells

    rng = np.random.default_rng(4)
    n, box = 700, (0.0, 0.0, 5e3, 3e3)
    px, py = rng.uniform(0, 5e3, n), rng.uniform(0, 3e3, n)
    w = rng.uniform(0, 4e4, n)
    tree = ks.build_kdtree(px, py, w, LEAF)
    off, verts, label, *per_cell = _cells(px, py, w, box, tree, 0, 1)
    assert np.isclose(per_cell[0].sum(), 5e3 * 3e3, rtol=1e-12)  # the cells tile the box
    for step in (2, 3):
        for first in range(step):
            o, v, lab, *pc = _cells(px, py, w, box, tree, first, step)
            cells = np.arange(first, n, step)
            np.testing.assert_array_equal(np.diff(o), np.diff(off)[cells])
            rows = np.concatenate([np.arange(off[c], off[c + 1]) for c in cells])
            np.testing.assert_array_equal(v, verts[rows])
            np.testing.assert_array_equal(lab, label[rows])
            for a, b in zip(pc, per_cell, strict=True):
                np.testing.assert_array_equal(a, b[cells])


@pytest.mark.mpi
def test_ranks_sharing_the_work_near_land_get_the_one_rank_field(comm, monkeypatch):
    """ocean_field with comm: the ranks share the power diagrams' cells and the shapely
    work on the cells near land and gather it in order (pdem.laguerre.share_items,
    PowerDiagram): the field is bit for bit the one each rank builds alone, and on
    several ranks each did a part."""
    from pdem import laguerre

    seen = []
    alone_area = laguerre.Dry._overlap_area

    def spy(self, polys):
        seen.append(len(polys))
        return alone_area(self, polys)

    monkeypatch.setattr(laguerre.Dry, "_overlap_area", spy)
    kw = dict(size_law="power_law", exponent=ALPHA, min_area=A_MIN, max_area=A_MAX, seed=1,
              bounds=(0, 0, L, L))
    alone = ocean_field(OCEAN, 0.8, **kw)
    largest_alone = max(seen)
    seen.clear()
    shared = ocean_field(OCEAN, 0.8, comm=comm, **kw)
    for name in ("offsets", "verts", "thickness", "edge_i", "edge_j"):
        np.testing.assert_array_equal(getattr(shared, name), getattr(alone, name))
    if comm.Get_size() > 1:
        assert max(seen) < largest_alone  # the largest query was split
        assert largest_alone >= laguerre.MIN_SHARE * comm.Get_size()


def seeded_run(comm, steps=500):
    """The seeded field, its halves closing at 4 m/s (v = -2 m/s sign(y - Ly/2)),
    `steps` steps on comm."""
    from pdem.forcing import flow_from_config
    from pdem.simulation import Simulation

    cfg = config.apply_overrides(seeded_run_cfg(), ["domain.concentration=0.95"])
    floes = cases.initial_floes(cfg)
    floes.v[:] = -2.0 * np.sign(floes.y - 20e3)
    exchange = None
    if comm.Get_size() > 1:
        from pdem.parallel.setup import decompose

        floes, exchange = decompose(floes, cfg, comm)
    sim = Simulation(floes, cfg, walls=cases.basin_walls(cfg),
                     wind=flow_from_config(cfg.wind, cfg.domain.size), comm=comm,
                     exchange=exchange)
    for _ in range(steps):
        sim.step()
    return sim


@pytest.mark.mpi
def test_a_seeded_field_runs_bitwise_the_same_on_any_number_of_ranks(comm):
    from mpi4py import MPI
    from test_ridged_ice import assert_same_floes

    reference = seeded_run(MPI.COMM_SELF)
    sim = seeded_run(comm)
    d_ref, d_par = reference.diagnostics(), sim.diagnostics()
    assert d_ref["n_contacts"] > 10  # the floes were pressed together
    assert d_par == d_ref
    assert_same_floes(sim.floes, reference.floes)
