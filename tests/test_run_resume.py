"""`vsgm-bench run` is resumable and atomic: each finished episode is recorded at once, a rerun of the
same command continues where it stopped and ends with the files of an uninterrupted run, another
command on the folder is refused unless --overwrite, a second run on a folder another one is using
is refused at once, stale results and partial replays never look current. The fast tests run the
CLI with a stand-in for the episode evaluation; the slow one kills the real CLI twice."""

from __future__ import annotations

import json
import os
import random
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from vsgm_bench.cli import app
from vsgm_bench.core.files import exclusive_lock, temp_path, temp_pattern
from vsgm_bench.evaluation.metrics import Accounting, EpisodeResult, SubgoalResult
from vsgm_bench.evaluation.runner import (
    EPISODES_NAME,
    JOBS_DIR,
    RESULTS_NAME,
    RUN_NAME,
    TIMING_KEY,
    JobResult,
    RunFolderError,
    RunSettings,
    RunSpec,
    _JobRunner,
    record_path,
    start_run,
    write_results,
)
from vsgm_bench.replay import EpisodeRecorder, recording_error
from vsgm_bench.tasks.definitions import TASK_TYPES
from vsgm_bench.tasks.episodes import load_episodes

cli = CliRunner()

COMMAND = ["run", "--agent", "random", "--tasks", "all", "--episodes", "1", "--annotations", "1", "--subgoals"]
JOBS = len(TASK_TYPES)
"""COMMAND's jobs: one episode per task type."""


class Interrupted(Exception):
    """What the stand-in raises to end a run as a kill would."""


class FakeEvaluation:
    """Stands in for ``_JobRunner.__call__``: a result made from the job alone (an empty replay file
    where the job asks for one), and an interruption after ``stop_after`` jobs."""

    def __init__(self):
        self.calls: list[int] = []
        self.stop_after: int | None = None

    def __call__(self, job) -> JobResult:
        if self.stop_after is not None and len(self.calls) == self.stop_after:
            raise Interrupted(f"stopped after {self.stop_after} jobs")
        self.calls.append(job.episode_index)
        if job.spec.replay is not None:
            (Path(job.spec.replay) / job.replay_name).write_bytes(b"")
        episode = load_episodes(job.spec.split)[job.episode_index]
        index = job.episode_index
        result = EpisodeResult(
            job.episode_name, episode.params.task_type, index % 2 == 0, index % 3, 3, episode.expert_length, index + 1
        )
        subgoals = [SubgoalResult(job.episode_name, 0, "GotoLocation", index % 3 == 0, 4, index % 5 + 1)]
        return JobResult(result, subgoals if job.spec.subgoals else [])


@pytest.fixture
def evaluation(monkeypatch) -> FakeEvaluation:
    fake = FakeEvaluation()
    monkeypatch.setattr(_JobRunner, "__call__", lambda self, job: fake(job))
    return fake


def _run(out: Path, *extra: str):
    return cli.invoke(app, [*COMMAND, "--out", str(out), *extra])


def _outputs(out: Path) -> tuple[dict, bytes]:
    """What a run folder's results say, but the command's own ``timing`` (its wall seconds and the
    evaluations it ran, which differ between an uninterrupted and a resumed run by design)."""
    report = json.loads((out / RESULTS_NAME).read_text())
    report.pop(TIMING_KEY)
    return report, (out / EPISODES_NAME).read_bytes()


def test_a_rerun_resumes_where_the_run_stopped_and_ends_as_an_uninterrupted_run(tmp_path, evaluation):
    assert _run(tmp_path / "whole").exit_code == 0
    order = list(evaluation.calls)
    assert len(order) == JOBS

    evaluation.calls.clear()
    evaluation.stop_after = 3
    stopped = _run(tmp_path / "cut")
    assert isinstance(stopped.exception, Interrupted)
    assert sorted(p.name for p in (tmp_path / "cut" / JOBS_DIR).iterdir()) == sorted(f"{i}-0.json" for i in order[:3])
    assert not (tmp_path / "cut" / RESULTS_NAME).exists() and not (tmp_path / "cut" / EPISODES_NAME).exists()

    evaluation.calls.clear()
    evaluation.stop_after = None
    resumed = _run(tmp_path / "cut")
    assert resumed.exit_code == 0, resumed.output
    assert evaluation.calls == order[3:]
    assert f"3 of {JOBS} episodes already done" in resumed.output and f"3/{JOBS}" in resumed.output
    assert _outputs(tmp_path / "cut") == _outputs(tmp_path / "whole")
    report = json.loads((tmp_path / "cut" / RESULTS_NAME).read_text())
    assert len(report["episodes"]) == JOBS and len(report["subgoal_results"]) == JOBS

    evaluation.calls.clear()
    timing = json.loads((tmp_path / "cut" / RESULTS_NAME).read_text())[TIMING_KEY]
    assert _run(tmp_path / "cut").exit_code == 0 and evaluation.calls == []
    assert _outputs(tmp_path / "cut") == _outputs(tmp_path / "whole")
    again = json.loads((tmp_path / "cut" / RESULTS_NAME).read_text())[TIMING_KEY]
    assert again["evaluations"] == timing["evaluations"] == JOBS - 3, "a rerun of a finished run keeps its cost"
    assert again["seconds"] >= timing["seconds"]


def test_the_previous_results_are_removed_when_a_run_starts(tmp_path, evaluation):
    out = tmp_path / "run"
    assert _run(out).exit_code == 0
    (out / JOBS_DIR / f"{evaluation.calls[-1]}-0.json").unlink()
    evaluation.stop_after = len(evaluation.calls)
    assert isinstance(_run(out).exception, Interrupted)
    assert not (out / RESULTS_NAME).exists() and not (out / EPISODES_NAME).exists()


@pytest.mark.parametrize(
    "extra, difference",
    [
        (["--episodes", "2"], "episodes_per_type 1 (this command: 2)"),
        (["--agent", "expert"], "agent 'random' (this command: 'expert')"),
        (["--accounting", "alfred"], "accounting 'benchmark' (this command: 'alfred')"),
    ],
)
def test_another_command_on_the_folder_is_refused_unless_overwrite(tmp_path, evaluation, extra, difference):
    out = tmp_path / "run"
    replays = tmp_path / "replays"
    assert _run(out, "--replay", str(replays)).exit_code == 0
    before = _outputs(out)
    old_replays = sorted(replays.iterdir())
    command = [*COMMAND, "--out", str(out), *extra]
    refused = cli.invoke(app, command)
    assert refused.exit_code == 2 and len(refused.output.strip().splitlines()) == 1
    assert difference in refused.output and f"replay {str(replays)!r} (this command: None)" in refused.output
    assert "--overwrite" in refused.output and _outputs(out) == before and sorted(replays.iterdir()) == old_replays

    evaluation.calls.clear()
    replaced = cli.invoke(app, [*command, "--overwrite"])
    assert replaced.exit_code == 0, replaced.output
    jobs = len(evaluation.calls)
    assert sorted(p.name for p in (out / JOBS_DIR).iterdir()) == sorted(f"{i}-0.json" for i in evaluation.calls)
    assert len(json.loads((out / RESULTS_NAME).read_text())["episodes"]) == jobs
    assert json.loads((out / RUN_NAME).read_text())["replay"] is None
    assert list(replays.iterdir()) == [], "the replaced run's replays are left"


def test_the_same_tasks_spelt_otherwise_are_the_same_run(tmp_path, evaluation):
    out = tmp_path / "run"
    assert _run(out).exit_code == 0
    evaluation.calls.clear()
    again = cli.invoke(app, [*COMMAND, "--out", str(out), "--tasks", "VSGM-PickPlace-v0", "--workers", "2"])
    assert again.exit_code == 0, again.output
    assert evaluation.calls == []


def test_a_folder_with_results_but_no_settings_is_refused_unless_overwrite(tmp_path, evaluation):
    out = tmp_path / "old"
    write_results(out, {"agent": "random", "split": "valid_seen"}, [])
    refused = _run(out)
    assert refused.exit_code == 2 and f"holds {RESULTS_NAME}, {EPISODES_NAME} but no {RUN_NAME}" in refused.output
    assert _run(out, "--overwrite").exit_code == 0 and len(evaluation.calls) == JOBS


class Held(Exception):
    """What the tests' own hold of a run folder's lock raises when a run holds it."""


def test_a_run_on_a_folder_another_run_is_using_is_refused_at_once(tmp_path, evaluation, monkeypatch):
    out = tmp_path / "run"
    assert _run(out).exit_code == 0
    before = _outputs(out)
    stale = out / f".{RESULTS_NAME}.99999.tmp"
    stale.write_bytes(b"the other run's write")
    with exclusive_lock(out, Held(f"{out} is held")):
        refused = _run(out, "--overwrite")
    assert refused.exit_code == 2 and refused.output.strip().splitlines() == [
        f"error: another vsgm-bench run is using {out}; wait for it to end, or use another --out"
    ]
    assert _outputs(out) == before and stale.exists() and len(list((out / JOBS_DIR).iterdir())) == JOBS

    def held_while_evaluating(runner, job):
        with pytest.raises(Held), exclusive_lock(out, Held(f"{out} is held")):
            pass
        return evaluation(job)

    monkeypatch.setattr(_JobRunner, "__call__", held_while_evaluating)
    evaluation.calls.clear()
    replaced = _run(out, "--overwrite")
    assert replaced.exit_code == 0, replaced.output
    assert len(evaluation.calls) == JOBS and _outputs(out) == before and not stale.exists()
    with exclusive_lock(out, Held(f"{out} is still held after the run")):
        pass


def _settings(**changes) -> RunSettings:
    values = dict(
        agent="random",
        checkpoint=None,
        split="valid_seen",
        tasks=["pick_and_place_simple"],
        episodes_per_type=2,
        subgoals=False,
        replay=None,
        accounting=Accounting.BENCHMARK,
        annotations=1,
    )
    return RunSettings.create(RunSpec(**values | changes))


def test_settings_round_trip_and_name_their_differences():
    settings = _settings(tasks=list(TASK_TYPES), subgoals=True, accounting=Accounting.ALFRED)
    assert RunSettings.from_dict(json.loads(json.dumps(settings.to_dict()))) == settings
    other = RunSettings.from_dict(settings.to_dict() | {"versions": settings.versions | {"torch": "0.1"}})
    assert settings.differences(other) == [f"torch version {settings.versions['torch']!r} (this command: '0.1')"]
    assert settings.differences(settings) == []


def test_a_checkpoint_rewritten_at_its_path_is_another_run(tmp_path):
    checkpoint = tmp_path / "best.pt"
    checkpoint.write_bytes(b"first")
    first = _settings(agent="vsgm", checkpoint=str(checkpoint))
    checkpoint.write_bytes(b"second")
    second = _settings(agent="vsgm", checkpoint=str(checkpoint))
    assert [d.split()[0] for d in first.differences(second)] == ["checkpoint_sha256"]


def test_a_start_removes_the_temp_files_of_killed_writers(tmp_path):
    out, replays = tmp_path / "run", tmp_path / "replays"
    settings = _settings(replay=str(replays))
    jobs, _ = start_run(out, settings)
    replays.mkdir()
    stale = [
        out / f".{RESULTS_NAME}.99999.tmp",
        out / JOBS_DIR / f".{jobs[0].episode_index}.json.99999.tmp",
        replays / f".{jobs[1].replay_name}.99999.tmp",
    ]
    for path in stale:
        path.write_bytes(b"partial")
    whole = replays / jobs[0].replay_name
    whole.write_bytes(b"")
    assert start_run(out, settings) == (jobs, {})
    assert [path for path in stale if path.exists()] == [] and whole.exists()


def test_a_record_of_another_episode_is_refused(tmp_path):
    out = tmp_path / "run"
    settings = _settings()
    jobs, _ = start_run(out, settings)
    first, second = jobs
    result = JobResult(EpisodeResult(second.episode_name, "pick_and_place_simple", True, 1, 1, 5, 5), [])
    record_path(out, first).write_text(json.dumps(result.to_dict()))
    with pytest.raises(
        RunFolderError, match=re.escape(f"records {second.episode_name}, but episode {first.episode_index}")
    ):
        start_run(out, settings)
    record_path(out, first).write_text("{")
    with pytest.raises(RunFolderError, match="is not a vsgm-bench job record"):
        start_run(out, settings)
    assert start_run(out, settings, overwrite=True) == (jobs, {})


def test_a_replay_is_whole_under_its_name_or_absent(tmp_path):
    path = tmp_path / "episode.rrd"
    with EpisodeRecorder(path, "episode", class_names=["Tomato"]):
        assert not path.exists() and temp_path(path).exists()
    assert recording_error(path) is None and not temp_path(path).exists()
    cut = tmp_path / "cut.rrd"
    with pytest.raises(Interrupted), EpisodeRecorder(cut, "cut", class_names=["Tomato"]):
        raise Interrupted
    assert list(tmp_path.glob("cut*")) == [] and list(tmp_path.glob(temp_pattern("cut.rrd"))) == []


def _records(out: Path) -> int:
    folder = out / JOBS_DIR
    return len(list(folder.glob("*.json"))) if folder.is_dir() else 0


@pytest.mark.slow
def test_the_cli_killed_twice_and_rerun_ends_as_an_uninterrupted_run(tmp_path):
    """Random agent, two episodes per task type, with replays: SIGKILLed twice at random moments,
    each after at least one more episode has finished, then rerun to the end."""
    command = [sys.executable, "-m", "vsgm_bench.cli", "run", "--agent", "random", "--tasks", "all", "--episodes", "2"]
    command += ["--annotations", "1"]
    environment = {**os.environ, "OMP_NUM_THREADS": "1"}

    logs = []

    def run(name: str) -> subprocess.Popen:
        """The command in folder ``name`` (the same relative paths in both folders' results)."""
        (tmp_path / name).mkdir(exist_ok=True)
        logs.append(tmp_path / f"{name}-{len(logs)}.log")
        with logs[-1].open("w") as log:
            return subprocess.Popen(
                [*command, "--out", ".", "--replay", "replays"],
                cwd=tmp_path / name,
                env=environment,
                stdout=log,
                stderr=subprocess.STDOUT,
            )

    whole = run("whole")
    assert whole.wait(timeout=600) == 0, logs[-1].read_text()
    jobs = _records(tmp_path / "whole")
    seed = random.randrange(2**32)
    rng = random.Random(seed)
    cut = tmp_path / "cut"
    for kill in range(2):
        done = _records(cut)
        process = run("cut")
        try:
            deadline = time.monotonic() + 300
            while _records(cut) <= done:
                assert process.poll() is None and time.monotonic() < deadline, logs[-1].read_text()
                time.sleep(0.05)
            time.sleep(rng.uniform(0.0, 1.0))
            assert process.poll() is None, f"run {kill} ended before its kill (seed {seed})"
        finally:
            process.send_signal(signal.SIGKILL)
            process.wait()
        assert not (cut / RESULTS_NAME).exists() and _records(cut) < jobs, f"seed {seed}"
    resumed = run("cut")
    assert resumed.wait(timeout=600) == 0, logs[-1].read_text()
    assert f"of {jobs} episodes already done" in logs[-1].read_text()
    assert _outputs(cut) == _outputs(tmp_path / "whole"), f"seed {seed}"
    names = sorted(p.name for p in (cut / "replays").iterdir())
    assert names == sorted(p.name for p in (tmp_path / "whole" / "replays").iterdir()) and len(names) == jobs
    assert [recording_error(cut / "replays" / name) for name in names] == [None] * jobs
