"""Property-based tests (issue 18, item 5): arbitrary ``step`` and ``reset`` inputs of a task env (the
numpy face), the household env and the ManiSkill layer either raise ValueError or give a valid
result, and the env afterwards still replays a fixed action sequence as it did before.

The ``fast`` hypothesis profile (tests/conftest.py) runs a few examples per test; the ``slow`` tests
run the ``long`` profile.
"""

from __future__ import annotations

import gymnasium as gym
import hypothesis.extra.numpy as hnp
import hypothesis.strategies as st
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from mani_skill.utils import common

import vsgm_bench  # noqa: F401  (registers the envs)
from vsgm_bench.envs.actions import Action
from vsgm_bench.envs.household import HouseholdEnv, HouseholdSimEnv

WIDTH, HEIGHT = 32, 24
MASK = (HEIGHT, WIDTH)
DTYPES = ("bool", "int8", "uint8", "int64", "uint64", "float16", "float32", "float64", "complex64", "m8[s]", "M8[s]")
REPLAY = (Action.RotateLeft, Action.MoveAhead, Action.LookDown, Action.PickupObject, Action.RotateRight)
"""The fixed sequence every env must replay alike after any fuzzed input (a pickup with an all-true mask)."""
CHANGED_PIXELS = 1e-3
"""Frames of separate episodes may differ at furniture edges (docs/WORLD.md); at most this share of pixels."""


def ids():
    return st.one_of(
        st.integers(-3, 20),
        st.sampled_from(list(Action)),
        st.booleans(),
        st.floats(allow_nan=True, allow_infinity=True),
        st.none(),
        st.text(max_size=3),
        hnp.arrays(st.sampled_from(DTYPES), st.sampled_from([(), (1,), (2,)])),
        st.integers(-3, 20).map(torch.tensor),
    )


def masks(batched: bool):
    shapes = [MASK, (1, *MASK), (HEIGHT, WIDTH + 1), (3,), ()]
    return st.one_of(
        st.none(),
        hnp.arrays(st.sampled_from(DTYPES), st.sampled_from(shapes)),
        hnp.arrays(np.bool_, st.just((1, *MASK) if batched else MASK)).map(torch.from_numpy),
        st.lists(st.integers(0, 1), max_size=3),
    )


def actions(batched: bool = False):
    valid = st.fixed_dictionaries(
        {"action": st.integers(0, len(Action) - 1), "mask": hnp.arrays(np.bool_, st.just(MASK))}
    )
    malformed = st.fixed_dictionaries({"action": ids()}, optional={"mask": masks(batched)})
    junk = st.one_of(st.none(), st.integers(), st.text(max_size=3), st.lists(st.integers(), max_size=3))
    return st.one_of(valid, malformed, junk)


# ---------------------------------------------------------------------------------------------- replays


def replay(env) -> list:
    """Reset with seed 0 (the household on floor plan 1) and the fixed sequence: what each step gives
    (observation, and the info the world decides)."""
    env.reset(seed=0, options={"floor_plan": 1} if isinstance(env, HouseholdEnv) else None)
    sim = env if isinstance(env, HouseholdSimEnv) else env.unwrapped.sim
    out = []
    for action in REPLAY:
        obs, _, _, _, info = env.step({"action": int(action), "mask": np.ones(MASK, bool)})
        shown = {k: v for k, v in info.items() if isinstance(v, str | bool | int | float | tuple)}
        out.append((common.to_numpy(obs), str((shown, sim.last_result, sim.world.held))))
    return out


def assert_replays(env, reference: list) -> None:
    for (obs, info), (ref_obs, ref_info) in zip(replay(env), reference):
        assert info == ref_info
        assert_frames(obs, ref_obs)


def assert_frames(obs, ref) -> None:
    if isinstance(obs, dict):
        assert obs.keys() == ref.keys()
        for key in obs:
            assert_frames(obs[key], ref[key])
    elif isinstance(obs, np.ndarray) and obs.ndim >= 2 and obs.size > 100:
        assert (obs != ref).mean() <= CHANGED_PIXELS
    else:
        np.testing.assert_equal(obs, ref)


@pytest.fixture(scope="module")
def task_env():
    env = gym.make("VSGM-PickPlace-v0", width=WIDTH, height=HEIGHT, episode=0).unwrapped
    yield env, replay(env)
    env.close()


@pytest.fixture(scope="module")
def household():
    env = gym.make("VSGM-Household-v0", width=WIDTH, height=HEIGHT).unwrapped
    yield env, replay(env)
    env.close()


@pytest.fixture(scope="module")
def sim():
    env = gym.make("VSGM-HouseholdSim-v0", width=WIDTH, height=HEIGHT).unwrapped
    yield env, replay(env)
    env.close()


# ---------------------------------------------------------------------------------------------- properties


def step_is_value_error_or_valid(env, reference, action) -> None:
    env.reset(seed=0)
    try:
        obs, _, _, _, info = env.step(action)
    except ValueError:
        pass
    else:
        assert env.observation_space.contains(obs)
        assert isinstance(info["last_action_success"], bool)
    assert_replays(env, reference)


def sim_step_is_value_error_or_valid(env, reference, action) -> None:
    env.reset(seed=0)
    state = env.get_state_dict()
    try:
        obs, *_ = env.step(action)
    except ValueError:
        assert str(env.get_state_dict()["world"]) == str(state["world"]), "a refused action changed the world"
    else:
        assert obs["sensor_data"]["head_camera"]["segmentation"].shape == (1, *MASK, 1)
    assert_replays(env, reference)


OPTIONS = st.fixed_dictionaries(
    {},
    optional={
        "floor_plan": st.sampled_from([1, 1, 1, 401, 99, 1.5, "1", None, True, np.int64(1)]),
        "required_objects": st.one_of(
            st.dictionaries(
                st.sampled_from(["Apple", "Mug", "Nope", "Fridge"]),
                st.one_of(st.integers(-1, 3), st.floats(allow_nan=True), st.none(), st.booleans()),
                max_size=2,
            ),
            st.lists(st.integers(), max_size=2),
            st.none(),
        ),
    },
)
SEEDS = st.one_of(
    st.none(), st.integers(-(2**33), 2**33), st.floats(allow_nan=True), st.booleans(), st.text(max_size=2)
)


def reset_is_value_error_or_valid(env, reference, seed, options) -> None:
    try:
        obs, info = env.reset(seed=seed, options=options)
    except ValueError:
        pass
    else:
        assert env.observation_space.contains(obs)
        assert info["floor_plan"] == env.layout.number
    assert_replays(env, reference)


EPISODES = st.one_of(
    st.integers(-2, 3),
    st.floats(allow_nan=True),
    st.booleans(),
    st.none(),
    st.text(max_size=2),
    hnp.arrays("int64", (1,)),
)


def task_reset_is_value_error_or_valid(env, reference, seed, episode) -> None:
    try:
        obs, info = env.reset(seed=seed, options={"episode": episode})
    except ValueError:
        pass
    else:
        assert env.observation_space.contains(obs)
        assert info["episode_name"] == env.episode.id
    assert_replays(env, reference)


def sim_reset_is_value_error_or_valid(env, reference, seed, options) -> None:
    try:
        obs, _ = env.reset(seed=seed, options=options)
    except ValueError:
        pass
    else:
        assert obs["sensor_data"]["head_camera"]["rgb"].shape == (1, *MASK, 3)
    assert_replays(env, reference)


SIM_OPTIONS = st.fixed_dictionaries({}, optional={"required_objects": OPTIONS.map(lambda o: o.get("required_objects"))})


# ---------------------------------------------------------------------------------------------- fast


@given(action=actions())
def test_task_env_step_fuzz(task_env, action):
    step_is_value_error_or_valid(*task_env, action)


@given(action=actions(batched=True))
def test_sim_step_fuzz(sim, action):
    sim_step_is_value_error_or_valid(*sim, action)


@given(seed=SEEDS, options=OPTIONS)
def test_household_reset_fuzz(household, seed, options):
    reset_is_value_error_or_valid(*household, seed, options)


@given(seed=SEEDS, options=SIM_OPTIONS)
def test_sim_reset_fuzz(sim, seed, options):
    sim_reset_is_value_error_or_valid(*sim, seed, options)


@given(seed=st.one_of(st.none(), st.integers(0, 2**32 - 1)), episode=EPISODES)
def test_task_env_reset_fuzz(task_env, seed, episode):
    task_reset_is_value_error_or_valid(*task_env, seed, episode)


# ---------------------------------------------------------------------------------------------- long


@pytest.mark.slow
@settings(settings.get_profile("long"))
@given(action=actions())
def test_task_env_step_fuzz_long(task_env, action):
    step_is_value_error_or_valid(*task_env, action)


@pytest.mark.slow
@settings(settings.get_profile("long"))
@given(action=actions(batched=True))
def test_sim_step_fuzz_long(sim, action):
    sim_step_is_value_error_or_valid(*sim, action)


@pytest.mark.slow
@settings(settings.get_profile("long"))
@given(seed=SEEDS, options=OPTIONS)
def test_household_reset_fuzz_long(household, seed, options):
    reset_is_value_error_or_valid(*household, seed, options)
