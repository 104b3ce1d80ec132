"""Owners and ghost selections of floe centroids on a block grid (pdem.parallel).

The per-step loops of :class:`pdem.parallel.decomposition.Decomposition`'s
``owner`` and ``ghost_mask`` over plain arrays: the same comparisons and the same
floating-point operations, so the same answers, without a numpy temporary per
operation. No MPI here.
"""

from numba import njit


@njit(cache=True)
def owners(x, y, n, x_inner, y_inner, px, out):
    """out[i] = the rank owning centroid (x[i], y[i]) (m), i < n: column ix = the
    number of inner x cuts <= x (numpy.searchsorted, side "right": on a cut the
    upper box, outside the basin the nearest), row iy likewise with column ix's
    inner y cuts y_inner[ix] (one row per column, py - 1 cuts), rank ix + px iy.
    Returns the number of centroids that are not finite (their out is meaningless)."""
    bad = 0
    for i in range(n):
        xi = x[i]
        yi = y[i]
        if not (abs(xi) < 1e308 and abs(yi) < 1e308):
            bad += 1
        ix = 0
        for c in range(x_inner.shape[0]):
            if x_inner[c] <= xi:
                ix += 1
        iy = 0
        for c in range(y_inner.shape[1]):
            if y_inner[ix, c] <= yi:
                iy += 1
        out[i] = ix + px * iy
    return bad


@njit(cache=True)
def _gap(v, lo, hi):
    """Distance (m) of v outside [lo, hi], 0 inside (as max(max(lo - v, v - hi), 0))."""
    return max(max(lo - v, v - hi), 0.0)


@njit(cache=True)
def ghost_rows(x, y, n, owner, ranks, boxes, periods, halo, counts, rows):
    """For each neighbour k (rank ranks[k], region boxes[k] = (x0, y0, x1, y1), m,
    open sides at ±inf): rows[k, :counts[k]] = the floes i < n, in order, not owned
    by it (owner[i] != ranks[k]) whose centroid lies within halo (m) of its region,
    Euclidean, ``<=`` counting; along an axis with a period periods[axis] > 0 (m)
    the nearest of the centroid and its images one period either way."""
    h2 = halo * halo
    for k in range(ranks.shape[0]):
        x0 = boxes[k, 0]
        y0 = boxes[k, 1]
        x1 = boxes[k, 2]
        y1 = boxes[k, 3]
        r = ranks[k]
        m = 0
        for i in range(n):
            dx = _gap(x[i], x0, x1)
            dy = _gap(y[i], y0, y1)
            if periods[0] > 0.0:
                dx = min(dx, _gap(x[i] - periods[0], x0, x1))
                dx = min(dx, _gap(x[i] + periods[0], x0, x1))
            if periods[1] > 0.0:
                dy = min(dy, _gap(y[i] - periods[1], y0, y1))
                dy = min(dy, _gap(y[i] + periods[1], y0, y1))
            if dx * dx + dy * dy <= h2 and owner[i] != r:
                rows[k, m] = i
                m += 1
        counts[k] = m
