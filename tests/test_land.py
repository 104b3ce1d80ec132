"""Land (issue 16): immovable coastlines and islands that floes touch through the
contact law of floes and walls.

Checked here: the convex pieces partition each land polygon (shapely is the oracle);
a straight coast of many pieces gives the forces of a wall in the same place (normal,
friction, ridging) to 1e-12 of their scale through a run; the normal force on a floe
at positions straddling the joints equals that of a one-piece coast to 1e-12 (no snag);
a fjord's two sides are two contacts whose state stays with its side; no floe passes
through an island in a hard push; output, figures and checkpoints hold the land; 1
and 2 ranks give the same bits, and each rank's pieces cover every floe it owns.
"""

import numpy as np
import pytest
import shapely
from mpi4py import MPI
from shapely import STRtree

import pdem
from pdem import cases, config
from pdem.checkpoint import CheckpointError, _checkpoints, read_checkpoint
from pdem.config import ConfigError
from pdem.experiments import run
from pdem.floes import FloeSet
from pdem.forcing import flow_from_config
from pdem.geometry import field_from_polygons
from pdem.kernels import polygon as kp
from pdem.kernels.contact import CPX, CPY, SX, SY
from pdem.kernels.forces import FN, FRG, FT, FVE
from pdem.land import LAND_KEY, Land
from pdem.landcontact import PX
from pdem.mechanics import ContactMechanics
from pdem.pairs import DSX, DSY, VP
from pdem.simulation import Simulation
from pdem.walls import Walls
from pdem.walls import none as no_walls

SIDE = 1040.0  # m: a 1e9 kg floe of 1 m ice


def shear_law(*sets):
    """The shear preset's contact law (P* ridging, l = 30 m), no bonds, drag or walls."""
    return config.apply_overrides(config.preset("shear"), [
        "bond.enabled=false", "drag.enabled=false", "domain.walls=[]", *sets])


def square_floe(x0, y0, side=SIDE, theta=0.0):
    sq = np.array([[0, 0], [side, 0], [side, side], [0, side]], dtype=float)
    f = FloeSet.from_field(field_from_polygons([sq], thickness=1.0), density=920.0)
    f.x[:] = x0 + side / 2
    f.y[:] = y0 + side / 2
    f.theta[:] = theta
    return f


def coast(max_piece_size):
    """A straight coast: land y in [-3 km, 0] along x in [-5, 10] km."""
    return Land.from_polygons([shapely.box(-5000.0, -3000.0, 10000.0, 0.0)], max_piece_size)


def bottom_wall():
    return Walls(("bottom",), np.zeros(1), np.zeros(1), np.zeros(1), -np.ones(1))


# --------------------------------------------------------------------- pieces


def bay_with_islands():
    """A concave coast with a hole (a lake), thousands of vertices, and a second body."""
    th = np.linspace(0.0, 2 * np.pi, 2001)[:-1]
    r = 30e3 + 8e3 * np.sin(7 * th) + 2e3 * np.sin(53 * th)
    star = shapely.Polygon(np.c_[1e5 + r * np.cos(th), 2e5 + r * np.sin(th)])
    lake = shapely.Point(1.02e5, 1.98e5).buffer(9e3, 64)
    ring = shapely.Point(1.6e5, 2e5).buffer(15e3, 256).difference(
        shapely.Point(1.62e5, 1.99e5).buffer(6e3, 64))
    return [star.difference(lake), ring]


def test_land_pieces_are_a_partition_of_each_polygon_into_small_convex_pieces():
    polys = bay_with_islands()
    size = 4000.0
    land = Land.from_polygons(polys, max_piece_size=size)
    assert land.n > 500 and land.n_bodies == 2
    off, v = land.offsets, land.verts
    for i in range(land.n):
        pv = np.ascontiguousarray(v[off[i]:off[i + 1]])
        assert kp.poly_is_convex_ccw(pv, 0, len(pv), 1e-9), i
    assert land.radius.max() <= size
    pieces = [shapely.Polygon(land.polygon(i)) for i in range(land.n)]
    for b, poly in enumerate(polys):
        mine = [p for p, body in zip(pieces, land.body, strict=True) if body == b]
        assert sum(p.area for p in mine) == pytest.approx(poly.area, rel=1e-12, abs=0)
        assert np.sum(land.area[land.body == b]) == pytest.approx(poly.area, rel=1e-12, abs=0)
        # the pieces cover the polygon and nothing else
        union = shapely.union_all(mine)
        assert union.symmetric_difference(poly).area <= 1e-12 * poly.area
    tree = STRtree(pieces)
    qi, qj = tree.query(pieces, predicate="intersects")
    pairs = qi < qj
    overlap = max(pieces[i].intersection(pieces[j]).area for i, j in zip(qi[pairs], qj[pairs],
                                                                          strict=True))
    assert overlap <= 1e-12 * size * size
    # shared faces join pieces of one body only, and the same input gives the same bits
    assert np.all(land.body[land.edge_i] == land.body[land.edge_j]) and len(land.edge_i)
    again = Land.from_polygons(polys, max_piece_size=size)
    assert again.digest() == land.digest()
    np.testing.assert_array_equal(again.verts, land.verts)


def test_plot_field_fills_the_land_grey():
    from pdem.geometry import plot_field, voronoi_field
    from pdem.plotting import LAND_COLOR

    land = coast(2000.0)
    ax = plot_field(voronoi_field(domain=(10e3, 10e3), n_floes=20, seed=1), land=land)
    grey = [c for c in ax.collections if len(c.get_paths()) == land.n
            and tuple(c.get_facecolor()[0][:3]) == (float(LAND_COLOR),) * 3]
    assert len(grey) == 1


def test_bad_land_polygons_are_refused_naming_the_polygon():
    bow = shapely.Polygon([(0, 0), (1, 1), (1, 0), (0, 1)])
    with pytest.raises(pdem.geometry.GeometryError, match=r"coast\.geojson: land polygon 1: "
                                                          r"invalid"):
        Land.from_polygons([shapely.box(0, 0, 1, 1), bow], source="coast.geojson")
    with pytest.raises(pdem.geometry.GeometryError, match="land polygon 0: empty"):
        Land.from_polygons([shapely.Polygon()])
    with pytest.raises(ValueError, match="max_piece_size"):
        Land.from_polygons([shapely.box(0, 0, 1, 1)], max_piece_size=0.0)


# ----------------------------------------------------------------- the contact


def test_a_straight_coast_of_many_pieces_gives_the_forces_of_a_wall():
    """A floe pushed into the coast at 3 cm/s and sliding along it at 0.5 m/s for 640 s
    (320 m, across joints): the normal, viscoelastic, ridging and friction forces, the
    ridged volume and the floe's motion are the wall's to 1e-12 of their scale."""
    cfg = shear_law()
    land = coast(200.0)
    sims = []
    for kw in (dict(land=land), dict(walls=bottom_wall())):
        f = square_floe(1090.0, 0.0)
        f.u[:], f.v[:] = 0.5, -0.03
        sims.append(Simulation(f, cfg, **kw))
    a, b = sims
    rows, pieces = [], 0
    for _ in range(3000):
        a.step()
        b.step()
        la, wb = a.mechanics.land, b.mechanics
        assert la.n == wb.nw
        if la.n:
            rows.append([la.force[0, c] for c in (FN, FVE, FRG, FT)]
                        + [wb.wforce[0, c] for c in (FN, FVE, FRG, FT)]
                        + [la.pairs.state[0, VP], wb.wall_pairs.state[0, VP]])
            pieces = max(pieces, la.nc)
    r = np.array(rows)
    assert len(r) > 2000 and pieces >= 8  # in contact throughout, over many pieces
    assert r[:, 9].max() > 1.0  # it ridged against the coast
    np.testing.assert_allclose(r[-500:, 7], 0.1 * r[-500:, 4], rtol=1e-12)  # Coulomb
    scale = np.abs(r[:, 4:8]).max(axis=0)
    assert np.all(np.abs(r[:, 0:4] - r[:, 4:8]).max(axis=0) <= 1e-12 * scale)
    assert np.abs(r[:, 8] - r[:, 9]).max() <= 1e-12 * r[:, 9].max()
    assert a.time == b.time and a.floes.x[0] - 1090 > 300.0
    for name, s in (("x", 1e4), ("y", 1e4), ("u", 0.5), ("v", 0.5), ("omega", 1e-4)):
        assert abs(getattr(a.floes, name)[0] - getattr(b.floes, name)[0]) <= 1e-12 * s, name


def one_contact(land, x, theta, depth=2.0):
    """The land contact of a fresh floe at x, turned by theta, reaching depth m into the
    coast, sliding at 0.5 m/s: (its force row, geometry row, pieces it reaches)."""
    f = square_floe(0.0, 0.0, theta=theta)
    f.x[:] = x
    f.y[:] += -depth - f.polygon(0)[:, 1].min()
    f.u[:], f.v[:], f.omega[:] = 0.5, -0.01, 1e-4
    mech = ContactMechanics(shear_law(), no_walls(), land)
    z = [np.zeros(1) for _ in range(3)]
    mech.forces(f, 0.01, *z)
    lc = mech.land
    assert lc.n == 1
    return lc.force[0].copy(), lc.geom[0].copy(), lc.nc


@pytest.mark.parametrize("theta", [0.0, 0.3])
def test_a_floe_sliding_along_a_coast_of_many_pieces_feels_no_joint(theta):
    """Flat on the coast (theta = 0, a whole face inside) or on a corner (0.3 rad), at
    401 positions over 400 m straddling two joints (pieces 200 m apart): the normal force
    and its point are those of a one-piece coast to 1e-12."""
    many, one = coast(200.0), coast(1e5)
    assert one.n == 1 and many.n > 1000
    joints = np.unique(np.round(many.verts[:, 0], 6))
    xs = np.linspace(1000.0, 1400.0, 401)
    worst = np.zeros(3)
    reached = 0
    for x in xs:
        fa, ga, nc = one_contact(many, x, theta)
        fb, gb, _ = one_contact(one, x, theta)
        reached = max(reached, nc)
        worst = np.maximum(worst, [abs(fa[FN] - fb[FN]) / fb[FN],
                                   abs(fa[FVE] - fb[FVE]) / abs(fb[FVE]),
                                   np.hypot(ga[CPX] - gb[CPX], ga[CPY] - gb[CPY]) / SIDE])
    assert reached >= 2 and np.sum((joints > 1000.0) & (joints < 1400.0 + SIDE)) >= 4
    assert np.all(worst <= 1e-12), worst


def fjord():
    """One body: a 6 x 4 km block with a 2 km wide fjord cut from y = 1 km up."""
    return Land.from_polygons([shapely.box(0, 0, 6000, 4000).difference(
        shapely.box(2000, 1000, 4000, 5000))], max_piece_size=400.0)


def test_a_floe_in_a_fjord_touches_its_two_sides_as_two_contacts():
    land = fjord()
    f = square_floe(1980.0, 2000.0, side=2040.0)  # 20 m into either side, 1 km above the head
    mech = ContactMechanics(shear_law(), no_walls(), land)
    z = [np.zeros(1) for _ in range(3)]
    mech.forces(f, 0.01, *z)
    lc = mech.land
    assert lc.n == 2
    np.testing.assert_array_equal(lc.pairs.key_b[:2], [0, 1])
    sx = lc.geom[:2, SX]
    # normals from the floe into either side: its 2 km side face and 20 m of its bottom
    # face inside either side, of 1 m ice
    assert sx[0] == pytest.approx(-2000.0, rel=1e-12) and sx[1] == pytest.approx(2000.0,
                                                                                  rel=1e-12)
    np.testing.assert_allclose(lc.geom[:2, SY], -20.0, rtol=1e-9)
    assert lc.force[0, FN] == pytest.approx(lc.force[1, FN], rel=1e-12) and lc.force[0, FN] > 0
    assert z[0][0] == pytest.approx(0.0, abs=1e-12 * lc.force[0, FN])  # they balance


def test_a_side_of_the_fjord_keeps_its_state_when_the_other_side_is_touched():
    """A floe on the right side only, slid left until it touches the left side too (whose
    pieces come first): the right contact keeps its key and spring, the left one is new."""
    land = fjord()
    f = square_floe(2010.0, 2000.0, side=2040.0)  # 50 m into the right side only
    f.v[:] = 0.001  # slides up the fjord: the friction spring loads by 1e-5 m a step
    mech = ContactMechanics(shear_law("contact.ridging=false"), no_walls(), land)
    z = [np.zeros(1) for _ in range(3)]
    mech.forces(f, 0.01, *z)
    t = mech.land.pairs
    assert t.n == 1 and t.key_b[0] == 0 and t.state[0, PX] > 4000.0
    def slip(k):
        return float(np.hypot(t.state[k, DSX], t.state[k, DSY]))

    first = slip(0)
    assert first == pytest.approx(1e-5, rel=1e-3)
    f.x[:] -= 15.0  # now 35 m into the right side and 5 m into the left one
    mech.forces(f, 0.01, *z)
    t = mech.land.pairs
    assert t.n == 2
    right = int(np.flatnonzero(t.state[:2, PX] > 4000.0)[0])
    assert t.key_b[right] == 0 and t.key_b[1 - right] == 1
    assert slip(right) == pytest.approx(2 * first, rel=1e-3)  # carried and grown
    assert slip(1 - right) == pytest.approx(first, rel=1e-3)  # started this step


def test_no_floe_passes_through_an_island_in_a_hard_push():
    """Six 1 km floes driven at 1 m/s into a round island of 132 pieces from six sides:
    none overlaps it by more than 0.1 % of its area (shapely), all are stopped or
    thrown back, each felt the island."""
    cfg = shear_law("time.dt_max=0.5")
    c = np.array([50e3, 50e3])
    island = shapely.Point(*c).buffer(3000.0, 64)
    land = Land.from_polygons([island], max_piece_size=500.0)
    assert land.n > 100
    polys, vel = [], []
    for k in range(6):
        a = 2 * np.pi * k / 6 + 0.1
        d = np.array([np.cos(a), np.sin(a)])
        sq = shapely.affinity.rotate(shapely.box(-500, -500, 500, 500), 17 * k)
        polys.append(np.asarray(shapely.affinity.translate(sq, *(c + 3800.0 * d)).exterior
                                .coords)[:-1])
        vel.append(-d)
    f = FloeSet.from_field(field_from_polygons(polys, thickness=1.0), density=920.0)
    f.u[:], f.v[:] = np.array(vel).T
    sim = Simulation(f, cfg, land=land)
    worst, touched = 0.0, np.zeros(6, dtype=bool)
    while sim.time < 600.0:
        sim.step()
        g = sim.floes
        touched[g.gid[sim.mechanics.land.ia[: sim.mechanics.land.n]]] = True
        for i in range(g.n):
            p = shapely.Polygon(g.polygon(i))
            worst = max(worst, p.intersection(island).area / p.area)
    g = sim.floes
    radial = ((g.x - c[0]) * g.u + (g.y - c[1]) * g.v) / np.hypot(g.x - c[0], g.y - c[1])
    assert touched.all() and worst < 1e-3
    assert np.all(radial > -1e-3) and np.all(np.hypot(g.x - c[0], g.y - c[1]) > 3500.0)


def test_ridged_ice_into_thickness_is_refused_with_land():
    cfg = shear_law("contact.ridged_ice=thickness")
    with pytest.raises(ConfigError, match="ridged_ice"):
        Simulation(square_floe(0.0, 10.0), cfg, land=coast(500.0))
    with pytest.raises(ConfigError, match=r"contact\.ridged_ice"):
        config.apply_overrides(cfg, ["land.path=coast.geojson"])


# ---------------------------------------------------------- field, ranks, files


def field_with_land(*sets):
    """§3.2 made small (40 km, 150 floes, wind toward -y) over a coast below the basin
    and an island in it; the floes that would overlap land removed (those
    along the coast touch it)."""
    size = 40e3
    wind = 5.0 * (100e3 / size) ** 0.5
    cfg = config.apply_overrides(config.preset("ridging"), [
        "domain.n_floes=150", f"domain.size=[{size!r}, {size!r}]", f"wind.speed={wind!r}",
        'domain.walls=["left", "right", "top"]',
        "output.snapshot_interval=50", "time.diagnostics_interval=25", *sets])
    polys = [shapely.box(-2000.0, -3000.0, size + 2000.0, 0.0),
             shapely.Point(0.5 * size, 0.3 * size).buffer(2500.0, 48)]
    return cfg, Land.from_polygons(polys, max_piece_size=1000.0, source="field_with_land")


def land_floes(cfg, land):
    floes = cases.initial_floes(cfg)
    polys = [shapely.Polygon(floes.polygon(i)) for i in range(floes.n)]
    pieces = STRtree([shapely.Polygon(p) for p in land.polygons()])
    hit = np.zeros(floes.n, dtype=bool)
    i, j = pieces.query(polys, predicate="intersects")
    over = shapely.area(shapely.intersection(np.array(polys)[i], pieces.geometries[j])) > 0
    hit[i[over]] = True
    keep = floes.take(~hit)
    keep.gid[:] = np.arange(keep.n)
    return keep


def build(cfg, land, comm=None, cut=None):
    """The field on comm; cut: where a 2-rank run's x cut starts (a fraction of the
    basin; default the balanced cut)."""
    floes = land_floes(cfg, land)
    exchange = None
    if comm is not None and comm.Get_size() > 1 and cut is None:
        from pdem.parallel.setup import decompose

        floes, exchange = decompose(floes, cfg, comm)
    elif comm is not None and comm.Get_size() > 1:
        from pdem.parallel.decomposition import Decomposition
        from pdem.parallel.exchange import FloeExchange
        from pdem.parallel.setup import halo_width

        lx, ly = cfg.domain.size
        dec = Decomposition((0.0, 0.0, lx, ly), (comm.Get_size(), 1),
                            (*np.linspace(0.0, cut * lx, comm.Get_size()), lx),
                            (0.0, ly))
        exchange = FloeExchange(comm, dec, halo_width(floes, cfg), n_total=floes.n)
        floes = exchange.scatter_initial(floes)
    return Simulation(floes, cfg, walls=cases.basin_walls(cfg),
                      wind=flow_from_config(cfg.wind, cfg.domain.size), comm=comm,
                      exchange=exchange, land=land)


def reachable(land, floes):
    """Global ids of the pieces each floe's bounding disc meets (shapely)."""
    tree = STRtree([shapely.Polygon(p) for p in land.polygons()])
    discs = [shapely.Point(x, y).buffer(r * (1 + 1e-9), 16) for x, y, r in
             zip(floes.x, floes.y, floes.radius, strict=True)]
    _, j = tree.query(discs, predicate="intersects")
    return set(land.piece[j].tolist())


def run_field(comm, steps, check_every=0):
    """The field with land over steps, the 2-rank cut starting off balance (a re-cut
    at step 40 moves it, and the ranks select their land again)."""
    cfg, land = field_with_land("parallel.rebalance_every=40")
    sim = build(cfg, land, comm, cut=0.36)
    records = []
    for k in range(steps):
        sim.step()
        if check_every and k % check_every == 0:
            held = set(sim.mechanics.land.index.land.piece.tolist())
            assert reachable(land, sim.floes) <= held
        if k % 100 == 99:
            records.append(sim.diagnostics())
    return sim, records


@pytest.mark.mpi
def test_a_field_with_land_is_bitwise_the_same_on_any_number_of_ranks(comm):
    steps = 1200
    reference, ref_recs = run_field(MPI.COMM_SELF, steps)
    sim, recs = run_field(comm, steps, check_every=97)
    assert max(r["n_land_contacts"] for r in ref_recs) > 5
    assert max(r["n_ridges"] for r in ref_recs) > 0
    assert recs == ref_recs
    idx = np.searchsorted(reference.floes.gid, sim.floes.gid)
    for name in ("x", "y", "theta", "u", "v", "omega"):
        np.testing.assert_array_equal(getattr(sim.floes, name),
                                      getattr(reference.floes, name)[idx], err_msg=name)
    if comm.Get_size() > 1:  # each rank held part of the land, and the basin was re-cut
        assert sim.mechanics.land.index.land.n < reference.land.n
        assert any(r["rebalanced"] for r in sim.rebalance_log)


def test_the_separating_axis_tests_before_clipping_agree_with_shapely():
    """The cheap tests land_geometry runs before clipping (a floe's disc beyond a piece's
    edge, then every edge of both polygons) reject only pairs that shapely finds apart,
    and the edge test rejects every pair that is apart by more than its margin (two
    disjoint convex polygons are separated by an edge of one of them)."""
    from pdem.kernels.land import _disc_outside_piece
    from pdem.kernels.sat import edge_still_separates, separating_edge

    rng = np.random.default_rng(16)
    apart = rejected = 0
    for _ in range(600):
        polys = []
        for _ in range(2):
            pts = rng.normal(size=(rng.integers(3, 9), 2)) * rng.uniform(50.0, 500.0)
            hull = shapely.convex_hull(shapely.MultiPoint(pts))
            hull = shapely.affinity.translate(hull, *rng.uniform(-600.0, 600.0, 2))
            polys.append(shapely.geometry.polygon.orient(hull, 1.0))
        a, b = (np.array(p.exterior.coords)[:-1] for p in polys)
        r = float(np.max(np.hypot(*(a - polys[0].centroid.coords[0]).T)))
        ax, ay, bx, by = (np.ascontiguousarray(c) for c in (a[:, 0], a[:, 1], b[:, 0], b[:, 1]))
        gap = shapely.distance(polys[0], polys[1])
        code = separating_edge(ax, ay, len(ax), bx, by, len(bx), r)
        sat = code >= 0
        assert not sat or edge_still_separates(ax, ay, len(ax), bx, by, len(bx), code, r)
        cx, cy = polys[0].centroid.coords[0]
        disc = _disc_outside_piece(np.array([0, len(b)]), np.ascontiguousarray(b), 0, cx,
                                   cy, r) >= 0
        if sat or disc:
            rejected += 1
            assert gap > 0.0
        if gap > 1e-6:
            apart += 1
            assert sat
    assert apart > 200 and rejected == apart


def test_the_land_candidate_list_kept_over_steps_gives_the_bits_of_a_fresh_search():
    """A skin keeps the (floe, piece) candidates over many steps (rebuilt when a floe
    has moved more than the skin), filtered each step to a fresh search's pairs."""
    runs = []
    for skin in ("0.0", "1e-6", "0.05"):  # 1e-6: a skin of mm, rebuilt every ~16 steps
        cfg, land = field_with_land(f"contact.verlet_skin={skin}")
        sim = build(cfg, land)
        recs = []
        for k in range(400):
            sim.step()
            if k % 50 == 49:
                recs.append(sim.diagnostics())
        runs.append((sim, recs))
    (fresh, ref), *kept = runs
    assert fresh.mechanics.land.builds == 0
    assert max(r["n_land_contacts"] for r in ref) > 5
    assert kept[0][0].mechanics.land.builds > 10
    assert kept[1][0].mechanics.land.builds < 5
    for sim, recs in kept:
        assert recs == ref
        for name in ("x", "y", "theta", "u", "v", "omega"):
            np.testing.assert_array_equal(getattr(sim.floes, name),
                                          getattr(fresh.floes, name), err_msg=name)


@pytest.mark.mpi
def test_the_rank_local_land_holds_every_piece_an_owned_floe_can_touch(comm):
    cfg, land = field_with_land()
    sim = build(cfg, land, comm)
    for _ in range(3):
        held = set(sim.mechanics.land.index.land.piece.tolist())
        need = reachable(land, sim.floes)
        assert need and need <= held
        for _ in range(200):
            sim.step()


@pytest.mark.mpi
def test_output_figures_and_checkpoints_hold_the_land(comm, mpi_tmp_path):
    cfg, land = field_with_land("time.t_end=120")
    ref = mpi_tmp_path / "ref.h5"
    floes = land_floes(cfg, land)
    with pytest.MonkeyPatch.context() as mp:  # the case's floes avoid the land
        mp.setattr(cases, "initial_floes", lambda c, land=None, comm=None: floes.copy())
        records = run(cfg, output=ref, comm=comm, land=land)
        out = mpi_tmp_path / "run.h5"
        cut = config.apply_overrides(cfg, ["time.t_end=70", "output.checkpoint_interval=60"])
        run(cut, output=out, comm=comm, land=land)
        first = _checkpoints(out)[0]
        assert read_checkpoint(first).land.digest() == land.digest()
        other = Land.from_polygons([shapely.box(-2000.0, -3000.0, 42e3, 0.0)], 1000.0)
        with pytest.raises(CheckpointError, match="other land"):
            run(cfg, output=out, comm=comm, restart=first, land=other)
        continued = run(cfg, output=out, comm=comm, restart=first)  # the checkpoint's land
    assert records[-1]["n_land_contacts"] > 0
    assert continued[-1] == records[-1]
    a, b = pdem.open_output(ref), pdem.open_output(out)
    for k in ("x", "y", "u", "v"):
        np.testing.assert_array_equal(a[k].values, b[k].values)
    written = pdem.output.open_land(ref)
    assert written.digest() == land.digest() and written.n_bodies == 2
    ridges = pdem.open_table(ref, "ridge")
    assert np.any(ridges["gid_b"].values <= LAND_KEY)  # ridges against the coast, by body
    if comm.Get_rank() == 0:
        import matplotlib

        matplotlib.use("Agg")
        from matplotlib.figure import Figure

        from pdem.plotting import LAND_COLOR, plot_cover

        ax = Figure().add_subplot()
        plot_cover(ax, ref)
        grey = [c for c in ax.collections if len(c.get_paths()) == land.n
                and tuple(c.get_facecolor()[0][:3]) == (float(LAND_COLOR),) * 3]
        assert grey
