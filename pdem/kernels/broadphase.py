"""Broad phase: a cell list over bounding circles (paper §2.2, first stage).

Candidate pairs are the pairs (i < j) whose bounding circles overlap or touch,
``(x_i - x_j)^2 + (y_i - y_j)^2 <= (r_i + r_j)^2``, found in O(N) with a
uniform grid of cells at least as wide as the largest bounding diameter, so
every candidate of a floe lies in its own or one of the eight neighbouring
cells. Pairs come out sorted by (i, j).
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
def cell_list_pairs(x, y, r, n, x0, y0, cell, ncx, ncy, head, nxt, out_i, out_j):
    """Fill ``out_i, out_j`` with the candidate pairs of floes ``0..n-1``.

    x, y: circle centres (m); r: bounding radii (m); (x0, y0): grid origin (m);
    cell: cell width (m, >= 2 max r); ncx, ncy: cell counts; head (ncx*ncy,),
    nxt (n,): int64 work arrays. Returns the number of pairs; when it exceeds
    ``len(out_i)`` only the first ``len(out_i)`` are written and the caller
    grows the outputs and calls again.
    """
    cap = out_i.shape[0]
    for c in range(ncx * ncy):
        head[c] = -1
    # Insert in decreasing order so that every cell's list runs in increasing index.
    for i in range(n - 1, -1, -1):
        cx = min(max(int((x[i] - x0) / cell), 0), ncx - 1)
        cy = min(max(int((y[i] - y0) / cell), 0), ncy - 1)
        c = cy * ncx + cx
        nxt[i] = head[c]
        head[c] = i
    count = 0
    for i in range(n):
        cx = min(max(int((x[i] - x0) / cell), 0), ncx - 1)
        cy = min(max(int((y[i] - y0) / cell), 0), ncy - 1)
        start = count
        for gy in range(max(cy - 1, 0), min(cy + 2, ncy)):
            for gx in range(max(cx - 1, 0), min(cx + 2, ncx)):
                j = head[gy * ncx + gx]
                while j >= 0:
                    if j > i:
                        dx = x[i] - x[j]
                        dy = y[i] - y[j]
                        rr = r[i] + r[j]
                        if dx * dx + dy * dy <= rr * rr:
                            if count < cap:
                                out_i[count] = i
                                out_j[count] = j
                            count += 1
                    j = nxt[j]
        # Sort this floe's partners (a handful) so pairs come out in (i, j) order.
        if count <= cap:
            for a in range(start + 1, count):
                v = out_j[a]
                b = a - 1
                while b >= start and out_j[b] > v:
                    out_j[b + 1] = out_j[b]
                    b -= 1
                out_j[b + 1] = v
    return count
