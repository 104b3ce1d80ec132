"""FloeSet: mass properties, world vertices, rotation, take, kinetic energy."""

import numpy as np
import pytest
import shapely
from shapely import affinity

from pdem import geometry as g
from pdem.floes import FloeSet


@pytest.fixture(scope="module")
def field():
    th = np.linspace(0.5, 3.0, 60)
    return g.voronoi_field((3000.0, 2000.0), n_floes=60, seed=8, thickness=th, shrink=0.1)


def test_mass_and_inertia_rectangle():
    a, b, h, rho = 40.0, 10.0, 2.0, 900.0
    rect = np.array([[0, 0], [a, 0], [a, b], [0, b]], float) + np.array([1e4, 5e3])
    fs = FloeSet.from_field(g.field_from_polygons([rect], thickness=h), density=rho)
    assert fs.n == 1
    assert fs.area[0] == pytest.approx(a * b, rel=1e-13)
    assert fs.mass[0] == pytest.approx(rho * a * b * h, rel=1e-13)
    assert fs.inertia[0] == pytest.approx(rho * h * a * b * (a * a + b * b) / 12.0, rel=1e-11)
    assert fs.radius[0] == pytest.approx(np.hypot(a, b) / 2, rel=1e-12)
    np.testing.assert_allclose([fs.x[0], fs.y[0]], [1e4 + a / 2, 5e3 + b / 2], rtol=1e-14)


def test_from_field(field):
    fs = FloeSet.from_field(field, density=920.0)
    p = field.mass_properties()
    assert fs.n == field.n
    np.testing.assert_array_equal(fs.gid, np.arange(field.n))
    assert fs.gid.dtype == np.int64 and fs.floe_id.dtype == np.int64
    np.testing.assert_array_equal(fs.h, field.thickness)
    np.testing.assert_allclose(fs.mass, 920.0 * p["area"] * field.thickness, rtol=1e-14)
    np.testing.assert_allclose(fs.inertia, 920.0 * field.thickness * p["J"], rtol=1e-14)
    for name in ("theta", "u", "v", "omega"):
        assert (getattr(fs, name) == 0).all()
    # body frame: centroid at the origin, same J and radius
    q = g.csr_mass_properties(fs.offsets, fs.body_verts)
    scale = np.sqrt(fs.area)
    assert np.abs(q["cx"]).max() < 1e-12 * scale.max()
    assert np.abs(q["cy"]).max() < 1e-12 * scale.max()
    np.testing.assert_allclose(q["J"], p["J"], rtol=1e-10)
    np.testing.assert_allclose(q["radius"], fs.radius, rtol=1e-12)
    assert FloeSet.from_field(field, gid_start=100).gid[0] == 100
    with pytest.raises(ValueError):
        FloeSet.from_field(field, density=-1.0)


def test_world_vertices_theta_zero(field):
    fs = FloeSet.from_field(field)
    w = fs.world_vertices()
    np.testing.assert_allclose(w, field.verts, rtol=0, atol=1e-12 * 3000.0)
    out = np.empty_like(w)
    assert fs.world_vertices(out=out) is out
    np.testing.assert_array_equal(out, w)
    with pytest.raises(ValueError):
        fs.world_vertices(out=np.empty((3, 2)))
    for i in (0, 13, fs.n - 1):
        np.testing.assert_array_equal(fs.polygon(i), w[fs.offsets[i] : fs.offsets[i + 1]])


def test_rotation_about_centroid(field):
    fs = FloeSet.from_field(field)
    rng = np.random.default_rng(1)
    fs.theta[:] = rng.uniform(-np.pi, np.pi, fs.n)
    fs.x += 15.0
    fs.y -= 7.0
    w = fs.world_vertices()
    for i in range(fs.n):
        P = shapely.Polygon(field.polygon(i))
        ref = affinity.rotate(P, fs.theta[i], origin=P.centroid, use_radians=True)
        ref = affinity.translate(ref, 15.0, -7.0)
        expect = np.asarray(ref.exterior.coords)[:-1]
        got = w[fs.offsets[i] : fs.offsets[i + 1]]
        np.testing.assert_allclose(got, expect, rtol=0, atol=1e-9)
        np.testing.assert_allclose(fs.polygon(i), got, rtol=0, atol=1e-9)
        assert shapely.Polygon(got).area == pytest.approx(fs.area[i], rel=1e-12)


def test_take_preserves_csr(field):
    fs = FloeSet.from_field(field)
    fs.u[:] = np.arange(fs.n)
    idx = np.array([7, 2, 30, 2])
    sub = fs.take(idx)
    assert sub.n == 4
    assert sub.offsets[0] == 0 and sub.offsets[-1] == len(sub.body_verts)
    np.testing.assert_array_equal(sub.gid, fs.gid[idx])
    np.testing.assert_array_equal(sub.u, idx.astype(float))
    for k, i in enumerate(idx):
        np.testing.assert_array_equal(sub.polygon(k), fs.polygon(i))
        assert sub.offsets[k + 1] - sub.offsets[k] == fs.offsets[i + 1] - fs.offsets[i]
    mask = np.zeros(fs.n, bool)
    mask[[1, 5]] = True
    np.testing.assert_array_equal(fs.take(mask).gid, [1, 5])
    empty = fs.take(np.array([], dtype=np.int64))
    assert empty.n == 0 and empty.body_verts.shape == (0, 2)
    assert empty.kinetic_energy() == 0.0


def test_kinetic_energy_and_copy():
    sq = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], float)
    fs = FloeSet.from_field(
        g.field_from_polygons([sq, sq + np.array([2.0, 0.0])], thickness=0.5), density=1000.0
    )
    m = 1000.0 * 4.0 * 0.5
    inertia = 1000.0 * 0.5 * 4.0 * 8.0 / 12.0
    fs.u[:] = [1.0, 0.0]
    fs.v[:] = [2.0, 0.0]
    fs.omega[:] = [0.0, 3.0]
    assert fs.kinetic_energy() == pytest.approx(0.5 * m * 5.0 + 0.5 * inertia * 9.0, rel=1e-13)
    c = fs.copy()
    c.u[0] = 10.0
    c.body_verts[0, 0] = 99.0
    assert fs.u[0] == 1.0 and fs.body_verts[0, 0] != 99.0
    assert c.density == fs.density


def test_concave_floe_pieces_keep_floe_id():
    L = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], float) * 10.0
    sq = np.array([[30, 0], [40, 0], [40, 10], [30, 10]], float)
    fs = FloeSet.from_field(g.field_from_polygons([sq, L]))
    np.testing.assert_array_equal(fs.floe_id, [0, 1, 1])
    assert fs.area[1:].sum() == pytest.approx(300.0, rel=1e-13)


def test_validation():
    kw = {name: np.zeros(1) for name in ("gid", "x", "y", "theta", "u", "v", "omega", "h")}
    kw.update({name: np.ones(1) for name in ("area", "mass", "inertia", "radius", "floe_id")})
    tri = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    FloeSet(**kw, offsets=np.array([0, 3]), body_verts=tri)
    kw["x"] = np.zeros(2)
    with pytest.raises(ValueError, match="x must have shape"):
        FloeSet(**kw, offsets=np.array([0, 3]), body_verts=tri)
