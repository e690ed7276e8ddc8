#!/usr/bin/env bash
# The main job: the benchmark on its default episodes (the first valid_seen episode of each of the
# seven task types, its first annotation) with the default agents, VSGM with its shipped checkpoint
# and the modular map-and-program agent (AGENTS="expert" for the planning expert alone), once per
# track: the oracle track (perception reads the simulator's segmentation) and, for an agent that
# perceives, the rgbd track (the shipped SGG predicts the objects from RGB; the paper's setting).
# Each agent and track writes runs/demo/AGENT-TRACK/results.json and one Rerun replay per episode in
# runs/demo/AGENT-TRACK/replays; the tables are printed side by side and written to runs/demo/report.md.
set -euo pipefail
cd "$(dirname "$0")/.."
export OMP_NUM_THREADS=1
OUT=${OUT:-runs/demo}
AGENTS=${AGENTS:-${AGENT:-vsgm modular}}
RUNS=()
for AGENT in $AGENTS; do
    # An agent made with a perception source (the learned agents, modular) also runs in the rgbd
    # track; the expert reads the simulator.
    DEFAULT_TRACKS="oracle"
    if .venv/bin/python -c "import sys; from vsgm_bench.cli.common import takes_perception; sys.exit(not takes_perception(sys.argv[1]))" "$AGENT"; then
        DEFAULT_TRACKS="oracle rgbd"
    fi
    for TRACK in ${TRACKS:-$DEFAULT_TRACKS}; do
        # --overwrite: the demo starts afresh each time, with whichever agents (7 episodes per run).
        .venv/bin/vsgm-bench run --agent "$AGENT" --track "$TRACK" --tasks all --split valid_seen --episodes 1 \
            --annotations 1 --workers "${WORKERS:-2}" --out "$OUT/$AGENT-$TRACK" --replay "$OUT/$AGENT-$TRACK/replays" --overwrite
        RUNS+=("$OUT/$AGENT-$TRACK")
    done
done
.venv/bin/vsgm-bench report "${RUNS[@]}" --out "$OUT"
