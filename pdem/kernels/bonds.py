"""Freeze–fracture bonds (paper §2.4, eqs 17–19): corner stresses, forces, fracture.

A bond joins floes A < B (global ids) along a frozen face. Its row (columns
below, one float64 row per bond, as in pdem.pairs) holds the face's two ends in
each floe's body frame, the face normal (A → B) in each body frame, L (sum of
both centroid-to-face distances, m), the face length (m), the thickness h (m)
and the intact corners at each end. In this planar model the top and bottom
corners of an end see the same displacement, so they break together: an end
holds 2 intact corners or none, and a bond fails (fewer than two intact
corners) when both ends have broken.
"""

import math

from numba import njit

from pdem.kernels.contact import CPX, CPY
from pdem.kernels.forces import FX, FY

#: Columns of a bond row.
BOND_COLUMNS = ("bond_id", "vertex_0", "vertex_1",
                "ax0", "ay0", "ax1", "ay1", "bx0", "by0", "bx1", "by1",
                "nax", "nay", "nbx", "nby", "lever", "length", "thickness",
                "intact_0", "intact_1", "strength")
NBCOL = len(BOND_COLUMNS)
(BID, BV0, BV1, AX0, AY0, AX1, AY1, BX0, BY0, BX1, BY1, NAX, NAY, NBX, NBY, LEVER, LENGTH,
 THICK, INT0, INT1, STRENGTH) = range(NBCOL)

#: Columns of the per-bond output row of bond_forces.
NBOUT = 6
SIG_N, SIG_S, FAILED, BROKE_END, ENERGY, BDTC = range(NBOUT)


@njit(cache=True)
def headings(theta, n, cos_t, sin_t):
    """cos_t[i], sin_t[i] = cos, sin of the heading theta[i] (rad), for i < n."""
    for i in range(n):
        cos_t[i] = math.cos(theta[i])
        sin_t[i] = math.sin(theta[i])


@njit(cache=True)
def locate_dense(lookup, size, keys, nkeys, out):
    """out[k] = lookup[keys[k]] (the local index of gid keys[k], -1 when absent) for
    keys below size, else -1: O(1) per key with the dense gid map of the view."""
    for k in range(nkeys):
        g = keys[k]
        out[k] = lookup[g] if 0 <= g < size else -1


@njit(cache=True)
def prune_rows(ia, ib, n, owned, keep):
    """keep[k] = both floes of row k are local and one is owned. Returns (kept, the
    first row with an owned floe whose partner is missing, or -1)."""
    kept = 0
    orphan = -1
    for k in range(n):
        a = ia[k]
        b = ib[k]
        mine = (a >= 0 and owned[a] != 0) or (b >= 0 and owned[b] != 0)
        keep[k] = mine and a >= 0 and b >= 0
        if keep[k]:
            ia[kept] = a
            ib[kept] = b
            kept += 1
        elif mine and orphan < 0:
            orphan = k
    return kept, orphan


@njit(cache=True)
def summarize_bonds(res, n, ia, owned, scale, sigma_n):
    """Over the n result rows (floe A owned for the counts): (failed this step,
    intact, the largest <σ_n> s/σ̄_n, the smallest critical step (all rows, s),
    whether any row failed)."""
    failed = 0
    intact = 0
    ratio = 0.0
    dtc = 1e300
    any_failed = False
    for k in range(n):
        dtc = min(dtc, res[k, BDTC])
        f = res[k, FAILED] != 0.0
        any_failed = any_failed or f
        if owned[ia[k]] == 0:
            continue
        if f:
            failed += 1
        else:
            intact += 1
        ratio = max(ratio, max(res[k, SIG_N], 0.0) * scale / sigma_n)
    return failed, intact, ratio, dtc, any_failed


@njit(cache=True)
def _end_midpoint(st, p, e, a, b, xa, ya, xb, yb, ca, sa, cb, sb, shift_x, shift_y):
    """The point (m) midway between end e of bond p's face on floe A and on floe B, as
    bond_forces computes it (A at (xa, ya) with heading (ca, sa), B at (xb, yb))."""
    ax = st[p, AX0 + 2 * e] - shift_x[a]
    ay = st[p, AY0 + 2 * e] - shift_y[a]
    bx = st[p, BX0 + 2 * e] - shift_x[b]
    by = st[p, BY0 + 2 * e] - shift_y[b]
    pax = xa + ca * ax - sa * ay
    pay = ya + sa * ax + ca * ay
    pbx = xb + cb * bx - sb * by
    pby = yb + sb * bx + cb * by
    return 0.5 * (pax + pbx), 0.5 * (pay + pby)


@njit(cache=True)
def bond_forces(st, n, ia, ib, x, y, cos_t, sin_t, shift_x, shift_y, u, v, omega, mass,
                inertia, e_n, e_s, sigma_n, cohesion, tan_theta, sigma_c, stress_mode, scale,
                damping, dt, fout, pout, res, seam_x=None, seam_y=None):
    """Stresses (17)–(18), fracture (19) and forces of the n bonds st[:n] between
    local floes ia[p] (A) and ib[p] (B); cos_t, sin_t: the floes' headings (headings);
    shift_x, shift_y: each floe's centroid in its build-time body frame (m), in which
    the bond's face ends are kept (zero unless ridging moved ice into the floe,
    pdem.ridging).

    e_n = E(1-ν)/((1+ν)(1-2ν)), e_s = E/(2(1+ν)) (Pa); sigma_n (Pa) the normal
    strength; shear strength σ̄_s = C − tanθ·σ̄_n (stress_mode 0, the paper's
    formula) or C − tanθ·σ_n with the corner's current normal stress (stress_mode
    1, Mohr–Coulomb); sigma_c (Pa; 0: none, the paper) the compressive strength: an
    end, intact or broken, whose compression s·(−σ_n) reaches sigma_c × its strength
    factor crushes the face and the whole bond fails (both ends), so that the pair
    meets by contact;
    scale multiplies the stresses in the test (bond.stress_scale);
    damping: ratio ζ of critical damping of each end's spring, c = 2ζ√(k/inv_m);
    dt (s): the step, for the dashpot's exact-decay form (below).

    Each end that meets (19) loses its corners (st intact columns updated); the
    intact ends then act. A bond failed at an earlier step gets its rows (zero force,
    the face midpoints, FAILED 1) without the rest. fout[2p + e, FX:FY+1] is the force
    (N) on B at end e (A gets the opposite), applied at pout[2p + e, CPX:CPY+1] (m). res[p]: SIG_N,
    SIG_S the largest tensile and shear corner stress (Pa, unscaled), FAILED 1 when
    the bond fails this step, BROKE_END the ends broken this step, ENERGY its elastic
    energy (J), BDTC its critical time step (s).
    seam_x, seam_y (m; None: none): per bond, B's shift into A's frame across a
    periodic seam (pdem.periodic); the face points are then in A's frame.
    """
    for p in range(n):
        a = ia[p]
        b = ib[p]
        xb = x[b]
        yb = y[b]
        if seam_x is not None:
            xb = x[b] + seam_x[p]
            yb = y[b] + seam_y[p]
        ca = cos_t[a]
        sa = sin_t[a]
        cb = cos_t[b]
        sb = sin_t[b]
        if st[p, INT0] <= 0.0 and st[p, INT1] <= 0.0:  # failed at an earlier step
            for e in range(2):
                r = 2 * p + e
                pout[r, CPX], pout[r, CPY] = _end_midpoint(
                    st, p, e, a, b, x[a], y[a], xb, yb, ca, sa, cb, sb, shift_x, shift_y)
                fout[r, FX] = 0.0
                fout[r, FY] = 0.0
            res[p, SIG_N] = 0.0
            res[p, SIG_S] = 0.0
            res[p, BROKE_END] = 0.0
            res[p, ENERGY] = 0.0
            res[p, FAILED] = 1.0
            res[p, BDTC] = 1e300
            continue
        nx = ca * st[p, NAX] - sa * st[p, NAY] + cb * st[p, NBX] - sb * st[p, NBY]
        ny = sa * st[p, NAX] + ca * st[p, NAY] + sb * st[p, NBX] + cb * st[p, NBY]
        nn = (nx * nx + ny * ny) ** 0.5
        nx /= nn
        ny /= nn
        tx = -ny
        ty = nx
        lev = st[p, LEVER]
        area_end = 0.5 * st[p, LENGTH] * st[p, THICK]  # two corners of len*h/4 each
        kn = e_n * area_end / lev
        ks = e_s * area_end / lev
        inv_m = 1.0 / mass[a] + 1.0 / mass[b]
        res[p, SIG_N] = 0.0
        res[p, SIG_S] = 0.0
        res[p, BROKE_END] = 0.0
        res[p, ENERGY] = 0.0
        arm = 0.0
        broke = 0
        crushed = False
        dn0 = 0.0
        dn1 = 0.0
        ds0 = 0.0
        ds1 = 0.0
        for e in range(2):
            ax = st[p, AX0 + 2 * e] - shift_x[a]
            ay = st[p, AY0 + 2 * e] - shift_y[a]
            bx = st[p, BX0 + 2 * e] - shift_x[b]
            by = st[p, BY0 + 2 * e] - shift_y[b]
            pax = x[a] + ca * ax - sa * ay
            pay = y[a] + sa * ax + ca * ay
            pbx = xb + cb * bx - sb * by
            pby = yb + sb * bx + cb * by
            dx = pbx - pax
            dy = pby - pay
            dn = dx * nx + dy * ny
            ds = dx * tx + dy * ty
            if e == 0:
                dn0 = dn
                ds0 = ds
            else:
                dn1 = dn
                ds1 = ds
            cx = 0.5 * (pax + pbx)
            cy = 0.5 * (pay + pby)
            pout[2 * p + e, CPX] = cx
            pout[2 * p + e, CPY] = cy
            arm = max(arm, ((cx - x[a]) ** 2 + (cy - y[a]) ** 2) / inertia[a]
                      + ((cx - xb) ** 2 + (cy - yb) ** 2) / inertia[b])
            sig_n = e_n * dn / lev  # eq (17), tension > 0
            # bond.compressive_strength: an end pressed past it crushes the face, a broken
            # end's too (a bond hinged on its last end would let its pair turn into itself)
            crush = sigma_c > 0.0 and -sig_n * scale >= sigma_c * st[p, STRENGTH]
            if st[p, INT0 + e] <= 0.0:
                crushed = crushed or crush
                continue
            sig_s = e_s * ds / lev  # eq (18)
            res[p, SIG_N] = max(res[p, SIG_N], sig_n)
            res[p, SIG_S] = max(res[p, SIG_S], abs(sig_s))
            t_n = max(sig_n, 0.0) * scale  # Macaulay bracket
            sn_b = sigma_n * st[p, STRENGTH]  # this bond's strengths (bond.weibull_modulus)
            s_bar = cohesion * st[p, STRENGTH] - tan_theta * (
                sn_b if stress_mode == 0 else sig_n * scale)
            crit = (t_n / sn_b) ** 2
            if s_bar > 0.0:
                crit += (abs(sig_s) * scale / s_bar) ** 2
            elif sig_s != 0.0:
                crit = 1.0
            if crit >= 1.0:  # eq (19)
                st[p, INT0 + e] = 0.0
                broke += 1
            elif crush:
                crushed = True
        if crushed:
            for e in range(2):
                if st[p, INT0 + e] > 0.0:
                    st[p, INT0 + e] = 0.0
                    broke += 1
        res[p, BROKE_END] = broke
        failed = st[p, INT0] <= 0.0 and st[p, INT1] <= 0.0
        res[p, FAILED] = 1.0 if failed else 0.0
        inv_m += arm
        c_d = 2.0 * damping * ((kn if kn > ks else ks) / inv_m) ** 0.5
        # Exact decay per step (docs/model.md §8, Damping): with g = c_d inv_m dt (inv_m
        # of the end's fastest motion) the dashpot acts as c_d (1 - e^-g)/g, so one
        # step removes at most the fraction 1 - e^-g of that motion's velocity, what
        # the dashpot removes over dt, never more (an explicit dashpot removes g).
        g = c_d * inv_m * dt
        if g > 1e-9:
            c_d *= (1.0 - math.exp(-g)) / g
        for e in range(2):
            r = 2 * p + e
            fout[r, FX] = 0.0
            fout[r, FY] = 0.0
            if failed or st[p, INT0 + e] <= 0.0:
                continue
            dn = dn0 if e == 0 else dn1
            ds = ds0 if e == 0 else ds1
            fn = -kn * dn
            fs = -ks * ds
            if c_d > 0.0:
                cx = pout[r, CPX]
                cy = pout[r, CPY]
                vrx = (u[b] - omega[b] * (cy - yb)) - (u[a] - omega[a] * (cy - y[a]))
                vry = (v[b] + omega[b] * (cx - xb)) - (v[a] + omega[a] * (cx - x[a]))
                fn -= c_d * (vrx * nx + vry * ny)
                fs -= c_d * (vrx * tx + vry * ty)
            fout[r, FX] = fn * nx + fs * tx
            fout[r, FY] = fn * ny + fs * ty
            res[p, ENERGY] += 0.5 * (kn * dn * dn + ks * ds * ds)
        k_pair = 2.0 * (kn if kn > ks else ks)
        # Leapfrog with a dashpot that removes the fraction a per step is stable for
        # ω² dt² <= 4 - 2a (both ends: a = 2 c_d inv_m dt < 2).
        a_damp = min(2.0 * c_d * inv_m * dt, 1.9)
        res[p, BDTC] = 1e300 if failed else ((4.0 - 2.0 * a_damp) / (k_pair * inv_m)) ** 0.5


@njit(cache=True)
def frozen_keys(key_a, key_b, st, n, first_id, out_a, out_b):
    """The keys (in order) of the n bonds st[:n] whose id (BID) is below first_id, the
    bonds frozen at t = 0 (grains and covers; welded bonds are numbered from
    first_id, pdem.welding), into out_a, out_b; returns their number."""
    m = 0
    for p in range(n):
        if st[p, BID] < first_id:
            out_a[m] = key_a[p]
            out_b[m] = key_b[p]
            m += 1
    return m


@njit(cache=True)
def drop_bonded(gid, pi, pj, npairs, key_a, key_b, nbond):
    """Compact the candidate pairs (oriented, sorted by global ids) in place to those
    not in the sorted bond keys key_a, key_b[:nbond]; returns their number."""
    k = 0
    j = 0
    for p in range(npairs):
        a = gid[pi[p]]
        b = gid[pj[p]]
        while j < nbond and (key_a[j] < a or (key_a[j] == a and key_b[j] < b)):
            j += 1
        if j < nbond and key_a[j] == a and key_b[j] == b:
            continue
        pi[k] = pi[p]
        pj[k] = pj[p]
        k += 1
    return k


@njit(cache=True)
def find_root(parent, i):
    """Root of i in the union–find forest parent (int64), halving the path on the way."""
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@njit(cache=True)
def count_components(v0, v1, n, parent):
    """Connected components of the graph with edges (v0[k], v1[k]), k < n, over the
    vertices some edge touches (union–find; parent: int64 work array longer than
    the largest vertex id; its entries for those vertices are overwritten)."""
    for k in range(n):
        parent[v0[k]] = v0[k]
        parent[v1[k]] = v1[k]
    comps = 0
    for k in range(n):
        ra = find_root(parent, v0[k])
        rb = find_root(parent, v1[k])
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
            comps -= 1
    # Each touched vertex starts as its own component; each union removed one.
    for k in range(n):
        for w in (v0[k], v1[k]):
            if parent[w] >= 0:
                comps += 1
                parent[w] = -1 - parent[w]  # count each vertex once
    for k in range(n):
        for w in (v0[k], v1[k]):
            if parent[w] < 0:
                parent[w] = -1 - parent[w]
    return comps


@njit(cache=True)
def count_segments(v0, v1, n, degree, first, parent):
    """Number of segments of the graph with edges (v0[k], v1[k]), k < n: maximal
    chains of edges joined only at vertices where exactly two edges meet (a
    junction of three or more edges, or a free end, ends a segment; a closed
    loop of degree-2 vertices is one segment). Work arrays: degree and first
    (int64, longer than the largest vertex id; entries of the touched vertices
    are overwritten) and parent (int64, length >= n)."""
    for k in range(n):
        degree[v0[k]] = 0
        degree[v1[k]] = 0
        first[v0[k]] = -1
        first[v1[k]] = -1
    for k in range(n):
        degree[v0[k]] += 1
        degree[v1[k]] += 1
        parent[k] = k
    segments = n
    for k in range(n):
        for w in (v0[k], v1[k]):
            if degree[w] != 2:
                continue
            if first[w] < 0:
                first[w] = k
                continue
            ra = find_root(parent, k)
            rb = find_root(parent, first[w])
            if ra != rb:
                parent[max(ra, rb)] = min(ra, rb)
                segments -= 1
    return segments
