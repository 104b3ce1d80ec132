"""Each rank builds only its part of a Voronoi floe field, bit for bit the whole field's.

A rank of P draws all n seed points of ``pdem.geometry.voronoi_field`` (16 bytes a
floe, cheap) but tessellates only those of its slab of the basin (P equal slabs
along x) widened by ``RING`` mean floe widths (``voronoi_field(region=...)``, which
adds the margin its cells depend on). It keeps the floes whose centroids lie in
its slab (:func:`voronoi_part`); every floe of the field is kept by exactly one
rank, with the bits of ``FloeSet.from_field(voronoi_field(...))`` and its index in
the whole field as gid. :func:`pdem.parallel.setup.decompose_parts` then cuts the
basin from all centroids, as ``decompose`` cuts the whole field, and sends each
floe to its owner. A rank holds about n / P floes and their ring instead of n.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from pdem.floes import FloeSet
from pdem.geometry import FloeField, voronoi_field
from pdem.parallel.decomposition import Decomposition

__all__ = ["RING", "slab", "voronoi_part"]

#: Floes built around a rank's slab, in mean floe widths: the cells whose centroids
#: lie in the slab and their Voronoi neighbours have their seeds within it (a cell's
#: seed is within its own size of its centroid, a neighbour's within two cell sizes).
RING = 6.0


def slab(rank: int, n_ranks: int, bounds: tuple[float, float, float, float]) -> Decomposition:
    """The P x 1 grid of equal x slabs over ``bounds`` (m) that :func:`voronoi_part` builds
    by (``rank`` only checked)."""
    if not 0 <= int(rank) < int(n_ranks):
        raise ValueError(f"rank {rank} outside 0..{int(n_ranks) - 1}")
    return Decomposition.uniform(bounds, (int(n_ranks), 1))


def voronoi_part(
    rank: int,
    n_ranks: int,
    domain: tuple[float, float],
    n_floes: int,
    seed: int = 0,
    thickness: float = 1.0,
    density: float = 920.0,
    shrink: float = 0.0,
    cell_thickness: Callable[[FloeField], np.ndarray] | None = None,
) -> tuple[FloeSet, FloeField, np.ndarray]:
    """The floes rank ``rank`` of ``n_ranks`` builds of ``voronoi_field(domain, n_floes,
    seed=seed, thickness=thickness, shrink=shrink)`` (origin 0, m; thickness m; density
    kg/m^3). ``cell_thickness``: a per-cell thickness rule instead (m; given the part's
    FloeField, whose floe_id are the cells' indices in the whole field), applied before
    the FloeSet is built, as pdem.cases.initial_floes applies ice.thickness_law.

    Returns ``(floes, field, mine)``: the floes whose seeds lie within ``RING`` mean
    floe widths of this rank's x slab (:func:`slab`), each bit for bit the floe of
    ``FloeSet.from_field`` of the whole field, gid = floe_id = its index there; their
    FloeField (the shared edges among them, for per-floe rules that read Voronoi
    neighbours, complete for the kept floes); and ``mine``, the indices of the floes
    this rank keeps: centroid in its slab (on a cut: the upper slab; outside the
    basin: the nearest), so each floe of the field is kept by one rank.
    """
    lx, ly = (float(v) for v in domain)
    n = int(n_floes)
    bounds = (0.0, 0.0, lx, ly)
    grid = slab(rank, n_ranks, bounds)
    x0, _, x1, _ = grid.box(int(rank))
    ring = RING * float(np.sqrt(lx * ly / n))
    field = voronoi_field(domain=(lx, ly), n_floes=n, seed=seed, thickness=thickness,
                          shrink=shrink, region=(x0 - ring, 0.0, x1 + ring, ly))
    if cell_thickness is not None:
        field.thickness = cell_thickness(field)
    floes = FloeSet.from_field(field, density=density)
    floes.gid[:] = field.floe_id
    mine = np.flatnonzero(grid.owner(floes.x, floes.y) == int(rank))
    return floes, field, mine
