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
    return edge_clearance(ax, ay, na, bx, by, nb, k, scale) >= 0.0


@njit(cache=True)
def edge_clearance(ax, ay, na, bx, by, nb, k, scale):
    """How far (m) polygon A lies beyond the line of edge k of the CCW polygon B (the
    smallest distance out of A's vertices) when beyond_edge holds, else -1: the
    same test, with the margin it left, for a motion bound (pdem.kernels.contact)."""
    k1 = k + 1 if k + 1 < nb else 0
    ex = bx[k1] - bx[k]
    ey = by[k1] - by[k]
    dmin = 1e300
    for i in range(na):
        d = (ax[i] - bx[k]) * ey - (ay[i] - by[k]) * ex  # |e| times the distance out
        if d <= 0.0:
            return -1.0
        dmin = min(dmin, d)
    e = np.sqrt(ex * ex + ey * ey)
    return dmin / e if dmin > 1e-9 * e * (e + scale) else -1.0


@njit(cache=True)
def code_clearance(ax, ay, na, bx, by, nb, code, scale):
    """edge_clearance of the edge `code` (of separating_edge): its clearance (m) when
    it separates A and B now, else -1 (also for a code that names no edge of theirs)."""
    if code < 0 or code >= na + nb:
        return -1.0
    if code < nb:
        return edge_clearance(ax, ay, na, bx, by, nb, code, scale)
    return edge_clearance(bx, by, nb, ax, ay, na, code - nb, scale)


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
    return code_clearance(ax, ay, na, bx, by, nb, code, scale) >= 0.0
