"""ParaView files of a run: a pdem output file converted into VTKHDF (docs/visualisation.md).

VTKHDF is VTK's HDF5 format (ParaView >= 5.12, vtk >= 9.3: ``vtkHDFReader``). The
floes become one temporal dataset, one time step per snapshot (``Steps/Values`` =
``/snapshot/time``, s): each floe is one cell, a polygon at z = 0 (PolyData,
VTKHDF 2.0), or, with ``prisms``, a prism from z = 0 to its thickness, cut into the
n - 2 wedges fanned from its first vertex (UnstructuredGrid of VTK_WEDGE cells, VTKHDF
2.0: polyhedra crash the readers of vtk 9.3-9.5). Points are the world vertices
x + R(theta) (vertex - shift) of the snapshot, in the model plane (m). Cell data
per floe: thickness (m), area (m2), velocity (u, v, 0) and speed (m s-1), omega
(rad s-1), theta (rad), gid and floe_id, and, where the run has them, broken_bonds
and intact_bonds (bonds of the floe failed / holding by that snapshot) and ridges
(ridges of the floe at that snapshot). The land (static) goes into a second file,
``<out>_land.vtkhdf``: one polygon per convex piece, cell data body and piece.

Everything is read with h5py, one snapshot at a time (pdem.snapshots), and written
with h5py; no VTK is needed to convert.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from pdem.snapshots import Snapshots

__all__ = ["convert", "land_path", "main"]

#: VTK cell type of a wedge (triangular prism).
VTK_WEDGE = 13
#: PolyData cell topologies, in the order of Steps/CellOffsets' columns.
TOPOLOGIES = ("Vertices", "Lines", "Polygons", "Strips")
#: VTKHDF versions written: the oldest that holds what the file uses.
VERSION_POLYGONS = (2, 0)   # temporal PolyData
VERSION_PRISMS = (2, 0)     # temporal UnstructuredGrid
VERSION_STATIC = (2, 0)     # the land


class _Appender:
    """Resizable 1-D or (n, c) datasets of a group that grow by appending."""

    def __init__(self, group: h5py.Group):
        self.g = group

    def add(self, name: str, values: Any, dtype: str | None = None) -> None:
        v = np.asarray(values, dtype=dtype)
        if name not in self.g:
            shape = (0, *v.shape[1:])
            chunk = (min(1 << 16, max(1024, 4 * len(v))), *v.shape[1:])
            self.g.create_dataset(name, shape=shape, maxshape=(None, *v.shape[1:]),
                                  dtype=v.dtype, chunks=chunk)
        d = self.g[name]
        n = d.shape[0]
        d.resize((n + len(v), *v.shape[1:]))
        if len(v):
            d[n:] = v


def _header(g: h5py.Group, kind: str, version: tuple[int, int]) -> None:
    g.attrs["Version"] = np.array(version, dtype=np.int64)
    g.attrs["Type"] = np.bytes_(kind)  # fixed-length ASCII, as VTK's writer has it


#: Cell data written per floe: name -> (units, long name).
CELL_DATA = {
    "thickness": ("m", "floe thickness (the ridged ice's where the run writes it)"),
    "area": ("m2", "floe footprint area"),
    "velocity": ("m s-1", "centroid velocity (u, v, 0)"),
    "speed": ("m s-1", "centroid speed |(u, v)|"),
    "omega": ("rad s-1", "angular velocity, counter-clockwise"),
    "theta": ("rad", "heading, counter-clockwise"),
    "gid": ("1", "global floe id (row of the pdem file's floe arrays)"),
    "floe_id": ("1", "parent floe (the pieces of one concave floe share it)"),
    "broken_bonds": ("1", "bonds of the floe failed by this snapshot"),
    "intact_bonds": ("1", "bonds of the floe still holding at this snapshot"),
    "ridges": ("1", "ridges of the floe at this snapshot"),
}


def _cell_values(st: dict[str, np.ndarray], keep: np.ndarray) -> dict[str, np.ndarray]:
    u = st["u"][keep]
    out = {"velocity": np.stack([u, st["v"][keep], np.zeros_like(u)], axis=1)}
    for name in CELL_DATA:
        if name in st:
            out[name] = st[name][keep]
    return out


def _polygons_step(out: _Appender, run: Snapshots, st, keep, keep_v, starts) -> None:
    wx, wy = run.world(st, keep_v)
    nv, nc = len(wx), len(keep)
    out.add("NumberOfPoints", [nv], "i8")
    out.add("Points", np.stack([wx, wy, np.zeros(nv)], axis=1), "f8")
    for topo in TOPOLOGIES:
        poly = topo == "Polygons"
        out.add(f"{topo}/NumberOfCells", [nc if poly else 0], "i8")
        out.add(f"{topo}/NumberOfConnectivityIds", [nv if poly else 0], "i8")
        out.add(f"{topo}/Offsets", np.append(starts, nv) if poly else [0], "i8")
        out.add(f"{topo}/Connectivity", np.arange(nv) if poly else [], "i8")


def _prisms_step(out: _Appender, run: Snapshots, st, keep, keep_v, starts) -> np.ndarray:
    """Each floe's prism cut into n - 2 wedges fanned from its first vertex; returns the
    floe (0..len(keep)-1) of every wedge."""
    wx, wy = run.world(st, keep_v)
    nv, nc = len(wx), len(keep)
    n = run.counts[keep]
    loc = run.local[keep_v]                       # vertex index within its floe
    cell = np.repeat(np.arange(nc), n)            # floe (0..nc-1) of each kept vertex
    s2 = 2 * starts[cell]                         # first point of the vertex's prism
    pts = np.empty((2 * nv, 3))
    pts[s2 + loc] = np.stack([wx, wy, np.zeros(nv)], axis=1)                    # z = 0
    pts[s2 + n[cell] + loc] = np.stack([wx, wy, st["thickness"][keep][cell]], axis=1)
    m = n - 2
    floe = np.repeat(np.arange(nc), m)            # floe of each wedge
    t = np.arange(len(floe)) - np.repeat(np.cumsum(m) - m, m) + 1   # 1..n-2 within it
    base, top = 2 * starts[floe], 2 * starts[floe] + n[floe]
    # VTK_WEDGE: (0, 1, 2) the bottom triangle, its normal (right-hand rule) toward the
    # top triangle (3, 4, 5) above it (vtkMeshQuality's volume is positive so)
    conn = np.stack([base, base + t, base + t + 1, top, top + t, top + t + 1], axis=1)
    out.add("NumberOfPoints", [2 * nv], "i8")
    out.add("NumberOfCells", [len(floe)], "i8")
    out.add("NumberOfConnectivityIds", [conn.size], "i8")
    out.add("Points", pts, "f8")
    out.add("Types", np.full(len(floe), VTK_WEDGE), "u1")
    out.add("Connectivity", conn.ravel(), "i8")
    out.add("Offsets", 6 * np.arange(len(floe) + 1), "i8")
    return floe


def land_path(out_path: str | os.PathLike) -> Path:
    """Where convert writes the land beside a VTKHDF file: ``<stem>_land<suffix>``."""
    out = Path(out_path)
    return out.with_name(f"{out.stem}_land{out.suffix}")


@contextlib.contextmanager
def _partial(path: Path) -> Iterator[h5py.File]:
    """An HDF5 file written as ``<path>.partial``, moved onto path when complete and
    removed if writing fails."""
    tmp = path.with_name(path.name + ".partial")
    try:
        with h5py.File(tmp, "w", libver=("earliest", "v108")) as f:
            yield f
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    os.replace(tmp, path)


def _write_land(land: Any, path: Path, attrs: dict[str, Any]) -> None:
    xy = np.asarray(land.verts, dtype=np.float64)
    off = np.asarray(land.offsets, dtype=np.int64)
    nv, nc = len(xy), len(off) - 1
    with _partial(path) as f:
        f.attrs.update(attrs)
        g = f.create_group("VTKHDF")
        _header(g, "PolyData", VERSION_STATIC)
        g["NumberOfPoints"] = np.array([nv], dtype=np.int64)
        g["Points"] = np.stack([xy[:, 0], xy[:, 1], np.zeros(nv)], axis=1)
        for topo in TOPOLOGIES:
            t = g.create_group(topo)
            poly = topo == "Polygons"
            t["NumberOfCells"] = np.array([nc if poly else 0], dtype=np.int64)
            t["NumberOfConnectivityIds"] = np.array([nv if poly else 0], dtype=np.int64)
            t["Offsets"] = off if poly else np.zeros(1, dtype=np.int64)
            t["Connectivity"] = np.arange(nv if poly else 0, dtype=np.int64)
        cd = g.create_group("CellData")
        cd["body"] = np.asarray(land.body, dtype=np.int64)
        cd["piece"] = np.arange(nc, dtype=np.int64)
        g.create_group("PointData")
        g.create_group("FieldData")


def convert(run_path: str | os.PathLike, out_path: str | os.PathLike | None = None, *,
            every: int = 1, prisms: bool = False) -> Path:
    """Convert a pdem output file into a VTKHDF file for ParaView; returns its path.

    out_path: default the run's path with suffix ``.vtkhdf``; an existing file there
    is replaced (written as ``<out>.partial`` and renamed when complete). every: take
    every N-th snapshot (the first always; N >= 1). prisms: floes as prisms of their
    thickness (n - 2 VTK_WEDGE cells each) instead of polygons at z = 0. With land, the
    land is written beside it (land_path(out)). Layout: module docstring,
    docs/visualisation.md.
    """
    return _convert(run_path, out_path, every, prisms)[0]


def _convert(run_path, out_path, every, prisms) -> tuple[Path, Path | None]:
    run_path = Path(run_path)
    out = Path(out_path) if out_path is not None else run_path.with_suffix(".vtkhdf")
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
        raise ValueError(f"every = {every!r}: must be an integer >= 1 (take every N-th "
                         f"snapshot of {run_path})")
    if out.resolve() == run_path.resolve():
        raise ValueError(f"{out}: the VTKHDF file would replace the run's own file "
                         f"{run_path}; give another output path")
    run = Snapshots(run_path)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        attrs = {"source": str(run_path),
                 "run_id": str(run.attrs.get("run_id", "")),
                 "pdem_version": str(run.attrs.get("pdem_version", ""))}
        _write_floes(run, out, range(0, len(run.time), every), prisms, attrs)
        land, written = run.land(), None
        if land is not None and land.n:
            written = land_path(out)
            _write_land(land, written, attrs)
    finally:
        run.close()
    return out, written


def _write_floes(run: Snapshots, out: Path, steps: range, prisms: bool,
                 attrs: dict[str, Any]) -> None:
    with _partial(out) as f:
        f.attrs.update(attrs)
        g = f.create_group("VTKHDF")
        _header(g, "UnstructuredGrid" if prisms else "PolyData",
                VERSION_PRISMS if prisms else VERSION_POLYGONS)
        g.create_group("PointData")
        g.create_group("FieldData")
        cd = g.create_group("CellData")
        app, cells = _Appender(g), _Appender(cd)
        tally = np.zeros((len(steps) + 1, 3), dtype=np.int64)  # points, cells, conn. ids
        for i, k in enumerate(steps):
            st = run.fields(k)
            present = run.present(st)
            keep = np.flatnonzero(present)
            keep_v = present[run.owner]
            starts = np.concatenate([[0], np.cumsum(run.counts[keep])[:-1]]).astype(np.int64)
            nv = int(keep_v.sum())
            values = _cell_values(st, keep)
            if prisms:
                floe = _prisms_step(app, run, st, keep, keep_v, starts)
                values = {name: v[floe] for name, v in values.items()}
                tally[i + 1] = tally[i] + (2 * nv, len(floe), 6 * len(floe))
            else:
                _polygons_step(app, run, st, keep, keep_v, starts)
                tally[i + 1] = tally[i] + (nv, len(keep), nv)
            for name, v in values.items():
                cells.add(name, v)
        for name in cd:
            cd[name].attrs.update(units=CELL_DATA[name][0], long_name=CELL_DATA[name][1])
        _steps(g, run.time[list(steps)], tally, prisms, list(cd))


def _steps(g: h5py.Group, times: np.ndarray, tally: np.ndarray, prisms: bool,
           names: list[str]) -> None:
    """The Steps group: step k reads part k from the offsets summed over steps < k."""
    n = len(times)
    s = g.create_group("Steps")
    s.attrs["NSteps"] = np.int64(n)
    s["Values"] = np.asarray(times, dtype=np.float64)
    s["PartOffsets"] = np.arange(n, dtype=np.int64)
    s["NumberOfParts"] = np.ones(n, dtype=np.int64)
    before = tally[:-1]
    s["PointOffsets"] = before[:, 0]
    if prisms:
        s["CellOffsets"] = before[:, 1]
        s["ConnectivityIdOffsets"] = before[:, 2]
    else:
        zero = np.zeros(n, dtype=np.int64)
        s["CellOffsets"] = np.stack([zero, zero, before[:, 1], zero], axis=1)
        s["ConnectivityIdOffsets"] = np.stack([zero, zero, before[:, 2], zero], axis=1)
    cdo = s.create_group("CellDataOffsets")
    for name in names:
        cdo[name] = before[:, 1]
    s.create_group("PointDataOffsets")
    s.create_group("FieldDataOffsets")


def main(argv: list[str] | None = None) -> int:
    """``pdem vtk RUN.h5 [-o OUT.vtkhdf] [--every N] [--prisms]``: convert a run for
    ParaView. Exit status 0, or 2 with one line on stderr for a bad file or option."""
    p = argparse.ArgumentParser(
        prog="pdem vtk", description="Convert a pdem output file into a VTKHDF file for "
        "ParaView: the floes with their fields at every snapshot, the land beside it "
        "(docs/visualisation.md).")
    p.add_argument("run", metavar="RUN.h5", help="pdem output file")
    p.add_argument("-o", "--output", metavar="OUT.vtkhdf",
                   help="VTKHDF file to write (default: RUN.vtkhdf; replaced if it exists)")
    p.add_argument("--every", type=int, default=1, metavar="N",
                   help="take every N-th snapshot (default 1)")
    p.add_argument("--prisms", action="store_true",
                   help="floes as prisms of their thickness instead of polygons at z = 0")
    args = p.parse_args(argv)
    try:
        written = _convert(args.run, args.output, args.every, args.prisms)
    except (OSError, ValueError) as e:
        print(f"pdem vtk: {e}", file=sys.stderr)
        return 2
    for path in written:
        if path is not None:
            print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
