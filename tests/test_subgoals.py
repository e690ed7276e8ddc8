"""ALFRED's subgoal success (``tasks.env.SubgoalTracker``) and subgoal evaluation's budget and prefix check.

Every case steps listed valid_seen episodes of one shared ``VSGM-Mixed-v0`` env: the expert's
actions bring the world to a subgoal, then the test acts as an agent that does almost right.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import vsgm_bench  # noqa: F401
from vsgm_bench.agents.base import AgentDebug, AgentRequirements
from vsgm_bench.envs.actions import HORIZON_STEP, Action, NavState
from vsgm_bench.envs.robot import HORIZON_LIMITS
from vsgm_bench.evaluation.low import evaluate_subgoal
from vsgm_bench.evaluation.metrics import SubgoalResult, aggregate_subgoals
from vsgm_bench.results import table
from vsgm_bench.tasks.env import GOTO_REACHED, subgoal_targets
from vsgm_bench.tasks.episodes import MIXED_ENV_ID
from vsgm_bench.tasks.expert import expert_mask

MAX_STEPS = 8
"""The env's step limit: shorter than every prefix below, so the budget test sees whose steps count."""
PICK_TWO = 26
"""valid_seen/pick_two_obj_and_place-Mug-None-Cabinet-15/6: both mugs lie in the open."""
SHORT_GOTO = 0
"""valid_seen/pick_and_place_simple-Tomato-None-Fridge-13/0: the walk after the pickup is one step."""
SLICE_PICKUP = 54
"""valid_seen/pick_cool_then_place_in_recep-AppleSliced-None-SinkBasin-30/4: subgoal 4 picks up a slice."""


@pytest.fixture(scope="module")
def env():
    env = gym.make(MIXED_ENV_ID, split="valid_seen", max_steps=MAX_STEPS).unwrapped
    yield env
    env.close()


def replay_until(env, episode: int, index: int) -> dict:
    """Resets to ``episode`` and takes the expert's actions of every subgoal before ``index``."""
    _, info = env.reset(seed=0, options={"episode": episode})
    for k, (_, _, high_idx) in enumerate(env.episode.expert_actions):
        if high_idx < index:
            _, _, _, _, info = env.step(env.expert_action(k))
            assert info["last_action_success"]
    return info


def expert_steps(env, index: int) -> list[int]:
    """The expert's action numbers of subgoal ``index``."""
    return [k for k, (_, _, high_idx) in enumerate(env.episode.expert_actions) if high_idx == index]


def act(env, action: Action, object_id: str | None = None) -> dict:
    """One step; an interaction with ``object_id``'s mask, or with an empty one (it fails)."""
    mask = None if not action.interactive else np.zeros(env.household.mask_shape, bool)
    if object_id is not None:
        mask = expert_mask(env.sim, object_id)
    return env.step({"action": int(action), "mask": mask})[-1]


def kinds(env) -> list[str]:
    return [s.kind for s in env.episode.subgoals]


def test_pick_two_second_put_needs_the_experts_second_object(env):
    replay_until(env, PICK_TWO, 0)
    put = len(kinds(env)) - 1
    assert kinds(env)[put] == "PutObject" and kinds(env).count("PutObject") == 2
    replay_until(env, PICK_TWO, put)
    target = subgoal_targets(env.episode)[put]
    receptacle_class = env.world.objects[target.receptacle_id].cls.name
    placed = [
        o for o in env.world.by_class("Mug") if o.parent and env.world.objects[o.parent].cls.name == receptacle_class
    ]
    assert placed and env.world.held == target.object_id, "the first mug is placed, the second one held"
    info = act(env, Action.OpenObject)  # an action PutObjectAction checks after
    assert not info["last_action_success"] and info["subgoal_index"] == put
    done = False
    for k in expert_steps(env, put):  # the expert's: open the cabinet, put the mug, close it
        info = env.step(env.expert_action(k))[-1]
        done = env.episode.expert_actions[k][0] == Action.PutObject or done
        assert info["subgoal_index"] == put + done


def test_picking_another_instance_of_the_class_is_no_pickup(env):
    info = replay_until(env, PICK_TWO, 1)
    assert kinds(env)[1] == "PickupObject" and info["subgoal_index"] == 1
    theirs = subgoal_targets(env.episode)[1].object_id
    other = next(o.object_id for o in env.world.by_class("Mug") if o.object_id != theirs and o.active)
    assert env.household.teleport_to_view(other) is not None
    info = act(env, Action.PickupObject, other)
    assert info["last_action_success"] and info["held"] == other
    assert info["subgoal_index"] == 1, "ALFRED compares object ids, not classes"


def test_any_slice_of_the_experts_object_is_its_pickup(env):
    replay_until(env, SLICE_PICKUP, 4)
    assert kinds(env)[4] == "PickupObject"
    theirs = env.world.objects[subgoal_targets(env.episode)[4].object_id]
    parent = env.world.objects[theirs.object_id.rsplit("|", 1)[0]]
    sibling = next(p for p in parent.pieces if p != theirs.object_id and env.sim.sees(env.world.objects[p]))
    info = act(env, Action.PickupObject, sibling)
    assert info["last_action_success"] and info["held"] == sibling
    assert info["subgoal_index"] == 5, "ALFRED drops the slice suffix: any slice of the same object counts"


def _goto_start(env) -> NavState:
    """Resets to the pick-two episode, whose first subgoal is a GotoLocation; returns its pose."""
    info = replay_until(env, PICK_TWO, 0)
    assert kinds(env)[0] == "GotoLocation" and info["subgoal_index"] == 0
    return env.episode.subgoals[0].goal_pose


def test_goto_needs_a_navigation_action(env):
    goal = _goto_start(env)
    env.sim.preview(NavState(goal.i, goal.j, goal.heading, goal.horizon))
    info = act(env, Action.ToggleObjectOff)  # at the expert's very pose, but no GotoLocationAction move
    assert info["subgoal_index"] == 0
    assert act(env, Action.RotateLeft)["subgoal_index"] == 1, "one step away, after a move"


def test_goto_counts_the_look_steps_to_the_experts_horizon(env):
    goal = _goto_start(env)
    away = (GOTO_REACHED + 1) * HORIZON_STEP  # one look step more than the reach
    up = goal.horizon - away >= HORIZON_LIMITS[0]
    start, look = (goal.horizon - away, Action.LookDown) if up else (goal.horizon + away, Action.LookUp)
    assert HORIZON_LIMITS[0] <= start <= HORIZON_LIMITS[1]
    env.sim.preview(NavState(goal.i, goal.j, goal.heading, start))
    info = act(env, look)
    assert info["last_action_success"] and env.sim.nav.horizon != goal.horizon
    assert info["subgoal_index"] == 0, "on the expert's cell and heading, but 3 looks away from its horizon"
    assert act(env, look)["subgoal_index"] == 1, "2 looks away"


def test_one_subgoal_per_step(env):
    replay_until(env, SHORT_GOTO, 1)
    assert kinds(env)[1:3] == ["PickupObject", "GotoLocation"] and len(expert_steps(env, 2)) == 1
    for k in expert_steps(env, 1):
        info = env.step(env.expert_action(k))[-1]
    assert env.tracker.goto_distance(env.sim.nav, env.episode.subgoals[2].goal_pose) < GOTO_REACHED
    assert info["subgoal_index"] == 2, "the pickup is done; the walk, already in reach, waits for a move"
    (walk,) = expert_steps(env, 2)
    assert env.step(env.expert_action(walk))[-1]["subgoal_index"] == 3


class _Turner:
    """Turns left forever, counting its actions."""

    requirements = AgentRequirements(frozenset())

    def reset(self, task):
        self.actions = 0

    def act(self, obs):
        self.actions += 1
        return {"action": int(Action.RotateLeft), "mask": None}

    def debug_state(self):
        return AgentDebug()


def test_the_agent_gets_max_steps_of_its_own_after_the_prefix(env):
    replay_until(env, PICK_TWO, 0)
    put = len(kinds(env)) - 1
    prefix = sum(1 for _, _, high_idx in env.episode.expert_actions if high_idx < put)
    assert prefix > MAX_STEPS
    agent = _Turner()
    result = evaluate_subgoal(env, agent, PICK_TWO, put)
    assert not result.success and not result.prefix_failed
    assert result.steps == agent.actions == MAX_STEPS


def test_a_failing_prefix_action_fails_the_subgoal(env, monkeypatch):
    replay_until(env, PICK_TWO, 0)
    put = len(kinds(env)) - 1
    first_pickup = next(k for k, (a, _, _) in enumerate(env.episode.expert_actions) if a == Action.PickupObject)
    expert_action = env.expert_action

    def broken(k):
        action = expert_action(k)
        return {**action, "mask": np.zeros_like(action["mask"])} if k == first_pickup else action

    monkeypatch.setattr(env, "expert_action", broken)
    agent = _Turner()
    result = evaluate_subgoal(env, agent, PICK_TWO, put)
    assert result.prefix_failed and not result.success and result.steps == 0
    assert agent.actions == 0, "the agent never acts"


def test_prefix_failures_are_counted_and_old_rows_still_load():
    rows = [
        SubgoalResult("e/0", 3, "PutObject", False, 1, 0, prefix_failed=True),
        SubgoalResult("e/0", 1, "PickupObject", True, 1, 1),
    ]
    report = aggregate_subgoals(rows)
    assert report["PutObject"]["prefix_failed"] == report["all"]["prefix_failed"] == 1
    text = table({"config": {"split": "valid_seen"}, "aggregates": {}, "subgoals": report, "episodes": []})
    assert "1 subgoal evaluation(s) failed in the expert's prefix" in text
    old = {"episode_id": "e/0", "index": 1, "kind": "PickupObject", "success": True, "expert_length": 1, "steps": 1}
    assert SubgoalResult.from_dict(old) == rows[1]


@pytest.mark.parametrize(
    ("episode", "kind", "completing"),
    [
        (40, "HeatObject", Action.ToggleObjectOn),  # HeatObjectAction: once in the heated set
        (51, "CoolObject", Action.PickupObject),  # CoolObjectAction: seen cold, then picked up again
        (65, "CleanObject", Action.ToggleObjectOn),  # CleanObjectAction: once in the cleaned set
    ],
)
def test_appliance_subgoals_complete_at_alfreds_step(env, episode, kind, completing):
    replay_until(env, episode, 0)
    index = kinds(env).index(kind)
    replay_until(env, episode, index)
    completed_by = None
    for k in expert_steps(env, index):
        info = env.step(env.expert_action(k))[-1]
        if completed_by is None and info["subgoal_index"] > index:
            completed_by = Action(env.episode.expert_actions[k][0])
    assert completed_by == completing
