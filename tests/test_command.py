"""The pdem command (python -m pdem), its messages through logging, the presets' data
files from an installed package, and the errors of an install that cannot run."""

import logging
import os
import shutil
import signal
import subprocess
import sys
import types
from pathlib import Path

import h5py
import numpy as np
import pytest

from pdem import cli, command, config, datafiles, installs, log, runs, stop

ROOT = Path(__file__).resolve().parents[1]


def pdem_cmd(args, cwd, env=None, timeout=300):
    """`python -m pdem ARGS` in `cwd` with the checkout's pdem (or env's PYTHONPATH)."""
    e = {**os.environ, "PYTHONPATH": str(ROOT), **(env or {})}
    e.pop("PDEM_DATA", None)
    return subprocess.run([sys.executable, "-m", "pdem", *map(str, args)], cwd=cwd, env=e,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def in_process():
    """command.main in this process: its stop-signal handlers are taken back after."""
    before = {sig: signal.getsignal(sig) for sig in stop.SIGNALS}
    yield command.main
    stop.restore(before)


@pytest.fixture(scope="module")
def collision_run(tmp_path_factory):
    """One tiny collision run from a directory outside the repository: (cwd, result)."""
    cwd = tmp_path_factory.mktemp("elsewhere")
    r = pdem_cmd(["run", "collision", "--t-end", "2", "--set", "contact.k_np=10",
                  "-o", "out/c.h5"], cwd)
    return cwd, r


def test_help_and_version():
    r = pdem_cmd(["--help"], ROOT)
    assert r.returncode == 0, r.stderr
    for word in ("run PRESET|EXPERIMENT|CONFIG.toml", "info FILE", "plot FILE", "movie",
                 "grid", "vtk", "--log-level"):
        assert word in r.stdout
    r = subprocess.run([sys.executable, "-m", "pdem.cli", "--version"], cwd=ROOT,
                       capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    from pdem import __version__

    assert (r.returncode, r.stdout.strip()) == (0, f"pdem {__version__}")


def test_run_from_elsewhere_writes_the_output_and_info_describes_it(collision_run):
    cwd, r = collision_run
    assert r.returncode == 0, r.stderr
    out = cwd / "out" / "c_knp10.h5"
    for name in ("c_knp10.h5", "c_fig5.png"):
        assert (cwd / "out" / name).stat().st_size > 0
        assert f"output written to {Path('out') / name}" in r.stdout
    assert "two-floe collision (paper §3.1):" in r.stdout
    assert not (ROOT / "out").exists()
    info = pdem_cmd(["info", out], cwd)
    assert info.returncode == 0, info.stderr
    lines = dict(line.split(None, 1) for line in info.stdout.splitlines()[1:])
    with h5py.File(out, "r") as h:
        n_snap = h["snapshot/time"].shape[0]
        run_id = h.attrs["run_id"]
    assert lines["floes"] == "2" and n_snap == 3  # t = 0, 1, 2 s
    assert lines["snapshots"] == "3, t = 0 ... 2 s"
    assert lines["run_id"] == run_id
    assert lines["groups"].startswith("diagnostics, floe")
    assert "pdem output (format pdem-output-1" in info.stdout.splitlines()[0]


def test_info_of_a_checkpoint_and_of_a_file_that_is_not_pdem(tmp_path, in_process, capsys):
    from pdem.experiments import run

    cfg = config.apply_overrides(config.preset("collision"), [
        "time.t_end=2", "output.checkpoint_interval=1"])
    run(cfg, output=tmp_path / "k.h5")
    from pdem.checkpoint import latest_checkpoint

    ck = latest_checkpoint(tmp_path / "k.h5")
    assert in_process(["info", str(ck)]) == 0
    text = capsys.readouterr().out
    assert "pdem checkpoint (pdem-checkpoint-" in text and "at t = 2 s, step" in text
    assert f"of output    {tmp_path / 'k.h5'}" in text
    (tmp_path / "plain.txt").write_text("x")
    assert in_process(["info", str(tmp_path / "plain.txt")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pdem info: error: ") and "not an HDF5" in err[0]


def test_plot_draws_the_snapshot_nearest_the_time(collision_run, in_process, capsys):
    cwd, r = collision_run
    assert r.returncode == 0, r.stderr
    png = cwd / "plot.png"
    assert in_process(["plot", str(cwd / "out" / "c_knp10.h5"), "-o", str(png),
                       "--time", "0.8"]) == 0
    assert png.stat().st_size > 0
    assert f"figure written to {png} (snapshot 1, t = 1 s)" in capsys.readouterr().out


def test_run_a_config_file_with_set(tmp_path, monkeypatch, in_process, capsys):
    """A TOML file with a preset key runs that preset's experiment; one without runs
    pdem.runs.case; --set applies over the file; the default output follows the stem."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "two.toml").write_text('preset = "collision"\n[time]\nt_end = 1.0\n')
    (tmp_path / "small.toml").write_text(
        "[domain]\nn_floes = 20\nsize = [10000.0, 10000.0]\n[time]\nt_end = 10.0\n"
        "[output]\nsnapshot_interval = 5.0\n")
    assert in_process(["run", "two.toml", "--set", "contact.k_np=10", "--quiet"]) == 0
    assert (tmp_path / "output" / "two_knp10.h5").exists()
    assert not (tmp_path / "output" / "two_knp500000.h5").exists()  # --set: one case
    capsys.readouterr()
    assert in_process(["run", "small.toml", "--set", "wind.kind=uniform", "--set",
                       "wind.speed=10", "--set", "time.land_on_schedule=true"]) == 0
    out = tmp_path / "output" / "small.h5"
    printed = capsys.readouterr().out
    assert f"output written to {Path('output') / 'small.h5'}" in printed
    assert "small: at t = 10 s:" in printed
    import pdem

    ds = pdem.open_output(out)
    assert ds.sizes["floe"] == 20 and list(ds["time"].values) == [0.0, 5.0, 10.0]
    cfg = config.loads(ds.attrs["config"])
    assert (cfg.wind.kind, cfg.wind.speed, cfg.domain.n_floes) == ("uniform", 10.0, 20)
    assert cfg.time.land_on_schedule
    assert np.hypot(ds["u"].values[-1], ds["v"].values[-1]).max() > 0  # the wind moved them


def test_unknown_preset_or_command_is_status_2_with_one_line(in_process, capsys):
    assert in_process(["run", "sheer"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pdem run: error: unknown preset")
    assert "'sheer'" in err[0] and "did you mean 'shear'?" in err[0]
    assert in_process(["run"]) == 2
    assert "which experiment?" in capsys.readouterr().err
    assert in_process(["run", "nothere.toml"]) == 2
    assert "nothere.toml: no such configuration file" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        in_process(["frobnicate"])
    assert exc.value.code == 2
    assert "invalid choice: 'frobnicate'" in capsys.readouterr().err
    # an experiment's own error (cli.parse): its program name, status 2
    with pytest.raises(SystemExit) as exc:
        in_process(["run", "shear", "--set", "ice.thicknes=2"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("shear: error: ") and "ice.thickness" in err[0]


def test_every_preset_has_an_experiment():
    assert set(runs.PRESET_RUNS) == set(config.PRESETS)
    for target in runs.targets():
        module, select = runs.experiment(target)
        assert callable(module.main) and module.__name__.startswith("pdem.runs.")
        if select:  # reanalysis_soft: the module's --preset choice
            assert select == ("--preset", target)


def test_movie_grid_vtk_go_to_their_modules_main(in_process, monkeypatch, capsys):
    seen = {}
    for cmd, name in command.DELEGATED.items():
        fake = types.SimpleNamespace(main=lambda argv, name=name: seen.setdefault(name, argv)
                                     and 0)
        monkeypatch.setitem(sys.modules, name, fake)
        assert in_process([cmd, "run.h5", "-o", "x"]) == 0
        assert seen[name] == ["run.h5", "-o", "x"]
    monkeypatch.setitem(sys.modules, "pdem.movie", None)  # a pdem without it
    assert in_process(["movie", "run.h5"]) == 2
    assert "pdem movie: error: this pdem has no pdem.movie module" in capsys.readouterr().err


# ---------------------------------------------------------------------- logging


def test_messages_go_through_the_pdem_logger(caplog):
    """A library call logs (logger pdem.cli) the line the drivers print; silenced by
    logging, it prints nothing."""
    rec = {"time": 100.0, "step": 42, "dt": 0.125}
    report = cli.progress_reporter("x", 50.0, False, lambda r: "fields")
    with caplog.at_level(logging.INFO, logger="pdem"):
        report(rec)
    (r,) = caplog.records
    assert r.name == "pdem.cli" and r.levelno == logging.INFO
    assert r.getMessage().startswith("[x] t =     100 s  step      42  dt 0.125 s  fields  wall")


def test_configure_prints_on_stdout_by_rank_and_never_touches_the_root_logger(capsys,
                                                                             monkeypatch):
    root_handlers = list(logging.getLogger().handlers)
    lib, speaker = logging.getLogger("pdem.experiments"), logging.getLogger("pdem.runs.shear")
    log.configure("INFO", rank=0)
    lib.info("library line")
    speaker.info("speaker line")
    assert capsys.readouterr().out == "library line\nspeaker line\n"
    log.configure("INFO", rank=1)  # other ranks: WARNING, and the speakers' own lines
    lib.info("hidden")
    lib.warning("a warning")
    speaker.info("group leader")
    assert capsys.readouterr().out == "a warning\ngroup leader\n"
    monkeypatch.setenv("PDEM_LOG_ALL_RANKS", "1")
    log.configure("INFO", rank=1)
    lib.info("shown")
    assert capsys.readouterr().out == "[rank 1] shown\n"
    monkeypatch.delenv("PDEM_LOG_ALL_RANKS")
    log.configure("WARNING", rank=0)
    speaker.info("quiet")
    assert capsys.readouterr().out == ""
    logging.disable(logging.CRITICAL)
    try:
        log.configure("INFO", rank=0)
        lib.warning("disabled")
        assert capsys.readouterr().out == ""
    finally:
        logging.disable(logging.NOTSET)
    assert logging.getLogger().handlers == root_handlers
    assert len(logging.getLogger("pdem").handlers) == 1  # configure replaces, never adds


def test_importing_pdem_configures_no_logging():
    code = ("import logging, pdem, pdem.simulation, pdem.experiments, pdem.cli, pdem.runs.shear;"
            "print(len(logging.getLogger().handlers), len(logging.getLogger('pdem').handlers),"
            " logging.getLogger('pdem').level)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["0", "0", "0"]


# ------------------------------------------------------------------- installs


def test_a_serial_h5py_on_several_ranks_says_how_to_get_the_mpi_build(monkeypatch, capsys):
    monkeypatch.setattr(h5py, "get_config", lambda: types.SimpleNamespace(mpi=False))
    installs.check_parallel_h5py(1, "one.h5")  # one rank: the serial h5py is enough
    value, status = cli.guarded(lambda: installs.check_parallel_h5py(2, "out/x.h5"), prog="p")
    assert (value, status) == (None, 2)
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith("p: error: writing out/x.h5 on 2 ranks needs h5py built with MPI")
    for cmd in ("make setup", "CC=mpicc HDF5_MPI=ON HDF5_DIR=",
                "pip install --force-reinstall --no-binary=h5py --no-build-isolation h5py",
                'conda install -c conda-forge "h5py=*=mpi_openmpi*"'):
        assert cmd in line


def test_environment_yml_has_every_dependency_and_the_mpi_h5py():
    """The conda route installs what pip would (pyproject's dependencies and test extra),
    with the MPI builds of h5py (conda-forge's mpi_openmpi)."""
    import re
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    wanted = [*project["dependencies"], *project["optional-dependencies"]["test"]]
    items = [line.strip()[2:].split("#")[0].strip()
             for line in (ROOT / "environment.yml").read_text().splitlines()
             if line.strip().startswith("- ")]
    have = {re.split(r"[<>=\s]", item)[0].lower() for item in items}
    assert {re.split(r"[<>=\s]", d)[0].lower() for d in wanted} <= have
    assert "h5py=*=mpi_openmpi*" in items and "openmpi" in items


def test_data_paths_are_found_in_order_and_a_missing_preset_file_says_what_to_do(
        tmp_path, monkeypatch):
    rel = "forcing/era5_wind_fram.nc"
    monkeypatch.chdir(tmp_path)
    cfg = config.preset("reanalysis")
    assert datafiles.resolve(cfg).wind.path == str(ROOT / rel)  # the checkout first
    assert datafiles.resolve(cfg, root=None).wind.path == str(datafiles.DATA_DIR / rel)
    assert (datafiles.DATA_DIR / rel).read_bytes() == (ROOT / rel).read_bytes()
    (tmp_path / "mine" / "forcing").mkdir(parents=True)
    (tmp_path / "mine" / rel).write_bytes(b"x")
    monkeypatch.setenv("PDEM_DATA", str(tmp_path / "mine"))
    assert datafiles.resolve(cfg).wind.path == str(tmp_path / "mine" / rel)
    (tmp_path / "forcing").mkdir()
    (tmp_path / rel).write_bytes(b"y")
    assert datafiles.resolve(cfg).wind.path == rel  # the working directory wins
    monkeypatch.setattr(datafiles, "DATA_DIR", tmp_path / "none")
    monkeypatch.delenv("PDEM_DATA")
    fram = config.preset("fram_strait")
    with pytest.raises(config.ConfigError, match=r"wind.path = 'forcing/era5_wind_fram_wide"
                       r"\.nc': pdem's copy of this preset file is missing .*reinstall pdem"):
        datafiles.resolve(fram, root=None, strict=True)
    assert datafiles.resolve(fram, root=None) == fram  # not strict: left as it is


def test_pip_install_carries_the_experiments_and_their_data(tmp_path):
    """pip install (no deps, no network) of a copy of the repository's package files;
    from a directory outside it, with only the installed package on the path, the
    command runs, the presets find their forcing and land files in the package, and the
    files read."""
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    shutil.copytree(ROOT / "pdem", src / "pdem", symlinks=True,
                    ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    for folder in ("forcing", "land"):  # what the package data's symbolic links point to
        shutil.copytree(ROOT / folder, src / folder,
                        ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    target = tmp_path / "site"
    pip = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-index",
                          "--no-build-isolation", "--disable-pip-version-check", "-q",
                          "--target", str(target), str(src)], capture_output=True, text=True,
                         timeout=300)
    assert pip.returncode == 0, pip.stderr
    data = target / "pdem" / "data"
    for rel in sorted(datafiles.preset_files()):
        f = data / rel
        assert f.is_file() and not f.is_symlink(), rel
        assert f.read_bytes() == (ROOT / rel).read_bytes(), rel
    away = tmp_path / "away"
    away.mkdir()
    env = {"PYTHONPATH": str(target)}
    script = subprocess.run([str(target / "bin" / "pdem"), "--version"], cwd=away,
                            env={**os.environ, **env}, capture_output=True, text=True,
                            timeout=120)  # the console script of [project.scripts]
    assert script.returncode == 0 and script.stdout.startswith("pdem "), script.stderr
    r = pdem_cmd(["run", "fram_strait", "--print-config"], away, env=env)
    assert r.returncode == 0, r.stderr
    cfg = config.loads(r.stdout)
    assert cfg.wind.path == str(data / "forcing/era5_wind_fram_wide.nc")
    assert cfg.land.path == str(data / "land/fram_strait_gshhs_i.geojson")
    code = ("import pdem, xarray; from pdem import cases, config, datafiles;"
            "cfg = datafiles.resolve(config.preset('reanalysis'), strict=True);"
            "print(pdem.__file__); print(cfg.wind.path);"
            "print(xarray.open_dataset(cfg.wind.path)['u10'].shape);"
            "c = datafiles.resolve(config.preset('fram_strait'), strict=True);"
            "print(cases.land_polygons(c)[1]['polygons'])")
    e = {**os.environ, **env}
    e.pop("PDEM_DATA", None)
    r = subprocess.run([sys.executable, "-c", code], cwd=away, env=e, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    where, wind, shape, pieces = r.stdout.split("\n")[:4]
    assert Path(where) == target / "pdem" / "__init__.py"  # not the checkout's
    assert wind == str(data / "forcing/era5_wind_fram.nc")
    assert shape == "(48, 41, 161)" and int(pieces) > 50
    r = pdem_cmd(["run", "reanalysis", "--set", "current.path=gone.nc", "--print-config"],
                 away, env=env)
    assert r.returncode == 2 and "current.path = 'gone.nc': no such file" in r.stderr


# --------------------------------------------------------------- the schedule


def small_field(*sets):
    return config.apply_overrides(config.Config(), [
        "domain.n_floes=20", "domain.size=[10e3,10e3]", "wind.kind=uniform", "wind.speed=10",
        "time.diagnostics_interval=2.5", "output.snapshot_interval=5", *sets])


def test_land_on_schedule_records_exactly_every_interval_and_restarts_bit_for_bit(tmp_path):
    """time.land_on_schedule (the default of a new configuration; the presets keep it
    off): the step before a due time is shortened onto it, so the
    snapshots and records lie at 0, 5, 10 ... s (off: at the first step after); the
    steps around a landing grow back at once (twice the unshortened step); a restart
    from a checkpoint gives the records of the uninterrupted run, bit for bit."""
    import pdem
    from pdem.experiments import run

    assert config.Config().time.land_on_schedule
    assert not any(config.preset(n).time.land_on_schedule for n in config.PRESETS)
    off = run(small_field("time.t_end=10", "time.land_on_schedule=false"),
              output=tmp_path / "off.h5")
    on = run(small_field("time.t_end=20"), output=tmp_path / "on.h5")
    t_off = pdem.open_output(tmp_path / "off.h5")["time"].values
    assert not np.all(t_off == np.arange(0.0, 10.1, 5.0))  # off: off the schedule
    t_on = pdem.open_output(tmp_path / "on.h5")["time"].values
    np.testing.assert_array_equal(t_on, np.arange(0.0, 20.1, 5.0))
    assert [r["time"] for r in on] == list(np.arange(0.0, 20.1, 2.5))
    # away from the landings the run takes the steps of the run without them: the step
    # after a landing is bounded by twice the step it would have taken, not the short one
    steps_on, steps_off = on[4]["step"], off[-1]["step"]
    assert steps_off <= steps_on <= steps_off + 4 + 2  # one short step per landing (+-)
    cut = run(small_field("time.t_end=20", "time.land_on_schedule=true",
                          "output.checkpoint_interval=7"), output=tmp_path / "cut.h5")
    assert cut == on  # checkpoints change nothing
    from pdem.checkpoint import _checkpoints

    first = _checkpoints(tmp_path / "cut.h5")[0]
    again = run(small_field("time.t_end=20", "time.land_on_schedule=true"),
                output=tmp_path / "cut.h5", restart=first)
    assert again == on


# ---------------------------------------------------------------------------- MPI


@pytest.mark.mpi
def test_pdem_run_on_every_rank_writes_one_decomposed_run(mpi_tmp_path, comm, in_process):
    """`mpirun -n P pdem run collision` (the command in process on every rank): one
    output, written by P ranks, with the diagnostics of the one-rank run."""
    from mpi4py import MPI

    from pdem.experiments import run

    out = mpi_tmp_path / "c.h5"
    args = ["run", "collision", "--t-end", "2", "--set", "contact.k_np=10", "--quiet",
            "-o", str(out)]
    assert in_process(args) == 0
    comm.Barrier()
    path = mpi_tmp_path / "c_knp10.h5"
    with h5py.File(path, "r") as h:
        assert int(h.attrs["n_ranks"]) == comm.Get_size()
    ref = run(config.apply_overrides(config.preset("collision"), [
        "time.t_end=2", "contact.k_np=10"]), comm=MPI.COMM_SELF)
    assert cli.records_of(path) == ref


@pytest.mark.mpi
def test_a_simulation_without_a_communicator_on_several_ranks_stops(comm):
    """Never N copies of the basin on N ranks: without comm a Simulation on a job of
    several ranks stops with a message naming the way to run decomposed; comm=COMM_SELF
    (copies on purpose) and one rank run."""
    from mpi4py import MPI

    from pdem import cases
    from pdem.simulation import CopiesOnRanksError, Simulation

    cfg = config.preset("collision")
    if comm.Get_size() > 1:
        with pytest.raises(CopiesOnRanksError, match=r"comm=MPI.COMM_WORLD"):
            Simulation(cases.initial_floes(cfg), cfg)
        from pdem.experiments import run

        with pytest.raises(CopiesOnRanksError, match=r"pdem.experiments.run without"):
            run(cfg)
    else:
        Simulation(cases.initial_floes(cfg), cfg)
    Simulation(cases.initial_floes(cfg), cfg, comm=MPI.COMM_SELF)
