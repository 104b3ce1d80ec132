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
