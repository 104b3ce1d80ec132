"""Subzero.jl's tutorial channel: periodic in x, walls in y, two islands, a shear current.

The ``channel`` preset follows the domain of the Subzero.jl user tutorial
(Caltech-OCTO/Subzero.jl, docs/literate/tutorial.jl): a 200 km x 100 km channel,
periodic along x (PeriodicBoundary east and west), walls at y = 0 and 100 km
(CollisionBoundary north and south), the tutorial's two triangular islands
(``land/channel_islands.geojson``, model-plane metres, ``land.crs = "model"``: its
corners shifted by +100 km in x, as the tutorial's grid starts at x = -100 km), its
uniform 5 m/s wind along +x, floes of 1 m +- 0.25 m (uniform, per floe, from
domain.seed) covering 49 % of the channel, steps of at most its 10 s, for its
30,000 steps of 10 s (3.5 days).

Where it departs from the tutorial:

- the current is pdem's ``current.kind = "shear"``: linear in y, -0.35 m/s (toward -x)
  at the lower wall, 0 on the centre line, +0.35 m/s at the upper wall. The tutorial's
  ocean is a jet along +x, 0 at the walls and 0.35 m/s on the centre line. Here the
  two halves of the channel drift in opposite directions, so floes cross the seam both
  ways; the islands lie across the weak middle of the current, which the wind
  (about 0.08 m/s of free drift) pushes along +x;
- the floes fill the whole channel at (1 - shrink)^2 = 49 % (the tutorial: 30 floes,
  its left half at 50 %, its right half empty): 300 Voronoi cells shrunk by 30 %,
  each cell on or near an island cut back along one island side (channel_floes);
- pdem's contact law (the field calibration of docs/model.md §7 with the field
  stiffness rule, pdem.stiffness: typical floes closing at 0.5 m/s stop within 1 % of
  their size), no fracture, no Coriolis, pdem's drag (Table 1).

docs/model.md §11 has the default run's numbers.

Writes ``<output>.h5``, the initial floes ``<output>_floes.geojson`` (model-plane
metres, a ``thickness`` per floe; the run reads them with ``domain.layout = "file"``)
and the figure ``<output>_channel.png`` (floes coloured by speed over the islands and
the current at four times; floes that have crossed the seam outlined in red, floes on
the seam drawn on both sides), and prints a summary: floes, steps, wall time,
floe-steps/s, mean drift, island contacts (the ``n_land_contacts`` diagnostic) and
the floes that crossed the seam.

    mpirun -n 2 python -m mpi4py drivers/channel.py [--t-end 300000] [--set ...]
        [--output output/channel.h5] [--quiet] [--overwrite] [--restart latest]
"""

import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np
from mpi4py import MPI

import pdem.catch_signals  # noqa: F401  (first: hold a stop signal from the start)
from pdem import cli

ROOT = Path(__file__).resolve().parents[1]

#: Half-range of the floe thickness as a fraction of ice.thickness (the tutorial's
#: hmean = 1 m, delta h = 0.25 m): thickness uniform in h (1 +- 0.25).
THICKNESS_SPREAD = 0.25
#: A cut floe smaller than this fraction of the mean floe area is dropped.
MIN_AREA_FRACTION = 0.1
#: The figure shows this fraction of Lx beyond each end of the channel (the images).
MARGIN = 0.04


def resolve_land(cfg):
    """cfg with a relative land.path that does not exist from here taken from the
    repository root (where land/channel_islands.geojson lies)."""
    path = cfg.land.path
    if path and not Path(path).is_absolute() and not Path(path).exists() \
            and (ROOT / path).exists():
        return dataclasses.replace(cfg, land=dataclasses.replace(cfg.land,
                                                                 path=str(ROOT / path)))
    return cfg


def figure_path(output: Path, fig: str, suffix: str = ".png") -> Path:
    return output.with_name(f"{output.stem}_{fig}{suffix}")


def _clear(cell, land, gap: float) -> bool:
    """Whether the shapely polygon `cell` lies at least `gap` m from the land (gap 0:
    does not overlap it)."""
    if gap > 0.0:
        return land.distance(cell) >= gap * (1.0 - 1e-9)
    return cell.intersection(land).area <= 1e-9 * cell.area


def _cut_from_land(cell, land, gap: float):
    """The largest part of the convex shapely polygon `cell` that lies beyond one edge
    of the land's exteriors (the half-plane at least `gap` m outside the edge's line)
    and `gap` m clear of all land (_clear): convex again; None when no edge gives
    one."""
    import shapely
    from shapely.geometry.polygon import orient

    x0, y0, x1, y1 = cell.bounds
    reach = 4.0 * (math.hypot(x1 - x0, y1 - y0) + gap)
    best, best_area = None, 0.0
    near = cell.buffer(gap + 1e-6 * reach)
    for g in shapely.get_parts(land):
        if not g.intersects(near):
            continue
        ring = np.asarray(orient(g, 1.0).exterior.coords)
        a, b = ring[:-1], ring[1:]
        edges = shapely.linestrings(np.stack([a, b], axis=1))
        for k in np.flatnonzero(shapely.intersects(edges, near)):
            d = b[k] - a[k]
            t = d / np.hypot(*d)
            n = np.array([t[1], -t[0]])  # outward: the exterior is counter-clockwise
            p = a[k] + gap * n
            half = shapely.Polygon([p - reach * t, p + reach * t, p + reach * (t + n),
                                    p + reach * (n - t)])
            piece = cell.intersection(half)
            if piece.geom_type != "Polygon" or piece.area <= best_area:
                continue
            if not _clear(piece, land, gap):
                continue
            best, best_area = piece, piece.area
    return best


def channel_floes(cfg) -> tuple[list[np.ndarray], np.ndarray]:
    """The initial floes of the channel: (polygons, m, counter-clockwise, not closed;
    thicknesses, m). A Voronoi field of domain.n_floes cells of the basin shrunk by
    domain.shrink (pdem.geometry.voronoi_field, from domain.seed). A cell closer to
    the land (land.path, continued across the periodic seam) than gap = shrink D / 2
    (D = sqrt(Lx Ly / n): about what shrinking takes off each side of a cell), or on
    it, is cut back to the half-plane gap beyond the one island side that keeps most
    of it, so that it stays convex; cut floes under MIN_AREA_FRACTION of the mean
    floe area (1 - shrink)^2 D^2 are dropped. Thickness uniform in
    ice.thickness (1 +- THICKNESS_SPREAD), from domain.seed. (The one place the field
    is made: ocean seeding at a target concentration can replace it.)"""
    import shapely

    from pdem.cases import land_polygons
    from pdem.geometry import voronoi_field
    from pdem.periodic import periodic_land, periods

    d = cfg.domain
    lx, ly = d.size
    field = voronoi_field(domain=d.size, n_floes=d.n_floes, seed=d.seed, shrink=d.shrink)
    cells = [shapely.Polygon(field.polygon(i)) for i in range(field.n)]
    spacing = math.sqrt(lx * ly / d.n_floes)
    polygons = periodic_land(land_polygons(cfg)[0], periods(cfg)) if cfg.land.path else []
    if polygons:
        land = shapely.union_all(polygons)
        shapely.prepare(land)
        gap = 0.5 * d.shrink * spacing
        min_area = MIN_AREA_FRACTION * ((1.0 - d.shrink) * spacing) ** 2
        kept = []
        for c in cells:
            if _clear(c, land, gap):
                kept.append(c)
                continue
            piece = _cut_from_land(c, land, gap)
            if piece is not None and piece.area >= min_area:
                kept.append(piece)
        cells = kept
    polys = [np.asarray(shapely.geometry.polygon.orient(c, 1.0).exterior.coords)[:-1]
             for c in cells]
    rng = np.random.default_rng((d.seed, 16))
    h = cfg.ice.thickness
    thickness = rng.uniform(h * (1 - THICKNESS_SPREAD), h * (1 + THICKNESS_SPREAD), len(polys))
    return polys, thickness


def write_floes(path: Path, polys: list[np.ndarray], thickness: np.ndarray) -> Path:
    """A GeoJSON FeatureCollection of the floes in model-plane metres (read with
    domain.floe_crs = "model"), a ``thickness`` (m) per feature; floats written by
    repr, so the file gives back the same bits."""
    feats = [{"type": "Feature", "properties": {"thickness": float(h)},
              "geometry": {"type": "Polygon",
                           "coordinates": [[[float(x), float(y)] for x, y in
                                            np.vstack([p, p[:1]])]]}}
             for p, h in zip(polys, thickness, strict=True)]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps({"type": "FeatureCollection", "name": "channel floes",
                               "features": feats}))
    tmp.replace(path)
    return path


def case(cfg, output: Path, *, write: bool = True):
    """The configuration the channel runs: land.path resolved (resolve_land) and, for
    domain.layout = "voronoi", the field of channel_floes in ``<output>_floes.geojson``
    (written when `write`), read back with domain.layout = "file" (and the stiffness
    rule's contact.design_floe_size kept at the Voronoi field's). Other layouts run as
    they are."""
    from pdem import config, stiffness

    cfg = resolve_land(cfg)
    if cfg.domain.layout != "voronoi":
        return cfg
    path = figure_path(output, "floes", ".geojson")
    if write:
        write_floes(path, *channel_floes(cfg))
    contact = cfg.contact
    if contact.allowed_overlap is not None and contact.design_floe_size is None:
        contact = dataclasses.replace(contact, design_floe_size=stiffness.floe_size(cfg))
    domain = dataclasses.replace(cfg.domain, layout="file", floe_file=str(path),
                                 floe_crs="model")
    return config.validate(dataclasses.replace(cfg, domain=domain, contact=contact),
                           "channel")


def prepare(cfg, output: Path, restart, comm):
    """case() on every rank, the floe file written by rank 0 (not on a restart: the
    floes come from the checkpoint); returns (cfg, exit status): bad input (a land
    file, an unwritable floe file) is one error line from rank 0 and status 2 on
    every rank."""
    error, run_cfg = None, None
    if comm.Get_rank() == 0:
        try:
            run_cfg = case(cfg, output, write=not restart)
        except (*cli.input_errors(), OSError) as e:
            error = " ".join(str(e).split())
            sys.stderr.write(f"channel: error: {error}\n")
            sys.stderr.flush()
    if comm.bcast(error, root=0) is not None:
        return None, cli.EXIT_BAD_INPUT
    if comm.Get_rank() != 0:
        run_cfg = case(cfg, output, write=False)
    return run_cfg, 0


def unwrapped_x(x: np.ndarray, lx: float) -> np.ndarray:
    """Snapshot x (m, time x floe, wrapped into [0, Lx)) made continuous in time: a
    step of more than Lx / 2 between snapshots is a crossing of the seam."""
    dx = np.diff(x, axis=0)
    dx -= lx * np.round(dx / lx)
    return np.concatenate([x[:1], x[:1] + np.cumsum(dx, axis=0)], axis=0)


def seam_crossings(x: np.ndarray, lx: float) -> np.ndarray:
    """How many times each floe crossed the seam up to each snapshot (time x floe)."""
    jumps = np.abs(np.diff(x, axis=0)) > 0.5 * lx
    return np.concatenate([np.zeros((1, x.shape[1]), dtype=int),
                           np.cumsum(jumps, axis=0)], axis=0)


def _draw_current(ax, cfg, t: float) -> None:
    """The current's x component as a pale background, and arrows at three columns."""
    from pdem.forcing import flow_from_config

    lx, ly = cfg.domain.size
    cur = flow_from_config(cfg.current, cfg.domain.size, cfg.geo, "current")
    gx, gy = np.meshgrid(np.linspace(-MARGIN * lx, (1 + MARGIN) * lx, 89),
                         np.linspace(0, ly, 41))
    u, _ = cur.evaluate(gx.ravel(), gy.ravel(), t)
    top = max(float(np.max(np.abs(u))), 1e-9)
    ax.pcolormesh(gx / 1e3, gy / 1e3, u.reshape(gx.shape), cmap="RdBu_r", vmin=-2 * top,
                  vmax=2 * top, shading="auto", alpha=0.5, zorder=0)
    ys = np.linspace(0.1 * ly, 0.9 * ly, 5)
    for xc in (0.25 * lx, 0.75 * lx):
        uq, vq = cur.evaluate(np.full_like(ys, xc), ys, t)
        ax.quiver(np.full_like(ys, xc) / 1e3, ys / 1e3, uq, vq, color="navy", pivot="middle",
                  width=0.003, scale=top / (0.12 * lx / 1e3), scale_units="xy", angles="xy",
                  zorder=5, alpha=0.7)


def _draw_land(ax, land) -> None:
    """The land pieces in km, grey (pdem.plotting.LAND_COLOR)."""
    from matplotlib.collections import PolyCollection

    from pdem.plotting import LAND_COLOR

    if land is not None and land.n:
        ax.add_collection(PolyCollection([p / 1e3 for p in land.polygons()],
                                         facecolors=LAND_COLOR, edgecolors=LAND_COLOR,
                                         linewidths=0.3, zorder=1))


def figure(cfg, path: Path, output: Path) -> Path:
    """Floes coloured by speed over the islands and the current at four snapshots
    (rank 0), with MARGIN x Lx of the periodic images beyond each end (pale); floes
    that have crossed the seam outlined in red."""
    from matplotlib.collections import PolyCollection
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    from pdem import open_output
    from pdem.output import open_land
    from pdem.plotting import floe_polygons

    ds = open_output(path)
    lx, ly = cfg.domain.size
    times = ds["time"].values
    x = ds["x"].values
    crossed = seam_crossings(x, lx) > 0
    speed = np.hypot(ds["u"].values, ds["v"].values)
    picks = sorted({round(q * (len(times) - 1)) for q in (0, 1 / 3, 2 / 3, 1)})
    norm = Normalize(0.0, max(float(np.nanmax(speed)), 1e-3))
    land = open_land(path)
    fig = Figure(figsize=(8.6, 4.0 * len(picks) + 0.9), layout="constrained")
    axes = np.atleast_1d(fig.subplots(len(picks), 1, sharex=True))
    pc = None
    for ax, k in zip(axes, picks, strict=True):
        _draw_current(ax, cfg, float(times[k]))
        _draw_land(ax, land)
        ok = np.flatnonzero(np.isfinite(x[k]))
        polys, colors, edges, widths = [], [], [], []
        for j, p in zip(ok, floe_polygons(ds, k), strict=True):
            shifts = [s for s in (-lx, 0.0, lx) if p[:, 0].max() + s > -MARGIN * lx
                      and p[:, 0].min() + s < (1 + MARGIN) * lx]
            for s in shifts:
                polys.append((p + np.array([s, 0.0])) / 1e3)
                colors.append(speed[k, j])
                edges.append("crimson" if crossed[k, j] else "0.25")
                widths.append(0.9 if crossed[k, j] else 0.25)
        pc = PolyCollection(polys, array=np.array(colors), cmap="viridis", norm=norm,
                            edgecolors=edges, linewidths=widths, zorder=2)
        ax.add_collection(pc)
        ax.axhline(0, color="k", lw=2.5, zorder=4)
        ax.axhline(ly / 1e3, color="k", lw=2.5, zorder=4)
        for x0, x1 in ((-MARGIN * lx, 0.0), (lx, (1 + MARGIN) * lx)):  # beyond the seam
            ax.axvspan(x0 / 1e3, x1 / 1e3, color="white", alpha=0.55, lw=0, zorder=3.5)
        for xs in (0.0, lx / 1e3):
            ax.axvline(xs, color="m", lw=1.5, ls="--", zorder=4)
        ax.set_xlim(-MARGIN * lx / 1e3, (1 + MARGIN) * lx / 1e3)
        ax.set_ylim(-0.02 * ly / 1e3, 1.02 * ly / 1e3)
        ax.set_aspect("equal")
        ax.set_ylabel("y (km)")
        n_cross = int(np.count_nonzero(crossed[k]))
        ax.set_title(f"t = {times[k] / 3600:.0f} h: {n_cross} of {len(ok)} floes have "
                     f"crossed the seam (red)", fontsize=9)
    axes[-1].set_xlabel("x (km)")
    cax = axes[-1].inset_axes([0.25, -0.34, 0.5, 0.045])
    fig.colorbar(pc, cax=cax, orientation="horizontal", label="floe speed (m/s)")
    c = cfg.current
    fig.suptitle(f"Subzero.jl's tutorial channel in pdem: islands (grey), shear current "
                 f"±{c.speed:g} m/s (background: red +x, blue -x), wind {cfg.wind.speed:g} m/s "
                 f"along +x;\nwalls (black) at y = 0 and {ly / 1e3:g} km, the periodic seam "
                 f"x = 0 = {lx / 1e3:g} km (dashed magenta), beyond it the periodic images "
                 f"(pale)", fontsize=9)
    out = figure_path(output, "channel")
    fig.savefig(out, dpi=90)
    return out


def statistics(cfg, path: Path, rec: list[dict]) -> dict:
    """The summary's numbers from the output file."""
    from pdem import open_output
    from pdem.forcing import flow_from_config

    ds = open_output(path)
    lx, ly = cfg.domain.size
    x, y = ds["x"].values, ds["y"].values
    u, v = ds["u"].values[-1], ds["v"].values[-1]
    ok = np.isfinite(x[-1])
    cur = flow_from_config(cfg.current, cfg.domain.size, cfg.geo, "current")
    uc, _ = cur.evaluate(x[-1][ok], y[-1][ok], float(ds["time"].values[-1]))
    upper = y[-1][ok] > 0.5 * ly
    crossings = seam_crossings(x, lx)[-1]
    ux = unwrapped_x(x, lx)
    land = [r.get("n_land_contacts", 0) for r in rec]
    return {
        "floes": int(ok.sum()), "steps": int(rec[-1]["step"]), "time": float(rec[-1]["time"]),
        "speed": float(np.mean(np.hypot(u[ok], v[ok]))),
        "u_upper": float(np.mean(u[ok][upper])) if upper.any() else float("nan"),
        "u_lower": float(np.mean(u[ok][~upper])) if (~upper).any() else float("nan"),
        "uc_upper": float(np.mean(uc[upper])) if upper.any() else float("nan"),
        "uc_lower": float(np.mean(uc[~upper])) if (~upper).any() else float("nan"),
        "dx_upper": float(np.mean((ux[-1] - ux[0])[ok][upper])) if upper.any() else 0.0,
        "dx_lower": float(np.mean((ux[-1] - ux[0])[ok][~upper])) if (~upper).any() else 0.0,
        "crossed": int(np.count_nonzero(crossings > 0)),
        "crossings": int(crossings.sum()),
        "land_max": int(max(land)), "land_final": int(land[-1]),
        "land_records": int(np.count_nonzero(land)), "records": len(rec),
    }


def summary(st: dict, wall: float, n_ranks: int) -> str:
    """The printed summary of the run."""
    return "\n".join([
        "Subzero.jl's tutorial channel (periodic in x, walls in y, two islands):",
        f"  {st['floes']} floes, after {st['time'] / 3600:.1f} h: mean drift speed "
        f"{st['speed']:.3f} m/s; upper half u = {st['u_upper']:+.3f} m/s (current "
        f"{st['uc_upper']:+.3f}), lower half u = {st['u_lower']:+.3f} m/s (current "
        f"{st['uc_lower']:+.3f}); mean displacement along x {st['dx_upper'] / 1e3:+.1f} km "
        f"(upper), {st['dx_lower'] / 1e3:+.1f} km (lower)",
        f"  island contacts (n_land_contacts): at most {st['land_max']} at once, "
        f"{st['land_final']} at the end, some in {st['land_records']} of "
        f"{st['records']} records",
        f"  {st['crossed']} floes crossed the seam ({st['crossings']} crossings in all)",
        f"  {st['steps']} steps in {wall:.0f} s on {n_ranks} rank(s), "
        f"{st['steps'] * st['floes'] / max(wall, 1e-9):.3g} floe-steps/s"])


def progress_fields(rec: dict) -> str:
    return (f"contacts {rec['n_contacts']:4d}  island {rec.get('n_land_contacts', 0):3d}"
            f"  wall {rec['n_wall_contacts']:3d}")


def main(argv: list[str] | None = None) -> int:
    """Build the channel's floes, run it, draw the figure, print the summary."""
    args, cfg = cli.parse(__doc__.splitlines()[0], preset="channel", argv=argv)
    comm = MPI.COMM_WORLD
    rank0 = comm.Get_rank() == 0
    cfg, status = prepare(cfg, args.output, args.restart, comm)
    if status:
        return status
    if rank0 and not args.quiet:
        print(f"channel: {cfg.domain.floe_file} on {comm.Get_size()} rank(s), t_end "
              f"{cfg.time.t_end:g} s -> {args.output}", flush=True)
    rec, wall, status = cli.run_case(cfg, output=args.output, args=args, driver="channel",
                                     comm=comm, label="channel", fields=progress_fields,
                                     quiet=args.quiet or not rank0)
    if status:
        return status
    if not rank0:
        return 0
    print(summary(statistics(cfg, args.output, rec), wall, comm.Get_size()))
    cli.announce_output(args.output)
    cli.announce_output(figure(cfg, args.output, args.output))
    return 0


if __name__ == "__main__":
    sys.exit(main())
