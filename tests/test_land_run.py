"""land.path from the config to the run (pdem.experiments, pdem.cases): the land is
read, split and touched; initial floes on land are refused (issue 16)."""

import json

import pytest

from pdem import config, experiments
from pdem.geometry import GeometryError


def write(path, polygons):
    feats = [{"type": "Feature", "properties": {},
              "geometry": {"type": "Polygon", "coordinates": [p]}} for p in polygons]
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    return str(path)


def square(x0, y0, a):
    return [[x0, y0], [x0 + a, y0], [x0 + a, y0 + a], [x0, y0 + a], [x0, y0]]


def test_a_floe_driven_onto_an_island_from_the_config_touches_it(tmp_path):
    island = write(tmp_path / "island.geojson", [square(20e3, 8e3, 4e3)])
    floes = write(tmp_path / "floes.geojson", [square(16.98e3, 8.5e3, 3e3)])  # 20 m off
    cfg = config.apply_overrides(config.Config(), [
        "domain.size=[40000.0, 20000.0]", "domain.walls=[]", "domain.layout=file",
        f"domain.floe_file={floes}", "domain.floe_crs=model", f"land.path={island}",
        "land.crs=model", "land.max_piece_size=1000", "wind.kind=uniform", "wind.speed=20",
        "time.t_end=1500", "time.diagnostics_interval=500", "drag.coriolis=false"])
    recs = experiments.run(cfg)
    assert max(r["n_land_contacts"] for r in recs) == 1
    assert recs[-1]["n_contacts"] == 0


def test_initial_floes_on_land_are_refused_naming_the_land_file(tmp_path):
    island = write(tmp_path / "island.geojson", [square(40e3, 40e3, 20e3)])
    cfg = config.apply_overrides(config.Config(), [
        "domain.n_floes=100", f"land.path={island}", "land.crs=model", "time.t_end=10"])
    with pytest.raises(GeometryError, match=r"island\.geojson.*floe .*on land"):
        experiments.run(cfg)


def test_initial_floes_on_land_are_clipped_when_the_config_asks(tmp_path, caplog):
    """land.initial_floes = clip: the land is cut out of the Voronoi floes (shapely
    oracle: the ice left is the floes' area minus the land's), the rest stays, and the
    run starts with floes clear of the land."""
    import numpy as np
    import shapely

    from pdem import cases

    island = write(tmp_path / "island.geojson", [square(40e3, 40e3, 20e3)])
    cfg = config.apply_overrides(config.Config(), [
        "domain.n_floes=100", "domain.shrink=0.2", f"land.path={island}", "land.crs=model",
        "land.initial_floes=clip"])
    floes = cases.initial_floes(cfg)
    _, polygons, _ = cases.land_from_config(cfg)
    clipped, report = cases.clip_to_ocean(floes, polygons, island)
    land = shapely.box(40e3, 40e3, 60e3, 60e3)
    before = shapely.union_all([shapely.Polygon(floes.polygon(i)) for i in range(floes.n)])
    expect = shapely.area(shapely.difference(before, land))
    assert clipped.area.sum() == pytest.approx(expect, rel=1e-9)
    assert report["clipped"] > 0
    assert report["area_removed"] == pytest.approx(before.area - expect, rel=1e-6)
    cases.check_clear_of_land(clipped, polygons, island)  # raises if any floe is on land
    assert np.all(clipped.area > 0)
    import logging

    with caplog.at_level(logging.INFO, logger="pdem"):  # the message goes through logging
        recs = experiments.run(config.apply_overrides(cfg, ["time.t_end=20"]))
    assert any("land cut out of" in r.getMessage() and r.name == "pdem.experiments"
               for r in caplog.records)
    assert recs[-1]["time"] == 20.0
