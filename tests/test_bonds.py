"""Freeze–fracture bonds (paper §2.4, eqs 17–19) against analytic corner stresses."""

import math

import numpy as np
import pytest

from pdem import config
from pdem.bonds import BondMechanics, BondTable, freeze
from pdem.diagnostics import lead_segments, lead_statistics, sum_over_ranks
from pdem.floes import FloeSet
from pdem.geometry import field_from_polygons, voronoi_field
from pdem.kernels import bonds as kb
from pdem.kernels.bonds import INT0, INT1
from pdem.kernels.exactsum import new_partials
from pdem.simulation import Simulation

A = 1000.0  # square side (m)


def squares(n=2, side=A):
    """n squares in a row along x, touching."""
    sq = np.array([[0.0, 0.0], [side, 0.0], [side, side], [0.0, side]])
    field = field_from_polygons([sq + np.array([k * side, 0.0]) for k in range(n)],
                                thickness=1.0)
    return FloeSet.from_field(field)


def bond_config(*sets):
    cfg = config.preset("shear")
    return config.apply_overrides(cfg, ["bond.sigma_n=50e3", "bond.cohesion_ratio=2",
                                        "bond.stress_scale=1", "bond.damping_ratio=0",
                                        "bond.tan_theta=0.3", "time.dt_safety=0.2", *sets])


def moduli(cfg):
    e, nu = cfg.ice.youngs_modulus, cfg.ice.poisson_ratio
    return e * (1 - nu) / ((1 + nu) * (1 - 2 * nu)), e / (2 * (1 + nu))


def load(floes, cfg, dx, dy):
    """Bond mechanics of two frozen squares with B displaced by (dx, dy) (m)."""
    net = freeze(floes, 1e-3)
    mech = BondMechanics(cfg, net, BondTable.select(net, floes.gid))
    f = floes.copy()
    f.x[1] += dx
    f.y[1] += dy
    fx, fy, mz = np.zeros(2), np.zeros(2), np.zeros(2)
    stats = mech.forces(f, 0.0, fx, fy, mz)
    return mech, stats, fx, fy, mz


def test_freezing_finds_the_shared_face_with_its_geometry():
    floes = squares()
    net = freeze(floes, 1e-3)
    assert net.n == 1
    assert (net.gid_a[0], net.gid_b[0]) == (0, 1)
    assert net.length[0] == pytest.approx(A)
    assert net.rows[0, 15] == pytest.approx(A)  # lever L = A/2 + A/2
    assert len(net.vertex_xy) == 2


def test_voronoi_cover_bonds_every_shared_edge_and_shares_vertices():
    field = voronoi_field(domain=(10e3, 10e3), n_floes=60, seed=2)
    floes = FloeSet.from_field(field)
    net = freeze(floes, 1e-3)
    assert net.n == field.n_edges
    # Interior Voronoi vertices join three faces: each vertex id is used by 2-3 bonds.
    uses = np.bincount(np.concatenate([net.vertex_0, net.vertex_1]))
    assert uses.max() == 3 and uses.min() >= 1
    assert np.allclose(np.sort(net.length), np.sort(field.edge_lengths()))


def test_tension_force_is_stress_times_face_area():
    cfg = bond_config("bond.sigma_n=1e12")  # unbreakable
    e_n, _ = moduli(cfg)
    d = 1e-3
    mech, _, fx, fy, mz = load(squares(), cfg, d, 0.0)
    sigma = e_n * d / A  # eq (17), L = A
    # Four corners, each sigma x (A h / 4): B is pulled back with sigma A h.
    assert fx[1] == pytest.approx(-sigma * A * 1.0, rel=1e-9)
    assert fx[0] == -fx[1] and fy[1] == pytest.approx(0.0, abs=1e-6 * abs(fx[1]))
    assert mz[1] == pytest.approx(0.0, abs=1e-6 * abs(fx[1]) * A)
    assert bond_energy(mech) == pytest.approx(0.5 * (sigma * A) * d, rel=1e-9)


def bond_energy(mech):
    """The elastic energy (J) of a BondMechanics' last step."""
    p, cnt = new_partials(1)
    mech.partials(p, cnt, 0)
    return sum_over_ranks(p, cnt)[0]


def _first_break(cfg, direction, steps=4000, d_max=None, strength=1.0):
    """Increase B's displacement along direction in small steps; the first
    displacement (m) at which the bond fails, or None (strength: the bond's factor)."""
    floes = squares()
    net = freeze(floes, 1e-3)
    net.rows[:, kb.STRENGTH] = strength
    mech = BondMechanics(cfg, net, BondTable.select(net, floes.gid))
    f = floes.copy()
    x0, y0 = f.x[1], f.y[1]
    fx, fy, mz = np.zeros(2), np.zeros(2), np.zeros(2)
    for k in range(1, steps + 1):
        d = d_max * k / steps
        f.x[1] = x0 + d * direction[0]
        f.y[1] = y0 + d * direction[1]
        st = mech.forces(f, float(k), fx, fy, mz)
        if st.n_failed:
            return d, mech
    return None, mech


@pytest.mark.parametrize("scale", [1.0, 25.0])
def test_tension_breaks_when_eq19_first_holds(scale):
    cfg = bond_config(f"bond.stress_scale={scale}")
    e_n, _ = moduli(cfg)
    d_star = 50e3 * A / (e_n * scale)  # (sigma_n scale / sigma_n_bar)^2 = 1
    steps = 2000
    d_max = 2.0 * d_star
    d, mech = _first_break(cfg, (1.0, 0.0), steps, d_max)
    assert d is not None
    # The first increment at or beyond d_star (to round-off) breaks it.
    assert d_star <= d * (1 + 1e-9) and d - d_max / steps < d_star * (1 + 1e-9)
    assert mech.failed_ids == [0] and mech.table.n == 0


@pytest.mark.parametrize("factor", [0.4, 1.7])
def test_a_weaker_or_stronger_bond_breaks_at_its_own_strength(factor):
    """bond.weibull_modulus: each bond's sigma_n and C are factor x the configured ones."""
    cfg = bond_config()
    e_n, e_s = moduli(cfg)
    d_star = factor * 50e3 * A / e_n
    d, _ = _first_break(cfg, (1.0, 0.0), 2000, 2.0 * d_star, strength=factor)
    assert d_star <= d * (1 + 1e-9) and d - d_star / 1000 < d_star * (1 + 1e-9)
    s_star = factor * (2 * 50e3 - 0.3 * 50e3) * A / e_s  # pure shear, strength mode
    d, _ = _first_break(cfg, (0.0, 1.0), 2000, 2.0 * s_star, strength=factor)
    assert s_star <= d * (1 + 1e-9) and d - s_star / 1000 < s_star * (1 + 1e-9)


def test_weibull_strengths_have_mean_one_and_the_same_draw_on_every_call():
    from pdem.bonds import strength_factors

    f = strength_factors(200_000, 3.0, 7)
    assert f.mean() == pytest.approx(1.0, abs=5e-3)
    assert f.std() == pytest.approx(math.sqrt(math.gamma(1 + 2 / 3) / math.gamma(1 + 1 / 3) ** 2
                                              - 1), rel=1e-2)  # Weibull CV for modulus 3
    np.testing.assert_array_equal(f[:1000], strength_factors(1000, 3.0, 7))
    assert np.all(strength_factors(50, 0.0, 7) == 1.0)


@pytest.mark.parametrize("mode, strength", [("strength", 2 * 50e3 - 0.3 * 50e3),
                                            ("stress", 2 * 50e3)])
def test_pure_shear_breaks_at_the_mohr_coulomb_strength(mode, strength):
    cfg = bond_config(f"bond.shear_strength={mode}")
    _, e_s = moduli(cfg)
    d_star = strength * A / e_s  # eq (18) = sigma_s_bar
    steps = 2000
    d_max = 2.0 * d_star
    d, _ = _first_break(cfg, (0.0, 1.0), steps, d_max)
    assert d is not None
    assert d_star <= d * (1 + 1e-9) and d - d_max / steps < d_star * (1 + 1e-9)


def test_pure_compression_never_breaks():
    cfg = bond_config()
    e_n, _ = moduli(cfg)
    d_star = 50e3 * A / e_n
    # 1000 times the tensile failure displacement, pushed into floe A.
    d, mech = _first_break(cfg, (-1.0, 0.0), 500, 1000 * d_star)
    assert d is None
    assert mech.table.n == 1 and mech.table.state[0, INT0] == 2 and mech.table.state[0, INT1] == 2


@pytest.mark.parametrize("scale, factor", [(1.0, 1.0), (25.0, 1.0), (1.0, 1.6)])
def test_compression_crushes_at_the_compressive_strength(scale, factor):
    """bond.compressive_strength: an end pushed to s (-sigma_n) = sigma_c x its strength
    factor crushes the face and the whole bond fails (off, test above: never)."""
    sigma_c = 268.8e3
    cfg = bond_config(f"bond.stress_scale={scale}", f"bond.compressive_strength={sigma_c}")
    e_n, _ = moduli(cfg)
    d_star = factor * sigma_c * A / (e_n * scale)  # eq (17): -sigma_n = e_n d / L
    steps = 2000
    d, mech = _first_break(cfg, (-1.0, 0.0), steps, 2.0 * d_star, strength=factor)
    assert d is not None
    assert d_star <= d * (1 + 1e-9) and d - 2.0 * d_star / steps < d_star * (1 + 1e-9)
    assert mech.failed_ids == [0] and mech.table.n == 0


def test_one_crushed_end_fails_the_whole_bond():
    """B turned about the face's lower end: only the upper end is pressed in, past its
    strength, and both ends go (the lower one is far below (19))."""
    cfg = bond_config("bond.compressive_strength=1e4")
    floes = squares()
    net = freeze(floes, 1e-3)
    mech = BondMechanics(cfg, net, BondTable.select(net, floes.gid))
    f = floes.copy()
    e_n, _ = moduli(cfg)
    push = 2.0 * 1e4 * A / e_n  # the upper end twice as far in as sigma_c needs
    angle = push / A  # a turn of B about the face's lower end (A, 0)
    c, s_ = math.cos(angle), math.sin(angle)
    rx, ry = f.x[1] - A, f.y[1] - 0.0
    f.x[1], f.y[1] = A + c * rx - s_ * ry, c * ry + s_ * rx
    f.theta[1] += angle
    stats = mech.forces(f, 0.0, np.zeros(2), np.zeros(2), np.zeros(2))
    res = mech._get("res", 1, cols=kb.NBOUT)
    assert stats.n_failed == 1 and res[0, kb.BROKE_END] == 2
    assert abs(res[0, kb.SIG_N]) < 1e-6 * 50e3  # the lower end: no tension to speak of
    assert mech.table.n == 0


@pytest.mark.parametrize("crushing", [False, True])
def test_a_bond_hinged_on_one_end_crushes_when_its_broken_end_is_pressed_in(crushing):
    """A bond whose upper end broke (a hinge on its lower end) and B turned about that
    end into A: the broken end's faces overlap by twice the crushing closing. With
    bond.compressive_strength the bond crushes (both ends gone, the pair meets by
    contact); without it the hinge holds and the pair would turn into itself."""
    sets = ["bond.compressive_strength=1e4"] if crushing else []
    cfg = bond_config(*sets)
    floes = squares()
    net = freeze(floes, 1e-3)
    mech = BondMechanics(cfg, net, BondTable.select(net, floes.gid))
    t = mech.table
    upper = int(np.argmax(t.state[0, [kb.AY0, kb.AY1]]))  # the end at y = A
    t.state[0, INT0 + upper] = 0.0
    f = floes.copy()
    e_n, _ = moduli(cfg)
    angle = 2.0 * 1e4 * A / e_n / A  # the upper end twice the crushing closing in
    c, s_ = math.cos(angle), math.sin(angle)
    rx, ry = f.x[1] - A, f.y[1] - 0.0
    f.x[1], f.y[1] = A + c * rx - s_ * ry, c * ry + s_ * rx
    f.theta[1] += angle
    stats = mech.forces(f, 0.0, np.zeros(2), np.zeros(2), np.zeros(2))
    assert stats.n_failed == (1 if crushing else 0)
    assert mech.table.n == (0 if crushing else 1)


def test_mohr_coulomb_compressive_strength_touches_the_line():
    """The uniaxial Mohr circle of sigma_c is tangent to tau = C + sigma tan(phi)."""
    from pdem.bonds import mohr_coulomb_compressive_strength

    for c, t in ((100e3, 0.3), (5e3, 0.0), (1e5, 1.0)):
        s_c = mohr_coulomb_compressive_strength(c, t)
        # distance from the circle's centre (s_c/2, 0) to the line t sigma - tau + C = 0
        distance = abs(t * s_c / 2 + c) / math.hypot(t, 1.0)
        assert distance == pytest.approx(s_c / 2, rel=1e-13)
    assert mohr_coulomb_compressive_strength(0.0, 0.3) == 0.0
    assert mohr_coulomb_compressive_strength(5e3, 0.0) == pytest.approx(1e4, rel=1e-15)


def test_a_frozen_strip_pulled_apart_breaks_into_two_pieces_conserving_momentum():
    n = 6
    floes = squares(n)
    half = n // 2
    v0 = 0.05
    floes.u[:half] = -v0
    floes.u[half:] = v0
    cfg = config.apply_overrides(bond_config("bond.sigma_n=20e3"), [
        "drag.enabled=false", "domain.walls=[]", "contact.energy_length=30",
        "time.dt_safety=0.02"])
    sim = Simulation(floes, cfg)
    p0 = float(np.dot(sim.floes.mass, sim.floes.u))
    e0 = sim.diagnostics()["kinetic_energy"]
    energies = []
    while sim.time < 200.0:
        sim.step()
        r = sim.diagnostics()
        energies.append((r["kinetic_energy"] + r["bond_energy"], r["n_broken_bonds"]))
    f = sim.floes
    assert float(np.dot(f.mass, f.u)) == pytest.approx(p0, abs=1e-9 * np.abs(f.mass * v0).sum())
    assert float(np.dot(f.mass, f.v)) == pytest.approx(0.0, abs=1e-9 * np.abs(f.mass * v0).sum())
    # Energy is conserved while the strip is intact (leapfrog, undamped bonds; the
    # kinetic energy of half-step velocities is off by O(omega dt)) ...
    intact = [e for e, nb in energies if nb == 0]
    assert intact and max(abs(e - e0) for e in intact) < 5e-3 * e0
    # ... and never created afterwards (the broken bond's energy is released).
    assert max(e for e, _ in energies) < e0 * (1 + 1e-3)
    # Two pieces: the failed bonds cut the chain once, the halves drift apart.
    assert sim.diagnostics()["n_broken_bonds"] == 1
    assert f.u[:half].max() < 0.0 < f.u[half:].min()
    assert f.x[half] - f.x[half - 1] > A


def test_leads_are_connected_chains_of_failed_bonds():
    field = voronoi_field(domain=(10e3, 10e3), n_floes=80, seed=4)
    net = freeze(FloeSet.from_field(field), 1e-3)
    # The bonds around one interior floe: a closed chain, one lead.
    g = 40
    ring = np.flatnonzero((net.gid_a == g) | (net.gid_b == g))
    n, length = lead_statistics(net, ring)
    assert n == 1 and length == pytest.approx(net.length[ring].sum())
    # Two far-apart single bonds: two leads.
    far = [int(ring[0])]
    xy = net.vertex_xy
    mid = 0.5 * (xy[net.vertex_0] + xy[net.vertex_1])
    far.append(int(np.argmax(np.hypot(*(mid - mid[far[0]]).T))))
    assert lead_statistics(net, np.array(far))[0] == 2
    assert lead_statistics(net, np.zeros(0, dtype=np.int64)) == (0, 0.0)
    # Oracle: shapely merges the broken faces into the same number of lines.
    import shapely

    rng = np.random.default_rng(0)
    ids = np.sort(rng.choice(net.n, 40, replace=False))
    lines = shapely.multilinestrings(
        [[xy[net.vertex_0[k]], xy[net.vertex_1[k]]] for k in ids])
    merged = shapely.line_merge(shapely.unary_union(lines))
    parts = shapely.get_parts(merged)
    # connected components of the union of segments
    groups = shapely.get_parts(shapely.unary_union(
        [shapely.buffer(p, 1e-6) for p in parts]))
    assert lead_statistics(net, ids)[0] == len(groups)


def test_lead_segments_split_leads_at_junctions():
    import shapely

    field = voronoi_field(domain=(10e3, 10e3), n_floes=80, seed=4)
    net = freeze(FloeSet.from_field(field), 1e-3)
    xy = net.vertex_xy

    def ring_of(g):
        return np.flatnonzero((net.gid_a == g) | (net.gid_b == g))

    def closed(ids):  # every vertex joins exactly two of the bonds
        return np.all(np.bincount(np.concatenate([net.vertex_0[ids], net.vertex_1[ids]]))
                      [np.concatenate([net.vertex_0[ids], net.vertex_1[ids]])] == 2)

    ring = ring_of(next(g for g in range(80) if closed(ring_of(g))))  # an interior floe
    assert lead_segments(net, ring) == 1  # a closed loop without junctions
    # A spoke leaving the ring at one of its vertices makes a junction there:
    # the loop (junction to junction) and the spoke, in one lead.
    on_ring = set(net.vertex_0[ring]) | set(net.vertex_1[ring])
    spoke = next(k for k in range(net.n) if k not in set(ring)
                 and (net.vertex_0[k] in on_ring) != (net.vertex_1[k] in on_ring))
    ids = np.sort(np.append(ring, spoke))
    assert lead_statistics(net, ids)[0] == 1
    assert lead_segments(net, ids) == 2
    assert lead_segments(net, np.zeros(0, dtype=np.int64)) == 0
    # Oracle: shapely's line_merge joins lines exactly at the points where two meet.
    rng = np.random.default_rng(1)
    for count in (10, 60, 150):
        ids = np.sort(rng.choice(net.n, count, replace=False))
        lines = shapely.multilinestrings(
            [[xy[net.vertex_0[k]], xy[net.vertex_1[k]]] for k in ids])
        merged = shapely.get_parts(shapely.line_merge(lines))
        assert lead_segments(net, ids) == len(merged)
        assert lead_segments(net, ids) >= lead_statistics(net, ids)[0]


def test_bonded_pairs_feel_no_contact_force_failed_pairs_do():
    floes = squares()
    floes.x[1] -= 1.0  # 1 m overlap: a contact if not bonded
    cfg = bond_config("bond.sigma_n=1e12", "drag.enabled=false", "domain.walls=[]",
                      "contact.energy_length=30")
    net = freeze(squares(), 1e-3)  # frozen before the overlap: bonded at this overlap
    sim = Simulation(floes, cfg, bonds=net)
    sim.step()
    assert sim.contact_stats.n_contacts == 0
    assert math.isfinite(sim.bond_stats.dt_critical)
    cfg2 = config.apply_overrides(cfg, ["bond.enabled=false"])
    sim2 = Simulation(squares().take(np.arange(2)), cfg2)
    sim2.floes.x[1] -= 1.0
    sim2.step()
    assert sim2.contact_stats.n_contacts == 1


def test_a_crushed_pair_meets_by_contact_and_keeps_its_momentum():
    """bond.compressive_strength: two bonded squares driven together (no drag) crush
    their bond once the face's compression reaches sigma_c; from then on they touch by
    contact, and the total momentum stays what it was to round-off."""
    sigma_c = 2e3  # the pair closes to 4 d_star without it (its kinetic energy)
    cfg = bond_config("bond.sigma_n=1e12", "drag.enabled=false", "domain.walls=[]",
                      "contact.energy_length=30", f"bond.compressive_strength={sigma_c}")
    floes = squares()
    net = freeze(floes, 1e-3)
    floes.u[0], floes.u[1] = 0.005, -0.005
    sim = Simulation(floes, cfg, bonds=net)
    p0 = float(np.sum(sim.floes.mass * sim.floes.u))
    e_n, _ = moduli(cfg)
    d_star = sigma_c * A / e_n  # eq (17): the closing at which the face crushes
    while sim.bonds.table.n and sim.time < 100.0:
        sim.step()
    assert sim.bonds.table.n == 0 and sim.bonds.failed_ids == [0]
    closing = A - (sim.floes.x[1] - sim.floes.x[0])
    # crushed on reaching d_star: at most the closing of the step it crushed in beyond
    assert d_star <= closing < d_star + 0.01 * sim.dt
    touched = 0
    for _ in range(20):
        sim.step()
        touched += sim.contact_stats.n_contacts
    assert touched == 20  # every step after the crush: one contact
    p = float(np.sum(sim.floes.mass * sim.floes.u))
    assert abs(p - p0) <= 1e-12 * float(np.sum(sim.floes.mass)) * 0.005


def _ringing_pair(zeta, dt=None, steps=None, t_end=None):
    """Two bonded squares pulled apart at ±2 mm/s, no drag: the gap's history (s, m)
    and the analytic decay rate (1/s) of its amplitude, c inv_m / 2 with c = 2 c_d the
    two ends' dashpots c_d = 2ζ√(k_n/inv_m') on the relative translation (inv_m = 2/m;
    inv_m' adds the rotation arms r²/I of both floes at the face end, docs/model.md §8)."""
    floes = squares()
    net = freeze(floes, 1e-3)
    floes.u[0], floes.u[1] = -2e-3, 2e-3
    sets = ["bond.sigma_n=1e12", f"bond.damping_ratio={zeta}", "drag.enabled=false",
            "domain.walls=[]"]
    if dt is not None:  # coarse on purpose: beyond pdem's bound, which counts rotation
        sets += [f"time.dt={float(dt)!r}", "time.allow_unstable_dt=true"]
    cfg = bond_config(*sets)
    sim = Simulation(floes, cfg, bonds=net)
    e_n, _ = moduli(cfg)
    kn = e_n * 0.5 * A * 1.0 / A  # one end: two corners of A h/4, lever L = A
    m, inertia = floes.mass[0], floes.inertia[0]
    inv_m = 2.0 / m
    arm = 2.0 * (0.5 * A * A) / inertia  # r² = (A/2)² + (A/2)² from each centroid
    c_d = 2.0 * zeta * (kn / (inv_m + arm)) ** 0.5
    omega_n = (2.0 * kn * inv_m) ** 0.5
    t, gap = [], []
    n = 0
    while (steps is None or n < steps) and (t_end is None or sim.time < t_end):
        sim.step()
        n += 1
        t.append(sim.time)
        gap.append(sim.floes.x[1] - sim.floes.x[0] - A)
    return np.array(t), np.array(gap), 2.0 * c_d * inv_m / 2.0, omega_n


def _decay_rate(t, gap):
    """The amplitude's decay rate (1/s) from a fit of log |gap| at its maxima."""
    inner = (gap[1:-1] > gap[:-2]) & (gap[1:-1] >= gap[2:]) & (gap[1:-1] > 0)
    k = np.flatnonzero(inner) + 1
    assert len(k) >= 3, "fewer than three oscillations"
    return -np.polyfit(t[k], np.log(gap[k]), 1)[0]


@pytest.mark.parametrize("zeta", [0.2, 0.5])
def test_bond_damping_decays_at_the_analytic_rate(zeta):
    """At the automatic step the amplitude decays as exp(-c inv_m t / 2) (within 7 %:
    the exact-decay factor is taken for the end's fastest motion, with rotation, so
    the slower translation is damped a little less, docs/model.md §8)."""
    _, _, rate, omega_n = _ringing_pair(zeta, steps=1)
    t, gap, rate, _ = _ringing_pair(zeta, t_end=8 * 2 * np.pi / omega_n)
    assert _decay_rate(t, gap) == pytest.approx(rate, rel=0.07)


@pytest.mark.parametrize("omega_dt", [0.6, 1.2])
def test_coarse_steps_never_damp_the_bonds_more_than_the_dashpot(omega_dt):
    """An explicit dashpot over-damps at coarse steps (its step removes γ dt of the
    relative velocity, more than the 1 - exp(-γ dt) that the dashpot removes over dt);
    the exact-decay form damps at most at the analytic rate."""
    _, _, rate, omega_n = _ringing_pair(0.5, steps=1)
    t, gap, rate, _ = _ringing_pair(0.5, dt=omega_dt / omega_n,
                                    t_end=8 * 2 * np.pi / omega_n)
    assert 0.5 * rate < _decay_rate(t, gap) <= 1.01 * rate


def test_critically_damped_bonds_stay_stable_beyond_the_explicit_dashpot_limit():
    """ζ = 1 at ω dt = 1.3: an explicit dashpot is unstable there (ω²dt² + 2γdt > 4);
    the exact-decay form rings down."""
    _, _, rate, omega_n = _ringing_pair(1.0, steps=1)
    gamma = 2.0 * rate
    dt = 1.3 / omega_n
    assert (omega_n * dt) ** 2 + 2 * gamma * dt > 4.0
    _, gap, _, _ = _ringing_pair(1.0, dt=dt, steps=400)
    first = np.abs(gap[:20]).max()
    assert np.all(np.isfinite(gap)) and np.abs(gap[-50:]).max() < 1e-3 * first


@pytest.mark.parametrize("mode", ["strength", "stress"])
def test_needed_strength_is_where_eq19_starts_to_hold(mode):
    """A bond loaded in tension and shear: below its needed strength it breaks, above
    it holds; in pure tension the need is the scaled normal stress."""
    d = (2e-4, 3e-4)  # opening and sliding of floe B (m)
    cfg = bond_config("bond.sigma_n=1e12", f"bond.shear_strength={mode}",
                      "bond.stress_scale=3")
    mech, *_ = load(squares(), cfg, *d)
    ids, need = mech.needed_strength()
    assert list(ids) == [0] and need[0] > 0
    for factor, breaks in ((0.999, True), (1.001, False)):
        c = bond_config(f"bond.sigma_n={float(need[0] * factor)!r}", f"bond.shear_strength={mode}",
                        "bond.stress_scale=3")
        _, stats, *_ = load(squares(), c, *d)
        assert stats.n_failed == int(breaks), (factor, mode)
    e_n, _ = moduli(cfg)
    mech, *_ = load(squares(), cfg, d[0], 0.0)
    assert mech.needed_strength()[1][0] == pytest.approx(3 * e_n * d[0] / A, rel=1e-9)
