"""Ridged ice is ice (issue 15, part 2): contact.ridged_ice = "thickness".

Each step the ridged volume a contact holds as overlap moves into its floes: both
are cut back along the contact so that their overlap keeps only the elastic volume,
and each keeps its mass over the smaller footprint (pdem.ridging). Checked here: the
ice volume Σ h A (polygon areas from shapely, the oracle) is the initial one to
1e-12 through a closing event and a ridging field, nothing stays counted twice, the
contact's mechanics (its whole ridged volume) are those of the overlap reading, the
footprints lose what the ridge gained, and 1 and 2 ranks give the same bits.
"""

import numpy as np
import pytest
import shapely
from mpi4py import MPI
from test_ridging_dt import SIDE, squares  # two 1e9 kg squares of 1 m ice, 1,040 m apart

from pdem import cases, config
from pdem.forcing import flow_from_config
from pdem.pairs import VP, VRC
from pdem.simulation import Simulation

STATE = ("x", "y", "theta", "u", "v", "omega", "h", "area", "mass", "inertia", "radius",
         "shift_x", "shift_y")


def closing_event(mode, closing=0.016, dt=0.01, t_end=60.0):
    cfg = config.apply_overrides(config.preset("shear"), [
        "bond.enabled=false", "drag.enabled=false", "domain.walls=[]", f"time.dt={dt}",
        "contact.yield_dashpot=midpoint", f"contact.ridged_ice={mode}"])
    sim = Simulation(squares(closing), cfg)
    ridged = []
    while sim.time < t_end * (1 - 1e-12):
        sim.step()
        t = sim.mechanics.pairs
        ridged.append(float(t.state[0, VP] + t.state[0, VRC]) if t.n else 0.0)
    return sim, np.array(ridged)


def polygons(f):
    return [shapely.Polygon(f.polygon(i)) for i in range(f.n)]


def ice_volume(f):
    """Σ h A with the areas of the floes' polygons as shapely measures them (m³)."""
    return float(sum(h * p.area for h, p in zip(f.h, polygons(f), strict=True)))


@pytest.fixture(scope="module")
def events():
    return {mode: closing_event(mode) for mode in ("overlap", "thickness")}


def test_a_ridging_event_keeps_the_ice_volume_and_counts_nothing_twice(events):
    sim, ridged = events["thickness"]
    f = sim.floes
    v_c = ridged.max()
    assert v_c > 0.5  # 16 mm/s ridges about 1 m³ (docs/model.md §5)
    v0 = 2 * SIDE * SIDE * 1.0
    assert ice_volume(f) == pytest.approx(v0, rel=1e-12, abs=0)
    assert np.all(f.mass == squares(0.0).mass)  # mass untouched
    # the ridged volume left the overlap: the floes overlap by the elastic part alone,
    # the overlap reading's overlap less its ridged volume
    osim, oridged = events["overlap"]
    a, b = polygons(f)
    oa, ob = polygons(osim.floes)
    elastic = oa.intersection(ob).area * 1.0 - oridged[-1]
    assert a.intersection(b).area * f.h.min() == pytest.approx(elastic, rel=1e-3,
                                                                abs=1e-4 * v_c)
    t = sim.mechanics.pairs
    assert t.n == 1 and t.state[0, VP] == 0.0
    # each floe gave a strip of the contact's length, half the ridged volume each
    lost = squares(0.0).area - f.area
    np.testing.assert_allclose(lost, v_c / 2 / 1.0, rtol=1e-4)
    assert np.all(f.h > 1.0)
    np.testing.assert_allclose(f.h * f.area, SIDE * SIDE, rtol=1e-14)


def test_the_overlap_reading_counts_the_ridged_volume_twice(events):
    sim, ridged = events["overlap"]
    f = sim.floes
    assert ridged.max() > 0.5
    assert np.all(f.area == squares(0.0).area) and np.all(f.h == 1.0)
    # the floes hold the ridged volume as a permanent overlap while they touch
    sim2, _ = closing_event("overlap", t_end=30.0)
    a, b = polygons(sim2.floes)
    assert a.intersection(b).area * 1.0 >= 0.9 * ridged.max()


def test_the_contact_ridges_as_it_does_with_the_overlap_reading(events):
    _, overlap = events["overlap"]
    _, thickness = events["thickness"]
    # the force history is the same up to the thickness change (~1e-6 of h)
    np.testing.assert_allclose(thickness, overlap, rtol=1e-4, atol=1e-6 * overlap.max())


def test_momentum_is_kept_through_the_cuts(events):
    sim, _ = events["thickness"]
    f = sim.floes
    p = np.sum(f.mass * f.u), np.sum(f.mass * f.v)
    scale = f.mass[0] * 0.008
    assert abs(p[0]) < 1e-12 * scale and abs(p[1]) < 1e-12 * scale


def field(mode, *sets):
    size = 40e3
    wind = 5.0 * (100e3 / size) ** 0.5
    return config.apply_overrides(config.preset("ridging"), [
        "domain.n_floes=150", f"domain.size=[{size!r}, {size!r}]", f"wind.speed={wind!r}",
        f"contact.ridged_ice={mode}", *sets])


def build(cfg, comm=None):
    floes = cases.initial_floes(cfg)
    exchange = None
    if comm is not None and comm.Get_size() > 1:
        from pdem.parallel.setup import decompose

        floes, exchange = decompose(floes, cfg, comm)
    return Simulation(floes, cfg, walls=cases.basin_walls(cfg),
                      wind=flow_from_config(cfg.wind, cfg.domain.size), comm=comm,
                      exchange=exchange)


def run_field(mode, steps=2500, comm=None):
    sim = build(field(mode), comm)
    records = []
    for k in range(steps):
        sim.step()
        if k % 250 == 249:
            records.append(sim.diagnostics())
    return sim, records


def test_a_ridging_field_keeps_its_ice_volume_to_round_off():
    sim, recs = run_field("thickness")
    v0 = recs[0]["ice_volume"]
    assert recs[-1]["n_ridges"] > 20, "the field does not ridge: the test exercises nothing"
    for r in recs:
        assert r["ridged_overlap_volume"] == 0.0
        assert r["ice_volume"] == pytest.approx(v0, rel=1e-12, abs=0)
    f = sim.floes
    assert ice_volume(f) == pytest.approx(float(np.sum(f.mass)) / 920.0, rel=1e-12, abs=0)
    assert f.h.max() > 1.0 and f.h.min() == 1.0  # the lee floes thickened, others not
    _, orecs = run_field("overlap", steps=2500)
    assert orecs[-1]["ridged_overlap_volume"] > 0.0  # counted twice there


def assert_same_floes(mine, ref):
    """This rank's floes are the one-rank run's, bit for bit: state and polygons."""
    idx = np.searchsorted(ref.gid, mine.gid)
    for name in STATE:
        np.testing.assert_array_equal(getattr(mine, name), getattr(ref, name)[idx],
                                      err_msg=name)
    for i, k in enumerate(idx):
        np.testing.assert_array_equal(mine.body_verts[mine.offsets[i]:mine.offsets[i + 1]],
                                      ref.body_verts[ref.offsets[k]:ref.offsets[k + 1]])


@pytest.mark.mpi
def test_ridging_into_thickness_is_bitwise_the_same_on_any_number_of_ranks(comm):
    steps = 1500
    reference, ref_recs = run_field("thickness", steps, MPI.COMM_SELF)
    sim, recs = run_field("thickness", steps, comm)
    assert ref_recs[-1]["n_ridges"] > 10
    assert recs == ref_recs
    assert_same_floes(sim.floes, reference.floes)


@pytest.mark.mpi
def test_a_fracturing_cover_ridging_into_thickness_is_the_same_on_any_number_of_ranks(comm):
    """Bonds keep their anchors in the build-time frame while cut floes re-centre."""
    import test_shear

    cfg = test_shear.small_cover("bond.sigma_n=3e3", "contact.ridged_ice=thickness")
    reference = test_shear.build(cfg, MPI.COMM_SELF)
    sim = test_shear.build(cfg, comm)
    for _ in range(1600):  # the cover cracks, then ridges from step ~1,100
        reference.step()
        sim.step()
    d_ref, d_par = reference.diagnostics(), sim.diagnostics()
    assert d_ref["n_broken_bonds"] > 0
    assert np.any(reference.floes.shift_x != 0.0)  # some floes were cut by ridges
    assert d_par == d_ref
    assert_same_floes(sim.floes, reference.floes)
