"""Refreezing (issue 19, "Refreezing (welding)"): floes in contact long enough under
freezing conditions bond (pdem.welding, docs/refreezing.md).

Two 1,040 m squares of 1 m ice side by side, floe A on the left wall, a 20 m/s wind
toward the wall pressing B onto A: the pair is in contact from the first steps on
and stays so. With weld.freezing_time_s = T_f the pair bonds at the step its freezing
clock reaches T_f, not before, along their shared face; the bond's strength grows
from weld.strength_initial to 1 over weld.strength_time_s as the law says; then B,
given a speed V away from A (drag off), is held when V is below the speed V* whose
stretch loads the bond to its strength (the bond's peak stress is V/V* of its
strength) and breaks it above. Nothing bonds with welding off, and the trajectory up
to the weld is the same bits as without welding. A field of floes welding under a
wind gives the same bits, the same bond tables and the same welded bonds on 1 and 2
ranks.
"""

import copy

import numpy as np
import pytest
from mpi4py import MPI

from pdem import cases, config
from pdem.config import ConfigError
from pdem.floes import FloeSet
from pdem.forcing import flow_from_config
from pdem.geometry import field_from_polygons
from pdem.kernels import bonds as kb
from pdem.simulation import Simulation
from pdem.welding import freezing_rate

SIDE = 1040.0  # m: 1e9 kg of 1 m ice
DT = 0.02  # s
T_F = 3.0  # s: the freezing time
TAU = 2.0  # s: the strength's growth time
S0 = 0.5


def pair_config(*sets):
    return config.apply_overrides(config.Config(), [
        "domain.size=[5000.0, 5000.0]", "domain.walls=['left']", "wind.speed=20.0",
        "wind.direction_deg=180.0", "wind.ramp_time=2.0", f"time.dt={DT}",
        "time.t_end=100.0", "weld.enabled=true", f"weld.freezing_time_s={T_F}",
        f"weld.strength_initial={S0}", f"weld.strength_time_s={TAU}", *sets])


def pair_sim(cfg):
    def sq(x0):
        return np.array([[x0, 1000.0], [x0 + SIDE, 1000.0], [x0 + SIDE, 1000.0 + SIDE],
                         [x0, 1000.0 + SIDE]])

    f = FloeSet.from_field(field_from_polygons([sq(0.0), sq(SIDE)], thickness=1.0),
                           density=920.0)
    return Simulation(f, cfg, walls=cases.basin_walls(cfg),
                      wind=flow_from_config(cfg.wind, cfg.domain.size))


def press(cfg, steps):
    """Run the pressed pair; per step: (time, contacts, bonds, strength or NaN, x, u)."""
    sim = pair_sim(cfg)
    log = []
    for _ in range(steps):
        t = sim.time
        sim.step()
        bt = sim.bonds.table if sim.bonds is not None else None
        nb = bt.n if bt is not None else 0
        s = float(bt.state[0, kb.STRENGTH]) if nb else np.nan
        log.append((t, sim.mechanics.n, nb, s, sim.floes.x.copy(), sim.floes.u.copy()))
    return sim, log


@pytest.fixture(scope="module")
def welded():
    """The pressed pair welded with weld.contact_force = "replaced": the bond alone
    holds it, so that its pull is the bond's (the default, "kept", below)."""
    return press(pair_config("weld.contact_force=replaced"), round((T_F + TAU + 2.0) / DT))


def test_the_pair_bonds_when_its_contact_has_lasted_the_freezing_time(welded):
    sim, log = welded
    rec = sim.welding.table()
    assert len(rec["bond"]) == 1 and rec["gid_a"][0] == 0 and rec["gid_b"][0] == 1
    t_w = rec["time_welded"][0]
    k_w = next(k for k, row in enumerate(log) if row[2])  # the first step with a bond
    assert log[k_w][0] == t_w
    k_c = next(k for k, row in enumerate(log) if row[1])  # the first step in contact
    assert all(row[1] == 1 for row in log[k_c:k_w])  # in contact all along
    assert all(row[2] == 0 for row in log[:k_w])  # no bond before the freezing time
    clock = 0.0
    for k in range(k_c, k_w + 1):  # the clock as the step adds it: dt per step in contact
        clock += DT
        assert (clock >= T_F) == (k == k_w)
    assert sim.mechanics.n == 0  # bonded: no contact any more


def test_the_new_bond_lies_along_the_shared_face(welded):
    sim, _ = welded
    net = sim.bonds.network
    assert net.n == 1 and sim.welding.first_id == 0
    row = net.rows[0]
    assert row[kb.BID] == 0 and (row[kb.BV0], row[kb.BV1]) == (0, 1)
    assert row[kb.LENGTH] == pytest.approx(SIDE, rel=1e-6)
    assert row[kb.THICK] == 1.0
    rec = sim.welding.table()
    np.testing.assert_allclose([rec["x0"][0], rec["x1"][0]], SIDE, atol=1e-3)
    np.testing.assert_allclose(sorted([rec["y0"][0], rec["y1"][0]]), [1000.0, 1000.0 + SIDE],
                               rtol=1e-6)
    # the normal A -> B is +x in both body frames (no rotation), the lever the centres' gap
    np.testing.assert_allclose(row[[kb.NAX, kb.NAY, kb.NBX, kb.NBY]], [1, 0, 1, 0], atol=1e-12)
    assert row[kb.LEVER] == pytest.approx(SIDE, rel=1e-6)


def test_the_strength_grows_with_the_time_frozen(welded):
    _, log = welded
    k_w = next(k for k, row in enumerate(log) if row[2])
    assert log[k_w][3] == S0  # born at weld.strength_initial
    for k in range(k_w, len(log)):
        expected = min(1.0, S0 + (1.0 - S0) * (k - k_w) * DT / TAU)
        assert log[k][3] == pytest.approx(expected, rel=1e-12, abs=1e-14)
    assert log[-1][3] == 1.0


def test_the_exponential_strength_law():
    tau = 0.5
    _, log = press(pair_config("weld.strength_law=exponential", f"weld.strength_time_s={tau}",
                               "weld.freezing_time_s=0.5"), 100)
    k_w = next(k for k, row in enumerate(log) if row[2])
    assert len(log) - k_w > 20
    for k in range(k_w, len(log)):
        expected = 1.0 - (1.0 - S0) * np.exp(-(k - k_w) * DT / tau)
        assert log[k][3] == pytest.approx(expected, rel=1e-12)


def pull(welded, fraction):
    """B sent away from A at `fraction` of V* (drag off) for two periods of the bonded
    pair: (bond intact, peak tensile stress / strength)."""
    sim = copy.deepcopy(welded[0])
    sim.c_air = sim.c_water = 0.0
    e_n = sim.bonds.e_n
    row = sim.bonds.table.state[0]
    s, lev, length, h = row[kb.STRENGTH], row[kb.LEVER], row[kb.LENGTH], row[kb.THICK]
    k_pair = e_n * length * h / lev  # two ends of e_n (L h / 2) / L_lever
    m_eff = 0.5 * sim.floes.mass[0]
    v_star = sim.bonds.sigma_n * s * lev / e_n * np.sqrt(k_pair / m_eff)
    sim.floes.u[:] = [0.0, fraction * v_star]
    sim.floes.v[:] = 0.0
    sim.floes.omega[:] = 0.0
    period = 2 * np.pi / np.sqrt(k_pair / m_eff)
    peak = 0.0
    for _ in range(int(2 * period / DT)):
        sim.step()
        if sim.bonds.table.n == 0:
            return False, peak
        need = sim.bonds.needed_strength()[1][0]  # sigma_n_bar it needs, over its factor s
        peak = max(peak, need / sim.bonds.sigma_n)
    return True, peak


def test_the_new_bond_holds_a_pull_below_its_strength(welded):
    intact, peak = pull(welded, 0.8)
    assert intact
    assert peak == pytest.approx(0.8, rel=0.03)  # the stretch of a pull at 0.8 V*


def test_a_pull_above_the_new_bonds_strength_breaks_it(welded):
    intact, peak = pull(welded, 1.2)
    assert not intact
    assert peak > 0.9  # it held until its load neared its strength


def test_colder_air_freezes_sooner():
    cfg = pair_config("weld.air_temperature=constant", "weld.air_temperature_c=-21.8",
                      "weld.reference_cooling_k=10.0")
    assert freezing_rate(cfg) == pytest.approx(2.0)
    _, log = press(cfg, round((T_F / 2 + 1.0) / DT))
    k_c = next(k for k, row in enumerate(log) if row[1])
    k_w = next(k for k, row in enumerate(log) if row[2])
    assert (k_w - k_c + 1) * DT == pytest.approx(T_F / 2, abs=1.01 * DT)


def test_an_air_temperature_field_sets_the_rate_of_the_clock_and_of_the_strength():
    """A field at T_f − 20 K (twice ΔT_ref below freezing) freezes in half the time and
    strengthens twice as fast; one above freezing never welds."""
    cfg = pair_config()
    cold, warm = (pair_sim(cfg) for _ in range(2))
    cold.welding.air = UniformAir(273.15 - 1.8 - 20.0)
    warm.welding.air = UniformAir(273.15 - 1.8 + 5.0)
    k_c = k_w = None
    strength = []
    for k in range(round((T_F / 2 + TAU / 2 + 1.0) / DT)):
        cold.step()
        warm.step()
        if k_c is None and cold.mechanics.n:
            k_c = k
        if cold.bonds.table.n:
            k_w = k if k_w is None else k_w
            strength.append(float(cold.bonds.table.state[0, kb.STRENGTH]))
    assert (k_w - k_c + 1) * DT == pytest.approx(T_F / 2, abs=1.01 * DT)
    for j, s in enumerate(strength):  # twice the rate: full after TAU / 2
        assert s == pytest.approx(min(1.0, S0 + (1.0 - S0) * 2.0 * j * DT / TAU), rel=1e-12)
    assert strength[-1] == 1.0
    assert warm.bonds.table.n == 0 and warm.bonds.network.n == 0 and warm.mechanics.n == 1
    assert warm.welding.clock.state[0, 0] == 0.0


def write_t2m(path, kelvin):
    """A uniform ERA5-like t2m (K) on a 0.25 degree latitude/longitude grid around the
    pair's basin (geo.origin_lonlat = 5 W, 78 N), two times 2000-01-01 +0 and +240 h."""
    import xarray as xr

    lat = np.arange(77.5, 78.6, 0.25)
    lon = np.arange(-6.5, -3.4, 0.25)
    t2m = np.full((2, len(lat), len(lon)), kelvin)
    xr.Dataset({"t2m": (("valid_time", "latitude", "longitude"), t2m, {"units": "K"})},
               coords={"valid_time": ("valid_time", [0.0, 240.0],
                                      {"units": "hours since 2000-01-01"}),
                       "latitude": ("latitude", lat, {"units": "degrees_north"}),
                       "longitude": ("longitude", lon, {"units": "degrees_east"})}
               ).to_netcdf(path)
    return path


def test_weld_air_temperature_forcing_reads_a_t2m_file(tmp_path):
    """weld.air_temperature = "forcing": the clocks run on thermo.air_temperature_file's
    t2m: at T_f − 20 K the pair welds after half the freezing time; above freezing,
    never (the contact's clock stays at 0)."""
    sims = []
    for name, kelvin in (("cold", 273.15 - 1.8 - 20.0), ("warm", 273.15 + 5.0)):
        path = write_t2m(tmp_path / f"{name}.nc", kelvin)
        cfg = pair_config("weld.air_temperature=forcing", "geo.origin_lonlat=[-5.0, 78.0]",
                          f"thermo.air_temperature_file={str(path)!r}")
        sims.append(pair_sim(cfg))
    cold, warm = sims
    assert cold.welding.air.field is not None and freezing_rate(cold.config) == 0.0
    k_c = k_w = None
    for k in range(round((T_F / 2 + 1.0) / DT)):
        cold.step()
        warm.step()
        if k_c is None and cold.mechanics.n:
            k_c = k
        if k_w is None and cold.bonds.table.n:
            k_w = k
    assert (k_w - k_c + 1) * DT == pytest.approx(T_F / 2, abs=1.01 * DT)
    assert warm.bonds.network.n == 0 and warm.mechanics.n == 1
    assert warm.welding.clock.state[0, 0] == 0.0


def test_a_kept_contact_goes_on_under_its_weld_and_does_not_weld_again():
    """weld.contact_force = "kept" (the default): the welded pair's contact goes on with
    its state (the same row, carried: ridged volume and slip continue), the bond acts
    beside it, the pair's freezing clock waits at 0 while the weld holds, and no second
    weld forms over many freezing times."""
    cfg = pair_config()
    assert cfg.weld.contact_force == "kept"
    sim = pair_sim(cfg)
    k_w = None
    for k in range(round((3 * T_F + 3 * TAU) / DT)):
        before = sim.mechanics.pairs.state[: sim.mechanics.pairs.n].copy()
        sim.step()
        if k_w is None and sim.bonds.table.n:
            k_w = k
            assert sim.mechanics.n == 1  # still a contact at the weld
            weld_step = (before, sim.mechanics.pairs.state[:1].copy())
        if k_w is not None:
            assert sim.mechanics.n == 1 and sim.bonds.table.n == 1
            assert sim.welding.clock.state[0, 0] == 0.0
    assert k_w is not None and sim.bonds.network.n == 1 and len(sim.welding.table()["bond"]) == 1
    before, after = weld_step
    assert before.shape[0] == 1 and np.all(np.isfinite(after))
    # the ridged volume is carried, not restarted (it only grows while pressed)
    from pdem.pairs import VP
    assert after[0, VP] >= before[0, VP]


def test_a_kept_contact_makes_no_energy_under_pressure():
    """Why the contact is kept (docs/refreezing.md): the pair pressed on the wall by the
    wind (toward -x) welds with a soft bond (E = 1e5 Pa) that crushes at 50 Pa. With
    the contact replaced, the wind drives B into A through the soft weld until the weld
    crushes (here at 54.7 s), and the contact met again that much deeper throws B back
    against the wind, out of contact: energy from nowhere. With the contact kept, the
    contact holds the pair as before the weld, which never crushes."""
    def run(mode):
        sim = pair_sim(pair_config(f"weld.contact_force={mode}", "bond.compressive_strength=50",
                                   "ice.youngs_modulus=1e5", "weld.freezing_time_s=1.0"))
        fastest_back = 0.0  # B's largest speed away from A (+x), against the wind
        for _ in range(round(90.0 / DT)):
            sim.step()
            fastest_back = max(fastest_back, float(sim.floes.u[1]))
        return sim, fastest_back

    kept, back_kept = run("kept")
    assert len(kept.welding.table()["bond"]) == 1 and kept.bonds.table.n == 1
    assert kept.mechanics.n == 1 and back_kept < 1e-3
    replaced, back_replaced = run("replaced")
    assert replaced.bonds.failed_ids == [0] and replaced.mechanics.n == 0
    assert back_replaced > 0.1  # m/s, against a wind that pushes B onto A


def test_nothing_refreezes_with_welding_off(welded):
    _, log_on = welded
    k_w = next(k for k, row in enumerate(log_on) if row[2])
    sim, log = press(pair_config("weld.enabled=false"), k_w + 50)
    assert sim.welding is None and sim.bonds is None
    assert all(row[1] == 1 for row in log[k_w:])  # still a contact, never a bond
    for k in range(k_w + 1):  # the same bits as with welding until it welds
        np.testing.assert_array_equal(log[k][4], log_on[k][4])
        np.testing.assert_array_equal(log[k][5], log_on[k][5])


@pytest.mark.parametrize("sets, key", [
    (["weld.air_temperature=constant", "weld.air_temperature_c=0.0"],
     "weld.air_temperature_c"),
    (["weld.freezing_time_s=0.0"], "weld.freezing_time_s"),
    (["weld.strength_initial=0.0"], "weld.strength_initial"),
    (["weld.strength_law=sqrt"], "weld.strength_law"),
    (["contact.ridged_ice=thickness"], "weld.enabled"),
    (["weld.air_temperature=forcing"], "weld.air_temperature"),
])
def test_bad_weld_settings_are_named(sets, key):
    with pytest.raises(ConfigError) as e:
        pair_config(*sets)
    assert e.value.key == key and key in str(e.value)


# ------------------------------------------------------------------ 1 and 2 ranks

def field_config():
    size = 40e3
    return config.apply_overrides(config.preset("ridging"), [
        "domain.n_floes=120", f"domain.size=[{size!r}, {size!r}]", "wind.speed=15.0",
        "weld.enabled=true", "weld.freezing_time_s=20.0", "weld.strength_time_s=600.0",
        "weld.air_temperature=constant", "weld.air_temperature_c=-15.0"])


class WavyAir:
    """An air temperature field (K): T_f − 10 K (1 + ½ sin(2π x / 10 km)), below freezing
    everywhere and different under every pair (a gridded t2m's part in the clocks)."""

    def sample(self, x, y, t, out):
        out[:] = 273.15 - 1.8 - 10.0 * (1.0 + 0.5 * np.sin(2 * np.pi * x / 10e3))


class UniformAir:
    def __init__(self, kelvin):
        self.kelvin = kelvin

    def sample(self, x, y, t, out):
        out[:] = self.kelvin


def field_run(steps, comm, air=None):
    cfg = field_config()
    floes = cases.initial_floes(cfg)
    exchange = None
    if comm.Get_size() > 1:
        from pdem.parallel.setup import decompose

        floes, exchange = decompose(floes, cfg, comm)
    sim = Simulation(floes, cfg, walls=cases.basin_walls(cfg),
                     wind=flow_from_config(cfg.wind, cfg.domain.size), comm=comm,
                     exchange=exchange)
    sim.welding.air = air
    for _ in range(steps):
        sim.step()
    return sim


def gathered_bonds(sim, comm):
    """Every rank's bond rows, one per key, sorted (copies on two ranks must agree)."""
    t = sim.bonds.table
    parts = comm.allgather((t.key_a[: t.n].copy(), t.key_b[: t.n].copy(),
                            t.state[: t.n].copy()))
    ka = np.concatenate([p[0] for p in parts])
    kb_ = np.concatenate([p[1] for p in parts])
    st = np.concatenate([p[2] for p in parts])
    order = np.lexsort((kb_, ka))
    ka, kb_, st = ka[order], kb_[order], st[order]
    same = np.zeros(len(ka), dtype=bool)
    same[1:] = (ka[1:] == ka[:-1]) & (kb_[1:] == kb_[:-1])
    dup = np.flatnonzero(same)
    np.testing.assert_array_equal(st[dup], st[dup - 1])  # a shared bond: the same bits
    return ka[~same], kb_[~same], st[~same]


@pytest.mark.mpi
@pytest.mark.parametrize("air", [None, WavyAir()], ids=["constant", "field"])
def test_welding_is_the_same_bits_on_one_and_two_ranks(comm, air):
    steps = 300
    ref = field_run(steps, MPI.COMM_SELF, air)
    sim = field_run(steps, comm, air)
    rec = ref.welding.table()
    assert len(rec["bond"]) >= 3, "nothing welded: the test exercises nothing"
    assert ref.diagnostics() == sim.diagnostics()
    for name, v in sim.welding.table().items():
        np.testing.assert_array_equal(v, rec[name], err_msg=name)
    np.testing.assert_array_equal(sim.bonds.network.rows, ref.bonds.network.rows)
    np.testing.assert_array_equal(sim.bonds.network.vertex_xy, ref.bonds.network.vertex_xy)
    mine, theirs = gathered_bonds(sim, comm), gathered_bonds(ref, MPI.COMM_SELF)
    for a, b in zip(mine, theirs, strict=True):
        np.testing.assert_array_equal(a, b)
    idx = np.searchsorted(ref.floes.gid, sim.floes.gid)
    for name in ("x", "y", "theta", "u", "v", "omega"):
        np.testing.assert_array_equal(getattr(sim.floes, name), getattr(ref.floes, name)[idx])
    if comm.Get_size() > 1:  # a welded bond across the cut: its floes on two ranks
        owners = comm.allgather(set(sim.floes.gid.tolist()))
        across = [(a, b) for a, b in zip(rec["gid_a"], rec["gid_b"], strict=True)
                  if not any(a in o and b in o for o in owners)]
        assert across, "no welded bond straddles the ranks: the test exercises nothing"


def test_a_restart_continues_the_clocks_and_the_welded_bonds_bit_for_bit(tmp_path):
    from pdem.checkpoint import _checkpoints, read_checkpoint
    from pdem.experiments import run

    def cfg(*sets):
        return config.apply_overrides(field_config(), [
            "output.snapshot_interval=10", "time.diagnostics_interval=5", *sets])

    ref = tmp_path / "ref.h5"
    records = run(cfg("time.t_end=40"), output=ref)
    out = tmp_path / "run.h5"
    run(cfg("time.t_end=30", "output.checkpoint_interval=20"), output=out)
    first = _checkpoints(out)[0]
    ck = read_checkpoint(first)
    assert len(ck.tables["welded_bond"]["bond"]) > 0  # welded before the checkpoint
    assert np.any(ck.tables["weld_clock"]["clock"] > 0)  # and clocks running
    continued = run(cfg("time.t_end=40"), output=out, restart=first)
    assert continued[-1] == records[-1]
    import pdem

    for name in ("welded_bond", "broken_bond"):
        ta, tb = pdem.open_table(ref, name), pdem.open_table(out, name)
        for k in ta.variables:
            np.testing.assert_array_equal(ta[k].values, tb[k].values, err_msg=f"{name}/{k}")
    da, db = pdem.open_output(ref), pdem.open_output(out)
    for k in ("x", "y", "theta", "u", "v", "omega"):
        np.testing.assert_array_equal(da[k].values, db[k].values)


def test_a_pair_welds_across_a_periodic_seam_as_in_the_basin():
    """The same closing pair in the middle of an x-periodic basin and across its seam:
    the same weld (time, body-frame row to round-off) and the same motion after it."""
    length = 5000.0

    def closing(xa, xb):
        def sq(x0):
            return np.array([[x0, 1000.0], [x0 + SIDE, 1000.0], [x0 + SIDE, 1000.0 + SIDE],
                             [x0, 1000.0 + SIDE]])

        f = FloeSet.from_field(field_from_polygons([sq(xa), sq(xb)], thickness=1.0),
                               density=920.0)
        f.u[:] = [0.002, -0.002]
        cfg = config.apply_overrides(config.Config(), [
            f"domain.size=[{length}, {length}]", "domain.walls=[]", "domain.periodic=['x']",
            "drag.enabled=false", f"time.dt={DT}", "weld.enabled=true",
            "weld.freezing_time_s=0.1", "weld.strength_time_s=0",
            "weld.contact_force=replaced"])
        sim = Simulation(f, cfg)
        for _ in range(200):
            sim.step()
        return sim

    inside = closing(1000.0, 1000.0 + SIDE + 0.01)
    seam = closing(length - SIDE, 0.01)  # B's left face 0.01 m past A's across x = L
    ra, rb = inside.welding.table(), seam.welding.table()
    assert len(ra["bond"]) == len(rb["bond"]) == 1
    assert ra["time_welded"][0] == rb["time_welded"][0]
    assert rb["x0"][0] == pytest.approx(ra["x0"][0] + length - 1000.0 - SIDE, abs=1e-9)
    np.testing.assert_allclose(seam.bonds.table.state[0], inside.bonds.table.state[0],
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(seam.floes.u, inside.floes.u, rtol=1e-6)  # a stiff bond
    assert inside.floes.u[0] < 0 < inside.floes.u[1]  # held by the bond, not closing


def test_the_output_records_the_welds_and_their_failures(tmp_path):
    """Weak welds in a field under wind: /welded_bond holds every weld with its face and
    when it broke; /broken_bond keeps to the bonds of /bond, so its readers still work."""
    import pdem
    from pdem.experiments import run
    from pdem.plotting import cover_segments

    cfg = config.apply_overrides(field_config(), [
        "output.snapshot_interval=10", "time.diagnostics_interval=5", "time.t_end=40",
        "bond.sigma_n=200.0", "weld.strength_initial=0.01", "weld.freezing_time_s=5.0"])
    out = tmp_path / "weld.h5"
    records = run(cfg, output=out)
    w = pdem.table_at(pdem.open_table(out, "welded_bond"), -1)
    broken = np.isfinite(w["time_broken"].values)
    assert w.sizes["row"] > 0 and broken.any(), "no weld broke: the test exercises nothing"
    assert records[-1]["n_broken_bonds"] == int(broken.sum())
    np.testing.assert_array_equal(w["bond"].values, np.arange(w.sizes["row"]))  # ids 0, 1, ..
    assert np.all(w["time_broken"].values[broken] >= w["time_welded"].values[broken])
    assert np.all(w["gid_a"].values < w["gid_b"].values)
    assert pdem.table_at(pdem.open_table(out, "broken_bond"), -1).sizes["row"] == 0
    assert len(cover_segments(out)["leads"]) == 0  # /bond is empty: no frozen cover


def test_a_step_that_welds_keeps_its_bond_results_on_the_bonds_it_computed():
    """needed_strength and stiffest after a step that welded refer to the bonds that
    step's forces computed, not to the rows welded in after them."""
    cfg = field_config()
    sim = Simulation(cases.initial_floes(cfg), cfg, walls=cases.basin_walls(cfg),
                     wind=flow_from_config(cfg.wind, cfg.domain.size))
    checked = 0
    while checked < 3 and sim.iteration < 400:
        before = set(sim.bonds.table.state[: sim.bonds.table.n, kb.BID].astype(int).tolist())
        sim.step()
        t = sim.bonds.table
        now = t.state[: t.n, kb.BID].astype(int)
        if before and len(now) > len(before):  # welded this step, with bonds before
            ids, need = sim.bonds.needed_strength()
            assert set(ids.tolist()) == before and np.all(need >= 0)
            a, b, _ = sim.bonds.stiffest()
            k = np.flatnonzero((t.key_a[: t.n] == a) & (t.key_b[: t.n] == b))
            assert len(k) == 1 and int(now[k[0]]) in before
            checked += 1
    assert checked == 3
