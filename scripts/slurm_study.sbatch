#!/bin/bash
# The paper-profile gap study as a Slurm job array, then one dependent merge.
#
#   bash scripts/slurm_study.sbatch                # submits both jobs (run it on a login node)
#   SHARDS=16 OUT=$SCRATCH/xdiff-paper bash scripts/slurm_study.sbatch
#
# What happens: `sbatch --array=0-(SHARDS-1)` runs this file once per array task; task i runs
# `xdiff study --shard i/SHARDS --out $OUT/shard-i`. Shards get whole (task, gap, seed)
# groups, dealt round-robin, so each dataset is generated in one shard only; the paper grid
# has 75 groups, so up to 75 shards stay busy (`xdiff study --shard i/N --list-cells` shows
# a shard's cells). A second job, held until every array task has succeeded (afterok), runs
# `xdiff merge` into $OUT/merged: results.json there equals one unsharded run, timings aside.
# Logs: $OUT/logs/xdiff-study-<array>_<task>.log and $OUT/logs/xdiff-merge-<job>.log.
#
# A failed, cancelled or timed-out task is resubmitted with the same command and settings plus
# TASKS (array indices); its study resumes, skipping its finished cells, and a new merge waits
# for it. The old merge never starts (its afterok can no longer hold): scancel it. E.g.
#   scancel <old merge id>; TASKS=5 SHARDS=16 OUT=$SCRATCH/xdiff-paper bash scripts/slurm_study.sbatch
# (or rerun the merge by hand once every shard is done:  xdiff merge $OUT/shard-* --out $OUT/merged)
# `bash scripts/slurm_check.sh` runs all of this, resubmission included, on a one-node Slurm.
#
# Build first (on a node of the same architecture):  cargo build --release
# Expected output: $OUT/merged/{results.json,results.csv,config.toml,report.md,plots/*.svg}.
#
# Defaults for the array tasks; the submitter overrides cores, memory and time (CPUS, MEM, TIME).
#SBATCH --job-name=xdiff-study
#SBATCH --cpus-per-task=8
#SBATCH --mem=16G
#SBATCH --time=24:00:00
#SBATCH --output=xdiff-study-%A_%a.log

set -euo pipefail

SHARDS=${SHARDS:-8}
OUT=${OUT:-$PWD/xdiff-paper}
XDIFF=${XDIFF:-$PWD/target/release/xdiff}
# Extra study flags, e.g. STUDY_ARGS="--config my.toml" or "--quick".
STUDY_ARGS=${STUDY_ARGS:-}
SEED=${SEED:-0}

if [[ -z "${SLURM_ARRAY_TASK_ID:-}" ]]; then
    # Submitter: the array, then the merge that waits for all of it.
    TASKS=${TASKS:-0-$((SHARDS - 1))}
    CPUS=${CPUS:-8}      # cores per array task (its rayon threads)
    MEM=${MEM:-16G}      # memory per array task
    TIME=${TIME:-24:00:00}
    OUT=$(realpath -m "$OUT")
    XDIFF=$(realpath -m "$XDIFF")
    [[ -x $XDIFF ]] || { echo "no xdiff binary at $XDIFF (cargo build --release, or set XDIFF)" >&2; exit 1; }
    mkdir -p "$OUT/logs"
    # The tasks get the settings through the environment (--export=ALL): a list in
    # --export=NAME=value,... would split STUDY_ARGS at its commas (--methods a,b).
    export SHARDS OUT XDIFF STUDY_ARGS SEED
    array_id=$(sbatch --parsable --array="$TASKS" --export=ALL \
        --cpus-per-task="$CPUS" --mem="$MEM" --time="$TIME" \
        --output="$OUT/logs/xdiff-study-%A_%a.log" \
        "$0")
    merge_id=$(sbatch --parsable --dependency="afterok:${array_id}" --export=ALL \
        --job-name=xdiff-merge --cpus-per-task=1 --mem=4G --time=00:30:00 \
        --output="$OUT/logs/xdiff-merge-%j.log" \
        --wrap="\"$XDIFF\" merge \"$OUT\"/shard-* --out \"$OUT/merged\"")
    echo "submitted study array ${array_id} (tasks ${TASKS} of ${SHARDS} shards) and merge ${merge_id}; results in $OUT/merged"
    exit 0
fi

# Array task: one shard. Cells in flight and rayon threads share the allocation's cores.
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}
# shellcheck disable=SC2086  # STUDY_ARGS is a list of flags
"$XDIFF" study $STUDY_ARGS --seed "$SEED" \
    --shard "${SLURM_ARRAY_TASK_ID}/${SHARDS}" \
    --out "$OUT/shard-${SLURM_ARRAY_TASK_ID}"
