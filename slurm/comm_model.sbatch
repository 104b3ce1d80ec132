#!/bin/bash
# Batch job for a SLURM cluster: the measurements behind docs/parallel.md's performance
# model ("Communication volume and a model to 1,024 ranks"): the counted communication
# volume (benchmarks/comm_volume.py, 1-D and 2-D grids) and the weak and strong scaling
# (benchmarks/scaling.py) at this job's rank count. Submit from the repository root after
# `make setup`, one job per rank count, e.g. (128 cores a node):
#   sbatch --nodes=1 --ntasks=16 slurm/comm_model.sbatch
#   sbatch --nodes=8 --ntasks=1024 --time=01:00:00 slurm/comm_model.sbatch
#   N=1000000 WEAK=1000 sbatch --nodes=8 --ntasks=1024 slurm/comm_model.sbatch
# Environment: N (floes of the counted and strong-scaling field, default 64000), WEAK
# (floes per rank of the weak-scaling run, default 1000), STEPS (timed steps, default
# 20), DT (default 1e-4), SKIN (halo skin m, default 100), BASELINE (1-rank
# floe-steps/s, printed efficiency), SRUN_MPI (srun --mpi value, e.g. pmix).
#SBATCH --job-name=pdem-comm-model
#SBATCH --nodes=1
#SBATCH --ntasks=16
#SBATCH --cpus-per-task=1
#SBATCH --time=00:30:00
#SBATCH --output=output/%x-%j.log
set -euo pipefail
mkdir -p output

# One thread per rank: the model is for one core per rank.
export OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1

n="${N:-64000}"
common=(--dt "${DT:-1e-4}" --skin "${SKIN:-100}")
scaling=(--steps "${STEPS:-20}" "${common[@]}")
if [[ -n "${BASELINE:-}" ]]; then
    scaling+=(--baseline "$BASELINE")
fi

srun_opts=(--cpu-bind=cores)
if [[ -n "${SRUN_MPI:-}" ]]; then
    srun_opts+=(--mpi="$SRUN_MPI")
fi

echo "job ${SLURM_JOB_ID:-?}: ${SLURM_NTASKS:-?} tasks on ${SLURM_JOB_NUM_NODES:-?} node(s)" \
     "(${SLURM_JOB_NODELIST:-?}); N=$n WEAK=${WEAK:-1000}"
for dims in 1d 2d; do
    srun "${srun_opts[@]}" .venv/bin/python -m mpi4py benchmarks/comm_volume.py \
        --n "$n" --dims "$dims" --steps 3 "${common[@]}"
done
srun "${srun_opts[@]}" .venv/bin/python -m mpi4py benchmarks/scaling.py --sizes "$n" \
    "${scaling[@]}"
srun "${srun_opts[@]}" .venv/bin/python -m mpi4py benchmarks/scaling.py \
    --weak "${WEAK:-1000}" "${scaling[@]}"
