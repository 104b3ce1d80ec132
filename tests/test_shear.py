"""§3.3 in small: a frozen cover under a shear wind, on one rank and decomposed."""

import numpy as np
import pytest
from mpi4py import MPI

from pdem import cases, config
from pdem.bonds import freeze
from pdem.forcing import flow_from_config
from pdem.simulation import Simulation

STATE = ("x", "y", "theta", "u", "v", "omega")


def small_cover(*sets):
    """A 30 km frozen cover of 150 floes. Wind loads grow with the fetch, so on a
    basin 1/3 the size the bonds are made weaker (6 kPa) to fracture as early."""
    return config.apply_overrides(config.preset("shear"), [
        "domain.n_floes=150", "domain.size=[30e3, 30e3]", "bond.sigma_n=6e3",
        "parallel.debug=true", *sets])


def build(cfg, comm=None):
    floes = cases.initial_floes(cfg)
    network = freeze(floes, cfg.bond.freeze_tolerance)
    exchange = None
    if comm is not None and comm.Get_size() > 1:
        from pdem.parallel.setup import decompose

        floes, exchange = decompose(floes, cfg, comm)
    return Simulation(floes, cfg, walls=cases.basin_walls(cfg),
                      wind=flow_from_config(cfg.wind, cfg.domain.size), comm=comm,
                      exchange=exchange, bonds=network)


@pytest.mark.mpi
def test_fracturing_cover_is_bitwise_the_same_on_any_number_of_ranks(comm):
    cfg = small_cover("bond.sigma_n=3e3")  # fractures within the first 200 steps
    steps = 400
    reference = build(cfg, MPI.COMM_SELF)
    sim = build(cfg, comm)
    for _ in range(steps):
        reference.step()
        sim.step()
    d_ref, d_par = reference.diagnostics(), sim.diagnostics()
    assert d_ref["n_broken_bonds"] > 0, "no fracture: the test does not exercise bonds"
    for key in ("n_bonds", "n_broken_bonds", "n_leads", "n_contacts", "n_ridges", "step"):
        assert d_par[key] == d_ref[key], key
    assert d_par["dt"] == d_ref["dt"]
    mine = sim.floes
    idx = np.searchsorted(reference.floes.gid, mine.gid)
    for name in STATE:
        np.testing.assert_array_equal(getattr(mine, name), getattr(reference.floes, name)[idx],
                                      err_msg=name)
    from pdem.diagnostics import failed_bonds

    ids_p, t_p = failed_bonds(sim)
    ids_r, t_r = failed_bonds(reference)
    np.testing.assert_array_equal(ids_p, ids_r)
    np.testing.assert_array_equal(t_p, t_r)
    if comm.Get_size() > 1:
        # The bonds across the cut are held by both ranks: rows crossed ranks.
        n_rows = comm.allreduce(sim.bonds.table.n)
        assert n_rows > reference.bonds.table.n


def test_fracture_starts_where_the_wind_is_strongest_and_leads_come_before_ridges():
    cfg = small_cover()
    sim = build(cfg)
    history = []
    while sim.time < 1500.0:
        sim.step()
        if sim.iteration % 50 == 0:
            r = sim.diagnostics()
            history.append((r["time"], r["n_broken_bonds"], r["n_leads"], r["n_ridges"]))
    from pdem.diagnostics import failed_bonds

    ids, times = failed_bonds(sim)
    assert len(ids) >= 5
    net = sim.bonds.network
    xy = net.vertex_xy
    mid_y = 0.5 * (xy[net.vertex_0, 1] + xy[net.vertex_1, 1])
    ly = cfg.domain.size[1]
    first = ids[np.argsort(times, kind="stable")[:5]]
    # The wind speed |u| = 10 m/s |2y/Ly - 1|: the first bonds to fail lie in the
    # outer half of the rows (|2y/Ly - 1| > 0.5), where the wind is strongest.
    assert np.mean(np.abs(2 * mid_y[first] / ly - 1) > 0.5) >= 0.6
    t = np.array([h[0] for h in history])
    broken = np.array([h[1] for h in history])
    leads = np.array([h[2] for h in history])
    ridges = np.array([h[3] for h in history])
    # Leads appear before ridges, and there are never more ridges than leads.
    t_lead = t[broken > 0].min()
    t_ridge = t[ridges > 0].min() if (ridges > 0).any() else np.inf
    assert t_lead < t_ridge
    assert np.all(leads >= ridges)


def test_literal_bond_stresses_stay_far_below_the_strength():
    """With bond.stress_scale = 1 (the paper's values literally), the weakest
    strength (30 kPa) is never reached: DESIGN.md's 1-6 kPa estimate."""
    cfg = small_cover("bond.stress_scale=1", "bond.sigma_n=30e3", "parallel.debug=false")
    sim = build(cfg)
    peak = 0.0
    while sim.time < 600.0:
        sim.step()
        peak = max(peak, sim.bond_stats.max_stress_ratio)
    assert sim.diagnostics()["n_broken_bonds"] == 0
    assert 0.0 < peak < 6e3 / 30e3


def _fracture_history(sigma_n, t_end):
    """(first failure time (s), broken bonds, lead segments) of the small cover."""
    sim = build(small_cover(f"bond.sigma_n={sigma_n!r}", "parallel.debug=false"))
    first = np.inf
    while sim.time < t_end:
        sim.step()
        if first == np.inf and len(sim.bonds.failed_ids):
            first = sim.time
    r = sim.diagnostics()
    return first, r["n_broken_bonds"], r["n_lead_segments"]


def test_a_stronger_cover_breaks_later_and_into_fewer_leads():
    """Paper §3.3 (Figs 12-13), graded by strength: with the preset's damped bonds a
    weaker cover starts to break earlier and has more broken bonds and lead segments."""
    weak, strong = _fracture_history(4e3, 600.0), _fracture_history(8e3, 600.0)
    assert strong[1] > 0, "the strong cover never broke: the test shows no grading"
    assert weak[0] < strong[0]
    assert weak[1] > strong[1] and weak[2] > strong[2]
