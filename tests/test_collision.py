"""The paper's §3.1 two-floe collision: the statements the paper makes about Figs 5-7."""

import numpy as np
import pytest

from pdem import config
from pdem.experiments import run


@pytest.fixture(scope="module")
def cases():
    out = {}
    for k_np in (10.0, 5e5):
        cfg = config.apply_overrides(config.preset("collision"),
                                     [f"contact.k_np={k_np}", "time.t_end=20",
                                      "time.diagnostics_interval=0.02"])
        rec = run(cfg)
        out[k_np] = {k: np.array([r[k] for r in rec]) for k in rec[0]}
    return out


def plastic(c):
    return c["n_yielding"] > 0


def test_applied_force_is_the_smaller_branch(cases):
    for c in cases.values():
        smaller = np.maximum(np.minimum(c["viscoelastic_force"], c["ridging_force"]), 0.0)
        touching = c["n_contacts"] > 0
        np.testing.assert_array_equal(c["normal_force"][touching], smaller[touching])
        assert (c["normal_force"] > 0).sum() > 50


def test_low_k_np_force_is_constant_in_the_plastic_stage(cases):
    f = cases[10.0]["normal_force"][plastic(cases[10.0])]
    assert len(f) > 100
    assert f.max() - f.min() <= 1e-3 * f.mean()


def test_high_k_np_force_hardens_with_a_visible_slope(cases):
    c = cases[5e5]
    f = c["normal_force"][plastic(c)]
    t = c["time"][plastic(c)]
    assert f[-1] > 1.5 * f[0]
    slope = np.polyfit(t, f, 1)[0]
    assert slope > 0.05 * f[0]  # > 5 % of the yield force per second


def test_high_k_np_leaves_the_plastic_stage_earlier(cases):
    last = {k: c["time"][plastic(c)].max() for k, c in cases.items()}
    assert last[5e5] < 0.8 * last[10.0]


@pytest.mark.xfail(strict=True, reason=(
    "in pdem's series reading of eq (15) both cases yield from the first step of contact "
    "(the viscous term of the Kelvin-Voigt element alone exceeds the yield force k_r h |S_n| "
    "at 2 m/s), so the start of plasticity cannot depend on k_np; docs/model.md §3.1"))
def test_high_k_np_enters_plastic_hardening_later(cases):
    first = {k: c["time"][plastic(c)].min() for k, c in cases.items()}
    assert first[5e5] > first[10.0]


def test_low_k_np_keeps_the_floes_in_contact_longer(cases):
    duration = {k: np.ptp(c["time"][c["normal_force"] > 0]) for k, c in cases.items()}
    assert duration[10.0] > 1.5 * duration[5e5]


def test_kinetic_energy_is_lost_in_both_cases_more_while_hardening(cases):
    # lost in both, and more than the dashpot alone takes from the same collision
    # without ridging (eq 14 only): the ridging stage dissipates on top of the damping
    cfg = config.apply_overrides(config.preset("collision"), ["contact.ridging=false",
                                                              "time.t_end=20"])
    viscoelastic = run(cfg)
    kept = viscoelastic[-1]["kinetic_energy"] / viscoelastic[0]["kinetic_energy"]
    assert kept < 1.0
    for c in cases.values():
        assert c["kinetic_energy"][-1] < kept * c["kinetic_energy"][0]
    hard, soft = cases[5e5], cases[10.0]
    during = plastic(hard) & (hard["time"] > 0.2)
    assert np.all(hard["kinetic_energy"][during] < soft["kinetic_energy"][during])


def test_collision_output_opens_with_xarray(tmp_path):
    import pdem

    cfg = config.apply_overrides(config.preset("collision"), ["time.t_end=2"])
    path = tmp_path / "collision.h5"
    rec = run(cfg, output=path, driver="test")
    ds = pdem.open_output(path)
    assert ds.sizes["floe"] == 2 and ds.sizes["time"] == 3  # t = 0, 1, 2 s
    assert ds["x"].attrs["units"] == "m" and ds["u"].attrs["units"] == "m s-1"
    assert ds["u"].isel(time=0).values.tolist() == [1.0, -1.0]
    assert "k_np" in ds.attrs["config"] and ds.attrs["n_ranks"] == 1
    diag = pdem.open_diagnostics(path)
    np.testing.assert_array_equal(diag["kinetic_energy"].values,
                                  [r["kinetic_energy"] for r in rec])
    assert diag["kinetic_energy"].attrs["units"] == "J"
