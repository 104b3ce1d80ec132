"""The same bits on any number of ranks: a decomposed run against a one-rank run.

Every rank also runs the whole field alone (COMM_SELF, no decomposition) as the
reference, so one `mpirun -n P` job compares P ranks with one.
"""

import numpy as np
import pytest
from mpi4py import MPI

from pdem import config, walls
from pdem.floes import FloeSet
from pdem.forcing import ShearFlow
from pdem.geometry import voronoi_field
from pdem.parallel import Decomposition, choose_dims
from pdem.parallel.exchange import FloeExchange
from pdem.simulation import Simulation

STATE = ("x", "y", "theta", "u", "v", "omega")

# The shear preset's ridging law (P*, the literal k_np): these small packed fields are
# squeezed by a 10 m/s wind, which §3.2's weaker law would let overlap past the fault
# limit (docs/model.md §7).
P_STAR = ["contact.k_r=2.75e4", "contact.k_np=5e5"]


def packed_field(n=1000, side=300.0, seed=3):
    """A packed Voronoi field of small floes, jittered so neighbours overlap, moving fast
    enough (about 1 m/s) that floes near a cut cross it within a few hundred steps."""
    floes = FloeSet.from_field(voronoi_field(domain=(side, side), n_floes=n, seed=seed))
    rng = np.random.default_rng(seed)
    floes.u[:] = rng.normal(0.0, 1.0, n)
    floes.v[:] = rng.normal(0.0, 1.0, n)
    floes.omega[:] = rng.normal(0.0, 0.02, n)
    return floes


def run(floes, cfg, box, wind, steps, exchange=None, comm=None, sent=None):
    """Run steps; with an exchange, the owned gids after each step (and in sent, when
    given, the migration messages this rank had sent by then, alltoall included)."""
    sim = Simulation(floes, cfg, walls=box, wind=wind, exchange=exchange, comm=comm)
    owners = []
    for _ in range(steps):
        sim.step()
        if exchange is not None:
            owners.append(set(sim.floes.gid.tolist()))
            if sent is not None:
                sent.append(exchange.traffic["migrate"][0] + exchange.traffic["alltoall"][0])
    return sim, owners


def write_state(path, sim, comm):
    """Static data and the current state of sim's owned floes, collectively on comm."""
    from pdem.output import OutputFile

    f = sim.floes
    n = comm.allreduce(f.n)
    with OutputFile(path, n_floes=n, comm=comm, overwrite=True) as out:
        out.write_static(f.gid, f.h, f.area, f.mass, f.inertia, f.offsets, f.body_verts,
                         f.floe_id)
        out.write_snapshot(sim.time, f.gid, f.x, f.y, f.theta, f.u, f.v, f.omega)


@pytest.mark.mpi
def test_decomposed_run_is_bitwise_the_one_rank_run(comm, mpi_tmp_path):
    size = comm.Get_size()
    side = 300.0
    cfg = config.apply_overrides(config.preset("ridging"),
                                 [*P_STAR, "drag.coriolis=true", "parallel.debug=true"])
    box = walls.box((0.0, 0.0, side, side))
    wind = ShearFlow(10.0, 0.0, side)
    steps = 500

    reference, _ = run(packed_field(side=side), cfg, box, wind, steps, comm=MPI.COMM_SELF)

    floes = packed_field(side=side)
    dims = choose_dims(size)
    bounds = (0.0, 0.0, side, side)
    dec = Decomposition.balanced(bounds, dims, floes.x, floes.y)
    if dims[0] > 1:
        # Steps are ~1e-5 s (sliver cells are light), so floes move millimetres: put
        # the first cut 1 mm ahead of the fastest eastbound floe near it, so it migrates.
        near = np.flatnonzero(np.abs(floes.x - dec.x_cuts[1]) < 20.0)
        fast = near[np.argmax(floes.u[near])]
        cuts = list(dec.x_cuts)
        cuts[1] = float(floes.x[fast] + 1e-3)
        dec = Decomposition(bounds, dims, tuple(cuts), dec.y_cuts)
    halo = 2.0 * floes.radius.max() + 5.0
    exchange = FloeExchange(comm, dec, halo, n_total=floes.n)  # debug: counts every step
    sent = []
    sim, owners = run(exchange.scatter_initial(floes), cfg, box, wind, steps,
                      exchange=exchange, comm=comm, sent=sent)

    mine = sim.floes
    ref_index = np.searchsorted(reference.floes.gid, mine.gid)
    for name in STATE:
        np.testing.assert_array_equal(getattr(mine, name),
                                      getattr(reference.floes, name)[ref_index], err_msg=name)
    # Every floe is owned exactly once, and by the owner of its centroid.
    counts = comm.allreduce(np.bincount(mine.gid, minlength=floes.n))
    np.testing.assert_array_equal(counts, 1)
    np.testing.assert_array_equal(exchange.decomposition.owner(mine.x, mine.y), comm.Get_rank())
    # Global diagnostics: the same bits, counts and (exact) sums alike.
    d_par, d_ref = sim.diagnostics(), reference.diagnostics()
    assert d_par == d_ref
    assert d_par["normal_force"] > 0 and d_par["n_ridges"] > 0
    if size > 1:
        migrated = comm.allreduce(len(set().union(*owners) - owners[0]))
        assert migrated > 0, "no floe crossed a cut: the test does not exercise migration"
        # Migration messages go only on the steps where some rank's floes change owner
        # (the flag rides on the step's reduction): every such step, and no other.
        changed = [k > 0 and owners[k] != owners[k - 1] for k in range(steps)]
        changed = np.array(comm.allreduce(np.array(changed, dtype=int)), dtype=bool)
        messages = np.diff([0, *sent]) > 0
        np.testing.assert_array_equal(messages[1:], changed[1:])
        assert 0 < messages.sum() < steps / 2
    # The output files: P ranks writing collectively = one rank writing alone.
    import pdem

    write_state(mpi_tmp_path / "decomposed.h5", sim, comm)
    if comm.Get_rank() == 0:
        write_state(mpi_tmp_path / "one_rank.h5", reference, MPI.COMM_SELF)
        a = pdem.open_output(mpi_tmp_path / "decomposed.h5")
        b = pdem.open_output(mpi_tmp_path / "one_rank.h5")
        assert a.attrs["n_ranks"] == size and b.attrs["n_ranks"] == 1
        for name in (*STATE, "thickness", "mass", "inertia", "vertex_x", "vertex_y",
                     "vertex_offset"):
            np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
    comm.Barrier()


@pytest.mark.mpi
def test_load_balance_moves_the_cut_and_keeps_the_bits(comm):
    """All floes start in the left half of a basin cut down the middle; the first
    rebalance moves the cut so that owned counts differ by at most 10 %, and the run
    stays bitwise the one-rank run."""
    size = comm.Get_size()
    side = 300.0
    cfg = config.apply_overrides(config.preset("ridging"),
                                 [*P_STAR, "parallel.rebalance_every=5",
                                  "parallel.imbalance_threshold=0.1",
                                  # squeezed on purpose (below): no overlap fault
                                  "time.fault_overlap_fraction=100"])
    box = walls.box((0.0, 0.0, side, side))
    wind = ShearFlow(10.0, 0.0, side)

    def field():
        floes = packed_field(n=600, side=side)
        floes.x[:] = floes.x * 0.5  # squeeze into the left half (floes overlap: fine)
        return floes

    reference, _ = run(field(), cfg, box, wind, 12, comm=MPI.COMM_SELF)
    floes = field()
    dims = (size, 1)
    dec = Decomposition.uniform((0.0, 0.0, side, side), dims)
    exchange = FloeExchange(comm, dec, 2.0 * floes.radius.max() + 5.0)
    sim, _ = run(exchange.scatter_initial(floes), cfg, box, wind, 12, exchange=exchange,
                 comm=comm)
    counts = np.array(comm.allgather(sim.floes.n))
    if size > 1:
        first = sim.rebalance_log[0]
        assert first["rebalanced"] and first["imbalance_before"] > 0.5
        if size == 2:
            assert counts.max() - counts.min() <= 0.1 * counts.mean()
        else:
            # More slabs in half a basin press against the one-halo minimum width;
            # the re-cut still takes most of the imbalance away (and floes are routed
            # across several subdomains on that step).
            assert first["imbalance_after"] < 0.5 * first["imbalance_before"]
    assert counts.sum() == floes.n
    ref_index = np.searchsorted(reference.floes.gid, sim.floes.gid)
    for name in STATE:
        np.testing.assert_array_equal(getattr(sim.floes, name),
                                      getattr(reference.floes, name)[ref_index], err_msg=name)


@pytest.mark.mpi
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_contacts_on_p_ranks_are_the_contacts_on_one(comm, seed):
    """Halo correctness: for a jittered field and random cut positions, the contacts
    found by all ranks together (each counted on the rank owning floe A) are exactly
    the contacts one rank finds, with the same geometry."""
    from pdem.mechanics import ContactMechanics

    side = 200.0
    rng = np.random.default_rng(100 + seed)
    floes = FloeSet.from_field(voronoi_field(domain=(side, side), n_floes=400, seed=seed))
    floes.x += rng.normal(0.0, 0.5, floes.n)
    floes.y += rng.normal(0.0, 0.5, floes.n)
    floes.theta += rng.normal(0.0, 0.02, floes.n)
    cfg = config.apply_overrides(config.preset("ridging"), P_STAR)
    box = walls.box((0.0, 0.0, side, side))

    def contacts(f, owned=None):
        mech = ContactMechanics(cfg, box)
        z = [np.zeros(f.n) for _ in range(3)]
        mech.forces(f, 1e-4, *z, owned=owned)
        keep = np.ones(mech.n, bool) if owned is None else owned[mech.ia[: mech.n]] != 0
        keys = zip(mech.pairs.key_a[: mech.n][keep].tolist(),
                   mech.pairs.key_b[: mech.n][keep].tolist(), strict=True)
        return dict(zip(keys, map(tuple, mech.geom[: mech.n][keep].tolist()), strict=True))

    serial = contacts(floes)
    assert len(serial) > 50
    halo = 2.0 * floes.radius.max() + 1.0
    dims = choose_dims(comm.Get_size())
    cut_rng = np.random.default_rng(seed)  # the same cuts on every rank

    def cuts(n):
        inner = np.sort(cut_rng.uniform(0.0, side, n - 1))
        while n > 1 and np.diff(np.r_[0.0, inner, side]).min() < halo:
            inner = np.sort(cut_rng.uniform(0.0, side, n - 1))
        return (0.0, *inner.tolist(), side)

    dec = Decomposition((0.0, 0.0, side, side), dims, cuts(dims[0]), cuts(dims[1]))
    exchange = FloeExchange(comm, dec, halo)
    owned = exchange.scatter_initial(floes)
    local, mask = exchange.local_view(owned, exchange.ghosts(owned))
    mine = contacts(local, mask.astype(np.int8))
    everyone = comm.allgather(mine)
    merged = {}
    for part in everyone:
        assert not set(part) & set(merged)  # each contact counted on one rank
        merged.update(part)
    assert merged == serial  # same pairs, bitwise the same geometry


def test_a_launcher_mpi_mismatch_is_refused(monkeypatch):
    from pdem.parallel.setup import check_launch

    for var in ("PMI_SIZE", "PMIX_SIZE", "SLURM_NTASKS"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("OMPI_COMM_WORLD_SIZE", "2")
    with pytest.raises(RuntimeError, match="another MPI than the launcher"):
        check_launch(MPI.COMM_SELF)
    monkeypatch.setenv("OMPI_COMM_WORLD_SIZE", "1")
    check_launch(MPI.COMM_SELF)


@pytest.mark.mpi
def test_an_ensemble_member_of_one_rank_is_a_valid_launch():
    """drivers/shear.py --sweep splits 2 ranks into 2 one-rank groups: not a mismatch."""
    from pdem.parallel.setup import check_launch

    world = MPI.COMM_WORLD
    sub = world.Split(world.Get_rank(), 0)
    try:
        assert sub.Get_size() == 1
        check_launch(sub)  # the launcher's size matches MPI_COMM_WORLD
    finally:
        sub.Free()
