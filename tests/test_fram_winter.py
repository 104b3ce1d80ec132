"""The fram_winter case (issue 19, "A case that uses it all"; docs/lifecycle.md "Winter
Fram Strait"): the preset is fram_strait with breakable floes and refreezing, and its
set-up works end to end on a clipped-down box (a few floes against the coast): the
grains tile the seeded floes, their bonds join grains of one floe only, and a few steps
run with the bonds and the freezing clocks."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import shapely

from pdem import cases, config, datafiles
from pdem.bonds import mohr_coulomb_compressive_strength
from pdem.experiments import _grains
from pdem.forcing import flow_from_config
from pdem.simulation import Simulation

#: 40 km x 30 km at the box's lower-left corner (the Greenland coast and its fjords).
SMALL = ["domain.size=[40e3, 30e3]", "domain.max_floe_area=5e7", "time.t_end=40.0"]


def test_the_preset_is_fram_strait_with_breakable_floes_and_refreezing():
    w, f = config.preset("fram_winter"), config.preset("fram_strait")
    assert config.validate(w) is w
    assert w.grains.enabled and w.grains.grain_size == 2000.0
    assert w.weld.enabled and w.weld.air_temperature == "forcing" and not w.thermo.enabled
    assert w.thermo.air_temperature_file == w.wind.path == "forcing/era5_winter_fram.nc"
    assert (w.bond.sigma_n, w.bond.stress_scale) == (f.bond.sigma_n, 40.0)
    # crushing at the uniaxial strength of the bond's own Mohr-Coulomb line
    assert w.bond.compressive_strength == pytest.approx(mohr_coulomb_compressive_strength(
        w.bond.cohesion_ratio * w.bond.sigma_n, w.bond.tan_theta), rel=1e-15)
    assert f.bond.compressive_strength == 0.0  # the other presets: the paper's (19)
    assert not w.bond.enabled  # bonds within floes only: the floes meet by contact
    for sec in ("land", "drag", "ice"):
        assert getattr(w, sec) == getattr(f, sec), sec
    assert w.current == replace(f.current, path="forcing/cmems_current_fram_winter.nc")
    assert w.contact == replace(f.contact, design_floe_size=2000.0)  # the grains
    assert w.time.land_on_schedule == f.time.land_on_schedule is False
    assert w.time.integrator == f.time.integrator
    assert w.time.t_end == 3 * 86400.0  # several days, within the winter sample's four


@pytest.fixture(scope="module")
def small():
    cfg = config.apply_overrides(config.preset("fram_winter"), SMALL)
    land, polygons, _ = cases.land_from_config(cfg)
    floes = cases.initial_floes(cfg, land=polygons)
    grains, bonds = _grains(cfg, floes)
    return cfg, land, polygons, floes, grains, bonds


def test_the_grains_tile_the_seeded_floes_clear_of_the_coast(small):
    _, _, polygons, floes, grains, bonds = small
    assert 3 <= floes.n <= 60 and grains.n > floes.n
    for fid in np.unique(floes.floe_id):
        a = floes.area[floes.floe_id == fid].sum()
        assert grains.area[grains.floe_id == fid].sum() == pytest.approx(a, rel=1e-12)
    coast = shapely.union_all(polygons)
    cells = [shapely.Polygon(grains.polygon(i)) for i in range(grains.n)]
    assert shapely.area(shapely.intersection(shapely.union_all(cells), coast)) < 1e-6
    assert np.all(grains.floe_id[bonds.gid_a] == grains.floe_id[bonds.gid_b])
    assert bonds.n >= grains.n - floes.n  # every floe of k grains at least k - 1 bonds


def test_a_few_steps_with_bonds_and_freezing_clocks(small):
    cfg, land, _, _, grains, bonds = small
    sim = Simulation(grains, cfg, walls=cases.basin_walls(cfg),
                     wind=flow_from_config(cfg.wind, cfg.domain.size, cfg.geo, "wind"),
                     current=flow_from_config(cfg.current, cfg.domain.size, cfg.geo,
                                              "current"),
                     bonds=bonds, land=land)
    assert sim.welding is not None and sim.welding.air is not None  # t2m of the file
    area = float(sim.floes.area.sum())
    sim.run(progress=False)
    assert sim.time == cfg.time.t_end and sim.iteration >= 5
    assert sim.bonds.table.n == bonds.n  # 40 s of drift break nothing
    assert float(sim.floes.area.sum()) == area
    assert np.all(np.isfinite(sim.floes.x)) and np.hypot(sim.floes.u, sim.floes.v).max() > 0


def test_the_winter_forcing_covers_the_run_and_freezes_throughout(tmp_path, monkeypatch):
    """The winter sample (forcing/make_samples.py winter_samples) over the box: wind and
    t2m every 3 h for 4 days, air below the freezing point everywhere, always; the
    current's five days cover the run too. From another directory the preset finds
    all three files, the air temperature's too (pdem.datafiles)."""
    import xarray as xr

    monkeypatch.chdir(tmp_path)
    cfg = datafiles.resolve(config.preset("fram_winter"), strict=True)
    assert Path(cfg.thermo.air_temperature_file).is_absolute()
    assert cfg.thermo.air_temperature_file == cfg.wind.path
    with xr.open_dataset(cfg.wind.path) as ds:
        hours = (ds["valid_time"] - ds["valid_time"][0]) / np.timedelta64(1, "h")
        assert hours[-1] >= cfg.time.t_end / 3600.0 and float(hours[1]) == 3.0
        t2m = ds["t2m"].values
        assert ds["t2m"].attrs["units"] == "K"
        assert t2m.max() < 273.15 + cfg.weld.freezing_point_c and t2m.min() > 273.15 - 40.0
    with xr.open_dataset(cfg.current.path) as ds:
        days = (ds["time"] - ds["time"][0]) / np.timedelta64(1, "D")
        assert float(days[-1]) * 86400.0 >= cfg.time.t_end


def test_an_ensemble_of_seeds_gives_each_member_its_field_and_the_spread(tmp_path):
    """--seeds 2 on the clip: two members (domain.seed 1 and 2, different floe fields)
    with their own outputs, the ensemble lines from both and the ensemble figure; the
    first member is the same run as the case without --seeds (same bits)."""
    import h5py

    from pdem.ensemble import seed_path
    from pdem.runs import fram_winter as fw

    sets = [a for s in [*SMALL, "output.snapshot_interval=20.0"] for a in ("--set", s)]
    out = tmp_path / "fw.h5"
    assert fw.main(["--seeds", "2", "--output", str(out), "--quiet", *sets]) == 0
    one, two = seed_path(out, 1), seed_path(out, 2)
    assert fw.figure_path(out, "ensemble").is_file()
    single = tmp_path / "single.h5"
    assert fw.main(["--output", str(single), "--quiet", *sets]) == 0
    with h5py.File(one) as a, h5py.File(two) as b, h5py.File(single) as c:
        x1, x2, xs = (f["snapshot/x"][-1] for f in (a, b, c))
        np.testing.assert_array_equal(x1, xs)
        assert x1.shape != x2.shape or not np.array_equal(x1, x2)  # another field
    time, alpha, floes = fw.ensemble_exponents([one, two])
    assert alpha.shape == floes.shape == (2, len(time)) and len(time) >= 2
    lines = fw.ensemble_summary([1, 2], time, alpha, floes)
    d = alpha[:, -1] - alpha[:, 0]
    assert f"change {d.mean():+.3f}" in lines[1]
    assert f"fell in {int(np.count_nonzero(d < 0))} of 2" in lines[1]
    assert fw.main(["--seeds", "0", "--output", str(out), "--quiet", *sets]) == 2
