"""The ``pdem`` command (``[project.scripts]``, ``python -m pdem``).

::

    pdem run PRESET|EXPERIMENT|CONFIG.toml [--set KEY=VALUE ...] [-o PATH] [--t-end S]
             [--overwrite] [--restart PATH|latest] [--quiet] [the experiment's options]
    pdem info FILE                 a summary of an output file or checkpoint
    pdem plot FILE [-o PNG] [--time T]   the cover at the snapshot nearest T
    pdem movie ...                 pdem.movie.main      (pdem movie --help)
    pdem grid ...                  pdem.gridding.main   (pdem grid --help)
    pdem vtk ...                   pdem.vtkhdf.main     (pdem vtk --help)
    pdem fsd ...                   pdem.lifecycle.main  (pdem fsd --help)
    pdem [--log-level LEVEL] [--version] COMMAND ...

``pdem run`` runs a preset of pdem.config through its experiment module
(pdem.runs.PRESET_RUNS; ``mpirun -n 2 pdem run shear`` is ``mpirun -n 2 python -m
mpi4py drivers/shear.py``), an experiment module by name, or a TOML file (its
``preset`` key picks the experiment; without one, pdem.runs.case runs it). Exit
statuses as the drivers': 0 done, 2 bad input (one line on stderr), 3 a numerical
fault, 75 stopped by a signal. Under MPI an uncaught exception on one rank aborts
every rank (as ``python -m mpi4py`` does), so no rank waits forever.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

__all__ = ["main"]

#: Subcommands handled by other modules' main(argv): command -> module.
DELEGATED = {"movie": "pdem.movie", "grid": "pdem.gridding", "vtk": "pdem.vtkhdf",
             "fsd": "pdem.lifecycle"}
COMMANDS = ("run", "info", "plot", *DELEGATED)


def _rank() -> int:
    """This process's rank, without starting MPI for commands that need none."""
    if "mpi4py.MPI" in sys.modules:
        return sys.modules["mpi4py.MPI"].COMM_WORLD.Get_rank()
    for var in ("OMPI_COMM_WORLD_RANK", "PMI_RANK", "PMIX_RANK"):
        value = os.environ.get(var, "")
        if value.isdigit():
            return int(value)
    return 0


def _error(prog: str, message: str) -> int:
    """One line ``<prog>: error: <message>`` on stderr (rank 0); exit status 2."""
    if _rank() == 0:
        sys.stderr.write(f"{prog}: error: {' '.join(str(message).split())}\n")
        sys.stderr.flush()
    return 2


def _out(text: str) -> None:
    """The command's product (pdem info) on stdout, rank 0."""
    if _rank() == 0:
        sys.stdout.write(text.rstrip("\n") + "\n")
        sys.stdout.flush()


class _Parser(argparse.ArgumentParser):
    """Help and errors on rank 0 only; every rank exits alike."""

    def _print_message(self, message, file=None):
        if _rank() == 0:
            super()._print_message(message, file)


def _version() -> str:
    from pdem import __version__

    return f"pdem {__version__}"


def _top_parser() -> argparse.ArgumentParser:
    from pdem import log

    p = _Parser(prog="pdem", description="pdem: a polyhedral discrete element model of "
                "polar sea ice.", formatter_class=argparse.RawDescriptionHelpFormatter,
                epilog=_commands_text())
    p.add_argument("--version", action="version", version=_version())
    p.add_argument("--log-level", choices=log.LEVELS, type=str.upper, metavar="LEVEL",
                   help="the messages printed: DEBUG, INFO (default), WARNING, ERROR; "
                        "PDEM_LOG_ALL_RANKS=1 shows every rank's")
    p.add_argument("command", choices=COMMANDS, metavar="COMMAND",
                   help=f"one of {', '.join(COMMANDS)}")
    p.add_argument("args", nargs=argparse.REMAINDER, help="the command's arguments")
    return p


def _commands_text() -> str:
    return "\n".join([
        "commands:",
        "  run PRESET|EXPERIMENT|CONFIG.toml [options]  run an experiment (pdem run --help)",
        "  info FILE                 summary of an output file or checkpoint",
        "  plot FILE [-o PNG] [--time T]  the cover (floes, leads, ridges) at a snapshot",
        "  movie FILE -o MP4 ...     a movie of a run (pdem.movie)",
        "  grid FILE ...             gridded fields of a run (pdem.gridding)",
        "  vtk FILE ...              a ParaView VTKHDF file of a run (pdem.vtkhdf)",
        "  fsd FILE [-o PNG]         the floe-size distribution of a run (pdem.lifecycle)",
        "",
        "Under MPI: mpirun -n 2 pdem run shear (docs/parallel.md).",
    ])


# ---------------------------------------------------------------------------- run


def _run_help() -> str:
    from pdem import runs

    width = max(len(t) for t in runs.targets())
    lines = ["usage: pdem run PRESET|EXPERIMENT|CONFIG.toml [--set KEY=VALUE ...] "
             "[-o PATH] [--t-end S]",
             "                [--overwrite] [--restart PATH|latest] [--quiet] "
             "[--log-level LEVEL] [options]",
             "",
             "Run an experiment of pdem (pdem.runs): a preset of pdem.config, an experiment",
             "module by name, or a TOML configuration (its `preset` key picks the",
             "experiment; without one, pdem.runs.case runs it). `pdem run NAME --help`",
             "lists the experiment's own options.",
             "", "presets:"]
    for name, (module, _) in runs.PRESET_RUNS.items():
        lines.append(f"  {name:<{width}}  {module}: {runs.EXPERIMENTS[module]}")
    lines += ["", "other experiments:"]
    for name in runs.targets():
        if name not in runs.PRESET_RUNS:
            lines.append(f"  {name:<{width}}  {runs.EXPERIMENTS[name]}")
    return "\n".join(lines)


def _file_preset(path: Path) -> str | None:
    """The ``preset`` key of a TOML file (None: none, or not readable here: the
    experiment's own parsing then names the problem)."""
    import tomllib

    try:
        with open(path, "rb") as fh:
            value = tomllib.load(fh).get("preset")
    except (OSError, ValueError):
        return None
    return value if isinstance(value, str) else None


def run(argv: list[str]) -> int:
    """``pdem run TARGET [options]``: the exit status of the experiment."""
    from pdem import runs

    if not argv or argv[0] in ("-h", "--help"):
        if argv:
            _out(_run_help())
            return 0
        return _error("pdem run", "which experiment? give a preset, an experiment or a "
                      f"CONFIG.toml file; presets: {', '.join(runs.PRESET_RUNS)} (pdem run "
                      f"--help)")
    target, rest = argv[0], list(argv[1:])
    path = Path(target)
    if target.endswith(".toml") or path.is_file():
        if not path.is_file():
            return _error("pdem run", f"{target}: no such configuration file")
        preset = _file_preset(path)
        if preset in runs.PRESET_RUNS:
            module, select = runs.experiment(preset)
        else:  # no preset key (or an unknown one: the file's parse names it)
            module, select = runs.experiment("case")
        return int(module.main([*select, "--config", str(path), *rest], name=path.stem) or 0)
    try:
        module, select = runs.experiment(target)
    except KeyError:
        import difflib

        close = difflib.get_close_matches(target, runs.targets(), n=1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        return _error("pdem run", f"unknown preset or experiment {target!r}; {hint}presets: "
                      f"{', '.join(runs.PRESET_RUNS)}; other experiments: "
                      f"{', '.join(t for t in runs.targets() if t not in runs.PRESET_RUNS)}; "
                      f"or a CONFIG.toml file")
    if target == "case":
        return _error("pdem run", "case runs a configuration file: pdem run FILE.toml")
    return int(module.main([*select, *rest], name=target) or 0)


# --------------------------------------------------------------------- info, plot


def info(argv: list[str]) -> int:
    """``pdem info FILE [FILE ...]``: a summary of each file."""
    p = _Parser(prog="pdem info", description="A summary of a pdem output file or "
                "checkpoint: format, run_id, floes, snapshots, time span, groups, config "
                "digest.")
    p.add_argument("files", nargs="+", type=Path, metavar="FILE")
    args = p.parse_args(argv)
    from pdem.fileinfo import describe

    texts = []
    for f in args.files:
        try:
            texts.append(describe(f))
        except (OSError, ValueError) as e:
            return _error("pdem info", str(e))
    _out("\n".join(texts))
    return 0


def plot(argv: list[str]) -> int:
    """``pdem plot FILE [-o PNG] [--time T]``: floes, land, leads and ridges at the
    snapshot nearest T (default: the last), pdem.plotting.plot_cover."""
    p = _Parser(prog="pdem plot", description="The cover of a run at one snapshot: floes, "
                "land, leads (blue) and ridges (red) (pdem.plotting.plot_cover).")
    p.add_argument("file", type=Path, metavar="FILE")
    p.add_argument("-o", "--output", type=Path, metavar="PNG",
                   help="the figure (default: <FILE stem>_t<T>s.png beside FILE)")
    p.add_argument("--time", type=float, metavar="T",
                   help="model time in s: the snapshot nearest it (default: the last)")
    p.add_argument("--dpi", type=int, default=130, help="resolution (default: 130)")
    args = p.parse_args(argv)
    from pdem import log
    from pdem.output import open_output

    log.configure()
    try:
        ds = open_output(args.file)
    except (OSError, ValueError) as e:
        return _error("pdem plot", str(e))
    times = ds["time"].values
    if len(times) == 0:
        return _error("pdem plot", f"{args.file}: no snapshots yet")
    import numpy as np

    k = len(times) - 1 if args.time is None else int(np.argmin(np.abs(times - args.time)))
    out = args.output or args.file.with_name(f"{args.file.stem}_t{times[k]:g}s.png")
    if _rank() == 0:
        from matplotlib.figure import Figure

        from pdem.plotting import plot_cover

        fig = Figure(figsize=(7.0, 6.5), layout="constrained")
        ax = fig.subplots()
        seg = plot_cover(ax, args.file, k)
        ax.set_title(f"{args.file.name}: t = {seg['time']:g} s", fontsize=10)
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=args.dpi)
        log.get("pdem.cli").info(f"figure written to {out} (snapshot {k}, t = "
                                 f"{times[k]:g} s)")
    return 0


# ---------------------------------------------------------------------- delegated


def delegate(command: str, argv: list[str]) -> int:
    """``pdem movie|grid|vtk ...``: the main(argv) of the module that does it."""
    from importlib import import_module

    name = DELEGATED[command]
    try:
        module = import_module(name)
    except ModuleNotFoundError as e:
        if e.name == name:
            return _error(f"pdem {command}", f"this pdem has no {name} module (pdem "
                          f"{command} needs a pdem that has it: update pdem)")
        return _error(f"pdem {command}", f"{name} needs the package {e.name!r}, which is "
                      f"not installed (pip install {e.name}, or the conda route of "
                      f"README.md)")
    return int(module.main(argv) or 0)


# --------------------------------------------------------------------------- main


def _dispatch(argv: list[str]) -> int:
    args = _top_parser().parse_args(argv)
    if args.log_level:
        from pdem import log

        log.configure(args.log_level)
    if args.command == "run":
        return run(args.args)
    if args.command == "info":
        return info(args.args)
    if args.command == "plot":
        return plot(args.args)
    return delegate(args.command, args.args)


def main(argv: list[str] | None = None) -> int:
    """The pdem command; returns its exit status (see the module docstring)."""
    from pdem import stop

    stop.install()  # first: hold a stop signal that arrives during imports and set-up
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        return _dispatch(argv)
    except (SystemExit, KeyboardInterrupt):
        raise
    except BaseException:
        mpi = sys.modules.get("mpi4py.MPI")
        if mpi is not None and mpi.COMM_WORLD.Get_size() > 1:
            import traceback

            traceback.print_exc()
            sys.stderr.flush()
            mpi.COMM_WORLD.Abort(1)
        raise
