"""Periodic boundaries: wrapped positions, image points and canonical seam pairs.

A periodic axis of length L (m) (``lx`` or ``ly`` > 0; 0 = not periodic) is a
circle: a floe at x is also at x + k L for every integer k. Floes are stored once,
at their wrapped positions in [0, L). Pairs across the seam are found by a broad
phase over *image points* (a floe's centre shifted by s L, s in {-1, 0, 1}, where
that image lies near the region a rank owns) and then computed in one canonical
frame: floe A (the smaller global id) at its own position, floe B shifted by the
whole multiple of L that brings it next to A. The shift is an exact integer times
L, derived from integers only, so every rank that holds the pair computes it from
the same inputs (docs/parallel.md, "Periodic boundaries").
"""

import numpy as np
from numba import njit


@njit(cache=True)
def wrap_positions(n, x, y, lx, ly):
    """Move centroids x, y (m) of floes 0..n-1 into [0, lx) and [0, ly) along each
    periodic axis (length > 0); returns the number of floes moved. A floe is at most
    one period outside (it moved less than its radius in a step): x - L is exact
    there (Sterbenz), x + L is rounded once; a tiny negative x whose x + L rounds to
    L goes to 0."""
    moved = 0
    for i in range(n):
        if lx > 0.0:
            x[i], m = _wrap_one(x[i], lx)
            moved += m
        if ly > 0.0:
            y[i], m = _wrap_one(y[i], ly)
            moved += m
    return moved


@njit(cache=True)
def _wrap_one(v, length):
    """(v moved into [0, length), 1 if it moved else 0), for wrap_positions."""
    if v >= length:
        return v - length, 1
    if v < 0.0:
        v += length
        return (0.0 if v >= length else v), 1
    return v, 0


@njit(cache=True)
def _gap(v, lo, hi):
    """Distance (m) from v to the interval [lo, hi] (0 inside; lo, hi may be infinite)."""
    if v < lo:
        return lo - v
    if v > hi:
        return v - hi
    return 0.0


@njit(cache=True)
def image_points(n, x, y, r, gid, owned, lx, ly, x0, y0, x1, y1, reach, grow_r,
                 px, py, pr, pid, prow, psx, psy):
    """The broad-phase points of floes 0..n-1 (sorted by gid) near the region
    [x0, x1] x [y0, y1] (m; infinite bounds for open sides).

    First every floe's own centre (an owned floe always, any other within reach (m)
    of the region), in floe order, then the images (x + sx lx, y + sy ly),
    (sx, sy) != (0, 0) along the periodic axes, within reach of the region. Each
    point: centre px, py, radius pr (m): r for an own centre (two own centres touch
    as two floes do), r + 2 grow_r for an image (a margin, so that the canonical test
    of canonical_pairs decides), id pid = 9 gid + 3 (sx + 1) + sy + 1 (the Verlet
    list checks ids), floe prow and shift psx, psy. Returns (points, own points);
    with outputs shorter than the count only the count is returned (call again with
    longer ones).
    """
    cap = px.shape[0]
    k = 0
    for i in range(n):
        if owned[i] != 0 or (_gap(x[i], x0, x1) ** 2 + _gap(y[i], y0, y1) ** 2
                             <= reach * reach):
            if k < cap:
                px[k] = x[i]
                py[k] = y[i]
                pr[k] = r[i]
                pid[k] = 9 * gid[i] + 4
                prow[k] = i
                psx[k] = 0
                psy[k] = 0
            k += 1
    nreal = k
    mx = 1 if lx > 0.0 else 0
    my = 1 if ly > 0.0 else 0
    for i in range(n):
        for sy in range(-my, my + 1):
            for sx in range(-mx, mx + 1):
                if sx == 0 and sy == 0:
                    continue
                qx = x[i] + sx * lx if sx != 0 else x[i]
                qy = y[i] + sy * ly if sy != 0 else y[i]
                if _gap(qx, x0, x1) ** 2 + _gap(qy, y0, y1) ** 2 > reach * reach:
                    continue
                if k < cap:
                    px[k] = qx
                    py[k] = qy
                    pr[k] = r[i] + 2.0 * grow_r
                    pid[k] = 9 * gid[i] + 3 * (sx + 1) + sy + 1
                    prow[k] = i
                    psx[k] = sx
                    psy[k] = sy
                k += 1
    return k, nreal


@njit(cache=True)
def canonical_pairs(pp, pq, m, nreal, prow, psx, psy, gid, x, y, r, owned, lx, ly,
                    a1, b1, a2, b2, sx2, sy2):
    """Map the point pairs pp, pq[:m] (sorted by point index) to floe pairs in the
    canonical frame: floe A = the smaller gid, B shifted by (sx, sy) (m, whole periods)
    next to A; kept when one floe is owned and the bounding circles touch there,
    (x_A - (x_B + sx))² + (y_A - (y_B + sy))² <= (r_A + r_B)², the test of a pair of
    plain floes when the shift is zero.

    Pairs of two own points (unshifted, already tested by the broad phase with this
    arithmetic) go to a1, b1 in the order found, which is sorted by (gid A, gid B)
    (points in floe order); all others (images) go to a2, b2, sx2, sy2, unsorted and
    possibly twice (through the image of A and of B). Returns (n1, n2)."""
    n1 = 0
    n2 = 0
    for k in range(m):
        p = pp[k]
        q = pq[k]
        i = prow[p]
        j = prow[q]
        if i == j or (owned[i] == 0 and owned[j] == 0):
            continue
        if p < nreal and q < nreal:  # i < j: floes in gid order
            a1[n1] = i
            b1[n1] = j
            n1 += 1
            continue
        if gid[i] < gid[j]:
            a = i
            b = j
            dx = psx[q] - psx[p]
            dy = psy[q] - psy[p]
        else:
            a = j
            b = i
            dx = psx[p] - psx[q]
            dy = psy[p] - psy[q]
        sx = dx * lx
        sy = dy * ly
        xb = x[b] + sx if dx != 0 else x[b]
        yb = y[b] + sy if dy != 0 else y[b]
        ddx = x[a] - xb
        ddy = y[a] - yb
        rr = r[a] + r[b]
        if ddx * ddx + ddy * ddy > rr * rr:
            continue
        a2[n2] = a
        b2[n2] = b
        sx2[n2] = sx
        sy2[n2] = sy
        n2 += 1
    return n1, n2


@njit(cache=True)
def merge_pairs(gid, a1, b1, n1, a2, b2, sx2, sy2, order2, n2, key_a, key_b, nbond,
                out_a, out_b, out_sx, out_sy):
    """Merge the sorted plain pairs (a1, b1) with the image pairs taken in order2
    (sorted by (gid A, gid B)) into out_*, sorted by (gid A, gid B): each pair once
    (a pair found through several images is the same pair in the same frame), none
    in the sorted bond keys key_a, key_b[:nbond] (bonded pairs feel no contact).
    Returns the number of pairs."""
    i1 = 0
    i2 = 0
    k = 0
    jb = 0
    last_a = -1
    last_b = -1
    while i1 < n1 or i2 < n2:
        first = i2 >= n2
        if not first and i1 < n1:
            ga1 = gid[a1[i1]]
            gb1 = gid[b1[i1]]
            o = order2[i2]
            ga2 = gid[a2[o]]
            gb2 = gid[b2[o]]
            first = ga1 < ga2 or (ga1 == ga2 and gb1 <= gb2)
        if first:
            a = a1[i1]
            b = b1[i1]
            sx = 0.0
            sy = 0.0
            i1 += 1
        else:
            o = order2[i2]
            a = a2[o]
            b = b2[o]
            sx = sx2[o]
            sy = sy2[o]
            i2 += 1
        ga = gid[a]
        gb = gid[b]
        if ga == last_a and gb == last_b:
            continue
        last_a = ga
        last_b = gb
        while jb < nbond and (key_a[jb] < ga or (key_a[jb] == ga and key_b[jb] < gb)):
            jb += 1
        if jb < nbond and key_a[jb] == ga and key_b[jb] == gb:
            continue
        out_a[k] = a
        out_b[k] = b
        out_sx[k] = sx
        out_sy[k] = sy
        k += 1
    return k


@njit(cache=True)
def compact_shifts(overlap_count, npairs, sx, sy, out_x, out_y):
    """The shifts of the pairs with positive overlap, in order (as compact_contacts
    keeps their rows); returns their number."""
    k = 0
    for p in range(npairs):
        if overlap_count[p] == 0:
            continue
        out_x[k] = sx[p]
        out_y[k] = sy[p]
        k += 1
    return k


@njit(cache=True)
def minimum_image(ia, ib, n, x, y, lx, ly, sx, sy):
    """Shift (sx, sy) (m, whole periods) that brings floe ib[k] next to floe ia[k]:
    -lx where x_B - x_A > lx / 2, +lx where it is below -lx / 2, else 0 (and y);
    for bonds, whose floes are far closer than half a period."""
    for k in range(n):
        a = ia[k]
        b = ib[k]
        s = 0.0
        if lx > 0.0:
            d = x[b] - x[a]
            if d > 0.5 * lx:
                s = -lx
            elif d < -0.5 * lx:
                s = lx
        sx[k] = s
        s = 0.0
        if ly > 0.0:
            d = y[b] - y[a]
            if d > 0.5 * ly:
                s = -ly
            elif d < -0.5 * ly:
                s = ly
        sy[k] = s


@njit(cache=True)
def wrap_into(v, n, length):
    """v[:n] (m) moved into [0, length) by whole periods (length > 0): the positions
    of contact points or ridges for output."""
    for k in range(n):
        w = v[k]
        if w >= length or w < 0.0:
            w -= np.floor(w / length) * length
            if w >= length or w < 0.0:
                w = 0.0
        v[k] = w
