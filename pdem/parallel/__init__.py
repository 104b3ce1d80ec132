"""MPI plumbing: decomposition, halo exchange, migration; kernels never see MPI.

Everything that knows about ranks lives in this package. The kernels below it
take plain arrays; the time loop above it asks this package which floes a rank
owns, which it holds as ghosts, and when to re-cut the basin.
"""

from pdem.parallel.decomposition import (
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

__all__ = [
    "Decomposition",
    "DecompositionError",
    "allgather_centroids",
    "choose_decomposition",
    "choose_dims",
    "factorizations",
    "format_rebalance",
    "max_ranks",
    "rebalance",
    "validate",
]
