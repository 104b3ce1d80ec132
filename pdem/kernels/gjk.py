"""Mid phase: 2-D GJK overlap test for two convex polygons (paper §2.2).

Gilbert–Johnson–Keerthi on the Minkowski difference D = A - B: the polygons
overlap iff the origin lies in D. Each iteration takes the support point w of
D in the direction -v, where v is the point of the current simplex closest to
the origin; if v·w > 0, -v is a separating axis and the answer is no. The
answer within ~1e-12 of touching (relative to the polygon size) may go either
way; the clipping stage then finds a zero or tiny overlap.
"""

from numba import njit


@njit(cache=True)
def _support(px, py, n, dx, dy):
    """Index of the vertex of polygon (px, py)[:n] farthest along (dx, dy)."""
    best = px[0] * dx + py[0] * dy
    k = 0
    for i in range(1, n):
        d = px[i] * dx + py[i] * dy
        if d > best:
            best = d
            k = i
    return k


@njit(cache=True)
def gjk_overlap(ax, ay, na, bx, by, nb):
    """True when convex polygons A = (ax, ay)[:na] and B = (bx, by)[:nb] overlap.

    Vertices in metres, best given relative to a nearby origin for precision.
    """
    # Start from the direction between the vertex means.
    dx = 0.0
    dy = 0.0
    for i in range(na):
        dx += ax[i] / na
        dy += ay[i] / na
    for i in range(nb):
        dx -= bx[i] / nb
        dy -= by[i] / nb
    if dx == 0.0 and dy == 0.0:
        dx = 1.0
    ia = _support(ax, ay, na, dx, dy)
    ib = _support(bx, by, nb, -dx, -dy)
    # Simplex points s0 (oldest) .. s{k-1}; at most three.
    s0x = ax[ia] - bx[ib]
    s0y = ay[ia] - by[ib]
    s1x = 0.0
    s1y = 0.0
    k = 1
    vx = s0x
    vy = s0y
    scale = 0.0
    for i in range(na):
        scale = max(scale, abs(ax[i]), abs(ay[i]))
    for i in range(nb):
        scale = max(scale, abs(bx[i]), abs(by[i]))
    tiny = (1e-14 * scale) ** 2
    for _ in range(na + nb + 8):
        vv = vx * vx + vy * vy
        if vv <= tiny:
            return True
        ia = _support(ax, ay, na, -vx, -vy)
        ib = _support(bx, by, nb, vx, vy)
        wx = ax[ia] - bx[ib]
        wy = ay[ia] - by[ib]
        vw = vx * wx + vy * wy
        if vw > 0.0:
            return False  # -v separates the origin from D
        if vv - vw <= 1e-12 * vv:
            return True  # no progress: the origin is on D's boundary (touching)
        if k == 1:
            # Segment s0 -> w.
            ex = wx - s0x
            ey = wy - s0y
            t = -(s0x * ex + s0y * ey) / (ex * ex + ey * ey)
            if t <= 0.0:
                vx, vy = s0x, s0y
            elif t >= 1.0:
                s0x, s0y = wx, wy
                vx, vy = wx, wy
            else:
                s1x, s1y = wx, wy
                k = 2
                vx = s0x + t * ex
                vy = s0y + t * ey
        else:
            # Triangle a = s0, b = s1, c = w: closest point to the origin
            # by Voronoi regions (Ericson, Real-Time Collision Detection §5.1.5).
            ax_, ay_ = s0x, s0y
            bx_, by_ = s1x, s1y
            cx_, cy_ = wx, wy
            abx = bx_ - ax_
            aby = by_ - ay_
            acx = cx_ - ax_
            acy = cy_ - ay_
            d1 = -(abx * ax_ + aby * ay_)
            d2 = -(acx * ax_ + acy * ay_)
            d3 = -(abx * bx_ + aby * by_)
            d4 = -(acx * bx_ + acy * by_)
            d5 = -(abx * cx_ + aby * cy_)
            d6 = -(acx * cx_ + acy * cy_)
            va = d3 * d6 - d5 * d4
            vb = d5 * d2 - d1 * d6
            vc = d1 * d4 - d3 * d2
            if d1 <= 0.0 and d2 <= 0.0:
                k = 1
                vx, vy = ax_, ay_
            elif d3 >= 0.0 and d4 <= d3:
                k = 1
                s0x, s0y = bx_, by_
                vx, vy = bx_, by_
            elif vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
                t = d1 / (d1 - d3)
                k = 2
                vx = ax_ + t * abx
                vy = ay_ + t * aby
            elif d6 >= 0.0 and d5 <= d6:
                k = 1
                s0x, s0y = cx_, cy_
                vx, vy = cx_, cy_
            elif vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
                t = d2 / (d2 - d6)
                k = 2
                s1x, s1y = cx_, cy_
                vx = ax_ + t * acx
                vy = ay_ + t * acy
            elif va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
                t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
                k = 2
                s0x, s0y = bx_, by_
                s1x, s1y = cx_, cy_
                vx = bx_ + t * (cx_ - bx_)
                vy = by_ + t * (cy_ - by_)
            else:
                return True  # the origin is inside the triangle
    return True  # not separated after the iteration cap: let clipping decide
