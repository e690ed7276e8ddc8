"""`vsgm-bench bench --training`: MOCA and VSGM trained in turn on the same trajectories, their seconds per
1,000 frames and ratios (figures written down, never asserted), on tiny hand-built trajectories."""

from __future__ import annotations

import math

import pytest
from test_gnn_policy import NODE_DIMS, _config, _demonstrations, _graph  # the same tiny trajectories

from vsgm_bench.bench import (
    CPU,
    TRAINING_AGENTS,
    WALL,
    TrainingRun,
    TrainingSizes,
    _training_lines,
    time_training,
    training_summary,
)


def test_time_training_trains_each_agent_in_turn_and_reports_its_speed():
    config = _config("vsgm")
    items = _demonstrations(3, 6, config)
    report = time_training(items, _graph(7, NODE_DIMS["prior"], 0), NODE_DIMS, {}, TrainingSizes(epochs=1, rounds=2))
    runs = report["runs"]
    assert [run["agent"] for run in runs] == list(TRAINING_AGENTS) * 2
    assert report["frames_per_epoch"] == 18 and all(run["frames"] == 18 for run in runs)
    for run in runs:
        assert len(run[WALL]) == 1 and all(math.isfinite(s) and s > 0 for s in run[WALL])
        assert math.isfinite(run[CPU]) and run[CPU] > 0
    for agent in TRAINING_AGENTS:
        first, second = (run["train_loss"] for run in runs if run["agent"] == agent)
        assert first == second, f"{agent}: two runs of one configuration trained differently"
    moca, vsgm = (run["train_loss"] for run in runs[:2])
    assert moca != vsgm
    assert all(run["batch_size"] == 4 for run in runs)  # the configurations' own
    moca, vsgm = "moca batch 4", "vsgm batch 4"
    assert list(report["median"]) == [moca, vsgm]
    assert report["ratio"][moca] == {WALL: 1.0, CPU: 1.0}
    assert report["ratio"][vsgm][CPU] == report["median"][vsgm][CPU] / report["median"][moca][CPU]
    assert len(report["load_average_before"]) == 3
    lines = _training_lines(report)
    assert lines[1].startswith("| training (3 trajectories, 18 frames per epoch, load ")
    assert lines[-1].startswith(f"| {vsgm} | {report['median'][vsgm][WALL]:.2f} | {report['median'][vsgm][CPU]:.2f} |")


def test_time_training_times_every_agent_at_each_batch_size_in_turn():
    config = _config("vsgm")
    items = _demonstrations(3, 6, config)
    sizes = TrainingSizes(epochs=1, rounds=1, batch_sizes=(1, 3))
    report = time_training(items, _graph(7, NODE_DIMS["prior"], 0), NODE_DIMS, {}, sizes)
    assert [(run["agent"], run["batch_size"]) for run in report["runs"]] == [
        (agent, size) for size in (1, 3) for agent in TRAINING_AGENTS
    ]
    assert list(report["median"]) == ["moca batch 1", "vsgm batch 1", "moca batch 3", "vsgm batch 3"]
    # each ratio against the reference agent at the same batch size
    assert report["ratio"]["moca batch 3"] == {WALL: 1.0, CPU: 1.0}
    vsgm, moca = report["median"]["vsgm batch 3"], report["median"]["moca batch 3"]
    assert report["ratio"]["vsgm batch 3"][CPU] == vsgm[CPU] / moca[CPU]


def test_training_summary_takes_medians_over_epochs_and_runs():
    runs = [
        TrainingRun("moca", 4, "random", 100, (2.0, 4.0), 3.0, (1.0, 0.5)),
        TrainingRun("vsgm", 4, "random", 100, (5.0, 7.0), 6.0, (1.0, 0.5)),
        TrainingRun("moca", 4, "random", 100, (3.0, 3.0), 5.0, (1.0, 0.5)),
        TrainingRun("vsgm", 4, "random", 100, (6.0, 6.0), 7.0, (1.0, 0.5)),
    ]
    summary = training_summary(runs)
    assert summary["median"] == {"moca batch 4": {WALL: 3.0, CPU: 4.0}, "vsgm batch 4": {WALL: 6.0, CPU: 6.5}}
    assert summary["ratio"]["vsgm batch 4"] == {WALL: 2.0, CPU: 6.5 / 4.0}


def test_time_training_times_each_batching_against_the_reference_agent_batched_alike():
    config = _config("vsgm")
    items = _demonstrations(3, 6, config)
    sizes = TrainingSizes(epochs=1, rounds=1, batch_sizes=(2,), batchings=("random", "length"))
    report = time_training(items, _graph(7, NODE_DIMS["prior"], 0), NODE_DIMS, {}, sizes)
    assert [(run["agent"], run["batching"]) for run in report["runs"]] == [
        (agent, batching) for batching in ("random", "length") for agent in TRAINING_AGENTS
    ]
    assert list(report["median"]) == [
        "moca batch 2",
        "vsgm batch 2",
        "moca batch 2 by length",
        "vsgm batch 2 by length",
    ]
    assert report["ratio"]["moca batch 2 by length"] == {WALL: 1.0, CPU: 1.0}
    vsgm, moca = report["median"]["vsgm batch 2 by length"], report["median"]["moca batch 2 by length"]
    assert report["ratio"]["vsgm batch 2 by length"][CPU] == vsgm[CPU] / moca[CPU]


def test_training_sizes_must_be_positive():
    with pytest.raises(ValueError, match="rounds=0"):
        TrainingSizes(rounds=0)
    with pytest.raises(ValueError, match=r"batch_sizes=\(4, 0\)"):
        TrainingSizes(batch_sizes=(4, 0))
    with pytest.raises(ValueError, match=r"unknown batchings \['sorted'\]; choose from random, length"):
        TrainingSizes(batchings=("length", "sorted"))


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--training", "--training-data", "nowhere"], "--training-data nowhere is not a demo folder"),
        (["--training-epochs", "2"], "go with --training"),
        (["--training-batch-size", "8"], "go with --training"),
        (["--training-batching", "length"], "go with --training"),
        (["--training", "--training-batching", "sorted"], "unknown batchings ['sorted']"),
    ],
)
def test_bench_training_options_are_checked_before_anything_runs(arguments, message):
    from typer.testing import CliRunner

    from vsgm_bench.cli import app

    result = CliRunner().invoke(app, ["bench", *arguments])
    assert result.exit_code == 2 and message in result.output
