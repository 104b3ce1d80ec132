"""Floe exchange: pack/unpack, scatter, ghosts, migration with pair state."""

import numpy as np
import pytest

from pdem.floes import PER_FLOE, FloeSet
from pdem.geometry import voronoi_field
from pdem.pairs import ContactTable
from pdem.parallel import Decomposition, choose_dims
from pdem.parallel.exchange import (
    FloeExchange,
    concat_floes,
    empty_floes,
    pack_floes,
    sort_by_gid,
    unpack_floes,
)

L = 100_000.0
BOUNDS = (0.0, 0.0, L, L)
N = 300


def global_field(seed=3):
    f = FloeSet.from_field(voronoi_field((L, L), n_floes=N, seed=seed, shrink=0.05))
    rng = np.random.default_rng(seed)  # non-trivial state so every field is checked
    f.theta[:] = rng.uniform(-np.pi, np.pi, f.n)
    f.u[:], f.v[:], f.omega[:] = rng.normal(size=(3, f.n))
    f.floe_id[:] = f.gid // 2
    return f


def halo_of(f):
    return 2.0 * float(f.radius.max()) + 500.0


def assert_bitwise(a, b):
    assert a.n == b.n
    for name in PER_FLOE:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype, name
        assert x.tobytes() == y.tobytes(), name
    assert a.offsets.tobytes() == b.offsets.tobytes()
    assert a.body_verts.tobytes() == b.body_verts.tobytes()
    assert a.density == b.density


def setup(comm, f, dims=None):
    halo = halo_of(f)
    dims = choose_dims(comm.Get_size()) if dims is None else dims
    d = Decomposition.balanced(BOUNDS, dims, f.x, f.y, min_width=halo)
    return d, halo, FloeExchange(comm, d, halo, n_total=f.n)


# ---- serial -----------------------------------------------------------------------
def test_pack_unpack_roundtrip_bitwise():
    f = global_field()
    f.x[3] = -0.0
    f.u[4] = np.nextafter(1.0, 2.0)
    for idx in (np.arange(f.n), np.array([7, 2, 250, 2]), np.zeros(0, dtype=np.int64)):
        buf = pack_floes(f, idx)
        assert buf.dtype == np.float64 and buf.ndim == 1
        assert_bitwise(unpack_floes(buf, f.density), f.take(idx))
    mask = f.x > 0.5 * L
    assert_bitwise(unpack_floes(pack_floes(f, mask), f.density), f.take(mask))
    e = unpack_floes(pack_floes(f, np.zeros(f.n, dtype=bool)), f.density)
    assert e.n == 0 and e.offsets.tolist() == [0]


def test_pack_rejects_inexact_gid_and_bad_buffer():
    f = global_field()
    g = f.take([0, 1])
    g.gid[1] = 2**53
    with pytest.raises(ValueError, match="2\\*\\*53"):
        pack_floes(g)
    buf = pack_floes(f, [0, 1])
    with pytest.raises(ValueError, match="does not hold"):
        unpack_floes(buf[:-1], f.density)


def test_concat_sort_empty():
    f = global_field()
    e = empty_floes(f.density)
    assert e.n == 0 and e.offsets.tolist() == [0]
    assert concat_floes([e, e]).n == 0
    assert concat_floes([], density=920.0).n == 0
    perm = np.random.default_rng(0).permutation(f.n)
    parts = [e, f.take(perm[:100]), e, f.take(perm[100:])]
    assert_bitwise(sort_by_gid(concat_floes(parts)), f)
    assert sort_by_gid(e).n == 0
    with pytest.raises(ValueError, match="densit"):
        concat_floes([f, FloeSet.from_field(voronoi_field(n_floes=3), density=900.0)])


def test_local_view():
    f = global_field()
    own = f.take(np.flatnonzero(f.gid % 3 == 0))
    gh = f.take(np.flatnonzero(f.gid % 3 == 1))
    view, is_owned = FloeExchange.local_view(own, gh)
    sel = np.flatnonzero(f.gid % 3 != 2)
    assert_bitwise(view, f.take(sel))
    assert (is_owned == (view.gid % 3 == 0)).all()
    view, is_owned = FloeExchange.local_view(own, empty_floes(f.density))
    assert_bitwise(view, own) and is_owned.all()


# ---- MPI --------------------------------------------------------------------------
def union_gids(comm, owned):
    return np.sort(np.concatenate(comm.allgather(owned.gid)))


def check_ghosts(comm, ex, d, halo, owned, ref):
    rank = comm.Get_rank()
    gh = ex.ghosts(owned)
    want = np.flatnonzero(d.ghost_mask(rank, ref.x, ref.y, halo) & ~np.isin(ref.gid, owned.gid))
    assert gh.gid.tolist() == ref.gid[want].tolist()
    assert_bitwise(gh, ref.take(want))
    view, is_owned = ex.local_view(owned, gh)
    assert (np.diff(view.gid) > 0).all() and is_owned.sum() == owned.n
    return gh


@pytest.mark.mpi
def test_scatter_and_ghosts(comm):
    f = global_field()
    d, halo, ex = setup(comm, f)
    rank = comm.Get_rank()
    owned = ex.scatter_initial(f)
    assert (np.diff(owned.gid) > 0).all()
    assert (d.owner(owned.x, owned.y) == rank).all()
    assert union_gids(comm, owned).tolist() == list(range(N))
    assert_bitwise(owned, f.take(np.flatnonzero(d.owner(f.x, f.y) == rank)))
    gh = check_ghosts(comm, ex, d, halo, owned, f)
    if comm.Get_size() > 1:
        assert gh.n > 0  # the test would be vacuous otherwise
    ex.count_check(owned)
    ex.close()


def make_tables(f):
    pairs, walls = ContactTable(4), ContactTable(4)
    g = f.gid[:-1]
    st = np.stack([g * 1.0, g * 0.5, -g / 3.0, g * 0.25, g * 2.0], axis=1)  # one per STATE
    pairs.update(g, g + 1, g.size)
    pairs.state[: g.size] = st
    w = f.gid[::2]
    walls.update(w, (w * 37) % f.n, w.size)  # wall indices that collide with gids
    walls.state[: w.size] = np.stack([w * 2.0, -w * 1.0, w / 7.0, w * 3.0, w / 3.0], axis=1)
    return pairs, walls


def restrict(table, keep):
    """A copy of ``table`` with only the rows for which ``keep(ka, kb)`` is True."""
    t = ContactTable(4)
    ka, kb = table.key_a[: table.n], table.key_b[: table.n]
    m = keep(ka, kb)
    t.update(ka[m].copy(), kb[m].copy(), int(m.sum()))
    t.state[: t.n] = table.state[: table.n][m]
    return t


def rows(table):
    n = table.n
    return table.key_a[:n], table.key_b[:n], table.state[:n]


@pytest.mark.mpi
def test_migration_stress(comm):
    f = global_field()
    d, halo, ex = setup(comm, f)
    rank, size = comm.Get_rank(), comm.Get_size()
    owned = ex.scatter_initial(f)
    ref_pairs, ref_walls = make_tables(f)
    mine = set(owned.gid.tolist())
    pairs = restrict(ref_pairs, lambda a, b: np.isin(a, owned.gid) | np.isin(b, owned.gid))
    walls = restrict(ref_walls, lambda a, b: np.isin(a, owned.gid))
    assert mine
    ref = f.copy()
    moved_total = 0
    ever = set(mine)  # gids this rank has owned: the only rows it may hold (sender keeps)
    for step in range(8):
        amp = 3000.0 if step % 2 == 0 else 2500.0

        def move(s, step=step, amp=amp):
            sx = np.where((s.gid + step) % 2 == 0, 1.0, -1.0)
            sy = np.where((s.gid // 3 + step) % 2 == 0, -1.0, 1.0)
            s.x += sx * amp
            s.y += sy * 0.5 * amp
            s.u += step
            s.theta += 0.01

        move(owned)
        move(ref)
        before = set(owned.gid.tolist())
        owned = ex.migrate(owned, [(pairs, False), (walls, True)])
        ever |= set(owned.gid.tolist())
        moved_total += comm.allreduce(len(before - set(owned.gid.tolist())))
        assert (np.diff(owned.gid) > 0).all()
        assert (d.owner(owned.x, owned.y) == rank).all()
        assert union_gids(comm, owned).tolist() == list(range(N))
        assert_bitwise(owned, ref.take(np.flatnonzero(d.owner(ref.x, ref.y) == rank)))
        ex.count_check(owned)
        for table, reft, wall in ((pairs, ref_pairs, False), (walls, ref_walls, True)):
            ka, kb, st = rows(table)
            order = np.lexsort((kb, ka))
            assert (order == np.arange(ka.size)).all()
            assert ((np.diff(ka) > 0) | ((np.diff(ka) == 0) & (np.diff(kb) > 0))).all()
            rka, rkb, rst = rows(reft)
            need = np.isin(rka, owned.gid) | (~wall & np.isin(rkb, owned.gid))
            key = {(a, b): i for i, (a, b) in enumerate(zip(ka.tolist(), kb.tolist(), strict=True))}
            for j in np.flatnonzero(need):
                i = key.get((int(rka[j]), int(rkb[j])))
                assert i is not None, (rank, int(rka[j]), int(rkb[j]))
                assert st[i].tobytes() == rst[j].tobytes()
            # every row held is a reference row with the reference state
            rkey = {
                (a, b): i for i, (a, b) in enumerate(zip(rka.tolist(), rkb.tolist(), strict=True))
            }
            for (a, b), i in key.items():
                assert st[i].tobytes() == rst[rkey[(a, b)]].tobytes()
                assert a in ever or (not wall and b in ever), (rank, a, b, wall)
        check_ghosts(comm, ex, d, halo, owned, ref)
    if size > 1:
        assert moved_total > 0  # the displacements did cross cuts
    ex.close()


@pytest.mark.mpi
def test_migrate_too_far_raises(comm):
    size, rank = comm.Get_size(), comm.Get_rank()
    if size < 3:
        pytest.skip("a non-neighbour subdomain needs at least 3 ranks (make test-mpi-more "
                    "runs it on 3 and 4)")
    f = global_field()
    halo = halo_of(f)
    d = Decomposition.uniform(BOUNDS, (size, 1))
    ex = FloeExchange(comm, d, halo)
    owned = ex.scatter_initial(f)
    err = None
    if rank == 0:
        owned.x[0] = 0.5 * (d.box(2)[0] + d.box(2)[2])
    try:
        ex.migrate(owned)
    except RuntimeError as e:
        err = str(e)
    if rank == 0:
        assert err is not None
        assert "moved farther than one subdomain in one step" in err
        assert f"gid {int(owned.gid[0])}" in err and "rank 0" in err and "rank 2" in err
    elif rank == 1:
        assert err is not None and "neighbour rank 0" in err
    else:
        assert err is None
    # every rank completed its exchange: the next neighbour exchange still works
    owned = ex.scatter_initial(f)
    owned = ex.migrate(owned)
    assert union_gids(comm, owned).tolist() == list(range(N))
    comm.Barrier()
    ex.close()


def test_constructor_validates():
    from mpi4py import MPI

    with pytest.raises(ValueError, match="halo"):
        FloeExchange(MPI.COMM_SELF, Decomposition.uniform(BOUNDS, (1, 1)), -1.0)
    with pytest.raises(ValueError, match="ranks"):
        FloeExchange(MPI.COMM_SELF, Decomposition.uniform(BOUNDS, (2, 1)), 100.0)
    with pytest.raises(ValueError, match="narrower than the halo"):
        FloeExchange(MPI.COMM_SELF, Decomposition.uniform(BOUNDS, (2, 1)), 0.6 * L)


@pytest.mark.mpi
def test_the_incremental_view_equals_a_full_rebuild_step_after_step(comm):
    """FloeExchange.view reuses last step's view while the ghost selections hold and
    rebuilds it when they change or floes migrate: always the bits of
    local_view(owned, ghosts(owned))."""
    f = global_field()
    _, _, ex = setup(comm, f)
    owned = ex.scatter_initial(f)
    rebuilt = 0
    for step in range(12):
        before = ex._view
        view, mask = ex.view(owned)
        full, is_owned = ex.local_view(owned, ex.ghosts(owned))
        assert_bitwise(view, full)
        np.testing.assert_array_equal(mask, is_owned.astype(np.int8))
        rebuilt += view is not before
        # drift: most steps move floes a little (state only); every 4th one far
        # enough that some cross the cut or enter a halo
        owned.x += (2e3 if step % 4 == 3 else 1.0) * np.cos(owned.theta)
        owned.theta += 0.01
        owned = ex.migrate(owned)
    # one rank: built once, then updated in place; more: both paths taken
    total = comm.allreduce(rebuilt)
    assert total == 1 if comm.Get_size() == 1 else 1 < total < 12 * comm.Get_size()


@pytest.mark.mpi
def test_traffic_counts_the_bytes_and_messages_sent(comm):
    """FloeExchange.traffic: a steady view sends each neighbour one message of
    8 (2 + 6 k) bytes for its k ghosts (the flag, the state marker, six state
    arrays); a migration where nothing moves sends each neighbour its 8-byte flag
    only; one rank sends nothing."""
    f = global_field()
    d, halo, ex = setup(comm, f)
    owned = ex.scatter_initial(f)
    ex.view(owned)  # the first view sends full records
    ex.reset_traffic()
    steps = 3
    for _ in range(steps):
        ex.view(owned)
        owned = ex.migrate(owned)
    ks = [int(d.ghost_mask(r, owned.x, owned.y, halo).sum()) for r in ex.neighbours]
    assert ex.traffic["view"] == [steps * len(ks), steps * sum(8 * (2 + 6 * k) for k in ks)]
    assert ex.traffic["migrate"] == [steps * len(ks), steps * 8 * len(ks)]
    assert ex.traffic["ghost"] == [0, 0] and ex.traffic["alltoall"] == [0, 0]
    if comm.Get_size() > 1:
        assert min(ks) > 0
    else:
        assert ks == []
    ex.close()
