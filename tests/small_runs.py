"""Small finished runs for the tests of the files made from a run's output
(tests/test_vtkhdf.py, tests/test_movie.py), each run once per test process."""

import json

from pdem import config, experiments

ISLAND = (13e3, 13e3, 4e3)  # x0, y0, side (m): a square island in the 30 km basin


def _square(x0, y0, a):
    return [[x0, y0], [x0 + a, y0], [x0 + a, y0 + a], [x0, y0 + a], [x0, y0]]


def small_run(directory, kind: str):
    """A finished run of 40 Voronoi floes, snapshots every 100 s to 300 s (4 of them).

    ``land``: the shear preset's frozen cover (bonds that fail within the first
    100 s) around a square island; ``ridged``: the ridging preset with ridged ice into
    thickness (ridges, /snapshot/ice_thickness and the centroid shifts)."""
    directory.mkdir(parents=True, exist_ok=True)
    every = ["output.snapshot_interval=100", "time.diagnostics_interval=100", "time.t_end=300",
             "domain.n_floes=40"]
    if kind == "land":
        island = directory / "island.geojson"
        island.write_text(json.dumps({"type": "FeatureCollection", "features": [
            {"type": "Feature", "properties": {},
             "geometry": {"type": "Polygon", "coordinates": [_square(*ISLAND)]}}]}))
        cfg = config.apply_overrides(config.preset("shear"), [
            *every, "domain.size=[30e3, 30e3]", "bond.sigma_n=3e3", f"land.path={island}",
            "land.crs=model", "land.initial_floes=clip", "land.max_piece_size=2000",
            "geo.start_date=2024-03-01T00:00:00"])
    else:
        cfg = config.apply_overrides(config.preset("ridging"), [
            *every, "domain.size=[20e3, 20e3]", "wind.speed=30", "contact.ridged_ice=thickness"])
    path = directory / f"{kind}.h5"
    experiments.run(cfg, output=path)
    return path


_RUNS: dict = {}


def run_file(tmp_path_factory, kind: str):
    """small_run(kind), run once per test process (tests/test_movie.py shares it)."""
    if kind not in _RUNS:
        _RUNS[kind] = small_run(tmp_path_factory.mktemp(kind), kind)
    return _RUNS[kind]
