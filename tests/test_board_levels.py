"""The board's skill- and text-level rows (PLW in ALFRED's terms: ``results.alfred_view``) and its cost
columns (training frames and hours from history.json, evaluation minutes from results.json's
``timing``), worked by hand."""

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from vsgm_bench.cli import app
from vsgm_bench.evaluation.metrics import EpisodeResult
from vsgm_bench.evaluation.runner import JobResult, Manifest, RunSpec, RunTiming, write_results
from vsgm_bench.evaluation.skill import SkillEpisodeResult
from vsgm_bench.leaderboard import NOT_RECORDED, NOT_TRAINED, load_board
from vsgm_bench.results import alfred_view

TASK = "pick_and_place_simple"


def _skill_row(name: str, success: bool, met: int, total: int, expert: int | None, executed: int) -> JobResult:
    episode = SkillEpisodeResult(
        f"valid_seen/{name}", TASK, success, met, total, 4, 0, executed, False, expert_length=expert
    )
    return JobResult(episode, [])


def _skill_results(out: Path, rows: list[JobResult], timing: RunTiming | None = None) -> None:
    spec = RunSpec(agent="skill-expert", split="valid_seen", tasks=(TASK,), level="skill")
    manifest = Manifest(spec=spec, checkpoint_sha256=None, list_sha256="f" * 64, subset_sha256=None, version="9.9")
    config = {"agent": "skill-expert", "split": "valid_seen", "level": "skill", "track": "oracle"}
    write_results(out, config, rows, manifest, timing=timing)


def test_a_skill_row_in_alfreds_terms_is_path_weighted_by_the_low_level_expert_length():
    row = _skill_row("e0", True, 1, 1, 20, 40).episode
    assert alfred_view(row) == EpisodeResult("valid_seen/e0", TASK, True, 1, 1, 20, 40)
    assert alfred_view(row).path_weight == 0.5  # min(1, L* / t) = 20 / 40


def test_skill_level_rows_are_scored_and_labelled_by_their_level(tmp_path):
    runs = tmp_path / "levels" / "runs"
    rows = [
        _skill_row("e0", True, 1, 1, 20, 40),
        _skill_row("e1", True, 2, 2, 10, 5),
        _skill_row("e2", False, 0, 2, 30, 30),
    ]
    _skill_results(runs / "skill-expert-s0" / "valid_seen", rows, RunTiming(90.0, 1, 3))
    (row,) = load_board([runs], resamples=100)
    stats = row.splits["valid_seen"]
    assert (row.track, row.level, row.title) == ("skill", "skill", "skill-expert (skill track)")
    assert stats["sr"][0] == pytest.approx(2 / 3) and stats["gc"][0] == pytest.approx(
        3 / 5
    )  # (1 + 2 + 0) / (1 + 2 + 2)
    assert stats["plw_sr"][0] == pytest.approx((0.5 * 20 + 1 * 10 + 0 * 30) / (20 + 10 + 30))
    assert row.costs == [NOT_TRAINED, NOT_TRAINED, "1.5"]  # no checkpoint, no history; 90 s


def test_a_skill_row_without_its_expert_length_is_a_one_line_error(tmp_path):
    runs = tmp_path / "old" / "runs"
    _skill_results(runs / "skill-expert-s0" / "valid_seen", [_skill_row("e0", True, 1, 1, None, 9)])
    result = CliRunner().invoke(app, ["leaderboard", str(runs), "--out", str(tmp_path / "LB.md")])
    assert result.exit_code == 2 and "has no expert_length" in result.output and "results.json" in result.output


def _low_results(out: Path, timing: RunTiming | None, checkpoint: str | None) -> None:
    spec = RunSpec(agent="vsgm", split="valid_seen", tasks=(TASK,))
    manifest = Manifest(spec=spec, checkpoint_sha256=checkpoint, list_sha256="f" * 64, subset_sha256=None, version="9")
    rows = [JobResult(EpisodeResult(f"valid_seen/e{k}", TASK, k == 0, int(k == 0), 1, 10, 12), []) for k in range(2)]
    write_results(out, {"agent": "vsgm", "split": "valid_seen", "track": "oracle"}, rows, manifest, timing=timing)


def test_training_and_evaluation_costs_come_from_histories_timings_and_board_notes(tmp_path):
    runs = tmp_path / "costs" / "runs"
    for seed, seconds in ((1, (1800.0, 1800.0)), (2, (3600.0, 3600.0))):
        history = [
            {"epoch": 1, "seconds": seconds[0], "frames": 1000},
            {"epoch": 2, "seconds": seconds[1], "seconds_per_1k_frames": 1000 * seconds[1] / 3000},  # 3,000 frames
        ]
        (runs / f"vsgm-s{seed}").mkdir(parents=True)
        (runs / f"vsgm-s{seed}" / "history.json").write_text(json.dumps(history))
        _low_results(runs / f"vsgm-s{seed}" / "valid_seen", RunTiming(60.0 * seed, 1, 2), "c" * 64)
    _low_results(runs / "moca-s1" / "valid_seen", RunTiming(30.0, 2, 1), "d" * 64)  # resumed: 1 of its 2 rows timed
    _low_results(runs / "seq2seq-s1" / "valid_seen", None, "e" * 64)
    notes = {"moca": {"frames": 500, "hours": 0.25}, "seq2seq": {"note": "a note"}, "vsgm_sgg": {"note": "why"}}
    (runs / "board.json").write_text(json.dumps(notes))
    rows = {row.key: row for row in load_board([runs], resamples=100)}
    # per seed: 1,000 + 3,000 frames; hours (1 + 2) / 2 = 1.5 per seed; evaluation 1 + 2 minutes
    assert rows["costs/vsgm"].costs == ["4,000", "1.50", "3.0"]
    assert rows["costs/moca"].costs == ["500", "0.25", "at least 0.5 (2 workers)"]
    assert rows["costs/seq2seq"].costs == [NOT_RECORDED, NOT_RECORDED, NOT_RECORDED]
    assert list(rows)[-1] == "costs/vsgm_sgg" and rows["costs/vsgm_sgg"].splits == {}  # named, not run
    out = tmp_path / "LB.md"
    result = CliRunner().invoke(app, ["leaderboard", str(runs), "--out", str(out), "--resamples", "100"])
    assert result.exit_code == 0, result.output
    text = out.read_text()
    assert "| training frames per seed | training hours per seed | evaluation minutes |" in text
    assert "- **Seq2Seq+PM** (costs/seq2seq): a note" in text
    unrun = next(line for line in text.splitlines() if line.startswith("| VSGM + SGG |"))
    assert unrun.count("not run") == 12 and "| oracle | low | - | 0 | - |" in unrun


def test_a_row_is_trained_unless_every_run_says_it_evaluated_no_checkpoint(tmp_path):
    runs = tmp_path / "old" / "runs"
    rows = [JobResult(EpisodeResult("valid_seen/e0", TASK, True, 1, 1, 10, 12), [])]
    config = {"split": "valid_seen", "track": "oracle"}  # files written before manifests
    write_results(runs / "expert-s0" / "valid_seen", config | {"agent": "expert", "checkpoint_sha256": None}, rows)
    write_results(runs / "moca-s1" / "valid_seen", config | {"agent": "moca", "checkpoint_sha256": "a" * 64}, rows)
    write_results(runs / "seq2seq-s1" / "valid_seen", config | {"agent": "seq2seq"}, rows)  # says nothing
    board = {row.key: row for row in load_board([runs], resamples=100)}
    assert board["old/expert"].costs[:2] == [NOT_TRAINED, NOT_TRAINED] and board["old/expert"].checkpoints == ()
    assert board["old/moca"].costs[:2] == [NOT_RECORDED, NOT_RECORDED] and board["old/moca"].checkpoints == ("a" * 64,)
    assert board["old/seq2seq"].costs[:2] == [NOT_RECORDED, NOT_RECORDED]


def test_an_errored_skill_job_keeps_its_episodes_expert_length():
    from vsgm_bench.evaluation.runner import error_result
    from vsgm_bench.tasks.episodes import load_episodes

    spec = RunSpec(agent="skill-random", split="valid_seen", tasks=(TASK,), episodes_per_type=1, level="skill")
    job = spec.jobs()[0]
    row = error_result(job, "timed out").episode
    expected = load_episodes("valid_seen")[job.episode_index].expert_length
    assert row.expert_length == expected > 0 and alfred_view(row).steps == 0 and row.error == "timed out"


def test_a_skill_run_records_its_timing_and_each_rows_expert_length(tmp_path):
    from vsgm_bench.evaluation.runner import RESULTS_NAME, TIMING_KEY
    from vsgm_bench.tasks.episodes import load_episodes

    out = tmp_path / "run"
    command = ["run", "--level", "skill", "--agent", "skill-expert", "--tasks", TASK, "--episodes", "1"]
    command += ["--annotations", "1", "--resolution", "128", "--out", str(out)]
    result = CliRunner().invoke(app, command)
    assert result.exit_code == 0, result.output
    report = json.loads((out / RESULTS_NAME).read_text())
    (row,) = report["episodes"]
    timing = RunTiming.from_dict(report[TIMING_KEY])
    assert (timing.workers, timing.evaluations) == (1, 1) and timing.seconds > 0
    listed = {episode.id: episode for episode in load_episodes("valid_seen")}
    assert row["expert_length"] == listed[row["episode_name"]].expert_length
    again = CliRunner().invoke(app, command)  # every job done: a resumed run that evaluates nothing
    assert again.exit_code == 0, again.output
    kept = RunTiming.from_dict(json.loads((out / RESULTS_NAME).read_text())[TIMING_KEY])
    assert kept.evaluations == 1 and kept.seconds >= timing.seconds, "the rerun keeps what the run cost"


def test_merged_shards_add_their_timings(tmp_path):
    from dataclasses import replace

    from vsgm_bench.evaluation.runner import RESULTS_NAME, TIMING_KEY, RunSettings, Shard, error_result
    from vsgm_bench.evaluation.shards import merge_shards

    spec = RunSpec(agent="expert", split="valid_seen", tasks=(TASK,), episodes_per_type=2, annotations=1)
    shards = []
    for index, (seconds, workers) in enumerate(((30.0, 2), (45.0, 2))):
        settings = RunSettings.create(replace(spec, shard=Shard(index, 2)))
        jobs = settings.spec.jobs()
        rows = [error_result(job, "not measured") for job in jobs]
        out = tmp_path / f"shard{index}"
        timing = RunTiming(seconds, workers, 1)
        write_results(out, settings.config(workers, None), rows, settings.manifest(), timing=timing)
        shards.append(out)
    merged = merge_shards(shards, tmp_path / "merged")
    assert RunTiming.from_dict(merged[TIMING_KEY]) == RunTiming(75.0, 2, 2)
    report = json.loads((shards[1] / RESULTS_NAME).read_text())
    report[TIMING_KEY]["workers"] = 1
    (shards[1] / RESULTS_NAME).write_text(json.dumps(report))
    assert TIMING_KEY not in merge_shards(shards, tmp_path / "other")  # one total would misstate the workers


def test_a_history_without_frames_gives_hours_only(tmp_path):
    runs = tmp_path / "bc" / "runs"
    (runs / "skill-bc-s0").mkdir(parents=True)
    history = [{"epoch": 1, "train_loss": 2.0, "seconds": 1800.0}, {"epoch": 2, "train_loss": 1.0, "seconds": 1800.0}]
    (runs / "skill-bc-s0" / "history.json").write_text(json.dumps(history))  # skill-bc trains on skill steps
    _skill_results(runs / "skill-bc-s0" / "valid_seen", [_skill_row("e0", True, 1, 1, 20, 40)])
    (row,) = load_board([runs], resamples=100)
    assert row.costs == [NOT_RECORDED, "1.00", NOT_RECORDED]
