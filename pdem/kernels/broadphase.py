"""Broad phase: a cell list over bounding circles (paper §2.2, first stage).

Candidate pairs are the pairs (i < j) whose bounding circles overlap or touch,
``(x_i - x_j)^2 + (y_i - y_j)^2 <= (r_i + r_j)^2``, found in O(N) with a
uniform grid: floes are counting-sorted by cell (contiguous in memory), and
floe i scans the cells that hold any point within r_i + r_max of its centre.
Pairs come out sorted by (i, j).
"""

from numba import njit


@njit(cache=True)
def grid_extent(x, y, r, n):
    """Bounding box of the circle centres and the largest radius (m)."""
    xmin = x[0]
    xmax = x[0]
    ymin = y[0]
    ymax = y[0]
    rmax = r[0]
    for i in range(1, n):
        xmin = min(xmin, x[i])
        xmax = max(xmax, x[i])
        ymin = min(ymin, y[i])
        ymax = max(ymax, y[i])
        rmax = max(rmax, r[i])
    return xmin, ymin, xmax, ymax, rmax


@njit(cache=True)
def cell_list_pairs(x, y, r, n, rmax, x0, y0, cell, ncx, ncy, start, cell_of, sx, sy, sr, sidx,
                    out_i, out_j):
    """Fill ``out_i, out_j`` with the candidate pairs of floes ``0..n-1``.

    x, y: circle centres (m); r: bounding radii (m), rmax their maximum;
    (x0, y0): grid origin (m); cell: cell width (m, any size: floe i scans the
    cells within r_i + rmax of its centre); ncx, ncy: cell counts. Work arrays:
    start (ncx*ncy + 1,), cell_of (n,), sidx (n,) int64 and sx, sy, sr (n,)
    float64: the floes counting-sorted by cell, so that a cell's floes are
    contiguous in memory. Returns the number of pairs; when it exceeds
    ``len(out_i)`` only the first ``len(out_i)`` are written and the caller
    grows the outputs and calls again.
    """
    cap = out_i.shape[0]
    ncell = ncx * ncy
    for c in range(ncell + 1):
        start[c] = 0
    for i in range(n):
        cx = min(max(int((x[i] - x0) / cell), 0), ncx - 1)
        cy = min(max(int((y[i] - y0) / cell), 0), ncy - 1)
        c = cy * ncx + cx
        cell_of[i] = c
        start[c + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    # Counting sort by cell; within a cell floes stay in increasing index.
    for i in range(n):
        c = cell_of[i]
        k = start[c]
        start[c] = k + 1
        sx[k] = x[i]
        sy[k] = y[i]
        sr[k] = r[i]
        sidx[k] = i
    for c in range(ncell, 0, -1):
        start[c] = start[c - 1]
    start[0] = 0
    count = 0
    for i in range(n):
        xi = x[i]
        yi = y[i]
        ri = r[i]
        reach = ri + rmax
        gx0 = min(max(int((xi - reach - x0) / cell), 0), ncx - 1)
        gx1 = min(max(int((xi + reach - x0) / cell), 0), ncx - 1)
        gy0 = min(max(int((yi - reach - y0) / cell), 0), ncy - 1)
        gy1 = min(max(int((yi + reach - y0) / cell), 0), ncy - 1)
        first = count
        for gy in range(gy0, gy1 + 1):
            row = gy * ncx
            for k in range(start[row + gx0], start[row + gx1 + 1]):
                j = sidx[k]
                if j > i:
                    dx = xi - sx[k]
                    dy = yi - sy[k]
                    rr = ri + sr[k]
                    if dx * dx + dy * dy <= rr * rr:
                        if count < cap:
                            out_i[count] = i
                            out_j[count] = j
                        count += 1
        # Sort this floe's partners (a handful) so pairs come out in (i, j) order.
        if count <= cap:
            for a in range(first + 1, count):
                v = out_j[a]
                b = a - 1
                while b >= first and out_j[b] > v:
                    out_j[b + 1] = out_j[b]
                    b -= 1
                out_j[b + 1] = v
    return count


@njit(cache=True)
def list_still_valid(x, y, gid, x0, y0, gid0, n, limit, owned=None, owned0=None):
    """True while floes 0..n-1 are the floes of the build (gid == gid0; and with
    owned, owned0 given, owned by the rank as then) and none is more than `limit` (m)
    from its position (x0, y0) then."""
    lim2 = limit * limit
    for i in range(n):
        if gid[i] != gid0[i]:
            return False
        if owned is not None and owned[i] != owned0[i]:
            return False
        dx = x[i] - x0[i]
        dy = y[i] - y0[i]
        if dx * dx + dy * dy > lim2:
            return False
    return True


@njit(cache=True)
def touching_pairs(li, lj, m, x, y, r, out_i, out_j):
    """Copy to out_i, out_j the pairs of li, lj[:m] whose bounding circles overlap or
    touch now, with the arithmetic of cell_list_pairs (so the same pairs, in the
    same order); returns their number. Every pair is written to slot count, which
    moves on only for a touching pair (no branch on the test; slots past the count may
    be written)."""
    count = 0
    room = min(out_i.shape[0], out_j.shape[0])
    for p in range(m):
        i = li[p]
        j = lj[p]
        dx = x[i] - x[j]
        dy = y[i] - y[j]
        rr = r[i] + r[j]
        if count < room:
            out_i[count] = i
            out_j[count] = j
        count += dx * dx + dy * dy <= rr * rr
    return count


@njit(cache=True)
def moved_since(x, y, theta, r, x0, y0, theta0, n, margin, moved):
    """moved[i] = |(x, y) − (x0, y0)| + r |θ − θ0| + margin r (m) for i < n: how far any
    point of rigid floe i (within its bounding radius r of the centroid) can be from
    where it was when the centroid was at (x0, y0) and the heading θ0 (a turn by Δθ
    moves a point at distance ρ by 2ρ |sin(Δθ/2)| <= ρ |Δθ|), plus a margin (a
    fraction of r) for the tests that use it (pdem.kernels.contact.MOTION_MARGIN)."""
    for i in range(n):
        dx = x[i] - x0[i]
        dy = y[i] - y0[i]
        moved[i] = (dx * dx + dy * dy) ** 0.5 + r[i] * (abs(theta[i] - theta0[i]) + margin)


@njit(cache=True)
def same_filters(owned, owned0, n, key_a, key_b, nkey, key_a0, key_b0, nkey0):
    """True when owned[:n] equals owned0[:n] and the keys key_a, key_b[:nkey] equal
    key_a0, key_b0[:nkey0]: the filters a candidate list was made with still hold."""
    if nkey != nkey0 or owned0.shape[0] < n:
        return False
    for i in range(n):
        if owned[i] != owned0[i]:
            return False
    for k in range(nkey):
        if key_a[k] != key_a0[k] or key_b[k] != key_b0[k]:
            return False
    return True
