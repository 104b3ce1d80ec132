"""The drivers run end to end from their command line and say where their output went."""

import importlib.util
import signal
from pathlib import Path

import numpy as np
import pytest

import pdem
from pdem import cli, stop

ROOT = Path(__file__).resolve().parents[1]


def load_driver(name):
    """The driver as a module; the stop-signal handlers its first import installs
    (pdem.catch_signals) are taken back, so that pytest keeps its own."""
    before = {sig: signal.getsignal(sig) for sig in stop.SIGNALS}
    spec = importlib.util.spec_from_file_location(name, ROOT / "drivers" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    stop.restore(before)
    return module


def test_collision_driver_writes_files_and_figures_and_refuses_to_overwrite(tmp_path, capsys):
    collision = load_driver("collision")
    out = tmp_path / "c.h5"
    argv = ["--t-end", "12", "--output", str(out), "--quiet"]
    assert collision.main(argv) == 0
    printed = capsys.readouterr().out
    for name in ("c_knp10.h5", "c_knp500000.h5", "c_fig5.png", "c_fig6.png", "c_fig7.png"):
        assert (tmp_path / name).stat().st_size > 0
        assert f"output written to {tmp_path / name}" in printed
    ds = pdem.open_output(tmp_path / "c_knp10.h5")
    assert ds.sizes["floe"] == 2
    before = (tmp_path / "c_knp10.h5").read_bytes()
    assert collision.main(argv) == 2
    assert "pass --overwrite" in capsys.readouterr().err
    assert (tmp_path / "c_knp10.h5").read_bytes() == before
    # One case only when k_np is set on the command line.
    assert collision.main([*argv, "--overwrite", "--set", "contact.k_np=10"]) == 0
    assert "c_knp10.h5" in capsys.readouterr().out


def test_field_demo_runs_and_draws(tmp_path, capsys):
    demo = load_driver("field_demo")
    fig = tmp_path / "demo.png"
    assert demo.main(["--set", "domain.n_floes=200", "--output", str(fig)]) == 0
    text = capsys.readouterr().out
    assert "floes            200" in text and fig.stat().st_size > 0


def test_shear_driver_runs_a_small_cover_with_fracture_and_draws_figs_12_to_14(tmp_path, capsys):
    shear = load_driver("shear")
    out = tmp_path / "s.h5"
    argv = ["--t-end", "300", "--output", str(out), "--set", "domain.n_floes=100",
            "--set", "domain.size=[30e3,30e3]", "--set", "bond.sigma_n=3e3",
            "--set", "output.snapshot_interval=100"]
    assert shear.main(argv) == 0
    printed = capsys.readouterr().out
    for name in ("s.h5", "s_cover.png", "s_leads.png", "s_ridges.png"):
        assert (tmp_path / name).stat().st_size > 0
        assert f"output written to {tmp_path / name}" in printed
    assert "sigma_n =     3 kPa" in printed and "[3 kPa] t =" in printed
    # the stress scale s = 40 of the preset divides the strength the bonds meet
    assert "sigma_n =     3 kPa (effective 0.075 kPa)" in printed
    assert "sigma_n / s = 0.075 kPa" in printed
    diag = pdem.open_diagnostics(out)
    assert diag["n_broken_bonds"].values[-1] > 0
    broken = pdem.open_table(out, "broken_bond")
    assert broken.sizes["snapshot"] == 4  # t = 0, 100, 200, 300
    last = pdem.table_at(broken, -1)
    assert last.sizes["row"] == diag["n_broken_bonds"].values[-1]
    bonds = pdem.open_bonds(out)
    assert (bonds["gid_a"] < bonds["gid_b"]).all()
    assert set(last["bond"].values) <= set(range(bonds.sizes["bond"]))


@pytest.mark.mpi
def test_shear_sweep_runs_the_five_strengths_as_an_ensemble(mpi_tmp_path, comm, capsys):
    """--sweep on P ranks: min(5, P) groups, one file per strength, Figs 12-14."""
    shear = load_driver("shear")
    out = mpi_tmp_path / "sw.h5"
    argv = ["--t-end", "40", "--output", str(out), "--quiet", "--set", "domain.n_floes=40",
            "--set", "domain.size=[15e3,15e3]", "--set", "output.snapshot_interval=20"]
    assert shear.main([*argv, "--sweep"]) == 0
    comm.Barrier()
    printed = capsys.readouterr().out
    for k in (30, 50, 70, 90, 110):
        path = mpi_tmp_path / f"sw_{k}kPa.h5"
        assert path.stat().st_size > 0
        diag = pdem.open_diagnostics(path)
        assert diag["time"].values[-1] == pytest.approx(40.0)
        if comm.Get_rank() == 0:
            assert f"sigma_n = {k:5d} kPa" in printed
    for fig in ("cover", "leads", "ridges"):
        assert (mpi_tmp_path / f"sw_{fig}.png").stat().st_size > 0


def test_reanalysis_driver_drifts_floes_with_the_sample_files(tmp_path, capsys):
    rean = load_driver("reanalysis")
    out = tmp_path / "r.h5"
    argv = ["--t-end", "1200", "--output", str(out), "--set", "domain.n_floes=40",
            "--set", "domain.size=[60e3,60e3]", "--set", "output.snapshot_interval=600",
            "--set", "time.output_interval=600"]
    assert rean.main(argv) == 0
    printed = capsys.readouterr().out
    for name in ("r.h5", "r_drift.png", "r_speed.png"):
        assert (tmp_path / name).stat().st_size > 0
    assert "% of the wind at the floes" in printed
    ds = pdem.open_output(out)
    speed = np.hypot(ds["u"].values[-1], ds["v"].values[-1])
    # 20 minutes into the spin-up under a 5-15 m/s wind: moving, slower than free drift
    assert np.all(speed > 0.01) and np.all(speed < 0.4)


def test_bond_stress_driver_reports_the_need_of_an_intact_cover(tmp_path, capsys):
    drv = load_driver("bond_stress")
    out = tmp_path / "need"
    assert drv.main(["--t-end", "60", "--every", "10", "--damping", "0", "1",
                     "--set", "domain.n_floes=60", "--set", "domain.size=[20e3, 20e3]",
                     "--output", str(out)]) == 0
    text = capsys.readouterr().out
    assert (tmp_path / "need.png").stat().st_size > 0
    assert text.count("ever, by the end") == 2
    # the needs are fractions of bonds: each printed value lies in [0, 1] and a
    # higher strength is exceeded by no more bonds than a lower one
    for line in text.splitlines():
        if line.strip().startswith("ever"):
            values = [float(v) for v in line.split()[-5:]]
            assert all(0.0 <= v <= 1.0 for v in values)
            assert values == sorted(values, reverse=True)


def test_fram_strait_driver_seeds_the_ocean_between_real_coasts(tmp_path, capsys):
    """The Greenland corner of the fram_strait case, with fewer, larger floes: the
    floes lie in the ocean (pdem refuses floes on land), touch the coast, and the
    driver reports the gate flux and draws its three figures."""
    drv = load_driver("fram_strait")
    out = tmp_path / "f.h5"
    argv = ["--t-end", "1800", "--output", str(out), "--set", "domain.size=[350e3,400e3]",
            "--set", "domain.min_floe_area=2e7", "--set", "domain.max_floe_area=5e8",
            "--set", "output.snapshot_interval=600", "--set", "time.diagnostics_interval=600"]
    assert drv.main(argv) == 0
    printed = capsys.readouterr().out
    for name in ("f.h5", "f_floes.png", "f_gate.png", "f_ridges.png"):
        assert (tmp_path / name).stat().st_size > 0
    assert "area through the 79 N gate" in printed
    recs = pdem.output.open_diagnostics(out)
    assert int(recs["n_land_contacts"].max()) > 0
    land = pdem.output.open_land(out)
    assert land is not None and land.n > 10


def test_the_channel_preset_seeds_its_floes_in_the_ocean_around_the_islands():
    """The channel preset's field: the tutorial's islands read from the committed file
    and continued across the seam, 300 floes seeded in the ocean at its 50 %, none
    on an island, thickness lognormal with the tutorial's spread."""
    import shapely

    from pdem import cases, config

    cfg = cli.repo_paths(config.preset("channel"))
    land, polygons, report = cases.land_from_config(cfg)
    assert report["polygons"] == 2 and report["land_area"] == pytest.approx(762.5e6)
    assert land.n_bodies == 4  # each island and its image within a quarter period
    floes = cases.initial_floes(cfg, land=polygons)
    verts = floes.world_vertices()
    polys = [shapely.Polygon(verts[floes.offsets[i]:floes.offsets[i + 1]])
             for i in range(floes.n)]
    islands = shapely.union_all(polygons)
    assert max(shapely.intersection(islands, p).area for p in polys) <= 1e-9 * floes.area.max()
    assert 290 <= floes.n <= 300
    ocean = 200e3 * 100e3 - 762.5e6
    assert floes.area.sum() / ocean == pytest.approx(0.5, rel=0.01)
    assert floes.h.mean() == pytest.approx(1.0, abs=4 * 0.144 / np.sqrt(floes.n))
    assert 0.1 < floes.h.std() < 0.2
    assert np.all((floes.x >= 0) & (floes.x < 200e3) & (floes.y > 0) & (floes.y < 100e3))


@pytest.mark.mpi
def test_channel_driver_wraps_floes_across_the_seam_onto_the_islands(mpi_tmp_path, comm,
                                                                      capsys):
    """Subzero.jl's tutorial channel for 40 minutes, driven harder than the preset so
    that things happen within 950 steps (a current of 1 m/s at the walls, a 15 m/s
    wind, 1,000 floes at 80 %): the driver writes its files, floes cross the seam
    (their x wraps), floes touch an island, and the run on P ranks has the
    diagnostics of the one-rank run."""
    from mpi4py import MPI

    from pdem import cli, config, experiments

    channel = load_driver("channel")
    out = mpi_tmp_path / "ch.h5"
    sets = ["current.speed=1.0", "wind.speed=15", "domain.n_floes=1000",
            "domain.concentration=0.8", "contact.design_speed=1.0",
            "output.snapshot_interval=200", "time.diagnostics_interval=100"]
    argv = ["--t-end", "2400", "--output", str(out), "--quiet",
            *[a for s in sets for a in ("--set", s)]]
    assert channel.main(argv) == 0
    comm.Barrier()
    printed = capsys.readouterr().out
    for name in ("ch.h5", "ch_channel.png"):
        assert (mpi_tmp_path / name).stat().st_size > 0
    lx = 200e3
    x = pdem.open_output(out)["x"].values
    assert np.all((x >= 0) & (x < lx))  # positions kept wrapped
    crossed = channel.seam_crossings(x, lx)[-1]
    assert crossed.sum() >= 1
    records = cli.records_of(out)
    assert max(r["n_land_contacts"] for r in records) >= 1
    if comm.Get_rank() == 0:
        assert f"{int(np.count_nonzero(crossed))} floes crossed the seam" in printed
        assert "island contacts (n_land_contacts): at most" in printed
    # the same case on one rank: the same diagnostics, record by record
    cfg = config.apply_overrides(config.preset("channel"), [*sets, "time.t_end=2400"])
    reference = experiments.run(cli.repo_paths(cfg), comm=MPI.COMM_SELF)
    assert len(reference) == len(records)
    for ref, rec in zip(reference, records, strict=True):
        assert {k: rec[k] for k in ref} == ref
