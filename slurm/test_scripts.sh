#!/bin/bash
# Checks slurm/run.sbatch, slurm/sweep.sbatch and slurm/pdem_lib.sh without Slurm: fake
# srun, sbatch and scontrol on PATH log their arguments and return chosen statuses, in
# a scratch copy of the repository layout (nothing runs pdem).
#   bash slurm/test_scripts.sh        # prints PASS/FAIL per check; exit 1 on any FAIL
set -uo pipefail

here=$(cd "$(dirname "$0")" && pwd)
tmp=$(mktemp -d "${TMPDIR:-/tmp}/pdem-slurm-test.XXXXXX")
trap 'rm -rf "$tmp"' EXIT
bin=$tmp/bin
repo=$tmp/repo
logs=$tmp/logs
mkdir -p "$bin" "$repo/drivers" "$repo/.venv/bin" "$repo/slurm" "$logs"
cp "$here"/pdem_lib.sh "$here"/run.sbatch "$here"/sweep.sbatch "$repo/slurm/"
touch "$repo/drivers/shear.py" "$repo/drivers/uniaxial.py"
printf '#!/bin/sh\nexit 0\n' > "$repo/.venv/bin/python"

# srun: log the command line; FAKE_SRUN_CKPT: a checkpoint file to create; FAKE_SRUN_STOPPED=1:
# print rank 0's line after a signal, =none: its line for a signal before the run had
# anything to save (no checkpoint); exit FAKE_SRUN_STATUS, or with FAKE_SRUN_STATUSES
# ("75 0"), the n-th word for the n-th srun of the test (the last word from then on).
cat > "$bin/srun" <<'EOF'
#!/bin/bash
echo "$*" >> "$FAKE_LOGS/srun.log"
if [[ -n ${FAKE_SRUN_CKPT:-} ]]; then
    mkdir -p "$(dirname "$FAKE_SRUN_CKPT")" && touch "$FAKE_SRUN_CKPT"
fi
if [[ ${FAKE_SRUN_STOPPED:-0} == 1 ]]; then
    echo "stopped by signal 15: checkpoint $FAKE_SRUN_CKPT; continue with --restart latest"
elif [[ ${FAKE_SRUN_STOPPED:-0} == none ]]; then
    echo "stopped by signal 15: checkpoint none (nothing new to save: before the run was" \
        "set up); run the same command again"
fi
if [[ -n ${FAKE_SRUN_STATUSES:-} ]]; then
    read -r -a statuses <<< "$FAKE_SRUN_STATUSES"
    n=$(wc -l < "$FAKE_LOGS/srun.log")
    ((n > ${#statuses[@]})) && n=${#statuses[@]}
    exit "${statuses[n - 1]}"
fi
exit "${FAKE_SRUN_STATUS:-0}"
EOF
# sbatch: log PDEM_RESUBMIT, whether SLURM_NTASKS leaked, and the arguments; with
# FAKE_SBATCH_RUN=1 run the script at once as the next job (a whole chain in one go).
cat > "$bin/sbatch" <<'EOF'
#!/bin/bash
echo "PDEM_RESUBMIT=${PDEM_RESUBMIT-unset} SLURM_NTASKS=${SLURM_NTASKS-unset} ARGS: $*" \
    >> "$FAKE_LOGS/sbatch.log"
echo "Submitted batch job 2000"
if [[ ${FAKE_SBATCH_RUN:-0} == 1 ]]; then
    script=${*: -1}
    SLURM_JOB_ID=$((2000 + PDEM_RESUBMIT)) SLURM_NTASKS=8 SLURM_JOB_NUM_NODES=1 \
        SLURM_JOB_NAME=pdem-run bash "$script" > "$FAKE_LOGS/job-$PDEM_RESUBMIT.out" 2>&1
    echo "job exit $?" >> "$FAKE_LOGS/sbatch.log"
fi
exit "${FAKE_SBATCH_STATUS:-0}"
EOF
# scontrol show job -o ID: the fields pdem_lib.sh reads (Command= from FAKE_COMMAND).
cat > "$bin/scontrol" <<'EOF'
#!/bin/bash
echo "JobId=${*: -1} JobName=pdem-run UserId=u(1) JobState=RUNNING TimeLimit=${FAKE_TIMELIMIT:-01:00:00} NumNodes=1 NumCPUs=8 NumTasks=8 Command=${FAKE_COMMAND-} WorkDir=$PWD StdOut=$PWD/output/x.log"
EOF
chmod +x "$bin"/* "$repo/.venv/bin/python"

fails=0
passes=0
check() {  # check DESCRIPTION COMMAND...
    local what=$1
    shift
    if "$@"; then
        echo "PASS: $what"
        passes=$((passes + 1))
    else
        echo "FAIL: $what"
        fails=$((fails + 1))
        [[ -f $logs/out ]] && sed 's/^/    | /' "$logs/out"
    fi
}
has() { grep -q -e "$2" "$1" 2>/dev/null; }
lacks() { ! grep -q -e "$2" "$1" 2>/dev/null; }
lines() { [[ -f $1 ]] && [[ $(wc -l < "$1") -eq $2 ]]; }
is() { [[ $1 == "$2" ]]; }

# job SCRIPT [VAR=VALUE...]: run SCRIPT as a job of 8 tasks on one node (id 1000), from a
# clean output/ and clean logs; sets $rc; output in $logs/out.
job() {
    local script=$1
    shift
    rm -f "$logs"/*
    (cd "$repo" && env -i PATH="$bin:/usr/bin:/bin" HOME="$tmp" TMPDIR="$tmp" \
        FAKE_LOGS="$logs" FAKE_COMMAND="$repo/$script" \
        SLURM_JOB_ID=1000 SLURM_NTASKS=8 SLURM_JOB_NUM_NODES=1 SLURM_JOB_NAME=pdem-run \
        SLURM_JOB_PARTITION=compute SLURM_JOB_ACCOUNT=ice SLURM_SUBMIT_DIR="$repo" \
        "$@" bash "$script" > "$logs/out" 2>&1)
    rc=$?
}
fresh() { rm -rf "$repo/output"; mkdir -p "$repo/output"; }
ckpt() { touch "$repo/output/$1"; }

echo "== (a) first run: no checkpoint, no --restart; status 0: done, no resubmission"
fresh
job slurm/run.sbatch
check "exit 0" is "$rc" 0
check "one srun" lines "$logs/srun.log" 1
check "srun runs the venv python -m mpi4py on the driver with --output" \
    has "$logs/srun.log" "^\.venv/bin/python -m mpi4py drivers/shear.py --output output/shear.h5 "
check "checkpoints on (wall interval 600 s) so SIGTERM is caught" \
    has "$logs/srun.log" "--set output.checkpoint_wall_interval=600"
check "no --restart" lacks "$logs/srun.log" "--restart"
check "no --overwrite" lacks "$logs/srun.log" "--overwrite"
check "(d) status 0: no sbatch" lacks "$logs/sbatch.log" .

echo "== (b) a checkpoint exists: --restart latest"
fresh
ckpt shear.ckpt-0000001000.h5
job slurm/run.sbatch
check "exit 0" is "$rc" 0
check "--restart latest" has "$logs/srun.log" "--restart latest"
check "the log names the newest checkpoint" has "$logs/out" "shear.ckpt-0000001000.h5"
check "no sbatch" lacks "$logs/sbatch.log" .

echo "== faulty, partial and other runs' checkpoints do not count"
fresh
ckpt shear.ckpt-0000001000.faulty.h5
ckpt shear.ckpt-0000002000.h5.partial
ckpt shear2.ckpt-0000001000.h5
ckpt shear_30kPa.ckpt-0000001000.h5
job slurm/run.sbatch
check "no --restart" lacks "$logs/srun.log" "--restart"

echo "== (c) status 75: exactly one resubmission, PDEM_RESUBMIT incremented"
fresh
job slurm/run.sbatch PDEM_RESUBMIT=2 FAKE_SRUN_STATUS=75 \
    FAKE_SRUN_CKPT="$repo/output/shear.ckpt-0000005000.h5"
check "exit 0" is "$rc" 0
check "one sbatch" lines "$logs/sbatch.log" 1
check "PDEM_RESUBMIT=3 in sbatch's environment" has "$logs/sbatch.log" "^PDEM_RESUBMIT=3 "
check "--export=ALL,PDEM_RESUBMIT=3" has "$logs/sbatch.log" "--export=ALL,PDEM_RESUBMIT=3"
check "after this job: --dependency=afterany:1000" has "$logs/sbatch.log" "--dependency=afterany:1000"
check "same time limit (scontrol TimeLimit)" has "$logs/sbatch.log" "--time=01:00:00"
check "same nodes and tasks" has "$logs/sbatch.log" "--nodes=1 --ntasks=8"
check "same partition and account" has "$logs/sbatch.log" "--partition=compute --account=ice"
check "same job name" has "$logs/sbatch.log" "--job-name=pdem-run"
check "the script from scontrol's Command=" has "$logs/sbatch.log" " $repo/slurm/run.sbatch$"
check "this job's SLURM_* kept out of the next" has "$logs/sbatch.log" "SLURM_NTASKS=unset"
check "not an array job: no --array" lacks "$logs/sbatch.log" "--array"

echo "== the script path without scontrol: PDEM_SCRIPT, else slurm/run.sbatch"
fresh
job slurm/run.sbatch FAKE_SRUN_STATUS=75 FAKE_SRUN_CKPT="$repo/output/shear.ckpt-0000005000.h5" \
    FAKE_COMMAND=
check "exit 0" is "$rc" 0
check "default slurm/run.sbatch" has "$logs/sbatch.log" " slurm/run.sbatch$"
fresh
job slurm/run.sbatch FAKE_SRUN_STATUS=75 FAKE_SRUN_CKPT="$repo/output/shear.ckpt-0000005000.h5" \
    PDEM_SCRIPT="$repo/slurm/run.sbatch" FAKE_COMMAND=/nowhere.sbatch PDEM_TIME=2-00:00:00 \
    PDEM_SBATCH_ARGS="--mem=0 --constraint=x"
check "PDEM_SCRIPT wins" has "$logs/sbatch.log" " $repo/slurm/run.sbatch$"
check "PDEM_TIME wins" has "$logs/sbatch.log" "--time=2-00:00:00"
check "PDEM_SBATCH_ARGS added" has "$logs/sbatch.log" "--mem=0 --constraint=x"

echo "== (e) MAX_RESUBMITS stops the chain"
fresh
job slurm/run.sbatch PDEM_RESUBMIT=10 FAKE_SRUN_STATUS=75 \
    FAKE_SRUN_CKPT="$repo/output/shear.ckpt-0000005000.h5"
check "exit 75" is "$rc" 75
check "no sbatch at PDEM_RESUBMIT=10 (default MAX_RESUBMITS=10)" lacks "$logs/sbatch.log" .
check "says how to continue" has "$logs/out" "MAX_RESUBMITS=10"
check "continue with PDEM_RESUBMIT=1 (0 would let OVERWRITE=1 start afresh)" \
    has "$logs/out" "PDEM_RESUBMIT=1 (it restarts from"
fresh
job slurm/run.sbatch PDEM_RESUBMIT=2 MAX_RESUBMITS=2 FAKE_SRUN_STATUS=75 \
    FAKE_SRUN_CKPT="$repo/output/shear.ckpt-0000005000.h5"
check "no sbatch at PDEM_RESUBMIT=MAX_RESUBMITS=2" lacks "$logs/sbatch.log" .

echo "== a whole chain: every job stops with 75, MAX_RESUBMITS=3"
fresh
job slurm/run.sbatch MAX_RESUBMITS=3 FAKE_SRUN_STATUS=75 FAKE_SBATCH_RUN=1 \
    FAKE_SRUN_CKPT="$repo/output/shear.ckpt-0000005000.h5"
check "4 sruns (the job and 3 resubmissions)" lines "$logs/srun.log" 4
check "3 resubmissions" is "$(grep -c '^PDEM_RESUBMIT=' "$logs/sbatch.log")" 3
check "PDEM_RESUBMIT=1, 2, 3 in turn" \
    is "$(grep -o '^PDEM_RESUBMIT=[0-9]*' "$logs/sbatch.log" | tr '\n' ' ')" \
    "PDEM_RESUBMIT=1 PDEM_RESUBMIT=2 PDEM_RESUBMIT=3 "
check "only the first srun starts afresh" \
    is "$(grep -c -e '--restart latest' "$logs/srun.log")" 3
check "the last job stops with 75" has "$logs/sbatch.log" "job exit 75"

echo "== other statuses are errors"
fresh
job slurm/run.sbatch FAKE_SRUN_STATUS=1
check "exit 1" is "$rc" 1
check "no sbatch" lacks "$logs/sbatch.log" .
check "says the status" has "$logs/out" "srun exited with status 1"

echo "== 75 without a checkpoint: stopped before the run had anything to save: resubmit"
# (until pdem caught signals from process start, 75 without a checkpoint was an error
# that ended the chain; now it is a signal during the imports, Numba compilation or
# set-up, and the next job starts the run again)
fresh
job slurm/run.sbatch FAKE_SRUN_STATUS=75 FAKE_SRUN_STOPPED=none
check "exit 0" is "$rc" 0
check "no checkpoint was made" is "$(find "$repo/output" -name '*.ckpt-*' | wc -l)" 0
check "one sbatch" lines "$logs/sbatch.log" 1
check "PDEM_RESUBMIT=1 in sbatch's environment" has "$logs/sbatch.log" "^PDEM_RESUBMIT=1 "
check "--export=ALL,PDEM_RESUBMIT=1" has "$logs/sbatch.log" "--export=ALL,PDEM_RESUBMIT=1"
check "after this job, same shape" has "$logs/sbatch.log" \
    "--dependency=afterany:1000 .*--nodes=1 --ntasks=8 --time=01:00:00"
check "the log says nothing was saved" has "$logs/out" "nothing to save"
check "not an error" lacks "$logs/out" "error"
fresh
job slurm/run.sbatch FAKE_SRUN_STATUS=75
check "without rank 0's line too (output not seen): resubmits" lines "$logs/sbatch.log" 1
fresh
job slurm/run.sbatch FAKE_SRUN_STATUS=137 FAKE_SRUN_STOPPED=none
check "an abort that lost the 75, 'checkpoint none' line: exit 0" is "$rc" 0
check "an abort that lost the 75, 'checkpoint none' line: resubmits" lines "$logs/sbatch.log" 1
fresh
job slurm/run.sbatch FAKE_SRUN_STATUS=137
check "137 without the line: still an error" is "$rc" 137
check "137 without the line: no sbatch" lacks "$logs/sbatch.log" .
fresh
job slurm/run.sbatch PDEM_RESUBMIT=10 FAKE_SRUN_STATUS=75 FAKE_SRUN_STOPPED=none
check "MAX_RESUBMITS reached: exit 75" is "$rc" 75
check "MAX_RESUBMITS reached: no sbatch" lacks "$logs/sbatch.log" .
check "MAX_RESUBMITS reached: says the run starts again" has "$logs/out" \
    "starts the run from the beginning"

echo "== a chain: the first job stopped with nothing saved, the next starts afresh and completes"
fresh
job slurm/run.sbatch FAKE_SRUN_STATUSES="75 0" FAKE_SRUN_STOPPED=none FAKE_SBATCH_RUN=1
check "exit 0" is "$rc" 0
check "2 sruns" lines "$logs/srun.log" 2
check "one resubmission, PDEM_RESUBMIT=1" \
    is "$(grep -o '^PDEM_RESUBMIT=[0-9]*' "$logs/sbatch.log" | tr '\n' ' ')" "PDEM_RESUBMIT=1 "
check "the next job starts without --restart latest" lacks "$logs/srun.log" "--restart"
check "the next job runs the same command line" \
    is "$(sed -n 2p "$logs/srun.log")" "$(sed -n 1p "$logs/srun.log")"
check "the next job completes the run" has "$logs/job-1.out" "run complete: output/shear.h5"
check "the next job is not resubmitted" has "$logs/sbatch.log" "job exit 0"
fresh
ckpt shear.ckpt-0000001000.h5
touch "$repo/output/shear.h5"
job slurm/run.sbatch OVERWRITE=1 FAKE_SRUN_STATUSES="75 0" FAKE_SRUN_STOPPED=none \
    FAKE_SBATCH_RUN=1
check "OVERWRITE=1: the old checkpoint deleted" is "$(find "$repo/output" -name '*.ckpt-*' | wc -l)" 0
check "OVERWRITE=1: the next job, still without a checkpoint, overwrites again" \
    is "$(grep -c -e '--overwrite$' "$logs/srun.log")" 2
check "OVERWRITE=1: no --restart" lacks "$logs/srun.log" "--restart"

echo "== an MPI abort that lost the 75: rank 0's 'stopped by signal' line counts"
fresh
job slurm/run.sbatch FAKE_SRUN_STATUS=137 FAKE_SRUN_STOPPED=1 \
    FAKE_SRUN_CKPT="$repo/output/shear.ckpt-0000005000.h5"
check "exit 0" is "$rc" 0
check "one sbatch" lines "$logs/sbatch.log" 1

echo "== OVERWRITE=1: only the first job of a chain overwrites"
fresh
ckpt shear.ckpt-0000001000.h5
ckpt shear.ckpt-0000002000.h5
job slurm/run.sbatch OVERWRITE=1
check "--overwrite" has "$logs/srun.log" "--overwrite"
check "no --restart" lacks "$logs/srun.log" "--restart"
check "old checkpoints deleted" is "$(find "$repo/output" -name 'shear.ckpt-*' | wc -l)" 0
fresh
ckpt shear.ckpt-0000001000.h5
job slurm/run.sbatch OVERWRITE=1 PDEM_RESUBMIT=1
check "resubmitted job: --restart latest" has "$logs/srun.log" "--restart latest"
check "resubmitted job: no --overwrite" lacks "$logs/srun.log" "--overwrite"

echo "== DRIVER, OUTPUT, EXTRA_ARGS, PDEM_VENV, CHECKPOINT_WALL_INTERVAL, SRUN_MPI"
fresh
mkdir -p "$repo/output/sub"
touch "$repo/output/sub/ridge.ckpt-0000000042.h5"
job slurm/run.sbatch DRIVER=drivers/uniaxial.py OUTPUT=output/sub/ridge.h5 \
    EXTRA_ARGS="--set domain.size=[30e3,30e3] --t-end 50" CHECKPOINT_WALL_INTERVAL= \
    PDEM_VENV= PATH="$repo/.venv/bin:$bin:/usr/bin:/bin" SRUN_MPI=pmix
check "exit 0" is "$rc" 0
check "the command line in order" has "$logs/srun.log" \
    "^--mpi=pmix python -m mpi4py drivers/uniaxial.py --output output/sub/ridge.h5 --restart latest --set domain.size=\[30e3,30e3\] --t-end 50$"
fresh
job slurm/run.sbatch DRIVER=drivers/missing.py
check "a missing driver: exit 2" is "$rc" 2
check "a missing driver: no srun" lacks "$logs/srun.log" .

echo "== the ensemble sweep through run.sbatch: per-strength checkpoints count"
fresh
ckpt shear_70kPa.ckpt-0000001000.h5
job slurm/run.sbatch EXTRA_ARGS=--sweep
check "--restart latest --sweep" has "$logs/srun.log" "--restart latest --sweep$"

echo "== sweep.sbatch: one strength per array index, resubmits only its own index"
fresh
job slurm/sweep.sbatch SLURM_ARRAY_TASK_ID=3 SLURM_JOB_NAME=pdem-sweep
check "exit 0" is "$rc" 0
check "index 3: 90 kPa, its own output" has "$logs/srun.log" \
    "drivers/shear.py --output output/shear_90kPa.h5 --set output.checkpoint_wall_interval=600 --set bond.sigma_n=90e3$"
check "no --restart" lacks "$logs/srun.log" "--restart"
fresh
ckpt shear_90kPa.ckpt-0000001000.h5
ckpt shear_30kPa.ckpt-0000009000.h5
job slurm/sweep.sbatch SLURM_ARRAY_TASK_ID=3 SLURM_JOB_NAME=pdem-sweep FAKE_SRUN_STATUS=75 \
    FAKE_SRUN_CKPT="$repo/output/shear_90kPa.ckpt-0000002000.h5" EXTRA_ARGS="--t-end 100"
check "exit 0" is "$rc" 0
check "restarts from its own checkpoint" has "$logs/srun.log" \
    "--output output/shear_90kPa.h5 .*--restart latest --set bond.sigma_n=90e3 --t-end 100$"
check "the log names its own newest checkpoint" has "$logs/out" "shear_90kPa.ckpt-0000002000.h5"
check "one sbatch" lines "$logs/sbatch.log" 1
check "--array=3" has "$logs/sbatch.log" "--array=3"
check "the sweep script" has "$logs/sbatch.log" " $repo/slurm/sweep.sbatch$"
fresh
job slurm/sweep.sbatch SLURM_ARRAY_TASK_ID=0 SWEEP_STRENGTHS="10 20" SWEEP_OUTPUT=output/s
check "SWEEP_STRENGTHS, SWEEP_OUTPUT" has "$logs/srun.log" \
    "--output output/s_10kPa.h5 .*--set bond.sigma_n=10e3$"
fresh
job slurm/sweep.sbatch SLURM_ARRAY_TASK_ID=5
check "index 5 of 0-4: exit 2" is "$rc" 2
check "index 5 of 0-4: no srun" lacks "$logs/srun.log" .
fresh
job slurm/sweep.sbatch
check "not an array job: exit 2" is "$rc" 2

echo "$passes passed, $fails failed"
((fails == 0))
