"""A kill never corrupts an earlier grid file (issue 17, pdem.gridsource / pdem.gridding).

The run-time grid file is written as ``<grid>.partial`` and renamed when the run ends:
a run stopped mid-way (an exception from a callback; a real SIGKILL of a process)
leaves the earlier finished file at the path bit for bit and a readable ``.partial``,
and a restart from the checkpoint completes the file with the records of an
uninterrupted run, bit for bit (also on 2 ranks). ``grid_output`` interrupted leaves
no new file. Fresh runs refuse an existing grid file or ``.partial`` before anything is
made.
"""

import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import h5py
import netCDF4
import numpy as np
import pytest
from mpi4py import MPI

from pdem import config, experiments
from pdem.gridding import FIELDS, grid_output
from pdem.gridfile import GridFile

ROOT = Path(__file__).resolve().parents[1]
SETS = ["domain.n_floes=40", "domain.size=[12e3, 12e3]", "bond.sigma_n=300", "time.t_end=40",
        "output.snapshot_interval=20", "time.diagnostics_interval=10",
        "output.checkpoint_interval=20", "grid.enabled=true", "grid.dx=3e3",
        "grid.interval=10"]


def case():
    return config.apply_overrides(config.preset("shear"), SETS)


def raw_records(path):
    """Every record variable of a grid file as stored (float64 bits as uint64)."""
    with netCDF4.Dataset(path) as ds:
        ds.set_auto_mask(False)
        return {n: np.asarray(ds[n][:]).view(np.uint64) for n in ("time", *FIELDS)}


def assert_same_records(path, ref, n=None):
    got, want = raw_records(path), raw_records(ref)
    for name, values in want.items():
        np.testing.assert_array_equal(got[name], values[:n], err_msg=name)


def grid_of(out):
    return out.with_name(f"{out.stem}_grid.nc")


def partial(path):
    return path.with_name(path.name + ".partial")


class Killed(RuntimeError):
    collective = True  # raised on every rank at the same record (pdem.output.OutputFile)


def kill_at(t):
    def on_record(rec):
        if rec["time"] >= t:
            raise Killed(f"stopped at t = {rec['time']:g} s")
    return on_record


@pytest.fixture(scope="module")
def ref(tmp_path_factory):
    """An uninterrupted run (rank 0 alone): grid records at 0, 10, ..., 40 s."""
    world = MPI.COMM_WORLD
    tmp = tmp_path_factory.mktemp("ref")
    tmp = Path(world.bcast(str(tmp), root=0))
    out = tmp / "ref.h5"
    if world.Get_rank() == 0:
        experiments.run(case(), output=out, comm=MPI.COMM_SELF)
        t = GridFile.times(grid_of(out))
        assert len(t) == 5 and t[2] < 30.0 <= t[3]  # a stop at 30 s comes after 3 records
    world.Barrier()
    return out


def earlier_run(ref, out):
    """A finished earlier run at `out` (the reference's output and grid file)."""
    shutil.copy(ref, out)
    shutil.copy(grid_of(ref), grid_of(out))
    return out.read_bytes(), grid_of(out).read_bytes()


@pytest.mark.mpi
def test_a_stopped_run_keeps_the_earlier_grid_file_and_its_restart_the_bits(
        ref, comm, mpi_tmp_path):
    out = mpi_tmp_path / "run.h5"
    g = grid_of(out)
    rank0 = comm.Get_rank() == 0
    before = earlier_run(ref, out) if rank0 else None
    comm.Barrier()
    with pytest.raises(Killed):  # --overwrite, stopped at 30 s (before that record)
        experiments.run(case(), output=out, overwrite=True, comm=comm,
                        on_record=kill_at(30.0))
    if rank0:
        assert (out.read_bytes(), g.read_bytes()) == before  # untouched
        assert_same_records(partial(g), grid_of(ref), 3)  # every record written: 0, 10, 20 s
    comm.Barrier()
    experiments.run(case(), output=out, restart="latest", comm=comm)  # from 20 s
    if rank0:
        assert not partial(g).exists() and not g.with_name(g.name + ".resume").exists()
        assert_same_records(g, grid_of(ref))
    comm.Barrier()


def test_a_killed_process_leaves_a_readable_partial_and_the_restart_the_bits(ref, tmp_path):
    out = tmp_path / "run.h5"
    g = grid_of(out)
    before = earlier_run(ref, out)
    script = textwrap.dedent(f"""
        import os, signal
        from pdem import config, experiments
        cfg = config.apply_overrides(config.preset("shear"), {SETS!r})
        def on_record(rec):  # SIGKILL at 30 s, the grid file open since 0 s
            if rec["time"] >= 30.0:
                os.kill(os.getpid(), signal.SIGKILL)
        experiments.run(cfg, output={str(out)!r}, overwrite=True, on_record=on_record)
    """)
    r = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == -9, r.stderr
    assert (out.read_bytes(), g.read_bytes()) == before
    assert_same_records(partial(g), grid_of(ref), 3)  # records at 0, 10, 20 s
    experiments.run(case(), output=out, restart="latest")
    assert_same_records(g, grid_of(ref))
    assert not partial(g).exists()


def test_fresh_runs_refuse_an_existing_grid_file_or_partial_before_making_anything(
        tmp_path):
    out = tmp_path / "new.h5"
    g = grid_of(out)
    g.write_bytes(b"an earlier grid file")
    with pytest.raises(FileExistsError, match=r"new_grid\.nc exists; pass --overwrite"):
        experiments.run(case(), output=out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["new_grid.nc"]
    g.rename(partial(g))
    with pytest.raises(FileExistsError, match=r"new_grid\.nc\.partial holds the gridded "
                       r"fields of an interrupted run"):
        experiments.run(case(), output=out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["new_grid.nc.partial"]
    alone = config.apply_overrides(case(), [f"grid.path={tmp_path / 'alone.nc'}"])
    (tmp_path / "alone.nc").write_bytes(b"x")
    with pytest.raises(FileExistsError, match=r"alone\.nc exists"):  # no output file
        experiments.run(alone)
    assert (tmp_path / "alone.nc").read_bytes() == b"x"


def test_an_interrupted_grid_output_leaves_no_new_file(ref, tmp_path, monkeypatch):
    from pdem.gridsource import RunFile

    cover = RunFile.cover

    def second_fails(self, k, *args):
        if k == 1:
            raise KeyboardInterrupt
        return cover(self, k, *args)

    monkeypatch.setattr(RunFile, "cover", second_fails)
    new, old = tmp_path / "new.nc", tmp_path / "old.nc"
    with pytest.raises(KeyboardInterrupt):
        grid_output(ref, new)
    assert not new.exists()
    assert len(GridFile.times(partial(new))) == 1
    old.write_bytes(b"an earlier grid")
    with pytest.raises(KeyboardInterrupt):
        grid_output(ref, old, overwrite=True)
    assert old.read_bytes() == b"an earlier grid"
    monkeypatch.setattr(RunFile, "cover", cover)
    grid_output(ref, old, overwrite=True)
    assert not partial(old).exists()
    with h5py.File(ref, "r") as h:
        np.testing.assert_array_equal(GridFile.times(old), h["snapshot/time"][...])
