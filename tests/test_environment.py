"""The installed stack: MPI, parallel HDF5 through h5py, and netCDF4 side by side."""

import subprocess
import sys

import numpy as np
import pytest


def test_h5py_has_mpi():
    import h5py

    assert h5py.get_config().mpi, "h5py was built without MPI: run `make setup` on a fresh .venv"


@pytest.mark.parametrize("first", ["h5py", "netCDF4"])
def test_netcdf4_and_parallel_h5py_coexist(tmp_path, first):
    """netCDF4 bundles its own HDF5; both must work in one process in either import order."""
    second = "netCDF4" if first == "h5py" else "h5py"
    code = f"""
import {first}, {second}
import numpy as np, h5py, netCDF4
with netCDF4.Dataset(r"{tmp_path}/a.nc", "w") as ds:
    ds.createDimension("x", 3)
    ds.createVariable("u", "f8", ("x",))[:] = [1.0, 2.0, 3.0]
with h5py.File(r"{tmp_path}/b.h5", "w") as f:
    f["u"] = np.arange(3.0)
with netCDF4.Dataset(r"{tmp_path}/a.nc") as ds, h5py.File(r"{tmp_path}/b.h5") as f:
    assert list(ds["u"][:]) == [1.0, 2.0, 3.0] and list(f["u"][:]) == [0.0, 1.0, 2.0]
    assert h5py.get_config().mpi
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


@pytest.mark.mpi
def test_collective_hdf5_write_read(mpi_tmp_path, comm):
    """Every rank writes its own slab of one dataset through the mpio driver."""
    import h5py

    rank, size = comm.Get_rank(), comm.Get_size()
    path = mpi_tmp_path / "collective.h5"
    n_per = 1000
    with h5py.File(path, "w", driver="mpio", comm=comm) as f:
        dset = f.create_dataset("gid", (size * n_per,), dtype="i8")
        with dset.collective:
            dset[rank * n_per : (rank + 1) * n_per] = np.arange(n_per) + rank * n_per
    comm.Barrier()
    with h5py.File(path, "r", driver="mpio", comm=comm) as f:
        np.testing.assert_array_equal(f["gid"][...], np.arange(size * n_per))


@pytest.mark.mpi
def test_allreduce_is_exact(comm):
    total = comm.allreduce(comm.Get_rank() + 1)
    size = comm.Get_size()
    assert total == size * (size + 1) // 2
