"""Air and water drag on floes (paper eqs 2, 3) and the water drag on spin.

F_a = ½ c_a ρ_a A |u_a − u| (u_a − u) and F_w = ½ c_w ρ_w A |u_w − u| (u_w − u)
(N), with A the floe's plan area (m^2) and the fluid velocities sampled at
the centroid, so drag pulls every floe toward the fluid velocity. The paper
gives no drag on rotation; pdem adds the same quadratic water drag integrated
over the floe for a rigid spin ω: M_w = −½ c_w ρ_w |ω| ω ∫|r|^3 dA (N m), with
∫|r|^3 dA taken for the disc of the same area, 2π R^5 / 5 with R = √(A/π).
"""

import math

from numba import njit


@njit(cache=True)
def spin_drag_moment(area):
    """∫|r|^3 dA (m^5) of the disc with the given area (m^2)."""
    r = math.sqrt(area / math.pi)
    return 0.4 * math.pi * r ** 5


@njit(cache=True)
def add_drag(n, area, u, v, omega, ua, va, uw, vw, c_air, c_water, fx, fy, mz):
    """Add air and water drag to fx, fy (N) and the spin drag to mz (N m).

    c_air = ½ c_a ρ_a and c_water = ½ c_w ρ_w (kg/m^3); (ua, va), (uw, vw):
    air and water velocities at the centroids (m/s).
    """
    for f in range(n):
        dax = ua[f] - u[f]
        day = va[f] - v[f]
        sa = c_air * area[f] * math.sqrt(dax * dax + day * day)
        dwx = uw[f] - u[f]
        dwy = vw[f] - v[f]
        sw = c_water * area[f] * math.sqrt(dwx * dwx + dwy * dwy)
        fx[f] += sa * dax + sw * dwx
        fy[f] += sa * day + sw * dwy
        mz[f] -= c_water * abs(omega[f]) * omega[f] * spin_drag_moment(area[f])
