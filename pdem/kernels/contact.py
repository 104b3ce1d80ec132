"""Contact geometry of candidate floe pairs: GJK, then clipping, then eqs 7-13.

One kernel call handles every candidate pair of a step. Vertices are moved to
an origin at floe A's centroid before the geometry (precision: floes sit
~1e5 m from the basin origin while overlaps are metres wide); S_n, G_n and
the contact point are returned about the basin origin.
"""

import numpy as np
from numba import njit

from pdem.kernels.clip import clip_by_line, clip_convex, overlap_properties
from pdem.kernels.gjk import gjk_overlap
from pdem.kernels.sat import code_clearance, separating_edge

#: Number of float64 columns in a contact-geometry row (see ``pair_geometry``).
NCOL = 8
#: Column indices of a contact-geometry row.
AREA, SX, SY, GN, CPX, CPY, DVDT, VOL = range(NCOL)


@njit(cache=True)
def _load(offsets, verts, f, ox, oy, bx, by):
    """Copy floe f's world vertices into (bx, by) relative to (ox, oy); returns the count."""
    s = offsets[f]
    n = offsets[f + 1] - s
    for k in range(n):
        bx[k] = verts[s + k, 0] - ox
        by[k] = verts[s + k, 1] - oy
    return n


@njit(cache=True)
def clip_buffers(nbuf):
    """The two (x, y, edge tag) work buffers of clip_convex / clip_by_line."""
    return (np.empty(nbuf), np.empty(nbuf), np.empty(nbuf, dtype=np.int64),
            np.empty(nbuf), np.empty(nbuf), np.empty(nbuf, dtype=np.int64))


@njit(cache=True)
def max_vertex_count(offsets):
    """Largest vertex count of a CSR polygon set."""
    m = 0
    for f in range(offsets.shape[0] - 1):
        m = max(m, offsets[f + 1] - offsets[f])
    return m


@njit(cache=True)
def gjk_pairs(offsets, verts, x, y, pair_i, pair_j, npairs, hit):
    """hit[p] = 1 when GJK finds floes pair_i[p], pair_j[p] overlapping, else 0."""
    nmax = max_vertex_count(offsets)
    ax = np.empty(nmax)
    ay = np.empty(nmax)
    bx = np.empty(nmax)
    by = np.empty(nmax)
    nhit = 0
    for p in range(npairs):
        i = pair_i[p]
        j = pair_j[p]
        na = _load(offsets, verts, i, x[i], y[i], ax, ay)
        nb = _load(offsets, verts, j, x[i], y[i], bx, by)
        hit[p] = 1 if gjk_overlap(ax, ay, na, bx, by, nb) else 0
        nhit += hit[p]
    return nhit


@njit(cache=True)
def _apart_along_centres(ax, ay, na, bx, by, nb, dx, dy):
    """True when the line of centres d = (dx, dy) separates polygons A and B with a
    margin (max over A of v·d + 1e-9 |d|² < min over B of v·d): a sufficient test
    of no overlap (a separating axis) that costs one pass over the vertices, so
    GJK runs only for the pairs it cannot settle. Neither answer changes a contact."""
    return _centre_clearance(ax, ay, na, bx, by, nb, dx, dy) >= 0.0


@njit(cache=True)
def _centre_clearance(ax, ay, na, bx, by, nb, dx, dy):
    """The gap (m) between A's and B's shadows on the line of centres d = (dx, dy)
    when _apart_along_centres holds (a lower bound of their distance), else -1."""
    amax = -1e300
    for k in range(na):
        amax = max(amax, ax[k] * dx + ay[k] * dy)
    bmin = 1e300
    for k in range(nb):
        bmin = min(bmin, bx[k] * dx + by[k] * dy)
    dd = dx * dx + dy * dy
    return (bmin - amax) / np.sqrt(dd) if amax + 1e-9 * dd < bmin else -1.0


#: A pair is skipped by its motion bound (pair_geometry's slack) only while the gap
#: left exceeds this fraction of the two floes' bounding radii, twice (the margin is
#: part of each floe's moved, when the gap was found and now): far above the rounding
#: of the tests (1e-9 of a radius), of the world vertices and of float32, far below
#: the gaps the Verlet skin holds (a few per cent of a radius).
MOTION_MARGIN = 1e-4


@njit(cache=True)
def pair_geometry(
    offsets, verts, x, y, u, v, omega, h, pair_i, pair_j, npairs, use_gjk, out, overlap_count,
    known=None, seam_x=None, seam_y=None, sep_in=None, sep_out=None, radius=None,
    compact=False, listed_i=None, listed_j=None, slack=None, moved=None,
):
    """Contact geometry of each candidate pair (i = A, j = B); returns the number in contact.

    offsets, verts: CSR world vertices (m); x, y: centroids (m); u, v (m/s),
    omega (rad/s): rigid velocities; h: thickness (m). use_gjk: run the GJK
    test before clipping (after a one-pass separating-axis test along the line of
    centres), except for pairs with known[p] != 0 (in contact at the last step,
    so GJK would only confirm it; None: no such pairs). out[p, :]
    receives (a_c m^2, S_x m^2, S_y m^2, G_n m^3, contact point x, y m,
    dV_c/dt m^3/s, V_c m^3); a pair without positive overlap gets a zero row and
    overlap_count[p] = 0, otherwise the overlap polygon's vertex count.
    seam_x, seam_y (m; None: none): B's shift into A's frame across a periodic seam
    (pdem.periodic): B is taken at its position plus the shift.
    sep_in, sep_out, radius (None: off): temporal coherence. sep_in[p] is an edge
    (pdem.kernels.sat.separating_edge's code) that separated the pair at the last step,
    or -1; when it still separates them the pair is skipped with no GJK. sep_out[p]
    receives the edge that separates them now, for the pairs GJK finds apart (-1 for
    the others); radius (m): the floes' bounding radii, the tests' length scale. A pair
    is skipped only on a separating axis, so the rows do not depend on sep_in.
    compact: out holds only the contacts' rows, in candidate order (row k: the k-th pair
    with overlap_count > 0), as many as fit; the count returned may exceed out's rows,
    and then the caller calls again with room for them (the same rows: nothing here
    depends on an earlier call).
    listed_i, listed_j, slack, moved (None: off; with sep_in, sep_out, no seam): a
    motion bound over a Verlet list (pdem.contact.VerletList): the pairs are a
    subsequence of the listed pairs (listed_i[q], listed_j[q]), whose entry q is found
    by walking the list along; moved[f] (float32, m): how far any point of floe f can
    have moved since the list's build (centroid displacement + radius × turn), plus
    MOTION_MARGIN × its radius (pdem.kernels.broadphase.moved_since); slack[q]
    (float32, m): the pair's gap when last found apart (a separating edge's clearance,
    or the shadows' gap on the line of centres), less both floes' moved then, or -1.
    While slack exceeds moved[i] + moved[j], the pair is still apart (by 2
    MOTION_MARGIN (r_i + r_j)) and is skipped with no vertex read (sep_out[p] =
    sep_in[p]); its row is the zero row the tests would give, so the rows do not
    depend on slack either. Pairs that are not a subsequence of the list raise.
    """
    nmax = max_vertex_count(offsets)
    nbuf = 2 * nmax + 1
    ax = np.empty(nmax)
    ay = np.empty(nmax)
    bx = np.empty(nmax)
    by = np.empty(nmax)
    px, py, pt, qx, qy, qt = clip_buffers(nbuf)
    ncontact = 0
    last_i = -1  # A's vertices are loaded once for its run of pairs (pairs sorted by A)
    na = 0
    room = out.shape[0]
    q = 0  # the pair's entry in the list (motion bound)
    for p in range(npairs):
        if not compact:
            for c in range(NCOL):
                out[p, c] = 0.0
        overlap_count[p] = 0
        i = pair_i[p]
        j = pair_j[p]
        if slack is not None:
            while q < listed_i.shape[0] and (listed_i[q] != i or listed_j[q] != j):
                q += 1
            if q == listed_i.shape[0]:
                raise ValueError("pair_geometry: the pairs are not a subsequence of the list")
            if slack[q] > moved[i] + moved[j]:
                sep_out[p] = sep_in[p]
                continue
            slack[q] = -1.0  # unless found apart below
        ox = x[i]
        oy = y[i]
        # B's vertices about A's centroid; across a periodic seam about A's centroid
        # moved into B's frame (ox - shift), the same as B moved into A's
        oxb = ox
        oyb = oy
        if seam_x is not None:
            oxb = ox - seam_x[p]
            oyb = oy - seam_y[p]
        if i != last_i:
            na = _load(offsets, verts, i, ox, oy, ax, ay)
            last_i = i
        nb = _load(offsets, verts, j, oxb, oyb, bx, by)
        skip = known is not None and known[p] != 0
        if sep_out is not None:
            sep_out[p] = -1
            code = sep_in[p]
            if code >= 0:
                gap = code_clearance(ax, ay, na, bx, by, nb, code, radius[i])
                if gap >= 0.0:
                    sep_out[p] = code
                    if slack is not None:
                        slack[q] = gap - moved[i] - moved[j]
                    continue
        if use_gjk and not skip:
            gap = _centre_clearance(ax, ay, na, bx, by, nb, x[j] - oxb, y[j] - oyb)
            if gap >= 0.0:
                if slack is not None:
                    slack[q] = gap - moved[i] - moved[j]
                continue
        if use_gjk and not skip and not gjk_overlap(ax, ay, na, bx, by, nb):
            if sep_out is not None:
                code = separating_edge(ax, ay, na, bx, by, nb, radius[i])
                sep_out[p] = code
                if slack is not None and code >= 0:
                    gap = code_clearance(ax, ay, na, bx, by, nb, code, radius[i])
                    slack[q] = gap - moved[i] - moved[j]
            continue
        m = clip_convex(ax, ay, na, bx, by, nb, px, py, pt, qx, qy, qt)
        if m == 0:
            continue
        hc = min(h[i], h[j])
        area, sx, sy, g, cenx, ceny, rate = overlap_properties(
            px, py, pt, m, na, hc, u[i], v[i], omega[i], 0.0, 0.0,
            u[j], v[j], omega[j], x[j] - oxb, y[j] - oyb,
        )
        if area <= 0.0:
            continue
        if not compact:
            _store(out, p, area, sx, sy, g, cenx, ceny, rate, hc, ox, oy)
        elif ncontact < room:
            _store(out, ncontact, area, sx, sy, g, cenx, ceny, rate, hc, ox, oy)
        overlap_count[p] = m
        ncontact += 1
    return ncontact


@njit(cache=True)
def _store(out, p, area, sx, sy, g, cenx, ceny, rate, hc, ox, oy):
    """Write one contact row (module layout) from quantities about the local origin (ox, oy)."""
    ss = sx * sx + sy * sy
    # Line of action {r : r × S = G} (eq 9); the contact point is the point
    # of that line nearest the overlap centroid (the paper's free λ).
    if ss > 0.0:
        lx = g * sy / ss
        ly = -g * sx / ss
        t = ((cenx - lx) * sx + (ceny - ly) * sy) / ss
        cpx = lx + t * sx
        cpy = ly + t * sy
    else:
        cpx = cenx
        cpy = ceny
    out[p, AREA] = area
    out[p, SX] = sx
    out[p, SY] = sy
    out[p, GN] = g + ox * sy - oy * sx  # moment about the basin origin
    out[p, CPX] = cpx + ox
    out[p, CPY] = cpy + oy
    out[p, DVDT] = rate
    out[p, VOL] = area * hc


@njit(cache=True)
def wall_geometry(offsets, verts, x, y, u, v, omega, h, wall_px, wall_py, wall_nx, wall_ny,
                  wall_u, wall_v, floe, wall, npairs, out, overlap_count):
    """Contact geometry of floe ``floe[p]`` (A) with the half-plane wall ``wall[p]`` (B).

    A wall is the region (r - p)·n >= 0 beyond the line through p = (wall_px,
    wall_py) (m) with unit normal n = (wall_nx, wall_ny) pointing out of the
    basin; (wall_u, wall_v) (m/s): its velocity. Rows as in ``pair_geometry``; S_n
    points from the floe into the wall and dV_c/dt comes from the floe's motion
    relative to the wall's.
    Returns the number of floes in contact with a wall.
    """
    nmax = max_vertex_count(offsets)
    nbuf = nmax + 2
    px, py, pt, qx, qy, qt = clip_buffers(nbuf)
    ncontact = 0
    for p in range(npairs):
        for c in range(NCOL):
            out[p, c] = 0.0
        overlap_count[p] = 0
        f = floe[p]
        w = wall[p]
        ox = x[f]
        oy = y[f]
        na = _load(offsets, verts, f, ox, oy, px, py)
        for k in range(na):
            pt[k] = k
        # Keep the left side of the line directed along (n_y, -n_x): the wall side.
        m = clip_by_line(px, py, pt, na, wall_px[w] - ox, wall_py[w] - oy,
                         wall_ny[w], -wall_nx[w], na, qx, qy, qt)
        if m == 0:
            continue
        area, sx, sy, g, cenx, ceny, rate = overlap_properties(
            px, py, pt, m, na, h[f], u[f], v[f], omega[f], 0.0, 0.0, wall_u[w], wall_v[w],
            0.0, 0.0, 0.0,
        )
        if area <= 0.0:
            continue
        _store(out, p, area, sx, sy, g, cenx, ceny, rate, h[f], ox, oy)
        overlap_count[p] = m
        ncontact += 1
    return ncontact


@njit(cache=True)
def clip_pair(axy, bxy, out_xy, out_tag):
    """Overlap polygon of two single polygons (n, 2) arrays; returns its vertex count."""
    na = axy.shape[0]
    nb = bxy.shape[0]
    nbuf = na + nb + 1
    px, py, pt, qx, qy, qt = clip_buffers(nbuf)
    ax = axy[:, 0].copy()
    ay = axy[:, 1].copy()
    bx = bxy[:, 0].copy()
    by = bxy[:, 1].copy()
    m = clip_convex(ax, ay, na, bx, by, nb, px, py, pt, qx, qy, qt)
    for k in range(m):
        out_xy[k, 0] = px[k]
        out_xy[k, 1] = py[k]
        out_tag[k] = pt[k]
    return m
