"""Refreezing (welding) kernels: the freezing clock of contacts, new bond rows from
contact rows, and the growth of a welded bond's strength (docs/refreezing.md).

A new bond's row has the layout of pdem.kernels.bonds (BOND_COLUMNS): its face is the
chord of the contact's overlap, centred on the contact point, along the tangent of
the contact normal n = S_n/|S_n| (A → B), of length |S_n|/h_c (h_c = min(h_A, h_B),
the thickness the contact geometry used), with face ends and normals in each floe's
build-time body frame, as pdem.bonds.freeze writes them.
"""

import math

from numba import njit

from pdem.kernels import bonds as kb
from pdem.kernels.contact import CPX, CPY, SX, SY

LINEAR = 0
EXPONENTIAL = 1
#: Strength laws by config name (weld.strength_law).
STRENGTH_LAWS = {"linear": LINEAR, "exponential": EXPONENTIAL}


@njit(cache=True)
def tick(clock, n, inc, threshold, due):
    """Advance the freezing clock clock[k] (s) of the n contacts by inc (s); due[:m]
    receives the rows whose clock reached threshold (s), in order. Returns m."""
    m = 0
    for k in range(n):
        clock[k] += inc
        if clock[k] >= threshold:
            due[m] = k
            m += 1
    return m


@njit(cache=True)
def tick_field(clock, n, ia, ib, temp, t_freeze, cooling, dt, threshold, due):
    """tick with a rate per contact from the air temperature temp (K) at the local
    floes' centroids: clock[k] += dt max(0, t_freeze − ½(temp[ia[k]] + temp[ib[k]])) /
    cooling (t_freeze in K, cooling ΔT_ref in K); due[:m] as tick. Returns m."""
    m = 0
    for k in range(n):
        t_air = 0.5 * (temp[ia[k]] + temp[ib[k]])
        clock[k] += dt * max(0.0, t_freeze - t_air) / cooling
        if clock[k] >= threshold:
            due[m] = k
            m += 1
    return m


@njit(cache=True)
def bond_increments(key_a, key_b, n, lookup, size, temp, t_freeze, cooling, dt, inc):
    """inc[p] (s): the freezing time of bond p (keys key_a, key_b) over the step dt at the
    mean air temperature temp (K) of its floes' centroids (lookup: the dense gid ->
    local index map of the view, pdem.bonds); 0 for a bond whose floes are not local."""
    for p in range(n):
        a = lookup[key_a[p]] if 0 <= key_a[p] < size else -1
        b = lookup[key_b[p]] if 0 <= key_b[p] < size else -1
        if a < 0 or b < 0:
            inc[p] = 0.0
            continue
        inc[p] = dt * max(0.0, t_freeze - 0.5 * (temp[a] + temp[b])) / cooling


@njit(cache=True)
def reset_clocks(key_a, key_b, n, clock, da, db, m):
    """clock[k] = 0 for the rows k < n of the sorted keys (key_a, key_b) that are among
    the m sorted keys (da, db) (a merge join)."""
    j = 0
    for k in range(n):
        a = key_a[k]
        b = key_b[k]
        while j < m and (da[j] < a or (da[j] == a and db[j] < b)):
            j += 1
        if j < m and da[j] == a and db[j] == b:
            clock[k] = 0.0


@njit(cache=True)
def weld_rows(geom, rows_idx, m, ia, ib, x, y, theta, shift_x, shift_y, h, seam_x, seam_y,
              strength, out, ends):
    """Bond rows out[:m] (pdem.kernels.bonds layout; ids and vertex ids left 0) of the
    contact rows geom[rows_idx[c]] between local floes ia (A) and ib (B), frozen in
    the present positions (so the new bond carries no load), and the face ends
    ends[c] = (x0, y0, x1, y1) (m, A's frame). seam_x, seam_y (m; None: none): per
    contact row, B's shift into A's frame across a periodic seam. strength: the new
    bond's strength factor on σ̄_n and C. Returns the number of rows with a face
    (a zero |S_n| gives a zero-length row, flagged by length 0)."""
    good = 0
    for c in range(m):
        k = rows_idx[c]
        a = ia[k]
        b = ib[k]
        for j in range(kb.NBCOL):
            out[c, j] = 0.0
        sx = geom[k, SX]
        sy = geom[k, SY]
        s = math.sqrt(sx * sx + sy * sy)
        hc = min(h[a], h[b])
        if s <= 0.0 or hc <= 0.0:
            for j in range(4):
                ends[c, j] = 0.0
            continue
        good += 1
        nx = sx / s
        ny = sy / s
        half = 0.5 * s / hc
        tx = -ny
        ty = nx
        px0 = geom[k, CPX] - half * tx
        py0 = geom[k, CPY] - half * ty
        px1 = geom[k, CPX] + half * tx
        py1 = geom[k, CPY] + half * ty
        ends[c, 0] = px0
        ends[c, 1] = py0
        ends[c, 2] = px1
        ends[c, 3] = py1
        xb = x[b]
        yb = y[b]
        if seam_x is not None:
            xb += seam_x[k]
            yb += seam_y[k]
        for side in range(2):
            f = a if side == 0 else b
            cx = x[a] if side == 0 else xb
            cy = y[a] if side == 0 else yb
            co = math.cos(theta[f])
            si = math.sin(theta[f])
            col = kb.AX0 if side == 0 else kb.BX0
            for e in range(2):
                dx = (px0 if e == 0 else px1) - cx
                dy = (py0 if e == 0 else py1) - cy
                out[c, col + 2 * e] = co * dx + si * dy + shift_x[f]
                out[c, col + 2 * e + 1] = -si * dx + co * dy + shift_y[f]
            ncol = kb.NAX if side == 0 else kb.NBX
            out[c, ncol] = co * nx + si * ny
            out[c, ncol + 1] = -si * nx + co * ny
        out[c, kb.LEVER] = (abs((x[a] - px0) * nx + (y[a] - py0) * ny)
                            + abs((xb - px0) * nx + (yb - py0) * ny))
        out[c, kb.LENGTH] = s / hc
        out[c, kb.THICK] = hc
        out[c, kb.INT0] = 2.0
        out[c, kb.INT1] = 2.0
        out[c, kb.STRENGTH] = strength
    return good


@njit(cache=True)
def grow_strength(st, n, first_id, inc, tau, s0, law, incs=None):
    """The welded bonds (bond id >= first_id) among the n rows st[:n] strengthen by
    inc (s) of freezing (or incs[p] per row, when given): linear, s += (1 − s0) inc /
    tau up to 1; exponential, 1 − s decays by exp(−inc / tau); tau = 0: full strength
    (1) at once."""
    for p in range(n):
        if st[p, kb.BID] < first_id:
            continue
        if incs is not None:
            inc = incs[p]
            if inc <= 0.0:
                continue
        s = st[p, kb.STRENGTH]
        if tau <= 0.0:
            s = 1.0
        elif law == LINEAR:
            s = min(1.0, s + (1.0 - s0) * inc / tau)
        else:
            s = 1.0 - (1.0 - s) * math.exp(-inc / tau)
        st[p, kb.STRENGTH] = s
