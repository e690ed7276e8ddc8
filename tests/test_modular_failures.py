"""Failure causes in results: the agent's own account (``episode_summary()``) asked for by the episode
loop and written in its results.json row, then sorted by ``classify_failure`` at analysis time
against the episode's true parameters (``vsgm-bench results failures``)."""

import json

from typer.testing import CliRunner

from vsgm_bench.agents.base import EpisodeSummary
from vsgm_bench.agents.modular.agent import FailureCause, ModularAgent, _Progress, classify_failure
from vsgm_bench.agents.modular.failures import Evaluated, failure_counts, failure_table
from vsgm_bench.agents.modular.program import program_of
from vsgm_bench.cli import app
from vsgm_bench.evaluation.loop import EpisodeLoop
from vsgm_bench.evaluation.metrics import EpisodeResult
from vsgm_bench.tasks.episodes import load_episodes

EPISODE = load_episodes("valid_unseen")[0]
RIGHT = tuple(str(s) for s in program_of(EPISODE.params))
WRONG = RIGHT[:-1]


def test_classify_failure_reads_the_agent_s_account_against_the_truth():
    truth = EPISODE.params
    assert classify_failure(True, EpisodeSummary(WRONG), truth) is None
    assert classify_failure(False, EpisodeSummary(WRONG, "limit"), truth) is FailureCause.WRONG_PROGRAM
    gave_up = EpisodeSummary(RIGHT, FailureCause.TARGET_NOT_FOUND.value)
    assert classify_failure(False, gave_up, truth) is FailureCause.TARGET_NOT_FOUND
    assert classify_failure(False, EpisodeSummary(RIGHT, finished=True), truth) is FailureCause.INTERACTION_FAILED
    assert classify_failure(False, EpisodeSummary(RIGHT), truth) is FailureCause.LIMIT


def test_the_modular_agent_s_summary_is_its_program_and_last_word():
    agent = ModularAgent()
    agent.program = program_of(EPISODE.params)
    agent.progress = _Progress(cause=FailureCause.NAVIGATION_FAILED, done=True)
    assert agent.episode_summary() == EpisodeSummary(RIGHT, "navigation_failed", finished=False)
    agent.progress = _Progress(done=True)
    assert agent.episode_summary() == EpisodeSummary(RIGHT, None, finished=True)


class _Env:
    def step(self, action):
        return {}, 0.0, action == "last", False, {}


class _Agent:
    def __init__(self, actions, summary):
        self.actions, self.summary = list(actions), summary

    def act(self, obs):
        return self.actions.pop(0)

    def episode_summary(self):
        return self.summary


class _Plain:
    def act(self, obs):
        return "stop"


def test_the_loop_asks_for_the_summary_however_the_episode_ends():
    summary = EpisodeSummary(("a",), "limit")
    loop = EpisodeLoop(stops=lambda action: action == "stop")
    assert loop.play(_Env(), _Agent(["move", "stop"], summary), {}, {}).summary == summary
    assert loop.play(_Env(), _Agent(["move", "last"], summary), {}, {}).summary == summary
    assert loop.play(_Env(), _Plain(), {}, {}).summary is None


def test_a_row_keeps_the_summary_and_old_rows_read_without_one():
    row = EpisodeResult(EPISODE.id, EPISODE.params.task_type, False, 0, 1, 5, 9, agent_summary=EpisodeSummary(RIGHT))
    back = EpisodeResult.from_dict(json.loads(json.dumps(row.to_dict())))
    assert back == row and back.agent_summary.program == RIGHT
    old = {k: v for k, v in row.to_dict().items() if k != "agent_summary"}
    assert EpisodeResult.from_dict(old).agent_summary is None


def test_the_taxonomy_counts_per_track_and_type():
    kind = EPISODE.params.task_type
    items = [
        Evaluated("rgbd", kind, True, EpisodeSummary(RIGHT, finished=True), EPISODE.params),
        Evaluated("rgbd", kind, False, EpisodeSummary(WRONG), EPISODE.params),
        Evaluated("rgbd", kind, False, EpisodeSummary(RIGHT, "interaction_failed"), EPISODE.params),
        Evaluated("oracle", kind, False, None, EPISODE.params),
    ]
    counts = failure_counts(items)
    assert counts["rgbd", kind] == {"success": 1, "wrong_program": 1, "interaction_failed": 1}
    assert counts["rgbd", "all"] == counts["rgbd", kind] and counts["oracle", "all"] == {"no_account": 1}
    table = failure_table(items)
    assert f"| rgbd | {kind} | 3 | 1 | 1 | 0 | 0 | 1 | 0 | 0 |" in table
    assert "no_account" not in failure_table(items[:3])


def test_results_failures_renders_the_taxonomy_of_results_files(tmp_path):
    rows = [
        EpisodeResult(EPISODE.id, EPISODE.params.task_type, False, 0, 1, 5, 9, agent_summary=summary).to_dict()
        for summary in (EpisodeSummary(WRONG), EpisodeSummary(RIGHT, "target_not_found"))
    ]
    config = {"split": "valid_unseen", "track": "rgbd", "episode_list": None}
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "results.json").write_text(json.dumps({"config": config, "episodes": rows}))
    result = CliRunner().invoke(app, ["results", "failures", str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert f"| rgbd | {EPISODE.params.task_type} | 2 | 0 | 1 | 1 | 0 | 0 | 0 |" in result.output
    empty = CliRunner().invoke(app, ["results", "failures", str(tmp_path / "run" / "nothing")])
    assert empty.exit_code == 2 and "no results.json" in empty.output and "Traceback" not in empty.output
    unlisted = [EpisodeResult("valid_unseen/not-listed/0", "x", False, 0, 1, 5, 9).to_dict()]
    (tmp_path / "run" / "results.json").write_text(json.dumps({"config": config, "episodes": unlisted}))
    wrong = CliRunner().invoke(app, ["results", "failures", str(tmp_path)])
    assert wrong.exit_code == 2 and "not-listed" in wrong.output
