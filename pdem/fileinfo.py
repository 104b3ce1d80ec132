"""A summary of a pdem output file or checkpoint (``pdem info FILE``).

Read with h5py alone, without locking (a running job's ``.partial`` can be looked
at as of its last flush), and without assuming more of the layout than the root
attributes and the ``time`` datasets of docs/output.md and docs/checkpoint.md.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

__all__ = ["describe", "summary"]


def _text(v: Any) -> str:
    return v.decode() if isinstance(v, bytes) else str(v)


def _times(h, group: str):
    """The `time` dataset of a group as an array, or None."""
    import h5py

    g = h.get(group)
    d = g.get("time") if isinstance(g, h5py.Group) else None
    return d[()] if isinstance(d, h5py.Dataset) else None


def summary(path: str | os.PathLike) -> dict[str, Any]:
    """What a file holds: kind ("output" or "checkpoint"), format, run_id, n_floes,
    n_snapshots and their time span (s), diagnostics records and their span, the
    top-level groups, the config digest (sha256 of the ``config`` attribute, 12 hex
    digits) and name, and the writer (driver, pdem version, ranks, created). A
    checkpoint adds its time, step, faulty flag and the output it belongs to.
    Raises FileNotFoundError, or ValueError naming the file when it is not a pdem
    file."""
    import h5py

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
    if not h5py.is_hdf5(path):
        raise ValueError(f"{path}: not an HDF5 file (pdem writes outputs and checkpoints "
                         f"as HDF5)")
    with h5py.File(path, "r", locking=False) as h:
        a = {k: h.attrs[k] for k in h.attrs}
        fmt = _text(a.get("format", ""))
        if not fmt.startswith("pdem-output") and "checkpoint_format" not in a:
            raise ValueError(f"{path}: not a pdem output or checkpoint (no root attribute "
                             f"format = 'pdem-output-*')")
        snaps = _times(h, "snapshot")
        diag = _times(h, "diagnostics")
        n_floes = a.get("n_floes")
        if n_floes is None and isinstance(h.get("floe/thickness"), h5py.Dataset):
            n_floes = h["floe/thickness"].shape[0]
        config = _text(a.get("config", ""))
        info: dict[str, Any] = {
            "path": str(path),
            "kind": "checkpoint" if "checkpoint_format" in a else "output",
            "format": fmt,
            "conventions": _text(a.get("Conventions", "")),
            "run_id": _text(a.get("run_id", "")),
            "n_floes": None if n_floes is None else int(n_floes),
            "n_snapshots": 0 if snaps is None else len(snaps),
            "snapshot_span": None if snaps is None or not len(snaps) else
            (float(snaps[0]), float(snaps[-1])),
            "n_records": 0 if diag is None else len(diag),
            "record_span": None if diag is None or not len(diag) else
            (float(diag[0]), float(diag[-1])),
            "groups": sorted(k for k in h if isinstance(h[k], h5py.Group)),
            "config_digest": hashlib.sha256(config.encode()).hexdigest()[:12] if config
            else "",
            "config_name": _config_name(config),
            "driver": _text(a.get("driver", "")),
            "pdem_version": _text(a.get("pdem_version", "")),
            "n_ranks": int(a["n_ranks"]) if "n_ranks" in a else None,
            "created": _text(a.get("created", "")),
        }
        if info["kind"] == "checkpoint":
            info.update(checkpoint_format=_text(a["checkpoint_format"]),
                        time=float(a.get("time", float("nan"))),
                        step=int(a.get("iteration", -1)), faulty=bool(a.get("faulty", False)),
                        output=_text(a.get("output", "")))
    return info


def _config_name(text: str) -> str:
    for line in text.splitlines():
        key, _, value = line.partition("=")
        if key.strip() == "name":
            return value.split("#")[0].strip().strip('"')
    return ""


def _span(span) -> str:
    return "" if span is None else f", t = {span[0]:g} ... {span[1]:g} s"


def describe(path: str | os.PathLike) -> str:
    """summary(path) as the lines ``pdem info`` prints."""
    s = summary(path)
    head = f"{s['path']}: pdem {s['kind']}"
    if s["kind"] == "checkpoint":
        head += (f" ({s['checkpoint_format']}) at t = {s['time']:g} s, "
                 f"step {s['step']}" + (", FAULTY" if s["faulty"] else ""))
    else:
        head += f" (format {s['format']}" + (f", {s['conventions']}" if s["conventions"]
                                             else "") + ")"
    writer = ", ".join(w for w in (
        s["driver"], f"pdem {s['pdem_version']}" if s["pdem_version"] else "",
        f"{s['n_ranks']} rank(s)" if s["n_ranks"] is not None else "", s["created"]) if w)
    lines = [head,
             f"  run_id       {s['run_id'] or '(none)'}",
             f"  written by   {writer or '(unknown)'}",
             f"  floes        {s['n_floes'] if s['n_floes'] is not None else '?'}",
             f"  snapshots    {s['n_snapshots']}{_span(s['snapshot_span'])}",
             f"  diagnostics  {s['n_records']} records{_span(s['record_span'])}",
             f"  groups       {', '.join(s['groups']) or '(none)'}",
             f"  config       sha256 {s['config_digest'] or '(none)'}"
             + (f" (name = {s['config_name']!r})" if s["config_name"] else "")]
    if s["kind"] == "checkpoint" and s["output"]:
        lines.append(f"  of output    {s['output']}")
    return "\n".join(lines)
