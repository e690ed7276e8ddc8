"""`vsgm-bench bench --agent` and `--throughput`: act() is timed on real episode observations, the sections
reach the table, a bad agent is a one-line error."""

from __future__ import annotations

import math

import pytest
from typer.testing import CliRunner

from vsgm_bench.agents.base import Track
from vsgm_bench.bench import (
    THROUGHPUT_RUNS,
    THROUGHPUT_WORKERS,
    AgentBench,
    ThroughputRun,
    ThroughputSizes,
    _agent_lines,
    bench_agent,
    bench_throughput,
    report_table,
    speedups,
)
from vsgm_bench.cli import app


def test_bench_agent_times_act_on_an_episode():
    report = bench_agent(AgentBench("random", episodes=1, width=64, height=64))
    act = report["act"]
    assert report["episodes"] == 1 and report["agent"] == "random" and report["torch_threads"] == 1
    assert act["n"] > 0 and math.isfinite(act["median_ms"]) and math.isfinite(act["p95_ms"])
    assert 0 < act["median_ms"] <= act["p95_ms"]
    assert f"| random act() | {act['median_ms']:.3f} ms" in "\n".join(_agent_lines(report))


def test_bench_agent_runs_in_the_rgbd_track_and_the_table_names_it():
    report = bench_agent(AgentBench("random", episodes=1, width=64, height=64, track=Track.RGBD))
    assert report["track"] == "rgbd" and report["perception"] is None and "sgg" not in report
    lines = _agent_lines(report)
    assert lines[1].startswith("| agent (random, rgbd track, 1 episode) |")
    with_sgg = report | {"perception": "sgg", "sgg": {"median_ms": 21.5, "p95_ms": 30.25, "n": 7}}
    lines = _agent_lines(with_sgg)
    assert lines[1].startswith("| agent (random, rgbd track, sgg perception, 1 episode) |")
    assert lines[-1] == "| SGG predict() | 21.500 ms | 30.250 ms | 7 |"


@pytest.mark.parametrize(
    "args, message",
    [
        (["bench", "--agent", "oracle"], "unknown agent 'oracle'; registered agents:"),
        (["bench", "--agent", "vsgm", "--checkpoint", "/nonexistent.pt"], "checkpoint /nonexistent.pt does not exist"),
        (["bench", "--agent", "expert", "--track", "rgbd"], "runs in the oracle track only"),
        (["bench", "--agent", "random", "--track", "depth"], "unknown track 'depth'"),
        (["bench", "--track", "rgbd"], "--track and --perception are options of --agent"),
    ],
)
def test_bench_rejects_a_bad_agent_in_one_line(args, message):
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 2 and message in result.output
    assert "Traceback" not in result.output and len(result.output.strip().splitlines()) == 1


def test_report_table_shows_the_throughput_section_and_speedups():
    stats = {"median_ms": 1.0, "p95_ms": 2.0, "n": 3}
    runs = [
        ThroughputRun("expert evaluation", 1, 70, "episodes", 105.0, 1.0),
        ThroughputRun("expert evaluation", 2, 70, "episodes", 60.0, 1.0),
        ThroughputRun("expert evaluation, Ray local", 2, 70, "episodes", 70.0, 1.0),
        ThroughputRun("demo recording", 1, 28, "trajectories", 56.0),
        ThroughputRun("demo recording", 2, 28, "trajectories", 40.0),
    ]
    assert runs[0].per_minute == 40.0 and runs[1].per_minute == 70.0
    ratios = speedups(runs)
    assert ratios == {"expert evaluation": 1.75, "demo recording": 1.4}  # 70 / 40 and 42 / 30 per minute
    report = {
        "stats": dict.fromkeys(
            ("navigation", "interaction", "interaction_succeeded", "reset_new_plan", "reset_same_plan", "pickcube"),
            stats,
        ),
        "ratio_navigation_to_pickcube": 1.0,
        "ratio_interaction_to_pickcube": 1.0,
        "throughput": {"runs": [run.to_dict() for run in runs], "speedups": ratios},
    }
    table = report_table(report)
    assert "| expert evaluation | 1 | 70 episodes | 105.0 | 40.0 |  |" in table
    assert "| expert evaluation | 2 | 70 episodes | 60.0 | 70.0 | 1.75x |" in table
    assert "| expert evaluation, Ray local | 2 | 70 episodes | 70.0 | 60.0 |  |" in table
    assert "| demo recording | 2 | 28 trajectories | 40.0 | 42.0 | 1.40x |" in table


def test_throughput_sizes_must_be_positive():
    with pytest.raises(ValueError, match="demos_per_type=0"):
        ThroughputSizes(demos_per_type=0)


@pytest.mark.slow
def test_bench_throughput_times_every_kind_of_work_with_one_and_two_workers():
    report = bench_throughput(ThroughputSizes(1, 1, 1, 1))
    runs = [ThroughputRun(**{k: v for k, v in run.items() if k != "per_minute"}) for run in report["runs"]]
    assert len(runs) == THROUGHPUT_RUNS
    assert {(run.work, run.workers) for run in runs} >= {
        (work, workers)
        for work in ("expert evaluation", "vsgm evaluation", "demo recording", "episode generation")
        for workers in THROUGHPUT_WORKERS
    }
    by_work = {(run.work, run.workers): run for run in runs}
    assert by_work[("expert evaluation", 1)].items == 7 and by_work[("expert evaluation", 1)].success_rate == 1.0
    assert by_work[("demo recording", 2)].items == 7 and by_work[("episode generation", 2)].items == 7
    assert all(run.seconds > 0 for run in runs) and set(report["speedups"]) == {
        "expert evaluation",
        "vsgm evaluation",
        "demo recording",
        "episode generation",
    }
