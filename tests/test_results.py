"""``vsgm-bench results``: runs of several configurations and seeds -> pooled means, hierarchical
bootstrap intervals, the paper-format tables and the plot."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest
from typer.testing import CliRunner

from vsgm_bench.cli import app
from vsgm_bench.evaluation.metrics import Accounting, EpisodeResult, SubgoalResult
from vsgm_bench.evaluation.runner import JobResult, write_results
from vsgm_bench.results import (
    hierarchical_bootstrap,
    load_runs,
    results_markdown,
    summarise,
    trajectory,
)

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _episode(i: int, success: bool, steps: int = 20, task: str = "pick_and_place_simple") -> EpisodeResult:
    return EpisodeResult(f"valid_seen/e/{i}", task, success, int(success), 1, 10, steps)


def _write(
    root,
    row: str,
    seed: int,
    split: str,
    successes: list[bool],
    subgoal_successes: list[bool] = (),
    tasks: list[str] = (),
    subgoal_kind: str = "GotoLocation",
    track: str = "oracle",
):
    subgoals = [SubgoalResult(f"e/{i}", 0, subgoal_kind, s, 5, 5) for i, s in enumerate(subgoal_successes)]
    tasks = list(tasks) or ["pick_and_place_simple"] * len(successes)
    results = [
        JobResult(_episode(i, s, task=t), subgoals if i == 0 else []) for i, (s, t) in enumerate(zip(successes, tasks))
    ]
    write_results(root / f"{row}-s{seed}" / split, {"agent": row, "split": split, "track": track}, results)


@pytest.fixture
def runs(tmp_path):
    _write(tmp_path, "moca", 1, "valid_seen", [True, False, False, False])
    _write(tmp_path, "moca", 2, "valid_seen", [False, False, False, False])
    _write(tmp_path, "moca", 1, "valid_unseen", [False] * 4)
    _write(tmp_path, "vsgm", 1, "valid_seen", [True, True, False, False], [True, False])
    _write(tmp_path, "vsgm", 2, "valid_seen", [True, True, True, False], [True, True])
    (tmp_path / "not-a-run").mkdir()
    return tmp_path


def test_runs_are_grouped_by_row_seed_and_split(runs):
    loaded = load_runs(runs)
    assert set(loaded) == {"moca", "vsgm"}
    assert set(loaded["moca"]) == {"valid_seen", "valid_unseen"}
    assert sorted(loaded["vsgm"]["valid_seen"].episodes) == [1, 2]
    assert len(loaded["vsgm"]["valid_seen"].subgoals[2]) == 2


def test_scores_pool_seeds_and_episodes_with_intervals_around_them(runs):
    summary = summarise(runs, resamples=400)
    assert list(summary) == ["moca", "vsgm"], "rows follow the paper's order"
    seen = summary["vsgm"]["valid_seen"]
    assert seen["seeds"] == [1, 2] and seen["episodes"] == 4 and seen["evaluations"] == 8
    point, low, high = seen["sr"]
    assert point == pytest.approx(5 / 8) and 0.0 <= low < point < high <= 1.0
    assert seen["plw_sr"][0] == pytest.approx(5 * 10 * 0.5 / 80)
    assert seen["subgoals"]["GotoLocation"][0] == pytest.approx(3 / 4)
    assert summary["moca"]["valid_unseen"]["sr"] == (0.0, 0.0, 0.0), "no variation, no interval width"


def test_rows_written_before_the_episode_name_rename_still_load(runs):
    path = runs / "vsgm-s1" / "valid_seen" / "results.json"
    report = json.loads(path.read_text())
    expected = load_runs(runs)["vsgm"]["valid_seen"]
    for row in report["episodes"] + report["subgoal_results"]:
        row["episode_id"] = row.pop("episode_name")
    path.write_text(json.dumps(report))
    assert report["subgoal_results"] and load_runs(runs)["vsgm"]["valid_seen"] == expected
    assert expected.episodes[1][0] == EpisodeResult.from_dict(report["episodes"][0])


def test_bootstrap_is_seeded_and_resamples_groups():
    groups = [[1.0] * 5, [0.0] * 5]
    mean = lambda items: sum(items) / len(items)  # noqa: E731
    first = hierarchical_bootstrap(groups, mean, resamples=300, seed=1)
    assert first == hierarchical_bootstrap(groups, mean, resamples=300, seed=1)
    assert first[0] == 0.5 and first[1] == 0.0 and first[2] == 1.0, "seed-level variation dominates"


def test_an_episodes_evaluations_are_drawn_together():
    """Three annotations of one episode are one episode's evidence: drawn as a cluster, two episodes
    (one solved under every annotation, one under none) leave every rate from 0 to 1 possible;
    drawn one by one, six evaluations would rule 0 out."""
    evaluations = [replace(_episode(i, i == 0), repeat_idx=k) for i in range(2) for k in range(3)]
    rate = lambda items: sum(e.success for e in items) / len(items)  # noqa: E731
    clustered = hierarchical_bootstrap([evaluations], rate, resamples=1000, cluster=trajectory)
    one_by_one = hierarchical_bootstrap([evaluations], rate, resamples=1000)
    assert clustered == (0.5, 0.0, 1.0)
    assert one_by_one[0] == 0.5 and one_by_one[1] > 0.0 and one_by_one[2] < 1.0


def test_a_cluster_of_one_draws_as_the_item_itself():
    groups = [[_episode(i, i % 3 == 0) for i in range(9)], [_episode(i, i % 2 == 0) for i in range(7)]]
    rate = lambda items: sum(e.success for e in items) / len(items)  # noqa: E731
    assert hierarchical_bootstrap(groups, rate, 500, seed=3, cluster=trajectory) == hierarchical_bootstrap(
        groups, rate, 500, seed=3
    )


def test_annotations_count_as_evaluations_of_the_listed_episodes(tmp_path):
    results = [
        JobResult(replace(_episode(i, success), repeat_idx=k), [])
        for i, outcomes in enumerate([(True, True, False), (False, False, False)])
        for k, success in enumerate(outcomes)
    ]
    write_results(tmp_path / "moca-s1" / "valid_seen", {"agent": "moca", "split": "valid_seen"}, results)
    seen = summarise(tmp_path, resamples=200)["moca"]["valid_seen"]
    assert seen["episodes"] == 2 and seen["evaluations"] == 6 and seen["sr"][0] == pytest.approx(2 / 6)
    assert "| MOCA | 1 | 2 (6 evaluations), 0 | 33.3 [" in results_markdown(summarise(tmp_path, resamples=200))


def test_paired_rows_get_a_difference_table_that_renders_again(runs, tmp_path):
    summary = summarise(runs, resamples=200, paired="moca")
    assert "paired" not in summary["moca"]["valid_seen"] and "paired" not in summary["vsgm"].get("valid_unseen", {})
    assert summary["vsgm"]["valid_seen"]["paired"]["against"] == "moca"
    assert summary["vsgm"]["valid_seen"]["paired"]["sr"][0] == pytest.approx(5 / 8 - 1 / 8)
    text = results_markdown(summary)
    assert "Task success minus MOCA's, paired" in text and "| VSGM (all SGs + map) | +50.0 [" in text
    assert results_markdown(json.loads(json.dumps(summary))) == text, "a results.json renders the same table"
    assert "paired" not in results_markdown(summarise(runs, resamples=200))
    result = CliRunner().invoke(app, ["results", str(runs), "--out", str(tmp_path / "out"), "--paired", "seq2seq"])
    assert result.exit_code == 2 and "--paired 'seq2seq' is not a row of these runs (moca, vsgm)" in result.output


def test_markdown_has_the_paper_columns_and_numbers(runs):
    text = results_markdown(summarise(runs, resamples=200))
    assert "| MOCA | 2 | 4, 4 | 12.5 [" in text
    assert "| 5 (5) | 0 (0) |" in text, "MOCA's Table 2 numbers"
    assert "| VSGM (all SGs + map) |" in text and "| 54 / 60 / 16 |" in text


def test_an_sgg_row_follows_its_oracle_namesake_names_its_track_and_gets_the_papers_numbers(runs):
    """The paper measured VSGM with its SGG ("VSGM •*"): ``vsgm_sgg`` in the rgbd track is set beside
    the same Table 2 numbers, right after the oracle ``vsgm`` row."""
    _write(runs, "vsgm_sgg", 1, "valid_seen", [True, False, False, False], [False, False], track="rgbd")
    summary = summarise(runs, resamples=200)
    assert list(summary) == ["moca", "vsgm", "vsgm_sgg"]
    lines = results_markdown(summary).splitlines()
    sgg = [line for line in lines if line.startswith("| VSGM + SGG (rgbd track) | 1 | 4, 0 | 25.0 [")]
    assert len(sgg) == 1 and "| 15 (15) | 1 (1) |" in sgg[0]


def test_several_task_types_get_a_per_type_table_and_no_paper_columns(tmp_path):
    tasks = ["pick_and_place_simple", "pick_heat_then_place_in_recep"] * 2
    _write(tmp_path, "moca", 1, "valid_seen", [True, False, False, True], [True, False], tasks, "HeatObject")
    _write(tmp_path, "moca", 1, "tests_seen", [False, True], tasks=tasks[:2])
    summary = summarise(tmp_path, resamples=200)
    seen = summary["moca"]["valid_seen"]
    assert seen["task_types"] == ["pick_and_place_simple", "pick_heat_then_place_in_recep"]
    assert (
        seen["per_task"]["pick_and_place_simple"][0] == 0.5
        and seen["per_task"]["pick_heat_then_place_in_recep"][0] == 0.5
    )
    text = results_markdown(summary)
    assert "| 5 (5) |" not in text and "| MOCA | 1 | 4, 0 | 50.0 [" in text, "the paper's numbers are pick & place only"
    assert (
        "Heat seen" in text and "Goto seen" not in text and "unseen |" not in text.split("Heat seen")[1].split("\n")[0]
    ), "subgoal columns follow what was evaluated"
    assert "50.0 [0.0, 100.0] (2)" in text, "each subgoal cell counts its evaluations"
    assert "Task SR per task type, valid_seen:" in text
    assert "Test splits (final models):" in text and "| MOCA | 1 | 2, 0 | 50.0 [" in text


def test_cli_writes_tables_and_plot_and_rejects_empty_folders(runs, tmp_path):
    runner = CliRunner()
    out = tmp_path / "report"
    result = runner.invoke(app, ["results", str(runs), "--out", str(out), "--resamples", "200"])
    assert result.exit_code == 0, result.output
    assert (out / "results.png").stat().st_size > 10_000
    assert json.loads((out / "results.json").read_text())["vsgm"]["valid_seen"]["seeds"] == [1, 2]
    empty = tmp_path / "empty"
    empty.mkdir()
    result = runner.invoke(app, ["results", str(empty)])
    assert result.exit_code != 0 and "holds no" in result.output and "Traceback" not in result.output


def test_alfred_accounting_is_stated_and_never_pooled_with_the_benchmarks(tmp_path):
    stopped = EpisodeResult("valid_seen/e/9", "pick_and_place_simple", False, 0, 1, 10, 0, Accounting.ALFRED)
    kept = [replace(_episode(i, s), accounting=Accounting.ALFRED) for i, s in enumerate([True, False])]
    results = [JobResult(e, []) for e in [*kept, stopped]]
    write_results(tmp_path / "moca-s1" / "valid_seen", {"agent": "moca", "split": "valid_seen"}, results)
    summary = summarise(tmp_path, resamples=200)
    seen = summary["moca"]["valid_seen"]
    assert seen["accounting"] == "alfred" and seen["dropped"] == 1 and seen["sr"][0] == 0.5, "1 of the 2 kept"
    assert "t counted as ALFRED's eval_task.py: 1 (seed, episode) evaluations dropped" in results_markdown(summary)
    _write(tmp_path, "moca", 2, "valid_seen", [True])
    result = CliRunner().invoke(app, ["results", str(tmp_path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and "different accountings (alfred, benchmark)" in result.output
    assert "Traceback" not in result.output


@pytest.mark.parametrize("folder", sorted(p.name for p in DOCS.glob("results*/")))
def test_the_committed_tables_render_again_from_their_summaries(folder):
    """docs/results*/results.json (written by ``vsgm-bench results`` with results.md) gives the same
    tables: summaries written before accountings existed carry none, and are the benchmark's."""
    summary = json.loads((DOCS / folder / "results.json").read_text())
    assert results_markdown(summary) == (DOCS / folder / "results.md").read_text()
