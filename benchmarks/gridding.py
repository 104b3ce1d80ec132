"""The cost of gridding one snapshot (pdem.gridding), on one rank.

The field: the packed Voronoi field of benchmarks/fields.py (10 km² mean floes,
nudged, turned, moving at random), n floes in a square basin. For each case the
median of `--repeat` calls: the exact per-cell sums (clipping every floe against
its cells, pdem.gridding.cell_sums), the fields from them (fields_from_sums), and
appending the record to a CF netCDF file (pdem.gridfile.GridFile.append); the
grid over the basin at `--dx`, and an EPSG:3413 target grid file of the same
spacing (its corners carried onto the model plane by pyproj). Then the step of the
same field (benchmarks/step.py's simulation, `--steps` steps) and the share of a run
that one record per simulated hour costs at steps of 1 s and of 10 s (the field
stiffness rule's steps, docs/model.md §5; the issue's aim: under 5 %).

    .venv/bin/python benchmarks/gridding.py [--floes 1000] [--dx 2000] [--repeat 5]
        [--steps 50]
"""

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import xarray as xr
from fields import packed_floes
from pyproj import CRS, Transformer

from pdem import config
from pdem.geo import ModelPlane
from pdem.gridding import FIELDS, Cover, Grid, cell_sums, fields_from_sums
from pdem.gridfile import GridFile, time_units


def target_file(path: Path, plane: ModelPlane, side: float, dx: float) -> None:
    """An EPSG:3413 grid of spacing dx over the basin (y descending, as NSIDC's)."""
    t = Transformer.from_crs(CRS.from_epsg(4326), CRS.from_epsg(3413), always_xy=True)
    cx, cy = t.transform(*plane.to_lonlat(side / 2, side / 2))
    n = int(np.ceil(1.2 * side / dx))
    k = np.arange(n) - (n - 1) / 2
    xr.Dataset({"crs": ((), 0, CRS.from_epsg(3413).to_cf())},
               coords={"x": ("x", cx + dx * k, {"units": "m"}),
                       "y": ("y", cy - dx * k, {"units": "m"})}).to_netcdf(path)


def median_time(fn, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def measure(label: str, grid: Grid, cover: Cover, plane: ModelPlane, repeat: int,
            tmp: Path) -> float:
    """Print the cost of one record on grid; returns it (s)."""
    cell_sums(grid, cover, plane=plane)  # compile
    t_sums, sums = median_time(lambda: cell_sums(grid, cover, plane=plane), repeat)
    t_fields, fields = median_time(lambda: fields_from_sums(grid, sums), repeat)
    lon, lat = grid.lonlat(plane)
    f = GridFile(tmp / f"{label}.nc", grid, lon, lat, grid.output_crs(plane), FIELDS,
                 time_units("2000-01-01T00:00:00"))
    t_write, _ = median_time(lambda: f.append(0.0, fields), repeat)
    f.close()
    size = (tmp / f"{label}.nc").stat().st_size / repeat
    ny, nx = grid.shape
    print(f"{label}: {cover.x.size} floes on {ny} x {nx} cells: sums {1e3 * t_sums:.1f} ms, "
          f"fields {1e3 * t_fields:.1f} ms, netCDF record {1e3 * t_write:.1f} ms "
          f"(~{size / 1e3:.0f} kB), total {1e3 * (t_sums + t_fields + t_write):.1f} ms")
    return t_sums + t_fields + t_write


def share_of_run(records: dict[str, float], n: int, steps: int) -> None:
    """Print the share of a run that one record per simulated hour costs."""
    from step import make_simulation, run_steps

    sim = make_simulation(n, 1e-4)
    run_steps(sim, 3)  # compile
    t_step = run_steps(sim, steps) / steps
    print(f"step of the same field: {1e3 * t_step:.1f} ms ({steps} steps, one rank)")
    for label, t_rec in records.items():
        shares = [t_rec / (t_rec + t_step * 3600.0 / dt) for dt in (1.0, 10.0)]
        print(f"  {label}: one record an hour is {shares[0]:.2%} of a run at dt = 1 s, "
              f"{shares[1]:.2%} at dt = 10 s")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--floes", type=int, default=1000)
    p.add_argument("--dx", type=float, default=2000.0)
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--steps", type=int, default=50, help="steps timed for the run's share")
    args = p.parse_args()
    f = packed_floes(args.floes)
    side = float(np.sqrt(args.floes * 10e6))
    cfg = config.apply_overrides(config.Config(), [f"domain.size=[{side}, {side}]"])
    plane = ModelPlane.from_config(cfg.geo)
    f.omega[:] = np.random.default_rng(2).normal(0.0, 1e-5, f.n)
    cover = Cover(f.offsets, f.world_vertices(), f.x, f.y, f.u, f.v, f.omega, f.h)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        records = {"basin grid": measure("basin grid", Grid.from_basin(cfg, args.dx), cover,
                                         plane, args.repeat, tmp)}
        target_file(tmp / "target.nc", plane, side, args.dx)
        t0 = time.perf_counter()
        target = Grid.from_netcdf(tmp / "target.nc", plane)
        print(f"EPSG:3413 target grid read and carried onto the plane in "
              f"{1e3 * (time.perf_counter() - t0):.0f} ms")
        records["EPSG:3413 target grid"] = measure("EPSG:3413 target grid", target, cover,
                                                   plane, args.repeat, tmp)
    share_of_run(records, args.floes, args.steps)


if __name__ == "__main__":
    main()
