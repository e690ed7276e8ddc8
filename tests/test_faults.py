"""Faults handled, not hoped for (issue 33, item 2): a worker that hangs past the time limit or dies
is replaced, its item tried again a bounded number of times, and finally reported as failed; the
runner records such a job as an error row that the aggregates, the tables and ``results verify``
count. The agents that fault are registered here (in the test, not in the package); a spawned
worker registers them too when it unpickles a job whose options hold a ``Fault`` of this module."""

from __future__ import annotations

import csv
import os
import signal
import time
from dataclasses import replace
from enum import StrEnum
from pathlib import Path

import pytest
from test_ray import ray_head  # noqa: F401  (the fixture)

from vsgm_bench.agents.base import AGENTS, AgentTask, ExpertAgent
from vsgm_bench.core.files import write_json
from vsgm_bench.core.workers import ItemFailed, Limits, WorkerFailed, iter_in_processes, map_in_processes
from vsgm_bench.evaluation.metrics import aggregate
from vsgm_bench.evaluation.runner import (
    JobResult,
    RunSettings,
    RunSpec,
    error_result,
    record_path,
    run_jobs,
    start_run,
    write_results,
)
from vsgm_bench.evaluation.verify import verify_results
from vsgm_bench.results import table


def _faulty(item: str) -> str:
    """``hang`` sleeps past any limit, ``die`` kills its process, ``flaky:PATH`` kills it on the
    first try only (PATH marks that try), anything else is returned."""
    if item == "hang":
        time.sleep(3600)
    if item == "die":
        os.kill(os.getpid(), signal.SIGKILL)
    kind, _, mark = item.partition(":")
    if kind == "flaky" and not Path(mark).exists():
        Path(mark).touch()
        os._exit(3)
    return item


@pytest.mark.slow
def test_a_dead_or_hung_worker_is_replaced_and_its_item_tried_again(tmp_path):
    flaky = f"flaky:{tmp_path / 'tried'}"
    items = ["a", "hang", "die", flaky, "b"]
    outcomes = dict(iter_in_processes(_faulty, items, workers=2, limits=Limits(timeout_s=2, retries=1)))
    assert sorted(outcomes) == list(range(len(items)))
    assert [outcomes[k] for k in (0, 3, 4)] == ["a", flaky, "b"]
    assert outcomes[1] == ItemFailed("no result within the 2 s time limit", 2)
    assert outcomes[2] == ItemFailed("its worker process died (killed by SIGKILL)", 2)


def test_map_in_processes_raises_when_an_item_faults_on_every_try():
    with pytest.raises(
        WorkerFailed, match=r"item 1 of _faulty failed: its worker process died \(killed by SIGKILL\) \(1 try\)"
    ):
        list(map_in_processes(_faulty, ["a", "die"], workers=1, limits=Limits(retries=0)))


def test_limits_are_checked():
    with pytest.raises(ValueError, match="positive number of seconds"):
        Limits(timeout_s=0)
    with pytest.raises(ValueError, match="retries are a count"):
        Limits(retries=-1)


class Fault(StrEnum):
    """What ``FaultyAgent`` does on an episode. A job whose options hold one is unpickled in a
    spawned worker by importing this module, which registers the agent there too."""

    HANG = "hang"
    DIE = "die"


class FaultyAgent(ExpertAgent):
    """The expert, except on the episodes of ``faults``: there it hangs or kills its own process at reset."""

    def __init__(self, faults: dict[str, Fault]):
        self.faults = faults

    def reset(self, task: AgentTask) -> None:
        super().reset(task)
        fault = self.faults.get(task.env.episode.id)
        if fault == Fault.HANG:
            time.sleep(3600)
        if fault == Fault.DIE:
            os.kill(os.getpid(), signal.SIGKILL)


FAULTY = "test-faulty"
AGENTS[FAULTY] = FaultyAgent

EXPERT = RunSpec(
    agent="expert", split="valid_seen", tasks=("pick_and_place_simple",), episodes_per_type=3, annotations=1
)
TIMEOUT_S = 120.0
"""Longer than a worker's first episode on a loaded machine (its env is built in it)."""


@pytest.fixture(scope="module")
def undisturbed() -> list[JobResult]:
    return run_jobs(EXPERT.jobs())


@pytest.mark.slow
@pytest.mark.parametrize("workers", [2, 1])
def test_a_hung_and_a_dead_episode_are_error_rows_and_the_others_undisturbed(undisturbed, workers):
    names = [job.episode_name for job in EXPERT.jobs()]
    faults = {names[0]: Fault.DIE, names[2]: Fault.HANG}
    spec = replace(EXPERT, agent=FAULTY, agent_options={"faults": faults})
    faulty = run_jobs(spec.jobs(), workers, limits=Limits(TIMEOUT_S, retries=0))
    assert [r.episode.episode_name for r in faulty] == names
    assert faulty[1] == undisturbed[1]
    reasons = {
        Fault.DIE: "its worker process died (killed by SIGKILL) (1 try)",
        Fault.HANG: f"no result within the {TIMEOUT_S:g} s time limit (1 try)",
    }
    for position in (0, 2):
        error = faulty[position].episode
        assert error.error == reasons[faults[names[position]]]
        assert (error.success, error.conditions_met, error.steps, faulty[position].subgoals) == (False, 0, 0, [])
    totals = aggregate([r.episode for r in faulty])
    assert (totals["episodes"], totals["errors"], totals["sr"]) == (3, 2, 1 / 3)


def test_an_error_row_is_counted_shown_verified_and_tried_again_on_resume(tmp_path):
    settings = RunSettings.create(EXPERT)
    jobs, finished = start_run(tmp_path, settings)
    assert finished == {}
    reason = "its worker process died (killed by SIGKILL) (2 tries)"
    results = [error_result(job, reason) for job in jobs]
    for job, result in zip(jobs, results):
        write_json(record_path(tmp_path, job), result.to_dict())
    report = write_results(tmp_path, settings.config(2, None), results, settings.manifest())
    assert verify_results(tmp_path).passed
    assert report["aggregates"]["all"] == {
        "episodes": 3,
        "dropped": 0,
        "errors": 3,
        "sr": 0.0,
        "gc": 0.0,
        "plw_sr": 0.0,
        "plw_gc": 0.0,
    }
    shown = table(report).splitlines()
    assert "3 evaluation(s) ended in an error, counted as failures:" in shown
    assert f"- {jobs[0].episode_name} (annotation 0): {reason}" in shown
    with (tmp_path / "episodes.csv").open() as rows:
        assert [row["error"] for row in csv.DictReader(rows)] == [reason] * 3
    assert start_run(tmp_path, settings)[1] == {}


RAY_TIMEOUT_S = 300.0
"""On Ray a task's limit runs from its start in Ray's queue: it includes starting a Ray worker
process, which imports this module and builds the env (120 s were not enough at load 9 on 2 cores)."""


@pytest.fixture
def ray_head_importing_this_module(monkeypatch, request):
    """``test_ray``'s loopback head, whose workers import this module (they unpickle its ``Fault``)."""
    tests = str(Path(__file__).parent)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [tests, os.environ.get("PYTHONPATH")])))
    return request.getfixturevalue("ray_head")


@pytest.mark.slow
def test_on_ray_a_hung_and_a_dead_episode_are_error_rows_and_the_others_undisturbed(
    undisturbed, ray_head_importing_this_module
):
    port, _ = ray_head_importing_this_module
    names = [job.episode_name for job in EXPERT.jobs()]
    spec = replace(EXPERT, agent=FAULTY, agent_options={"faults": {names[0]: Fault.DIE, names[2]: Fault.HANG}})
    faulty = run_jobs(spec.jobs(), ray_address=f"127.0.0.1:{port}", limits=Limits(RAY_TIMEOUT_S, retries=0))
    assert faulty[1] == undisturbed[1]
    assert faulty[0].episode.error == "its Ray worker died (WorkerCrashedError) (1 try)"
    assert faulty[2].episode.error == f"no result within the {RAY_TIMEOUT_S:g} s time limit (1 try)"
