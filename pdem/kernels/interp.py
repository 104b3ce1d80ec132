"""Interpolation of gridded fields onto points: bilinear in space, linear in time.

A field is held as two time slices of a rectangular box of a grid whose 1-D
axes ``ax`` (columns) and ``ay`` (rows) are strictly increasing. Points are
given in the grid's own coordinates (degrees for latitude/longitude grids,
metres for projected ones). The cell of a point is found by binary search on
the *global* axes and the box only shifts the index, so the weights, and
therefore the bits, do not depend on which box a rank loaded.
"""

import math

from numba import njit

#: Return codes of :func:`bilinear_in_time` (>= 0: index of a point with a
#: missing value in its stencil).
OK = -1
OUTSIDE_GRID = -2
OUTSIDE_BOX = -3


@njit(cache=True)
def _cell(axis, value):
    """Index i with axis[i] <= value <= axis[i + 1] (axis increasing, len >= 2), or
    -1 when value lies outside [axis[0], axis[-1]] (or is NaN)."""
    n = axis.shape[0]
    if not (axis[0] <= value <= axis[n - 1]):
        return -1
    lo = 0
    hi = n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if axis[mid] <= value:
            lo = mid
        else:
            hi = mid
    return lo


@njit(cache=True)
def _cell_uniform(axis, value, inv_d):
    """_cell for a (nearly) uniform axis of spacing 1/inv_d: a first guess from the
    spacing, then corrected against the axis values, so the result is exactly
    _cell's (inv_d = 0: binary search)."""
    if inv_d == 0.0:
        return _cell(axis, value)
    n = axis.shape[0]
    if not (axis[0] <= value <= axis[n - 1]):
        return -1
    i = int((value - axis[0]) * inv_d)
    i = min(max(i, 0), n - 2)
    while i > 0 and axis[i] > value:
        i -= 1
    while i < n - 2 and axis[i + 1] <= value:
        i += 1
    return i


@njit(cache=True)
def locate_box(ax, ay, a, b, n):
    """Global index bounds (i0, i1, j0, j1) of the cells that the points (a[k], b[k]),
    k < n, fall in (columns i0..i1 + 1, rows j0..j1 + 1 are needed); i0 = -1 when a
    point lies outside the grid (its index is returned in j0)."""
    i0 = ax.shape[0]
    i1 = -1
    j0 = ay.shape[0]
    j1 = -1
    for k in range(n):
        i = _cell(ax, a[k])
        j = _cell(ay, b[k])
        if i < 0 or j < 0:
            return -1, -1, k, -1
        i0 = min(i0, i)
        i1 = max(i1, i)
        j0 = min(j0, j)
        j1 = max(j1, j)
    return i0, i1, j0, j1


@njit(cache=True)
def _lerp2(f, j, i, fx, fy):
    """Bilinear value in cell (j, i) at fractions (fx, fy), as nested lerps, so that
    a constant field comes out exactly (its differences are exactly zero)."""
    lo = f[j, i] + fx * (f[j, i + 1] - f[j, i])
    hi = f[j + 1, i] + fx * (f[j + 1, i + 1] - f[j + 1, i])
    return lo + fy * (hi - lo)


@njit(cache=True)
def bilinear_in_time(ax, ay, inv_dx, inv_dy, i_box, j_box, u0, v0, u1, v1, w_time, a, b, n,
                     u_out, v_out):
    """Velocity at the points (a[k], b[k]), k < n, from two time slices.

    ax, ay: global axes (inv_dx, inv_dy: their inverse spacing when uniform, else
    0); the slices u0, v0 (earlier) and u1, v1 (later) hold rows
    j_box.. and columns i_box.. of the grid (shape (rows, cols)); w_time in [0, 1]
    the weight of the later slice. Writes u_out[k], v_out[k]; returns OK,
    OUTSIDE_GRID or OUTSIDE_BOX (nothing written from that point on), or the
    index of the first point whose stencil holds a missing value (NaN).
    Exact for fields linear in a, b and t up to rounding.
    """
    rows = u0.shape[0]
    cols = u0.shape[1]
    for k in range(n):
        i = _cell_uniform(ax, a[k], inv_dx)
        j = _cell_uniform(ay, b[k], inv_dy)
        if i < 0 or j < 0:
            return OUTSIDE_GRID
        li = i - i_box
        lj = j - j_box
        if li < 0 or lj < 0 or li + 1 >= cols or lj + 1 >= rows:
            return OUTSIDE_BOX
        fx = (a[k] - ax[i]) / (ax[i + 1] - ax[i])
        fy = (b[k] - ay[j]) / (ay[j + 1] - ay[j])
        ue = _lerp2(u0, lj, li, fx, fy)
        ve = _lerp2(v0, lj, li, fx, fy)
        if w_time > 0.0:
            ue += w_time * (_lerp2(u1, lj, li, fx, fy) - ue)
            ve += w_time * (_lerp2(v1, lj, li, fx, fy) - ve)
        if not (math.isfinite(ue) and math.isfinite(ve)):  # missing, or overflow
            return k
        u_out[k] = ue
        v_out[k] = ve
    return OK
