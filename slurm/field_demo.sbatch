#!/bin/bash
# Batch job for a SLURM cluster: the field demo on 2 ranks.
# Submit from the repository root after `make setup`:  sbatch slurm/field_demo.sbatch
#SBATCH --job-name=pdem-field-demo
#SBATCH --ntasks=2
#SBATCH --time=00:10:00
#SBATCH --output=output/%x-%j.log
set -euo pipefail
mkdir -p output
srun .venv/bin/python -m mpi4py drivers/field_demo.py --output "output/field_demo-${SLURM_JOB_ID}.png"
