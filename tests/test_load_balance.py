"""The rebalancer on a strongly non-uniform field (floes jammed against a coast, open
water elsewhere), 4 subdomains, as benchmarks/load_balance.py reports it."""

import numpy as np
import pytest

from pdem.floes import FloeSet
from pdem.geometry import voronoi_field
from pdem.parallel import Decomposition, rebalance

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


def max_over_mean(d, f):
    loads = d.loads(f.x, f.y)
    return float(loads.max() / loads.mean())


@pytest.mark.parametrize("kind,dims", [("strip", (4, 1)), ("strip", (2, 2)),
                                       ("corner", (4, 1))])
def test_one_rebalance_brings_a_jammed_field_under_1_2(kind, dims):
    f = jammed(kind)
    halo = 2.0 * float(f.radius.max()) + 100.0
    d = Decomposition.uniform((0.0, 0.0, SIDE, SIDE), dims)
    assert max_over_mean(d, f) > 1.5
    new, record = rebalance(d, f.x, f.y, 0.1, min_width=halo)
    assert record["rebalanced"]
    assert max_over_mean(new, f) < 1.2
    assert np.all(np.diff(new.x_cuts) >= halo) and np.all(np.diff(new.y_cuts) >= halo)


def test_per_axis_cuts_of_a_triangular_jam_leave_the_analytic_imbalance():
    """On a 2 x 2 grid the x and y median cuts of a uniform triangle x + y < a sit at
    q a, q = 1 - 2^-1/2, leaving the south-west block 2 q^2 = 0.172 of the floes, the
    north-east one (1 - 2 q)^2 = 0.172 and the other two 0.328 each: max / mean =
    1.314, above 1.2 (a limit of per-axis cuts, docs/parallel.md)."""
    f = jammed("corner")
    halo = 2.0 * float(f.radius.max()) + 100.0
    d = Decomposition.uniform((0.0, 0.0, SIDE, SIDE), (2, 2))
    new, _ = rebalance(d, f.x, f.y, 0.1, min_width=halo)
    a = 0.6 * SIDE
    q = 1.0 - 2.0 ** -0.5
    assert new.x_cuts[1] == pytest.approx(q * a, rel=0.05)
    assert new.y_cuts[1] == pytest.approx(q * a, rel=0.05)
    ne = (1.0 - 2.0 * q) ** 2  # the north-east triangle's share
    analytic = 4.0 * (1.0 - 2.0 * q * q - ne) / 2.0
    assert analytic == pytest.approx(1.314, abs=1e-3)
    assert max_over_mean(new, f) == pytest.approx(analytic, abs=0.04)
