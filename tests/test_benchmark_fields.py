"""The benchmarks' packed field (benchmarks/fields.py) is a valid compressed pack at
any size: neighbours overlap slightly, no sliver cell deeply (shapely as the oracle),
and the first step of the benchmark's Simulation runs without a numerical fault."""

import sys
from pathlib import Path

import numpy as np
import pytest
import shapely

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
import fields

from pdem.floes import FloeSet

N = 20000  # large enough for sliver cells (the full nudge overlaps one by > 25 %)
MAX_OVERLAP = 0.25  # of the smaller floe's area


def world_polygons(f: FloeSet) -> np.ndarray:
    """The floes' world polygons (shapely)."""
    pid = np.repeat(np.arange(f.n), np.diff(f.offsets))
    c, s = np.cos(f.theta)[pid], np.sin(f.theta)[pid]
    bx, by = f.body_verts.T
    xy = np.c_[f.x[pid] + c * bx - s * by, f.y[pid] + s * bx + c * by]
    return shapely.polygons(shapely.linearrings(xy, indices=pid))


def overlap_fractions(f: FloeSet) -> np.ndarray:
    """Overlap area / smaller floe area for every intersecting pair."""
    polys = world_polygons(f)
    i, j = shapely.STRtree(polys).query(polys, predicate="intersects")
    keep = i < j
    i, j = i[keep], j[keep]
    area = shapely.area(shapely.intersection(polys[i], polys[j]))
    return area / np.minimum(f.area[i], f.area[j])


@pytest.fixture(scope="module")
def field():
    side = np.sqrt(N * fields.MEAN_AREA)
    field = fields.voronoi_field(domain=(side, side), n_floes=N, seed=1)
    return field, FloeSet.from_field(field)


@pytest.fixture(scope="module")
def floes(field):
    f, base = field
    return fields.nudge(base.copy(), fields.nudge_scale(f, base))


def test_same_field_as_packed_floes():
    """packed_floes is the Voronoi field nudged by nudge_scale (what the tests check)."""
    n = 2000
    f = fields.voronoi_field(domain=(np.sqrt(n * fields.MEAN_AREA),) * 2, n_floes=n, seed=1)
    base = FloeSet.from_field(f)
    h = fields.nudge(base, fields.nudge_scale(f, base))
    g = fields.packed_floes(n)
    assert np.array_equal(g.x, h.x) and np.array_equal(g.theta, h.theta)


@pytest.mark.parametrize("n", [1, 3, 5000])
def test_voronoi_clips_only_boundary_cells(monkeypatch, n):
    """voronoi_field clips only the cells crossing the domain's boundary: the same
    vertices and shared edges, bit for bit, as clipping every cell (GEOS as oracle)."""
    import pdem.geometry as geometry

    kw = {"domain": (7e4, 5e4), "n_floes": n, "seed": 3, "origin": (-2e4, 1e3)}
    fast = geometry.voronoi_field(**kw)
    monkeypatch.setattr(geometry, "_CLIP_ALL", True)
    ref = geometry.voronoi_field(**kw)
    for k in ("offsets", "verts", "edge_i", "edge_j", "edge_p0", "edge_p1"):
        assert np.array_equal(getattr(fast, k), getattr(ref, k)), k


def test_no_deep_overlap(floes):
    frac = overlap_fractions(floes)
    # A compressed pack: most floes overlap a neighbour slightly ...
    assert (frac > 0).sum() > floes.n
    assert np.median(frac[frac > 0]) < 0.05
    # ... and no pair deeply, however thin the cell.
    assert frac.max() < MAX_OVERLAP


def test_full_nudge_overlaps_slivers_deeply(field):
    """The oracle sees the failure the scaling prevents: with every floe nudged in
    full (the generator before), the same field has a pair beyond the bound."""
    frac = overlap_fractions(fields.nudge(field[1].copy(), 1.0))
    assert frac.max() > MAX_OVERLAP


def test_scale_only_narrow_floes(field):
    """Floes at least FULL_WIDTH wide, with neighbours as wide, keep the full nudge;
    the scale is the narrowest width of the floe and its neighbours over the bound."""
    f, base = field
    scale = fields.nudge_scale(f, base)
    assert 0.0 < scale.min() < 1.0
    assert (scale == 1.0).mean() > 0.7 and np.median(scale) == 1.0
    k = int(np.argmin(scale))
    nb = np.r_[f.edge_j[f.edge_i == k], f.edge_i[f.edge_j == k], k]
    w = 2 * base.area[nb] / shapely.length(world_polygons(base)[nb])
    assert np.isclose(scale[k], w.min() / (fields.FULL_WIDTH * np.sqrt(fields.MEAN_AREA)))


def test_first_step_runs(floes):
    """The field of benchmarks/scaling.py (ridging preset, walls, wind) steps."""
    from pdem import config, walls
    from pdem.forcing import UniformFlow
    from pdem.simulation import Simulation

    side = float(np.sqrt(N * fields.MEAN_AREA))
    cfg = config.apply_overrides(config.preset("ridging"), [
        "time.dt=1e-4", f"domain.size=[{side!r}, {side!r}]"])
    sim = Simulation(floes.copy(), cfg, walls=walls.box((0.0, 0.0, side, side)),
                     wind=UniformFlow(0.0, -5.0))
    sim.step()
    assert np.isfinite(sim.floes.x).all() and sim.contact_stats.n_contacts > N
