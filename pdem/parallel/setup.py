"""Split a floe field over the ranks of a communicator, as the configuration says."""

from __future__ import annotations

import numpy as np

from pdem.config import Config
from pdem.floes import FloeSet
from pdem.parallel.decomposition import Decomposition, choose_dims
from pdem.parallel.exchange import FloeExchange


def check_launch(comm) -> None:
    """Refuse a launch where mpirun started P > 1 processes but each sees one rank.

    That is what happens when mpi4py is linked against another MPI than the mpirun
    that started it (e.g. a PyPI MPI wheel beside Debian's OpenMPI): every rank would
    silently run the whole basin alone and they would overwrite each other's files.
    The launch is judged by MPI_COMM_WORLD, so `comm` may be a sub-communicator of
    one rank (an ensemble member).
    """
    import os

    from mpi4py import MPI

    world = MPI.COMM_WORLD.Get_size()
    for var in ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE", "SLURM_NTASKS"):
        launched = os.environ.get(var)
        if launched and launched.isdigit() and int(launched) > 1 and world == 1:
            raise RuntimeError(
                f"the launcher started {launched} processes ({var}) but MPI reports one "
                f"rank: mpi4py is linked against another MPI than the launcher "
                f"({MPI.Get_library_version().splitlines()[0].strip()}). Use the mpirun of "
                f"that MPI, or rebuild the venv with `make setup` (one MPI per venv)")


def halo_width(floes: FloeSet, cfg: Config) -> float:
    """Ghost halo (m): twice the largest bounding radius plus parallel.halo_skin."""
    return 2.0 * float(floes.radius.max()) + cfg.parallel.halo_skin


def decompose(floes: FloeSet, cfg: Config, comm) -> tuple[FloeSet, FloeExchange]:
    """This rank's owned floes and the exchange that keeps its ghosts and migrations.

    Every rank passes the same global field (built from the same seed). The basin
    [0, Lx] x [0, Ly] is cut into parallel.dims subdomains (0 = MPI chooses) at cuts
    that balance the floe counts. Errors (more ranks than floes, a halo wider than a
    subdomain) are raised on every rank alike, before any step.
    """
    lx, ly = cfg.domain.size
    bounds = (0.0, 0.0, float(lx), float(ly))
    dims = choose_dims(comm.Get_size(), cfg.parallel.dims)
    dec = Decomposition.balanced(bounds, dims, floes.x, floes.y,
                                 min_width=halo_width(floes, cfg))
    exchange = FloeExchange(comm, dec, halo_width(floes, cfg), n_total=floes.n)
    owned = exchange.scatter_initial(floes)
    if owned.n and not np.all(np.diff(owned.gid) > 0):
        raise RuntimeError("decompose: owned floes are not sorted by global id")
    return owned, exchange
