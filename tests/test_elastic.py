"""The three readings of the elastic force, contact.elastic (docs/model.md §2).

energy: F_e = m k_ne l^(4-3m) V^(m-1) S, the gradient of omega = k_ne l^(4-3m) V^m
(the law of pdem <= 0.1 and of the field presets); linear: eq 15's spring k_ne V;
youngs: (M/L) V with M = E(1-nu)/((1+nu)(1-2nu)) and L = sqrt(2) (R_gA + R_gB).
Each law is checked against its formula in both branches (the force, the ridged
volume, the critical step and the approach bound), against energy conservation in
an undamped collision, and the two linear ones against the analytic half-period.
"""

import math

import numpy as np
import pytest

from pdem import config
from pdem.cases import energy_collision
from pdem.kernels.contact import AREA, CPX, CPY, DVDT, NCOL, SX, SY, VOL
from pdem.kernels.forces import (
    DTC,
    ELASTIC_LAWS,
    ENERGY,
    EV2,
    FRG,
    FVE,
    LINEAR,
    NFCOL,
    VPN,
    YOUNGS,
    approach_time_step,
    contact_forces,
    mass_terms,
    plane_strain_modulus,
    ridged_volume,
)
from pdem.simulation import IterationInterval, Simulation

SIDE = 20e3  # m: two squares of §3.1, 1 m thick
H = 1.0
RHO = 920.0
MASS = SIDE * SIDE * H * RHO  # kg
INERTIA = MASS * SIDE * SIDE / 6.0  # kg m^2, about the centroid
T1 = dict(k_ne=1e7, k_np=5e5, k_r=2e6, eta=5e6, m=3.0)  # Table 1 (k_r of §3.1)
MODULUS = plane_strain_modulus(1e9, 0.3)  # Pa: Table 1's E and nu
PAIR_LENGTH = math.sqrt(2.0) * 2.0 * math.sqrt(INERTIA / MASS)  # m


def one_contact(law, width, *, dvdt=0.0, vp=0.0, ridging=False, eta=0.0, dt=1e-3,
                ell=0.0, k_s=0.0):
    """The force row of the two §3.1 squares overlapping by `width` m face to face (B to
    the right of A), closing at dvdt (m^3/s)."""
    geom = np.zeros((1, NCOL))
    s = H * SIDE
    geom[0, AREA] = width * SIDE
    geom[0, VOL] = width * SIDE * H
    geom[0, SX], geom[0, SY] = s, 0.0
    geom[0, CPX], geom[0, CPY] = 0.5 * (SIDE - width), 0.0
    geom[0, DVDT] = dvdt
    x = np.array([0.0, SIDE - width])
    zeros = np.zeros(2)
    out = np.zeros((1, NFCOL))
    contact_forces(geom, 1, np.array([0]), np.array([1]), x, zeros.copy(), zeros.copy(),
                   zeros.copy(), zeros.copy(), np.full(2, MASS), np.full(2, INERTIA),
                   np.array([vp]), np.zeros(1), np.zeros(1), np.zeros(1), T1["k_ne"], T1["k_np"],
                   T1["k_r"], eta, T1["m"], 0.0, 1.5, k_s, ridging, ell, law, MODULUS, dt,
                   dt, dt, 1.0, np.zeros(1), np.zeros(1), out)
    return out[0]


def linear_stiffness(law):
    """k (N/m^3) of F_e = k V for the linear readings."""
    return T1["k_ne"] if law == LINEAR else MODULUS / PAIR_LENGTH


# ------------------------------------------------------------------ force against formula

@pytest.mark.parametrize("width", [1e-3, 0.05, 0.7])
def test_each_reading_gives_its_force_of_the_volume(width):
    vol = width * SIDE * H
    s = H * SIDE
    m = T1["m"]
    expected = {
        ENERGY: m * T1["k_ne"] * H ** (4 - 3 * m) * vol ** (m - 1) * s,
        LINEAR: T1["k_ne"] * vol,
        YOUNGS: MODULUS / PAIR_LENGTH * vol,
    }
    for law, force in expected.items():
        assert one_contact(law, width)[FVE] == pytest.approx(force, rel=1e-12), law


def test_the_energy_reading_is_today_s_formula_bit_for_bit():
    """pdem <= 0.1 computed c = m k_ne l^(4-3m) and F_e = c V V S (m = 3): the energy
    reading, and so the field presets that pin it, keep those bits."""
    for width, ell in ((0.05, 0.0), (0.3, 30.0)):
        vol = width * SIDE * H
        s = H * SIDE
        c = 3.0 * T1["k_ne"] * (ell if ell > 0.0 else H) ** (4.0 - 3.0 * 3.0)
        assert one_contact(ENERGY, width, ell=ell)[FVE] == c * vol * vol * s
    for name in ("ridging", "shear", "reanalysis"):
        assert config.preset(name).contact.elastic == "energy", name


def test_the_energy_length_and_exponent_touch_only_the_energy_reading():
    for law in (LINEAR, YOUNGS):
        assert one_contact(law, 0.3, ell=30.0)[FVE] == one_contact(law, 0.3)[FVE]


def test_the_youngs_modulus_is_the_plane_strain_one_of_eq_17():
    e, nu = 1e9, 0.3
    assert plane_strain_modulus(e, nu) == pytest.approx(e * 0.7 / (1.3 * 0.4), rel=1e-15)
    assert plane_strain_modulus(e, 0.0) == e


# ---------------------------------------------------------------------- ridging branch

@pytest.mark.parametrize("law", [LINEAR, YOUNGS])
def test_the_ridged_volume_of_a_linear_reading_is_the_backward_euler_root(law):
    """With F_e = k V, the root of k (V - x) + eta (dV/dt - (x - V_p)/dt) = F_y0 + k_np x
    is x = (k V + eta dV/dt + eta V_p/dt - F_y0)/(k + eta/dt + k_np)."""
    k = linear_stiffness(law)
    s = H * SIDE
    v, vp, dvdt, eta, dt = 2e4, 5e3, 4e4, 5e6, 0.01
    f_y0 = T1["k_r"] * H * s
    root = ridged_volume(v, vp, dvdt, k / s, 2.0, s, eta, dt, T1["k_np"], f_y0)
    closed = (k * v + eta * dvdt + eta * vp / dt - f_y0) / (k + eta / dt + T1["k_np"])
    assert root == pytest.approx(closed, rel=1e-12)


@pytest.mark.parametrize("law", [ENERGY, LINEAR, YOUNGS])
def test_a_yielding_contact_carries_the_yield_force_of_its_ridged_volume(law):
    row = one_contact(law, 0.5, dvdt=2.0 * H * SIDE, ridging=True, eta=T1["eta"], dt=0.01)
    s = H * SIDE
    assert row[VPN] > 0.0
    assert row[FRG] == pytest.approx(T1["k_r"] * H * s + T1["k_np"] * row[VPN], rel=1e-12)
    assert row[FRG] < row[FVE]


# ------------------------------------------------------------- critical step, approach

@pytest.mark.parametrize("law", [LINEAR, YOUNGS])
def test_the_critical_step_takes_the_linear_stiffness(law):
    """k_s = 0: dtc = 2/sqrt(k S inv_m), k S (N/m) the spring along the overlap width."""
    inv_m = 2.0 / MASS  # head on: no lever arm
    k = linear_stiffness(law) * H * SIDE
    row = one_contact(law, 0.2)
    assert row[DTC] == pytest.approx(2.0 / math.sqrt(k * inv_m), rel=1e-12)
    # EV2: 2 x elastic energy k V^2/(2 S) / m_eff
    vol = 0.2 * SIDE * H
    assert row[EV2] == pytest.approx(2.0 * inv_m * 0.5 * linear_stiffness(law) * vol ** 2
                                     / (H * SIDE), rel=1e-12)


def test_the_energy_critical_step_takes_the_slope_one_step_ahead():
    inv_m = 2.0 / MASS
    width, dvdt, dt = 0.2, 1e3, 0.01
    v_eval = width * SIDE * H + dvdt * dt
    slope = 2.0 * 3.0 * T1["k_ne"] * v_eval * (H * SIDE)  # dF_e/dV, N/m^3
    row = one_contact(ENERGY, width, dvdt=dvdt, dt=dt)
    assert row[DTC] == pytest.approx(2.0 / math.sqrt(slope * H * SIDE * inv_m), rel=1e-12)


@pytest.mark.parametrize("law", [LINEAR, YOUNGS])
def test_the_approach_bound_takes_the_linear_stiffness_on_the_largest_surface(law):
    """A pair closing at 1 m/s, not in contact: the contact it could form has at most
    S = 2 h min(r), so dtc = 2/sqrt(k S inv_m) whatever the speed (k_s = 0)."""
    r = np.full(2, SIDE / math.sqrt(2.0))
    mass, inertia = np.full(2, MASS), np.full(2, INERTIA)
    inv_m = 2.0 / MASS + 2.0 * r[0] ** 2 / INERTIA
    s = H * 2.0 * r[0]
    zero1 = np.zeros(1, dtype=np.int64)
    force = np.zeros((1, NFCOL))
    inv_mass, rot = np.empty(2), np.empty(2)
    mass_terms(2, mass, inertia, r, inv_mass, rot)
    for speed in (0.1, 1.0):
        dt = approach_time_step(np.array([0]), np.array([1]), 1, zero1, zero1, 0, np.zeros(1),
                                np.zeros(1), zero1, zero1, force,
                                force, np.zeros(1), np.zeros(1), False, np.full(2, H), mass,
                                inertia, r, np.array([speed, 0.0]), np.zeros(2), np.zeros(2),
                                T1["k_ne"], T1["k_r"], T1["m"], 1.5, 0.0, True, 0.0, law,
                                MODULUS, 0.0, inv_mass, rot)
        k = linear_stiffness(law) * s
        assert dt == pytest.approx(2.0 / math.sqrt(k * inv_m), rel=1e-12)


# ------------------------------------------------------------------ collisions (runs)

#: the normal spring alone: no dashpot, ridging, friction (nor its spring's step bound)
ELASTIC = ["contact.eta=0", "contact.mu=0", "contact.k_s=0", "contact.ridging=false",
           "drag.enabled=false", "drag.coriolis=false"]
#: s: every contact of the head-on case (0.25 m/s closing, 0.5 m gap) over by then
T_END = {"energy": 8.0, "linear": 10.0, "youngs": 75.0}


def kinetic(f):
    return 0.5 * (np.dot(f.mass, f.u**2 + f.v**2) + np.dot(f.inertia, f.omega**2))


def collide(law, gap, *items):
    """(relative change of the kinetic energy, seconds with a contact) of the head-on
    case of pdem.cases.energy_collision (30 km squares, 0.25 m thick)."""
    cfg = config.apply_overrides(config.Config(), [f"contact.elastic={law}", *ELASTIC,
                                                   *items])
    floes = energy_collision("headon", gap)
    sim = Simulation(floes, cfg)
    e0 = kinetic(floes)
    touching = []
    sim.add_callback(lambda s: touching.append(s.dt_prev) if s.contact_stats.n_contacts
                     else None, IterationInterval(1))
    sim.run(T_END[law], progress=False)
    assert sim.contact_stats.n_contacts == 0 and touching  # they met, and parted
    return (kinetic(sim.floes) - e0) / e0, float(np.sum(touching))


def test_the_energy_reading_conserves_energy_in_an_elastic_collision():
    err, _ = collide("energy", 0.5, "contact.energy_length=30", "time.integrator=verlet")
    assert abs(err) < 1e-3


@pytest.mark.parametrize(("law", "steps"), [("linear", (0.2, 0.05)), ("youngs", (2.0, 0.5))])
def test_a_linear_spring_returns_the_kinetic_energy_to_second_order(law, steps):
    """Leapfrog keeps a linear spring's energy to O(dt^2); the kink of the force at the
    onset makes one run's error depend on where the onset falls in a step, so the error
    is the root mean square over three onset phases (gaps)."""
    rms = []
    for dt in steps:
        errs = [collide(law, gap, f"time.dt={dt}")[0] for gap in (0.31, 0.52, 0.73)]
        rms.append(math.sqrt(np.mean(np.square(errs))))
    assert rms[0] < 1e-2
    assert rms[1] < rms[0] / 4.0  # 16 x at second order for a 4 x smaller step


@pytest.mark.parametrize("law", ["linear", "youngs"])
def test_the_contact_lasts_the_half_period_of_the_linear_spring(law):
    """Head-on, undamped: the contact lasts pi sqrt(m_eff/k), k = k_lin S (N/m) the
    spring along the overlap width, S = h x side, m_eff = m/2."""
    side, h = 30e3, 0.25
    mass = side * side * h * RHO
    length = math.sqrt(2.0) * 2.0 * side / math.sqrt(6.0)
    k_lin = 1e7 if law == "linear" else MODULUS / length
    half = math.pi * math.sqrt(0.5 * mass / (k_lin * h * side))
    dt = half / 400.0
    _, duration = collide(law, 0.5, f"time.dt={dt}")
    assert duration == pytest.approx(half, abs=2.0 * dt)


# ------------------------------------------------------------------------ configuration

def test_the_readings_are_the_kernel_ids():
    assert ELASTIC_LAWS == {"energy": ENERGY, "linear": LINEAR, "youngs": YOUNGS}
    assert set(ELASTIC_LAWS) == set(config.Contact.__dataclass_fields__["elastic"]
                                    .metadata["choices"])


def test_an_unknown_reading_is_a_config_error_naming_the_key_and_the_value():
    with pytest.raises(config.ConfigError, match=r'contact\.elastic = "hertz".*"linear"') as e:
        config.apply_overrides(config.Config(), ["contact.elastic=hertz"])
    assert (e.value.key, e.value.value) == ("contact.elastic", "hertz")
    with pytest.raises(config.ConfigError, match=r'run\.toml: contact\.elastic = "Energy"'):
        config.loads('[contact]\nelastic = "Energy"\n', source="run.toml")
