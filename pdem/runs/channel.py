"""Subzero.jl's tutorial channel: periodic in x, walls in y, two islands, a shear current.

The ``channel`` preset follows the domain of the Subzero.jl user tutorial
(Caltech-OCTO/Subzero.jl, docs/literate/tutorial.jl): a 200 km x 100 km channel,
periodic along x (PeriodicBoundary east and west), walls at y = 0 and 100 km
(CollisionBoundary north and south), the tutorial's two triangular islands
(``land/channel_islands.geojson``, model-plane metres, ``land.crs = "model"``: its
corners shifted by +100 km in x, as the tutorial's grid starts at x = -100 km), its
uniform 5 m/s wind along +x, its ice concentration of 50 %, floes 1 m thick with
the spread of its 1 +- 0.25 m, steps of at most its 10 s, for its 30,000 steps of
10 s (3.5 days).

Where it departs from the tutorial:

- the current is pdem's ``current.kind = "shear"``: linear in y, -0.35 m/s (toward -x)
  at the lower wall, 0 on the centre line, +0.35 m/s at the upper wall. The tutorial's
  ocean is a jet along +x, 0 at the walls and 0.35 m/s on the centre line. Here the
  two halves of the channel drift in opposite directions, so floes cross the seam both
  ways; the islands lie across the weak middle of the current, which the wind
  (about 0.08 m/s of free drift) pushes along +x;
- the floes fill the whole channel's ocean at 50 % (the tutorial: 30 floes, its left
  half at 50 %, its right half empty): 300 floes seeded by pdem.seeding (the uniform
  law: Voronoi cells of sites in the ocean, cut straight along the islands, shrunk to
  the concentration); thickness lognormal with mean 1 m and standard deviation
  0.144 m (the tutorial's is uniform in 1 +- 0.25 m, of that standard deviation);
- pdem's contact law (the field calibration of docs/model.md §7 with the field
  stiffness rule, pdem.stiffness: typical floes closing at 0.5 m/s stop within 1 % of
  their size), no fracture, no Coriolis, pdem's drag (Table 1).

docs/model.md §12 has the default run's numbers.

Writes ``<output>.h5`` and the figure ``<output>_channel.png`` (floes coloured by
speed over the islands and the current at four times; floes that have crossed the
seam outlined in red, the periodic images beyond the seam pale), and prints a
summary: floes, steps, wall time, floe-steps/s, mean drift, island contacts (the
``n_land_contacts`` diagnostic) and the floes that crossed the seam.

    mpirun -n 2 python -m mpi4py drivers/channel.py [--t-end 300000] [--set ...]
        [--output output/channel.h5] [--quiet] [--overwrite] [--restart latest]
"""

from pathlib import Path

import numpy as np
from mpi4py import MPI

from pdem import cli, log

_log = log.get(__name__)

#: The figure shows this fraction of Lx beyond each end of the channel (the images).
MARGIN = 0.04


def figure_path(output: Path, fig: str) -> Path:
    return output.with_name(f"{output.stem}_{fig}.png")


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


def figure(cfg, path: Path, output: Path) -> Path:
    """Floes coloured by speed over the islands and the current at four snapshots
    (rank 0), with MARGIN x Lx of the periodic images beyond each end (pale); floes
    that have crossed the seam outlined in red."""
    from matplotlib.collections import PolyCollection
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    from pdem import open_output
    from pdem.output import open_land
    from pdem.plotting import draw_land, floe_polygons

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
        draw_land(ax, land, 1e-3)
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


def main(argv: list[str] | None = None, *, name: str | None = None) -> int:
    """Run the channel, draw the figure, say the summary; name: the program and default
    output name (default: the script's)."""
    args, cfg = cli.parse(__doc__.splitlines()[0], preset="channel", argv=argv, name=name,
                          data=True)
    comm = MPI.COMM_WORLD
    rank0 = comm.Get_rank() == 0
    if rank0 and not args.quiet:
        d = cfg.domain
        field = (f"{d.n_floes} floes" if d.layout == "voronoi" else d.layout) + \
            (f" at {d.concentration:g} of the ocean" if d.concentration else "")
        _log.info(f"channel: {field} on {comm.Get_size()} rank(s), t_end {cfg.time.t_end:g} s "
                  f"-> {args.output}")
    return cli.run_and_report(
        cfg, args=args, driver="channel", comm=comm, fields=progress_fields,
        report=lambda rec, wall: (summary(statistics(cfg, args.output, rec), wall,
                                          comm.Get_size()),
                                  [figure(cfg, args.output, args.output)]))

