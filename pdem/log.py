"""pdem's messages through the ``logging`` module, and the console set-up of its commands.

Every message of pdem goes to a logger under ``"pdem"`` (``pdem.cli``,
``pdem.runs.shear``, ``pdem.experiments``, ``pdem.kernels``, ``pdem.parallel``, ...).
Importing pdem configures nothing: a library or notebook user silences them with
``logging.getLogger("pdem").setLevel(logging.WARNING)`` or shows them with
``logging.basicConfig(level=logging.INFO)``.

The command-line entry points (the ``pdem`` command, drivers/*.py through
pdem.cli.parse) call :func:`configure`, which prints the messages on stdout as
plain ``%(message)s`` lines, the drivers' progress lines and summaries as they
always were. Rank 0 shows INFO and above; the other ranks WARNING and above, except
for the command line's own output (the loggers ``pdem.cli`` and ``pdem.runs``),
whose code already chooses the rank that speaks (the first rank of each ensemble
group). ``--log-level LEVEL`` (or PDEM_LOG_LEVEL) sets the level;
PDEM_LOG_ALL_RANKS=1 shows every rank's messages at that level, prefixed
``[rank r]`` on ranks other than 0.
"""

from __future__ import annotations

import logging
import os
import sys

__all__ = ["LEVELS", "configure", "get"]

#: The level names --log-level takes.
LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL")

#: Loggers whose messages are the command line's output: shown on whichever rank emits
#: them (their code picks the speaking rank).
SPEAKERS = ("pdem.cli", "pdem.runs")

_handler: logging.Handler | None = None


def get(name: str) -> logging.Logger:
    """The logger ``name`` (a module's ``__name__`` under pdem)."""
    return logging.getLogger(name)


class _Stdout(logging.StreamHandler):
    """A StreamHandler on whatever sys.stdout is when a message is emitted (so that a
    test's captured stdout, or a redirected one, gets it)."""

    def __init__(self) -> None:
        super().__init__(sys.stdout)

    @property
    def stream(self):
        return sys.stdout

    @stream.setter
    def stream(self, _value) -> None:  # StreamHandler.__init__ sets it
        pass


class _RankFilter(logging.Filter):
    """Rank 0: every record at the level; other ranks: WARNING and above, and the
    speakers' records (all records with all_ranks)."""

    def __init__(self, rank: int, all_ranks: bool) -> None:
        super().__init__()
        self.rank, self.all_ranks = rank, all_ranks

    def filter(self, record: logging.LogRecord) -> bool:
        if self.rank == 0 or self.all_ranks or record.levelno >= logging.WARNING:
            return True
        return any(record.name == s or record.name.startswith(s + ".") for s in SPEAKERS)


def _level(level: str | int | None) -> int:
    source = "--log-level"
    if level is None:
        level, source = os.environ.get("PDEM_LOG_LEVEL") or "INFO", "PDEM_LOG_LEVEL"
    if isinstance(level, int):
        return level
    name = str(level).strip().upper()
    if name not in LEVELS:
        raise ValueError(f"{source} = {level!r}: the level is one of {', '.join(LEVELS)}")
    return getattr(logging, name)


def _world_rank() -> int:
    try:
        from mpi4py import MPI

        return MPI.COMM_WORLD.Get_rank()
    except ImportError:  # pragma: no cover - mpi4py is a dependency
        return 0


def configure(level: str | int | None = None, *, rank: int | None = None) -> logging.Logger:
    """Print pdem's messages on stdout (for command-line entry points only).

    level: a name of LEVELS or a logging level (default: the level of an earlier call,
    else PDEM_LOG_LEVEL, else INFO). rank: this process's rank (default: its rank in
    MPI.COMM_WORLD). Calling it again replaces the handler (never adds a second).
    Returns the ``pdem`` logger. Never touches the root logger."""
    global _handler
    root = logging.getLogger("pdem")
    if level is None and _handler is not None:
        value = root.level
    else:
        value = _level(level)
    rank = _world_rank() if rank is None else int(rank)
    all_ranks = os.environ.get("PDEM_LOG_ALL_RANKS", "").strip().lower() not in ("", "0",
                                                                                 "false", "no")
    if _handler is not None:
        root.removeHandler(_handler)
    handler = _Stdout()
    prefix = f"[rank {rank}] " if rank and all_ranks else ""
    handler.setFormatter(logging.Formatter(prefix + "%(message)s"))
    handler.addFilter(_RankFilter(rank, all_ranks))
    root.addHandler(handler)
    root.setLevel(value)
    _handler = handler
    return root
