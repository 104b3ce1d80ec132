"""The packed floe field every benchmark times (imported by the benchmark scripts)."""

import numpy as np

from pdem.floes import FloeSet
from pdem.geometry import FloeField, voronoi_field

MEAN_AREA = 10e6  # m^2, the paper's Table 2 mean floe size
NUDGE = 0.01  # the nudge's standard deviation, in mean floe widths sqrt(MEAN_AREA)
TURN = 0.01  # the turn's standard deviation (rad)
#: A floe is nudged in full while it and all its Voronoi neighbours are at least this
#: wide (2 area / perimeter, in mean floe widths sqrt(MEAN_AREA)); narrower ones less.
FULL_WIDTH = 0.25


def nudge_scale(field: FloeField, floes: FloeSet) -> np.ndarray:
    """Per floe, the factor (0, 1] on its nudge and turn: min(1, w / (FULL_WIDTH
    sqrt(MEAN_AREA))) with w the smallest width 2 A / P (m) of the floe and its
    Voronoi neighbours (the field's shared edges).

    A nudge of fixed size pushes a sliver cell (width w much less than a mean floe
    width) deep into its neighbours, or a neighbour deep into it; scaled so, no floe
    moves by more than a small fraction of its own or a neighbour's width."""
    nxt = np.arange(1, len(floes.body_verts) + 1)
    nxt[floes.offsets[1:] - 1] = floes.offsets[:-1]  # each ring's last vertex to its first
    edge = np.hypot(*(floes.body_verts[nxt] - floes.body_verts).T)
    perimeter = np.add.reduceat(edge, floes.offsets[:-1])
    width = 2.0 * floes.area / perimeter
    narrow = width.copy()
    np.minimum.at(narrow, field.edge_i, width[field.edge_j])
    np.minimum.at(narrow, field.edge_j, width[field.edge_i])
    full = FULL_WIDTH * np.sqrt(MEAN_AREA)
    return np.minimum(1.0, narrow / full)


def packed_floes(n: int, seed: int = 1, speed: float = 0.05) -> FloeSet:
    """A Voronoi field of n floes (10 km^2 mean), each nudged (1 % of a mean floe width)
    and turned (0.01 rad) so neighbours overlap as in a compressed pack, moving at
    random velocities of standard deviation `speed` (m/s). Floes narrower than
    FULL_WIDTH mean floe widths and their neighbours are nudged and turned less
    (`nudge_scale`), so no nudge makes a sliver overlap a neighbour deeply, whatever n."""
    side = np.sqrt(n * MEAN_AREA)
    field = voronoi_field(domain=(side, side), n_floes=n, seed=seed)
    floes = FloeSet.from_field(field)
    scale = nudge_scale(field, floes)
    del field
    return nudge(floes, scale, seed, speed)


def nudge(floes: FloeSet, scale: np.ndarray | float, seed: int = 1,
          speed: float = 0.05, n_total: int | None = None) -> FloeSet:
    """Nudge (x, y += scale N(0, NUDGE sqrt(MEAN_AREA)) m) and turn (theta += scale
    N(0, TURN)) the floes in place, and give them velocities N(0, speed) m/s.
    ``n_total``: the floes are a part of a field of n_total floes, gid their index in
    it; each gets the draws of its gid, as in the whole field (the same bits)."""
    rng = np.random.default_rng(seed)
    size = np.sqrt(MEAN_AREA)
    n = floes.n if n_total is None else int(n_total)
    pick = slice(None) if n_total is None else floes.gid
    floes.x += scale * rng.normal(0.0, NUDGE * size, n)[pick]
    floes.y += scale * rng.normal(0.0, NUDGE * size, n)[pick]
    floes.theta += scale * rng.normal(0.0, TURN, n)[pick]
    if speed:
        floes.u += rng.normal(0.0, speed, n)[pick]
        floes.v += rng.normal(0.0, speed, n)[pick]
    return floes


def packed_part(n: int, rank: int, n_ranks: int, seed: int = 1,
                speed: float = 0.05) -> FloeSet:
    """Rank ``rank``'s part of ``packed_floes(n, seed, speed)`` of ``n_ranks`` parts: the
    floes whose centroids lie in its x slab (pdem.parallel.field_parts.voronoi_part),
    built from their slab and its ring only, nudged and turned bit for bit as in the
    whole field (nudge_scale reads their Voronoi neighbours, all in the ring; the
    draws are those of their gids). Every floe is in one rank's part; gid = its index
    in the whole field (pdem.parallel.setup.decompose_parts hands them to owners)."""
    from pdem.parallel.field_parts import voronoi_part

    side = np.sqrt(n * MEAN_AREA)
    floes, field, mine = voronoi_part(rank, n_ranks, (side, side), n, seed=seed)
    scale = nudge_scale(field, floes)[mine]
    del field
    floes = floes.take(mine)
    return nudge(floes, scale, seed, speed, n_total=n)
