"""Zero-layer thermodynamics of the floes (pdem.thermo; docs/thermodynamics.md).

Per floe, over one thermodynamic interval dt (s) with the forcing held constant:

- basal growth or melt of the zero-layer slab (Semtner 1976, appendix): the
  conductive flux k_i (T_f - T_s) / h (W m^-2) through the ice against the ocean
  heat flux F_o (W m^-2), dh/dt = (k_i (T_f - T_s) / h - F_o) / (rho_i L_f), with
  T_s = min(T_air, T_f). Integrated exactly for constant forcing: with
  a = k_i (T_f - T_s) / (rho_i L_f) (m^2 s^-1) and b = F_o / (rho_i L_f) (m s^-1),
  h^2 = h0^2 + 2 a t when b = 0, h = h0 - b t when a = 0, and otherwise the root of
  b t = (h0 - h) + (a / b) ln((a/b - h0) / (a/b - h)) (found by bisection);
- surface melt where T_air > T_m: dh = -gamma (T_air - T_m) dt / (rho_i L_f);
- lateral melt at w (m s^-1): the polygon is scaled about its centroid by
  s = 1 - P w dt / (2 A) (P perimeter, A area), so that A' = s^2 A =
  A - P w dt + O(dt^2) (exact for a disc: the radius loses w dt);
- removal of a floe whose area or thickness falls below the minimum.

Mass and inertia follow the new thickness and polygon (rho_i A' h', rho_i h' J').
The volume budget is kept as exact expansions (pdem.kernels.exactsum) of the
rounded products h A before and after each stage, so that the change of the ice
volume Σ h A equals growth - melt - removed to the last bit before rounding.
"""

import math

from numba import njit

from pdem.kernels.exactsum import grow
from pdem.kernels.polygon import poly_mass_properties

#: Rows of the budget expansions (m^3, m^3, m^3, m^3, m^2): growth, melt (basal,
#: surface and lateral), lateral melt (part of melt), removed volume, removed area.
GROWTH, MELT, LATERAL, REMOVED, REMOVED_AREA = range(5)
N_ROWS = 5


@njit(cache=True)
def basal_thickness(h, a, b, dt):
    """Thickness (m) after dt (s) of dh/dt = a / h - b from h > 0 (m), a >= 0
    (m^2 s^-1), b (m s^-1) constant: the exact solution (0 when it melts away)."""
    if dt <= 0.0:
        return h
    if a == 0.0:
        return max(h - b * dt, 0.0)
    if b == 0.0:
        return math.sqrt(h * h + 2.0 * a * dt)
    heq = a / b
    if b > 0.0 and h == heq:
        return h
    if b > 0.0:  # towards the equilibrium thickness a / b, never past it
        lo, hi = (h, heq) if h < heq else (heq, h)
    else:  # growth faster than the b = 0 solution, slower than it plus |b| t
        lo, hi = h, math.sqrt(h * h + 2.0 * a * dt) - b * dt
    grows = lo == h
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if not (lo < mid < hi):
            break
        # the time (s) from h to mid: b t = (h - mid) + heq ln((heq - h) / (heq - mid)),
        # written as d mid / u + heq (log1p(x) - x), d = mid - h, u = heq - mid, x = d / u
        d = mid - h
        u = heq - mid
        x = d / u
        t = (d * mid / u + heq * (math.log1p(x) - x)) / b
        if (t < dt) == grows:  # not yet far enough from h
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@njit(cache=True)
def _pair(p, cnt, row, plus, minus):
    """Row += plus - minus, exactly."""
    grow(p, cnt, row, plus)
    grow(p, cnt, row, -minus)


@njit(cache=True)
def _stage(p, cnt, v0, v1):
    """The change v0 -> v1 (m^3) into the growth row (a gain) or the melt row (a loss)."""
    if v1 > v0:
        _pair(p, cnt, GROWTH, v1, v0)
    elif v1 < v0:
        _pair(p, cnt, MELT, v0, v1)


@njit(cache=True)
def thermo_step(n, dt, rho, t_air, f_ocean, k_i, latent, t_freeze, t_melt, gamma, w_lat,
                min_area, min_thickness, offsets, body, h, area, mass, inertia, radius,
                remove, p, cnt):
    """One thermodynamic interval dt (s) of the floes i < n (module docstring).

    t_air (K), f_ocean (W m^-2): per floe; rho (kg m^-3), k_i (W m^-1 K^-1), latent
    (J kg^-1), t_freeze, t_melt (K), gamma (W m^-2 K^-1), w_lat (m s^-1), min_area
    (m^2), min_thickness (m). Updates body (CSR about the centroids), h, area, mass,
    inertia and radius in place; remove[i] = 1 for a floe to be removed (its
    arrays are left as they were after the update); budget rows of p (GROWTH ...)
    grow by this interval's terms. Returns the number of floes to remove."""
    rl = rho * latent
    n_removed = 0
    for i in range(n):
        remove[i] = 0
        h0 = h[i]
        a0 = area[i]
        ts = min(t_air[i], t_freeze)
        h1 = basal_thickness(h0, k_i * (t_freeze - ts) / rl, f_ocean[i] / rl, dt)
        _stage(p, cnt, h0 * a0, h1 * a0)
        h2 = h1
        if gamma > 0.0 and t_air[i] > t_melt and h2 > 0.0:
            h2 = max(h1 - gamma * (t_air[i] - t_melt) * dt / rl, 0.0)
            _stage(p, cnt, h1 * a0, h2 * a0)
        h[i] = h2
        a1 = a0
        s = offsets[i]
        e = offsets[i + 1]
        if w_lat > 0.0 and h2 > 0.0:
            per = 0.0
            m = e - s
            for k in range(m):
                k1 = s + (k + 1) % m
                per += math.hypot(body[k1, 0] - body[s + k, 0], body[k1, 1] - body[s + k, 1])
            scale = 1.0 - per * w_lat * dt / (2.0 * a0)
            if scale <= 0.0:
                a1 = 0.0
            else:
                r2 = 0.0
                for j in range(s, e):
                    body[j, 0] *= scale
                    body[j, 1] *= scale
                    r2 = max(r2, body[j, 0] * body[j, 0] + body[j, 1] * body[j, 1])
                a1, _cx, _cy, _jj, _r = poly_mass_properties(body, s, e)
                area[i] = a1
                radius[i] = math.sqrt(r2)
            v_before = h2 * a0
            v_after = h2 * a1
            if v_after != v_before:  # a loss (exact whatever the rounding)
                _pair(p, cnt, MELT, v_before, v_after)
                _pair(p, cnt, LATERAL, v_before, v_after)
        if a1 > 0.0:
            _a, _cx, _cy, jj, _r = poly_mass_properties(body, s, e)
            inertia[i] = rho * h2 * jj
        mass[i] = rho * area[i] * h2
        if a1 <= 0.0 or a1 < min_area or h2 <= 0.0 or h2 < min_thickness:
            remove[i] = 1
            n_removed += 1
            grow(p, cnt, REMOVED, h2 * a1)
            grow(p, cnt, REMOVED_AREA, a1)
    return n_removed
