"""ALFRED's task types as gymnasium environments: ``VSGM-PickPlace-v0`` ... ``VSGM-Mixed-v0``.

Each env is the household world with an episode on it: by default one of the split's fixed
episodes (``options={"episode": k}``, or drawn with the reset seed), or a freshly sampled and
expert-verified one (``options={"sample": True}``). Observations add the goal description and the
step-by-step instructions; every step's ``info`` carries the goal conditions ``(s, ts)``,
``success``, the current subgoal index, ``last_action_success`` and ``error``. Episodes end as in
ALFRED: on Stop, after ``max_steps`` (1000) steps (truncation), or after ``max_fails`` (10) failed
actions.
"""

from __future__ import annotations

import string
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from vsgm_bench.envs.actions import Action, NavState
from vsgm_bench.envs.floor_plans import SPLITS
from vsgm_bench.envs.household import HouseholdEnv
from vsgm_bench.tasks.definitions import ALFRED_FREQUENCIES, TASK_TYPES, TaskParams, goal_conditions_met
from vsgm_bench.tasks.episodes import Episode, load_episodes, solve_episode
from vsgm_bench.tasks.navigation import path_length
from vsgm_bench.tasks.sampler import TaskSampler

MAX_STEPS = 1000
MAX_FAILS = 10
TEXT = spaces.Text(max_length=512, min_length=0, charset=string.printable)
GOTO_REACHED = 3
"""ALFRED's min_reach_distance: a GotoLocation subgoal counts within 3 steps of the expert's pose."""


class SubgoalTracker:
    """Which of the episode's subgoals the agent is on, from the world state (ALFRED's reward tracker)."""

    def __init__(self, subgoals: list[dict[str, Any]], world):
        self.subgoals = subgoals
        self.world = world
        self.index = 0

    def _class(self, object_id: str | None) -> str | None:
        obj = self.world.objects.get(object_id) if object_id else None
        return obj.cls.name if obj else None

    def done(self, subgoal: dict[str, Any], nav: NavState, plan) -> bool:
        kind, target = subgoal["kind"], self._class(subgoal["target"])
        world = self.world
        if kind == "GotoLocation":
            i, j, heading, _ = subgoal["goal_pose"]
            return path_length(plan, (nav.i, nav.j, nav.heading), (i, j, heading)) < GOTO_REACHED
        if kind == "PickupObject":
            held = self._class(world.held)
            return held is not None and held.replace("Sliced", "") == target.replace("Sliced", "")
        if kind == "PutObject":
            recep = self._class(subgoal["receptacle"])
            return any(o.cls.name == target and o.parent and self._class(o.parent) == recep for o in world.active())
        if kind == "ToggleObject":
            return any(o.cls.name == target and o.flags["isToggled"] for o in world.active())
        if kind == "SliceObject":
            return any(o.cls.name == target and o.flags["isSliced"] for o in world.objects.values())
        log = {"HeatObject": world.heated, "CoolObject": world.cooled, "CleanObject": world.cleaned}[kind]
        changed = [i for i in log if i in world.objects and world.objects[i].cls.name == target]
        if kind == "CoolObject":  # ALFRED's three-stage cool reward: done once the cold object is held again
            return world.held in changed
        return bool(changed)

    def update(self, nav: NavState, plan) -> int:
        while self.index < len(self.subgoals) and self.done(self.subgoals[self.index], nav, plan):
            self.index += 1
        return self.index


class AlfredTaskEnv(gym.Env):
    """One of ALFRED's task types (or all of them) on the household world.

    The world is a ``HouseholdEnv`` this env owns (``self.household``): the expert and the
    sampler act on it directly, without the task's bookkeeping.

    Args:
        task_type: ALFRED's type name; None mixes the seven types by ALFRED's frequencies.
        split: train, valid_seen, valid_unseen, tests_seen or tests_unseen.
        episode: index into the split's fixed list (of this type); None draws one per reset.
        floor_plan: keep only listed episodes of this floor plan.
        sliced: keep only sliced (True) or unsliced (False) episodes; None keeps both.
        max_steps, max_fails: ALFRED's limits (1000, 10).
    """

    def __init__(self, task_type: str | None = None, split: str = "valid_seen", episode: int | None = None,
                 floor_plan: int | None = None, sliced: bool | None = None, obs_mode: str = "rgb+depth+segmentation",
                 width: int = 300, height: int = 300, render_mode: str | None = None, render_size: int = 480,
                 max_steps: int = MAX_STEPS, max_fails: int = MAX_FAILS):
        if task_type is not None and task_type not in TASK_TYPES:
            raise ValueError(f"unknown task type {task_type!r}; choose from {', '.join(TASK_TYPES)}")
        if split not in SPLITS:
            raise ValueError(f"unknown split {split!r}; choose from {', '.join(SPLITS)}")
        self.task_type, self.split = task_type, split
        self.episodes = [e for e in load_episodes(split)
                         if (task_type is None or e.params.task_type == task_type)
                         and (floor_plan is None or e.floor_plan == floor_plan)
                         and (sliced is None or e.params.object_sliced == sliced)]
        if not self.episodes:
            raise ValueError(f"the {split} list has no episode for task_type={task_type}, floor_plan={floor_plan}, "
                             f"sliced={sliced}")
        if episode is not None and not 0 <= episode < len(self.episodes):
            raise ValueError(f"episode {episode} is out of range: the selection has {len(self.episodes)} episodes")
        self.episode_index = episode
        self.sliced = sliced
        self.max_steps, self.max_fails = max_steps, max_fails
        self.household = HouseholdEnv(floor_plan=self.episodes[0].floor_plan, obs_mode=obs_mode, width=width,
                                      height=height, render_mode=render_mode, render_size=render_size)
        self.render_mode = render_mode
        self.metadata = self.household.metadata
        self.action_space = self.household.action_space
        self.observation_space = spaces.Dict({**self.household.observation_space.spaces, "goal": TEXT,
                                              "instructions": spaces.Sequence(TEXT, stack=False)})
        self.episode: Episode | None = None
        self.tracker: SubgoalTracker | None = None

    # ------------------------------------------------------------------ episodes
    def _choose(self, options: dict[str, Any]) -> Episode:
        if "episode" in options:
            index = int(options["episode"])
            if not 0 <= index < len(self.episodes):
                raise ValueError(f"episode {index} is out of range: the selection has {len(self.episodes)} episodes")
            return self.episodes[index]
        if self.episode_index is not None:
            return self.episodes[self.episode_index]
        if self.task_type is None:
            types = sorted({e.params.task_type for e in self.episodes})
            weights = np.array([ALFRED_FREQUENCIES[t] for t in types], dtype=float)
            kind = types[int(self.np_random.choice(len(types), p=weights / weights.sum()))]
            pool = [e for e in self.episodes if e.params.task_type == kind]
        else:
            pool = self.episodes
        return pool[int(self.np_random.integers(len(pool)))]

    def _sample(self) -> Episode:
        """A new episode for this seed: sampled with ALFRED's constraints, verified by the expert."""
        sampler = TaskSampler(self.split)
        for _ in range(50):
            task_type = self.task_type or self.np_random.choice(sorted(TASK_TYPES))
            task = sampler.sample(task_type, self.np_random, sliced=self.sliced)
            if task is None:
                continue
            episode = solve_episode(self.household, self.split, task, int(self.np_random.integers(2**31)), 0)
            if episode is not None:
                return episode
        raise RuntimeError("could not sample a solvable episode in 50 tries")

    @property
    def sim(self):
        return self.household.sim

    @property
    def world(self):
        return self.household.world

    def render(self):
        return self.household.render()

    def close(self):
        self.household.close()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        self.episode = self._sample() if options.pop("sample", False) else self._choose(options)
        obs, info = self.household.reset(seed=self.episode.seed, options={
            "floor_plan": self.episode.floor_plan, "required_objects": self.episode.required_objects})
        self.steps = 0
        self.fails = 0
        self.tracker = SubgoalTracker(list(self.episode.subgoals), self.world)
        return self._with_language(obs), self._task_info(info)

    @property
    def params(self) -> TaskParams:
        return self.episode.params

    # ------------------------------------------------------------------ stepping
    def step(self, action):
        obs, _, terminated, truncated, info = self.household.step(action)
        self.steps += 1
        if not info["last_action_success"]:
            self.fails += 1
        info = self._task_info(info)
        terminated = terminated or self.fails >= self.max_fails
        truncated = truncated or (not terminated and self.steps >= self.max_steps)
        reward = float(info["success"])
        return self._with_language(obs), reward, terminated, truncated, info

    def _with_language(self, obs: dict[str, Any]) -> dict[str, Any]:
        return {**obs, "goal": self.episode.goal, "instructions": tuple(self.episode.instructions)}

    def _task_info(self, info: dict[str, Any]) -> dict[str, Any]:
        s, ts = goal_conditions_met(self.world, self.params)
        subgoal = self.tracker.update(self.sim.nav, self.sim.plan) if self.tracker else 0
        return {**info, "goal_conditions": (s, ts), "success": s == ts, "subgoal_index": subgoal,
                "subgoal": self.episode.subgoals[subgoal]["kind"] if subgoal < len(self.episode.subgoals) else "NoOp",
                "fails": getattr(self, "fails", 0), "steps": getattr(self, "steps", 0),
                "episode_id": self.episode.id, "task_type": self.params.task_type,
                "expert_length": self.episode.expert_length}

    def expert_action(self, step: int) -> dict[str, Any]:
        """The listed expert's action at ``step`` with its mask from the current frame (privileged:
        for demonstrations and ALFRED's subgoal evaluation, never for agents under test)."""
        action, target, _ = self.episode.expert_actions[step]
        mask = None
        if target is not None:
            mask = self.sim.instance_segmentation() == self.world.objects[target].instance_id
        return {"action": int(action), "mask": mask}


for _name, _type in TASK_TYPES.items():
    gym.register(_type.env_id, entry_point=AlfredTaskEnv, kwargs={"task_type": _name}, max_episode_steps=MAX_STEPS)
gym.register("VSGM-Mixed-v0", entry_point=AlfredTaskEnv, kwargs={"task_type": None}, max_episode_steps=MAX_STEPS)
