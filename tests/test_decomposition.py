"""Domain decomposition: dims, ownership, balanced cuts, ghosts, validation, rebalance."""

import numpy as np
import pytest
from mpi4py import MPI

from pdem.parallel import (
    Decomposition,
    DecompositionError,
    allgather_centroids,
    choose_decomposition,
    choose_dims,
    factorizations,
    format_rebalance,
    max_ranks,
    rebalance,
    validate,
)

L = 10_000.0
BOUNDS = (0.0, 0.0, L, L)


def uniform_points(n, seed=0, bounds=BOUNDS):
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = bounds
    return rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)


def clustered_points(n, seed=1):
    """A dense pack in the lower-left corner plus a sparse background."""
    rng = np.random.default_rng(seed)
    m = n * 4 // 5
    x = np.concatenate([rng.normal(0.2 * L, 0.06 * L, m), rng.uniform(0, L, n - m)])
    y = np.concatenate([rng.normal(0.25 * L, 0.08 * L, m), rng.uniform(0, L, n - m)])
    return np.clip(x, 0, L), np.clip(y, 0, L)


def skewed():
    """A 3 x 2 grid with uneven cuts, offset from the origin."""
    return Decomposition(
        (-500.0, 100.0, 9500.0, 6100.0),
        (3, 2),
        (-500.0, 1200.0, 7000.0, 9500.0),
        (100.0, 2500.0, 6100.0),
    )


def rect_distance(x, y, box):
    x0, y0, x1, y1 = box
    dx = max(x0 - x, 0.0, x - x1)
    dy = max(y0 - y, 0.0, y - y1)
    return float(np.hypot(dx, dy))


# ---- choose_dims ---------------------------------------------------------------------
@pytest.mark.parametrize("n", [1, 2, 3, 4, 6, 8, 12])
def test_choose_dims_products(n):
    px, py = choose_dims(n)
    assert px * py == n
    assert px >= py  # MPI_Dims_create: non-increasing
    assert (px, py) == tuple(MPI.Compute_dims(n, [0, 0]))


def test_choose_dims_values():
    # MPI gives (2, 1) for two ranks: the basin is cut across x.
    assert choose_dims(2) == (2, 1)
    assert choose_dims(4) == (2, 2)
    assert choose_dims(6) == (3, 2)
    assert choose_dims(8) == (4, 2)
    assert choose_dims(4, (1, 0)) == (1, 4)
    assert choose_dims(6, [0, 3]) == (2, 3)
    assert choose_dims(6, (2, 3)) == (2, 3)


def test_choose_dims_mismatch():
    with pytest.raises(DecompositionError, match=r"parallel\.dims = \(2, 2\) makes 4 "
                       r"subdomains but there are 6 ranks.*product is 6"):
        choose_dims(6, (2, 2))
    with pytest.raises(DecompositionError, match=r"parallel\.dims = \(2, 0\).*3 ranks"):
        choose_dims(3, (2, 0))
    # argument errors are plain ValueErrors, not configuration problems
    for args in ((0,), (4, (2, 2, 1)), (4, (-1, 0))):
        with pytest.raises(ValueError) as excinfo:
            choose_dims(*args)
        assert not isinstance(excinfo.value, DecompositionError)


def test_dims_mismatch_names_the_setting():
    """Issue 14 (a): parallel.dims = [3, 1] on 2 ranks is a one-line DecompositionError."""
    x, y = uniform_points(500, seed=2)
    with pytest.raises(DecompositionError) as excinfo:
        choose_decomposition(BOUNDS, 2, x, y, halo=100.0, dims=(3, 1))
    msg = str(excinfo.value)
    assert isinstance(excinfo.value, ValueError)  # old callers catching ValueError still do
    assert "\n" not in msg
    assert msg.startswith("parallel.dims = (3, 1) makes 3 subdomains but there are 2 ranks")
    assert "(0, 0)" in msg and "(2, 1)" in msg  # what to set instead
    with pytest.raises(DecompositionError, match=r"parallel\.dims = \(0, 4\).*6 ranks"):
        factorizations(6, (0, 4))


# ---- choosing a grid that fits the halo ----------------------------------------------
def test_factorizations_order():
    for n in (1, 2, 3, 4, 6, 8, 12, 16, 30):
        grids = factorizations(n)
        assert grids[0] == choose_dims(n)  # MPI_Dims_create's choice first
        assert sorted(grids) == sorted((p, n // p) for p in range(1, n + 1) if n % p == 0)
        spread = [abs(px - py) for px, py in grids]
        assert spread == sorted(spread)  # then ever less square
    assert factorizations(4) == [(2, 2), (4, 1), (1, 4)]
    assert factorizations(6) == [(3, 2), (2, 3), (6, 1), (1, 6)]
    assert factorizations(12) == [(4, 3), (3, 4), (6, 2), (2, 6), (12, 1), (1, 12)]
    assert factorizations(6, (0, 3)) == [(2, 3)]
    assert factorizations(8, (2, 0)) == [(2, 4)]
    assert factorizations(6, (3, 2)) == [(3, 2)]


def test_mpi_choice_kept_where_it_fits():
    x, y = clustered_points(3000, seed=4)
    for n in (1, 2, 4, 6, 8):
        d = choose_decomposition(BOUNDS, n, x, y, halo=900.0)
        assert d == Decomposition.balanced(BOUNDS, choose_dims(n), x, y, min_width=900.0,
                                           jagged=True)


@pytest.mark.parametrize(
    ("bounds", "expected"),
    [((0.0, 0.0, 10_000.0, 3_000.0), (4, 1)),  # long basin: MPI's (2, 2) is too thin in y
     ((0.0, 0.0, 3_000.0, 10_000.0), (1, 4))],  # tall basin
)
def test_thin_basin_gets_a_working_factorization(bounds, expected):
    halo = 2_200.0  # 2 x 2200 m > 3000 m: the short side cannot be cut
    x, y = uniform_points(2000, seed=6, bounds=bounds)
    assert choose_dims(4) == (2, 2)
    with pytest.raises(DecompositionError):  # what MPI_Dims_create's grid gives
        Decomposition.balanced(bounds, (2, 2), x, y, min_width=halo)
    d = choose_decomposition(bounds, 4, x, y, halo)
    assert d.dims == expected
    assert d == Decomposition.balanced(bounds, expected, x, y, min_width=halo)
    validate(d, halo, n_floes=x.size)
    assert d.counts(x, y).sum() == x.size
    assert d.imbalance(d.counts(x, y)) < 0.05
    # the same on every rank: independent of the order the floes were gathered in
    perm = np.random.default_rng(1).permutation(x.size)
    assert choose_decomposition(bounds, 4, x[perm], y[perm], halo) == d
    # a fixed entry that only allows the thin grid: the error says what would fit
    with pytest.raises(DecompositionError) as excinfo:
        choose_decomposition(bounds, 4, x, y, halo, dims=(2, 0))
    msg = str(excinfo.value)
    assert "parallel.dims = (2, 0)" in msg and "4 ranks" in msg and "2.2 km" in msg
    assert f"set parallel.dims = (0, 0) (pdem then picks {expected}" in msg
    assert "\n" not in msg


def test_field_that_cannot_be_split_states_the_largest_rank_count():
    x, y = uniform_points(3000, seed=8)
    halo = 3_400.0  # 3 x 3.4 km > 10 km: at most 2 slabs per axis, so 4 ranks
    note = "2 x 1.45 km, the largest floe bounding radius, + parallel.halo_skin = 0.5 km"
    with pytest.raises(DecompositionError) as excinfo:
        choose_decomposition(BOUNDS, 9, x, y, halo, halo_note=note, remedy="smaller floes")
    msg = str(excinfo.value)
    assert "\n" not in msg
    assert msg.startswith("the 10 km x 10 km basin cannot be split over 9 ranks with "
                          "parallel.dims = (0, 0)")
    assert f"the halo is 3.4 km ({note})" in msg
    assert "(3, 3), (9, 1), (1, 9)" in msg  # the grids tried
    assert "at most 4 ranks can work for this field, so run on at most 4 ranks" in msg
    assert msg.endswith("or use smaller floes")
    assert max_ranks(BOUNDS, x, y, halo, below=9) == 4
    # the number is right: 4 ranks work, and no count between 4 and 9 does
    assert choose_decomposition(BOUNDS, 4, x, y, halo).dims == (2, 2)
    for n in range(5, 9):
        with pytest.raises(DecompositionError, match="at most 4 ranks"):
            choose_decomposition(BOUNDS, n, x, y, halo)
    # explicit dims that do not fit (and no grid for 9 does): the same explanation
    with pytest.raises(DecompositionError, match=r"parallel\.dims = \(9, 1\).*halo is "
                       r"3\.4 km.*at most 4 ranks"):
        choose_decomposition(BOUNDS, 9, x, y, halo, dims=(9, 1))
    # a halo wider than half the basin: one rank only
    with pytest.raises(DecompositionError, match="only 1 rank can work for this field, so "
                       "run on 1 rank"):
        choose_decomposition(BOUNDS, 2, x, y, 6_000.0)
    assert max_ranks(BOUNDS, x, y, 6_000.0) == 1
    assert choose_decomposition(BOUNDS, 1, x, y, 6_000.0).dims == (1, 1)


def test_max_ranks_skips_counts_without_a_fitting_grid():
    # 7 x 1 slabs fit along x, 1 along y: 7 ranks work; below 7, 6 does ((6, 1))
    bounds = (0.0, 0.0, 7_000.0, 1_500.0)
    x, y = uniform_points(700, seed=3, bounds=bounds)
    assert max_ranks(bounds, x, y, 1_000.0) == 7
    assert max_ranks(bounds, x, y, 1_000.0, below=7) == 6
    # at most 2 slabs per axis: 4 ranks work; below 4, not 3 ((3, 1) needs 3 km > 2.5 km)
    sq = (0.0, 0.0, 2_500.0, 2_500.0)
    xs, ys = uniform_points(400, seed=4, bounds=sq)
    assert max_ranks(sq, xs, ys, 1_000.0) == 4
    assert max_ranks(sq, xs, ys, 1_000.0, below=4) == 2
    with pytest.raises(DecompositionError, match="at most 2 ranks"):
        choose_decomposition(sq, 3, xs, ys, 1_000.0)


def test_more_ranks_than_floes():
    x, y = uniform_points(5, seed=9)
    with pytest.raises(DecompositionError, match=r"8 ranks but only 5 floes \(parallel\.dims "
                       r"= \(0, 0\)\).*at most 5 ranks"):
        choose_decomposition(BOUNDS, 8, x, y, halo=100.0)
    assert choose_decomposition(BOUNDS, 5, x, y, halo=100.0).n_ranks == 5


# ---- grid ----------------------------------------------------------------------------
def test_rank_layout_and_boxes():
    d = skewed()
    assert d.n_ranks == 6
    assert [d.coords(r) for r in range(6)] == [(0, 0), (1, 0), (2, 0), (0, 1), (1, 1), (2, 1)]
    assert all(d.rank_of(*d.coords(r)) == r for r in range(6))
    assert d.box(4) == (1200.0, 2500.0, 7000.0, 6100.0)
    area = sum((b[2] - b[0]) * (b[3] - b[1]) for b in map(d.box, range(6)))
    assert area == pytest.approx(10_000.0 * 6000.0, rel=1e-14)
    with pytest.raises(ValueError):
        d.coords(6)


def test_bad_cuts_rejected():
    with pytest.raises(ValueError, match="strictly increasing"):
        Decomposition(BOUNDS, (2, 1), (0.0, 0.0, L), (0.0, L))
    with pytest.raises(ValueError, match="start at"):
        Decomposition(BOUNDS, (2, 1), (1.0, 5.0, L), (0.0, L))
    with pytest.raises(ValueError, match="3 values"):
        Decomposition(BOUNDS, (2, 1), (0.0, L), (0.0, L))


def test_neighbours():
    d22 = Decomposition.uniform(BOUNDS, (2, 2))
    assert [d22.neighbours(r) for r in range(4)] == [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]]
    d31 = Decomposition.uniform(BOUNDS, (3, 1))
    assert d31.neighbours(1) == [0, 2]
    assert d31.neighbours(0) == [1]
    assert Decomposition.uniform(BOUNDS, (1, 1)).neighbours(0) == []
    d33 = Decomposition.uniform(BOUNDS, (3, 3))
    assert d33.neighbours(4) == [0, 1, 2, 3, 5, 6, 7, 8]
    assert d33.neighbours(8) == [4, 5, 7]
    assert d33.neighbours(1) == [0, 2, 3, 4, 5]


# ---- ownership -----------------------------------------------------------------------
def test_owner_matches_brute_force():
    d = skewed()
    x0, y0, x1, y1 = d.bounds
    x, y = uniform_points(400, seed=3, bounds=d.bounds)
    # points exactly on cuts, on their crossings and on the basin edge and corners
    xc, yc = np.array(d.x_cuts), np.array(d.y_cuts)
    gx, gy = np.meshgrid(xc, yc)
    x = np.concatenate([x, xc, np.full(3, 4321.0), gx.ravel(), [x0, x1, x0, x1, x1]])
    y = np.concatenate([y, np.full(4, 3333.0), yc, gy.ravel(), [y0, y0, y1, y1, 4000.0]])
    own = d.owner(x, y)
    assert own.dtype == np.int64
    px, py = d.dims
    for k in range(x.size):
        # half-open boxes [x0, x1) x [y0, y1); the last column and row are closed
        hits = [
            r
            for r in range(d.n_ranks)
            if (
                d.box(r)[0] <= x[k] < d.box(r)[2]
                or (d.coords(r)[0] == px - 1 and x[k] == d.box(r)[2])
            )
            and (
                d.box(r)[1] <= y[k] < d.box(r)[3]
                or (d.coords(r)[1] == py - 1 and y[k] == d.box(r)[3])
            )
        ]
        assert hits == [own[k]]
        b = d.box(own[k])
        assert b[0] <= x[k] <= b[2] and b[1] <= y[k] <= b[3]
    # on an interior cut -> the upper subdomain
    assert d.owner([1200.0], [3000.0])[0] == d.rank_of(1, 1)
    assert d.owner([1000.0], [2500.0])[0] == d.rank_of(0, 1)


def test_owner_outside_is_nearest_edge_rank():
    d = skewed()
    x0, y0, x1, y1 = d.bounds
    rng = np.random.default_rng(5)
    n = 60
    along_x = rng.uniform(x0, x1, n)
    along_y = rng.uniform(y0, y1, n)
    eps = rng.uniform(1e-6, 300.0, n)
    x = np.concatenate([x0 - eps, x1 + eps, along_x, along_x, [x0 - 50, x1 + 50]])
    y = np.concatenate([along_y, along_y, y0 - eps, y1 + eps, [y1 + 50, y0 - 70]])
    own = d.owner(x, y)
    for k in range(x.size):
        dist = [rect_distance(x[k], y[k], d.box(r)) for r in range(d.n_ranks)]
        assert own[k] == int(np.argmin(dist))
    assert own[-2] == d.rank_of(0, 1) and own[-1] == d.rank_of(2, 0)


def test_owner_rejects_nan():
    with pytest.raises(ValueError, match="not finite"):
        skewed().owner([1.0, np.nan], [1.0, 2.0])


# ---- balanced cuts -------------------------------------------------------------------
@pytest.mark.parametrize("dims", [(2, 1), (2, 2), (3, 2), (4, 2)])
def test_balanced_uniform_field(dims):
    x, y = uniform_points(60_000, seed=11)
    d = Decomposition.balanced(BOUNDS, dims, x, y)
    c = d.counts(x, y)
    assert c.dtype == np.int64 and c.sum() == x.size
    assert d.imbalance(c) < 0.04
    assert c.min() / c.mean() > 0.96


def test_load_balance_left_half():
    """The issue's test: all floes in x < L/2, two ranks: the cut moves, counts within 10 %."""
    rng = np.random.default_rng(2)
    n = 2001
    x, y = rng.uniform(0, L / 2, n), rng.uniform(0, L, n)
    uni = Decomposition.uniform(BOUNDS, (2, 1))
    assert list(uni.counts(x, y)) == [n, 0]
    d = Decomposition.balanced(BOUNDS, (2, 1), x, y)
    assert d.x_cuts[1] < L / 2
    assert d.y_cuts == (0.0, L)
    c = d.counts(x, y)
    assert c.sum() == n
    assert abs(c[0] - c[1]) <= 0.1 * c.max()
    assert abs(c[0] - c[1]) <= 1  # distinct centroids: the median cut is exact
    assert not np.isin(x, d.x_cuts).any()  # the cut lies between floes


def test_balanced_clustered_improves_on_uniform():
    x, y = clustered_points(5000)
    uni = Decomposition.uniform(BOUNDS, (2, 2))
    bal = Decomposition.balanced(BOUNDS, (2, 2), x, y)
    imb_u = uni.imbalance(uni.counts(x, y))
    imb_b = bal.imbalance(bal.counts(x, y))
    assert imb_u > 1.0
    assert imb_b < 0.5 * imb_u
    assert bal.x_cuts[1] < L / 2 and bal.y_cuts[1] < L / 2


def test_balanced_weights_balance_cost():
    x, y = uniform_points(20_000, seed=4)
    w = np.where(x < L / 2, 3.0, 1.0)  # the left half costs three times as much
    d = Decomposition.balanced(BOUNDS, (2, 1), x, y, weights=w)
    assert d.x_cuts[1] == pytest.approx(L / 3, rel=0.03)
    assert d.imbalance(d.loads(x, y, w)) < 0.01
    assert d.imbalance(d.counts(x, y)) > 0.2  # counts are not what was balanced


def test_balanced_deterministic_and_increasing():
    x, y = clustered_points(3000, seed=9)
    a = Decomposition.balanced(BOUNDS, (4, 2), x, y)
    b = Decomposition.balanced(BOUNDS, (4, 2), x.copy(), y.copy())
    perm = np.random.default_rng(0).permutation(x.size)
    c = Decomposition.balanced(BOUNDS, (4, 2), x[perm], y[perm])  # gathered in another order
    for other in (b, c):
        assert other == a
        assert np.array_equal(np.array(other.x_cuts), np.array(a.x_cuts))
        assert np.array(other.y_cuts).tobytes() == np.array(a.y_cuts).tobytes()
    assert (np.diff(a.x_cuts) > 0).all() and (np.diff(a.y_cuts) > 0).all()
    assert a.x_cuts[0] == 0.0 and a.x_cuts[-1] == L


def test_balanced_ties_and_few_values():
    # many floes on few distinct x: cuts fall midway between distinct values
    x = np.repeat([1000.0, 2000.0, 3000.0, 4000.0], 25)
    y = np.linspace(1.0, L - 1.0, x.size)
    d = Decomposition.balanced(BOUNDS, (4, 1), x, y)
    assert d.x_cuts == (0.0, 1500.0, 2500.0, 3500.0, L)
    assert list(d.counts(x, y)) == [25, 25, 25, 25]
    # the gap whose left weight is nearest the target wins: 3 | 4, not 6 | 1
    x = np.array([1000.0] * 3 + [2000.0] * 3 + [3000.0])
    d = Decomposition.balanced(BOUNDS, (2, 1), x, np.full(x.size, 5.0))
    assert d.x_cuts == (0.0, 1500.0, L)
    # one heavy value: the cuts still take distinct gaps, so they strictly increase
    x = np.array([1000.0] * 97 + [2000.0, 3000.0, 4000.0])
    d = Decomposition.balanced(BOUNDS, (4, 1), x, np.full(x.size, 5.0))
    assert d.x_cuts == (0.0, 1500.0, 2500.0, 3500.0, L)
    # fewer distinct values than slabs: that axis keeps the previous (or uniform) cuts
    prev = Decomposition(BOUNDS, (4, 1), (0.0, 1000.0, 2000.0, 3000.0, L), (0.0, L))
    few = np.full(10, 1234.0)
    assert Decomposition.balanced(BOUNDS, (4, 1), few, few).x_cuts == tuple(np.linspace(0, L, 5))
    assert Decomposition.balanced(BOUNDS, (4, 1), few, few, previous=prev) == prev


def test_balanced_centroids_outside_basin():
    """Centroids outside the basin count on its edge, as ownership does; cuts stay inside."""
    x = np.array([-50.0, -40.0, -30.0, 100.0, 9000.0])
    y = np.array([5.0, 6.0, 7.0, 8.0, 9.0])
    d = Decomposition.balanced(BOUNDS, (2, 1), x, y)
    assert 0.0 < d.x_cuts[1] < 100.0
    assert list(d.counts(x, y)) == [3, 2]


def test_balanced_min_width():
    x, y = clustered_points(4000, seed=7)
    free = Decomposition.balanced(BOUNDS, (4, 1), x, y)
    w = 0.2 * L
    assert np.diff(free.x_cuts).min() < w  # the constraint binds
    d = Decomposition.balanced(BOUNDS, (4, 1), x, y, min_width=w)
    assert np.diff(d.x_cuts).min() >= w
    assert (np.diff(d.y_cuts) > 0).all()
    validate(d, halo=w)
    # and it still balances better than equal cuts
    uni = Decomposition.uniform(BOUNDS, (4, 1))
    assert d.imbalance(d.counts(x, y)) < uni.imbalance(uni.counts(x, y))
    # an exact fit
    e = Decomposition.balanced(BOUNDS, (4, 1), x, y, min_width=L / 4)
    assert np.diff(e.x_cuts).min() >= L / 4
    with pytest.raises(DecompositionError, match="halo is wider than a subdomain"):
        Decomposition.balanced(BOUNDS, (4, 1), x, y, min_width=0.3 * L)
    # an uncut axis needs no minimum width
    Decomposition.balanced(
        (0.0, 0.0, L, 100.0), (4, 1), x, np.full(x.size, 50.0), min_width=0.2 * L
    )


# ---- ghosts --------------------------------------------------------------------------
def test_ghost_mask_brute_force():
    d = Decomposition(
        (0.0, 0.0, L, 8000.0), (3, 3), (0.0, 2500.0, 7000.0, L), (0.0, 3000.0, 4500.0, 8000.0)
    )
    x, y = uniform_points(1500, seed=21, bounds=d.bounds)
    halo = 900.0
    own = d.owner(x, y)
    for r in range(d.n_ranks):
        g = d.ghost_mask(r, x, y, halo)
        assert g.dtype == bool and g.shape == x.shape
        dist = np.array([rect_distance(a, b, d.box(r)) for a, b in zip(x, y, strict=True)])
        np.testing.assert_array_equal(g, (dist <= halo) & (own != r))
        assert not (g & (own == r)).any()  # owned floes are never ghosts
        assert not (g & (dist > halo)).any()  # beyond the halo never
        assert g.any()
        # subdomains are wider than the halo: every ghost belongs to a neighbour
        assert set(own[g]) <= set(d.neighbours(r))


@pytest.mark.parametrize("jagged, periodic", [(False, (False, False)), (True, (False, False)),
                                              (False, (True, True)), (True, (True, False))])
def test_ghost_rows_are_the_ghost_masks_of_every_neighbour(jagged, periodic):
    """Decomposition.ghost_rows (all neighbours in one pass, the exchange's per-step
    path) selects, for each rank, the floes ghost_mask selects, in order; centroids
    on the cuts and exactly one halo from a box are among them."""
    x, y = clustered_points(2000, seed=5)
    d = Decomposition.balanced(BOUNDS, (3, 2), x, y, jagged=jagged)
    d = Decomposition(d.bounds, d.dims, d.x_cuts, d.y_cuts, periodic)
    halo = 400.0
    xc, yc = d.x_cuts[1], d.column_y_cuts(1)[1]
    x = np.concatenate([x, [xc, xc - halo, xc + halo, 0.5 * L, L - halo / 2]])
    y = np.concatenate([y, [yc, yc, yc + halo, yc - halo, 0.5 * L]])
    own = d.owner(x, y)
    for r in range(d.n_ranks):
        nbrs = d.neighbours(r, halo)
        counts = np.zeros(len(nbrs), dtype=np.int64)
        rows = np.full((len(nbrs), x.size), -1, dtype=np.int64)
        got = d.ghost_rows(nbrs, x, y, halo, own, counts, rows)
        for q, idx in zip(nbrs, got, strict=True):
            np.testing.assert_array_equal(idx, np.flatnonzero(d.ghost_mask(q, x, y, halo)))


def test_ghosts_complete_every_contact():
    """Each floe within the halo of an owned floe is on that rank, owned or ghost."""
    d = Decomposition.balanced(BOUNDS, (3, 2), *clustered_points(3000, seed=3))
    x, y = clustered_points(600, seed=13)
    halo = 700.0
    own = d.owner(x, y)
    close = np.hypot(x[:, None] - x[None, :], y[:, None] - y[None, :]) <= halo
    for r in range(d.n_ranks):
        present = (own == r) | d.ghost_mask(r, x, y, halo)
        needed = close[own == r].any(axis=0)
        assert not (needed & ~present).any()


def test_ghost_mask_outside_basin_and_single_rank():
    d = Decomposition.uniform(BOUNDS, (2, 2))
    halo = 500.0
    # owned by rank 2 (outside the basin, beside the upper-left subdomain) but within
    # halo of the region rank 0 owns, which extends across the basin boundary
    x, y = np.array([-3000.0]), np.array([L / 2 + 100.0])
    assert d.owner(x, y)[0] == 2
    assert d.ghost_mask(0, x, y, halo)[0]
    assert not d.ghost_mask(1, x, y, halo)[0]
    one = Decomposition.uniform(BOUNDS, (1, 1))
    assert not one.ghost_mask(0, *uniform_points(100), halo).any()
    with pytest.raises(ValueError, match="halo"):
        d.ghost_mask(0, x, y, -1.0)


# ---- validate ------------------------------------------------------------------------
def test_validate_halo_wider_than_subdomain():
    d = Decomposition.uniform((0.0, 0.0, 1000.0, 4000.0), (4, 1))
    validate(d, halo=250.0)
    with pytest.raises(DecompositionError, match=r"rank 0.*250 m wide in x.*halo 300 m.*fewer "
                       r"ranks"):
        validate(d, halo=300.0)
    # a halo taller than the basin is fine when y is not cut: no neighbour across y
    validate(Decomposition.uniform((0.0, 0.0, 4000.0, 100.0), (4, 1)), halo=900.0)
    uneven = Decomposition(
        (0.0, 0.0, 1000.0, 1000.0), (1, 3), (0.0, 1000.0), (0.0, 450.0, 520.0, 1000.0)
    )
    with pytest.raises(ValueError, match=r"rank 1.*70 m wide in y"):
        validate(uneven, halo=100.0)


def test_validate_more_ranks_than_floes():
    d = Decomposition.uniform(BOUNDS, (4, 2))
    validate(d, halo=100.0, n_floes=8)
    with pytest.raises(DecompositionError, match="8 ranks but only 5 floes"):
        validate(d, halo=100.0, n_floes=5)
    with pytest.raises(ValueError) as excinfo:  # an argument error, not a configuration one
        validate(d, halo=float("nan"))
    assert not isinstance(excinfo.value, DecompositionError)


# ---- rebalance -----------------------------------------------------------------------
def test_imbalance():
    assert Decomposition.imbalance([10, 10, 10]) == 0.0
    assert Decomposition.imbalance([30, 10, 20]) == pytest.approx(0.5)
    assert Decomposition.imbalance([0, 0]) == 0.0


def test_rebalance_below_threshold_keeps():
    x, y = uniform_points(8000, seed=5)
    d = Decomposition.uniform(BOUNDS, (2, 2))
    new, rec = rebalance(d, x, y, threshold=0.2)
    assert new is d
    assert rec["rebalanced"] is False
    assert rec["imbalance_after"] == rec["imbalance_before"] <= 0.2
    assert rec["x_cuts"] == list(d.x_cuts) and rec["y_cuts"] == list(d.y_cuts)
    assert "kept" in format_rebalance(rec)


def test_rebalance_keeps_cuts_that_balance_better():
    """A diagonal field: per-axis quantile cuts are worse than the ones in force."""
    x = y = np.arange(6) * 1000.0 + 500.0
    d = Decomposition(BOUNDS, (2, 2), (0.0, 2000.0, L), (0.0, 4000.0, L))
    assert list(d.counts(x, y)) == [2, 2, 0, 2]
    cand = Decomposition.balanced(BOUNDS, (2, 2), x, y)
    assert list(cand.counts(x, y)) == [3, 0, 0, 3]
    new, rec = rebalance(d, x, y, threshold=0.1)
    assert new is d and rec["rebalanced"] is False
    assert rec["imbalance_before"] == rec["imbalance_after"] == pytest.approx(1 / 3)


def test_rebalance_above_threshold():
    rng = np.random.default_rng(8)
    x, y = rng.uniform(0, L / 2, 4000), rng.uniform(0, L, 4000)
    d = Decomposition.uniform(BOUNDS, (2, 2))
    new, rec = rebalance(d, x, y, threshold=0.1)
    assert rec["rebalanced"] is True
    assert rec["imbalance_before"] == pytest.approx(1.0, abs=0.1)  # two of four ranks idle
    assert rec["imbalance_after"] < rec["imbalance_before"]
    assert rec["imbalance_after"] <= 0.1
    assert new != d and rec["x_cuts"] == list(new.x_cuts)
    assert new.imbalance(new.counts(x, y)) == rec["imbalance_after"]
    line = format_rebalance(rec)
    assert "\n" not in line
    assert f"{rec['imbalance_before']:.3f}" in line
    assert f"{rec['imbalance_after']:.3f}" in line
    assert "rebalanced" in line


# ---- MPI -----------------------------------------------------------------------------
@pytest.mark.mpi
def test_allgather_centroids_same_cuts_everywhere(comm):
    rank, size = comm.Get_rank(), comm.Get_size()
    x, y = uniform_points(100 + 37 * rank, seed=100 + rank)
    gx, gy, gw = allgather_centroids(comm, x, y)
    assert gx.size == sum(100 + 37 * r for r in range(size))
    assert (gw == 1.0).all()
    np.testing.assert_array_equal(gx, np.concatenate(comm.allgather(x)))
    np.testing.assert_array_equal(gy, np.concatenate(comm.allgather(y)))
    d = Decomposition.balanced(BOUNDS, choose_dims(4), gx, gy)
    ref = comm.bcast(d, root=0)
    assert d == ref
    assert d.counts(gx, gy).sum() == gx.size


@pytest.mark.mpi
def test_decompose_small_shear_field(comm):
    """Issue 14 (b): the 20-floe shear field on this many ranks either decomposes (every
    floe owned once) or stops on every rank alike with the explanation."""
    from pdem import config
    from pdem.cases import initial_floes
    from pdem.parallel.setup import decompose, halo_width

    cfg = config.apply_overrides(config.preset("shear"), ["domain.n_floes=20"])
    floes = initial_floes(cfg)
    size = comm.Get_size()
    lx, ly = cfg.domain.size
    halo = halo_width(floes, cfg)
    # independently of pdem's chooser: some px * py = size with every cut axis >= px halos
    fits = any(
        (px == 1 or px * halo <= lx) and (size // px == 1 or size // px * halo <= ly)
        for px in range(1, size + 1)
        if size % px == 0
    )
    if fits:
        owned, exchange = decompose(floes, cfg, comm)
        try:
            gids = np.concatenate(comm.allgather(owned.gid))
            assert np.array_equal(np.sort(gids), np.sort(floes.gid))  # every floe once
        finally:
            exchange.close()
        return
    with pytest.raises(DecompositionError) as excinfo:
        decompose(floes, cfg, comm)
    msg = str(excinfo.value)
    assert comm.allgather(msg) == [msg] * size  # the same error on every rank
    assert "\n" not in msg
    assert f"over {size} ranks with parallel.dims = (0, 0)" in msg
    assert f"the halo is {halo / 1e3:.4g} km (2 x {floes.radius.max() / 1e3:.4g} km" in msg
    assert "parallel.halo_skin = 0.5 km" in msg and "domain.n_floes = 20" in msg
    best = max_ranks((0.0, 0.0, lx, ly), floes.x, floes.y, halo, below=size)
    most = "only 1 rank" if best == 1 else f"at most {best} ranks"
    assert f"{most} can work for this field" in msg
    d = choose_decomposition((0.0, 0.0, lx, ly), best, floes.x, floes.y, halo)
    assert d.counts(floes.x, floes.y).sum() == floes.n
