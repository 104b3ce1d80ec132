"""The field stiffness rule (pdem.stiffness, issue 15 part 6, docs/model.md §5).

contact.allowed_overlap = f and contact.design_speed = U set k_ne (and k_s and the
bond modulus) so that a head-on pair of typical floes (squares of side D) closing at
U stops within an overlap of f D: checked by inverting the energy balance, by a
two-floe collision, by the step it gives the reanalysis case, and unset, by today's
configuration and mechanics unchanged.
"""

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from pdem import cases, cli, config, stiffness
from pdem.config import ConfigError
from pdem.floes import FloeSet
from pdem.forcing import flow_from_config
from pdem.geometry import field_from_polygons
from pdem.kernels.contact import SX, SY, VOL
from pdem.mechanics import ContactMechanics
from pdem.simulation import IterationInterval, Simulation
from pdem.walls import none as no_walls

ROOT = Path(__file__).resolve().parents[1]
RHO, H = 920.0, 1.0


@pytest.mark.parametrize("m, ell", [(3.0, 30.0), (3.0, None), (2.5, 30.0), (2.0, 5.0)])
@pytest.mark.parametrize("u, d, f", [(0.3, 5e3, 0.01), (0.1, 2e3, 0.005), (1.0, 20e3, 0.02)])
def test_k_ne_stores_the_pair_s_kinetic_energy_at_the_allowed_overlap(m, ell, u, d, f):
    k = stiffness.contact_stiffness(u, d, H, RHO, f, ell, m)
    m_eff = 0.5 * RHO * H * d * d  # two equal squares of side d
    v_max = H * d * (f * d)  # the whole face, overlap width f d
    length = H if ell is None else ell
    assert k * length ** (4 - 3 * m) * v_max**m == pytest.approx(0.5 * m_eff * u * u, rel=1e-12)


def test_the_critical_step_is_that_of_the_spring_at_the_deepest_point():
    u, d, f, m = 0.3, 5e3, 0.01, 3.0
    k = stiffness.contact_stiffness(u, d, H, RHO, f, 30.0, m)
    delta = f * d
    c = k * 30.0 ** (4 - 3 * m)
    k_n = m * (m - 1) * c * (H * d * delta) ** (m - 2) * (H * d) ** 2  # d2 omega / d delta2
    m_eff = 0.5 * RHO * H * d * d
    assert stiffness.critical_step(u, d, f, m) == pytest.approx(2 / math.sqrt(k_n / m_eff))
    r = stiffness.mindlin_ratio(0.3)
    k_s = stiffness.tangential_stiffness(u, d, H, RHO, f, m, 1.5, 0.3)
    assert k_s * d * delta**0.5 == pytest.approx(r * k_n)  # k_t = r k_n there
    assert stiffness.critical_step(u, d, f, m, r) == pytest.approx(
        2 / math.sqrt((1 + r) * k_n / m_eff))


def test_the_bond_modulus_stops_a_bonded_pair_at_a_strain_of_f():
    u, d, f, nu = 0.3, 5e3, 0.01, 0.3
    e = stiffness.bond_modulus(u, RHO, f, nu)
    e_n = e * (1 - nu) / ((1 + nu) * (1 - 2 * nu))  # eq (17), as pdem.bonds
    k_b = e_n * H * d / d  # both ends: E_n (face length d) h / (centroid distances d)
    m_eff = 0.5 * RHO * H * d * d
    assert 0.5 * k_b * (f * d) ** 2 == pytest.approx(0.5 * m_eff * u * u)


def two_squares(side, gap, speed):
    """Two squares of side `side` (m), 1 m thick, `gap` m apart, closing at `speed`."""
    sq = np.array([[0.0, 0.0], [side, 0.0], [side, side], [0.0, side]])
    f = FloeSet.from_field(field_from_polygons([sq, sq + np.array([side + gap, 0.0])], thickness=H),
                           density=RHO)
    f.u[:] = [0.5 * speed, -0.5 * speed]
    return f


def peak_overlap(cfg, floes, t_end):
    """(deepest overlap width V/|S_n| (m), steps, the steps in contact) of a run."""
    sim = Simulation(floes, cfg)
    seen = {"peak": 0.0, "contact": 0}

    def watch(s):
        n = s.mechanics.n
        if n:
            g = s.mechanics.geom[:n]
            seen["peak"] = max(seen["peak"], float(np.max(g[:, VOL] / np.hypot(g[:, SX],
                                                                                g[:, SY]))))
            seen["contact"] += 1

    sim.add_callback(watch, IterationInterval(1))
    sim.run(t_end, progress=False)
    assert sim.mechanics.n == 0  # they met and parted
    return seen["peak"], sim.iteration, seen["contact"]


@pytest.mark.parametrize("law", ["energy", "linear"])
@pytest.mark.parametrize("speed, side", [(0.3, 2e3), (0.15, 5e3)])
def test_a_head_on_pair_at_the_design_speed_peaks_at_the_allowed_overlap(speed, side, law):
    f = 0.01
    cfg = config.apply_overrides(config.Config(), [
        f"contact.elastic={law}", "contact.energy_length=30", "contact.eta=0",
        "contact.ridging=false", "drag.enabled=false", f"contact.allowed_overlap={f}",
        f"contact.design_speed={speed}", f"contact.design_floe_size={side}", "time.dt_max=1000"])
    expected = f * side
    t_end = 6 * expected / speed + 10.0
    peak, steps, in_contact = peak_overlap(cfg, two_squares(side, 1.0, speed), t_end)
    assert abs(peak - expected) < 0.1 * expected, (peak, expected)
    assert in_contact >= 10  # the contact resolved by tens of steps, not one
    assert steps < 200


def test_the_soft_reanalysis_preset_steps_at_least_ten_times_longer():
    soft = stiffness.derive(config.preset("reanalysis_soft"))
    assert soft.dt_expected == config.preset("reanalysis_soft").time.dt_max == 10.0
    assert 0.2 * soft.dt_contact >= 10.0  # the rule's own step is above dt_max
    # measured: a small reanalysis field (40 floes in 60 km) over 20 minutes
    means = {}
    for name in ("reanalysis", "reanalysis_soft"):
        cfg = config.apply_overrides(config.preset(name), [
            "domain.n_floes=40", "domain.size=[60e3,60e3]", "time.t_end=1200"])
        cfg = replace(cfg, **{s: replace(getattr(cfg, s), path=str(ROOT / getattr(cfg, s).path))
                              for s in ("wind", "current")})
        sim = Simulation(cases.initial_floes(cfg), cfg, walls=cases.basin_walls(cfg),
                         wind=flow_from_config(cfg.wind, cfg.domain.size, cfg.geo, "wind"),
                         current=flow_from_config(cfg.current, cfg.domain.size, cfg.geo,
                                                  "current"))
        sim.run(progress=False)
        means[name] = sim.time / sim.iteration
    assert means["reanalysis_soft"] >= 10 * means["reanalysis"], means


def test_unset_keys_give_today_s_configuration_and_mechanics():
    for name in config.PRESETS:
        cfg = config.preset(name)
        if name in ("reanalysis_soft", "fram_strait", "channel", "fram_winter"):  # the rule
            continue
        assert cfg.contact.allowed_overlap is None and stiffness.derive(cfg) is None
        assert stiffness.resolve(cfg) is cfg
        assert stiffness.describe(cfg) is None
    cfg = config.Config()
    assert ContactMechanics(cfg, no_walls()).params[0] == cfg.contact.k_ne == 1e7
    # 0 is off, as for contact.energy_length
    assert config.apply_overrides(cfg, ["contact.allowed_overlap=0"]) == cfg
    # the soft preset is the reanalysis case with the rule on and dt_max 10 s
    stiff, soft = config.preset("reanalysis"), config.preset("reanalysis_soft")
    d_stiff, d_soft = config.to_dict(stiff), config.to_dict(soft)
    changed = {(s, k) for s in d_soft if isinstance(d_soft[s], dict)
               for k in d_soft[s] if d_soft[s][k] != d_stiff[s][k]}
    assert changed == {("contact", "allowed_overlap"), ("contact", "design_speed"),
                       ("time", "dt_max"), ("output", "path")}
    assert config.loads(config.dump(soft)) == soft


def test_the_rule_replaces_the_stiffnesses_the_mechanics_use():
    cfg = config.preset("reanalysis_soft")
    s = stiffness.derive(cfg)
    r = stiffness.resolve(cfg)
    assert (r.contact.k_ne, r.contact.k_s, r.ice.youngs_modulus) == (
        s.k_ne, s.k_s, s.youngs_modulus)
    assert stiffness.resolve(r) == r  # idempotent: the rule reads none of them
    mech = ContactMechanics(cfg, no_walls())
    assert mech.params[0] == s.k_ne and mech.params[7] == s.k_s
    assert s.floe_size == pytest.approx(math.sqrt(150e3**2 / 200) * 0.5)
    assert s.k_ne < 1e-5 * config.preset("reanalysis").contact.k_ne
    # the driver's command line reaches the rule, and the line names what it set
    line = stiffness.describe(config.apply_overrides(config.preset("reanalysis"), [
        "contact.allowed_overlap=0.01", "contact.design_speed=0.3", "time.dt_max=10"]))
    assert line == stiffness.describe(cfg)
    assert "k_ne = 0.6359 N/m^3" in line and "expected step 10 s" in line


def test_the_reanalysis_driver_runs_the_soft_preset(tmp_path, monkeypatch):
    monkeypatch.setattr("sys.argv", ["reanalysis.py"])
    out = tmp_path / "s.h5"
    args, cfg = cli.parse("d", preset="reanalysis", presets=("reanalysis_soft",),
                          argv=["--preset", "reanalysis_soft", "--output", str(out)])
    assert args.preset == "reanalysis_soft" and cfg.contact.allowed_overlap == 0.01
    assert cfg.time.dt_max == 10.0
    args, _ = cli.parse("d", preset="reanalysis", presets=("reanalysis_soft",),
                        argv=["--preset", "reanalysis_soft"])
    assert str(args.output) == "output/reanalysis_soft.h5"
    args, cfg = cli.parse("d", preset="reanalysis", presets=("reanalysis_soft",), argv=[])
    assert args.preset == "reanalysis" and cfg.contact.allowed_overlap is None


def test_the_output_keeps_the_derived_values(tmp_path):
    import h5py

    from pdem.experiments import run

    cfg = config.apply_overrides(config.Config(), [
        "contact.energy_length=30", "drag.enabled=false", "contact.allowed_overlap=0.01",
        "contact.design_speed=0.3", "domain.layout=two_squares", "domain.n_floes=2",
        "domain.floe_size=2e3", "domain.size=[10e3,10e3]", "domain.initial_speed=0.15",
        "domain.walls=[]", "time.t_end=20", "time.dt_max=10"])
    run(cfg, output=tmp_path / "o.h5")
    with h5py.File(tmp_path / "o.h5", "r") as h:
        assert h.attrs["stiffness"] == stiffness.describe(cfg)
        assert "D = 2000 m" in h.attrs["stiffness"]
    plain = config.apply_overrides(cfg, ["contact.allowed_overlap=0"])
    run(plain, output=tmp_path / "p.h5")
    with h5py.File(tmp_path / "p.h5", "r") as h:
        assert "stiffness" not in h.attrs


@pytest.mark.parametrize("item, key", [
    ("contact.allowed_overlap=-0.01", "contact.allowed_overlap"),
    ("contact.allowed_overlap=0.6", "contact.allowed_overlap"),
    ("contact.allowed_overlap=nan", "contact.allowed_overlap"),
    ("contact.allowed_overlap=true", "contact.allowed_overlap"),
    ("contact.design_speed=0", "contact.design_speed"),
    ("contact.design_speed=-1", "contact.design_speed"),
    ("contact.design_floe_size=-5e3", "contact.design_floe_size"),
])
def test_bad_values_raise_config_errors_naming_key_and_value(item, key):
    with pytest.raises(ConfigError) as e:
        config.apply_overrides(config.preset("reanalysis_soft"), [item])
    assert e.value.key == key
    assert key in str(e.value)


def test_an_allowed_overlap_needs_a_design_speed():
    with pytest.raises(ConfigError, match=r"contact.allowed_overlap = 0.01 needs "
                                          r"contact.design_speed") as e:
        config.apply_overrides(config.preset("reanalysis"), ["contact.allowed_overlap=0.01"])
    assert e.value.key == "contact.design_speed"


def test_the_rule_refuses_the_youngs_reading():
    with pytest.raises(config.ConfigError, match="youngs") as e:
        config.apply_overrides(config.Config(), [
            "contact.elastic=youngs", "contact.allowed_overlap=0.01",
            "contact.design_speed=0.3"])
    assert e.value.key == "contact.elastic"
