#!/usr/bin/env bash
# The instrument's k* sweep: `xdiff kstar --json` (default 5 robot + 100 human demos) for every
# task at every gap, two at a time (JOBS), one JSON file per cell in OUT (kept: a rerun skips them).
# Usage: [SEED=S] [Q=q] [TASKS="t1 t2"] [JOBS=n] bash scripts/kstar_sweep.sh OUT [GAPS...]
#   (default gaps: 0 0.25 0.5 0.75 1; SEED is the master seed, 0 unless set: choose settings on
#   a data seed no study trains on, such as 49; Q is the robot null's quantile, the CLI's
#   default unless set, and then goes into the file names; JOBS is how many cells run at once,
#   2 unless set: one per core, so use 1 beside another heavy job)
set -euo pipefail
out=${1:?usage: kstar_sweep.sh OUT [GAPS...]}
shift
gaps=("${@:-0 0.25 0.5 0.75 1}")
[ $# -gt 0 ] && gaps=("$@") || gaps=(0 0.25 0.5 0.75 1)
cd "$(dirname "$0")/.."
cargo build --release --quiet
mkdir -p "$out"
cells=()
for g in "${gaps[@]}"; do
  for t in ${TASKS:-close-drawer serve-egg push-plate mug-on-rack bottle-upright}; do
    cells+=("$t $g")
  done
done
run() {
  local t=$1 g=$2 f="$out/kstar_${1}_g${2}${Q:+_q$Q}.json"
  [ -s "$f" ] && return 0
  ./target/release/xdiff --threads 1 --seed "${SEED:-0}" kstar --task "$t" --gap "$g" \
    ${Q:+--null-quantile "$Q"} --json > "$f.tmp" && mv "$f.tmp" "$f"
}
export -f run; export out SEED Q
printf '%s\n' "${cells[@]}" | xargs -P "${JOBS:-2}" -L 1 bash -c 'run $0 $1'
python3 - "$out" <<'PY'
import json, sys, glob, os
rows = []
for f in sorted(glob.glob(os.path.join(sys.argv[1], "kstar_*.json"))):
    d = json.load(open(f))
    c = d["classifier"]
    q = d["config"]["kstar"]["null_quantile"]
    rows.append((d["task"], d["gap"], q, d["kstar"]["p50"], d["robot_null"]["kstar"]["p50"],
                 d["never_share"], c["accuracy_by_k"][0], c["failed"]))
print("| task | g | q | human median k* | robot-null median k* | human never | held-out acc k=0 | failed |")
print("|---|---|---|---|---|---|---|---|")
for r in sorted(rows):
    f = lambda v: "-" if v is None else f"{v:.0f}"
    print(f"| {r[0]} | {r[1]} | {r[2]:g} | {f(r[3])} | {f(r[4])} | {100*r[5]:.0f} % | {r[6]:.2f} | {r[7]} |")
PY
