"""Which run owns the files beside an output: the writer's lock and the run id.

A run writes ``<output>`` (through ``<output>.partial``) and its checkpoints
``<stem>.ckpt-<step>.h5`` beside it. Two things keep runs from destroying each
other's files:

- **The lock.** Before it touches anything, a run takes an exclusive lock on
  ``<output>.lock`` (``flock`` on rank 0; the kernel drops it when the
  process dies, even by SIGKILL, so a killed run never leaves a stale lock). The
  lock file names the holder (host, pid, start time, command line); a second run
  on the same output stops with that in its message, before it has opened,
  truncated or deleted anything of the first.
- **The run id.** A fresh run draws a random id (``run_id``), written as a root
  attribute of its output and of every checkpoint it writes. A restart keeps it.
  Checkpoint retention and ``--restart latest`` look only at the checkpoints of
  the run that wrote the output (pdem.checkpoint), so an older run's checkpoints
  beside a new output are never picked nor counted.
"""

from __future__ import annotations

import errno
import json
import os
import socket
import sys
import time
import uuid
from pathlib import Path

import h5py
import numpy as np

__all__ = ["OutputBusyError", "OutputLock", "OutputPathError", "new_run_id", "output_end_time",
           "output_run_id", "run_id_of"]


class OutputPathError(OSError):
    """The output cannot be written there (a read-only folder, a parent that is a file);
    the message names the output and the reason."""

    def __str__(self) -> str:
        return self.strerror if self.strerror else super().__str__()


class OutputBusyError(RuntimeError):
    """Another run holds the output's lock; the message names it."""


def new_run_id() -> str:
    """A fresh random run id (32 hex digits)."""
    return uuid.uuid4().hex


def run_id_of(path: str | os.PathLike) -> str | None:
    """The ``run_id`` root attribute of an HDF5 file; "" for a pdem file written before
    run ids existed, None when the file is missing or unreadable."""
    try:
        with h5py.File(path, "r", locking=False) as h:
            v = h.attrs.get("run_id", "")
    except (OSError, ValueError):
        return None
    return v.decode() if isinstance(v, bytes) else str(v)


def output_run_id(output: str | os.PathLike) -> tuple[str | None, Path | None]:
    """(run id, file) of the run an output belongs to: its ``.resume`` (a restart killed
    while copying), else its ``.partial`` (the run in progress or interrupted), else
    the finished file; (None, None) when there is none."""
    out = Path(output)
    for p in (out.with_name(out.name + ".resume"), out.with_name(out.name + ".partial"), out):
        if p.exists():
            rid = run_id_of(p)
            if rid is not None:
                return rid, p
    return None, None


def output_end_time(path: str | os.PathLike) -> float:
    """The last model time (s) recorded in an output file (snapshots or diagnostics);
    -inf when it holds none."""
    end = -np.inf
    with h5py.File(path, "r", locking=False) as h:
        for name in ("snapshot/time", "diagnostics/time"):
            d = h.get(name)
            if isinstance(d, h5py.Dataset) and d.shape[0]:
                end = max(end, float(d[-1]))
    return end


def _describe_parent(out: Path) -> str | None:
    """Why `out` cannot be created, or None when its folder can take it."""
    parent = out.parent
    for p in (parent, *parent.parents):
        if p.exists():
            if not p.is_dir():
                return f"{p} is a file, not a folder"
            break
    target = next(p for p in (parent, *parent.parents) if p.exists())
    if not os.access(target, os.W_OK | os.X_OK):
        return f"the folder {target} is not writable (permission denied)"
    return None


class OutputLock:
    """The exclusive lock of one output file (``<output>.lock``), held by one process.

    acquire() creates the output's folder if needed, then locks; it raises
    OutputPathError when the folder cannot hold the output and OutputBusyError when
    another live process holds the lock. release() (or the process's end, however it
    ends) frees it.
    """

    def __init__(self, output: str | os.PathLike) -> None:
        self.output = Path(output)
        self.path = self.output.with_name(self.output.name + ".lock")
        self._fd: int | None = None

    def _fail_path(self, err: OSError) -> OutputPathError:
        why = _describe_parent(self.output) or (err.strerror or str(err))
        return OutputPathError(err.errno or errno.EIO,
                               f"cannot write the output {self.output}: {why}")

    def acquire(self, run_id: str = "", purpose: str = "write") -> None:
        import fcntl

        why = _describe_parent(self.output)
        if why is not None:
            raise OutputPathError(errno.EACCES, f"cannot write the output {self.output}: {why}")
        try:
            self.output.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise self._fail_path(e) from e
        for _ in range(10):  # the holder may unlink the file between our open and lock
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as e:
                raise self._fail_path(e) from e
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as e:
                holder = _read_holder(fd)
                os.close(fd)
                if e.errno in (errno.EACCES, errno.EAGAIN, errno.EWOULDBLOCK):
                    raise OutputBusyError(
                        f"{self.output} is being written by another run ({holder}); "
                        f"wait for it to end, or choose another --output") from None
                raise self._fail_path(e) from e
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if not same:  # locked a file its holder has just unlinked: try again
                os.close(fd)
                continue
            info = {"host": socket.gethostname(), "pid": os.getpid(),
                    "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                    "command": " ".join(sys.argv), "run_id": run_id, "purpose": purpose,
                    "slurm_job": os.environ.get("SLURM_JOB_ID", "")}
            os.ftruncate(fd, 0)
            os.pwrite(fd, (json.dumps(info) + "\n").encode(), 0)
            self._fd = fd
            return
        raise OutputBusyError(f"{self.output}: could not take the lock {self.path}")

    def release(self) -> None:
        """Unlink the lock file, then drop the lock (a waiting run then sees no file or a
        fresh one, never our stale inode)."""
        if self._fd is None:
            return
        try:
            self.path.unlink(missing_ok=True)
        except OSError:
            pass
        os.close(self._fd)
        self._fd = None

    def __enter__(self) -> OutputLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def _read_holder(fd: int) -> str:
    """The lock holder's record as words (what a user needs to find that run)."""
    try:
        info = json.loads(os.pread(fd, 4096, 0).decode() or "{}")
    except (OSError, ValueError):
        info = {}
    if not info:
        return "its details could not be read"
    words = f"pid {info.get('pid')} on host {info.get('host')}, started {info.get('started')}"
    if info.get("slurm_job"):
        words += f", Slurm job {info['slurm_job']}"
    if info.get("command"):
        words += f": {info['command']}"
    return words
