"""Split a floe field over the ranks of a communicator, as the configuration says."""

from __future__ import annotations

import numpy as np

from pdem.config import Config
from pdem.floes import FloeSet
from pdem.parallel.decomposition import Decomposition, choose_dims
from pdem.parallel.exchange import FloeExchange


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
