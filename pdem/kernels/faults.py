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
def largest_overlap(geom, n, ia, ib, radius, vol_col, sx_col, sy_col):
    """(index, ratio) of the contact whose mean overlap width delta = V / |S_n| (m) is
    largest relative to the smaller bounding radius of its floes (walls: the floe's);
    (-1, 0.0) for no contacts."""
    worst = -1
    best = 0.0
    for p in range(n):
        s = (geom[p, sx_col] ** 2 + geom[p, sy_col] ** 2) ** 0.5
        if s <= 0.0 or geom[p, vol_col] <= 0.0:
            continue
        r = radius[ia[p]]
        if ib[p] >= 0:
            r = min(r, radius[ib[p]])
        q = geom[p, vol_col] / s / r
        if q > best:
            best = q
            worst = p
    return worst, best
