"""Polygon kernels over CSR polygon sets.

A set of N polygons is ``offsets`` (int64, N+1) and ``verts`` (float64,
(offsets[-1], 2)); polygon i is ``verts[offsets[i]:offsets[i+1]]``, convex,
counter-clockwise, without a repeated closing vertex. Lengths in metres.
"""

import numpy as np
from numba import njit


@njit(cache=True)
def poly_mass_properties(verts, s, e):
    """Area (m^2, signed: > 0 when CCW), centroid (m), polar second moment of
    area about the centroid (m^4, same sign as the area) and bounding radius
    about the centroid (m) of the polygon ``verts[s:e]``.

    Coordinates are taken relative to the first vertex and then to the
    centroid, so the result does not lose digits far from the origin.
    """
    n = e - s
    ox = verts[s, 0]
    oy = verts[s, 1]
    a2 = 0.0
    sx = 0.0
    sy = 0.0
    for k in range(n):
        x0 = verts[s + k, 0] - ox
        y0 = verts[s + k, 1] - oy
        k1 = k + 1 if k + 1 < n else 0
        x1 = verts[s + k1, 0] - ox
        y1 = verts[s + k1, 1] - oy
        c = x0 * y1 - x1 * y0
        a2 += c
        sx += (x0 + x1) * c
        sy += (y0 + y1) * c
    if a2 == 0.0:
        return 0.0, ox, oy, 0.0, 0.0
    cxl = sx / (3.0 * a2)
    cyl = sy / (3.0 * a2)
    cx = ox + cxl
    cy = oy + cyl
    # Second pass about the centroid.
    jj = 0.0
    r2 = 0.0
    for k in range(n):
        x0 = verts[s + k, 0] - cx
        y0 = verts[s + k, 1] - cy
        k1 = k + 1 if k + 1 < n else 0
        x1 = verts[s + k1, 0] - cx
        y1 = verts[s + k1, 1] - cy
        c = x0 * y1 - x1 * y0
        jj += c * (x0 * x0 + x0 * x1 + x1 * x1 + y0 * y0 + y0 * y1 + y1 * y1)
        d2 = x0 * x0 + y0 * y0
        if d2 > r2:
            r2 = d2
    return 0.5 * a2, cx, cy, jj / 12.0, np.sqrt(r2)


@njit(cache=True)
def csr_mass_properties(offsets, verts, area_out, cx_out, cy_out, j_out, r_out):
    """Per polygon: area (m^2), centroid (m), polar second moment of area about
    the centroid J (m^4; inertia = rho*h*J) and bounding radius about the
    centroid (m). Area and J are signed (positive for CCW polygons)."""
    for i in range(offsets.shape[0] - 1):
        a, cx, cy, jj, r = poly_mass_properties(verts, offsets[i], offsets[i + 1])
        area_out[i] = a
        cx_out[i] = cx
        cy_out[i] = cy
        j_out[i] = jj
        r_out[i] = r


@njit(cache=True)
def csr_to_world(offsets, body_verts, x, y, theta, world_out):
    """World vertices (m): body-frame vertices rotated by heading theta (rad,
    counter-clockwise) and translated by the centroid (x, y) (m)."""
    for i in range(offsets.shape[0] - 1):
        c = np.cos(theta[i])
        s = np.sin(theta[i])
        for k in range(offsets[i], offsets[i + 1]):
            bx = body_verts[k, 0]
            by = body_verts[k, 1]
            world_out[k, 0] = x[i] + c * bx - s * by
            world_out[k, 1] = y[i] + s * bx + c * by


@njit(cache=True)
def csr_bounds(offsets, verts, out):
    """Axis-aligned bounding box (xmin, ymin, xmax, ymax) per polygon (m)."""
    for i in range(offsets.shape[0] - 1):
        s = offsets[i]
        xmin = verts[s, 0]
        xmax = xmin
        ymin = verts[s, 1]
        ymax = ymin
        for k in range(s + 1, offsets[i + 1]):
            xmin = min(xmin, verts[k, 0])
            xmax = max(xmax, verts[k, 0])
            ymin = min(ymin, verts[k, 1])
            ymax = max(ymax, verts[k, 1])
        out[i, 0] = xmin
        out[i, 1] = ymin
        out[i, 2] = xmax
        out[i, 3] = ymax


@njit(cache=True)
def poly_is_convex_ccw(verts, s, e, tol):
    """True when ``verts[s:e]`` (>= 3 vertices) is convex and counter-clockwise:
    every vertex lies left of or within ``tol`` (m) of the line through its
    neighbours, the area is positive and the boundary winds once. A negative
    ``tol`` demands strict convexity: every vertex at least ``-tol`` left."""
    n = e - s
    if n < 3:
        return False
    total = 0.0
    a2 = 0.0
    ox = verts[s, 0]
    oy = verts[s, 1]
    for k in range(n):
        kp = s + (k - 1 if k > 0 else n - 1)
        kc = s + k
        kn = s + (k + 1 if k + 1 < n else 0)
        ax = verts[kc, 0] - verts[kp, 0]
        ay = verts[kc, 1] - verts[kp, 1]
        bx = verts[kn, 0] - verts[kc, 0]
        by = verts[kn, 1] - verts[kc, 1]
        cross = ax * by - ay * bx
        lx = verts[kn, 0] - verts[kp, 0]
        ly = verts[kn, 1] - verts[kp, 1]
        ll = np.sqrt(lx * lx + ly * ly)
        # Signed distance of the vertex left of the chord (kp, kn) is cross / ll.
        if cross < -tol * ll:
            return False
        total += np.arctan2(cross, ax * bx + ay * by)
        a2 += (verts[kc, 0] - ox) * (verts[kn, 1] - oy) - (verts[kn, 0] - ox) * (verts[kc, 1] - oy)
    if a2 <= 0.0:
        return False
    # Turning angles sum to 2*pi for a simple convex polygon (4*pi if it winds twice).
    return abs(total - 2.0 * np.pi) < 1e-6


@njit(cache=True)
def csr_is_convex_ccw(offsets, verts, tol, out):
    """``out[i]`` = polygon i is convex and CCW within ``tol`` (m)."""
    for i in range(offsets.shape[0] - 1):
        out[i] = poly_is_convex_ccw(verts, offsets[i], offsets[i + 1], tol)


@njit(cache=True)
def ring_clean_mask(verts, s, e, eps, keep):
    """Mark in ``keep[s:e]`` the vertices of the ring ``verts[s:e]`` that stay
    after removing, repeatedly, a vertex within ``eps`` (m) of the next kept
    vertex or within ``eps`` of the line through its kept neighbours
    (collinear). Returns the number kept (stops at 2)."""
    n = e - s
    for k in range(s, e):
        keep[k] = True
    m = n
    changed = True
    while changed and m > 2:
        changed = False
        for k in range(s, e):
            if m <= 2:
                break
            if not keep[k]:
                continue
            kp = k - 1 if k > s else e - 1
            while not keep[kp]:
                kp = kp - 1 if kp > s else e - 1
            kn = k + 1 if k + 1 < e else s
            while not keep[kn]:
                kn = kn + 1 if kn + 1 < e else s
            dx = verts[kn, 0] - verts[k, 0]
            dy = verts[kn, 1] - verts[k, 1]
            if dx * dx + dy * dy <= eps * eps:
                keep[k] = False
                m -= 1
                changed = True
                continue
            lx = verts[kn, 0] - verts[kp, 0]
            ly = verts[kn, 1] - verts[kp, 1]
            ll = np.sqrt(lx * lx + ly * ly)
            ax = verts[k, 0] - verts[kp, 0]
            ay = verts[k, 1] - verts[kp, 1]
            if ll <= eps:
                # k is a spike between two coincident neighbours.
                if ax * ax + ay * ay <= eps * eps:
                    keep[k] = False
                    m -= 1
                    changed = True
                continue
            if abs(lx * ay - ly * ax) <= eps * ll:
                keep[k] = False
                m -= 1
                changed = True
    return m


@njit(cache=True)
def csr_clean_mask(offsets, verts, eps, keep, count_out):
    """``ring_clean_mask`` for every polygon; ``count_out[i]`` vertices kept."""
    for i in range(offsets.shape[0] - 1):
        count_out[i] = ring_clean_mask(verts, offsets[i], offsets[i + 1], eps, keep)


@njit(cache=True)
def csr_shared_edges(offsets, verts, pair_i, pair_j, tol, found, p0_out, p1_out):
    """Shared face of each candidate pair (pair_i[k], pair_j[k]) of convex CCW
    polygons with disjoint interiors.

    An edge a of i and an edge b of j form a face when both ends of b lie
    within ``tol`` (m) of the line of a, b runs opposite to a, and their
    overlap along a is longer than ``tol``. ``found[k]`` says whether the pair
    has a face; ``p0_out[k] -> p1_out[k]`` is the overlap, in the direction of
    i's boundary (i on its left). Each endpoint is a vertex of i when one lies
    within ``tol`` of it, else the vertex of j; several near-collinear edge
    pairs (vertices within tol of a line) are merged into one segment.
    """
    for k in range(pair_i.shape[0]):
        i = pair_i[k]
        j = pair_j[k]
        si = offsets[i]
        ni = offsets[i + 1] - si
        sj = offsets[j]
        nj = offsets[j + 1] - sj
        have = False
        bx0 = 0.0
        by0 = 0.0
        ux0 = 0.0
        uy0 = 0.0
        lo_t = 0.0
        hi_t = 0.0
        lox = 0.0
        loy = 0.0
        hix = 0.0
        hiy = 0.0
        for a in range(ni):
            a0 = si + a
            a1 = si + (a + 1 if a + 1 < ni else 0)
            ax0 = verts[a0, 0]
            ay0 = verts[a0, 1]
            dx = verts[a1, 0] - ax0
            dy = verts[a1, 1] - ay0
            la = np.sqrt(dx * dx + dy * dy)
            if la <= tol:
                continue
            ux = dx / la
            uy = dy / la
            for b in range(nj):
                b0 = sj + b
                b1 = sj + (b + 1 if b + 1 < nj else 0)
                d0 = ux * (verts[b0, 1] - ay0) - uy * (verts[b0, 0] - ax0)
                if abs(d0) > tol:
                    continue
                d1 = ux * (verts[b1, 1] - ay0) - uy * (verts[b1, 0] - ax0)
                if abs(d1) > tol:
                    continue
                t0 = ux * (verts[b0, 0] - ax0) + uy * (verts[b0, 1] - ay0)
                t1 = ux * (verts[b1, 0] - ax0) + uy * (verts[b1, 1] - ay0)
                if t0 - t1 <= tol:
                    continue  # not opposite, or too short
                # Overlap [lo, hi] along a; b runs from t0 down to t1.
                if t1 > tol:
                    lo = t1
                    px0 = verts[b1, 0]
                    py0 = verts[b1, 1]
                else:
                    lo = 0.0
                    px0 = ax0
                    py0 = ay0
                if t0 < la - tol:
                    hi = t0
                    px1 = verts[b0, 0]
                    py1 = verts[b0, 1]
                else:
                    hi = la
                    px1 = verts[a1, 0]
                    py1 = verts[a1, 1]
                if hi - lo <= tol:
                    continue
                if not have:
                    have = True
                    bx0 = ax0
                    by0 = ay0
                    ux0 = ux
                    uy0 = uy
                    lo_t = lo
                    hi_t = hi
                    lox = px0
                    loy = py0
                    hix = px1
                    hiy = py1
                else:
                    # Project onto the first face's line and extend.
                    tl = ux0 * (px0 - bx0) + uy0 * (py0 - by0)
                    th = ux0 * (px1 - bx0) + uy0 * (py1 - by0)
                    if tl < lo_t:
                        lo_t = tl
                        lox = px0
                        loy = py0
                    if th > hi_t:
                        hi_t = th
                        hix = px1
                        hiy = py1
        found[k] = have
        if have:
            p0_out[k, 0] = lox
            p0_out[k, 1] = loy
            p1_out[k, 0] = hix
            p1_out[k, 1] = hiy
