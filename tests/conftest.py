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


def pytest_runtest_logreport(report):
    if report.failed and MPI.COMM_WORLD.Get_size() > 1:
        rank = MPI.COMM_WORLD.Get_rank()
        sys.stderr.write(f"\n[rank {rank}] FAILED {report.nodeid}\n{report.longreprtext}\n")
        sys.stderr.flush()
        MPI.COMM_WORLD.Abort(1)
