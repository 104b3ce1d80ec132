#!/bin/bash
# Batch job for a SLURM cluster: the MPI scaling benchmark (benchmarks/scaling.py).
# Submit from the repository root after `make setup`; ranks and nodes on the command line:
#   sbatch --nodes=1 --ntasks=8 slurm/scaling.sbatch
#   SIZES="16000 64000" STEPS=20 sbatch --nodes=2 --ntasks=32 slurm/scaling.sbatch
#   WEAK=8000 sbatch --nodes=1 --ntasks=16 slurm/scaling.sbatch       # weak scaling
#   BASELINE=4.1e5 SIZES=16000 sbatch --ntasks=8 slurm/scaling.sbatch # print efficiency
# Environment: SIZES (total floes, default "16000 64000"), WEAK (floes per rank; replaces
# SIZES), STEPS (timed steps, default 20), DT (default 1e-4), SKIN (halo skin m, default
# 100), BASELINE (1-rank floe-steps/s), SRUN_MPI (srun --mpi value, e.g. pmix; default:
# the cluster's default).
#SBATCH --job-name=pdem-scaling
#SBATCH --nodes=1
#SBATCH --ntasks=8
#SBATCH --cpus-per-task=1
#SBATCH --time=00:30:00
#SBATCH --output=output/%x-%j.log
set -euo pipefail
mkdir -p output

# One thread per rank: the benchmark measures one core per rank.
export OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1

args=(--steps "${STEPS:-20}" --dt "${DT:-1e-4}" --skin "${SKIN:-100}")
if [[ -n "${WEAK:-}" ]]; then
    read -r -a weak <<< "$WEAK"
    args+=(--weak "${weak[@]}")
else
    read -r -a sizes <<< "${SIZES:-16000 64000}"
    args+=(--sizes "${sizes[@]}")
fi
if [[ -n "${BASELINE:-}" ]]; then
    args+=(--baseline "$BASELINE")
fi

srun_opts=(--cpu-bind=cores)
if [[ -n "${SRUN_MPI:-}" ]]; then
    srun_opts+=(--mpi="$SRUN_MPI")
fi

echo "job ${SLURM_JOB_ID:-?}: ${SLURM_NTASKS:-?} tasks on ${SLURM_JOB_NUM_NODES:-?} node(s)" \
     "(${SLURM_JOB_NODELIST:-?}); benchmarks/scaling.py ${args[*]}"
srun "${srun_opts[@]}" .venv/bin/python -m mpi4py benchmarks/scaling.py "${args[@]}"
