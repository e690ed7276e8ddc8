#!/usr/bin/env bash
# The main job: the benchmark on its default episodes (the first valid_seen episode of each of the
# seven task types) with the default agent (the expert until a trained VSGM checkpoint ships),
# printing the paper-style table and writing runs/demo/results.json.
set -euo pipefail
cd "$(dirname "$0")/.."
export OMP_NUM_THREADS=1
.venv/bin/vsgm-bench run --agent "${AGENT:-expert}" --tasks all --split valid_seen --episodes 1 --out "${OUT:-runs/demo}"
