"""Edge cases of input validation (issue 18, item 4): a bad action or episode option is a ValueError
that names what was given and what is expected, never a TypeError or a silent coercion."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import vsgm_bench  # noqa: F401  (registers the envs)
from vsgm_bench.envs.actions import Action, validate_action

SHAPE = (4, 5)
PUT = int(Action.PutObject)


# ---------------------------------------------------------------------------------------------- actions


@pytest.mark.parametrize(
    "action, message",
    [
        ({"action": np.timedelta64(3)}, r"integer id in \[0, 13\), got .*timedelta64"),
        ({"action": np.timedelta64(3, "s")}, r"integer id in \[0, 13\), got .*timedelta64"),
        ({"action": np.array(3, dtype="m8[s]")}, r"integer id .*dtype timedelta64\[s\]"),
        ({"action": np.datetime64(3, "s")}, r"integer id .*datetime64"),
        ({"action": True}, "integer id"),
        ({"action": np.bool_(True)}, "integer id"),
        ({"action": torch.tensor(3.0, dtype=torch.bfloat16)}, r"integer id .*dtype torch.bfloat16"),
        ({"action": [[1], [1, 2]]}, "integer id"),
        ({"action": PUT, "mask": torch.zeros(SHAPE, dtype=torch.bfloat16)}, r"mask .*dtype torch.bfloat16"),
        (
            {"action": PUT, "mask": np.zeros(SHAPE, dtype="m8")},
            r"mask dtype must be bool or integer 0/1, got timedelta64",
        ),
        ({"action": PUT, "mask": np.zeros(SHAPE, dtype="m8[s]")}, r"mask dtype .*timedelta64\[s\]"),
        ({"action": PUT, "mask": np.zeros(SHAPE, dtype=object)}, "mask dtype .*object"),
        (
            {"action": PUT, "mask": torch.zeros((2, 2), dtype=torch.bfloat16)},
            r"got a Tensor of shape \(2, 2\) with dtype torch.bfloat16",
        ),
        ({"action": PUT, "mask": [[0], [0, 1]]}, r"mask must be a \(4, 5\) bool or integer 0/1 array, got \[\[0\]"),
    ],
)
def test_bad_actions_are_value_errors(action, message):
    with pytest.raises(ValueError, match=message):
        validate_action(action, SHAPE)


@pytest.mark.parametrize(
    "raw_id",
    [3, np.int64(3), np.uint8(3), np.array(3), np.array(3, dtype=np.int32), torch.tensor(3), Action.RotateRight],
)
def test_integer_action_ids_are_accepted(raw_id):
    assert validate_action({"action": raw_id, "mask": None}, SHAPE) == (Action.RotateRight, None)


@pytest.mark.parametrize(
    "mask",
    [
        np.zeros(SHAPE, bool),
        np.zeros(SHAPE, np.uint8),
        np.ones(SHAPE, np.int64),
        torch.zeros(SHAPE, dtype=torch.bool),
        torch.ones(SHAPE, dtype=torch.uint8),
        [[0, 1, 0, 1, 0]] * 4,
    ],
)
def test_bool_and_integer_masks_are_accepted(mask):
    act, out = validate_action({"action": PUT, "mask": mask}, SHAPE)
    assert act == Action.PutObject and out.dtype == bool and out.shape == SHAPE
    assert (out == np.asarray(mask).astype(bool)).all()


# ---------------------------------------------------------------------------------------------- episodes


@pytest.fixture(scope="module")
def task_env():
    env = gym.make("VSGM-PickPlace-v0", width=64, height=48).unwrapped
    yield env
    env.close()


@pytest.mark.parametrize(
    "episode, message",
    [
        (None, r"options\['episode'\] must be an integer index in \[0, \d+\), got None of type NoneType"),
        (1.7, r"must be an integer index .*got 1.7 of type float"),
        (1.0, r"got 1.0 of type float"),
        (True, r"got the bool True"),
        (np.bool_(False), r"got the bool"),
        (torch.tensor(True), r"got the bool"),
        ("1", r"got '1' of type str"),
        (np.timedelta64(1), r"of type timedelta64"),
        (np.array([1]), r"of type ndarray"),
        (-1, r"episode -1 is out of range"),
    ],
)
def test_bad_episode_options_are_value_errors(task_env, episode, message):
    with pytest.raises(ValueError, match=message):
        task_env.reset(seed=0, options={"episode": episode})


def test_integer_episode_options_pick_that_episode(task_env):
    wanted = task_env.episodes[1].id
    for episode in (1, np.int64(1), np.array(1), torch.tensor(1)):
        task_env.reset(seed=0, options={"episode": episode})
        assert task_env.episode.id == wanted, episode


@pytest.mark.parametrize(
    "episode, message", [(1.7, r"episode must be an integer index .*got 1.7"), (True, r"the bool")]
)
def test_bad_episode_arguments_are_value_errors(episode, message):
    with pytest.raises(ValueError, match=message):
        gym.make("VSGM-PickPlace-v0", episode=episode)


@pytest.mark.parametrize(
    "seed, message",
    [(-1, r"seed must be an integer in \[0, 4294967296\), got -1"), (1.5, "got 1.5 of type float"), ("a", "got 'a'")],
)
def test_bad_task_env_seeds_are_value_errors(task_env, seed, message):
    with pytest.raises(ValueError, match=message):
        task_env.reset(seed=seed, options={"episode": 0})
    task_env.reset(seed=0, options={"episode": 0})
