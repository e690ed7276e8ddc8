#!/usr/bin/env bash
# The main job: the benchmark on its default episodes (the first valid_seen episode of each of the
# seven task types, its first annotation) with the default agent (VSGM with its shipped checkpoint;
# AGENT=expert for the planning expert), once per track: the oracle track (perception reads the
# simulator's segmentation) and, for a learned agent, the rgbd track (the shipped SGG predicts the
# objects from RGB; the paper's setting). Each track writes runs/demo/TRACK/results.json and one
# Rerun replay per episode in runs/demo/TRACK/replays; the tracks' tables are printed side by side
# and written to runs/demo/report.md.
set -euo pipefail
cd "$(dirname "$0")/.."
export OMP_NUM_THREADS=1
OUT=${OUT:-runs/demo}
AGENT=${AGENT:-vsgm}
# A learned agent (agents.base.LEARNED_AGENTS) also runs in the rgbd track; the expert reads the simulator.
DEFAULT_TRACKS="oracle"
if .venv/bin/python -c "import sys; from vsgm_bench.agents.base import LEARNED_AGENTS; sys.exit(sys.argv[1] not in LEARNED_AGENTS)" "$AGENT"; then
    DEFAULT_TRACKS="oracle rgbd"
fi
TRACKS=${TRACKS:-$DEFAULT_TRACKS}
RUNS=()
for TRACK in $TRACKS; do
    # --overwrite: the demo starts afresh each time, with whichever AGENT (7 episodes per track).
    .venv/bin/vsgm-bench run --agent "$AGENT" --track "$TRACK" --tasks all --split valid_seen --episodes 1 \
        --annotations 1 --workers "${WORKERS:-2}" --out "$OUT/$TRACK" --replay "$OUT/$TRACK/replays" --overwrite
    RUNS+=("$OUT/$TRACK")
done
.venv/bin/vsgm-bench report "${RUNS[@]}" --out "$OUT"
