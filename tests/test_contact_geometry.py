"""Contact geometry against shapely and against the calculus of the contact volume.

The overlap polygon and area are checked against shapely's intersection; S_n,
G_n and dV_c/dt against finite differences of V_c under rigid motions (the
energy-conserving theory needs exactly F = -ω'(V) ∂V/∂x, so these are the
facts the forces rest on).
"""

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon

from pdem.contact import contact_geometry
from pdem.kernels.contact import NCOL, gjk_pairs, pair_geometry


def random_convex(rng, n=None, scale=1.0):
    """A random convex CCW polygon: sorted angles on a random ellipse, rotated and shifted."""
    n = n or int(rng.integers(3, 12))
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    while np.min(np.diff(np.r_[ang, ang[0] + 2 * np.pi])) < 1e-3:
        ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    a, b = scale * rng.uniform(0.3, 1.0, 2)
    p = np.c_[a * np.cos(ang), b * np.sin(ang)]
    t = rng.uniform(0, 2 * np.pi)
    rot = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
    return p @ rot.T + rng.uniform(-0.2, 0.2, 2) * scale


def rotate(p, angle, about):
    c, s = np.cos(angle), np.sin(angle)
    return (p - about) @ np.array([[c, -s], [s, c]]).T + about


def centroid(p):
    return np.asarray(Polygon(p).centroid.coords[0])


def volume(a, b, h=1.0):
    return contact_geometry(a, b, h, h).volume


def pair_cases(seed, count):
    """Pairs of many kinds: generic, nested, identical, touching, near-parallel, tiny overlaps."""
    rng = np.random.default_rng(seed)
    kinds = ["generic", "nested", "identical", "vertex_touch", "edge_touch", "parallel", "tiny"]
    for k in range(count):
        kind = kinds[k % len(kinds)]
        a = random_convex(rng)
        if kind == "generic":
            b = random_convex(rng) + rng.uniform(-1.5, 1.5, 2)
        elif kind == "nested":
            b = (a - centroid(a)) * rng.uniform(0.1, 0.9) + centroid(a)
        elif kind == "identical":
            b = a.copy()
        elif kind in ("vertex_touch", "tiny"):
            # Point reflection through a vertex touches A at that vertex only.
            v = a[rng.integers(len(a))]
            b = 2 * v - a
            if kind == "tiny":
                b = b + (centroid(a) - v) * 10.0 ** rng.uniform(-7, -3)
        elif kind == "edge_touch":
            i = rng.integers(len(a))
            p, q = a[i], a[(i + 1) % len(a)]
            t = (q - p) / np.linalg.norm(q - p)
            d = a - p
            b = (p + 2 * np.outer(d @ t, t) - d)[::-1]  # mirror across edge line, keep CCW
        else:  # near-parallel edges: a slightly rotated, slightly shifted copy
            b = rotate(a, 10.0 ** rng.uniform(-9, -5), centroid(a)) + rng.normal(0, 1e-3, 2)
        yield kind, a, b


@pytest.mark.parametrize("seed", range(4))
def test_overlap_matches_shapely(seed):
    for _kind, a, b in pair_cases(seed, 1000):
        pa, pb = Polygon(a), Polygon(b)
        ref = pa.intersection(pb)
        # GEOS's overlay was seen to return a large area for polygons that touch
        # along an edge; its robust predicate `touches` (interiors disjoint) rules.
        ref_area = 0.0 if pa.touches(pb) else ref.area
        geo = contact_geometry(a, b, 1.0, 1.0)
        scale = min(pa.area, pb.area)
        err = abs(geo.area - ref_area)
        assert err <= 1e-9 * ref_area + 1e-13 * scale, (_kind, geo.area, ref_area)
        if ref_area > 1e-9 * scale:
            mine = Polygon(geo.overlap)
            assert mine.is_valid
            # Hausdorff distance, not a symmetric difference: GEOS's overlay of two
            # nearly identical polygons was seen to return an empty intersection.
            assert shapely.hausdorff_distance(mine, ref) <= 1e-9 * np.sqrt(scale)


@pytest.mark.parametrize("seed", range(4))
def test_gjk_matches_shapely_intersects(seed):
    cases = list(pair_cases(100 + seed, 1400))
    verts = np.concatenate([np.concatenate([a, b]) for _, a, b in cases])
    sizes = np.array([[len(a), len(b)] for _, a, b in cases]).ravel()
    offsets = np.r_[0, np.cumsum(sizes)].astype(np.int64)
    n = len(sizes)
    x = np.zeros(n)
    y = np.zeros(n)
    pair_i = np.arange(0, n, 2, dtype=np.int64)
    pair_j = pair_i + 1
    hit = np.zeros(len(pair_i), dtype=np.int64)
    gjk_pairs(offsets, verts, x, y, pair_i, pair_j, len(pair_i), hit)
    checked = 0
    for p, (_kind, a, b) in enumerate(cases):
        pa, pb = Polygon(a), Polygon(b)
        gap = pa.distance(pb)
        depth = pa.intersection(pb).area / max(pa.length, pb.length)
        if pa.touches(pb) or (gap < 1e-9 and depth < 1e-9):
            continue  # within 1e-9 of touching: either answer is right
        checked += 1
        assert bool(hit[p]) == pa.intersects(pb), (_kind, gap, depth)
    assert checked > 0.6 * len(cases)


def test_touching_and_separated_have_no_overlap():
    rng = np.random.default_rng(7)
    for _ in range(200):
        a = random_convex(rng)
        v = a[rng.integers(len(a))]
        far = a + 3.0 + rng.uniform(0, 1, 2)
        assert contact_geometry(a, far, 1, 1).area == 0.0
        assert not contact_geometry(a, far, 1, 1).in_contact
        assert contact_geometry(a, 2 * v - a, 1, 1).area <= 1e-14


@pytest.mark.parametrize("d", [1e-6, 0.01, 0.3, 0.999])
@pytest.mark.parametrize("h", [0.5, 1.0, 2.0])
def test_squares_overlapping_along_x(d, h):
    side = 20e3
    a = np.array([[0, 0], [side, 0], [side, side], [0, side]], dtype=float)
    b = a + np.array([side * (1 - d), 0.0])
    geo = contact_geometry(a, b, h, h + 1.0)
    np.testing.assert_allclose(geo.s_n, [h * side, 0.0], rtol=1e-12, atol=1e-9 * h * side)
    np.testing.assert_allclose(geo.normal, [1.0, 0.0], atol=1e-12)
    assert geo.area == pytest.approx(d * side * side, rel=1e-9)
    assert geo.volume == pytest.approx(h * d * side * side, rel=1e-9)
    assert geo.ridge_length == pytest.approx(side, rel=1e-12)
    assert geo.ridge_width == pytest.approx(d * side, rel=1e-9)
    # Contact point: on the line of action through the middle of the overlap.
    np.testing.assert_allclose(geo.contact_point, [side * (1 - d / 2), side / 2], rtol=1e-9)


def test_s_n_of_a_is_minus_s_n_of_b():
    rng = np.random.default_rng(11)
    n = 0
    for _ in range(300):
        a = random_convex(rng)
        b = random_convex(rng) + rng.uniform(-0.6, 0.6, 2)
        ab = contact_geometry(a, b, 1.0, 1.0)
        ba = contact_geometry(b, a, 1.0, 1.0)
        if not ab.in_contact:
            continue
        n += 1
        np.testing.assert_allclose(ab.s_n, -ba.s_n, atol=1e-12)
        assert ab.g_n == pytest.approx(-ba.g_n, abs=1e-12)
        np.testing.assert_allclose(ab.contact_point, ba.contact_point, atol=1e-9)
    assert n > 100


def test_s_n_and_g_n_are_gradients_of_the_volume():
    """∂V/∂x_A = S_n (translation of A) and ∂V/∂φ_B = -G_n (rotation of B about the origin)."""
    rng = np.random.default_rng(3)
    n = 0
    for _ in range(200):
        a = random_convex(rng)
        b = random_convex(rng) + rng.uniform(-0.5, 0.5, 2)
        geo = contact_geometry(a, b, 1.0, 1.0)
        if geo.area < 1e-3:
            continue
        n += 1
        eps = 1e-6
        for k in range(2):
            e = np.zeros(2)
            e[k] = eps
            fd = (volume(a + e, b) - volume(a - e, b)) / (2 * eps)
            assert fd == pytest.approx(geo.s_n[k], rel=1e-5, abs=1e-7)
        zero = np.zeros(2)
        fd = (volume(a, rotate(b, eps, zero)) - volume(a, rotate(b, -eps, zero))) / (2 * eps)
        assert fd == pytest.approx(-geo.g_n, rel=1e-5, abs=1e-7)
    assert n > 50


def test_dvdt_matches_finite_difference_of_rigid_motion():
    rng = np.random.default_rng(5)
    n = 0
    for _ in range(200):
        a = random_convex(rng)
        b = random_convex(rng) + rng.uniform(-0.5, 0.5, 2)
        h_a, h_b = rng.uniform(0.5, 2.0, 2)
        vel_a = rng.normal(0, 1, 3)
        vel_b = rng.normal(0, 1, 3)
        geo = contact_geometry(a, b, h_a, h_b, vel_a, vel_b)
        if geo.area < 1e-3:
            continue
        n += 1

        def moved(p, vel, t):
            c = centroid(p)
            return rotate(p, vel[2] * t, c) + vel[:2] * t

        dt = 1e-6
        vp = contact_geometry(moved(a, vel_a, dt), moved(b, vel_b, dt), h_a, h_b).volume
        vm = contact_geometry(moved(a, vel_a, -dt), moved(b, vel_b, -dt), h_a, h_b).volume
        assert (vp - vm) / (2 * dt) == pytest.approx(geo.dvdt, rel=1e-6, abs=1e-8)
    assert n > 50


def test_batch_kernel_agrees_with_single_pair_and_far_from_origin():
    """Floes 1e5 m from the basin origin keep full precision (local origin inside the kernel)."""
    rng = np.random.default_rng(9)
    polys = [random_convex(rng, scale=5e3) + rng.uniform(0, 2e4, 2) + 1e5 for _ in range(60)]
    offsets = np.r_[0, np.cumsum([len(p) for p in polys])].astype(np.int64)
    verts = np.concatenate(polys)
    cen = np.array([centroid(p) for p in polys])
    n = len(polys)
    ii, jj = np.triu_indices(n, 1)
    ii = ii.astype(np.int64)
    jj = jj.astype(np.int64)
    out = np.zeros((len(ii), NCOL))
    cnt = np.zeros(len(ii), dtype=np.int64)
    z = np.zeros(n)
    h = np.ones(n)
    pair_geometry(offsets, verts, cen[:, 0], cen[:, 1], z, z, z, h, ii, jj, len(ii), True, out, cnt)
    for p in range(len(ii)):
        ref = Polygon(polys[ii[p]]).intersection(Polygon(polys[jj[p]])).area
        assert out[p, 0] == pytest.approx(ref, rel=1e-9, abs=1e-6)


def test_remembered_separating_edges_change_no_row_and_do_separate():
    """Temporal coherence (pair_geometry's sep_in/sep_out): the rows and overlap counts
    are the same bits with no remembered edges, with the edges of the pairs' own last
    step (moved a little since), and with arbitrary codes; every edge it hands on
    separates the pair (shapely finds them apart), and most survive a small move."""
    from pdem.kernels.sat import edge_still_separates

    rng = np.random.default_rng(18)
    polys = [random_convex(rng, scale=2e3) + rng.uniform(0, 1.2e4, 2) for _ in range(50)]
    offsets = np.r_[0, np.cumsum([len(p) for p in polys])].astype(np.int64)
    cen = np.array([centroid(p) for p in polys])
    radius = np.array([np.max(np.hypot(*(p - c).T)) for p, c in zip(polys, cen, strict=True)])
    n = len(polys)
    ii, jj = (k.astype(np.int64) for k in np.triu_indices(n, 1))
    z, h = np.zeros(n), np.ones(n)

    def rows(verts, sep_in=None):
        out = np.zeros((len(ii), NCOL))
        cnt = np.zeros(len(ii), dtype=np.int64)
        sep_out = None if sep_in is None else np.zeros(len(ii), dtype=np.int64)
        pair_geometry(offsets, verts, cen[:, 0], cen[:, 1], z, z, z, h, ii, jj, len(ii), True,
                      out, cnt, None, None, None, sep_in, sep_out, radius)
        return out, cnt, sep_out

    verts = np.concatenate(polys)
    ref, ref_cnt, _ = rows(verts)
    _, _, first = rows(verts, np.full(len(ii), -1, dtype=np.int64))
    moved = verts + rng.normal(0.0, 1.0, verts.shape)  # a metre: most edges still hold
    ref_m, ref_m_cnt, _ = rows(moved)
    for sep_in in (first, rng.integers(-1, 12, len(ii))):
        for v, r, c in ((verts, ref, ref_cnt), (moved, ref_m, ref_m_cnt)):
            out, cnt, sep_out = rows(v, sep_in.astype(np.int64))
            np.testing.assert_array_equal(out, r)
            np.testing.assert_array_equal(cnt, c)
            for p in np.flatnonzero(sep_out >= 0):
                a, b = (v[offsets[k]:offsets[k + 1]] - cen[ii[p]] for k in (ii[p], jj[p]))
                assert edge_still_separates(*a.T.copy(), len(a), *b.T.copy(), len(b),
                                            sep_out[p], radius[ii[p]])
                assert Polygon(a).distance(Polygon(b)) > 0.0
    # GJK's apart pairs (those the line of centres cannot settle) got an edge, and after
    # the move most of them keep it
    assert np.sum(first >= 0) > 10
    _, _, kept = rows(moved, first)
    assert np.sum((kept == first) & (first >= 0)) > 0.8 * np.sum(first >= 0)


def test_a_run_with_remembered_separating_edges_is_the_run_without(monkeypatch):
    """The remembered edges (ContactMechanics' table of last step's apart pairs) change
    no bit of a packed field's run: the same states with the table and without it."""
    from pdem import cases, config
    from pdem.forcing import flow_from_config
    from pdem.mechanics import ContactMechanics
    from pdem.simulation import Simulation

    cfg = config.apply_overrides(config.preset("ridging"), [
        "domain.n_floes=200", "domain.size=[20e3, 20e3]", "wind.speed=20"])

    def run():
        sim = Simulation(cases.initial_floes(cfg), cfg, walls=cases.basin_walls(cfg),
                         wind=flow_from_config(cfg.wind, cfg.domain.size))
        for _ in range(300):
            sim.step()
        return sim

    kept = run()
    assert kept.mechanics._sep[3] > 10  # edges were remembered
    monkeypatch.setattr(ContactMechanics, "_keep_separated", lambda self, *a: None)
    fresh = run()
    assert fresh.mechanics._sep[3] == 0
    assert kept.contact_stats.n_contacts > 50
    for name in ("x", "y", "theta", "u", "v", "omega"):
        np.testing.assert_array_equal(getattr(kept.floes, name), getattr(fresh.floes, name))


def test_clip_convex_is_edge_by_edge_sutherland_hodgman_bit_for_bit():
    """clip_convex skips the edge lines that leave the polygon whole (a bounding-disc
    test with a margin, or the cut's own signs) and lets its buffers take turns: its
    overlap polygons must be those of clip_by_line applied edge by edge, to the bit,
    for every kind of pair, near the origin and 1e6 m from it."""
    from pdem.kernels.clip import clip_by_line, clip_convex

    def reference(a, b):
        na, nb = len(a), len(b)
        px, py, qx, qy = (np.zeros(na + nb + 1) for _ in range(4))
        pt, qt = np.zeros(na + nb + 1, int), np.zeros(na + nb + 1, int)
        px[:na], py[:na], pt[:na] = a[:, 0], a[:, 1], np.arange(na)
        m = na
        for k in range(nb):
            e = b[(k + 1) % nb] - b[k]
            m = clip_by_line(px, py, pt, m, b[k, 0], b[k, 1], e[0], e[1], na + k, qx, qy, qt)
            if m == 0:
                break
        return m, px[:m].copy(), py[:m].copy(), pt[:m].copy()

    def tangent_cases(seed, count):
        """A big square B with one edge line at R (1 + d) from A's vertex mean c, across
        A's farthest vertex (at R): the disc test's edge cases."""
        rng = np.random.default_rng(seed)
        for k in range(count):
            a = random_convex(rng)
            c = a.mean(axis=0)
            far = a[np.argmax(np.hypot(*(a - c).T))]
            n = (far - c) / np.hypot(*(far - c))
            d = (-1e-6, -1e-9, -1e-12, 0.0, 1e-12, 1e-9, 1e-6)[k % 7]
            o = c + n * np.hypot(*(far - c)) * (1 + d)
            t = np.array([-n[1], n[0]])
            sq = np.array([o - 5 * t, o + 5 * t, o + 5 * t - 10 * n, o - 5 * t - 10 * n])
            yield "tangent", a, sq[::-1] if Polygon(sq).exterior.is_ccw is False else sq

    checked = 0
    cases = list(pair_cases(11, 140)) + list(tangent_cases(12, 70))
    for kind, a, b in cases:
        for shift in (0.0, 1e6):
            a2, b2 = a + shift, b + shift
            na, nb = len(a2), len(b2)
            bufs = [np.zeros(na + nb + 1) for _ in range(2)] + [np.zeros(na + nb + 1, int)]
            bufs += [np.zeros(na + nb + 1) for _ in range(2)] + [np.zeros(na + nb + 1, int)]
            m = clip_convex(a2[:, 0].copy(), a2[:, 1].copy(), na, b2[:, 0].copy(),
                            b2[:, 1].copy(), nb, *bufs)
            mr, rx, ry, rt = reference(a2, b2)
            assert m == mr, kind
            assert np.array_equal(bufs[0][:m], rx) and np.array_equal(bufs[1][:m], ry), kind
            assert np.array_equal(bufs[2][:m], rt), kind
            checked += m > 0
    assert checked > 100  # most cases overlap
