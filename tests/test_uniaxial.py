"""Paper §3.2 in short: a uniform wind drives a loose pack against the lower wall, where
it ridges; and drivers/uniaxial.py runs end to end."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from pdem import config
from pdem.experiments import run
from pdem.output import open_table, table_at

ROOT = Path(__file__).resolve().parents[1]

# The ridging preset (a packed Voronoi field, floe-scale contact law) on a 40 km basin
# of 150 floes (about the preset's mean floe area). The wind is raised so that its load
# over the basin, tau_a L, is the full 100 km basin's at 5 m/s: that load against the
# ridging pressure k_r h is what decides where and how fast the pack ridges. 3,000 s
# show the early burst and the slowing after it (about 30 s on one core).
SIZE = 40e3
T_END = 3000.0
WIND = 5.0 * (100e3 / SIZE) ** 0.5


def load_driver(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "drivers" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    cfg = config.apply_overrides(config.preset("ridging"), [
        "domain.n_floes=150", f"domain.size=[{SIZE!r}, {SIZE!r}]", f"time.t_end={T_END!r}",
        f"wind.speed={WIND!r}", "output.snapshot_interval=1000"])
    path = tmp_path_factory.mktemp("uniaxial") / "short.h5"
    rec = run(cfg, output=path, driver="test_uniaxial")
    return rec, path


def test_ridges_form_against_the_lower_wall_and_grow(short_run):
    rec, path = short_run
    table = open_table(path, "ridge")
    assert table["time"].values[-1] == pytest.approx(T_END)
    final = table_at(table, -1)
    y, gid_b = final["y"].values, final["gid_b"].values
    assert len(y) == rec[-1]["n_ridges"] > 0
    assert np.all(final["length"].values > 0) and np.all(final["width"].values > 0)
    # ridges concentrate near the lower wall, the one the wind blows toward
    assert y.mean() < 0.5 * SIZE
    assert np.mean(y < 0.25 * SIZE) > np.mean(y > 0.75 * SIZE)
    # also the ridges between two floes, not only those against the wall
    between = gid_b >= 0
    assert between.any()
    assert y[between].mean() < 0.5 * SIZE
    # the ridge count grows from the start (Fig. 10) ...
    t = np.array([r["time"] for r in rec])
    n = np.array([r["n_ridges"] for r in rec])
    assert n[0] == 0
    assert n[np.searchsorted(t, 100.0)] > 0
    # ... and its growth rate falls later: the pack ridges where the wind's load
    # exceeds the ridging pressure, and the hardening k_np V_p stops each ridge
    def grown(t0, t1):
        return n[np.searchsorted(t, t1)] - n[np.searchsorted(t, t0)]

    third = T_END / 3
    assert grown(0.0, third) > 2 * grown(2 * third, T_END - 1e-9) >= 0
    assert grown(third, 2 * third) > 0


def test_figure_times_and_nearest_snapshots():
    uniaxial = load_driver("uniaxial")
    assert uniaxial.wanted_times(14000.0) == [1000.0, 5000.0, 10000.0, 14000.0]
    assert uniaxial.wanted_times(6000.0) == [1000.0, 5000.0, 6000.0]
    assert uniaxial.wanted_times(500.0) == [500.0]
    snaps = np.arange(0.0, 14001.0, 1000.0)
    assert uniaxial.nearest_snapshots(snaps, [1000.0, 5000.0, 14000.0]) == [1, 5, 14]
    assert uniaxial.nearest_snapshots(np.array([0.0, 800.0, 1600.0]), [1000.0]) == [1]


def test_uniaxial_driver_writes_file_and_figures(tmp_path, capsys):
    uniaxial = load_driver("uniaxial")
    out = tmp_path / "u.h5"
    argv = ["--set", "domain.n_floes=60", "--set", "domain.size=[20e3,20e3]",
            "--t-end", "2000", "--output", str(out), "--quiet"]
    assert uniaxial.main(argv) == 0
    printed = capsys.readouterr().out
    for name in ("u.h5", "u_fig9.png", "u_fig10.png"):
        assert (tmp_path / name).stat().st_size > 0
        assert f"output written to {tmp_path / name}" in printed
    assert "ridges at t =    1000 s" in printed and "floe-steps/s" in printed
    with pytest.raises(SystemExit) as exit_:  # refuses to overwrite (cli.parse)
        uniaxial.main(argv)
    assert exit_.value.code == 2
    assert "pass --overwrite" in capsys.readouterr().err
