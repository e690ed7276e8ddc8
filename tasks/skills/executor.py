"""One EB-ALFRED skill as the low-level actions it stands for, with EB-ALFRED's feedback.

``SkillExecutor.run`` resolves the skill's target as EmbodiedBench's ThorConnector does
(``embodiedbench/envs/eb_alfred/thor_connector.py``: an instance name is that object; a type is its
nearest object, one inside a closed receptacle last, visible ones first for find and pick up,
slices first once something was sliced) and acts through the task env's ``step``:

* ``find a X``: the planning expert's navigation (``tasks.expert.view_for`` / ``moves_to``): A* to
  the nearest pose that sees X within reach (the closed receptacle X is in, when it is in one),
  then LookUp/LookDown to its horizon, or no move when X is in sight already. It previews every
  candidate pose, where the expert gives up after the nearest 12, and when none sees the
  best-ranked X it tries the next (a slice hidden by its siblings). X becomes the remembered
  receptacle of ``put down``;
* ``pick up the X``: the object the last ``find`` went to, when it is an X in sight (EB's find
  teleports next to its object, whose pick up then takes the nearest X), else the type's best;
* every other skill: one interaction whose mask is the target's instance segment in the current
  frame (``tasks.expert.expert_mask``: privileged, as EB's simulator connector is); the target must
  be seen within reach.

A skill succeeds when its message is empty (EB's rule); its message is EB's for that failure.
Before every skill but ``put down`` and ``open`` the remembered receptacle is forgotten (EB's
``cur_receptacle``).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from vsgm_bench.envs.actions import Action, NavState
from vsgm_bench.envs.world import HouseholdWorld, WorldObject
from vsgm_bench.tasks.expert import expert_mask, moves_to, view_for
from vsgm_bench.tasks.skills.names import InstanceNames, Skill, Verb, type_name

CLOSED_PENALTY = 100000.0
"""EB's ranking penalty of an object in a closed receptacle (``get_obj_id_from_name``)."""
BUSY_BURNER_PENALTY = 10000.0
"""EB's ranking penalty of a stove burner that holds something."""
UNSEEN_PENALTY = 1000.0
"""EB's ranking penalty of an object out of sight, where visible ones come first (find, pick up)."""
SLICE_BONUS = 100.0
"""EB's ranking bonus of a slice once a slice skill was run."""
FORCED_DROP_PUTS = 3
"""EB drops the held object when a put into the same receptacle fails for the third time or later."""

SUCCESS_FEEDBACK = "Last action executed successfully."
"""EB-ALFRED's feedback after a skill that succeeded (``EBAlfEnv.get_env_feedback``)."""
INVALID_FEEDBACK = "Last action is invalid. {reason}"
"""EB-ALFRED's feedback after a skill that failed, with its reason."""


LowLevelObserver = Callable[[dict[str, Any], dict[str, Any], dict[str, Any]], None]
"""Sees each low-level action a skill executes: (the task env's observation after it, the action
``{"action", "mask"}``, the step's info)."""


@dataclass(frozen=True)
class SkillOutcome:
    """What one skill did."""

    reason: str
    """EB's message: empty when the skill succeeded, else why it failed."""
    low_level_steps: int
    """The low-level actions it executed."""

    @property
    def success(self) -> bool:
        return not self.reason

    @property
    def feedback(self) -> str:
        """EB-ALFRED's feedback text."""
        return SUCCESS_FEEDBACK if self.success else INVALID_FEEDBACK.format(reason=self.reason)


def in_closed_receptacle(world: HouseholdWorld, obj: WorldObject) -> bool:
    """Whether ``obj`` is in an openable receptacle that is closed."""
    parent = world.objects.get(obj.parent) if obj.parent else None
    return parent is not None and "openable" in parent.cls.affordances and not parent.flags["isOpen"]


class SkillExecutor:
    """Runs skills in one episode of a task env (``tasks.env.AlfredTaskEnv``, unwrapped).

    Args:
        task_env: the task env, reset to the episode.
        names: the episode's instance names (``names.InstanceNames``).
    """

    def __init__(self, task_env, names: InstanceNames):
        self.task_env = task_env
        self.sim = task_env.sim
        self.world = task_env.world
        self.names = names
        self.receptacle: WorldObject | None = None
        """The receptacle ``put down`` puts into: the last ``find``'s target (EB's ``cur_receptacle``)."""
        self.found: WorldObject | None = None
        """What the last ``find`` went to: ``pick up`` takes it before the type's others, as EB's find
        teleports next to its object and pick up takes the nearest."""
        self.sliced = False
        """Whether a slice skill ran (EB then prefers slices)."""
        self.puts: Counter[str] = Counter()
        """``put down`` attempts per receptacle (EB's ``put_count_dict``, here per episode)."""
        self.steps = 0
        """Low-level actions of the skill being run."""
        self.last_obs = None
        """The task env's observation after its last low-level action (None before any)."""
        self.observer: LowLevelObserver | None = None
        """Called after each low-level action (a replay's recorder)."""

    def run(self, skill: Skill) -> SkillOutcome:
        """Executes ``skill``; its outcome with EB's message."""
        if skill.verb not in (Verb.PUT_DOWN, Verb.OPEN):
            self.receptacle = None
        self.steps = 0
        handlers: dict[Verb, Callable[[str | None], str]] = {
            Verb.FIND: self._find,
            Verb.PICK_UP: self._pick_up,
            Verb.PUT_DOWN: self._put_down,
            Verb.DROP: self._drop,
            Verb.OPEN: self._open,
            Verb.CLOSE: self._close,
            Verb.TURN_ON: self._turn_on,
            Verb.TURN_OFF: self._turn_off,
            Verb.SLICE: self._slice,
        }
        reason = handlers[skill.verb](skill.target)
        return SkillOutcome(reason, self.steps)

    # ------------------------------------------------------------------ the world as the skill sees it
    def act(self, action: Action, target: WorldObject | None = None) -> bool:
        """One low-level action (an interaction with ``target``'s segment as mask); its success."""
        mask = None if target is None else expert_mask(self.sim, target.object_id)
        command = {"action": int(action), "mask": mask}
        obs, _, _, _, info = self.task_env.step(command)
        self.steps += 1
        self.last_obs = obs
        if self.observer is not None:
            self.observer(obs, command, info)
        return bool(info["last_action_success"])

    def walk(self, view: NavState) -> bool:
        """The low-level moves to ``view`` (``tasks.expert.moves_to``); whether each succeeded."""
        return all(self.act(move) for move in moves_to(self.sim, view))

    def _rank(self, obj: WorldObject, visible_first: bool, prefer_slices: bool | None = None) -> float:
        """EB's ranking of a candidate: its distance from the camera plus penalties (slices first
        once a slice skill ran, or as ``prefer_slices`` says)."""
        score = obj.distance_to(self.sim.agent.camera_pose().p)
        if in_closed_receptacle(self.world, obj):
            score += CLOSED_PENALTY
        if obj.cls.name == "StoveBurner" and self.world.contents(obj.object_id):
            score += BUSY_BURNER_PENALTY
        if visible_first and not self.sim.sees(obj):
            score += UNSEEN_PENALTY
        if (self.sliced if prefer_slices is None else prefer_slices) and obj.cls.kind == "slice":
            score -= SLICE_BONUS
        return score

    def ranked(
        self,
        name: str,
        by_instance: bool,
        visible_first: bool = False,
        accept: Callable[[WorldObject], bool] = lambda obj: True,
        prefer_slices: bool | None = None,
    ) -> list[WorldObject]:
        """The objects a skill's target name may stand for, best first (EB's ranking). ``by_instance``:
        an instance name is that object (a sliced one: its slices), as in EB's find, open and close."""
        if by_instance and name in self.names.objects:
            obj = self.world.objects[self.names.objects[name]]
            ids = [obj.object_id] if obj.active else list(obj.pieces)
            candidates = [self.world.objects[i] for i in ids]
        else:
            candidates = [o for o in self.world.active() if type_name(o.object_id).lower() == name.lower()]
        candidates = [o for o in candidates if o.active and o.object_id != self.world.held and accept(o)]
        return sorted(candidates, key=lambda obj: self._rank(obj, visible_first, prefer_slices))

    def _resolve(self, name: str, by_instance: bool, **kwargs) -> WorldObject | None:
        """The object a skill's target name stands for (the best of ``ranked``), None when there is none."""
        ranked = self.ranked(name, by_instance, **kwargs)
        return ranked[0] if ranked else None

    def pick_up_target(self, name: str, found: WorldObject | None) -> WorldObject | None:
        """The object ``pick up the <name>`` acts on now, ``found`` being the last find's object:
        that one when it is one of the type's in sight, else the type's best (visible first); None
        when the type has none. The skill expert asks it to plan ahead."""
        ranked = self.ranked(name, by_instance=False, visible_first=True, accept=lambda o: o.cls.pickupable)
        if not ranked:
            return None
        return next((o for o in ranked if o is found and self.sim.sees(o)), ranked[0])

    def slice_target(self, name: str) -> WorldObject | None:
        """The object ``slice the <name>`` acts on now (ranked as after a slice skill, which prefers
        slices); None when the type has none."""
        ranked = self.ranked(name, by_instance=False, prefer_slices=True)
        return ranked[0] if ranked else None

    def _name(self, obj: WorldObject) -> str:
        return self.names.name_of(obj.object_id)

    def _held(self) -> WorldObject | None:
        return self.world.objects[self.world.held] if self.world.held else None

    # ------------------------------------------------------------------ the skills
    def _find(self, name: str) -> str:
        """Walks to the best-ranked object of the name that some pose sees (the next ones when no
        pose sees it: a slice hidden by its siblings), or to the closed receptacle it is in; stays
        where it is when that is in sight already."""
        ranked = self.ranked(name, by_instance=True, visible_first=True)
        if not ranked:
            return (
                f"Cannot find {name}. This object may not exist in this scene. Try to explore other instances instead."
            )
        self.receptacle = ranked[0]
        for obj in ranked:
            sight = obj
            while in_closed_receptacle(self.world, sight):
                sight = self.world.objects[sight.parent]
            if self.sim.sees(sight):
                self.receptacle = self.found = obj
                return ""
            view = view_for(self.sim, sight, limit=None)
            if view is not None:
                self.receptacle = self.found = obj
                return "" if self.walk(view) else f"Cannot move to {name}"
        return f"Cannot move to {name}"

    def _pick_up(self, name: str) -> str:
        obj = self.pick_up_target(name, self.found)
        if obj is None:
            return f"Cannot find {name} to pick up. Find the object before picking up it"
        if not self.sim.sees(obj) and obj.parent is not None:
            parent = self._name(self.world.objects[obj.parent])
            return f"{name} is not visible because it is in {parent}. Go there to pick the object instead."
        held = self._held()
        if held is not None:
            return f"Robot is currently holding {held.cls.name}"
        if not self.sim.sees(obj) or not self.act(Action.PickupObject, obj):
            return "Robot is not holding any object"
        return ""

    def _put_down(self, _: None) -> str:
        if self._held() is None:
            return "Robot is not holding any object"
        receptacle = self.receptacle
        if receptacle is None:
            return self._drop(None)
        self.puts[receptacle.object_id] += 1
        name = self._name(receptacle)
        if not receptacle.active:
            reason = (
                f"Putting the object on {name} failed. First check whether the receptacle is open or not. "
                f"Also try other instances of the receptacle"
            )
        elif self.sim.sees(receptacle) and self.act(Action.PutObject, receptacle):
            return ""
        else:
            reason = (
                f"Putting the object on {name} failed. First check the receptacle is open or not. "
                f"Also try other instances of the receptacle"
            )
        if self.puts[receptacle.object_id] >= FORCED_DROP_PUTS:
            self._drop(None)
            reason += ". The robot dropped the object instead."
        return reason

    def _drop(self, _: None) -> str:
        """The world has no floor to drop onto (nor ALFRED's actions a drop): the held object is put
        on the nearest receptacle in sight that takes it."""
        held = self._held()
        if held is None:
            return "Robot is not holding any object"
        camera = self.sim.agent.camera_pose().p
        places = sorted(
            (
                o
                for o in self.world.active()
                if o.cls.can_hold(held.cls.name)
                and not o.flags["isPickedUp"]
                and not ("openable" in o.cls.affordances and not o.flags["isOpen"])
                and self.sim.sees(o)
            ),
            key=lambda o: o.distance_to(camera),
        )
        for place in places:
            if self.act(Action.PutObject, place):
                return ""
        return "Drop action failed"

    def _open(self, name: str) -> str:
        obj = self._resolve(name, by_instance=True)
        if obj is None:
            return f"Cannot find {name} to open. Find the object before opening it"
        if "openable" in obj.cls.affordances and obj.flags["isOpen"]:
            return f"Open action failed. The {name} is already open"
        if not self.sim.sees(obj) or not self.act(Action.OpenObject, obj):
            return "Open action failed."
        return ""

    def _close(self, name: str) -> str:
        obj = self._resolve(name, by_instance=True)
        if obj is None:
            return f"Cannot find {name} to close"
        if self.sim.sees(obj) and self.act(Action.CloseObject, obj):
            return ""
        if "openable" in obj.cls.affordances and not obj.flags["isOpen"]:
            return f"Close action failed. The {name} is already closed"
        return "Close action failed"

    def _toggle(self, name: str, on: bool) -> str:
        words = "turn on" if on else "turn off"
        obj = self._resolve(name, by_instance=False, accept=lambda o: "toggleable" in o.cls.affordances)
        if obj is None:
            return f"Cannot find {name} to {words}"
        action = Action.ToggleObjectOn if on else Action.ToggleObjectOff
        if not self.sim.sees(obj) or not self.act(action, obj):
            return f"{words.capitalize()} action failed"
        return ""

    def _turn_on(self, name: str) -> str:
        return self._toggle(name, on=True)

    def _turn_off(self, name: str) -> str:
        return self._toggle(name, on=False)

    def _slice(self, name: str) -> str:
        self.sliced = True
        obj = self.slice_target(name)
        if obj is None:
            return f"Cannot find {name} to slice"
        if not self.sim.sees(obj) or not self.act(Action.SliceObject, obj):
            return "Slice action failed"
        return ""
