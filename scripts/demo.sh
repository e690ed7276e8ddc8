#!/usr/bin/env bash
# The main job. Until the benchmark runner exists, it checks the asset library and renders a tour
# of a floor plan: every piece of furniture seen by the robot's head camera and a third-person
# camera, opened and switched on (frames, tour.gif and tour.png under runs/tour).
set -euo pipefail
cd "$(dirname "$0")/.."
export OMP_NUM_THREADS=1
.venv/bin/vsgm-bench assets check
.venv/bin/vsgm-bench tour --floor-plan "${FLOOR_PLAN:-1}" --out "${OUT:-runs/tour}"
