"""Sea ice in Fram Strait between the real coasts of NE Greenland and Svalbard.

The ``fram_strait`` preset (pdem.config): an 860 km x 600 km basin on a polar
stereographic plane along the Greenwich meridian (x east, y north across the
strait), the GSHHS coastlines of ``land/fram_strait_gshhs_i.geojson`` (land/README.md),
floes seeded in the ocean at 85 % concentration with areas following n(A) ~ A^-1.75
on [6, 1000] km^2 (pdem.seeding), open sides, the ERA5-like 3-hourly wind and the
CMEMS-like daily current of ``forcing/*_wide.nc`` (a low crossing the strait on a
northerly jet; the East Greenland Current), Coriolis at 79 N, steps of 10 s from the
field stiffness rule, for one day from 2024-03-01T00:00 UTC (the forcing covers 45 h).

Prints the ice area flux through a gate along 79 N from 20 W to 12 E (pdem.gates,
counted between snapshots), the floes, land pieces and wall time, and writes
``<output>.h5`` and the figures ``<output>_floes.png`` (the floes over the coast at
four times, coloured by speed, with the gate), ``<output>_gate.png`` (the area flux
and its running sum) and ``<output>_ridges.png`` (where ridges formed, against the
coast and between floes).

    mpirun -n 2 python drivers/fram_strait.py [--t-end 86400] [--set ...]
"""

from pathlib import Path

import numpy as np
from mpi4py import MPI

from pdem import cli, log

_log = log.get(__name__)

#: The gate: along 79 N from 20 W (Greenland) to 12 E (Prins Karls Forland, Svalbard).
GATE_LONLAT = ((-20.0, 79.0), (12.0, 79.0))
#: Ridges with gid_b at or below this are against land (pdem.landcontact's key range).
LAND_KEY = -(2 ** 31)


def figure_path(output: Path, fig: str) -> Path:
    return output.with_name(f"{output.stem}_{fig}.png")


def gate_xy(cfg) -> tuple[float, float, float, float]:
    """The gate's ends in the model plane (m)."""
    from pdem.geo import ModelPlane

    plane = ModelPlane.from_config(cfg.geo)
    (lon0, lat0), (lon1, lat1) = GATE_LONLAT
    x, y = plane.to_model(np.array([lon0, lon1]), np.array([lat0, lat1]))
    return float(x[0]), float(y[0]), float(x[1]), float(y[1])


def flux_through_gate(cfg, path: Path):
    """pdem.gates.GateFlux of the run's snapshots, positive southward (out of the
    Arctic: the gate runs west to east, so left to right is north to south)."""
    from pdem.gates import gate_flux_from_output

    return gate_flux_from_output(path, gate_xy(cfg))


def ridges_over_run(path: Path) -> dict[str, np.ndarray]:
    """Positions of every ridge row of every snapshot, and whether it is against land."""
    from pdem.output import open_table

    try:
        t = open_table(path, "ridge")
    except KeyError:
        return {"x": np.zeros(0), "y": np.zeros(0), "land": np.zeros(0, dtype=bool)}
    gb = t["gid_b"].values
    return {"x": t["x"].values, "y": t["y"].values, "land": gb <= LAND_KEY}


def figures(cfg, path: Path, output: Path) -> list[Path]:
    """Floes over the coast, the gate flux and the ridges (rank 0)."""
    from matplotlib.collections import PolyCollection
    from matplotlib.figure import Figure

    from pdem import open_output
    from pdem.output import open_land
    from pdem.plotting import draw_land, floe_polygons

    ds = open_output(path)
    land = open_land(path)
    times = ds["time"].values
    lx, ly = cfg.domain.size
    ax0, ay0, ax1, ay1 = gate_xy(cfg)
    picks = sorted({round(q * (len(times) - 1)) for q in (0, 1 / 3, 2 / 3, 1)})

    def frame(ax):
        draw_land(ax, land, 1e-3)
        ax.plot([ax0 / 1e3, ax1 / 1e3], [ay0 / 1e3, ay1 / 1e3], "r-", lw=1.2)
        ax.set_xlim(0, lx / 1e3)
        ax.set_ylim(0, ly / 1e3)
        ax.set_aspect("equal")
        ax.set_xlabel("x (km)")
        ax.set_ylabel("y (km)")

    fig = Figure(figsize=(3.9 * len(picks) + 1.0, 3.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(picks)))
    speed_max = max(float(np.nanmax(np.hypot(ds["u"].values, ds["v"].values))), 1e-3)
    for ax, k in zip(axes, picks, strict=True):
        polys = [p / 1e3 for p in floe_polygons(ds, k)]
        sp = np.hypot(ds["u"].values[k], ds["v"].values[k])
        sp = sp[np.isfinite(ds["x"].values[k])]
        pc = PolyCollection(polys, array=sp, cmap="viridis", clim=(0.0, speed_max),
                            edgecolors="k", linewidths=0.1)
        ax.add_collection(pc)
        frame(ax)
        ax.set_title(f"t = {times[k] / 3600:.0f} h", fontsize=10)
    fig.colorbar(pc, ax=axes, label="floe speed (m/s)", shrink=0.8)
    fig.suptitle(f"Fram Strait from {cfg.geo.start_date} (GSHHS coasts, gate along 79 N "
                 f"in red)", fontsize=10)
    p1 = figure_path(output, "floes")
    fig.savefig(p1, dpi=90)

    gf = flux_through_gate(cfg, path)
    fig = Figure(figsize=(6.0, 4.2), layout="constrained")
    a1, a2 = fig.subplots(2, 1, sharex=True)
    a1.step(gf.time / 3600, gf.flux / 1e3, where="pre")
    a1.set_ylabel("area flux (km²/s ·1e-3)")
    a1.grid(True, alpha=0.3)
    a2.plot(gf.time / 3600, gf.cumulative / 1e6)
    a2.set_ylabel("area through the gate (km²)")
    a2.set_xlabel("time (h)")
    a2.grid(True, alpha=0.3)
    a1.set_title("Ice area flux through the 79 N gate (positive: southward)")
    p2 = figure_path(output, "gate")
    fig.savefig(p2, dpi=120)

    r = ridges_over_run(path)
    fig = Figure(figsize=(6.6, 4.8), layout="constrained")
    ax = fig.subplots()
    ax.scatter(r["x"][~r["land"]] / 1e3, r["y"][~r["land"]] / 1e3, s=2, c="tab:blue",
               label=f"between floes ({int(np.count_nonzero(~r['land']))} ridge records)")
    ax.scatter(r["x"][r["land"]] / 1e3, r["y"][r["land"]] / 1e3, s=4, c="tab:red",
               label=f"against the coast ({int(np.count_nonzero(r['land']))})")
    frame(ax)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title("Where ridges formed (every snapshot)")
    p3 = figure_path(output, "ridges")
    fig.savefig(p3, dpi=120)
    return [p1, p2, p3]


def summary(cfg, path: Path, rec: list[dict], wall: float, n_ranks: int) -> str:
    from pdem import open_output
    from pdem.output import open_land

    ds = open_output(path)
    n0 = int(np.count_nonzero(np.isfinite(ds["x"].values[0])))
    n1 = int(np.count_nonzero(np.isfinite(ds["x"].values[-1])))
    land = open_land(path)
    gf = flux_through_gate(cfg, path)
    r = ridges_over_run(path)
    steps = rec[-1]["step"]
    hours = rec[-1]["time"] / 3600
    mean_flux = gf.cumulative[-1] / max(gf.time[-1] - ds["time"].values[0], 1e-9) \
        if len(gf.time) else 0.0
    return "\n".join([
        "Fram Strait:",
        f"  {n0} floes at the start, {n1} in the basin after {hours:.1f} h; "
        f"{land.n if land is not None else 0} land pieces",
        f"  area through the 79 N gate: {gf.cumulative[-1] / 1e6 if len(gf.time) else 0:.0f} "
        f"km² southward ({mean_flux * 86400 / 1e6:.0f} km²/day), "
        f"{int(gf.n_crossings.sum())} crossings",
        f"  ridge records: {int(np.count_nonzero(r['land']))} against the coast, "
        f"{int(np.count_nonzero(~r['land']))} between floes; land contacts at the end "
        f"{rec[-1].get('n_land_contacts', 0)}",
        f"  {steps} steps in {wall:.0f} s on {n_ranks} rank(s), "
        f"{steps * n0 / max(wall, 1e-9):.3g} floe-steps/s"])


def main(argv: list[str] | None = None, *, name: str | None = None) -> int:
    """Run the Fram Strait case, say the summary, draw the figures; name: the program
    and default output name (default: the script's)."""
    args, cfg = cli.parse(__doc__.splitlines()[0], preset="fram_strait", argv=argv,
                          name=name, data=True)
    comm = MPI.COMM_WORLD
    rank0 = comm.Get_rank() == 0
    if rank0 and not args.quiet:
        _log.info(f"Fram Strait on {comm.Get_size()} rank(s), t_end {cfg.time.t_end:g} s -> "
                  f"{args.output}")

    def fields(rec):
        return (f"contacts {rec['n_contacts']:5d}  land {rec.get('n_land_contacts', 0):4d}"
                f"  ridges {rec['n_ridges']:4d}")

    return cli.run_and_report(
        cfg, args=args, driver="fram_strait", comm=comm, fields=fields,
        report=lambda rec, wall: (summary(cfg, args.output, rec, wall, comm.Get_size()),
                                  figures(cfg, args.output, args.output)))

