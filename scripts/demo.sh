#!/usr/bin/env bash
# The main job. Until the world and the benchmark runner exist, it renders the asset contact sheet
# (every catalog class through SAPIEN on lavapipe) to docs/contact_sheet.png.
set -euo pipefail
cd "$(dirname "$0")/.."
export OMP_NUM_THREADS=1
.venv/bin/vsgm-bench assets check
.venv/bin/vsgm-bench assets sheet --out "${1:-docs/contact_sheet.png}"
