"""Tests of pdem.config: presets, TOML round trip, overrides, validation, docs."""

import dataclasses
import re
from pathlib import Path

import pytest

from pdem import config as C
from pdem.config import Config, ConfigError

DOCS = Path(__file__).resolve().parents[1] / "docs" / "config.md"


def leaf_fields():
    """(dotted key, field) for every leaf of the tree."""
    out = [("name", next(f for f in dataclasses.fields(Config) if f.name == "name"))]
    for sec in dataclasses.fields(Config):
        if dataclasses.is_dataclass(sec.type):
            out += [(f"{sec.name}.{f.name}", f) for f in dataclasses.fields(sec.type)]
    return out


# ------------------------------------------------------------------------- presets


def test_collision_preset_is_table_1():
    c = C.preset("collision")
    assert c.name == "collision"
    assert c.ice.youngs_modulus == 1.0e9 and c.ice.poisson_ratio == 0.3
    assert c.ice.rho_i == 920.0 and c.ice.thickness == 1.0
    assert c.contact.mu == 0.1
    assert c.contact.k_ne == 1.0e7 and c.contact.k_np == 5.0e5
    assert c.contact.k_r == 2.0e6 and c.contact.eta == 5.0e6
    assert c.contact.m == 3.0 and c.contact.ridging
    assert c.domain.layout == "two_squares" and c.domain.n_floes == 2
    assert c.domain.floe_size == 20e3 and c.domain.initial_speed == 1.0
    assert not c.drag.enabled and c.wind.speed == 0.0 and c.current.speed == 0.0
    assert c.domain.walls == () and not c.bond.enabled
    # the paper's second case, k_np = 10 N/m^3, is one override away
    assert C.apply_overrides(c, ["contact.k_np=10"]).contact.k_np == 10.0


def test_ridging_preset_is_table_2():
    r = C.preset("ridging")
    assert r.domain.n_floes == 1000 and r.domain.mean_floe_area == 10e6
    assert r.domain.size == (100e3, 100e3) and r.domain.layout == "voronoi"
    assert r.wind.kind == "uniform" and r.wind.speed == 5.0 and r.wind.direction_deg == 270.0
    assert r.current.speed == 0.0
    # Table 2, except the documented floe-scale calibration (docs/model.md §7): the
    # ridging pressure k_r h below the wind's load over the basin, k_np/k_r as in Table 2
    assert (r.contact.k_ne, r.contact.eta) == (1e7, 5e6)
    assert (r.contact.k_r, r.contact.k_np, r.contact.energy_length) == (1e3, 62.5, 30.0)
    assert r.contact.k_np / r.contact.k_r == C.Contact().k_np / C.Contact().k_r
    tau_a = r.drag.rho_a * r.drag.c_a * r.wind.speed ** 2  # Pa
    assert r.contact.k_r * r.ice.thickness < tau_a * r.domain.size[1] / r.ice.thickness
    assert C.Contact().k_r == 8e6 and C.Contact().energy_length is None  # Table 2 literally
    assert r.domain.shrink == 0.0  # the Voronoi cut of the square: 1000 x 10 km^2 fill it
    assert (r.drag.c_a, r.drag.c_w, r.drag.rho_a, r.drag.rho_w) == (0.001, 0.005, 1.293, 1000.0)
    assert r.drag.enabled and r.ice.thickness == 1.0
    assert r.time.t_end == 14000.0
    assert set(r.domain.walls) == {"left", "right", "bottom", "top"}
    assert not r.bond.enabled


def test_shear_preset_is_section_3_3():
    s, r = C.preset("shear"), C.preset("ridging")
    assert (s.drag, s.ice) == (r.drag, r.ice)  # "as in Table 2"
    # the contact law as §3.2's but for the ridging strength, which §3.3's statements
    # bound from above (docs/model.md §7); Hibler's P* for 1 m ice
    assert (s.contact.k_ne, s.contact.eta, s.contact.energy_length) == (
        r.contact.k_ne, r.contact.eta, r.contact.energy_length)
    assert (s.contact.k_r, s.contact.k_np) == (2.75e4, 5e5)
    assert s.domain.n_floes == 1000 and s.domain.size == (100e3, 100e3)
    assert s.bond.enabled and s.bond.sigma_n == 50e3 and 30e3 <= s.bond.sigma_n <= 110e3
    assert s.bond.cohesion_ratio == 2.0 and s.bond.tan_theta == 0.3
    assert s.bond.stress_scale == 40.0 and C.Bond().stress_scale == 1.0  # docs/model.md §8
    assert s.wind.kind == "shear" and s.wind.speed == 10.0
    assert s.current.speed == 0.0
    assert s.domain.walls == ("left", "right")
    assert s.time.t_end == 10000.0
    assert s.time.dt_safety == 0.5 and r.time.dt_safety == C.Time().dt_safety == 0.2


def test_presets_are_valid_and_fresh():
    for name in C.PRESETS:
        cfg = C.preset(name)
        assert C.validate(cfg) is cfg
        assert cfg.name == name
    assert C.preset("shear") == C.preset("shear")


def test_unknown_preset_lists_known():
    with pytest.raises(ConfigError) as e:
        C.preset("sheer")
    msg = str(e.value)
    assert "'sheer'" in msg and "did you mean 'shear'" in msg
    assert all(p in msg for p in C.PRESETS)


# ---------------------------------------------------------------------- round trip


def awkward():
    base = C.preset("shear")
    return dataclasses.replace(
        base,
        name='odd "name"\twith\\ escapes é',
        contact=dataclasses.replace(base.contact, mu=0.1, k_s=1e-300, eta=1 / 3),
        drag=dataclasses.replace(base.drag, latitude_deg=-0.0, omega_earth=5e-324),
        domain=dataclasses.replace(base.domain, size=(1 / 3, 2.0**60), walls=("top",), seed=7),
        time=dataclasses.replace(base.time, dt=None, t_end=1e300),
        output=dataclasses.replace(base.output, checkpoint_interval=None),
    )


@pytest.mark.parametrize("make", [*(lambda n=n: C.preset(n) for n in C.PRESETS), Config, awkward])
def test_round_trip_exact(tmp_path, make):
    cfg = C.validate(make())
    text = C.dump(cfg)
    back = C.load(C.save(cfg, tmp_path / "c.toml"))
    assert back == cfg
    assert C.dump(back) == text
    for k, _f in leaf_fields():  # same types, same bits
        a, b = get(cfg, k), get(back, k)
        assert type(a) is type(b), k
        if isinstance(a, float):
            assert a.hex() == b.hex(), k
    assert C.from_dict(C.to_dict(cfg)) == cfg


def test_round_trip_of_set_optional_fields(tmp_path):
    cfg = C.apply_overrides(Config(), ["time.dt=0.1", "output.checkpoint_interval=3600"])
    assert cfg.time.dt == 0.1 and cfg.output.checkpoint_interval == 3600.0
    back = C.load(C.save(cfg, tmp_path / "c.toml"))
    assert back == cfg and back.output.checkpoint_interval == 3600.0
    unset = C.apply_overrides(cfg, ["time.dt=none", "output.checkpoint_interval=unset"])
    assert unset.time.dt is None and unset.output.checkpoint_interval is None
    assert C.apply_overrides(cfg, ["time.dt=0"]).time.dt is None  # 0 means adaptive
    assert C.load(C.save(unset, tmp_path / "d.toml")).time.dt is None


def test_dump_normalises_ints_in_float_fields():
    cfg = dataclasses.replace(Config(), ice=C.Ice(thickness=2))
    assert "thickness = 2.0" in C.dump(cfg)


def get(cfg, key):
    obj = cfg
    for part in key.split("."):
        obj = getattr(obj, part)
    return obj


# ------------------------------------------------------------------------ loading


def test_load_file_with_preset_base(tmp_path):
    p = tmp_path / "run.toml"
    p.write_text('preset = "shear"\nname = "weak"\n[bond]\nsigma_n = 30e3\n'
                 '[domain]\nsize = [50e3, 50000]\n')
    cfg = C.load(p)
    assert cfg.name == "weak" and cfg.bond.sigma_n == 30e3 and cfg.bond.enabled
    assert cfg.domain.size == (50e3, 50e3) and isinstance(cfg.domain.size, tuple)
    assert cfg.wind == C.preset("shear").wind
    assert C.load(p, preset="shear") == cfg
    with pytest.raises(ConfigError, match="conflicts"):
        C.load(p, preset="ridging")


def test_load_preset_argument_and_defaults(tmp_path):
    p = tmp_path / "x.toml"
    p.write_text("[contact]\nk_np = 10\n")
    cfg = C.load(p, preset="collision")
    assert cfg.contact.k_np == 10.0 and isinstance(cfg.contact.k_np, float)
    assert cfg.domain.layout == "two_squares"
    assert C.load(p).domain.layout == "voronoi"  # no preset: the defaults


def test_load_bad_toml_and_missing_file(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text("[contact\nk_np = 1\n")
    with pytest.raises(ConfigError, match=r"broken\.toml: not valid TOML"):
        C.load(p)
    with pytest.raises(ConfigError, match=r"nothere\.toml"):
        C.load(tmp_path / "nothere.toml")


def test_load_unknown_preset_in_file(tmp_path):
    p = tmp_path / "p.toml"
    p.write_text('preset = "ridge"\n')
    with pytest.raises(ConfigError, match=r"p.toml: unknown preset 'ridge'.*'ridging'"):
        C.load(p)


# ---------------------------------------------------------------------- overrides


def test_override_float_from_int():
    cfg = C.apply_overrides(C.preset("collision"), ["contact.k_np=10"])
    assert cfg.contact.k_np == 10.0 and type(cfg.contact.k_np) is float


def test_override_strings_bare_and_quoted():
    cfg = C.apply_overrides(Config(), ["wind.kind=shear", 'current.kind="shear"', "name=my run"])
    assert cfg.wind.kind == "shear" and cfg.current.kind == "shear" and cfg.name == "my run"


def test_override_arrays():
    cfg = C.apply_overrides(Config(), ['domain.walls=["left", "right"]', "parallel.dims=[2, 3]",
                                       "domain.size=[5e4, 6e4]"])
    assert cfg.domain.walls == ("left", "right")
    assert cfg.parallel.dims == (2, 3) and cfg.domain.size == (5e4, 6e4)
    cfg = C.apply_overrides(Config(), ["domain.walls=[bottom,top]", "drag.coriolis=true"])
    assert cfg.domain.walls == ("bottom", "top") and cfg.drag.coriolis is True
    assert C.apply_overrides(Config(), ["domain.walls=[]"]).domain.walls == ()
    assert C.apply_overrides(Config(), ["domain.walls=left"]).domain.walls == ("left",)


def test_overrides_apply_together_before_validation():
    cfg = C.apply_overrides(Config(), ["domain.layout=two_squares", "domain.n_floes=2"])
    assert cfg.domain.layout == "two_squares"


def test_override_unknown_key_suggests():
    with pytest.raises(ConfigError) as e:
        C.apply_overrides(Config(), ["contact.k_nq=10"])
    assert "--set: unknown key contact.k_nq" in str(e.value)
    assert "did you mean contact.k_np" in str(e.value)
    assert e.value.key == "contact.k_nq" and e.value.source == "--set"


def test_override_key_in_wrong_section_suggests_right_one():
    with pytest.raises(ConfigError, match=r"did you mean drag\.rho_a"):
        C.apply_overrides(Config(), ["contact.rho_a=1"])
    with pytest.raises(ConfigError, match=r"did you mean contact\.k_np"):
        C.apply_overrides(Config(), ["k_np=1"])


def test_override_malformed():
    with pytest.raises(ConfigError, match=r"section\.key=value"):
        C.apply_overrides(Config(), ["contact.k_np"])


def test_override_type_and_range_errors():
    with pytest.raises(ConfigError, match=r"--set: contact\.k_np = \"abc\" has the wrong type"):
        C.apply_overrides(Config(), ["contact.k_np=abc"])
    with pytest.raises(ConfigError, match=r"contact\.k_np = -5\.0 is out of range: must be >= 0"):
        C.apply_overrides(Config(), ["contact.k_np=-5"])


# --------------------------------------------------------------------- validation


def write(tmp_path, text, name="shear.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_unknown_section(tmp_path):
    p = write(tmp_path, "[contacts]\nk_np = 1.0\n")
    with pytest.raises(ConfigError) as e:
        C.load(p)
    msg = str(e.value)
    assert msg.startswith(str(p)) and "contacts" in msg and "did you mean [contact]" in msg
    assert e.value.source == str(p) and e.value.key == "contacts"


def test_unknown_key_with_suggestion(tmp_path):
    p = write(tmp_path, "[ice]\nthicknes = 2.0\n")
    with pytest.raises(ConfigError) as e:
        C.load(p)
    msg = str(e.value)
    assert "shear.toml" in msg and "ice.thicknes" in msg and "did you mean ice.thickness" in msg


def test_section_must_be_table(tmp_path):
    with pytest.raises(ConfigError, match="must be a table"):
        C.load(write(tmp_path, "contact = 3\n"))


@pytest.mark.parametrize(
    ("toml", "key", "expected"),
    [
        ('[contact]\nk_np = "5e5"\n', "contact.k_np", "float"),
        ("[contact]\nk_np = true\n", "contact.k_np", "float"),  # bool is not a number
        ("[domain]\nn_floes = 10.5\n", "domain.n_floes", "integer"),
        ("[domain]\nn_floes = false\n", "domain.n_floes", "integer"),
        ("[contact]\nridging = 1\n", "contact.ridging", "boolean"),
        ("[wind]\nkind = 3\n", "wind.kind", "string"),
        ("[domain]\nsize = [1.0, 2.0, 3.0]\n", "domain.size", "array of 2 floats"),
        ('[domain]\nsize = [1.0, "x"]\n', "domain.size", "array of 2 floats"),
        ('[domain]\nwalls = "left"\n', "domain.walls", "array of strings"),
        ('[time]\ndt = "auto"\n', "time.dt", "float or unset"),
        ("name = 5\n", "name", "string"),
    ],
)
def test_wrong_type(tmp_path, toml, key, expected):
    p = write(tmp_path, toml)
    with pytest.raises(ConfigError) as e:
        C.load(p)
    msg = str(e.value)
    assert str(p) in msg and f"{key} = " in msg and "wrong type" in msg
    assert f"expected {expected}," in msg
    assert e.value.key == key and e.value.source == str(p)


def test_integral_float_accepted_for_int(tmp_path):
    cfg = C.load(write(tmp_path, "[domain]\nn_floes = 500.0\n"))
    assert cfg.domain.n_floes == 500 and type(cfg.domain.n_floes) is int


BAD = [
    ("ice.thickness", "0.0", "> 0"),
    ("ice.thickness", "-1.0", "> 0"),
    ("ice.rho_i", "0.0", "> 0"),
    ("ice.youngs_modulus", "-1000000000.0", "> 0"),
    ("ice.poisson_ratio", "0.5", "in (-1, 0.5)"),
    ("ice.poisson_ratio", "-1.0", "in (-1, 0.5)"),
    ("contact.mu", "-0.1", ">= 0"),
    ("contact.m", "0.5", ">= 1"),
    ("contact.eta", "-1.0", ">= 0"),
    ("contact.k_ne", "0.0", "> 0"),
    ("contact.k_np", "-5.0", ">= 0"),
    ("contact.k_r", "-1.0", ">= 0"),
    ("contact.k_s", "-1.0", ">= 0"),
    ("contact.mindlin_kappa", "0.9", ">= 1"),
    ("drag.c_a", "-0.001", ">= 0"),
    ("drag.c_w", "-0.005", ">= 0"),
    ("drag.rho_a", "0.0", "> 0"),
    ("drag.rho_w", "-1000.0", "> 0"),
    ("drag.latitude_deg", "90.5", "in [-90, 90]"),
    ("drag.latitude_deg", "-91.0", "in [-90, 90]"),
    ("time.dt_safety", "0.0", "in (0, 1]"),
    ("time.dt_safety", "1.5", "in (0, 1]"),
    ("time.t_end", "0.0", "> 0"),
    ("time.dt", "-0.1", "> 0, or unset"),
    ("domain.n_floes", "0", ">= 1"),
    ("domain.size", "[0.0, 100000.0]", "each > 0"),
    ("domain.size", "[100000.0, -1.0]", "each > 0"),
    ("domain.shrink", "-1.0", "in [0, 1)"),
    ("domain.shrink", "1.0", "in [0, 1)"),
    ("domain.seed", "-1", ">= 0"),
    ("domain.walls", '["left", "north"]', 'each one of "left", "right", "bottom", "top"'),
    ("domain.walls", '["left", "left"]', 'each one of "left", "right", "bottom", "top", no rep'),
    ("wind.kind", '"vortex"', 'one of "uniform", "shear"'),
    ("current.kind", '"tidal"', 'one of "uniform", "shear"'),
    ("wind.speed", "-5.0", ">= 0"),
    ("wind.direction_deg", "inf", "finite"),
    ("contact.k_np", "nan", "finite"),
    ("domain.size", "[-inf, 1.0]", "finite"),
    ("bond.sigma_n", "0.0", "> 0"),
    ("bond.cohesion_ratio", "-2.0", ">= 0"),
    ("bond.tan_theta", "-0.3", ">= 0"),
    ("bond.stress_scale", "0.0", "> 0"),
    ("bond.freeze_tolerance", "-0.001", ">= 0"),
    ("parallel.dims", "[-1, 0]", "each >= 0"),
    ("parallel.rebalance_every", "-1", ">= 0"),
    ("parallel.imbalance_threshold", "-0.1", ">= 0"),
    ("parallel.halo_skin", "-1.0", ">= 0"),
    ("output.path", '""', "non-empty"),
    ("output.snapshot_interval", "0.0", "> 0"),
    ("output.checkpoint_interval", "-1.0", "> 0, or unset"),
    ("time.diagnostics_interval", "-1.0", "> 0"),
    ("time.output_interval", "0.0", "> 0"),
    ("name", '""', "non-empty"),
]


@pytest.mark.parametrize(("key", "value", "rule"), BAD)
def test_out_of_range(tmp_path, key, value, rule):
    sec, _, name = key.rpartition(".")
    text = f"[{sec}]\n{name} = {value}\n" if sec else f"{name} = {value}\n"
    p = write(tmp_path, text, "bad.toml")
    with pytest.raises(ConfigError) as e:
        C.load(p)
    msg = str(e.value)
    assert msg.startswith(f"{p}: {key} = {value} is out of range: must be {rule}"), msg
    assert e.value.key == key and e.value.source == str(p)
    # the same check guards overrides and direct construction
    with pytest.raises(ConfigError, match="out of range"):
        C.apply_overrides(Config(), [f"{key}={value}"])


def test_range_message_names_quantity_and_units(tmp_path):
    p = write(tmp_path, "[contact]\nk_np = -5.0\n")
    with pytest.raises(ConfigError) as e:
        C.load(p)
    assert str(e.value) == (f"{p}: contact.k_np = -5.0 is out of range: "
                            "must be >= 0 (plastic stiffness, N/m^3)")
    assert e.value.value == -5.0


@pytest.mark.parametrize(
    ("overrides", "key", "rule"),
    [
        (["contact.k_np=0"], "contact.k_np", "> 0 when contact.ridging = true"),
        (["domain.layout=two_squares"], "domain.n_floes", "2 when domain.layout"),
        (["domain.layout=two_squares", "domain.n_floes=2", "domain.floe_size=60e3"],
         "domain.floe_size", "<= min(Lx / 2, Ly)"),
        (["bond.enabled=true", "domain.shrink=0.01"], "domain.shrink", "bond.enabled"),
    ],
)
def test_cross_field_checks(overrides, key, rule):
    with pytest.raises(ConfigError) as e:
        C.apply_overrides(Config(), overrides)
    assert e.value.key == key and rule in str(e.value)


def test_cross_field_checks_pass_when_consistent():
    cfg = C.apply_overrides(Config(), ["contact.k_np=0", "contact.ridging=false"])
    assert cfg.contact.k_np == 0.0


def test_validate_catches_direct_construction():
    with pytest.raises(ConfigError, match=r"<config>: ice\.thickness = -1\.0"):
        C.validate(Config(ice=C.Ice(thickness=-1.0)))
    with pytest.raises(ConfigError, match="wrong type"):
        C.validate(Config(ice=C.Ice(thickness="1")))


def test_from_dict_unknown_and_source():
    with pytest.raises(ConfigError, match=r"^cli: unknown key wind\.sped; did you mean wind\.sp"):
        C.from_dict({"wind": {"sped": 1.0}}, source="cli")


def test_config_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        Config().ice.thickness = 2.0


# --------------------------------------------------------------------------- docs


def test_every_field_has_doc_and_units():
    for key, f in leaf_fields() + [(s.name, s) for s in dataclasses.fields(Config)]:
        assert isinstance(f.metadata.get("doc"), str) and f.metadata["doc"], key
        assert isinstance(f.metadata.get("units"), str) and f.metadata["units"], key


def test_optional_fields_default_to_none():
    """Unset values are written by omission, which round trips only for a None default."""
    for key, f in leaf_fields():
        if type(None) in getattr(f.type, "__args__", ()):
            assert f.default is None, key


def doc_rows():
    rows = {}
    text = DOCS.read_text(encoding="utf-8")
    text = text[text.index("## Sections"):text.index("## Presets")]
    for line in text.splitlines():
        m = re.match(r"^\|\s*`([\w.]+)`\s*\|(.*)\|\s*$", line)
        if m:
            cells = [c.strip().strip("`") for c in m.group(2).split("|")]
            rows[m.group(1)] = cells
    return rows


def test_docs_list_every_field_with_default_units_and_range():
    rows = doc_rows()
    ref = C.reference()
    assert {r[0] for r in ref} == {k for k, _ in leaf_fields()}
    for key, default, units, allowed, _meaning in ref:
        assert key in rows, f"{key} missing from docs/config.md"
        assert rows[key][:3] == [default, units, allowed], key
    assert set(rows) <= {r[0] for r in ref}, "docs/config.md lists fields that do not exist"


def test_docs_mention_presets_and_overrides():
    text = DOCS.read_text(encoding="utf-8")
    for name in C.PRESETS:
        assert f"`{name}`" in text
    assert "--set section.key=value" in text
