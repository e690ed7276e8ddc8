"""The task-type table: env docstrings, registration, and the table driving the sampler and language."""

from __future__ import annotations

import json
import pickle
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import load_env_creator

import vsgm_bench  # noqa: F401
from vsgm_bench.envs.actions import Action, NavState
from vsgm_bench.envs.floor_plans import SPLITS, room_type_of
from vsgm_bench.tasks import definitions
from vsgm_bench.tasks.definitions import TASK_TYPES, SamplingRules
from vsgm_bench.tasks.env import TASK_ENVS, AlfredTaskEnv, TaskStepInfo
from vsgm_bench.tasks.episodes import MIXED_ENV_ID, Episode, episodes_path
from vsgm_bench.tasks.expert import Subgoal
from vsgm_bench.tasks.sampler import TaskSampler

SECTIONS = ("**Task Description:**", "**Randomizations:**", "**Success Conditions:**")


def _words(text: str) -> str:
    return " ".join(text.split())


@pytest.mark.parametrize("name", list(TASK_TYPES))
def test_each_env_id_documents_its_task_in_maniskill_form(name):
    kind = TASK_TYPES[name]
    cls = load_env_creator(gym.spec(kind.env_id).entry_point)
    assert cls is TASK_ENVS[kind.env_id] and issubclass(cls, AlfredTaskEnv) and cls.task_type == name
    doc = _words(cls.__doc__)
    assert all(section in doc for section in SECTIONS)
    assert doc.startswith(kind.summary) and f"``{name}``" in doc
    for condition in kind.success_conditions:
        assert condition in doc, "every goal condition is spelled out"
    assert all(room in doc for room in kind.rooms)
    for parent in kind.sampling.invalid_parents:
        assert f"never {parent}" in doc or f"or {parent}" in doc


def test_the_mixed_env_documents_every_type():
    cls = load_env_creator(gym.spec(MIXED_ENV_ID).entry_point)
    assert cls is TASK_ENVS[MIXED_ENV_ID] and cls.task_type is None
    doc = _words(cls.__doc__)
    assert all(section in doc for section in SECTIONS)
    for kind in TASK_TYPES.values():
        assert kind.env_id in doc and f"{kind.name} {kind.alfred_frequency}" in doc


def test_env_classes_and_specs_pickle_by_reference():
    for env_id, cls in TASK_ENVS.items():
        assert pickle.loads(pickle.dumps(cls)) is cls
        assert load_env_creator(pickle.loads(pickle.dumps(gym.spec(env_id))).entry_point) is cls
        assert gym.spec(env_id).kwargs == {}, "the class fixes the type: make() kwargs are the env's options"


def test_the_table_is_consistent():
    for kind in TASK_TYPES.values():
        assert kind.sliceable == (kind.sliced_frequency > 0)
        assert 0 <= kind.sliced_frequency < 1 and kind.alfred_frequency > 0
        assert kind.goal_templates and kind.success_conditions
        assert not (kind.sampling.lamps and kind.sampling.movable_receptacles)


def test_the_sampler_reads_its_constraints_from_the_table(monkeypatch):
    name = "pick_and_place_simple"
    kind = TASK_TYPES[name]
    rng = np.random.default_rng(0)
    parents = {
        task.params.parent_target
        for task in (TaskSampler("train").sample(name, rng) for _ in range(12))
        if task is not None
    }
    monkeypatch.setitem(
        definitions.TASK_TYPES,
        name,
        replace(
            kind,
            rooms=frozenset({"Kitchen"}),
            object_count=3,
            sampling=SamplingRules(invalid_parents=frozenset(parents)),
        ),
    )
    rng = np.random.default_rng(0)
    for _ in range(12):
        task = TaskSampler("train").sample(name, rng)
        if task is None:
            continue
        assert room_type_of(task.floor_plan) == "Kitchen"
        assert task.params.parent_target not in parents
        assert task.required_objects[task.params.object_target] == 3


def test_step_info_is_the_documented_info_keys():
    info = TaskStepInfo((1, 3), False, 2, "PutObject", 0, 5, "valid_seen/x/0", "pick_and_place_simple", 11, 2)
    assert info.to_dict() == {
        "goal_conditions": (1, 3),
        "success": False,
        "subgoal_index": 2,
        "subgoal": "PutObject",
        "fails": 0,
        "steps": 5,
        "episode_name": "valid_seen/x/0",
        "task_type": "pick_and_place_simple",
        "expert_length": 11,
        "repeat_idx": 2,
    }


def test_subgoals_are_typed_and_every_list_round_trips_exactly():
    subgoal = Subgoal.from_dict(
        {
            "kind": "GotoLocation",
            "target": "Tomato|1",
            "receptacle": None,
            "interactions": [],
            "goal_pose": [10, 13, 1, 30.0],
        }
    )
    assert subgoal.goal_pose == NavState(10, 13, 1, 30.0)
    put = Subgoal.from_dict(
        {"kind": "PutObject", "target": "A", "receptacle": "F", "interactions": [[8, "F"], [7, "F"]], "goal_pose": None}
    )
    assert put.interactions == ((Action.OpenObject, "F"), (Action.PutObject, "F"))
    for split in SPLITS:
        listed = json.loads(episodes_path(split).read_text())["episodes"]
        episodes = [Episode.from_dict(e) for e in listed]
        assert all(isinstance(s, Subgoal) for e in episodes for s in e.subgoals)
        assert [e.to_dict() for e in episodes] == listed, split
