"""Split a floe field over the ranks of a communicator, as the configuration says."""

from __future__ import annotations

import numpy as np

from pdem.config import Config
from pdem.floes import FloeSet
from pdem.parallel.decomposition import choose_decomposition
from pdem.parallel.exchange import FloeExchange, sort_by_gid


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


def _choose(cfg: Config, comm, x, y, r_max: float):
    """The decomposition of the global centroids (x, y) for cfg on comm, and the halo."""
    lx, ly = cfg.domain.size
    bounds = (0.0, 0.0, float(lx), float(ly))
    halo = 2.0 * r_max + cfg.parallel.halo_skin
    skin = cfg.parallel.halo_skin
    note = (f"2 x {r_max / 1e3:.4g} km, the largest floe bounding "
            f"radius, + parallel.halo_skin = {skin / 1e3:.4g} km")
    if cfg.domain.layout == "voronoi":
        remedy = (f"more, smaller floes (domain.n_floes = {cfg.domain.n_floes} now) or a "
                  f"smaller parallel.halo_skin")
    else:
        remedy = "a smaller parallel.halo_skin"
    periodic = ("x" in cfg.domain.periodic, "y" in cfg.domain.periodic)
    dec = choose_decomposition(bounds, comm.Get_size(), x, y, halo,
                               dims=cfg.parallel.dims, halo_note=note, remedy=remedy,
                               periodic=periodic)
    return dec, halo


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
    dec, halo = _choose(cfg, comm, floes.x, floes.y, float(floes.radius.max()))
    exchange = FloeExchange(comm, dec, halo, n_total=floes.n)
    owned = exchange.scatter_initial(floes)
    if owned.n and not np.all(np.diff(owned.gid) > 0):
        raise RuntimeError("decompose: owned floes are not sorted by global id")
    return owned, exchange


def decompose_parts(part: FloeSet, cfg: Config, comm,
                    n_total: int) -> tuple[FloeSet, FloeExchange]:
    """What :func:`decompose` gives for the whole field, from each rank's part of it.

    ``part``: the floes this rank built and keeps (e.g. pdem.parallel.field_parts.
    voronoi_part), every floe of the ``n_total`` of the field on exactly one rank,
    gid its index in the field. The largest bounding radius (one allreduce) and the
    centroids of all ranks (one Allgatherv, 24 bytes a floe) give the decomposition
    :func:`decompose` chooses for the whole field, bit for bit (its cuts depend on
    the centroids, not on their order); the floes then go to their owners in one
    alltoall (FloeExchange.migrate). Raises RuntimeError on every rank when the
    parts do not hold ``n_total`` floes once each.
    """
    from mpi4py import MPI

    from pdem.parallel.decomposition import allgather_centroids

    counts = np.zeros(int(n_total), dtype=np.int32)
    if part.n and (part.gid.min() < 0 or part.gid.max() >= n_total):
        raise RuntimeError(f"decompose_parts: a gid outside 0..{n_total - 1}")
    counts[part.gid] += 1
    comm.Allreduce(MPI.IN_PLACE, counts, op=MPI.SUM)
    if not (counts == 1).all():
        bad = int(np.flatnonzero(counts != 1)[0])
        raise RuntimeError(f"decompose_parts: floe {bad} is on {int(counts[bad])} ranks' "
                           f"parts, not one")
    del counts
    if part.n and not np.all(np.diff(part.gid) > 0):
        part = sort_by_gid(part)
    r_max = comm.allreduce(float(part.radius.max()) if part.n else 0.0, op=MPI.MAX)
    gx, gy, _ = allgather_centroids(comm, part.x, part.y)
    dec, halo = _choose(cfg, comm, gx, gy, r_max)
    del gx, gy
    exchange = FloeExchange(comm, dec, halo, n_total=int(n_total))
    owned = exchange.migrate(part, anywhere=True)
    exchange.reset_traffic()
    return owned, exchange
