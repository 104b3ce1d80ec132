"""Contact force law per contact: normal (eqs 5, 6, 14, 15) and tangential (eq 16).

Units follow docs/model.md. With h the contact thickness min(h_A, h_B) (m),
V the contact volume (m^3) and S = |S_n| (m^2):

- the elastic force F_e(V) = c V^(m_e-1) S (N), by contact.elastic
  (docs/model.md §2; the law id passed to the kernels, ENERGY, LINEAR, YOUNGS):
  energy: the energy function ω(V) = k_ne l^(4-3m) V^m (J), so
  F_e(V) = ω'(V) S = m k_ne l^(4-3m) V^(m-1) S (N), with l the energy length
  (contact.energy_length; unset: l = h); for l = h = 1 m this is the
  paper's eq 6 with its SI values verbatim (c = m k_ne l^(4-3m), m_e = m);
  linear: eq 15's spring F_e = k_ne V (N; c = k_ne/S, m_e = 2);
  youngs: F_e = (M/L) V with M = E(1-ν)/((1+ν)(1-2ν)) the modulus of eq 17 (Pa)
  and L = √2 (R_gA + R_gB) (m) the pair's length, R_g = √(I/m) the radius of
  gyration (a wall adds nothing) (c = M/(L S), m_e = 2);
- viscoelastic branch (eq 14): F_ve = F_e(V) + η dV/dt;
- ridging branch (eq 15): the same Kelvin–Voigt element (k_ne, η) in series
  with a hardening ratchet that yields at F_y = k_r h S + k_np V_p, where V_p
  (m^3) is the ridged volume; V_p only grows (the ratchet) and is integrated
  implicitly (backward Euler) while the contact yields;
- applied normal force F_n = max(0, min(F_ve, F_r)) along n = S_n/|S_n|;
- tangential (eq 16): a Mindlin spring k_t = k_s L_r δ_n^(κ-1) on the
  accumulated tangential displacement δ_s, capped at μ F_n (Coulomb), with
  δ_n = V/(h L_r) the mean overlap width and L_r = S/h the contact length.
"""

import math

from numba import njit

from pdem.kernels.contact import AREA, CPX, CPY, DVDT, SX, SY, VOL
from pdem.kernels.exactsum import grow

#: Columns of a contact-force row.
NFCOL = 11
FX, FY, FN, FVE, FRG, FT, PLASTIC, DTC, WORK, VPN, EV2 = range(NFCOL)

#: The elastic readings of contact.elastic, as the kernels take them (an int).
ENERGY, LINEAR, YOUNGS = 0, 1, 2
ELASTIC_LAWS = {"energy": ENERGY, "linear": LINEAR, "youngs": YOUNGS}

_SQRT2 = 2.0 ** 0.5


def plane_strain_modulus(youngs_modulus: float, poisson_ratio: float) -> float:
    """M = E(1-ν)/((1+ν)(1-2ν)) (Pa): the constrained (plane-strain, uniaxial-strain)
    modulus of the paper's bond law, eq 17, used by contact.elastic = youngs."""
    nu = poisson_ratio
    return youngs_modulus * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu))


@njit(cache=True)
def _pair_length(mass_a, inertia_a, mass_b, inertia_b):
    """L = √2 (R_gA + R_gB) (m), R_g = √(I/m) the radius of gyration (a disc's √2 R_g
    is its radius, a square's 0.58 of its side): the length over which the youngs
    reading spreads the overlap as strain. mass_b <= 0: a wall, which adds nothing."""
    length = (inertia_a / mass_a) ** 0.5
    if mass_b > 0.0:
        length += (inertia_b / mass_b) ** 0.5
    return _SQRT2 * length


@njit(cache=True)
def _linear_stiffness(law, k_ne, modulus, length):
    """k (N/m^3) of a linear reading, F_e = k V: k_ne (linear, eq 15) or M/L (youngs;
    modulus M in Pa, length L in m)."""
    if law == YOUNGS:
        return modulus / length
    return k_ne


@njit(cache=True)
def _law(law, k_ne, m, lh, s, k_lin):
    """(c, m_e) of F_e(V) = c V^(m_e-1) S (N) for the elastic reading law: energy,
    c = m k_ne lh^(4-3m) (lh the energy length, m), m_e = m; linear and youngs,
    c = k_lin/S (k_lin in N/m^3, S in m^2), m_e = 2, so that F_e = k_lin V."""
    if law == ENERGY:
        return m * k_ne * lh ** (4.0 - 3.0 * m), m
    return k_lin / s, 2.0


@njit(cache=True)
def _elastic(ve, c, m, s):
    """F_e(V_e) = c V_e^(m-1) S for V_e > 0, else 0 (N)."""
    if ve <= 0.0:
        return 0.0
    if m == 3.0:
        return c * ve * ve * s
    return c * ve ** (m - 1.0) * s


@njit(cache=True)
def _elastic_slope(ve, c, m, s):
    """dF_e/dV at V_e (N/m^3)."""
    if ve <= 0.0 or m <= 1.0:
        return 0.0
    if m == 3.0:
        return 2.0 * c * ve * s
    return (m - 1.0) * c * ve ** (m - 2.0) * s


@njit(cache=True)
def ridged_volume(v, vp, dvdt, c, m, s, eta, dt, k_np, f_yield0):
    """Backward-Euler ridged volume V_p at the end of a yielding step (m^3).

    Root of g(x) = F_e(V - x) + η (dV/dt - (x - V_p)/dt) - (F_y0 + k_np x),
    decreasing in x, with g(V_p) > 0: safeguarded Newton on a bracket.
    """
    g_lo = _elastic(v - vp, c, m, s) + eta * dvdt - (f_yield0 + k_np * vp)
    lo = vp
    d = eta / dt + k_np
    hi = vp + g_lo / d if d > 0.0 else v
    if hi < v and d <= 0.0:
        hi = v
    x = lo
    scale = abs(f_yield0) + abs(g_lo) + 1e-300
    for _ in range(80):
        g = _elastic(v - x, c, m, s) + eta * (dvdt - (x - vp) / dt) - (f_yield0 + k_np * x)
        if abs(g) <= 1e-13 * scale:
            break
        if g > 0.0:
            lo = x
        else:
            hi = x
        dg = -_elastic_slope(v - x, c, m, s) - d
        xn = x - g / dg if dg < 0.0 else 0.5 * (lo + hi)
        if not (lo < xn < hi):
            xn = 0.5 * (lo + hi)
        if xn == x:
            break
        x = xn
    return x


@njit(cache=True)
def contact_forces(geom, n, ia, ib, x, y, u, v, omega, mass, inertia, vp, dsx, dsy, vrc,
                   k_ne, k_np, k_r, eta, m, mu, kappa, k_s, ridging, ell, law, modulus, dt,
                   kick, dt_prev, yield_weight, fixed_u, fixed_v, out, seam_x=None,
                   seam_y=None):
    """Forces of n contacts between floes ia[p] (A) and ib[p] (B; -1 = a wall, of
    infinite mass, moving at (fixed_u[p], fixed_v[p]) m/s; those two are read for
    such rows only).

    geom: contact-geometry rows (pdem.kernels.contact layout); state per
    contact, updated in place: vp ridged volume held as overlap (m^3), (dsx, dsy)
    tangential displacement (m); vrc (read only): the ridged volume already moved
    into the floes' thickness (m^3, pdem.ridging), which hardens the yield force
    like vp does. Parameters in the units of docs/model.md; ridging: use
    the ridging branch; dt: the step about to be taken (s; the critical step looks
    that far ahead); kick: the length of the velocity update the forces act over
    (s; ½ (dt_prev + dt), pdem.kernels.integrate), for the implicit dashpot and the
    ridging law; dt_prev: the last step (s), over which the half-step velocities
    moved the floes (the tangential slip). All three are dt for a fixed step.
    out[p, :]: force on B (FX, FY, N;
    A gets the opposite, both at the contact point), FN applied normal force,
    FVE viscoelastic branch, FRG ridging branch, FT tangential force
    magnitude (N), PLASTIC 1 while yielding, DTC critical time step of the
    contact (s), WORK the power of the contact force on the pair (W), VPN the
    contact's whole ridged volume after this step, vp + vrc (m^3; the table row may
    move later), EV2
    2 ω(V_e) / m_eff, the squared closing speed the contact's elastic energy is
    worth (m^2/s^2; for approach_time_step).
    ell: the length scale of the energy function (m; 0: the contact thickness h).
    law: the elastic reading (ENERGY, LINEAR, YOUNGS; contact.elastic), modulus: M of
    the youngs reading (Pa; plane_strain_modulus), see _law.
    yield_weight: how the dashpot enters the yield test and the ridged volume, η/(1 +
    w kick η S/m_eff): 1 backward Euler (the applied force's own, first order in the
    ridged volume), 0.5 the implicit midpoint (trapezoidal) dashpot, second order
    (contact.yield_dashpot, docs/model.md §5).
    seam_x, seam_y (m; None: none): B's shift into A's frame across a periodic seam
    (pdem.periodic), the frame of the contact point.
    """
    lh_last = -1.0
    c_energy = 0.0
    for p in range(n):
        for c_ in range(NFCOL):
            out[p, c_] = 0.0
        out[p, DTC] = 1e300
        out[p, VPN] = vp[p] + vrc[p]
        a = ia[p]
        b = ib[p]
        vol = geom[p, VOL]
        area = geom[p, AREA]
        sx = geom[p, SX]
        sy = geom[p, SY]
        s = (sx * sx + sy * sy) ** 0.5
        if vol <= 0.0 or s <= 0.0:
            dsx[p] = 0.0
            dsy[p] = 0.0
            continue
        h = vol / area
        nx = sx / s
        ny = sy / s
        dvdt = geom[p, DVDT]
        # Effective inverse mass of the pair along n, rotation about both centroids.
        cx = geom[p, CPX]
        cy = geom[p, CPY]
        rax = cx - x[a]
        ray = cy - y[a]
        inv_m = 1.0 / mass[a] + (rax * ny - ray * nx) ** 2 / inertia[a]
        if b >= 0:
            if seam_x is not None:
                rbx = cx - (x[b] + seam_x[p])
                rby = cy - (y[b] + seam_y[p])
            else:
                rbx = cx - x[b]
                rby = cy - y[b]
            inv_m += 1.0 / mass[b] + (rbx * ny - rby * nx) ** 2 / inertia[b]
        else:
            rbx = 0.0
            rby = 0.0
        k_lin = k_ne
        if law == YOUNGS:
            k_lin = _linear_stiffness(law, k_ne, modulus, _pair_length(
                mass[a], inertia[a], mass[b] if b >= 0 else 0.0, inertia[b] if b >= 0 else 0.0))
        if law == ENERGY:  # c = m k_ne lh^(4-3m) again only when lh changes (same bits)
            lh = ell if ell > 0.0 else h
            if lh != lh_last:
                c_energy, _ = _law(law, k_ne, m, lh, s, k_lin)
                lh_last = lh
            c, me = c_energy, m
        else:
            c, me = _law(law, k_ne, m, ell if ell > 0.0 else h, s, k_lin)
        # The dashpot η dV/dt, taken implicitly in the pair's normal velocity
        # over the kick (docs/model.md §5): η_dt = η / (1 + kick η S inv_m) -> η as dt -> 0.
        eta_dt = eta / (1.0 + kick * eta * s * inv_m)
        # the viscoelastic branch sees the whole overlap, including the ridged volume
        # already moved into the floes (vrc, contact.ridged_ice = thickness): the same
        # branch as when that volume stays overlap
        f_ve = _elastic(vol + vrc[p], c, me, s) + eta_dt * dvdt
        f_n = f_ve
        ve = vol
        if ridging:
            ve = vol - vp[p]
            # the yield test's dashpot: backward Euler (w = 1, eta_dt itself) or the
            # implicit midpoint (w = 1/2), whose ridged volume hardly depends on dt
            eta_y = eta / (1.0 + yield_weight * kick * eta * s * inv_m)
            f_tr = _elastic(ve, c, me, s) + eta_y * dvdt if ve > 0.0 else 0.0
            f_y0 = k_r * h * s + k_np * vrc[p]
            if f_tr > f_y0 + k_np * vp[p]:
                vpn = ridged_volume(vol, vp[p], dvdt, c, me, s, eta_y, kick, k_np, f_y0)
                vp[p] = vpn
                out[p, VPN] = vpn + vrc[p]
                f_rg = f_y0 + k_np * vpn
                ve = vol - vpn
                out[p, PLASTIC] = 1.0
            else:
                f_rg = f_tr
            out[p, FRG] = f_rg
            f_n = min(f_ve, f_rg)
        f_n = max(f_n, 0.0)
        out[p, FVE] = f_ve
        out[p, FN] = f_n

        # Relative velocity of B with respect to A at the contact point.
        vax = u[a] - omega[a] * ray
        vay = v[a] + omega[a] * rax
        if b >= 0:
            vbx = u[b] - omega[b] * rby
            vby = v[b] + omega[b] * rbx
        else:
            vbx = fixed_u[p]
            vby = fixed_v[p]
        vrx = vbx - vax
        vry = vby - vay
        vn = vrx * nx + vry * ny
        vtx = vrx - vn * nx
        vty = vry - vn * ny

        # Tangential spring: turn the stored displacement into the current
        # tangent plane (keeping its length), add the slip of the last drift (the
        # half-step velocities moved the floes for dt_prev), cap (eq 16).
        ddx = dsx[p]
        ddy = dsy[p]
        dn = ddx * nx + ddy * ny
        if dn != 0.0:
            mag = (ddx * ddx + ddy * ddy) ** 0.5
            ddx -= dn * nx
            ddy -= dn * ny
            pm = (ddx * ddx + ddy * ddy) ** 0.5
            scale = mag / pm if pm > 0.0 else 0.0
            ddx *= scale
            ddy *= scale
        ddx += vtx * dt_prev
        ddy += vty * dt_prev
        length = s / h
        width = area / length
        k_t = k_s * length * width ** (kappa - 1.0)
        ftx = -k_t * ddx
        fty = -k_t * ddy
        ft = (ftx * ftx + fty * fty) ** 0.5
        cap = mu * f_n
        if f_n <= 0.0 or k_t <= 0.0:
            ftx = 0.0
            fty = 0.0
            ddx = 0.0
            ddy = 0.0
            ft = 0.0
        elif ft > cap:
            ftx *= cap / ft
            fty *= cap / ft
            ddx = -ftx / k_t
            ddy = -fty / k_t
            ft = cap
        dsx[p] = ddx
        dsy[p] = ddy

        fx = f_n * nx + ftx
        fy = f_n * ny + fty
        out[p, FX] = fx
        out[p, FY] = fy
        out[p, FT] = ft
        out[p, WORK] = fx * vrx + fy * vry

        # Critical step: elastic stiffness at the volume one step ahead (capped
        # at the yield volume while ridging), with the pair's effective mass
        # including rotation about both centroids; the dashpot is implicit.
        v_eval = max(ve, 0.0) + abs(dvdt) * dt
        if ve > 0.0:
            out[p, EV2] = 2.0 * inv_m * (c / me) * ve ** me
        if ridging and me > 1.0:
            f_cap = k_r * h * s + k_np * vrc[p] + k_np * vp[p]
            v_eval = min_root(v_eval, f_cap / (c * s), me - 1.0)  # min(v_eval, V_y)
        out[p, DTC] = _critical_step(_elastic_slope(v_eval, c, me, s) * s + k_t, 0.0, inv_m)


@njit(cache=True)
def _critical_step(k, c_d, inv_m):
    """Stability limit (s) of an explicit step for a damped spring k (N/m), dashpot
    c_d (N s/m) and effective inverse mass inv_m (1/kg)."""
    if k > 0.0:
        w0 = (k * inv_m) ** 0.5
        if c_d == 0.0:  # the same value as below, without its two square roots
            return 2.0 / w0
        zeta = 0.5 * c_d * (inv_m / k) ** 0.5
        return 2.0 / w0 * ((1.0 + zeta * zeta) ** 0.5 - zeta)
    if c_d > 0.0:
        return 2.0 / (c_d * inv_m)
    return 1e300


@njit(cache=True)
def _approach_constants(h, k_ne, k_r, m, ridging, ell):
    """The per-thickness constants of _approach_step: kh = k_ne l^(4-3m) (l = ell,
    or h when ell = 0) and the yield volume V_y (m^3; inf without ridging), where
    m kh V^(m-1) = k_r h."""
    lh = ell if ell > 0.0 else h
    kh = k_ne * lh ** (4.0 - 3.0 * m)
    v_yield = math.inf
    if ridging:
        if m == 3.0:
            v_yield = (k_r * h / (3.0 * kh)) ** 0.5
        elif m > 1.0:
            v_yield = (k_r * h / (m * kh)) ** (1.0 / (m - 1.0))
    return kh, v_yield


@njit(cache=True)
def _approach_linear(h, s, k_lin, k_r, ridging):
    """_approach_constants of a linear reading (F_e = k_lin V, k_lin in N/m^3) for a
    contact surface s (m^2): kh = k_lin/(2 s), its energy being kh V^2 (J) at a straight
    contact, and the yield volume V_y = k_r h s/k_lin (m^3; inf without ridging)."""
    v_yield = k_r * h * s / k_lin if ridging else math.inf
    return k_lin / (2.0 * s), v_yield


@njit(cache=True)
def min_root(cap, q, k):
    """min(cap, q^(1/k)) (q >= 0), the root taken as ``q ** (1.0 / k)`` (for k = 3 the
    same double as ``q ** (1.0 / 3.0)``, so the same bits as before) but skipped for
    k = 2 and 3 when q exceeds cap^k by far more than rounding (the root is then above
    cap, the min is cap): a pow saved per contact or pair."""
    if (k == 3.0 and cap < math.inf and q > cap * cap * cap * (1.0 + 1e-12)) or (
            k == 2.0 and cap < math.inf and q > cap * cap * (1.0 + 1e-12)):
        return cap
    return min(q ** (1.0 / k), cap)


@njit(cache=True)
def _approach_step(h, s, inv_m, speed, kh, v_yield, m, kappa, k_s, reach_dt):
    """Critical step of a contact that two bodies closing at `speed` (m/s) could form.

    The deepest contact volume they can reach, V_max, takes all their relative
    kinetic energy into elastic energy (kh V^m = ½ v² / inv_m, kh = k_ne l^(4-3m)),
    or stops at the yield volume v_yield while ridging (_approach_constants); the
    contact surface is at most s (m^2). Within the next step (at most reach_dt s;
    0: no limit) a contact that forms grows by at most speed × reach_dt in width,
    so V_max <= speed reach_dt s: an existing contact's own step then takes over
    (docs/model.md §5). m is the exponent m_e of the reading (2 for linear and
    youngs, _law; with kh, v_yield from _approach_linear).
    """
    e = 0.5 * speed * speed / inv_m
    if e <= 0.0:
        return 1e300
    cap = v_yield
    if reach_dt > 0.0:
        cap = min(cap, speed * reach_dt * s)
    v_max = min_root(cap, e / kh, m)
    width = v_max / s
    wk = width ** 0.5 if kappa == 1.5 else width ** (kappa - 1.0)
    k_t = k_s * (s / h) * wk
    return _critical_step(_elastic_slope(v_max, m * kh, m, s) * s + k_t, 0.0, inv_m)


@njit(cache=True)
def _held_speed(speed, ev2, onset, k):
    """The closing speed of the approach bound for a pair in contact (contact row k):
    sqrt(speed² + ev2), the speed with the contact's elastic energy counted as kinetic
    (constant over an elastic collision), but no more than the larger of the speed
    now and that value at the contact's first step (onset[k], set here), so that a
    contact loaded slowly, by the wind or a pack, keeps the bound of its speed."""
    total = (speed * speed + ev2) ** 0.5
    if onset[k] == 0.0:
        onset[k] = total
    return min(total, max(speed, onset[k]))


@njit(cache=True)
def mass_terms(n, mass, inertia, r, inv_mass, rot):
    """inv_mass[f] = 1/m (1/kg) and rot[f] = r^2/I (1/kg) of floes 0..n-1 (bounding
    radius r, m; moment of inertia I, kg m^2): the terms of a pair's effective inverse
    mass in approach_time_step, computed once a step instead of once a pair."""
    for f in range(n):
        inv_mass[f] = 1.0 / mass[f]
        rot[f] = r[f] * r[f] / inertia[f]


@njit(cache=True)
def _surely_slower(speed, reach_dt, s, r_min, v_yield, kh, k_s, inv_m, best):
    """True when the approach step of a pair (energy law with m = 3 and kappa = 1.5,
    reach_dt > 0; contact surface s = 2 h r_min, m^2) is surely above best (s): its
    stiffness 6 kh V s^2 + k_s (s/h) (V/s)^(1/2) at V_max <= min(speed reach_dt s, V_y)
    bounded without a division or a root of V (s/h = 2 r_min, V/s <= speed reach_dt),
    with a margin of 1e-6 far above the rounding of either side (_approach_step)."""
    reach = speed * reach_dt
    v_bound = min(reach * s, v_yield)
    k_bound = 6.0 * kh * v_bound * s * s + k_s * 2.0 * r_min * reach ** 0.5
    return k_bound * inv_m * best * best < 4.0 * (1.0 - 1e-6)


@njit(cache=True)
def approach_time_step(pi, pj, npairs, wf, ww, nwall, wall_u, wall_v, touching, wtouching,
                       force, wforce, onset, wonset, hold, h, mass, inertia, r, u, v, omega,
                       k_ne, k_r, m, kappa, k_s, ridging, ell, law, modulus, reach_dt,
                       inv_mass, rot):
    """Smallest critical step (s) of the contacts that candidate pairs (and floes
    wf[:nwall] near walls ww[:nwall], which move at (wall_u, wall_v) m/s) could form at
    their current speeds (see _approach_step);
    the contact surface is bounded by the smaller bounding diameter times h. The
    per-thickness constants are recomputed only when the thickness changes.

    touching, wtouching: nonzero for the candidates in contact this step (their
    overlap counts); their contacts are the rows of force, wforce (and of the
    state columns onset, wonset: the held speed, _held_speed) in candidate order. A
    pair in contact takes its held speed, so that the bound does not relax while
    its contact stores the kinetic energy and tighten again as it gives it back
    (docs/model.md §5); only with hold (time.integrator = verlet), else every pair
    takes its current speed (the bound of pdem <= 0.1). law, modulus: the elastic
    reading (contact_forces); a linear one takes its stiffness per pair.
    inv_mass, rot: mass_terms of the floes. Branch and bound: with the energy law (m = 3,
    kappa = 1.5) and reach_dt > 0 a pair or floe whose step is surely above the smallest
    so far (_surely_slower) is not evaluated; the minimum is the same double (at 16,000
    floes 69,651 of 69,670 pairs skipped, half the kernel's time)."""
    best = 1e300
    h_last = -1.0
    kh = 0.0
    v_yield = 0.0
    k_row = 0
    bound = law == ENERGY and m == 3.0 and kappa == 1.5 and reach_dt > 0.0
    for p in range(npairs):
        i = pi[p]
        j = pj[p]
        du = u[i] - u[j]
        dv = v[i] - v[j]
        speed = (du * du + dv * dv) ** 0.5 + abs(omega[i]) * r[i] + abs(omega[j]) * r[j]
        if touching[p] != 0:
            if hold:
                speed = _held_speed(speed, force[k_row, EV2], onset, k_row)
            k_row += 1
        hc = min(h[i], h[j])
        if hc != h_last:
            kh, v_yield = _approach_constants(hc, k_ne, k_r, m, ridging, ell)
            h_last = hc
        r_min = min(r[i], r[j])
        s = hc * 2.0 * r_min
        inv_m = inv_mass[i] + inv_mass[j] + rot[i] + rot[j]  # 1/m_i + 1/m_j + r_i^2/I_i + ...
        if bound and _surely_slower(speed, reach_dt, s, r_min, v_yield, kh, k_s, inv_m, best):
            continue
        if law == ENERGY:
            best = min(best, _approach_step(hc, s, inv_m, speed, kh, v_yield, m, kappa, k_s,
                                            reach_dt))
        else:
            k_lin = _linear_stiffness(law, k_ne, modulus, _pair_length(
                mass[i], inertia[i], mass[j], inertia[j]))
            kl, vl = _approach_linear(hc, s, k_lin, k_r, ridging)
            best = min(best, _approach_step(hc, s, inv_m, speed, kl, vl, 2.0, kappa, k_s,
                                            reach_dt))
    w_row = 0
    for k in range(nwall):
        f = wf[k]
        du = u[f] - wall_u[ww[k]]
        dv = v[f] - wall_v[ww[k]]
        speed = (du * du + dv * dv) ** 0.5 + abs(omega[f]) * r[f]
        if wtouching[k] != 0:
            if hold:
                speed = _held_speed(speed, wforce[w_row, EV2], wonset, w_row)
            w_row += 1
        if h[f] != h_last:
            kh, v_yield = _approach_constants(h[f], k_ne, k_r, m, ridging, ell)
            h_last = h[f]
        inv_m = inv_mass[f] + rot[f]
        s = h[f] * 2.0 * r[f]
        if bound and _surely_slower(speed, reach_dt, s, r[f], v_yield, kh, k_s, inv_m, best):
            continue
        if law == ENERGY:
            best = min(best, _approach_step(h[f], s, inv_m, speed, kh, v_yield, m, kappa,
                                            k_s, reach_dt))
        else:
            k_lin = _linear_stiffness(law, k_ne, modulus, _pair_length(
                mass[f], inertia[f], 0.0, 0.0))
            kl, vl = _approach_linear(h[f], s, k_lin, k_r, ridging)
            best = min(best, _approach_step(h[f], s, inv_m, speed, kl, vl, 2.0, kappa, k_s,
                                            reach_dt))
    return best


@njit(cache=True)
def accumulate(nfloe, ia, ib, ncontact, force, geom, x, y, count, start, entry, fx, fy, mz,
               seam_x=None, seam_y=None):
    """Add the contact forces to the floes, each floe's sum in partner-id order.

    Contacts must be sorted by (gid A, gid B) with gid A < gid B, so listing
    them in table order gives every floe its partners in increasing global id
    (lower ids, where it is B, come first). Walls (ib = -1) add to A only, in
    table order. count (nfloe,), start (nfloe + 1,), entry (2 ncontact,):
    integer work arrays. fx, fy (N) and mz (N m) are added to, not reset.
    seam_x, seam_y (m; None: none): per contact, B's shift into the frame of the
    contact point (A's, across a periodic seam; pdem.periodic).
    """
    for f in range(nfloe):
        count[f] = 0
    for p in range(ncontact):
        count[ia[p]] += 1
        if ib[p] >= 0:
            count[ib[p]] += 1
    start[0] = 0
    for f in range(nfloe):
        start[f + 1] = start[f] + count[f]
        count[f] = start[f]
    for p in range(ncontact):
        a = ia[p]
        entry[count[a]] = -(p + 1)  # A receives minus the force
        count[a] += 1
        b = ib[p]
        if b >= 0:
            entry[count[b]] = p + 1
            count[b] += 1
    for f in range(nfloe):
        sfx = fx[f]
        sfy = fy[f]
        smz = mz[f]
        for k in range(start[f], start[f + 1]):
            e = entry[k]
            p = e - 1 if e > 0 else -e - 1
            sign = 1.0 if e > 0 else -1.0
            gx = sign * force[p, FX]
            gy = sign * force[p, FY]
            sfx += gx
            sfy += gy
            if seam_x is not None and e > 0:
                smz += ((geom[p, CPX] - (x[f] + seam_x[p])) * gy
                        - (geom[p, CPY] - (y[f] + seam_y[p])) * gx)
            else:
                smz += (geom[p, CPX] - x[f]) * gy - (geom[p, CPY] - y[f]) * gx
        fx[f] = sfx
        fy[f] = sfy
        mz[f] = smz


@njit(cache=True)
def summarize(out, n, ia, owned):
    """Counts over the n contact-force rows whose floe A (ia) is owned (owned[a] != 0,
    so a pair that two ranks both compute counts once): (ridges with V_p > 0,
    contacts yielding, the number counted) and the smallest critical step of all n
    rows (s). The force sums are exact and taken when recorded (contact_partials)."""
    ridges = 0
    yielding = 0
    dtc = 1e300
    counted = 0
    for p in range(n):
        dtc = min(dtc, out[p, DTC])
        if owned[ia[p]] == 0:
            continue
        counted += 1
        if out[p, VPN] > 0.0:
            ridges += 1
        if out[p, PLASTIC] != 0.0:
            yielding += 1
    return ridges, yielding, counted, dtc


@njit(cache=True)
def contact_partials(out, geom, n, ia, owned, p, cnt):
    """Exact sums (pdem.kernels.exactsum) over the n rows whose floe A is owned, into
    rows 0-4 of p: ΣF_n, ΣF_ve, ΣF_rg (N), Σ power (W) and the total ridge length
    Σ L_r = Σ |S_n|/h over the contacts with V_p > 0 (m, paper §3.2)."""
    for k in range(n):
        if owned[ia[k]] == 0:
            continue
        grow(p, cnt, 0, out[k, FN])
        grow(p, cnt, 1, out[k, FVE])
        grow(p, cnt, 2, out[k, FRG])
        grow(p, cnt, 3, out[k, WORK])
        if out[k, VPN] > 0.0:
            s = (geom[k, SX] ** 2 + geom[k, SY] ** 2) ** 0.5
            grow(p, cnt, 4, s * geom[k, AREA] / geom[k, VOL])


@njit(cache=True)
def wall_force_partials(out, n, ia, wall, slot, owned, p, cnt, q0):
    """Exact sums (pdem.kernels.exactsum) of the force the floes exert on each wall
    (N): over the n wall-contact rows whose floe A is owned, FX and FY of row k (the
    force on B, the wall wall[k]) go to rows q0 + 2 slot[wall[k]] and q0 + 2
    slot[wall[k]] + 1 of p."""
    for k in range(n):
        if owned[ia[k]] == 0:
            continue
        q = q0 + 2 * slot[wall[k]]
        grow(p, cnt, q, out[k, FX])
        grow(p, cnt, q + 1, out[k, FY])
