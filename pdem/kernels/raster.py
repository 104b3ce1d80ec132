"""Rasterising convex polygons onto grid cells, exact per-cell sums, strain rates.

``clip_cells`` clips every polygon against each candidate cell (a convex
quadrilateral, counter-clockwise) with Sutherland–Hodgman (pdem.kernels.clip) and
returns one *piece* per (polygon, cell) overlap of positive area: the cell, the
polygon, the piece's area (m^2) and centroid (m), and the whole period by which the
polygon was moved to meet the cell on a periodic axis.

``keyed_partials`` / ``keyed_sums`` add float terms by integer key exactly: the
terms of a key are grown into a Shewchuk expansion (pdem.kernels.exactsum.grow) and
rounded once, correctly (the last step of math.fsum), so a key's sum is the same bits
whatever the order or the split of its terms over ranks. The partials of one rank
are themselves terms whose exact sum is that rank's exact sum, so a rank sends its
partials and the receiver sums them again.

``strain_rates`` takes the gridded velocity at each cell's ice centroid and applies
Green's theorem around the quadrilateral of the four neighbours' centroids.
"""

import math

import numpy as np
from numba import njit

from pdem.kernels.clip import clip_convex
from pdem.kernels.exactsum import MAX_PARTIALS, grow


@njit(cache=True)
def area_centroid(px, py, m):
    """Signed area (m^2) and centroid (m) of polygon (px, py)[:m] (shoelace about the
    first vertex)."""
    ox = px[0]
    oy = py[0]
    a2 = 0.0
    cx6 = 0.0
    cy6 = 0.0
    for k in range(m):
        k1 = k + 1 if k + 1 < m else 0
        x0 = px[k] - ox
        y0 = py[k] - oy
        x1 = px[k1] - ox
        y1 = py[k1] - oy
        cr = x0 * y1 - x1 * y0
        a2 += cr
        cx6 += (x0 + x1) * cr
        cy6 += (y0 + y1) * cr
    if a2 == 0.0:
        return 0.0, ox, oy
    return 0.5 * a2, ox + cx6 / (3.0 * a2), oy + cy6 / (3.0 * a2)


@njit(cache=True)
def clip_cells(offsets, verts, i0, i1, j0, j1, qx, qy, nx, ny, lx, ly,
               cell_out, poly_out, area_out, cx_out, cy_out, sx_out, sy_out):
    """Pieces of the convex CCW polygons (CSR offsets, verts (V, 2), m) in the cells
    (j, i), i0[p] <= i <= i1[p], j0[p] <= j <= j1[p], of a grid of ny x nx cells whose
    CCW corners are qx, qy[j * nx + i, 0:4] (m).

    lx, ly > 0: the axis is periodic with that period (m): an index i outside [0, n)
    is the cell i mod n moved by (i // n) * lx to meet the polygon (sx_out, sy_out:
    that move, m; the piece lies at (cx - sx, cy - sy) in the cell's own frame). Out
    arrays: at least the sum of the candidate counts. Returns the number of pieces;
    the piece centroid (cx_out, cy_out) is in the polygon's frame.
    """
    npoly = offsets.shape[0] - 1
    nvmax = 4
    for p in range(npoly):
        nvmax = max(nvmax, offsets[p + 1] - offsets[p])
    nb = nvmax + 5
    px = np.empty(nb)
    py = np.empty(nb)
    pt = np.empty(nb, dtype=np.int64)
    wx = np.empty(nb)
    wy = np.empty(nb)
    wt = np.empty(nb, dtype=np.int64)
    ax = np.empty(nvmax)
    ay = np.empty(nvmax)
    bx = np.empty(4)
    by = np.empty(4)
    n = 0
    for p in range(npoly):
        s = offsets[p]
        na = offsets[p + 1] - s
        if na < 3:
            continue
        for j in range(j0[p], j1[p] + 1):
            jj = j
            shy = 0.0
            if ly > 0.0:
                jj = j % ny
                shy = ((j - jj) // ny) * ly
            elif j < 0 or j >= ny:
                continue
            for i in range(i0[p], i1[p] + 1):
                ii = i
                shx = 0.0
                if lx > 0.0:
                    ii = i % nx
                    shx = ((i - ii) // nx) * lx
                elif i < 0 or i >= nx:
                    continue
                c = jj * nx + ii
                for k in range(4):  # the cell moved to the polygon
                    bx[k] = qx[c, k] + shx
                    by[k] = qy[c, k] + shy
                for k in range(na):
                    ax[k] = verts[s + k, 0]
                    ay[k] = verts[s + k, 1]
                m = clip_convex(ax, ay, na, bx, by, 4, px, py, pt, wx, wy, wt)
                if m == 0:
                    continue
                a, cx, cy = area_centroid(px, py, m)
                if not a > 0.0:
                    continue
                cell_out[n] = c
                poly_out[n] = p
                area_out[n] = a
                cx_out[n] = cx
                cy_out[n] = cy
                sx_out[n] = shx
                sy_out[n] = shy
                n += 1
    return n


@njit(cache=True)
def round_partials(p, q, cnt):
    """The correctly rounded sum of the non-overlapping partials p[q, :cnt] (ascending
    in magnitude), as math.fsum rounds its partials (round-half-even, exact)."""
    n = cnt
    if n == 0:
        return 0.0
    n -= 1
    hi = p[q, n]
    lo = 0.0
    while n > 0:
        x = hi
        n -= 1
        y = p[q, n]
        hi = x + y
        yr = hi - x
        lo = y - yr
        if lo != 0.0:
            break
    if n > 0 and ((lo < 0.0 and p[q, n - 1] < 0.0) or (lo > 0.0 and p[q, n - 1] > 0.0)):
        y = lo * 2.0
        x = hi + y
        yr = x - hi
        if y == yr:
            hi = x
    return hi


@njit(cache=True)
def keyed_sums(keys, vals, order, out):
    """out[k] = the correctly rounded exact sum of vals[t] over the terms t with
    keys[t] == k (order: the terms sorted by key, e.g. np.argsort(keys)); keys
    without terms keep out's value."""
    buf = np.zeros((1, MAX_PARTIALS))
    cnt = np.zeros(1, dtype=np.int64)
    n = order.shape[0]
    t = 0
    while t < n:
        k = keys[order[t]]
        cnt[0] = 0
        while t < n and keys[order[t]] == k:
            grow(buf, cnt, 0, vals[order[t]])
            t += 1
        finite = True
        total = 0.0
        for r in range(cnt[0]):
            total += buf[0, r]
            finite = finite and np.isfinite(buf[0, r])
        out[k] = round_partials(buf, 0, cnt[0]) if finite else total


@njit(cache=True)
def keyed_partials(keys, vals, order, keys_out, vals_out):
    """The expansion of each key's terms (order: sorted by key) as new terms
    (keys_out, vals_out; at least len(order) long), whose exact sum per key is that of
    the input terms: fewer terms to send to another rank. Returns their number."""
    buf = np.zeros((1, MAX_PARTIALS))
    cnt = np.zeros(1, dtype=np.int64)
    n = order.shape[0]
    t = 0
    m = 0
    while t < n:
        k = keys[order[t]]
        cnt[0] = 0
        while t < n and keys[order[t]] == k:
            grow(buf, cnt, 0, vals[order[t]])
            t += 1
        for r in range(cnt[0]):
            if buf[0, r] != 0.0 or cnt[0] == 1:
                keys_out[m] = k
                vals_out[m] = buf[0, r]
                m += 1
    return m


@njit(cache=True)
def strain_rates(px, py, u, v, ok, gx, gy, ny, nx, per_x, per_y, lx, ly, min_ratio,
                 div, shear, vort):
    """Divergence, shear and vorticity (s^-1) at each cell (j, i) from the four
    neighbours E (j, i+1), N (j+1, i), W (j, i-1), S (j-1, i): positions (px, py) (m,
    each cell's ice centroid) and velocities (u, v) (m/s) at those points, ok != 0
    where a cell has them. With the trapezoid rule around the quadrilateral E N W S,
    ∂u/∂x = ∮ u dy / A, ∂u/∂y = -∮ u dx / A (likewise v), A its signed area: exact
    for a linear velocity field. div = ux + vy, vort = vx - uy, shear =
    sqrt((ux - vy)^2 + (uy + vx)^2). NaN where a neighbour is missing or the
    quadrilateral's area is below min_ratio times that of the quadrilateral of the
    neighbours' cell centres (gx, gy) (m; same orientation). per_x/per_y: the axis wraps, and a
    neighbour across the seam is moved by lx/ly (m)."""
    dj = (0, 1, 0, -1)
    di = (1, 0, -1, 0)
    qx = np.empty(4)
    qy = np.empty(4)
    qu = np.empty(4)
    qv = np.empty(4)
    gqx = np.empty(4)
    gqy = np.empty(4)
    for j in range(ny):
        for i in range(nx):
            div[j, i] = np.nan
            shear[j, i] = np.nan
            vort[j, i] = np.nan
            if ok[j, i] == 0:
                continue
            good = True
            for k in range(4):
                jj = j + dj[k]
                ii = i + di[k]
                sx = 0.0
                sy = 0.0
                if per_x:
                    if ii < 0:
                        ii += nx
                        sx = -lx
                    elif ii >= nx:
                        ii -= nx
                        sx = lx
                if per_y:
                    if jj < 0:
                        jj += ny
                        sy = -ly
                    elif jj >= ny:
                        jj -= ny
                        sy = ly
                if ii < 0 or ii >= nx or jj < 0 or jj >= ny or ok[jj, ii] == 0:
                    good = False
                    break
                qx[k] = px[jj, ii] + sx
                qy[k] = py[jj, ii] + sy
                gqx[k] = gx[jj, ii] + sx
                gqy[k] = gy[jj, ii] + sy
                qu[k] = u[jj, ii]
                qv[k] = v[jj, ii]
            if not good:
                continue
            a2 = 0.0
            iudy = 0.0
            iudx = 0.0
            ivdy = 0.0
            ivdx = 0.0
            ox = qx[0]
            oy = qy[0]
            for k in range(4):
                k1 = (k + 1) % 4
                x0 = qx[k] - ox
                y0 = qy[k] - oy
                x1 = qx[k1] - ox
                y1 = qy[k1] - oy
                a2 += x0 * y1 - x1 * y0
                du = 0.5 * (qu[k] + qu[k1])
                dv = 0.5 * (qv[k] + qv[k1])
                iudy += du * (y1 - y0)
                iudx += du * (x1 - x0)
                ivdy += dv * (y1 - y0)
                ivdx += dv * (x1 - x0)
            a = 0.5 * a2
            ref = 0.0
            for k in range(4):
                k1 = (k + 1) % 4
                ref += ((gqx[k] - gqx[0]) * (gqy[k1] - gqy[0])
                        - (gqx[k1] - gqx[0]) * (gqy[k] - gqy[0]))
            if not (a / (0.5 * ref) >= min_ratio):
                continue
            ux = iudy / a
            uy = -iudx / a
            vx = ivdy / a
            vy = -ivdx / a
            div[j, i] = ux + vy
            vort[j, i] = vx - uy
            shear[j, i] = math.sqrt((ux - vy) * (ux - vy) + (uy + vx) * (uy + vx))
