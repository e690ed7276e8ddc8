"""The task env's input contract at its edges (issue 31, item 7): limits that allow no episode,
reset options that are not a dict or that a task env does not take, steps before the first reset
and after the episode's end (gymnasium's ResetNeeded, wrapped or not), and ManiSkill's
``CPUGymWrapper``'s form of a navigation action without a mask."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from mani_skill.utils.wrappers.gymnasium import CPUGymWrapper

import vsgm_bench  # noqa: F401  (registers the envs)
from vsgm_bench.envs.actions import Action
from vsgm_bench.tasks.env import MAX_FAILS, PickPlaceEnv
from vsgm_bench.tasks.skills.env import SkillEnv
from vsgm_bench.tasks.skills.text import TextEnv

ENV_ID = "VSGM-PickPlace-v0"
SIZE = 64
"""Head-camera side: small, these tests read no pixels."""


@pytest.fixture(scope="module")
def env():
    environment = gym.make(ENV_ID, split="valid_seen", width=SIZE, height=SIZE).unwrapped
    yield environment
    environment.close()


def _failing_action() -> dict:
    """A Pickup whose mask covers nothing: ALFRED's "Bad interact mask", a failed action that moves nothing."""
    return {"action": int(Action.PickupObject), "mask": np.zeros((SIZE, SIZE), dtype=bool)}


@pytest.mark.parametrize("limit", ["max_steps", "max_fails"])
@pytest.mark.parametrize("value", [0, -1, 2.5])
def test_a_limit_that_allows_no_episode_is_refused(limit, value):
    with pytest.raises(ValueError, match=limit):
        PickPlaceEnv(split="valid_seen", **{limit: value})


@pytest.mark.parametrize("options", ["notadict", [("episode", 0)], {0: 1}])
def test_reset_options_that_are_no_dict_of_names_are_refused(env, options):
    with pytest.raises(ValueError, match="options must be a dict"):
        env.reset(seed=0, options=options)


def test_a_floor_plan_option_is_refused_not_ignored(env):
    with pytest.raises(ValueError, match="floor_plan is not a reset option of a task env"):
        env.reset(seed=0, options={"floor_plan": 201})
    with pytest.raises(ValueError, match=r"unknown reset options \['reconfigure'\]"):
        env.reset(seed=0, options={"reconfigure": True})


def test_a_step_before_reset_needs_a_reset_wrapped_or_not(env):
    move = {"action": int(Action.MoveAhead), "mask": None}
    fresh = gym.make(ENV_ID, split="valid_seen", width=SIZE, height=SIZE)
    try:
        with pytest.raises(ResetNeeded):
            fresh.step(move)
        with pytest.raises(ResetNeeded, match="before reset"):
            fresh.unwrapped.step(move)
    finally:
        fresh.close()


def test_nothing_executes_after_the_last_failure(env):
    env.reset(seed=0, options={"episode": 0})
    for k in range(MAX_FAILS):
        _, _, terminated, truncated, info = env.step(_failing_action())
        assert not info["last_action_success"]
        assert terminated == (k == MAX_FAILS - 1) and not truncated
    nav = env.sim.nav
    with pytest.raises(ResetNeeded, match=f"{MAX_FAILS} failed actions"):
        env.step({"action": int(Action.MoveAhead), "mask": None})
    assert (env.steps, env.sim.nav) == (MAX_FAILS, nav)
    env.reset(seed=0, options={"episode": 0})
    assert env.step({"action": int(Action.RotateLeft), "mask": None})[-1]["last_action_success"]


def test_the_step_limit_truncates_and_leaves_the_prefix_replay_possible(env, monkeypatch):
    monkeypatch.setattr(env, "max_steps", 2)
    env.reset(seed=0, options={"episode": 0})
    rotate = {"action": int(Action.RotateLeft), "mask": None}
    assert env.step(rotate)[3] is False
    assert env.step(rotate)[3] is True
    assert env.step(rotate)[-1]["steps"] == 3, "subgoal evaluation's expert prefix may be longer"
    env.restart_limits()
    assert env.step(rotate)[3] is False


def test_the_skill_level_lifts_the_low_level_limits_and_needs_a_reset_too(env, monkeypatch):
    for limit in ("max_steps", "max_fails"):
        monkeypatch.setattr(env, limit, getattr(env, limit))  # the drivers lift them: put them back after
    for driver in (SkillEnv(env), TextEnv(env)):
        with pytest.raises(ResetNeeded, match="before reset"):
            driver.step(0)
        with pytest.raises(ValueError, match="options must be a dict"):
            driver.reset(seed=0, options="notadict")
    assert (env.max_steps, env.max_fails) == (None, None)
    env.reset(seed=0, options={"episode": 0})
    for _ in range(MAX_FAILS + 1):
        assert not env.step(_failing_action())[2]


def test_maniskills_cpu_gym_wrapper_takes_a_move_without_mask():
    sim = CPUGymWrapper(gym.make("VSGM-HouseholdSim-v0", width=SIZE, height=SIZE))
    try:
        sim.reset(seed=0)
        sim.step({"action": int(Action.RotateLeft), "mask": None})
        assert sim.unwrapped.last_result.success
    finally:
        sim.close()
