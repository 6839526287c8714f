#!/bin/bash
# The paper-profile gap study as a Slurm job array, then one dependent merge.
#
#   bash examples/slurm_study.sbatch                # submits both jobs (run it on a login node)
#   SHARDS=16 OUT=$SCRATCH/xdiff-paper bash examples/slurm_study.sbatch
#
# What happens: `sbatch --array=0-(SHARDS-1)` runs this file once per array task; task i runs
# `xdiff study --shard i/SHARDS --out $OUT/shard-i`. Shards get whole (task, gap, seed)
# groups, dealt round-robin, so each dataset is generated in one shard only; the paper grid
# has 75 groups, so up to 75 shards stay busy (`xdiff study --shard i/N --list-cells` shows
# a shard's cells). A second job, held until every array task has succeeded (afterok), runs
# `xdiff merge` into $OUT/merged: results.json there equals one unsharded run, timings aside.
#
# A failed or timed-out task is simply resubmitted: a study resumes, skipping its finished
# cells, e.g.  sbatch --array=5 --export=ALL,SHARDS=8,OUT=$OUT examples/slurm_study.sbatch
# then rerun the merge by hand:  xdiff merge $OUT/shard-* --out $OUT/merged
#
# Build first (on a node of the same architecture):  cargo build --release
# Expected output: $OUT/merged/{results.json,results.csv,config.toml,report.md,plots/*.svg}.
#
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
    mkdir -p "$OUT"
    array_id=$(sbatch --parsable --array="0-$((SHARDS - 1))" \
        --export=ALL,SHARDS="$SHARDS",OUT="$OUT",XDIFF="$XDIFF",STUDY_ARGS="$STUDY_ARGS",SEED="$SEED" \
        "$0")
    merge_id=$(sbatch --parsable --dependency="afterok:${array_id}" \
        --job-name=xdiff-merge --cpus-per-task=1 --mem=4G --time=00:30:00 \
        --output="xdiff-merge-%j.log" \
        --wrap="\"$XDIFF\" merge \"$OUT\"/shard-* --out \"$OUT/merged\"")
    echo "submitted study array ${array_id} (${SHARDS} shards) and merge ${merge_id}; results in $OUT/merged"
    exit 0
fi

# Array task: one shard. Cells in flight and rayon threads share the allocation's cores.
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}
# shellcheck disable=SC2086  # STUDY_ARGS is a list of flags
"$XDIFF" study $STUDY_ARGS --seed "$SEED" \
    --shard "${SLURM_ARRAY_TASK_ID}/${SHARDS}" \
    --out "$OUT/shard-${SLURM_ARRAY_TASK_ID}"
