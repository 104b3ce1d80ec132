"""Inverse polar stereographic projection on the ellipsoid, for the per-step map
of floe positions to latitude/longitude (Snyder 1987, Map Projections — A Working
Manual, eqs 21-33 to 21-41 and 3-5).

pyproj costs about 1 µs a point; this kernel a few tens of ns. The conformal
latitude χ is inverted by Snyder's series (3-5) to e^8, whose truncation error
(about 1e-11 rad, < 0.1 mm) is below PROJ's own iteration tolerance (1e-10 rad).
pdem.forcing.grid checks the kernel against pyproj when it sets it up.
"""

import math

from numba import njit


def series_coefficients(e: float) -> tuple[float, float, float, float]:
    """Coefficients of sin 2χ, sin 4χ, sin 6χ, sin 8χ in φ = χ + Σ (Snyder 3-5)."""
    e2 = e * e
    e4, e6, e8 = e2 * e2, e2 ** 3, e2 ** 4
    return (e2 / 2 + 5 * e4 / 24 + e6 / 12 + 13 * e8 / 360,
            7 * e4 / 48 + 29 * e6 / 240 + 811 * e8 / 11520,
            7 * e6 / 120 + 81 * e8 / 1120,
            4279 * e8 / 161280)


def scale_constant(a: float, e: float, lat_ts_deg: float | None, k0: float) -> float:
    """K (m) in ρ = K t: from the latitude of true scale (variant B, Snyder 21-34) or
    from the scale factor k0 at the pole (variant A, 21-33)."""
    if lat_ts_deg is not None and abs(lat_ts_deg) < 90.0:
        phc = math.radians(abs(lat_ts_deg))
        s = math.sin(phc)
        m_c = math.cos(phc) / math.sqrt(1.0 - e * e * s * s)
        t_c = math.tan(math.pi / 4 - phc / 2) / ((1 - e * s) / (1 + e * s)) ** (e / 2)
        return a * m_c / t_c
    return 2.0 * a * k0 / math.sqrt((1 + e) ** (1 + e) * (1 - e) ** (1 - e))


@njit(cache=True)
def polar_stereographic_inverse(x, y, n, shift_x, shift_y, lon_min, k_scale, lon0_deg, south,
                                false_e, false_n, c2, c4, c6, c8, lon_out, lat_out):
    """(lon, lat) in degrees of the projected points (x[k] + shift_x, y[k] + shift_y)
    (m), k < n, with lon in [lon_min, lon_min + 360).

    k_scale: K of ρ = K t (m); lon0_deg: the central meridian; south: the south-pole
    aspect; c2..c8: series_coefficients(e). Outputs may alias the inputs.
    """
    lon0 = math.radians(lon0_deg)
    for k in range(n):
        dx = x[k] + shift_x - false_e
        dy = y[k] + shift_y - false_n
        t = math.sqrt(dx * dx + dy * dy) / k_scale
        chi = math.pi / 2 - 2.0 * math.atan(t)
        # sin and cos of chi from t without more transcendentals:
        # chi = pi/2 - 2 atan t  =>  sin chi = (1 - t^2)/(1 + t^2), cos chi = 2t/(1 + t^2)
        q = 1.0 / (1.0 + t * t)
        sc = (1.0 - t * t) * q
        cc = 2.0 * t * q
        s2 = 2.0 * sc * cc
        c2x = cc * cc - sc * sc
        s4 = 2.0 * s2 * c2x
        c4x = 1.0 - 2.0 * s2 * s2
        s6 = s2 * c4x + c2x * s4
        s8 = 2.0 * s4 * c4x
        phi = chi + c2 * s2 + c4 * s4 + c6 * s6 + c8 * s8
        if south:
            lam = lon0 + math.atan2(dx, dy)
            phi = -phi
        else:
            lam = lon0 + math.atan2(dx, -dy)
        lon = math.degrees(lam) - lon_min
        if lon < 0.0 or lon >= 360.0:
            lon -= 360.0 * math.floor(lon / 360.0)
        lon_out[k] = lon + lon_min
        lat_out[k] = math.degrees(phi)
