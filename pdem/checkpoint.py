"""Checkpoints: everything a run needs to continue bit for bit, written atomically.

A checkpoint is an output file (pdem.output.OutputFile, written collectively by
all ranks with the mpio driver, indexed by global id) holding one snapshot of
the full floe state, plus the pair state as gathered tables:

- ``/floe`` (static data and polygons), ``/snapshot`` (one row: x, y, theta, u,
  v, omega), ``/floe_radius`` (bounding radii);
- ``/contact`` and ``/wall_contact``: every contact's keys and state (ridged
  volume, tangential spring), from all ranks, sorted by key; ``/land_contact`` the
  same for land contacts, and ``/land`` the land pieces (a run with land: a restart
  on other land is refused, pdem.simulation.Simulation.restore);
- ``/bond_state``: every intact bond's row (corners in both body frames,
  intact ends, strength); ``/bond_network``: the frozen network as built (for
  lead statistics); ``/failed_bond``: failed bond ids and failure times;
- with refreezing (pdem.welding): ``/weld_clock`` the contacts' freezing clocks and
  ``/welded_bond`` the welds (the network then holds the welded bonds too);
- ``/removed_floe`` (thermo.enabled): the gids of the floes removed so far and when;
  they have no rows (NaN, no vertices), and the floes read back are the others;
  ``/thermo_budget``: the volume budget of all ranks as exact expansions;
- root attributes: ``checkpoint_format``, the model time, the step count, the
  next step dt, the callbacks' next due times (JSON), the config (TOML), and
  ``faulty`` (a checkpoint written when a numerical fault stopped the run).

The random generators of pdem are used only when building the initial field
(seeded from the config), so a run holds no RNG state between steps; the
gridded forcing holds none either (its boxes and slices are re-read).

Atomicity: the file is written as ``<name>.partial``, flushed, fsynced and
renamed onto ``<name>`` by rank 0 only when complete (OutputFile.close). A kill
at any moment leaves every earlier checkpoint intact; ``keep`` old ones are
kept, older ones deleted after the new one is in place.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from pdem import __version__, fields

__all__ = ["CHECKPOINT_FORMAT", "EXIT_CHECKPOINTED", "Checkpoint", "CheckpointError",
           "RunInterrupted", "checkpoint_path", "foreign_checkpoints", "latest_checkpoint",
           "read_checkpoint", "write_checkpoint"]

#: Exit status of a run stopped by SIGTERM/SIGINT after writing its checkpoint
#: (EX_TEMPFAIL: "try again"; slurm/ resubmits on it).
EXIT_CHECKPOINTED = 75

#: Value of the root attribute ``checkpoint_format``; readers refuse any other.
CHECKPOINT_FORMAT = "pdem-checkpoint-1"

_NAME = re.compile(r"^(?P<stem>.+)\.ckpt-(?P<step>\d{10})\.h5$")


class RunInterrupted(Exception):
    """Raised on every rank by Simulation.run after a stop signal, once the checkpoint
    `path` is written (or, for a signal before the first step of a restarted run, the
    checkpoint it started from; None when nothing was built yet); drivers exit with
    EXIT_CHECKPOINTED."""

    collective = True  # every rank raises it at the same step (pdem.output closes cleanly)

    def __init__(self, path: Path | None, signum: int, *, when: str = "") -> None:
        where = f"checkpoint {path}" if path is not None else "nothing to save"
        super().__init__(f"stopped by signal {signum} {when or 'at a step boundary'}; "
                         f"{where}")
        self.path = None if path is None else Path(path)
        self.signum, self.when = int(signum), when


class CheckpointError(ValueError):
    """A checkpoint that cannot be read or does not fit the run; ``path`` says which."""

    def __init__(self, message: str, *, path: str | os.PathLike | None = None) -> None:
        super().__init__(message)
        self.path = None if path is None else str(path)


def checkpoint_path(output: str | os.PathLike, iteration: int) -> Path:
    """``<output stem>.ckpt-<step, 10 digits>.h5`` beside the output file."""
    out = Path(output)
    return out.with_name(f"{out.stem}.ckpt-{int(iteration):010d}.h5")


def _checkpoints(output: str | os.PathLike, run_id: str | None = None) -> list[Path]:
    """The complete checkpoints beside `output`, oldest step first; with run_id, only
    those of that run (an empty run_id: written before run ids existed, all count)."""
    out = Path(output)
    found = []
    if out.parent.is_dir():
        for p in out.parent.iterdir():
            m = _NAME.match(p.name)
            if m and m["stem"] == out.stem:
                found.append(p)
    found.sort()
    if run_id:
        from pdem.runfiles import run_id_of

        found = [p for p in found if run_id_of(p) == run_id]
    return found


def foreign_checkpoints(output: str | os.PathLike, run_id: str) -> list[Path]:
    """The checkpoints beside `output` that another run wrote (or that cannot be read),
    faulty ones included."""
    from pdem.runfiles import run_id_of

    out = Path(output)
    if not out.parent.is_dir():
        return []
    mine = re.compile(rf"^{re.escape(out.stem)}\.ckpt-\d{{10}}(\.faulty)?\.h5$")
    return sorted(p for p in out.parent.iterdir()
                  if mine.match(p.name) and run_id_of(p) != run_id)


def latest_checkpoint(output: str | os.PathLike, run_id: str | None = None) -> Path:
    """The newest complete checkpoint of the run that writes `output` (a ``.partial`` or
    a faulty one is never complete), or CheckpointError when there is none.

    The run is `run_id`, else the one whose ``run_id`` the output holds (its
    ``.partial``, else the finished file): checkpoints of other runs beside it are
    never picked. With no output at all there is nothing to continue (error)."""
    from pdem.runfiles import output_run_id

    out = Path(output)
    if run_id is None:
        run_id, where = output_run_id(out)
        if where is None:
            others = _checkpoints(out)
            if others:
                raise CheckpointError(
                    f"{out}: neither it nor {out.name}.partial exists, so there is no output "
                    f"to continue; {len(others)} checkpoint(s) of a run whose output is gone "
                    f"lie beside it (newest {others[-1].name}): start afresh with "
                    f"--overwrite", path=out)
    found = _checkpoints(out, run_id)
    if not found:
        others = _checkpoints(out)
        extra = (f"; the {len(others)} checkpoint(s) beside it belong to another run"
                 if others else "")
        raise CheckpointError(f"no checkpoint of {output} found (looked for "
                              f"{checkpoint_path(output, 0).name.replace('0000000000', '*')} "
                              f"in {out.parent}{extra})", path=output)
    return found[-1]


def _gather_table(comm, key_a, key_b, state) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows of all ranks, one per key (copies on two ranks are identical), sorted."""
    if comm is not None and comm.Get_size() > 1:
        parts = comm.allgather((key_a, key_b, state))
        key_a = np.concatenate([p[0] for p in parts])
        key_b = np.concatenate([p[1] for p in parts])
        state = np.concatenate([p[2] for p in parts])
    order = np.lexsort((key_b, key_a))
    key_a, key_b, state = key_a[order], key_b[order], state[order]
    if len(key_a):
        first = np.ones(len(key_a), dtype=bool)
        first[1:] = (key_a[1:] != key_a[:-1]) | (key_b[1:] != key_b[:-1])
        key_a, key_b, state = key_a[first], key_b[first], state[first]
    return key_a, key_b, state


def _table_columns(key_a, key_b, state, names) -> dict[str, np.ndarray]:
    cols = {"key_a": key_a, "key_b": key_b}
    for k, name in enumerate(names):
        cols[name] = np.ascontiguousarray(state[:, k]) if len(state) else np.zeros(0)
    return cols


def write_checkpoint(sim, path: str | os.PathLike, *, keep: int = 3, faulty: bool = False,
                     output: str | os.PathLike | None = None, run_id: str = "") -> Path:
    """Write the state of `sim` to `path` (collective over sim.comm), atomically.

    keep: how many checkpoints of the same `output` run to keep (older ones of the
    same run_id are deleted after this one is complete; 0 keeps all; another run's
    checkpoints are never touched). run_id: the run's id (pdem.runfiles), stored as
    a root attribute. Returns the path."""
    from pdem.diagnostics import failed_bonds
    from pdem.kernels.bonds import BOND_COLUMNS
    from pdem.output import OutputFile
    from pdem.pairs import STATE

    path = Path(path)
    comm = sim.comm
    f = sim.owned_floes
    # thermo.enabled: the floes removed so far (the same on every rank) hold no rows
    thermo = getattr(sim, "thermo", None)
    removed = None if thermo is None else thermo.removed_gid
    n_total = int(sim.reduce_sum([f.n])[0]) + (0 if removed is None else len(removed))
    attrs = {
        "checkpoint_format": CHECKPOINT_FORMAT,
        "pdem_version": __version__,
        "config": sim.config_text(),
        "time": float(sim.time),
        "iteration": int(sim.iteration),
        "dt": float(sim.dt),
        "dt_prev": float(sim.dt_prev),
        "schedules": json.dumps([[bool(c.by_time), float(c.next)] for c in sim._callbacks]),
        "faulty": bool(faulty),
        "run_id": str(run_id),
        "n_unstable_steps": int(sim._unstable[1]),
        "output": "" if output is None else str(output),
    }
    with OutputFile(path, n_floes=n_total, comm=comm, overwrite=True, attrs=attrs,
                    start_date=sim.config.geo.start_date) as out:
        out.write_static(f.gid, f.h, f.area, f.mass, f.inertia, f.offsets, f.body_verts,
                         f.floe_id, removed=removed)
        for a in fields.DERIVED:  # radius and the centroids moved by ridged ice (pdem.ridging)
            out.write_floe_values(f"floe_{a.name}", f.gid, getattr(f, a.name), a.units,
                                  a.saved_long_name)
        out.write_snapshot(sim.time, f.gid, *(getattr(f, name) for name in fields.STATE))
        m = sim.mechanics
        tables = [("contact", m.pairs, STATE), ("wall_contact", m.wall_pairs, STATE)]
        if m.land is not None:
            from pdem.landcontact import LAND_STATE

            tables.append(("land_contact", m.land.pairs, LAND_STATE))
            out.write_land(sim.land)
        for name, table, names in tables:
            ka, kb_, st = _gather_table(comm, table.key_a[: table.n].copy(),
                                        table.key_b[: table.n].copy(),
                                        table.state[: table.n].copy())
            out.write_table(name, sim.time, _table_columns(ka, kb_, st, names))
        if sim.bonds is not None:
            t = sim.bonds.table
            ka, kb_, st = _gather_table(comm, t.key_a[: t.n].copy(), t.key_b[: t.n].copy(),
                                        t.state[: t.n].copy())
            out.write_table("bond_state", sim.time, _table_columns(ka, kb_, st, BOND_COLUMNS))
            net = sim.bonds.network
            out.write_table("bond_network", sim.time,
                            _table_columns(net.gid_a, net.gid_b, net.rows, BOND_COLUMNS))
            out.write_table("bond_vertex", sim.time, {"x": net.vertex_xy[:, 0].copy(),
                                                      "y": net.vertex_xy[:, 1].copy()})
            ids, times = failed_bonds(sim)
            out.write_table("failed_bond", sim.time, {"bond": ids, "time_broken": times})
        weld = getattr(sim, "welding", None)
        if weld is not None:  # refreezing: the contacts' freezing clocks, the welded bonds
            c = weld.clock
            ka, kb_, st = _gather_table(comm, c.key_a[: c.n].copy(), c.key_b[: c.n].copy(),
                                        c.state[: c.n].copy())
            out.write_table("weld_clock", sim.time, _table_columns(ka, kb_, st, ("clock",)))
            out.write_table("welded_bond", sim.time, weld.table())
        if thermo is not None:  # removed floes and the exact volume budget (pdem.thermo)
            out.write_table("removed_floe", sim.time, {"gid": thermo.removed_gid,
                                                       "time_removed": thermo.removed_time},
                            {"time_removed": "s"})
            row, partial = thermo.budget_partials(comm)
            out.write_table("thermo_budget", sim.time, {"quantity": row, "partial": partial})
    rank0 = comm is None or comm.Get_rank() == 0
    if rank0 and output is not None:
        if keep > 0:
            for old in _checkpoints(output, run_id or None)[:-keep]:
                old.unlink(missing_ok=True)
        out = Path(output)
        for stale in out.parent.glob(f"{out.stem}.ckpt-*.h5.partial"):  # killed writes
            stale.unlink(missing_ok=True)
    return path


@dataclass
class Checkpoint:
    """A read checkpoint (every rank reads the whole of it)."""

    path: Path
    time: float
    iteration: int
    dt: float
    schedules: list[tuple[bool, float]]
    config_text: str
    faulty: bool
    floes: Any  # FloeSet of all floes, sorted by gid
    tables: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    run_id: str = ""  # "" for a checkpoint written before run ids existed
    output: str = ""  # the output file of the run that wrote it
    n_unstable_steps: int = 0  # steps above the stability bound so far (allow_unstable_dt)
    dt_prev: float | None = None  # the last step (None: written before it was stored)
    land: Any = None  # pdem.land.Land of a run with land, else None
    n_floes: int = 0  # floe ids of the run (floes.n plus the removed ones, pdem.thermo)

    def network(self):
        """The frozen BondNetwork, or None for a run without bonds."""
        from pdem.bonds import BondNetwork
        from pdem.kernels.bonds import BOND_COLUMNS

        t = self.tables.get("bond_network")
        if t is None:
            return None
        rows = np.stack([t[c] for c in BOND_COLUMNS], axis=1) if len(t["key_a"]) else \
            np.zeros((0, len(BOND_COLUMNS)))
        v = self.tables["bond_vertex"]
        return BondNetwork(gid_a=t["key_a"].astype(np.int64), gid_b=t["key_b"].astype(np.int64),
                           rows=rows, vertex_xy=np.stack([v["x"], v["y"]], axis=1))


def read_checkpoint(path: str | os.PathLike) -> Checkpoint:
    """Read a checkpoint written by write_checkpoint; CheckpointError for anything
    else (a missing file, an output file, another format version)."""
    from pdem.floes import FloeSet

    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint", path=path)
    try:
        h = h5py.File(path, "r", locking=False)
    except OSError as e:
        raise CheckpointError(f"{path}: not a readable HDF5 file ({e})", path=path) from e
    with h:
        fmt = h.attrs.get("checkpoint_format")
        if fmt is None:
            raise CheckpointError(f"{path}: not a pdem checkpoint (no checkpoint_format "
                                  f"attribute; an output file?)", path=path)
        fmt = fmt.decode() if isinstance(fmt, bytes) else str(fmt)
        if fmt != CHECKPOINT_FORMAT:
            raise CheckpointError(f"{path}: checkpoint format {fmt!r}, this pdem reads "
                                  f"{CHECKPOINT_FORMAT!r} only", path=path)
        g, s = h["floe"], h["snapshot"]
        n = int(h.attrs["n_floes"])
        voff = g["vertex_offset"][...]
        cfg = str(h.attrs["config"])
        from pdem import config as config_mod

        rho = config_mod.loads(cfg, f"{path}: config").ice.rho_i
        arrays = {}
        for a in fields.FLOE_ARRAYS:  # where write_checkpoint put each (pdem.fields)
            if a.kind == "id":
                arrays[a.name] = np.arange(n)
            elif a.kind == "state":
                arrays[a.name] = s[a.name][0]
            elif a.kind == "static":
                arrays[a.name] = g[a.stored][...]
            elif f"floe_{a.name}" in h or a.default is None:
                arrays[a.name] = h[f"floe_{a.name}"]["value"][...]
            else:  # absent from checkpoints written before ridged ice moved floes
                arrays[a.name] = None
        floes = FloeSet(offsets=voff, body_verts=g["vertex_xy"][...], density=rho, **arrays)
        if "removed_floe" in h:  # thermo: the floes removed so far have no rows
            live = np.ones(n, dtype=bool)
            live[h["removed_floe"]["gid"][...]] = False
            if not live.all():
                floes = floes.take(live)
        tables = {}
        land = None
        if "land" in h:
            from pdem.output import read_land

            land = read_land(h["land"])
        for name in ("contact", "wall_contact", "land_contact", "bond_state", "bond_network",
                     "bond_vertex", "failed_bond", "removed_floe", "thermo_budget",
                     "weld_clock", "welded_bond"):  # refreezing (pdem.welding)
            if name in h:
                tables[name] = {k: h[name][k][...] for k in h[name] if k not in
                                ("time", "row_size", "row")}  # row: the netCDF dimension
        return Checkpoint(path=path, time=float(h.attrs["time"]),
                          iteration=int(h.attrs["iteration"]), dt=float(h.attrs["dt"]),
                          schedules=[(bool(a), float(b)) for a, b in
                                     json.loads(str(h.attrs["schedules"]))],
                          config_text=cfg, faulty=bool(h.attrs["faulty"]), floes=floes,
                          tables=tables, run_id=_text(h.attrs.get("run_id", "")),
                          output=_text(h.attrs.get("output", "")),
                          n_unstable_steps=int(h.attrs.get("n_unstable_steps", 0)),
                          dt_prev=(float(h.attrs["dt_prev"]) if "dt_prev" in h.attrs
                                   else None), land=land, n_floes=n)


def _text(v) -> str:
    return v.decode() if isinstance(v, bytes) else str(v)
