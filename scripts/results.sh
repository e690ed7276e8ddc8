#!/usr/bin/env bash
# Reproduces docs/RESULTS.md: demos, every configuration of Tables 2 and 4 trained with each seed,
# each checkpoint evaluated (with subgoals where the paper reports them), then the tables and the
# plot. Every stage resumes: demos and features skip what is written, training resumes from
# last.pt, and an evaluation whose results.json exists is not run again.
#
#   bash scripts/results.sh                       # pick & place, all rows, seeds 1 2
#   CONFIGS="moca vsgm" SEEDS="1 2 3" EPOCHS=10 bash scripts/results.sh
#   SPLITS="tests_seen tests_unseen" CONFIGS="moca vsgm" bash scripts/results.sh   # final models
#   TASKS=all DEMOS=runs/demos_all RUNS=runs/results_all OUT=docs/results_all CONFIGS="moca vsgm" \
#     EPISODES=4 SUBGOAL_SPLITS="valid_seen valid_unseen" bash scripts/results.sh   # all seven types
#   TASKS="pick_and_place_simple look_at_obj_in_light" ...                        # several types
#   TRAIN_DEMOS=100 VALID_DEMOS=10 EPISODES=10 ANNOTATIONS=1 bash scripts/results.sh   # the first round
# TRAIN_DEMOS / VALID_DEMOS cap the train / valid_seen demos per task type (default: all listed),
# so a round stays reproducible after the episode lists grow (new episodes are appended): each word
# is a `generate --per-type`, N for every type or TYPE=N for one ("15 pick_and_place_simple=100").
# TRAIN_ANNOTATIONS=all trains on every annotation of each trajectory, each its own sample (ALFRED's
# training; `train --annotations`). SUBGOAL_SPLITS=none evaluates task metrics only; PAIRED=moca adds every other row's task-success
# difference against that row, paired on the episodes both evaluated.
set -euo pipefail
cd "$(dirname "$0")/.."
export OMP_NUM_THREADS=1
BIN=.venv/bin/vsgm-bench
DEMOS=${DEMOS:-runs/demos}
RUNS=${RUNS:-runs/results}
CONFIGS=${CONFIGS:-"seq2seq moca vsgm_prior vsgm_prior_current vsgm_global vsgm_graphs vsgm"}
SEEDS=${SEEDS:-"1 2"}
WORKERS=${WORKERS:-2}
EPOCHS=${EPOCHS:+--epochs $EPOCHS}
EPISODES=${EPISODES:+--episodes $EPISODES}
ANNOTATIONS=${ANNOTATIONS:+--annotations $ANNOTATIONS}   # language annotations per episode (default: all three)
TRAIN_ANNOTATIONS=${TRAIN_ANNOTATIONS:+--annotations $TRAIN_ANNOTATIONS}   # per trajectory trained on: N or all (default: the config's)
TRAIN_CAPS=(); for cap in ${TRAIN_DEMOS:-}; do TRAIN_CAPS+=(--per-type "$cap"); done   # generate's caps
VALID_CAPS=(); for cap in ${VALID_DEMOS:-}; do VALID_CAPS+=(--per-type "$cap"); done
TASKS=${TASKS:-pick_and_place_simple}
SPLITS=${SPLITS:-"valid_seen valid_unseen"}
OUT=${OUT:-docs/results}
PAIRED=${PAIRED:+--paired $PAIRED}
TASK_FLAGS=(); for task in $TASKS; do TASK_FLAGS+=(--tasks "$task"); done   # the CLI takes one per flag

# Several copies of this script may run side by side (one per configuration, say): they take
# turns at writing the demos instead of failing on the folder lock.
mkdir -p "$DEMOS"
flock "$DEMOS/.generate.lock" $BIN generate --split train "${TASK_FLAGS[@]}" "${TRAIN_CAPS[@]}" --out "$DEMOS/train" --workers "$WORKERS"
flock "$DEMOS/.generate.lock" $BIN generate --split valid_seen "${TASK_FLAGS[@]}" "${VALID_CAPS[@]}" --out "$DEMOS/valid_seen" --workers "$WORKERS"

# A configuration's agent, track and feature cache, read from it in one start of Python. A
# configuration whose perception reads only RGB-D (moca_sgg, vsgm_sgg: the learned SGG) is evaluated
# in the rgbd track, the others in the oracle track. Features are cached per feature settings (a
# cache never mixes settings): the defaults' in $DEMOS/features, others' in $DEMOS/<FeatureSettings.cache_name>
# (features_sgg, features_seg_depth, features_sgg_seg_depth_occupancy).
config_facts() {
    .venv/bin/python -c "
from vsgm_bench.agents.base import Track
from vsgm_bench.agents.perception import perception_source
from vsgm_bench.agents.training import TrainConfig
config = TrainConfig.load('$1')
settings = config.feature_settings()
track = Track.RGBD if perception_source(settings.perception).channels <= Track.RGBD.channels else Track.ORACLE
print(config.agent, track, '$DEMOS/' + settings.cache_name)"
}
# Subgoal evaluation where the paper reports it: seen and unseen for Table 2's rows (the *_sgg and •
# *_seg rows too), seen only for Table 4's graph ablations, none on the test splits (SUBGOAL_SPLITS overrides).
subgoal_splits() { case "$1" in *_sgg | *_seg) echo valid_seen valid_unseen ;; vsgm_*) echo valid_seen ;; *) echo valid_seen valid_unseen ;; esac; }

for config in $CONFIGS; do
    for seed in $SEEDS; do
        run="$RUNS/$config-s$seed"
        facts=$(config_facts "$config")   # its own line, so that set -e stops on a bad configuration
        read -r agent track cache <<< "$facts"
        $BIN train --agent "$agent" --config "$config" --seed "$seed" $EPOCHS $TRAIN_ANNOTATIONS --data "$DEMOS/train" \
            --valid "$DEMOS/valid_seen" --cache "$cache" --out "$run"
        for split in $SPLITS; do
            [ -f "$run/$split/results.json" ] && continue
            subgoals=""; case " ${SUBGOAL_SPLITS:-$(subgoal_splits "$config")} " in *" $split "*) subgoals=--subgoals ;; esac
            $BIN run --agent "$agent" --checkpoint "$run/best.pt" "${TASK_FLAGS[@]}" --split "$split" \
                $EPISODES $ANNOTATIONS $subgoals --track "$track" --workers "$WORKERS" --out "$run/$split"
        done
    done
done

$BIN results "$RUNS" --out "$OUT" $PAIRED
