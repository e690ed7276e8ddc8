"""ALFRED's task types as gymnasium environments: ``VSGM-PickPlace-v0`` ... ``VSGM-Mixed-v0``.

Each env is the household world with an episode on it: by default one of the split's fixed
episodes (``options={"episode": k}``, or drawn with the reset seed), or a freshly sampled and
expert-verified one (``options={"sample": True}``). Observations add the goal description and the
step-by-step instructions of one of the episode's annotations (``options={"repeat_idx": r}``,
ALFRED's ``repeat_idx``; the first by default); ``options={"target": object_id}`` makes the goal
conditions count that one unsliced instance of the target class (a capability subset's); every
step's ``info`` carries the goal conditions ``(s, ts)``, ``success``, the current subgoal index,
``last_action_success`` and ``error``. Episodes end as in ALFRED: on Stop, after ``max_steps`` (1000)
steps (truncation), or after ``max_fails`` (10) failed actions.

Each env id has its own small subclass of ``AlfredTaskEnv``, generated from its ``TaskType``
(``TASK_ENVS``), whose docstring is ManiSkill's **Task Description** / **Randomizations** /
**Success Conditions**: ``help(gym.spec("VSGM-PickPlace-v0").entry_point)``.
"""

from __future__ import annotations

import string
import textwrap
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from vsgm_bench.envs.actions import HORIZON_STEP, Action, NavState
from vsgm_bench.envs.floor_plans import SPLITS, UNSEEN, FloorPlan
from vsgm_bench.envs.household import MAX_STEPS, SEED_LIMIT, HouseholdEnv, as_integer, integer_of, reset_options
from vsgm_bench.envs.placement import DIRTY_PROBABILITY, INSTANCE_PROBABILITIES
from vsgm_bench.envs.world import HouseholdWorld
from vsgm_bench.tasks.definitions import TASK_TYPES, TaskParams, TaskType, check_instance, goal_conditions_met
from vsgm_bench.tasks.episodes import MIXED_ENV_ID, Episode, load_episodes, solve_episode
from vsgm_bench.tasks.expert import expert_mask
from vsgm_bench.tasks.navigation import path_length
from vsgm_bench.tasks.sampler import INJECT_NOISE, TaskSampler

MAX_FAILS = 10
"""ALFRED's failure limit: the episode terminates after this many failed actions."""
TEXT = spaces.Text(max_length=512, min_length=0, charset=string.printable)
"""The space of the goal and of each instruction."""
GOTO_REACHED = 3
"""ALFRED's ``min_reach_distance`` (``models/config/rewards.json``): a GotoLocation subgoal is done
within fewer than 3 steps of the expert's pose, LookUp/LookDown steps to its horizon included."""
NO_SUBGOAL = "NoOp"
"""``info["subgoal"]`` once every subgoal is done."""
SAMPLE_TRIES = 50
"""Candidate episodes ``options={"sample": True}`` draws before it gives up."""
DOC_WIDTH = 100
"""Line width of the generated env docstrings."""
RESET_OPTIONS = ("episode", "sample", "repeat_idx", "target")
"""The task env's ``reset`` options; any other key is refused (a floor plan comes with the episode)."""


SUBGOAL_ACTIONS: dict[str, frozenset[Action]] = {
    "GotoLocation": frozenset(
        {Action.MoveAhead, Action.RotateLeft, Action.RotateRight, Action.LookUp, Action.LookDown}
    ),
    "PickupObject": frozenset({Action.PickupObject, Action.OpenObject, Action.CloseObject}),
    "PutObject": frozenset({Action.PutObject, Action.OpenObject, Action.CloseObject}),
    "ToggleObject": frozenset({Action.ToggleObjectOn, Action.ToggleObjectOff}),
    "SliceObject": frozenset({Action.SliceObject, Action.OpenObject, Action.CloseObject}),
    "CleanObject": frozenset({Action.PutObject, Action.PickupObject, Action.ToggleObjectOn, Action.ToggleObjectOff}),
    "HeatObject": frozenset(
        {
            Action.OpenObject,
            Action.CloseObject,
            Action.PickupObject,
            Action.PutObject,
            Action.ToggleObjectOn,
            Action.ToggleObjectOff,
        }
    ),
    "CoolObject": frozenset({Action.OpenObject, Action.CloseObject, Action.PickupObject, Action.PutObject}),
}
"""The last actions after which ALFRED checks each subgoal kind: the ``valid_actions`` of its reward
class in ``env/reward.py`` (``GotoLocationAction`` ... ``CoolObjectAction``; ALFRED's LookUp/LookDown
reach THOR as the TeleportFull that ``GotoLocationAction`` also lists). After any other action the
subgoal is not done, whatever the world's state."""

KEY_ACTIONS: dict[str, Action] = {
    "PickupObject": Action.PickupObject,
    "PutObject": Action.PutObject,
    "ToggleObject": Action.ToggleObjectOn,
    "SliceObject": Action.SliceObject,
    "HeatObject": Action.PutObject,
    "CoolObject": Action.PutObject,
    "CleanObject": Action.PutObject,
}
"""The expert action of a subgoal that names the subgoal's object: what it picked up, toggled or
sliced, or put (the object it held at the PutObject; Heat/Cool/Clean put it into the appliance)."""

SLICE_SUFFIX = "Sliced"
"""What ALFRED's ``PickupObjectAction`` cuts an object id at (``remove_slice_postfix``)."""


def unsliced(object_id: str) -> str:
    """ALFRED's ``remove_slice_postfix``: ``Apple|1|AppleSliced_2`` -> ``Apple|1|Apple``, so that any
    slice of the same object matches; other ids are unchanged."""
    return object_id.split(SLICE_SUFFIX)[0]


@dataclass(frozen=True)
class SubgoalTarget:
    """What ALFRED's reward checks one subgoal against: the expert's own objects (ALFRED's
    ``high_pddl`` ``planner_action`` ids), read from the actions the expert took for the subgoal."""

    kind: str
    """The subgoal's kind (``Subgoal.kind``)."""
    object_id: str | None = None
    """The object the expert picked up, put, toggled, sliced, or heated / cooled / cleaned (the one it
    put into the appliance); None for GotoLocation."""
    receptacle_id: str | None = None
    """PutObject: the receptacle the expert put the object into."""
    pose: NavState | None = None
    """GotoLocation: the pose the expert reached (``Subgoal.goal_pose``)."""
    empty: bool = False
    """GotoLocation: the expert took no action for it (it stood within reach already)."""


def subgoal_targets(episode: Episode) -> tuple[SubgoalTarget, ...]:
    """Each subgoal's ``SubgoalTarget``, from the episode's expert actions: the object a PutObject put is
    the one the expert held then (a slice the expert took in place of the planned one included).
    ValueError when a subgoal lacks its key action (``KEY_ACTIONS``) or a GotoLocation its pose."""
    # (subgoal index, action) -> (the object acted on or put, the receptacle put into), first occurrence
    acted: dict[tuple[int, Action], tuple[str | None, str | None]] = {}
    held: str | None = None
    for action_id, target, high_idx in episode.expert_actions:
        action = Action(action_id)
        if action == Action.PutObject:
            acted.setdefault((high_idx, action), (held, target))
            held = None
        else:
            acted.setdefault((high_idx, action), (target, None))
        if action == Action.PickupObject:
            held = target
    steps = {high_idx for _, _, high_idx in episode.expert_actions}
    targets = []
    for index, subgoal in enumerate(episode.subgoals):
        if subgoal.kind == "GotoLocation":
            if subgoal.goal_pose is None:
                raise ValueError(f"{episode.id}: GotoLocation subgoal {index} has no goal pose")
            targets.append(SubgoalTarget(subgoal.kind, pose=subgoal.goal_pose, empty=index not in steps))
            continue
        if subgoal.kind not in KEY_ACTIONS:
            raise ValueError(f"{episode.id}: subgoal {index} has unknown kind {subgoal.kind!r}")
        key = KEY_ACTIONS[subgoal.kind]
        if (index, key) not in acted:
            raise ValueError(f"{episode.id}: the expert took no {key.name} in {subgoal.kind} subgoal {index}")
        object_id, receptacle_id = acted[index, key]
        if object_id is None:
            raise ValueError(f"{episode.id}: the expert's {key.name} in subgoal {index} names no object")
        targets.append(SubgoalTarget(subgoal.kind, object_id, receptacle_id))
    return tuple(targets)


def episode_limit(raw: Any, name: str) -> int | None:
    """A task env's ``max_steps`` / ``max_fails``: an integer >= 1, or None (no limit); ValueError otherwise."""
    if raw is None:
        return None
    value = integer_of(raw, name, "an integer >= 1 (or None: no limit)")
    if value < 1:
        raise ValueError(f"{name} must be at least 1 (or None: no limit), got {value}: an episode needs a step")
    return value


def episode_index(raw: Any, count: int, name: str) -> int:
    """``raw`` as an index into a selection of ``count`` episodes; ValueError naming ``name`` when it
    is no integer (``integer_of``) or out of range."""
    index = integer_of(raw, name, f"an integer index in [0, {count})")
    if not 0 <= index < count:
        raise ValueError(f"episode {index} is out of range: the selection has {count} episodes")
    return index


class SubgoalTracker:
    """Which of the episode's subgoals the agent is on: ALFRED's dense-reward tracker (``env/tasks.py``
    ``BaseTask.transition_reward`` with ``env/reward.py``'s reward class of each subgoal kind).

    After each step, the current subgoal is done when the step's action is one its ALFRED reward
    class accepts (``SUBGOAL_ACTIONS``) and the world matches the expert's own objects
    (``SubgoalTarget``); then the tracker moves on to the next subgoal, at most one per step. The
    one exception has no counterpart in ALFRED's data: a GotoLocation the expert reached without an
    action of its own (``SubgoalTarget.empty``) is passed free on the step that reaches it, and at
    reset, so that the subgoals after it are checked from there. Subgoal evaluation takes the free
    pass back (``rearm``): the agent's part passes it by ALFRED's rule, with a move.
    """

    def __init__(self, episode: Episode, world: HouseholdWorld, layout: FloorPlan, nav: NavState):
        self.targets = subgoal_targets(episode)
        self.world = world
        self.layout = layout
        self.index = 0
        self.cold_seen = False
        """ALFRED's ``env.cooled_reward``: the CoolObject target was seen cold on an earlier step."""
        self.passed_free: int | None = None
        """The empty GotoLocation the last reset or update passed free (``_pass_empty_goto``), else None."""
        self._pass_empty_goto(nav)

    def goto_distance(self, nav: NavState, goal: NavState) -> float:
        """Steps from ``nav`` to ``goal``: the grid path (MoveAhead/Rotate) plus the LookUp/LookDown
        steps between the horizons, as ALFRED's ``Graph.get_shortest_path`` (``horizon_adjust``)."""
        path = path_length(self.layout, (nav.i, nav.j, nav.heading), (goal.i, goal.j, goal.heading))
        return path + abs(nav.horizon - goal.horizon) // HORIZON_STEP

    def done(self, target: SubgoalTarget, action: Action, nav: NavState) -> bool:
        """Whether ``target``'s subgoal is done after a step with ``action``, by its ALFRED reward class
        (a CoolObject check moves its first stage along: ``cold_seen``)."""
        if action not in SUBGOAL_ACTIONS[target.kind]:
            return False
        world = self.world
        if target.kind == "GotoLocation":  # GotoLocationAction: within min_reach_distance of the expert's pose
            return self.goto_distance(nav, target.pose) < GOTO_REACHED
        if target.kind == "PickupObject":  # PickupObjectAction: "doesn't matter which slice you pick up"
            return world.held is not None and unsliced(world.held) == unsliced(target.object_id)
        obj = world.objects[target.object_id]
        if target.kind == "PutObject":  # PutObjectAction: the expert's object in the expert's receptacle
            return obj.active and obj.parent == target.receptacle_id
        if target.kind == "ToggleObject":  # ToggleObjectAction
            return obj.flags["isToggled"]
        if target.kind == "SliceObject":  # SliceObjectAction
            return obj.flags["isSliced"]
        if target.kind == "HeatObject":  # HeatObjectAction: in ThorEnv's heated_objects
            return obj.object_id in world.heated
        if target.kind == "CleanObject":  # CleanObjectAction: in ThorEnv's cleaned_objects
            return obj.object_id in world.cleaned
        # CoolObjectAction's three stages: seen cold (not done yet), the fridge reopened (optional),
        # the cold object picked up again (done)
        cold = obj.object_id in world.cooled
        if cold and not self.cold_seen:
            self.cold_seen = True
            return False
        return cold and action == Action.PickupObject and world.held == obj.object_id

    def _pass_empty_goto(self, nav: NavState) -> None:
        """Moves past the current subgoal if it is an empty GotoLocation (``SubgoalTarget.empty``) in reach."""
        target = self.targets[self.index] if self.index < len(self.targets) else None
        if target is not None and target.empty and self.goto_distance(nav, target.pose) < GOTO_REACHED:
            self.passed_free = self.index
            self.index += 1

    def rearm(self, index: int) -> None:
        """ALFRED's subgoal evaluation of subgoal ``index`` hands over to the agent: when that subgoal
        is the empty GotoLocation the tracker just passed free, the tracker goes back to it, so that
        it is done only as ALFRED's ``GotoLocationAction`` gives it (``done``: a move, LookUp/LookDown
        included, that ends within reach); a first action that is no move (Stop, an interaction) does
        not pass it (issue 31, item 8)."""
        if self.passed_free == index and self.index == index + 1:
            self.index = index
            self.passed_free = None

    def update(self, action: Action, nav: NavState) -> int:
        """Checks the current subgoal after a step with ``action`` (attempted, failed or not: ALFRED
        reads THOR's ``lastAction``) that left the robot at ``nav``; returns the subgoal index."""
        self.passed_free = None
        if self.index < len(self.targets) and self.done(self.targets[self.index], action, nav):
            self.index += 1
            self._pass_empty_goto(nav)
        return self.index


@dataclass(frozen=True)
class TaskStepInfo:
    """The task's part of a step's ``info``; ``to_dict`` is what the env merges into the world's info."""

    goal_conditions: tuple[int, int]
    """(s, ts): satisfied and total goal conditions (``goal_conditions_met``)."""
    success: bool
    """Whether every goal condition holds."""
    subgoal_index: int
    """Index of the subgoal the agent is on (``len(subgoals)`` once all are done)."""
    subgoal: str
    """That subgoal's kind, or ``NO_SUBGOAL``."""
    fails: int
    """Failed actions so far."""
    steps: int
    """Actions taken so far."""
    episode_name: str
    """The listed episode's id (``Episode.id``)."""
    task_type: str
    """ALFRED's name of the episode's type."""
    expert_length: int
    """ALFRED's L*: the listed expert's number of actions."""
    repeat_idx: int
    """The episode's annotation the observations give (ALFRED's ``repeat_idx``)."""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class AlfredTaskEnv(gym.Env):
    """One of ALFRED's task types (or all of them) on the household world.

    Each env id is a subclass that fixes ``task_type`` (``TASK_ENVS``) and documents its task. The
    world is a ``HouseholdEnv`` this env owns (``self.household``): the expert and the sampler act
    on it directly, without the task's bookkeeping.

    Args:
        split: train, valid_seen, valid_unseen, tests_seen or tests_unseen.
        episode: index into the split's fixed list (of this type); None draws one per reset.
        floor_plan: keep only listed episodes of this floor plan.
        sliced: keep only sliced (True) or unsliced (False) episodes; None keeps both.
        obs_mode, width, height, render_mode, render_size: the household world's (``HouseholdEnv``).
        max_steps, max_fails: ALFRED's limits (1000, 10): integers >= 1; None lifts the limit (the
            skill and text levels, which count their own, ``tasks.skills.env.TaskEnvDriver``).
        episode_list: a list file of ``split`` to read instead of the shipped list (a maintainer's
            private test list, ``tasks.episodes.load_episodes``).
    """

    task_type: ClassVar[str | None] = None
    """ALFRED's name of the env's task type; None mixes the seven by ALFRED's frequencies."""

    def __init__(
        self,
        split: str = "valid_seen",
        episode: int | None = None,
        floor_plan: int | None = None,
        sliced: bool | None = None,
        obs_mode: str = "rgb+depth+segmentation",
        width: int = 300,
        height: int = 300,
        render_mode: str | None = None,
        render_size: int = 480,
        max_steps: int = MAX_STEPS,
        max_fails: int = MAX_FAILS,
        episode_list: str | None = None,
    ):
        if split not in SPLITS:
            raise ValueError(f"unknown split {split!r}; choose from {', '.join(SPLITS)}")
        task_type = self.task_type
        self.split = split
        self.episodes = [
            e
            for e in load_episodes(split, episode_list)
            if (task_type is None or e.params.task_type == task_type)
            and (floor_plan is None or e.floor_plan == floor_plan)
            and (sliced is None or e.params.object_sliced == sliced)
        ]
        if not self.episodes:
            raise ValueError(
                f"the {split} list has no episode for task_type={task_type}, floor_plan={floor_plan}, sliced={sliced}"
            )
        self.episode_index = None if episode is None else episode_index(episode, len(self.episodes), "episode")
        self.sliced = sliced
        self.max_steps, self.max_fails = episode_limit(max_steps, "max_steps"), episode_limit(max_fails, "max_fails")
        self.household = HouseholdEnv(
            floor_plan=self.episodes[0].floor_plan,
            obs_mode=obs_mode,
            width=width,
            height=height,
            render_mode=render_mode,
            render_size=render_size,
        )
        self.render_mode = render_mode
        self.metadata = self.household.metadata
        self.action_space = self.household.action_space
        self.observation_space = spaces.Dict(
            {
                **self.household.observation_space.spaces,
                "goal": TEXT,
                "instructions": spaces.Sequence(TEXT, stack=False),
            }
        )
        self.episode: Episode | None = None
        self.target: str | None = None
        """The reset's ``target`` option: the object id of the one target instance the goal conditions
        count (a capability subset's, ``tasks.skills.subsets``); None: any object of the class."""
        self.tracker: SubgoalTracker | None = None
        self.steps = 0
        self.fails = 0
        self.ended: str | None = None
        """Why the episode ended (Stop, ``max_fails``); None while it runs. ``step`` then raises
        gymnasium's ResetNeeded: nothing executes after ALFRED's end of an episode. A truncated one
        (``max_steps``) may go on: ALFRED's subgoal evaluation replays an expert prefix of any length
        before the agent's own ``max_steps`` (``restart_limits``)."""

    # ------------------------------------------------------------------ episodes
    def _choose(self, options: dict[str, Any]) -> Episode:
        if "episode" in options:
            return self.episodes[episode_index(options["episode"], len(self.episodes), "options['episode']")]
        if self.episode_index is not None:
            return self.episodes[self.episode_index]
        if self.task_type is None:
            types = sorted({e.params.task_type for e in self.episodes})
            weights = np.array([TASK_TYPES[t].alfred_frequency for t in types], dtype=float)
            kind = types[int(self.np_random.choice(len(types), p=weights / weights.sum()))]
            pool = [e for e in self.episodes if e.params.task_type == kind]
        else:
            pool = self.episodes
        return pool[int(self.np_random.integers(len(pool)))]

    def _sample(self) -> Episode:
        """A new episode for this seed: sampled with ALFRED's constraints, verified by the expert."""
        sampler = TaskSampler(self.split)
        for _ in range(SAMPLE_TRIES):
            task_type = self.task_type or self.np_random.choice(sorted(TASK_TYPES))
            task = sampler.sample(task_type, self.np_random, sliced=self.sliced)
            if task is None:
                continue
            episode = solve_episode(self.household, self.split, task, int(self.np_random.integers(2**31)), 0)
            if episode is not None:
                return episode
        raise RuntimeError(f"could not sample a solvable episode in {SAMPLE_TRIES} tries")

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
        super().reset(seed=None if seed is None else as_integer(seed, "seed", SEED_LIMIT))
        options = reset_options(options)
        unknown = sorted(set(options) - set(RESET_OPTIONS), key=str)
        if "floor_plan" in unknown:
            raise ValueError(
                "floor_plan is not a reset option of a task env: each listed episode brings its floor plan; "
                "make the env with floor_plan=N to keep that plan's episodes, or reset VSGM-Household-v0"
            )
        if unknown:
            raise ValueError(f"unknown reset options {unknown}; a task env takes {', '.join(RESET_OPTIONS)}")
        self.episode = self._sample() if options.pop("sample", False) else self._choose(options)
        self.annotation = self.episode.annotation(options.get("repeat_idx", 0))
        self.repeat_idx = int(options.get("repeat_idx", 0))
        self.target = self._target(options.get("target"))
        obs, info = self.household.reset(
            seed=self.episode.seed,
            options={"floor_plan": self.episode.floor_plan, "required_objects": self.episode.required_objects},
        )
        self.steps = 0
        self.fails = 0
        self.ended = None
        self.tracker = SubgoalTracker(self.episode, self.world, self.sim.layout, self.sim.nav)
        return self._with_language(obs), self._task_info(info)

    @property
    def params(self) -> TaskParams:
        return self.episode.params

    def _target(self, target: Any) -> str | None:
        """The ``target`` option checked: None, or the object id of an unsliced target of the episode's
        class (``check_instance``; ValueError naming what is wrong)."""
        if target is None:
            return None
        if not isinstance(target, str):
            raise ValueError(f"options['target'] must be an object id, got {target!r}")
        try:
            check_instance(self.episode.params, target)
        except ValueError as err:
            raise ValueError(f"options['target'] of {self.episode.id}: {err}") from None
        return target

    # ------------------------------------------------------------------ stepping
    def step(self, action):
        """One ALFRED action. ResetNeeded (gymnasium's) before the first reset and after the
        episode ended (``ended``), before anything moves."""
        if self.episode is None:
            raise ResetNeeded("the task env was stepped before reset(): call reset() first")
        if self.ended is not None:
            raise ResetNeeded(f"the episode has ended ({self.ended}): call reset() before stepping again")
        obs, _, terminated, truncated, info = self.household.step(action)
        self.steps += 1
        if not info["last_action_success"]:
            self.fails += 1
        self.tracker.update(Action(int(action["action"])), self.sim.nav)
        info = self._task_info(info)
        failed_out = self.max_fails is not None and self.fails >= self.max_fails
        timed_out = self.max_steps is not None and self.steps >= self.max_steps
        if terminated:
            self.ended = "Stop"
        elif failed_out:
            self.ended = f"{self.fails} failed actions, max_fails={self.max_fails}"
        terminated = terminated or failed_out
        truncated = truncated or (not terminated and timed_out)
        reward = float(info["success"])
        return self._with_language(obs), reward, terminated, truncated, info

    def _with_language(self, obs: dict[str, Any]) -> dict[str, Any]:
        return {**obs, "goal": self.annotation.goal, "instructions": self.annotation.instructions}

    def restart_limits(self, subgoal: int | None = None) -> None:
        """Gives the agent ``max_steps`` steps and ``max_fails`` failures of its own from here: the step
        and failure counters restart at 0 (the world unchanged). ALFRED's ``eval_subgoals.py`` lets the
        agent act until ``t >= max_steps + len(expert_init_actions)`` and counts only its failures, so
        subgoal evaluation calls this after the expert's prefix, naming the ``subgoal`` it evaluates:
        an empty GotoLocation there waits for the agent's move (``SubgoalTracker.rearm``)."""
        self.steps = 0
        self.fails = 0
        if subgoal is not None:
            self.tracker.rearm(subgoal)

    def step_info(self) -> TaskStepInfo:
        """The task's state now: goal conditions, the subgoal the tracker is on, counters."""
        s, ts = goal_conditions_met(self.world, self.params, self.target)
        index = self.tracker.index
        subgoals = self.episode.subgoals
        return TaskStepInfo(
            goal_conditions=(s, ts),
            success=s == ts,
            subgoal_index=index,
            subgoal=subgoals[index].kind if index < len(subgoals) else NO_SUBGOAL,
            fails=self.fails,
            steps=self.steps,
            episode_name=self.episode.id,
            task_type=self.params.task_type,
            expert_length=self.episode.expert_length,
            repeat_idx=self.repeat_idx,
        )

    def _task_info(self, info: dict[str, Any]) -> dict[str, Any]:
        """The world's step info with the task's (``TaskStepInfo``) merged in."""
        return {**info, **self.step_info().to_dict()}

    def expert_action(self, step: int) -> dict[str, Any]:
        """The listed expert's action at ``step`` with its mask from the current frame (privileged:
        for demonstrations and ALFRED's subgoal evaluation, never for agents under test)."""
        action, target, _ = self.episode.expert_actions[step]
        return {"action": int(action), "mask": None if target is None else expert_mask(self.sim, target)}


# ---------------------------------------------------------------------------------------------- env ids


def _rooms(kind: TaskType) -> str:
    return ", ".join(sorted(kind.rooms))


def _randomizations(kind: TaskType) -> list[str]:
    """The docstring's Randomizations bullets of a type, from its sampling rules."""
    rules = kind.sampling
    role = f" with ALFRED's {rules.role} attribute" if rules.role else ""
    not_mrecep = ", not one of the movable receptacle classes" if rules.movable_receptacles else ""
    if kind.sliceable:
        attribute = " and has the attribute" if role else ""
        sliced = (
            f"; with probability {kind.alfred_sliced}/{kind.alfred_frequency} (ALFRED's share), when the "
            f"room type has knives, a sliceable class whose slice is the target{attribute} (a knife is then "
            f"placed too)"
        )
    else:
        sliced = "; never sliced"
    bullets = [
        f"the floor plan: one of the split's rooms of type {_rooms(kind)} (the seen splits share the "
        f"training rooms; valid_unseen and tests_unseen have {len(UNSEEN['valid_unseen'])} and "
        f"{len(UNSEEN['tests_unseen'])} rooms of their own)",
        f"the target object class (``object_target``): an object class of the room{role}{not_mrecep}{sliced}",
    ]
    if rules.lamps:
        bullets.append(
            f"the lamp (``toggle_target``): a {' or '.join(rules.lamps)} of the floor plan (no parent receptacle)"
        )
    else:
        holder = "the object"
        if rules.movable_receptacles:
            bullets.append(
                f"the movable receptacle (``mrecep_target``): one of {', '.join(rules.movable_receptacles)} "
                f"that occurs in the room, may hold the object and fits it"
            )
            holder = "the movable receptacle"
        never = f", never {' or '.join(sorted(rules.invalid_parents))}" if rules.invalid_parents else ""
        bullets.append(
            f"the parent receptacle (``parent_target``): a furniture class of the floor plan that may "
            f"hold {holder} and fits it{never}"
        )
    return bullets


_COMMON_RANDOMIZATIONS = (
    f"each of the sampler's choices is weighted 1 / (1 + count + noise), count being how often it was chosen "
    f"before in the list, noise uniform in [0, {INJECT_NOISE}] (ALFRED's inverse frequency)",
    "a candidate is rejected when the room found no place for one of its objects, its goal is partly met at "
    "the start, a target already sits in a receptacle of the parent class, or the planning expert cannot "
    "solve it",
    f"per episode seed (the household world's reset): which small objects appear (each class of the room 0, 1 "
    f"or 2 times with probabilities {', '.join(map(str, INSTANCE_PROBABILITIES))}; the task's classes forced "
    f"in), on or in which receptacle that may hold each and where, whether dirtyable objects start dirty "
    f"(p = {DIRTY_PROBABILITY}), and the robot's start cell and heading (camera horizon 30 degrees)",
)


def _episodes_text(kind: TaskType | None) -> str:
    of = "" if kind is None else " of this type"
    return (
        f"the episode: ``reset(seed)`` draws one of the split's listed episodes{of} "
        f"(``assets/episodes/<split>.json``; ``options={{'episode': k}}`` picks one), whose parameters, "
        f"floor plan and seed were drawn as below; ``options={{'sample': True}}`` draws a new one the same "
        f"way, with the env's random generator"
    )


def _paragraph(text: str) -> str:
    """A docstring's paragraph, indented and wrapped at ``DOC_WIDTH``."""
    return textwrap.fill(text, DOC_WIDTH, initial_indent="    ", subsequent_indent="    ")


def _bullets(items: Sequence[str]) -> str:
    """A docstring's bullet list, wrapped at ``DOC_WIDTH``."""
    return "\n".join(
        textwrap.fill(item, DOC_WIDTH, initial_indent="    - ", subsequent_indent="      ") for item in items
    )


def task_env_doc(kind: TaskType) -> str:
    """The ManiSkill-style docstring of a task type's env, from its ``TaskType``."""
    conditions = "\n".join(
        textwrap.fill(text, DOC_WIDTH, initial_indent=f"    {k + 1}. ", subsequent_indent="       ")
        for k, text in enumerate(kind.success_conditions)
    )
    total = f"ts = {len(kind.success_conditions)}"
    sliced = ""
    if kind.sliceable:
        total += f" + {kind.object_count} when sliced"
        counted = " (counted up to two)" if kind.object_count > 1 else ""
        sliced = f"\n    A sliced target adds {kind.object_count} more: a sliced object exists{counted}."
    randomizations = _bullets([_episodes_text(kind), *_randomizations(kind), *_COMMON_RANDOMIZATIONS])
    description = _paragraph(
        f"**Task Description:** ALFRED's ``{kind.name}``, in a household room of type "
        f"{_rooms(kind)}. The episode's ``TaskParams`` name the classes (ALFRED's "
        f"``pddl_params``); the goal is given in words (``obs['goal']``) with one "
        f"instruction per subgoal (``obs['instructions']``)."
    )
    success = _paragraph(
        f"**Success Conditions:** every goal condition holds (``info['success']``; "
        f"``info['goal_conditions']`` is (s, ts), {total}), objects matched by substring of "
        f"their object id as in ALFRED:"
    )
    return f"""{kind.summary}

{description}

    **Randomizations:**

{randomizations}

{success}

{conditions}{sliced}

    Keyword arguments: as ``AlfredTaskEnv``.
    """


def mixed_env_doc() -> str:
    """The ManiSkill-style docstring of ``VSGM-Mixed-v0``."""
    frequencies = ", ".join(f"{t.name} {t.alfred_frequency}" for t in TASK_TYPES.values())
    types = _bullets([f"``{t.env_id}``: {t.summary}" for t in TASK_TYPES.values()])
    randomizations = _bullets(
        [
            f"the task type: ``reset(seed)`` draws one by ALFRED's training trajectories per type ({frequencies}), "
            f"then one of the split's listed episodes of it; ``options={{'episode': k}}`` indexes the split's whole "
            f"list; ``options={{'sample': True}}`` draws the type uniformly",
            "then as the drawn type's env: the episode, its parameters and floor plan, the objects' placement",
        ]
    )
    return f"""All seven of ALFRED's task types in one env, drawn by ALFRED's training frequencies.

    **Task Description:** the episode's task type's, one of the seven below; the goal is given in
    words (``obs['goal']``) with one instruction per subgoal (``obs['instructions']``).

{types}

    **Randomizations:**

{randomizations}

    **Success Conditions:** those of the episode's type (see its env): ``info['success']`` when every
    goal condition holds.

    Keyword arguments: as ``AlfredTaskEnv``.
    """


def _task_env_class(env_id: str, kind: TaskType | None) -> type[AlfredTaskEnv]:
    """The env id's subclass: ``VSGM-PickPlace-v0`` -> ``PickPlaceEnv``, with its task type and docstring."""
    name = env_id.split("-")[1] + "Env"
    return type(
        name,
        (AlfredTaskEnv,),
        {
            "__module__": __name__,
            "__qualname__": name,
            "__doc__": mixed_env_doc() if kind is None else task_env_doc(kind),
            "task_type": None if kind is None else kind.name,
        },
    )


TASK_ENVS: dict[str, type[AlfredTaskEnv]] = {
    **{kind.env_id: _task_env_class(kind.env_id, kind) for kind in TASK_TYPES.values()},
    MIXED_ENV_ID: _task_env_class(MIXED_ENV_ID, None),
}
"""The env class of every registered task env id (the seven types, then ``VSGM-Mixed-v0``)."""

PickPlaceEnv = TASK_ENVS["VSGM-PickPlace-v0"]
StackPlaceEnv = TASK_ENVS["VSGM-StackPlace-v0"]
PlaceTwoEnv = TASK_ENVS["VSGM-PlaceTwo-v0"]
ExamineEnv = TASK_ENVS["VSGM-Examine-v0"]
HeatPlaceEnv = TASK_ENVS["VSGM-HeatPlace-v0"]
CoolPlaceEnv = TASK_ENVS["VSGM-CoolPlace-v0"]
CleanPlaceEnv = TASK_ENVS["VSGM-CleanPlace-v0"]
MixedEnv = TASK_ENVS[MIXED_ENV_ID]
"""Each class under its own name, where pickle (spawned workers), users and the package's
registration (``vsgm_bench.TASK_ENV_ENTRY_POINTS``) find it."""
