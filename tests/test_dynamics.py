"""Floe dynamics against analytic solutions: free drift, inertial circles, elastic
collisions (energy and momenta), and a floe pushed against a wall."""

import math

import numpy as np
import pytest

from pdem import config, walls
from pdem.floes import FloeSet
from pdem.forcing import UniformFlow
from pdem.geometry import field_from_polygons, voronoi_field
from pdem.simulation import IterationInterval, Simulation, TimeInterval


def square(side, x0=0.0, y0=0.0):
    return np.array([[x0, y0], [x0 + side, y0], [x0 + side, y0 + side], [x0, y0 + side]])


def one_floe(side=2e3, at=(0.0, 0.0)):
    return FloeSet.from_field(field_from_polygons([square(side, *at)], thickness=1.0))


def cfg_with(*items, base="ridging"):
    """The preset with Table 2's contact law taken literally (these tests check the
    literal physics; the field presets' calibration is docs/model.md §7)."""
    literal = ["contact.energy_length=0", "contact.k_r=8e6", "domain.shrink=0"]
    return config.apply_overrides(config.preset(base), [*literal, *items])


def steady_drift(ua, c_air, c_water, rho_h, f):
    """Solve 0 = c_a|ua-u|(ua-u) - c_w|u|u - rho_h f k×u... for the steady u (Newton, 2-D)."""
    def residual(u):
        da = ua - u
        cor = -rho_h * f * np.array([-u[1], u[0]])  # -f k × u per unit area
        return c_air * np.hypot(*da) * da - c_water * np.hypot(*u) * u + cor

    u = ua * math.sqrt(c_air / c_water)
    for _ in range(100):
        r = residual(u)
        jac = np.empty((2, 2))
        for k in range(2):
            e = np.zeros(2)
            e[k] = 1e-9
            jac[:, k] = (residual(u + e) - residual(u - e)) / 2e-9
        du = np.linalg.solve(jac, -r)
        u = u + du
        if np.hypot(*du) < 1e-15:
            break
    return u


def test_free_drift_reaches_the_analytic_speed_along_the_wind():
    cfg = cfg_with("drag.coriolis=false", "time.dt_max=5.0")
    floes = one_floe()
    wind = UniformFlow(6.0, 8.0)  # 10 m/s
    sim = Simulation(floes, cfg, wind=wind)
    sim.run(40_000.0, progress=False)
    d = cfg.drag
    # Eqs 2-3 balance: c_a rho_a (U - u)^2 = c_w rho_w u^2, so u = U r / (1 + r) with
    # r = sqrt(rho_a c_a / (rho_w c_w)); U r is its limit for u << U (1.6 % higher here).
    r = math.sqrt(d.rho_a * d.c_a / (d.rho_w * d.c_w))
    speed = math.hypot(floes.u[0], floes.v[0])
    assert speed == pytest.approx(10.0 * r / (1 + r), rel=5e-3)
    assert speed == pytest.approx(10.0 * r, rel=2e-2)
    # Along the wind: the velocity is parallel to (6, 8).
    assert abs(floes.u[0] * 8.0 - floes.v[0] * 6.0) / (speed * 10.0) < 1e-6


def test_free_drift_with_coriolis_matches_the_quadratic_balance_and_turns_right():
    cfg = cfg_with("drag.coriolis=true", "drag.latitude_deg=85.0", "time.dt_max=5.0")
    floes = one_floe()
    sim = Simulation(floes, cfg, wind=UniformFlow(10.0, 0.0))
    sim.run(60_000.0, progress=False)
    d = cfg.drag
    f = 2 * d.omega_earth * math.sin(math.radians(85.0))
    expected = steady_drift(np.array([10.0, 0.0]), 0.5 * d.c_a * d.rho_a,
                            0.5 * d.c_w * d.rho_w, cfg.ice.rho_i * 1.0, f)
    got = np.array([floes.u[0], floes.v[0]])
    assert np.hypot(*(got - expected)) <= 5e-3 * np.hypot(*expected)
    assert got[1] < 0.0 and expected[1] < 0.0  # to the right of an eastward wind


@pytest.mark.parametrize("lat", [85.0, -60.0])
def test_inertial_oscillation_closes_its_circle(lat):
    cfg = cfg_with("drag.enabled=false", "drag.coriolis=true", f"drag.latitude_deg={lat}",
                   "time.dt=20.0")
    floes = one_floe(at=(50e3, 50e3))
    floes.u[0] = 0.3
    floes.v[0] = -0.1
    x0, y0, s0 = floes.x[0], floes.y[0], math.hypot(0.3, 0.1)
    sim = Simulation(floes, cfg)
    f = sim.f_coriolis
    period = 2 * math.pi / abs(f)
    radius = s0 / abs(f)
    quarter = []
    sim.add_callback(lambda s: quarter.append((s.time, s.floes.x[0], s.floes.y[0])),
                     TimeInterval(period / 4))
    sim.run(period, progress=False)
    assert math.hypot(floes.u[0], floes.v[0]) == pytest.approx(s0, rel=1e-12)
    assert math.hypot(floes.x[0] - x0, floes.y[0] - y0) <= 1e-4 * radius
    # Northern hemisphere: clockwise circles (to the right); southern: anticlockwise.
    _t, xq, yq = quarter[1]
    cross = 0.3 * (yq - y0) - (-0.1) * (xq - x0)
    assert (cross < 0) == (lat > 0)


def elastic_pair(slide=0.0, spin=0.0):
    """Two neighbouring Voronoi cells pulled 2 m apart along x and aimed at each other,
    sliding past each other at `slide` (m/s) and spinning at ±`spin` (rad/s).

    The contact is stiff: with the paper's k_ne and m = 3 it lasts milliseconds."""
    field = voronoi_field(domain=(20e3, 10e3), n_floes=2, seed=4)
    floes = FloeSet.from_field(field)
    floes.x[:] += [-1.0, 1.0]
    floes.u[:] = [0.5, -0.5]
    floes.v[:] = [slide, -slide]
    floes.omega[:] = [spin, -spin]
    return floes


@pytest.mark.parametrize(("slide", "spin"), [(0.0, 0.0), (-0.3, 2e-5)])
def test_elastic_collision_conserves_energy_and_momenta(slide, spin):
    cfg = cfg_with("contact.eta=0", "contact.ridging=false", "contact.mu=0",
                   "drag.enabled=false", "drag.coriolis=false")
    floes = elastic_pair(slide, spin)
    sim = Simulation(floes, cfg)
    e0 = sim.diagnostics()["kinetic_energy"]

    def momenta(f):
        p = np.array([np.dot(f.mass, f.u), np.dot(f.mass, f.v)])
        lz = np.dot(f.inertia, f.omega) + np.dot(f.mass, f.x * f.v - f.y * f.u)
        scale = np.dot(f.mass, np.abs(f.x * f.v) + np.abs(f.y * f.u)) + np.dot(
            f.inertia, np.abs(f.omega))
        return p, lz, scale

    episode = []  # (steps in contact, momenta before, after)
    state = {"prev": momenta(floes), "start": None, "steps": 0}

    def watch(s):
        now = momenta(s.floes)
        touching = s.contact_stats.n_contacts > 0
        if touching and state["start"] is None:
            state["start"] = state["prev"]
        if touching:
            state["steps"] += 1
        if not touching and state["start"] is not None:
            episode.append((state["steps"], state["start"], now))
            state["start"] = None
        state["prev"] = now

    sim.add_callback(watch, IterationInterval(1))
    sim.run(6.0, progress=False)
    assert len(episode) >= 1  # they met (a sliding pair may touch more than once)
    for steps, (p0, l0, scale), (p1, l1, _) in episode:
        assert steps > 20  # each contact is resolved by tens of steps
        # Contact forces are equal and opposite at one point: p exactly, L to the
        # round-off of the positions (about 1e-16 of |x| per step).
        scale_p = np.abs(floes.mass).sum() * 1.0
        assert np.abs(p1 - p0).max() <= 1e-13 * scale_p
        assert abs(l1 - l0) <= steps * 1e-15 * scale
    assert sim.diagnostics()["kinetic_energy"] == pytest.approx(e0, rel=1e-3)


def test_floe_pushed_against_a_wall_comes_to_rest():
    """Wind drives a floe into the bottom wall: it stops, barely overlapping the wall,
    and the wall's normal force balances the wind drag (water drag vanishes at rest)."""
    # The paper's eta gives a slow contact a damping ratio of ~0.01 (docs/model.md), so
    # the floe would bounce for hours before it settles; a stiffer dashpot settles it.
    cfg = cfg_with("drag.coriolis=false", "contact.eta=5e8")
    side = 3e3
    # 21 cm above the wall at 1.05 cm/s: where and how fast the wind has brought it after
    # 150 s from rest 1 m above (the steps of that approach are 3/4 of the run's).
    floes = one_floe(side=side, at=(10e3, 0.21))
    floes.v[0] = -0.0105
    box = walls.box((0.0, 0.0, 30e3, 30e3), sides=("bottom",))
    sim = Simulation(floes, cfg, walls=box, wind=UniformFlow(0.0, -10.0))
    lowest = []
    sim.add_callback(lambda s: lowest.append(s.floes.y[0] - side / 2), IterationInterval(1))
    sim.run(150.0, progress=False)
    assert sim.contact_stats.n_wall_contacts == 1
    assert abs(floes.v[0]) < 1e-6 and abs(floes.u[0]) < 1e-9
    # Overlap bounded: the bottom edge never goes a centimetre past the wall.
    assert min(lowest) > -1e-2
    d = cfg.drag
    wind_drag = 0.5 * d.c_a * d.rho_a * side * side * 10.0**2
    assert sim.diagnostics()["normal_force"] == pytest.approx(wind_drag, rel=1e-3)


def test_a_non_finite_state_stops_the_run_at_once_with_a_clear_error():
    """A wind field that turns NaN over one floe (a broken forcing file, say) stops the
    run at that step, naming the step, the floe and the cause."""
    from pdem.forcing import Flow
    from pdem.simulation import NonFiniteStateError

    class BadWind(Flow):
        def sample(self, x, y, t, u_out, v_out):
            u_out[:] = 5.0
            v_out[:] = 0.0
            if t >= 50.0:
                u_out[1] = np.nan

        def max_speed(self):
            return 5.0

        def describe(self):
            return "uniform 5 m/s, NaN over floe 1 from t = 50 s"

    cfg = cfg_with("drag.coriolis=false")
    field = voronoi_field(domain=(20e3, 20e3), n_floes=4, seed=2, shrink=0.3)
    sim = Simulation(FloeSet.from_field(field), cfg, wind=BadWind())
    with pytest.raises(NonFiniteStateError) as err:
        sim.run(1000.0, progress=False)
    msg = str(err.value)
    assert f"non-finite floe state at step {sim.iteration + 1}" in msg
    assert "floe gid(s) [1]" in msg and "drag force became non-finite" in msg
    assert 50.0 <= sim.time < 52.0  # stopped at once
