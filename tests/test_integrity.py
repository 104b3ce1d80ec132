"""No data lost, no silent garbage (issue 14): each test fails on the code before it.

1. A run owns its checkpoints (run ids): a fresh ``--overwrite`` run never deletes or
   continues an older run's checkpoints, and ``--restart latest`` never shortens a
   complete output.
2. One writer per output (a lock taken before anything is touched).
3. A fixed ``time.dt`` above the stability bound stops the run (or is counted).
4. Exit status 75 after a signal: collision.py, and mpirun signalled through
   tools/pdemrun (or sent SIGUSR1).
5. Bad input ends in one line and status 2 (3 for a numerical fault), on 2 ranks.
7. The state at t_end is always written.  8. A restart writes no redundant checkpoint.
9. Messages: the drag on thin ice, a second signal.  10. A signal before the first step.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

import pdem
from pdem import config, stop
from pdem.checkpoint import (
    EXIT_CHECKPOINTED,
    CheckpointError,
    RunInterrupted,
    _checkpoints,
    latest_checkpoint,
    read_checkpoint,
)
from pdem.experiments import run
from pdem.runfiles import OutputBusyError, OutputLock, run_id_of
from pdem.simulation import NumericalFaultError, UnstableStepError

ROOT = Path(__file__).resolve().parents[1]
MPIRUN = shutil.which("mpirun")
needs_mpirun = pytest.mark.skipif(MPIRUN is None, reason="needs mpirun")
SMALL = ["domain.n_floes=100", "domain.size=[30e3,30e3]", "bond.sigma_n=3e3",
         "output.snapshot_interval=20", "time.diagnostics_interval=5"]
SMALL_ARGS = [a for s in SMALL for a in ("--set", s)]


def small_shear(*sets):
    """A 100-floe frozen cover that fractures and ridges within 100 s."""
    return config.apply_overrides(config.preset("shear"), [*SMALL, *sets])


def snapshot_times(path) -> np.ndarray:
    with h5py.File(path, "r", locking=False) as h:
        return h["snapshot/time"][...]


def _env():
    env = {k: v for k, v in os.environ.items() if not k.startswith(("OMPI_", "PMIX_", "PMI_"))}
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _driver_cmd(driver, args, ranks=1):
    py = [sys.executable, "-m", "mpi4py", str(ROOT / "drivers" / f"{driver}.py"), *args]
    if ranks == 1:
        return py
    return [MPIRUN, "--allow-run-as-root", "--oversubscribe", "-n", str(ranks), *py]


def _run_driver(driver, args, ranks=1, timeout=240, prefix=()):
    r = subprocess.run([*prefix, *_driver_cmd(driver, args, ranks)], capture_output=True,
                       text=True, timeout=timeout, cwd=ROOT, env=_env(), start_new_session=True)
    return r.returncode, r.stdout, r.stderr


def _catches_sigterm(pid: int) -> bool:
    """Whether the process has a handler for SIGTERM (SigCgt of /proc/<pid>/status)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    mask = next(int(line.split()[1], 16) for line in status.splitlines()
                if line.startswith("SigCgt:"))
    return bool(mask >> (signal.SIGTERM - 1) & 1)


def _wait_for_line(p, what, timeout=120):
    seen, deadline = "", time.time() + timeout
    while time.time() < deadline:
        line = p.stdout.readline()
        if not line and p.poll() is not None:
            break
        seen += line
        if what(line):
            return seen
    pytest.fail(f"never saw the line waited for: {seen}")


# ================================================================= 1. run ownership

def test_a_fresh_overwrite_run_never_takes_or_deletes_an_older_runs_checkpoints(tmp_path):
    out = tmp_path / "a.h5"
    run(small_shear("time.t_end=60", "output.checkpoint_interval=20",
                    "output.checkpoint_keep=0"), output=out)
    old = _checkpoints(out)
    old_id = run_id_of(out)
    assert len(old) == 3 and {run_id_of(p) for p in old} == {old_id}

    newer = small_shear("time.t_end=60", "output.checkpoint_interval=20",
                        "output.checkpoint_keep=0", "output.snapshot_interval=5")
    sent = []

    def stop_at_25(rec):
        if rec["time"] >= 25 and not sent:
            sent.append(os.kill(os.getpid(), signal.SIGTERM))

    with pytest.raises(RunInterrupted) as stopped:
        run(newer, output=out, overwrite=True, on_record=stop_at_25)
    new_id = run_id_of(out.with_name("a.h5.partial"))
    assert new_id and new_id != old_id
    # the older run's complete output and all its checkpoints are still there
    assert snapshot_times(out)[-1] == 60.0 and all(p.exists() for p in old)
    # latest is the new run's, not the old run's newest (step 3 of 3 at t = 60)
    assert latest_checkpoint(out) == stopped.value.path
    assert run_id_of(latest_checkpoint(out)) == new_id
    assert 25.0 <= read_checkpoint(latest_checkpoint(out)).time < 30.0

    run(newer, output=out, restart="latest")
    # the new run's cadence to its end (snapshots fall on the first step past each 5 s)
    np.testing.assert_allclose(snapshot_times(out), np.arange(0.0, 61.0, 5.0), atol=0.5)
    assert run_id_of(out) == new_id
    left = list(tmp_path.glob("a.ckpt-*.h5"))
    assert left and {run_id_of(p) for p in left} == {new_id}  # the replaced run's are gone


def test_a_fresh_run_refuses_an_interrupted_output_and_orphan_checkpoints(tmp_path):
    out = tmp_path / "b.h5"
    run(small_shear("time.t_end=20", "output.checkpoint_interval=10"), output=out)
    out.rename(tmp_path / "moved.h5")  # the output is gone, its checkpoints are not
    with pytest.raises(FileExistsError, match=r"checkpoint.*earlier run.*--overwrite"):
        run(small_shear("time.t_end=20"), output=out)
    with pytest.raises(CheckpointError, match="no output to continue"):
        latest_checkpoint(out)
    (tmp_path / "b.h5.partial").write_bytes(b"an interrupted run")
    with pytest.raises(FileExistsError, match=r"interrupted run.*--restart latest"):
        run(small_shear("time.t_end=20"), output=out)
    assert (tmp_path / "b.h5.partial").read_bytes() == b"an interrupted run"


def test_a_restart_never_shortens_a_complete_output_nor_runs_backwards(tmp_path):
    out = tmp_path / "c.h5"
    run(small_shear("time.t_end=40", "output.checkpoint_interval=15",
                    "output.checkpoint_keep=0"), output=out)
    first = _checkpoints(out)[0]
    before = out.read_bytes()
    with pytest.raises(CheckpointError, match="would shorten it"):
        run(small_shear("time.t_end=30"), output=out, restart=first)
    with pytest.raises(CheckpointError, match="before the time of the checkpoint"):
        run(small_shear("time.t_end=10"), output=out, restart="latest")
    assert out.read_bytes() == before


def test_a_restart_into_another_output_is_refused_naming_the_right_one(tmp_path):
    out = tmp_path / "d.h5"
    run(small_shear("time.t_end=20", "output.checkpoint_interval=10"), output=out)
    ck = latest_checkpoint(out)
    with pytest.raises(CheckpointError, match=rf"--output {out}"):
        run(small_shear("time.t_end=30"), output=tmp_path / "elsewhere.h5", restart=ck)
    run(small_shear("time.t_end=20", "output.checkpoint_interval=10"),
        output=tmp_path / "e.h5")
    with pytest.raises(CheckpointError, match="written by another run"):
        run(small_shear("time.t_end=30"), output=tmp_path / "e.h5", restart=ck)


# ====================================================================== 2. the lock

def test_a_second_writer_stops_before_touching_the_first_ones_files(tmp_path):
    out = tmp_path / "s.h5"
    partial = tmp_path / "s.h5.partial"
    partial.write_bytes(b"the first run's data")
    holder = OutputLock(out)
    holder.acquire("first")
    try:
        with pytest.raises(OutputBusyError, match=rf"another run \(pid {os.getpid()} on host"):
            run(small_shear("time.t_end=10"), output=out, overwrite=True)
        assert partial.read_bytes() == b"the first run's data" and not out.exists()
        info = json.loads((tmp_path / "s.h5.lock").read_text())
        assert info["run_id"] == "first"
    finally:
        holder.release()
    run(small_shear("time.t_end=10"), output=out, overwrite=True)
    assert pdem.open_output(out)["time"].values[-1] == 10.0
    assert not (tmp_path / "s.h5.lock").exists()


def test_the_lock_of_a_killed_holder_is_free_and_a_live_one_is_named(tmp_path):
    out = tmp_path / "k.h5"
    code = ("import sys, time; from pdem.runfiles import OutputLock; "
            "l = OutputLock(sys.argv[1]); l.acquire('held'); print('locked', flush=True); "
            "time.sleep(600)")
    p = subprocess.Popen([sys.executable, "-c", code, str(out)], stdout=subprocess.PIPE,
                         text=True, cwd=ROOT)
    try:
        assert p.stdout.readline().strip() == "locked"
        status, _, err = _run_driver("shear", ["--t-end", "10", "--output", str(out),
                                               *SMALL_ARGS], ranks=2 if MPIRUN else 1)
        assert status == 2, err
        lines = err.strip().splitlines()
        assert lines[0].startswith(f"shear: error: {out} is being written by another run "
                                   f"(pid {p.pid} on host"), err
        assert not (tmp_path / "k.h5.partial").exists()
    finally:
        p.kill()
        p.wait()
    lock = OutputLock(out)  # a SIGKILL leaves the file but frees the lock
    lock.acquire()
    lock.release()


# ========================================================= 3. fixed step above the bound

def test_a_fixed_step_above_the_stability_bound_stops_naming_the_bound_and_the_pair():
    # the energy law's stiff cubic contact (contact.elastic), whose bound is ms
    cfg = config.apply_overrides(config.preset("collision"), [
        "contact.elastic=energy", "time.t_end=2", "time.dt=0.05"])
    with pytest.raises(UnstableStepError) as err:
        run(cfg)
    msg = str(err.value)
    # the squares touch from the second step on (they start a step's travel apart)
    assert msg.startswith("numerical fault at step 2 (t = 0.05 s): unstable time step")
    assert "time.dt = 0.05 s exceeds the stability bound" in msg
    assert "the contact between floes 0 and 1" in msg
    bound = float(msg.split("stability bound ")[1].split(" s")[0])
    assert 0.0 < bound < 0.05


def test_a_fixed_step_below_the_bound_runs_and_allow_unstable_dt_counts_the_steps():
    base = config.apply_overrides(config.preset("collision"), ["contact.elastic=energy",
                                                                "time.t_end=1"])
    ok = run(config.apply_overrides(base, ["time.dt=0.001"]))
    assert ok[-1]["n_unstable_steps"] == 0 and ok[-1]["time"] == 1.0
    allowed = config.apply_overrides(base, ["time.dt=0.02", "time.allow_unstable_dt=true"])
    with pytest.warns(RuntimeWarning, match="exceeds the stability bound"):
        rec = run(allowed)
    assert rec[-1]["step"] == 50
    assert rec[-1]["n_unstable_steps"] == 49  # every step in contact: all but the first


def test_the_issue_s_fixed_steps_stop_the_shear_case_with_status_3(tmp_path):
    status, _, err = _run_driver("shear", ["--t-end", "300", "--quiet", "--set",
                                           "domain.n_floes=200", "--set", "time.dt=1.0",
                                           "--output", str(tmp_path / "dt.h5")])
    assert status == 3, err
    assert err.count("numerical fault") == 1 and "exceeds the stability bound" in err
    faulty = list(tmp_path.glob("dt.ckpt-*.faulty.h5"))
    assert len(faulty) == 1 and str(faulty[0]) in err


@pytest.mark.mpi
def test_a_fixed_step_above_the_bound_stops_every_rank_alike(comm):
    cfg = small_shear("time.t_end=20", "time.dt=1.0")
    with pytest.raises(UnstableStepError) as err:
        run(cfg, comm=comm)
    messages = comm.allgather(str(err.value))
    assert all(m == messages[0] for m in messages)
    assert "the bond between floes" in messages[0]
    allowed = config.apply_overrides(cfg, ["time.allow_unstable_dt=true"])
    with pytest.warns(RuntimeWarning) if comm.Get_rank() == 0 else _no_warning():
        rec = run(allowed, comm=comm)  # warned once by rank 0, no rank left waiting
    assert rec[-1]["n_unstable_steps"] == rec[-1]["step"] == 20


class _no_warning:
    def __enter__(self):
        import warnings

        self._c = warnings.catch_warnings()
        self._c.__enter__()
        warnings.simplefilter("ignore")

    def __exit__(self, *exc):
        self._c.__exit__(*exc)


# =============================================================== 4. exit status 75

@pytest.mark.timed
def test_collision_stopped_by_ctrl_c_exits_75_and_continues(tmp_path):
    out = tmp_path / "c.h5"
    args = ["--output", str(out), "--set", "contact.k_np=10", "--t-end", "60",
            "--set", "time.output_interval=1"]
    p = subprocess.Popen(_driver_cmd("collision", args), stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, cwd=ROOT, env=_env())
    seen = _wait_for_line(p, lambda s: "] t =" in s and "t =       0 s" not in s)
    p.send_signal(signal.SIGINT)
    rest, _ = p.communicate(timeout=120)
    assert p.returncode == EXIT_CHECKPOINTED, seen + rest
    assert "Traceback" not in rest and "--restart latest" in rest
    status, _, err = _run_driver("collision", [*args, "--quiet", "--restart", "latest"])
    assert status == 0, err
    assert pdem.open_diagnostics(tmp_path / "c_knp10.h5")["time"].values[-1] == 60.0


def _sigint_as_in_a_terminal():
    """SIGINT at its default in the launcher, as in a terminal, also when pytest itself was
    started in the background (which ignores SIGINT: a bash script such as pdemrun
    cannot trap a signal ignored when it starts)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.timed
@needs_mpirun
@pytest.mark.parametrize("how", ["pdemrun-TERM", "pdemrun-INT", "mpirun-USR1"])
def test_signalling_the_launcher_gives_status_75_after_a_complete_checkpoint(tmp_path, how):
    out = tmp_path / "m.h5"
    args = ["--output", str(out), "--t-end", "400", *SMALL_ARGS,
            "--set", "time.output_interval=1"]
    cmd = _driver_cmd("shear", args, ranks=2)
    env = _env()
    if how.startswith("pdemrun"):
        env["MPIRUN"] = f"{MPIRUN} --allow-run-as-root --oversubscribe"
        cmd = [str(ROOT / "tools" / "pdemrun"), *cmd[3:]]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         cwd=ROOT, env=env, start_new_session=True,
                         preexec_fn=_sigint_as_in_a_terminal)
    seen = _wait_for_line(p, lambda s: "] t =" in s and "t =       0 s" not in s)
    p.send_signal({"TERM": signal.SIGTERM, "INT": signal.SIGINT,
                   "USR1": signal.SIGUSR1}[how.split("-")[1]])
    rest, _ = p.communicate(timeout=120)
    assert p.returncode == EXIT_CHECKPOINTED, seen + rest
    ck = latest_checkpoint(out)
    assert not read_checkpoint(ck).faulty and str(ck) in rest


# ======================================================== 5. bad input: one line, status 2

@needs_mpirun
@pytest.mark.parametrize("case", ["parent-is-a-file", "dims", "too-many-ranks", "memory",
                                  "read-only", "restart-elsewhere", "restart-before"])
def test_bad_input_gives_one_line_and_status_2_on_two_ranks(tmp_path, case):
    out = tmp_path / "o.h5"
    args = ["--t-end", "20", "--quiet", *SMALL_ARGS]
    prefix = ()
    expect = ""
    if case == "parent-is-a-file":
        (tmp_path / "f").write_text("")
        out = tmp_path / "f" / "o.h5"
        expect = f"cannot write the output {out}: {tmp_path / 'f'} is a file, not a folder"
    elif case == "dims":
        args += ["--set", "parallel.dims=[3,1]"]
        expect = "parallel.dims = (3, 1) makes 3 subdomains but there are 2 ranks"
    elif case == "too-many-ranks":
        args += ["--set", "domain.n_floes=20", "--set", "domain.size=[100e3,100e3]"]
        expect = "cannot be split over 2 ranks"
    elif case == "memory":
        args += ["--set", "domain.n_floes=1000000000"]
        expect = "parallel.memory_check=false"
    elif case == "read-only":
        if shutil.which("unshare") is None or subprocess.run(
                ["unshare", "-U", "true"], capture_output=True).returncode:
            pytest.skip("needs unshare -U (a user namespace: root is then not root)")
        (tmp_path / "ro").mkdir()
        (tmp_path / "ro").chmod(0o555)
        out = tmp_path / "ro" / "o.h5"
        prefix = ("unshare", "-U")
        expect = f"cannot write the output {out}: the folder {tmp_path / 'ro'} is not writable"
    else:
        first = tmp_path / "first.h5"
        run(small_shear("time.t_end=20", "output.checkpoint_interval=10"), output=first)
        ck = latest_checkpoint(first)
        if case == "restart-elsewhere":
            args += ["--restart", str(ck)]
            expect = f"restart with --output {first}"
        else:
            out = first
            args = ["--t-end", "5", "--quiet", *SMALL_ARGS, "--restart", "latest"]
            expect = "time.t_end = 5 s is before the time of the checkpoint"
    status, stdout, err = _run_driver("shear", [*args, "--output", str(out)], ranks=2,
                                      prefix=prefix)
    assert status == 2, stdout + err
    errors = [line for line in err.splitlines() if line.startswith("shear: error:")]
    assert len(errors) == 1 and expect in errors[0], err
    assert "Traceback" not in err


@needs_mpirun
def test_a_numerical_fault_prints_once_names_the_checkpoint_and_exits_3(tmp_path):
    out = tmp_path / "n.h5"
    status, _, err = _run_driver("shear", ["--t-end", "20", "--quiet", *SMALL_ARGS, "--set",
                                           "time.dt=5", "--output", str(out)], ranks=2)
    assert status == 3, err
    faults = [line for line in err.splitlines() if line.startswith("shear: numerical fault")]
    assert len(faults) == 1 and "Traceback" not in err
    faulty = list(tmp_path.glob("n.ckpt-*.faulty.h5"))
    assert len(faulty) == 1 and str(faulty[0]) in faults[0]


# ================================================================ 7. the state at t_end

def test_the_state_at_t_end_is_written_whatever_the_intervals(tmp_path):
    out = tmp_path / "t.h5"
    run(small_shear("time.t_end=47"), output=out)
    np.testing.assert_array_equal(snapshot_times(out)[-1], 47.0)
    np.testing.assert_allclose(snapshot_times(out), [0.0, 20.0, 40.0, 47.0], atol=0.5)
    diag = pdem.open_diagnostics(out)["time"].values
    assert diag[-1] == 47.0 and 45.0 <= diag[-2] < 46.0


def test_a_run_ending_off_schedule_restarts_with_the_same_bits(tmp_path):
    from test_restart import assert_same_output

    ref = tmp_path / "ref.h5"
    run(small_shear("time.t_end=47"), output=ref)
    out = tmp_path / "r.h5"
    run(small_shear("time.t_end=47", "output.checkpoint_interval=25"), output=out)
    run(small_shear("time.t_end=47"), output=out, restart=_checkpoints(out)[0])
    assert_same_output(ref, out)


# ====================================================== 8. no redundant checkpoint

def test_a_restarted_run_writes_no_checkpoint_at_its_first_step(tmp_path):
    out = tmp_path / "q.h5"
    every = ("output.checkpoint_interval=20", "output.checkpoint_keep=0")
    run(small_shear("time.t_end=50", *every), output=out)
    times = sorted(read_checkpoint(p).time for p in _checkpoints(out))
    first = _checkpoints(out)[0]
    run(small_shear("time.t_end=50", *every), output=out, restart=first)
    after = sorted(read_checkpoint(p).time for p in _checkpoints(out))
    assert after == times  # the same moments (40 rewritten), none just after 20
    assert [int(t // 20) for t in after] == [1, 2]


# ========================================================================= 9. messages

def test_an_adaptive_run_blown_up_by_drag_on_thin_ice_blames_the_drag():
    from pdem import cases
    from pdem.forcing import UniformFlow
    from pdem.simulation import Simulation

    cfg = config.apply_overrides(config.preset("reanalysis"), [
        'wind.kind="uniform"', 'current.kind="uniform"', "domain.n_floes=20",
        "domain.size=[30e3,30e3]", "ice.thickness=0.001", "time.dt_max=1"])
    sim = Simulation(cases.initial_floes(cfg), cfg, wind=UniformFlow(0.0, 0.0),
                     current=UniformFlow(1.0, 0.0))
    with pytest.raises(NumericalFaultError) as err:
        sim.run(200.0, progress=False)
    msg = str(err.value)
    assert "drag" in msg and "lower time.dt_max" in msg
    assert "unset time.dt" not in msg and "1e+300" not in msg


@pytest.mark.timed
def test_a_second_signal_exits_at_once_saying_so(tmp_path):
    p = subprocess.Popen(_driver_cmd("shear", ["--t-end", "100", "--quiet", "--output",
                                               str(tmp_path / "z.h5")]),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                         env=_env())
    deadline = time.time() + 60
    while not _catches_sigterm(p.pid) and time.time() < deadline:
        time.sleep(0.01)
    p.send_signal(signal.SIGTERM)
    time.sleep(0.05)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 128 + signal.SIGTERM, err
    assert "second stop signal (SIGTERM): exiting at once" in err


# ================================================ 10. a signal before the first step

@pytest.mark.timed
def test_a_signal_during_set_up_exits_75_and_the_chain_ends_with_the_same_bits(tmp_path):
    from test_restart import assert_same_output

    args = ["--t-end", "30", "--quiet", *SMALL_ARGS]
    ref = tmp_path / "ref.h5"
    assert _run_driver("shear", [*args, "--output", str(ref)])[0] == 0
    out = tmp_path / "e.h5"
    p = subprocess.Popen(_driver_cmd("shear", [*args, "--output", str(out)]),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                         env=_env())
    deadline = time.time() + 60
    while not _catches_sigterm(p.pid) and time.time() < deadline:
        time.sleep(0.01)
    p.send_signal(signal.SIGTERM)  # at once: imports, Numba, field, decomposition
    stdout, err = p.communicate(timeout=120)
    assert p.returncode == EXIT_CHECKPOINTED, stdout + err
    assert "stopped by signal 15: checkpoint" in stdout
    again = [*args, "--output", str(out)]
    if _checkpoints(out):  # stopped once the output existed: step 0 is saved
        assert read_checkpoint(latest_checkpoint(out)).iteration == 0
        again.append("--restart=latest")
    else:
        assert "checkpoint none" in stdout and not list(tmp_path.glob("e.h5*"))
    status, _, err = _run_driver("shear", again)
    assert status == 0, err
    assert_same_output(ref, out)


@pytest.mark.mpi
def test_a_signal_on_one_rank_before_the_first_step_stops_both(comm, mpi_tmp_path):
    """Before set-up: nothing is created. After the output exists, before the first
    step: step 0 is saved on every rank and the restart has the same bits."""
    from test_restart import assert_same_output

    ref, out = mpi_tmp_path / "ref.h5", mpi_tmp_path / "h.h5"
    cfg = small_shear("time.t_end=20")
    run(cfg, output=ref, comm=comm)
    last = comm.Get_rank() == comm.Get_size() - 1
    replaced = stop.install()
    try:
        if last:
            os.kill(os.getpid(), signal.SIGTERM)  # held: nothing runs yet
            assert stop.pending() == signal.SIGTERM
        with pytest.raises(RunInterrupted) as early:
            run(cfg, output=out, comm=comm)
        assert early.value.path is None and not list(mpi_tmp_path.glob("h.*"))

        def at_t0(rec):  # called at t = 0, after the output exists, before step 1
            if last and rec["time"] == 0.0:
                os.kill(os.getpid(), signal.SIGTERM)

        with pytest.raises(RunInterrupted) as late:
            run(cfg, output=out, comm=comm, on_record=at_t0)
    finally:
        stop.clear()
        stop.restore(replaced)
    assert read_checkpoint(late.value.path).iteration == 0
    comm.Barrier()
    run(cfg, output=out, comm=comm, restart="latest")
    if comm.Get_rank() == 0:
        assert_same_output(ref, out)
    comm.Barrier()
