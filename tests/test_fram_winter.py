"""The fram_winter case (issue 19, "A case that uses it all"; docs/lifecycle.md "Winter
Fram Strait"): the preset is fram_strait with breakable floes and refreezing, and its
set-up works end to end on a clipped-down box (a few floes against the coast): the
grains tile the seeded floes, their bonds join grains of one floe only, and a few steps
run with the bonds and the freezing clocks."""

from dataclasses import replace

import numpy as np
import pytest
import shapely

from pdem import cases, config
from pdem.experiments import _grains
from pdem.forcing import flow_from_config
from pdem.simulation import Simulation

#: 40 km x 30 km at the box's lower-left corner (the Greenland coast and its fjords).
SMALL = ["domain.size=[40e3, 30e3]", "domain.max_floe_area=5e7", "time.t_end=40.0"]


def test_the_preset_is_fram_strait_with_breakable_floes_and_refreezing():
    w, f = config.preset("fram_winter"), config.preset("fram_strait")
    assert config.validate(w) is w
    assert w.grains.enabled and w.grains.grain_size == 2000.0
    assert w.weld.enabled and w.weld.air_temperature == "constant"
    assert w.weld.air_temperature_c == -20.0 and not w.thermo.enabled
    assert (w.bond.sigma_n, w.bond.stress_scale) == (f.bond.sigma_n, 40.0)
    assert not w.bond.enabled  # bonds within floes only: the floes meet by contact
    for sec in ("wind", "current", "land", "drag", "ice"):
        assert getattr(w, sec) == getattr(f, sec), sec
    assert w.contact == replace(f.contact, design_floe_size=2000.0)  # the grains
    assert w.time.land_on_schedule == f.time.land_on_schedule is False
    assert w.time.integrator == f.time.integrator
    assert w.time.t_end <= 45 * 3600.0  # the sample forcing's 45 h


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
    assert sim.welding is not None and sim.welding.rate == pytest.approx(1.82)
    area = float(sim.floes.area.sum())
    sim.run(progress=False)
    assert sim.time == cfg.time.t_end and sim.iteration >= 5
    assert sim.bonds.table.n == bonds.n  # 40 s of drift break nothing
    assert float(sim.floes.area.sum()) == area
    assert np.all(np.isfinite(sim.floes.x)) and np.hypot(sim.floes.u, sim.floes.v).max() > 0
