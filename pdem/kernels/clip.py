"""Narrow phase: exact convex clipping and the contact quantities of a prism pair.

``clip_convex`` intersects convex polygon A with convex polygon B
(Sutherland–Hodgman, A clipped by each edge line of B) and tags every edge of
the overlap polygon with the floe boundary it lies on: tag k < na for A's edge
k, tag na + b for B's edge b. Edges of A that coincide with an edge of B keep
A's tag (A is the floe with the smaller global id in the simulation, so the
choice is canonical).

``overlap_properties`` turns the tagged overlap polygon into the quantities of
the energy-conserving contact theory for two prisms (paper eqs 7-13), all in
the coordinates the polygons were given in (m):

- a_c, the overlap area (m^2), and V_c = a_c min(h_A, h_B) (eq 11, m^3);
- S_n = h Σ_{edges on A} n_e l_e (eqs 7/12 for a prism, m^2): the outward
  normals of the overlap polygon along A's boundary, pointing from A into B;
  dV_c/dx_B = -dV_c/dx_A = -S_n;
- G_n = h Σ_{edges on A} ∫ x × n dl = -(h/2) Σ (|q|^2 - |p|^2) (eqs 10/13,
  m^3): the moment of S_n about the origin, so the line of action of the
  normal force is {x : x × S_n = G_n};
- dV_c/dt from the rigid velocities (u, v, ω) of both floes on their own
  boundary edges (m^3/s): h Σ_{edges of F} ∫ (u_F + ω_F k × (x - c_F))·n dl.
"""

from numba import njit


@njit(cache=True)
def _clip_into(px, py, pt, m, ox, oy, ex, ey, tag, qx, qy, qt):
    """The cut of polygon p (m vertices, edge tags pt) to the left of the line through
    (ox, oy) along (ex, ey), written to q (p is left as it was; the new edge on the
    line tagged ``tag``); returns the vertex count of q (which may be below 3), or -1
    when every vertex of p is on the kept side (the cut changes nothing: p is the
    result)."""
    mq = 0
    nout = 0
    d0 = ex * (py[0] - oy) - ey * (px[0] - ox)
    dk = d0
    for k in range(m):
        k1 = k + 1 if k + 1 < m else 0
        dk1 = d0 if k1 == 0 else ex * (py[k1] - oy) - ey * (px[k1] - ox)
        if dk >= 0.0:
            qx[mq] = px[k]
            qy[mq] = py[k]
            qt[mq] = pt[k]
            mq += 1
            if dk1 < 0.0:
                t = dk / (dk - dk1)
                if t > 0.0:
                    qx[mq] = px[k] + t * (px[k1] - px[k])
                    qy[mq] = py[k] + t * (py[k1] - py[k])
                    qt[mq] = tag
                    mq += 1
                else:
                    qt[mq - 1] = tag
        else:
            nout += 1
            if dk1 >= 0.0:
                t = dk / (dk - dk1)
                if t < 1.0:
                    qx[mq] = px[k] + t * (px[k1] - px[k])
                    qy[mq] = py[k] + t * (py[k1] - py[k])
                    qt[mq] = pt[k]
                    mq += 1
        dk = dk1
    return -1 if nout == 0 else mq


@njit(cache=True)
def clip_by_line(px, py, pt, m, ox, oy, ex, ey, tag, qx, qy, qt):
    """Clip polygon p (m vertices, edge tags pt) to the left of the line through
    (ox, oy) along (ex, ey); the result (with the new edge on the line tagged
    ``tag``) replaces p. Returns its vertex count (0 when fewer than 3 remain).
    """
    mq = _clip_into(px, py, pt, m, ox, oy, ex, ey, tag, qx, qy, qt)
    if mq == -1:  # every vertex on the kept side: p is the result
        return m if m >= 3 else 0
    for k in range(mq):
        px[k] = qx[k]
        py[k] = qy[k]
        pt[k] = qt[k]
    return mq if mq >= 3 else 0


@njit(cache=True)
def clip_convex(ax, ay, na, bx, by, nb, px, py, pt, qx, qy, qt):
    """Overlap polygon of convex CCW polygons A and B; returns its vertex count m.

    px, py, pt / qx, qy, qt: two work buffers of length >= na + nb + 1; the
    overlap polygon (CCW) ends in buffer p: vertex k in (px[k], py[k]) and
    pt[k] the tag of edge k -> k+1. m == 0 means no overlap of positive area.

    Sutherland–Hodgman, A clipped by each edge line of B in turn, with the same
    arithmetic as clip_by_line (so the same bits), but an edge line that leaves
    every vertex of the polygon inside changes nothing and is skipped: decided first
    from A's bounding disc about its vertex mean (c, R), with a margin far above
    rounding (the polygon stays inside A's disc), else by the cut's own signs (the
    result then stays in its buffer); the two buffers take turns instead of copying back.
    """
    m = na
    cx = 0.0
    cy = 0.0
    for k in range(na):
        px[k] = ax[k]
        py[k] = ay[k]
        pt[k] = k
        cx += ax[k]
        cy += ay[k]
    cx /= na
    cy /= na
    r2 = 0.0
    for k in range(na):
        r2 = max(r2, (ax[k] - cx) * (ax[k] - cx) + (ay[k] - cy) * (ay[k] - cy))
    # disc radius with slack for the rounding of the cuts and of the signs
    rho0 = r2 ** 0.5 * (1.0 + 1e-9) + 1e-13 * (abs(cx) + abs(cy))
    in_p = True  # the polygon is in buffer p (else in q)
    for b in range(nb):
        b1 = b + 1 if b + 1 < nb else 0
        ox = bx[b]
        oy = by[b]
        ex = bx[b1] - ox
        ey = by[b1] - oy
        # signed distance of c from the edge line, times |e|
        dc = ex * (cy - oy) - ey * (cx - ox)
        rho = rho0 + 1e-9 * (abs(cx - ox) + abs(cy - oy))
        if dc * dc > (ex * ex + ey * ey) * rho * rho:
            if dc > 0.0:
                continue  # the disc, so the polygon, is on the kept side
            return 0  # ... on the other side: no overlap
        if in_p:
            mq = _clip_into(px, py, pt, m, ox, oy, ex, ey, na + b, qx, qy, qt)
        else:
            mq = _clip_into(qx, qy, qt, m, ox, oy, ex, ey, na + b, px, py, pt)
        if mq == -1:
            continue  # every vertex kept: the polygon stays where it is
        if mq < 3:
            return 0
        m = mq
        in_p = not in_p
    if not in_p:
        for k in range(m):
            px[k] = qx[k]
            py[k] = qy[k]
            pt[k] = qt[k]
    return m


@njit(cache=True)
def polygon_area(px, py, m):
    """Signed area (m^2) of polygon (px, py)[:m] by the shoelace formula."""
    s = 0.0
    for k in range(m):
        k1 = k + 1 if k + 1 < m else 0
        s += (px[k] - px[0]) * (py[k1] - py[0]) - (px[k1] - px[0]) * (py[k] - py[0])
    return 0.5 * s


@njit(cache=True)
def overlap_properties(px, py, pt, m, na, h, ua, va, wa, cax, cay, ub, vb, wb, cbx, cby):
    """Contact quantities of the tagged overlap polygon (see module docstring).

    h: the contact height min(h_A, h_B) (m); (u, v, w): rigid velocity (m/s)
    and spin (rad/s) of floes A and B about their centroids (c_x, c_y) (m).
    Returns (a_c, s_x, s_y, g, centroid_x, centroid_y, dV/dt).
    """
    area2 = 0.0
    cx6 = 0.0
    cy6 = 0.0
    sx = 0.0
    sy = 0.0
    g = 0.0
    rate = 0.0
    sabs = 0.0
    ox = px[0]
    oy = py[0]
    for k in range(m):
        k1 = k + 1 if k + 1 < m else 0
        p0x = px[k]
        p0y = py[k]
        p1x = px[k1]
        p1y = py[k1]
        cr = (p0x - ox) * (p1y - oy) - (p1x - ox) * (p0y - oy)
        area2 += cr
        cx6 += (p0x + p1x - 2.0 * ox) * cr
        cy6 += (p0y + p1y - 2.0 * oy) * cr
        # Outward normal times length of a CCW edge: (dy, -dx).
        nx = p1y - p0y
        ny = -(p1x - p0x)
        if pt[k] < na:
            sabs += abs(nx) + abs(ny)
            sx += nx
            sy += ny
            g -= 0.5 * ((p1x * p1x + p1y * p1y) - (p0x * p0x + p0y * p0y))
            u, v, w, cx, cy = ua, va, wa, cax, cay
        else:
            u, v, w, cx, cy = ub, vb, wb, cbx, cby
        # ∫ (u + w k×(x-c))·n dl = u·N + w ∫ (x-c)×n dl, the latter -(|q-c|^2-|p-c|^2)/2.
        r1 = (p1x - cx) * (p1x - cx) + (p1y - cy) * (p1y - cy)
        r0 = (p0x - cx) * (p0x - cx) + (p0y - cy) * (p0y - cy)
        rate += u * nx + v * ny - 0.5 * w * (r1 - r0)
    area = 0.5 * area2
    if area2 != 0.0:
        cenx = ox + cx6 / (3.0 * area2)
        ceny = oy + cy6 / (3.0 * area2)
    else:
        cenx = ox
        ceny = oy
    # A floe nested in the other has S_n = 0 up to rounding: make it exact.
    if sx * sx + sy * sy <= (1e-12 * sabs) ** 2:
        sx = 0.0
        sy = 0.0
        g = 0.0
    return area, h * sx, h * sy, h * g, cenx, ceny, h * rate
