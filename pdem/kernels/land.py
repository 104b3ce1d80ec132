"""Floe–land contacts: static grid of land pieces, narrow phase per piece, one contact
per connected part of a body.

Land pieces are convex and immovable. A floe's overlap with each piece it reaches
gives the volume-based contact quantities of that piece (pdem.kernels.clip,
overlap_properties): area, S_n = h Σ n_e l_e and G_n over the floe's boundary edges
inside the piece, and dV/dt from the floe's motion on those edges. These are
integrals over the floe's boundary inside the land, so they add exactly over the
pieces: the pieces of one body that a floe overlaps, joined where the floe crosses
the face two of them share, are summed into ONE contact (the force law is nonlinear
in V, so per-piece forces would snag at the joints). A body touched in two separate
places (a fjord's two sides) gives two contacts. Contacts are keyed (floe gid,
body * components + k); k is carried from the last step's contacts of the same floe
and body by the nearest contact point (docs/model.md §4, "Land").
"""

import numpy as np
from numba import njit

from pdem.kernels.bonds import find_root
from pdem.kernels.clip import clip_convex, overlap_properties
from pdem.kernels.contact import (
    CPX,
    CPY,
    NCOL,
    _apart_along_centres,
    _load,
    _store,
    clip_buffers,
    max_vertex_count,
)
from pdem.kernels.sat import edge_still_separates, separating_edge

#: Columns of a per-piece row of land_geometry (about the floe's centroid, m-based):
#: area, S_x, S_y, G_n, area × centroid x, area × centroid y, dV/dt, |S_x| + |S_y|.
NRAW = 8
RA, RSX, RSY, RG, RAX, RAY, RRATE, RABS = range(NRAW)


@njit(cache=True)
def grid_build(cx, cy, r, n, x0, y0, cell, ncx, ncy, start, items):
    """Fill the CSR cell lists (start (ncx*ncy + 1,), items) of a static grid of piece
    bounding circles: every cell a circle's bounding box covers lists the piece, in
    increasing piece index. Returns the number of items (call with items of length 0
    first to size it)."""
    ncell = ncx * ncy
    for c in range(ncell + 1):
        start[c] = 0
    for p in range(n):
        i0 = min(max(int(np.floor((cx[p] - r[p] - x0) / cell)), 0), ncx - 1)
        i1 = min(max(int(np.floor((cx[p] + r[p] - x0) / cell)), 0), ncx - 1)
        j0 = min(max(int(np.floor((cy[p] - r[p] - y0) / cell)), 0), ncy - 1)
        j1 = min(max(int(np.floor((cy[p] + r[p] - y0) / cell)), 0), ncy - 1)
        for j in range(j0, j1 + 1):
            for i in range(i0, i1 + 1):
                start[j * ncx + i + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    total = start[ncell]
    if items.shape[0] < total:
        return total
    fill = start[:ncell].copy()
    for p in range(n):
        i0 = min(max(int(np.floor((cx[p] - r[p] - x0) / cell)), 0), ncx - 1)
        i1 = min(max(int(np.floor((cx[p] + r[p] - x0) / cell)), 0), ncx - 1)
        j0 = min(max(int(np.floor((cy[p] - r[p] - y0) / cell)), 0), ncy - 1)
        j1 = min(max(int(np.floor((cy[p] + r[p] - y0) / cell)), 0), ncy - 1)
        for j in range(j0, j1 + 1):
            for i in range(i0, i1 + 1):
                c = j * ncx + i
                items[fill[c]] = p
                fill[c] += 1
    return total


@njit(cache=True)
def land_candidates(n, x, y, r, owned, x0, y0, cell, ncx, ncy, start, items, pcx, pcy, pr,
                    stamp, out_f, out_p):
    """(floe, piece) pairs of the owned floes (owned[f] != 0) whose bounding circle
    touches a piece's, each floe's pieces in increasing index, floes in index order.
    stamp (pieces,): int64 work array. Returns the number of pairs; when it exceeds
    len(out_f) only the first len(out_f) are written and the caller grows the outputs
    and calls again."""
    cap = out_f.shape[0]
    for p in range(stamp.shape[0]):
        stamp[p] = -1
    k = 0
    for f in range(n):
        if owned[f] == 0:
            continue
        i0 = int(np.floor((x[f] - r[f] - x0) / cell))
        i1 = int(np.floor((x[f] + r[f] - x0) / cell))
        j0 = int(np.floor((y[f] - r[f] - y0) / cell))
        j1 = int(np.floor((y[f] + r[f] - y0) / cell))
        if i1 < 0 or j1 < 0 or i0 >= ncx or j0 >= ncy:
            continue
        i0 = max(i0, 0)
        j0 = max(j0, 0)
        i1 = min(i1, ncx - 1)
        j1 = min(j1, ncy - 1)
        s = k
        for j in range(j0, j1 + 1):
            for i in range(i0, i1 + 1):
                c = j * ncx + i
                for q in range(start[c], start[c + 1]):
                    p = items[q]
                    if stamp[p] == f:
                        continue
                    stamp[p] = f
                    dx = pcx[p] - x[f]
                    dy = pcy[p] - y[f]
                    rr = pr[p] + r[f]
                    if dx * dx + dy * dy > rr * rr:
                        continue
                    if k < cap:
                        out_f[k] = f
                        out_p[k] = p
                    k += 1
        if k <= cap:  # insertion sort of this floe's pieces
            for a in range(s + 1, k):
                v = out_p[a]
                b = a - 1
                while b >= s and out_p[b] > v:
                    out_p[b + 1] = out_p[b]
                    b -= 1
                out_p[b + 1] = v
    return k


@njit(cache=True)
def land_touching(list_f, list_p, m, x, y, r, pcx, pcy, pr, out_f, out_p, out_q):
    """Copy to out_f, out_p the pairs of list_f, list_p[:m] (a land_candidates list built
    with larger radii) whose bounding circles touch now, with land_candidates' arithmetic
    (so the same pairs, in the same order), and to out_q their index in the list;
    returns their number."""
    k = 0
    for q in range(m):
        f = list_f[q]
        p = list_p[q]
        dx = pcx[p] - x[f]
        dy = pcy[p] - y[f]
        rr = pr[p] + r[f]
        if dx * dx + dy * dy > rr * rr:
            continue
        out_f[k] = f
        out_p[k] = p
        out_q[k] = q
        k += 1
    return k


@njit(cache=True)
def _disc_outside_piece(loff, lverts, p, cx, cy, r):
    """The first edge of piece p whose line the disc of centre (cx, cy) and radius r (m)
    lies beyond (a separating axis: the floe inside the disc cannot overlap the piece),
    or -1; the margin 1e-9 r keeps the test sufficient in floating point."""
    s = loff[p]
    n = loff[p + 1] - s
    rr = r * (1.0 + 1e-9)
    rr2 = rr * rr
    for k in range(n):
        x0 = lverts[s + k, 0]
        y0 = lverts[s + k, 1]
        k1 = s + k + 1 if k + 1 < n else s
        ex = lverts[k1, 0] - x0
        ey = lverts[k1, 1] - y0
        d = (cx - x0) * ey - (cy - y0) * ex  # |e| times the distance outward (CCW piece)
        if d > 0.0 and d * d > rr2 * (ex * ex + ey * ey):
            return k
    return -1


#: land_geometry's slot value of a pair that overlapped at the last step
OVERLAPPED = -2


@njit(cache=True)
def land_geometry(offsets, verts, x, y, u, v, omega, h, radius, loff, lverts, pcx, pcy, cand_f,
                  cand_p, cand_q, sep, ncand, raw, hit):
    """Per candidate k (floe cand_f[k], piece cand_p[k]): raw[k] = the NRAW quantities
    of their overlap about the floe's centroid (the land does not move), hit[k] = 1
    when they overlap with positive area, else 0 and a zero row. offsets, verts: CSR
    world vertices of the floes (m), radius their bounding radii (m); loff, lverts: the
    pieces'. Returns the number hit.

    Temporal coherence: sep[cand_q[k]] holds the edge (pdem.kernels.sat.separating_edge)
    that separated the pair at an earlier step, OVERLAPPED when they overlapped at the
    last step, or -1; that edge is tried first (an overlapping pair goes straight to
    clipping), and the pair's slot gets what holds now (-1 when no edge is known).
    cand_q[k] < 0: no slot. A pair is skipped only on a separating axis, so the
    results do not depend on what the slots hold."""
    nmax = max_vertex_count(offsets)
    lmax = max_vertex_count(loff)
    ax = np.empty(nmax)
    ay = np.empty(nmax)
    bx = np.empty(lmax)
    by = np.empty(lmax)
    px, py, pt, qx, qy, qt = clip_buffers(nmax + lmax + 1)
    nhit = 0
    last = -1
    na = 0
    for k in range(ncand):
        hit[k] = 0
        for c in range(NRAW):
            raw[k, c] = 0.0
        f = cand_f[k]
        p = cand_p[k]
        ox = x[f]
        oy = y[f]
        q = cand_q[k]
        code = sep[q] if q >= 0 else -1
        if f != last:
            na = _load(offsets, verts, f, ox, oy, ax, ay)
            last = f
        nb = _load(loff, lverts, p, ox, oy, bx, by)
        if code >= 0 and edge_still_separates(ax, ay, na, bx, by, nb, code, radius[f]):
            continue
        if code != OVERLAPPED:  # pairs that overlapped at the last step go to clipping
            code = _disc_outside_piece(loff, lverts, p, ox, oy, radius[f])
            if code < 0 and not _apart_along_centres(ax, ay, na, bx, by, nb, pcx[p] - ox,
                                                     pcy[p] - oy):
                # the full separating-axis test (both polygons' edges) before clipping
                code = separating_edge(ax, ay, na, bx, by, nb, radius[f])
                if code < 0:
                    code = OVERLAPPED
        if code == OVERLAPPED:
            m = clip_convex(ax, ay, na, bx, by, nb, px, py, pt, qx, qy, qt)
            if m > 0:
                _put_raw(raw, hit, k, px, py, pt, m, na, h[f], u[f], v[f], omega[f])
                nhit += hit[k]
            code = OVERLAPPED if hit[k] else -1
        if q >= 0:
            sep[q] = code
    return nhit


@njit(cache=True)
def _put_raw(raw, hit, k, px, py, pt, m, na, h, u, v, omega):
    """raw[k] and hit[k] from the overlap polygon (px, py, pt)[:m] of a floe (na vertices,
    thickness h m, velocity u, v m/s, omega rad/s) and a piece of land."""
    area, sx, sy, g, cenx, ceny, rate = overlap_properties(
        px, py, pt, m, na, h, u, v, omega, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    if area <= 0.0:
        return
    raw[k, RA] = area
    raw[k, RSX] = sx
    raw[k, RSY] = sy
    raw[k, RG] = g
    raw[k, RAX] = area * cenx
    raw[k, RAY] = area * ceny
    raw[k, RRATE] = rate
    raw[k, RABS] = abs(sx) + abs(sy)
    hit[k] = 1


@njit(cache=True)
def _crosses(offsets, verts, f, ox, oy, p0x, p0y, p1x, p1y):
    """True when floe f (convex CCW, world vertices) holds a stretch of positive length
    of the segment p0 -> p1 (Cyrus–Beck; about the floe's centroid (ox, oy))."""
    s = offsets[f]
    n = offsets[f + 1] - s
    ax0 = p0x - ox
    ay0 = p0y - oy
    dx = p1x - p0x
    dy = p1y - p0y
    t0 = 0.0
    t1 = 1.0
    for k in range(n):
        k1 = k + 1 if k + 1 < n else 0
        vx = verts[s + k, 0] - ox
        vy = verts[s + k, 1] - oy
        ex = verts[s + k1, 0] - ox - vx
        ey = verts[s + k1, 1] - oy - vy
        num = ex * (ay0 - vy) - ey * (ax0 - vx)  # >= 0: p0 left of (inside) the edge
        den = ex * dy - ey * dx
        if den == 0.0:
            if num < 0.0:
                return False
        elif den > 0.0:
            t0 = max(t0, -num / den)
        else:
            t1 = min(t1, -num / den)
        if t1 - t0 <= 1e-9:
            return False
    return True


@njit(cache=True)
def _sorted_index(a, s, e, v):
    """Index of v in the increasing a[s:e], or -1."""
    lo = s
    hi = e
    while lo < hi:
        m = (lo + hi) // 2
        if a[m] < v:
            lo = m + 1
        else:
            hi = m
    return lo if lo < e and a[lo] == v else -1


@njit(cache=True)
def land_contacts(cand_f, cand_p, ncand, raw, hit, pbody, adj_start, adj_piece, adj_p0,
                  adj_p1, offsets, verts, x, y, h, gid, components, old_a, old_b, old_state,
                  nold, col_px, col_py, parent, comp_root, comp_ord, used, out_ia, out_kb,
                  out_geom):
    """The land contacts of the candidates (land_candidates, land_geometry): per floe,
    the overlapped pieces of one body joined where the floe crosses their shared face
    (adjacency CSR adj_start, adj_piece, faces adj_p0 -> adj_p1) form one contact whose
    quantities are their sums in piece order; its row (pdem.kernels.contact layout,
    the contact point on the line of action of the summed S_n, G_n) goes to out_geom,
    the floe to out_ia, the key body * components + k to out_kb, sorted by (floe, key).

    k: the last step's contacts of the same floe and body (old_a, old_b, old_state
    [:nold], sorted; their contact points in columns col_px, col_py) give theirs to the
    nearest new contacts, greedily by distance; the others take the smallest k none of
    those had. Work arrays: parent, comp_root, comp_ord (ncand,), used (nold,) int64.
    Returns the number of contacts, or -1 when a body would need more than components."""
    nc = 0
    k = 0
    for q in range(nold):
        used[q] = 0
    while k < ncand:
        f = cand_f[k]
        s = k
        while k < ncand and cand_f[k] == f:
            k += 1
        e = k
        touched = False
        for i in range(s, e):
            parent[i] = i
            if hit[i] != 0:
                touched = True
        if not touched:
            continue
        ox = x[f]
        oy = y[f]
        for i in range(s, e):
            if hit[i] == 0:
                continue
            p = cand_p[i]
            for a in range(adj_start[p], adj_start[p + 1]):
                q = adj_piece[a]
                if q <= p:
                    continue
                j = _sorted_index(cand_p, s, e, q)
                if j < 0 or hit[j] == 0:
                    continue
                ri = find_root(parent, i)
                rj = find_root(parent, j)
                if ri == rj:
                    continue
                if _crosses(offsets, verts, f, ox, oy, adj_p0[a, 0], adj_p0[a, 1],
                            adj_p1[a, 0], adj_p1[a, 1]):
                    if ri < rj:
                        parent[rj] = ri
                    else:
                        parent[ri] = rj
        # the components, in order of their first piece (body-major)
        nroot = 0
        for i in range(s, e):
            if hit[i] != 0 and find_root(parent, i) == i:
                comp_root[nroot] = i
                nroot += 1
        c0 = 0
        while c0 < nroot:
            body = pbody[cand_p[comp_root[c0]]]
            c1 = c0
            while c1 < nroot and pbody[cand_p[comp_root[c1]]] == body:
                c1 += 1
            # one row per component of this body, in component order
            for c in range(c0, c1):
                root = comp_root[c]
                area = 0.0
                sx = 0.0
                sy = 0.0
                g = 0.0
                ax = 0.0
                ay = 0.0
                rate = 0.0
                sabs = 0.0
                for i in range(root, e):
                    if hit[i] == 0 or find_root(parent, i) != root:
                        continue
                    area += raw[i, 0]
                    sx += raw[i, 1]
                    sy += raw[i, 2]
                    g += raw[i, 3]
                    ax += raw[i, 4]
                    ay += raw[i, 5]
                    rate += raw[i, 6]
                    sabs += raw[i, 7]
                # a floe inside the land: the pieces' S_n cancel up to rounding
                if sx * sx + sy * sy <= (1e-12 * sabs) ** 2:
                    sx = 0.0
                    sy = 0.0
                    g = 0.0
                _store(out_geom, nc + c - c0, area, sx, sy, g, ax / area, ay / area, rate,
                       h[f], ox, oy)
                comp_ord[c] = -1
            # the last step's contacts of this floe and body
            ga = gid[f]
            lo_key = body * components
            hi_key = lo_key + components
            o0 = 0
            o1 = nold
            while o0 < o1:  # lower bound of (ga, lo_key)
                m = (o0 + o1) // 2
                if old_a[m] < ga or (old_a[m] == ga and old_b[m] < lo_key):
                    o0 = m + 1
                else:
                    o1 = m
            o1 = o0
            while o1 < nold and old_a[o1] == ga and old_b[o1] < hi_key:
                o1 += 1
            # greedy nearest matching of the new contacts to the old ones
            while True:
                best = -1.0
                bc = -1
                bo = -1
                for c in range(c0, c1):
                    if comp_ord[c] >= 0:
                        continue
                    row = nc + c - c0
                    for o in range(o0, o1):
                        if used[o] != 0:
                            continue
                        dx = out_geom[row, CPX] - old_state[o, col_px]
                        dy = out_geom[row, CPY] - old_state[o, col_py]
                        d = dx * dx + dy * dy
                        if bc < 0 or d < best:
                            best = d
                            bc = c
                            bo = o
                if bc < 0:
                    break
                used[bo] = 1
                comp_ord[bc] = old_b[bo] - lo_key
            for c in range(c0, c1):
                if comp_ord[c] >= 0:
                    continue
                t = 0
                while True:  # the smallest k no old contact and no new one has
                    taken = False
                    for o in range(o0, o1):
                        if old_b[o] - lo_key == t:
                            taken = True
                    for c2 in range(c0, c1):
                        if comp_ord[c2] == t:
                            taken = True
                    if not taken:
                        break
                    t += 1
                if t >= components:
                    return -1
                comp_ord[c] = t
            for o in range(o0, o1):
                used[o] = 0
            # rows of this body sorted by k (insertion sort, rows move with their k)
            for c in range(c0 + 1, c1):
                b = c
                while b > c0 and comp_ord[b - 1] > comp_ord[b]:
                    t = comp_ord[b]
                    comp_ord[b] = comp_ord[b - 1]
                    comp_ord[b - 1] = t
                    r0 = nc + b - c0
                    for col in range(NCOL):
                        tmp = out_geom[r0, col]
                        out_geom[r0, col] = out_geom[r0 - 1, col]
                        out_geom[r0 - 1, col] = tmp
                    b -= 1
            for c in range(c0, c1):
                out_ia[nc + c - c0] = f
                out_kb[nc + c - c0] = lo_key + comp_ord[c]
            nc += c1 - c0
            c0 = c1
    return nc


@njit(cache=True)
def land_approach_list(cand_f, ncand, ia, n, out_f, out_touch):
    """The floes near land for the approach bound (pdem.kernels.forces.
    approach_time_step, its wall part): a floe with land contacts once per contact
    (touching, in the contacts' order), a floe near land without one once (not
    touching). Returns the count (at most ncand)."""
    k = 0
    r = 0
    m = 0
    while k < ncand:
        f = cand_f[k]
        while k < ncand and cand_f[k] == f:
            k += 1
        c = 0
        while r < n and ia[r] == f:
            r += 1
            c += 1
        if c == 0:
            out_f[m] = f
            out_touch[m] = 0
            m += 1
        for _ in range(c):
            out_f[m] = f
            out_touch[m] = 1
            m += 1
    return m


@njit(cache=True)
def set_points(geom, n, state, col_px, col_py):
    """state[k, col_px / col_py] = the contact point of row k (m), for the next step's
    matching."""
    for k in range(n):
        state[k, col_px] = geom[k, CPX]
        state[k, col_py] = geom[k, CPY]
