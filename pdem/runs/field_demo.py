"""The main job until the shear experiment lands: build a Voronoi floe field and look at it.

Builds the basin's floe field from a configuration (default: the ``shear``
preset, 1,000 Voronoi floes in a 100 km basin), finds its candidate contact
pairs (broad phase), the pairs in contact (GJK and clipping) and the frozen
faces that will become bonds (shared Voronoi edges), prints a summary and
draws the field and its floe-size distribution.

Every rank builds the field from the same seed and the ranks check that their
copies agree to the last bit. Run as

    mpirun -n 2 python -m mpi4py drivers/field_demo.py [--config FILE] [--set key=value ...]
"""

import argparse
import hashlib
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from pdem import config, log
from pdem.contact import CellList
from pdem.floes import FloeSet
from pdem.geometry import plot_field, voronoi_field
from pdem.kernels.contact import NCOL, pair_geometry

_log = log.get(__name__)


def parse(argv: list[str] | None, prog: str | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, help="TOML configuration (default: shear preset)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override one parameter, e.g. --set domain.n_floes=500 (repeatable)")
    ap.add_argument("--output", type=Path, default=Path("output/field_demo.png"),
                    help="figure to write (default: %(default)s)")
    ap.add_argument("--log-level", choices=log.LEVELS, type=str.upper, metavar="LEVEL",
                    help="the messages printed (default INFO; pdem.log)")
    args = ap.parse_args(argv)
    log.configure(args.log_level)
    return args


def field_digest(floes: FloeSet) -> str:
    h = hashlib.sha256()
    for a in (floes.x, floes.y, floes.body_verts, floes.offsets, floes.mass, floes.inertia):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def main(argv: list[str] | None = None, *, name: str | None = None) -> int:
    """Build the field on every rank, check the copies agree, say the summary, draw
    it; name: the program name."""
    comm = MPI.COMM_WORLD
    rank = comm.Get_rank()
    args = parse(argv, name)
    cfg = config.load(args.config) if args.config else config.preset("shear")
    cfg = config.apply_overrides(cfg, args.set)
    d = cfg.domain

    t0 = time.perf_counter()
    field = voronoi_field(domain=d.size, n_floes=d.n_floes, thickness=cfg.ice.thickness,
                          seed=d.seed, shrink=d.shrink)
    floes = FloeSet.from_field(field, density=cfg.ice.rho_i)
    t_build = time.perf_counter() - t0

    digests = comm.allgather(field_digest(floes))
    if len(set(digests)) != 1:
        raise RuntimeError(f"ranks built different floe fields: {digests}")

    t0 = time.perf_counter()
    pi, pj = CellList().pairs(floes.x, floes.y, floes.radius)
    out = np.zeros((len(pi), NCOL))
    count = np.zeros(len(pi), dtype=np.int64)
    ncontact = pair_geometry(floes.offsets, floes.world_vertices(), floes.x, floes.y, floes.u,
                             floes.v, floes.omega, floes.h, pi, pj, len(pi), True, out, count)
    t_detect = time.perf_counter() - t0

    if rank == 0:
        area = floes.area
        edge_len = field.edge_lengths()
        lx, ly = d.size
        _log.info(f"pdem field demo ({comm.Get_size()} rank(s), identical fields on all: yes)")
        _log.info(f"  basin            {lx / 1e3:g} km x {ly / 1e3:g} km, seed {d.seed}, "
                  f"shrink {d.shrink:g}")
        _log.info(f"  floes            {floes.n}, thickness {cfg.ice.thickness:g} m, "
                  f"concentration {field.concentration():.4f}")
        _log.info(f"  floe area        mean {area.mean() / 1e6:.2f} km^2, "
                  f"min {area.min() / 1e6:.3f}, max {area.max() / 1e6:.2f} km^2")
        _log.info(f"  vertices/floe    mean {np.diff(floes.offsets).mean():.2f}, "
                  f"max {np.diff(floes.offsets).max()}")
        _log.info(f"  total mass       {floes.mass.sum():.4e} kg")
        _log.info(f"  candidate pairs  {len(pi)} (bounding circles), "
                  f"in contact {ncontact} (positive overlap, largest {out[:, 0].max():.3g} m^2)")
        _log.info(f"  frozen faces     {field.n_edges} shared edges, "
                  f"total length {edge_len.sum() / 1e3:.1f} km")
        _log.info(f"  time             field {1e3 * t_build:.1f} ms, "
                  f"contact detection {1e3 * t_detect:.1f} ms (incl. compile)")
        write_figure(field, area, args.output)
        _log.info(f"wrote {args.output}")
    return 0


def write_figure(field, area: np.ndarray, path: Path) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 5), layout="constrained")
    ax0, ax1 = fig.subplots(1, 2, width_ratios=(1.1, 1))
    plot_field(field, ax=ax0, show_edges=True, edge_color="k", linewidth=0.2)
    ax0.set_title(f"{field.n} Voronoi floes; black: frozen faces")
    ax0.set_xlabel("x (m)")
    ax0.set_ylabel("y (m)")
    ax0.set_aspect("equal")
    ax1.hist(area / 1e6, bins=40, color="0.4")
    ax1.set_xlabel("floe area (km²)")
    ax1.set_ylabel("floes")
    ax1.set_title("floe-size distribution")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)

