"""``vsgm-bench results verify``: a results.json checked against its manifest, the episode list,
the evaluations its settings select, and its aggregates recomputed from its rows."""

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

import vsgm_bench
from vsgm_bench.agents.base import ActionLevel
from vsgm_bench.cli import app
from vsgm_bench.evaluation.metrics import EpisodeResult, SubgoalResult
from vsgm_bench.evaluation.runner import JobResult, _JobRunner, aggregates_of
from vsgm_bench.evaluation.verify import verify_results
from vsgm_bench.tasks.episodes import load_episodes

RUN = ["run", "--agent", "random", "--tasks", "pick_and_place_simple", "--episodes", "2", "--annotations", "2"]


def _fake(job) -> JobResult:
    """A result made from the job alone (the runner's records and files are real)."""
    episode = load_episodes(job.spec.split)[job.episode_index]
    index = job.episode_index + job.repeat_idx
    result = EpisodeResult(
        job.episode_name, episode.params.task_type, index % 2 == 0, index % 3, 3, episode.expert_length, index + 1,
        repeat_idx=job.repeat_idx,
    )  # fmt: skip
    return JobResult(result, [])


@pytest.fixture(scope="module")
def results_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("verify") / "run"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(_JobRunner, "__call__", lambda self, job: _fake(job))
        result = CliRunner().invoke(app, [*RUN, "--out", str(out)])
    assert result.exit_code == 0, result.output
    return out / "results.json"


def _tampered(results_file: Path, tmp_path: Path, change) -> Path:
    report = json.loads(results_file.read_text())
    change(report)
    path = tmp_path / "results.json"
    path.write_text(json.dumps(report))
    return path


def test_a_run_writes_a_manifest_that_verifies(results_file):
    report = json.loads(results_file.read_text())
    manifest = report["manifest"]
    assert (manifest["agent"], manifest["track"], manifest["level"]) == ("random", "oracle", "low")
    assert manifest["version"] == report["versions"]["vsgm-bench"] == vsgm_bench.__version__
    assert len(manifest["list_sha256"]) == 64
    result = CliRunner().invoke(app, ["results", "verify", str(results_file)])
    assert result.exit_code == 0 and "ok, 4 evaluations" in result.output


def test_a_missing_evaluation_is_named(results_file, tmp_path):
    path = _tampered(results_file, tmp_path, lambda report: report["episodes"].pop(1))
    result = CliRunner().invoke(app, ["results", "verify", str(path)])
    assert result.exit_code == 2 and "1 evaluations missing: " in result.output
    assert "annotation 1" in result.output and "1 of 1 results files do not verify" in result.output


def test_a_duplicated_evaluation_is_named(results_file, tmp_path):
    path = _tampered(results_file, tmp_path, lambda report: report["episodes"].append(report["episodes"][0]))
    problems = verify_results(path).problems
    assert any(p.startswith("1 evaluations listed more than once: ") for p in problems)
    assert any(p.startswith("aggregates differ from those recomputed from its rows: ") for p in problems)


def test_a_rows_own_expert_length_is_named(results_file, tmp_path):
    def shorten(report):  # a shorter L*, a higher path weight, the aggregates made to agree
        report["episodes"][2]["expert_length"] -= 1
        rows = [EpisodeResult.from_dict(row) for row in report["episodes"]]
        report["aggregates"], report["subgoals"] = json.loads(json.dumps(aggregates_of(ActionLevel.LOW, rows, [])))

    (problem,) = verify_results(_tampered(results_file, tmp_path, shorten)).problems
    episode = json.loads(results_file.read_text())["episodes"][2]["episode_name"]
    assert problem == f"1 rows' expert_length (PLW's L*) is not their listed episode's: {episode}"


def _with_subgoals(job) -> JobResult:
    """``_fake`` and a result for every subgoal of the episode, each with its listed L*."""
    episode = load_episodes(job.spec.split)[job.episode_index]
    lengths = [episode.subgoal_expert_length(i) for i in range(len(episode.subgoals))]
    subgoals = [
        SubgoalResult(job.episode_name, i, s.kind, i % 2 == 0, lengths[i], 4, repeat_idx=job.repeat_idx)
        for i, s in enumerate(episode.subgoals)
    ]
    return JobResult(_fake(job).episode, subgoals)


def test_a_subgoal_rows_own_expert_length_is_named(tmp_path):
    out = tmp_path / "run"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(_JobRunner, "__call__", lambda self, job: _with_subgoals(job))
        result = CliRunner().invoke(app, [*RUN, "--subgoals", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert verify_results(out).passed, verify_results(out).problems

    def lengthen(report):  # a longer subgoal L*, a higher PLW, the aggregates made to agree
        report["subgoal_results"][3]["expert_length"] += 2
        rows = [EpisodeResult.from_dict(row) for row in report["episodes"]]
        subgoals = [SubgoalResult.from_dict(row) for row in report["subgoal_results"]]
        report["aggregates"], report["subgoals"] = json.loads(
            json.dumps(aggregates_of(ActionLevel.LOW, rows, subgoals))
        )

    (problem,) = verify_results(_tampered(out / "results.json", tmp_path, lengthen)).problems
    row = json.loads((out / "results.json").read_text())["subgoal_results"][3]
    assert problem == (
        f"1 subgoal rows' expert_length (PLW's L*) is not their listed subgoal's: {row['episode_name']} "
        f"subgoal {row['index']}"
    )


def test_a_tampered_aggregate_is_named(results_file, tmp_path):
    def inflate(report):
        report["aggregates"]["all"]["sr"] += 0.25

    assert verify_results(_tampered(results_file, tmp_path, inflate)).problems == (
        "aggregates differ from those recomputed from its rows: all",
    )


def test_a_wrong_list_digest_is_named(results_file, tmp_path):
    def other_list(report):
        report["manifest"]["list_sha256"] = "0" * 64

    (problem,) = verify_results(_tampered(results_file, tmp_path, other_list)).problems
    assert problem.startswith("measured on another valid_seen episode list (SHA-256 000000000000...)")


def test_an_inconsistent_manifest_is_named(results_file, tmp_path):
    def relabel(report):
        report["manifest"]["agent"] = "vsgm"
        report["versions"]["vsgm-bench"] = "9.9"

    version = json.loads(results_file.read_text())["manifest"]["version"]
    assert verify_results(_tampered(results_file, tmp_path, relabel)).problems == (
        "the manifest's agent 'vsgm' is not its settings' 'random'",
        f"the manifest's version {version!r} is not the versions' vsgm-bench '9.9'",
    )


def test_complete_asks_for_every_listed_evaluation(results_file):
    problems = verify_results(results_file, complete=True).problems
    assert [p.split(":")[1].split("(")[0].strip() for p in problems] == [
        "its settings restrict tasks",
        "its settings restrict episodes_per_type",
        "its settings restrict annotations",
    ]


@pytest.mark.parametrize("content", ["not json", '{"episodes": []}'])
def test_a_file_that_is_not_a_results_json_is_a_problem_not_a_traceback(tmp_path, content):
    path = tmp_path / "results.json"
    path.write_text(content)
    result = CliRunner().invoke(app, ["results", "verify", str(path), str(tmp_path / "absent.json")])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert "2 of 2 results files do not verify" in result.output and "absent.json does not exist" in result.output
