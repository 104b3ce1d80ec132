"""A gridded field (file or in-memory xarray Dataset) sampled at floe positions.

Each rank holds only the box of grid cells its floes need (their bounding box
plus ``margin`` cells on every side) and only the two time slices that bracket
the current time. When a floe leaves the box (drift, migration to this rank,
a new decomposition) the box is read again around the current floes; when the
time passes the later slice, the next one is read. Interpolation is the Numba
kernel pdem.kernels.interp (bilinear in space, linear in time), whose weights
use global grid indices, so the bits do not depend on the box or the rank.
"""

from __future__ import annotations

import warnings

import numpy as np

from pdem.forcing.flow import Flow, _check, _fmt
from pdem.forcing.grid import Grid
from pdem.forcing.reader import FieldFiles, ForcingError
from pdem.kernels.interp import OK, OUTSIDE_BOX, OUTSIDE_GRID, bilinear_in_time, locate_box

__all__ = ["GriddedFlow", "sample_pair"]


def sample_pair(wind: Flow, current: Flow, x, y, t: float, ua, va, uw, vw) -> None:
    """wind.sample(x, y, t, ua, va) and current.sample(x, y, t, uw, vw), mapping the
    positions once when both are gridded fields on the same map (lat/lon reanalysis
    wind and ocean currents on the same model plane)."""
    if (isinstance(wind, GriddedFlow) and isinstance(current, GriddedFlow)
            and wind.grid.same_map(current.grid) and np.size(x)):
        _check(x, y, ua, va)
        _check(x, y, uw, vw)
        a, b = wind.grid_coordinates(x, y)
        wind.sample_grid(a, b, x, y, t, ua, va)
        current.sample_grid(a, b, x, y, t, uw, vw)
        return
    wind.sample(x, y, t, ua, va)
    current.sample(x, y, t, uw, vw)


def _runs(idx: np.ndarray) -> list[tuple[int, int, int]]:
    """Contiguous runs (start position, raw start, length) of raw indices idx."""
    out = []
    s = 0
    for k in range(1, idx.size + 1):
        if k == idx.size or idx[k] != idx[k - 1] + 1:
            out.append((s, int(idx[s]), k - s))
            s = k
    return out


class GriddedFlow(Flow):
    """The velocity of a gridded field (m/s) at model-plane points (m).

    field: the opened files (pdem.forcing.reader.open_field); grid: its geometry
    (pdem.forcing.grid.Grid); missing: "error" (a missing value under a floe stops
    the run with the file, variable, time and place) or "zero" (missing values read
    as 0 m/s, with one warning per file); margin: extra cells around the floes' box;
    analytic: the analytic flow a synthetic Dataset was made from (kept for
    max_speed and for inspection), else None; native: give the components along
    the grid's own directions (east/north) instead of the model's x/y (for plots
    and tests of the interpolation alone).
    """

    def __init__(self, field: FieldFiles, grid: Grid, *, missing: str = "error",
                 margin: int = 3, name: str = "", analytic: Flow | None = None,
                 native: bool = False) -> None:
        self.analytic = analytic
        self.native = bool(native)
        if missing not in ("error", "zero"):
            raise ValueError(f"missing must be 'error' or 'zero', got {missing!r}")
        self.field, self.grid, self.missing, self.margin = field, grid, missing, int(margin)
        self.name = name or field.kind
        self._inv = grid.inverse_spacing
        self._box = None  # (i0, i1, j0, j1): global ascending indices of the held nodes
        self._slices: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        # slice -> (u, v) as read, before non-finite values became NaN (error mode only)
        self._raw: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._rot = None
        self._a = np.empty(0)
        self._b = np.empty(0)
        self._warned = False
        self._max_speed = 0.0
        self.reads = 0  # time slices read so far (for tests and benchmarks)

    # ------------------------------------------------------------------ interface

    def sample(self, x, y, t, u_out, v_out) -> None:
        _check(x, y, u_out, v_out)
        n = int(np.size(x))
        if n == 0:
            return
        a, b = self.grid_coordinates(x, y)
        self.sample_grid(a, b, x, y, t, u_out, v_out)

    def grid_coordinates(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Grid coordinates of the points (views of reused work arrays)."""
        n = int(np.size(x))
        if self._a.shape[0] < n:
            self._a = np.empty(n + n // 4)
            self._b = np.empty(n + n // 4)
        a, b = self._a[:n], self._b[:n]
        self.grid.to_grid(np.ravel(x), np.ravel(y), a, b)
        return a, b

    def sample_grid(self, a, b, x, y, t, u_out, v_out) -> None:
        """sample() from grid coordinates a, b already computed (of the points x, y,
        used only in error messages)."""
        n = int(np.size(x))
        k0, k1, w = self._bracket(float(t))
        uo, vo = u_out.reshape(-1), v_out.reshape(-1)
        for attempt in range(2):
            if self._box is None or attempt == 1:
                self._load_box(a, b, n, x, y)
            u0, v0 = self._slice(k0)
            u1, v1 = self._slice(k1)
            for j in [j for j in self._slices if j not in (k0, k1)]:
                del self._slices[j]  # two slices at most
                self._raw.pop(j, None)
            i0, _, j0, _ = self._box
            code = bilinear_in_time(self.grid.axis_a, self.grid.axis_b, *self._inv, i0, j0,
                                    u0, v0, u1, v1, w, a, b, n, uo, vo)
            if code != OUTSIDE_BOX:
                break
        if code == OK:
            return
        if code == OUTSIDE_GRID:
            self._outside(a, b, n, x, y)
        if code >= 0:
            self._missing_at(code, a, b, x, y, k0, k1, w)
        raise RuntimeError(f"{self.field.label}: interpolation failed with code {code}")

    def check(self, x, y, t_start: float, t_end: float) -> None:
        """Time range covering [t_start, t_end], grid covering the points at t_start,
        no missing value under them: else the ForcingError of the first step, now."""
        self._bracket(float(t_end))
        x = np.ascontiguousarray(x, dtype=np.float64)
        y = np.ascontiguousarray(y, dtype=np.float64)
        self.sample(x, y, float(t_start), np.empty(x.shape), np.empty(x.shape))

    def max_speed(self) -> float:
        """The analytic flow's bound, or the largest speed (m/s) in the slices read so
        far (0 before the first read; a file's full range is not scanned)."""
        if self.analytic is not None:
            return self.analytic.max_speed()
        return self._max_speed

    def describe(self) -> str:
        f = self.field
        grid = "latitude/longitude" if f.geographic else "projected x/y"
        when = "steady" if f.times is None else (
            f"{len(f.times)} times {f.dates[0]} .. {f.dates[-1]}")
        return (f"{self.name} from {f.label}: {f.u_name}/{f.v_name} on a {grid} grid "
                f"{f.axis_b.size} x {f.axis_a.size}, {when}")

    # ---------------------------------------------------------------- bookkeeping

    @property
    def box(self) -> tuple[int, int, int, int] | None:
        """Global (i0, i1, j0, j1) node indices of the held box, or None."""
        return self._box

    @property
    def held_bytes(self) -> int:
        """Bytes of field data this rank holds (slices and rotation of its box)."""
        total = sum(u.nbytes + v.nbytes for u, v in self._slices.values())
        if self._rot is not None:
            total += sum(r.nbytes for r in self._rot)
        return total

    def times_covered(self) -> tuple[float, float] | None:
        f = self.field
        return None if f.times is None else (float(f.times[0]), float(f.times[-1]))

    # -------------------------------------------------------------------- private

    def _bracket(self, t: float) -> tuple[int, int, float]:
        times = self.field.times
        if times is None:
            return 0, 0, 0.0
        if not (times[0] <= t <= times[-1]):
            f = self.field
            raise ForcingError(
                f"{f.label}: the run asks for t = {_fmt(t)} s, outside the file's time range "
                f"{f.dates[0]} .. {f.dates[-1]} ({_fmt(times[0])} .. {_fmt(times[-1])} s after "
                f"geo.start_date): pdem does not extrapolate in time", path=f.label,
                variable=f.time_dim, value=t)
        if times.size == 1:
            return 0, 0, 0.0
        k = int(np.searchsorted(times, t, side="right")) - 1
        k = min(max(k, 0), times.size - 2)
        w = (t - times[k]) / (times[k + 1] - times[k])
        if w == 0.0:
            return k, k, 0.0
        return k, k + 1, w

    def _load_box(self, a, b, n, x, y) -> None:
        i0, i1, j0, j1 = locate_box(self.grid.axis_a, self.grid.axis_b, a, b, n)
        if i0 < 0:
            self._outside(a, b, n, x, y)  # no box holds a point outside the grid
        m = self.margin
        na, nb = self.grid.axis_a.size, self.grid.axis_b.size
        self._box = (max(i0 - m, 0), min(i1 + 1 + m, na - 1),
                     max(j0 - m, 0), min(j1 + 1 + m, nb - 1))
        self._slices.clear()
        self._raw.clear()
        bi0, bi1, bj0, bj1 = self._box
        rotate = self.grid.rotate and not self.native
        self._rot = self.grid.rotation(bi0, bi1, bj0, bj1) if rotate else None

    def _read(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        i0, i1, j0, j1 = self._box
        g, f = self.grid, self.field
        rows_raw = g.index_b[j0:j1 + 1]
        cols_raw = g.index_a[i0:i1 + 1]
        rlo, rhi = int(rows_raw.min()), int(rows_raw.max())
        parts_u, parts_v = [], []
        for _, c0, length in _runs(cols_raw):
            u, v = f.read(k, slice(rlo, rhi + 1), slice(c0, c0 + length))
            parts_u.append(u)
            parts_v.append(v)
        u = np.concatenate(parts_u, axis=1)
        v = np.concatenate(parts_v, axis=1)
        u = np.ascontiguousarray(u[rows_raw - rlo])
        v = np.ascontiguousarray(v[rows_raw - rlo])
        self.reads += 1
        bad = ~(np.isfinite(u) & np.isfinite(v))  # NaN (missing) or +-inf (no velocity)
        self._raw.pop(k, None)
        if bad.any() and self.missing == "error":
            self._raw[k] = (u.copy(), v.copy())  # what the file holds, for the message
            u[bad] = v[bad] = np.nan  # the kernel reports them under a floe (inf may not be)
        elif bad.any():
            if not self._warned:
                n_inf = int(np.isinf(u).sum() + np.isinf(v).sum())
                what = (f"missing or infinite values ({n_inf} +-inf)" if n_inf
                        else "missing values")
                warnings.warn(f"{f.label}: {int(bad.sum())} {what} of {f.u_name}/"
                              f"{f.v_name} in the box read at slice {k} (land or grid edge) "
                              f"are taken as 0 m/s ({f.kind}.missing = 'zero')", stacklevel=3)
                self._warned = True
            u[bad] = 0.0
            v[bad] = 0.0
        if self._rot is not None:
            ex, ey, nx, ny = self._rot
            u, v = u * ex + v * nx, u * ey + v * ny
        speed = np.hypot(u, v)
        if np.any(np.isfinite(speed)):
            self._max_speed = max(self._max_speed, float(np.nanmax(speed)))
        return u, v

    def _slice(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        s = self._slices.get(k)
        if s is None:
            s = self._read(k)
            self._slices[k] = s
        return s

    def _where(self, x, y, k) -> str:
        xk, yk = float(np.ravel(x)[k]), float(np.ravel(y)[k])
        g = self.grid
        a, b = np.array([xk]), np.array([yk])
        g.to_grid(a.copy(), b.copy(), a, b)
        unit = "deg" if g.geographic else "m"
        names = ("lon", "lat") if g.geographic else ("x", "y")
        return (f"model (x, y) = ({_fmt(xk)}, {_fmt(yk)}) m, grid {names[0]} = "
                f"{_fmt(a[0])} {unit}, {names[1]} = {_fmt(b[0])} {unit}")

    def _outside(self, a, b, n, x, y):
        g, f = self.grid, self.field
        k = int(locate_box(g.axis_a, g.axis_b, a, b, n)[2])
        raise ForcingError(
            f"{f.label}: a floe at {self._where(x, y, k)} lies outside the grid "
            f"({f.dims[1]} {_fmt(g.axis_a[0])} .. {_fmt(g.axis_a[-1])}, {f.dims[0]} "
            f"{_fmt(g.axis_b[0])} .. {_fmt(g.axis_b[-1])}): the forcing does not cover the "
            f"domain (check geo.origin_lonlat, geo.crs and domain.size)", path=f.label,
            variable=f.u_name)

    def _bad_value(self, k, a, b, k0, k1, w) -> tuple[float, str, int] | None:
        """The first non-finite value the file holds in the stencil of point k, as
        (value, component name, time slice), searching slice k0 (then k1 when it has
        weight), u then v, the four nodes in row order; None when all are finite (the
        interpolation itself overflowed)."""
        g, f = self.grid, self.field
        i = int(np.searchsorted(g.axis_a, a[k], side="right")) - 1
        j = int(np.searchsorted(g.axis_b, b[k], side="right")) - 1
        i = min(max(i, 0), g.axis_a.size - 2) - self._box[0]
        j = min(max(j, 0), g.axis_b.size - 2) - self._box[2]
        for kk in (k0, k1) if w > 0.0 else (k0,):
            raw = self._raw.get(kk)
            if raw is None:
                continue
            for name, arr in zip((f.u_name, f.v_name), raw, strict=True):
                cell = arr[max(j, 0):j + 2, max(i, 0):i + 2].ravel()
                bad = cell[~np.isfinite(cell)]
                if bad.size:
                    return float(bad[0]), name, kk
        return None

    def _missing_at(self, k, a, b, x, y, k0, k1, w):
        f = self.field
        found = self._bad_value(k, a, b, k0, k1, w)
        kk = k0 if found is None else found[2]
        when = f.dates[kk] if f.dates else "the steady field"
        zero = (f"set {f.kind}.missing = 'zero' to read missing and non-finite values as "
                f"0 m/s")
        if found is not None and np.isinf(found[0]):
            value, name, _ = found
            sign = "+inf" if value > 0 else "-inf"
            raise ForcingError(
                f"{f.label}: non-finite value {sign} of {name} under an ice floe at "
                f"{self._where(x, y, k)}, time {when}: not a velocity (fix the file, or "
                f"{zero})", path=f.label, variable=name, value=value)
        if found is None:
            raise ForcingError(
                f"{f.label}: the interpolated {f.u_name}/{f.v_name} under an ice floe at "
                f"{self._where(x, y, k)}, time {when} is not finite (the values there "
                f"overflow float64)", path=f.label, variable=f.u_name)
        raise ForcingError(
            f"{f.label}: missing value (NaN) of {f.u_name}/{f.v_name} under an ice floe at "
            f"{self._where(x, y, k)}, time {when}: land or no data there (set "
            f"{f.kind}.missing = 'zero' to read missing values as 0 m/s)", path=f.label,
            variable=found[1])
