"""Figures of a run's output file: the ice cover with its leads and ridges, and time series.

Everything reads the HDF5 output (pdem.output), so a figure can be redrawn from
a finished or a running (``.partial``) file without rerunning the model.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

# draw_land and LAND_COLOR live beside plot_field (pdem.geometry draws land too)
from pdem.geometry import LAND_COLOR, draw_land
from pdem.output import open_bonds, open_land, open_output, open_table, table_at

__all__ = ["LAND_COLOR", "cover_segments", "draw_land", "floe_polygons", "plot_cover",
           "plot_series", "plot_thickness"]


def _snapshot(ds, k: int) -> int:
    return range(ds.sizes["time"])[k]


def floe_polygons(ds, k: int = -1) -> list[np.ndarray]:
    """World polygons (m) of every floe at snapshot k of an open_output Dataset."""
    k = _snapshot(ds, k)
    off = ds["vertex_offset"].values
    vx, vy = ds["vertex_x"].values, ds["vertex_y"].values
    x, y, th = (ds[n].values[k] for n in ("x", "y", "theta"))
    # ridged ice into thickness moves centroids within the floe (pdem.ridging); the
    # stored polygons are the build-time ones about the build-time centroids
    sx, sy = ((ds[n].values[k] for n in ("shift_x", "shift_y")) if "shift_x" in ds
              else (np.zeros_like(x), np.zeros_like(x)))
    polys = []
    for i in range(len(off) - 1):
        if not np.isfinite(x[i]):
            continue
        bx, by = vx[off[i]:off[i + 1]] - sx[i], vy[off[i]:off[i + 1]] - sy[i]
        c, s = np.cos(th[i]), np.sin(th[i])
        polys.append(np.stack([x[i] + c * bx - s * by, y[i] + s * bx + c * by], axis=1))
    return polys


def cover_segments(path: str | os.PathLike, k: int = -1) -> dict[str, Any]:
    """Line segments (m) at snapshot k: ``leads`` (failed bonds, drawn on floe A's
    side) and ``ridges`` (along each ridge's contact face, with its ``ridge_width``)."""
    ds = open_output(path)
    k = _snapshot(ds, k)
    x, y, th = (ds[n].values[k] for n in ("x", "y", "theta"))
    out: dict[str, Any] = {"time": float(ds["time"].values[k]), "leads": np.zeros((0, 2, 2)),
                           "ridges": np.zeros((0, 2, 2)), "ridge_width": np.zeros(0)}
    try:
        bonds = open_bonds(path)
        broken = table_at(open_table(path, "broken_bond"), k)
    except (ValueError, KeyError):
        bonds = None
    if bonds is not None and broken.sizes["row"]:
        ids = broken["bond"].values
        ga = bonds["gid_a"].values[ids]
        c, s = np.cos(th[ga]), np.sin(th[ga])
        ends = []
        for e in (0, 1):
            bx, by = bonds[f"a_x{e}"].values[ids], bonds[f"a_y{e}"].values[ids]
            ends.append(np.stack([x[ga] + c * bx - s * by, y[ga] + s * bx + c * by], axis=1))
        out["leads"] = np.stack(ends, axis=1)
    try:
        ridges = table_at(open_table(path, "ridge"), k)
    except (ValueError, KeyError):
        ridges = None
    if ridges is not None and ridges.sizes["row"]:
        cx, cy = ridges["x"].values, ridges["y"].values
        tx, ty = -ridges["ny"].values, ridges["nx"].values
        half = 0.5 * ridges["length"].values
        out["ridges"] = np.stack([np.stack([cx - half * tx, cy - half * ty], axis=1),
                                  np.stack([cx + half * tx, cy + half * ty], axis=1)], axis=1)
        out["ridge_width"] = ridges["width"].values
    return out


def plot_cover(ax, path: str | os.PathLike, k: int = -1, *, title: str | None = None,
               floes: bool = True, leads: bool = True, ridges: bool = True) -> dict[str, Any]:
    """Draw the floes (light grey), the land (grey, when the file has land), the leads
    (blue) and the ridges (red; line width proportional to the ridge width W_r) of
    snapshot k on a matplotlib Axes."""
    from matplotlib.collections import LineCollection, PolyCollection

    seg = cover_segments(path, k)
    draw_land(ax, open_land(path))
    if floes:
        ds = open_output(path)
        ax.add_collection(PolyCollection(floe_polygons(ds, k), facecolors="0.88",
                                         edgecolors="0.6", linewidths=0.2))
    if leads and len(seg["leads"]):
        ax.add_collection(LineCollection(seg["leads"], colors="tab:blue", linewidths=1.2,
                                         label=f"leads ({len(seg['leads'])} broken bonds)"))
    if ridges and len(seg["ridges"]):
        w = seg["ridge_width"]
        lw = 0.6 + 3.0 * w / max(float(w.max()), 1e-300)
        ax.add_collection(LineCollection(seg["ridges"], colors="tab:red", linewidths=lw,
                                         label=f"ridges ({len(w)})"))
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title if title is not None else f"t = {seg['time']:.0f} s")
    return seg


def plot_series(ax, runs: dict[str, Any], name: str, *, ylabel: str | None = None) -> None:
    """Plot diagnostics series `name` against time for several runs {label: Dataset
    from pdem.open_diagnostics}."""
    for label, diag in runs.items():
        ax.plot(diag["time"].values, diag[name].values, label=label)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel or name.replace("_", " "))
    ax.grid(True, alpha=0.3)
    if len(runs) > 1:
        ax.legend()


def plot_ensemble(ax, ensembles: dict[str, Any], *, ylabel: str = "") -> None:
    """Plot ensemble means against time with their spread {label: pdem.ensemble.
    EnsembleSeries}: the mean as a line, ± one standard deviation as a band, and the
    smallest and largest member as thin lines."""
    for label, e in ensembles.items():
        (line,) = ax.plot(e.time, e.mean, label=f"{label} (mean of {e.members})")
        ax.fill_between(e.time, e.mean - e.std, e.mean + e.std, color=line.get_color(),
                        alpha=0.25, linewidth=0)
        ax.plot(e.time, e.low, color=line.get_color(), linewidth=0.5, alpha=0.6)
        ax.plot(e.time, e.high, color=line.get_color(), linewidth=0.5, alpha=0.6)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)


def plot_thickness(axes, path: str | os.PathLike, k: int = -1) -> dict[str, Any]:
    """Two panels for snapshot k of a run with contact.ridged_ice = thickness: the
    floes coloured by thickness (m) on axes[0], and on axes[1] the distribution of
    ice area over thickness (area-weighted histogram, m² per bin). Returns the
    snapshot time (s) and the thickness range (m)."""
    from matplotlib.collections import PolyCollection

    from pdem.output import open_output

    ds = open_output(path)
    k = _snapshot(ds, k)
    if "ice_thickness" not in ds:
        raise ValueError(f"{path}: no ice_thickness in the snapshots (a run with "
                         f"contact.ridged_ice = thickness writes it)")
    h = ds["ice_thickness"].values[k]
    area = ds["ice_area"].values[k]
    ok = np.isfinite(h)
    polys = floe_polygons(ds, k)
    pc = PolyCollection(polys, array=h[ok], cmap="viridis", edgecolors="0.3",
                        linewidths=0.2)
    axes[0].add_collection(pc)
    axes[0].set_aspect("equal")
    axes[0].autoscale_view()
    axes[0].figure.colorbar(pc, ax=axes[0], label="thickness (m)")
    h0 = float(np.nanmin(ds["thickness"].values))
    bins = np.linspace(h0, max(float(h[ok].max()), h0 * 1.001), 31)
    axes[1].hist(h[ok], bins=bins, weights=area[ok] / 1e6, color="tab:blue")
    axes[1].set_yscale("log")
    axes[1].set_xlabel("floe thickness (m)")
    axes[1].set_ylabel("ice area (km²)")
    return {"time": float(ds["time"].values[k]), "h_min": float(h[ok].min()),
            "h_max": float(h[ok].max())}
