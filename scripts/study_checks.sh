#!/usr/bin/env bash
# Determinism, resume and sharding of `xdiff study` with the real cell runner, on the tiny
# studies/check.toml (push-plate, g 0 and 1, robot-only and x-diffusion; about 2 minutes).
# Prints whether each run's results.json equals the 1-thread run's, timing fields aside.
set -euo pipefail
X="cargo run --release --quiet --"
D=${1:-runs/checks}
rm -rf "$D" && mkdir -p "$D"
$X --threads 1 study --config studies/check.toml --out "$D/t1"
$X --threads 2 study --config studies/check.toml --out "$D/t2"
# Resume: stop a run part-way, then rerun into the same directory.
$X study --config studies/check.toml --out "$D/res" & pid=$!
sleep 12; kill $pid || true; wait $pid || true
$X study --config studies/check.toml --out "$D/res"
$X study --config studies/check.toml --out "$D/sh0" --shard 0/2
$X study --config studies/check.toml --out "$D/sh1" --shard 1/2
$X merge "$D/sh0" "$D/sh1" --out "$D/merged"
python3 - "$D" <<'PY'
import json, sys
d = sys.argv[1]
def load(x):
    def strip(o):
        if isinstance(o, dict): return {k: strip(v) for k, v in o.items() if not k.endswith('_s')}
        if isinstance(o, list): return [strip(v) for v in o]
        return o
    return strip(json.load(open(f"{d}/{x}/results.json")))
ref = load("t1")
for x in ["t2", "res", "merged"]:
    print(f"{x}: identical to the 1-thread run (timing aside): {load(x) == ref}")
PY
