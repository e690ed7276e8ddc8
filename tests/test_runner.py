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


def test_report_merges_runs_into_a_table_and_a_plot(tmp_path):
    for agent in ("expert", "random"):
        result = runner.invoke(app, ["run", "--agent", agent, "--tasks", "VSGM-Examine-v0", "--episodes", "1",
                                     "--out", str(tmp_path / agent)])
        assert result.exit_code == 0, result.output
    result = runner.invoke(app, ["report", str(tmp_path / "expert"), str(tmp_path / "random" / "results.json"),
                                 "--out", str(tmp_path / "report")])
    assert result.exit_code == 0, result.output
    text = (tmp_path / "report" / "report.md").read_text()
    assert "expert (valid_seen)" in text and "random (valid_seen)" in text and "100.0 (100.0)" in text
    assert (tmp_path / "report" / "report.png").stat().st_size > 1000
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    result = runner.invoke(app, ["report", str(bad)])
    assert result.exit_code == 2 and "not a vsgm-bench results.json" in result.output
