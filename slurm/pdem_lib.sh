# shellcheck shell=bash
# Shared by slurm/run.sbatch and slurm/sweep.sbatch (sourced, not run): one pdem run
# inside a Slurm job, with restart from the latest checkpoint and resubmission when
# the time limit stopped it. slurm/README.md describes the cycle; slurm/test_scripts.sh
# checks it with fake srun/sbatch/scontrol.
#
#   pdem_run DRIVER OUTPUT [DRIVER ARGS...]
#
# 1. Restart detection: if OUTPUT has a complete checkpoint beside it
#    (<OUTPUT stem>.ckpt-<10 digits>.h5, the names pdem.checkpoint writes; a
#    .faulty.h5 or .partial never counts), the driver gets --restart latest.
#    With --sweep among the args, the checkpoints of every strength count
#    (<stem>_<k>kPa.ckpt-*.h5; drivers/shear.py restarts each from its own).
#    OVERWRITE=1 on the first job of a chain (PDEM_RESUBMIT=0) starts afresh
#    instead: it deletes the old checkpoints of OUTPUT and passes --overwrite. A
#    later job of such a chain that finds no checkpoint (the earlier jobs were
#    stopped before they had anything to save) passes --overwrite again, since the
#    old output the chain is to replace is still there.
# 2. srun: $PDEM_PYTHON (default $PDEM_VENV/bin/python, PDEM_VENV=.venv; an empty
#    PDEM_VENV means `python` on PATH, e.g. from a module) -m mpi4py DRIVER
#    --output OUTPUT [--set output.checkpoint_wall_interval=$CHECKPOINT_WALL_INTERVAL]
#    [--restart latest | --overwrite] ARGS... ; SRUN_MPI (srun --mpi=) and SRUN_ARGS
#    (more srun options, split on blanks) as in slurm/scaling.sbatch.
#    pdem catches the stop signals (SIGTERM, SIGINT, SIGUSR1) in every run with an
#    output file, from process start, checkpoint cadence or not; the wall interval
#    (CHECKPOINT_WALL_INTERVAL, default 600 wall seconds) is passed so that a long
#    job also checkpoints periodically (what a crash, a node failure or a plain
#    scancel loses). Set it empty to leave the cadence to the config file or to
#    ARGS (a later --set of the same key wins).
# 3. The status of srun:
#      0   the run is complete: return 0.
#      75  (pdem.checkpoint.EXIT_CHECKPOINTED) stopped by a stop signal: after
#          writing a checkpoint, or before the ranks were stepping with nothing new
#          to save (rank 0: "checkpoint none": the signal came during the imports,
#          Numba compilation or set-up; a restarted run's checkpoint still holds
#          it): resubmit this job script (pdem_resubmit), return 0. The next job
#          restarts from the latest checkpoint, or, when there is none, starts the
#          run again (no --restart). With PDEM_RESUBMIT >= MAX_RESUBMITS (default
#          10) stop the chain, return 75.
#      any other status is an error: print it, return it. One exception: if rank 0
#      printed "stopped by signal N: checkpoint ..." (pdem.cli.stopped, printed only
#      once the checkpoint is complete, or "checkpoint none" when there was nothing
#      to save), the run counts as stopped with 75 whatever the status. Under
#      `python -m mpi4py` a non-zero exit becomes MPI_Abort(75), and some MPI/PMI
#      stacks turn an abort into another srun status (1, 137, ...).
#
# pdem_resubmit: sbatch the same script again after this job ends
# (--dependency=afterany:$SLURM_JOB_ID), with the same nodes, tasks, cpus per task,
# time limit, partition, account, QOS and job name, the same array index (a sweep
# task resubmits only itself), the whole environment (--export=ALL) and
# PDEM_RESUBMIT incremented; PDEM_SBATCH_ARGS adds sbatch options (memory,
# constraint, gres, ...: split on blanks). Inside a job $0 is the spooled copy, so
# the script path comes from PDEM_SCRIPT, else from `scontrol show job`'s Command=,
# else from the caller's default (PDEM_DEFAULT_SCRIPT). The SLURM_* variables of
# this job (but SLURM_CONF) are removed from sbatch's environment, so that the next
# job does not inherit this one's.

PDEM_EXIT_CHECKPOINTED=75
PDEM_CKPT_DIGITS='[0-9][0-9][0-9][0-9][0-9][0-9][0-9][0-9][0-9][0-9]'

pdem_say() { echo "pdem-slurm: $*"; }
pdem_err() { echo "pdem-slurm: error: $*" >&2; }

# The checkpoint glob of OUTPUT (pdem.checkpoint.checkpoint_path: <stem>.ckpt-N.h5
# beside it, stem = the file name less its last suffix); $2 = 1: those of a --sweep.
pdem_checkpoint_glob() {
    local output=$1 sweep=${2:-0} dir base stem
    dir=$(dirname -- "$output")
    base=$(basename -- "$output")
    stem=${base%.*}
    [[ -n $stem ]] || stem=$base
    if [[ $sweep == 1 ]]; then
        stem="${stem}_*kPa"
    fi
    printf '%s/%s.ckpt-%s.h5\n' "$dir" "$stem" "$PDEM_CKPT_DIGITS"
}

# Print the newest checkpoint of OUTPUT (by step, as pdem's --restart latest picks it);
# status 1 when there is none.
pdem_latest_checkpoint() {
    local pattern found
    pattern=$(pdem_checkpoint_glob "$1" "${2:-0}")
    compgen -G "$pattern" >/dev/null || return 1
    found=$(compgen -G "$pattern" | sort | tail -n 1)
    printf '%s\n' "$found"
}

# One field of `scontrol show job -o $SLURM_JOB_ID` (empty when unknown).
pdem_job_field() {
    local key=$1 line
    [[ -n ${SLURM_JOB_ID:-} ]] || return 0
    line=$(scontrol show job -o "$SLURM_JOB_ID" 2>/dev/null) || return 0
    if [[ $key == Command && $line =~ (^|[[:space:]])Command=(.*)[[:space:]]WorkDir= ]]; then
        printf '%s\n' "${BASH_REMATCH[2]}"  # a path may hold blanks
    elif [[ $line =~ (^|[[:space:]])$key=([^[:space:]]*) ]]; then
        printf '%s\n' "${BASH_REMATCH[2]}"
    fi
}

# The job script to submit again.
pdem_script_path() {
    local script=${PDEM_SCRIPT:-}
    if [[ -z $script ]]; then
        script=$(pdem_job_field Command)
        [[ $script == "(null)" ]] && script=""
    fi
    [[ -n $script ]] || script=${PDEM_DEFAULT_SCRIPT:-slurm/run.sbatch}
    if [[ $script != /* && -n ${SLURM_SUBMIT_DIR:-} && ! -e $script ]]; then
        script="$SLURM_SUBMIT_DIR/$script"
    fi
    printf '%s\n' "$script"
}

# sbatch this job's script again, to run after this job; $1 = the next PDEM_RESUBMIT.
pdem_resubmit() {
    local next=$1 script limit
    local -a opts extra
    script=$(pdem_script_path)
    if [[ ! -r $script ]]; then
        pdem_err "cannot find the job script to resubmit ($script); set PDEM_SCRIPT"
        return 1
    fi
    opts=(--dependency="afterany:${SLURM_JOB_ID:?not inside a Slurm job}"
          --export="ALL,PDEM_RESUBMIT=$next")
    [[ -n ${SLURM_JOB_NAME:-} ]] && opts+=(--job-name="$SLURM_JOB_NAME")
    [[ -n ${SLURM_JOB_NUM_NODES:-} ]] && opts+=(--nodes="$SLURM_JOB_NUM_NODES")
    [[ -n ${SLURM_NTASKS:-} ]] && opts+=(--ntasks="$SLURM_NTASKS")
    [[ -n ${SLURM_CPUS_PER_TASK:-} ]] && opts+=(--cpus-per-task="$SLURM_CPUS_PER_TASK")
    limit=${PDEM_TIME:-$(pdem_job_field TimeLimit)}
    [[ -n $limit && $limit != UNLIMITED && $limit != "Partition_Limit" ]] &&
        opts+=(--time="$limit")
    [[ -n ${SLURM_JOB_PARTITION:-} ]] && opts+=(--partition="$SLURM_JOB_PARTITION")
    [[ -n ${SLURM_JOB_ACCOUNT:-} ]] && opts+=(--account="$SLURM_JOB_ACCOUNT")
    [[ -n ${SLURM_JOB_QOS:-} ]] && opts+=(--qos="$SLURM_JOB_QOS")
    [[ -n ${SLURM_ARRAY_TASK_ID:-} ]] && opts+=(--array="$SLURM_ARRAY_TASK_ID")
    read -r -a extra <<< "${PDEM_SBATCH_ARGS:-}"
    opts+=("${extra[@]}")
    pdem_say "resubmitting ($next of at most ${MAX_RESUBMITS:-10}): sbatch ${opts[*]} $script"
    (
        # the next job gets its own SLURM_* values, not stale copies of this job's
        while read -r var; do
            [[ $var == SLURM_CONF ]] || unset "$var"
        done < <(compgen -v SLURM_ || true)
        PDEM_RESUBMIT=$next exec sbatch "${opts[@]}" "$script"
    )
}

# See the header.
pdem_run() {
    if (($# < 2)); then
        pdem_err "usage: pdem_run DRIVER OUTPUT [ARGS...]"
        return 2
    fi
    local driver=$1 output=$2
    shift 2
    local -a args=("$@") cmd srun_opts extra_srun
    local resubmit=${PDEM_RESUBMIT:-0} max=${MAX_RESUBMITS:-10} sweep=0 a py pattern
    local status log latest resume stopped=0 errexit=0
    if [[ ! $resubmit =~ ^[0-9]+$ || ! $max =~ ^[0-9]+$ ]]; then
        pdem_err "PDEM_RESUBMIT ($resubmit) and MAX_RESUBMITS ($max) must be whole numbers"
        return 2
    fi
    for a in "${args[@]}"; do
        [[ $a == --sweep ]] && sweep=1
    done
    if [[ ! -f $driver ]]; then
        pdem_err "no driver $driver here ($(pwd)); submit from the repository root"
        return 2
    fi
    if [[ -n ${PDEM_PYTHON:-} ]]; then
        py=$PDEM_PYTHON
    elif [[ -n ${PDEM_VENV-.venv} ]]; then
        py=${PDEM_VENV-.venv}/bin/python
    else
        py=python
    fi
    if ! command -v "$py" >/dev/null; then
        pdem_err "no python at $py: build the venv (slurm/README.md) or set PDEM_VENV"
        return 2
    fi
    mkdir -p -- "$(dirname -- "$output")"
    pdem_say "job ${SLURM_JOB_ID:-?} (resubmission $resubmit of at most $max):" \
        "${SLURM_NTASKS:-?} tasks on ${SLURM_JOB_NUM_NODES:-?} node(s) (${SLURM_JOB_NODELIST:-?})"

    cmd=("$py" -m mpi4py "$driver" --output "$output")
    if [[ -n ${CHECKPOINT_WALL_INTERVAL-600} ]]; then
        cmd+=(--set "output.checkpoint_wall_interval=${CHECKPOINT_WALL_INTERVAL-600}")
    fi
    pattern=$(pdem_checkpoint_glob "$output" "$sweep")
    if [[ ${OVERWRITE:-0} == 1 && $resubmit == 0 ]]; then
        if compgen -G "$pattern" >/dev/null; then
            pdem_say "OVERWRITE=1: deleting the old checkpoints $pattern"
            compgen -G "$pattern" | while read -r f; do rm -f -- "$f"; done
        fi
        cmd+=(--overwrite)
    elif latest=$(pdem_latest_checkpoint "$output" "$sweep"); then
        pdem_say "restarting from the latest checkpoint ($latest)"
        cmd+=(--restart latest)
    elif [[ ${OVERWRITE:-0} == 1 ]]; then
        # the earlier jobs of this chain were stopped before they saved anything: the
        # output they were to replace is still there
        pdem_say "OVERWRITE=1 and no checkpoint yet: starting afresh again (--overwrite)"
        cmd+=(--overwrite)
    fi
    cmd+=("${args[@]}")

    srun_opts=()
    [[ -n ${SRUN_MPI:-} ]] && srun_opts+=(--mpi="$SRUN_MPI")
    read -r -a extra_srun <<< "${SRUN_ARGS:-}"
    srun_opts+=("${extra_srun[@]}")

    pdem_say srun "${srun_opts[@]}" "${cmd[@]}"
    log=$(mktemp "${TMPDIR:-/tmp}/pdem-srun.XXXXXX")
    [[ $- == *e* ]] && errexit=1
    set +e  # srun's status is the result, not a reason to stop this script
    srun "${srun_opts[@]}" "${cmd[@]}" | tee "$log"
    status=${PIPESTATUS[0]}
    ((errexit)) && set -e
    grep -q '^stopped by signal [0-9]*: checkpoint ' "$log" && stopped=1
    rm -f -- "$log"

    if ((status == 0)); then
        pdem_say "run complete: $output"
        return 0
    fi
    if ((status != PDEM_EXIT_CHECKPOINTED)); then
        if ((stopped == 0)); then
            pdem_err "srun exited with status $status"
            return "$status"
        fi
        pdem_say "srun exited with status $status, but the driver reported its stop" \
            "(stopped by signal ...): taking it as status $PDEM_EXIT_CHECKPOINTED"
    fi
    if latest=$(pdem_latest_checkpoint "$output" "$sweep"); then
        pdem_say "stopped by a stop signal (the time limit is near, or scancel --signal=TERM);" \
            "latest checkpoint $latest"
        resume="it restarts from $latest"
    else
        # the signal came before the run had anything to save (imports, compilation,
        # set-up): the next job starts the same run again
        pdem_say "stopped by a stop signal before the run's first checkpoint: nothing to save;" \
            "the next job starts it again"
        resume="it starts the run from the beginning"
    fi
    if ((resubmit >= max)); then
        pdem_err "MAX_RESUBMITS=$max resubmissions done: not resubmitting; continue with" \
            "the same command line and PDEM_RESUBMIT=1 ($resume; not 0, with which" \
            "OVERWRITE=1 would delete the checkpoints)"
        return "$PDEM_EXIT_CHECKPOINTED"
    fi
    if ! pdem_resubmit "$((resubmit + 1))"; then
        pdem_err "the resubmission failed; continue by hand with the same command line" \
            "and PDEM_RESUBMIT=$((resubmit + 1)) ($resume)"
        return "$PDEM_EXIT_CHECKPOINTED"
    fi
}
