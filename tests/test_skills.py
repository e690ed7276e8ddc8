"""The skill level (tasks/skills): EB-ALFRED's skill list, each skill's effect and feedback, the env's
limits and checker, and the skill-level agents."""

from __future__ import annotations

import pytest
from gymnasium.utils.env_checker import check_env

from vsgm_bench.agents.base import AgentTask, make_agent
from vsgm_bench.agents.skills.scripted import SkillExpertAgent
from vsgm_bench.evaluation.low import evaluate_episode
from vsgm_bench.evaluation.skill import (
    SkillEpisodeResult,
    aggregate_skill_results,
    evaluate_skill_agent,
    evaluate_skill_episode,
    skill_agent_task,
)
from vsgm_bench.tasks.definitions import goal_conditions_met
from vsgm_bench.tasks.episodes import load_episodes
from vsgm_bench.tasks.skills.env import SkillEnv, make_skill_env
from vsgm_bench.tasks.skills.names import EB_SKILLS

RESOLUTION = 300
"""The tests' head camera (the task envs' default; EB-ALFRED's 500 in the measurement)."""
SIMPLE = 0
"""valid_seen's pick_and_place_simple-Tomato-None-Fridge-13: a kitchen with two cabinets and two knives."""
MOVABLE = 10
"""valid_seen's pick_and_place_with_movable_recep-CD-Box-ArmChair-225: a room with a Box (not openable)."""
HEAT, CLEAN = 40, 60
"""valid_seen's first heat and first clean episodes."""

OK = "Last action executed successfully."
EMPTY_HAND = "Last action is invalid. Robot is not holding any object"


@pytest.fixture(scope="module")
def env():
    # a reset without an episode option (the checker's) gives SIMPLE: no floor plan rebuilt for it
    skill_env = make_skill_env(split="valid_seen", episode=SIMPLE, resolution=RESOLUTION)
    yield skill_env
    skill_env.close()


def run(env: SkillEnv, texts: list[str]) -> list[tuple[str, bool, dict]]:
    """Runs skills by their text; (feedback, terminated, info) of each."""
    out = []
    for text in texts:
        _, _, terminated, _, info = env.step([skill.text for skill in env.skills].index(text))
        out.append((info["feedback"], terminated, info))
    return out


def feedback(env: SkillEnv, texts: list[str]) -> list[str]:
    return [f for f, _, _ in run(env, texts)]


def test_skill_list_is_eb_alfreds_then_the_episodes_instances(env):
    obs, _ = env.reset(seed=0, options={"episode": SIMPLE})
    skills = obs["skills"]
    assert len(EB_SKILLS) == 162 and skills[:162] == tuple(s.text for s in EB_SKILLS)
    # the ids EB-ALFRED's few-shot examples use
    expected = {
        22: "find a Apple",
        34: "find a Knife",
        38: "find a Microwave",
        39: "find a CounterTop",
        48: "find a Cabinet",
        78: "find a Fridge",
        79: "find a Sink",
        107: "pick up the Apple",
        133: "put down the object in hand",
        134: "drop the object in hand",
        139: "open the Fridge",
        143: "open the Microwave",
        149: "turn on the Microwave",
        155: "turn on the Faucet",
        160: "slice the Apple",
    }
    assert {i: skills[i] for i in expected} == expected
    # EB's additions: numbered receptacles' finds (sorted), their open/close, then numbered pickupables' finds
    assert skills[162:166] == ("find a Cabinet_2", "find a CounterTop_2", "find a Plate_2", "find a Pot_2")
    assert skills[166:168] == ("open the Cabinet_2", "close the Cabinet_2")
    assert "find a Knife_2" in skills[168:] and "find a Toaster" in skills[168:]
    assert env.action_space.n == len(skills) and len(set(skills)) == len(skills)
    cabinets = [o.object_id for o in env.world.by_class("Cabinet")]
    names = env.executor.names.objects
    assert (names["Cabinet"], names["Cabinet_2"]) == tuple(cabinets)


def test_hand_skills_fail_with_empty_hands(env):
    obs, _ = env.reset(seed=0, options={"episode": SIMPLE})
    assert obs["feedback"] == ""
    assert feedback(env, ["put down the object in hand", "drop the object in hand"]) == [EMPTY_HAND, EMPTY_HAND]


def test_find_pick_up_open_put_down_close(env):
    env.reset(seed=0, options={"episode": SIMPLE})
    tomato = env.world.objects["Tomato|1"]
    steps = run(
        env,
        [
            "pick up the Tomato",
            "find a Laptop",
            "find a Tomato",
            "pick up the Tomato",
            "pick up the Apple",
            "find a Fridge",
            "put down the object in hand",
            "open the Fridge",
            "open the Fridge",
            "put down the object in hand",
            "close the Fridge",
            "close the Fridge",
        ],
    )
    assert [f for f, _, _ in steps] == [
        "Last action is invalid. Tomato is not visible because it is in CounterTop_2. "
        "Go there to pick the object instead.",
        "Last action is invalid. Cannot find Laptop. This object may not exist in this scene. "
        "Try to explore other instances instead.",
        OK,
        OK,
        "Last action is invalid. Robot is currently holding Tomato",
        OK,
        "Last action is invalid. Putting the object on Fridge failed. First check the receptacle is open or not. "
        "Also try other instances of the receptacle",
        OK,
        "Last action is invalid. Open action failed. The Fridge is already open",
        OK,
        OK,
        "Last action is invalid. Close action failed. The Fridge is already closed",
    ]
    fridge = env.world.by_class("Fridge")[0]
    assert tomato.parent == fridge.object_id and not fridge.flags["isOpen"]
    terminated = [t for _, t, _ in steps]
    assert terminated.index(True) == 9, "the put that meets the goal ends the episode"
    info = steps[-1][2]
    assert info["invalid_actions"] == 6 and info["skill_steps"] == 12 and info["progress"] == 1.0
    walked = [i["low_level_steps"] for _, _, i in steps[:3]]
    assert walked[:2] == [0, 0] and walked[2] > 1, "failed skills act not at all; the find walked"


def test_slice_toggle_drop_and_instances(env):
    env.reset(seed=0, options={"episode": SIMPLE})
    assert feedback(
        env,
        [
            "find a Apple",
            "slice the Apple",
            "turn on the Faucet",
            "find a Knife",
            "pick up the Knife",
            "find a Apple",
            "slice the Apple",
            "find a Faucet",
            "turn on the Faucet",
            "turn on the Faucet",
            "turn off the Faucet",
            "drop the object in hand",
            "find a Cabinet_2",
            "open the Cabinet_2",
            "open the Cabinet",
        ],
    ) == [
        OK,
        "Last action is invalid. Slice action failed",  # no knife in hand
        "Last action is invalid. Turn on action failed",  # the faucet is out of sight
        OK,
        OK,
        OK,
        OK,
        OK,
        OK,
        "Last action is invalid. Turn on action failed",  # already on
        OK,
        OK,
        OK,
        OK,
        "Last action is invalid. Open action failed.",  # the first cabinet is out of sight
    ]
    world = env.world
    assert world.objects["Apple|1"].flags["isSliced"] and world.held is None
    knife = world.objects["Knife|1"]
    assert knife.parent is not None, "dropped onto a receptacle in sight"
    first, second = world.by_class("Cabinet")
    assert second.flags["isOpen"] and not first.flags["isOpen"]


def test_open_a_non_openable_object(env):
    env.reset(seed=0, options={"episode": MOVABLE})
    assert feedback(env, ["find a Box", "open the Box"]) == [OK, "Last action is invalid. Open action failed."]


def test_invalid_action_and_step_limits(env):
    limited = SkillEnv(env.task_env, max_steps=3, max_invalid_actions=2)
    obs, _ = limited.reset(seed=0, options={"episode": SIMPLE})
    put = obs["skills"].index("put down the object in hand")
    assert not limited.step(put)[2]
    _, _, terminated, truncated, info = limited.step(put)
    assert terminated and not truncated and info["invalid_actions"] == 2
    limited.reset(seed=0, options={"episode": SIMPLE})
    find = obs["skills"].index("find a Tomato")
    results = [limited.step(find)[2:4] for _ in range(3)]
    assert results == [(False, False), (False, False), (False, True)]
    with pytest.raises(ValueError, match="skill id 9999 is out of range"):
        limited.step(9999)
    with pytest.raises(ValueError, match="a skill id is an integer"):
        limited.step("find a Tomato")


def test_skill_env_passes_the_checker(env):
    check_env(SkillEnv(env.task_env), skip_render_check=True)


def test_same_goal_conditions_at_low_and_skill_level(env):
    """One episode at both levels: the same goal conditions at the start, after every skill, and
    at the end (the expert's listed actions at the low level, the skill expert at the skill level)."""
    task_env = env.task_env
    episode = load_episodes("valid_seen")[HEAT]
    low = evaluate_episode(task_env, make_agent("expert"), episode=HEAT)
    obs, info = env.reset(seed=0, options={"episode": HEAT})
    assert info["goal_conditions"] == goal_conditions_met(env.world, episode.params)
    assert info["goal_conditions"][0] < info["goal_conditions"][1]
    agent = make_agent("skill-expert")
    agent.reset(skill_agent_task(env, agent, obs))
    while True:
        obs, _, terminated, truncated, info = env.step(agent.act(obs))
        assert info["goal_conditions"] == goal_conditions_met(env.world, episode.params)
        if terminated or truncated:
            break
    assert low.success and info["success"]
    assert (low.conditions_met, low.conditions_total) == info["goal_conditions"]


def test_skill_expert_solves_episodes_of_different_types(env):
    expert = make_agent("skill-expert")
    for episode in (SIMPLE, MOVABLE, CLEAN):
        result = evaluate_skill_episode(env, expert, episode)
        assert result.success and result.invalid_actions == 0 and not result.empty_plan, result


def test_skill_random_is_bounded_by_the_limits(env):
    result = evaluate_skill_episode(env, make_agent("skill-random", seed=0), SIMPLE)
    assert result.steps <= env.max_steps and result.invalid_actions <= env.max_invalid_actions
    assert not result.empty_plan
    table = aggregate_skill_results([result])
    assert table["all"]["episodes"] == 1 and table["all"]["steps"] == result.steps


def test_the_skill_expert_needs_the_skill_env(env):
    with pytest.raises(ValueError, match="privileged"):
        make_agent("skill-expert").reset(AgentTask(goal="", instructions=(), env=env.task_env))


@pytest.mark.slow
def test_skill_expert_solves_every_valid_seen_episode():
    results = evaluate_skill_agent("skill-expert", "valid_seen")
    assert len(results) == len(load_episodes("valid_seen"))
    assert [r.episode_name for r in results if not r.success] == []


SLICE_ELSEWHERE = "tests_unseen/pick_heat_then_place_in_recep-AppleSliced-None-SinkBasin-9/2"
"""An episode whose ``slice the Apple`` resolves to the nearest apple, out of sight, while the planned
one is in sight: the expert must give the role to the apple the executor slices."""
CHOSEN_SIBLING = (
    SLICE_ELSEWHERE,
    "tests_unseen/pick_cool_then_place_in_recep-AppleSliced-None-GarbageCan-29/3",
    "tests_unseen/pick_clean_then_place_in_recep-TomatoSliced-None-Microwave-9/6",
    "tests_unseen/pick_clean_then_place_in_recep-DishSponge-None-CounterTop-404/5",
)
"""Episodes where a type's skill would take another object than the planned one (a sibling slice
beside the cooled or cleaned one) or a put would hide the object from every pose, at EB's 500x500."""


def episode_number(split: str, name: str) -> int:
    return next(i for i, episode in enumerate(load_episodes(split)) if episode.id == name)


def _expert_run(name: str) -> tuple[SkillEpisodeResult, SkillExpertAgent]:
    """The skill expert on the listed episode ``name`` at ``RESOLUTION``, and the expert after it."""
    split = name.split("/")[0]
    skill_env = make_skill_env(split=split, resolution=RESOLUTION)
    expert = make_agent("skill-expert")
    try:
        return evaluate_skill_episode(skill_env, expert, episode_number(split, name)), expert
    finally:
        skill_env.close()


def test_skill_expert_gives_the_role_to_the_apple_the_executor_slices():
    result, expert = _expert_run(SLICE_ELSEWHERE)
    assert result.success and result.invalid_actions == 0, result
    assert expert.alias["Apple|1"] == "Apple|2"
    assert {expert.alias[f"Apple|1|AppleSliced_{k}"].split("|")[1] for k in range(1, 5)} == {"2"}


TWO_WHOLES = "valid_seen/pick_two_obj_and_place-PotatoSliced-None-Microwave-23/17"
"""A sliced pick two whose plan slices two potatoes: once one is cut, ``slice the Potato`` resolves to
a slice (EB's names), and the first slice put in the open microwave is the nearest potato of all."""


def test_skill_expert_cuts_one_whole_and_closes_over_the_first_slice():
    result, expert = _expert_run(TWO_WHOLES)
    assert result.success and result.invalid_actions == 0, result
    skills = [step.skill for step in result.trace]
    assert skills.count("slice the Potato") == 1, "the second whole is not sliced"
    # the episode ends at success, after the second put: the plan's own close never runs
    assert skills.count("open the Microwave") == 2 and skills.count("close the Microwave") == 1
    assert skills.index("close the Microwave") == len(skills) - 1 - skills[::-1].index("pick up the Potato") - 1
    assert {expert.alias["Potato|1|PotatoSliced_1"].split("|")[1]} == {"2"}, "a slice of the cut potato"


@pytest.mark.slow
def test_skill_expert_acts_on_the_planned_object_of_a_type():
    skill_env = make_skill_env(split="tests_unseen")  # EB-ALFRED's 500x500, the default
    for name in CHOSEN_SIBLING:
        result = evaluate_skill_episode(skill_env, make_agent("skill-expert"), episode_number("tests_unseen", name))
        assert result.success and result.invalid_actions == 0, result
    skill_env.close()
