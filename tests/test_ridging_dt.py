"""Ridging that does not depend on the time step (issue 15, part 1).

One closing event: two 1,040 m squares of 1 m ice (1e9 kg each, a 1 km contact)
pushed together at a closing speed of mm/s, no drag, the shear preset's contact
law (P*, l = 30 m, η = 5e6 N s/m³), fixed steps from 0.1 s down, and the largest
ridged volume V_p of the event against a 1e-3 s reference. With the dashpot taken
by backward Euler in the yield test (contact.yield_dashpot = "implicit", the
default) the dashpot's share of the trial force shrinks as η/(1 + dt η S/m_eff)
and the ridged volume converges at first order from far below; with the implicit
midpoint dashpot it is within 2 % at every step tried.
"""

import numpy as np
import pytest

from pdem import config
from pdem.floes import FloeSet
from pdem.geometry import field_from_polygons
from pdem.pairs import VP
from pdem.simulation import Simulation

SIDE = 1040.0  # m: 1e9 kg of 1 m ice


def squares(closing):
    def sq(x0):
        return np.array([[x0, 0], [x0 + SIDE, 0], [x0 + SIDE, SIDE], [x0, SIDE]])

    f = FloeSet.from_field(field_from_polygons([sq(0.0), sq(SIDE + 0.05)], thickness=1.0),
                           density=920.0)
    f.u[:] = [closing / 2, -closing / 2]
    f.v[:] = 0.0
    return f


def ridged_volume(closing, dt, law, t_end=15.0):
    """The largest V_p (m³) of the event at a fixed step dt (s). The squares touch at
    4.2 s (12 mm/s) or 6.3 s (8 mm/s) and V_p peaks within 0.1 s of that, at every step
    tried here: to 15 s or to 60 s, the largest V_p is the same to the bit."""
    cfg = config.apply_overrides(config.preset("shear"), [
        "bond.enabled=false", "drag.enabled=false", "domain.walls=[]", f"time.dt={dt}",
        f"contact.yield_dashpot={law}"])
    sim = Simulation(squares(closing), cfg)
    largest = 0.0
    while sim.time < t_end * (1 - 1e-12):
        sim.step()
        t = sim.mechanics.pairs
        if t.n:
            largest = max(largest, float(t.state[: t.n, VP].max()))
    return largest


STEPS = (0.1, 0.05, 0.025, 0.0125)


@pytest.fixture(scope="module")
def reference():
    return {law: ridged_volume(0.012, 1e-3, law) for law in ("implicit", "midpoint")}


def test_the_midpoint_dashpot_ridges_the_same_volume_at_every_step(reference):
    ref = reference["midpoint"]
    assert ref > 0.3  # 12 mm/s ridges clearly
    for dt in STEPS:
        assert ridged_volume(0.012, dt, "midpoint") == pytest.approx(ref, rel=0.02), dt
    # the two readings agree in the limit
    assert reference["implicit"] == pytest.approx(ref, rel=0.02)


def test_the_backward_euler_dashpot_converges_at_first_order_from_below(reference):
    ref = reference["implicit"]
    errors = np.array([ref - ridged_volume(0.012, dt, "implicit") for dt in STEPS])
    assert np.all(errors > 0) and errors[0] > 0.5 * ref  # 80 % short at 0.1 s
    order = np.log2(errors[:-1] / errors[1:])
    assert np.all((order > 0.8) & (order < 1.6)), order


def test_the_onset_near_8_mm_per_s_is_found_from_a_step_of_0_05_s():
    ref = ridged_volume(0.008, 1e-3, "midpoint")
    assert ref > 0.0
    assert ridged_volume(0.008, 0.05, "midpoint") == pytest.approx(ref, rel=0.05)
    assert ridged_volume(0.008, 0.05, "implicit") == 0.0  # the onset missed
