"""`vsgm-bench run --level skill`: skill agents on listed episodes through the runner (records,
resume, results with EB-ALFRED's aggregates and each episode's trace, Rerun replays with the skill
list, the chosen skills, their feedback and every low-level frame), and the CLI's one-line errors
for options of the wrong level."""

from __future__ import annotations

import json

import pytest
from rerun.chunk import RrdReader
from typer.testing import CliRunner

from vsgm_bench.agents.base import ActionLevel, agent_level
from vsgm_bench.cli import app
from vsgm_bench.evaluation.runner import (
    JOBS_DIR,
    RESULTS_NAME,
    RUN_NAME,
    JobResult,
    RunSettings,
    RunSpec,
    run_jobs,
)
from vsgm_bench.evaluation.skill import SkillEpisodeResult, SkillStep
from vsgm_bench.replay import recording_error, replay_file_name
from vsgm_bench.results import skill_success_interval, skill_table

cli = CliRunner()

RESOLUTION = 128
"""A small head camera (a skill needs its target in sight, at least 10 pixels of it, so not smaller)."""
COMMAND = [
    "run",
    "--level",
    "skill",
    "--agent",
    "skill-expert",
    "--tasks",
    "pick_and_place_simple",
    "--episodes",
    "1",
    "--annotations",
    "1",
    "--resolution",
    str(RESOLUTION),
]


@pytest.fixture(scope="module")
def skill_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("skill-run")
    result = cli.invoke(app, [*COMMAND, "--out", str(out / "run"), "--replay", str(out / "replays")])
    assert result.exit_code == 0, result.output
    return out, result.output


def test_agents_declare_their_level():
    assert agent_level("skill-expert") == ActionLevel.SKILL
    assert agent_level("skill-random") == ActionLevel.SKILL
    assert agent_level("llm") == ActionLevel.SKILL
    assert agent_level("expert") == ActionLevel.LOW
    assert agent_level("vsgm") == ActionLevel.LOW
    with pytest.raises(ValueError, match="unknown agent 'nobody'"):
        agent_level("nobody")


def test_skill_run_writes_eb_results_and_traces(skill_run):
    out, output = skill_run
    report = json.loads((out / "run" / RESULTS_NAME).read_text())
    assert report["config"]["level"] == "skill"
    assert report["config"]["resolution"] == RESOLUTION
    (row,) = report["episodes"]
    assert row["success"] is True and row["progress"] == 1.0
    assert row["instruction"] == "Place a tomato in the refrigerator."
    trace = [SkillStep.from_dict(step) for step in row["trace"]]
    assert len(trace) == row["steps"] and trace[-1].success
    assert trace[0].skill.startswith("find a ")
    assert sum(step.low_level_steps for step in trace) == row["low_level_steps"]
    assert report["aggregates"]["all"]["success"] == 1.0
    assert "| pick_and_place_simple | 1 | 100.0 [100.0, 100.0] | 1.000 |" in output
    csv_header = (out / "run" / "episodes.csv").read_text().splitlines()[0]
    assert "trace" not in csv_header and "instruction" in csv_header


def test_skill_record_reads_back_and_the_run_resumes(skill_run):
    out, output = skill_run
    (record,) = sorted((out / "run" / JOBS_DIR).glob("*.json"))
    result = JobResult.from_dict(json.loads(record.read_text()), ActionLevel.SKILL)
    assert isinstance(result.episode, SkillEpisodeResult)
    assert result.episode.trace and result.episode.trace[0].feedback == "Last action executed successfully."
    rerun = cli.invoke(app, [*COMMAND, "--out", str(out / "run"), "--replay", str(out / "replays")])
    assert rerun.exit_code == 0, rerun.output
    assert "1 of 1 episodes already done" in rerun.output
    changed = cli.invoke(app, [*COMMAND[:-1], "96", "--out", str(out / "run"), "--replay", str(out / "replays")])
    assert changed.exit_code == 2 and "resolution 128 (this command: 96)" in changed.output


def _rows(path, entity: str, column: str) -> list:
    rows = []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path != entity:
            continue
        batch = chunk.to_record_batch()
        if column in batch.schema.names:
            rows.extend(
                value[0] if isinstance(value, list) and len(value) == 1 else value
                for value in batch.column(column).to_pylist()
            )
    return rows


def test_skill_replay_shows_skills_feedback_and_every_frame(skill_run):
    out, _ = skill_run
    row = json.loads((out / "run" / RESULTS_NAME).read_text())["episodes"][0]
    path = out / "replays" / replay_file_name(row["episode_name"])
    assert recording_error(path) is None
    frames = _rows(path, "/camera/rgb", "Image:buffer") or _rows(path, "/camera/rgb", "EncodedImage:blob")
    assert len(frames) == row["low_level_steps"] + 1
    logged = _rows(path, "/log/skills", "TextLog:text")
    chosen = [step["skill"] for step in row["trace"]]
    assert logged[0::2] == [f"skill {k + 1}: {skill}" for k, skill in enumerate(chosen)]
    assert logged[1::2] == [step["feedback"] for step in row["trace"]]
    listings = _rows(path, "/skills", "TextDocument:text")
    assert len(listings) == len(chosen) + 1  # the reset's, then one per choice
    assert all(listing.startswith("0. find a Cart\n1. find a Potato\n") for listing in listings)
    assert sorted(listing.count("**→") for listing in listings) == [0] + [1] * len(chosen)
    assert all(any(f"**→ {skill}**" in listing for listing in listings) for skill in chosen)


def test_skill_table_gives_success_with_an_interval():
    rows = [
        {"episode_name": f"valid_seen/e/{k}", "task_type": "look_at_obj_in_light", "success": k < 3} for k in range(4)
    ]
    report = {
        "config": {"split": "valid_seen", "subset": "base"},
        "aggregates": {
            "all": {"episodes": 4, "progress": 0.8, "invalid_actions": 1.5, "steps": 6.0},
            "look_at_obj_in_light": {"episodes": 4, "progress": 0.8, "invalid_actions": 1.5, "steps": 6.0},
        },
        "episodes": rows,
    }
    text = skill_table(report)
    assert "| task type (valid_seen, base) |" in text
    line = next(line for line in text.splitlines() if line.startswith("| all |"))
    point, interval = line.split("|")[3].strip().split(" ", 1)
    low, high = (float(v) for v in interval.strip("[]").split(","))
    assert float(point) == 75.0 and low < 75.0 < high <= 100.0


def test_settings_of_a_skill_run_round_trip():
    settings = RunSettings.create(
        RunSpec(
            agent="skill-random", split="valid_seen", tasks=("pick_and_place_simple",), episodes_per_type=2,
            level=ActionLevel.SKILL, resolution=96, agent_options={"seed": 3}, annotations=1,
        )
    )  # fmt: skip
    assert RunSettings.from_dict(json.loads(json.dumps(settings.to_dict()))) == settings
    jobs = settings.spec.jobs()
    assert [job.spec.level for job in jobs] == [ActionLevel.SKILL] * 2
    assert jobs[0].spec.agent_options == {"seed": 3} and jobs[0].spec.resolution == 96
    old = settings.to_dict()
    for key in ("level", "subset", "resolution", "agent_options", "annotations"):
        del old[key]
    assert RunSettings.from_dict(old).spec.level == ActionLevel.LOW


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--agent", "skill-expert"], "agent skill-expert acts through the skill level; run it with --level skill"),
        (["--agent", "expert", "--level", "skill"], "agent expert acts through the low level; run it with --level low"),
        (["--agent", "expert", "--level", "middle"], "unknown level 'middle'; choose from low, skill, text"),
        (["--agent", "skill-random", "--level", "skill", "--subgoals"], "--subgoals is ALFRED's subgoal evaluation"),
        (["--agent", "skill-random", "--level", "skill", "--accounting", "alfred"], "--accounting counts low-level"),
        (["--agent", "expert", "--resolution", "64"], "--resolution is an option of the skill and text levels"),
        (["--agent", "expert", "--llm-model", "m"], "--llm-model: options of the llm agent, not of expert"),
    ],
)
def test_options_of_the_wrong_level_are_one_line_errors(tmp_path, arguments, message):
    result = cli.invoke(app, ["run", *arguments, "--out", str(tmp_path / "run")])
    assert result.exit_code == 2
    assert message in result.output
    assert "Traceback" not in result.output


@pytest.mark.slow
def test_skill_jobs_in_two_workers_equal_the_serial_run():
    jobs = RunSpec(
        agent="skill-random", split="valid_unseen", tasks=("look_at_obj_in_light", "pick_clean_then_place_in_recep"),
        episodes_per_type=1, level=ActionLevel.SKILL, resolution=RESOLUTION, agent_options={"seed": 5},
    ).jobs()  # fmt: skip
    serial = run_jobs(jobs)
    parallel = run_jobs(jobs, workers=2)
    assert [r.to_dict() for r in serial] == [r.to_dict() for r in parallel]


def test_subset_jobs_carry_the_subset_instructions():
    from vsgm_bench.tasks.episodes import load_episodes
    from vsgm_bench.tasks.skills.subsets import load_subset

    types = ["pick_two_obj_and_place", "pick_and_place_simple"]
    jobs = RunSpec(
        agent="skill-random",
        split="valid_unseen",
        tasks=types,
        episodes_per_type=2,
        level=ActionLevel.SKILL,
        subset="spatial",
    ).jobs()
    entries = load_subset("valid_unseen", "spatial")
    listed = load_episodes("valid_unseen")
    for task_type, pair in ((types[0], jobs[:2]), (types[1], jobs[2:])):
        expected = [e for e in entries if listed[e.index].params.task_type == task_type][:2]
        chosen = [(j.episode_index, j.instruction, j.repeat_idx) for j in pair]
        assert chosen == [(e.index, e.instruction, 0) for e in expected]


def test_a_subset_run_gives_the_agent_the_subset_instruction(tmp_path):
    from vsgm_bench.tasks.skills.subsets import SUBSET_LIST_VERSION, load_subset

    command = ["run", "--level", "skill", "--agent", "skill-random", "--subset", "common_sense", "--episodes", "1"]
    command += ["--tasks", "look_at_obj_in_light", "--resolution", str(RESOLUTION), "--out", str(tmp_path / "run")]
    result = cli.invoke(app, command)
    assert result.exit_code == 0, result.output
    (row,) = json.loads((tmp_path / "run" / RESULTS_NAME).read_text())["episodes"]
    entry = next(e for e in load_subset("valid_seen", "common_sense") if e.name == row["episode_name"])
    assert row["instruction"] == entry.instruction
    recorded = f"common_sense@{SUBSET_LIST_VERSION}"  # the version a bare name read, so a later one cannot resume it
    assert json.loads((tmp_path / "run" / RUN_NAME).read_text())["subset"] == recorded
    assert f"(valid_seen, {recorded})" in result.output
    unknown = cli.invoke(app, [*command[:6], "muddled", "--out", str(tmp_path / "other")])
    assert unknown.exit_code == 2 and "subset" in unknown.output and "Traceback" not in unknown.output


def test_a_text_level_run_and_its_replay(tmp_path):
    command = ["run", "--level", "text", "--agent", "text-expert", "--tasks", "pick_and_place_simple"]
    command += [
        "--episodes",
        "1",
        "--annotations",
        "1",
        "--out",
        str(tmp_path / "run"),
        "--replay",
        str(tmp_path / "r"),
    ]
    result = cli.invoke(app, command)
    assert result.exit_code == 0, result.output
    (row,) = json.loads((tmp_path / "run" / RESULTS_NAME).read_text())["episodes"]
    assert row["success"] and row["trace"][0]["skill"].startswith("go to ")
    path = tmp_path / "r" / replay_file_name(row["episode_name"])
    listings = _rows(path, "/skills", "TextDocument:text")
    assert any(f"**→ {row['trace'][0]['skill']}**" in listing for listing in listings)
    assert any("-= Welcome to TextWorld, ALFRED! =-" in text for text in _rows(path, "/language", "TextDocument:text"))


def test_a_bad_skill_bc_checkpoint_is_a_one_line_error(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    command = ["run", "--level", "skill", "--agent", "skill-bc", "--checkpoint", str(bad), "--out", str(tmp_path / "r")]
    result = cli.invoke(app, command)
    assert result.exit_code == 2 and str(bad) in result.output and "Traceback" not in result.output
    assert not (tmp_path / "r").exists(), "nothing starts before the checkpoint is checked"


def test_run_json_keeps_the_shipped_skill_bc_checkpoint_digest():
    from vsgm_bench.agents.learned import shipped_checkpoint_path
    from vsgm_bench.evaluation.runner import checkpoint_sha256

    digest = checkpoint_sha256("skill-bc", None)
    assert digest is not None and digest == checkpoint_sha256("x", str(shipped_checkpoint_path("skill-bc")))
    assert checkpoint_sha256("skill-random", None) is None


def test_report_merges_skill_runs_and_refuses_mixed_levels(skill_run, tmp_path):
    out, _ = skill_run
    result = cli.invoke(app, ["report", str(out / "run"), str(out / "run"), "--out", str(tmp_path / "report")])
    assert result.exit_code == 0, result.output
    table = (tmp_path / "report" / "report.md").read_text()
    assert table.count("| skill-expert (valid_seen, skill, listed) | 1 | 100.0 [100.0, 100.0] | 1.000 |") == 2
    assert (tmp_path / "report" / "report.png").stat().st_size > 0
    low = json.loads((out / "run" / RESULTS_NAME).read_text())
    low["config"]["level"] = "low"
    (tmp_path / "low.json").write_text(json.dumps(low))
    mixed = cli.invoke(app, ["report", str(out / "run"), str(tmp_path / "low.json"), "--out", str(tmp_path / "m")])
    assert mixed.exit_code == 2 and "mix the low level" in mixed.output


def test_a_skill_runs_interval_draws_each_episode_with_all_its_rows():
    """Two episodes, each evaluated under three annotations, one solved under every one: the
    interval spans 0-100% (two draws), not the narrower one of six independent rows."""
    rows = [
        {"episode_name": f"valid_seen/e/{i}", "success": i == 0, "repeat_idx": k} for i in range(2) for k in range(3)
    ]
    assert skill_success_interval(rows, resamples=1000) == (0.5, 0.0, 1.0)
