"""Ridged ice into thickness (contact.ridged_ice = thickness): cut depths and cuts.

A contact that ridges holds its ridged volume V_p (m^3) as a permanent overlap
of its two floes (eq 15). These kernels move it into the floes: both floes are
cut by lines normal to the contact normal n (the direction of S_n, from A into
B), A at its deepest extent along n less s, B at its deepest extent along -n
less s (a wall is not cut), with the one depth s (m) at which the overlap of
the cut floes holds the contact's elastic volume V - V_p, each floe's
thickness raised to keep its mass over the smaller footprint (h' = m/(ρ A')).
The force of the contact is then the same, its ridged overlap is gone, and the
ice volume Σ h A is the floes' mass over ρ exactly. The support of a convex floe
along n lies on the chain of its edges inside the overlap (S_n is a positive
sum of their normals), so the cut starts inside the contact.
"""

import math

import numpy as np
from numba import njit

from pdem.kernels.clip import clip_by_line, clip_convex, polygon_area
from pdem.kernels.contact import SX, SY, VOL, max_vertex_count
from pdem.kernels.exactsum import grow
from pdem.kernels.polygon import poly_mass_properties

#: A cut may leave no less of a floe's footprint than this fraction.
KEEP_AT_LEAST = 0.5


@njit(cache=True)
def _load_rel(offsets, verts, f, ox, oy, bx, by, bt):
    s = offsets[f]
    n = offsets[f + 1] - s
    for k in range(n):
        bx[k] = verts[s + k, 0] - ox
        by[k] = verts[s + k, 1] - oy
        bt[k] = k
    return n


@njit(cache=True)
def _half(sx, sy, m, nx, ny, t, below, px, py, pt, qx, qy, qt):
    """(px, py)[:k] = polygon (sx, sy)[:m] ∩ {p·n <= t} (below) or {p·n >= t}; returns k."""
    for k in range(m):
        px[k] = sx[k]
        py[k] = sy[k]
        pt[k] = k
    if below:  # keep the left of the line through t n along (-n_y, n_x)
        return clip_by_line(px, py, pt, m, t * nx, t * ny, -ny, nx, m, qx, qy, qt)
    return clip_by_line(px, py, pt, m, t * nx, t * ny, ny, -nx, m, qx, qy, qt)


@njit(cache=True)
def _support(px, py, m, nx, ny, upper):
    t = px[0] * nx + py[0] * ny
    for k in range(1, m):
        d = px[k] * nx + py[k] * ny
        t = max(t, d) if upper else min(t, d)
    return t


@njit(cache=True)
def _misfit(s, ax, ay, na, bx, by, nb, wall, nx, ny, ta, tb, ma, mb, rho, target, buf):
    """Elastic-volume misfit (m^3) of cut depth s, and the footprints A', B' (m^2)."""
    (cx, cy, ct, dx, dy, dt, px, py, pt, qx, qy, qt) = buf
    ka = _half(ax, ay, na, nx, ny, ta - s, True, cx, cy, ct, qx, qy, qt)
    area_a = polygon_area(cx, cy, ka) if ka else 0.0
    if area_a <= 0.0:
        return -target, 0.0, 0.0
    h = ma / (rho * area_a)
    if wall:
        kb = 0
        ov = 0.0
        kk = _half(cx, cy, ka, nx, ny, tb, False, px, py, pt, qx, qy, qt)
        if kk:
            ov = polygon_area(px, py, kk)
        return ov * h - target, area_a, 0.0
    kb = _half(bx, by, nb, nx, ny, tb + s, False, dx, dy, dt, qx, qy, qt)
    area_b = polygon_area(dx, dy, kb) if kb else 0.0
    if area_b <= 0.0:
        return -target, area_a, 0.0
    h = min(h, mb / (rho * area_b))
    kk = clip_convex(cx, cy, ka, dx, dy, kb, px, py, pt, qx, qy, qt)
    ov = polygon_area(px, py, kk) if kk else 0.0
    return ov * h - target, area_a, area_b


@njit(cache=True)
def cut_depths(geom, n, ia, ib, vp, offsets, verts, x, y, mass, area, rho,
               wall_px, wall_py, wall_nx, wall_ny, wall, out, seam_x=None, seam_y=None):
    """Cut depth of every contact p < n holding ridged overlap (vp[p] > 0).

    geom: this step's contact rows (pdem.kernels.contact), ia/ib local floe ids
    (wall: ib is the wall index), vp: the ridged volume after this step (m^3),
    verts: world vertices (m, CSR), mass (kg), area (m^2), rho (kg/m^3).
    out[p]: (1 if cut, s (m), n_x, n_y, d_A, d_B, moved): the cut floe A keeps
    (r - c_A)·n <= d_A and floe B keeps (r - c_B)·(-n) <= d_B (m), c the
    centroids; moved = min(V_p, V) (m^3) leaves the overlap (an implicit ridging step
    can ridge more than overlaps: the rest stays V_p, force-free as before). A contact
    is not cut when a floe would keep less than KEEP_AT_LEAST of its footprint (its
    overlap stays, as with ridged_ice = overlap).
    seam_x, seam_y (m; None: none): per contact, B's shift into A's frame across a
    periodic seam (pdem.periodic).
    """
    nmax = max_vertex_count(offsets)
    nbuf = 2 * nmax + 4
    ax = np.empty(nbuf)
    ay = np.empty(nbuf)
    at = np.empty(nbuf, dtype=np.int64)
    bx = np.empty(nbuf)
    by = np.empty(nbuf)
    bt = np.empty(nbuf, dtype=np.int64)
    buf = (np.empty(nbuf), np.empty(nbuf), np.empty(nbuf, dtype=np.int64),
           np.empty(nbuf), np.empty(nbuf), np.empty(nbuf, dtype=np.int64),
           np.empty(nbuf), np.empty(nbuf), np.empty(nbuf, dtype=np.int64),
           np.empty(nbuf), np.empty(nbuf), np.empty(nbuf, dtype=np.int64))
    for p in range(n):
        for c in range(7):
            out[p, c] = 0.0
        if vp[p] <= 0.0:
            continue
        a = ia[p]
        ox = x[a]
        oy = y[a]
        oxb = ox  # B about A's centroid, moved into B's frame across a periodic seam
        oyb = oy
        if seam_x is not None:
            oxb = ox - seam_x[p]
            oyb = oy - seam_y[p]
        na = _load_rel(offsets, verts, a, ox, oy, ax, ay, at)
        if wall:
            w = ib[p]
            nx = wall_nx[w]
            ny = wall_ny[w]
            tb = (wall_px[w] - ox) * nx + (wall_py[w] - oy) * ny
            nb = 0
            mb = 0.0
        else:
            b = ib[p]
            s_len = math.hypot(geom[p, SX], geom[p, SY])
            if s_len <= 0.0:
                continue
            nx = geom[p, SX] / s_len
            ny = geom[p, SY] / s_len
            nb = _load_rel(offsets, verts, b, oxb, oyb, bx, by, bt)
            tb = _support(bx, by, nb, nx, ny, False)
            mb = mass[b]
        ta = _support(ax, ay, na, nx, ny, True)
        # An implicit ridging step can ridge more than overlaps (V_p > V, elastic volume
        # < 0): the overlap goes and the rest stays V_p, as the overlap reading keeps it.
        target = max(geom[p, VOL] - vp[p], 0.0)
        moved = min(vp[p], geom[p, VOL])
        hi = (ta - tb) if wall else 0.5 * (ta - tb)
        if not hi > 0.0:
            continue
        lo = 0.0
        f_lo = vp[p]
        f_hi, area_a, area_b = _misfit(hi, ax, ay, na, bx, by, nb, wall, nx, ny, ta, tb,
                                       mass[a], mb, rho, target, buf)
        s = hi
        side = 0
        tol = 1e-13 * (geom[p, VOL] + vp[p])
        for _ in range(100):  # Illinois (regula falsi): f_lo > 0 >= f_hi
            s = hi - f_hi * (hi - lo) / (f_hi - f_lo) if f_hi != f_lo else 0.5 * (lo + hi)
            if not (lo < s < hi):
                s = 0.5 * (lo + hi)
            f, area_a, area_b = _misfit(s, ax, ay, na, bx, by, nb, wall, nx, ny, ta, tb,
                                        mass[a], mb, rho, target, buf)
            if (target > 0.0 and abs(f) <= tol) or hi - lo <= 1e-15 * (abs(ta) + abs(tb) + hi):
                if f > 0.0:  # at the zero-overlap end take the side with no overlap left
                    s = hi
                break
            if f > 0.0:
                lo, f_lo = s, f
                if side == -1:
                    f_hi *= 0.5
                side = -1
            else:
                hi, f_hi = s, f
                if side == 1:
                    f_lo *= 0.5
                side = 1
        if area_a < KEEP_AT_LEAST * area[a]:
            continue
        d_b = 0.0
        if not wall:
            if area_b < KEEP_AT_LEAST * area[ib[p]]:
                continue
            d_b = (x[ib[p]] - oxb) * nx + (y[ib[p]] - oyb) * ny - tb - s
        out[p, 0] = 1.0
        out[p, 1] = s
        out[p, 2] = nx
        out[p, 3] = ny
        out[p, 4] = ta - s
        out[p, 5] = d_b
        out[p, 6] = moved
    return 0


@njit(cache=True)
def _drop_smallest_corner(px, py, m):
    """Remove the vertex whose corner triangle is smallest; returns m - 1."""
    best = -1
    small = np.inf
    for k in range(m):
        k0 = k - 1 if k > 0 else m - 1
        k1 = k + 1 if k + 1 < m else 0
        t = abs((px[k] - px[k0]) * (py[k1] - py[k0]) - (px[k1] - px[k0]) * (py[k] - py[k0]))
        if t < small:
            small = t
            best = k
    for k in range(best, m - 1):
        px[k] = px[k + 1]
        py[k] = py[k + 1]
    return m - 1


@njit(cache=True)
def apply_cuts(offsets, body, theta, cut_floe, cut_nx, cut_ny, cut_d, ncut, new_offsets,
               new_body, changed):
    """Cut the body-frame polygons (CSR offsets/body, relative to the centroids) by
    the world-frame half-planes (r - c)·n <= d of cuts k < ncut (floe cut_floe[k],
    sorted, in the order given); each cut floe keeps at most its vertex count (the
    smallest corners go: convex and no slivers piling up). Writes the new CSR into
    new_offsets/new_body (still about the old centroids); changed[f] = 1 for a cut
    floe. A floe that would keep less than KEEP_AT_LEAST of its area keeps its
    polygon. Returns the new vertex total."""
    nf = offsets.shape[0] - 1
    nmax = max_vertex_count(offsets) + 2
    px = np.empty(nmax + ncut + 2)
    py = np.empty(nmax + ncut + 2)
    pt = np.zeros(nmax + ncut + 2, dtype=np.int64)
    qx = np.empty(nmax + ncut + 2)
    qy = np.empty(nmax + ncut + 2)
    qt = np.zeros(nmax + ncut + 2, dtype=np.int64)
    k = 0
    pos = 0
    new_offsets[0] = 0
    for f in range(nf):
        s = offsets[f]
        m0 = offsets[f + 1] - s
        m = m0
        for j in range(m0):
            px[j] = body[s + j, 0]
            py[j] = body[s + j, 1]
        changed[f] = 0
        if k < ncut and cut_floe[k] == f:
            c = math.cos(theta[f])
            sn = math.sin(theta[f])
            area0 = polygon_area(px, py, m)
            ok = True
            while k < ncut and cut_floe[k] == f:
                if ok:
                    nbx = c * cut_nx[k] + sn * cut_ny[k]
                    nby = -sn * cut_nx[k] + c * cut_ny[k]
                    d = cut_d[k]
                    for j in range(m):
                        pt[j] = j
                    m = clip_by_line(px, py, pt, m, d * nbx, d * nby, -nby, nbx, m, qx, qy, qt)
                    if m == 0:
                        ok = False
                k += 1
            if ok:
                while m > max(m0, 3):
                    m = _drop_smallest_corner(px, py, m)
                ok = polygon_area(px, py, m) >= KEEP_AT_LEAST * area0
            if ok:
                changed[f] = 1
            else:
                m = m0
                for j in range(m0):
                    px[j] = body[s + j, 0]
                    py[j] = body[s + j, 1]
        for j in range(m):
            new_body[pos + j, 0] = px[j]
            new_body[pos + j, 1] = py[j]
        pos += m
        new_offsets[f + 1] = pos
    return pos


@njit(cache=True)
def recentre(offsets, body, changed, theta, rho, x, y, u, v, omega, mass, area, h, inertia,
             radius, shift_x, shift_y, fx, fy, mz):
    """Mass properties of the cut floes (changed[f] = 1): move the body frame to the
    new centroid c' (x, y and shift += c'), thickness h = m/(ρ A'), inertia
    ρ h J', bounding radius; velocity kept (linear momentum), spin from the
    angular momentum about the origin, I' ω' = I ω - m (d × v) with d the centroid's
    move (m); the moment mz of this step's forces fx, fy (taken about the old
    centroid) moved to the new one, mz - d × F."""
    for f in range(offsets.shape[0] - 1):
        if not changed[f]:
            continue
        s = offsets[f]
        e = offsets[f + 1]
        a, cx, cy, jj, _r = poly_mass_properties(body, s, e)
        r2 = 0.0
        for j in range(s, e):
            body[j, 0] -= cx
            body[j, 1] -= cy
            r2 = max(r2, body[j, 0] * body[j, 0] + body[j, 1] * body[j, 1])
        c = math.cos(theta[f])
        sn = math.sin(theta[f])
        dx = c * cx - sn * cy
        dy = sn * cx + c * cy
        x[f] += dx
        y[f] += dy
        shift_x[f] += cx
        shift_y[f] += cy
        area[f] = a
        h[f] = mass[f] / (rho * a)
        i_new = rho * h[f] * jj
        omega[f] = (inertia[f] * omega[f] - mass[f] * (dx * v[f] - dy * u[f])) / i_new
        inertia[f] = i_new
        radius[f] = math.sqrt(r2)
        mz[f] -= dx * fy[f] - dy * fx[f]


@njit(cache=True)
def volume_partials(n, h, area, owned, p, cnt, q):
    """Row q += Σ h_i A_i over the floes i < n with owned[i] != 0 (owned of length 0:
    every i): the ice volume of the floes (m^3)."""
    for i in range(n):
        if owned.shape[0] == 0 or owned[i] != 0:
            grow(p, cnt, q, h[i] * area[i])


@njit(cache=True)
def overlap_partials(vp, geom, n, ia, owned, p, cnt, q):
    """Row q += Σ min(V_p, V) (m^3) over the contacts k < n whose floe A is owned
    (owned over the local floes; length 0: every k): the ridged volume still held
    as overlap, counted in both floes."""
    for k in range(n):
        if vp[k] != 0.0 and (owned.shape[0] == 0 or owned[ia[k]] != 0):
            grow(p, cnt, q, min(vp[k], geom[k, VOL]))
