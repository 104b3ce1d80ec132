"""Restarts of a run whose growth and melt removed floes (pdem.thermo, issue 19).

A checkpoint holds the live floes, the gids of the removed ones and the volume budget
as exact expansions: a run stopped by SIGTERM after removals, and restarted from its
checkpoint, writes the same snapshots, diagnostics (the thermo_* sums included) and
tables as the uninterrupted run, bit for bit, on 1 rank and across 1 and 2 ranks; the
output and the checkpoint are netCDF-4 files that xarray opens with their dimensions.
"""

import os
import signal

import numpy as np
import pytest
import xarray as xr

import pdem
from pdem import config
from pdem.checkpoint import RunInterrupted, _checkpoints, read_checkpoint
from pdem.experiments import run

N = 32
STATE = ("x", "y", "theta", "u", "v", "omega", "ice_thickness", "ice_area")
TABLES = ("ridge", "removed_floe")


def melt_cfg(*sets):
    """32 floes squeezed between closing walls; lateral melt (2 mm/s) brings the smallest
    (1.2289e6 m2) below thermo.min_area at the first thermodynamic step, at 5 s, and the
    next (1.2489e6 m2) at the second, at 10 s; the others touch again by 8 s."""
    return config.apply_overrides(config.preset("ridging"), [
        "domain.n_floes=32", "domain.size=[16e3, 8e3]", "wind.speed=0.0",
        "domain.wall_velocity_left=[3.0, 0.0]", "domain.wall_velocity_right=[-3.0, 0.0]",
        "time.t_end=12.0", "time.diagnostics_interval=2.0", "output.snapshot_interval=4.0",
        "thermo.enabled=true", "thermo.interval=5.0", "thermo.lateral_melt_rate=0.002",
        "thermo.air_temperature=250.0", "thermo.ocean_heat_flux=10.0",
        "thermo.min_area=1.24879e6", *sets])


def assert_same_output(a, b):
    """The snapshots (with thickness and area), diagnostics and tables of two output
    files are the same bits."""
    da, db = pdem.open_output(a), pdem.open_output(b)
    np.testing.assert_array_equal(da["time"].values, db["time"].values)
    for k in STATE:
        np.testing.assert_array_equal(da[k].values, db[k].values, err_msg=k)
    ga, gb = pdem.open_diagnostics(a), pdem.open_diagnostics(b)
    assert set(ga.data_vars) == set(gb.data_vars)
    for k in ga.data_vars:
        np.testing.assert_array_equal(ga[k].values, gb[k].values, err_msg=k)
    for name in TABLES:
        ta, tb = pdem.open_table(a, name), pdem.open_table(b, name)
        for k in ta.variables:
            np.testing.assert_array_equal(ta[k].values, tb[k].values, err_msg=f"{name}/{k}")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    path = tmp_path_factory.mktemp("ref") / "ref.h5"
    return path, run(melt_cfg(), output=path)


def test_the_reference_removes_floes_and_keeps_contacts(reference):
    _, recs = reference
    removed = [r["thermo_n_removed"] for r in recs]
    assert removed[0] == 0 and removed[-1] == 2
    at_8 = next(r for r in recs if r["time"] >= 8.0)
    assert at_8["thermo_n_removed"] == 1 and at_8["n_contacts"] > 0
    assert recs[-1]["thermo_growth"] > 0 and recs[-1]["thermo_lateral_melt"] > 0
    # the budget closes, across the removal: Σ h A now - at 0 = growth - melt - removed
    change = recs[-1]["ice_volume"] - recs[0]["ice_volume"]
    budget = recs[-1]["thermo_growth"] - recs[-1]["thermo_melt"] - recs[-1]["thermo_removed"]
    assert abs(change - budget) <= 8 * np.spacing(recs[0]["ice_volume"])


@pytest.fixture(scope="module")
def stopped(tmp_path_factory):
    """The run stopped by SIGTERM at its record after 8 s (between the removals)."""
    out = tmp_path_factory.mktemp("stop") / "run.h5"
    sent = []

    def stop_after_8(rec):
        if rec["time"] >= 8.0 and not sent:
            sent.append(os.kill(os.getpid(), signal.SIGTERM))

    with pytest.raises(RunInterrupted) as e:
        run(melt_cfg(), output=out, on_record=stop_after_8)
    return out, e.value


def test_sigterm_after_removal_writes_a_checkpoint_of_the_live_floes(stopped):
    out, stop = stopped
    assert stop.signum == signal.SIGTERM and stop.path == _checkpoints(out)[-1]
    assert (out.parent / "run.h5.partial").exists() and not out.exists()
    ck = read_checkpoint(stop.path)
    assert 8.0 <= ck.time < 9.0 and ck.n_floes == N
    gone = ck.tables["removed_floe"]
    assert len(gone["gid"]) == 1 and 5.0 <= gone["time_removed"][0] < 6.0
    assert ck.floes.n == N - 1
    np.testing.assert_array_equal(np.sort(np.concatenate([ck.floes.gid, gone["gid"]])),
                                  np.arange(N))
    # the removed floes' polygons are gone, the others' are whole (ice area: Σ A)
    ds = pdem.open_output(stop.path)
    assert np.all(np.isnan(ds["thickness"].values[gone["gid"]]))
    assert np.all(np.diff(ds["vertex_offset"].values)[gone["gid"]] == 0)
    np.testing.assert_array_equal(ds["area"].values[ck.floes.gid], ck.floes.area)
    assert ds["floe_id"].values[gone["gid"]].tolist() == [-1]


def test_the_restart_after_removal_has_the_bits_of_the_uninterrupted_run(stopped, reference):
    out, _ = stopped
    ref, recs = reference
    continued = run(melt_cfg(), output=out, restart="latest")
    assert continued == recs  # the thermo_* sums carry on from the checkpoint's
    assert_same_output(ref, out)
    ds = pdem.open_output(out)
    h = ds["ice_thickness"].values
    assert np.isnan(h[-1]).sum() == 2 and np.isfinite(h[0]).all()  # one more after it


def test_the_output_with_removed_floes_opens_with_xarray(stopped, reference):
    ref, recs = reference
    for path, n in ((ref, 2), (stopped[1].path, 1)):  # the output, and a checkpoint
        with xr.open_dataset(path, group="snapshot", engine="h5netcdf") as snap:
            assert snap["x"].dims == ("time", "floe") and snap.sizes["floe"] == N
            assert np.isnan(snap["x"].values[-1]).sum() == n
        with xr.open_dataset(path, group="floe", engine="h5netcdf") as floe:
            assert floe["thickness"].dims == ("floe",) and floe.sizes["floe"] == N
            assert floe.sizes["floe_offset"] == N + 1
        with xr.open_dataset(path, group="removed_floe", engine="h5netcdf") as gone:
            assert gone["gid"].dims == ("row",) and gone["time_removed"].attrs["units"] == "s"
            assert gone["row_size"].values[-1] == n
    with xr.open_dataset(ref, group="diagnostics", engine="h5netcdf") as diag:
        np.testing.assert_array_equal(diag["thermo_n_removed"].values,
                                      [r["thermo_n_removed"] for r in recs])


@pytest.mark.mpi
def test_a_restart_after_removal_on_another_number_of_ranks_has_the_same_bits(comm,
                                                                             mpi_tmp_path):
    """2 ranks then 1, and 1 then 2: both equal the uninterrupted 1-rank run."""
    from mpi4py import MPI

    rank = comm.Get_rank()
    ref = mpi_tmp_path / f"ref{rank}.h5"
    recs = run(melt_cfg(), output=ref, comm=MPI.COMM_SELF)
    short = ("time.t_end=9.0", "output.checkpoint_interval=8.0")
    assert recs[-1]["thermo_n_removed"] == 2  # the second at 10 s, after the restart
    out = mpi_tmp_path / "p_then_1.h5"
    run(melt_cfg(*short), output=out, comm=comm)
    comm.Barrier()
    if rank == 0:
        first = _checkpoints(out)[0]
        assert len(read_checkpoint(first).tables["removed_floe"]["gid"]) == 1
        assert run(melt_cfg(), output=out, comm=MPI.COMM_SELF, restart=first) == recs
        assert_same_output(ref, out)
    comm.Barrier()
    out = mpi_tmp_path / "1_then_p.h5"
    if rank == 0:
        run(melt_cfg(*short), output=out, comm=MPI.COMM_SELF)
    comm.Barrier()
    first = comm.bcast(_checkpoints(out)[0] if rank == 0 else None, root=0)
    assert run(melt_cfg(), output=out, comm=comm, restart=first) == recs
    comm.Barrier()
    assert_same_output(ref, out)
