#!/bin/bash
# Batch job for a Slurm cluster: one run of any pdem driver that checkpoints, carried
# over as many jobs as its time limit needs (slurm/README.md).
# Submit from the repository root (mkdir -p output first: Slurm opens the log there):
#   sbatch slurm/run.sbatch                                    # drivers/shear.py, 1 node, 8 ranks
#   sbatch --nodes=2 --ntasks=64 --time=04:00:00 slurm/run.sbatch
#   DRIVER=drivers/uniaxial.py OUTPUT=output/ridging.h5 sbatch --ntasks=16 slurm/run.sbatch
#   EXTRA_ARGS="--set bond.sigma_n=70e3 --t-end 20000" OUTPUT=output/s70.h5 sbatch slurm/run.sbatch
#   OVERWRITE=1 sbatch slurm/run.sbatch                        # start afresh, old checkpoints deleted
# Environment (exported to the job, and kept by every resubmission):
#   DRIVER        driver script (default drivers/shear.py)
#   OUTPUT        output file (default output/shear.h5); checkpoints <stem>.ckpt-<step>.h5 beside it
#   EXTRA_ARGS    more driver options, split on blanks (no quoting: use --config FILE for more)
#   PDEM_VENV     the venv (default .venv; empty: `python` on PATH); PDEM_PYTHON overrides both
#   MAX_RESUBMITS how many times the chain resubmits itself (default 10)
#   OVERWRITE     1: the first job passes --overwrite (no restart even if checkpoints exist)
#   CHECKPOINT_WALL_INTERVAL  output.checkpoint_wall_interval in wall s (default 600; empty: unset)
#   SRUN_MPI, SRUN_ARGS       srun --mpi=VALUE, more srun options
#   PDEM_SBATCH_ARGS          more sbatch options for the resubmissions (e.g. --mem=0)
#   PDEM_SCRIPT   this script's path, if `scontrol show job` cannot tell it
#   PDEM_RESUBMIT set by the chain itself (0 for the job you submit)
#
# The time-limit signal: --signal=TERM@300 (no "B:") makes Slurm send SIGTERM to every
# task of the job's steps, i.e. to every pdem rank, about 300 s (Slurm's resolution is
# up to 60 s more) before the limit. pdem handles SIGTERM (and SIGINT, SIGUSR1:
# --signal=USR1@300 works the same) in every rank from its start: it finishes the
# step, writes the checkpoint <output stem>.ckpt-<step>.h5 collectively and exits with
# status 75 (a signal during the set-up: 75 too, with or without a checkpoint, and the
# chain goes on); a second signal exits at once. A --signal on the sbatch command line
# holds for the first job only: PDEM_SBATCH_ARGS=--signal=TERM@900 passes it on to
# the resubmissions. "B:TERM@300" would signal only this batch shell, which would
# have to forward it to srun while srun runs in the foreground (bash defers traps
# until it returns): more moving parts for the same effect. The 300 s must exceed one
# step plus writing one checkpoint, and --time the 300 s + 60 s + the set-up (5-75 s)
# + some progress: 10 min at the least (slurm/README.md).
#SBATCH --job-name=pdem-run
#SBATCH --nodes=1
#SBATCH --ntasks=8
#SBATCH --cpus-per-task=1
#SBATCH --time=01:00:00
#SBATCH --signal=TERM@300
#SBATCH --output=output/%x-%j.log
set -euo pipefail

if [[ ! -r slurm/pdem_lib.sh ]]; then
    echo "run.sbatch: error: no slurm/pdem_lib.sh in $(pwd): submit from the repository root" >&2
    exit 2
fi
# shellcheck source=slurm/pdem_lib.sh
source slurm/pdem_lib.sh

export OMP_NUM_THREADS=${OMP_NUM_THREADS:-${SLURM_CPUS_PER_TASK:-1}}
export NUMBA_NUM_THREADS=${NUMBA_NUM_THREADS:-${SLURM_CPUS_PER_TASK:-1}}
export PYTHONUNBUFFERED=1  # progress lines reach the log as they are printed
PDEM_DEFAULT_SCRIPT=slurm/run.sbatch

read -r -a extra <<< "${EXTRA_ARGS:-}"
pdem_run "${DRIVER:-drivers/shear.py}" "${OUTPUT:-output/shear.h5}" "${extra[@]}"
