"""The cell list returns exactly the pairs of a brute-force bounding-circle test."""

import numpy as np
import pytest

from pdem.contact import CellList, VerletList


def brute_force(x, y, r):
    dx = x[:, None] - x[None, :]
    dy = y[:, None] - y[None, :]
    rr = r[:, None] + r[None, :]
    hit = dx * dx + dy * dy <= rr * rr
    i, j = np.nonzero(np.triu(hit, 1))
    return i, j  # row-major: sorted by (i, j)


@pytest.mark.parametrize("n", [2, 3, 50, 1000, 5000])
@pytest.mark.parametrize("layout", ["packed", "clustered", "spread_radii"])
def test_cell_list_equals_brute_force(n, layout):
    rng = np.random.default_rng(n)
    side = np.sqrt(n) * 10.0
    if layout == "packed":
        x, y = rng.uniform(0, side, (2, n))
        r = rng.uniform(4.0, 7.0, n)
    elif layout == "clustered":
        # Half the floes in a small cluster, a few far away: a ragged grid.
        x, y = rng.normal(0, side / 20, (2, n))
        x[: n // 10] += 50 * side
        r = rng.uniform(1.0, 3.0, n)
    else:
        x, y = rng.uniform(0, side, (2, n))
        r = np.exp(rng.uniform(np.log(0.1), np.log(30.0), n))
    cl = CellList(capacity=4)  # tiny capacity: exercises the growth path
    pi, pj = cl.pairs(x, y, r)
    bi, bj = brute_force(x, y, r)
    np.testing.assert_array_equal(pi, bi)
    np.testing.assert_array_equal(pj, bj)
    # Reuse with fewer floes and a different layout gives the same answer.
    m = n // 2
    pi, pj = cl.pairs(y[:m] * 0.5, x[:m], r[:m])
    bi, bj = brute_force(y[:m] * 0.5, x[:m], r[:m])
    np.testing.assert_array_equal(pi, bi)
    np.testing.assert_array_equal(pj, bj)


def test_touching_circles_are_candidates():
    x = np.array([0.0, 2.0, 4.5])
    y = np.zeros(3)
    r = np.ones(3)
    pi, pj = CellList().pairs(x, y, r)
    assert list(zip(pi.tolist(), pj.tolist(), strict=True)) == [(0, 1)]


@pytest.mark.parametrize("skin_fraction", [0.0, 0.02, 0.3])
def test_verlet_list_gives_the_fresh_pairs_every_step(skin_fraction):
    """Floes random-walking, the floe set reordered and shrunk now and then: every
    step the Verlet list's pairs are the brute-force pairs, in order, while it is
    rebuilt only when a floe has moved half the skin or the floe set changed."""
    rng = np.random.default_rng(7)
    n = 400
    x, y = rng.uniform(0, 200.0, (2, n))
    r = rng.uniform(4.0, 7.0, n)
    gid = np.arange(n)
    vl = VerletList(skin_fraction)
    for step in range(300):
        x += rng.normal(0.0, 0.05, len(x))
        y += rng.normal(0.0, 0.05, len(x))
        if step in (100, 200):  # a migration: another floe set and order
            keep = rng.permutation(len(x))[: len(x) - 20]
            x, y, r, gid = x[keep], y[keep], r[keep], gid[keep]
        pi, pj = vl.pairs(x, y, r, gid)
        bi, bj = brute_force(x, y, r)
        np.testing.assert_array_equal(pi, bi)
        np.testing.assert_array_equal(pj, bj)
        pi[:] = -1  # the caller may overwrite the pairs it was given
    if skin_fraction == 0.0:
        assert vl.builds == 0
    elif skin_fraction == 0.3:  # skin 2.1 m: the fastest of 400 walkers needs ~40 steps
        assert 3 <= vl.builds <= 30  # to move 1.05 m (10 builds here)
    else:  # skin 0.14 m, about one step's move: rebuilt (nearly) every step
        assert vl.builds > 100


def test_verlet_list_rejects_a_negative_skin():
    with pytest.raises(ValueError, match="skin_fraction must be >= 0"):
        VerletList(-0.1)


def brute_force_contact_pairs(x, y, r, gid, owned, bonded):
    """The contact step's candidates by definition: touching pairs, oriented so that
    gid A < gid B, sorted by (gid A, gid B), with an owned floe, not bonded."""
    i, j = brute_force(x, y, r)
    swap = gid[i] > gid[j]
    a, b = np.where(swap, j, i), np.where(swap, i, j)
    keep = (owned[a] != 0) | (owned[b] != 0)
    keys = set(zip(bonded[0][: bonded[2]].tolist(), bonded[1][: bonded[2]].tolist(),
                   strict=True))
    keep &= np.array([(ga, gb) not in keys for ga, gb in zip(gid[a], gid[b], strict=True)],
                     dtype=bool)
    a, b = a[keep], b[keep]
    order = np.lexsort((gid[b], gid[a]))
    return a[order], b[order]


@pytest.mark.parametrize("skin_fraction", [0.0, 0.3])
def test_contact_pairs_are_the_filtered_touching_pairs_every_step(skin_fraction):
    """VerletList.contact_pairs (the list oriented, sorted and filtered when built)
    gives every step the touching pairs with an owned floe and no bond, in gid order,
    as the definition does, while bonds fail, the owned mask changes and the floe set
    is reordered; the list is built again only when those change or floes moved."""
    rng = np.random.default_rng(11)
    n = 300
    x, y = rng.uniform(0, 150.0, (2, n))
    r = rng.uniform(4.0, 7.0, n)
    gid = rng.permutation(n) * 3 + 5  # ids not in index order: orientation and sort act
    order = np.argsort(gid)
    x, y, r, gid = x[order], y[order], r[order], gid[order]
    owned = (x < 100.0).astype(np.int8)
    i, j = brute_force(x, y, r)
    ka, kb = np.minimum(gid[i], gid[j]), np.maximum(gid[i], gid[j])
    o = np.lexsort((kb, ka))
    ka, kb = ka[o], kb[o]
    bonded = (ka.copy(), kb.copy(), len(ka) // 2)  # half the touching pairs bonded
    vl = VerletList(skin_fraction)
    builds = []
    for step in range(200):
        x += rng.normal(0.0, 0.05, len(x))
        y += rng.normal(0.0, 0.05, len(x))
        if step % 25 == 10:  # a bond fails: the pair comes back
            m = bonded[2]
            bonded = (np.delete(bonded[0][:m], m // 3), np.delete(bonded[1][:m], m // 3),
                      m - 1)
        if step == 120:  # floes migrate: another owned mask
            owned = (x > 40.0).astype(np.int8)
        got = vl.contact_pairs(x, y, r, gid, owned, bonded)
        if got is None:
            from pdem.contact import filter_pairs

            pi, pj = vl.pairs(x, y, r, gid)
            m = filter_pairs(pi, pj, len(pi), gid, owned, *bonded)
            got = (pi[:m], pj[:m])
        want = brute_force_contact_pairs(x, y, r, gid, owned, bonded)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])
        assert len(want[0]) > 0
        builds.append(vl.builds)
    if skin_fraction:
        assert builds[-1] < 100  # not rebuilt every step
        # a failed bond or a new owned mask builds the list again
        assert builds[10] > builds[9] and builds[120] > builds[119]
