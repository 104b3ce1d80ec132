"""Beyond two ranks: a small bonded cover fractures and its floes migrate, and a run on
P ranks is bitwise the one-rank run. ``make test-mpi-more`` runs this file (marker
``mpi_many``) on 3 and on 4 ranks; on fewer ranks it is skipped.

Rank 0 also runs the whole cover alone (COMM_SELF) as the reference, as in
tests/test_shear.py, and sends its result to the other ranks. The floes of this cover
move centimetres in the run, so the cuts are put where the reference says some floes
cross them: each cut midway between the start and the end of the floe near it that
moves farthest across it."""

import numpy as np
import pytest
from mpi4py import MPI

from pdem import cases, config
from pdem.bonds import freeze
from pdem.diagnostics import failed_bonds
from pdem.forcing import flow_from_config
from pdem.parallel import Decomposition, choose_dims
from pdem.parallel.exchange import FloeExchange
from pdem.parallel.setup import halo_width
from pdem.simulation import Simulation

STATE = ("x", "y", "theta", "u", "v", "omega")
STEPS = 150  # past the first rebalance check (parallel.rebalance_every = 100)
SIDE = 24e3  # m: 3 slabs of the basin are wider than the halo (6.9 km, seed 10)


def small_cover():
    """A 24 km frozen cover of 80 floes under the shear wind; 2 kPa bonds fail within
    the first 100 steps. Seed 10: its largest floe is small enough for 3 slabs."""
    return config.apply_overrides(config.preset("shear"), [
        "domain.n_floes=80", f"domain.size=[{SIDE}, {SIDE}]", "bond.sigma_n=2e3",
        "domain.seed=10", "parallel.debug=true"])


def simulation(cfg, comm, floes, exchange=None):
    network = freeze(floes, cfg.bond.freeze_tolerance)
    if exchange is not None:
        floes = exchange.scatter_initial(floes)
    return Simulation(floes, cfg, walls=cases.basin_walls(cfg),
                      wind=flow_from_config(cfg.wind, cfg.domain.size), comm=comm,
                      exchange=exchange, bonds=network)


def crossing_cuts(start, end, cuts, halo):
    """The interior cuts moved each to the midpoint of the start and end coordinates
    (m) of the floe, among those within 2 km of it whose midpoint leaves every slab at
    least ``halo`` wide, that moves farthest."""
    out = list(cuts)
    for k in range(1, len(cuts) - 1):
        near = np.flatnonzero(np.abs(start - cuts[k]) < 2e3)
        for i in near[np.argsort(-np.abs(end[near] - start[near]), kind="stable")]:
            mid = 0.5 * (float(start[i]) + float(end[i]))
            if mid - out[k - 1] >= halo and cuts[k + 1] - mid >= halo:
                out[k] = mid
                break
    return tuple(out)


@pytest.mark.mpi_many
def test_a_fracturing_cover_on_p_ranks_is_bitwise_the_one_rank_run(comm):
    size = comm.Get_size()
    if size < 3:
        pytest.skip("beyond two ranks: make test-mpi-more runs this on 3 and 4 ranks")
    cfg = small_cover()
    floes = cases.initial_floes(cfg)
    ref = None
    if comm.Get_rank() == 0:  # the reference, once: the other ranks wait for it
        reference = simulation(cfg, MPI.COMM_SELF, cases.initial_floes(cfg))
        for _ in range(STEPS):
            reference.step()
        ref = {name: getattr(reference.floes, name) for name in ("gid", *STATE)}
        ref["diagnostics"] = reference.diagnostics()
        ref["failed"] = failed_bonds(reference)
        ref["rows"] = reference.bonds.table.n
    ref = comm.bcast(ref, root=0)
    assert np.array_equal(ref["gid"], floes.gid)  # gid order, as the field

    dims = choose_dims(size)
    bounds = (0.0, 0.0, SIDE, SIDE)
    halo = halo_width(floes, cfg)
    dec = Decomposition.balanced(bounds, dims, floes.x, floes.y, min_width=halo)
    dec = Decomposition(bounds, dims, crossing_cuts(floes.x, ref["x"], dec.x_cuts, halo),
                        crossing_cuts(floes.y, ref["y"], dec.y_cuts, halo))
    exchange = FloeExchange(comm, dec, halo, n_total=floes.n)  # debug: counts every step
    sim = simulation(cfg, comm, floes, exchange)
    first = set(sim.floes.gid.tolist())
    arrived = set()
    for _ in range(STEPS):
        sim.step()
        arrived |= set(sim.floes.gid.tolist()) - first

    d_ref, d_par = ref["diagnostics"], sim.diagnostics()
    assert d_ref["n_broken_bonds"] > 0, "no fracture: the test does not exercise bonds"
    assert d_par == d_ref
    mine = sim.floes
    idx = np.searchsorted(ref["gid"], mine.gid)
    for name in STATE:
        np.testing.assert_array_equal(getattr(mine, name), ref[name][idx], err_msg=name)
    ids_p, t_p = failed_bonds(sim)
    ids_r, t_r = ref["failed"]
    np.testing.assert_array_equal(ids_p, ids_r)
    np.testing.assert_array_equal(t_p, t_r)
    counts = comm.allreduce(np.bincount(mine.gid, minlength=floes.n))
    np.testing.assert_array_equal(counts, 1)  # every floe owned once
    np.testing.assert_array_equal(exchange.decomposition.owner(mine.x, mine.y), comm.Get_rank())
    migrated = comm.allreduce(len(arrived))
    assert migrated > 0, "no floe crossed a cut: the test does not exercise migration"
    # the bonds across the cuts are held by both ranks
    assert comm.allreduce(sim.bonds.table.n) > ref["rows"]
