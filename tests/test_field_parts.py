"""Each rank builds only its part of a Voronoi field (pdem.parallel.field_parts), and the
cells, floes and nudges it owns are bit for bit those of the single-process build:
``voronoi_field(region=...)`` against the whole tessellation, the benchmark's
``packed_part`` against ``packed_floes``, and on this many ranks ``decompose_parts``
against ``decompose`` of the whole field."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
import fields

from pdem import config
from pdem.floes import PER_FLOE, FloeSet
from pdem.geometry import voronoi_field
from pdem.parallel.exchange import concat_floes, sort_by_gid
from pdem.parallel.field_parts import voronoi_part
from pdem.parallel.setup import decompose, decompose_parts

N = 4000
SIDE = float(np.sqrt(N * fields.MEAN_AREA))  # m


@pytest.fixture(scope="module")
def whole():
    return voronoi_field(domain=(SIDE, SIDE), n_floes=N, seed=3,
                         thickness=np.linspace(0.5, 2.0, N))


def assert_same_floes(a: FloeSet, b: FloeSet) -> None:
    """Every per-floe array and the polygons, bit for bit."""
    assert a.n == b.n
    for name in PER_FLOE:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_array_equal(a.offsets, b.offsets)
    assert a.body_verts.tobytes() == b.body_verts.tobytes()


@pytest.mark.parametrize("region", [(0.0, 0.0, 0.5, 1.0), (0.5, 0.0, 1.0, 1.0),
                                    (0.2, 0.3, 0.6, 0.7), (0.0, 0.0, 0.3, 0.3),
                                    (0.7, 0.9, 1.0, 1.0), (0.45, 0.0, 0.55, 1.0)])
def test_the_cells_of_a_region_are_the_whole_fields(whole, region):
    r = tuple(v * SIDE for v in region)
    part = voronoi_field(domain=(SIDE, SIDE), n_floes=N, seed=3,
                         thickness=np.linspace(0.5, 2.0, N), region=r)
    ids = part.floe_id
    # the cells whose seeds lie in the region: their centroids near it, none far outside
    assert 0 < part.n < N and (np.diff(ids) > 0).all()
    for k, g in enumerate(ids):
        assert part.polygon(k).tobytes() == whole.polygon(g).tobytes(), g
    np.testing.assert_array_equal(part.thickness, whole.thickness[ids])
    # the shared edges: those of the whole field between two cells of the part
    inside = np.zeros(N, dtype=bool)
    inside[ids] = True
    both = inside[whole.edge_i] & inside[whole.edge_j]
    np.testing.assert_array_equal(ids[part.edge_i], whole.edge_i[both])
    np.testing.assert_array_equal(ids[part.edge_j], whole.edge_j[both])
    assert part.edge_p0.tobytes() == whole.edge_p0[both].tobytes()
    assert part.edge_p1.tobytes() == whole.edge_p1[both].tobytes()
    # the floes: mass properties per floe
    a, b = FloeSet.from_field(part), FloeSet.from_field(whole).take(ids)
    a.gid[:] = ids
    assert_same_floes(a, b)


def test_a_whole_region_is_the_whole_field(whole):
    part = voronoi_field(domain=(SIDE, SIDE), n_floes=N, seed=3,
                         thickness=np.linspace(0.5, 2.0, N), region=(0.0, 0.0, SIDE, SIDE))
    assert part.verts.tobytes() == whole.verts.tobytes()
    np.testing.assert_array_equal(part.edge_i, whole.edge_i)
    with pytest.raises(ValueError, match="region must be finite"):
        voronoi_field(domain=(SIDE, SIDE), n_floes=N, region=(1.0, 0.0, 0.0, 1.0))


@pytest.mark.parametrize("n_ranks", [2, 3])
def test_the_parts_of_the_packed_field_are_the_packed_field(n_ranks):
    """benchmarks/fields.packed_part on every rank of n_ranks: each floe in one part, and
    the parts together are packed_floes (Voronoi cells, nudge scaled by the Voronoi
    neighbours, nudge draws) bit for bit."""
    ref = fields.packed_floes(N)
    parts = [fields.packed_part(N, r, n_ranks) for r in range(n_ranks)]
    gids = np.concatenate([p.gid for p in parts])
    assert np.array_equal(np.sort(gids), np.arange(N))  # each floe once
    for r, p in enumerate(parts):  # each part is the slab's floes (the unnudged centroids)
        floes, _, mine = voronoi_part(r, n_ranks, (SIDE, SIDE), N, seed=1)
        np.testing.assert_array_equal(p.gid, floes.gid[mine])
        assert floes.n < N
    assert_same_floes(sort_by_gid(concat_floes(parts)), ref)


@pytest.mark.mpi
def test_decompose_parts_is_decompose_of_the_whole_field(comm):
    """On this many ranks: the owned floes and the decomposition from the parts are those
    of decompose(packed_floes) bit for bit."""
    cfg = config.apply_overrides(config.preset("ridging"), [
        f"domain.size=[{SIDE!r}, {SIDE!r}]", "parallel.halo_skin=100.0"])
    rank, size = comm.Get_rank(), comm.Get_size()
    want, ex_whole = decompose(fields.packed_floes(N), cfg, comm)
    got, ex_parts = decompose_parts(fields.packed_part(N, rank, size), cfg, comm, N)
    try:
        assert ex_parts.decomposition == ex_whole.decomposition
        assert ex_parts.halo == ex_whole.halo
        assert_same_floes(got, want)
    finally:
        ex_whole.close()
        ex_parts.close()
    twice = fields.packed_part(N, rank, size)
    if size > 1 and rank == 0:  # a floe on two parts is refused on every rank
        twice = concat_floes([twice, fields.packed_part(N, 1, size).take([0])])
        twice = sort_by_gid(twice)
    if size > 1:
        with pytest.raises(RuntimeError, match="on 2 ranks' parts, not one"):
            decompose_parts(twice, cfg, comm, N)


@pytest.mark.mpi
@pytest.mark.parametrize("settings", [
    [],  # the ridging preset's field: constant thickness, no shrink
    ["ice.thickness_law=\"lognormal\"", "ice.thickness_std=0.3", "domain.shrink=0.02"],
    ["domain.periodic=[\"x\"]", "domain.walls=[\"bottom\", \"top\"]"],  # a seam along x
])
def test_a_run_built_in_parts_is_the_run_built_whole(comm, monkeypatch, settings):
    """pdem.experiments.run on this many ranks: a plain Voronoi field built in parts
    (parallel.field_parts, the default) gives the records of the same run with the
    whole field built on every rank, bit for bit, and never builds the whole field."""
    from pdem import cases, experiments

    cfg = config.apply_overrides(config.preset("ridging"), [
        "domain.n_floes=600", "domain.size=[60000.0, 60000.0]", "time.t_end=60.0",
        "time.diagnostics_interval=10.0", "parallel.halo_skin=100.0", *settings])
    assert cases.builds_in_parts(cfg)
    whole = experiments.run(config.apply_overrides(cfg, ["parallel.field_parts=false"]),
                            comm=comm)

    def no_whole_field(*args, **kwargs):
        raise AssertionError("the whole field was built")

    if comm.Get_size() > 1:  # on one rank the field is whole either way
        monkeypatch.setattr(cases, "initial_floes", no_whole_field)
    parts = experiments.run(cfg, comm=comm)
    assert len(parts) == len(whole) > 3
    for a, b in zip(parts, whole, strict=True):
        assert a.keys() == b.keys()
        for k in a:
            np.testing.assert_array_equal(np.asarray(a[k]), np.asarray(b[k]), err_msg=k)


@pytest.mark.parametrize("change", [
    ["domain.concentration=0.5"], ["bond.enabled=true"], ["grains.enabled=true"],
    ["parallel.field_parts=false"], ["domain.layout=\"two_squares\"", "domain.n_floes=2"]])
def test_only_plain_voronoi_fields_are_built_in_parts(change):
    """builds_in_parts: a Voronoi cover with no land, bonds or grains, unless turned off."""
    from pdem import cases

    cfg = config.preset("ridging")
    assert cases.builds_in_parts(cfg)
    assert not cases.builds_in_parts(config.apply_overrides(cfg, change))
    assert not cases.builds_in_parts(config.preset("shear"))  # frozen bonds
    assert not cases.builds_in_parts(cfg, land=object())


def test_a_part_with_a_thickness_law_is_the_whole_fields_part():
    """initial_part on each of 2 parts: the floes of initial_floes, every array bit for
    bit, with lognormal thickness and shrunk cells (the draws by the whole field's
    index), one part each."""
    from pdem import cases

    cfg = config.apply_overrides(config.preset("ridging"), [
        "domain.n_floes=900", "domain.size=[60000.0, 60000.0]",
        "ice.thickness_law=\"lognormal\"", "ice.thickness_std=0.3", "domain.shrink=0.05"])
    whole = cases.initial_floes(cfg)
    parts = [cases.initial_part(cfg, r, 2) for r in range(2)]
    assert sum(p.n for p in parts) == whole.n
    assert_same_floes(sort_by_gid(concat_floes(parts)), whole)
