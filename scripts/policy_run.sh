#!/usr/bin/env bash
# Issue 16's runs: train one method with the quick profile, then roll it out (100 times) on the
# validation seeds (200000+, the default) or, with FIRST_SEED=100000, once on the test seeds.
# Usage: [METHOD=naive HUMAN_DEMOS=100 GAP=0] [ROLLOUTS=100] [FIRST_SEED=100000]
#        bash scripts/policy_run.sh OUT NAME TASK SEED ROBOT_DEMOS [--set KEY=VALUE ...]
# Writes OUT/NAME/ (the method dir), OUT/NAME.eval.json, and appends to OUT/probes.tsv:
# name, task, method, training seed, first rollout seed, successes/rollouts, train seconds,
# failure breakdown. A rerun skips done probes.
set -euo pipefail
out=${1:?usage: policy_run.sh OUT NAME TASK SEED ROBOT_DEMOS [--set K=V ...]}
name=$2 task=$3 seed=$4 demos=$5
shift 5
method=${METHOD:-robot-only}
human=${HUMAN_DEMOS:-0}
gap=${GAP:-0}
cd "$(dirname "$0")/.."
x=./target/release/xdiff
mkdir -p "$out"
[ -s "$out/$name.eval.json" ] && exit 0
t0=$(date +%s)
extra=()
[ "$human" -gt 0 ] && extra+=(--human-demos "$human" --gap "$gap")
$x --threads 1 --seed "$seed" train --task "$task" --method "$method" --robot-demos "$demos" \
  "${extra[@]}" --quick --out "$out/$name" "$@" > "$out/$name.train.log" 2>&1
t1=$(date +%s)
$x --threads 1 eval "$out/$name" --rollouts "${ROLLOUTS:-100}" --first-seed "${FIRST_SEED:-200000}" --json \
  > "$out/$name.eval.json.tmp"
mv "$out/$name.eval.json.tmp" "$out/$name.eval.json"
python3 - "$out" "$name" "$task" "$seed" $((t1 - t0)) "$method" "${FIRST_SEED:-200000}" <<'PY'
import json, sys
out, name, task, seed, secs, method, first = sys.argv[1:]
d = json.load(open(f"{out}/{name}.eval.json"))
br = d.get("failure_breakdown", [])
def fmt(b):
    if isinstance(b, dict):
        return " · ".join(f"{k} {v}" for k, v in b.items())
    return " · ".join(f"{e.get('phase')} {e.get('cause')} {e.get('count')}" for e in b)
line = f"{name}\t{task}\t{method}\t{seed}\tseeds {first}+\t{sum(d['successes'])}/{len(d['successes'])}\t{secs}s\t{fmt(br)}"
open(f"{out}/probes.tsv", "a").write(line + "\n")
print(line)
PY
