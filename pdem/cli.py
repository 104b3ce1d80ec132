"""The shared command line of every driver.

A driver does::

    args, cfg = cli.parse(__doc__.splitlines()[0], preset="shear")
    ...                                   # build, run, write args.output
    cli.announce_output(args.output)

and gets the same options everywhere:

``--config FILE``      TOML configuration over the driver's preset (``config.load``)
``--set KEY=VALUE``    override one parameter after the file (repeatable)
``--t-end SECONDS``    simulated time, overrides ``time.t_end``
``-o``, ``--output PATH``  output file (default ``output/<name>.h5``)
``--quiet``            no progress bar, fewer messages
``--overwrite``        allow replacing an existing output file
``--restart PATH|latest``  continue from a checkpoint
``--log-level LEVEL``  the level of the messages printed (default INFO; pdem.log)
``--print-config``     print the configuration as TOML and exit (status 0)
``--preset NAME``      (drivers that run several presets) the experiment to run

The messages (progress lines, summaries, where the output went) go through the
``logging`` module (loggers ``pdem.cli`` and ``pdem.runs.*``); parse() sets up their
printing on stdout (pdem.log.configure), so they read as plain lines.

Every error (an unknown key, a value out of range, a missing or malformed file, a bad
``--t-end``, an existing output without ``--overwrite``) ends the program with one line
``<prog>: error: <message>`` on stderr and exit status 2 before anything runs. Under MPI
every rank parses the same command line and every rank exits the same way; only rank 0
prints.
"""

import argparse
import sys
import tomllib
from dataclasses import replace
from pathlib import Path

from mpi4py import MPI

from . import config, datafiles, log
from .config import Config, ConfigError

__all__ = ["EXIT_BAD_INPUT", "EXIT_NUMERICAL_FAULT", "announce_output", "parse",
           "progress_enabled", "progress_reporter"]

#: Exit status for bad input: the command line, config, files, output path,
#: decomposition or memory need (one line on stderr, before the first step).
EXIT_BAD_INPUT = 2
#: Exit status of a run stopped by a numerical fault (pdem.simulation.NumericalFaultError;
#: the message names the faulty checkpoint).
EXIT_NUMERICAL_FAULT = 3

_log = log.get(__name__)


def _comm(comm=None):
    return MPI.COMM_WORLD if comm is None else comm


def _rank(comm=None) -> int:
    return _comm(comm).Get_rank()


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser that prints (help, usage, errors) on rank 0 only.

    Every rank still exits with the same status, so no rank is left waiting.
    """

    def _print_message(self, message, file=None):
        if _rank() == 0:
            super()._print_message(message, file)

    def fail(self, message: str):
        """Exit with status 2 after one line ``<prog>: error: <message>`` (rank 0 only)."""
        one_line = " ".join(str(message).split())
        self.exit(2, f"{self.prog}: error: {one_line}\n")


def _default_name(preset: str) -> str:
    """The driver script's stem (``drivers/shear.py`` -> ``shear``), else the preset."""
    stem = Path(sys.argv[0]).stem if sys.argv and sys.argv[0] else ""
    if not stem or stem.startswith("-") or stem == "__main__":
        return preset
    return stem


def _file_sets_output_path(path) -> bool:
    """Whether the TOML file (already loaded without error) has ``[output] path``."""
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except (OSError, tomllib.TOMLDecodeError):
        return False
    out = data.get("output")
    return isinstance(out, dict) and "path" in out


def _sets_output_path(items) -> bool:
    return any(item.partition("=")[0].strip() == "output.path" for item in items)


def _build(args, preset: str, name: str) -> Config:
    """The configuration of the command line; raises ConfigError."""
    if args.config is not None:
        cfg = config.load(args.config, preset=preset)
    else:
        cfg = config.preset(preset)
    if args.set:
        cfg = config.apply_overrides(cfg, args.set, source="--set")
    if args.t_end is not None:
        cfg = config.apply_overrides(cfg, [f"time.t_end={args.t_end!r}"], source="--t-end")

    # --output, else output.path from the file or --set, else output/<name>.h5
    if args.output is not None:
        source = "--output"
    elif _sets_output_path(args.set):
        args.output, source = Path(cfg.output.path), "--set"
    elif args.config is not None and _file_sets_output_path(args.config):
        args.output, source = Path(cfg.output.path), str(args.config)
    else:
        args.output, source = Path("output") / f"{name}.h5", "--output"
    if args.output.is_dir():
        raise ConfigError(f"{source}: output path {str(args.output)!r} is a directory",
                          key="output.path", value=str(args.output), source=source)
    return config.validate(replace(cfg, output=replace(cfg.output, path=str(args.output))),
                           source)


def parse(description: str, preset: str | None, argv: list[str] | None = None, *,
          name: str | None = None, add_arguments=None, presets: tuple[str, ...] = (),
          data: bool = False) -> tuple[argparse.Namespace, Config]:
    """Parse a driver's command line into ``(args, cfg)``.

    ``preset`` is the driver's experiment (the base of ``--config`` files without a
    ``preset`` key; a file naming a different preset is an error). ``presets``: other
    presets the driver can run, chosen with ``--preset NAME`` (the default output is
    then ``output/<NAME>.h5``). ``name`` (default:
    the driver script's stem) names the default output ``output/<name>.h5`` and the
    program in messages. ``add_arguments(parser)`` adds the driver's own options.
    data: find the relative forcing and land paths (pdem.datafiles.resolve: the working
    directory, PDEM_DATA, the checkout, the package data); one found nowhere is an
    error naming the key and what to do. preset None: the configuration comes from
    ``--config`` alone (over the defaults, or the file's own preset key).

    ``args`` has ``config`` (Path or None), ``set`` (list of items), ``t_end`` (float or
    None), ``output`` (Path: the file to write, also stored in ``cfg.output.path``),
    ``quiet``, ``overwrite``, ``log_level``, plus ``name`` and ``preset``. Any error exits
    with status 2 (see the module docstring). Sets up the printing of the messages
    (pdem.log.configure).
    """
    name = name or _default_name(preset or "pdem")
    parser = _Parser(prog=name if name else None, description=description)
    parser.add_argument("--config", type=Path, metavar="FILE",
                        help=(f"TOML configuration over the {preset!r} preset "
                              "(or over the file's own preset key)") if preset else
                        "TOML configuration (over the file's own preset key, else the "
                        "defaults)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override one parameter after the file, e.g. "
                             "--set domain.n_floes=500 (repeatable)")
    parser.add_argument("--t-end", type=float, metavar="SECONDS", dest="t_end",
                        help="simulated time in s (> 0); overrides time.t_end")
    parser.add_argument("-o", "--output", type=Path, metavar="PATH",
                        help=f"output file (default: output.path of the file or --set, "
                             f"else output/{name}.h5)")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bar, fewer messages")
    parser.add_argument("--overwrite", action="store_true",
                        help="allow replacing an existing output file")
    parser.add_argument("--restart", metavar="PATH|latest",
                        help="continue from a checkpoint (a path, or 'latest': the newest "
                             "beside the output file), appending to the output file")
    parser.add_argument("--log-level", choices=log.LEVELS, type=str.upper, metavar="LEVEL",
                        help="the messages printed: DEBUG, INFO (default), WARNING, ERROR "
                             "(pdem.log)")
    parser.add_argument("--print-config", action="store_true",
                        help="print the configuration as TOML (after the file, --set, "
                             "--t-end and the data files found) and exit")
    if presets:
        choices = (preset, *[p for p in presets if p != preset])
        parser.add_argument("--preset", choices=choices, default=preset,
                            help=f"the experiment to run (default: {preset})")
    if add_arguments is not None:
        add_arguments(parser)
    args = parser.parse_args(argv)
    log.configure(args.log_level)
    chosen = getattr(args, "preset", None) or preset
    out_name = chosen if chosen != preset else name
    args.name, args.preset = name, chosen

    comm = _comm()
    error, cfg = None, None
    try:
        if chosen is None and args.config is None:
            raise ConfigError("a configuration file is needed (--config FILE)",
                              key="preset", value=None, source=name)
        cfg = _build(args, chosen, out_name)
        if data:
            cfg = datafiles.resolve(cfg, strict=True)
    except ConfigError as e:
        error = str(e)
    if (error is None and not args.overwrite and not args.restart and comm.Get_rank() == 0
            and not args.print_config and args.output.exists()):
        error = f"{args.output} exists; pass --overwrite to replace it"
    if comm.Get_size() > 1:
        # every rank exits if any rank failed (a file missing on one node, say)
        errors = comm.allgather(error)
        if error is None:
            error = next((f"rank {r}: {m}" for r, m in enumerate(errors) if m), None)
    if error is not None:
        parser.fail(error)
    if args.print_config:
        if comm.Get_rank() == 0:
            sys.stdout.write(config.dump(cfg))
            sys.stdout.flush()
        parser.exit(0)
    return args, cfg


def input_errors() -> tuple[type[BaseException], ...]:
    """The exceptions that mean bad input met when a run starts (status 2)."""
    from pdem.checkpoint import CheckpointError
    from pdem.forcing import ForcingError
    from pdem.fsd import SeedingError
    from pdem.geometry import GeometryError
    from pdem.installs import SerialH5pyError
    from pdem.memory import MemoryLimitError
    from pdem.parallel.decomposition import DecompositionError
    from pdem.runfiles import OutputBusyError, OutputPathError
    from pdem.simulation import CopiesOnRanksError

    return (CheckpointError, ForcingError, ConfigError, DecompositionError, MemoryLimitError,
            OutputBusyError, OutputPathError, FileExistsError, GeometryError,
            SeedingError, SerialH5pyError, CopiesOnRanksError)


def guarded(fn, *, prog: str, comm=None):
    """Call fn() and turn what a run can end with into an exit status: 0, 75 for a
    stop signal (stopped), 2 for bad input (failed), 3 for a numerical fault
    (fault). Returns (fn's value or None, status)."""
    from pdem.checkpoint import RunInterrupted
    from pdem.simulation import NumericalFaultError

    try:
        return fn(), 0
    except RunInterrupted as e:
        return None, stopped(e, comm=comm)
    except NumericalFaultError as e:
        return None, fault(e, prog=prog, comm=comm)
    except input_errors() as e:
        return None, failed(e, prog=prog, comm=comm)


def case_restart(output, cfg, restart, comm=None):
    """What ``--restart latest`` means for one case of a driver that runs several (a
    sweep's strengths, the two collisions): "done" when the case's output is complete
    to time.t_end (nothing to rerun: read its records with records_of), "latest" when
    its run left a checkpoint, False when it never started (run it afresh). Any other
    restart value is returned as it is. Decided on rank 0 (collective)."""
    if restart != "latest":
        return restart
    plan = None
    if _rank(comm) == 0:
        from pdem.checkpoint import CheckpointError, latest_checkpoint
        from pdem.runfiles import output_end_time

        out = Path(output)
        partial = out.with_name(out.name + ".partial")
        if out.exists() and not partial.exists() and \
                output_end_time(out) >= cfg.time.t_end * (1 - 1e-12):
            plan = "done"
        else:
            try:
                latest_checkpoint(out)
                plan = "latest"
            except CheckpointError:
                plan = False
    if comm is not None and comm.Get_size() > 1:
        plan = comm.bcast(plan, root=0)
    return plan


def records_of(output) -> list[dict]:
    """The diagnostics records of a finished output file (as pdem.experiments.run
    returns them)."""
    import h5py

    from pdem.output import diagnostics_records

    with h5py.File(output, "r", locking=False) as h:
        return diagnostics_records(h["diagnostics"])


def check_members(paths, args, *, prog: str, what: str, member: str = "member",
                  comm=None) -> int:
    """The checks of a driver that runs several members (strengths, seeds, cases) to
    the outputs `paths`: 0, or 2 after one error line from rank 0. Several members
    take ``--restart latest`` only; an existing output needs --overwrite or --restart."""
    paths = list(paths)
    error = None
    if args.restart and len(paths) > 1 and args.restart != "latest":
        error = (f"with {what}, --restart takes 'latest' (each {member} continues from its "
                 f"own newest checkpoint)")
    else:
        existing = [str(p) for p in paths if Path(p).exists()]
        if existing and not args.overwrite and not args.restart:
            error = f"{', '.join(existing)} exist(s); pass --overwrite to replace"
    if error is None:
        return 0
    if _rank(comm) == 0:
        sys.stderr.write(f"{prog}: error: {error}\n")
    return EXIT_BAD_INPUT


def check_seeds(args, *, prog: str, comm=None) -> int:
    """--seeds N: 0, or EXIT_BAD_INPUT after one error line from rank 0 when N < 1."""
    if args.seeds >= 1:
        return 0
    if _rank(comm) == 0:
        sys.stderr.write(f"{prog}: error: --seeds {args.seeds}: an ensemble needs at least "
                         "one member\n")
    return EXIT_BAD_INPUT


def split_members(members: list, world) -> tuple:
    """Members side by side: the ranks of `world` split into as many groups as there
    are members (at most one per rank); returns (this group's communicator, its
    members in order, the number of groups)."""
    groups = max(1, min(len(members), world.Get_size()))
    color = world.Get_rank() * groups // world.Get_size()
    return world.Split(color, world.Get_rank()), members[color::groups], groups


def gather_members(world, comm, groups: int, *parts: dict) -> tuple[dict, ...] | None:
    """After this group's members (split_members): free the group's communicator comm;
    with several groups, ignore a time-limit signal from now on (the other groups
    checkpoint and stop, exiting with 75, which ends the job; this one is done); gather
    each dict of `parts` (member -> result) to rank 0 of world and merge them. Returns
    the merged dicts on rank 0, None on the other ranks (collective)."""
    comm.Free()
    if groups > 1:
        import signal

        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, signal.SIG_IGN)
    gathered = world.gather(parts, root=0)
    if world.Get_rank() != 0:
        return None
    merged = tuple({} for _ in parts)
    for rank_parts in gathered:
        for into, part in zip(merged, rank_parts, strict=True):
            into.update(part)
    return merged


#: The repository root in a checkout (pdem.datafiles.REPO_ROOT).
REPO_ROOT = datafiles.REPO_ROOT


def repo_paths(cfg: Config, root: Path = REPO_ROOT) -> Config:
    """cfg with each relative forcing path (wind/current of kind "file", no glob) and
    land.path that does not exist from the working directory found where
    pdem.datafiles.find looks (PDEM_DATA, the checkout `root`, the package data), so
    that a preset runs from any directory; a path found nowhere is left as it is."""
    return datafiles.resolve(cfg, root)


def run_case(cfg, *, output, args, driver: str, comm, label: str, fields, quiet: bool,
             restart=None):
    """pdem.experiments.run as every driver runs it: progress lines ``[label] ...`` (see
    progress_reporter), ``--overwrite`` and ``--restart`` from args (restart overrides
    it; False: start afresh, e.g. one strength of a sweep). Returns (records, wall
    seconds, status): status 0, or the exit status (see guarded) with records None."""
    import time

    from pdem.experiments import run
    from pdem.stiffness import describe

    line = describe(cfg)  # contact.allowed_overlap: what the field stiffness rule sets
    if line and not quiet:
        _log.info(f"[{label}] {line}")
    t0 = time.perf_counter()
    if restart == "done":  # complete already (case_restart): its records, nothing rerun
        return records_of(output), 0.0, 0
    records, status = guarded(
        lambda: run(cfg, output=output, overwrite=args.overwrite,
                    restart=args.restart if restart is None else (restart or None),
                    progress=False, driver=driver, comm=comm,
                    on_record=progress_reporter(label, cfg.time.output_interval, quiet,
                                                fields)),
        prog=driver, comm=comm)
    return records, time.perf_counter() - t0, status


def run_and_report(cfg, *, args, driver: str, comm, fields, report) -> int:
    """One case of a field driver: run_case on comm (label = driver; progress lines on
    rank 0 unless --quiet), then on rank 0 log ``report(records, wall)``'s summary and
    announce the output and the figures: report returns (summary text, figure paths).
    Returns the exit status."""
    rank0 = comm.Get_rank() == 0
    rec, wall, status = run_case(cfg, output=args.output, args=args, driver=driver,
                                 comm=comm, label=driver, fields=fields,
                                 quiet=args.quiet or not rank0)
    if status or not rank0:
        return status
    text, figures = report(rec, wall)
    _log.info(text)
    announce_output(args.output)
    for p in figures:
        announce_output(p)
    return 0


def stopped(exc, *, comm=None) -> int:
    """What a driver does when a signal stopped the run (pdem.checkpoint.RunInterrupted):
    rank 0 says where the checkpoint is and how to continue; the exit status is
    pdem.checkpoint.EXIT_CHECKPOINTED (75) also when the signal came before the first
    step (then nothing new was saved and the same command continues)."""
    from pdem.checkpoint import EXIT_CHECKPOINTED

    if _rank(comm) == 0:
        if exc.path is not None:
            _log.info(f"stopped by signal {exc.signum}: checkpoint {exc.path}; continue with "
                      f"--restart latest (or --restart {exc.path})")
        else:
            _log.info(f"stopped by signal {exc.signum}: checkpoint none (nothing new to save: "
                      f"{exc.when}); run the same command again")
    return EXIT_CHECKPOINTED


def fault(exc, *, prog: str = "pdem", comm=None) -> int:
    """A numerical fault (pdem.simulation.NumericalFaultError, raised on every rank
    alike): rank 0 prints its message once, which names the step, the floes, the
    cause and the faulty checkpoint; exit status EXIT_NUMERICAL_FAULT (3)."""
    if _rank(comm) == 0:
        msg = " ".join(str(exc).split())
        if not msg.startswith("numerical fault"):
            msg = f"numerical fault: {msg}"
        sys.stderr.write(f"{prog}: {msg}\n")
        sys.stderr.flush()
    return EXIT_NUMERICAL_FAULT


def failed(exc, *, prog: str = "pdem", comm=None) -> int:
    """A clean error line for bad input met when the run starts (a checkpoint, forcing
    or land file, the output path, the decomposition, the memory need; every rank
    meets it alike); exit status 2, as for a bad command line."""
    if _rank(comm) == 0:
        sys.stderr.write(f"{prog}: error: {' '.join(str(exc).split())}\n")
        sys.stderr.flush()
    return EXIT_BAD_INPUT


def announce_output(path, *, comm=None) -> None:
    """Rank 0 says ``output written to <path>`` (every driver calls it at the end)."""
    if _rank(comm) == 0:
        _log.info(f"output written to {path}")


def progress_enabled(args, *, comm=None) -> bool:
    """Whether to show a progress bar: rank 0, no ``--quiet``, and stderr (where the bar
    is drawn) a terminal. Under OpenMPI's mpirun a rank's stdout is a pseudo-terminal
    even when the job's output is redirected to a file, its stderr a pipe: the bar is
    then off and the drivers print plain progress lines (progress_reporter)."""
    if getattr(args, "quiet", False) or _rank(comm) != 0:
        return False
    try:
        return bool(sys.stderr.isatty())
    except (AttributeError, ValueError):
        return False


def progress_reporter(label: str, every: float, quiet: bool, fields):
    """An ``on_record`` callback for pdem.experiments.run: one line (logger pdem.cli) every
    `every` s of model time, ``[label] t = ... step ... dt ... <fields(record)> wall ...``
    (nothing when quiet)."""
    import time

    state = {"next": 0.0, "t0": time.perf_counter()}

    def report(rec: dict) -> None:
        if quiet or rec["time"] < state["next"]:
            return
        state["next"] += every
        wall = time.perf_counter() - state["t0"]
        _log.info(f"[{label}] t = {rec['time']:7.0f} s  step {rec['step']:7d}  dt "
                  f"{rec['dt']:.3g} s  {fields(rec)}  wall {wall:6.1f} s")

    return report


if __name__ == "__main__":  # python -m pdem.cli: the pdem command
    from pdem.command import main

    sys.exit(main())
