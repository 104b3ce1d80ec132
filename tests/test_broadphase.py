"""The cell list returns exactly the pairs of a brute-force bounding-circle test."""

import numpy as np
import pytest

from pdem.contact import CellList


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
