#!/usr/bin/env bash
# Issue 18's before/after table: the same benchmarks for two checkouts, one after the other.
#
#   benchmarks/side_by_side.sh BEFORE_TREE AFTER_TREE [PYTHON]
#
# e.g. git worktree add --detach /tmp/before <commit>; benchmarks/side_by_side.sh /tmp/before .
# Each tree's pdem is imported through PYTHONPATH (one venv, PYTHON, for both; default this
# checkout's .venv/bin/python). Prints the step benchmark (1,000 and 16,000 floes, one core),
# the 16,000-floe scaling on 1 and 2 ranks, the derived communication volume at 64,000 floes,
# the main job (make shear's command, 2 ranks; output/ of each tree), and for the after tree
# a million floes on 2 ranks. Run it on an idle machine (about 20 minutes).
set -euo pipefail
before=$(cd "$1" && pwd)
after=$(cd "$2" && pwd)
PY=${3:-$(pwd)/.venv/bin/python}
MPI="mpirun --allow-run-as-root --oversubscribe"
uptime
for w in "$before" "$after"; do
  echo "===== step.py $w"
  (cd "$w" && PYTHONPATH=$w $PY benchmarks/step.py --sizes 1000 16000 --steps 50 --repeat 3 \
     | grep -A4 "floes  contacts")
done
for w in "$before" "$after"; do
  for n in 1 2; do
    echo "===== scaling.py $w, $n rank(s)"
    (cd "$w" && $MPI -n $n -x PYTHONPATH=$w $PY -m mpi4py benchmarks/scaling.py --sizes 16000 \
       --steps 20 | tail -4)
  done
done
for w in "$before" "$after"; do
  echo "===== comm_volume.py --derive $w"
  (cd "$w" && PYTHONPATH=$w $PY benchmarks/comm_volume.py --derive --n 64000 --ranks 2 4 8 16 \
     | tail -6)
done
for w in "$before" "$after"; do
  echo "===== main job $w"
  (cd "$w" && MPIRUN="$MPI" /usr/bin/time -f "wall %e s" tools/pdemrun -n 2 -x PYTHONPATH=$w \
     $PY -m mpi4py drivers/shear.py --overwrite 2>&1 | tail -8)
done
echo "===== million.py, 2 ranks, $after"
(cd "$after" && $MPI -n 2 -x PYTHONPATH=$after $PY -m mpi4py benchmarks/million.py \
   --sizes 1048576 --steps 3 | tail -6)
uptime
