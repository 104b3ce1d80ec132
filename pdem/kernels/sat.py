"""Separating axes of convex polygons: the cheap test that settles a pair apart.

Two disjoint convex polygons are separated by the line of an edge of one of them
(2-D separating axis theorem). ``separating_edge`` finds such an edge (with a margin,
so that the answer holds in floating point), ``edge_still_separates`` re-tests a
remembered one: a pair separated at the last step is usually separated by the same
edge now (temporal coherence), which costs one pass over one polygon's vertices
instead of GJK. Both polygons counter-clockwise, relative to one origin (m).
"""

import numpy as np
from numba import njit


@njit(cache=True)
def beyond_edge(ax, ay, na, bx, by, nb, k, scale):
    """True when every vertex of polygon A lies beyond the line of edge k of the CCW
    polygon B by more than 1e-9 (|edge| + scale) (m): a separating axis, so A and B do
    not overlap. Both polygons relative to one origin (m)."""
    k1 = k + 1 if k + 1 < nb else 0
    ex = bx[k1] - bx[k]
    ey = by[k1] - by[k]
    dmin = 1e300
    for i in range(na):
        d = (ax[i] - bx[k]) * ey - (ay[i] - by[k]) * ex  # |e| times the distance out
        if d <= 0.0:
            return False
        dmin = min(dmin, d)
    e = np.sqrt(ex * ex + ey * ey)
    return dmin > 1e-9 * e * (e + scale)


@njit(cache=True)
def separating_edge(ax, ay, na, bx, by, nb, scale):
    """An edge that separates polygons A and B (both CCW, one origin, m), coded k for
    edge k of B and nb + k for edge k of A, or -1 when none does (they overlap or touch:
    two disjoint convex polygons are separated by an edge of one of them)."""
    for k in range(nb):
        if beyond_edge(ax, ay, na, bx, by, nb, k, scale):
            return k
    for k in range(na):
        if beyond_edge(bx, by, nb, ax, ay, na, k, scale):
            return nb + k
    return -1


@njit(cache=True)
def edge_still_separates(ax, ay, na, bx, by, nb, code, scale):
    """True when edge `code` (of separating_edge) separates A and B now; False for a
    code that names no edge of theirs (a polygon re-cut since, say)."""
    if code < 0 or code >= na + nb:
        return False
    if code < nb:
        return beyond_edge(ax, ay, na, bx, by, nb, code, scale)
    return beyond_edge(bx, by, nb, ax, ay, na, code - nb, scale)
