"""Split a floe field over the ranks of a communicator, as the configuration says."""

from __future__ import annotations

import numpy as np

from pdem.config import Config
from pdem.floes import FloeSet
from pdem.parallel.decomposition import choose_decomposition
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
                f"that MPI, or rebuild mpi4py against the launcher's MPI: `make setup` in a pdem "
                f"checkout (one MPI per venv), `pip install --force-reinstall "
                f"--no-binary=mpi4py mpi4py` elsewhere, or conda-forge's mpi4py with its "
                f"openmpi and mpirun (environment.yml)")


def halo_width(floes: FloeSet, cfg: Config) -> float:
    """Ghost halo (m): twice the largest bounding radius plus parallel.halo_skin."""
    return 2.0 * float(floes.radius.max()) + cfg.parallel.halo_skin


def decompose(floes: FloeSet, cfg: Config, comm) -> tuple[FloeSet, FloeExchange]:
    """This rank's owned floes and the exchange that keeps its ghosts and migrations.

    Every rank passes the same global field (built from the same seed). The basin
    [0, Lx] x [0, Ly] is cut into parallel.dims subdomains at cuts that balance the
    floe counts; free entries (0) take MPI_Dims_create's grid, or where its cuts
    would be narrower than the halo the most square other grid that fits
    (pdem.parallel.decomposition.choose_decomposition). A DecompositionError (dims
    that do not match the rank count, more ranks than floes, a halo wider than
    every grid's subdomains: one line saying what to change) is raised on every
    rank alike, before any step. Along a periodic axis (domain.periodic) the grid
    wraps; the floes must lie in the basin, wrapped (pdem.periodic.wrap_floes).
    """
    lx, ly = cfg.domain.size
    bounds = (0.0, 0.0, float(lx), float(ly))
    halo = halo_width(floes, cfg)
    skin = cfg.parallel.halo_skin
    note = (f"2 x {float(floes.radius.max()) / 1e3:.4g} km, the largest floe bounding "
            f"radius, + parallel.halo_skin = {skin / 1e3:.4g} km")
    if cfg.domain.layout == "voronoi":
        remedy = (f"more, smaller floes (domain.n_floes = {cfg.domain.n_floes} now) or a "
                  f"smaller parallel.halo_skin")
    else:
        remedy = "a smaller parallel.halo_skin"
    periodic = ("x" in cfg.domain.periodic, "y" in cfg.domain.periodic)
    dec = choose_decomposition(bounds, comm.Get_size(), floes.x, floes.y, halo,
                               dims=cfg.parallel.dims, halo_note=note, remedy=remedy,
                               periodic=periodic)
    exchange = FloeExchange(comm, dec, halo, n_total=floes.n)
    owned = exchange.scatter_initial(floes)
    if owned.n and not np.all(np.diff(owned.gid) > 0):
        raise RuntimeError("decompose: owned floes are not sorted by global id")
    return owned, exchange
