"""A run's output file read one snapshot at a time, for the converters and the movie.

``Snapshots(path)`` opens a pdem output file (docs/output.md) with h5py and gives,
per snapshot k, every floe's state and the per-floe fields derived from the file's
tables (``fields(k)``), the floes' world vertices (``world``), the leads (broken bonds,
on floe A's side) and ridges as line segments. Only snapshot k is read for it, so a
long run is never loaded whole. Used by pdem.vtkhdf and pdem.movie.
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path
from typing import Any

import h5py
import numpy as np

__all__ = ["Snapshots"]


def _text(v: Any) -> str:
    return v.decode() if isinstance(v, bytes) else str(v)


class Snapshots:
    """A pdem output file opened for reading (no file lock: a ``.partial`` works too).

    Attributes: path; n (floes); time (T,) s; offsets (n+1,), vx, vy (V,) m: the
    body-frame polygons (CSR); counts (n,) vertices per floe; owner (V,) the floe of
    each vertex; local (V,) its index within the floe; floe_id (n,); attrs (root
    attributes); has_bonds, has_ridges. A missing file raises FileNotFoundError, a file
    that is not a pdem output (or one without snapshots) a ValueError naming it.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"{path}: no such file")
        if not h5py.is_hdf5(path):
            raise ValueError(f"{path} is not a pdem output: not an HDF5 file")
        self.f = f = h5py.File(path, "r", locking=False)
        try:
            self._check()
        except Exception:
            f.close()
            raise
        g = f["floe"]
        self.offsets = g["vertex_offset"][()].astype(np.int64)
        if "vertex_xy" in g:
            xy = g["vertex_xy"][()]
            self.vx, self.vy = np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1])
        else:
            self.vx, self.vy = g["vertex_x"][()], g["vertex_y"][()]
        self.n = len(self.offsets) - 1
        self.counts = np.diff(self.offsets)
        self.owner = np.repeat(np.arange(self.n), self.counts)
        self.local = np.arange(len(self.owner)) - self.offsets[self.owner]
        self.thickness = g["thickness"][()]
        self.area = g["area"][()]
        self.floe_id = g["floe_id"][()].astype(np.int64)
        self.attrs = {k: _text(v) if isinstance(v, bytes) else v for k, v in f.attrs.items()}
        self.snap = f["snapshot"]
        self.time = self.snap["time"][()]
        self.has_bonds = isinstance(f.get("bond/gid_a"), h5py.Dataset)
        if self.has_bonds:
            b = f["bond"]
            self.bond_a, self.bond_b = b["gid_a"][()], b["gid_b"][()]
            self.bond_ends = [(b[f"a_x{e}"][()], b[f"a_y{e}"][()]) for e in (0, 1)]
            self.bonds_of = np.bincount(np.concatenate([self.bond_a, self.bond_b]),
                                        minlength=self.n)
        self.broken = self._table("broken_bond", ("bond",)) if self.has_bonds else None
        self.ridge = self._table("ridge", ("gid_a", "gid_b", "x", "y", "nx", "ny", "length",
                                           "width"))
        self.has_ridges = self.ridge is not None

    def _check(self) -> None:
        f, path = self.f, self.path
        if not _text(f.attrs.get("format", "")).startswith("pdem-output"):
            raise ValueError(f"{path} is not a pdem output: missing root attribute "
                             f"format = 'pdem-output-*'")
        need = ["snapshot/time", "snapshot/x", "snapshot/y", "snapshot/theta", "snapshot/u",
                "snapshot/v", "snapshot/omega", "floe/vertex_offset", "floe/thickness",
                "floe/area", "floe/floe_id"]
        missing = [f"/{n}" for n in need if not isinstance(f.get(n), h5py.Dataset)]
        if not any(isinstance(f.get(f"floe/{n}"), h5py.Dataset)
                   for n in ("vertex_xy", "vertex_x")):
            missing.append("/floe/vertex_xy")
        if missing:
            raise ValueError(f"{path} is not a pdem output: missing {', '.join(missing)}")
        if f["snapshot/time"].shape[0] == 0:
            raise ValueError(f"{path}: no snapshots (/snapshot/time is empty)")

    def _table(self, name: str, cols: tuple[str, ...]) -> dict[str, np.ndarray] | None:
        g = self.f.get(name)
        if g is None or "row_size" not in g:
            return None
        out = {c: g[c][()] for c in cols if c in g}
        out["time"] = g["time"][()]
        out["start"] = np.concatenate([[0], np.cumsum(g["row_size"][()])]).astype(np.int64)
        return out

    def _rows(self, table: dict[str, np.ndarray], name: str, k: int) -> dict[str, np.ndarray]:
        """The rows of a ragged table written with snapshot k (matched by its time)."""
        t = self.time[k]
        hit = np.flatnonzero(table["time"] == t)
        if not len(hit):
            raise ValueError(f"{self.path}: /{name} has no rows for the snapshot at t = {t!r} s "
                             f"(snapshot {k})")
        a, b = table["start"][hit[0]], table["start"][hit[0] + 1]
        return {c: v[a:b] for c, v in table.items() if c not in ("time", "start")}

    def config(self) -> dict[str, Any]:
        """The run's configuration (the root attribute ``config``, TOML) as a dict; {}
        without it."""
        text = self.attrs.get("config")
        return tomllib.loads(_text(text)) if text else {}

    def fields(self, k: int) -> dict[str, np.ndarray]:
        """Snapshot k: per-floe arrays (n,): x, y, theta, u, v, omega, shift_x, shift_y
        (m, rad, m s-1, rad s-1), thickness and area (the ridged ice's where written),
        speed, gid, floe_id, and with bonds broken_bonds and intact_bonds (bonds of the
        floe failed / holding by then), with a ridge table ridges (ridges of the floe)."""
        s = self.snap
        st = {n: s[n][k] for n in ("x", "y", "theta", "u", "v", "omega")}
        for n in ("shift_x", "shift_y"):
            st[n] = s[n][k] if n in s else np.zeros(self.n)
        st["thickness"] = s["ice_thickness"][k] if "ice_thickness" in s else self.thickness
        st["area"] = s["ice_area"][k] if "ice_area" in s else self.area
        st["speed"] = np.hypot(st["u"], st["v"])
        st["gid"] = np.arange(self.n, dtype=np.int64)
        st["floe_id"] = self.floe_id
        if self.broken is not None:
            ids = self._rows(self.broken, "broken_bond", k)["bond"]
            st["broken_bonds"] = np.bincount(
                np.concatenate([self.bond_a[ids], self.bond_b[ids]]), minlength=self.n)
            st["intact_bonds"] = self.bonds_of - st["broken_bonds"]
        if self.ridge is not None:
            r = self._rows(self.ridge, "ridge", k)
            ga, gb = r["gid_a"], r["gid_b"]
            st["ridges"] = np.bincount(np.concatenate([ga, gb[gb >= 0]]), minlength=self.n)
        return st

    @staticmethod
    def present(st: dict[str, np.ndarray]) -> np.ndarray:
        """Floes written in this snapshot (a floe no rank wrote reads as NaN)."""
        return np.isfinite(st["x"]) & np.isfinite(st["y"]) & np.isfinite(st["theta"])

    def world(self, st: dict[str, np.ndarray], keep_v: np.ndarray) -> tuple[np.ndarray, ...]:
        """World x, y (m) of the vertices selected by keep_v (V,) bool:
        (x, y) + R(theta) (vertex - shift), as pdem.plotting.floe_polygons."""
        o = self.owner[keep_v]
        bx = self.vx[keep_v] - st["shift_x"][o]
        by = self.vy[keep_v] - st["shift_y"][o]
        c, s = np.cos(st["theta"][o]), np.sin(st["theta"][o])
        return st["x"][o] + c * bx - s * by, st["y"][o] + s * bx + c * by

    def leads(self, k: int, st: dict[str, np.ndarray]) -> np.ndarray:
        """(B, 2, 2) segments (m) of the bonds failed by snapshot k, with floe A's pose."""
        if self.broken is None:
            return np.zeros((0, 2, 2))
        ids = self._rows(self.broken, "broken_bond", k)["bond"]
        a = self.bond_a[ids]
        c, s = np.cos(st["theta"][a]), np.sin(st["theta"][a])
        ends = []
        for ex, ey in self.bond_ends:
            bx, by = ex[ids] - st["shift_x"][a], ey[ids] - st["shift_y"][a]
            ends.append(np.stack([st["x"][a] + c * bx - s * by,
                                  st["y"][a] + s * bx + c * by], axis=1))
        return np.stack(ends, axis=1)

    def ridges(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Snapshot k's ridges: (R, 2, 2) segments (m) along each contact face, and their
        widths W_r (m)."""
        if self.ridge is None:
            return np.zeros((0, 2, 2)), np.zeros(0)
        r = self._rows(self.ridge, "ridge", k)
        tx, ty, half = -r["ny"], r["nx"], 0.5 * r["length"]
        seg = np.stack([np.stack([r["x"] - half * tx, r["y"] - half * ty], axis=1),
                        np.stack([r["x"] + half * tx, r["y"] + half * ty], axis=1)], axis=1)
        return seg, r["width"]

    def land(self) -> Any:
        """The run's land (pdem.land.Land), None without land."""
        if "land" not in self.f:
            return None
        from pdem.output import read_land

        return read_land(self.f["land"])

    def close(self) -> None:
        self.f.close()

    def __enter__(self) -> Snapshots:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
