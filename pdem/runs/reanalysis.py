"""A loose floe field in Fram Strait driven by gridded reanalysis-style forcing files.

The ``reanalysis`` preset: a 150 km basin whose lower-left corner lies at
6 W, 77 N on the NSIDC polar stereographic plane (EPSG:3413), 200 Voronoi floes
of 1 m ice shrunk by 50 % (open pack), no walls, Coriolis at 78 N, the ERA5-like
hourly 10 m wind ``forcing/era5_wind_fram.nc`` and the CMEMS-like daily surface
current ``forcing/cmems_current_fram.nc`` (land read as 0 m/s), from
2024-03-01T00:00 UTC for 6 h (the samples cover 47 h). Any file and place can be
given with ``--set`` (wind.path, current.path, geo.origin_lonlat, geo.start_date,
...); relative
forcing paths are looked for in the working directory, PDEM_DATA, the checkout and
the package data (pdem.datafiles).

Writes ``<output>.h5`` and the figures ``<output>_drift.png`` (floe positions at
four times over the wind speed and arrows, in the model plane) and
``<output>_speed.png`` (floe drift speed against the wind speed at the floe,
with the free-drift speed of eqs 2-3 for comparison), and prints a summary.

``--preset reanalysis_soft`` runs the same case with the field stiffness rule
(pdem.stiffness: contacts that stop two typical floes closing at 0.3 m/s within 1 %
of their size) and steps of 10 s instead of 0.03-5 s (docs/model.md §5).

    mpirun -n 2 python drivers/reanalysis.py [--preset reanalysis_soft] [--t-end 21600]
        [--set ...]
"""

import math
from pathlib import Path

import numpy as np
from mpi4py import MPI

from pdem import cli, log

_log = log.get(__name__)


def figure_path(output: Path, fig: str) -> Path:
    return output.with_name(f"{output.stem}_{fig}.png")


def progress_fields(rec: dict) -> str:
    speed = math.sqrt(2 * rec["kinetic_energy_translational"] / max(rec["_mass"], 1e-300))
    return f"rms drift {speed:5.3f} m/s  contacts {rec['n_contacts']:4d}"


def free_drift_ratio(drag) -> float:
    """|u_ice| / |U_wind| of steady free drift without Coriolis (eqs 2-3):
    r / (1 + r), r = sqrt(rho_a c_a / (rho_w c_w))."""
    r = math.sqrt(drag.rho_a * drag.c_a / (drag.rho_w * drag.c_w))
    return r / (1 + r)


def wind_at_floes(cfg, ds):
    """Wind (u, v) (m/s, model axes) at every floe centroid of every snapshot."""
    from pdem.forcing import flow_from_config

    wind = flow_from_config(cfg.wind, cfg.domain.size, cfg.geo, "wind")
    uw = np.full(ds["x"].shape, np.nan)
    vw = np.full(ds["x"].shape, np.nan)
    for k, t in enumerate(ds["time"].values):
        x, y = ds["x"].values[k], ds["y"].values[k]
        ok = np.isfinite(x)
        u, v = wind.evaluate(x[ok], y[ok], float(t))
        uw[k, ok], vw[k, ok] = u, v
    return uw, vw


def figures(cfg, path: Path, output: Path) -> list[Path]:
    """Drift over the wind field, and drift speed against wind speed (rank 0)."""
    from matplotlib.collections import PolyCollection
    from matplotlib.figure import Figure

    from pdem import open_output
    from pdem.forcing import flow_from_config
    from pdem.plotting import floe_polygons

    ds = open_output(path)
    times = ds["time"].values
    picks = sorted({round(q * (len(times) - 1)) for q in (0, 1 / 3, 2 / 3, 1)})
    wind = flow_from_config(cfg.wind, cfg.domain.size, cfg.geo, "wind")
    lx, ly = cfg.domain.size
    pad = 0.25 * max(lx, ly)
    gx, gy = np.meshgrid(np.linspace(-pad, lx + pad, 60), np.linspace(-pad, ly + pad, 60))
    fig = Figure(figsize=(4.3 * len(picks) + 0.8, 4.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(picks)))
    for ax, k in zip(axes, picks, strict=True):
        u, v = wind.evaluate(gx.ravel(), gy.ravel(), float(times[k]))
        speed = np.hypot(u, v).reshape(gx.shape)
        mesh = ax.pcolormesh(gx / 1e3, gy / 1e3, speed, cmap="Blues", vmin=0.0,
                             vmax=max(float(np.nanmax(speed)), 1.0), shading="auto")
        s = slice(None, None, 6)
        ax.quiver(gx[s, s] / 1e3, gy[s, s] / 1e3, u.reshape(gx.shape)[s, s],
                  v.reshape(gx.shape)[s, s], color="0.3", width=0.004)
        polys = [p / 1e3 for p in floe_polygons(ds, k)]
        ax.add_collection(PolyCollection(polys, facecolors="white", edgecolors="k",
                                         linewidths=0.3))
        ax.set_aspect("equal")
        ax.set_xlim(-pad / 1e3, (lx + pad) / 1e3)
        ax.set_ylim(-pad / 1e3, (ly + pad) / 1e3)
        ax.set_xlabel("x (km)")
        ax.set_ylabel("y (km)")
        ax.set_title(f"t = {times[k] / 3600:.0f} h", fontsize=10)
    fig.colorbar(mesh, ax=axes, label="wind speed (m/s)", shrink=0.8)
    lon, lat = cfg.geo.origin_lonlat
    fig.suptitle(f"Floes over the wind ({Path(cfg.wind.path).name}); basin corner at "
                 f"{lon:g}°, {lat:g}°, {cfg.geo.start_date} + t", fontsize=10)
    p1 = figure_path(output, "drift")
    fig.savefig(p1, dpi=110)

    uw, vw = wind_at_floes(cfg, ds)
    wind_speed = np.hypot(uw, vw)[1:].ravel()
    drift = np.hypot(ds["u"].values, ds["v"].values)[1:].ravel()
    ok = np.isfinite(wind_speed) & np.isfinite(drift)
    fig = Figure(figsize=(5.6, 4.4), layout="constrained")
    ax = fig.subplots()
    ax.scatter(wind_speed[ok], drift[ok], s=4, alpha=0.4, label="floes (all snapshots)")
    top = float(wind_speed[ok].max()) if ok.any() else 1.0
    ratio = free_drift_ratio(cfg.drag)
    ax.plot([0, top], [0, ratio * top], "k--",
            label=f"free drift without Coriolis, {100 * ratio:.1f} % of the wind")
    ax.set_xlabel("wind speed at the floe (m/s)")
    ax.set_ylabel("floe drift speed (m/s)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Drift speed against wind speed")
    p2 = figure_path(output, "speed")
    fig.savefig(p2, dpi=120)
    return [p1, p2]


def summary(cfg, path: Path, rec: list[dict], wall: float, n_ranks: int) -> str:
    from pdem import open_output

    ds = open_output(path)
    uw, vw = wind_at_floes(cfg, ds)
    drift = np.hypot(ds["u"].values[-1], ds["v"].values[-1])
    wind = np.hypot(uw[-1], vw[-1])
    ok = np.isfinite(drift) & np.isfinite(wind) & (wind > 0)
    steps = rec[-1]["step"]
    disp = np.hypot(ds["x"].values[-1] - ds["x"].values[0], ds["y"].values[-1] - ds["y"].values[0])
    return "\n".join([
        "floes under gridded reanalysis forcing:",
        f"  wind {cfg.wind.path}; current "
        f"{cfg.current.path if cfg.current.kind == 'file' else cfg.current.kind}",
        f"  after {rec[-1]['time'] / 3600:.1f} h: mean drift {np.nanmean(drift):.3f} m/s = "
        f"{100 * np.nanmean(drift[ok] / wind[ok]):.2f} % of the wind at the floes (free drift "
        f"without Coriolis: {100 * free_drift_ratio(cfg.drag):.2f} %); mean displacement "
        f"{np.nanmean(disp) / 1e3:.1f} km",
        f"  {steps} steps in {wall:.0f} s on {n_ranks} rank(s),"
        f" {steps * cfg.domain.n_floes / max(wall, 1e-9):.3g} floe-steps/s"])


def main(argv: list[str] | None = None, *, name: str | None = None) -> int:
    """Run the reanalysis case (or --preset reanalysis_soft), say the summary, draw the
    figures; name: the program and default output name (default: the script's)."""
    args, cfg = cli.parse(__doc__.splitlines()[0], preset="reanalysis", argv=argv,
                          presets=("reanalysis_soft",), name=name, data=True)
    comm = MPI.COMM_WORLD
    rank0 = comm.Get_rank() == 0
    if rank0 and not args.quiet:
        _log.info(f"{cfg.domain.n_floes} floes on {comm.Get_size()} rank(s), t_end "
                  f"{cfg.time.t_end:g} s -> {args.output}")
    total_mass = cfg.ice.rho_i * cfg.ice.thickness * cfg.domain.size[0] * cfg.domain.size[1] \
        * (1 - cfg.domain.shrink) ** 2

    def fields(rec):
        return progress_fields({**rec, "_mass": total_mass})

    return cli.run_and_report(
        cfg, args=args, driver="reanalysis", comm=comm, fields=fields,
        report=lambda rec, wall: (summary(cfg, args.output, rec, wall, comm.Get_size()),
                                  figures(cfg, args.output, args.output)))

