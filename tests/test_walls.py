"""Moving walls (issue 16): a wall moves at a configured velocity and the diagnostics
record the force the floes exert on each wall (docs/model.md §4, "Moving walls")."""

import numpy as np
import pytest
from mpi4py import MPI

from pdem import cases, config
from pdem.config import ConfigError
from pdem.floes import FloeSet
from pdem.forcing import flow_from_config
from pdem.geometry import field_from_polygons
from pdem.simulation import Simulation
from pdem.walls import box

SIDE = 5e3  # m, the square floe
BASIN = 50e3  # m
C_WATER = 0.5 * 0.005 * 1000.0  # ½ c_w ρ_w (kg/m^3), the default drag
C_AIR = 0.5 * 0.001 * 1.293  # ½ c_a ρ_a: still air drags a moving floe too


def square_floe(x0, y0):
    sq = np.array([[0.0, 0.0], [SIDE, 0.0], [SIDE, SIDE], [0.0, SIDE]]) + np.array([x0, y0])
    return FloeSet.from_field(field_from_polygons([sq], thickness=1.0, source="square"))


def pushed(speed, t_end, sets=()):
    """A floe 1 m ahead of the left wall, both moving at `speed` along x: drag slows
    the floe, the wall catches it up and pushes it on (a soft start, no rebound)."""
    cfg = config.apply_overrides(config.Config(), [
        f"domain.size=[{BASIN!r}, {BASIN!r}]", 'domain.walls=["left", "right"]',
        f"domain.wall_velocity_left=[{speed!r}, 0.0]", f"time.t_end={t_end!r}",
        "drag.coriolis=false", *sets])
    floes = square_floe(1.0, 20e3)
    floes.u[:] = speed
    sim = Simulation(floes, cfg, walls=cases.basin_walls(cfg))
    return sim, cfg


def test_a_wall_pushing_a_floe_at_constant_speed_carries_the_water_drag():
    """Steady state: the floe moves with the wall, so the wall takes exactly the drag
    (½ c_w ρ_w + ½ c_a ρ_a) A V² of a floe at V in still water and air (eqs 2, 3)."""
    v = 0.2
    sim, _ = pushed(v, 1500.0)
    sim.run(1500.0, progress=False)
    rec = sim.diagnostics()
    drag = (C_WATER + C_AIR) * SIDE * SIDE * v * v
    assert sim.floes.u[0] == pytest.approx(v, rel=1e-9)
    # the floes push the wall back (−x) with the drag the wall overcomes
    assert rec["wall_force_x_left"] == pytest.approx(-drag, rel=1e-6)
    assert abs(rec["wall_force_y_left"]) < 1e-9 * drag
    assert rec["wall_force_x_right"] == 0.0
    # the wall's line moved with it: the floe's left side sits on it (overlapping by
    # the contact's width, far below a metre)
    sim.walls.at_time(sim.time)
    assert sim.walls.px[0] == pytest.approx(v * sim.time, rel=1e-12)
    left = sim.floes.world_vertices()[:, 0].min()
    assert 0.0 < sim.walls.px[0] - left < 0.1


def test_a_wall_sliding_along_its_line_drags_a_pressed_floe_by_friction():
    """A floe pressed on the bottom wall by a 20 m/s wind sticks to the wall sliding
    under it at 2 cm/s: μ F_n (about 2 MN) is far above the water drag at that speed
    (25 kN), so the Mindlin spring holds and the floe travels with the wall (it
    rocks on the undamped tangential spring, so the check is its mean velocity)."""
    u_wall = 0.02
    cfg = config.apply_overrides(config.Config(), [
        f"domain.size=[{BASIN!r}, {BASIN!r}]", 'domain.walls=["bottom"]',
        f"domain.wall_velocity_bottom=[{u_wall!r}, 0.0]", "drag.coriolis=false",
        "wind.kind=uniform", "wind.speed=20", "wind.direction_deg=270"])
    sim = Simulation(square_floe(20e3, 1.0), cfg, walls=cases.basin_walls(cfg),
                     wind=flow_from_config(cfg.wind, cfg.domain.size))
    sim.run(1000.0, progress=False)
    x0, t0 = sim.floes.x[0], sim.time
    sim.run(4000.0, progress=False)
    mean_u = (sim.floes.x[0] - x0) / (sim.time - t0)
    assert mean_u == pytest.approx(u_wall, rel=1e-4)
    rec = sim.diagnostics()
    assert rec["wall_force_y_bottom"] < 0.0  # the wind's push onto the wall
    assert rec["n_wall_contacts"] == 1


def test_fixed_walls_record_the_wind_they_hold():
    """A floe held by a fixed wall against the wind: the wall takes the air drag."""
    cfg = config.apply_overrides(config.Config(), [
        f"domain.size=[{BASIN!r}, {BASIN!r}]", 'domain.walls=["bottom"]',
        "drag.coriolis=false", "wind.kind=uniform", "wind.speed=10", "wind.direction_deg=270"])
    sim = Simulation(square_floe(20e3, 1.0), cfg, walls=cases.basin_walls(cfg),
                     wind=flow_from_config(cfg.wind, cfg.domain.size))
    sim.run(1500.0, progress=False)
    air = C_AIR * SIDE * SIDE * 100.0
    assert sim.diagnostics()["wall_force_y_bottom"] == pytest.approx(-air, rel=1e-6)


def test_walls_move_their_lines_and_fixed_walls_keep_their_bits():
    w = box((0.0, 0.0, 10.0, 20.0), velocities={"top": (0.5, -0.25)})
    w.at_time(4.0)
    assert list(w.py) == [0.0, 0.0, 0.0, 20.0 - 1.0]  # left, right, bottom keep theirs
    assert w.px[3] == 2.0
    fixed = box((0.0, 0.0, 10.0, 20.0))
    before = fixed.px.copy(), fixed.py.copy()
    fixed.at_time(123.0)
    assert not fixed.moving
    np.testing.assert_array_equal(fixed.px, before[0])
    np.testing.assert_array_equal(fixed.py, before[1])


def test_bad_wall_velocities_are_config_errors():
    with pytest.raises(ConfigError, match=r"domain.wall_velocity_top.*no top wall"):
        config.apply_overrides(config.Config(), ['domain.walls=["left"]',
                                                 "domain.wall_velocity_top=[0.0, -1.0]"])
    with pytest.raises(ConfigError, match="stay apart"):
        config.apply_overrides(config.Config(), [
            "domain.size=[1000.0, 1000.0]", "time.t_end=1000",
            "domain.wall_velocity_left=[0.6, 0.0]", "domain.wall_velocity_right=[-0.6, 0.0]"])


def compression(comm=None):
    """A 150-floe pack squeezed between a fixed bottom and a top wall moving down."""
    cfg = config.apply_overrides(config.preset("ridging"), [
        "domain.n_floes=150", "domain.size=[40000.0, 40000.0]", "wind.speed=0",
        "domain.wall_velocity_top=[0.0, -0.5]", "contact.ridged_ice=overlap"])
    floes = cases.initial_floes(cfg)
    exchange = None
    if comm is not None and comm.Get_size() > 1:
        from pdem.parallel.setup import decompose

        floes, exchange = decompose(floes, cfg, comm)
    sim = Simulation(floes, cfg, walls=cases.basin_walls(cfg), comm=comm, exchange=exchange)
    recs = []
    for k in range(1500):
        sim.step()
        if k % 150 == 149:
            recs.append(sim.diagnostics())
    return recs


@pytest.mark.mpi
def test_a_pack_squeezed_by_a_moving_wall_is_the_same_on_any_number_of_ranks(comm):
    ref = compression(MPI.COMM_SELF)
    recs = compression(comm)
    assert recs == ref
    assert ref[-1]["wall_force_y_top"] > 0.0  # the pack pushes the top wall back up
    assert ref[-1]["wall_force_y_bottom"] < 0.0
