"""Breakable floes: the floes that a grain's intact bonds make (connected components).

One kernel: union-find over the intact bonds of the whole run, labelling every grain
by the smallest global id of its component, so the labels are the same whichever rank
computes them (docs/lifecycle.md, "Breakable floes").
"""

from numba import njit


@njit(cache=True)
def _root(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]  # path halving
        i = parent[i]
    return i


@njit(cache=True)
def component_labels(n, gid_a, gid_b, intact, out):
    """Label each of the n grains (global ids 0..n-1) with the smallest global id of
    its connected component over the bonds k with intact[k] != 0 joining gid_a[k] and
    gid_b[k]; out (n,) int64 receives the labels. Returns the number of components."""
    for i in range(n):
        out[i] = i
    for k in range(len(gid_a)):
        if intact[k] == 0:
            continue
        ra = _root(out, gid_a[k])
        rb = _root(out, gid_b[k])
        if ra < rb:
            out[rb] = ra  # the smaller id stays the root: the root is the component's minimum
        elif rb < ra:
            out[ra] = rb
    count = 0
    for i in range(n):
        r = _root(out, i)
        out[i] = r
        if r == i:
            count += 1
    return count



@njit(cache=True)
def clip_convex_polygon(ax, ay, na, bx, by, nb, eps, px, py, qx, qy):
    """Polygon A (convex, CCW, na vertices) cut by convex CCW polygon B (Sutherland-
    Hodgman: A kept on the left of every edge of B, a vertex on an edge's line counts
    as inside); consecutive vertices within eps (m) of each other are merged. px, py:
    the result; qx, qy: work; all four of length >= na + nb + 1. Returns the vertex
    count (< 3: no overlap of positive area)."""
    m = na
    for k in range(na):
        px[k] = ax[k]
        py[k] = ay[k]
    for b in range(nb):
        b1 = b + 1 if b + 1 < nb else 0
        ox, oy = bx[b], by[b]
        ex, ey = bx[b1] - ox, by[b1] - oy
        n = 0
        for k in range(m):
            k1 = k + 1 if k + 1 < m else 0
            sp = ex * (py[k] - oy) - ey * (px[k] - ox)
            sq = ex * (py[k1] - oy) - ey * (px[k1] - ox)
            if sp >= 0.0:
                qx[n] = px[k]
                qy[n] = py[k]
                n += 1
            if (sp > 0.0 and sq < 0.0) or (sp < 0.0 and sq > 0.0):
                t = sp / (sp - sq)
                qx[n] = px[k] + t * (px[k1] - px[k])
                qy[n] = py[k] + t * (py[k1] - py[k])
                n += 1
        m = 0
        for k in range(n):  # merge a vertex into the last one kept when within eps
            if m > 0 and abs(qx[k] - px[m - 1]) <= eps and abs(qy[k] - py[m - 1]) <= eps:
                continue
            px[m] = qx[k]
            py[m] = qy[k]
            m += 1
        while m > 1 and abs(px[m - 1] - px[0]) <= eps and abs(py[m - 1] - py[0]) <= eps:
            m -= 1
        if m < 3:
            return 0
    return m
