"""Checks of a step's outcome for numerical faults (one pass over the floes)."""

from numba import njit


@njit(cache=True)
def largest_move(n, dt, u, v, omega, radius):
    """(index, ratio) of the floe that moves farthest in a step of dt (s) relative to its
    bounding radius: ratio = dt (|(u, v)| + |omega| r) / r (a rigid point's largest
    displacement over r); (-1, 0.0) for no floes."""
    worst = -1
    best = 0.0
    for i in range(n):
        r = radius[i]
        if r <= 0.0:
            continue
        q = dt * ((u[i] * u[i] + v[i] * v[i]) ** 0.5 + abs(omega[i]) * r) / r
        if q > best:
            best = q
            worst = i
    return worst, best


@njit(cache=True)
def largest_overlap(geom, n, ia, ib, h, area, vol_col):
    """(index, ratio) of the contact whose overlap area a_c = V / min(h_A, h_B) (eq 11)
    is largest relative to the smaller floe's area; (-1, 0.0) for none. ib[p] < 0 is a
    wall (a_c = V / h_A over floe A's area)."""
    worst = -1
    best = 0.0
    for p in range(n):
        a = ia[p]
        b = ib[p]
        if geom[p, vol_col] <= 0.0:
            continue
        if b < 0:
            q = geom[p, vol_col] / h[a] / area[a]
        else:
            q = geom[p, vol_col] / min(h[a], h[b]) / min(area[a], area[b])
        if q > best:
            best = q
            worst = p
    return worst, best
