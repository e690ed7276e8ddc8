"""The planning expert: PDDL plan -> ALFRED subgoals -> low-level actions with interaction masks.

``ExpertRunner.run`` plans an episode with Fast Downward (``tasks.planner``), turns the high-level
plan into ALFRED's subgoals (GotoLocation, PickupObject, PutObject, HeatObject, CoolObject,
CleanObject, SliceObject, ToggleObject; Open/Close steps join the neighbouring subgoal as in
ALFRED's data), and executes them through the environment's real actions:

* GotoLocation: A* on the grid to the nearest pose from which the next subgoal's target is seen
  within reach (checked with a privileged preview render), then LookUp/LookDown to its horizon;
* interactions: the mask is the target's instance segment in the current frame (``expert_mask``);
* HeatObject / CoolObject / CleanObject expand to ALFRED's most frequent low-level sequences
  (open, put, close, switch on/off, open, pick up, close; faucet on/off for cleaning).

The recorded trajectory (actions + masks, subgoal index per action) is the reference for path
length weighting and for behaviour cloning, and replays exactly from the same seed.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from vsgm_bench.envs.actions import HORIZON_STEP, Action, NavState
from vsgm_bench.envs.world import WorldObject
from vsgm_bench.tasks.definitions import TaskParams, goal_satisfied
from vsgm_bench.tasks.navigation import path_lengths, shortest_path
from vsgm_bench.tasks.planner import HighLevelAction, plan_episode

if TYPE_CHECKING:
    from vsgm_bench.envs.household import HouseholdSimEnv

EXPANSIONS = {
    "HeatObject": [
        (Action.OpenObject, "m"),
        (Action.PutObject, "m"),
        (Action.CloseObject, "m"),
        (Action.ToggleObjectOn, "m"),
        (Action.ToggleObjectOff, "m"),
        (Action.OpenObject, "m"),
        (Action.PickupObject, "o"),
        (Action.CloseObject, "m"),
    ],
    "CoolObject": [
        (Action.OpenObject, "m"),
        (Action.PutObject, "m"),
        (Action.CloseObject, "m"),
        (Action.OpenObject, "m"),
        (Action.PickupObject, "o"),
        (Action.CloseObject, "m"),
    ],
    "CleanObject": [
        (Action.PutObject, "m"),
        (Action.ToggleObjectOn, "faucet"),
        (Action.ToggleObjectOff, "faucet"),
        (Action.PickupObject, "o"),
    ],
}
"""ALFRED's most frequent low-level expansion of each state-change subgoal."""

MAX_VIEW_CANDIDATES = 12
"""Nearest candidate views the expert previews (renders) before it gives up on seeing an object."""


class ExpertFailed(RuntimeError):
    """The expert could not execute its plan (the episode is not solvable as sampled)."""


@dataclass(frozen=True)
class Subgoal:
    """One ALFRED subgoal: its type, its target objects, and the low-level interactions it expands to.

    A listed episode holds its subgoals as these (``Episode.subgoals``); on disk they are the dicts
    of ``to_dict``.
    """

    kind: str
    """ALFRED's subgoal type: GotoLocation, PickupObject, PutObject, HeatObject, CoolObject,
    CleanObject, SliceObject or ToggleObject."""
    target: str
    """Object id the subgoal is about (GotoLocation: what it goes to look at)."""
    receptacle: str | None = None
    """Object id of the receptacle it takes from or puts into (the appliance of Heat/Cool/Clean)."""
    interactions: tuple[tuple[Action, str], ...] = ()
    """The low-level interactions it expands to: (action, object id), in order."""
    goal_pose: NavState | None = None
    """GotoLocation: the grid pose the expert reached (ALFRED's subgoal evaluation compares to it)."""

    def to_dict(self) -> dict[str, Any]:
        pose = (
            None
            if self.goal_pose is None
            else [self.goal_pose.i, self.goal_pose.j, self.goal_pose.heading, self.goal_pose.horizon]
        )
        return {
            "kind": self.kind,
            "target": self.target,
            "receptacle": self.receptacle,
            "interactions": [[int(a), t] for a, t in self.interactions],
            "goal_pose": pose,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Subgoal:
        pose = data["goal_pose"]
        return cls(
            kind=data["kind"],
            target=data["target"],
            receptacle=data["receptacle"],
            interactions=tuple((Action(a), t) for a, t in data["interactions"]),
            goal_pose=None if pose is None else NavState(*pose),
        )


def expert_mask(sim: HouseholdSimEnv, object_id: str) -> np.ndarray:
    """The privileged interaction mask of an object: its instance segment in the sim's last frame
    (what the expert, its replays and the listed expert actions act with).

    Args:
        sim: the household sim (``HouseholdSimEnv``) the object lives in.
        object_id: the object's id in ``sim.world``.
    """
    return sim.instance_segmentation() == sim.world.objects[object_id].instance_id


def _views_nearest_first(sim: HouseholdSimEnv, obj: WorldObject) -> list[NavState]:
    """``obj``'s candidate views that a grid path reaches, nearest first (by grid moves on the
    shortest path, ``path_lengths``, then LookUp/LookDown steps)."""
    here = sim.nav
    steps = path_lengths(sim.layout, (here.i, here.j, here.heading))
    scored = []
    for view in sim.candidate_views(obj):
        moves = steps.get((view.i, view.j, view.heading))
        if moves is not None:
            scored.append((moves + abs(view.horizon - here.horizon) / HORIZON_STEP, view))
    scored.sort(key=lambda item: item[0])
    return [view for _, view in scored]


def view_for(sim: HouseholdSimEnv, obj: WorldObject, limit: int | None = MAX_VIEW_CANDIDATES) -> NavState | None:
    """The nearest (by grid moves, then LookUp/LookDown steps) grid pose from which ``obj`` is seen
    within reach: the ``limit`` nearest candidate views (all when None) are previewed (privileged
    renders), and the robot is back at its pose afterwards. None when none of them sees it."""
    return _first_view(sim, _views_nearest_first(sim, obj)[:limit], lambda: sim.sees(obj))


def _first_view(sim: HouseholdSimEnv, views: list[NavState], holds: Callable[[], bool]) -> NavState | None:
    """The first of ``views`` at which ``holds()`` is true, each previewed in turn; the robot is back
    at its pose afterwards."""
    here = sim.nav
    original = NavState(here.i, here.j, here.heading, here.horizon)
    found = None
    for view in views:
        sim.preview(view)
        if holds():
            found = view
            break
    sim.preview(original)
    return found


def put_lands_in_view(sim: HouseholdSimEnv, receptacle: WorldObject) -> bool:
    """Whether the held object, put into ``receptacle`` from the current pose, is then seen from
    here or from some grid pose (``view_for``), so that it can be picked up again. A privileged look
    ahead: the put runs on the sim and its state is restored after (``get_state_dict`` /
    ``set_state_dict``); a put that fails counts as in view (the caller's own put reports it)."""
    held = sim.world.objects[sim.world.held]
    saved = sim.get_state_dict()
    sim.step({"action": int(Action.PutObject), "mask": expert_mask(sim, receptacle.object_id)})
    seen = not sim.last_result.success or sim.sees(held) or view_for(sim, held, limit=None) is not None
    sim.set_state_dict(saved)
    return seen


def put_view(sim: HouseholdSimEnv, receptacle: WorldObject) -> NavState | None:
    """The nearest grid pose that sees ``receptacle`` and from which a put of the held object into it
    lands in view (``put_lands_in_view``); None when there is none. Previews and look-aheads only:
    the robot is back at its pose and the world in its state afterwards."""
    return _first_view(
        sim, _views_nearest_first(sim, receptacle), lambda: sim.sees(receptacle) and put_lands_in_view(sim, receptacle)
    )


def moves_to(sim: HouseholdSimEnv, view: NavState) -> list[Action]:
    """The low-level actions from the robot's pose to ``view``: A* on the grid (MoveAhead, RotateLeft,
    RotateRight), then LookUp/LookDown to its horizon. ValueError when no grid path leads there."""
    here = sim.nav
    path = shortest_path(sim.layout, (here.i, here.j, here.heading), (view.i, view.j, view.heading))
    if path is None:
        raise ValueError(f"no grid path from {here} to {view}")
    look = Action.LookDown if here.horizon < view.horizon else Action.LookUp
    return path + [look] * round(abs(view.horizon - here.horizon) / HORIZON_STEP)


@dataclass
class ExpertStep:
    """One low-level action the expert took."""

    action: Action
    high_idx: int
    """Index of the subgoal the action belongs to."""
    target: str | None = None
    """Object id the interaction acted on (None for moves)."""
    mask: np.ndarray | None = None
    """The interaction mask it acted with (``expert_mask``)."""


@dataclass
class ExpertTrajectory:
    """What ``ExpertRunner.run`` did: the plan, its subgoals, the low-level steps and the outcome."""

    params: TaskParams
    high_level: list[HighLevelAction]
    subgoals: list[Subgoal]
    """The executed subgoals, each GotoLocation with the pose the expert reached."""
    steps: list[ExpertStep]
    success: bool
    """Whether the goal conditions all hold at the end."""

    @property
    def length(self) -> int:
        """ALFRED's L*: the number of low-level actions (Stop not counted)."""
        return len(self.steps)


def merge_gotos(plan: list[HighLevelAction]) -> list[HighLevelAction]:
    """Drops a GotoLocation directly followed by another (ALFRED's planner handler does the same)."""
    return [
        a
        for k, a in enumerate(plan)
        if not (a.name == "GotoLocation" and k + 1 < len(plan) and plan[k + 1].name == "GotoLocation")
    ]


def _primary(action: HighLevelAction) -> str:
    """The object an action is about (what the robot must look at)."""
    index = {
        "OpenObject": 1,
        "CloseObject": 1,
        "PickupObject": 1,
        "PutObject": 2,
        "ToggleObject": 1,
        "SliceObject": 1,
    }.get(action.name, -1)
    return action.args[index]


def to_subgoals(plan: list[HighLevelAction], faucets: dict[str, str]) -> list[Subgoal]:
    """ALFRED subgoals from a high-level plan; Open joins the next subgoal, Close the previous one."""
    plan = merge_gotos(plan)
    subgoals: list[Subgoal] = []
    pending: tuple[tuple[Action, str], ...] = ()
    for k, action in enumerate(plan):
        args = action.args
        if action.name == "OpenObject":
            pending += ((Action.OpenObject, args[1]),)
            continue
        if action.name == "CloseObject":
            close = ((Action.CloseObject, args[1]),)
            if subgoals:
                subgoals[-1] = replace(subgoals[-1], interactions=subgoals[-1].interactions + close)
            else:
                pending += close
            continue
        if action.name == "GotoLocation":
            following = next((a for a in plan[k + 1 :] if a.name != "GotoLocation"), None)
            if following is None:
                continue
            subgoals.append(Subgoal("GotoLocation", _primary(following)))
            continue
        if action.name == "PickupObject":
            subgoal = Subgoal("PickupObject", args[1], args[2], ((Action.PickupObject, args[1]),))
        elif action.name == "PutObject":
            subgoal = Subgoal("PutObject", args[1], args[2], ((Action.PutObject, args[2]),))
        elif action.name == "ToggleObject":
            subgoal = Subgoal("ToggleObject", args[1], None, ((Action.ToggleObjectOn, args[1]),))
        elif action.name == "SliceObject":
            subgoal = Subgoal("SliceObject", args[1], args[2], ((Action.SliceObject, args[1]),))
        else:
            roles = {"o": args[1], "m": args[2], "faucet": faucets.get(args[2], "")}
            subgoal = Subgoal(action.name, args[1], args[2], tuple((a, roles[r]) for a, r in EXPANSIONS[action.name]))
        subgoals.append(replace(subgoal, interactions=pending + subgoal.interactions))
        pending = ()
    return subgoals


class ExpertRunner:
    """Executes an expert plan in a ``VSGM-Household-v0`` env through its real actions (episode
    generation, ``tasks.episodes.solve_episode``). A GotoLocation's moves but its last go to the
    sim without a frame (``goto``), past ``env.step``: a task env's per-step bookkeeping would miss
    them, so replays of the listed actions, not this runner, drive task envs."""

    def __init__(self, env):
        self.env = env
        self.sim = env.sim
        self.steps: list[ExpertStep] = []
        self.alias: dict[str, str] = {}

    # ------------------------------------------------------------------ planning
    def plan(self, params: TaskParams) -> tuple[list[HighLevelAction], list[Subgoal]]:
        world = self.sim.world
        start = (self.sim.nav.i, self.sim.nav.j)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            high_level = plan_episode(world, self.sim.layout, params, start)
        faucets = {o.host: o.object_id for o in world.active() if o.cls.name == "Faucet" and o.host}
        return high_level, to_subgoals(high_level, faucets)

    # ------------------------------------------------------------------ execution
    def _step(self, action: Action, high_idx: int, target: WorldObject | None = None):
        mask = None if target is None else expert_mask(self.sim, target.object_id)
        info = self.env.step({"action": int(action), "mask": mask})[-1]
        self.steps.append(ExpertStep(action, high_idx, None if target is None else target.object_id, mask))
        return info

    def _object(self, object_id: str) -> WorldObject:
        return self.sim.world.objects[self.alias.get(object_id, object_id)]

    def _visible_sibling(self, obj: WorldObject) -> WorldObject:
        """A slice the plan named may be hidden behind its siblings: any visible piece will do."""
        if obj.cls.kind != "slice" or self.sim.sees(obj):
            return obj
        parent_id = obj.object_id.rsplit("|", 1)[0]
        for piece_id in self.sim.world.objects[parent_id].pieces:
            piece = self.sim.world.objects[piece_id]
            if piece.active and self.sim.sees(piece):
                return piece
        return obj

    def goto(self, obj: WorldObject, high_idx: int) -> NavState:
        """Walks to the nearest view of ``obj`` (``view_for``). Only the frame at the end is looked
        at, so the moves before the last are taken without rendering theirs
        (``HouseholdSimEnv.step_without_frame``: the same world, a frame less per move)."""
        view = view_for(self.sim, obj)
        if view is None:
            raise ExpertFailed(f"no pose sees {obj.object_id}")
        moves = moves_to(self.sim, view)
        for k, action in enumerate(moves):
            if k < len(moves) - 1:
                self.sim.step_without_frame(action)
                self.steps.append(ExpertStep(action, high_idx))
            else:
                self._step(action, high_idx)
            if not self.sim.last_result.success:
                raise ExpertFailed(f"navigation failed: {self.sim.last_result.error}")
        return view

    def interact(self, action: Action, object_id: str, high_idx: int) -> None:
        obj = self._visible_sibling(self._object(object_id))
        if obj.object_id != object_id:
            self.alias[object_id] = obj.object_id
        if not self.sim.sees(obj):
            self.goto(obj, high_idx)  # e.g. a mug that only shows once its cabinet is open
            obj = self._visible_sibling(obj)
        if not self.sim.sees(obj):
            raise ExpertFailed(f"{action.name}: {obj.object_id} is not in view")
        if action == Action.OpenObject and obj.flags["isOpen"]:
            return
        info = self._step(action, high_idx, obj)
        if not info["last_action_success"]:
            raise ExpertFailed(f"{action.name} {obj.object_id}: {info['error']}")

    def execute(self, subgoals: list[Subgoal]) -> list[Subgoal]:
        """Executes the subgoals in order; returns them with each GotoLocation's reached pose."""
        executed = []
        for high_idx, subgoal in enumerate(subgoals):
            if subgoal.kind == "GotoLocation":
                executed.append(replace(subgoal, goal_pose=self.goto(self._object(subgoal.target), high_idx)))
                continue
            for action, object_id in subgoal.interactions:
                self.interact(action, object_id, high_idx)
            executed.append(subgoal)
        return executed

    def run(self, params: TaskParams) -> ExpertTrajectory:
        """Plans and executes the episode from the env's current state (call right after reset)."""
        high_level, subgoals = self.plan(params)
        executed = self.execute(subgoals)
        return ExpertTrajectory(params, high_level, executed, self.steps, goal_satisfied(self.sim.world, params))
