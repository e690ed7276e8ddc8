"""Every registered env id as ManiSkill's own env tests use an env (``tests/test_envs.py`` of ManiSkill):
``action_space.sample()`` steps, seeded resets that reproduce, obs modes, and state round trips
(``get_state_dict`` / ``set_state_dict`` / ``reset_to_env_states``) after which stepping on equals never
having left. The ManiSkill layer ``VSGM-HouseholdSim-v0`` is tested on its own; the task envs through the
sim underneath them (``env.sim``), whose state is the world's.

One env per id is shared by the tests of that id (building a floor plan costs a second or two).
"""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest
import torch
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.utils import common

import vsgm_bench  # noqa: F401  (registers the envs)
from vsgm_bench.envs.actions import Action
from vsgm_bench.envs.household import HouseholdSimEnv
from vsgm_bench.envs.world import OBJECT_STATE_PARTS
from vsgm_bench.tasks.env import TASK_ENVS

SIM_ID = "VSGM-HouseholdSim-v0"
ENV_IDS = [SIM_ID, *TASK_ENVS]
WORLD_INFO = ("last_action_success", "error", "target", "held", "goal_conditions", "success")
"""The task envs' info that the world decides (the step counters and the subgoal tracker are the task
layer's, not the sim's state)."""


@pytest.fixture(scope="module", params=ENV_IDS)
def env(request):
    environment = gym.make(request.param)
    yield environment
    environment.close()


def sim_of(env) -> HouseholdSimEnv:
    unwrapped = env.unwrapped
    return unwrapped if isinstance(unwrapped, HouseholdSimEnv) else unwrapped.sim


def world_info(env, info) -> dict:
    """The part of a step's info that a restored state must reproduce."""
    if isinstance(env.unwrapped, HouseholdSimEnv):
        return {"result": env.unwrapped.last_result, "held": env.unwrapped.world.held}
    return {key: info[key] for key in WORLD_INFO}


def assert_same(first, second) -> None:
    """Bit-identical observations (nested dicts of tensors, arrays, strings)."""
    first, second = common.to_numpy(first), common.to_numpy(second)
    if isinstance(first, dict):
        assert first.keys() == second.keys()
        for key in first:
            assert_same(first[key], second[key])
    else:
        np.testing.assert_equal(first, second)


def assert_nearly_same(first, second, max_fraction: float = 1e-3) -> None:
    """Observations equal but for at most ``max_fraction`` of each image's pixels (edges of furniture
    whose root a write of its articulation state moved in the last bits; docs/WORLD.md)."""
    first, second = common.to_numpy(first), common.to_numpy(second)
    if isinstance(first, dict):
        assert first.keys() == second.keys()
        for key in first:
            assert_nearly_same(first[key], second[key], max_fraction)
    elif isinstance(first, np.ndarray) and first.ndim >= 2 and first.size > 100:
        assert first.shape == second.shape
        assert (first != second).mean() <= max_fraction
    else:
        np.testing.assert_equal(first, second)


def assert_state_equal(first: dict, second: dict, atol: float = 0.0) -> None:
    """Equal states (nested dicts of tensors), to ``atol``."""
    assert first.keys() == second.keys()
    for key in first:
        if isinstance(first[key], dict):
            assert_state_equal(first[key], second[key], atol)
        else:
            assert torch.allclose(first[key], second[key], rtol=0.0, atol=atol), key


def assert_same_state(state: dict, expected: dict) -> None:
    """The world and the robot's grid pose exactly; the physics to float noise. ManiSkill's state is what
    PhysX reads back, not all it keeps (a body is kept about its centre of mass, its sleep and contact
    caches are not saved): a body that a restore set reads back its pose as set, and a sleeping body that
    the scene had woken and put back to its rest pose (``finish_settling``) may stay at its read-back
    pose instead, a difference in the last bits (1e-7) that shows in no frame (the frames are compared
    bit for bit)."""
    assert_state_equal({k: state[k] for k in ("nav", "world")}, {k: expected[k] for k in ("nav", "world")})
    assert_state_equal(state, expected, atol=1e-6)


def run(env, actions) -> list:
    """(obs, world info) after each action."""
    out = []
    for action in actions:
        obs, _, _, _, info = env.step(action)
        out.append((obs, world_info(env, info)))
    return out


def plan(env, seed: int, count: int) -> tuple[list, list]:
    """Actions around a saved state: a prefix that leads into the episode (for a task env the listed
    expert's, up to just after its first pickup, so the state holds an object), and ``count`` actions to
    step on with. The sim alone takes seeded samples of its action space."""
    env.action_space.seed(seed)
    if isinstance(env.unwrapped, HouseholdSimEnv):
        return [env.action_space.sample() for _ in range(4)], [env.action_space.sample() for _ in range(count)]
    task = env.unwrapped
    expert = [action for action, _, _ in task.episode.expert_actions]
    split = expert.index(int(Action.PickupObject)) + 1
    return list(range(split)), list(range(split, min(split + count, len(expert))))


def step_plan(env, actions) -> list:
    """Runs a plan's actions: sampled actions as they are, expert step indices one by one (their masks
    come from the frame before each)."""
    out = []
    for action in actions:
        if isinstance(action, int):
            action = env.unwrapped.expert_action(action)
        out.extend(run(env, [action]))
    return out


# ---------------------------------------------------------------------------------------------- API


def test_action_space_samples_step(env):
    """ManiSkill's ``test_all_envs``: random samples of ``action_space`` are valid actions."""
    obs, _ = env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(3):
        action = env.action_space.sample()
        assert env.action_space.contains(action)
        obs, _, _, _, _ = env.step(action)
    if isinstance(env.unwrapped, HouseholdSimEnv):
        assert env.unwrapped.single_action_space["action"].n == len(Action)
        assert env.action_space["mask"].shape == (1, *env.unwrapped.image_size)
    else:
        assert env.observation_space.contains(obs)


def test_seeded_reset_reproduces(env):
    first, _ = env.reset(seed=3)
    env.action_space.seed(1)
    for _ in range(2):
        env.step(env.action_space.sample())
    second, _ = env.reset(seed=3)
    assert_same(first, second)


def test_state_round_trip_steps_on_as_if_never_left(env):
    """Save, step on; do something else, restore, step on again: the same frames and the same world."""
    sim = sim_of(env)
    env.reset(seed=0)
    prefix, tail = plan(env, 0, 4)
    step_plan(env, prefix)
    saved = sim.get_state_dict()
    never_left = step_plan(env, tail)
    after = sim.get_state_dict()
    env.action_space.seed(5)
    run(env, [env.action_space.sample() for _ in range(3)])
    sim.set_state_dict(saved)
    assert_same_state(sim.get_state_dict(), saved)
    restored = step_plan(env, tail)
    for (obs, info), (obs2, info2) in zip(never_left, restored):
        assert_same(obs, obs2)
        assert info == info2
    assert_same_state(sim.get_state_dict(), after)


def test_a_restore_that_moves_nothing_gives_the_saved_frame(env):
    """ManiSkill's ``test_states``: ``set_state_dict`` of the state now changes no observation bit (a
    restore sets only what differs; PhysX moves a body set to its own read-back pose in the last bits)."""
    sim = sim_of(env)
    env.reset(seed=0)
    env.action_space.seed(2)
    run(env, [env.action_space.sample() for _ in range(2)])
    frame = sim.get_obs()
    sim.set_state_dict(sim.get_state_dict())
    assert_same(sim.get_obs(), frame)


def test_reset_to_env_states_restores_like_set_state_dict(env):
    """ManiSkill's reset to a state: the same world and steps on alike. Its reset writes every
    articulation's velocities first, which can move furniture roots in the last bits (a few edge pixels)."""
    sim = sim_of(env)
    env.reset(seed=0)
    prefix, tail = plan(env, 0, 3)
    step_plan(env, prefix)
    saved = sim.get_state_dict()
    never_left = step_plan(env, tail)
    sim.reset(options={"reset_to_env_states": {"env_states": saved}})
    assert_same_state(sim.get_state_dict(), saved)
    for (obs, info), (obs2, info2) in zip(never_left, step_plan(env, tail)):
        assert_nearly_same(obs, obs2)
        assert info == info2


SIM_OBS_MODES = ("rgb+depth+segmentation", "depth+segmentation", "state_dict+rgb+depth+segmentation")


@pytest.mark.parametrize("obs_mode", SIM_OBS_MODES)
def test_sim_obs_modes(obs_mode):
    env = gym.make(SIM_ID, obs_mode=obs_mode, width=64, height=48)
    try:
        obs, _ = env.reset(seed=0)
        assert obs["sensor_data"]["head_camera"]["segmentation"].shape == (1, 48, 64, 1)
        assert ("rgb" in obs["sensor_data"]["head_camera"]) == ("rgb" in obs_mode)
        env.action_space.seed(0)
        obs, *_ = env.step(env.action_space.sample())
        assert obs["sensor_data"]["head_camera"]["depth"].dtype == torch.int16
    finally:
        env.close()


# ---------------------------------------------------------------------------------------------- the sim alone


@pytest.fixture(scope="module")
def sim():
    environment = gym.make(SIM_ID)
    yield environment.unwrapped
    environment.close()


def test_batched_and_unbatched_actions_are_one_action(sim):
    """ManiSkill's batched layout (num_envs=1) and the unbatched one step alike."""
    sim.reset(seed=1)
    state = sim.get_state_dict()
    mask = np.zeros(sim.image_size, bool)
    unbatched = run_sim(sim, [{"action": int(Action.RotateLeft), "mask": mask}, {"action": Action.LookDown}])
    sim.set_state_dict(state)
    batched = run_sim(
        sim,
        [
            {"action": torch.tensor([int(Action.RotateLeft)]), "mask": torch.from_numpy(mask)[None]},
            {"action": np.array([int(Action.LookDown)])},
        ],
    )
    for first, second in zip(unbatched, batched):
        assert_same(first, second)


def run_sim(sim, actions) -> list:
    return [sim.step(action)[0] for action in actions]


@pytest.mark.parametrize(
    "action, message",
    [
        ("nan", "mask contains NaN"),
        ({"action": int(Action.PickupObject)}, "PickupObject needs an interaction mask"),
        ({"action": np.array([1, 2])}, r"integer id in \[0, 13\) \(or a batch of one"),
        ({"action": int(Action.OpenObject), "mask": np.zeros((2, 300, 300), bool)}, "mask has shape"),
        ({"action": 13}, "unknown action id 13"),
        (np.zeros(4, np.float32), "must be a dict"),
    ],
)
def test_malformed_sim_actions_are_value_errors(sim, action, message):
    sim.reset(seed=0)
    if isinstance(action, str):
        action = sim.action_space.sample()
        action = {"action": np.array([int(Action.PutObject)]), "mask": action["mask"] * np.nan}
    state = sim.get_state_dict()
    with pytest.raises(ValueError, match=message):
        sim.step(action)
    assert_state_equal(sim.get_state_dict(), state)
    sim.step({"action": int(Action.RotateLeft)})


def test_more_than_one_sub_scene_is_a_value_error():
    with pytest.raises(ValueError, match="one sub-scene"):
        gym.make(SIM_ID, num_envs=2)


def test_restore_after_a_pickup_puts_the_object_back(sim):
    """The issue's case: restoring the state before a pickup empties the hand, puts the object back
    where it lay as a body that collides, and the object's flags follow."""
    sim.reset(seed=0, options={"required_objects": {"Apple": 1}})
    apple = sim.world.by_class("Apple")[0]
    view = next(v for v in sim.candidate_views(apple) if sim.sees(apple, sim.preview(v)))
    sim.set_nav(view)
    sim._last_obs = sim.get_obs()
    before = sim.get_state_dict()
    pose = apple.pose()
    mask = sim.instance_segmentation() == apple.instance_id
    sim.step({"action": int(Action.PickupObject), "mask": mask})
    assert sim.world.held == apple.object_id and sim.last_result.success
    sim.set_state_dict(before)
    assert sim.world.held is None and not apple.flags["isPickedUp"]
    assert apple.parent is not None and not apple.entity._bodies[0].kinematic
    assert np.array_equal(apple.pose().p, pose.p) and np.array_equal(apple.pose().q, pose.q)
    sim.step({"action": int(Action.PickupObject), "mask": mask})
    assert sim.world.held == apple.object_id, "the same pickup works again after the restore"


def test_flat_state_vector_restores_everything(sim):
    """ManiSkill's ``get_state`` / ``set_state`` carry the world too, not the physics only."""
    sim.reset(seed=2)
    vector, state = sim.get_state(), sim.get_state_dict()
    sim.step({"action": int(Action.MoveAhead)})
    sim.step({"action": int(Action.RotateLeft)})
    sim.set_state(vector)
    assert_same_state(sim.get_state_dict(), state)
    with pytest.raises(ValueError, match="state vector has shape"):
        sim.set_state(vector[:, :-1])


def test_bad_states_are_value_errors(sim):
    sim.reset(seed=0)
    state = sim.get_state_dict()
    physics_only = BaseEnv.get_state_dict(sim)
    with pytest.raises(ValueError, match="physics-only state"):
        sim.set_state_dict(physics_only)
    other = {**state, "world": dict(list(state["world"].items())[1:])}
    with pytest.raises(ValueError, match="not of this floor plan: 1 of its objects are missing"):
        sim.set_state_dict(other)
    name = next(iter(state["world"]))
    broken = {**state, "world": {**state["world"], name: state["world"][name][:, :-1]}}
    with pytest.raises(ValueError, match=f"saved state of {re.escape(name)} must be"):
        sim.set_state_dict(broken)
    bad_nav = {**state, "nav": torch.tensor([[0.0, 0.0, 7.0, 30.0]])}
    with pytest.raises(ValueError, match="heading 7"):
        sim.set_state_dict(bad_nav)
    assert_state_equal(sim.get_state_dict(), state)


def test_resting_objects_stay_at_rest_across_a_restore():
    """The issue's case, CleanPlace seed 7 (a tomato rolled 3.4 cm once a round trip had woken it):
    ManiSkill's physics restore wakes every body it sets; after a save/restore round trip here, every
    body that slept sleeps on, where it was, through the physics of the next actions."""
    env = gym.make("VSGM-CleanPlace-v0")
    try:
        env.reset(seed=7)
        task = env.unwrapped
        for step in range(6):
            env.step(task.expert_action(step))
        sim = task.sim
        resting = [o for o in sim.world.active() if not o.fixed and o.entity._bodies[0].is_sleeping]
        assert len(resting) > 10
        poses = {o.object_id: np.concatenate([o.pose().p, o.pose().q]) for o in resting}
        sim.set_state_dict(sim.get_state_dict())
        assert all(o.entity._bodies[0].is_sleeping for o in resting)
        mask = np.zeros(sim.image_size, bool)
        for action in (Action.PickupObject, Action.RotateLeft, Action.ToggleObjectOn, Action.LookUp):
            env.step({"action": int(action), "mask": mask})
        for obj in resting:
            assert obj.entity._bodies[0].is_sleeping, obj.object_id
            pose = np.concatenate([obj.pose().p, obj.pose().q])
            assert np.abs(pose - poses[obj.object_id]).max() < 1e-6, obj.object_id
            asleep = sim.get_state_dict()["world"][obj.object_id][0, OBJECT_STATE_PARTS["asleep"]]
            assert bool(asleep), obj.object_id
    finally:
        env.close()


@pytest.mark.slow
@pytest.mark.parametrize("env_id", list(TASK_ENVS))
def test_round_trips_anywhere_in_expert_episodes(env_id):
    """Broader: three seeds, a save at every quarter of the listed expert's episode, something else
    done, the state restored, the expert's remaining actions: the same world info at every step, the
    same frames but for furniture edges (separate episodes: ``assert_nearly_same``), and success."""
    env = gym.make(env_id)
    try:
        task, sim = env.unwrapped, sim_of(env)
        for seed in range(3):
            env.reset(seed=seed)
            steps = list(range(len(task.episode.expert_actions)))
            never_left = step_plan(env, steps)
            for cut in steps[:: max(1, len(steps) // 4)]:
                env.reset(seed=seed)
                step_plan(env, steps[:cut])
                saved = sim.get_state_dict()
                env.action_space.seed(cut)
                run(env, [env.action_space.sample() for _ in range(3)])
                sim.set_state_dict(saved)
                for (obs, info), (obs2, info2) in zip(never_left[cut:], step_plan(env, steps[cut:])):
                    assert_nearly_same(obs, obs2)
                    assert info == info2, (seed, cut)
                assert info2["success"], (seed, cut)
    finally:
        env.close()
