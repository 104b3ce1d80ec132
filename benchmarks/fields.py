"""The packed floe field every benchmark times (imported by the benchmark scripts)."""

import numpy as np

from pdem.floes import FloeSet
from pdem.geometry import voronoi_field

MEAN_AREA = 10e6  # m^2, the paper's Table 2 mean floe size


def packed_floes(n: int, seed: int = 1, speed: float = 0.05) -> FloeSet:
    """A Voronoi field of n floes (10 km^2 mean), each nudged (1 % of a floe width) and
    turned (0.01 rad) so neighbours overlap as in a compressed pack, moving at random
    velocities of standard deviation `speed` (m/s)."""
    side = np.sqrt(n * MEAN_AREA)
    floes = FloeSet.from_field(voronoi_field(domain=(side, side), n_floes=n, seed=seed))
    rng = np.random.default_rng(seed)
    size = np.sqrt(MEAN_AREA)
    floes.x += rng.normal(0.0, 0.01 * size, floes.n)
    floes.y += rng.normal(0.0, 0.01 * size, floes.n)
    floes.theta += rng.normal(0.0, 0.01, floes.n)
    if speed:
        floes.u += rng.normal(0.0, speed, floes.n)
        floes.v += rng.normal(0.0, speed, floes.n)
    return floes
