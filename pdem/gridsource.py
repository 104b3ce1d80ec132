"""Where the ice of a snapshot comes from, for pdem.gridding: a run's output file
(post-processing, `RunFile`) or a running Simulation (`attach`: a callback that grids
each rank's owned floes every grid.interval seconds into a CF netCDF file, written
as ``<file>.partial`` and renamed when the run ends; `RunGrid`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from pdem.gridding import (
    FIELDS,
    Cover,
    Grid,
    check_fields,
    grid_cover,
    lead_polygons,
    minimum_image,
    rotate,
)
from pdem.gridfile import GriddingError, GridFile, time_units

__all__ = ["RunFile", "RunGrid", "attach", "check_fresh", "grid_path", "partial_path",
           "replace_or_refuse"]


class RunFile:
    """The parts of a pdem output file (docs/output.md) that gridding reads."""

    NEED = ("snapshot/time", "snapshot/x", "snapshot/y", "snapshot/theta", "snapshot/u",
            "snapshot/v", "snapshot/omega", "floe/thickness", "floe/area",
            "floe/vertex_offset", "floe/vertex_xy")

    def __init__(self, path: str | os.PathLike) -> None:
        import tomllib

        import h5py

        from pdem import config

        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"{self.path}: no such run output file")
        if not h5py.is_hdf5(self.path):
            raise GriddingError(f"{self.path} is not a pdem output: not an HDF5 file",
                                path=self.path)
        self.h5 = h5py.File(self.path, "r", locking=False)
        f = self.h5
        missing = [n for n in self.NEED if not isinstance(f.get(n), h5py.Dataset)]
        if missing or not str(f.attrs.get("format", "")).startswith("pdem-output"):
            f.close()
            raise GriddingError(f"{self.path} is not a pdem output: missing "
                                f"{', '.join('/' + n for n in missing) or 'attribute format'}",
                                path=self.path, key=(missing or ["format"])[0])
        text = f.attrs.get("config")
        if text is None:
            f.close()
            raise GriddingError(f"{self.path}: no root attribute 'config' (the run's "
                                f"configuration)", path=self.path, key="config")
        text = text.decode() if isinstance(text, bytes) else str(text)
        self.cfg = config.from_dict(tomllib.loads(text), f"{self.path}: config")
        self.times = f["snapshot/time"][...]
        self.offsets = f["floe/vertex_offset"][...].astype(np.int64)
        self.body = f["floe/vertex_xy"][...]
        self.h0 = f["floe/thickness"][...]
        self.area0 = f["floe/area"][...]
        self.run_id = str(f.attrs.get("run_id", ""))
        self.bonds = self._bonds()
        self.ridges = self._table("ridge")

    def _table(self, name):
        from pdem.output import open_table

        return open_table(self.path, name) if name in self.h5 else None

    def _bonds(self):
        if "bond" not in self.h5 or "broken_bond" not in self.h5:
            return None
        from pdem.output import open_bonds

        b = open_bonds(self.path)
        cols = ("a_x0", "a_y0", "a_x1", "a_y1")
        return {"gid_a": b["gid_a"].values.astype(np.int64),
                "gid_b": b["gid_b"].values.astype(np.int64),
                "anchor_a": np.stack([b[c].values for c in cols], axis=1),
                "broken": self._table("broken_bond")}

    def close(self) -> None:
        self.h5.close()

    def state(self, k: int) -> dict[str, np.ndarray]:
        s = self.h5["snapshot"]
        out = {n: s[n][k] for n in ("x", "y", "theta", "u", "v", "omega")}
        for n in ("shift_x", "shift_y", "ice_thickness", "ice_area"):
            out[n] = s[n][k] if n in s else None
        return out

    def anchors_b(self, periods) -> np.ndarray:
        """Face ends in floe B's frame, from A's anchors and the poses at freezing (the
        first snapshot, at t = 0)."""
        if self.times[0] != 0.0:
            raise GriddingError(f"{self.path}: lead_fraction needs the snapshot at t = 0 "
                                f"(where the bonds froze); the first is at t = "
                                f"{self.times[0]:g} s", path=self.path, key="lead_fraction")
        st = self.state(0)
        pa, pb = (self._pose(st, g) for g in (self.bonds["gid_a"], self.bonds["gid_b"]))
        aa = self.bonds["anchor_a"]
        xb = pa[:, 0] + minimum_image(pb[:, 0] - pa[:, 0], periods[0])
        yb = pa[:, 1] + minimum_image(pb[:, 1] - pa[:, 1], periods[1])
        out = np.empty_like(aa)
        for k in (0, 1):
            rx, ry = rotate(aa[:, 2 * k] - pa[:, 3], aa[:, 2 * k + 1] - pa[:, 4], pa[:, 2])
            bx, by = rotate(pa[:, 0] + rx - xb, pa[:, 1] + ry - yb, -pb[:, 2])
            out[:, 2 * k], out[:, 2 * k + 1] = bx + pb[:, 3], by + pb[:, 4]
        return out

    @staticmethod
    def _pose(st, gid) -> np.ndarray:
        z = np.zeros(len(st["x"]))
        sx = st["shift_x"] if st["shift_x"] is not None else z
        sy = st["shift_y"] if st["shift_y"] is not None else z
        return np.stack([st["x"][gid], st["y"][gid], st["theta"][gid], sx[gid], sy[gid]],
                        axis=1)

    def cover(self, k: int, anchors_b: np.ndarray | None, periods) -> Cover:
        """Snapshot k as a Cover. With ridged ice into thickness the file holds the
        build-time polygons, so each piece is scaled by ice_area / polygon area."""
        from pdem.geometry import csr_take
        from pdem.kernels.polygon import csr_to_world

        st = self.state(k)
        ok = np.isfinite(st["x"]) & np.isfinite(st["y"]) & np.isfinite(st["theta"])
        idx = np.flatnonzero(ok)
        off, body = csr_take(self.offsets, self.body, idx)
        counts = np.diff(off)
        for name, col in (("shift_x", 0), ("shift_y", 1)):
            if st[name] is not None:
                body[:, col] -= np.repeat(st[name][idx], counts)
        world = np.empty_like(body)
        csr_to_world(off, body, st["x"][idx], st["y"][idx], st["theta"][idx], world)
        h = st["ice_thickness"] if st["ice_thickness"] is not None else self.h0
        scale = (st["ice_area"] / self.area0)[idx] if st["ice_area"] is not None else None
        cover = Cover(off, world, *(st[c][idx] for c in ("x", "y", "u", "v", "omega")),
                      h[idx], scale)
        if self.ridges is not None:
            from pdem.output import table_at

            r = table_at(self.ridges, k)
            cover.ridge_x, cover.ridge_y = r["x"].values, r["y"].values
        if anchors_b is not None:
            from pdem.output import table_at

            ids = table_at(self.bonds["broken"], k)["bond"].values.astype(np.int64)
            ga, gb = self.bonds["gid_a"][ids], self.bonds["gid_b"][ids]
            pa, pb = self._pose(st, ga), self._pose(st, gb)
            good = np.all(np.isfinite(pa), axis=1) & np.all(np.isfinite(pb), axis=1)
            cover.lead_offsets, cover.lead_verts = lead_polygons(
                self.bonds["anchor_a"][ids][good], anchors_b[ids][good], pa[good], pb[good],
                periods)
        return cover


def replace_or_refuse(out: Path, overwrite: bool) -> None:
    if out.exists() and not overwrite:
        raise FileExistsError(f"{out} exists; pass --overwrite to replace it")


def partial_path(path: str | os.PathLike) -> Path:
    """``<path>.partial``: where a grid file is written until it is complete."""
    path = Path(path)
    return path.with_name(path.name + ".partial")


def _resume_path(path: Path) -> Path:
    return path.with_name(path.name + ".resume")


def grid_path(cfg: Any, output: str | os.PathLike | None) -> Path:
    """The run-time grid file: grid.path, else ``<output stem>_grid.nc`` beside the run's
    output file (ConfigError without either)."""
    from pdem.config import ConfigError

    if cfg.grid.path:
        return Path(cfg.grid.path)
    if output is None:
        raise ConfigError("grid.enabled = true without an output file needs grid.path (the "
                          "netCDF file of the gridded fields)", key="grid.path", value="")
    output = Path(output)
    return output.with_name(f"{output.stem}_grid.nc")


def check_fresh(path: str | os.PathLike, overwrite: bool) -> None:
    """A fresh run's refusals (FileExistsError) without overwrite: an existing grid file
    at ``path``, or an interrupted run's ``<path>.partial``."""
    path = Path(path)
    if overwrite:
        return
    replace_or_refuse(path, overwrite)
    partial = partial_path(path)
    if partial.exists():
        raise FileExistsError(f"{partial} holds the gridded fields of an interrupted run: "
                              f"continue it with --restart latest, or pass --overwrite to "
                              f"start afresh")


class RunGrid:
    """The run-time grid file of one run (made by attach; a context manager).

    Records go to ``partial`` (``<path>.partial``), each synced to the file when
    written; ``close()`` (collective), or leaving the ``with`` block normally, moves it
    onto ``path``. Leaving it by an exception (a stop signal, a fault) closes the
    ``.partial`` and keeps it, as pdem.output.OutputFile does: the file at ``path`` is
    untouched, and a restart continues from the ``.partial``. Only rank 0 holds a file.
    """

    def __init__(self, path: Path, writer: GridFile | None, comm: Any) -> None:
        self.path, self.partial = Path(path), partial_path(path)
        self.writer, self.comm = writer, comm

    def append(self, time: float, values: dict[str, np.ndarray]) -> None:
        if self.writer is not None:
            self.writer.append(time, values)

    def close(self) -> None:
        """Close the ``.partial`` (fsynced) and rename it onto ``path`` (collective: rank 0
        acts, every rank gets its error)."""
        error = None
        if self.writer is not None:
            try:
                self.writer.close(fsync=True)
                self.writer = None
                os.replace(self.partial, self.path)
            except OSError as e:
                error = e
        if self.comm is not None and self.comm.Get_size() > 1:
            error = self.comm.bcast(error, root=0)
        if error is not None:
            raise error

    def abort(self) -> None:
        """Close the ``.partial`` and keep it (this rank only; no collective)."""
        if self.writer is not None:
            self.writer.close()
            self.writer = None

    def __enter__(self) -> RunGrid:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def attach(sim: Any, cfg: Any, output: str | os.PathLike | None = None, *,
           overwrite: bool = False, resume_at: float | None = None) -> RunGrid:
    """Grid the run's floes every grid.interval seconds of model time (and at the end)
    into grid_path(cfg, output) (collective: call it on every rank, before the first
    step; call the returned RunGrid's close() on every rank after Simulation.run, or use
    it as a context manager around the run). Each rank rasterises its owned floes; the
    exact sums meet on every rank and rank 0 writes ``<path>.partial``, renamed onto the
    path by close(). resume_at: a restart from a checkpoint at that time continues the
    interrupted run's ``.partial`` (else the finished file), keeping its records up to
    resume_at. Refuses (on every rank alike) an existing file or ``.partial`` without
    overwrite, and a bad target grid."""
    from pdem import __version__
    from pdem.geo import ModelPlane
    from pdem.simulation import TimeInterval

    g = cfg.grid
    comm = sim.comm
    rank0 = comm is None or comm.Get_rank() == 0
    path = grid_path(cfg, output)
    names = check_fields(g.fields, "grid.fields")
    error, grid, plane, writer = None, None, None, None
    try:
        plane = ModelPlane.from_config(cfg.geo)
        grid = (Grid.from_netcdf(g.target, plane) if g.target
                else Grid.from_basin(cfg, g.dx))
        if rank0:
            writer = _prepare(path, grid, plane, names, cfg, overwrite, resume_at,
                              __version__)
    except (OSError, ValueError) as e:
        error = e
    if comm is not None and comm.Get_size() > 1:
        errors = comm.allgather(error)
        error = next((e for e in errors if e is not None), None)
    if error is not None:
        if writer is not None:
            writer.close()
        raise error
    out = RunGrid(path, writer, comm)

    def record(s: Any) -> None:
        cover = _runtime_cover(s, rank0)
        values = grid_cover(grid, cover, names, s.comm, plane)
        out.append(s.time, values)

    sim.add_callback(record, TimeInterval(g.interval))
    return out


def _prepare(path, grid, plane, names, cfg, overwrite, resume_at, version) -> GridFile:
    """Rank 0: open the run-time grid file's ``.partial`` for appending: a new one, or on
    a restart one holding the records up to resume_at of the interrupted run's
    ``.partial`` (else of the finished file at path). No source is written to: a
    ``.partial`` to resume is first renamed ``<path>.resume`` (a restart killed while
    copying finds it there, complete) and deleted once the new ``.partial`` is
    complete; the finished file is only read."""
    specs = {n: FIELDS[n] for n in names}
    attrs = {"source": f"pdem {version}", "pdem_grid": grid.source}
    lon, lat = grid.lonlat(plane)
    partial, resume = partial_path(path), _resume_path(path)

    def new():
        return GridFile(partial, grid, lon, lat, grid.output_crs(plane), specs,
                        time_units(cfg.geo.start_date), attrs)

    if resume_at is None:
        check_fresh(path, overwrite)
        return new()
    if resume.exists():
        source = resume  # the new .partial is incomplete: start the copy again
    elif partial.exists():
        os.replace(partial, resume)
        source = resume
    elif path.exists():
        source = path
    else:
        return new()  # no file to continue: it starts at the restart
    try:
        keep = int(np.sum(GridFile.times(source) <= resume_at * (1 + 1e-12)))
    except OSError as e:
        what = "the interrupted run's grid file" if source == resume else "the grid file"
        raise GriddingError(f"{source}: cannot continue {what} ({e}); move it away to "
                            f"start the grid file at the restart", path=source) from None
    writer = new()
    try:
        writer.copy_records(source, keep)
    except BaseException:
        writer.close()
        raise
    if source == resume:
        resume.unlink()
    return writer


def _runtime_cover(sim: Any, rank0: bool) -> Cover:
    """This rank's owned floes as a Cover; the ridges and leads (global) on rank 0."""
    f = sim.owned_floes
    cover = Cover(f.offsets, f.world_vertices(), f.x, f.y, f.u, f.v, f.omega, f.h)
    ridges = sim.ridge_table()  # collective
    if rank0:
        cover.ridge_x, cover.ridge_y = ridges["x"], ridges["y"]
    if sim.bonds is None:
        return cover
    from pdem.diagnostics import failed_bonds
    from pdem.kernels import bonds as kb
    from pdem.periodic import periods

    ids, _ = failed_bonds(sim)  # collective
    net = sim.bonds.network
    ga, gb = net.gid_a[ids], net.gid_b[ids]
    mine = np.isin(f.gid, np.union1d(ga, gb))
    rows = np.stack([f.gid[mine].astype(np.float64), f.x[mine], f.y[mine], f.theta[mine],
                     f.shift_x[mine], f.shift_y[mine]], axis=1)
    if sim.comm is not None and sim.comm.Get_size() > 1:
        rows = np.concatenate(sim.comm.allgather(rows))
    if not rank0 or len(ids) == 0:
        return cover
    rows = rows[np.argsort(rows[:, 0], kind="stable")]
    gids = rows[:, 0].astype(np.int64)
    ia, ib = np.searchsorted(gids, ga), np.searchsorted(gids, gb)
    good = (ia < len(gids)) & (ib < len(gids))
    good[good] &= (gids[ia[good]] == ga[good]) & (gids[ib[good]] == gb[good])
    r = net.rows[ids][good]
    cover.lead_offsets, cover.lead_verts = lead_polygons(
        r[:, kb.AX0:kb.AY1 + 1], r[:, kb.BX0:kb.BY1 + 1], rows[ia[good], 1:],
        rows[ib[good], 1:], periods(sim.config))
    return cover
