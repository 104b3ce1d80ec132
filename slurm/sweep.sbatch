#!/bin/bash
# Batch job for a Slurm cluster: the paper's §3.3 strength sweep as a job array, one
# task per normal bond strength 30, 50, 70, 90, 110 kPa (drivers/shear.py with
# --set bond.sigma_n=<k>e3 --output output/shear_<k>kPa.h5). Each task checkpoints
# before its time limit and resubmits only itself (sbatch --array=<its index>),
# restarting from its latest checkpoint, exactly as slurm/run.sbatch does
# (slurm/pdem_lib.sh; the signal choice is explained in slurm/run.sbatch).
# Submit from the repository root (mkdir -p output first: Slurm opens the logs there):
#   sbatch slurm/sweep.sbatch                         # all five, 4 ranks each
#   sbatch --ntasks=16 --time=02:00:00 slurm/sweep.sbatch
#   sbatch --array=1,3 slurm/sweep.sbatch             # 50 and 90 kPa only
#   EXTRA_ARGS="--t-end 20000" sbatch --array=0-4%2 slurm/sweep.sbatch   # two at a time
# Environment: SWEEP_STRENGTHS (kPa, one per array index, default "30 50 70 90 110"),
# SWEEP_OUTPUT (output stem, default output/shear: files output/shear_<k>kPa.h5),
# EXTRA_ARGS, PDEM_VENV, MAX_RESUBMITS, OVERWRITE, CHECKPOINT_WALL_INTERVAL, SRUN_MPI,
# SRUN_ARGS, PDEM_SBATCH_ARGS, PDEM_SCRIPT as in slurm/run.sbatch.
# The alternative, one ensemble job for a sweep that fits in one job's time: the driver
# splits MPI_COMM_WORLD into min(5, P) groups that run the strengths side by side and
# draws Figs 12-14 of all five (srun -n 10 python -m mpi4py drivers/shear.py --sweep):
#   DRIVER=drivers/shear.py EXTRA_ARGS=--sweep sbatch --ntasks=10 slurm/run.sbatch
# slurm/README.md says why the array is the safer choice across time limits.
#SBATCH --job-name=pdem-sweep
#SBATCH --array=0-4
#SBATCH --nodes=1
#SBATCH --ntasks=4
#SBATCH --cpus-per-task=1
#SBATCH --time=01:00:00
#SBATCH --signal=TERM@300
#SBATCH --output=output/%x-%A_%a.log
set -euo pipefail

if [[ ! -r slurm/pdem_lib.sh ]]; then
    echo "sweep.sbatch: error: no slurm/pdem_lib.sh in $(pwd): submit from the repository root" >&2
    exit 2
fi
# shellcheck source=slurm/pdem_lib.sh
source slurm/pdem_lib.sh

read -r -a strengths <<< "${SWEEP_STRENGTHS:-30 50 70 90 110}"
index=${SLURM_ARRAY_TASK_ID:-}
if [[ ! $index =~ ^[0-9]+$ ]] || ((index >= ${#strengths[@]})); then
    echo "sweep.sbatch: error: array index '${index}' is not one of 0-$((${#strengths[@]} - 1))" \
         "(strengths ${strengths[*]} kPa); submit with sbatch --array" >&2
    exit 2
fi
k=${strengths[index]}

export OMP_NUM_THREADS=${OMP_NUM_THREADS:-${SLURM_CPUS_PER_TASK:-1}}
export NUMBA_NUM_THREADS=${NUMBA_NUM_THREADS:-${SLURM_CPUS_PER_TASK:-1}}
export PYTHONUNBUFFERED=1
PDEM_DEFAULT_SCRIPT=slurm/sweep.sbatch

read -r -a extra <<< "${EXTRA_ARGS:-}"
echo "sweep.sbatch: array index $index: bond.sigma_n = $k kPa"
pdem_run drivers/shear.py "${SWEEP_OUTPUT:-output/shear}_${k}kPa.h5" \
    --set "bond.sigma_n=${k}e3" "${extra[@]}"
