#!/usr/bin/env bash
# Set up everything pdem needs on a fresh Debian machine, and nothing twice:
#   1. Debian packages: OpenMPI and the OpenMPI build of HDF5;
#   2. a venv in .venv with mpi4py against the system MPI and h5py compiled
#      against the parallel HDF5 (h5py.get_config().mpi must be True);
#   3. pdem itself (editable) with its test extras, pinned by
#      requirements/constraints.txt.
# Re-running it only checks; the Makefile calls it when the stamp is stale.
set -euo pipefail
cd "$(dirname "$0")/.."

APT_PACKAGES="openmpi-bin libopenmpi-dev libhdf5-openmpi-dev pkg-config"
PYTHON=${PYTHON:-python3}
VENV=.venv
CONSTRAINTS=requirements/constraints.txt

missing=""
for p in $APT_PACKAGES; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
if [ -n "$missing" ]; then
  echo "setup: installing Debian packages:$missing"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq $missing
fi

MULTIARCH=$(gcc -print-multiarch 2>/dev/null || dpkg-architecture -qDEB_HOST_MULTIARCH)
HDF5_DIR=/usr/lib/$MULTIARCH/hdf5/openmpi
[ -d "$HDF5_DIR" ] || { echo "setup: parallel HDF5 not found at $HDF5_DIR" >&2; exit 1; }

[ -x $VENV/bin/python ] || "$PYTHON" -m venv $VENV
PIP="$VENV/bin/python -m pip --disable-pip-version-check -q"
C="-c $CONSTRAINTS"

$PIP install -U pip $C
# Build tools first; numba first pins the numpy that h5py compiles against.
$PIP install -U setuptools wheel cython pkgconfig numpy numba $C
$PIP install mpi4py $C
if ! $VENV/bin/python -c 'import h5py, sys; sys.exit(0 if h5py.get_config().mpi else 1)' 2>/dev/null; then
  echo "setup: compiling h5py against $HDF5_DIR (a few minutes)"
  $PIP uninstall -y h5py >/dev/null 2>&1 || true
  # The C files of h5py's extensions compiled in parallel, one job per core (build_ext's
  # parallel option, from the extra setuptools config that DIST_EXTRA_CONFIG names), and
  # without debug information: Python's own flags (-O3 ...) then -g0, the same machine
  # code (-g changes none) in 3/4 of the compiler's time.
  printf '[build_ext]\nparallel = %s\n' "$(nproc 2>/dev/null || echo 2)" > $VENV/build_ext.cfg
  PYCFLAGS=$($VENV/bin/python -c \
    'import sysconfig; print(sysconfig.get_config_var("CFLAGS") or "")')
  DIST_EXTRA_CONFIG=$PWD/$VENV/build_ext.cfg CFLAGS="$PYCFLAGS -g0" \
    CC=mpicc HDF5_MPI=ON HDF5_DIR=$HDF5_DIR \
    $PIP install --no-cache-dir --no-binary=h5py --no-build-isolation h5py $C
fi
$PIP install -e ".[test]" $C

$VENV/bin/python - <<'PY'
import sys
import h5py
import mpi4py
if not h5py.get_config().mpi:
    sys.exit("setup: h5py was built without MPI support; delete .venv and run `make setup` again")
print(f"setup: ok (h5py {h5py.__version__} with MPI, mpi4py {mpi4py.__version__}, "
      f"HDF5 {h5py.version.hdf5_version})")
PY
