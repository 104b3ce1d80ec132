"""Periodic boundaries (domain.periodic): the seam is invisible to the physics.

Shifting the field along a periodic axis changes no force; a cover that drifts
across the seam moves as it does in a wider basin without one; momentum is kept
with contacts across the seam; and a decomposed periodic run (the first and last
slabs neighbours, or one slab along the axis: a rank its own neighbour) is
bitwise the one-rank run, also while bonds break across the seam.
"""

import numpy as np
import pytest
from mpi4py import MPI

from pdem import config, walls
from pdem.bonds import freeze
from pdem.config import ConfigError
from pdem.floes import FloeSet
from pdem.forcing import ShearFlow
from pdem.geometry import voronoi_field
from pdem.kernels.forces import VPN
from pdem.parallel import Decomposition
from pdem.parallel.exchange import FloeExchange
from pdem.periodic import periods, wrap_floes
from pdem.simulation import Simulation

STATE = ("x", "y", "theta", "u", "v", "omega")
# the shear preset's ridging law (as tests/test_parallel.py): small packed fields
P_STAR = ["contact.k_r=2.75e4", "contact.k_np=5e5"]


def periodic_cfg(side, axes, *sets, preset="ridging"):
    lx, ly = side if isinstance(side, tuple) else (side, side)
    keep = [w for w, a in (("left", "x"), ("right", "x"), ("bottom", "y"), ("top", "y"))
            if a not in axes]
    return config.apply_overrides(config.preset(preset), [
        *P_STAR, f"domain.size=[{lx!r}, {ly!r}]", f"domain.periodic={list(axes)!r}",
        f"domain.walls={keep!r}", "parallel.halo_skin=1.0", *sets])


def packed(n=400, side=300.0, seed=3, jitter=0.3, speed=1.0):
    """A Voronoi field of small floes, jittered so that neighbours overlap, moving."""
    floes = FloeSet.from_field(voronoi_field(domain=(side, side), n_floes=n, seed=seed))
    rng = np.random.default_rng(seed)
    floes.x += rng.normal(0.0, jitter, n)
    floes.y += rng.normal(0.0, jitter, n)
    floes.u[:] = rng.normal(0.0, speed, n)
    floes.v[:] = rng.normal(0.0, speed, n)
    floes.omega[:] = rng.normal(0.0, 0.02 * speed, n)
    return floes


def basin_walls(cfg):
    lx, ly = cfg.domain.size
    return walls.box((0.0, 0.0, lx, ly), sides=cfg.domain.walls)


def seam_contacts(sim):
    """Contacts of the last step whose floe B was brought across a seam."""
    m = sim.mechanics
    if m.shx is None or not m.n:
        return 0
    return int(np.count_nonzero((m.shx[: m.n] != 0) | (m.shy[: m.n] != 0)))


# ---- forces do not see the seam ------------------------------------------------------
@pytest.mark.parametrize("axes, shift", [("x", (150.0 + 0.123, 0.0)),
                                         ("y", (0.0, 100.0 + 0.0456)),
                                         ("xy", (150.0 + 0.123, 100.0 + 0.0456)),
                                         ("xy", (-77.7, 221.3))])
@pytest.mark.parametrize("bonded", [False, True])
def test_shifting_the_field_along_periodic_axes_gives_the_same_forces(axes, shift, bonded):
    """Forces and moments on every floe, contacts and bonds, for the field and the
    field shifted along the periodic axes and wrapped: the same to 1e-12 of the
    largest (a rounding of positions is all that differs)."""
    side = 300.0
    cfg = periodic_cfg(side, axes, f"bond.enabled={str(bonded).lower()}", "drag.enabled=false",
                       "bond.sigma_n=1e9")

    def field():
        f = packed()
        if not bonded:
            return f, None
        g = FloeSet.from_field(voronoi_field(domain=(side, side), n_floes=400, seed=3))
        net = freeze(g, cfg.bond.freeze_tolerance, period=periods(cfg))  # bonds across too
        return f, net

    out = []
    for s in ((0.0, 0.0), shift):
        f, net = field()
        f.x += s[0]
        f.y += s[1]
        wrap_floes(f, periods(cfg))
        sim = Simulation(f, cfg, walls=basin_walls(cfg), bonds=net)
        fx, fy, mz, stats, bstats = sim._forces(1e-4)
        out.append((fx.copy(), fy.copy(), mz.copy(), stats, bstats, seam_contacts(sim)))
    (a, b) = out
    for k, name in enumerate(("fx", "fy", "mz")):
        scale = np.abs(a[k]).max()
        assert scale > 0
        np.testing.assert_allclose(b[k], a[k], rtol=0, atol=1e-12 * scale, err_msg=name)
    assert a[3].n_contacts == b[3].n_contacts
    assert a[4].n_bonds == b[4].n_bonds
    if not bonded:
        assert a[3].n_contacts > 100
        assert b[5] > 5, "no contact across the seam in the shifted field"
    else:  # a bonded pair feels no contact force: the bonds act across the seam
        ia, ib = np.searchsorted(f.gid, net.gid_a), np.searchsorted(f.gid, net.gid_b)
        n_seam = np.count_nonzero((np.abs(f.x[ia] - f.x[ib]) > side / 2)
                                  | (np.abs(f.y[ia] - f.y[ib]) > side / 2))
        assert b[4].n_bonds > 900 and n_seam > 5


def test_a_periodic_cover_is_frozen_across_the_seam():
    """A Voronoi cover of the basin tiles the periodic plane: freezing bonds the floes
    on either side of each periodic seam, and the faces add up to the same length on
    both sides (the seam is as long as the basin)."""
    side = (300.0, 200.0)
    g = FloeSet.from_field(voronoi_field(domain=side, n_floes=300, seed=5))
    plain = freeze(g, 1e-3)
    both = freeze(g, 1e-3, period=side)
    xonly = freeze(g, 1e-3, period=(side[0], 0.0))
    assert plain.n < xonly.n < both.n
    new = ~np.isin(both.gid_a * 10**6 + both.gid_b, plain.gid_a * 10**6 + plain.gid_b)
    xa, xb = g.x[both.gid_a[new]], g.x[both.gid_b[new]]
    ya, yb = g.y[both.gid_a[new]], g.y[both.gid_b[new]]
    across_x = np.abs(xa - xb) > side[0] / 2
    across_y = np.abs(ya - yb) > side[1] / 2
    assert np.all(across_x | across_y)
    # the faces across each seam cover it (corner floes may share a face across both)
    assert both.length[new][across_x].sum() == pytest.approx(side[1], rel=1e-9)
    assert both.length[new][across_y].sum() == pytest.approx(side[0], rel=1e-9)
    # anchors: the face ends of a seam bond, placed with each floe, are one period apart
    from pdem.kernels import bonds as kb

    k = np.flatnonzero(new)[0]
    r = both.rows[k]
    ia, ib = both.gid_a[k], both.gid_b[k]
    pa = np.array([g.x[ia] + r[kb.AX0], g.y[ia] + r[kb.AY0]])
    pb = np.array([g.x[ib] + r[kb.BX0], g.y[ib] + r[kb.BY0]])
    gap = pb - pa
    gap -= np.round(gap / np.array(side)) * np.array(side)
    assert np.hypot(*gap) < 1e-6


# ---- a floe across the seam keeps its state ------------------------------------------
@pytest.mark.parametrize("bonded", [False, True])
def test_a_cover_drifting_across_the_seam_moves_as_in_a_wider_basin(bonded):
    """A cover of 120 floes 120 m wide straddles the seam x = L of a periodic basin
    and drifts east at 15-30 m/s (no drag: only relative motions matter) with random
    motions on top: contacts and bonds act
    across the seam, floes cross it and are wrapped, keeping velocity, spin, pair
    state and bonds. The same cover in a basin twice as wide without a seam (where
    it does not cross anything) gives the same trajectory to round-off."""
    lx, ly, w = 300.0, 120.0, 120.0
    # steps within the stability bound of the contacts, and of the (softer) bonds
    # (and random motions that break some 10 % of the bonds)
    dt, drift, rel = (1e-3, 30.0, 0.2) if bonded else (2e-3, 15.0, 0.5)
    sets = [f"bond.enabled={str(bonded).lower()}", "drag.enabled=false", f"time.dt={dt}",
            "bond.sigma_n=1e5", "ice.youngs_modulus=1e8", "time.fault_overlap_fraction=100"]
    wide = periodic_cfg((2 * lx, ly), "", *sets)
    wide = config.apply_overrides(wide, ["domain.walls=[]"])
    seam = periodic_cfg((lx, ly), "x", *sets)
    seam = config.apply_overrides(seam, ["domain.walls=[]"])

    def field():
        f = FloeSet.from_field(voronoi_field(domain=(w, ly), n_floes=120, seed=7))
        rng = np.random.default_rng(7)
        net = freeze(f, 1e-3) if bonded else None
        f.x += lx - 0.5 * w  # straddles x = lx
        if not bonded:
            f.x += rng.normal(0.0, 0.3, f.n)
            f.y += rng.normal(0.0, 0.3, f.n)
        f.u[:] = drift + rng.normal(0.0, rel, f.n)
        f.v[:] = rng.normal(0.0, rel, f.n)
        f.omega[:] = rng.normal(0.0, 0.02 * rel, f.n)
        return f, net

    f, net = field()
    ref = Simulation(f, wide, bonds=net)
    f, net = field()
    per = Simulation(f, seam, bonds=net)
    crossed = set()
    seam_pairs = 0
    for _ in range(600):
        ref.step()
        per.step()
        seam_pairs = max(seam_pairs, seam_contacts(per))
        crossed |= set(per.floes.gid[per.floes.x < 0.5 * lx].tolist())
    assert len(crossed) > 10, "too few floes crossed the seam"
    assert np.all((per.floes.x >= 0) & (per.floes.x < lx))
    a, b = per.floes, ref.floes
    x_ref = np.where(b.x >= lx, b.x - lx, b.x)
    np.testing.assert_allclose(a.x, x_ref, rtol=0, atol=1e-9)  # seen: 1e-11 m
    np.testing.assert_allclose(a.y, b.y, rtol=0, atol=1e-9)
    for name in ("theta", "u", "v", "omega"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0,
                                   atol=1e-8 * np.abs(getattr(b, name)).max(), err_msg=name)
    # pair state: the same contacts, the same ridged volumes and springs
    tp, tr = per.mechanics.pairs, ref.mechanics.pairs
    np.testing.assert_array_equal(tp.key_a[: tp.n], tr.key_a[: tr.n])
    np.testing.assert_array_equal(tp.key_b[: tp.n], tr.key_b[: tr.n])
    np.testing.assert_allclose(tp.state[: tp.n], tr.state[: tr.n], rtol=1e-6, atol=1e-12)
    assert tr.n > (10 if bonded else 50)
    dp, dr = per.diagnostics(), ref.diagnostics()
    for key in ("n_contacts", "n_ridges", "n_bonds", "n_broken_bonds"):
        assert dp[key] == dr[key], key
    assert dp["normal_force"] == pytest.approx(dr["normal_force"], rel=1e-6)
    if bonded:
        bp, br = per.bonds.table, ref.bonds.table
        np.testing.assert_array_equal(bp.key_a[: bp.n], br.key_a[: br.n])
        np.testing.assert_allclose(bp.state[: bp.n], br.state[: br.n], rtol=0, atol=1e-9)
        assert dp["bond_energy"] == pytest.approx(dr["bond_energy"], rel=1e-6)
        assert 0 < dr["n_broken_bonds"] < 0.5 * dr["n_bonds"]
        # bonds across the seam (floes on either side of it) held and acted
        xa = a.x[np.searchsorted(a.gid, bp.key_a[: bp.n])]
        xb = a.x[np.searchsorted(a.gid, bp.key_b[: bp.n])]
        assert np.count_nonzero(np.abs(xa - xb) > 0.5 * lx) > 5
    else:
        assert seam_pairs > 10


# ---- momentum ---------------------------------------------------------------------------
def test_momentum_is_kept_with_contacts_across_the_seam():
    """No drag, no walls, periodic in x and y: every contact force acts on both floes
    with opposite signs, across the seam too (one computation per pair), so the total
    momentum changes only by the rounding of the per-floe sums."""
    side = 300.0
    cfg = periodic_cfg(side, "xy", "drag.enabled=false")
    f = packed(side=side)
    sim = Simulation(f, cfg)
    p0 = np.array([np.sum(f.mass * f.u), np.sum(f.mass * f.v)])
    impulse, seam = 0.0, 0
    for _ in range(300):
        u, v = f.u.copy(), f.v.copy()
        sim.step()
        impulse += float(np.sum(f.mass * (np.abs(f.u - u) + np.abs(f.v - v))))
        seam = max(seam, seam_contacts(sim))
    f = sim.floes
    p1 = np.array([np.sum(f.mass * f.u), np.sum(f.mass * f.v)])
    assert seam > 20 and impulse > 10 * np.abs(p0).max()
    # seen: 2e-9 kg m/s of 1.8e8 (the rounding of the sum of m u itself)
    assert np.abs(p1 - p0).max() <= 1e-15 * impulse
    # the same field without the seams, in a closed box, does exchange momentum
    # with the walls: the check above can fail
    boxed = config.apply_overrides(cfg, ["domain.periodic=[]",
                                         'domain.walls=["left", "right", "bottom", "top"]'])
    g = packed(side=side)
    sim = Simulation(g, boxed, walls=basin_walls(boxed))
    for _ in range(300):
        sim.step()
    p2 = np.array([np.sum(g.mass * g.u), np.sum(g.mass * g.v)])
    assert np.abs(p2 - p0).max() > 1e-6 * impulse


# ---- configuration -----------------------------------------------------------------------
def test_a_wall_on_a_periodic_side_is_a_config_error():
    with pytest.raises(ConfigError, match=r"domain.periodic.*domain.walls.*left and right"):
        config.apply_overrides(config.Config(), ["domain.periodic=[x]"])
    with pytest.raises(ConfigError, match=r"wall on its top side"):
        config.apply_overrides(config.Config(), ["domain.periodic=[y]",
                                                 'domain.walls=["left", "right", "top"]'])
    cfg = config.apply_overrides(config.Config(), ["domain.periodic=[x]",
                                                   'domain.walls=["bottom", "top"]'])
    assert cfg.domain.periodic == ("x",)
    with pytest.raises(ConfigError, match="each one of"):
        config.apply_overrides(config.Config(), ["domain.periodic=[z]", "domain.walls=[]"])
    assert config.loads(config.dump(cfg)) == cfg


def test_a_periodic_axis_too_short_for_the_halo_is_refused():
    side = 300.0
    cfg = periodic_cfg((side, 40.0), "xy")
    f = packed(side=side)  # floes of ~10 m radius: 2 x (2 r + 1 m) > 40 m
    with pytest.raises(ConfigError, match=r"domain.size = \[300, 40\].*along y.*"
                                          r"domain.periodic = \['x', 'y'\]"):
        Simulation(f, cfg)
    Simulation(packed(side=side), periodic_cfg(side, "xy"))  # long enough


# ---- decomposition -------------------------------------------------------------------------
def test_the_decomposition_wraps_along_a_periodic_axis():
    b = (0.0, 0.0, 900.0, 600.0)
    plain = Decomposition.uniform(b, (3, 2))
    per = Decomposition.uniform(b, (3, 2), periodic=(True, False))
    assert plain.neighbours(0) == [1, 3, 4]
    assert per.neighbours(0) == [1, 2, 3, 4, 5]  # rank 2 across the seam x = 0
    both = Decomposition.uniform(b, (3, 2), periodic=(True, True))
    assert both.neighbours(0) == [1, 2, 3, 4, 5]
    one = Decomposition.uniform(b, (1, 2), periodic=(True, False))
    assert one.neighbours(0) == [1]  # along x a rank is its own neighbour: no message
    assert per.region(0) == (0.0, -np.inf, 300.0, 300.0)
    # a floe 10 m from x = 900 is a ghost of rank 0 (its box ends at x = 0) through
    # the seam, 30 m away it is not; rank 1 does not see it either way
    x = np.array([890.0, 870.0, 10.0])
    y = np.array([100.0, 100.0, 100.0])
    np.testing.assert_array_equal(per.ghost_mask(0, x, y, 20.0), [True, False, False])
    np.testing.assert_array_equal(plain.ghost_mask(0, x, y, 20.0), [False, False, False])
    np.testing.assert_array_equal(per.ghost_mask(2, x, y, 20.0), [False, False, True])
    np.testing.assert_array_equal(per.ghost_mask(1, x, y, 20.0), [False, False, False])
    # rebalancing keeps the periodic axes
    rx, ry = np.random.default_rng(0).uniform(0, 900, 200), np.linspace(1, 599, 200)
    bal = Decomposition.balanced(b, (3, 2), rx, ry, periodic=(True, False))
    assert bal.periodic == (True, False)
    assert Decomposition.balanced(b, (3, 2), rx, ry, previous=bal).periodic == (True, False)


# ---- the same bits on any number of ranks ----------------------------------------------------
def _decomposed(comm, floes, cfg, dims, halo):
    lx, ly = cfg.domain.size
    per = ("x" in cfg.domain.periodic, "y" in cfg.domain.periodic)
    dec = Decomposition.balanced((0.0, 0.0, lx, ly), dims, floes.x, floes.y, min_width=halo,
                                 periodic=per)
    exchange = FloeExchange(comm, dec, halo, n_total=floes.n)
    return exchange


@pytest.mark.mpi
@pytest.mark.parametrize("axes, cut, ridged", [("x", "x", "overlap"), ("x", "y", "overlap"),
                                               ("xy", "x", "overlap"), ("xy", "y", "overlap"),
                                               ("xy", "x", "thickness")])
def test_a_periodic_run_is_bitwise_the_one_rank_run(comm, axes, cut, ridged):
    """A packed field of fast floes, periodic along axes, cut into slabs along `cut`
    (cut across the periodic axis: the first and last slabs are neighbours; along
    the other: one slab along the periodic axis, a rank its own neighbour there).
    The field is shifted so that a fast floe is 1 mm from the seam: it crosses and
    is wrapped (and migrates, where slabs are cut along the axis). With ridged ice
    into thickness, floes are cut along contacts across the seam too."""
    size = comm.Get_size()
    side = 300.0
    cfg = periodic_cfg(side, axes, "parallel.debug=true", "drag.coriolis=true",
                       f"contact.ridged_ice={ridged}")
    wind = ShearFlow(10.0, 0.0, side)
    steps = 250

    def field():
        f = packed(n=500, side=side)
        fast = int(np.argmax(f.u))
        f.x += side - 1e-3 - f.x[fast]
        if "y" in axes:
            up = int(np.argmax(f.v))
            f.y += side - 1e-3 - f.y[up]
        wrap_floes(f, periods(cfg))
        return f, fast

    def run(sim):
        jumped, ridged_seam = set(), 0
        for _ in range(steps):
            x0 = dict(zip(sim.floes.gid.tolist(), sim.floes.x.tolist(), strict=True))
            sim.step()
            for g, x in zip(sim.floes.gid.tolist(), sim.floes.x.tolist(), strict=True):
                if g in x0 and abs(x - x0[g]) > side / 2:
                    jumped.add(g)
            m = sim.mechanics
            if m.n:
                across = (m.shx[: m.n] != 0) | (m.shy[: m.n] != 0)
                ridged_seam += int(np.count_nonzero(across & (m.force[: m.n, VPN] > 0)))
        return jumped, ridged_seam

    f, fast = field()
    reference = Simulation(f, cfg, walls=basin_walls(cfg), wind=wind, comm=MPI.COMM_SELF)
    crossed_ref, ridged_seam = run(reference)
    assert fast in crossed_ref, "the fast floe did not cross the seam"
    assert ridged_seam > 0, "no contact across the seam ridged"

    f, _ = field()
    halo = 2.0 * f.radius.max() + cfg.parallel.halo_skin
    dims = (size, 1) if cut == "x" else (1, size)
    exchange = _decomposed(comm, f, cfg, dims, halo)
    sim = Simulation(exchange.scatter_initial(f), cfg, walls=basin_walls(cfg), wind=wind,
                     comm=comm, exchange=exchange)
    rank = comm.Get_rank()
    first = comm.allreduce(rank if fast in sim.floes.gid else -1, op=MPI.MAX)
    run(sim)
    last = comm.allreduce(rank if fast in sim.floes.gid else -1, op=MPI.MAX)
    if cut == "x":  # across the seam from the last slab to the first
        assert (first, last) == (size - 1, 0)
    mine = sim.floes
    idx = np.searchsorted(reference.floes.gid, mine.gid)
    for name in STATE:
        np.testing.assert_array_equal(getattr(mine, name),
                                      getattr(reference.floes, name)[idx], err_msg=name)
    counts = comm.allreduce(np.bincount(mine.gid, minlength=f.n))
    np.testing.assert_array_equal(counts, 1)
    d_par, d_ref = sim.diagnostics(), reference.diagnostics()
    assert d_par == d_ref
    assert comm.allreduce(seam_contacts(sim)) > 0 and d_ref["n_ridges"] > 0
    if ridged == "thickness":  # ridged ice went into the floes: thicker than they started
        assert reference.floes.h.max() > cfg.ice.thickness
    ridges_p, ridges_r = sim.ridge_table(), reference.ridge_table()
    for k in ridges_r:
        np.testing.assert_array_equal(ridges_p[k], ridges_r[k], err_msg=k)
    assert np.all((ridges_r["x"] >= 0) & (ridges_r["x"] < side))


@pytest.mark.mpi
@pytest.mark.parametrize("cut", ["x", "y"])
def test_bonds_breaking_across_the_seam_are_bitwise_the_one_rank_run(comm, cut):
    """§3.3 in small with the seam: a frozen cover, periodic in x (bonds frozen across
    the seam), under a shear wind along x; bonds break, across the seam too, and the
    decomposed run is bitwise the one-rank run."""
    from pdem import cases
    from pdem.diagnostics import failed_bonds
    from pdem.forcing import flow_from_config

    size = comm.Get_size()
    cfg = config.apply_overrides(config.preset("shear"), [
        "domain.n_floes=150", "domain.size=[30e3, 30e3]", "bond.sigma_n=3e3",
        "domain.walls=[]", "domain.periodic=[x]", "parallel.debug=true"])
    steps = 400

    def build(comm_, dims=None):
        floes = cases.initial_floes(cfg)
        net = freeze(floes, cfg.bond.freeze_tolerance, period=periods(cfg))
        wind = flow_from_config(cfg.wind, cfg.domain.size)
        exchange = None
        if dims is not None:
            halo = 2.0 * floes.radius.max() + cfg.parallel.halo_skin
            exchange = _decomposed(comm_, floes, cfg, dims, halo)
            floes = exchange.scatter_initial(floes)
        return Simulation(floes, cfg, walls=cases.basin_walls(cfg), wind=wind, comm=comm_,
                          exchange=exchange, bonds=net)

    reference = build(MPI.COMM_SELF)
    sim = build(comm, (size, 1) if cut == "x" else (1, size))
    for _ in range(steps):
        reference.step()
        sim.step()
    d_ref, d_par = reference.diagnostics(), sim.diagnostics()
    assert d_par == d_ref
    mine = sim.floes
    idx = np.searchsorted(reference.floes.gid, mine.gid)
    for name in STATE:
        np.testing.assert_array_equal(getattr(mine, name), getattr(reference.floes, name)[idx],
                                      err_msg=name)
    ids_p, t_p = failed_bonds(sim)
    ids_r, t_r = failed_bonds(reference)
    np.testing.assert_array_equal(ids_p, ids_r)
    np.testing.assert_array_equal(t_p, t_r)
    net = reference.bonds.network
    f = reference.floes
    xa = f.x[np.searchsorted(f.gid, net.gid_a[ids_r])]
    xb = f.x[np.searchsorted(f.gid, net.gid_b[ids_r])]
    assert np.count_nonzero(np.abs(xa - xb) > cfg.domain.size[0] / 2) > 0, \
        "no bond broke across the seam"


# ---- runs, output and checkpoints ------------------------------------------------------------
def test_a_periodic_run_writes_wrapped_positions_and_restarts_bit_for_bit(tmp_path):
    """pdem.experiments.run with domain.periodic: the cover is frozen across the seam,
    snapshots and ridges lie in the basin, and a run continued from a checkpoint
    equals the uninterrupted one (the periodic pair and bond state is in the
    checkpoint like any other)."""
    import pdem
    from pdem.checkpoint import _checkpoints, read_checkpoint
    from pdem.experiments import run

    def small(*sets):
        return config.apply_overrides(config.preset("shear"), [
            "domain.n_floes=100", "domain.size=[30e3,30e3]", "bond.sigma_n=3e3",
            "domain.walls=[]", "domain.periodic=[x]", "output.snapshot_interval=20",
            "time.diagnostics_interval=5", *sets])

    ref = tmp_path / "ref.h5"
    records = run(small("time.t_end=90"), output=ref)
    assert records[-1]["n_broken_bonds"] > 0 and records[-1]["n_contacts"] > 0
    d = pdem.open_output(ref)
    assert float(d["x"].min()) >= 0.0 and float(d["x"].max()) < 30e3
    ridges = pdem.open_table(ref, "ridge")
    if ridges["x"].size:
        assert float(ridges["x"].min()) >= 0.0 and float(ridges["x"].max()) < 30e3
    out = tmp_path / "run.h5"
    run(small("time.t_end=50", "output.checkpoint_interval=30"), output=out)
    first = _checkpoints(out)[0]
    ck = read_checkpoint(first)
    bonds = ck.tables["bond_state"]
    xa = ck.floes.x[np.searchsorted(ck.floes.gid, bonds["key_a"])]
    xb = ck.floes.x[np.searchsorted(ck.floes.gid, bonds["key_b"])]
    assert np.count_nonzero(np.abs(xa - xb) > 15e3) > 3  # bonds across the seam
    continued = run(small("time.t_end=90"), output=out, restart=first)
    assert continued[-1] == records[-1]
    a, b = pdem.open_output(ref), pdem.open_output(out)
    for k in STATE:
        np.testing.assert_array_equal(a[k].values, b[k].values, err_msg=k)


# ---- land across the seam --------------------------------------------------------------------
def _island_case(offset, *, periodic=True):
    """A 30 m x 40 m island centred at x = offset (m) of a 300 m basin periodic in x,
    clipped to the basin (at offset 0 it is cut by the seam into two halves), and five
    floes around it, pressed into it (two across the seam at offset 0)."""
    import shapely

    from pdem.geometry import field_from_polygons
    from pdem.land import Land
    from pdem.periodic import periodic_land

    lx, ly = 300.0, 200.0
    island = shapely.box(offset - 15.0, 80.0, offset + 15.0, 120.0)
    basin = shapely.box(0.0, 0.0, lx, ly)
    cut = [shapely.intersection(shapely.affinity.translate(island, s * lx, 0.0), basin)
           for s in (-1, 0, 1)]
    polygons = [g for g in cut if g.area > 0]
    if periodic:
        polygons = periodic_land(polygons, (lx, 0.0))
    land = Land.from_polygons(polygons, 10.0)
    ang = np.linspace(0.0, 2 * np.pi, 7)[:-1]
    hexagon = np.stack([np.cos(ang), np.sin(ang)], axis=1) * 12.0
    centres = [(0.0, 71.0), (-5.0, 129.0), (-26.0, 100.0), (26.5, 95.0), (19.5, 129.5)]
    field = field_from_polygons([hexagon + np.array([cx + offset, cy]) for cx, cy in centres])
    floes = FloeSet.from_field(field)
    rng = np.random.default_rng(1)
    floes.u[:] = rng.normal(0.0, 0.2, floes.n)
    floes.v[:] = rng.normal(0.0, 0.2, floes.n)
    return floes, land, (lx, ly)


def test_land_cut_by_the_seam_acts_as_one_coast():
    """An island cut in two by the seam is one body again (pdem.periodic.periodic_land):
    the floes pressed into it from both sides of the seam feel the forces they feel
    against the same island in the middle of the basin, to 1e-12; without the
    continuation a floe across the seam misses the half beyond it."""
    cfg = periodic_cfg((300.0, 200.0), "x", "drag.enabled=false", "domain.walls=[]")
    out = []
    for offset, periodic in ((0.0, True), (150.0, True), (0.0, False)):
        floes, land, _ = _island_case(offset, periodic=periodic)
        wrap_floes(floes, periods(cfg))
        sim = Simulation(floes, cfg, land=land)
        fx, fy, mz, stats, _ = sim._forces(1e-3)
        out.append((fx.copy(), fy.copy(), mz.copy(), stats))
    seam, middle, cut = out
    assert seam[3].n_land_contacts == middle[3].n_land_contacts == 5
    for k in range(3):
        scale = np.abs(middle[k]).max()
        np.testing.assert_allclose(seam[k], middle[k], rtol=0, atol=1e-12 * scale)
    assert np.abs(cut[1] - middle[1]).max() > 0.1 * np.abs(middle[1]).max()


@pytest.mark.mpi
def test_floes_on_land_across_the_seam_are_bitwise_the_one_rank_run(comm):
    """The island cut by the seam, five floes pressed into it, on 1 and P ranks (slabs
    along x: the land is held by each rank near its region, across the seam too)."""
    cfg = periodic_cfg((300.0, 200.0), "x", "drag.enabled=false", "domain.walls=[]",
                       "parallel.debug=true")
    floes, land, (lx, ly) = _island_case(0.0)
    wrap_floes(floes, periods(cfg))
    reference = Simulation(floes.copy(), cfg, land=land, comm=MPI.COMM_SELF)
    halo = 2.0 * floes.radius.max() + cfg.parallel.halo_skin
    size = comm.Get_size()
    dec = Decomposition.uniform((0.0, 0.0, lx, ly), (size, 1), periodic=(True, False))
    exchange = FloeExchange(comm, dec, halo, n_total=floes.n)
    sim = Simulation(exchange.scatter_initial(floes), cfg, land=land, comm=comm,
                     exchange=exchange)
    for _ in range(150):
        reference.step()
        sim.step()
    idx = np.searchsorted(reference.floes.gid, sim.floes.gid)
    for name in STATE:
        np.testing.assert_array_equal(getattr(sim.floes, name),
                                      getattr(reference.floes, name)[idx], err_msg=name)
    d_par, d_ref = sim.diagnostics(), reference.diagnostics()
    assert d_par == d_ref and d_ref["n_land_contacts"] > 0
