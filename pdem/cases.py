"""Initial floe fields of the paper's experiments, built from a configuration."""

import numpy as np

from pdem.config import Config
from pdem.floes import FloeSet
from pdem.geometry import field_from_polygons, voronoi_field
from pdem.walls import Walls, box


def two_squares(cfg: Config) -> FloeSet:
    """§3.1: two squares of side domain.floe_size, side by side along x at the basin's
    centre, touching, each moving toward the other at domain.initial_speed (m/s)."""
    d = cfg.domain
    lx, ly = d.size
    a = d.floe_size
    x0, y0 = lx / 2 - a, ly / 2 - a / 2
    sq = np.array([[0.0, 0.0], [a, 0.0], [a, a], [0.0, a]])
    field = field_from_polygons([sq + np.array([x0, y0]), sq + np.array([x0 + a, y0])],
                                thickness=cfg.ice.thickness,
                                source="two_squares")
    floes = FloeSet.from_field(field, density=cfg.ice.rho_i)
    floes.u[:] = [d.initial_speed, -d.initial_speed]
    return floes


def initial_floes(cfg: Config) -> FloeSet:
    """The floe field named by domain.layout."""
    d = cfg.domain
    if d.layout == "two_squares":
        return two_squares(cfg)
    field = voronoi_field(domain=d.size, n_floes=d.n_floes, thickness=cfg.ice.thickness,
                          seed=d.seed, shrink=d.shrink)
    return FloeSet.from_field(field, density=cfg.ice.rho_i)


def basin_walls(cfg: Config) -> Walls:
    """The walls named by domain.walls around the basin [0, Lx] x [0, Ly]."""
    lx, ly = cfg.domain.size
    return box((0.0, 0.0, lx, ly), sides=cfg.domain.walls)
