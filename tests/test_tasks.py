"""ALFRED's task suite: env ids, goal conditions, sampler constraints, expert, language, replays."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import load_env_creator
from gymnasium.utils.env_checker import check_env

import vsgm_bench  # noqa: F401
from vsgm_bench.agents import make_agent
from vsgm_bench.agents.base import AgentDebug, AgentRequirements
from vsgm_bench.envs.actions import Action
from vsgm_bench.envs.floor_plans import SPLITS, room_type_of, split_floor_plans
from vsgm_bench.evaluation.low import evaluate_episode, evaluate_subgoal
from vsgm_bench.tasks import definitions
from vsgm_bench.tasks.definitions import TASK_TYPES, TaskParams, goal_conditions_met
from vsgm_bench.tasks.env import TaskStepInfo
from vsgm_bench.tasks.episodes import load_episodes, replay
from vsgm_bench.tasks.expert import merge_gotos, to_subgoals
from vsgm_bench.tasks.language import HELD_OUT, Describer
from vsgm_bench.tasks.planner import HighLevelAction, build_problem
from vsgm_bench.tasks.sampler import TaskSampler

ENV_IDS = [t.env_id for t in TASK_TYPES.values()] + ["VSGM-Mixed-v0"]


@pytest.fixture(scope="module")
def world_env():
    env = gym.make("VSGM-Household-v0").unwrapped
    yield env
    env.close()


@pytest.fixture(scope="module")
def kitchen(world_env):
    world_env.reset(seed=0, options={"floor_plan": 1, "required_objects": {"Apple": 2, "Knife": 1, "Bowl": 1}})
    return world_env.world


def by(world, cls):
    return world.by_class(cls)


# ---------------------------------------------------------------------------------------------- goal conditions


def test_simple_and_sliced_conditions(kitchen):
    apple, fridge = by(kitchen, "Apple")[0], by(kitchen, "Fridge")[0]
    saved = apple.parent
    params = TaskParams("pick_and_place_simple", "Apple", "Fridge")
    apple.parent = None
    assert goal_conditions_met(kitchen, params) == (0, 1)
    apple.parent = fridge.object_id
    assert goal_conditions_met(kitchen, params) == (1, 1)
    sliced = TaskParams("pick_and_place_simple", "Apple", "Fridge", object_sliced=True)
    assert goal_conditions_met(kitchen, sliced) == (0, 2), "an unsliced apple does not count as AppleSliced"
    apple.parent = saved


def test_two_object_condition_counts_the_best_receptacle(kitchen):
    apples = by(kitchen, "Apple")[:2]
    counters = by(kitchen, "CounterTop")
    saved = [a.parent for a in apples]
    params = TaskParams("pick_two_obj_and_place", "Apple", "CounterTop")
    apples[0].parent, apples[1].parent = counters[0].object_id, counters[1].object_id
    assert goal_conditions_met(kitchen, params) == (1, 2), "two apples on two different counters count once"
    apples[1].parent = counters[0].object_id
    assert goal_conditions_met(kitchen, params) == (2, 2)
    for apple, parent in zip(apples, saved):
        apple.parent = parent


def test_heat_conditions_need_the_same_object_heated_and_placed(kitchen):
    a, b = by(kitchen, "Apple")[:2]
    table = by(kitchen, "DiningTable")[0] if by(kitchen, "DiningTable") else by(kitchen, "CounterTop")[0]
    saved = (a.parent, b.parent)
    params = TaskParams("pick_heat_then_place_in_recep", "Apple", table.cls.name)
    a.parent, b.parent = table.object_id, None
    kitchen.heated.add(b.object_id)
    assert goal_conditions_met(kitchen, params) == (2, 3), "placed and heated, but not the same apple"
    kitchen.heated.add(a.object_id)
    assert goal_conditions_met(kitchen, params) == (3, 3)
    kitchen.heated.clear()
    a.parent, b.parent = saved


def test_movable_receptacle_conditions(kitchen):
    apple, bowl, counter = by(kitchen, "Apple")[0], by(kitchen, "Bowl")[0], by(kitchen, "CounterTop")[0]
    saved = (apple.parent, bowl.parent)
    params = TaskParams("pick_and_place_with_movable_recep", "Apple", "CounterTop", mrecep_target="Bowl")
    apple.parent, bowl.parent = bowl.object_id, None
    assert goal_conditions_met(kitchen, params) == (1, 3)
    bowl.parent = counter.object_id
    assert goal_conditions_met(kitchen, params) == (3, 3)
    apple.parent, bowl.parent = saved


def test_knife_matches_butter_knife_as_in_alfred(kitchen):
    """ALFRED matches object ids by substring: a ButterKnife counts for "Knife"."""
    params = TaskParams("pick_and_place_simple", "Knife", "Fridge")
    fridge = by(kitchen, "Fridge")[0]
    butter = next((o for o in kitchen.objects.values() if o.cls.name == "ButterKnife"), None)
    saved = (butter.active, butter.parent)
    butter.active, butter.parent = True, fridge.object_id
    assert goal_conditions_met(kitchen, params)[0] == 1
    butter.active, butter.parent = saved


# ---------------------------------------------------------------------------------------------- sampler


@pytest.mark.parametrize("task_type", list(TASK_TYPES))
def test_sampler_respects_alfred_constraints(task_type):
    sampler = TaskSampler("train")
    rng = np.random.default_rng(1)
    seen_objects = set()
    for _ in range(25):
        task = sampler.sample(task_type, rng)
        if task is None:
            continue
        sampler.record(task)
        p = task.params
        rules = TASK_TYPES[task_type].sampling
        assert room_type_of(task.floor_plan) in TASK_TYPES[task_type].rooms
        assert task.floor_plan in split_floor_plans("train")
        assert p.parent_target not in rules.invalid_parents
        role = rules.role
        if role:
            assert role in sampler.catalog[p.object_class].alfred
        if task_type == "look_at_obj_in_light":
            assert p.toggle_target in ("DeskLamp", "FloorLamp") and p.parent_target is None
        if task_type == "pick_and_place_with_movable_recep":
            assert sampler.catalog[p.mrecep_target].can_hold(p.object_class)
            assert sampler.catalog[p.parent_target].can_hold(p.mrecep_target)
        elif p.parent_target:
            assert sampler.catalog[p.parent_target].can_hold(p.object_class)
        seen_objects.add(p.object_class)
    assert len(seen_objects) >= 3, "inverse-frequency weighting should spread the objects"


def test_unseen_splits_sample_only_unseen_rooms():
    sampler = TaskSampler("valid_unseen")
    rng = np.random.default_rng(0)
    for _ in range(10):
        task = sampler.sample("pick_and_place_simple", rng)
        assert task is None or task.floor_plan in (10, 219, 308, 424)


# ---------------------------------------------------------------------------------------------- expert & planner


def test_subgoals_merge_open_close_like_alfred():
    plan = [
        HighLevelAction("GotoLocation", ("start", "loc_CounterTop_1")),
        HighLevelAction("GotoLocation", ("loc_CounterTop_1", "loc_Fridge_1")),
        HighLevelAction("OpenObject", ("loc_Fridge_1", "F")),
        HighLevelAction("PickupObject", ("loc_Fridge_1", "A", "F")),
        HighLevelAction("CloseObject", ("loc_Fridge_1", "F")),
        HighLevelAction("GotoLocation", ("loc_Fridge_1", "loc_Microwave_1")),
        HighLevelAction("HeatObject", ("loc_Microwave_1", "A", "M")),
    ]
    assert len(merge_gotos(plan)) == 6
    subgoals = to_subgoals(plan, faucets={})
    assert [s.kind for s in subgoals] == ["GotoLocation", "PickupObject", "GotoLocation", "HeatObject"]
    assert subgoals[0].target == "F", "the walk leads to what is opened next"
    assert [a for a, _ in subgoals[1].interactions] == [Action.OpenObject, Action.PickupObject, Action.CloseObject]
    assert [a for a, _ in subgoals[3].interactions][:4] == [
        Action.OpenObject,
        Action.PutObject,
        Action.CloseObject,
        Action.ToggleObjectOn,
    ]


@pytest.fixture(scope="module")
def task_envs():
    envs = {}
    yield envs
    for env in envs.values():
        env.close()


def task_env(task_envs, env_id):
    if env_id not in task_envs:
        task_envs[env_id] = gym.make(env_id, split="valid_seen").unwrapped
    return task_envs[env_id]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_each_env_id_makes_resets_steps_and_passes_the_checker(task_envs, env_id):
    env = task_env(task_envs, env_id)
    obs, info = env.reset(seed=0)
    assert isinstance(obs["goal"], str) and obs["goal"]
    assert len(obs["instructions"]) == len(env.episode.subgoals)
    assert info["goal_conditions"][0] < info["goal_conditions"][1] and not info["success"]
    obs, reward, terminated, truncated, info = env.step({"action": int(Action.RotateLeft), "mask": None})
    assert {"goal_conditions", "success", "subgoal_index", "last_action_success", "error"} <= set(info)
    assert set(TaskStepInfo.__dataclass_fields__) <= set(info)
    assert (
        env.__doc__ == load_env_creator(gym.spec(env_id).entry_point).__doc__
        and "**Success Conditions:**" in env.__doc__
    )
    check_env(env, skip_render_check=True)


@pytest.mark.parametrize("task_type", list(TASK_TYPES))
def test_expert_solves_a_listed_episode_and_replays_exactly(world_env, task_type):
    episode = next(e for e in load_episodes("valid_seen") if e.params.task_type == task_type)
    info = replay(world_env, episode)
    assert info["last_action_success"]
    assert (
        goal_conditions_met(world_env.world, episode.params)[0]
        == goal_conditions_met(world_env.world, episode.params)[1]
    )
    first = {o.object_id: (o.parent, o.pose().p.copy()) for o in world_env.world.active()}
    replay(world_env, episode)
    second = {o.object_id: (o.parent, o.pose().p.copy()) for o in world_env.world.active()}
    assert first.keys() == second.keys()
    for key, (parent, position) in first.items():
        # same containment; objects physics really moved agree to its float noise (< 1e-5 m)
        assert second[key][0] == parent and np.allclose(second[key][1], position, atol=1e-5), key


def test_episode_limits_end_the_episode(task_envs):
    env = task_env(task_envs, "VSGM-PickPlace-v0")
    env.reset(seed=0)
    terminated = False
    for k in range(10):
        _, _, terminated, _, info = env.step({"action": int(Action.PickupObject), "mask": np.zeros((300, 300), bool)})
        assert not info["last_action_success"] and info["fails"] == k + 1
    assert terminated, "10 failed actions end the episode"


def test_expert_agent_scores_full_marks_and_random_does_not(task_envs):
    env = task_env(task_envs, "VSGM-CoolPlace-v0")
    expert = evaluate_episode(env, make_agent("expert"), episode=0)
    assert expert.success and expert.steps == expert.expert_length and expert.path_weight == 1.0
    random = evaluate_episode(env, make_agent("random", seed=0, stop_probability=0.05), episode=0)
    assert not random.success


def test_subgoal_evaluation_with_the_expert(task_envs):
    env = task_env(task_envs, "VSGM-HeatPlace-v0")
    env.reset(seed=0, options={"episode": 0})
    kinds = [s.kind for s in env.episode.subgoals]
    index = kinds.index("HeatObject")
    result = evaluate_subgoal(env, make_agent("expert"), episode=0, index=index)
    # ALFRED counts HeatObject done once the object is heated: before the expert takes it out again
    assert result.success and result.kind == "HeatObject" and 0 < result.steps < result.expert_length
    goto = evaluate_subgoal(env, make_agent("expert"), episode=0, index=0)
    assert goto.success and goto.kind == "GotoLocation" and goto.steps <= goto.expert_length


class _Follower:
    """Records what the subgoal evaluation shows it, then stops."""

    requirements = AgentRequirements(frozenset({"rgb"}))

    def reset(self, task):
        self.followed = []

    def follow(self, obs, action):
        self.followed.append((obs["rgb"].copy(), action["action"]))

    def act(self, obs):
        self.last = obs["rgb"]
        return {"action": 0, "mask": None}

    def debug_state(self):
        return AgentDebug()


def test_subgoal_evaluation_teacher_forces_the_expert_prefix(task_envs):
    env = task_env(task_envs, "VSGM-PickPlace-v0")
    env.reset(seed=0, options={"episode": 0})
    prefix = [a for a, _, high_idx in env.episode.expert_actions if high_idx < 2]
    agent = _Follower()
    evaluate_subgoal(env, agent, episode=0, index=2)
    assert [a for _, a in agent.followed] == prefix, "every prefix action, in order, with its observation"
    assert not (agent.followed[-1][0] == agent.last).all(), "the agent acts on the frame after the prefix"


# ---------------------------------------------------------------------------------------------- language


def test_language_is_deterministic_and_holds_phrasings_out(kitchen):
    params = TaskParams("pick_and_place_simple", "Apple", "Fridge")
    a = Describer(kitchen, 7, "train").goal(params)
    assert a == Describer(kitchen, 7, "train").goal(params)
    held_out = TASK_TYPES["pick_and_place_simple"].goal_templates[-HELD_OUT:]
    stem = [t.split("{")[0] for t in held_out]
    seen = {Describer(kitchen, s, "train").goal(params) for s in range(40)}
    unseen = {Describer(kitchen, s, "valid_unseen").goal(params) for s in range(40)}
    assert not any(g.startswith(st) for g in seen for st in stem if st)
    assert any(g.startswith(st) for g in unseen for st in stem if st)


def test_success_conditions_text_counts_the_goal_conditions(kitchen):
    for name, kind in TASK_TYPES.items():
        params = TaskParams(name, "Apple", "CounterTop", "DeskLamp", "Bowl")
        assert goal_conditions_met(kitchen, params)[1] == len(kind.success_conditions), name
        sliced = replace(params, object_sliced=True)
        assert goal_conditions_met(kitchen, sliced)[1] == len(kind.success_conditions) + kind.object_count, name


def test_the_table_drives_goal_conditions_planner_and_language(monkeypatch, world_env):
    name = "pick_and_place_simple"
    kind = TASK_TYPES[name]
    params = TaskParams(name, "Apple", "Fridge")
    world = world_env.world
    asked = []

    def goal(d, goal_params, classes):
        asked.append(goal_params)
        return kind.planner_goal(d, goal_params, classes)

    monkeypatch.setitem(
        definitions.TASK_TYPES,
        name,
        replace(kind, conditions=lambda world, p: (0, 5), planner_goal=goal, goal_templates=("Fetch {a} {obj}.",)),
    )
    assert goal_conditions_met(world, params) == (0, 5)
    build_problem(world, world_env.sim.layout, params, (world_env.sim.nav.i, world_env.sim.nav.j))
    assert asked == [params], "the planner asks the type for its goal"
    assert Describer(world, 0, "train").goal(params) == "Fetch an apple."


def test_listed_instructions_align_with_subgoals():
    for episode in load_episodes("valid_seen"):
        assert len(episode.instructions) == len(episode.subgoals) > 0
        assert episode.expert_actions and max(h for _, _, h in episode.expert_actions) == len(episode.subgoals) - 1


@pytest.mark.slow
@pytest.mark.parametrize("split", ["train", "valid_seen", "valid_unseen", "tests_seen", "tests_unseen"])
def test_expert_solves_every_listed_episode(split, tmp_path):
    from vsgm_bench.tasks.verification import verify_split

    assert verify_split(split, tmp_path).failed == ()


def test_every_split_lists_every_task_type():
    for split in ("train", "valid_seen", "valid_unseen", "tests_seen", "tests_unseen"):
        episodes = load_episodes(split)
        assert {e.params.task_type for e in episodes} == set(TASK_TYPES), split
        plans = set(split_floor_plans(split))
        assert all(e.floor_plan in plans for e in episodes), split
    seen = {(e.floor_plan, e.seed, e.params) for e in load_episodes("valid_seen")}
    assert not seen & {(e.floor_plan, e.seed, e.params) for e in load_episodes("tests_seen")}


@pytest.mark.slow
def test_generation_is_deterministic_and_resumes_exactly(tmp_path):
    import json

    from vsgm_bench.tasks.episodes import generate_split, listed_per_type

    assert set(listed_per_type(tmp_path / "missing.json").values()) == {0}
    full = tmp_path / "full.json"
    generate_split("valid_unseen", per_type=1, seed=3, out=full)
    data = json.loads(full.read_text())
    partial = tmp_path / "partial.json"
    partial.write_text(json.dumps({**data, "episodes": data["episodes"][:3]}))
    first_types = [e["params"]["task_type"] for e in data["episodes"][:3]]
    assert listed_per_type(partial) == {name: first_types.count(name) for name in listed_per_type(full)}
    generate_split("valid_unseen", per_type=1, seed=3, out=partial)
    assert json.loads(partial.read_text())["episodes"] == data["episodes"]


def test_episodes_generate_cli_grows_a_list_and_counts_from_it(tmp_path):
    import json

    from typer.testing import CliRunner

    from vsgm_bench.cli import app

    path = tmp_path / "list.json"
    command = ["episodes", "generate", "--split", "valid_unseen", "--tasks", "look_at_obj_in_light", "--out", str(path)]
    first = CliRunner().invoke(app, [*command, "--per-type", "1"])
    assert first.exit_code == 0 and "1 episodes in" in first.output
    listed = json.loads(path.read_text())["episodes"]
    grown = CliRunner().invoke(app, [*command, "--per-type", "2"])
    assert grown.exit_code == 0 and "2 episodes in" in grown.output
    assert "0/2" not in grown.output and "2/2" in grown.output, "the bar starts at the episode already listed"
    assert json.loads(path.read_text())["episodes"][:1] == listed


def test_alfred_sizes_are_alfreds_counts_and_proportions():
    from vsgm_bench.tasks.episodes import alfred_sizes

    totals = {split: sum(alfred_sizes(split).values()) for split in SPLITS}
    assert totals == {"train": 6574, "valid_seen": 251, "valid_unseen": 255, "tests_seen": 483, "tests_unseen": 488}
    assert alfred_sizes("valid_seen")["pick_and_place_simple"] == 46
    assert alfred_sizes("valid_unseen")["look_at_obj_in_light"] == 54
    # tests_seen: 46 * 483 / 251 = 88.52 -> 89 (a large remainder); look at: 29 * 483 / 251 = 55.80 -> 56
    assert alfred_sizes("tests_seen")["pick_and_place_simple"] == 89
    assert alfred_sizes("tests_seen")["look_at_obj_in_light"] == 56
    # tests_unseen's look at: 54 * 488 / 255 = 103.34 -> 103 (its remainder is among the smallest)
    assert alfred_sizes("tests_unseen")["look_at_obj_in_light"] == 103
    with pytest.raises(ValueError, match="unknown split 'val'"):
        alfred_sizes("val")
