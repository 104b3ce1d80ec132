"""Exact sums that do not depend on how the terms are split over ranks.

A float sum's last bit depends on the order of its terms, so a sum over owned
floes or contacts, reduced over ranks, would change with the decomposition.
Here each rank keeps its terms as an expansion: a short list of non-overlapping
float64 partials whose exact (real-number) sum equals the exact sum of the
terms (Shewchuk 1997, "Adaptive precision floating-point arithmetic", the
grow-expansion step; the same algorithm as Python's math.fsum). The partials of
all ranks are gathered and rounded once with math.fsum (pdem.diagnostics), so the
result is the correctly rounded exact sum: the same bits for any split and any
order of the terms.

Partials live in rows of a (quantities, MAX_PARTIALS) array with a count per row.
"""

import numpy as np
from numba import njit

#: Partials kept per quantity. Non-overlapping float64 partials span at most
#: ~2100 binary orders in 53-bit pieces, so 40 always suffice; sums of physical
#: terms of one sign and similar size need 1-3.
MAX_PARTIALS = 48


@njit(cache=True)
def grow(p, cnt, q, x):
    """Add the term x to the expansion in row q of p (cnt[q] partials, ascending in
    magnitude): two-sum against each partial, keeping the non-zero round-off parts."""
    if x != x or x - x != 0.0:  # NaN or ±inf: the sum is not finite; keep it visible
        p[q, 0] = p[q, 0] + x
        return
    i = 0
    for j in range(cnt[q]):
        y = p[q, j]
        if abs(x) < abs(y):
            x, y = y, x
        hi = x + y
        lo = y - (hi - x)
        if lo != 0.0:
            p[q, i] = lo
            i += 1
        x = hi
    p[q, i] = x
    cnt[q] = i + 1


@njit(cache=True)
def weighted_squares(n, w, a, b, owned, p, cnt, q):
    """Row q += Σ_i ½ w_i (a_i² + b_i²) over the i < n with owned[i] != 0 (owned of
    length 0: every i): translational kinetic energy (J) from mass and velocity."""
    for i in range(n):
        if len(owned) and owned[i] == 0:
            continue
        grow(p, cnt, q, 0.5 * w[i] * (a[i] * a[i] + b[i] * b[i]))


@njit(cache=True)
def weighted_square(n, w, a, owned, p, cnt, q):
    """Row q += Σ_i ½ w_i a_i² over the owned i < n: rotational kinetic energy (J)
    from the moment of inertia and the spin."""
    for i in range(n):
        if len(owned) and owned[i] == 0:
            continue
        grow(p, cnt, q, 0.5 * w[i] * a[i] * a[i])


@njit(cache=True)
def column_sums(rows, n, cols, ia, owned, p, cnt, q0):
    """Rows q0, q0+1, ... += Σ_k rows[k, cols[c]] over the k < n whose floe A
    (ia[k]) is owned (owned of length 0: every k)."""
    for k in range(n):
        if len(owned) and owned[ia[k]] == 0:
            continue
        for c in range(len(cols)):
            grow(p, cnt, q0 + c, rows[k, cols[c]])


def new_partials(n_quantities: int) -> tuple[np.ndarray, np.ndarray]:
    """An empty set of expansions: partials (n_quantities, MAX_PARTIALS), counts."""
    return (np.zeros((n_quantities, MAX_PARTIALS)), np.zeros(n_quantities, dtype=np.int64))
