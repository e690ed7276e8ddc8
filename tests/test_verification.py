"""``vsgm-bench episodes verify`` (``tasks.verification``): the frameless replay ends in the world a
framed one ends in, an episode the expert's actions do not solve fails, and a split's record resumes
(after a torn line too), verifying again only the entries the list changed."""

from __future__ import annotations

import json
from dataclasses import replace

import gymnasium as gym
import pytest
import torch
from typer.testing import CliRunner

from vsgm_bench.cli import app
from vsgm_bench.core.files import json_lines
from vsgm_bench.tasks.episodes import _ListFile, load_episodes, replay
from vsgm_bench.tasks.verification import (
    VerificationRecordError,
    entry_digest,
    record_path,
    solved_by_replay,
    verify_split,
)

SPLIT = "valid_seen"
runner = CliRunner()


@pytest.fixture(scope="module")
def env():
    env = gym.make("VSGM-Household-v0").unwrapped
    yield env
    env.close()


def _one_per_type(count: int) -> list:
    """The first listed episode of ``count`` task types."""
    chosen: dict[str, object] = {}
    for episode in load_episodes(SPLIT):
        chosen.setdefault(episode.params.task_type, episode)
    return list(chosen.values())[:count]


def _write_list(path, episodes) -> None:
    listed = _ListFile(path, episodes)
    listed.write({"split": SPLIT, "seed": 0, "per_type": {}})


def _world(env) -> dict:
    state = env.sim.get_state_dict()
    return {"nav": state["nav"], **state["world"], **state["actors"], **state["articulations"]}


def test_the_frameless_replay_ends_in_the_world_of_the_framed_one(env):
    episode = next(e for e in load_episodes(SPLIT) if e.params.task_type == "pick_heat_then_place_in_recep")
    replay(env, episode)
    framed = _world(env)
    assert solved_by_replay(env, episode)
    frameless = _world(env)
    assert framed.keys() == frameless.keys()
    for key, value in framed.items():
        assert torch.equal(frameless[key], value), key


def test_an_episode_its_expert_actions_do_not_solve_fails(env):
    episode = _one_per_type(1)[0]
    assert solved_by_replay(env, episode)
    assert not solved_by_replay(env, replace(episode, expert_actions=episode.expert_actions[:-3]))


def test_a_record_resumes_and_verifies_again_only_what_the_list_changed(tmp_path):
    episodes = _one_per_type(3)
    listed, folder = tmp_path / "list.json", tmp_path / "verify"
    _write_list(listed, episodes)
    seen = []
    first = verify_split(SPLIT, folder, progress=lambda done, total: seen.append((done, total)), path=listed)
    assert (first.listed, first.solved, first.failed, first.resumed) == (3, 3, (), 0)
    assert seen == [(0, 3), (1, 3), (2, 3), (3, 3)]
    lines, _ = json_lines(record_path(folder, SPLIT))
    assert lines == [{"id": e.id, "entry": entry_digest(e), "solved": True} for e in episodes]
    summary = json.loads((folder / f"{SPLIT}.json").read_text())
    assert summary["solved"] == summary["listed"] == 3 and summary["failed"] == []
    assert summary["per_type"] == {e.params.task_type: [1, 1] for e in episodes}

    broken = replace(episodes[1], expert_actions=episodes[1].expert_actions[:-3])
    _write_list(listed, [episodes[0], broken, episodes[2]])
    with open(record_path(folder, SPLIT), "ab") as record:
        record.write(b'{"id":"torn')  # a run killed while appending
    seen.clear()
    again = verify_split(SPLIT, folder, progress=lambda done, total: seen.append((done, total)), path=listed)
    assert (again.solved, again.failed, again.resumed, seen) == (2, (broken.id,), 2, [(2, 3), (3, 3)])
    lines, length = json_lines(record_path(folder, SPLIT))
    assert length == record_path(folder, SPLIT).stat().st_size  # the torn line is gone
    assert [(line["id"], line["solved"]) for line in lines] == [
        (episodes[0].id, True),
        (episodes[2].id, True),
        (broken.id, False),
    ]


def test_bad_lists_and_a_damaged_record_are_refused(tmp_path):
    folder = tmp_path / "verify"
    with pytest.raises(ValueError, match="lists no episodes"):
        verify_split(SPLIT, folder, path=tmp_path / "none.json")
    listed = tmp_path / "list.json"
    _write_list(listed, _one_per_type(1))
    with pytest.raises(ValueError, match=f"lists {SPLIT} episodes, not train's"):
        verify_split("train", folder, path=listed)
    folder.mkdir()
    record_path(folder, SPLIT).write_text('{"id":"a","entry":"b","solved":true}\n{oops\n{"id":"c"}\n')
    with pytest.raises(VerificationRecordError, match=r"line 2 is not valid JSON.*delete it"):
        verify_split(SPLIT, folder, path=listed)
    record_path(folder, SPLIT).write_text('{"id":"a"}\n')
    with pytest.raises(VerificationRecordError, match=r"line 1 is not an outcome"):
        verify_split(SPLIT, folder, path=listed)
    with pytest.raises(ValueError, match="workers must be at least 1"):
        verify_split(SPLIT, folder, workers=0, path=listed)


def test_the_cli_reports_each_split_and_fails_on_an_unsolved_episode(tmp_path):
    episode = _one_per_type(1)[0]
    listed, folder = tmp_path / "list.json", tmp_path / "verify"
    _write_list(listed, [episode])
    args = ["episodes", "verify", "--split", SPLIT, "--list", str(listed), "--record", str(folder)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert f"{SPLIT}: 1/1 solved by the expert replay (0 from the record in {folder})" in result.output
    _write_list(listed, [replace(episode, expert_actions=episode.expert_actions[:-3])])
    result = runner.invoke(app, args)
    assert result.exit_code == 2 and f"error: episodes not solved: 1 {SPLIT} ({episode.id})" in result.output
    two = runner.invoke(app, ["episodes", "verify", "--split", SPLIT, "--split", "train", "--list", str(listed)])
    assert two.exit_code == 2 and "--list verifies one split's list; got 2 --split" in two.output
    missing = runner.invoke(app, ["episodes", "verify", "--list", str(tmp_path / "nope.json")])
    assert missing.exit_code == 2 and "no list file at" in missing.output


@pytest.mark.slow
def test_two_workers_give_the_outcomes_of_one(tmp_path):
    episodes = _one_per_type(4)
    listed = tmp_path / "list.json"
    _write_list(listed, [*episodes[:3], replace(episodes[3], expert_actions=episodes[3].expert_actions[:-3])])
    serial = verify_split(SPLIT, tmp_path / "one", path=listed)
    parallel = verify_split(SPLIT, tmp_path / "two", workers=2, path=listed)
    assert serial.failed == parallel.failed == (episodes[3].id,)
    assert serial.per_type == parallel.per_type
    one, _ = json_lines(record_path(tmp_path / "one", SPLIT))
    two, _ = json_lines(record_path(tmp_path / "two", SPLIT))
    assert sorted(one, key=lambda line: line["id"]) == sorted(two, key=lambda line: line["id"])
