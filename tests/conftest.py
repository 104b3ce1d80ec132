"""Shared fixtures; makes the suite safe to run under ``mpirun -n P``.

Tests marked ``mpi`` run on any number of ranks; ``make test`` runs the whole
suite on one rank, then the ``mpi`` tests again on two, then (``make
test-mpi-more``) the ``mpi_many`` tests and a 3-rank exchange test on 3 and on 4.
Under MPI a failing test prints its report and aborts the job, so no rank waits forever in a
collective that a failed rank will never reach.
"""

import sys

import pytest
from mpi4py import MPI


@pytest.fixture(scope="session")
def comm() -> MPI.Comm:
    """The world communicator (size 1 in a plain pytest run)."""
    return MPI.COMM_WORLD


@pytest.fixture
def mpi_tmp_path(tmp_path, comm):
    """A temporary directory shared by all ranks: rank 0's ``tmp_path``."""
    return type(tmp_path)(comm.bcast(str(tmp_path), root=0))


# Seconds per file in the two-worker pass of `make test` (cold Numba caches, summed over
# the file's tests, measured under load): the longest files go first, so that the two
# workers (--dist loadfile --no-loadscope-reorder) finish together. Files not listed
# (short ones, new ones) follow in their usual order.
FILE_SECONDS = {
    "test_ensemble.py": 209, "test_dynamics.py": 95, "test_ridging_dt.py": 45,
    "test_uniaxial.py": 147, "test_land_run.py": 35, "test_walls.py": 80,
    "test_shear.py": 68, "test_periodic.py": 53, "test_drivers.py": 48, "test_land.py": 43,
    "test_gridding_safety.py": 38, "test_ridged_ice.py": 26, "test_geo_input.py": 26,
    "test_seeding.py": 25, "test_forcing_errors.py": 22, "test_command.py": 19,
    "test_netcdf.py": 17, "test_vtkhdf.py": 17, "test_contact_geometry.py": 17,
    # the tests of these three not marked timed (fuzzing, restarts, bad-input launches)
    "test_robustness.py": 155, "test_restart.py": 53, "test_integrity.py": 200,
    # issue 19's files (estimated from their first runs)
    "test_refreezing.py": 25, "test_grains.py": 20, "test_field_parts.py": 15,
    "test_thermo.py": 14, "test_kernel_shortcuts.py": 12, "test_thermo_restart.py": 9,
    "test_fram_winter.py": 20,
}


def pytest_collection_modifyitems(session, config, items):
    """Under pytest-xdist, the files with the longest runs first (stable within a file)."""
    if not hasattr(config, "workerinput"):
        return
    items.sort(key=lambda item: -FILE_SECONDS.get(item.path.name, 0))


def pytest_runtest_logreport(report):
    if report.failed and MPI.COMM_WORLD.Get_size() > 1:
        rank = MPI.COMM_WORLD.Get_rank()
        sys.stderr.write(f"\n[rank {rank}] FAILED {report.nodeid}\n{report.longreprtext}\n")
        sys.stderr.flush()
        MPI.COMM_WORLD.Abort(1)
