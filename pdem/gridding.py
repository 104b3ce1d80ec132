"""Gridded (Eulerian) fields of a run: floes rasterised exactly onto grid cells.

A grid is a regular grid in the model plane (`Grid.regular`, `Grid.from_basin`) or
a target grid read from a netCDF file (`Grid.from_netcdf`: projected x/y with a CRS,
its cell corners carried onto the model plane, so cells are convex quadrilaterals).
Each floe polygon is clipped against every cell its bounding box meets
(pdem.kernels.raster, Sutherland–Hodgman), and the pieces' areas, volumes, momenta
and centroids are summed per cell exactly (Shewchuk expansions, one rounding), so
the grid has the same bits for any split of the floes over ranks. The fields
(docs/gridding.md) are derived from those sums.

Post-processing: `grid_output(RUN.h5, OUT.nc, dx=... | target=...)`, or the command
line `main` (``pdem grid``). At run time (``[grid] enabled = true``)
pdem.gridsource.attach adds a callback that grids each rank's owned floes every
``grid.interval`` seconds.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pdem.gridfile import GriddingError, GridFile, plane_crs, read_target, time_units
from pdem.kernels.raster import clip_cells, keyed_partials, keyed_sums, strain_rates

__all__ = ["FIELDS", "Cover", "FieldSpec", "Grid", "GriddingError", "cell_sums",
           "fields_from_sums", "grid_cover", "grid_output", "lead_polygons", "main"]

log = logging.getLogger(__name__)

#: Rows of the per-cell sums (cell_sums): ice area (m2), volume (m3), area times
#: velocity (m3 s-1, x and y), area times centroid (m3, x and y), lead area (m2),
#: ridge count (1).
SUMS = ("area", "volume", "area_u", "area_v", "area_x", "area_y", "lead_area", "ridges")
A, VOL, MU, MV, MX, MY, LEAD, RIDGE = range(len(SUMS))
NQ = len(SUMS)

#: Strain rates need this ice concentration in the cell and its four neighbours.
STRAIN_MIN_CONCENTRATION = 0.15
#: ... and a quadrilateral of neighbour centroids of at least this fraction of the
#: one of their cell centres (else the cell's ice is a sliver off to one side).
STRAIN_MIN_AREA_RATIO = 0.25


@dataclass(frozen=True)
class FieldSpec:
    """CF metadata of a gridded field."""

    units: str
    long_name: str
    standard_name: str
    cell_methods: str
    comment: str = ""


_MEAN = "area: mean time: point"
_ICE = "area: mean where sea_ice time: point"

#: Every field, in file order (docs/gridding.md).
FIELDS: dict[str, FieldSpec] = {
    "concentration": FieldSpec("1", "sea-ice concentration", "sea_ice_area_fraction", _MEAN,
                               "floe area in the cell / cell area; overlapping floes "
                               "(contacts) count in both, so it may exceed 1 slightly"),
    "thickness": FieldSpec("m", "mean floe thickness over the ice", "sea_ice_thickness", _ICE,
                           "ice volume / ice area in the cell (CMIP6 sithick)"),
    "volume_per_area": FieldSpec("m", "ice volume per cell area", "sea_ice_thickness", _MEAN,
                                 "ice volume / cell area (CMIP6 sivol)"),
    "ice_volume": FieldSpec("m3", "ice volume in the cell", "", "area: sum time: point"),
    "u": FieldSpec("m s-1", "area-weighted ice velocity along x", "sea_ice_x_velocity", _ICE,
                   "integral of the rigid floe velocity u - omega (y - y_c) over the ice "
                   "in the cell / ice area"),
    "v": FieldSpec("m s-1", "area-weighted ice velocity along y", "sea_ice_y_velocity", _ICE,
                   "integral of v + omega (x - x_c) over the ice in the cell / ice area"),
    "divergence": FieldSpec("s-1", "divergence of the ice velocity",
                            "divergence_of_sea_ice_velocity", _ICE,
                            "du/dx + dv/dy by Green's theorem around the four "
                            "neighbours' ice centroids (docs/gridding.md)"),
    "shear": FieldSpec("s-1", "shear rate of the ice velocity", "", _ICE,
                       "sqrt((du/dx - dv/dy)^2 + (du/dy + dv/dx)^2)"),
    "vorticity": FieldSpec("s-1", "vorticity of the ice velocity", "", _ICE,
                           "dv/dx - du/dy (2 omega for a rigid rotation)"),
    "ridge_density": FieldSpec("m-2", "ridges per unit area", "", _MEAN,
                               "ridging contacts of the snapshot whose contact point lies "
                               "in the cell / cell area"),
    "lead_fraction": FieldSpec("1", "lead (open water from broken bonds) area fraction", "",
                               _MEAN, "area opened between the two faces of each broken "
                               "bond, normal to the face, / cell area"),
}


def check_fields(fields: Any, where: str = "fields") -> list[str]:
    """The field names asked for (None or empty: all), GriddingError naming an unknown
    one."""
    if fields is None or len(fields) == 0:
        return list(FIELDS)
    names = [f.strip() for item in fields for f in str(item).split(",") if f.strip()]
    for name in names:
        if name not in FIELDS:
            raise GriddingError(f"{where}: unknown field {name!r}; known: "
                                f"{', '.join(FIELDS)}", key=where, value=name)
    return [n for n in FIELDS if n in names]


# -- grids ----------------------------------------------------------------------------


@dataclass
class Grid:
    """Cells (j, i) of a grid of ny x nx cells.

    x, y: cell-centre coordinates (m) in the grid's CRS (the model plane for a
    regular grid), x_edges, y_edges the cell edges there; corner_x, corner_y (ny+1,
    nx+1): the cell corners in the model plane (m); crs: the pyproj CRS of a target
    grid (None: the model plane); periods: (Lx, Ly) (m) of axes that wrap (0: none);
    axes: for a target grid, the unit vectors (ex, ey, nx, ny) of its x and y axes in
    the model plane at the cell centres (velocities are given along them); source:
    where the grid came from. Derived: quads (cells, 4) of CCW corners, cell_area
    (ny, nx) (m2, model plane) and centre_x, centre_y (ny, nx) (the quads' centroids).
    """

    x: np.ndarray
    y: np.ndarray
    x_edges: np.ndarray
    y_edges: np.ndarray
    corner_x: np.ndarray
    corner_y: np.ndarray
    crs: Any = None
    periods: tuple[float, float] = (0.0, 0.0)
    axes: tuple | None = None
    source: str = "regular"
    qx: np.ndarray = field(init=False, repr=False)
    qy: np.ndarray = field(init=False, repr=False)
    cell_area: np.ndarray = field(init=False, repr=False)
    centre_x: np.ndarray = field(init=False, repr=False)
    centre_y: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        cx, cy = self.corner_x, self.corner_y
        ny, nx = self.shape
        if cx.shape != (ny + 1, nx + 1) or cy.shape != cx.shape:
            raise GriddingError(f"{self.source}: corners must be ({ny + 1}, {nx + 1})",
                                path=self.source)
        # corners (j, i), (j, i+1), (j+1, i+1), (j+1, i) of each cell
        qx = np.stack([cx[:-1, :-1], cx[:-1, 1:], cx[1:, 1:], cx[1:, :-1]], axis=-1)
        qy = np.stack([cy[:-1, :-1], cy[:-1, 1:], cy[1:, 1:], cy[1:, :-1]], axis=-1)
        qx, qy = qx.reshape(-1, 4), qy.reshape(-1, 4)
        ex, ey = np.roll(qx, -1, axis=1) - qx, np.roll(qy, -1, axis=1) - qy
        turn = ex * np.roll(ey, -1, axis=1) - ey * np.roll(ex, -1, axis=1)
        if not (np.all(turn > 0) or np.all(turn < 0)):
            bad = int(np.flatnonzero(~(np.all(turn > 0, axis=1) | np.all(turn < 0, axis=1))
                                     | (np.sign(turn[:, 0]) != np.sign(turn[0, 0])))[0])
            raise GriddingError(f"{self.source}: cell (j, i) = {divmod(bad, nx)} is not a "
                                f"convex quadrilateral in the model plane (or the cells "
                                f"turn both ways)", path=self.source, value=divmod(bad, nx))
        if turn[0, 0] < 0:  # clockwise (a descending axis): the kernels need CCW
            qx, qy = qx[:, ::-1], qy[:, ::-1]
        self.qx, self.qy = np.ascontiguousarray(qx), np.ascontiguousarray(qy)
        ox, oy = qx[:, :1], qy[:, :1]
        x0, y0 = qx - ox, qy - oy
        x1, y1 = np.roll(x0, -1, axis=1), np.roll(y0, -1, axis=1)
        cr = x0 * y1 - x1 * y0
        a2 = cr.sum(axis=1)
        self.cell_area = (0.5 * a2).reshape(ny, nx)
        self.centre_x = (ox[:, 0] + ((x0 + x1) * cr).sum(axis=1) / (3 * a2)).reshape(ny, nx)
        self.centre_y = (oy[:, 0] + ((y0 + y1) * cr).sum(axis=1) / (3 * a2)).reshape(ny, nx)

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx)."""
        return len(self.y), len(self.x)

    @property
    def n_cells(self) -> int:
        return len(self.y) * len(self.x)

    @classmethod
    def regular(cls, x0: float, y0: float, dx: float, dy: float, nx: int, ny: int, *,
                periods: tuple[float, float] = (0.0, 0.0)) -> Grid:
        """nx x ny cells of dx x dy (m) in the model plane, the first one's lower-left
        corner at (x0, y0) (m). periods: (Lx, Ly) of axes the grid wraps on (nx dx = Lx)."""
        for name, val in (("x0", x0), ("y0", y0)):
            if not math.isfinite(val):
                raise GriddingError(f"Grid.regular: {name} = {val!r} must be finite", key=name,
                                    value=val)
        for name, val in (("dx", dx), ("dy", dy)):
            if not (math.isfinite(val) and val > 0):
                raise GriddingError(f"Grid.regular: {name} = {val!r} must be a positive "
                                    f"cell size (m)", key=name, value=val)
        for name, val in (("nx", nx), ("ny", ny)):
            if int(val) != val or val < 1:
                raise GriddingError(f"Grid.regular: {name} = {val!r} must be a positive "
                                    f"integer", key=name, value=val)
        nx, ny = int(nx), int(ny)
        xe = x0 + dx * np.arange(nx + 1)
        ye = y0 + dy * np.arange(ny + 1)
        return cls._plane(xe, ye, periods, f"regular {nx} x {ny} cells of {dx:g} x {dy:g} m")

    @classmethod
    def _plane(cls, xe, ye, periods, source) -> Grid:
        for e, per in zip((xe, ye), periods, strict=True):
            if per and not (e[0] == 0.0 and abs(e[-1] - per) <= 1e-9 * per):
                raise GriddingError(f"{source}: a periodic axis must be tiled by the cells "
                                    f"from 0 to {per:g} m", key="periods", value=periods)
            if per:
                e[-1] = per
        cx, cy = np.meshgrid(xe, ye)
        return cls(0.5 * (xe[1:] + xe[:-1]), 0.5 * (ye[1:] + ye[:-1]), xe, ye, cx, cy,
                   None, (float(periods[0]), float(periods[1])), None, source)

    @classmethod
    def from_basin(cls, cfg: Any, dx: float) -> Grid:
        """The basin [0, Lx] x [0, Ly] of a config in cells of about dx (m): n =
        max(1, round(L / dx)) cells of L / n along each axis, so that the cells cover
        the basin exactly (and tile a periodic axis)."""
        if not (isinstance(dx, int | float) and math.isfinite(dx) and dx > 0):
            raise GriddingError(f"dx = {dx!r} must be a positive cell size (m)", key="dx",
                                value=dx)
        lx, ly = (float(v) for v in cfg.domain.size)
        nx, ny = max(1, round(lx / dx)), max(1, round(ly / dx))
        per = tuple(length if axis in cfg.domain.periodic else 0.0
                    for axis, length in (("x", lx), ("y", ly)))
        xe, ye = lx * np.arange(nx + 1) / nx, ly * np.arange(ny + 1) / ny
        return cls._plane(xe, ye, per, f"basin {lx:g} x {ly:g} m in {nx} x {ny} cells of "
                          f"{lx / nx:g} x {ly / ny:g} m")

    @classmethod
    def from_netcdf(cls, path: str | os.PathLike, plane: Any, crs: Any = None) -> Grid:
        """The grid of a netCDF file with 1-D projected x/y cell-centre coordinates (m or
        km) and a CF grid_mapping (or ``crs``: an EPSG code, WKT, PROJ string), carried
        onto the model plane (pdem.geo.ModelPlane): cell edges half-way between the
        centres (the end cells as wide as their neighbours), corners transformed by
        pyproj, cells joined by straight edges."""
        x, y, gcrs = read_target(path, crs)
        xe, ye = _edges(x), _edges(y)
        gx, gy = np.meshgrid(xe, ye)
        cx, cy = plane.to_model(gx, gy, crs=gcrs)
        if not (np.all(np.isfinite(cx)) and np.all(np.isfinite(cy))):
            raise GriddingError(f"{path}: some cell corners are not on the model plane "
                                f"{plane.crs.name!r}", path=path, key="x/y")
        mx, my = np.meshgrid(x, y)
        axes = plane.axes(mx, my, gcrs)
        return cls(x, y, xe, ye, np.asarray(cx, dtype=np.float64),
                   np.asarray(cy, dtype=np.float64), gcrs, (0.0, 0.0), axes, str(path))

    # -- where model-plane points fall ---------------------------------------------

    def _grid_coords(self, px: np.ndarray, py: np.ndarray, plane: Any) -> tuple:
        if self.crs is None:
            return px, py
        if plane is None:
            raise GriddingError(f"{self.source}: a target grid needs the model plane",
                                path=self.source)
        return plane.from_model(px, py, crs=self.crs)

    def fractional_index(self, px: np.ndarray, py: np.ndarray, plane: Any = None) -> tuple:
        """Fractional cell indices (i, j) of model-plane points (m): i = 2.5 lies half-way
        through cell 2 (NaN where the grid's CRS cannot take the point)."""
        gx, gy = self._grid_coords(np.asarray(px, dtype=np.float64),
                                   np.asarray(py, dtype=np.float64), plane)
        out = []
        for g, e in ((gx, self.x_edges), (gy, self.y_edges)):
            g = np.asarray(g, dtype=np.float64)
            if self.crs is None:
                f = (g - e[0]) * ((len(e) - 1) / (e[-1] - e[0]))
            else:
                k = np.arange(len(e), dtype=np.float64)
                f = np.interp(g, e, k) if e[-1] > e[0] else np.interp(g, e[::-1], k[::-1])
                f = np.where(np.isfinite(g), f, np.nan)
            out.append(f)
        return out[0], out[1]

    def locate(self, px: np.ndarray, py: np.ndarray, plane: Any = None) -> np.ndarray:
        """Cell index j nx + i of each model-plane point, -1 outside the grid (on a
        periodic axis the point is wrapped first; a target grid locates the point in its
        own CRS)."""
        px = np.asarray(px, dtype=np.float64).copy()
        py = np.asarray(py, dtype=np.float64).copy()
        for v, per in ((px, self.periods[0]), (py, self.periods[1])):
            if per:
                v[:] = np.mod(v, per)
        fi, fj = self.fractional_index(px, py, plane)
        ny, nx = self.shape
        ok = (fi >= 0) & (fi <= nx) & (fj >= 0) & (fj <= ny)
        i = np.minimum(np.floor(np.where(ok, fi, 0)), nx - 1).astype(np.int64)
        j = np.minimum(np.floor(np.where(ok, fj, 0)), ny - 1).astype(np.int64)
        return np.where(ok, j * nx + i, -1)

    def candidates(self, offsets: np.ndarray, verts: np.ndarray, plane: Any = None) -> tuple:
        """(i0, i1, j0, j1): the cell index ranges each polygon's bounding box meets
        (widened by a whole cell on a target grid, whose cell edges are straight in the
        model plane, not in the grid's CRS). Outside a periodic axis's [0, n) the kernel
        wraps; elsewhere the ranges are cut to the grid (empty: i0 > i1)."""
        n = len(offsets) - 1
        if n == 0 or len(verts) == 0:
            z = np.zeros(n, dtype=np.int64)
            return z, z - 1, z, z - 1
        fi, fj = self.fractional_index(verts[:, 0], verts[:, 1], plane)
        pad = 1e-9 if self.crs is None else 1.0
        starts = offsets[:-1]
        out = []
        bad = np.zeros(n, dtype=bool)
        for f, size, per in ((fi, self.shape[1], self.periods[0]),
                             (fj, self.shape[0], self.periods[1])):
            lo = np.minimum.reduceat(f, starts)
            hi = np.maximum.reduceat(f, starts)
            bad |= ~(np.isfinite(lo) & np.isfinite(hi))
            lo = np.floor(np.where(bad, 0, lo) - pad)
            hi = np.floor(np.where(bad, 0, hi) + pad)
            if not per:
                lo, hi = np.maximum(lo, 0), np.minimum(hi, size - 1)
            out += [lo.astype(np.int64), hi.astype(np.int64)]
        i0, i1, j0, j1 = out
        i1[bad] = i0[bad] - 1
        return i0, i1, j0, j1

    def lonlat(self, plane: Any) -> tuple[np.ndarray, np.ndarray]:
        """Longitude, latitude (deg, WGS 84) of the cell centres (ny, nx)."""
        mx, my = np.meshgrid(self.x, self.y)
        if self.crs is None:
            return plane.to_lonlat(mx, my)
        from pyproj import CRS, Transformer

        t = Transformer.from_crs(self.crs, CRS.from_epsg(4326), always_xy=True)
        lon, lat = t.transform(mx, my)
        return np.asarray(lon), np.asarray(lat)

    def output_crs(self, plane: Any) -> Any:
        """The CRS of the grid's x/y: the target's, or the shifted model plane's."""
        return self.crs if self.crs is not None else plane_crs(plane)


def _edges(c: np.ndarray) -> np.ndarray:
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


# -- one snapshot's ice -----------------------------------------------------------------


@dataclass
class Cover:
    """The ice of one snapshot (or one rank's part of it), in the model plane.

    offsets (n+1,), verts (V, 2) (m): the floes' world polygons (convex, CCW); x, y
    (m): the centroids the floes turn about; u, v (m/s), omega (rad/s); h (m); scale
    (1): the factor from polygon area to the floe's area (1 unless the polygon is not
    the floe's footprint, see grid_output). ridge_x, ridge_y (m): contact points of
    the ridges; lead_offsets, lead_verts: the lead polygons (lead_polygons). Ridges and
    leads are global: give them on one rank only.
    """

    offsets: np.ndarray
    verts: np.ndarray
    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    h: np.ndarray
    scale: np.ndarray | None = None
    ridge_x: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ridge_y: np.ndarray = field(default_factory=lambda: np.zeros(0))
    lead_offsets: np.ndarray = field(default_factory=lambda: np.zeros(1, dtype=np.int64))
    lead_verts: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))


def _pieces(grid: Grid, offsets: np.ndarray, verts: np.ndarray, plane: Any) -> tuple:
    offsets = np.ascontiguousarray(offsets, dtype=np.int64)
    verts = np.ascontiguousarray(verts, dtype=np.float64).reshape(-1, 2)
    i0, i1, j0, j1 = grid.candidates(offsets, verts, plane)
    total = int((np.maximum(i1 - i0 + 1, 0) * np.maximum(j1 - j0 + 1, 0)).sum())
    cell = np.empty(total, dtype=np.int64)
    poly = np.empty(total, dtype=np.int64)
    area, cx, cy, sx, sy = (np.empty(total) for _ in range(5))
    ny, nx = grid.shape
    m = clip_cells(offsets, verts, i0, i1, j0, j1, grid.qx, grid.qy, nx, ny,
                   float(grid.periods[0]), float(grid.periods[1]),
                   cell, poly, area, cx, cy, sx, sy)
    return cell[:m], poly[:m], area[:m], cx[:m], cy[:m], sx[:m], sy[:m]


def cell_sums(grid: Grid, cover: Cover, comm: Any = None, plane: Any = None) -> np.ndarray:
    """The exact per-cell sums (SUMS, ny, nx) of the ice of ``cover`` over every rank
    of ``comm`` (collective; None: this process's cover alone): ice area (m2), volume
    (m3), ∫u dA and ∫v dA (m3 s-1), ∫x dA and ∫y dA (m3), lead area (m2) and the ridge
    count. Each sum is the correctly rounded sum of its pieces: the same bits for any
    split of the floes over ranks. plane: the model plane (a target grid needs it)."""
    cell, p, area, cx, cy, sx, sy = _pieces(grid, cover.offsets, cover.verts, plane)
    a = area if cover.scale is None else area * np.asarray(cover.scale)[p]
    u = np.asarray(cover.u)[p] - np.asarray(cover.omega)[p] * (cy - np.asarray(cover.y)[p])
    v = np.asarray(cover.v)[p] + np.asarray(cover.omega)[p] * (cx - np.asarray(cover.x)[p])
    cols = [a, a * np.asarray(cover.h)[p], a * u, a * v, a * (cx - sx), a * (cy - sy)]
    keys = [(cell[:, None] * NQ + np.arange(len(cols))).ravel()]
    vals = [np.stack(cols, axis=1).ravel()]
    lc, _, la, *_ = _pieces(grid, cover.lead_offsets, cover.lead_verts, plane)
    keys.append(lc * NQ + LEAD)
    vals.append(la)
    rc = grid.locate(cover.ridge_x, cover.ridge_y, plane)
    rc = rc[rc >= 0]
    keys.append(rc * NQ + RIDGE)
    vals.append(np.ones(len(rc)))
    k, w = np.concatenate(keys), np.concatenate(vals)
    order = np.argsort(k, kind="stable")
    if comm is not None and comm.Get_size() > 1:
        ko, wo = np.empty(len(k), dtype=np.int64), np.empty(len(k))
        m = keyed_partials(k, w, order, ko, wo)
        every = comm.allgather((ko[:m], wo[:m]))
        k = np.concatenate([e[0] for e in every])
        w = np.concatenate([e[1] for e in every])
        order = np.argsort(k, kind="stable")
    out = np.zeros(grid.n_cells * NQ)
    keyed_sums(k, w, order, out)
    ny, nx = grid.shape
    return np.ascontiguousarray(out.reshape(ny, nx, NQ).transpose(2, 0, 1))


def fields_from_sums(grid: Grid, sums: np.ndarray, names: list[str] | None = None
                     ) -> dict[str, np.ndarray]:
    """The fields ``names`` (default: all of FIELDS), each (ny, nx), from cell_sums'
    sums: NaN where a field needs ice and the cell has none."""
    names = check_fields(names)
    cell = grid.cell_area
    a = sums[A]
    ice = a > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(ice, sums[MU] / a, np.nan)
        v = np.where(ice, sums[MV] / a, np.nan)
        px = np.where(ice, sums[MX] / a, np.nan)
        py = np.where(ice, sums[MY] / a, np.nan)
        thick = np.where(ice, sums[VOL] / a, np.nan)
    conc = a / cell
    out = {"concentration": conc, "thickness": thick, "volume_per_area": sums[VOL] / cell,
           "ice_volume": sums[VOL].copy(), "ridge_density": sums[RIDGE] / cell,
           "lead_fraction": sums[LEAD] / cell}
    if {"divergence", "shear", "vorticity"} & set(names):
        ok = (ice & (conc >= STRAIN_MIN_CONCENTRATION)).astype(np.int8)
        div, shear, vort = (np.empty(grid.shape) for _ in range(3))
        ny, nx = grid.shape
        strain_rates(px, py, u, v, ok, grid.centre_x, grid.centre_y, ny, nx,
                     bool(grid.periods[0]), bool(grid.periods[1]), float(grid.periods[0]),
                     float(grid.periods[1]), STRAIN_MIN_AREA_RATIO, div, shear, vort)
        out.update(divergence=div, shear=shear, vorticity=vort)
    if grid.axes is not None:  # components along the target grid's own x and y axes
        ex, ey, nx_, ny_ = grid.axes
        u, v = u * ex + v * ey, u * nx_ + v * ny_
    out.update(u=u, v=v)
    return {n: out[n] for n in names}


def grid_cover(grid: Grid, cover: Cover, names: list[str] | None = None, comm: Any = None,
               plane: Any = None) -> dict[str, np.ndarray]:
    """The fields ``names`` of one snapshot's ice (collective over comm)."""
    return fields_from_sums(grid, cell_sums(grid, cover, comm, plane), names)


# -- leads ------------------------------------------------------------------------------


def rotate(bx, by, th):
    c, s = np.cos(th), np.sin(th)
    return c * bx - s * by, s * bx + c * by


def minimum_image(d: np.ndarray, length: float) -> np.ndarray:
    return d - length * np.round(d / length) if length else d


def lead_polygons(anchor_a: np.ndarray, anchor_b: np.ndarray, pose_a: np.ndarray,
                  pose_b: np.ndarray, periods: tuple[float, float] = (0.0, 0.0)) -> tuple:
    """The open water of broken bonds as convex polygons (CSR offsets, verts; m).

    anchor_a, anchor_b (n, 4): the face's ends (x0, y0, x1, y1) in floe A's and floe
    B's build-time body frames (m); pose_a, pose_b (n, 5): x, y (m), theta (rad),
    shift_x, shift_y (m) of each floe (a body point b lies at x + R(theta)(b - shift)).
    A's face runs from P0 to P1; each end of B's face is d_k = (Q_k - P_k)·n from A's
    along A's outward normal n; the lead is the trapezoid P0, P1, P1 + max(d1, 0) n,
    P0 + max(d0, 0) n (a face slid along itself or pressed in opens nothing). B is
    taken at its periodic image next to A."""
    n = len(anchor_a)
    if n == 0:
        return np.zeros(1, dtype=np.int64), np.zeros((0, 2))
    xa, ya, tha, sxa, sya = pose_a.T
    xb = xa + minimum_image(pose_b[:, 0] - xa, periods[0])
    yb = ya + minimum_image(pose_b[:, 1] - ya, periods[1])
    thb, sxb, syb = pose_b[:, 2], pose_b[:, 3], pose_b[:, 4]
    p, q = [], []
    for k in (0, 1):
        rx, ry = rotate(anchor_a[:, 2 * k] - sxa, anchor_a[:, 2 * k + 1] - sya, tha)
        p.append(np.stack([xa + rx, ya + ry], axis=1))
        rx, ry = rotate(anchor_b[:, 2 * k] - sxb, anchor_b[:, 2 * k + 1] - syb, thb)
        q.append(np.stack([xb + rx, yb + ry], axis=1))
    t = p[1] - p[0]
    length = np.hypot(t[:, 0], t[:, 1])
    nrm = np.stack([t[:, 1], -t[:, 0]], axis=1) / np.where(length > 0, length, 1.0)[:, None]
    inward = (nrm * (np.stack([xa, ya], axis=1) - p[0])).sum(axis=1) > 0
    nrm[inward] *= -1.0
    d = [np.maximum(((q[k] - p[k]) * nrm).sum(axis=1), 0.0) for k in (0, 1)]
    quad = np.stack([p[0], p[1], p[1] + d[1][:, None] * nrm, p[0] + d[0][:, None] * nrm],
                    axis=1)
    x0, y0 = quad[..., 0] - quad[:, :1, 0], quad[..., 1] - quad[:, :1, 1]
    area = 0.5 * (x0 * np.roll(y0, -1, axis=1) - np.roll(x0, -1, axis=1) * y0).sum(axis=1)
    quad[area < 0] = quad[area < 0, ::-1]
    keep = (np.abs(area) > 0) & (length > 0) & np.all(np.isfinite(quad), axis=(1, 2))
    quad = quad[keep]
    return (4 * np.arange(len(quad) + 1, dtype=np.int64),
            np.ascontiguousarray(quad.reshape(-1, 2)))


# -- post-processing a run's output file ----------------------------------------


def grid_output(run_path: str | os.PathLike, out_path: str | os.PathLike, *,
                dx: float | None = None, target: str | os.PathLike | None = None,
                every: int = 1, fields: Any = None, target_crs: Any = None,
                overwrite: bool = False) -> Path:
    """Grid every ``every``-th snapshot of a run's output file into a CF netCDF file.

    The grid is the target grid file ``target`` (target_crs: its CRS when the file has
    no grid_mapping), else the run's basin in cells of about ``dx`` (m; default the
    run's grid.dx, or its grid.target). fields: names from FIELDS (default all).
    Returns out_path. The file is written as ``<out_path>.partial`` and renamed onto
    out_path when complete: an earlier out_path (overwrite) is untouched until then,
    and an interrupted call leaves its ``.partial`` and no new out_path. Errors name
    the file, field or value (FileNotFoundError, FileExistsError without overwrite,
    GriddingError)."""
    from pdem import __version__
    from pdem.geo import ModelPlane
    from pdem.periodic import periods as periods_of

    out = Path(out_path)
    names = check_fields(fields)
    if isinstance(every, bool) or int(every) != every or every < 1:
        raise GriddingError(f"every = {every!r} must be a positive integer (take every "
                            f"N-th snapshot)", key="every", value=every)
    if dx is not None and target is not None:
        raise GriddingError("give dx or target, not both", key="dx", value=dx)
    from pdem.gridsource import RunFile, replace_or_refuse

    run = RunFile(run_path)
    try:
        cfg = run.cfg
        if dx is None and target is None and cfg.grid.target:
            target = cfg.grid.target
        plane = ModelPlane.from_config(cfg.geo)
        grid = (Grid.from_netcdf(target, plane, target_crs) if target is not None
                else Grid.from_basin(cfg, cfg.grid.dx if dx is None else dx))
        replace_or_refuse(out, overwrite)
        periods = periods_of(cfg)
        anchors = None
        if run.bonds is not None and "lead_fraction" in names:
            anchors = run.anchors_b(periods)
        partial = out.with_name(out.name + ".partial")
        lon, lat = grid.lonlat(plane)
        attrs = {"source": f"pdem {__version__}", "pdem_run": str(run.path),
                 "pdem_run_id": run.run_id, "pdem_grid": grid.source}
        with GridFile(partial, grid, lon, lat, grid.output_crs(plane),
                      {n: FIELDS[n] for n in names}, time_units(cfg.geo.start_date),
                      attrs) as writer:
            for k in range(0, len(run.times), int(every)):
                cover = run.cover(k, anchors, periods)
                writer.append(float(run.times[k]), grid_cover(grid, cover, names, plane=plane))
            writer.close(fsync=True)
        os.replace(partial, out)  # an earlier file at out is untouched until here
    finally:
        run.close()
    log.info("%s: %d records of %d x %d cells (%s)", out, len(range(0, len(run.times),
             int(every))), *grid.shape, grid.source)
    return out

# -- command line ------------------------------------------------------------------------


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="pdem grid",
        description="Grid a pdem run's floes onto a regular grid in the model plane or onto "
                    "a target grid (netCDF), and write a CF netCDF file (docs/gridding.md).")
    p.add_argument("run", metavar="RUN.h5", help="the run's output file")
    p.add_argument("-o", "--output", metavar="OUT.nc", required=True,
                   help="the netCDF file to write")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--dx", type=float, metavar="M",
                   help="cell size (m) of a grid over the run's basin (default: the run's "
                        "grid.dx)")
    g.add_argument("--target", metavar="GRID.nc",
                   help="a netCDF file whose projected x/y grid to use (e.g. a 25 km "
                        "polar stereographic product)")
    p.add_argument("--target-crs", metavar="CRS",
                   help="CRS of the target grid when the file has no grid_mapping "
                        "(e.g. EPSG:3413)")
    p.add_argument("--every", type=int, default=1, metavar="N",
                   help="grid every N-th snapshot (default 1)")
    p.add_argument("--fields", nargs="+", metavar="NAME",
                   help=f"fields to write (default all): {', '.join(FIELDS)}")
    p.add_argument("--overwrite", action="store_true", help="replace an existing OUT.nc")
    return p


def main(argv: list[str] | None = None) -> int:
    """``pdem grid RUN.h5 -o OUT.nc [--dx 25e3 | --target GRID.nc] [--every N]
    [--fields ...]``: 0 on success, 2 with one line naming the bad file, field or
    value."""
    import sys

    args = _parser().parse_args(argv)
    try:
        path = grid_output(args.run, args.output, dx=args.dx, target=args.target,
                           every=args.every, fields=args.fields, target_crs=args.target_crs,
                           overwrite=args.overwrite)
    except (OSError, ValueError) as e:
        print(f"pdem grid: error: {e}", file=sys.stderr)
        return 2
    log.info("pdem grid: wrote %s", path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
