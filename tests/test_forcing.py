"""Tests of pdem.forcing: the synthetic wind and current fields and their interface."""

import math
import tracemalloc

import numpy as np
import pytest

from pdem import config
from pdem.forcing import (
    Flow,
    GriddedFlow,
    RampedFlow,
    ShearFlow,
    UniformFlow,
    ZeroFlow,
    flow_from_config,
    unit_vector,
)

RNG = np.random.default_rng(20240401)
LX = LY = 100e3


def points(n=257, lx=LX, ly=LY):
    return RNG.uniform(0.0, lx, n), RNG.uniform(0.0, ly, n)


def sample(flow, x, y, t=0.0):
    u, v = np.full(len(x), np.nan), np.full(len(x), np.nan)
    flow.sample(x, y, t, u, v)
    return u, v


# ------------------------------------------------------------------------- uniform


def test_uniform_is_constant_everywhere_and_always():
    f = UniformFlow(3.0, -1.5)
    x, y = points()
    for t in (0.0, 1e4):
        u, v = sample(f, x, y, t)
        assert np.all(u == 3.0) and np.all(v == -1.5)
    assert f.max_speed() == pytest.approx(math.hypot(3.0, 1.5))


@pytest.mark.parametrize(("deg", "e"), [(0, (1, 0)), (90, (0, 1)), (180, (-1, 0)),
                                        (270, (0, -1)), (-90, (0, -1)), (360, (1, 0)),
                                        (450, (0, 1))])
def test_from_speed_direction_is_toward_counter_clockwise_from_x(deg, e):
    f = UniformFlow.from_speed(4.0, deg)
    assert (f.u, f.v) == (4.0 * e[0], 4.0 * e[1])  # exact along the axes
    assert f.max_speed() == 4.0


def test_from_speed_oblique():
    f = UniformFlow.from_speed(2.0, 30.0)
    assert f.u == pytest.approx(2.0 * math.sqrt(3) / 2, rel=1e-15)
    assert f.v == pytest.approx(1.0, rel=1e-15)
    f = UniformFlow.from_speed(1.0, 135.0)
    assert f.u == pytest.approx(-math.sqrt(0.5)) and f.v == pytest.approx(math.sqrt(0.5))


def test_zero_flow():
    z = ZeroFlow()
    assert isinstance(z, Flow) and z.max_speed() == 0.0
    x, y = points(10)
    u, v = sample(z, x, y)
    assert np.all(u == 0.0) and np.all(v == 0.0)
    assert "none" in z.describe()


# --------------------------------------------------------------------------- shear


def test_shear_ends_and_middle():
    f = ShearFlow(10.0, 0.0, LY)
    y = np.array([0.0, LY / 2, LY, LY / 4])
    u, v = sample(f, np.zeros(4), y)
    assert u[0] == pytest.approx(-10.0, abs=1e-12)
    assert u[1] == 0.0
    assert u[2] == pytest.approx(10.0, abs=1e-12)
    assert u[3] == pytest.approx(-5.0, abs=1e-12)
    assert np.all(v == 0.0)
    assert f.max_speed() == 10.0


def test_shear_is_exactly_linear_and_independent_of_x_and_t():
    y0, y1, s = -2.5e3, 40e3, 7.0
    f = ShearFlow(s, y0, y1)
    x = RNG.uniform(-1e5, 1e5, 1000)
    y = RNG.uniform(y0, y1, 1000)
    u, v = sample(f, x, y, t=123.0)
    expected = -s + 2.0 * s * (y - y0) / (y1 - y0)
    np.testing.assert_allclose(u, expected, rtol=0, atol=1e-12 * s)
    assert np.all(v == 0.0)
    u2, _ = sample(f, RNG.permutation(x), y, t=9e9)
    np.testing.assert_array_equal(u2, u)


def test_shear_is_clamped_outside_the_band():
    f = ShearFlow(10.0, 0.0, LY)
    u, _ = sample(f, np.zeros(4), np.array([-1.0, -1e6, LY + 1.0, 1e6]))
    np.testing.assert_array_equal(u, [-10.0, -10.0, 10.0, 10.0])
    x, y = RNG.uniform(-1e6, 1e6, 500), RNG.uniform(-1e6, 1e6, 500)
    u, v = sample(ShearFlow(3.0, 0.0, LY, 37.0), x, y)
    assert np.all(np.hypot(u, v) <= 3.0 * (1 + 1e-15))


@pytest.mark.parametrize("deg", [0.0, 30.0, 90.0, 200.0, 270.0])
def test_shear_direction_rotates_the_velocity(deg):
    s = 10.0
    f = ShearFlow(s, 0.0, LY, deg)
    x, y = points()
    u, v = sample(f, x, y)
    prof = -s + 2.0 * s * y / LY
    c, sn = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    np.testing.assert_allclose(u, prof * c, atol=1e-12 * s)
    np.testing.assert_allclose(v, prof * sn, atol=1e-12 * s)
    # the velocity is parallel to the direction (zero cross product)
    np.testing.assert_allclose(u * sn - v * c, 0.0, atol=1e-12 * s)


def test_shear_along_y_has_no_x_component():
    u, v = sample(ShearFlow(10.0, 0.0, LY, 90.0), *points())
    assert np.all(u == 0.0) and np.any(v != 0.0)


def test_unit_vector_exact_on_axes():
    assert unit_vector(90.0) == (0.0, 1.0) and unit_vector(-180.0) == (-1.0, 0.0)
    c, s = unit_vector(123.0)
    assert c * c + s * s == pytest.approx(1.0)


# ----------------------------------------------------------------------- interface


@pytest.mark.parametrize("flow", [UniformFlow(1.0, 2.0), ShearFlow(5.0, 0.0, LY, 45.0),
                                  ZeroFlow()])
def test_sample_writes_into_the_given_arrays(flow):
    x, y = points(64)
    u_out, v_out = np.full(64, np.nan), np.full(64, np.nan)
    ids = id(u_out), id(v_out)
    buf_u, buf_v = u_out.__array_interface__["data"][0], v_out.__array_interface__["data"][0]
    ret = flow.sample(x, y, 0.0, u_out, v_out)
    assert ret is None
    assert (id(u_out), id(v_out)) == ids
    assert u_out.__array_interface__["data"][0] == buf_u
    assert v_out.__array_interface__["data"][0] == buf_v
    assert np.all(np.isfinite(u_out)) and np.all(np.isfinite(v_out))
    # inputs untouched
    x2, y2 = x.copy(), y.copy()
    flow.sample(x, y, 0.0, u_out, v_out)
    np.testing.assert_array_equal(x, x2)
    np.testing.assert_array_equal(y, y2)
    # into views of a larger array, too (a floe set's first n entries)
    big_u, big_v = np.full(100, -7.0), np.full(100, -7.0)
    flow.sample(x, y, 0.0, big_u[:64], big_v[:64])
    np.testing.assert_array_equal(big_u[:64], u_out)
    np.testing.assert_array_equal(big_v[:64], v_out)
    assert np.all(big_u[64:] == -7.0) and np.all(big_v[64:] == -7.0)
    # evaluate() is the allocating convenience and agrees
    eu, ev = flow.evaluate(x, y, 0.0)
    np.testing.assert_array_equal(eu, u_out)
    np.testing.assert_array_equal(ev, v_out)


@pytest.mark.parametrize("flow", [UniformFlow(1.0, 2.0), ShearFlow(5.0, 0.0, LY, 45.0)])
def test_sample_allocates_nothing_of_the_size_of_the_input(flow):
    n = 200_000
    x, y = points(n)
    u_out, v_out = np.empty(n), np.empty(n)
    flow.sample(x, y, 0.0, u_out, v_out)  # warm up
    tracemalloc.start()
    try:
        flow.sample(x, y, 0.0, u_out, v_out)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < n  # bytes; one temporary float array would be 8 n


def test_sample_empty_and_bad_arrays():
    f = ShearFlow(1.0, 0.0, 1.0)
    e = np.empty(0)
    f.sample(e, e, 0.0, np.empty(0), np.empty(0))
    x = np.zeros(3)
    with pytest.raises(ValueError, match="shape"):
        f.sample(x, x, 0.0, np.empty(2), np.empty(3))
    with pytest.raises(ValueError, match="float"):
        f.sample(x, x, 0.0, np.empty(3, dtype=np.int64), np.empty(3))
    u = np.empty(3)
    with pytest.raises(ValueError, match="different"):
        f.sample(x, x, 0.0, u, u)


def test_describe_is_one_line():
    for f in (UniformFlow.from_speed(5.0, 270.0), ShearFlow(10.0, 0.0, LY), ZeroFlow()):
        d = f.describe()
        assert isinstance(d, str) and d and "\n" not in d
        assert str(f) == d
    assert "270" in UniformFlow.from_speed(5.0, 270.0).describe()
    assert "shear" in ShearFlow(10.0, 0.0, LY).describe()


def test_flow_is_abstract():
    with pytest.raises(TypeError):
        Flow()


# -------------------------------------------------------------------------- config


def test_shear_preset_wind():
    cfg = config.preset("shear")
    f = flow_from_config(cfg.wind, cfg.domain.size)
    assert isinstance(f, GriddedFlow) and isinstance(f.analytic, ShearFlow)
    assert cfg.domain.size[1] == 100e3
    u, v = sample(f, np.array([0.0, 50e3, 100e3]), np.array([0.0, 50e3, 100e3]))
    np.testing.assert_allclose(u, [-10.0, 0.0, 10.0], atol=1e-12)
    np.testing.assert_array_equal(v, 0.0)
    assert f.max_speed() == 10.0


def test_shear_config_uses_the_basin_height():
    cfg = config.apply_overrides(config.preset("shear"), ["domain.size=[200e3, 50e3]"])
    f = flow_from_config(cfg.wind, cfg.domain.size)
    assert (f.analytic.y0, f.analytic.y1) == (0.0, 50e3)


def test_ridging_preset_wind_blows_toward_the_lower_wall():
    cfg = config.preset("ridging")
    f = flow_from_config(cfg.wind, cfg.domain.size)
    x, y = points()
    u, v = sample(f, x, y)
    assert np.all(u == 0.0) and np.all(v == -5.0)
    assert f.max_speed() == 5.0


def test_calm_current_is_zero_flow():
    cfg = config.preset("ridging")
    f = flow_from_config(cfg.current, cfg.domain.size)
    assert f.max_speed() == 0.0
    u, v = sample(f, *points(5))
    assert np.all(u == 0.0) and np.all(v == 0.0)


def test_uniform_config_direction():
    cfg = config.apply_overrides(config.preset("ridging"),
                                 ["current.speed=0.2", "current.direction_deg=90"])
    f = flow_from_config(cfg.current, cfg.domain.size)
    assert (f.analytic.u, f.analytic.v) == (0.0, 0.2)
    u, v = f.evaluate(*points(7))
    assert np.all(u == 0.0) and np.all(v == 0.2)


# ---------------------------------------------------------------------- bad inputs


@pytest.mark.parametrize("args", [(math.nan, 0.0), (0.0, math.inf), ("1", 0.0), (None, 0.0),
                                  (True, 0.0)])
def test_uniform_rejects_non_finite(args):
    with pytest.raises(ValueError, match="finite"):
        UniformFlow(*args)


@pytest.mark.parametrize(("speed", "deg", "match"), [(-1.0, 0.0, ">= 0"), (math.nan, 0.0, "finite"),
                                                     (1.0, math.inf, "direction_deg")])
def test_from_speed_rejects(speed, deg, match):
    with pytest.raises(ValueError, match=match):
        UniformFlow.from_speed(speed, deg)


@pytest.mark.parametrize(("args", "match"), [
    ((10.0, 0.0, 0.0), "y1 > y0"),
    ((10.0, 1.0, 0.0), "y1 > y0"),
    ((10.0, 0.0, math.nan), "y1"),
    ((10.0, -math.inf, 0.0), "y0"),
    ((-1.0, 0.0, 1.0), ">= 0"),
    ((math.inf, 0.0, 1.0), "speed"),
    ((1.0, 0.0, 1.0, math.nan), "direction_deg"),
])
def test_shear_rejects(args, match):
    with pytest.raises(ValueError, match=match):
        ShearFlow(*args)


def test_flow_from_config_rejects():
    wind = config.preset("shear").wind
    with pytest.raises(ValueError, match="domain_size"):
        flow_from_config(wind, (1.0,))
    with pytest.raises(ValueError, match="positive"):
        flow_from_config(wind, (1e5, 0.0))
    with pytest.raises(ValueError, match="Ly"):
        flow_from_config(wind, (1e5, math.nan))
    with pytest.raises(ValueError, match="unknown flow kind 'vortex'"):
        flow_from_config(config.Flow(kind="vortex", speed=1.0), (1e5, 1e5))
    with pytest.raises(ValueError, match=r"config\.Flow"):
        flow_from_config({"kind": "uniform"}, (1e5, 1e5))


def test_ramp_switches_the_field_on_linearly():
    base = ShearFlow(10.0, 0.0, 100e3)
    flow = RampedFlow(base, 1000.0)
    x = np.array([0.0, 5e3, 9e4])
    y = np.array([0.0, 75e3, 100e3])
    u_full, v_full = base.evaluate(x, y)
    for t, a in ((0.0, 0.0), (250.0, 0.25), (999.0, 0.999), (1000.0, 1.0), (5e4, 1.0)):
        u, v = flow.evaluate(x, y, t)
        np.testing.assert_allclose(u, a * u_full, rtol=0, atol=1e-15)
        np.testing.assert_allclose(v, a * v_full, rtol=0, atol=1e-15)
    assert flow.max_speed() == base.max_speed()
    assert "ramped up linearly over 1000 s" in flow.describe()


def test_ramp_from_config_and_its_errors():
    cfg = config.from_dict({"wind": {"kind": "shear", "speed": 10.0, "ramp_time": 600.0}})
    flow = flow_from_config(cfg.wind, (100e3, 100e3))
    assert isinstance(flow, RampedFlow) and flow.ramp_time == 600.0
    assert isinstance(flow.flow, GriddedFlow)
    assert not isinstance(flow_from_config(config.Config().wind, (1.0, 1.0)), RampedFlow)
    with pytest.raises(config.ConfigError, match=r"wind\.ramp_time"):
        config.from_dict({"wind": {"ramp_time": -1.0}})
    with pytest.raises(ValueError, match="ramp_time > 0"):
        RampedFlow(base := UniformFlow(1.0, 0.0), 0.0)
    assert base.max_speed() == 1.0
