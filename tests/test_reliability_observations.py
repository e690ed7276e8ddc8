"""What an episode shows does not depend on what ran before, and the rgbd / rgb tracks carry only
what docs/WORLD.md lists (issue 31, items 4 and 5)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import vsgm_bench  # noqa: F401  (registers the envs)
from vsgm_bench.agents.base import AgentRequirements
from vsgm_bench.envs.actions import Action
from vsgm_bench.envs.household import FULL_OBS_MODE
from vsgm_bench.evaluation.low import evaluate_subgoal
from vsgm_bench.tasks.episodes import MIXED_ENV_ID, load_episodes
from vsgm_bench.tasks.expert import expert_mask

SPLIT = "valid_seen"
HEAT_EPISODE = "valid_seen/pick_heat_then_place_in_recep-Tomato-None-Fridge-30/1"
"""A heat episode with the Microwave in view from its start: before the fix, each run of it moved
the Microwave's root by a float32 step, and every second run's frames differed at the door's edge."""
RGBD_CHANNELS = {"rgb", "depth", "camera_intrinsics", "camera_pose", "agent_pose", "held", "goal", "instructions"}
"""docs/WORLD.md's rgbd observation (and the task env's language)."""

EPISODES = load_episodes(SPLIT)


def _index(predicate) -> int:
    return next(i for i, episode in enumerate(EPISODES) if predicate(episode))


@pytest.fixture(scope="module")
def env():
    environment = gym.make(MIXED_ENV_ID, split=SPLIT).unwrapped
    yield environment
    environment.close()


def expert_frames(env, index: int) -> list[np.ndarray]:
    """Every RGB frame of the listed expert's run of episode ``index``, from the reset on."""
    obs, _ = env.reset(seed=0, options={"episode": index})
    frames = [obs["rgb"]]
    for action, target, _ in EPISODES[index].expert_actions:
        mask = None if target is None else expert_mask(env.sim, target)
        obs, *_ = env.step({"action": action, "mask": mask})
        frames.append(obs["rgb"])
    return frames


def test_an_episode_s_frames_do_not_depend_on_the_episodes_before(env):
    heat = _index(lambda e: e.id == HEAT_EPISODE)
    first = expert_frames(env, heat)
    kinds = ("pick_cool_then_place_in_recep", "pick_clean_then_place_in_recep", "look_at_obj_in_light")
    others = [_index(lambda e, k=k: e.params.task_type == k) for k in kinds]
    for before in ([], others):  # right after itself, then after episodes of other types
        for other in before:
            expert_frames(env, other)
        again = expert_frames(env, heat)
        for step, (a, b) in enumerate(zip(first, again, strict=True)):
            assert np.array_equal(a, b), f"step {step}: {int((a != b).any(-1).sum())} pixels differ after {before}"


class _Follower:
    """Stops at once; keeps what teacher forcing handed it."""

    requirements = AgentRequirements(frozenset({"rgb"}))

    def __init__(self):
        self.followed: list[tuple[Any, dict]] = []

    def reset(self, task):
        self.followed.clear()

    def follow(self, obs, action):
        self.followed.append((obs["held"], action))

    def act(self, obs):
        return {"action": int(Action.Stop), "mask": None}


def _after_a_pickup() -> tuple[int, int]:
    """An episode and a subgoal whose expert prefix picks something up and then walks."""
    for i, episode in enumerate(EPISODES):
        picks = [h for a, _, h in episode.expert_actions if a == Action.PickupObject]
        walks_after = picks and any(h == picks[0] + 1 for _, _, h in episode.expert_actions)
        if walks_after and picks[0] + 2 < len(episode.subgoals):
            return i, picks[0] + 2
    raise AssertionError("no listed episode picks something up before its last subgoal")


@pytest.mark.parametrize("obs_mode", ["rgbd", FULL_OBS_MODE])
def test_follow_gets_the_expert_s_masks_and_instance_ids_only_in_the_oracle_track(obs_mode):
    env = gym.make(MIXED_ENV_ID, split=SPLIT, obs_mode=obs_mode).unwrapped
    try:
        episode, index = _after_a_pickup()
        agent = _Follower()
        evaluate_subgoal(env, agent, episode, index)
        obs, _ = env.reset(seed=0, options={"episode": episode})
    finally:
        env.close()
    held = [h for h, _ in agent.followed]
    masks = [action["mask"] for _, action in agent.followed]
    assert agent.followed and held[0] == 0 and held[-1] != 0
    if obs_mode == FULL_OBS_MODE:
        assert any(mask is not None for mask in masks) and max(held) > 1, "the oracle track keeps masks and ids"
    else:
        assert all(mask is None for mask in masks), "rgbd: the expert's actions alone, as ALFRED's"
        assert set(held) == {0, 1}, "rgbd: held is a flag, not the instance id"
        assert set(obs) == RGBD_CHANNELS == set(env.observation_space.spaces)
        assert env.observation_space["held"].n == 2


def test_the_rgb_track_gives_rgb_and_language_only():
    env = gym.make(MIXED_ENV_ID, split=SPLIT, obs_mode="rgb").unwrapped
    try:
        obs, _ = env.reset(seed=0, options={"episode": 0})
    finally:
        env.close()
    assert set(obs) == {"rgb", "goal", "instructions"}
