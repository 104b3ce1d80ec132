"""Shortcuts in the force kernels that skip a root must give the root's bits.

pdem.kernels.forces.min_root(cap, q, k) = min(cap, q^(1/k)) skips the pow when q is
far above cap^k; near the boundary it must take the root, and everywhere its value
must be Python's (libm's) min(cap, q ** (1/k)) to the bit (the documented results
keep their bits, issue 18)."""

import math

import numpy as np
import pytest

from pdem.kernels.forces import min_root


def reference(cap, q, k):
    return min(q ** (1.0 / k), cap)


@pytest.mark.parametrize("k", [2.0, 3.0, 1.5])
def test_min_root_is_min_of_the_root_to_the_bit(k):
    rng = np.random.default_rng(int(k * 10))
    caps = 10.0 ** rng.uniform(-12, 6, 4000)
    # q across the boundary cap^k: far below, far above, and within a few ulps to 1e-9
    rel = np.concatenate([10.0 ** rng.uniform(-6, 6, 1000), 1.0 + rng.normal(0, 1e-15, 1000),
                          1.0 + rng.normal(0, 1e-12, 1000), 1.0 + rng.normal(0, 1e-9, 1000)])
    shortcut = 0
    for cap, r in zip(caps, rel, strict=True):
        q = cap ** k * r
        got = min_root(cap, q, k)
        assert got == reference(cap, q, k), (cap, q, k)
        shortcut += got == cap and q ** (1.0 / k) != cap
    assert shortcut > 1000  # the shortcut's side is exercised
    for cap in (math.inf, 0.0):
        for q in (0.0, 1e-30, 2.0, 1e30):
            assert min_root(cap, q, k) == reference(cap, q, k)


@pytest.mark.parametrize("ell", [0.0, 30.0])
def test_contact_forces_of_a_batch_are_those_of_each_contact_alone(ell):
    """contact_forces keeps c = m k_ne l^(4-3m) while the energy length l (here the
    contact thickness h, or ell) repeats and skips the yield volume's root when the
    volume is far below it: a batch of contacts of mixed thickness, yielding and not,
    must give each contact the row it gets alone (where nothing is kept)."""
    from pdem.kernels.contact import AREA, CPX, CPY, DVDT, NCOL, SX, SY, VOL
    from pdem.kernels.forces import ENERGY, NFCOL, contact_forces

    rng = np.random.default_rng(5)
    n, nf = 300, 40
    x, y = rng.uniform(0, 1e4, nf), rng.uniform(0, 1e4, nf)
    u, v, om = rng.normal(0, 0.3, nf), rng.normal(0, 0.3, nf), rng.normal(0, 1e-4, nf)
    mass, inertia = rng.uniform(1e8, 1e9, nf), rng.uniform(1e13, 1e14, nf)
    ia = rng.integers(0, nf // 2, n)
    ib = rng.integers(nf // 2, nf, n)
    ib[::17] = -1  # walls
    h = rng.choice([0.5, 1.0, 1.0, 2.0], n)
    geom = np.zeros((n, NCOL))
    geom[:, AREA] = 10.0 ** rng.uniform(-2, 4, n)
    geom[:, VOL] = geom[:, AREA] * h
    geom[:, SX], geom[:, SY] = rng.normal(0, 200, n), rng.normal(0, 200, n)
    geom[:, CPX], geom[:, CPY] = x[ia] + rng.normal(0, 50, n), y[ia] + rng.normal(0, 50, n)
    geom[:, DVDT] = rng.normal(0, 10, n)
    vp0 = geom[:, VOL] * rng.choice([0.0, 0.5, 0.99], n)
    state0 = [vp0, rng.normal(0, 1e-3, n), rng.normal(0, 1e-3, n), np.zeros(n)]
    fixed_u, fixed_v = rng.normal(0, 0.1, n), rng.normal(0, 0.1, n)
    k = dict(k_ne=1e7, k_np=5e5, k_r=2e4, eta=5e6, m=3.0, mu=0.3, kappa=1.5, k_s=1e5)

    def run(rows):
        st = [a[rows].copy() for a in state0]
        out = np.zeros((len(rows), NFCOL))
        contact_forces(geom[rows], len(rows), ia[rows], ib[rows], x, y, u, v, om, mass,
                       inertia, *st, k["k_ne"], k["k_np"], k["k_r"], k["eta"], k["m"], k["mu"],
                       k["kappa"], k["k_s"], True, ell, ENERGY, 0.0, 1e-2, 1e-2, 1e-2, 1.0,
                       fixed_u[rows], fixed_v[rows], out)
        return out, st

    out, st = run(np.arange(n))
    plastic = 0
    for p in range(n):
        o1, s1 = run(np.array([p]))
        assert np.array_equal(o1[0], out[p]), p
        assert all(np.array_equal(a[0], b[p]) for a, b in zip(s1, st, strict=True)), p
        plastic += o1[0, 6] > 0
    assert 0 < plastic < n  # both branches
