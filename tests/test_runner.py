"""`vsgm-bench run` and `list`: the expert scores 100 %, workers match the serial run, errors are one line."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from vsgm_bench.cli import app
from vsgm_bench.runner import run_jobs, select_jobs

runner = CliRunner()


def test_list_shows_tasks_splits_and_agents():
    result = runner.invoke(app, ["list"])
    assert result.exit_code == 0, result.output
    for text in ("VSGM-PickPlace-v0", "valid_unseen", "10, 219, 308, 424", "expert", "random"):
        assert text in result.output


def test_expert_run_scores_full_marks(tmp_path):
    out = tmp_path / "run"
    result = runner.invoke(app, ["run", "--agent", "expert", "--tasks", "VSGM-PickPlace-v0", "--tasks",
                                 "pick_cool_then_place_in_recep", "--split", "valid_seen", "--episodes", "1",
                                 "--out", str(out), "--subgoals"])
    assert result.exit_code == 0, result.output
    report = json.loads((out / "results.json").read_text())
    overall = report["aggregates"]["all"]
    assert overall["episodes"] == 2 and overall["sr"] == overall["gc"] == overall["plw_sr"] == overall["plw_gc"] == 1.0
    assert report["subgoals"]["all"]["sr"] == 1.0 and "CoolObject" in report["subgoals"]
    assert (out / "episodes.csv").read_text().count("\n") == 3
    assert "Task SR (GC)" in result.output and "100.0 (100.0)" in result.output


@pytest.mark.parametrize("args, message", [
    (["run", "--agent", "oracle"], "unknown agent 'oracle'"),
    (["run", "--tasks", "Juggle"], "unknown task 'Juggle'"),
    (["run", "--split", "test"], "unknown split 'test'"),
    (["run", "--checkpoint", "/nonexistent.pt"], "does not exist"),
])
def test_run_rejects_bad_arguments_in_one_line(args, message):
    result = runner.invoke(app, args)
    assert result.exit_code == 2 and message in result.output and "Traceback" not in result.output


def test_two_workers_match_the_serial_run():
    jobs = select_jobs(["pick_and_place_simple", "look_at_obj_in_light"], "valid_seen", 1, "random", None, False)
    serial = [r for r, _ in run_jobs(jobs, workers=1)]
    parallel = [r for r, _ in run_jobs(jobs, workers=2)]
    assert serial == parallel
