"""The narrow phase's motion bound (pair_geometry's listed_i, listed_j, slack, moved).

A pair found apart keeps its gap, less how far its floes had moved since the
Verlet list's build; while that slack exceeds how far they have moved since, the
pair is skipped with no vertex read. The bound must only ever skip pairs that are
apart: the rows are then the same bits as without it (the oracle here is the kernel
run with no bound, and shapely for the bound itself); and it must be tight enough
to skip most apart pairs of a field whose floes move a little a step.
"""

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon

from pdem import config as C
from pdem.contact import VerletList
from pdem.kernels.broadphase import moved_since, touching_pairs
from pdem.kernels.contact import MOTION_MARGIN, NCOL, pair_geometry
from pdem.kernels.polygon import csr_to_world


def _field(rng, side=6, spacing=1000.0):
    """side^2 convex floes (body frames about their centroids) on a jittered grid,
    neighbours near touching: offsets, body vertices, x, y, theta, radius."""
    polys, xs, ys = [], [], []
    for gx in range(side):
        for gy in range(side):
            k = int(rng.integers(4, 9))
            ang = np.sort(rng.uniform(0, 2 * np.pi, k))
            while np.min(np.diff(np.r_[ang, ang[0] + 2 * np.pi])) < 0.2:
                ang = np.sort(rng.uniform(0, 2 * np.pi, k))
            rad = 0.5 * spacing * rng.uniform(1.0, 1.3)
            p = np.c_[rad * np.cos(ang), rad * rng.uniform(0.5, 1.0) * np.sin(ang)]
            c = np.asarray(Polygon(p).centroid.coords[0])
            polys.append(p - c)
            xs.append(gx * spacing + rng.normal(0, 20.0))
            ys.append(gy * spacing + rng.normal(0, 20.0))
    offsets = np.r_[0, np.cumsum([len(p) for p in polys])].astype(np.int64)
    body = np.concatenate(polys)
    radius = np.array([np.max(np.hypot(*p.T)) for p in polys])
    n = len(polys)
    return offsets, body, np.array(xs), np.array(ys), rng.uniform(0, 2 * np.pi, n), radius


def _run(seed, steps, broken=False, closing=8e-4, spin=3e-3):
    """Rigid random motions of a field for `steps` steps; each step the candidate pairs
    (touching bounding circles, a subsequence of a fixed list) go through pair_geometry
    with and without the motion bound. Returns (rows equal at every step, the share of
    apart candidates skipped, pairs that came into contact after being apart). broken: the bound
    forgets the rotation (moved = centroid displacement and margin only). closing (1/step): the
    pack's rate of contraction; spin (rad/step): the spread of the floes' turning."""
    rng = np.random.default_rng(seed)
    offsets, body, x, y, th, radius = _field(rng)
    n = len(x)
    # the pack closes up (2 m a step at its edge by default) with a random drift and
    # spin: pairs apart come into contact, at 1-2 m a step of turning at the rims
    u = -closing * (x - x.mean()) + rng.normal(0, 0.2, n)  # m per step
    v = -closing * (y - y.mean()) + rng.normal(0, 0.2, n)
    w = rng.normal(0, spin, n)  # rad per step
    skin = 400.0
    li, lj = (k.astype(np.int32) for k in np.triu_indices(n, 1))
    near = np.hypot(x[li] - x[lj], y[li] - y[lj]) <= radius[li] + radius[lj] + skin
    li, lj = li[near].copy(), lj[near].copy()
    m = len(li)
    x0, y0, th0 = x.copy(), y.copy(), th.copy()
    slack = np.full(m, -1.0, dtype=np.float32)
    moved = np.zeros(n, dtype=np.float32)
    code_in = np.full(m, -1, dtype=np.int16)  # each entry's last separating edge
    h, z = np.ones(n), np.zeros(n)
    verts = np.empty((len(body), 2))
    ci, cj = np.empty(m, np.int32), np.empty(m, np.int32)
    equal, skipped, apart, formed = True, 0, 0, 0
    was_apart = np.zeros(m, dtype=bool)
    for _ in range(steps):
        x += u
        y += v
        th += w
        csr_to_world(offsets, body, x, y, th, verts)
        moved_since(x, y, th, radius, x0, y0, th0, n, MOTION_MARGIN, moved)
        if broken:
            moved[:] = np.hypot(x - x0, y - y0) + MOTION_MARGIN * radius
        k = touching_pairs(li, lj, m, x, y, radius, ci, cj)
        entry = np.flatnonzero(np.hypot(x[li] - x[lj], y[li] - y[lj]) <= radius[li] + radius[lj])
        sep_in = code_in[entry].copy()
        will_skip = slack[entry] > moved[li[entry]] + moved[lj[entry]]
        out = []
        for bound in (False, True):
            geom = np.zeros((k, NCOL))
            cnt = np.zeros(k, dtype=np.int16)
            sep_out = np.zeros(k, dtype=np.int16)
            extra = (li, lj, slack, moved) if bound else (None,) * 4
            pair_geometry(offsets, verts, x, y, z, z, z, h, ci[:k], cj[:k], k, True, geom, cnt,
                          None, None, None, sep_in.copy(), sep_out, radius, False, *extra)
            out.append((geom, cnt, sep_out))
        equal &= np.array_equal(out[0][0], out[1][0]) and np.array_equal(out[0][1], out[1][1])
        skipped += int(will_skip.sum())
        code_in[entry] = out[1][2]
        touching = out[0][1] > 0
        apart += int(np.sum(~touching))
        formed += int(np.sum(touching & was_apart[entry]))
        was_apart[entry] = ~touching
    return equal, skipped / max(apart, 1), formed


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_rows_are_the_same_bits_with_the_motion_bound(seed):
    equal, skipped, formed = _run(seed, 100)
    assert equal
    assert skipped > 0.2  # of the apart candidates (closing at up to 3 m a step)
    assert formed > 5  # and pairs came into contact after being apart


def test_a_bound_that_forgets_the_turn_misses_contacts():
    """The check above can fail: a bound without the r |Δθ| term skips pairs that have
    turned into contact, and the rows differ."""
    assert not any(_run(seed, 100, broken=True, closing=0.0, spin=2e-2)[0]
                   for seed in (1, 2, 3))


def test_moved_since_bounds_every_vertex_of_a_rigid_floe():
    """moved_since (with no margin) >= the largest displacement of any vertex under a
    rigid motion (shapely's Hausdorff distance of the moved polygon is at most it
    too), with equality for a translation; the margin adds margin × radius."""
    rng = np.random.default_rng(7)
    offsets, body, x, y, th, radius = _field(rng, side=4)
    n = len(x)
    x0, y0, th0 = x.copy(), y.copy(), th.copy()
    w0 = np.empty((len(body), 2))
    w1 = np.empty((len(body), 2))
    csr_to_world(offsets, body, x0, y0, th0, w0)
    for turn in (0.0, 1e-3, 0.3, 3.0):
        x1 = x0 + rng.normal(0, 50.0, n)
        y1 = y0 + rng.normal(0, 50.0, n)
        th1 = th0 + turn * rng.uniform(-1, 1, n)
        csr_to_world(offsets, body, x1, y1, th1, w1)
        moved = np.empty(n)
        moved_since(x1, y1, th1, radius, x0, y0, th0, n, 0.0, moved)
        for f in range(n):
            s, e = offsets[f], offsets[f + 1]
            far = np.max(np.hypot(*(w1[s:e] - w0[s:e]).T))
            assert far <= moved[f] * (1 + 1e-12)
            hd = shapely.hausdorff_distance(Polygon(w0[s:e]), Polygon(w1[s:e]))
            assert hd <= moved[f] * (1 + 1e-12)
            if turn == 0.0:
                assert moved[f] == pytest.approx(far, rel=1e-9)
        with_margin = np.empty(n)
        moved_since(x1, y1, th1, radius, x0, y0, th0, n, MOTION_MARGIN, with_margin)
        np.testing.assert_allclose(with_margin - moved, MOTION_MARGIN * radius, rtol=1e-6)


def test_the_simulation_gives_the_same_bits_with_and_without_the_bound():
    """contact.motion_bound is speed only: the ridging field (floes pushed into each
    other by the wind, contacts forming) to 150 s, with and without it."""
    from pdem.experiments import run

    def records(on):
        cfg = C.apply_overrides(C.preset("ridging"), [
            "domain.n_floes=150", "time.t_end=150", f"contact.motion_bound={str(on).lower()}"])
        return run(cfg)

    a, b = records(True), records(False)
    assert len(a) == len(b) and len(a) > 5
    for ra, rb in zip(a, b, strict=True):
        assert ra == rb


def test_the_list_hands_out_its_bound_only_where_shapes_stay():
    """VerletList.contact_pairs gives the bound with track_motion and headings; the
    mechanics turn it off for ridged ice moved into thickness and periodic domains."""
    from pdem import walls
    from pdem.mechanics import ContactMechanics

    rng = np.random.default_rng(3)
    _o, _b, x, y, th, radius = _field(rng, side=3)
    gid = np.arange(len(x), dtype=np.int64)
    owned = np.ones(len(x), dtype=np.int8)
    vl = VerletList(0.05)
    vl.track_motion = True
    vl.contact_pairs(x, y, radius, gid, owned, None, th)
    assert vl.motion is not None and np.all(vl.motion[2][: vl.m] == -1.0)
    vl.contact_pairs(x, y, radius, gid, owned, None)
    assert vl.motion is None
    base = C.preset("ridging")
    for sets, on in (([], True), (["contact.motion_bound=false"], False),
                     (['contact.ridged_ice="thickness"'], False),
                     (['domain.periodic=["x"]', 'domain.walls=[]'], False)):
        cfg = C.apply_overrides(base, sets)
        assert ContactMechanics(cfg, walls.none()).cells.track_motion is on, sets


def test_a_floe_beyond_the_16_bit_edge_codes_is_refused_by_name():
    """The narrow phase keeps edge codes and overlap vertex counts in 16 bits: a floe
    of more than MAX_VERTICES vertices is an error naming it, not a wrapped code."""
    from types import SimpleNamespace

    from pdem import walls
    from pdem.mechanics import MAX_VERTICES, ContactMechanics

    mech = ContactMechanics(C.preset("ridging"), walls.none())
    ok = SimpleNamespace(offsets=np.array([0, 4, 4 + MAX_VERTICES]), gid=np.array([5, 9]))
    mech._check_vertex_counts(ok)
    big = SimpleNamespace(offsets=np.array([0, 4, 5 + MAX_VERTICES]), gid=np.array([5, 9]))
    with pytest.raises(ValueError, match=f"floe gid 9 has {MAX_VERTICES + 1} vertices"):
        mech._check_vertex_counts(big)


def test_pairs_outside_the_list_are_an_error():
    """The kernel walks the list along the pairs: a pair that is not in it (or out of
    its order) raises rather than read past the list."""
    rng = np.random.default_rng(5)
    offsets, body, x, y, th, radius = _field(rng, side=2)
    n = len(x)
    verts = np.empty((len(body), 2))
    csr_to_world(offsets, body, x, y, th, verts)
    z, h = np.zeros(n), np.ones(n)
    li, lj = np.array([0, 1], np.int32), np.array([1, 3], np.int32)
    slack = np.full(2, -1.0, np.float32)
    moved = np.zeros(n, np.float32)
    for pi, pj in (([0, 1], [1, 3]), ([1, 0], [3, 1]), ([0], [2])):
        pi, pj = np.array(pi, np.int32), np.array(pj, np.int32)
        k = len(pi)
        args = (offsets, verts, x, y, z, z, z, h, pi, pj, k, True, np.zeros((k, NCOL)),
                np.zeros(k, np.int16), None, None, None, np.full(k, -1, np.int16),
                np.zeros(k, np.int16), radius, False, li, lj, slack, moved)
        if pi[0] == 0 and pj[0] == 1:
            pair_geometry(*args)  # the list itself
        else:
            with pytest.raises(ValueError, match="not a subsequence"):
                pair_geometry(*args)
