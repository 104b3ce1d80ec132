"""Robustness: mangled inputs give clean errors, and an error on one MPI rank ends the job.

1. The config loader, fuzzed (hypothesis): valid TOML texts (every preset's dump and a few
   small hand-written files) mutated line by line, byte by byte and value by value, and
   random ``--set key=value`` items built from the real keys. Every outcome is a valid
   Config (which round-trips through ``dump``) or a ConfigError naming the source.
2. The forcing reader, fuzzed: one small valid latitude/longitude wind file per example,
   spoiled at the xarray level before writing (variables dropped or renamed, attributes
   replaced, time disordered, NaN/inf, axes reversed or shuffled, extra dimensions, int16
   packing, one-point axes, text for numbers) or at the byte level after writing
   (overwritten bytes, a truncated file), then opened, placed and sampled at a few points
   inside the basin.
   Every outcome is finite values or a ForcingError naming the file.
3. MPI: an error on one rank only (a Python error, or a missing forcing file) while the
   other rank waits in a collective makes ``mpirun -n 2 python -m mpi4py`` exit non-zero
   within seconds (a control shows that without ``-m mpi4py`` the job hangs), and a
   driver given a missing forcing file or a bad value prints the error once.

The hypothesis tests are derandomized (the same examples on every run) and sized to run
in well under a minute together.
"""

import itertools
import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from hypothesis import HealthCheck, currently_in_test_context, given, note, settings
from hypothesis import event as _event
from hypothesis import strategies as st
from pyproj import Transformer

from pdem import config
from pdem.config import ConfigError
from pdem.forcing import ForcingError, Grid, GriddedFlow, open_field

ROOT = Path(__file__).resolve().parents[1]


def fuzz(n):
    """Hypothesis settings of these tests: n examples, reproducible, no deadline."""
    return settings(max_examples=n, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


# =============================================================== 1. the config loader

SOURCE = "fuzz.toml"
HAND_WRITTEN = [
    'name = "tiny"\n[ice]\nthickness = 2.0\nrho_i = 917\n',
    'preset = "shear"\n\n[bond]\nsigma_n = 3e4  # Pa\n[domain]\nn_floes = 50\n'
    'size = [1e4, 2e4]\n',
    '[geo]\norigin_lonlat = [-6.0, 77.0]\nstart_date = 2024-03-01T00:00:00\n\n'
    '[wind]\nkind = "file"\npath = "w.nc"\nmissing = "zero"\n',
    '# comment\n[time]\ndt = 0.5\nt_end = 100\n[domain]\nwalls = ["left", "top"]\n'
    '[parallel]\ndims = [2, 1]\n',
    'domain.n_floes = 3\nwind.speed = 2\nwind.direction_deg = -45.5\n'
    'contact.ridging = false\n',
    'preset = "collision"\n[output]\npath = "out/c.h5"\ncheckpoint_interval = 10\n',
]
BASES = [config.dump(config.preset(name)) for name in config.PRESETS] + HAND_WRITTEN
KEYS = [row[0] for row in config.reference()]
SECTIONS = sorted({k.partition(".")[0] for k in KEYS if "." in k})
KEY_LINE = re.compile(r"^(\s*)([A-Za-z0-9_.\"'-]+)(\s*=\s*)(.*)$")
HEADER = re.compile(r"^\s*\[[^\]]*\]\s*$")

HUGE = ("1" + "0" * 400, "-" + "9" * 400, "9" * 5000, "[1" + "0" * 310 + ", 1]")
scalar_texts = st.one_of(
    st.integers().map(str),
    st.floats().map(repr),  # repr of inf/nan is TOML too
    st.sampled_from(range(len(HUGE))).map(HUGE.__getitem__),  # too big for a float, or int()
    st.sampled_from([
        "true", "false", "inf", "-inf", "nan", "+nan", "-0.0", "0", "1", "-1", "0.5", "1e400",
        "-1e400", "0x1F", "0o17", "0b101", "1_000", "1__0", "1e-400", "5e-324",
        '""', "''", '"uniform"', '"file"', '"shear"', '"left"', '"zero"', '"error"', '"auto"',
        '"EPSG:3413"', "1979-05-27T07:32:00Z", "1979-05-27T07:32:00-08:00", "1979-05-27",
        "07:32:00", '"2024-03-01T00:00:00"', '"2024-02-30T00:00:00"', '"not a date"',
        "[]", "{}", "[[]]", '"""multi\nline"""', "'''raw\\'''", "unset", "none"]),
    st.text(max_size=12).map(json.dumps),  # a basic string (or invalid: lone surrogates)
    st.text(max_size=8),  # anything, unquoted
)
value_texts = st.recursive(
    scalar_texts,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4).map(lambda xs: "[" + ", ".join(xs) + "]"),
        st.dictionaries(st.sampled_from(["kind", "speed", "x", "size", "path", "a.b"]), inner,
                        max_size=3).map(
            lambda d: "{" + ", ".join(f"{k} = {v}" for k, v in d.items()) + "}")),
    max_leaves=6)
junk = st.one_of(
    st.text(max_size=12),
    st.binary(min_size=1, max_size=12).map(lambda b: b.decode("latin-1")),
    st.sampled_from(["\x00", "\ufeff", "\r", "\n[", "]", "=", '"', "'", "#", "\\", "\u2028",
                     "[[wind]]", "[wind", "wind]", "[ice]\n[ice]", "\t", "é", "💥", "\x7f"]),
)


def event(what):
    """hypothesis.event, also callable from plain tests (where it does nothing)."""
    if currently_in_test_context():
        _event(what)


def _key_lines(lines):
    return [i for i, line in enumerate(lines) if KEY_LINE.match(line)]


@st.composite
def mutated_toml(draw):
    """A valid config text with one to four random mutations."""
    text = draw(st.sampled_from(BASES))
    for _ in range(draw(st.integers(1, 4))):
        lines = text.split("\n")
        how = draw(st.sampled_from(["delete", "duplicate", "value", "value", "key", "insert",
                                    "truncate", "headers"]))
        keyed = _key_lines(lines)
        if how == "delete":
            del lines[draw(st.integers(0, len(lines) - 1))]
        elif how == "duplicate":
            line = lines[draw(st.integers(0, len(lines) - 1))]
            lines.insert(draw(st.integers(0, len(lines))), line)
        elif how == "value" and keyed:
            i = draw(st.sampled_from(keyed))
            indent, key, eq, _ = KEY_LINE.match(lines[i]).groups()
            lines[i] = f"{indent}{key}{eq}{draw(value_texts)}"
        elif how == "key" and keyed:
            i = draw(st.sampled_from(keyed))
            indent, key, eq, rest = KEY_LINE.match(lines[i]).groups()
            k = draw(st.integers(0, len(key)))
            c = draw(st.one_of(st.characters(), st.sampled_from("._-x \"")))
            edit = draw(st.sampled_from(["replace", "insert", "delete"]))
            if edit == "insert":
                key = key[:k] + c + key[k:]
            elif edit == "replace":
                key = key[:k] + c + key[k + 1:]
            else:
                key = key[:k] + key[k + 1:]
            lines[i] = f"{indent}{key}{eq}{rest}"
        elif how == "insert":
            s = "\n".join(lines)
            k = draw(st.integers(0, len(s)))
            lines = (s[:k] + draw(junk) + s[k:]).split("\n")
        elif how == "truncate":
            s = "\n".join(lines)
            lines = s[:draw(st.integers(0, len(s)))].split("\n")
        elif how == "headers":
            heads = [i for i, line in enumerate(lines) if HEADER.match(line)]
            if len(heads) >= 2 and draw(st.booleans()):
                i, j = draw(st.permutations(heads))[:2]
                lines[i], lines[j] = lines[j], lines[i]
            elif heads:
                i = draw(st.sampled_from(heads))
                name = draw(st.one_of(st.sampled_from([*SECTIONS, "name", "preset", "Wind"]),
                                      st.text(min_size=1, max_size=6)))
                lines[i] = f"[{name}]"
        text = "\n".join(lines)
    return text


def _check_config_outcome(call, source):
    """call() gives a Config (that round-trips through dump) or a ConfigError naming
    `source`; any other exception propagates and fails the test."""
    try:
        cfg = call()
    except ConfigError as e:
        event("ConfigError")
        assert source in str(e), str(e)
        assert e.source == source, (e.source, str(e))
        return None
    event("valid Config")
    assert isinstance(cfg, config.Config)
    assert config.loads(config.dump(cfg), "dump") == cfg  # what loads accepts, dump keeps
    return cfg


def test_every_fuzz_base_text_is_a_valid_config():
    """The texts the fuzz mutates load (so the fuzz starts from valid configs)."""
    for text in BASES:
        assert isinstance(config.loads(text, SOURCE), config.Config)


@fuzz(1000)
@given(mutated_toml())
def test_fuzzed_toml_text_gives_a_config_or_a_config_error_naming_the_file(text):
    note(repr(text))
    _check_config_outcome(lambda: config.loads(text, SOURCE), SOURCE)


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory):
    """A directory for the files of many hypothesis examples (function-scoped fixtures
    are not reset between examples)."""
    return tmp_path_factory.mktemp("fuzz")


_counter = itertools.count()


@fuzz(60)
@given(text=mutated_toml(), raw=st.binary(max_size=8), at=st.floats(0.0, 1.0))
def test_fuzzed_toml_file_with_raw_bytes_gives_a_config_or_a_config_error(fuzz_dir, text,
                                                                          raw, at):
    """config.load of a file holding arbitrary bytes (bad UTF-8 included)."""
    data = text.encode("utf-8", "surrogatepass")
    k = int(at * len(data))
    path = fuzz_dir / f"c{next(_counter)}.toml"
    path.write_bytes(data[:k] + raw + data[k:])
    note(repr(path.read_bytes()))
    try:
        _check_config_outcome(lambda: config.load(path), str(path))
    finally:
        path.unlink()


DEFAULTS = {row[0]: row[1] for row in config.reference()}
override_keys = st.one_of(
    st.sampled_from(KEYS),
    st.sampled_from(KEYS).map(lambda k: k + "x"),
    st.sampled_from(KEYS).map(lambda k: k.partition(".")[0]),  # a whole section
    st.sampled_from(KEYS).map(lambda k: k + ".sub"),
    st.sampled_from(["", " ", ".", "preset", "name.x", "wind.", ".kind", "Wind.kind",
                     "wind..kind", "no_such.key"]),
    st.text(max_size=10),
)
override_values = st.one_of(
    value_texts,
    st.lists(st.sampled_from(["left", "right", "top", "bottom", "1", "x", "", "[", "2e3"]),
             max_size=4).map(",".join),
    st.sampled_from(["", " ", "unset", "None", "null", "file", "uniform", "left,right",
                     "[left, right]", "[1e4,", "1e4, 2e4", "=", "a=b", "1\n[ice]\nrho_i = 1",
                     "0.5", "2", "1e3", "true", "[1, 1]", "[0.5, 80]", "2024-03-01"]),
)


@st.composite
def override_items(draw):
    """One to four --set items: a real key with its default value, or random ones."""
    items = []
    for _ in range(draw(st.integers(1, 4))):
        pick = draw(st.integers(0, 9))
        if pick == 0:
            items.append(draw(st.text(max_size=12)))  # maybe no "=" at all
        elif pick <= 3:
            key = draw(st.sampled_from(KEYS))
            items.append(f"{key}={DEFAULTS[key]}")
        else:
            items.append(f"{draw(override_keys)}={draw(override_values)}")
    return items


@fuzz(600)
@given(base=st.sampled_from(config.PRESETS), items=override_items())
def test_fuzzed_overrides_give_a_config_or_a_config_error_naming_the_source(base, items):
    note(repr(items))
    cfg = config.preset(base)
    _check_config_outcome(lambda: config.apply_overrides(cfg, items, source="fuzz-set"),
                          "fuzz-set")


def test_overrides_that_set_a_section_then_a_key_of_it_are_a_config_error():
    """Found by the fuzz: a scalar for a section (or for name) followed by one of its keys."""
    for items in (["wind=3", "wind.kind=file"], ["name=x", "name.foo=1"],
                  ["ice.thickness=1" + "0" * 400], ["domain.size=[1" + "0" * 400 + ", 1]"]):
        with pytest.raises(ConfigError, match="fuzz-set"):
            config.apply_overrides(config.Config(), items, source="fuzz-set")


# ================================================================ 2. the forcing reader

START = "2000-01-01T00:00:00"
TIME_UNITS = "seconds since 2000-01-01 00:00:00"
ORIGIN = (0.0, 80.0)  # (lon, lat) of the basin's lower-left corner: inside the grid
LON = np.linspace(-1.0, 3.0, 9)  # 0.5 deg
LAT = np.linspace(79.5, 80.5, 6)  # 0.2 deg
TIMES = np.array([0.0, 3600.0, 7200.0])
DIMS = ("time", "latitude", "longitude")
_TO_3413 = Transformer.from_crs("EPSG:4326", "EPSG:3413", always_xy=True)
_X0, _Y0 = _TO_3413.transform(*ORIGIN)
# sample points: three places inside the basin, well inside the grid
_PX, _PY = _TO_3413.transform([0.5, 1.0, 2.0], [80.0, 80.1, 80.3])
PX, PY = np.asarray(_PX) - _X0, np.asarray(_PY) - _Y0


def east(lon, lat, t):
    return 5.0 + 2.0 * lon + 3.0 * (lat - 80.0) + t / 3600.0


def north(lon, lat, t):
    return -1.0 + 0.5 * lon - 2.0 * (lat - 80.0) - 0.5 * t / 3600.0


def wind_dataset():
    """A valid wind file's Dataset on a small latitude/longitude grid around the basin."""
    t, b, a = np.meshgrid(TIMES, LAT, LON, indexing="ij")
    return xr.Dataset(
        {"u10": (DIMS, east(a, b, t), {"units": "m s-1"}),
         "v10": (DIMS, north(a, b, t), {"units": "m s-1"})},
        coords={"time": ("time", TIMES.copy(), {"units": TIME_UNITS, "calendar": "standard"}),
                "latitude": ("latitude", LAT.copy(), {"units": "degrees_north"}),
                "longitude": ("longitude", LON.copy(), {"units": "degrees_east"})})


def sample_file(path, missing="error"):
    """(u, v) at the sample points at t = 0 through the public reader path."""
    field = open_field(path, "wind", start_date=START)
    try:
        grid = Grid.from_field(field, crs="auto", origin_lonlat=ORIGIN)
        return GriddedFlow(field, grid, missing=missing).evaluate(PX, PY, 0.0)
    finally:
        field.close()


def test_the_fuzz_base_file_gives_the_wind_it_holds(fuzz_dir):
    """The unspoiled file samples to the right speeds (so the fuzz's values can be right)."""
    path = fuzz_dir / "base.nc"
    wind_dataset().to_netcdf(path)
    u, v = sample_file(path)
    lon, lat = np.array([0.5, 1.0, 2.0]), np.array([80.0, 80.1, 80.3])
    np.testing.assert_allclose(np.hypot(u, v), np.hypot(east(lon, lat, 0), north(lon, lat, 0)),
                               rtol=1e-4)


VARS = ("u10", "v10", "time", "latitude", "longitude")
NAMES = ["u", "v", "uas", "vas", "x", "y", "lat", "lon", "t", "valid_time", "depth", "level",
         "member", "X", "nav_lat", "foo"]
attr_values = st.one_of(
    st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"),
            max_size=24),
    st.sampled_from(["m s-1", "m/s", "knots", "cm/s", "K", "", " m s-1 ", "seconds since",
                     "hours since 1999-12-31 23:00", "days since 2000-01-01", "since",
                     "days since 9999-12-31", "seconds since 0000-01-01", "years since 2000-01",
                     "seconds since 2000-01-01T00:00:00+05:00", "noleap", "360_day", "julian",
                     "all_leap", "none", "proleptic_gregorian", "eastward_wind",
                     "northward_wind", "x_wind", "y_wind", "latitude", "longitude", "time",
                     "T", "X", "Y", "Z", "degrees_east", "u10", "time"]),
    st.integers(-2**31, 2**31 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(1, 4).map(lambda k: np.arange(k, dtype=np.int32)),
)
bad_numbers = st.sampled_from([np.nan, np.inf, -np.inf, 1e30, -1e30, 0.0, 1e15])


def _assign(ds, name, values):
    """ds with the values of variable or coordinate `name` replaced."""
    var = ds.variables[name]
    if name in ds.dims:
        return ds.assign_coords({name: (var.dims, values, dict(var.attrs))})
    out = ds.copy()
    out[name] = (var.dims, values, dict(var.attrs))
    return out


@st.composite
def spoil(draw, ds):
    """ds with one random spoiling (or unchanged when it does not apply)."""
    how = draw(st.sampled_from(["drop", "rename", "attr", "attr", "time_order", "bad_number",
                                "permute", "extra_dim", "int16", "one_point", "attr_del",
                                "text_values"]))
    note(how)
    present = [n for n in VARS if n in ds.variables]
    if not present:
        return ds
    name = draw(st.sampled_from(present))
    if how == "drop":
        return ds.drop_vars(name)
    if how == "rename":
        new = draw(st.one_of(st.sampled_from(NAMES), st.text("abcxyz_019", min_size=1,
                                                                 max_size=6)))
        if new in ds.variables or new in ds.dims:
            return ds
        return ds.rename({name: new})
    if how in ("attr", "attr_del"):
        key = draw(st.sampled_from(["units", "units", "standard_name", "calendar", "axis",
                                    "grid_mapping", "long_name"]))
        if how == "attr_del":
            ds.variables[name].attrs.pop(key, None)
        else:
            ds.variables[name].attrs[key] = draw(attr_values)
        return ds
    dims = [d for d in ds.variables[name].dims if ds.sizes[d] >= 1]
    numeric = ds.variables[name].dtype.kind in "iuf"
    if (how == "time_order" and "time" in ds.variables and ds.sizes.get("time", 0) >= 2
            and ds.variables["time"].dtype.kind in "iuf"):
        t = np.array(ds.variables["time"].values, dtype=np.float64)
        order = draw(st.sampled_from(["reverse", "duplicate", "swap", "constant"]))
        if order == "reverse":
            t = t[::-1].copy()
        elif order == "duplicate":
            t[1] = t[0]
        elif order == "swap":
            t[[0, 1]] = t[[1, 0]]
        else:
            t[:] = 0.0
        return _assign(ds, "time", t)
    if how == "bad_number" and numeric:
        a = np.array(ds.variables[name].values, dtype=np.float64)
        if a.size == 0:
            return ds
        flat = a.reshape(-1)
        for _ in range(draw(st.integers(1, 3))):
            k, x = draw(st.integers(0, flat.size - 1)), draw(bad_numbers)
            note(f"{name}.flat[{k}] = {x}")
            flat[k] = x
        return _assign(ds, name, a)
    if how == "permute" and dims:
        d = draw(st.sampled_from(dims))
        n = ds.sizes[d]
        perm = list(range(n))[::-1] if draw(st.booleans()) else draw(st.permutations(range(n)))
        return ds.isel({d: list(perm)})
    if how == "extra_dim":
        new = draw(st.sampled_from(["member", "depth", "level", "height", "number"]))
        size = draw(st.integers(1, 2))
        targets = draw(st.sampled_from([("u10", "v10"), ("u10",), ("v10",)]))
        out = ds.copy()
        for v in targets:
            if v in out.data_vars and new not in out[v].dims and new not in out.dims:
                out[v] = out[v].expand_dims({new: size}, axis=draw(st.integers(0, 1)))
        if new in out.dims and new not in out.coords and draw(st.booleans()):
            out = out.assign_coords({new: (new, np.arange(out.sizes[new]) * 10.0)})
        return out
    if how == "int16":
        for v in ("u10", "v10"):
            if v in ds.data_vars and draw(st.booleans()):
                enc = {"dtype": "int16",
                       "scale_factor": draw(st.one_of(st.floats(1e-4, 1e2),
                                                      st.sampled_from([1e-3, 1.0, 0.01]))),
                       "add_offset": draw(st.one_of(st.floats(-100.0, 100.0),
                                                    st.just(0.0)))}
                if draw(st.booleans()):
                    enc["_FillValue"] = np.int16(draw(st.integers(-32768, 32767)))
                ds[v].encoding.update(enc)
        return ds
    if how == "text_values":  # a coordinate (or component) of strings instead of numbers
        var = ds.variables[name]
        text = np.array([f"v{k}" for k in range(var.size)]).reshape(var.shape)
        return _assign(ds, name, text)
    if how == "one_point" and dims:
        d = draw(st.sampled_from(dims))
        return ds.isel({d: [draw(st.integers(0, ds.sizes[d] - 1))]})
    return ds


@pytest.mark.parametrize("var, key, value", [
    ("time", "calendar", 3), ("time", "calendar", ""), ("time", "units", np.arange(2)),
    ("u10", "standard_name", np.arange(2)), ("latitude", "standard_name", np.arange(2)),
    ("latitude", "axis", np.arange(3)), ("u10", "grid_mapping", np.arange(2))])
def test_odd_attribute_values_are_handled(fuzz_dir, var, key, value):
    """Found by the fuzz: numbers or arrays where pdem expects text attributes."""
    ds = wind_dataset()
    ds.variables[var].attrs[key] = value
    path = fuzz_dir / f"attr_{var}_{key}_{next(_counter)}.nc"
    ds.to_netcdf(path)
    _check_forcing_outcome(path, "error")


@pytest.mark.parametrize("name, values", [
    ("time", np.array([0.0, 3600.0, 1e300])), ("latitude", np.array(list("abcdef"))),
    ("u10", np.full((3, 6, 9), "x"))])
def test_odd_coordinate_values_give_a_forcing_error(fuzz_dir, name, values):
    """Found by the fuzz: times beyond any date, text axes and text components."""
    path = fuzz_dir / f"values_{name}_{next(_counter)}.nc"
    _assign(wind_dataset(), name, values).to_netcdf(path)
    with pytest.raises(ForcingError, match=re.escape(str(path))):
        sample_file(path)


@pytest.mark.parametrize("missing", ["error", "zero"])
@pytest.mark.parametrize("bad", [np.inf, -np.inf, np.nan])
def test_a_non_finite_node_is_missing_not_an_infinite_wind(fuzz_dir, missing, bad):
    """Found by the fuzz: +-inf at the upper-right node of a point's cell came out of the
    bilinear interpolation as an infinite wind, silently (NaN was caught)."""
    ds = wind_dataset()
    u = ds["u10"].values.copy()
    u[:, 3, 5] = bad  # (lat 80.1, lon 1.5): the upper-right node of the cell of (1.25, 80.0)
    ds["u10"] = (DIMS, u, ds["u10"].attrs)
    path = fuzz_dir / f"nonfinite_{next(_counter)}.nc"
    ds.to_netcdf(path)
    x, y = _TO_3413.transform(1.25, 80.0)
    field = open_field(path, "wind", start_date=START)
    flow = GriddedFlow(field, Grid.from_field(field, crs="auto", origin_lonlat=ORIGIN),
                       missing=missing)
    if missing == "error":  # named as what it is: NaN is missing, inf is not a velocity
        what = "missing value" if np.isnan(bad) else re.escape(f"non-finite value {bad:+}")
        with pytest.raises(ForcingError, match=what):
            flow.evaluate([x - _X0], [y - _Y0], 0.0)
    else:
        with pytest.warns(UserWarning, match="taken as 0 m/s"):
            got = flow.evaluate([x - _X0], [y - _Y0], 0.0)
        assert np.all(np.isfinite(got)), got
    field.close()


def test_a_damaged_compressed_chunk_gives_a_forcing_error_when_read(fuzz_dir):
    """Found by the fuzz: the file opens (its header is intact), and reading the damaged
    data raised netCDF4's RuntimeError 'NetCDF: HDF error' from evaluate."""
    path = fuzz_dir / f"damaged_{next(_counter)}.nc"
    wind_dataset().to_netcdf(path, encoding={v: {"zlib": True} for v in ("u10", "v10")})
    import h5py

    with h5py.File(path, "r") as f:  # where v10's (only) compressed chunk lies
        assert f["v10"].compression == "gzip"
        offset = f["v10"].id.get_chunk_info(0).byte_offset
    raw = bytearray(path.read_bytes())
    raw[offset + 20:offset + 28] = b"\xff" * 8
    path.write_bytes(bytes(raw))
    with pytest.raises(ForcingError, match="cannot read v10") as e:
        sample_file(path)
    assert str(path) in str(e.value)


@st.composite
def byte_damage(draw, size):
    """(offset, new bytes) pairs that overwrite parts of a file of `size` bytes."""
    return draw(st.lists(st.tuples(st.integers(0, size - 1), st.binary(min_size=1, max_size=8)),
                         min_size=1, max_size=6))


def _check_forcing_outcome(path, missing):
    try:
        u, v = sample_file(path, missing)
    except ForcingError as e:
        event(f"ForcingError: {str(e).partition(': ')[2][:40]}")
        assert str(path) in str(e), str(e)
        return None
    event("values")
    assert u.shape == v.shape == PX.shape
    assert np.all(np.isfinite(u)) and np.all(np.isfinite(v)), (u, v)
    return u, v


def _write(ds, path):
    """Write ds; False when xarray itself refuses the spoiled Dataset (not pdem's case)."""
    try:
        ds.to_netcdf(path)
    except Exception as e:  # xarray/netCDF4 validate on write in many ways
        note(f"not written: {type(e).__name__}: {e}")
        event("xarray refused to write")
        return False
    return True


@fuzz(250)
@given(data=st.data(), missing=st.sampled_from(["error", "zero"]))
def test_fuzzed_wind_dataset_gives_values_or_a_forcing_error(fuzz_dir, data, missing):
    ds = wind_dataset()
    for _ in range(data.draw(st.integers(1, 3), label="mutations")):
        ds = data.draw(spoil(ds))
    path = fuzz_dir / f"w{next(_counter)}.nc"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # casts of NaN into int16 and such, on write
        if not _write(ds, path):
            return
        try:
            _check_forcing_outcome(path, missing)
        finally:
            path.unlink()


@fuzz(150)
@given(data=st.data(), missing=st.sampled_from(["error", "zero"]))
def test_corrupted_or_truncated_wind_file_gives_values_or_a_forcing_error(fuzz_dir, data,
                                                                          missing):
    path = fuzz_dir / f"b{next(_counter)}.nc"
    zlib = data.draw(st.booleans(), label="compressed")  # damage then shows when read
    wind_dataset().to_netcdf(path, encoding={v: {"zlib": zlib} for v in ("u10", "v10")})
    raw = bytearray(path.read_bytes())
    if data.draw(st.booleans(), label="truncate"):
        raw = raw[:data.draw(st.integers(0, len(raw) - 1), label="keep")]
    else:
        for at, new in data.draw(byte_damage(len(raw)), label="damage"):
            raw[at:at + len(new)] = new[:len(raw) - at]
    path.write_bytes(bytes(raw))
    try:
        _check_forcing_outcome(path, missing)
    finally:
        path.unlink()


# ========================================================================== 3. MPI

MPIRUN = shutil.which("mpirun")
needs_mpirun = pytest.mark.skipif(MPIRUN is None, reason="needs mpirun")


def _child_env():
    """This environment without an MPI job of its own (pytest may run under mpirun)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("OMPI_", "PMIX_", "PMI_"))}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _command(args, mpi4py=True):
    return [MPIRUN, "--allow-run-as-root", "--oversubscribe", "-n", "2", sys.executable,
            *(["-m", "mpi4py"] if mpi4py else []), *map(str, args)]


def _mpirun(args, timeout=60):
    """(exit status, combined output, seconds) of `mpirun -n 2 python -m mpi4py args`."""
    cmd = _command(args)
    t0 = time.perf_counter()
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT,
                           env=_child_env(), start_new_session=True)
    except subprocess.TimeoutExpired as e:
        out = (e.stdout or b"").decode() if isinstance(e.stdout, bytes) else (e.stdout or "")
        pytest.fail(f"mpirun still running after {timeout} s (a rank hangs):\n{out}")
    return r.returncode, r.stdout + r.stderr, time.perf_counter() - t0


ONE_RANK_FAILS = textwrap.dedent("""
    import os
    import sys
    import time

    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    rank = comm.Get_rank()
    error, rank0, tmp = sys.argv[1:4]
    if rank == 1:
        for _ in range(600):  # let rank 0 get to its collective first (it leaves a flag)
            if os.path.exists(f"{tmp}/rank0_waiting"):
                break
            time.sleep(0.05)
        time.sleep(0.2)
        open(f"{tmp}/rank1_raising", "w").close()
        if error == "python":
            raise RuntimeError("boom on rank 1 only")
        from pdem import config
        from pdem.forcing import flow_from_config

        cfg = config.apply_overrides(config.Config(), [
            'wind.kind="file"', f'wind.path="{tmp}/no_such_wind.nc"'])
        flow_from_config(cfg.wind, cfg.domain.size, cfg.geo, "wind")  # raises ForcingError
        print("rank 1: unreachable", flush=True)
    elif rank0 == "run":
        from pdem import config
        from pdem.experiments import run

        cfg = config.apply_overrides(config.preset("collision"), ["time.t_end=50"])
        print("rank 0: waiting in run", flush=True)
        open(f"{tmp}/rank0_waiting", "w").close()
        run(cfg, output=f"{tmp}/rank0.h5", comm=comm)  # collectives inside; rank 1 never comes
    else:
        print("rank 0: waiting in a barrier", flush=True)
        open(f"{tmp}/rank0_waiting", "w").close()
        comm.Barrier()  # rank 1 never comes
    print(f"rank {rank}: finished", flush=True)
""")


@pytest.mark.timed
@needs_mpirun
@pytest.mark.parametrize("rank0", ["barrier", "run"])
@pytest.mark.parametrize("error", ["python", "forcing"])
def test_an_error_on_one_rank_ends_both_ranks_within_seconds(tmp_path, error, rank0):
    """Rank 1 raises (a RuntimeError, or pdem's ForcingError for a missing file) while
    rank 0 waits in a collective (a barrier, or inside pdem.experiments.run): python -m
    mpi4py turns the uncaught exception into MPI_Abort, which ends both ranks."""
    script = tmp_path / "one_rank_fails.py"
    script.write_text(ONE_RANK_FAILS)
    rc, out, wall = _mpirun([script, error, rank0, tmp_path])
    assert rc != 0, out
    assert wall < 30.0, f"took {wall:.1f} s:\n{out}"
    assert "finished" not in out and "unreachable" not in out, out
    expect = "boom on rank 1 only" if error == "python" else "no such forcing file"
    assert expect in out, out
    assert "rank 0: waiting in" in out, out  # rank 0 was blocked, and was ended all the same


@pytest.mark.timed
@needs_mpirun
def test_without_m_mpi4py_the_same_error_leaves_the_job_hanging(tmp_path):
    """The control: run as a plain script, rank 1's exception ends rank 1 only (in
    MPI_Finalize at exit) and rank 0 waits in its barrier for ever; so every MPI job
    of pdem must be started with python -m mpi4py (as the drivers' docs say)."""
    import signal

    script = tmp_path / "one_rank_fails.py"
    script.write_text(ONE_RANK_FAILS)
    p = subprocess.Popen(_command([script, "python", "barrier", tmp_path], mpi4py=False),
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT,
                         env=_child_env(), start_new_session=True)
    try:
        t0 = time.perf_counter()
        while not (tmp_path / "rank1_raising").exists() and time.perf_counter() - t0 < 60:
            time.sleep(0.05)
        assert (tmp_path / "rank1_raising").exists(), "rank 1 never got to its error"
        time.sleep(4.0)  # -m mpi4py ends the job within ~1 s of the error
        assert p.poll() is None, f"the job ended (status {p.returncode}) without -m mpi4py"
    finally:
        if p.poll() is None:
            p.terminate()  # mpirun ends its ranks on SIGTERM
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=20)


@pytest.mark.timed
@needs_mpirun
def test_driver_with_a_missing_forcing_file_exits_non_zero_and_says_so_once(tmp_path):
    missing = "/nonexistent_pdem_wind.nc"
    assert not Path(missing).exists()
    rc, out, wall = _mpirun([ROOT / "drivers" / "shear.py", "--set", "wind.kind=file",
                             "--set", f"wind.path={missing}", "--t-end", "10",
                             "--output", tmp_path / "x.h5"])
    assert rc != 0, out
    assert wall < 30.0, f"took {wall:.1f} s:\n{out}"
    assert "Traceback" not in out, out
    assert out.count(missing) == 1, out
    assert f"shear: error: {missing}: no such forcing file" in out, out
    assert not (tmp_path / "x.h5").exists()


@pytest.mark.timed
@needs_mpirun
def test_driver_with_a_bad_config_value_exits_non_zero_and_says_so_once(tmp_path):
    """A ConfigError is gathered collectively by pdem.cli.parse: rank 0 prints it once and
    every rank exits with status 2."""
    rc, out, wall = _mpirun([ROOT / "drivers" / "shear.py", "--set", "domain.n_floes=-5",
                             "--t-end", "10", "--output", tmp_path / "x.h5"])
    assert rc != 0, out
    assert wall < 30.0, f"took {wall:.1f} s:\n{out}"
    assert "Traceback" not in out, out
    assert out.count("domain.n_floes = -5") == 1, out
