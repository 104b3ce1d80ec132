"""Any configuration file: build its case, run it to time.t_end, write its output.

What ``pdem run FILE.toml`` does for a file without a ``preset`` key (a file with one
runs that preset's experiment, figures and all): the floes, walls, land and forcing
that the configuration describes over the defaults (pdem.experiments.run), progress
lines every time.output_interval, and a summary of the last record. Relative forcing
and land paths are found as for the presets (pdem.datafiles).

    mpirun -n 2 pdem run my_case.toml [--set KEY=VALUE ...] [-o output/my_case.h5]
"""

from __future__ import annotations

from mpi4py import MPI

from pdem import cli, log

_log = log.get(__name__)


def progress_fields(rec: dict) -> str:
    """What a progress line shows: contacts, ridges, and bonds when there are any."""
    words = (f"contacts {rec['n_contacts']:5d} + {rec['n_wall_contacts']:3d} wall"
             f"  ridges {rec['n_ridges']:4d}")
    if rec.get("n_bonds", 0) or rec.get("n_broken_bonds", 0):
        words += f"  broken bonds {rec['n_broken_bonds']:5d}"
    return words


def summary(name: str, rec: list[dict], wall: float, n_floes: int, n_ranks: int) -> str:
    """The printed summary: the last record's counts and energy, steps and speed."""
    last = rec[-1]
    steps = last["step"]
    return "\n".join([
        f"{name}: at t = {last['time']:g} s: {last['n_contacts']} contacts "
        f"({last['n_wall_contacts']} with walls), {last['n_ridges']} ridges, "
        f"{last['n_broken_bonds']} broken bonds, kinetic energy "
        f"{last['kinetic_energy']:.4e} J",
        f"  {steps} steps in {wall:.0f} s on {n_ranks} rank(s), "
        f"{steps * n_floes / max(wall, 1e-9):.3g} floe-steps/s"])


def main(argv: list[str] | None = None, *, name: str | None = None) -> int:
    """Run the configuration of ``--config FILE`` (what ``pdem run FILE.toml`` passes);
    name: the program and default output name (``pdem run``: the file's stem)."""
    args, cfg = cli.parse(__doc__.splitlines()[0], preset=None, argv=argv, name=name,
                          data=True)
    comm = MPI.COMM_WORLD
    rank0 = comm.Get_rank() == 0
    label = args.name
    if rank0 and not args.quiet:
        _log.info(f"{label}: {cfg.domain.layout} field on {comm.Get_size()} rank(s), t_end "
                  f"{cfg.time.t_end:g} s -> {args.output}")
    rec, wall, status = cli.run_case(cfg, output=args.output, args=args, driver=label,
                                     comm=comm, label=label, fields=progress_fields,
                                     quiet=args.quiet or not rank0)
    if status:
        return status
    if not rank0:
        return 0
    from pdem.output import open_output

    n_floes = open_output(args.output).sizes["floe"]
    _log.info(summary(label, rec, wall, n_floes, comm.Get_size()))
    cli.announce_output(args.output)
    return 0
