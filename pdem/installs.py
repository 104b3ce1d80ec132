"""What an install must provide for a run on several ranks, and how to get it.

pip installs the serial h5py wheel: enough for every run on one rank. A run on
several ranks that writes an output file (or checkpoints) opens it with HDF5's
``mpio`` driver and needs h5py built against a parallel HDF5
(``h5py.get_config().mpi``). :func:`check_parallel_h5py` says so before anything is
built, with the commands that get it (this repository's tools/setup.sh, pip
against a parallel HDF5, or conda-forge's MPI build; README.md, "Installing").
"""

from __future__ import annotations

import sysconfig
from pathlib import Path

__all__ = ["SerialH5pyError", "check_parallel_h5py", "h5py_mpi_help"]


class SerialH5pyError(RuntimeError):
    """A run on several ranks writes HDF5 output, and h5py was built without MPI."""


def _hdf5_dir() -> str:
    """Debian's/Ubuntu's OpenMPI build of HDF5 when it is installed, else a placeholder."""
    arch = sysconfig.get_config_var("MULTIARCH") or "x86_64-linux-gnu"
    here = Path(f"/usr/lib/{arch}/hdf5/openmpi")
    return str(here) if here.is_dir() else "<the parallel HDF5, e.g. /usr/lib/" \
        f"{arch}/hdf5/openmpi from apt install libhdf5-openmpi-dev>"


def h5py_mpi_help() -> str:
    """The ways to get an h5py built with MPI, in one line."""
    return ("in a pdem checkout: `make setup` (tools/setup.sh); with pip: `CC=mpicc "
            f"HDF5_MPI=ON HDF5_DIR={_hdf5_dir()} pip install --force-reinstall "
            "--no-binary=h5py --no-build-isolation h5py` (needs mpicc, numpy, Cython and "
            "pkgconfig); with conda: `conda install -c conda-forge \"h5py=*=mpi_openmpi*\"` "
            "(environment.yml). One-rank runs work with the serial h5py")


def check_parallel_h5py(n_ranks: int, path) -> None:
    """SerialH5pyError when `path` is to be written on more than one rank and h5py was
    built without MPI; the message names the file, the rank count and the fix."""
    if n_ranks <= 1:
        return
    import h5py

    if not h5py.get_config().mpi:
        raise SerialH5pyError(
            f"writing {path} on {n_ranks} ranks needs h5py built with MPI "
            f"(h5py.get_config().mpi is False: pip installs the serial h5py); get it "
            f"{h5py_mpi_help()}")
