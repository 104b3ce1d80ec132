"""Checkpoint and restart: a continued run equals an uninterrupted one, bit for bit."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

import pdem
from pdem import config
from pdem.checkpoint import (
    EXIT_CHECKPOINTED,
    CheckpointError,
    _checkpoints,
    latest_checkpoint,
    read_checkpoint,
)
from pdem.experiments import run

ROOT = Path(__file__).resolve().parents[1]
STATE = ("x", "y", "theta", "u", "v", "omega")


def small_shear(*sets):
    """A 100-floe frozen cover that fractures and ridges within 100 s."""
    return config.apply_overrides(config.preset("shear"), [
        "domain.n_floes=100", "domain.size=[30e3,30e3]", "bond.sigma_n=3e3",
        "output.snapshot_interval=20", "time.diagnostics_interval=5", *sets])


def assert_same_output(a, b):
    """Snapshots, diagnostics and tables of two output files are bitwise equal (also
    the sums over ranks, such as energies: they are exact, pdem.diagnostics)."""
    da, db = pdem.open_output(a), pdem.open_output(b)
    np.testing.assert_array_equal(da["time"].values, db["time"].values)
    for k in STATE:
        np.testing.assert_array_equal(da[k].values, db[k].values)
    ga, gb = pdem.open_diagnostics(a), pdem.open_diagnostics(b)
    assert set(ga.data_vars) == set(gb.data_vars)
    for k in ga.data_vars:
        np.testing.assert_array_equal(ga[k].values, gb[k].values, err_msg=k)
    for name in ("ridge", "broken_bond"):
        ta, tb = pdem.open_table(a, name), pdem.open_table(b, name)
        for k in ta.variables:
            np.testing.assert_array_equal(ta[k].values, tb[k].values, err_msg=f"{name}/{k}")


def test_a_restarted_run_continues_bit_for_bit(tmp_path):
    ref = tmp_path / "ref.h5"
    records = run(small_shear("time.t_end=120"), output=ref)
    assert records[-1]["n_broken_bonds"] > 0 and records[-1]["n_contacts"] > 0
    out = tmp_path / "run.h5"
    run(small_shear("time.t_end=80", "output.checkpoint_interval=30"), output=out)
    first = _checkpoints(out)[0]  # written at the first step boundary after 30 s
    ck = read_checkpoint(first)
    assert 30.0 <= ck.time < 31.0 and not ck.faulty
    assert len(ck.tables["bond_state"]["key_a"]) > 0
    continued = run(small_shear("time.t_end=120"), output=out, restart=first)
    assert_same_output(ref, out)
    assert continued[-1] == records[-1]  # the diagnostics the driver sees, too
    assert len(continued) == len(records)  # earlier records come from the file


def test_checkpoints_keep_the_last_k_and_latest_finds_the_newest(tmp_path):
    out = tmp_path / "k.h5"
    run(small_shear("time.t_end=60", "output.checkpoint_interval=10",
                    "output.checkpoint_keep=2"), output=out)
    kept = _checkpoints(out)
    assert len(kept) == 2 and latest_checkpoint(out) == kept[-1]
    assert read_checkpoint(kept[-1]).time > read_checkpoint(kept[0]).time
    assert not list(tmp_path.glob("*.partial"))
    with pytest.raises(CheckpointError, match="no checkpoint"):
        latest_checkpoint(tmp_path / "other.h5")


def test_a_restart_refuses_other_files_and_other_parameters(tmp_path):
    out = tmp_path / "r.h5"
    run(small_shear("time.t_end=30", "output.checkpoint_interval=10"), output=out)
    with pytest.raises(CheckpointError, match="not a pdem checkpoint"):
        read_checkpoint(out)  # the output file is not a checkpoint
    ck = latest_checkpoint(out)
    with h5py.File(ck, "r+") as h:
        h.attrs["checkpoint_format"] = "pdem-checkpoint-0"
    with pytest.raises(CheckpointError, match="pdem-checkpoint-0"):
        read_checkpoint(ck)
    first = _checkpoints(out)[0]
    with pytest.raises(CheckpointError, match=r"bond\.sigma_n"):
        run(small_shear("time.t_end=60", "bond.sigma_n=5e3"), output=out, restart=first)


def _driver(args, **kw):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, str(ROOT / "drivers" / "shear.py"), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=env, cwd=ROOT, **kw)


DRIVER_SETS = ["--set", "domain.n_floes=100", "--set", "domain.size=[30e3,30e3]",
               "--set", "bond.sigma_n=3e3", "--set", "output.snapshot_interval=20"]


@pytest.mark.timed
def test_sigterm_checkpoints_exits_75_and_the_restart_has_the_same_bits(tmp_path):
    ref = tmp_path / "ref.h5"
    p = _driver(["--t-end", "150", "--output", str(ref), *DRIVER_SETS, "--quiet"])
    assert p.wait(timeout=300) == 0, p.stdout.read()
    out = tmp_path / "s.h5"
    p = _driver(["--t-end", "150", "--output", str(out), *DRIVER_SETS, "--set",
                 "time.output_interval=1"])  # no checkpoint interval: on the signal only
    # wait until it steps (a progress line), then ask it to stop, as Slurm does
    deadline = time.time() + 240
    seen = ""
    while time.time() < deadline:
        line = p.stdout.readline()
        seen += line
        if "] t =" in line and "t =       0 s" not in line:
            break
    else:
        pytest.fail(f"the driver never stepped: {seen}")
    p.send_signal(signal.SIGTERM)
    rest, _ = p.communicate(timeout=240)
    assert p.returncode == EXIT_CHECKPOINTED, seen + rest
    assert "--restart latest" in rest
    ck = latest_checkpoint(out)
    assert 0.0 < read_checkpoint(ck).time < 150.0
    assert (tmp_path / "s.h5.partial").exists() and not out.exists()
    p = _driver(["--t-end", "150", "--output", str(out), *DRIVER_SETS, "--quiet",
                 "--restart", "latest"])
    assert p.wait(timeout=300) == 0, p.stdout.read()
    assert_same_output(ref, out)


@pytest.mark.mpi
def test_restart_on_another_number_of_ranks_has_the_same_bits(comm, mpi_tmp_path):
    """2 ranks then 1, and 1 then 2: both equal the uninterrupted 1-rank run."""
    from mpi4py import MPI

    rank = comm.Get_rank()
    ref = mpi_tmp_path / f"ref{rank}.h5"
    run(small_shear("time.t_end=100"), output=ref, comm=MPI.COMM_SELF)
    # P ranks, then one
    out = mpi_tmp_path / "p_then_1.h5"
    run(small_shear("time.t_end=70", "output.checkpoint_interval=35"), output=out, comm=comm)
    comm.Barrier()
    if rank == 0:
        run(small_shear("time.t_end=100"), output=out, comm=MPI.COMM_SELF,
            restart=_checkpoints(out)[0])
        assert_same_output(ref, out)
    comm.Barrier()
    # one, then P ranks
    out = mpi_tmp_path / "1_then_p.h5"
    if rank == 0:
        run(small_shear("time.t_end=70", "output.checkpoint_interval=35"), output=out,
            comm=MPI.COMM_SELF)
    comm.Barrier()
    first = comm.bcast(_checkpoints(out)[0] if rank == 0 else None, root=0)
    run(small_shear("time.t_end=100"), output=out, comm=comm, restart=first)
    comm.Barrier()
    assert_same_output(ref, out)


def _mpirun_driver(args):
    cmd = ["mpirun", "--allow-run-as-root", "--oversubscribe", "-n", "2", sys.executable,
           "-m", "mpi4py", str(ROOT / "drivers" / "shear.py"), *args]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            cwd=ROOT, env=dict(os.environ, PYTHONUNBUFFERED="1"),
                            start_new_session=True)


@pytest.mark.timed
def test_sigkill_of_a_2_rank_run_at_random_moments_never_loses_the_last_checkpoint(tmp_path):
    """Kill the whole job (SIGKILL, no warning) while it writes a checkpoint every 2 model
    seconds (every ~20 steps), five times, each time just after a new checkpoint
    appeared, i.e. at a random moment of the next ones; restart from the newest
    surviving checkpoint: every surviving checkpoint reads, and the run finally equals
    an uninterrupted one."""
    import random

    sets = [*DRIVER_SETS, "--quiet", "--t-end", "160"]
    ref = tmp_path / "ref.h5"
    p = _mpirun_driver(["--output", str(ref), *sets])
    assert p.wait(timeout=300) == 0, p.stdout.read()
    out = tmp_path / "k.h5"
    often = ["--set", "output.checkpoint_interval=2", "--set", "output.checkpoint_keep=2"]
    rng = random.Random(5)
    kills = 0
    while True:
        before = [c.name for c in _checkpoints(out)]
        restart = ["--restart", "latest"] if before else ["--overwrite"]
        p = _mpirun_driver(["--output", str(out), *sets, *often, *restart])
        if kills == 5:
            assert p.wait(timeout=300) == 0, p.stdout.read()
            break
        deadline = time.time() + 120
        while p.poll() is None and time.time() < deadline:
            now = [c.name for c in _checkpoints(out)]
            if now and (not before or now[-1] > before[-1]):
                break  # it is stepping and checkpointing
            time.sleep(0.01)
        time.sleep(rng.uniform(0.0, 0.15))
        assert p.poll() is None, "the run ended before it could be killed: " + p.stdout.read()
        os.killpg(p.pid, signal.SIGKILL)
        p.wait(timeout=60)
        kills += 1
        for ck in _checkpoints(out):  # every complete checkpoint survives intact
            read_checkpoint(ck)
    # a restart decomposes afresh; the output is still the same bits (exact sums)
    assert_same_output(ref, out)


def test_an_output_file_of_another_format_version_is_refused(tmp_path):
    out = tmp_path / "v.h5"
    run(small_shear("time.t_end=10"), output=out)
    pdem.open_output(out)
    with h5py.File(out, "r+") as h:
        h.attrs["format"] = "pdem-output-99"
    with pytest.raises(ValueError, match="pdem-output-99"):
        pdem.open_output(out)
    with pytest.raises(ValueError, match="pdem-output-99"):
        pdem.open_diagnostics(out)


def test_a_step_too_large_for_the_stiffness_stops_with_a_faulty_checkpoint(tmp_path):
    from pdem.simulation import NumericalFaultError

    out = tmp_path / "f.h5"
    # allow_unstable_dt: past the step-bound check, to the state's own fault checks
    cfg = small_shear("time.t_end=2000", "time.dt=40", "output.checkpoint_interval=1000",
                      "time.allow_unstable_dt=true")
    with pytest.warns(RuntimeWarning, match="exceeds the stability bound"), \
            pytest.raises(NumericalFaultError) as err:
        run(cfg, output=out)
    msg = str(err.value)
    assert msg.startswith("numerical fault at step ")
    assert "floe gid" in msg and "exceeds the critical step" in msg
    assert "unset time.dt" in msg
    faulty = list(tmp_path.glob("f.ckpt-*.faulty.h5"))
    assert len(faulty) == 1 and str(faulty[0]) in msg
    assert read_checkpoint(faulty[0]).faulty
    assert not _checkpoints(out)  # a faulty checkpoint is never "latest"


def test_floes_overlapping_beyond_the_bound_stop_the_run():
    from pdem import cases
    from pdem.simulation import NumericalFaultError, Simulation

    cfg = small_shear("bond.enabled=false", "time.fault_overlap_fraction=0.01")
    floes = cases.initial_floes(cfg)
    floes.x[1] = floes.x[0] + 0.5 * floes.radius[0]  # push floe 1 deep into floe 0
    floes.y[1] = floes.y[0]
    sim = Simulation(floes, cfg, walls=cases.basin_walls(cfg))
    with pytest.raises(NumericalFaultError, match="smaller floe's area"):
        sim.step()


def test_checkpoints_every_n_steps(tmp_path):
    out = tmp_path / "n.h5"
    run(small_shear("time.t_end=20", "output.checkpoint_steps=50",
                    "output.checkpoint_keep=0"), output=out)
    steps = [read_checkpoint(c).iteration for c in _checkpoints(out)]
    assert steps and all(s % 50 == 0 for s in steps)
    assert steps == list(range(50, 50 * len(steps) + 1, 50))


def test_the_ridge_table_and_sums_refer_to_the_force_step_not_to_later_table_changes():
    """A migration merges rows into the pair tables after the forces of a step; the
    ridge table and the diagnostics of that step must not change with it."""
    from pdem import cases
    from pdem.simulation import Simulation

    cfg = config.preset("collision")  # two floes that ridge from the first second
    sim = Simulation(cases.initial_floes(cfg), cfg, walls=cases.basin_walls(cfg))
    sim.run(5.0, progress=False)
    before, record = sim.ridge_table(), sim.diagnostics()
    assert len(before["gid_a"]) > 0, "no ridges: the test does not exercise the table"
    t = sim.mechanics.pairs  # an immigrant's fresh contact, sorted in first
    state = np.vstack([np.zeros((1, t.state.shape[1])), t.state[: t.n]])
    t.load(np.concatenate([[-2], t.key_a[: t.n]]), np.concatenate([[-1], t.key_b[: t.n]]),
           state)
    after = sim.ridge_table()
    for k in before:
        np.testing.assert_array_equal(before[k], after[k], err_msg=k)
    assert sim.diagnostics() == record


def test_a_floe_deep_in_a_wall_stops_the_run_naming_the_wall():
    from pdem import cases
    from pdem.simulation import NumericalFaultError, Simulation

    cfg = small_shear("bond.enabled=false", "time.fault_overlap_fraction=0.2")
    floes = cases.initial_floes(cfg)
    i = int(np.argmin(floes.x))  # the leftmost floe, centred on the left wall's line
    floes.x[i] = 0.0
    sim = Simulation(floes, cfg, walls=cases.basin_walls(cfg))
    with pytest.raises(NumericalFaultError, match=rf"floe {int(floes.gid[i])} overlaps wall"):
        sim.step()
