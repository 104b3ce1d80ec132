"""Stop signals, from the start of the process to the run's step boundary.

SIGTERM (a scheduler's time limit, ``kill``), SIGINT (Ctrl-C) and SIGUSR1 (what OpenMPI's
mpirun forwards to every rank without killing them) ask a run to stop
cleanly: the ranks agree on the stop at a step boundary, write a checkpoint and
exit with status 75 (pdem.checkpoint.EXIT_CHECKPOINTED). The drivers import
pdem.catch_signals (which calls ``install()``) first, before the heavy imports, the Numba
compilation, the field generation and the decomposition, so a signal that arrives
while a run is still being set up is not lost either: it is held here
(``pending()``) and acted on at the next agreement point (``raise_if_pending``
before set-up; Simulation.run before the first step and in every step's
reduction).

A second signal exits at once with status 128 + signal, saying so on stderr; the
files being written stay as ``.partial``, earlier ones are untouched. This module
imports nothing heavy, so installing it costs nothing.
"""

from __future__ import annotations

import os
import signal
import threading

__all__ = ["SIGNALS", "clear", "install", "pending", "raise_if_pending", "restore"]

#: The signals that stop a run cleanly.
SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGUSR1)

_pending = 0


def _on_signal(signum, _frame) -> None:
    global _pending
    if _pending:
        os.write(2, (f"pdem: second stop signal ({signal.Signals(signum).name}): exiting at "
                     f"once with status {128 + signum}; files being written are left as "
                     f".partial, earlier outputs and checkpoints are untouched\n").encode())
        os._exit(128 + signum)
    _pending = signum


def install() -> dict:
    """Catch SIGTERM, SIGINT and SIGUSR1 from now on (main thread only; elsewhere nothing is
    done). Returns the handlers it replaced that were not this module's (for
    restore); calling it again changes nothing."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    replaced = {}
    for sig in SIGNALS:
        old = signal.getsignal(sig)
        if old is not _on_signal:
            signal.signal(sig, _on_signal)
            replaced[sig] = old
    return replaced


def restore(replaced: dict) -> None:
    """Put back the handlers install() returned."""
    for sig, old in replaced.items():
        signal.signal(sig, old)


def pending() -> int:
    """The stop signal received and not yet acted on (0: none)."""
    return _pending


def clear() -> None:
    """Forget a pending signal (once a run has acted on it)."""
    global _pending
    _pending = 0


def agree(comm=None) -> int:
    """The pending signal as all ranks of comm see it (collective; the largest)."""
    sig = _pending
    if comm is not None and comm.Get_size() > 1:
        from mpi4py import MPI

        sig = comm.allreduce(sig, op=MPI.MAX)
    return int(sig)


def raise_if_pending(comm=None, when: str = "before the first step", path=None) -> None:
    """Collective: when any rank holds a stop signal, raise RunInterrupted on every
    rank (`path`: the checkpoint that still holds the run, None: nothing to keep)."""
    sig = agree(comm)
    if sig:
        from pdem.checkpoint import RunInterrupted

        clear()
        raise RunInterrupted(path, sig, when=when)
