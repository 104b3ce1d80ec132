"""Exact, split-independent sums (pdem.kernels.exactsum): the oracle is exact
rational arithmetic (fractions.Fraction), rounded once to float64."""

import itertools
from fractions import Fraction

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pdem.diagnostics import sum_over_ranks
from pdem.kernels.exactsum import MAX_PARTIALS, column_sums, grow, new_partials

finite = st.floats(allow_nan=False, allow_infinity=False, min_value=-1e300, max_value=1e300)


def exact(values) -> float:
    """The float64 nearest to the exact sum of the values."""
    return float(sum((Fraction(v) for v in values), Fraction(0)))


def split_sum(values, cuts) -> float:
    """Sum the values as separate 'ranks' cut at the given indices, each keeping an
    expansion, then round all partials once (what the diagnostics do over ranks)."""
    bounds = [0, *sorted(cuts), len(values)]
    rows = []
    for lo, hi in itertools.pairwise(bounds):
        p, cnt = new_partials(1)
        for v in values[lo:hi]:
            grow(p, cnt, 0, v)
        rows.append(p[0, : cnt[0]].copy())
    p = np.zeros((1, MAX_PARTIALS * len(rows)))
    flat = np.concatenate(rows)
    p[0, : len(flat)] = flat
    return sum_over_ranks(p, np.array([len(flat)]))[0]


@settings(max_examples=300, deadline=None)
@given(st.lists(finite, max_size=60), st.lists(st.integers(0, 60), max_size=4),
       st.randoms(use_true_random=False))
def test_any_split_and_order_gives_the_correctly_rounded_sum(values, cuts, rnd):
    cuts = [min(c, len(values)) for c in cuts]
    want = exact(values)
    assert split_sum(values, cuts) == want
    shuffled = list(values)
    rnd.shuffle(shuffled)
    assert split_sum(shuffled, cuts[::-1]) == want


def test_cancellation_that_a_plain_sum_gets_wrong():
    values = [1e16, 1.0, -1e16, 1e-3, 3.0, -3.0] * 5
    assert sum(values) != exact(values)  # the naive order loses the 1.0s
    assert split_sum(values, [7, 19]) == exact(values) == 5.005


def test_masked_column_sums_skip_rows_whose_floe_a_is_a_ghost():
    rows = np.array([[1.0, 10.0], [2.0, 20.0], [4.0, 40.0]])
    ia = np.array([0, 1, 2])
    owned = np.array([1, 0, 1], dtype=np.int8)
    p, cnt = new_partials(2)
    column_sums(rows, 3, np.array([0, 1]), ia, owned, p, cnt, 0)
    assert sum_over_ranks(p, cnt) == [5.0, 50.0]


def test_a_non_finite_term_shows_in_the_sum():
    p, cnt = new_partials(1)
    for v in (1.0, float("nan"), 2.0):
        grow(p, cnt, 0, v)
    assert np.isnan(sum_over_ranks(p, cnt)[0])
