"""The approach bound's branch and bound (pdem.kernels.forces.approach_time_step): the
smallest critical step over candidate pairs and floes near walls is the same double as
the minimum of every pair's _approach_step, evaluated one by one with the effective
inverse mass written out, for the contact readings and settings that take the bound
(energy law, m = 3, kappa = 1.5, a reach step) and those that do not."""

import numpy as np
import pytest

from pdem import config
from pdem.kernels.forces import (
    ELASTIC_LAWS,
    ENERGY,
    EV2,
    NFCOL,
    _approach_constants,
    _approach_linear,
    _approach_step,
    _held_speed,
    _linear_stiffness,
    _pair_length,
    approach_time_step,
    mass_terms,
    plane_strain_modulus,
)


def field(seed, n=400, npairs=1500, nwall=60):
    """Floes of three thicknesses (pairs sorted so that the thickness changes often),
    sizes over two decades, speeds from rest to 2 m/s, some touching."""
    rng = np.random.default_rng(seed)
    r = 10.0 ** rng.uniform(2.0, 4.0, n)
    h = rng.choice([0.5, 1.0, 2.5], n)
    mass = 920.0 * h * np.pi * r * r * rng.uniform(0.4, 0.9, n)
    inertia = 0.5 * mass * r * r * rng.uniform(0.3, 1.0, n)
    speed = np.where(rng.random(n) < 0.1, 0.0, 10.0 ** rng.uniform(-4.0, 0.3, n))
    ang = rng.uniform(0.0, 2 * np.pi, n)
    u, v = speed * np.cos(ang), speed * np.sin(ang)
    omega = rng.normal(0.0, 1e-4, n) * (rng.random(n) < 0.5)
    pi, pj = rng.integers(0, n, npairs), rng.integers(0, n, npairs)
    touching = (rng.random(npairs) < 0.3).astype(np.int32)
    wf = rng.integers(0, n, nwall)
    ww = rng.integers(0, 2, nwall)
    wtouching = (rng.random(nwall) < 0.3).astype(np.int32)
    force = np.zeros((npairs, NFCOL))
    force[:, EV2] = rng.uniform(0.0, 1e-2, npairs)
    wforce = np.zeros((nwall, NFCOL))
    wforce[:, EV2] = rng.uniform(0.0, 1e-2, nwall)
    return dict(pi=pi, pj=pj, wf=wf, ww=ww, touching=touching, wtouching=wtouching,
                force=force, wforce=wforce, h=h, mass=mass, inertia=inertia, r=r, u=u, v=v,
                omega=omega, wall_u=np.array([0.0, 0.05]), wall_v=np.array([0.0, -0.02]))


def reference(f, hold, onset, wonset, k_ne, k_r, m, kappa, k_s, ridging, ell, law, modulus,
              reach_dt):
    """Every pair's and floe's step, one by one, the inverse mass as the sum of its terms."""
    best = 1e300
    r, mass, inertia, h, u, v, omega = (f[k] for k in ("r", "mass", "inertia", "h", "u", "v",
                                                       "omega"))

    def step(hc, s, inv_m, speed, length):
        if law == ENERGY:
            kh, vy = _approach_constants(hc, k_ne, k_r, m, ridging, ell)
            return _approach_step(hc, s, inv_m, speed, kh, vy, m, kappa, k_s, reach_dt)
        kl, vl = _approach_linear(hc, s, _linear_stiffness(law, k_ne, modulus, length),
                                  k_r, ridging)
        return _approach_step(hc, s, inv_m, speed, kl, vl, 2.0, kappa, k_s, reach_dt)

    row = 0
    for i, j, t in zip(f["pi"], f["pj"], f["touching"], strict=True):
        du, dv = u[i] - u[j], v[i] - v[j]
        speed = (du * du + dv * dv) ** 0.5 + abs(omega[i]) * r[i] + abs(omega[j]) * r[j]
        if t:
            if hold:
                speed = _held_speed(speed, f["force"][row, EV2], onset, row)
            row += 1
        hc = min(h[i], h[j])
        inv_m = 1.0 / mass[i] + 1.0 / mass[j] + r[i] * r[i] / inertia[i] + r[j] * r[j] / inertia[j]
        best = min(best, step(hc, hc * 2.0 * min(r[i], r[j]), inv_m, speed,
                              _pair_length(mass[i], inertia[i], mass[j], inertia[j])))
    row = 0
    for fl, w, t in zip(f["wf"], f["ww"], f["wtouching"], strict=True):
        du, dv = u[fl] - f["wall_u"][w], v[fl] - f["wall_v"][w]
        speed = (du * du + dv * dv) ** 0.5 + abs(omega[fl]) * r[fl]
        if t:
            if hold:
                speed = _held_speed(speed, f["wforce"][row, EV2], wonset, row)
            row += 1
        inv_m = 1.0 / mass[fl] + r[fl] * r[fl] / inertia[fl]
        best = min(best, step(h[fl], h[fl] * 2.0 * r[fl], inv_m, speed,
                              _pair_length(mass[fl], inertia[fl], 0.0, 0.0)))
    return best


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("hold", [False, True])
@pytest.mark.parametrize("setting", ["ridging", "no_ridging", "no_reach", "kappa", "linear"])
def test_the_bound_is_the_minimum_of_every_pairs_step(seed, hold, setting):
    c = config.preset("ridging").contact
    k_ne, k_r, m, kappa, k_s, ridging = c.k_ne, c.k_r, c.m, c.mindlin_kappa, c.k_s, True
    law, reach_dt = ELASTIC_LAWS["energy"], 0.05
    if setting == "no_ridging":
        ridging = False
    elif setting == "no_reach":
        reach_dt = 0.0  # the energy root decides: no bound
    elif setting == "kappa":
        kappa = 1.25  # not the bound's exponent: every pair evaluated
    elif setting == "linear":
        law = ELASTIC_LAWS["linear"]
    assert (m, c.mindlin_kappa, ELASTIC_LAWS[c.elastic]) == (3.0, 1.5, ENERGY)
    f = field(seed)
    n = len(f["r"])
    inv_mass, rot = np.empty(n), np.empty(n)
    mass_terms(n, f["mass"], f["inertia"], f["r"], inv_mass, rot)
    modulus = plane_strain_modulus(9e9, 0.3)
    onset, wonset = np.zeros(len(f["pi"])), np.zeros(len(f["wf"]))
    onset_ref, wonset_ref = onset.copy(), wonset.copy()
    got = approach_time_step(
        f["pi"], f["pj"], len(f["pi"]), f["wf"], f["ww"], len(f["wf"]), f["wall_u"],
        f["wall_v"], f["touching"], f["wtouching"], f["force"], f["wforce"], onset, wonset,
        hold, f["h"], f["mass"], f["inertia"], f["r"], f["u"], f["v"], f["omega"], k_ne, k_r,
        m, kappa, k_s, ridging, 0.0, law, modulus, reach_dt, inv_mass, rot)
    want = reference(f, hold, onset_ref, wonset_ref, k_ne, k_r, m, kappa, k_s, ridging, 0.0,
                     law, modulus, reach_dt)
    assert got == want and 0.0 < got < 1e300
    # the held speeds are set for every touching pair, skipped by the bound or not
    assert onset.tobytes() == onset_ref.tobytes() and wonset.tobytes() == wonset_ref.tobytes()


def test_mass_terms_are_the_inverse_masses_terms():
    rng = np.random.default_rng(1)
    mass, inertia, r = (10.0 ** rng.uniform(3, 9, 50) for _ in range(3))
    inv_mass, rot = np.empty(50), np.empty(50)
    mass_terms(50, mass, inertia, r, inv_mass, rot)
    assert inv_mass.tobytes() == (1.0 / mass).tobytes()
    assert rot.tobytes() == (r * r / inertia).tobytes()
