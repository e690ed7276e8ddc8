#!/usr/bin/env bash
# The main job: the benchmark on its default episodes (the first valid_seen episode of each of the
# seven task types, its first annotation) with the default agent (VSGM with its shipped checkpoint; AGENT=expert for the
# planning expert), printing the paper-style table and writing runs/demo/results.json and one
# Rerun replay per episode in runs/demo/replays.
set -euo pipefail
cd "$(dirname "$0")/.."
export OMP_NUM_THREADS=1
OUT=${OUT:-runs/demo}
# --overwrite: the demo starts afresh each time, with whichever AGENT (7 episodes, a minute or two).
.venv/bin/vsgm-bench run --agent "${AGENT:-vsgm}" --tasks all --split valid_seen --episodes 1 --annotations 1 \
    --workers "${WORKERS:-2}" --out "$OUT" --replay "$OUT/replays" --overwrite
