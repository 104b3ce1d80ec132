"""Movies of a run: its snapshots as an MP4, floes coloured by a field (docs/visualisation.md).

One frame per snapshot (every N-th with ``every``): the floes coloured by the chosen
field on fixed colour limits (the range over all frames), the leads (failed bonds,
white) and ridges (red, line width growing with the ridge width), the land (grey,
pdem.plotting.draw_land), and the model time (with the date from the run's
geo.start_date). The axes are the basin, in km, the same in every frame. Frames are
drawn with matplotlib's Agg and piped to the ffmpeg that imageio-ffmpeg ships
(matplotlib's FFMpegWriter, H.264, yuv420p), so no system ffmpeg is needed.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np

from pdem.snapshots import Snapshots

__all__ = ["FIELDS", "main", "make_movie"]

#: Fields a movie can colour the floes by: name -> (label, colormap, limits), limits
#: "range" (min to max over the frames), "symmetric" (-m to m) or "ids" (mod 20).
FIELDS: dict[str, tuple[str, str, str]] = {
    "thickness": ("thickness (m)", "viridis", "range"),
    "area": ("floe area (km²)", "viridis", "range"),
    "speed": ("speed (m s⁻¹)", "magma", "range"),
    "u": ("u (m s⁻¹)", "RdBu_r", "symmetric"),
    "v": ("v (m s⁻¹)", "RdBu_r", "symmetric"),
    "omega": ("ω (rad s⁻¹)", "RdBu_r", "symmetric"),
    "theta": ("heading θ (rad)", "twilight", "range"),
    "floe_id": ("parent floe id (mod 20)", "tab20", "ids"),
    "gid": ("floe id (mod 20)", "tab20", "ids"),
    "broken_bonds": ("broken bonds of the floe", "cividis", "range"),
    "intact_bonds": ("intact bonds of the floe", "cividis", "range"),
    "ridges": ("ridges of the floe", "inferno", "range"),
}
#: Colours of the leads (open water along failed bonds: white stands out on every
#: colormap here) and of the ridges.
LEAD_COLOR, RIDGE_COLOR = "white", "tab:red"
#: Figure width (inches); the height follows the basin's aspect.
WIDTH_IN = 8.0


def _check(field: str, every: Any, fps: Any, dpi: Any) -> None:
    if field not in FIELDS:
        raise ValueError(f"field {field!r} is not one a movie can show; choose one of "
                         f"{', '.join(FIELDS)}")
    for name, value, kind in (("every", every, int), ("fps", fps, float), ("dpi", dpi, float)):
        ok = (not isinstance(value, bool) and isinstance(value, (int, float, np.number))
              and value > 0 and (kind is float or float(value).is_integer()))
        if not ok:
            need = "an integer >= 1" if kind is int else "a number > 0"
            raise ValueError(f"{name} = {value!r}: must be {need}")


def _values(st: dict[str, np.ndarray], field: str, keep: np.ndarray) -> np.ndarray:
    v = st[field][keep]
    if field == "area":
        return v * 1e-6
    if FIELDS[field][2] == "ids":
        return v % 20
    return v


def _limits(snaps: Snapshots, field: str, frames: list[int]) -> tuple[float, float]:
    kind = FIELDS[field][2]
    if kind == "ids":
        return -0.5, 19.5
    lo, hi = np.inf, -np.inf
    for k in frames:
        st = snaps.fields(k)
        v = _values(st, field, snaps.present(st))
        if v.size:
            lo, hi = min(lo, float(v.min())), max(hi, float(v.max()))
    if not np.isfinite(lo):
        lo, hi = 0.0, 1.0
    if kind == "symmetric":
        m = max(abs(lo), abs(hi)) or 1.0
        return -m, m
    if hi <= lo:
        pad = abs(lo) * 0.05 or 0.5
        return lo - pad, hi + pad
    return lo, hi


def _time_label(t: float, start: datetime | None) -> str:
    s = f"t = {t:,.0f} s"
    if t >= 3600.0:
        s += f" ({t / 3600.0:,.2f} h)"
    if start is not None:
        s += f"   {start + timedelta(seconds=float(t)):%Y-%m-%d %H:%M} UTC"
    return s


def _start_date(cfg: dict[str, Any]) -> datetime | None:
    text = cfg.get("geo", {}).get("start_date")
    if not text:
        return None
    try:
        return datetime.fromisoformat(str(text).replace("Z", ""))
    except ValueError:
        return None


def _basin(snaps: Snapshots, cfg: dict[str, Any]) -> tuple[float, float, float, float]:
    size = cfg.get("domain", {}).get("size")
    if size is not None and len(size) == 2 and min(size) > 0:
        return 0.0, float(size[0]), 0.0, float(size[1])
    st = snaps.fields(0)
    wx, wy = snaps.world(st, snaps.present(st)[snaps.owner])
    return float(wx.min()), float(wx.max()), float(wy.min()), float(wy.max())


def _even_pixels(inches: float, dpi: float) -> float:
    """Inches whose pixel count at dpi is even (H.264 with yuv420p needs even sizes)."""
    px = max(2, 2 * round(inches * dpi / 2))
    return px / dpi


def make_movie(run_path: str | os.PathLike, out_path: str | os.PathLike, *,
               field: str = "thickness", every: int = 1, fps: float = 10, dpi: float = 100,
               progress: bool = True) -> Path:
    """Write an MP4 of a run's snapshots (every N-th; the first always) and return its path.

    field: what colours the floes (FIELDS; an unknown one raises ValueError listing
    them; broken_bonds / intact_bonds need a run with bonds). fps: frames per second of
    the movie; dpi: pixels per inch of the 8-inch-wide frame. progress: a tqdm bar on
    stderr. The movie is written as ``<stem>.partial<suffix>`` and renamed when
    complete, replacing an earlier file at out_path.
    """
    _check(field, every, fps, dpi)
    import imageio_ffmpeg
    import matplotlib as mpl
    from matplotlib.animation import FFMpegWriter
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.figure import Figure
    from tqdm import tqdm

    from pdem.plotting import draw_land

    run_path, out = Path(run_path), Path(out_path)
    if out.resolve() == run_path.resolve():
        raise ValueError(f"{out}: the movie would replace the run's own file {run_path}")
    with Snapshots(run_path) as snaps:
        st0 = snaps.fields(0)
        if field not in st0:
            raise ValueError(f"{run_path}: field {field!r} needs a run with "
                             f"{'bonds' if 'bonds' in field else 'a ridge table'}; this run "
                             f"has {', '.join(n for n in FIELDS if n in st0)}")
        frames = list(range(0, len(snaps.time), int(every)))
        cfg = snaps.config()
        start = _start_date(cfg)
        x0, x1, y0, y1 = (c * 1e-3 for c in _basin(snaps, cfg))
        vmin, vmax = _limits(snaps, field, frames)
        widths = snaps.ridge["width"] if snaps.has_ridges else np.zeros(0)
        wide = float(widths.max()) if widths.size and widths.max() > 0 else 1.0
        label, cmap, _ = FIELDS[field]

        height = min(max(WIDTH_IN * 0.86 * (y1 - y0) / (x1 - x0) + 0.9, 3.0), 14.0)
        fig = Figure(figsize=(_even_pixels(WIDTH_IN, dpi), _even_pixels(height, dpi)), dpi=dpi)
        FigureCanvasAgg(fig)
        ax = fig.add_axes((0.08, 0.07, 0.76, 0.84))
        cax = fig.add_axes((0.87, 0.07, 0.025, 0.84))
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x (km)")
        ax.set_ylabel("y (km)")
        draw_land(ax, snaps.land(), scale=1e-3)
        floes = PolyCollection([], cmap=cmap, edgecolors="0.25", linewidths=0.2)
        floes.set_clim(vmin, vmax)
        ax.add_collection(floes)
        fig.colorbar(floes, cax=cax, label=label)
        leads = LineCollection([], colors=LEAD_COLOR, linewidths=1.2, zorder=3)
        ridges = LineCollection([], colors=RIDGE_COLOR, zorder=4)
        ax.add_collection(leads)
        ax.add_collection(ridges)
        title = ax.set_title("", loc="left", fontsize=10)
        fig.suptitle(f"{cfg.get('name', run_path.stem)}: floes coloured by {field}",
                     fontsize=11)

        tmp = out.with_name(f"{out.stem}.partial{out.suffix}")
        out.parent.mkdir(parents=True, exist_ok=True)
        writer = FFMpegWriter(fps=fps, codec="h264",
                              metadata={"title": f"{run_path.name}: {field}",
                                        "comment": "pdem movie"})
        try:
            with mpl.rc_context({"animation.ffmpeg_path": imageio_ffmpeg.get_ffmpeg_exe()}), \
                    writer.saving(fig, str(tmp), dpi):
                for k in tqdm(frames, desc=f"pdem movie {out.name}", unit="frame",
                              disable=not progress, file=sys.stderr):
                    _draw(snaps, k, field, floes, leads, ridges, wide)
                    title.set_text(_time_label(float(snaps.time[k]), start))
                    writer.grab_frame()
        except BaseException:
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise
        os.replace(tmp, out)
    return out


def _draw(snaps: Snapshots, k: int, field: str, floes: Any, leads: Any, ridges: Any,
          wide: float) -> None:
    """Snapshot k into the frame's collections (km); ridges 0.6 pt wide plus 2.4 pt
    times their width over the widest of the run (wide, m)."""
    st = snaps.fields(k)
    present = snaps.present(st)
    keep = np.flatnonzero(present)
    wx, wy = snaps.world(st, present[snaps.owner])
    xy = np.stack([wx, wy], axis=1) * 1e-3
    cuts = np.cumsum(snaps.counts[keep])[:-1]
    floes.set_verts(np.split(xy, cuts))
    floes.set_array(_values(st, field, keep))
    leads.set_segments(snaps.leads(k, st) * 1e-3)
    seg, width = snaps.ridges(k)
    ridges.set_segments(seg * 1e-3)
    if len(width):
        ridges.set_linewidths(0.6 + 2.4 * width / wide)


def main(argv: list[str] | None = None) -> int:
    """``pdem movie RUN.h5 -o RUN.mp4 [--field NAME] [--every N] [--fps F]``: an MP4 of
    a run. Exit status 0, or 2 with one line on stderr for a bad file or option."""
    p = argparse.ArgumentParser(
        prog="pdem movie", description="An MP4 of a run's snapshots: floes coloured by a "
        "field, leads and ridges, land, the time (docs/visualisation.md).")
    p.add_argument("run", metavar="RUN.h5", help="pdem output file")
    p.add_argument("-o", "--output", metavar="RUN.mp4",
                   help="movie to write (default: RUN.mp4 beside the run; replaced if it "
                   "exists)")
    p.add_argument("--field", default="thickness", metavar="NAME",
                   help=f"colour the floes by: {', '.join(FIELDS)} (default thickness)")
    p.add_argument("--every", type=int, default=1, metavar="N",
                   help="one frame every N snapshots (default 1)")
    p.add_argument("--fps", type=float, default=10.0, metavar="F",
                   help="frames per second (default 10)")
    p.add_argument("--dpi", type=float, default=100.0, help="pixels per inch of the 8-inch "
                   "frame (default 100)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    out = args.output if args.output is not None else Path(args.run).with_suffix(".mp4")
    try:
        path = make_movie(args.run, out, field=args.field, every=args.every, fps=args.fps,
                          dpi=args.dpi, progress=not args.no_progress)
    except (OSError, ValueError) as e:
        print(f"pdem movie: {e}", file=sys.stderr)
        return 2
    print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
