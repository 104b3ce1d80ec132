"""Where the ice of a snapshot comes from, for pdem.gridding: a run's output file
(post-processing, `RunFile`) or a running Simulation (`attach`: a callback that grids
each rank's owned floes every grid.interval seconds into a CF netCDF file).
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

__all__ = ["RunFile", "attach", "grid_path", "replace_or_refuse"]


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


def attach(sim: Any, cfg: Any, output: str | os.PathLike | None = None, *,
           overwrite: bool = False, resume_at: float | None = None) -> Path:
    """Grid the run's floes every grid.interval seconds of model time (and at the end)
    into grid_path(cfg, output) (collective: call it on every rank, before the first
    step). Each rank rasterises its owned floes; the exact sums meet on every rank and
    rank 0 writes. resume_at: a restart from a checkpoint at that time keeps the
    file's records up to it. Refuses (on every rank alike) an existing file without
    overwrite, and a bad target grid."""
    from pdem import __version__
    from pdem.geo import ModelPlane
    from pdem.simulation import TimeInterval

    g = cfg.grid
    comm = sim.comm
    rank0 = comm is None or comm.Get_rank() == 0
    path = grid_path(cfg, output)
    names = check_fields(g.fields, "grid.fields")
    error, grid, plane = None, None, None
    try:
        plane = ModelPlane.from_config(cfg.geo)
        grid = (Grid.from_netcdf(g.target, plane) if g.target
                else Grid.from_basin(cfg, g.dx))
        if rank0:
            _prepare(path, grid, plane, names, cfg, overwrite, resume_at, __version__)
    except (OSError, ValueError) as e:
        error = e
    if comm is not None and comm.Get_size() > 1:
        errors = comm.allgather(error)
        error = next((e for e in errors if e is not None), None)
    if error is not None:
        raise error
    writer = GridFile.existing(path, names)

    def record(s: Any) -> None:
        cover = _runtime_cover(s, rank0)
        values = grid_cover(grid, cover, names, s.comm, plane)
        if rank0:
            writer.append(s.time, values)

    sim.add_callback(record, TimeInterval(g.interval))
    return path


def _prepare(path, grid, plane, names, cfg, overwrite, resume_at, version) -> None:
    """Rank 0: create the run-time grid file, or on a restart trim it to resume_at."""
    specs = {n: FIELDS[n] for n in names}
    attrs = {"source": f"pdem {version}", "pdem_grid": grid.source}
    lon, lat = grid.lonlat(plane)

    def new(p):
        return GridFile(p, grid, lon, lat, grid.output_crs(plane), specs,
                        time_units(cfg.geo.start_date), attrs)

    if resume_at is not None and path.exists():
        keep = int(np.sum(GridFile.times(path) <= resume_at * (1 + 1e-12)))
        tmp = path.with_name(path.name + ".partial")
        new(tmp).copy_records(path, keep)
        os.replace(tmp, path)
        return
    if resume_at is None:
        replace_or_refuse(path, overwrite)
    new(path)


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
