"""The rebalancer on a strongly non-uniform field (floes jammed against a coast, open
water elsewhere), 4 subdomains, as benchmarks/load_balance.py reports it; and the
jagged grid it cuts (each column at its own y quantiles) against brute force: owners,
ghosts, neighbours, periodic seams, land, and on 4 ranks a run bitwise the one-rank
run through a jagged re-cut."""

import numpy as np
import pytest
from mpi4py import MPI

from pdem.floes import FloeSet
from pdem.geometry import voronoi_field
from pdem.land import owned_region
from pdem.parallel import Decomposition, choose_decomposition, rebalance, validate

SIDE = 100e3  # m


def jammed(kind):
    """strip: a cover of the 30 km west of the basin; corner: the floes of a 60 km
    square's cover with x + y < 60 km (a triangle against a diagonal coast)."""
    if kind == "strip":
        return FloeSet.from_field(voronoi_field(domain=(0.3 * SIDE, SIDE), n_floes=1500,
                                                seed=2))
    f = FloeSet.from_field(voronoi_field(domain=(0.6 * SIDE, 0.6 * SIDE), n_floes=3000,
                                         seed=2))
    return f.take(np.flatnonzero(f.x + f.y < 0.6 * SIDE))


@pytest.fixture(scope="module")
def fields():
    return {kind: jammed(kind) for kind in ("strip", "corner")}


def max_over_mean(d, f):
    loads = d.loads(f.x, f.y)
    return float(loads.max() / loads.mean())


@pytest.mark.parametrize("kind,dims", [("strip", (4, 1)), ("strip", (2, 2)),
                                       ("corner", (4, 1)), ("corner", (2, 2))])
def test_one_rebalance_brings_a_jammed_field_under_1_2(fields, kind, dims):
    f = fields[kind]
    halo = 2.0 * float(f.radius.max()) + 100.0
    d = Decomposition.uniform((0.0, 0.0, SIDE, SIDE), dims)
    assert max_over_mean(d, f) > 1.5
    new, record = rebalance(d, f.x, f.y, 0.1, min_width=halo)
    assert record["rebalanced"]
    assert max_over_mean(new, f) < 1.2
    assert np.all(np.diff(new.x_cuts) >= halo)
    for ix in range(dims[0]):
        assert np.all(np.diff(new.column_y_cuts(ix)) >= halo)
    validate(new, halo)


def test_per_axis_cuts_of_a_triangular_jam_leave_the_analytic_imbalance(fields):
    """On a 2 x 2 tensor grid (``jagged=False``) the x and y median cuts of a uniform
    triangle x + y < a sit at q a, q = 1 - 2^-1/2, leaving the south-west block 2 q^2 =
    0.172 of the floes, the north-east one (1 - 2 q)^2 = 0.172 and the other two 0.328
    each: max / mean = 1.314, above 1.2 (the limit of per-axis cuts, docs/parallel.md)."""
    f = fields["corner"]
    halo = 2.0 * float(f.radius.max()) + 100.0
    d = Decomposition.uniform((0.0, 0.0, SIDE, SIDE), (2, 2))
    new, _ = rebalance(d, f.x, f.y, 0.1, min_width=halo, jagged=False)
    assert not new.jagged
    a = 0.6 * SIDE
    q = 1.0 - 2.0 ** -0.5
    assert new.x_cuts[1] == pytest.approx(q * a, rel=0.05)
    assert new.y_cuts[1] == pytest.approx(q * a, rel=0.05)
    ne = (1.0 - 2.0 * q) ** 2  # the north-east triangle's share
    analytic = 4.0 * (1.0 - 2.0 * q * q - ne) / 2.0
    assert analytic == pytest.approx(1.314, abs=1e-3)
    assert max_over_mean(new, f) == pytest.approx(analytic, abs=0.04)


def test_jagged_cuts_of_a_triangular_jam_are_the_columns_own_medians(fields):
    """Jagged (the rebalancer's default): the x median q a halves the triangle; the west
    column (0 <= x < q a, y < a - x) has its y median at a / (8 q) (its area below c is
    c q a for c <= (1 - q) a, half of a^2 / 4), the east column, a right triangle of legs
    L = (1 - q) a, at L (1 - 2^-1/2); every block then holds a quarter."""
    f = fields["corner"]
    halo = 2.0 * float(f.radius.max()) + 100.0
    d = Decomposition.uniform((0.0, 0.0, SIDE, SIDE), (2, 2))
    new, record = rebalance(d, f.x, f.y, 0.1, min_width=halo)
    assert new.jagged
    a = 0.6 * SIDE
    q = 1.0 - 2.0 ** -0.5
    assert new.x_cuts[1] == pytest.approx(q * a, rel=0.05)
    # (0.3 cell sizes off on the east column: its floes near the coast are fewer)
    assert new.column_y_cuts(0)[1] == pytest.approx(a / (8.0 * q), rel=0.1)
    assert new.column_y_cuts(1)[1] == pytest.approx((1.0 - q) * a * q, rel=0.1)
    assert record["y_cuts"] == [list(new.column_y_cuts(0)), list(new.column_y_cuts(1))]
    assert max_over_mean(new, f) < 1.02


# ---- the jagged grid against brute force ---------------------------------------------
BOUNDS = (0.0, 0.0, 9000.0, 8000.0)


def jagged_grid(periodic=(False, False)):
    """3 columns of 3 rows, each column cut at other heights."""
    return Decomposition(BOUNDS, (3, 3), (0.0, 2500.0, 6000.0, 9000.0),
                         ((0.0, 1500.0, 5000.0, 8000.0), (0.0, 3000.0, 4200.0, 8000.0),
                          (0.0, 2000.0, 6500.0, 8000.0)), periodic)


def rect_distance(x, y, box, lengths=(0.0, 0.0)):
    """Euclidean distance (m) of (x, y) to a rectangle, through a periodic seam too."""
    x0, y0, x1, y1 = box
    dx = min(max(x0 - (x + s), (x + s) - x1, 0.0)
             for s in ((0.0, -lengths[0], lengths[0]) if lengths[0] else (0.0,)))
    dy = min(max(y0 - (y + s), (y + s) - y1, 0.0)
             for s in ((0.0, -lengths[1], lengths[1]) if lengths[1] else (0.0,)))
    return float(np.hypot(dx, dy))


def box_gap(a, b, lengths=(0.0, 0.0)):
    """Euclidean distance (m) between two rectangles, through a periodic seam too."""
    gaps = []
    for k in (0, 1):
        shifts = (0.0, -lengths[k], lengths[k]) if lengths[k] else (0.0,)
        gaps.append(min(max(a[k] + s - b[k + 2], b[k] - (a[k + 2] + s), 0.0) for s in shifts))
    return float(np.hypot(*gaps))


def test_a_grid_of_equal_columns_is_the_tensor_grid():
    cols = ((0.0, 3000.0, 8000.0),) * 2
    d = Decomposition(BOUNDS, (2, 2), (0.0, 4000.0, 9000.0), cols)
    assert not d.jagged and d == Decomposition(BOUNDS, (2, 2), (0.0, 4000.0, 9000.0),
                                               (0.0, 3000.0, 8000.0))
    with pytest.raises(ValueError, match="one tuple of cuts per column"):
        Decomposition(BOUNDS, (2, 2), (0.0, 4000.0, 9000.0), cols[:1] * 3)
    with pytest.raises(ValueError, match=r"y_cuts\[1\] must be strictly increasing"):
        Decomposition(BOUNDS, (2, 2), (0.0, 4000.0, 9000.0),
                      ((0.0, 3000.0, 8000.0), (0.0, 9000.0, 8000.0)))


def test_jagged_owner_is_the_box_holding_the_centroid():
    d = jagged_grid()
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.uniform(-300.0, 9300.0, 600), [2500.0, 2500.0, 6000.0, 9000.0]])
    y = np.concatenate([rng.uniform(-300.0, 8300.0, 600), [1500.0, 3000.0, 4200.0, 2000.0]])
    own = d.owner(x, y)
    cx, cy = np.clip(x, 0.0, 9000.0), np.clip(y, 0.0, 8000.0)  # outside: the nearest edge
    for k in range(x.size):
        # half-open boxes [x0, x1) x [y0, y1); the last column and row are closed
        hits = [r for r in range(d.n_ranks)
                if (d.box(r)[0] <= cx[k] < d.box(r)[2]
                    or (d.coords(r)[0] == 2 and cx[k] == d.box(r)[2]))
                and (d.box(r)[1] <= cy[k] < d.box(r)[3]
                     or (d.coords(r)[1] == 2 and cy[k] == d.box(r)[3]))]
        assert hits == [own[k]], (x[k], y[k])
    assert d.owner([2500.0], [1500.0])[0] == d.rank_of(1, 0)  # x cut: the east column's box
    assert d.owner([2000.0], [1500.0])[0] == d.rank_of(0, 1)  # y cut of column 0: above


@pytest.mark.parametrize("periodic", [(False, False), (True, False), (False, True),
                                      (True, True)])
def test_jagged_ghosts_come_from_neighbours_and_neighbours_are_symmetric(periodic):
    d = jagged_grid(periodic)
    lengths = tuple(BOUNDS[2 + a] - BOUNDS[a] if periodic[a] else 0.0 for a in (0, 1))
    rng = np.random.default_rng(11)
    x, y = rng.uniform(0.0, 9000.0, 3000), rng.uniform(0.0, 8000.0, 3000)
    halo = 1000.0
    validate(d, halo)
    own = d.owner(x, y)
    for r in range(d.n_ranks):
        g = d.ghost_mask(r, x, y, halo)
        dist = np.array([rect_distance(a, b, d.region(r), lengths) for a, b in zip(x, y,
                                                                                   strict=True)])
        np.testing.assert_array_equal(g, (dist <= halo) & (own != r))
        nbrs = d.neighbours(r, halo)
        assert set(own[g]) <= set(nbrs)  # every ghost from a neighbour
        assert r not in nbrs and nbrs == sorted(nbrs)
        for s in nbrs:
            assert r in d.neighbours(s, halo)
        # every box that touches this one is a neighbour (migration by one step)
        touching = [s for s in range(d.n_ranks) if s != r
                    and box_gap(d.box(s), d.box(r), lengths) == 0.0]
        assert touching and set(touching) <= set(nbrs)
        assert set(nbrs) <= set(d.neighbours(r))  # None: the widest halo, a superset


def test_jagged_neighbours_reach_past_the_stencil():
    """The middle column's middle box (y 3000 .. 4200) has, across x, the boxes of the
    columns either side within the halo in y. With a 1 km halo: column 0's top box
    (y > 5000, 0.8 km above) is one and its lowest (y < 1500, 1.5 km below) not; column
    2's lowest (y < 2000, 1 km below) is one and its top (y > 6500, 2.3 km above) not."""
    d = jagged_grid()
    r = d.rank_of(1, 1)
    assert d.neighbours(r, 1000.0) == sorted([d.rank_of(0, 1), d.rank_of(0, 2),
                                              d.rank_of(2, 0), d.rank_of(2, 1),
                                              d.rank_of(1, 0), d.rank_of(1, 2)])
    assert d.rank_of(0, 0) in d.neighbours(r, 1500.0)
    assert d.rank_of(2, 2) not in d.neighbours(r, 1500.0)


def test_land_region_and_periodic_region_of_a_jagged_box():
    d = jagged_grid()
    assert owned_region(d, d.rank_of(1, 0)) == (2500.0, -np.inf, 6000.0, 3000.0)
    assert owned_region(d, d.rank_of(2, 1)) == (6000.0, 2000.0, np.inf, 6500.0)
    p = jagged_grid((True, False))
    assert p.region(p.rank_of(2, 1)) == (6000.0, 2000.0, 9000.0, 6500.0)


def test_the_initial_split_is_jagged_too(fields):
    f = fields["corner"]
    halo = 2.0 * float(f.radius.max()) + 100.0
    d = choose_decomposition((0.0, 0.0, SIDE, SIDE), 4, f.x, f.y, halo)
    assert d.dims == (2, 2) and d.jagged
    assert max_over_mean(d, f) < 1.02


# ---- on 4 ranks: a jagged grid and a jagged re-cut, bitwise the one-rank run ----------
@pytest.mark.mpi_many
def test_a_run_through_a_jagged_recut_on_4_ranks_is_bitwise_the_one_rank_run(comm):
    """The 80-floe fracturing cover of tests/test_many_ranks.py, started on a jagged 2 x 2
    grid whose cuts the reference's floes cross (migration across column and row cuts),
    re-cut at step 140 (parallel.rebalance_every, threshold 0) to the jagged quantile
    cuts (floes sent anywhere by alltoall): the same bits as one rank."""
    if comm.Get_size() != 4:
        pytest.skip("a jagged 2 x 2 grid needs 4 ranks (make test-mpi-more)")
    from pdem import cases, config
    from pdem.bonds import freeze
    from pdem.diagnostics import failed_bonds
    from pdem.forcing import flow_from_config
    from pdem.parallel.exchange import FloeExchange
    from pdem.parallel.setup import halo_width
    from pdem.simulation import Simulation

    side, steps, recut = 24e3, 150, 140
    cfg = config.apply_overrides(config.preset("shear"), [
        "domain.n_floes=80", f"domain.size=[{side}, {side}]", "bond.sigma_n=2e3",
        "domain.seed=10", "parallel.debug=true", "parallel.imbalance_threshold=0",
        f"parallel.rebalance_every={recut}"])
    state = ("x", "y", "theta", "u", "v", "omega")

    def simulation(c, floes, exchange=None):
        network = freeze(floes, cfg.bond.freeze_tolerance)
        if exchange is not None:
            floes = exchange.scatter_initial(floes)
        return Simulation(floes, cfg, walls=cases.basin_walls(cfg),
                          wind=flow_from_config(cfg.wind, cfg.domain.size), comm=c,
                          exchange=exchange, bonds=network)

    floes = cases.initial_floes(cfg)
    ref = None
    if comm.Get_rank() == 0:
        reference = simulation(MPI.COMM_SELF, cases.initial_floes(cfg))
        for _ in range(steps):
            reference.step()
        ref = {name: getattr(reference.floes, name) for name in ("gid", *state)}
        ref["diagnostics"] = reference.diagnostics()
        ref["failed"] = failed_bonds(reference)
    ref = comm.bcast(ref, root=0)
    halo = halo_width(floes, cfg)
    moved = np.hypot(ref["x"] - floes.x, ref["y"] - floes.y)

    def crossing(start, end, lo, hi, sel):
        """A cut between lo + halo and hi - halo midway along the move of the floe of
        ``sel`` that moves farthest there."""
        ok = sel & (np.minimum(start, end) > lo + halo) & (np.maximum(start, end) < hi - halo)
        i = np.flatnonzero(ok)[np.argmax(moved[ok])]
        return 0.5 * (float(start[i]) + float(end[i]))

    allx = np.ones(floes.n, dtype=bool)
    xcut = crossing(floes.x, ref["x"], 0.0, side, allx)
    west = floes.x < xcut
    cols = tuple((0.0, crossing(floes.y, ref["y"], 0.0, side, m), side) for m in (west, ~west))
    dec = Decomposition((0.0, 0.0, side, side), (2, 2), (0.0, xcut, side), cols)
    assert dec.jagged
    exchange = FloeExchange(comm, dec, halo, n_total=floes.n)
    sim = simulation(comm, floes, exchange)
    first = set(sim.floes.gid.tolist())
    arrived = set()
    for _ in range(steps):
        sim.step()
        if sim.iteration < recut:  # moved across a jagged cut, before the re-cut
            arrived |= set(sim.floes.gid.tolist()) - first

    assert sim.diagnostics() == ref["diagnostics"]
    mine = sim.floes
    idx = np.searchsorted(ref["gid"], mine.gid)
    for name in state:
        np.testing.assert_array_equal(getattr(mine, name), ref[name][idx], err_msg=name)
    for a, b in zip(failed_bonds(sim), ref["failed"], strict=True):
        np.testing.assert_array_equal(a, b)
    assert [r["rebalanced"] for r in sim.rebalance_log] == [True]
    assert exchange.decomposition.jagged and exchange.decomposition != dec
    counts = comm.allreduce(np.bincount(mine.gid, minlength=floes.n))
    np.testing.assert_array_equal(counts, 1)
    assert comm.allreduce(len(arrived)) > 0
