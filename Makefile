# pdem: two commands on a fresh machine (see README.md)
#   make shear  set up whatever is missing, then run the main job (drivers/shear.py) on 2 ranks
#   make test   set up whatever is missing, then every test on 1 rank, the MPI tests on 2
#               and a few on 3 and 4 (test-mpi-more)
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.pdem-setup
NP ?= 2
# OpenMPI refuses root without the flag; more ranks than cores needs --oversubscribe.
MPIRUN := mpirun --allow-run-as-root --oversubscribe
# The runs go through tools/pdemrun: a kill or Ctrl-C stops them with a checkpoint and
# status 75 (mpirun signalled itself kills the ranks after 1 s and exits 1).
PDEMRUN := MPIRUN="$(MPIRUN)" tools/pdemrun
MPI_TEST_TIMEOUT ?= 1200

.PHONY: setup shear run uniaxial reanalysis fram-winter test test-slurm test-serial test-mpi test-mpi-more lint \
	bench lock clean \
	clean-output

setup: $(STAMP)

$(STAMP): tools/setup.sh pyproject.toml requirements/constraints.txt
	bash tools/setup.sh
	touch $@

# The main job: paper §3.3 with the default config (bond.sigma_n = 50 kPa).
shear: setup
	$(PDEMRUN) -n $(NP) $(PY) -m mpi4py drivers/shear.py --overwrite

run: shear

# Paper §3.2, ridging under a uniform wind.
uniaxial: setup
	$(PDEMRUN) -n $(NP) $(PY) -m mpi4py drivers/uniaxial.py --overwrite

# Floes in Fram Strait under the gridded sample forcing (forcing/).
reanalysis: setup
	$(PDEMRUN) -n $(NP) $(PY) -m mpi4py drivers/reanalysis.py --overwrite

# Winter Fram Strait with breakable floes and refreezing (issue 19; docs/lifecycle.md).
fram-winter: setup
	$(PDEMRUN) -n $(NP) $(PY) -m mpi4py drivers/fram_winter.py --overwrite

test: setup lint test-slurm test-serial test-mpi test-mpi-more

lint: setup
	$(VENV)/bin/ruff check .

# The Slurm scripts' restart/resubmit logic against fake srun/sbatch/scontrol (< 1 s).
test-slurm:
	bash slurm/test_scripts.sh > /dev/null

# Two workers over the files (pytest-xdist; the longest files first, tests/conftest.py),
# except the tests marked timed, which send signals, kill or time a launch (run after,
# on their own, so that load cannot skew them).
test-serial: setup
	$(PY) -m pytest -q -n 2 --dist loadfile --no-loadscope-reorder -m "not timed"
	$(PY) -m pytest -q -m timed

# -m mpi4py aborts every rank when one raises; --timeout ends a job whose ranks hang.
test-mpi: setup
	$(MPIRUN) --timeout $(MPI_TEST_TIMEOUT) -n 2 $(PY) -m mpi4py -m pytest -q -p no:cacheprovider --color=no -m mpi

# Beyond two ranks (oversubscribed, under a minute): a fracturing cover whose floes
# migrate, bitwise the one-rank run, and a floe that skips a subdomain, on 3 and 4 ranks.
MANY_RANK_TESTS := tests/test_many_ranks.py tests/test_exchange.py::test_migrate_too_far_raises \
	tests/test_load_balance.py
test-mpi-more: setup
	for n in 3 4; do \
	  $(MPIRUN) --timeout $(MPI_TEST_TIMEOUT) -n $$n $(PY) -m mpi4py -m pytest -q \
	    -p no:cacheprovider --color=no -m "mpi or mpi_many" $(MANY_RANK_TESTS) || exit 1; \
	done

bench: setup
	$(PY) benchmarks/contact_geometry.py
	$(PY) benchmarks/step.py

# Re-pin requirements/constraints.txt from the current venv (after a deliberate upgrade).
lock:
	( echo "# Pinned versions of everything tools/setup.sh installs (regenerate: make lock)."; \
	  $(PY) -m pip freeze --all --exclude-editable | grep -v '^-e' ) > requirements/constraints.txt

# Numba caches only; `make clean-output` also deletes output/ (never while a run writes there).
clean:
	find pdem -name '*.nbi' -delete -o -name '*.nbc' -delete

clean-output: clean
	rm -rf output
