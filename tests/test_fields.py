"""The floe array table (pdem/fields.py) and the lists derived from it: FloeSet, the
output file's /floe and /snapshot, checkpoints and the halo's wire format. The
expected names, dtypes and attributes below are the file formats of docs/output.md
and docs/checkpoint.md as written before the table existed."""

import dataclasses

import h5py
import numpy as np
import pytest

from pdem import cases, config, fields
from pdem import geometry as g
from pdem.checkpoint import read_checkpoint, write_checkpoint
from pdem.diagnostics import DiagnosticsState
from pdem.floes import PER_FLOE, FloeSet
from pdem.output import OutputFile
from pdem.parallel.exchange import STATE, pack_floes, unpack_floes
from pdem.ridging import RidgingState
from pdem.simulation import Simulation

N = 12

#: /floe of an output file: name -> (dtype, units, long_name, standard_name)
FLOE_GROUP = {
    "thickness": ("<f8", "m", "floe thickness", "sea_ice_thickness"),
    "area": ("<f8", "m2", "floe area", None),
    "mass": ("<f8", "kg", "floe mass", None),
    "inertia": ("<f8", "kg m2", "moment of inertia about the centroid", None),
    "floe_id": ("<i8", "1", "parent floe id", None),
}
#: /snapshot floe series, in order
SNAPSHOT = {
    "x": ("m", "centroid x", "projection_x_coordinate"),
    "y": ("m", "centroid y", "projection_y_coordinate"),
    "theta": ("rad", "heading, counter-clockwise", None),
    "u": ("m s-1", "velocity x", "sea_ice_x_velocity"),
    "v": ("m s-1", "velocity y", "sea_ice_y_velocity"),
    "omega": ("rad s-1", "angular velocity, counter-clockwise", None),
}
#: the series a run with ridged ice into thickness adds, in order
RIDGED = {
    "ice_thickness": ("m", "floe thickness", "sea_ice_thickness"),
    "ice_area": ("m2", "floe area", None),
    "shift_x": ("m", "centroid x in the build-time body frame (place /floe/vertex_xy at "
                "x + R(theta)(vertex - shift))", None),
    "shift_y": ("m", "centroid y in the build-time body frame", None),
}
#: a checkpoint's per-floe values beyond /floe and /snapshot
CHECKPOINT_VALUES = {"floe_radius": "bounding radius",
                     "floe_shift_x": "centroid in the build-time body frame",
                     "floe_shift_y": "centroid in the build-time body frame"}


@pytest.fixture(scope="module")
def floes():
    th = np.linspace(0.5, 3.0, N)
    return FloeSet.from_field(g.voronoi_field((3000.0, 2000.0), n_floes=N, seed=5, thickness=th))


def attrs(d):
    a = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in d.attrs.items()}
    return a["units"], a["long_name"], a.get("standard_name")


def test_the_table_is_floeset_s_arrays_in_order():
    assert PER_FLOE == ("gid", "x", "y", "theta", "u", "v", "omega", "h", "area", "mass",
                        "inertia", "radius", "floe_id", "shift_x", "shift_y")
    declared = {f.name: f for f in dataclasses.fields(FloeSet)}
    assert set(declared) == {*PER_FLOE, "offsets", "body_verts", "density"}
    # a FloeSet array may be left out exactly when the table gives it a default
    for a in fields.FLOE_ARRAYS:
        optional = declared[a.name].default is None
        assert optional == (a.default is not None), a.name
    assert fields.INT64 == ("gid", "floe_id")
    assert STATE == ("x", "y", "theta", "u", "v", "omega")


def test_floeset_arrays_take_the_table_s_dtypes_and_defaults(floes):
    kw = {n: getattr(floes, n).astype(np.float32) for n in PER_FLOE if n not in ("shift_x",
                                                                                  "shift_y")}
    f = FloeSet(offsets=floes.offsets, body_verts=floes.body_verts, **kw)
    for a in fields.FLOE_ARRAYS:
        assert getattr(f, a.name).dtype == a.dtype, a.name
    assert (f.shift_x == 0.0).all() and (f.shift_y == 0.0).all()
    with pytest.raises(ValueError, match=r"FloeSet\.radius must have shape \(12,\)"):
        FloeSet(offsets=floes.offsets, body_verts=floes.body_verts,
                **{**kw, "radius": np.zeros(3)})


def test_bad_entries_are_refused():
    with pytest.raises(ValueError, match="kind 'dynamic'"):
        fields.FloeArray("s", np.float64, "1", "s", "dynamic")
    with pytest.raises(ValueError, match="float32"):
        fields.FloeArray("s", np.float32, "1", "s", "state")
    with pytest.raises(KeyError, match="no per-floe array 'speed'"):
        fields.by_name("speed")


def test_an_output_file_holds_the_format_s_datasets(tmp_path, floes):
    path = tmp_path / "run.h5"
    f = floes
    shifted = f.copy()
    shifted.shift_x[:] = np.arange(N) * 0.25
    with OutputFile(path, n_floes=N) as out:
        out.write_static(f.gid, f.h, f.area, f.mass, f.inertia, f.offsets, f.body_verts,
                         f.floe_id)
        out.write_snapshot(0.0, f.gid, *(getattr(f, n) for n in STATE),
                           fields.ridged_series(shifted))
    with h5py.File(path) as h:
        floe = {n: d for n, d in h["floe"].items() if n in FLOE_GROUP}
        assert set(floe) == set(FLOE_GROUP)
        assert set(h["floe"]) - set(FLOE_GROUP) == {"vertex_offset", "vertex_xy", "floe",
                                                    "floe_offset", "vertex", "xy"}
        for name, (dtype, *labels) in FLOE_GROUP.items():
            assert floe[name].dtype.str == dtype and attrs(floe[name]) == tuple(labels), name
        np.testing.assert_array_equal(h["floe/thickness"][...], f.h)
        np.testing.assert_array_equal(h["floe/floe_id"][...], f.floe_id)
        snap = h["snapshot"]
        series = {n for n, d in snap.items() if d.ndim == 2}
        assert series == {*SNAPSHOT, *RIDGED}
        for name, labels in {**SNAPSHOT, **RIDGED}.items():
            assert snap[name].dtype.str == "<f8" and attrs(snap[name]) == labels, name
        np.testing.assert_array_equal(snap["shift_x"][0], shifted.shift_x)
        np.testing.assert_array_equal(snap["ice_thickness"][0], f.h)
    assert list(fields.ridged_series(f)) == list(RIDGED)


def test_a_checkpoint_gives_back_every_floe_array_bit_for_bit(tmp_path):
    cfg = config.apply_overrides(config.preset("ridging"), [
        f"domain.n_floes={N}", "domain.size=[4e3, 4e3]", "wind.speed=20"])
    sim = Simulation(cases.initial_floes(cfg), cfg, walls=cases.basin_walls(cfg))
    for _ in range(5):
        sim.step()
    f = sim.floes
    rng = np.random.default_rng(1)
    f.shift_x[:], f.shift_y[:] = rng.normal(size=(2, f.n))  # as ridged ice leaves them
    path = write_checkpoint(sim, tmp_path / "c.ckpt-0000000005.h5")
    with h5py.File(path) as h:
        for name, long_name in CHECKPOINT_VALUES.items():
            d = h[name]["value"]
            assert d.dtype.str == "<f8" and attrs(d) == ("m", long_name, None), name
        assert {n for n, d in h["snapshot"].items() if d.ndim == 2} == set(SNAPSHOT)
        assert set(FLOE_GROUP) <= set(h["floe"])
    back = read_checkpoint(path).floes
    for name in PER_FLOE:
        a, b = getattr(back, name), getattr(f, name)
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name
    assert back.body_verts.tobytes() == f.body_verts.tobytes()
    # the narrow interfaces diagnostics and ridging read the simulation through
    for proto in (DiagnosticsState, RidgingState):
        missing = [m for m in protocol_members(proto) if not hasattr(sim, m)]
        assert not missing, (proto.__name__, missing)


def protocol_members(proto) -> set[str]:
    """The attributes, properties and methods a typing.Protocol names."""
    out = set()
    for cls in proto.__mro__:
        if cls.__module__ in ("typing", "builtins"):
            continue
        out |= set(getattr(cls, "__annotations__", {}))
        out |= {k for k, v in vars(cls).items() if not k.startswith("__")
                and (isinstance(v, property) or callable(v))}
    return out


def test_the_halo_sends_every_array_in_table_order(floes):
    f = floes.copy()
    for k, name in enumerate(PER_FLOE):  # tell the arrays apart on the wire
        getattr(f, name)[:] = np.arange(N) + 100 * k
    buf = pack_floes(f)
    nv = len(f.body_verts)
    assert buf.size == 2 + (len(fields.FLOE_ARRAYS) + 1) * N + 2 * nv
    for k, name in enumerate(PER_FLOE):
        np.testing.assert_array_equal(buf[2 + k * N: 2 + (k + 1) * N], np.arange(N) + 100 * k,
                                      err_msg=name)
    back = unpack_floes(buf, f.density)
    for a in fields.FLOE_ARRAYS:
        x = getattr(back, a.name)
        assert x.dtype == a.dtype and x.tobytes() == getattr(f, a.name).tobytes(), a.name
