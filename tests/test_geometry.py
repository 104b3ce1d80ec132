"""Geometry: mass properties, Voronoi fields, shared edges, splitting, errors, prisms."""

import io
import json

import numpy as np
import pytest
import shapely

from pdem import geometry as g
from pdem.kernels import polygon as kp


def random_convex(rng, n_pts=None, scale=1.0, shift=(0.0, 0.0)):
    """A random convex CCW polygon: the hull of random points."""
    m = int(rng.integers(3, 30)) if n_pts is None else n_pts
    pts = (rng.random((m, 2)) - 0.5) * scale * rng.uniform(0.2, 5.0, size=2) + np.asarray(shift)
    hull = shapely.convex_hull(shapely.multipoints(pts))
    if hull.geom_type != "Polygon":
        return random_convex(rng, n_pts, scale, shift)
    return g.orient_ccw(np.asarray(hull.exterior.coords)[:-1])


def fan_moment(v):
    """Independent J about the centroid: sum of triangle (c, p, q) moments about c."""
    c = g.polygon_centroid(v)
    p = v - c
    q = np.roll(p, -1, axis=0)
    cross = p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0]
    return float(np.sum(cross / 12.0 * ((p**2).sum(1) + (p * q).sum(1) + (q**2).sum(1))))


def rotate(v, theta, about=(0.0, 0.0)):
    c, s = np.cos(theta), np.sin(theta)
    a = np.asarray(about)
    return (v - a) @ np.array([[c, s], [-s, c]]) + a


# ---------------------------------------------------------------- mass properties


def test_mass_properties_vs_shapely_random():
    rng = np.random.default_rng(12345)
    for k in range(300):
        shift = (0.0, 0.0) if k % 2 == 0 else tuple(rng.uniform(-1e5, 1e5, 2))
        v = random_convex(rng, scale=rng.uniform(1.0, 1e3), shift=shift)
        P = shapely.Polygon(v)
        a = g.polygon_area(v)
        assert a == pytest.approx(P.area, rel=1e-12)
        assert g.signed_area(v) > 0
        c = g.polygon_centroid(v)
        size = np.sqrt(P.area)
        np.testing.assert_allclose(c, [P.centroid.x, P.centroid.y], rtol=0, atol=1e-11 * size)
        assert g.polygon_polar_moment(v) == pytest.approx(fan_moment(v), rel=1e-11)
        assert g.is_convex(v)


def test_csr_mass_properties_match_single():
    rng = np.random.default_rng(7)
    polys = [random_convex(rng) for _ in range(50)]
    off, verts = g.csr_from_list(polys)
    p = g.csr_mass_properties(off, verts)
    for i, v in enumerate(polys):
        assert p["area"][i] == g.polygon_area(v)
        assert p["J"][i] == g.polygon_polar_moment(v)
        assert p["radius"][i] == pytest.approx(g.bounding_radius(v), rel=1e-14)
        np.testing.assert_array_equal([p["cx"][i], p["cy"][i]], g.polygon_centroid(v))


@pytest.mark.parametrize("shift", [(0.0, 0.0), (3.7e4, -8.1e4)])
def test_rectangle_analytic(shift):
    a, b = 7.0, 3.0
    v = np.array([[0, 0], [a, 0], [a, b], [0, b]], float) + shift
    A = a * b
    assert g.polygon_area(v) == pytest.approx(A, rel=1e-13)
    np.testing.assert_allclose(g.polygon_centroid(v), np.array([a / 2, b / 2]) + shift, atol=1e-9)
    assert g.polygon_polar_moment(v) == pytest.approx(A * (a * a + b * b) / 12.0, rel=1e-12)
    assert g.bounding_radius(v) == pytest.approx(np.hypot(a, b) / 2, rel=1e-12)


@pytest.mark.parametrize("n", [3, 5, 6, 12, 64])
def test_regular_polygon_analytic(n):
    R = 2.5
    t = 2 * np.pi * np.arange(n) / n + 0.3
    v = np.c_[R * np.cos(t), R * np.sin(t)] + [10.0, -4.0]
    al = 2 * np.pi / n
    A = 0.5 * n * R * R * np.sin(al)
    J = n * R**4 * np.sin(al) * (2 + np.cos(al)) / 12.0
    assert g.polygon_area(v) == pytest.approx(A, rel=1e-13)
    assert g.polygon_polar_moment(v) == pytest.approx(J, rel=1e-12)
    np.testing.assert_allclose(g.polygon_centroid(v), [10.0, -4.0], atol=1e-12)
    assert g.bounding_radius(v) == pytest.approx(R, rel=1e-13)


def test_triangle_analytic():
    v = np.array([[0.0, 0.0], [4.0, 0.0], [1.0, 3.0]])
    sides2 = ((v - np.roll(v, -1, axis=0)) ** 2).sum(1)
    A = 6.0
    assert g.polygon_area(v) == pytest.approx(A, rel=1e-14)
    np.testing.assert_allclose(g.polygon_centroid(v), v.mean(0), atol=1e-15)
    assert g.polygon_polar_moment(v) == pytest.approx(A * sides2.sum() / 36.0, rel=1e-13)


def test_invariance_rotation_translation():
    rng = np.random.default_rng(99)
    for _ in range(100):
        v = random_convex(rng, scale=50.0)
        J, r, A = g.polygon_polar_moment(v), g.bounding_radius(v), g.polygon_area(v)
        th = rng.uniform(-np.pi, np.pi)
        w = rotate(v, th, about=rng.uniform(-100, 100, 2)) + rng.uniform(-1e4, 1e4, 2)
        assert g.polygon_polar_moment(w) == pytest.approx(J, rel=1e-10)
        assert g.bounding_radius(w) == pytest.approx(r, rel=1e-10)
        assert g.polygon_area(w) == pytest.approx(A, rel=1e-10)


def test_orientation_and_convexity_helpers():
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    assert g.is_ccw(sq) and not g.is_ccw(sq[::-1])
    np.testing.assert_array_equal(g.orient_ccw(sq[::-1]), sq[::-1][::-1])
    assert g.is_convex(sq) and g.is_convex(sq[::-1])
    assert g.signed_area(sq[::-1]) == -1.0
    L = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], float)
    assert not g.is_convex(L)
    # A square walked twice is not convex.
    assert not g.is_convex(np.r_[sq, sq])


# ---------------------------------------------------------------- Voronoi fields


@pytest.fixture(scope="module")
def vfield():
    return g.voronoi_field((1200.0, 800.0), n_floes=150, seed=4, origin=(-300.0, 50.0))


def test_voronoi_tiles_rectangle(vfield):
    f = vfield
    lx, ly = 1200.0, 800.0
    assert f.n == 150 and f.domain == (lx, ly)
    assert f.bounds == (-300.0, 50.0, 900.0, 850.0)
    assert f.areas().sum() == pytest.approx(lx * ly, rel=1e-9)
    assert f.concentration() == pytest.approx(1.0, rel=1e-9)
    polys = f.to_shapely()
    rect = shapely.box(*f.bounds)
    assert shapely.symmetric_difference(shapely.union_all(polys), rect).area < 1e-9 * lx * ly
    qi, qj = shapely.STRtree(polys).query(polys, predicate="intersects")
    m = qi < qj
    inter = shapely.area(shapely.intersection(polys[qi[m]], polys[qj[m]]))
    assert inter.max() < 1e-9 * lx * ly / f.n
    np.testing.assert_array_equal(f.floe_id, np.arange(f.n))
    np.testing.assert_array_equal(f.thickness, np.ones(f.n))


def test_voronoi_cells_clean(vfield):
    f = vfield
    for i in range(f.n):
        v = f.polygon(i)
        assert g.is_ccw(v)
        assert kp.poly_is_convex_ccw(v, 0, len(v), 0.0)
        d = np.hypot(*(v - np.roll(v, -1, axis=0)).T)
        assert d.min() > 1e-9 * 1200.0
        # no vertex within tol of its neighbours' line: cleaning keeps everything
        keep = np.ones(len(v), dtype=np.bool_)
        assert kp.ring_clean_mask(v, 0, len(v), f.tol, keep) == len(v)


def test_voronoi_cells_hold_one_seed_point_each_in_row_order():
    f = g.voronoi_field((500.0, 500.0), n_floes=40, seed=11)
    pts = np.random.default_rng(11).random((40, 2)) * 500.0
    polys = f.to_shapely()
    inside = shapely.contains_xy(polys[:, None], pts[None, :, 0], pts[None, :, 1])
    np.testing.assert_array_equal(inside.sum(axis=1), 1)
    np.testing.assert_array_equal(inside.sum(axis=0), 1)
    # Numbered along rows one mean floe width high: row index never decreases.
    seeds = pts[np.argmax(inside, axis=1)]
    rows = np.floor(seeds[:, 1] / np.sqrt(500.0 * 500.0 / 40))
    assert np.all(np.diff(rows) >= 0)


def test_voronoi_reproducible():
    a = g.voronoi_field((1000.0, 1000.0), n_floes=60, seed=3)
    b = g.voronoi_field((1000.0, 1000.0), n_floes=60, seed=3)
    c = g.voronoi_field((1000.0, 1000.0), n_floes=60, seed=5)
    for name in ("offsets", "verts", "edge_i", "edge_j", "edge_p0", "edge_p1"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes()
    assert a.verts.shape != c.verts.shape or not np.array_equal(a.verts, c.verts)


def test_voronoi_mean_area_and_arguments():
    f = g.voronoi_field((1000.0, 600.0), mean_area=7000.0, seed=1)
    assert f.n == round(6e5 / 7000.0)
    assert g.voronoi_field((10.0, 10.0), n_floes=1).n == 1
    with pytest.raises(ValueError):
        g.voronoi_field((10.0, 10.0), n_floes=5, mean_area=3.0)
    with pytest.raises(ValueError):
        g.voronoi_field((10.0, 10.0))
    with pytest.raises(ValueError):
        g.voronoi_field((10.0, 10.0), n_floes=5, shrink=1.0)
    th = np.linspace(0.5, 2.0, 5)
    np.testing.assert_array_equal(
        g.voronoi_field((10.0, 10.0), n_floes=5, thickness=th).thickness, th
    )


# ---------------------------------------------------------------- shared edges


def shapely_adjacency(polys):
    """Pairs (i < j) whose intersection is a line of positive length."""
    qi, qj = shapely.STRtree(polys).query(polys, predicate="intersects")
    out = set()
    for i, j in zip(qi, qj, strict=True):
        if i < j:
            x = shapely.intersection(polys[i], polys[j])
            if x.geom_type in ("LineString", "MultiLineString") and x.length > 0:
                out.add((int(i), int(j)))
            else:
                assert x.geom_type in ("Point", "MultiPoint") or x.area < 1e-12
    return out


def test_shared_edges_match_shapely(vfield):
    f = vfield
    pairs = list(zip(f.edge_i.tolist(), f.edge_j.tolist(), strict=True))
    assert all(i < j for i, j in pairs)
    assert len(set(pairs)) == len(pairs)
    assert set(pairs) == shapely_adjacency(f.to_shapely())
    assert f.n_edges > 2 * f.n  # a planar tessellation has about 3 per cell


def test_shared_edge_endpoints_on_both_boundaries(vfield):
    f = vfield
    polys = f.to_shapely()
    for k in range(f.n_edges):
        i, j = f.edge_i[k], f.edge_j[k]
        for p in (f.edge_p0[k], f.edge_p1[k]):
            pt = shapely.Point(p)
            assert polys[i].boundary.distance(pt) <= f.tol
            assert polys[j].boundary.distance(pt) <= f.tol
        # p0 -> p1 runs along i's CCW boundary: i on the left, j on the right.
        d = f.edge_p1[k] - f.edge_p0[k]
        ci = np.array(polys[i].centroid.coords[0]) - f.edge_p0[k]
        cj = np.array(polys[j].centroid.coords[0]) - f.edge_p0[k]
        assert d[0] * ci[1] - d[1] * ci[0] > 0
        assert d[0] * cj[1] - d[1] * cj[0] < 0
        x = shapely.intersection(polys[i], polys[j])
        assert f.edge_lengths()[k] == pytest.approx(x.length, rel=1e-9)


def test_shared_edges_plus_outer_boundary_is_perimeter(vfield):
    f = vfield
    x0, y0, x1, y1 = f.bounds
    lens = f.edge_lengths()
    shared = np.zeros(f.n)
    np.add.at(shared, f.edge_i, lens)
    np.add.at(shared, f.edge_j, lens)
    for i in range(f.n):
        v = f.polygon(i)
        w = np.roll(v, -1, axis=0)
        seg = np.hypot(*(w - v).T)
        on = np.zeros(len(v), bool)
        for col, val in ((0, x0), (0, x1), (1, y0), (1, y1)):
            on |= (np.abs(v[:, col] - val) < f.tol) & (np.abs(w[:, col] - val) < f.tol)
        assert shared[i] + seg[on].sum() == pytest.approx(seg.sum(), rel=1e-9)


def test_shared_edges_general_polygons():
    tol = 1e-6

    def sq(x, y, a, b):
        return np.array([[x, y], [x + a, y], [x + a, y + b], [x, y + b]], float)

    polys = [
        sq(0, 0, 1, 1),
        sq(1 + 0.3 * tol, 0.5, 1, 1.5),  # T-junction, a face within tol
        sq(-1, 1, 1, 1),  # touches 0 at the point (0, 1) only
        sq(0, -1 - 10 * tol, 1, 1),  # a gap wider than tol
    ]
    off, verts = g.csr_from_list(polys)
    ei, ej, p0, p1 = g.shared_edges(off, verts, tol)
    assert ei.tolist() == [0] and ej.tolist() == [1]
    np.testing.assert_array_equal(p0[0], polys[1][0])  # vertex of polygon 1
    np.testing.assert_array_equal(p1[0], [1.0, 1.0])  # vertex of polygon 0
    # Same through field_from_polygons, with its own tolerance.
    f = g.field_from_polygons(polys, tol=tol)
    assert f.edge_i.tolist() == [0] and f.edge_j.tolist() == [1]
    assert not f.edge_same_floe()[0]


# ---------------------------------------------------------------- shrink


@pytest.mark.parametrize("s", [0.05, 0.2])
def test_shrink_concentration(s):
    full = g.voronoi_field((2000.0, 1000.0), n_floes=80, seed=2)
    f = g.voronoi_field((2000.0, 1000.0), n_floes=80, seed=2, shrink=s)
    assert f.concentration() == pytest.approx((1 - s) ** 2, rel=1e-12)
    np.testing.assert_allclose(f.areas(), (1 - s) ** 2 * full.areas(), rtol=1e-12)
    pf, pu = f.mass_properties(), full.mass_properties()
    np.testing.assert_allclose(pf["cx"], pu["cx"], atol=1e-9)
    np.testing.assert_allclose(pf["cy"], pu["cy"], atol=1e-9)
    for name in ("edge_i", "edge_j", "edge_p0", "edge_p1"):
        np.testing.assert_array_equal(getattr(f, name), getattr(full, name))
    polys = f.to_shapely()
    qi, qj = shapely.STRtree(polys).query(polys, predicate="intersects")
    assert not np.any(qi < qj)  # the gaps open everywhere


# ---------------------------------------------------------------- concave split


def check_split(poly, f, floe=0):
    P = shapely.Polygon(poly)
    pieces = f.to_shapely()[f.floe_id == floe]
    assert len(pieces) >= 2
    assert shapely.symmetric_difference(shapely.union_all(pieces), P).area < 1e-12 * P.area
    assert sum(p.area for p in pieces) == pytest.approx(P.area, rel=1e-12)
    for i in np.flatnonzero(f.floe_id == floe):
        v = f.polygon(i)
        assert g.is_ccw(v) and kp.poly_is_convex_ccw(v, 0, len(v), f.tol)
    # The pieces are connected by shared edges (a spanning tree at least).
    same = f.edge_same_floe() & (f.floe_id[f.edge_i] == floe)
    assert same.sum() >= len(pieces) - 1
    parent = {int(i): int(i) for i in np.flatnonzero(f.floe_id == floe)}

    def root(a):
        while parent[a] != a:
            a = parent[a]
        return a

    for i, j in zip(f.edge_i[same], f.edge_j[same], strict=True):
        parent[root(int(i))] = root(int(j))
    assert len({root(a) for a in parent}) == 1


def test_split_L_shape():
    L = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], float) * 50.0
    f = g.field_from_polygons([L], thickness=2.0)
    assert f.n == 2  # optimal for an L
    np.testing.assert_array_equal(f.floe_id, [0, 0])
    np.testing.assert_array_equal(f.thickness, [2.0, 2.0])
    check_split(L, f)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_split_random_star(seed):
    rng = np.random.default_rng(seed)
    m = 30
    ang = np.sort(rng.random(m)) * 2 * np.pi
    r = rng.uniform(0.3, 1.3, m) * 100.0
    star = np.c_[r * np.cos(ang), r * np.sin(ang)] + [500.0, 500.0]
    sq = np.array([[700, 0], [800, 0], [800, 100], [700, 100]], float)
    f = g.field_from_polygons([sq, star[::-1]])  # clockwise input is reoriented
    assert f.floe_id[0] == 0 and (f.floe_id[1:] == 1).all()
    assert f.n_floes == 2
    check_split(star, f, floe=1)


# ---------------------------------------------------------------- bad polygons


TRI = [(10.0, 10.0), (11.0, 10.0), (11.0, 11.0)]


@pytest.mark.parametrize(
    ("bad", "words"),
    [
        ([(0, 0), (1, 1), (1, 0), (0, 1)], "self-intersecting"),
        ([(0, 0), (1, 1), (2, 2), (3, 3)], "zero or tiny area"),
        ([(0, 0), (1, 0), (1, 0), (0, 0)], "fewer than 3"),
        ([(0, 0), (1, 0)], "fewer than 3"),
        ([(0, 0), (1, 0), (1, 1e-12)], "zero or tiny area"),
        (
            shapely.Polygon([(0, 0), (3, 0), (3, 3), (0, 3)], [[(1, 1), (2, 1), (2, 2), (1, 2)]]),
            "hole",
        ),
        (shapely.MultiPolygon([shapely.box(0, 0, 1, 1), shapely.box(2, 2, 3, 3)]), "Polygon"),
    ],
)
def test_bad_polygons(bad, words):
    with pytest.raises(g.GeometryError, match=rf"^my-ice: polygon 2: .*{words}") as ei:
        g.field_from_polygons([TRI, np.array(TRI) + 5, bad], source="my-ice")
    assert ei.value.index == 2 and ei.value.source == "my-ice"
    assert isinstance(ei.value, ValueError)


def test_overlapping_polygons():
    a = g.voronoi_field((100.0, 100.0), n_floes=4, seed=0).to_shapely().tolist()
    g.field_from_polygons(a)  # touching cells are fine
    over = shapely.box(40, 40, 60, 60)
    with pytest.raises(g.GeometryError, match=r"polygon \d: overlaps polygon 4") as ei:
        g.field_from_polygons([*a, over])
    assert ei.value.index in range(4)


def test_geojson(tmp_path):
    feats = [
        {
            "type": "Feature",
            "properties": {"thickness": 2.5},
            "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [10, 0], [10, 10], [0, 0]]]},
        },
        {
            "type": "Feature",
            "properties": {},
            "geometry": {
                "type": "Polygon",
                "coordinates": [
                    [[10, 0], [30, 0], [30, 20], [20, 20], [20, 10], [10, 10], [10, 0]]
                ],
            },
        },
    ]
    path = tmp_path / "floes.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    f = g.field_from_geojson(path, thickness=1.5)
    assert f.source == str(path)
    assert f.floe_id[0] == 0 and (f.floe_id[1:] == 1).all() and f.n >= 3
    assert f.thickness[0] == 2.5 and (f.thickness[1:] == 1.5).all()
    assert f.areas().sum() == pytest.approx(50.0 + 300.0, rel=1e-12)
    # The triangle shares the face x = 10, 0 <= y <= 10 with the L-shaped floe.
    k = np.flatnonzero((f.edge_i == 0) & (f.floe_id[f.edge_j] == 1))
    assert f.edge_lengths()[k].sum() == pytest.approx(10.0)

    feats[1]["geometry"]["coordinates"].append([[11, 1], [12, 1], [12, 2], [11, 1]])
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    with pytest.raises(g.GeometryError, match=rf"{path.name}: feature 1: .*hole"):
        g.field_from_geojson(path)
    feats[1]["geometry"] = {"type": "MultiPolygon", "coordinates": []}
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    with pytest.raises(g.GeometryError, match="feature 1: geometry type 'MultiPolygon'"):
        g.field_from_geojson(path)
    path.write_text("{not json")
    with pytest.raises(g.GeometryError, match="cannot read GeoJSON"):
        g.field_from_geojson(path)


# ---------------------------------------------------------------- prisms


def check_closed_outward(v, t, volume):
    # every directed edge once, with its reverse once: closed and consistently oriented
    e = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    keys = {tuple(x) for x in e.tolist()}
    assert len(keys) == len(e)
    assert all((b, a) in keys for a, b in keys)
    a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
    cr = np.cross(b - a, c - a)
    assert (np.linalg.norm(cr, axis=1) > 0).all()
    assert np.einsum("ij,ij->", a, cr) / 6.0 == pytest.approx(volume, rel=1e-12)
    inside = v.mean(axis=0)
    assert (np.einsum("ij,ij->i", (a + b + c) / 3 - inside, cr) > 0).all()


def test_prism_surface():
    rng = np.random.default_rng(5)
    for _ in range(20):
        p = random_convex(rng, scale=30.0, shift=(1e3, -2e3))
        h = rng.uniform(0.2, 5.0)
        v, t = g.prism_surface(p, h)
        n = len(p)
        assert v.shape == (2 * n, 3) and t.shape == (4 * n - 4, 3)
        assert t.dtype == np.int64
        assert v[:, 2].min() == 0.0 and v[:, 2].max() == h
        check_closed_outward(v, t, g.polygon_area(p) * h)
    v, t = g.prism_surface(p, 2.0, z0=-1.8)
    assert v[:, 2].min() == -1.8 and v[:, 2].max() == pytest.approx(0.2)


def test_field_prisms(vfield):
    f = vfield
    voff, pv, toff, tris = g.field_prisms(f)
    assert len(voff) == len(toff) == f.n + 1
    areas = f.areas()
    for i in (0, 7, f.n - 1):
        v = pv[voff[i] : voff[i + 1]]
        t = tris[toff[i] : toff[i + 1]] - voff[i]
        check_closed_outward(v, t, areas[i] * f.thickness[i])
    assert tris.min() == 0 and tris.max() == len(pv) - 1


# ---------------------------------------------------------------- misc


def test_csr_take_and_field_validation(vfield):
    f = vfield
    idx = np.array([5, 0, 9])
    off, verts = g.csr_take(f.offsets, f.verts, idx)
    for k, i in enumerate(idx):
        np.testing.assert_array_equal(verts[off[k] : off[k + 1]], f.polygon(i))
    with pytest.raises(ValueError):
        g.FloeField((0, 0, 1, 1), np.array([0, 2]), np.zeros((2, 2)), 1.0, np.array([0]))


def test_plot_field(vfield):
    ax = g.plot_field(vfield, show_edges=True)
    buf = io.BytesIO()
    ax.figure.savefig(buf, format="png")
    assert buf.getbuffer().nbytes > 1000
    g.plot_field(g.voronoi_field((10.0, 10.0), n_floes=5, shrink=0.1), color_by="thickness")
