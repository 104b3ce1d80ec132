"""The run's HDF5 output file: one writer for 1 or many ranks, and xarray readers.

Layout (see docs/output.md): ``/floe`` static data of shape (n_floes,) and the
body-frame polygons in CSR form, ``/snapshot`` floe states (T, n_floes), and
``/diagnostics`` time series (T_d,). Everything is indexed by global floe id,
so the file does not depend on the number of ranks that wrote it. On P > 1
ranks the file is opened with h5py's ``mpio`` driver: dataset creation and
resizing are collective, and each rank writes only the floes it owns.

The writer works on ``<path>.partial`` and renames it onto ``path`` in
``close()``, so a crash or a kill never damages an earlier file at ``path``.
"""

from __future__ import annotations

import os
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import xarray as xr
from h5py import h5d, h5ds, h5fd, h5p, h5s

from pdem.cf import DEFAULT_START_DATE, NOT_A_VARIABLE, grid_mapping, time_attrs, time_units
from pdem.fields import RIDGED, STATE, STATIC, by_name
from pdem.units import UNITS

__all__ = ["DIAGNOSTIC_UNITS", "FORMAT", "OutputFile", "centroid_lonlat", "is_dimension",
           "open_bonds", "open_diagnostics", "open_land", "open_output", "open_table",
           "read_land", "table_at"]

#: Value of the root attribute ``format``.
FORMAT = "pdem-output-1"

#: Units of known diagnostics series (pdem.units.UNITS, also pdem.diagnostics.UNITS);
#: other names get "1" unless the writer is told.
DIAGNOSTIC_UNITS = UNITS

# dataset name -> (units, long_name) of /floe and /snapshot: pdem.fields.FLOE_ARRAYS
_STATE_ARRAYS = tuple(by_name(n) for n in STATE)
_STATIC = {a.stored: (a.units, a.long_name) for a in STATIC}
_STATE = {a.name: (a.units, a.long_name) for a in _STATE_ARRAYS}
# dataset name -> dtype of those (int64 or float64)
_DTYPE = {a.stored: a.dtype for a in (*STATIC, *_STATE_ARRAYS)}
_CSR = {
    "vertex_offset": ("1", "index of each floe's first vertex in vertex_xy"),
    "vertex_xy": ("m", "polygon vertex relative to the centroid, body frame"),
}
# CF standard names (only where CF has one that means the same)
_STANDARD_NAMES = {
    "snapshot": {**{a.name: a.standard_name for a in _STATE_ARRAYS if a.standard_name},
                 **{a.ridged: a.standard_name for a in RIDGED if a.standard_name},
                 "lon": "longitude", "lat": "latitude"},
    "floe": {a.stored: a.standard_name for a in STATIC if a.standard_name},
    "diagnostics": {"ice_volume": "sea_ice_volume"},
}
_GID = by_name("gid")  # the floe dimension's coordinate
_LONLAT = {"lon": ("degrees_east", "centroid longitude (WGS 84)"),
           "lat": ("degrees_north", "centroid latitude (WGS 84)")}
#: Root attribute ``comment``: where the data are (the root group holds none).
COMMENT = ("pdem output (docs/output.md): floe states in group /snapshot, static floe data "
           "in /floe, time series in /diagnostics; open one group with xarray: "
           "xarray.open_dataset(path, group=\"snapshot\")")
# netCDF dimensions of each dataset, by group and name (None: any other name); groups
# not named here are tables (with row_size) or per-floe values (write_floe_values)
_DIMS = {
    "floe": {"vertex_offset": ("floe_offset",), "vertex_xy": ("vertex", "xy"), None: ("floe",)},
    "snapshot": {"time": ("time",), None: ("time", "floe")},
    "diagnostics": {None: ("time",)},
    "bond": {"vertex_x": ("vertex",), "vertex_y": ("vertex",), None: ("bond",)},
    "land": {"piece_offset": ("piece_offset",), "vertex_x": ("vertex",),
             "vertex_y": ("vertex",), None: ("piece",)},
}
_TABLE_DIMS = {"time": ("time",), "row_size": ("time",), None: ("row",)}
#: /snapshot series of breakable floes (pdem.grains): the floe of each grain
FLOE_LABEL = "floe_id"
_VALUE_DIMS = {None: ("floe",)}
# attributes of HDF5 dimension scales and of netCDF-C's bookkeeping: not copied on a
# restart (object references into the old file), not shown by the readers
_SCALE_ATTRS = frozenset({"CLASS", "NAME", "DIMENSION_LIST", "REFERENCE_LIST",
                          "_Netcdf4Dimid", "_Netcdf4Coordinates"})
_LIBVER = ("v108", "v108")  # readable by HDF5 >= 1.8; allows attributes > 64 KiB
_MAX_RUNS = 1000  # a union of k hyperslabs costs O(k^2) in HDF5 1.10: beyond, a point list


def _early() -> h5p.PropDCID:
    """Dataset creation properties with early allocation: chunks are allocated when a
    dataset is created or resized, as parallel HDF5 does, so a file written by one
    process can be appended to collectively by many (a restart on more ranks; HDF5
    1.10 fails collective writes into incrementally allocated chunks)."""
    dcpl = h5p.create(h5p.DATASET_CREATE)
    dcpl.set_alloc_time(h5d.ALLOC_TIME_EARLY)
    return dcpl


def _label(obj: Any, units: str, long_name: str) -> None:
    obj.attrs["units"] = units
    obj.attrs["long_name"] = long_name
    group, name = obj.parent.name.strip("/"), obj.name.rsplit("/", 1)[-1]
    standard = _STANDARD_NAMES.get(group, {}).get(name)
    if standard:
        obj.attrs["standard_name"] = standard


def _is_scale(d: h5py.Dataset) -> bool:
    return bool(h5ds.is_scale(d.id))


def is_dimension(d: Any) -> bool:
    """True for a dataset that only names a netCDF dimension (no data of its own)."""
    if not isinstance(d, h5py.Dataset) or not _is_scale(d):
        return False
    name = d.attrs.get("NAME", b"")
    return (name.decode() if isinstance(name, bytes) else str(name)).startswith(NOT_A_VARIABLE)


def _dims_of(group: h5py.Group, name: str, ndim: int) -> tuple[str, ...] | None:
    """The netCDF dimensions of dataset ``name`` of ``group`` (None: not pdem's)."""
    if ndim == 0:
        return ()
    rules = _DIMS.get(group.name.strip("/"))
    if rules is None:
        rules = _TABLE_DIMS if "row_size" in group else _VALUE_DIMS if "value" in group else {}
    dims = rules.get(name, rules.get(None))
    return dims if dims is not None and len(dims) == ndim else None


def _runs(gid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First id and length of each run of consecutive ids in the increasing ``gid``."""
    first = np.flatnonzero(np.diff(gid, prepend=-2) != 1)
    return gid[first], np.diff(np.append(first, len(gid)))


def _select(space: h5s.SpaceID, row: tuple[int, ...], start: np.ndarray, count: np.ndarray,
            width: int | None) -> None:
    """Select the runs [start, start+count) of the floe axis, at the leading index ``row``
    (a snapshot) or over a trailing axis of length ``width`` (the vertex xy pairs)."""
    lead = (row, (1,) * len(row))  # start and count before the floe axis
    tail = ((), ()) if width is None else ((0,), (width,))  # and after it
    if len(start) == 0:
        space.select_none()
    elif len(start) <= _MAX_RUNS:
        for i, (a, c) in enumerate(zip(start.tolist(), count.tolist(), strict=True)):
            space.select_hyperslab((*lead[0], a, *tail[0]), (*lead[1], c, *tail[1]),
                                   op=h5s.SELECT_OR if i else h5s.SELECT_SET)
    else:  # points in the order of the data (C order)
        idx = np.repeat(start - np.cumsum(count) + count, count) + np.arange(count.sum())
        cols = [np.full(len(idx), r) for r in row] + [idx]
        if width is not None:
            cols = [np.repeat(c, width) for c in cols] + [np.tile(np.arange(width), len(idx))]
        space.select_elements(np.stack(cols, axis=1).astype(np.uint64))


class OutputFile:
    """Writer of one run's output file, collective over ``comm`` (a context manager).

    path: the final file; data go to ``<path>.partial`` until ``close()``.
    n_floes: total number of floes (global ids 0..n_floes-1). comm: an mpi4py
    communicator (None: this process alone). overwrite: allow replacing an
    existing ``path`` (kept intact until ``close()``). attrs: root attributes
    (e.g. ``config`` TOML text, ``pdem_version``, ``driver``); identical on all
    ranks. units: units of diagnostics series beyond ``DIAGNOSTIC_UNITS``.
    start_date: ISO 8601 date and time of t = 0 (``geo.start_date``): the CF units of
    every ``time`` coordinate are ``seconds since`` it. plane: the run's model plane
    (pdem.geo.ModelPlane) or None: with a plane, /snapshot gets the CF grid mapping
    ``crs`` and the centroids' ``lon``, ``lat`` (deg) at every snapshot.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        n_floes: int,
        comm: Any = None,
        overwrite: bool = False,
        attrs: dict[str, Any] | None = None,
        units: dict[str, str] | None = None,
        resume_at: float | None = None,
        start_date: str = DEFAULT_START_DATE,
        plane: Any = None,
    ) -> None:
        self.path = Path(path)
        self.partial = self.path.with_name(self.path.name + ".partial")
        self.n_floes = int(n_floes)
        if self.n_floes < 1 or self.n_floes != n_floes:
            raise ValueError(f"n_floes must be a positive integer, got {n_floes!r}")
        self.comm = comm
        self.size = 1 if comm is None else comm.Get_size()
        self.rank = 0 if comm is None else comm.Get_rank()
        self.units = {**DIAGNOSTIC_UNITS, **(units or {})}
        self._diag: dict[str, h5py.Dataset] | None = None
        self._static_written = False
        self._f: h5py.File | None = None
        self._dxpl = None  # collective transfers on many ranks
        self.start_date = str(start_date)
        self.time_units = time_units(self.start_date)  # ValueError for a bad date
        self.plane = plane
        self._grid_mapping = None if plane is None else grid_mapping(plane)

        if self.size > 1 and not h5py.get_config().mpi:  # pdem.installs.SerialH5pyError
            from pdem.installs import check_parallel_h5py

            check_parallel_h5py(self.size, self.path)
        if resume_at is not None:
            self._resume(float(resume_at))
            return
        # rank 0 decides, every rank acts on the same decision before anything is opened
        exists = self.path.exists() if self.rank == 0 else None
        created = datetime.now(UTC).isoformat(timespec="seconds") if self.rank == 0 else None
        if self.size > 1:
            exists, created, attrs = comm.bcast((exists, created, attrs), root=0)
        if exists and not overwrite:
            raise FileExistsError(f"{self.path} exists; pass --overwrite to replace it")
        if self.rank == 0:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.size > 1:
            comm.Barrier()
            f = h5py.File(self.partial, "w", driver="mpio", comm=comm, libver=_LIBVER)
            self._dxpl = h5p.create(h5p.DATASET_XFER)
            self._dxpl.set_dxpl_mpio(h5fd.MPIO_COLLECTIVE)
        else:
            f = h5py.File(self.partial, "w", libver=_LIBVER)
        self._f = f

        f.attrs["comment"] = COMMENT  # the caller's attrs may replace it
        for key, value in (attrs or {}).items():
            f.attrs[key] = value
        f.attrs.update(format=FORMAT, Conventions="CF-1.10", n_ranks=self.size,
                       n_floes=self.n_floes, created=created)
        f.create_group("floe")
        f.create_group("diagnostics")
        snap = f.create_group("snapshot")
        t = snap.create_dataset("time", shape=(0,), maxshape=(None,), chunks=(1024,), dtype="f8",
                                dcpl=_early())
        self._label_time(t)
        for name, (unit, long_name) in _STATE.items():
            self._series(snap, name, 0, unit, long_name)
        if self.plane is not None:
            for name, (unit, long_name) in _LONLAT.items():
                self._series(snap, name, 0, unit, long_name)
        self._georeference(snap)
        self._dimensions(snap)
        self.flush()

    def _label_time(self, d: h5py.Dataset, long_name: str = "model time") -> None:
        """CF time coordinate attributes (seconds since start_date) on d."""
        d.attrs.update(time_attrs(self.start_date, long_name))

    def _series(self, snap: h5py.Group, name: str, k: int, unit: str, long_name: str) -> None:
        """A new (k, n_floes) float64 series of /snapshot (NaN until written)."""
        n = self.n_floes
        d = snap.create_dataset(name, shape=(k, n), maxshape=(None, n),
                                chunks=(1, min(n, 1 << 20)), dtype="f8", fillvalue=np.nan,
                                dcpl=_early())
        _label(d, unit, long_name)

    def _georeference(self, snap: h5py.Group) -> None:
        """With a plane: the CF grid mapping variable /snapshot/crs, and the attributes
        grid_mapping (and coordinates, where lon/lat are written) on the floe series."""
        if self._grid_mapping is not None and "crs" not in snap:
            snap.create_dataset("crs", shape=(), dtype="i4").attrs.update(self._grid_mapping)
        if "crs" not in snap:
            return
        for name, d in snap.items():
            if d.ndim == 2 and name not in _LONLAT:
                d.attrs["grid_mapping"] = "crs"
                if all(c in snap for c in _LONLAT):
                    d.attrs["coordinates"] = " ".join(_LONLAT)

    def _dimensions(self, group: h5py.Group) -> None:
        """Attach netCDF dimensions (HDF5 dimension scales) to the datasets of ``group``
        that lack them (collective: the same calls on every rank). A 1-D dataset named
        as its dimension (``time``) is the coordinate variable; any other dimension is
        a dataset of that name holding no data (NAME = NOT_A_VARIABLE + length, as
        netCDF-C writes them), unlimited when the dataset's axis is."""
        plan = {}
        for name in list(group):
            d = group[name]
            if not isinstance(d, h5py.Dataset) or _is_scale(d):
                continue
            dims = _dims_of(group, name, d.ndim)
            if dims == (name,):
                d.make_scale(name)
            elif dims:
                plan[name] = dims
        for name, dims in plan.items():
            d = group[name]
            for i, dim in enumerate(dims):
                if len(d.dims[i]):
                    continue
                scale = group.get(dim)
                if scale is None:
                    unlimited = d.maxshape[i] is None
                    kw = dict(maxshape=(None,), chunks=(4096,), dcpl=_early()) if unlimited \
                        else {}
                    scale = group.create_dataset(dim, shape=(d.shape[i],), dtype="f4", **kw)
                    scale.make_scale(f"{NOT_A_VARIABLE}{d.shape[i]:10d}")
                d.dims[i].attach_scale(scale)

    def _resume(self, t: float) -> None:
        """Reopen the run's file to append after model time t (a restart).

        The source is the ``.partial`` of the interrupted run, else the finished file
        at ``path``. Its content up to t (records written after the checkpoint are
        dropped) is copied into a new ``.partial`` created collectively by this run's
        ranks, as a new file is: appending in place would need the file to have been
        created by as many ranks (HDF5 1.10 hangs or fails when several ranks write
        into a file one process made). ``path`` is untouched until close()."""
        src_name = self.path.with_name(self.path.name + ".resume")
        ok = None
        if self.rank == 0:
            # a .resume left by a restart killed while copying is the complete source
            ok = True
            if src_name.exists():
                pass
            elif self.partial.exists():
                os.replace(self.partial, src_name)
            elif self.path.exists():
                import shutil

                shutil.copyfile(self.path, src_name)
            else:
                ok = False
        if self.size > 1:
            ok = self.comm.bcast(ok, root=0)
        if not ok:
            raise FileNotFoundError(f"restart: neither {self.partial} nor {self.path} exists "
                                    f"to append to")
        limit = t * (1 + 1e-12)
        with h5py.File(src_name, "r", locking=False) as src:
            if src.attrs.get("format") != FORMAT:
                raise ValueError(f"{src_name}: format {src.attrs.get('format')!r}, expected "
                                 f"{FORMAT!r}")
            keep = {}  # dataset path -> rows kept along its first axis
            snap_k = int(np.searchsorted(src["snapshot/time"][...], limit, side="right"))
            for name in src["snapshot"]:  # the state and any extra series (ice_thickness)
                keep[f"snapshot/{name}"] = snap_k
            if "time" in src["diagnostics"]:
                kd = int(np.searchsorted(src["diagnostics/time"][...], limit, side="right"))
                for name in src["diagnostics"]:
                    keep[f"diagnostics/{name}"] = kd
            for name, grp in src.items():
                if isinstance(grp, h5py.Group) and "row_size" in grp and "time" in grp:
                    kt = int(np.searchsorted(grp["time"][...], limit, side="right"))
                    rows = int(grp["row_size"][:kt].sum())
                    for col in grp:
                        keep[f"{name}/{col}"] = kt if col in ("time", "row_size") else rows
            if self.size > 1:
                self.comm.Barrier()
                f = h5py.File(self.partial, "w", driver="mpio", comm=self.comm, libver=_LIBVER)
                self._dxpl = h5p.create(h5p.DATASET_XFER)
                self._dxpl.set_dxpl_mpio(h5fd.MPIO_COLLECTIVE)
            else:
                f = h5py.File(self.partial, "w", libver=_LIBVER)
            self._f = f
            f.attrs.update(dict(src.attrs))
            f.attrs["n_ranks"] = self.size

            def copy(name, obj):
                if isinstance(obj, h5py.Group):
                    f.require_group(name).attrs.update(dict(obj.attrs))
                    return
                if is_dimension(obj):  # made anew below, with the kept length
                    return
                rows = keep.get(name) if obj.ndim else None
                shape = obj.shape if rows is None else (rows, *obj.shape[1:])
                kw = {}
                if obj.chunks is not None:
                    kw = dict(chunks=obj.chunks, maxshape=obj.maxshape, dcpl=_early())
                fill = obj.fillvalue if obj.dtype.kind == "f" else None
                d = f.create_dataset(name, shape=shape, dtype=obj.dtype, fillvalue=fill, **kw)
                # scale attributes hold references into the source file: made anew below
                d.attrs.update({k: v for k, v in obj.attrs.items() if k not in _SCALE_ATTRS})
                if d.size:
                    self._put_whole(d, obj[: shape[0]] if shape else obj[()])

            src.visititems(copy)
        # the netCDF side, as a new file gets it (also for a source written before it)
        for name in list(f):
            g = f[name]
            if isinstance(g, h5py.Group):
                t = g.get("time")
                if isinstance(t, h5py.Dataset) and t.ndim == 1:
                    self._label_time(t, str(t.attrs.get("long_name", "model time")))
                if name == "snapshot":
                    self._georeference(g)
                self._dimensions(g)
        self.flush()  # the new .partial is complete before its source goes
        if self.size > 1:
            self.comm.Barrier()
        if self.rank == 0:
            src_name.unlink()
        g = f["diagnostics"]
        self._diag = {name: g[name] for name in g} if "time" in g else None
        self._static_written = True
        self.flush()

    def _put_whole(self, dset: h5py.Dataset, data: np.ndarray) -> None:
        """Rank 0 writes all of dset from data (collective; the others write nothing)."""
        space = dset.id.get_space()
        data = np.ascontiguousarray(data, dtype=dset.dtype)
        if self.rank == 0:
            space.select_all()
            mem = h5s.create_simple(data.shape)
        else:
            space.select_none()
            mem = h5s.create_simple((1,))
            mem.select_none()
            data = np.zeros(1, dtype=dset.dtype)
        dset.id.write(mem, space, data, dxpl=self._dxpl)

    @property
    def _h5(self) -> h5py.File:
        if self._f is None:
            raise ValueError(f"{self.partial}: the output file is closed")
        return self._f

    # -- writing ---------------------------------------------------------------

    def _put(self, dset: h5py.Dataset, start: np.ndarray, count: np.ndarray, data: Any,
             row: tuple[int, ...] = (), width: int | None = None) -> None:
        """Write ``data`` (in order) to the runs [start, start+count) of dset's floe axis.

        Collective on many ranks: every rank calls it for the same datasets in the
        same order, a rank with nothing to write with empty runs.
        """
        space = dset.id.get_space()
        _select(space, row, start, count, width)
        data = np.ascontiguousarray(data, dtype=dset.dtype)
        mem = h5s.create_simple(data.shape if data.size else (1,))
        if not data.size:
            mem.select_none()
            data = np.zeros(1, dtype=dset.dtype)
        dset.id.write(mem, space, data, dxpl=self._dxpl)

    def _put_root(self, dset: h5py.Dataset, index: int, values: Any) -> None:
        """Rank 0 writes the 1-D ``values`` at dset[index:] (collective)."""
        values = np.atleast_1d(values)
        k = int(self.rank == 0)
        start, count = np.array([index])[:k], np.array([len(values)])[:k]
        self._put(dset, start, count, values[: k * len(values)])

    def _check_gid(self, gid: Any) -> np.ndarray:
        gid = np.asarray(gid, dtype=np.int64)
        if gid.ndim != 1:
            raise ValueError(f"gid must be 1-D, got shape {gid.shape}")
        if len(gid) and (gid[0] < 0 or gid[-1] >= self.n_floes or np.any(np.diff(gid) <= 0)):
            raise ValueError(f"gid must be strictly increasing in [0, {self.n_floes}), "
                             f"got {gid.min()}..{gid.max()} (n={len(gid)})")
        return gid

    def _per_floe(self, gid: np.ndarray, **arrays: Any) -> dict[str, np.ndarray]:
        out = {}
        for name, a in arrays.items():
            a = np.ascontiguousarray(a, dtype=_DTYPE.get(name, np.float64))
            if a.shape != gid.shape:
                raise ValueError(f"{name} must have shape {gid.shape} like gid, got {a.shape}")
            out[name] = a
        return out

    def write_static(
        self,
        gid: Any,
        h: Any,
        area: Any,
        mass: Any,
        inertia: Any,
        offsets: Any,
        body_verts: Any,
        floe_id: Any,
        removed: Any = None,
    ) -> None:
        """Write the owned floes' static data, once (collective).

        gid: this rank's global ids, increasing; h: thickness (m); area (m2);
        mass (kg); inertia (kg m2); offsets (len(gid)+1,) and body_verts (V, 2) (m):
        CSR polygons relative to the centroid; floe_id: parent floe (int64).
        Every gid 0..n_floes-1 must be owned by exactly one rank, except the gids of
        `removed` (the same on every rank: floes the run no longer has, pdem.thermo),
        owned by none: their rows read NaN (floe_id -1) and have no vertices.
        """
        if self._static_written:
            raise RuntimeError(f"{self.partial}: write_static was already called")
        gid = self._check_gid(gid)
        given = {"h": h, "area": area, "mass": mass, "inertia": inertia, "floe_id": floe_id}
        a = self._per_floe(gid, **{f.stored: given[f.name] for f in STATIC})
        offsets = np.asarray(offsets, dtype=np.int64)
        body_verts = np.ascontiguousarray(body_verts, dtype=np.float64).reshape(-1, 2)
        if offsets.shape != (len(gid) + 1,) or offsets[0] != 0 or offsets[-1] != len(body_verts):
            raise ValueError(f"offsets must have shape ({len(gid) + 1},), start at 0 and end "
                             f"at len(body_verts) = {len(body_verts)}")
        # row 0: vertices per gid, row 1: owners per gid, summed over ranks
        table = np.zeros((2, self.n_floes), dtype=np.int64)
        table[0, gid] = np.diff(offsets)
        table[1, gid] = 1
        if self.size > 1:
            from mpi4py import MPI

            self.comm.Allreduce(MPI.IN_PLACE, table, op=MPI.SUM)
        gone = np.zeros(0, dtype=np.int64) if removed is None else \
            np.asarray(removed, dtype=np.int64)
        table[1, gone] += 1  # a removed floe counts as owned once (by no rank)
        bad = np.flatnonzero(table[1] != 1)
        if len(bad):
            raise ValueError(f"write_static: {len(bad)} floe ids are owned by no rank or by "
                             f"several (first: gid {bad[0]}, {table[1, bad[0]]} owners)")
        voff = np.concatenate(([0], np.cumsum(table[0])))

        g = self._h5["floe"]
        dsets = {}
        for name, (unit, long_name) in _STATIC.items():
            fill = {}  # removed floes' rows are never written: NaN, or -1 for ids
            if len(gone):
                fill = {"fillvalue": -1 if a[name].dtype.kind == "i" else np.nan}
            dsets[name] = g.create_dataset(name, shape=(self.n_floes,), dtype=a[name].dtype,
                                           **fill)
            _label(dsets[name], unit, long_name)
        off = g.create_dataset("vertex_offset", shape=voff.shape, dtype="i8")
        xy = g.create_dataset("vertex_xy", shape=(int(voff[-1]), 2), dtype="f8")
        _label(off, *_CSR["vertex_offset"])
        _label(xy, *_CSR["vertex_xy"])
        self._dimensions(g)
        self._put_root(off, 0, voff)  # identical on every rank
        start, count = _runs(gid)
        for name, d in dsets.items():
            self._put(d, start, count, a[name])
        rows, n_rows = voff[start], voff[start + count] - voff[start]
        self._put(xy, rows[n_rows > 0], n_rows[n_rows > 0], body_verts, width=2)
        self._static_written = True
        self.flush()

    def write_floe_values(self, name: str, gid: Any, values: Any, units: str = "1",
                          long_name: str = "") -> None:
        """Write one float64 value per owned floe to /<name>/value (collective, once)."""
        gid = self._check_gid(gid)
        a = self._per_floe(gid, value=values)["value"]
        g = self._h5.create_group(name)
        d = g.create_dataset("value", shape=(self.n_floes,), dtype="f8", fillvalue=np.nan)
        _label(d, units, long_name or name.replace("_", " "))
        self._dimensions(g)
        start, count = _runs(gid)
        self._put(d, start, count, a)
        self.flush()

    def write_snapshot(
        self, time: float, gid: Any, x: Any, y: Any, theta: Any, u: Any, v: Any, omega: Any,
        extra: dict[str, tuple[Any, str, str]] | None = None,
    ) -> None:
        """Append one snapshot of the owned floes (collective), then flush.

        time: model time (s; rank 0's value is written); gid: this rank's global
        ids, increasing; x, y (m); theta (rad); u, v (m s-1); omega (rad s-1);
        extra: more per-floe series, name -> (values, units, long_name) (the same
        names on every rank and at every snapshot; e.g. ice_thickness when ridged ice
        changes it). Floes no rank writes read back as NaN.
        """
        gid = self._check_gid(gid)
        extra = extra or {}
        a = self._per_floe(gid, x=x, y=y, theta=theta, u=u, v=v, omega=omega,
                           **{k: e[0] for k, e in extra.items()})
        snap = self._h5["snapshot"]
        k = snap["time"].shape[0]
        snap["time"].resize((k + 1,))
        self._put_root(snap["time"], k, float(time))
        start, count = _runs(gid)
        n = self.n_floes
        series = {n_: (u, ln) for n_, (_, u, ln) in extra.items()}
        if self.plane is not None:  # the centroids' longitude and latitude (deg)
            a["lon"], a["lat"] = (np.asarray(c, dtype=np.float64)
                                  for c in self.plane.to_lonlat(a["x"], a["y"]))
            series |= _LONLAT
        new = [name for name in series if name not in snap]
        for name in new:  # NaN in the snapshots before this one
            self._series(snap, name, k, *series[name])
        if new:
            self._georeference(snap)
            self._dimensions(snap)
        # every series grows (one not given now reads NaN): all share the time dimension
        for name in [m for m, d in snap.items() if d.ndim == 2]:
            snap[name].resize((k + 1, n))
            if name in a:
                self._put(snap[name], start, count, a[name], row=(k,))
        self.flush()

    def write_diagnostics(self, record: dict[str, float | int]) -> None:
        """Append one row of global diagnostics (collective; rank 0 writes).

        record: name -> value, identical on all ranks, with the model time
        ``time`` (s) among them. The first call fixes the names and dtypes
        (int64 for integers, float64 otherwise); later calls must give the same names.
        """
        if "time" not in record:
            raise ValueError(f"{self.partial}: a diagnostics record needs 'time' (s), "
                             f"got {sorted(record)}")
        g = self._h5["diagnostics"]
        if self._diag is None:
            self._diag = {}
            for name, value in record.items():
                integer = isinstance(value, int | np.integer)
                d = g.create_dataset(name, shape=(0,), maxshape=(None,),
                                     dcpl=_early(), chunks=(1024,),
                                     dtype="i8" if integer else "f8")
                _label(d, self.units.get(name, "1"), name.replace("_", " "))
                self._diag[name] = d
            self._label_time(g["time"])
            self._dimensions(g)
        if set(record) != set(self._diag):
            missing = sorted(set(self._diag) - set(record))
            extra = sorted(set(record) - set(self._diag))
            raise ValueError(f"{self.partial}: diagnostics names differ from the first record's: "
                             f"missing {missing}, unexpected {extra}")
        for name, d in self._diag.items():
            if d.dtype.kind == "i" and not isinstance(record[name], int | np.integer):
                raise TypeError(f"diagnostics {name!r} is an integer series, got {record[name]!r}")
        k = self._diag["time"].shape[0]
        for name, d in self._diag.items():
            d.resize((k + 1,))
            self._put_root(d, k, record[name])

    def write_bonds(self, network: Any) -> None:
        """Write the frozen bonds once (collective; the network is the same on every
        rank, rank 0 writes): group /bond, one row per bond id."""
        from pdem.kernels import bonds as kb

        g = self._h5.create_group("bond")
        r = network.rows
        cols = {
            "gid_a": (network.gid_a, "1", "floe A (smaller global id)"),
            "gid_b": (network.gid_b, "1", "floe B"),
            "vertex_0": (r[:, kb.BV0].astype(np.int64), "1", "face end 0 (vertex id)"),
            "vertex_1": (r[:, kb.BV1].astype(np.int64), "1", "face end 1 (vertex id)"),
            "length": (r[:, kb.LENGTH], "m", "frozen face length"),
            "lever": (r[:, kb.LEVER], "m", "L: sum of centroid-to-face distances"),
            "thickness": (r[:, kb.THICK], "m", "bond thickness"),
            "strength": (r[:, kb.STRENGTH], "1", "strength factor on sigma_n and C"),
        }
        for k, name in enumerate(("a_x0", "a_y0", "a_x1", "a_y1")):
            cols[name] = (r[:, kb.AX0 + k], "m", "face end in floe A's body frame")
        for name, (values, unit, long_name) in cols.items():
            values = np.ascontiguousarray(values)
            d = g.create_dataset(name, shape=values.shape, dtype=values.dtype)
            _label(d, unit, long_name)
            if values.size:
                self._put_root(d, 0, values)
        xy = np.ascontiguousarray(network.vertex_xy)
        for k, name in enumerate(("vertex_x", "vertex_y")):
            d = g.create_dataset(name, shape=(len(xy),), dtype="f8")
            _label(d, "m", f"face end {name[-1]} at freezing")
            if len(xy):
                self._put_root(d, 0, xy[:, k])
        self._dimensions(g)
        self.flush()

    def write_land(self, land: Any) -> None:
        """Write the land pieces once (collective; the land is the same on every rank,
        rank 0 writes): group /land, piece_offset (pieces + 1), vertex_x, vertex_y
        (world, m), body (the land polygon of each piece); attributes source,
        max_piece_size (m), n_bodies and digest (pdem.land.Land.digest)."""
        g = self._h5.create_group("land")
        g.attrs.update(source=land.source, max_piece_size=float(land.max_piece_size),
                       n_bodies=int(land.n_bodies), digest=land.digest())
        cols = {
            "piece_offset": (land.offsets, "1", "index of each piece's first vertex"),
            "vertex_x": (land.verts[:, 0], "m", "land piece vertex x (world, CCW)"),
            "vertex_y": (land.verts[:, 1], "m", "land piece vertex y (world, CCW)"),
            "body": (land.body, "1", "land polygon (body) of each piece"),
        }
        for name, (values, unit, long_name) in cols.items():
            values = np.ascontiguousarray(values)
            d = g.create_dataset(name, shape=values.shape, dtype=values.dtype)
            _label(d, unit, long_name)
            if values.size:
                self._put_root(d, 0, values)
        self._dimensions(g)
        self.flush()

    def write_table(self, name: str, time: float, columns: dict[str, Any],
                    units: dict[str, str] | None = None) -> None:
        """Append one snapshot of a table (collective; every rank passes the same,
        already gathered rows; rank 0 writes), stored as a contiguous ragged array:
        /<name>/time and /<name>/row_size per snapshot, /<name>/<column> per row."""
        h = self._h5
        cols = {k: np.ascontiguousarray(v) for k, v in columns.items()}
        n = len(next(iter(cols.values()))) if cols else 0
        clash = sorted(set(cols) & {"time", "row_size", "row"})
        if clash:
            raise ValueError(f"{self.partial}: table {name!r}: column names {clash} are "
                             f"reserved (time, row_size, row)")
        if name not in h:
            g = h.create_group(name)
            for meta, dtype, unit in (("time", "f8", "s"), ("row_size", "i8", "1")):
                d = g.create_dataset(meta, shape=(0,), maxshape=(None,),
                                     dcpl=_early(), chunks=(256,),
                                     dtype=dtype)
                _label(d, unit, "snapshot time" if meta == "time" else "rows per snapshot")
            for col, v in cols.items():
                d = g.create_dataset(col, shape=(0,), maxshape=(None,),
                                     dcpl=_early(), chunks=(4096,),
                                     dtype="i8" if v.dtype.kind in "iu" else "f8")
                _label(d, (units or {}).get(col, "1"), col.replace("_", " "))
            self._label_time(g["time"], "snapshot time")
            self._dimensions(g)
        g = h[name]
        k = g["time"].shape[0]
        for meta, value in (("time", float(time)), ("row_size", n)):
            g[meta].resize((k + 1,))
            self._put_root(g[meta], k, value)
        start = int(g[next(iter(cols))].shape[0]) if cols else 0
        for col, v in cols.items():
            g[col].resize((start + n,))
            if n:
                self._put_root(g[col], start, v)
        if "row" in g:  # the row dimension's length follows its columns
            g["row"].resize((start + n,))
        self.flush()

    # -- breakable floes (issue 19; docs/lifecycle.md) ------------------------------

    def write_floe_labels(self, gid: Any, labels: Any) -> None:
        """The floe of every owned grain at the last snapshot (collective; after its
        write_snapshot): /snapshot/floe_id (time, floe) int64, the smallest global id
        of the grain's connected component of intact bonds (pdem.grains.floe_labels);
        -1 where no rank wrote. gid: this rank's global ids, increasing."""
        gid = self._check_gid(gid)
        labels = np.ascontiguousarray(labels, dtype=np.int64)
        if labels.shape != gid.shape:
            raise ValueError(f"labels must have shape {gid.shape} like gid, got {labels.shape}")
        snap = self._h5["snapshot"]
        k = snap["time"].shape[0]
        if k == 0:
            raise RuntimeError(f"{self.partial}: write_floe_labels before any write_snapshot")
        n = self.n_floes
        if FLOE_LABEL not in snap:
            d = snap.create_dataset(FLOE_LABEL, shape=(k, n), maxshape=(None, n),
                                    chunks=(1, min(n, 1 << 20)), dtype="i8", fillvalue=-1,
                                    dcpl=_early())
            _label(d, "1", "floe of the grain: smallest global id of its connected "
                   "component of intact bonds")
            self._georeference(snap)
            self._dimensions(snap)
        start, count = _runs(gid)
        self._put(snap[FLOE_LABEL], start, count, labels, row=(k - 1,))
        self.flush()

    # -- closing ---------------------------------------------------------------

    def flush(self) -> None:
        """Flush the file (collective): it is readable up to here if the run dies later."""
        self._h5.flush()

    def close(self) -> None:
        """Close the file (collective) and move ``<path>.partial`` onto ``path``."""
        if self._f is None:
            return
        self._f.close()
        self._f = None
        if self.size > 1:
            self.comm.Barrier()
        if self.rank == 0:
            with open(self.partial, "rb") as fh:
                os.fsync(fh.fileno())
            os.replace(self.partial, self.path)
        if self.size > 1:
            self.comm.Barrier()

    def __enter__(self) -> OutputFile:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        elif self._f is not None and (self.size == 1 or getattr(exc, "collective", False)):
            # every rank stopped at the same point (or one rank alone): close collectively
            # keep the earlier file at path and the .partial for inspection
            self._f.close()
            self._f = None
        # on many ranks a collective close could wait forever for a rank that did not
        # fail; the file stays open and the MPI abort that follows ends the job


# -- reading -------------------------------------------------------------------


def _open(path: str | os.PathLike, need: tuple[str, ...]) -> h5py.File:
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
    if not h5py.is_hdf5(path):
        raise ValueError(f"{path} is not a pdem output: not an HDF5 file")
    # no file lock: a running job's .partial can be looked at (as of its last flush)
    try:
        f = h5py.File(path, "r", locking=False)
    except OSError as e:  # open in this process already (xarray, say) with HDF5's lock
        if "locking" not in str(e):
            raise
        f = h5py.File(path, "r")
    missing = [f"dataset /{n}" for n in need if not isinstance(f.get(n), h5py.Dataset)]
    fmt = str(f.attrs.get("format", ""))
    if not fmt.startswith("pdem-output"):
        missing.insert(0, "root attribute format = 'pdem-output-*'")
    elif fmt != FORMAT:
        f.close()
        raise ValueError(f"{path}: output format {fmt!r}, this pdem reads {FORMAT!r} only "
                         f"(written by another pdem version; read it with that version)")
    if missing:
        f.close()
        raise ValueError(f"{path} is not a pdem output: missing {', '.join(missing)}")
    return f


def diagnostics_records(group: h5py.Group) -> list[dict]:
    """The rows of a file's ``/diagnostics`` group as records (dicts of int and float,
    as pdem.diagnostics.record makes them); [] before the first row."""
    if "time" not in group:
        return []
    cols = {k: group[k][...] for k in group if not is_dimension(group[k])}
    n = len(cols["time"])
    return [{k: (int(v[i]) if v.dtype.kind == "i" else float(v[i])) for k, v in cols.items()}
            for i in range(n)]


def _attrs(obj: Any) -> dict[str, Any]:
    return {k: v.decode() if isinstance(v, bytes) else v for k, v in obj.attrs.items()
            if k not in _SCALE_ATTRS}


def _var(dims: str | tuple[str, ...], d: h5py.Dataset) -> xr.Variable:
    return xr.Variable(dims, d[()], attrs=_attrs(d))


def open_output(path: str | os.PathLike) -> xr.Dataset:
    """The floe states and static data of an output file, loaded into memory.

    Dims ``time`` (coordinate, s since geo.start_date, not decoded: its ``units``
    say from when), ``floe`` (coordinate: global id), ``vertex`` and ``floe_offset``
    (CSR polygons: floe i's body-frame vertices are
    vertex_x/vertex_y[vertex_offset[i]:vertex_offset[i+1]], m); the scalar ``crs``
    (CF grid mapping) where the file has one. Attributes are the file's root
    attributes (``config`` TOML text, ``n_ranks``, ...). The dims are those of the
    file's netCDF dimensions (``xr.open_dataset(path, group="snapshot")``).
    """
    need = (*(f"snapshot/{n}" for n in ("time", *_STATE)),
            *(f"floe/{n}" for n in (*_STATIC, *_CSR)))
    with _open(path, need) as f:
        s, g = f["snapshot"], f["floe"]
        xy = g["vertex_xy"][()]
        unit = g["vertex_xy"].attrs["units"]
        data = {n: _var(("time", "floe")[: s[n].ndim], s[n]) for n in s
                if n != "time" and not is_dimension(s[n])}
        data |= {n: _var("floe", g[n]) for n in _STATIC if n not in data}
        if FLOE_LABEL in s:  # breakable floes: floe_id is the series, the parent beside it
            data["parent_floe_id"] = _var("floe", g[FLOE_LABEL])
        data["vertex_x"] = xr.Variable("vertex", xy[:, 0], {"units": unit,
                                       "long_name": "polygon vertex x relative to the centroid"})
        data["vertex_y"] = xr.Variable("vertex", xy[:, 1], {"units": unit,
                                       "long_name": "polygon vertex y relative to the centroid"})
        data["vertex_offset"] = _var("floe_offset", g["vertex_offset"])
        n = g["thickness"].shape[0]
        coords = {
            "time": _var("time", s["time"]),
            "floe": xr.Variable("floe", np.arange(n, dtype=np.int64),
                                {"units": _GID.units, "long_name": _GID.long_name}),
        }
        return xr.Dataset(data, coords=coords, attrs=_attrs(f))


def open_diagnostics(path: str | os.PathLike) -> xr.Dataset:
    """The diagnostics time series of an output file, with coordinate ``time`` (s).

    Every series is a variable along ``time`` with ``units``; a file without
    diagnostics gives an empty Dataset of time length 0.
    """
    with _open(path, ()) as f:
        g = f.get("diagnostics", {})
        if "time" not in g:
            return xr.Dataset(coords={"time": ("time", np.zeros(0), {"units": "s"})},
                              attrs=_attrs(f))
        data = {n: _var("time", d) for n, d in g.items() if n != "time"}
        return xr.Dataset(data, coords={"time": _var("time", g["time"])}, attrs=_attrs(f))


def open_bonds(path: str | os.PathLike) -> xr.Dataset:
    """The frozen bonds of an output file (dim ``bond``; face end points ``vertex``)."""
    with _open(path, ("bond/gid_a",)) as f:
        g = f["bond"]
        data = {n: _var("vertex" if n.startswith("vertex_") and n[-1] in "xy" else "bond", d)
                for n, d in g.items() if not is_dimension(d)}
        return xr.Dataset(data, attrs=_attrs(f))


def open_table(path: str | os.PathLike, name: str) -> xr.Dataset:
    """A per-snapshot table (``ridge``, ``broken_bond``) as a ragged Dataset: dim
    ``snapshot`` (time, row_size) and dim ``row`` (the columns); see table_at."""
    with _open(path, (f"{name}/time",)) as f:
        g = f[name]
        data = {n: _var("snapshot" if n in ("time", "row_size") else "row", d)
                for n, d in g.items() if not is_dimension(d)}
        return xr.Dataset(data, attrs=_attrs(f))


def read_land(group: h5py.Group) -> Any:
    """The pdem.land.Land of an open /land group (write_land)."""
    from pdem.land import Land

    xy = np.stack([group["vertex_x"][...], group["vertex_y"][...]], axis=1)
    a = group.attrs
    return Land.from_pieces(group["piece_offset"][...], xy, group["body"][...],
                            int(a["n_bodies"]), float(a["max_piece_size"]),
                            _text(a.get("source", "<file>")))


def _text(v: Any) -> str:
    return v.decode() if isinstance(v, bytes) else str(v)


def open_land(path: str | os.PathLike) -> Any:
    """The land of an output file or checkpoint (pdem.land.Land), None without land."""
    with _open(path, ()) as f:
        return read_land(f["land"]) if "land" in f else None


def centroid_lonlat(ds: xr.Dataset) -> tuple[xr.DataArray, xr.DataArray]:
    """Longitude and latitude (deg, WGS 84; dims time, floe) of the floe centroids of
    an ``open_output`` Dataset: x, y placed on the run's model plane (the ``[geo]``
    section of ``ds.attrs["config"]``, pdem.geo.ModelPlane), as the writer computes
    /snapshot/lon and /snapshot/lat (the same bits). For any file, with lon/lat
    stored or not; ValueError when the Dataset has no config."""
    from pdem import config
    from pdem.geo import ModelPlane

    text = ds.attrs.get("config")
    if not text:
        raise ValueError("centroid_lonlat: the Dataset has no 'config' attribute "
                         "(open it with pdem.open_output)")
    plane = ModelPlane.from_config(config.loads(str(text), "config attribute").geo)
    x, y = ds["x"].values, ds["y"].values
    lon, lat = plane.to_lonlat(x, y)
    lost = ~(np.isfinite(x) & np.isfinite(y))  # floes not written (NaN), as in the file
    lon, lat = np.where(lost, np.nan, lon), np.where(lost, np.nan, lat)
    out = []
    for name, values in (("lon", lon), ("lat", lat)):
        unit, long_name = _LONLAT[name]
        out.append(xr.DataArray(np.asarray(values, dtype=np.float64), dims=ds["x"].dims,
                                coords={c: ds[c] for c in ds["x"].dims if c in ds.coords},
                                name=name, attrs={"units": unit, "long_name": long_name,
                                                  "standard_name": _STANDARD_NAMES[
                                                      "snapshot"][name]}))
    return out[0], out[1]


def table_at(table: xr.Dataset, k: int) -> xr.Dataset:
    """Rows of snapshot k of a table from open_table."""
    sizes = table["row_size"].values
    k = range(len(sizes))[k]
    start = int(sizes[:k].sum())
    return table.drop_vars(["time", "row_size"]).isel(row=slice(start, start + int(sizes[k])))
