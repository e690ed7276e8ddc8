"""Listed episodes follow today's sampling rules, and ``episodes.repair`` brings a list up to a
changed rule one slot at a time, every other episode byte-identical."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from vsgm_bench.envs.actions import Action
from vsgm_bench.envs.floor_plans import SPLITS
from vsgm_bench.tasks.definitions import TaskParams
from vsgm_bench.tasks.episodes import episodes_path, load_episodes, repair
from vsgm_bench.tasks.sampler import rule_violations

HEAT = "pick_heat_then_place_in_recep"


@pytest.mark.parametrize(
    ("params", "broken"),
    [
        (TaskParams(HEAT, "Bread", "Toaster", object_sliced=True), "Toaster is never the parent"),
        (TaskParams("pick_and_place_simple", "Apple", "Toaster"), "Toaster is never the parent"),
        (TaskParams(HEAT, "Egg", "CounterTop", object_sliced=True), "Egg is never sliced"),
        (TaskParams(HEAT, "Microwave", "Microwave"), "Microwave is never the parent"),
    ],
)
def test_a_rule_breaking_episode_is_named(params, broken):
    assert any(broken in reason for reason in rule_violations(params))


def test_allowed_parameters_break_no_rule():
    assert rule_violations(TaskParams(HEAT, "Bread", "CounterTop", object_sliced=True)) == []
    assert rule_violations(TaskParams(HEAT, "Egg", "CounterTop")) == [], "an egg may be heated whole"


@pytest.mark.parametrize("split", SPLITS)
def test_every_listed_episode_follows_the_sampling_rules(split):
    broken = {e.id: rule_violations(e.params) for e in load_episodes(split)}
    assert not {k: v for k, v in broken.items() if v}


def _write_list(path, episodes, meta):
    path.write_text(json.dumps({**meta, "episodes": [e.to_dict() for e in episodes]}, separators=(",", ":")))


def test_repair_plans_a_stale_replay_again_and_leaves_the_rest_byte_identical(tmp_path):
    listed = load_episodes("valid_seen")
    meta = {k: v for k, v in json.loads(episodes_path("valid_seen").read_text()).items() if k != "episodes"}
    clean, stale = listed[0], listed[1]
    last_put = max(k for k, (action, _, _) in enumerate(stale.expert_actions) if action == Action.PutObject)
    stale_actions = stale.expert_actions[:last_put]  # the object is never put: the replay ends unsolved
    path = tmp_path / "valid_seen.json"
    _write_list(path, [clean, replace(stale, expert_actions=stale_actions)], meta)
    before = [e.to_dict() for e in (clean,)]
    done = repair("valid_seen", out=path)
    assert done.replanned == (stale.id,) and not done.redrawn and not done.unsolved
    after = json.loads(path.read_text())["episodes"]
    assert after[:1] == before, "the clean episode stays byte-identical"
    assert after[1]["id"] == stale.id and after[1]["expert_actions"] == [list(a) for a in stale.expert_actions]
    assert repair("valid_seen", out=path) == type(done)((), (), ()), "a repaired list needs nothing more"


@pytest.mark.slow
def test_repair_draws_a_rule_breaking_slot_again(tmp_path):
    listed = load_episodes("valid_seen")
    meta = {k: v for k, v in json.loads(episodes_path("valid_seen").read_text()).items() if k != "episodes"}
    heat = next(e for e in listed if e.params.task_type == HEAT)
    broken = replace(heat, params=replace(heat.params, parent_target="Toaster"))
    path = tmp_path / "valid_seen.json"
    _write_list(path, [listed[0], broken], meta)
    done = repair("valid_seen", out=path)
    assert done.redrawn == (broken.id,)
    fresh = json.loads(path.read_text())["episodes"][1]
    assert fresh["id"].endswith("/" + broken.id.rsplit("/", 1)[1]), "the same slot"
    assert fresh["params"]["parent_target"] != "Toaster"
