"""Growth and melt (issue 19): the zero-layer thermodynamic step (pdem.thermo).

Checked here: a floe under constant forcing grows as h² = h0² + 2 k_i (T_f - T_s) t /
(ρ_i L_f) and melts linearly at the freezing point (the analytic solutions of
Semtner's zero-layer balance), the general case against a Runge-Kutta integration,
lateral melt shrinks a square as the inward offset of its sides (shapely's buffer,
the oracle), the ice volume budget closes to round-off with growth, melt and removal
under a gridded air temperature, a removed floe breaks its bonds and is reported,
bad keys and files are errors naming them, and 1 and 2 ranks give the same bits.
"""

import math

import numpy as np
import pytest
import shapely
import xarray as xr
from mpi4py import MPI
from pyproj import CRS, Transformer

from pdem import cases, config
from pdem.config import ConfigError
from pdem.floes import FloeSet
from pdem.forcing import ForcingError, flow_from_config
from pdem.geometry import field_from_polygons
from pdem.kernels.thermo import basal_thickness
from pdem.simulation import Simulation

RHO, K_I, L_F, T_F = 920.0, 2.03, 3.34e5, 271.35
ORIGIN = (-5.0, 78.0)
HOUR = 3600.0


def thermo_cfg(*sets):
    return config.apply_overrides(config.Config(), [
        "drag.enabled=false", "domain.walls=[]", "domain.size=[40e3, 40e3]",
        "time.dt=600.0", "thermo.enabled=true", f"thermo.interval={HOUR}",
        "thermo.ocean_heat_flux=0.0", f"geo.origin_lonlat=[{ORIGIN[0]}, {ORIGIN[1]}]",
        "bond.enabled=false", *sets])


def square(x0, y0, side):
    return np.array([[x0, y0], [x0 + side, y0], [x0 + side, y0 + side], [x0, y0 + side]])


def hexagon(cx, cy, r):
    a = np.arange(6) * np.pi / 3 + 0.1
    return np.stack([cx + r * np.cos(a), cy + r * np.sin(a)], axis=1)


def floes_of(polygons, h):
    return FloeSet.from_field(field_from_polygons(polygons, thickness=h), density=RHO)


def run(sim, hours):
    """Run to `hours` intervals integrated (the step after the last interval starts it)."""
    sim.run(hours * HOUR + sim.config.time.dt, progress=False)
    rec = sim.diagnostics()
    assert rec["thermo_time"] == hours * HOUR
    return rec


def test_a_floe_grows_at_the_analytic_rate():
    t_air = 248.15
    f0 = floes_of([square(1e3, 1e3, 2e3)], 0.3)
    sim = Simulation(f0.copy(), thermo_cfg(f"thermo.air_temperature={t_air}"))
    run(sim, 10)
    f, t = sim.floes, 10 * HOUR
    h = math.sqrt(0.3**2 + 2 * K_I * (T_F - t_air) * t / (RHO * L_F))
    assert f.h[0] == pytest.approx(h, rel=1e-13, abs=0)
    assert h > 0.315  # it grew 1.8 cm: the test sees the growth
    assert f.mass[0] == RHO * f.area[0] * f.h[0]
    assert f.inertia[0] / f.h[0] == pytest.approx(f0.inertia[0] / 0.3, rel=1e-13)
    assert f.area[0] == f0.area[0]  # no lateral melt configured


@pytest.mark.parametrize("gamma", [0.0, 5.0])
def test_a_floe_at_the_freezing_point_melts_linearly(gamma):
    t_air, f_ocean = 280.0, 30.0
    sim = Simulation(floes_of([square(1e3, 1e3, 2e3)], 1.5), thermo_cfg(
        f"thermo.air_temperature={t_air}", f"thermo.ocean_heat_flux={f_ocean}",
        f"thermo.surface_exchange={gamma}"))
    rec = run(sim, 8)
    t = 8 * HOUR
    flux = f_ocean + gamma * (t_air - 273.15)  # basal, and surface melt above T_m
    h = 1.5 - flux * t / (RHO * L_F)
    assert sim.floes.h[0] == pytest.approx(h, rel=1e-13, abs=0)
    assert rec["thermo_growth"] == 0.0
    assert rec["thermo_melt"] == pytest.approx((1.5 - h) * sim.floes.area[0], rel=1e-12)


@pytest.mark.parametrize("h0, f_ocean, t_air", [(1.0, 2.0, 253.15), (3.0, 40.0, 245.0),
                                                (0.5, -5.0, 260.0)])
def test_growth_against_an_ocean_heat_flux_is_the_exact_solution(h0, f_ocean, t_air):
    a = K_I * (T_F - t_air) / (RHO * L_F)
    b = f_ocean / (RHO * L_F)
    t_end, n = 30 * 86400.0, 3000

    def rate(h):
        return a / h - b

    h, dt = h0, t_end / n  # the oracle: classical Runge-Kutta, error ~ dt^4
    for _ in range(n):
        k1 = rate(h)
        k2 = rate(h + 0.5 * dt * k1)
        k3 = rate(h + 0.5 * dt * k2)
        k4 = rate(h + dt * k3)
        h += dt * (k1 + 2 * k2 + 2 * k3 + k4) / 6
    assert basal_thickness(h0, a, b, t_end) == pytest.approx(h, rel=1e-10)
    assert abs(h - h0) > 0.05 * h0


def test_lateral_melt_shrinks_a_square_by_the_offset_of_its_sides():
    w = 2e-3  # m/s: 7.2 m an hour
    side = 1500.0
    f0 = floes_of([square(1e3, 1e3, side), hexagon(20e3, 20e3, 900.0)], 1.0)
    sim = Simulation(f0.copy(), thermo_cfg("thermo.air_temperature=271.35",
                                           f"thermo.lateral_melt_rate={w}"))
    rec = run(sim, 5)
    f, t = sim.floes, 5 * HOUR
    sq = shapely.Polygon(square(1e3, 1e3, side)).buffer(-w * t, join_style="mitre")
    assert f.area[0] == pytest.approx(sq.area, rel=1e-12)
    assert shapely.Polygon(f.polygon(0)).symmetric_difference(sq).area < 1e-9 * sq.area
    # the hexagon keeps its shape and centroid: scaled by s each hour, its area
    # loses its perimeter times w dt to first order
    hexa = shapely.Polygon(f.polygon(1))
    s = math.sqrt(f.area[1] / f0.area[1])
    np.testing.assert_allclose(hexa.centroid.coords[0], (f0.x[1], f0.y[1]), rtol=1e-14)
    assert hexa.convex_hull.area == pytest.approx(hexa.area, rel=1e-14)
    assert f.radius[1] == pytest.approx(s * f0.radius[1], rel=1e-13)
    assert f.inertia[1] == pytest.approx(s**4 * f0.inertia[1], rel=1e-12)
    assert f.mass[1] == RHO * f.area[1] * f.h[1]
    per = shapely.Polygon(f0.polygon(1)).length
    lost = f0.area[1] - f.area[1]
    assert lost == pytest.approx(per * w * t, rel=2 * per * w * t / f0.area[1])
    melt = float(np.sum((f0.area - f.area) * f.h))
    assert rec["thermo_lateral_melt"] == pytest.approx(melt, rel=1e-12)
    assert rec["thermo_melt"] == rec["thermo_lateral_melt"]  # T_air = T_f: no basal change


def write_t2m(path, units="K", t0=262.0, name="t2m", slope=3e-4):
    """A t2m field on a projected EPSG:3413 grid (a CF grid_mapping), linear in the model
    plane: t0 + 3e-4 x (K, x in m), so bilinear interpolation is exact; two times."""
    to = Transformer.from_crs(CRS.from_epsg(4326), CRS("EPSG:3413"), always_xy=True)
    x0, y0 = to.transform(*ORIGIN)
    gx = x0 + np.arange(-10e3, 60e3, 5e3)
    gy = y0 + np.arange(-10e3, 60e3, 5e3)
    xx, _ = np.meshgrid(gx, gy)
    t2m = t0 + slope * (xx - x0)
    xr.Dataset({name: (("time", "y", "x"), np.stack([t2m, t2m]),
                        {"units": units, "grid_mapping": "crs"}),
                "crs": ((), 0, CRS("EPSG:3413").to_cf())},
               coords={"time": ("time", [0.0, 240.0], {"units": "hours since 2000-01-01"}),
                       "x": ("x", gx, {"units": "m", "axis": "X"}),
                       "y": ("y", gy, {"units": "m", "axis": "Y"})}).to_netcdf(path)
    return path


def budget_floes():
    """Floes along x under 262 K .. 272 K of write_t2m, of several sizes and thicknesses:
    #0 grows, #2 and #3 melt, #1 (small) is removed by area after 3 h, #4 (thin, above
    T_f: linear melt) by thickness after 6 h."""
    polys = [square(1e3, 5e3, 2e3), square(9e3, 5e3, 420.0), hexagon(17e3, 10e3, 1500.0),
             hexagon(25e3, 20e3, 1200.0), square(33e3, 5e3, 1e3)]
    return floes_of(polys, [0.4, 1.0, 2.5, 4.0, 0.1015])


@pytest.fixture(scope="module")
def budget_run(tmp_path_factory):
    path = write_t2m(tmp_path_factory.mktemp("t2m") / "t2m.nc")
    cfg = thermo_cfg(f"thermo.air_temperature_file={str(path)!r}",
                     "thermo.ocean_heat_flux=25.0", "thermo.lateral_melt_rate=5e-3",
                     "thermo.min_area=1e5", "thermo.min_thickness=0.1")
    sim = Simulation(budget_floes(), cfg)
    first = sim.diagnostics()
    last = run(sim, 12)
    return sim, first, last


def test_the_ice_volume_budget_closes_to_round_off(budget_run):
    sim, first, last = budget_run
    assert last["thermo_growth"] > 0 and last["thermo_melt"] > last["thermo_lateral_melt"] > 0
    assert last["thermo_removed"] > 0
    change = last["ice_volume"] - first["ice_volume"]
    budget = last["thermo_growth"] - last["thermo_melt"] - last["thermo_removed"]
    # each of the five sums is correctly rounded: they differ by a few ulp of the volume
    assert abs(change - budget) <= 8 * np.spacing(first["ice_volume"])
    f = sim.floes
    assert np.all(f.mass == RHO * f.area * f.h)


def test_floes_below_the_minimum_size_are_removed_and_reported(budget_run):
    sim, _, last = budget_run
    assert list(sim.floes.gid) == [0, 2, 3]
    assert last["thermo_n_removed"] == 2
    # a square's side loses 2 w dt = 36 m an hour: #1 at 3 h (312 m), #4 at 6 h (784 m)
    assert last["thermo_removed_area"] == pytest.approx(312.0**2 + 784.0**2, rel=1e-9)
    h4 = 0.1015 - 6 * HOUR * 25.0 / (RHO * L_F)  # above T_f: linear melt
    t_air = 262.0 + 3e-4 * 9210.0  # #1 melts a little, 3 hours under 264.8 K
    h1 = 1.0
    for _ in range(3):
        h1 = basal_thickness(h1, K_I * (T_F - t_air) / (RHO * L_F), 25.0 / (RHO * L_F), HOUR)
    assert last["thermo_removed"] == pytest.approx(312.0**2 * h1 + 784.0**2 * h4, rel=1e-9)


def test_the_air_temperature_of_the_file_sets_each_floe_s_growth(budget_run):
    sim, *_ = budget_run
    f = sim.floes  # #0 at x = 2 km grows under 262.6 K
    t_air = 262.0 + 3e-4 * f.x[0]
    a, b = K_I * (T_F - t_air) / (RHO * L_F), 25.0 / (RHO * L_F)
    h = 0.4
    for _ in range(12):
        h = basal_thickness(h, a, b, HOUR)
    assert f.h[0] == pytest.approx(h, rel=1e-12)
    assert f.h[0] > 0.402 and f.h[1] < 2.5 and f.h[2] < 4.0


def test_an_ocean_heat_flux_file_melts_each_floe_at_its_own_rate(tmp_path):
    path = write_t2m(tmp_path / "f.nc", units="W m-2", t0=10.0, name="fbot", slope=1e-3)
    floes = floes_of([square(1e3, 1e3, 2e3), square(20e3, 1e3, 2e3)], 2.0)
    sim = Simulation(floes, thermo_cfg("thermo.air_temperature=275.0",
                                       f"thermo.ocean_heat_flux_file={str(path)!r}"))
    run(sim, 6)
    f = sim.floes  # 12 and 31 W m-2 at x = 2 and 21 km: linear melt at T_s = T_f
    np.testing.assert_allclose(f.h, 2.0 - (10.0 + 1e-3 * f.x) * 6 * HOUR / (RHO * L_F),
                               rtol=1e-13)


def test_a_removed_floe_breaks_its_bonds():
    big, small = square(0.0, 0.0, 2e3), square(2e3, 0.0, 400.0)
    cfg = thermo_cfg("bond.enabled=true", "thermo.air_temperature=271.35", "time.dt=0.25",
                     "thermo.interval=2.0", "thermo.lateral_melt_rate=10.0",
                     "thermo.min_area=1e5")  # the small side: 400, 360, 320, 280 m
    sim = Simulation(floes_of([big, small], 1.0), cfg)
    assert sim.diagnostics()["n_bonds"] == 1
    sim.run(6.0, progress=False)
    assert sim.floes.n == 2  # the third interval is integrated at the start of the next step
    sim.run(6.25, progress=False)
    rec = sim.diagnostics()
    assert rec["thermo_n_removed"] == 1 and list(sim.floes.gid) == [0]
    assert rec["n_broken_bonds"] == 1 and rec["n_bonds"] == 0
    assert sim.bonds.table.n == 0


@pytest.mark.parametrize("sets, key, rule", [
    (["thermo.interval=0"], "thermo.interval", "> 0"),
    (["thermo.lateral_melt=fast"], "thermo.lateral_melt", '"constant", "perovich"'),
    (["thermo.t_melt=270.0"], "thermo.t_melt", ">= thermo.t_freeze = 271.35 K"),
    (["thermo.lateral_melt=perovich"], "thermo.water_temperature_excess", "> 0 when"),
    (["thermo.k_i=-2.0"], "thermo.k_i", "> 0"),
    (["thermo.min_area=-1.0"], "thermo.min_area", ">= 0"),
])
def test_bad_thermo_keys_are_errors_naming_them(sets, key, rule):
    with pytest.raises(ConfigError, match=rule) as e:
        thermo_cfg(*sets)
    assert e.value.key == key and key in str(e.value)


def test_bad_air_temperature_files_are_errors_naming_them(tmp_path):
    floes = floes_of([square(1e3, 1e3, 2e3)], 1.0)
    with pytest.raises(ForcingError, match=r"nope\.nc: no such air temperature file "
                                           r"\(thermo\.air_temperature_file\)"):
        Simulation(floes.copy(), thermo_cfg(
            f"thermo.air_temperature_file={str(tmp_path / 'nope.nc')!r}"))
    celsius = write_t2m(tmp_path / "c.nc", units="degC", t0=-10.0)
    with pytest.raises(ForcingError, match=r"c\.nc: variable 't2m' has units 'degC', not a "
                                           r"temperature in kelvin"):
        Simulation(floes.copy(), thermo_cfg(f"thermo.air_temperature_file={str(celsius)!r}"))
    path = write_t2m(tmp_path / "t.nc")
    with pytest.raises(ForcingError, match=r"variable 'tas' \(thermo.air_temperature_variable"):
        Simulation(floes.copy(), thermo_cfg(f"thermo.air_temperature_file={str(path)!r}",
                                            "thermo.air_temperature_variable=tas"))
    far = floes_of([square(100e3, 1e3, 2e3)], 1.0)  # beyond the grid: before the first step
    sim = Simulation(far, thermo_cfg(f"thermo.air_temperature_file={str(path)!r}"))
    with pytest.raises(ForcingError, match=r"t\.nc: a floe at .* lies outside the grid"):
        sim.run(HOUR, progress=False)
    assert sim.iteration == 0


def test_presets_leave_thermodynamics_off():
    for name in config.PRESETS:
        assert not config.preset(name).thermo.enabled


# ------------------------------------------------------------------ 1 and 2 ranks


def field_cfg(path, *sets):
    return config.apply_overrides(config.preset("ridging"), [
        "domain.n_floes=36", "domain.size=[24e3, 12e3]", "wind.speed=8.0",
        f"geo.origin_lonlat=[{ORIGIN[0]}, {ORIGIN[1]}]", "thermo.enabled=true",
        "thermo.interval=2.0", f"thermo.air_temperature_file={str(path)!r}",
        "thermo.ocean_heat_flux=300.0", "thermo.lateral_melt_rate=0.1",
        "thermo.min_area=3.041e6", *sets])  # three at once, one after ~4 s


def field_run(cfg, comm, steps):
    floes = cases.initial_floes(cfg)
    rng = np.random.default_rng(7)  # the same on every rank: the floes collide at once
    floes.u[:] = rng.normal(0.0, 0.3, floes.n)
    floes.v[:] = rng.normal(0.0, 0.3, floes.n)
    bonds = None
    if cfg.bond.enabled:  # frozen before the decomposition, as pdem.experiments does
        from pdem.bonds import freeze

        bonds = freeze(floes, cfg.bond.freeze_tolerance)
    exchange = None
    if comm.Get_size() > 1:
        from pdem.parallel.setup import decompose

        floes, exchange = decompose(floes, cfg, comm)
    sim = Simulation(floes, cfg, walls=cases.basin_walls(cfg),
                     wind=flow_from_config(cfg.wind, cfg.domain.size), comm=comm,
                     exchange=exchange, bonds=bonds)
    recs = []
    for k in range(steps):
        sim.step()
        if k % 25 == 24:
            recs.append(sim.diagnostics())
    return sim, recs


@pytest.mark.mpi
@pytest.mark.parametrize("sets", [(), ("bond.enabled=true", "bond.sigma_n=1e6")],
                         ids=["colliding", "bonded"])
def test_growth_melt_and_removal_are_the_same_bits_on_any_number_of_ranks(comm, mpi_tmp_path,
                                                                          sets):
    path = mpi_tmp_path / "t2m.nc"
    if comm.Get_rank() == 0:
        write_t2m(path, t0=262.0)
    comm.Barrier()
    cfg = field_cfg(path, *sets)
    steps = 100
    ref, ref_recs = field_run(cfg, MPI.COMM_SELF, steps)
    sim, recs = field_run(cfg, comm, steps)
    # three removed at the first thermodynamic step, one more later
    assert ref_recs[-1]["thermo_n_removed"] > ref_recs[0]["thermo_n_removed"] > 0
    if sets:  # the removed floes' bonds broke, on whichever rank holds them
        assert ref_recs[-1]["n_broken_bonds"] > ref_recs[0]["n_broken_bonds"] > 0
    else:  # ghosts in contact all along
        assert min(r["n_contacts"] for r in ref_recs) > 0
    assert recs == ref_recs
    mine = sim.floes
    idx = np.searchsorted(ref.floes.gid, mine.gid)
    assert np.array_equal(ref.floes.gid[idx], mine.gid)
    for name in ("x", "y", "u", "v", "omega", "h", "area", "mass", "inertia", "radius"):
        np.testing.assert_array_equal(getattr(mine, name), getattr(ref.floes, name)[idx],
                                      err_msg=name)
    assert comm.allreduce(mine.n) == ref.floes.n


def test_a_checkpoint_after_floes_were_removed_holds_the_live_floes_and_the_budget(tmp_path):
    from pdem.checkpoint import read_checkpoint
    from pdem.fields import PER_FLOE

    cfg = thermo_cfg("thermo.air_temperature=265.0", "thermo.lateral_melt_rate=5e-3",
                     "thermo.min_area=1e5", "thermo.ocean_heat_flux=5.0")
    sim = Simulation(budget_floes(), cfg)
    sim.enable_checkpoints(tmp_path / "out.h5", signals=False)
    sim.run(3 * HOUR + 600.0, progress=False)
    assert list(sim.floes.gid) == [0, 2, 3, 4]  # #1 went at 3 h
    ck = read_checkpoint(sim.write_checkpoint())
    assert ck.n_floes == 5 and ck.floes.n == 4
    assert ck.tables["removed_floe"]["gid"].tolist() == [1]
    assert ck.tables["removed_floe"]["time_removed"].tolist() == [3 * HOUR]
    for name in PER_FLOE:
        np.testing.assert_array_equal(getattr(ck.floes, name), getattr(sim.floes, name), name)
    np.testing.assert_array_equal(ck.floes.body_verts, sim.floes.body_verts)
    back = Simulation(ck.floes, cfg)  # a restart continues the sums, not from zero
    back.restore(ck)
    assert back.diagnostics() == sim.diagnostics()
    assert back.thermo.removed_gid.tolist() == [1]


def test_an_output_file_holds_the_budget_and_the_changing_floes(tmp_path):
    from pdem import experiments
    from pdem.output import open_output

    cfg = config.apply_overrides(config.preset("ridging"), [
        "domain.n_floes=8", "domain.size=[8e3, 8e3]", "wind.speed=0.0", "time.t_end=30.0",
        "time.diagnostics_interval=10.0", "output.snapshot_interval=10.0",
        "thermo.enabled=true", "thermo.interval=5.0", "thermo.lateral_melt_rate=5.0",
        "thermo.air_temperature=250.0", "thermo.min_area=5.5e6"])
    recs = experiments.run(cfg, output=tmp_path / "run.h5")
    assert recs[-1]["thermo_n_removed"] > 0 and recs[-1]["thermo_lateral_melt"] > 0
    ds = open_output(tmp_path / "run.h5")
    h = ds["ice_thickness"].values  # (time, floe)
    assert np.all(np.isfinite(h[0])) and np.isnan(h[-1]).sum() == recs[-1]["thermo_n_removed"]
    assert np.all(h[-1][np.isfinite(h[-1])] > h[0][np.isfinite(h[-1])])  # grown at 250 K
    area = ds["ice_area"].values
    assert np.all(area[-1][np.isfinite(area[-1])] < area[0][np.isfinite(area[-1])])
    diag = xr.open_dataset(tmp_path / "run.h5", group="diagnostics")
    assert diag["thermo_removed"].attrs["units"] == "m3"
    np.testing.assert_array_equal(diag["thermo_growth"].values, [r["thermo_growth"]
                                                                  for r in recs])
