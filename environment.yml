# pdem with conda-forge's MPI builds (README.md, "Installing"):
#   conda env create -f environment.yml
#   conda activate pdem
#   pip install -e . --no-deps
#   mpirun -n 2 pdem run shear
# h5py, mpi4py and the HDF5 under them are built against conda-forge's openmpi, whose
# mpirun this environment provides (use it, not a system one). The versions are the
# lower bounds of pyproject.toml; requirements/constraints.txt pins the pip route.
name: pdem
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python>=3.11
  - numpy>=1.26
  - numba>=0.59
  - openmpi
  - mpi4py>=3.1
  - h5py=*=mpi_openmpi*         # the MPI build (h5py >= 3.10)
  - shapely>=2.1
  - xarray>=2024.1
  - netcdf4>=1.6
  - h5netcdf>=1.3
  - pyproj>=3.6
  - pyogrio>=0.9
  - cftime>=1.6
  - matplotlib>=3.8
  - tqdm>=4.66
  - imageio-ffmpeg>=0.5
  - pip
  # tests (make test, or: python -m pytest -q)
  - pytest>=8.0
  - pytest-xdist>=3.5
  - hypothesis>=6.90
  - ruff>=0.5
  - vtk>=9.3
