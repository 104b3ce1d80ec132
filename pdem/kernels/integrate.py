"""Time integration: leapfrog (kick–drift) with Coriolis as an exact-norm rotation.

Velocities live at half steps. One step of length dt:
  v(n+½) from (I − ½dt C) v(n+½) = (I + ½dt C) v(n−½) + dt F/m,
  ω(n+½) = ω(n−½) + dt M/I,
  x(n+1) = x(n) + dt v(n+½),  θ(n+1) = θ(n) + dt ω(n+½),
where C v = f (v, −u) is the Coriolis acceleration −f k × u (eq 4; f > 0 in
the north turns motion to the right). The implicit midpoint (Cayley) form of
the Coriolis term keeps |v| exactly on the inertial circle; the rest is the
symplectic leapfrog of DEM codes.
"""

import math

from numba import njit


@njit(cache=True)
def leapfrog(n, dt, f_cor, mass, inertia, fx, fy, mz, x, y, theta, u, v, omega):
    """Advance n floes by dt (s); returns the index of the first floe whose state
    became non-finite, or -1. f_cor: Coriolis parameter (1/s); forces (N),
    moment (N m) at the current positions and the previous half-step velocities.
    """
    q = 0.5 * dt * f_cor
    inv = 1.0 / (1.0 + q * q)
    bad = -1
    for i in range(n):
        r1 = u[i] + q * v[i] + dt * fx[i] / mass[i]
        r2 = v[i] - q * u[i] + dt * fy[i] / mass[i]
        u[i] = (r1 + q * r2) * inv
        v[i] = (r2 - q * r1) * inv
        omega[i] += dt * mz[i] / inertia[i]
        x[i] += dt * u[i]
        y[i] += dt * v[i]
        theta[i] += dt * omega[i]
        if bad < 0 and not (math.isfinite(x[i]) and math.isfinite(y[i])
                            and math.isfinite(u[i]) and math.isfinite(v[i])
                            and math.isfinite(omega[i]) and math.isfinite(theta[i])):
            bad = i
    return bad
