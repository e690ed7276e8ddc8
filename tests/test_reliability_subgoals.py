"""The empty GotoLocation (issue 31, item 8): a GotoLocation the expert reached without an action of
its own is passed free in a full episode, but ALFRED's subgoal evaluation of it credits the agent
only as ALFRED's ``GotoLocationAction`` does, after a move; the subgoal after it is unaffected."""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import pytest

import vsgm_bench  # noqa: F401  (registers the envs)
from vsgm_bench.agents.base import AgentDebug, AgentRequirements
from vsgm_bench.envs.actions import Action
from vsgm_bench.evaluation.low import evaluate_subgoal
from vsgm_bench.tasks.env import subgoal_targets
from vsgm_bench.tasks.episodes import MIXED_ENV_ID

SPLIT = "valid_seen"
EMPTY_GOTO = 11
"""valid_seen/pick_and_place_with_movable_recep-Lettuce-Pan-Fridge-6/1: its first subgoal, a
GotoLocation, has no expert action (the robot starts in reach of the lettuce)."""
SIZE = 96


class _Scripted:
    """Acts ``script(env, k)`` at its k-th step, then Stop."""

    requirements = AgentRequirements(frozenset())

    def __init__(self, env, script: list[Callable[[], dict]]):
        self.env, self.script = env, script

    def reset(self, task):
        self.k = 0

    def act(self, obs):
        self.k += 1
        return self.script[self.k - 1]() if self.k <= len(self.script) else {"action": int(Action.Stop), "mask": None}

    def debug_state(self):
        return AgentDebug()


@pytest.fixture(scope="module")
def env():
    environment = gym.make(MIXED_ENV_ID, split=SPLIT, width=SIZE, height=SIZE).unwrapped
    yield environment
    environment.close()


def _expert_steps(env, index: int) -> list[int]:
    return [k for k, (_, _, high_idx) in enumerate(env.episode.expert_actions) if high_idx == index]


def test_the_episode_has_an_empty_goto_that_a_full_episode_passes_free(env):
    _, info = env.reset(seed=0, options={"episode": EMPTY_GOTO})
    targets = subgoal_targets(env.episode)
    assert targets[0].kind == "GotoLocation" and targets[0].empty
    assert info["subgoal_index"] == 1, "a full episode's tracker moves past it at reset"


def test_an_empty_goto_is_not_credited_for_an_interaction(env):
    env.reset(seed=0, options={"episode": EMPTY_GOTO})
    pickup = _expert_steps(env, 1)[0]
    agent = _Scripted(env, [lambda: env.expert_action(pickup)])
    result = evaluate_subgoal(env, agent, EMPTY_GOTO, 0)
    assert not result.success, "a first action that is no move does not pass a GotoLocation"


@pytest.mark.parametrize("move", [Action.RotateLeft, Action.LookDown])
def test_an_empty_goto_is_credited_for_a_move(env, move):
    agent = _Scripted(env, [lambda: {"action": int(move), "mask": None}])
    result = evaluate_subgoal(env, agent, EMPTY_GOTO, 0)
    assert result.success and result.steps == 1


def test_the_subgoal_after_an_empty_goto_is_evaluated_as_before(env):
    env.reset(seed=0, options={"episode": EMPTY_GOTO})
    steps = _expert_steps(env, 1)
    agent = _Scripted(env, [lambda k=k: env.expert_action(k) for k in steps])
    result = evaluate_subgoal(env, agent, EMPTY_GOTO, 1)
    assert result.success and result.steps == len(steps)
