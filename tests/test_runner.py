"""`vsgm-bench run` and `list`: the expert scores 100 %, workers match the serial run, jobs index episodes
as the demo files do, errors are one line."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import psutil
import pytest
from typer.testing import CliRunner

from vsgm_bench.cli import app
from vsgm_bench.core.workers import map_in_processes
from vsgm_bench.evaluation.runner import RunSpec, run_jobs
from vsgm_bench.tasks.episodes import load_episodes, select_episodes

runner = CliRunner()


def test_list_shows_tasks_splits_and_agents():
    result = runner.invoke(app, ["list"])
    assert result.exit_code == 0, result.output
    for text in ("VSGM-PickPlace-v0", "valid_unseen", "10, 219, 308, 424", "expert", "random"):
        assert text in result.output


def test_expert_run_scores_full_marks(tmp_path):
    out = tmp_path / "run"
    result = runner.invoke(
        app,
        [
            "run",
            "--agent",
            "expert",
            "--tasks",
            "VSGM-PickPlace-v0",
            "--tasks",
            "pick_cool_then_place_in_recep",
            "--split",
            "valid_seen",
            "--episodes",
            "1",
            "--annotations",
            "1",
            "--out",
            str(out),
            "--subgoals",
        ],
    )
    assert result.exit_code == 0, result.output
    report = json.loads((out / "results.json").read_text())
    listed = load_episodes("valid_seen")
    chosen = select_episodes("valid_seen", ["pick_and_place_simple", "pick_cool_then_place_in_recep"], 1)
    assert [row["episode_name"] for row in report["episodes"]] == [listed[i].id for i in chosen]
    overall = report["aggregates"]["all"]
    assert overall["episodes"] == 2 and overall["sr"] == overall["gc"] == overall["plw_sr"] == overall["plw_gc"] == 1.0
    assert report["subgoals"]["all"]["sr"] == 1.0 and "CoolObject" in report["subgoals"]
    assert (out / "episodes.csv").read_text().startswith("episode_name,task_type,")
    assert (out / "episodes.csv").read_text().count("\n") == 3
    assert "Task SR (GC)" in result.output and "100.0 (100.0)" in result.output


@pytest.mark.parametrize(
    "args, message",
    [
        (["run", "--agent", "oracle"], "unknown agent 'oracle'"),
        (["run", "--tasks", "Juggle"], "unknown task 'Juggle'"),
        (["run", "--split", "test"], "unknown split 'test'"),
        (["run", "--checkpoint", "/nonexistent.pt"], "does not exist"),
    ],
)
def test_run_rejects_bad_arguments_in_one_line(args, message):
    result = runner.invoke(app, args)
    assert result.exit_code == 2 and message in result.output and "Traceback" not in result.output


def test_jobs_carry_the_split_list_index_and_the_listed_name():
    types = ["look_at_obj_in_light", "pick_and_place_simple"]
    jobs = RunSpec(agent="expert", split="valid_unseen", tasks=types, episodes_per_type=2, annotations=1).jobs()
    listed = load_episodes("valid_unseen")
    assert [j.episode_index for j in jobs] == select_episodes("valid_unseen", types, 2)
    assert [listed[j.episode_index].params.task_type for j in jobs] == [types[0]] * 2 + [types[1]] * 2
    assert [j.episode_name for j in jobs] == [listed[j.episode_index].id for j in jobs]
    every = RunSpec(agent="expert", split="valid_unseen", tasks=types).jobs()
    assert len(every) == sum(len(e.annotations) for e in listed if e.params.task_type in types)
    assert [j.repeat_idx for j in every[:3]] == [0, 1, 2] and len({j.episode_index for j in every[:3]}) == 1


def test_the_process_pool_keeps_the_items_order():
    assert list(map_in_processes(abs, [-3, 1, -2, 5, -4], workers=2)) == [3, 1, 2, 5, 4]
    assert sorted(map_in_processes(abs, [-3, 1, -2], workers=2, ordered=False)) == [1, 2, 3]
    assert list(map_in_processes(abs, [], workers=2)) == []


def _pool_workers(pid: int) -> list[psutil.Process]:
    """The worker processes among ``pid``'s children (not multiprocessing's resource tracker, nor a
    child that has already exited and is a zombie until reaped)."""
    workers = []
    for child in psutil.Process(pid).children():
        try:
            if "resource_tracker" not in " ".join(child.cmdline()):
                workers.append(child)
        except (psutil.ZombieProcess, psutil.NoSuchProcess):
            continue
    return workers


def test_pool_workers_exit_when_their_parent_dies():
    code = (
        "import time; from vsgm_bench.core.workers import map_in_processes; "
        "list(map_in_processes(time.sleep, [600, 600], workers=2))"
    )
    parent = subprocess.Popen([sys.executable, "-c", code], env={**os.environ, "OMP_NUM_THREADS": "1"})
    try:
        deadline = time.monotonic() + 120
        while len(workers := _pool_workers(parent.pid)) < 2:
            assert parent.poll() is None and time.monotonic() < deadline, "the pool did not start"
            time.sleep(0.1)
        os.kill(parent.pid, signal.SIGKILL)
        _, alive = psutil.wait_procs(workers, timeout=30)
        assert not alive, f"orphaned workers still run: {[w.pid for w in alive]}"
    finally:
        if parent.poll() is None:
            parent.kill()
        parent.wait()


def test_two_workers_match_the_serial_run():
    jobs = RunSpec(
        agent="random",
        split="valid_seen",
        tasks=("pick_and_place_simple", "look_at_obj_in_light"),
        episodes_per_type=1,
        annotations=1,
    ).jobs()
    serial = [r for r, _ in run_jobs(jobs, workers=1)]
    parallel = [r for r, _ in run_jobs(jobs, workers=2)]
    assert serial == parallel


def test_report_merges_runs_into_a_table_and_a_plot(tmp_path):
    for agent in ("expert", "random"):
        result = runner.invoke(
            app,
            [
                *("run", "--agent", agent, "--tasks", "VSGM-Examine-v0", "--episodes", "1", "--annotations", "1"),
                *("--out", str(tmp_path / agent)),
            ],
        )
        assert result.exit_code == 0, result.output
    result = runner.invoke(
        app,
        [
            "report",
            str(tmp_path / "expert"),
            str(tmp_path / "random" / "results.json"),
            "--out",
            str(tmp_path / "report"),
        ],
    )
    assert result.exit_code == 0, result.output
    text = (tmp_path / "report" / "report.md").read_text()
    assert "expert (valid_seen)" in text and "random (valid_seen)" in text and "100.0 (100.0)" in text
    assert (tmp_path / "report" / "report.png").stat().st_size > 1000
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    result = runner.invoke(app, ["report", str(bad)])
    assert result.exit_code == 2 and "not a vsgm-bench results.json" in result.output
