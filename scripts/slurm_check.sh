#!/usr/bin/env bash
# Runs scripts/slurm_study.sbatch under a real Slurm: a one-node cluster on localhost.
#
#   cargo build --release && sudo bash scripts/slurm_check.sh   # as root; ~3 min on 2 cores (+ apt once)
#
# What it proves, on studies/check.toml (4 cells, about a minute unsharded on 2 cores):
#   1. plain: `SHARDS=2 bash scripts/slurm_study.sbatch` submits a 2-task job array and a merge
#      held by afterok; the merge starts only after both tasks succeed, and its
#      merged/results.json equals one unsharded `xdiff study` run of the same config, timing
#      keys (`*_s`) aside.
#   2. resubmission: one array task is cancelled (scancel) mid-run, after it finished a cell;
#      the merge is then stuck (its afterok can never hold) and is cancelled; the task is
#      resubmitted as the sbatch file's header says (TASKS=0), resumes (skipping its finished
#      cell), a new merge held by afterok on it runs, and results.json is again identical.
# Prints "identical" for each case and exits 0, or names the difference (or the failing job
# and its log) and exits 1.
#
# It installs slurm-wlm and munge with apt when missing, writes munge's key, slurm.conf (the
# node's cores and memory from `slurmd -C`), state, spool and logs into one temp dir, starts
# munged, slurmctld and slurmd on free ports under `nice -n 19` (jobs inherit that niceness),
# and on exit stops exactly those three processes and removes the temp dir. Array tasks ask
# for every core of the node, so they run one after another (one heavy process at a time).
# Not part of `cargo test`. Knobs: XDIFF (binary), CONFIG (study TOML), KEEP=1 keeps the temp
# dir, TIMEOUT (seconds any one wait may take, default 1200).

set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
XDIFF=${XDIFF:-$ROOT/target/release/xdiff}
CONFIG=${CONFIG:-$ROOT/studies/check.toml}
TIMEOUT=${TIMEOUT:-1200}
SBATCH_FILE=$ROOT/scripts/slurm_study.sbatch

say() { echo "slurm_check: $*"; }
die() {
    echo "slurm_check: FAIL: $*" >&2
    exit 1
}

[[ $(id -u) -eq 0 ]] || die "run as root (apt-get, munged and slurmd as root)"
[[ -x $XDIFF ]] || die "no binary at $XDIFF; build it first: cargo build --release"
[[ -f $CONFIG ]] || die "no study config at $CONFIG"
command -v python3 >/dev/null || die "python3 is needed to compare results.json"

# --- packages -----------------------------------------------------------------------------
need=()
for bin in slurmctld slurmd sbatch; do
    command -v "$bin" >/dev/null || need=(slurm-wlm)
done
command -v munged >/dev/null || need+=(munge)
if ((${#need[@]})); then
    say "installing ${need[*]} with apt-get"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
fi

# --- temp dir and cleanup -----------------------------------------------------------------
TMP=$(mktemp -d /tmp/xdiff-slurm-check.XXXXXX)
# munged wants every directory above its socket searchable by all.
chmod 711 "$TMP"
pids=()
cleanup() {
    local rc=$?
    # Jobs still queued or running (a failed case) are cancelled first: their processes
    # belong to slurmstepd, not to the daemons.
    if ((${#pids[@]} == 3)) && [[ -n $(squeue -h -o %A 2>/dev/null) ]]; then
        squeue -h -o %A | xargs -r scancel 2>/dev/null || true
        for _ in $(seq 60); do
            [[ -z $(squeue -h -o %A 2>/dev/null) ]] && break
            sleep 1
        done
    fi
    # Stop exactly the daemons started below (slurmd first), by their pids.
    local i
    for ((i = ${#pids[@]} - 1; i >= 0; i--)); do
        kill "${pids[i]}" 2>/dev/null || true
    done
    for pid in "${pids[@]}"; do
        for _ in $(seq 50); do
            kill -0 "$pid" 2>/dev/null || break
            sleep 0.2
        done
        kill -9 "$pid" 2>/dev/null || true
        wait "$pid" 2>/dev/null || true
    done
    if [[ ${KEEP:-0} == 1 ]]; then
        say "kept $TMP"
    else
        rm -rf "$TMP"
    fi
    exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

mkdir -p "$TMP"/{etc,munge,state,spool,log,runs}
chmod 755 "$TMP/munge"
free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
ctld_port=$(free_port)
slurmd_port=$(free_port)
while [[ $slurmd_port == "$ctld_port" ]]; do slurmd_port=$(free_port); done

# --- munge --------------------------------------------------------------------------------
dd if=/dev/urandom of="$TMP/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$TMP/munge/munge.key"
nice -n 19 munged --foreground --key-file="$TMP/munge/munge.key" \
    --socket="$TMP/munge/munge.socket" --pid-file="$TMP/munge/munged.pid" \
    --seed-file="$TMP/munge/munged.seed" --log-file="$TMP/log/munged.log" \
    >"$TMP/log/munged.out" 2>&1 &
pids+=($!)

# --- slurm.conf: one node, this machine's cores and memory --------------------------------
node=$(hostname -s)
hw=$(slurmd -C | head -1) # NodeName=... CPUs=.. Boards=.. ... RealMemory=..
cpus=$(sed -n 's/.*CPUs=\([0-9]*\).*/\1/p' <<<"$hw")
mem_mb=$(sed -n 's/.*RealMemory=\([0-9]*\).*/\1/p' <<<"$hw")
[[ -n $cpus && -n $mem_mb ]] || die "could not read cores and memory from 'slurmd -C': $hw"
topology=$(sed 's/^NodeName=[^ ]* //; s/ RealMemory=[0-9]*//' <<<"$hw")
cat >"$TMP/etc/slurm.conf" <<EOF
# Written by scripts/slurm_check.sh: a one-node cluster for checking slurm_study.sbatch.
ClusterName=xdiffcheck
SlurmctldHost=$node(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$TMP/munge/munge.socket
StateSaveLocation=$TMP/state
SlurmdSpoolDir=$TMP/spool
SlurmctldPidFile=$TMP/slurmctld.pid
SlurmdPidFile=$TMP/slurmd.pid
SlurmctldLogFile=$TMP/log/slurmctld.log
SlurmdLogFile=$TMP/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU_Memory
ReturnToService=2
MinJobAge=3600
MailProg=/bin/true
NodeName=$node NodeAddr=127.0.0.1 $topology RealMemory=$mem_mb State=UNKNOWN
PartitionName=check Nodes=$node Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF=$TMP/etc/slurm.conf

for _ in $(seq 50); do
    [[ -S $TMP/munge/munge.socket ]] && break
    sleep 0.2
done
[[ -S $TMP/munge/munge.socket ]] || die "munged did not start: $(tail -5 "$TMP"/log/munged.*)"

nice -n 19 slurmctld -D -f "$SLURM_CONF" >"$TMP/log/slurmctld.out" 2>&1 &
pids+=($!)
nice -n 19 slurmd -D -f "$SLURM_CONF" -N "$node" >"$TMP/log/slurmd.out" 2>&1 &
pids+=($!)

state=
for _ in $(seq 120); do
    state=$(sinfo -h -n "$node" -o %T 2>/dev/null || true)
    [[ $state == idle ]] && break
    sleep 0.5
done
[[ $state == idle ]] || die "node $node is '${state:-unreachable}', not idle; logs:
$(tail -n 5 "$TMP"/log/slurm*.log "$TMP"/log/*.out 2>/dev/null)"
say "cluster up: node $node, $cpus CPUs, $mem_mb MB (slurmctld :$ctld_port, slurmd :$slurmd_port)"

# --- helpers ------------------------------------------------------------------------------
# `job_field JOB FIELD`: one field of `scontrol show job`, one line per (array) job.
job_field() { scontrol -o show job "$1" | grep -o "\b$2=[^ ]*" | cut -d= -f2-; }

# `wait_gone JOB...`: until none of the jobs is pending or running.
wait_gone() {
    local t0=$SECONDS
    local jobs reasons
    jobs=$(IFS=,; echo "$*")
    while [[ -n $(squeue -h -j "$jobs" -t PD,R,CG,CF -o %i 2>/dev/null) ]]; do
        ((SECONDS - t0 < TIMEOUT)) || die "jobs $* still queued after ${TIMEOUT}s: $(squeue)"
        # A job pending for a reason other than waiting its turn never starts.
        reasons=$(squeue -h -j "$jobs" -t PD -o %r | grep -Ev \
            '^(None|Priority|Resources|Dependency|BeginTime|JobArrayTaskLimit)$' || true)
        [[ -z $reasons ]] || die "jobs $* will never start (reason: $(sort -u <<<"$reasons" | tr '\n' ' ')):
$(squeue -j "$jobs")"
        sleep 2
    done
}

# `expect_completed JOB LOGDIR`: every (array) job of JOB completed with exit 0.
expect_completed() {
    local states codes
    states=$(job_field "$1" JobState | sort -u | tr '\n' ' ')
    codes=$(job_field "$1" ExitCode | sort -u | tr '\n' ' ')
    [[ $states == "COMPLETED " && $codes == "0:0 " ]] ||
        die "job $1: states $states exit codes $codes; logs:
$(tail -n 20 "$2"/*.log 2>/dev/null)"
}

# `compare A B`: results.json files equal apart from timing keys (the crate's rule,
# study::results::is_timing_key: train_s, eval_s, wall_s and any key ending in _s).
compare() {
    python3 - "$1" "$2" <<'EOF'
import json, sys

def strip(v):
    if isinstance(v, dict):
        return {k: strip(x) for k, x in v.items() if not k.endswith("_s")}
    if isinstance(v, list):
        return [strip(x) for x in v]
    return v

def diff(a, b, path):
    if type(a) is not type(b):
        return f"{path}: {json.dumps(a)[:80]} vs {json.dumps(b)[:80]}"
    if isinstance(a, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                return f"{path}.{k}: only in {'the sharded' if k in a else 'the unsharded'} run"
            d = diff(a[k], b[k], f"{path}.{k}")
            if d:
                return d
        return None
    if isinstance(a, list):
        if len(a) != len(b):
            return f"{path}: {len(a)} items vs {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            d = diff(x, y, f"{path}[{i}]")
            if d:
                return d
        return None
    return None if a == b else f"{path}: {json.dumps(a)} vs {json.dumps(b)}"

merged, ref = (strip(json.load(open(p))) for p in sys.argv[1:3])
d = diff(merged, ref, "results.json")
if d:
    print(f"different: {d} (merged vs unsharded)")
    sys.exit(1)
if not merged.get("complete") or not merged.get("cells"):
    print("different: the merged study is incomplete or empty")
    sys.exit(1)
print(f"identical ({len(merged['cells'])} cells, timing keys aside)")
EOF
}

# The study flags, shared by the reference and the shards. `--methods` repeats the config's own
# list: it changes nothing but puts a comma into STUDY_ARGS, which sbatch --export lists split.
methods=$(python3 -c 'import sys, tomllib; print(",".join(tomllib.load(open(sys.argv[1], "rb"))["methods"]))' "$CONFIG")
STUDY_ARGS="--config $CONFIG --methods $methods"

# `submit OUT [VAR=value...]`: the sbatch file's own submitter, run from a scratch directory;
# sets array_id and merge_id.
submit() {
    local out dir=$1
    shift
    out=$(cd "$TMP/runs" && env SHARDS=2 CPUS="$cpus" MEM=1G TIME=01:00:00 OUT="$dir" \
        XDIFF="$XDIFF" STUDY_ARGS="$STUDY_ARGS" "$@" bash "$SBATCH_FILE")
    echo "  $out"
    array_id=$(sed -n 's/.*study array \([0-9]*\).*/\1/p' <<<"$out")
    merge_id=$(sed -n 's/.* merge \([0-9]*\).*/\1/p' <<<"$out")
    [[ -n $array_id && -n $merge_id ]] || die "could not read the job ids from: $out"
}

# `task_state JOB_TASK`: the state of one array task (or job), finished ones included.
task_state() { squeue -h -t all -j "$1" -o %T 2>/dev/null | head -1; }

# --- the reference: one unsharded run -----------------------------------------------------
say "unsharded reference: xdiff study $STUDY_ARGS"
# shellcheck disable=SC2086  # STUDY_ARGS is a list of flags
nice -n 19 "$XDIFF" study $STUDY_ARGS --out "$TMP/ref" >"$TMP/log/ref.log" 2>&1 ||
    die "the unsharded run failed: $(tail -5 "$TMP/log/ref.log")"
tail -n +1 "$TMP/log/ref.log" | grep '^study' | sed 's/^/  /'

# --- case 1: array + dependent merge ------------------------------------------------------
say "case 1: SHARDS=2 bash scripts/slurm_study.sbatch"
plain=$TMP/runs/plain
submit "$plain"
wait_gone "$array_id" "$merge_id"
expect_completed "$array_id" "$plain/logs"
expect_completed "$merge_id" "$plain/logs"
last_end=$(job_field "$array_id" EndTime | sort | tail -1)
merge_start=$(job_field "$merge_id" StartTime)
[[ ! $merge_start < $last_end ]] ||
    die "the merge started at $merge_start, before the array's last task ended ($last_end)"
say "array $array_id: every task COMPLETED 0:0, last at $last_end; merge $merge_id started $merge_start"
result=$(compare "$plain/merged/results.json" "$TMP/ref/results.json") || die "plain: $result"
say "plain: $result"


# --- case 2: cancel a task mid-run, resubmit it as the header says ------------------------
say "case 2: the same submission; task 0 is cancelled after its first cell"
resub=$TMP/runs/resub
submit "$resub"
first_array=$array_id first_merge=$merge_id victim=${array_id}_0
t0=$SECONDS
until compgen -G "$resub/shard-0/cells/*.json" >/dev/null; do
    st=$(task_state "$victim")
    [[ $st == PENDING || $st == RUNNING || $st == CONFIGURING ]] ||
        die "task $victim is $st before it finished a cell: $(tail -5 "$resub"/logs/*_0.log)"
    ((SECONDS - t0 < TIMEOUT)) || die "task $victim finished no cell in ${TIMEOUT}s"
    sleep 0.5
done
niceness=$(ps -eo ni=,args= | awk -v d="--out $resub/shard-0" 'index($0, d) && !/awk/ {print $1; exit}')
scancel "$victim"
for _ in $(seq 120); do
    st=$(task_state "$victim")
    [[ $st == CANCELLED || $st == COMPLETED || $st == FAILED ]] && break
    sleep 0.5
done
[[ $st == CANCELLED ]] || die "task $victim is $st after scancel, not CANCELLED (it finished too soon?)"
done_cells=$(compgen -G "$resub/shard-0/cells/*.json" | wc -l)
# shellcheck disable=SC2086  # STUDY_ARGS is a list of flags
todo=$(nice -n 19 "$XDIFF" study $STUDY_ARGS --shard 0/2 --out "$resub/shard-0" --list-cells | grep -c todo || true)
((todo > 0)) || die "task $victim had finished all its cells before the cancel landed"
say "task $victim (running at nice ${niceness:-?}) CANCELLED mid-run: $done_cells cell(s) done, $todo to do"

# The old merge can now never start; Slurm says so, and it is cancelled as the header says.
reason=
for _ in $(seq 60); do
    reason=$(squeue -h -j "$first_merge" -o %r 2>/dev/null || true)
    [[ $reason == DependencyNeverSatisfied ]] && break
    sleep 1
done
[[ $reason == DependencyNeverSatisfied ]] ||
    die "merge $first_merge waits with reason '$reason', not DependencyNeverSatisfied"
scancel "$first_merge"
say "merge $first_merge: pending (DependencyNeverSatisfied), cancelled"

say "resubmitting: TASKS=0 (same settings) bash scripts/slurm_study.sbatch"
submit "$resub" TASKS=0
wait_gone "$first_array" "$array_id" "$merge_id"
[[ $(task_state "${first_array}_1") == COMPLETED ]] ||
    die "task ${first_array}_1 is $(task_state "${first_array}_1"): $(tail -5 "$resub"/logs/*_1.log)"
expect_completed "$array_id" "$resub/logs"
expect_completed "$merge_id" "$resub/logs"
resumed=$(grep -o '([0-9]* run now, [0-9]* resumed)' "$resub/logs/xdiff-study-${array_id}_0.log" || true)
[[ $resumed =~ \ ([1-9][0-9]*)\ resumed ]] ||
    die "the resubmitted task did not resume: ${resumed:-no summary in its log}"
say "resubmitted task ${array_id}_0 COMPLETED $resumed; merge $merge_id COMPLETED"
result=$(compare "$resub/merged/results.json" "$TMP/ref/results.json") || die "resubmitted: $result"
say "resubmitted: $result"
stray=$(find "$TMP/runs" -maxdepth 1 -name '*.log' -printf '%f ')
[[ -z $stray ]] || die "logs left in the submit directory: $stray"
say "logs, all under OUT/logs: $(find "$TMP/runs" -name '*.log' -printf '%P ')"
say "all cases identical in $((SECONDS))s"
