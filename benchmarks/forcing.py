"""Cost of gridded forcing per step, and the memory it holds per rank.

1. Share of a step: the packed 16,000-floe field of benchmarks/step.py (400 km
   basin, walls on four sides, the ridging preset) placed with its corner at
   8 W, 77 N, driven by the sample files forcing/era5_wind_fram.nc (hourly
   lat/lon wind, int16 packed) and forcing/cmems_current_fram.nc (daily
   current, NaN over land read as 0). Times `--steps` steps of
   Simulation.step (fixed dt, `--repeat` times, median) and, on the same floe
   arrays, the forcing the step samples (wind and current through
   sample_pair, which maps the positions once for both), split into the map to
   grid coordinates and the interpolation kernel.
2. Memory for a month of hourly ERA5 over the Arctic (0.25 deg, 60-90 N, all
   longitudes, 744 hourly slices): writes such a file (int16 packed, zlib;
   `--month-file` keeps it), opens it lazily and samples it at the floes of a
   400 km basin (one rank) and of each half of it (two ranks): prints the
   bytes held per rank (two time slices of the local box), the size of the
   whole month in memory, and the process RSS before and after.

    .venv/bin/python benchmarks/forcing.py [--steps 20] [--repeat 3] [--month-file PATH]
"""

import argparse
import platform
import resource
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from fields import packed_floes

from pdem import cases, config
from pdem.forcing import flow_from_config
from pdem.forcing.gridded import sample_pair
from pdem.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]


def rss_mb() -> float:
    """Current resident set size (MB; /proc/self/statm, else the peak)."""
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[1])
        return pages * resource.getpagesize() / 1e6
    except (OSError, ValueError, IndexError):
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def step_share(n: int, steps: int, repeat: int) -> None:
    floes = packed_floes(n)
    side = float(np.sqrt(n * 10e6))
    cfg = config.apply_overrides(config.preset("ridging"), [
        f"domain.size=[{side},{side}]", "time.dt=0.05",
        "wind.kind=file", f"wind.path={ROOT / 'forcing/era5_wind_fram.nc'}",
        "current.kind=file", f"current.path={ROOT / 'forcing/cmems_current_fram.nc'}",
        "current.missing=zero", "geo.origin_lonlat=[-8.0,77.0]",
        "geo.start_date=2024-03-01T00:00:00"])
    wind = flow_from_config(cfg.wind, cfg.domain.size, cfg.geo, "wind")
    current = flow_from_config(cfg.current, cfg.domain.size, cfg.geo, "current")
    import warnings

    warnings.simplefilter("ignore")
    sim = Simulation(floes, cfg, walls=cases.basin_walls(cfg), wind=wind, current=current)
    for _ in range(3):
        sim.step()
    f = sim.floes
    ua, va, uw, vw = (np.empty(f.n) for _ in range(4))
    a, b = np.empty(f.n), np.empty(f.n)
    t_step, t_sample, t_map = [], [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(steps):
            sim.step()
        t_step.append((time.perf_counter() - t0) / steps)
        t0 = time.perf_counter()
        for _ in range(steps):  # as Simulation.step samples them
            sample_pair(wind, current, f.x, f.y, sim.time, ua, va, uw, vw)
        t_sample.append((time.perf_counter() - t0) / steps)
        t0 = time.perf_counter()
        for _ in range(steps):  # wind and current share one map (sample_pair)
            wind.grid.to_grid(f.x, f.y, a, b)
        t_map.append((time.perf_counter() - t0) / steps)
    step, sample, mapping = (statistics.median(x) for x in (t_step, t_sample, t_map))
    print(f"{n} floes, {steps} steps x {repeat}: step {1e3 * step:.1f} ms "
          f"({n / step:.3g} floe-steps/s); forcing (wind + current sample) "
          f"{1e3 * sample:.2f} ms = {100 * sample / step:.1f} % of the step "
          f"(map to lat/lon {1e3 * mapping:.2f} ms, interpolation and slices "
          f"{1e3 * (sample - mapping):.2f} ms)")
    print(f"  held per rank: wind {wind.held_bytes / 1e3:.0f} kB (box {wind.box}), current "
          f"{current.held_bytes / 1e3:.0f} kB; fast polar stereographic map: "
          f"{wind.grid._fast is not None}")


def month_file(path: Path) -> Path:
    import xarray as xr

    lat = np.arange(90.0, 59.99, -0.25)
    lon = np.arange(0.0, 360.0, 0.25)
    hours = np.arange(744, dtype=np.int64)
    ds = xr.Dataset(coords={
        "valid_time": ("valid_time", hours, {"units": "hours since 2024-03-01 00:00:00",
                                             "calendar": "proleptic_gregorian"}),
        "latitude": ("latitude", lat, {"units": "degrees_north"}),
        "longitude": ("longitude", lon, {"units": "degrees_east"})})
    enc = {"valid_time": {"dtype": "int64"}}
    shape = (hours.size, lat.size, lon.size)
    for name, std in (("u10", "eastward_wind"), ("v10", "northward_wind")):
        ds[name] = (("valid_time", "latitude", "longitude"), np.zeros(shape, np.float32),
                    {"units": "m s**-1", "standard_name": std})
        enc[name] = {"dtype": "int16", "scale_factor": 1e-3, "_FillValue": -32767,
                     "zlib": True, "complevel": 1, "chunksizes": (1, lat.size, lon.size)}
    ll, la = np.meshgrid(np.radians(lon), np.radians(lat))
    for k in range(0, hours.size, 48):  # a slowly turning pattern, written in blocks
        t = hours[k:k + 48, None, None]
        ds["u10"][k:k + 48] = 10.0 * np.cos(ll[None] + 0.01 * t) * np.cos(la[None])
        ds["v10"][k:k + 48] = 10.0 * np.sin(ll[None] + 0.01 * t) * np.cos(la[None])
    ds.to_netcdf(path, encoding=enc)
    return path


def month_memory(path: Path | None) -> None:
    from pdem.forcing import Grid, GriddedFlow, open_field

    tmp = None
    if path is None:
        tmp = tempfile.TemporaryDirectory()
        path = Path(tmp.name) / "era5_arctic_month.nc"
    if not path.exists():
        t0 = time.perf_counter()
        month_file(path)
        print(f"wrote {path} ({path.stat().st_size / 1e6:.0f} MB) in "
              f"{time.perf_counter() - t0:.0f} s")
    before = rss_mb()
    field = open_field(str(path), "wind", start_date="2024-03-01T00:00:00")
    opened = rss_mb()
    ny, nx = field.axis_b.size, field.axis_a.size
    whole = len(field.times) * ny * nx * 2 * 4
    side = float(np.sqrt(16000 * 10e6))
    rng = np.random.default_rng(0)
    held = []
    for rank, (x0, x1) in enumerate([(0.0, side), (0.0, side / 2), (side / 2, side)]):
        grid = Grid.from_field(field, crs="auto", origin_lonlat=(-8.0, 77.0))
        flow = GriddedFlow(field, grid)
        x = rng.uniform(x0, x1, 8000)
        y = rng.uniform(0.0, side, 8000)
        u, v = np.empty(x.size), np.empty(x.size)
        flow.sample(x, y, 15.5 * 86400.0, u, v)
        held.append((("1 rank" if rank == 0 else f"rank {rank - 1} of 2"), flow.held_bytes,
                     flow.box))
    print(f"a month of hourly ERA5 over the Arctic ({len(field.times)} x {ny} x {nx}): "
          f"u and v as float32 in memory would be {whole / 1e9:.2f} GB")
    for who, nbytes, box in held:
        print(f"  {who}: holds {nbytes / 1e6:.2f} MB (two slices of box {box})")
    print(f"  process RSS: {before:.0f} MB before opening, {opened:.0f} MB after, "
          f"{rss_mb():.0f} MB after sampling the three boxes")
    field.close()
    if tmp is not None:
        tmp.cleanup()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--sizes", type=int, nargs="+", default=[16000])
    p.add_argument("--month-file", type=Path, default=None)
    args = p.parse_args()
    print(f"{platform.processor() or platform.machine()}, one core")
    for n in args.sizes:
        step_share(n, args.steps, args.repeat)
    month_memory(args.month_file)


if __name__ == "__main__":
    main()
