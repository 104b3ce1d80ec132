"""Time integration: leapfrog (kick–drift) with Coriolis as an exact-norm rotation.

Velocities live at half steps: v(n+½) is the velocity of the drift from t(n) to
t(n+1) = t(n) + dt(n). One step, with the kick k(n) = ½ (dt(n−1) + dt(n)), the
time from the middle of the last drift to the middle of the next:
  v(n+½) from (I − ½k C) v(n+½) = (I + ½k C) v(n−½) + k F/m,
  ω(n+½) = ω(n−½) + k M/I,
  x(n+1) = x(n) + dt v(n+½),  θ(n+1) = θ(n) + dt ω(n+½),
where C v = f (v, −u) is the Coriolis acceleration −f k × u (eq 4; f > 0 in
the north turns motion to the right). The implicit midpoint (Cayley) form of
the Coriolis term keeps |v| exactly on the inertial circle; the rest is the
symplectic leapfrog of DEM codes. With a fixed step k = dt (the same bits);
with a varying step this is velocity Verlet (kick ½dt(n−1), then kick ½dt(n),
drift dt(n)), second order for any sequence of steps. A kick of dt(n) instead
makes the step's change a first-order error (docs/model.md §5).
"""

import math

from numba import njit


@njit(cache=True)
def leapfrog(n, dt, kick, f_cor, mass, inertia, fx, fy, mz, x, y, theta, u, v, omega):
    """Advance n floes by a drift of dt (s) after a kick of `kick` (s; ½ (dt_prev + dt),
    dt for a fixed step); returns the index of the first floe whose state became
    non-finite, or -1. f_cor: Coriolis parameter (1/s); forces (N), moment (N m) at
    the current positions and the previous half-step velocities.
    """
    q = 0.5 * kick * f_cor
    inv = 1.0 / (1.0 + q * q)
    bad = -1
    for i in range(n):
        r1 = u[i] + q * v[i] + kick * fx[i] / mass[i]
        r2 = v[i] - q * u[i] + kick * fy[i] / mass[i]
        u[i] = (r1 + q * r2) * inv
        v[i] = (r2 - q * r1) * inv
        omega[i] += kick * mz[i] / inertia[i]
        x[i] += dt * u[i]
        y[i] += dt * v[i]
        theta[i] += dt * omega[i]
        if bad < 0 and not (math.isfinite(x[i]) and math.isfinite(y[i])
                            and math.isfinite(u[i]) and math.isfinite(v[i])
                            and math.isfinite(omega[i]) and math.isfinite(theta[i])):
            bad = i
    return bad
