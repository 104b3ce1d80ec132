"""Kernels of the ocean floe-field generator (pdem.seeding): power diagrams,
a raster of the ocean and the free distance to its coast, and the random
sequential placement of discs, largest first.

Lengths in metres, areas in m^2, power-diagram weights in m^2. The sites of a
power diagram are held in a kd-tree (build_kdtree) whose nodes know their
largest weight, for a branch-and-bound search of the sites that cut a cell.
"""

import math

import numpy as np
from numba import njit

#: Most vertices a power cell may have while it is clipped.
MAX_CELL_VERTS = 512

#: Return codes of :func:`power_cells`.
OK = 0
TOO_MANY_VERTS = -1
OUT_OF_SPACE = -2


@njit(cache=True)
def _clip(xs, ys, lab, n, ax, ay, b, j, oxs, oys, olab):
    """Clip the convex polygon (xs, ys)[:n] (CCW; lab[k]: label of edge k -> k+1)
    in place to the half-plane ax x + ay y <= b; the new edge on its line gets
    label j (oxs, oys, olab: work buffers). Returns the new vertex count (< 3:
    empty), or -1 when it would exceed the buffers."""
    cap = oxs.shape[0]
    m = 0
    for k in range(n):
        k1 = k + 1 if k + 1 < n else 0
        sc = ax * xs[k] + ay * ys[k] - b
        sn = ax * xs[k1] + ay * ys[k1] - b
        if sc <= 0.0:
            if m >= cap:
                return -1
            oxs[m] = xs[k]
            oys[m] = ys[k]
            olab[m] = lab[k]
            m += 1
            if sn > 0.0:
                t = sc / (sc - sn)
                if m >= cap:
                    return -1
                oxs[m] = xs[k] + t * (xs[k1] - xs[k])
                oys[m] = ys[k] + t * (ys[k1] - ys[k])
                olab[m] = j
                m += 1
        elif sn <= 0.0:
            t = sc / (sc - sn)
            if m >= cap:
                return -1
            oxs[m] = xs[k] + t * (xs[k1] - xs[k])
            oys[m] = ys[k] + t * (ys[k1] - ys[k])
            olab[m] = lab[k]
            m += 1
    for k in range(m):
        xs[k] = oxs[k]
        ys[k] = oys[k]
        lab[k] = olab[k]
    return m


@njit(cache=True)
def _centre(xs, ys, n):
    """Mean of the vertices (relative to the site); 0 for no vertex."""
    if n <= 0:
        return 0.0, 0.0
    zx = 0.0
    zy = 0.0
    for k in range(n):
        zx += xs[k]
        zy += ys[k]
    return zx / n, zy / n


@njit(cache=True)
def _bound(xs, ys, n, wi, zx, zy):
    """(rho, pmax): the largest distance of a vertex from (zx, zy), and the largest
    power |v|^2 - wi of a vertex (vertices relative to the site)."""
    rho2 = 0.0
    pmax = -np.inf
    for k in range(n):
        dx = xs[k] - zx
        dy = ys[k] - zy
        rho2 = max(rho2, dx * dx + dy * dy)
        pmax = max(pmax, xs[k] * xs[k] + ys[k] * ys[k] - wi)
    return math.sqrt(rho2), pmax


@njit(cache=True)
def _may_cut(dx, dy, wj, zx, zy, rho, pmax):
    """Whether the site at (dx, dy) (relative to site i) with weight wj can cut a
    cell within rho of (zx, zy) on which site i's power is at most pmax: it cannot
    when (|p_j - z| - rho)^2 - w_j >= pmax (its power exceeds pmax on the cell)."""
    ex = dx - zx
    ey = dy - zy
    e = math.sqrt(ex * ex + ey * ey) - rho
    return e <= 0.0 or e * e - wj < pmax


@njit(cache=True)
def build_kdtree(px, py, w, leaf):
    """A kd-tree of the sites: nodes split at the median of their wider side until
    they hold at most ``leaf`` sites. Returns (perm, start, end, left, right, box,
    wmax): the sites of node k are perm[start[k]:end[k]]; left/right its children
    (-1 at a leaf); box[k] (xmin, ymin, xmax, ymax) of its sites; wmax[k] their
    largest weight. Node 0 is the root."""
    n = px.shape[0]
    cap = 4 * (n // max(leaf, 1) + 1) + 4
    perm = np.arange(n)
    start = np.empty(cap, dtype=np.int64)
    end = np.empty(cap, dtype=np.int64)
    left = np.full(cap, -1, dtype=np.int64)
    right = np.full(cap, -1, dtype=np.int64)
    box = np.empty((cap, 4))
    wmax = np.empty(cap)
    stack = np.empty(cap, dtype=np.int64)
    start[0] = 0
    end[0] = n
    n_nodes = 1
    top = 0
    stack[0] = 0
    top = 1
    while top > 0:
        top -= 1
        k = stack[top]
        s = start[k]
        e = end[k]
        x0 = np.inf
        y0 = np.inf
        x1 = -np.inf
        y1 = -np.inf
        wm = -np.inf
        for q in range(s, e):
            j = perm[q]
            x0 = min(x0, px[j])
            y0 = min(y0, py[j])
            x1 = max(x1, px[j])
            y1 = max(y1, py[j])
            wm = max(wm, w[j])
        box[k, 0] = x0
        box[k, 1] = y0
        box[k, 2] = x1
        box[k, 3] = y1
        wmax[k] = wm
        if e - s <= leaf:
            continue
        sub = perm[s:e].copy()
        key = px[sub] if x1 - x0 >= y1 - y0 else py[sub]
        order = np.argsort(key, kind="mergesort")
        for q in range(e - s):
            perm[s + q] = sub[order[q]]
        mid = (s + e) // 2
        for child, cs, ce in ((0, s, mid), (1, mid, e)):
            c = n_nodes
            n_nodes += 1
            start[c] = cs
            end[c] = ce
            if child == 0:
                left[k] = c
            else:
                right[k] = c
            stack[top] = c
            top += 1
    return (perm, start[:n_nodes].copy(), end[:n_nodes].copy(), left[:n_nodes].copy(),
            right[:n_nodes].copy(), box[:n_nodes].copy(), wmax[:n_nodes].copy())


@njit(cache=True)
def _node_may_cut(box, k, wm, zx, zy, rho, pmax):
    """Whether a site of node k (box, largest weight wm; absolute coordinates) can
    cut a cell within rho of z (absolute) on which site i's power is <= pmax."""
    ddx = max(box[k, 0] - zx, zx - box[k, 2], 0.0)
    ddy = max(box[k, 1] - zy, zy - box[k, 3], 0.0)
    e = math.sqrt(ddx * ddx + ddy * ddy) - rho
    return e <= 0.0 or e * e - wm < pmax


@njit(cache=True)
def power_cells(px, py, w, x0, y0, x1, y1, perm, start, end, left, right, tbox, twmax,
                out_off, out_verts, out_label, area, cx, cy, dadw, first=0, step=1):
    """The power diagram of the sites (px, py) with weights w, clipped to the box
    [x0, x1] x [y0, y1]: cell i = {x : |x - p_i|^2 - w_i <= |x - p_j|^2 - w_j, all j}.

    Each cell is the box clipped by the half-planes 2 x.(p_j - p_i) <= |p_j - p_i|^2
    + w_i - w_j (x relative to p_i) of the sites that can cut it, found by branch
    and bound in the sites' kd-tree (build_kdtree: perm ... twmax), the node
    nearest to p_i first (a heap): a node is passed over when none of its sites can
    cut a cell within rho of z, the cell's vertex mean, on which site i's power is
    at most pmax (e, the distance from z to the node's box less rho: e > 0 and e^2
    minus the node's largest weight >= pmax). Writes the CSR
    cells (CCW; out_off (n+1), out_verts (V, 2)), out_label (per edge k -> k+1: the
    neighbour across it, -1 on the box), the area, centroid and dA_i/dw_i = sum
    over edges of L_ij / (2 d_ij). Empty cells have no vertices and area 0.
    first, step: only the cells first, first + step, ... (the k-th of them written as
    row k of the outputs; each cell the same bits as in the whole diagram: ranks
    share a diagram so, pdem.laguerre.PowerDiagram).
    Returns OK, TOO_MANY_VERTS or OUT_OF_SPACE (out_verts too short).
    """
    n = px.shape[0]
    xa = np.empty(MAX_CELL_VERTS)
    ya = np.empty(MAX_CELL_VERTS)
    la = np.empty(MAX_CELL_VERTS, dtype=np.int64)
    xb = np.empty(MAX_CELL_VERTS)
    yb = np.empty(MAX_CELL_VERTS)
    lb = np.empty(MAX_CELL_VERTS, dtype=np.int64)
    hkey = np.empty(left.shape[0] + 1)
    hval = np.empty(left.shape[0] + 1, dtype=np.int64)
    cap = out_verts.shape[0]
    scale = max(x1 - x0, y1 - y0)
    pos = 0
    out_off[0] = 0
    row = 0  # the output row of cell i
    for i in range(first, n, step):
        pxi = px[i]
        pyi = py[i]
        wi = w[i]
        xa[0] = x0 - pxi
        ya[0] = y0 - pyi
        xa[1] = x1 - pxi
        ya[1] = y0 - pyi
        xa[2] = x1 - pxi
        ya[2] = y1 - pyi
        xa[3] = x0 - pxi
        ya[3] = y1 - pyi
        for k in range(4):
            la[k] = -1
        m = 4
        zx, zy = _centre(xa, ya, m)
        rho, pmax = _bound(xa, ya, m, wi, zx, zy)
        size = _heap_push(hkey, hval, 0, 0.0, 0)
        while size > 0 and m >= 3:
            k = hval[0]
            size = _heap_pop(hkey, hval, size)
            if not _node_may_cut(tbox, k, twmax[k], pxi + zx, pyi + zy, rho, pmax):
                continue
            if left[k] >= 0:
                for c in (left[k], right[k]):
                    size = _heap_push(hkey, hval, size, _box_dist2(tbox, c, pxi, pyi), c)
                continue
            for q in range(start[k], end[k]):
                j = perm[q]
                if j == i:
                    continue
                dx = px[j] - pxi
                dy = py[j] - pyi
                if not _may_cut(dx, dy, w[j], zx, zy, rho, pmax):
                    continue
                m, changed = _cut(xa, ya, la, m, dx, dy, wi, w[j], j, i, scale, xb, yb, lb)
                if m == -1:
                    return TOO_MANY_VERTS
                if m < 3:
                    break
                if changed:
                    zx, zy = _centre(xa, ya, m)
                    rho, pmax = _bound(xa, ya, m, wi, zx, zy)
        if m < 3:
            m = 0
        if pos + m > cap:
            return OUT_OF_SPACE
        a2 = 0.0
        sx = 0.0
        sy = 0.0
        g = 0.0
        for k in range(m):
            k1 = k + 1 if k + 1 < m else 0
            cr = xa[k] * ya[k1] - xa[k1] * ya[k]
            a2 += cr
            sx += (xa[k] + xa[k1]) * cr
            sy += (ya[k] + ya[k1]) * cr
            j = la[k]
            if j >= 0:
                ex = xa[k1] - xa[k]
                ey = ya[k1] - ya[k]
                dx = px[j] - pxi
                dy = py[j] - pyi
                g += math.sqrt(ex * ex + ey * ey) / (2.0 * math.sqrt(dx * dx + dy * dy))
            out_verts[pos + k, 0] = xa[k] + pxi
            out_verts[pos + k, 1] = ya[k] + pyi
            out_label[pos + k] = j
        pos += m
        out_off[row + 1] = pos
        area[row] = 0.5 * a2
        if a2 > 0.0:
            cx[row] = pxi + sx / (3.0 * a2)
            cy[row] = pyi + sy / (3.0 * a2)
        else:
            cx[row] = pxi
            cy[row] = pyi
        dadw[row] = g
        row += 1
    return OK


@njit(cache=True)
def _heap_push(key, val, size, k, v):
    """Push (k, v) onto the binary min-heap key/val[:size]; returns the new size."""
    p = size
    key[p] = k
    val[p] = v
    while p > 0:
        up = (p - 1) // 2
        if key[up] <= key[p]:
            break
        key[up], key[p] = key[p], key[up]
        val[up], val[p] = val[p], val[up]
        p = up
    return size + 1


@njit(cache=True)
def _heap_pop(key, val, size):
    """Drop the top of the min-heap key/val[:size]; returns the new size."""
    size -= 1
    key[0] = key[size]
    val[0] = val[size]
    p = 0
    while True:
        a = 2 * p + 1
        if a >= size:
            break
        b = a + 1
        c = b if b < size and key[b] < key[a] else a
        if key[p] <= key[c]:
            break
        key[c], key[p] = key[p], key[c]
        val[c], val[p] = val[p], val[c]
        p = c
    return size


@njit(cache=True)
def _box_dist2(box, k, zx, zy):
    """Squared distance from (zx, zy) to the box of node k."""
    ddx = max(box[k, 0] - zx, zx - box[k, 2], 0.0)
    ddy = max(box[k, 1] - zy, zy - box[k, 3], 0.0)
    return ddx * ddx + ddy * ddy
@njit(cache=True)
def _cut(xa, ya, la, m, dx, dy, wi, wj, j, i, scale, xb, yb, lb):
    """Cell i (xa, ya, la; m vertices relative to p_i) clipped in place by site j
    at (dx, dy) (relative) with weight wj. Returns (new vertex count: 0 when empty,
    -1 when too many; whether the cell changed)."""
    d2 = dx * dx + dy * dy
    if d2 == 0.0:  # a coincident site: the larger weight (then the lower index) wins
        if wj > wi or (wj == wi and j < i):
            return 0, True
        return m, False
    b = d2 + wi - wj
    eps = 1e-13 * math.sqrt(d2) * scale
    out = False
    for k in range(m):
        if 2.0 * (dx * xa[k] + dy * ya[k]) - b > eps:
            out = True
            break
    if not out:
        return m, False
    mm = _clip(xa, ya, la, m, 2.0 * dx, 2.0 * dy, b, j, xb, yb, lb)
    if mm < 0:
        return -1, True
    return (mm if mm >= 3 else 0), True


@njit(cache=True)
def raster_inside(ring_off, ring_verts, gx0, gy0, s, nx, ny, inside):
    """Even-odd rule on the centres (gx0 + (i + 1/2) s, gy0 + (j + 1/2) s) of an
    nx x ny raster: inside[j * nx + i] is True where the centre lies inside the
    closed rings (CSR ring_off, ring_verts: exteriors and holes alike)."""
    n_rings = ring_off.shape[0] - 1
    n_edges = 0
    for r in range(n_rings):
        n_edges += ring_off[r + 1] - ring_off[r]
    xs = np.empty(n_edges)
    for j in range(ny):
        y = gy0 + (j + 0.5) * s
        m = 0
        for r in range(n_rings):
            a = ring_off[r]
            e = ring_off[r + 1]
            for k in range(a, e):
                k1 = k + 1 if k + 1 < e else a
                ya = ring_verts[k, 1]
                yb = ring_verts[k1, 1]
                if (ya <= y < yb) or (yb <= y < ya):
                    t = (y - ya) / (yb - ya)
                    xs[m] = ring_verts[k, 0] + t * (ring_verts[k1, 0] - ring_verts[k, 0])
                    m += 1
        xr = np.sort(xs[:m])
        for i in range(nx):
            inside[j * nx + i] = False
        for p in range(0, m - 1, 2):
            ia = max(math.ceil((xr[p] - gx0) / s - 0.5), 0)
            ib = min(math.ceil((xr[p + 1] - gx0) / s - 0.5), nx)
            for i in range(ia, ib):
                inside[j * nx + i] = True


@njit(cache=True)
def raster_coast_distance(ring_off, ring_verts, gx0, gy0, s, nx, ny, cap, dist):
    """dist[j * nx + i] = min(dist, distance from the raster centre to the nearest
    ring segment), visiting only the centres within ``cap`` of each segment's box
    (start dist at cap or below)."""
    n_rings = ring_off.shape[0] - 1
    for r in range(n_rings):
        a = ring_off[r]
        e = ring_off[r + 1]
        for k in range(a, e):
            k1 = k + 1 if k + 1 < e else a
            ax = ring_verts[k, 0]
            ay = ring_verts[k, 1]
            bx = ring_verts[k1, 0]
            by = ring_verts[k1, 1]
            ex = bx - ax
            ey = by - ay
            ll = ex * ex + ey * ey
            i0 = max(int((min(ax, bx) - cap - gx0) / s), 0)
            i1 = min(int((max(ax, bx) + cap - gx0) / s) + 1, nx)
            j0 = max(int((min(ay, by) - cap - gy0) / s), 0)
            j1 = min(int((max(ay, by) + cap - gy0) / s) + 1, ny)
            for j in range(j0, j1):
                y = gy0 + (j + 0.5) * s
                for i in range(i0, i1):
                    x = gx0 + (i + 0.5) * s
                    t = 0.0
                    if ll > 0.0:
                        t = ((x - ax) * ex + (y - ay) * ey) / ll
                        t = min(max(t, 0.0), 1.0)
                    dx = x - (ax + t * ex)
                    dy = y - (ay + t * ey)
                    d = math.sqrt(dx * dx + dy * dy)
                    q = j * nx + i
                    if d < dist[q]:
                        dist[q] = d


@njit(cache=True)
def place_discs(radii, free, gx0, gy0, s, nx, ny, u, max_probes, out_x, out_y, out_r):
    """Random sequential placement of discs of the given radii (sorted largest
    first) at raster centres, without overlap and within the free distance.

    free[q] (m): how large a disc centred at raster centre q may be (its
    distance to the coast, capped; <= 0 off the ocean); lowered as discs are
    placed. For each disc up to max_probes centres are drawn (u: uniform [0, 1)
    numbers, used in turn and cycled); the first whose free distance holds the
    disc takes it, else the disc shrinks to the best one seen (out_r < 0: no
    room left anywhere). Writes out_x, out_y, out_r (m).
    """
    n = radii.shape[0]
    nq = free.shape[0]
    r_small = radii[n - 1] if n else 0.0
    alive = np.empty(nq, dtype=np.int64)
    n_alive = 0
    for q in range(nq):
        if free[q] > 0.0:
            alive[n_alive] = q
            n_alive += 1
    nu = u.shape[0]
    ui = 0
    for k in range(n):
        r = radii[k]
        best = -1
        bestf = 0.0
        for _ in range(max_probes):
            if n_alive == 0:
                break
            q = alive[min(int(u[ui % nu] * n_alive), n_alive - 1)]
            ui += 1
            f = free[q]
            if f > bestf:
                bestf = f
                best = q
            if f >= r:
                break
        if best < 0:
            out_x[k] = 0.0
            out_y[k] = 0.0
            out_r[k] = -1.0
            continue
        rr = min(r, bestf)
        bi = best % nx
        bj = best // nx
        x = gx0 + (bi + 0.5) * s
        y = gy0 + (bj + 0.5) * s
        out_x[k] = x
        out_y[k] = y
        out_r[k] = rr
        reach = rr + r  # no later disc is larger than r
        i0 = max(int((x - reach - gx0) / s), 0)
        i1 = min(int((x + reach - gx0) / s) + 1, nx)
        j0 = max(int((y - reach - gy0) / s), 0)
        j1 = min(int((y + reach - gy0) / s) + 1, ny)
        for j in range(j0, j1):
            yy = gy0 + (j + 0.5) * s - y
            for i in range(i0, i1):
                xx = gx0 + (i + 0.5) * s - x
                d = math.sqrt(xx * xx + yy * yy) - rr
                q = j * nx + i
                if d < free[q]:
                    free[q] = d
        if (k & 255) == 255:  # drop the centres no disc can take any more
            m = 0
            for p in range(n_alive):
                q = alive[p]
                if free[q] >= min(r_small, r) * 0.5 and free[q] > 0.0:
                    alive[m] = q
                    m += 1
            n_alive = m


@njit(cache=True)
def laplacian_cg(n, ei, ej, coef, eps, b, x, rtol, maxit):
    """Solve (L + eps I) x = b by Jacobi-preconditioned conjugate gradients, L the
    weighted graph Laplacian of the directed edge list (ei, ej, coef) (each
    undirected edge listed both ways): (L x)_i = sum_e coef_e (x_i - x_ej), over
    the edges e with ei = i. x: the start (in), the solution (out). Stops at a
    residual of rtol |b| or after maxit steps; returns the steps taken."""
    m = ei.shape[0]
    diag = np.full(n, eps)
    for e in range(m):
        diag[ei[e]] += coef[e]
    q = np.empty(n)
    r = np.empty(n)
    for i in range(n):
        q[i] = eps * x[i]
    for e in range(m):
        q[ei[e]] += coef[e] * (x[ei[e]] - x[ej[e]])
    bb = 0.0
    for i in range(n):
        r[i] = b[i] - q[i]
        bb += b[i] * b[i]
    tol2 = rtol * rtol * bb
    z = r / diag
    p = z.copy()
    rz = 0.0
    for i in range(n):
        rz += r[i] * z[i]
    it = 0
    while it < maxit:
        rr = 0.0
        for i in range(n):
            rr += r[i] * r[i]
        if rr <= tol2:
            break
        for i in range(n):
            q[i] = eps * p[i]
        for e in range(m):
            q[ei[e]] += coef[e] * (p[ei[e]] - p[ej[e]])
        pq = 0.0
        for i in range(n):
            pq += p[i] * q[i]
        if pq <= 0.0:
            break
        alpha = rz / pq
        rz_new = 0.0
        for i in range(n):
            x[i] += alpha * p[i]
            r[i] -= alpha * q[i]
            z[i] = r[i] / diag[i]
            rz_new += r[i] * z[i]
        beta = rz_new / rz
        rz = rz_new
        for i in range(n):
            p[i] = z[i] + beta * p[i]
        it += 1
    return it
