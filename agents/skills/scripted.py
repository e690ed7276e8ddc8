"""Agents of the skill level (``tasks.skills``): ``skill-expert`` and ``skill-random``.

A skill agent's ``act`` returns the index of a skill in ``obs["skills"]``, or None when it has no
skill left to run (EB-ALFRED's empty plan, which ends the episode).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from vsgm_bench.agents.base import ActionLevel, AgentDebug, AgentRequirements, AgentTask, register_agent
from vsgm_bench.envs.actions import Action, NavState
from vsgm_bench.envs.world import WorldObject
from vsgm_bench.tasks.expert import put_lands_in_view, view_for
from vsgm_bench.tasks.skills.env import SkillEnv
from vsgm_bench.tasks.skills.executor import in_closed_receptacle
from vsgm_bench.tasks.skills.names import Skill, Verb, type_name

INTERACTION_VERBS = {
    Action.PickupObject: Verb.PICK_UP,
    Action.OpenObject: Verb.OPEN,
    Action.CloseObject: Verb.CLOSE,
    Action.ToggleObjectOn: Verb.TURN_ON,
    Action.ToggleObjectOff: Verb.TURN_OFF,
    Action.SliceObject: Verb.SLICE,
}
"""The skill of each low-level interaction but PutObject (``put down the object in hand``)."""
BY_INSTANCE = frozenset({Verb.FIND, Verb.OPEN, Verb.CLOSE})
"""The verbs whose target may be an instance name (EB's find, open and close); the others name a type."""
TRANSIENT_FLAGS = frozenset({"visible", "isPickedUp"})
"""Flags that say where an object is seen or held, not its state: two objects of a class that differ
only in these are equivalent for the task."""
TYPE_CHOICES = frozenset({Action.PickupObject, Action.SliceObject})
"""The interactions whose skill names a type, so that the executor chooses the object (EB's nearest):
the expert checks that choice first. A toggle is played as planned (the appliance must be the one
that holds the object)."""
RELOCATION_RADIUS = 2.0
"""How near (metres) to a planned object the objects lie whose ``find`` the expert previews, when a
type's skill would take another object from where the robot stands."""
RELOCATION_CANDIDATES = 6
"""How many of those objects (nearest first) it previews at most, from each pose."""
RELOCATION_FINDS = 2
"""The most ``find`` skills the expert plays in a row to reach such a pose."""


@register_agent("skill-random")
class SkillRandomAgent:
    """Uniform over the episode's skills."""

    requirements = AgentRequirements(frozenset({"skills"}), level=ActionLevel.SKILL)

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)

    def reset(self, task: AgentTask) -> None:
        pass

    def act(self, obs: dict[str, Any]) -> int:
        return int(self.rng.integers(len(obs["skills"])))

    def debug_state(self) -> AgentDebug:
        return AgentDebug()


@register_agent("skill-expert")
class SkillExpertAgent:
    """The listed expert's plan at the skill level (privileged: it reads the skill env).

    It runs the episode's subgoals (``Episode.subgoals``, the planning expert's PDDL plan as ALFRED's
    subgoals) as skills: a GotoLocation is ``find`` of its target; each interaction is its skill,
    preceded by a ``find`` of its target when the target is out of sight (the low-level expert walks
    there too) and, for a put, when the receptacle is not the remembered one. As the low-level
    expert, it takes the object a type's ``pick up`` chose in place of the planned one (the two
    swap their roles in the plan) and skips opening what is open, and a slice of a second whole of
    a type already cut, which EB's names cannot reach (``_slices_of_another``); it closes a
    receptacle over a placed object that a type's pick up would take back (``_closes_over``).

    A pick up or a slice names a type, and the executor acts on the type's best-ranked object
    (``tasks.skills.executor``, EB's ``thor_connector.py`` ``get_obj_id_from_name``), which need not
    be the planned one. Before each, the expert ranks the candidates as the executor will. Where the
    executor's choice is equivalent for the task (same class and state, not yet used by the plan), it
    takes the role: before a slice (the whole's slices swap with it), after a pick up. Where it is
    not (a sibling slice beside the cooled one), the expert plays a route of at most
    ``RELOCATION_FINDS`` finds of nearby objects to a pose from which the planned object is the
    executor's choice, or from which a find of its name walks to it; the poses those finds reach are
    previewed (``tasks.expert.view_for``). Before a put of an object that the plan picks up again,
    it looks ahead (the put on the sim, whose state is then restored): where the object would land
    out of every view, it first plays such a route to a pose whose put lands in view.
    """

    requirements = AgentRequirements(frozenset({"skills"}), privileged=True, level=ActionLevel.SKILL)

    def reset(self, task: AgentTask) -> None:
        if not isinstance(task.env, SkillEnv):
            raise ValueError("the skill expert is privileged: its task must carry the skill env (SkillEnv)")
        self.env = task.env
        self.plan: deque[tuple[Action | None, str]] = deque()
        """(interaction, object id) still to do; None: go to the object (a GotoLocation)."""
        for subgoal in self.env.episode.subgoals:
            if subgoal.kind == "GotoLocation":
                self.plan.append((None, subgoal.target))
            else:
                self.plan.extend(subgoal.interactions)
        self.alias: dict[str, str] = {}
        self.picking: str | None = None
        """The object id the last ``pick up`` was for."""
        self.found: str | None = None
        """The object id of the last ``find`` this agent inserted before an interaction."""
        self.used: set[str] = set()
        """The objects the plan acted on so far (no longer interchangeable with their equals)."""
        self.route: deque[WorldObject] = deque()
        """The objects still to ``find`` on the way to a pose for the next pick up or slice."""
        self.adjusted = False
        """Whether the current plan step already changed course (a swap of roles or a route of
        finds): once per step, so that the expert never goes round in circles."""
        self.closed_over: set[str] = set()
        """The planned objects whose pick up closed a receptacle first (``_closes_over``)."""
        self.skills_run = 0

    def _object(self, object_id: str) -> WorldObject:
        return self.env.world.objects[self.alias.get(object_id, object_id)]

    def _swap(self, planned: str, other: str) -> None:
        """``other`` takes the role of the object ``planned`` stands for, and that one ``other``'s
        role; a whole's slices swap with it, piece by piece."""
        current = self.alias.get(planned, planned)
        role = next((key for key, value in self.alias.items() if value == other), other)
        self.alias[planned] = other
        self.alias[role] = current
        world = self.env.world.objects
        for mine, theirs in zip(world[current].pieces, world[other].pieces, strict=False):
            self._swap(mine, theirs)

    def _take_role(self) -> None:
        """After a pick up that took another object than the planned one, the two swap roles."""
        held, planned = self.env.world.held, self.picking
        self.picking = None
        if held is None or planned is None:
            return
        self.used.add(held)
        if held != self.alias.get(planned, planned):
            self._swap(planned, held)

    def _equivalent(self, obj: WorldObject, planned: WorldObject) -> bool:
        """Whether ``obj`` may take the role of ``planned``: the same class, the same state, not used
        by the plan yet, and neither of them the one instance the goal counts (the task env's
        ``target``: a capability subset's)."""
        world = self.env.world
        if self.env.task_env.target in (obj.object_id, planned.object_id):
            return False

        def state(o: WorldObject) -> tuple:
            flags = frozenset(f for f, on in o.flags.items() if on and f not in TRANSIENT_FLAGS)
            logs = tuple(o.object_id in log for log in (world.heated, world.cooled, world.cleaned))
            return o.cls.name, o.cls.kind, flags, o.temperature, logs

        return obj.object_id not in self.used and state(obj) == state(planned)

    def _choice(self, action: Action, obj: WorldObject, found: WorldObject | None) -> WorldObject | None:
        """The object the executor's pick up or slice (``action``, one of ``TYPE_CHOICES``) of
        ``obj``'s type acts on from the current pose (``SkillExecutor._pick_up``, ``_slice``), with
        ``found`` as the last ``find``'s object; None when there is none."""
        executor, name = self.env.executor, type_name(obj.object_id)
        if action == Action.PickupObject:
            return executor.pick_up_target(name, found)
        return executor.slice_target(name)

    def _find_goes_to(self, obj: WorldObject) -> WorldObject | None:
        """The object a ``find`` of ``obj``'s name goes to (``SkillExecutor._find``: the best-ranked
        one in sight, else the best-ranked one)."""
        executor = self.env.executor
        ranked = executor.ranked(executor.names.name_of(obj.object_id), by_instance=True, visible_first=True)
        return next((o for o in ranked if self.env.sim.sees(o)), ranked[0] if ranked else None)

    def _moves(self, obj: WorldObject) -> list[tuple[WorldObject, NavState]]:
        """The objects near ``obj`` whose ``find`` walks somewhere from the current pose (their name
        is theirs and ranks them first, and none of its objects is in sight), with the pose it walks
        to (``tasks.expert.view_for``, as ``SkillExecutor._find``); nearest first, at most
        ``RELOCATION_CANDIDATES``."""
        sim, world, executor = self.env.sim, self.env.world, self.env.executor
        centre = obj.world_aabb().mean(axis=0)
        nearby = sorted(
            (
                o
                for o in world.active()
                if type_name(o.object_id) != type_name(obj.object_id)
                and o.object_id != world.held
                and not in_closed_receptacle(world, o)
                and o.distance_to(centre) <= RELOCATION_RADIUS
            ),
            key=lambda o: o.distance_to(centre),
        )
        moves = []
        for candidate in nearby:
            ranked = executor.ranked(executor.names.name_of(candidate.object_id), by_instance=True, visible_first=True)
            if not ranked or ranked[0] is not candidate or any(sim.sees(o) for o in ranked):
                continue
            view = view_for(sim, candidate, limit=None)
            if view is not None:
                moves.append((candidate, view))
            if len(moves) == RELOCATION_CANDIDATES:
                break
        return moves

    def _route(
        self, done: Callable[[], list[WorldObject] | None], obj: WorldObject, finds: int
    ) -> list[WorldObject] | None:
        """At most ``finds`` objects near ``obj`` (``_moves``) to ``find`` one after the other, then
        the finds that ``done`` asks for at the pose reached (None from ``done``: not there yet);
        each pose is previewed (privileged). None when no such route exists."""
        sim = self.env.sim
        here = replace(sim.nav)
        for candidate, view in self._moves(obj):
            sim.preview(view)
            rest = done()
            if rest is None and finds > 1:
                rest = self._route(done, obj, finds - 1)
            sim.preview(here)
            if rest is not None:
                return [candidate, *rest]
        return None

    def _find(self, obj: WorldObject) -> Skill:
        return Skill(Verb.FIND, self.env.executor.names.name_of(obj.object_id))

    def _typed(self, action: Action, object_id: str) -> Skill | None:
        """The ``find`` that a pick up or slice of ``object_id`` needs first (None: it is due now).
        A slice swaps roles beforehand with the executor's choice where that is equivalent; a pick
        up takes an equivalent choice and swaps afterwards (``_take_role``)."""
        sim, executor = self.env.sim, self.env.executor
        obj = self._object(object_id)
        choice = self._choice(action, obj, executor.found)
        if action == Action.SliceObject and choice is not None and choice is not obj and not self.adjusted:
            if self._equivalent(choice, obj):
                self.adjusted = True
                self._swap(object_id, choice.object_id)
                obj = choice
        if choice is not None and sim.sees(choice) and (choice is obj or self._equivalent(choice, obj)):
            return None
        if self.found == obj.object_id:
            return None
        self.found = obj.object_id
        if not sim.sees(obj):
            goes_to = self._find_goes_to(obj)
            if goes_to is not None and (goes_to is obj or self._equivalent(goes_to, obj)):
                return self._find(obj)
        self.adjusted = True
        self.route.extend(self._route(lambda: self._acts_on(action, obj), obj, RELOCATION_FINDS) or [obj])
        return self._find(self.route.popleft())

    def _slices_of_another(self, whole: WorldObject) -> bool:
        """Where the plan slices a second whole of a type already cut: EB's names then resolve ``slice
        the <type>`` to a slice (``SkillExecutor.slice_target``), so that slice cannot run. The goal
        counts slices of the class, not of one whole, so ``whole``'s pieces that the plan acts on take
        the roles of the cut whole's pieces that it does not (one for one, none used yet nor the
        goal's one instance), and the step is skipped: True. False where the executor's choice is
        not another whole's piece, or too few pieces are free."""
        world, executor = self.env.world, self.env.executor
        choice = executor.slice_target(type_name(whole.object_id))
        cut_id = executor.names.wholes.get(choice.object_id) if choice is not None else None
        if cut_id is None or cut_id == whole.object_id or not whole.active:
            return False
        cut = world.objects[cut_id]
        planned = list(dict.fromkeys(object_id for _, object_id in self.plan))
        mine = [object_id for object_id in planned if self._object(object_id).object_id in whole.pieces]
        acted_on = {self._object(object_id).object_id for object_id in planned}
        free = [
            piece
            for piece in cut.pieces
            if world.objects[piece].active and piece not in self.used | acted_on and piece != self.env.task_env.target
        ]
        if len(free) < len(mine):
            return False
        for piece, other in zip(mine, free):
            self._swap(piece, other)
        return True

    def _closes_over(self, obj: WorldObject) -> bool:
        """Where the type's ``pick up`` would take back an object the plan already put into an open
        receptacle (the nearest of the type, as EB ranks them: a second slice beside the first one in
        the microwave), the plan closes that receptacle first (an object in a closed one ranks last)
        and opens it again before its next put there: True. Once per planned object; False where the
        choice is not such an object or no later put goes there."""
        world = self.env.world
        choice = self._choice(Action.PickupObject, obj, self.env.executor.found)
        parent = world.objects.get(choice.parent) if choice is not None and choice.parent else None
        if (
            parent is None
            or obj.object_id in self.closed_over
            or choice.object_id not in self.used
            or "openable" not in parent.cls.affordances
            or not parent.flags["isOpen"]
        ):
            return False
        put = next(
            (
                i
                for i, (action, object_id) in enumerate(self.plan)
                if action == Action.PutObject and self._object(object_id) is parent
            ),
            None,
        )
        if put is None:
            return False
        self.closed_over.add(obj.object_id)
        self.plan.insert(put, (Action.OpenObject, parent.object_id))
        self.plan.appendleft((Action.CloseObject, parent.object_id))
        return True

    def _acts_on(self, action: Action, obj: WorldObject) -> list[WorldObject] | None:
        """At the current (previewed) pose, after a ``find`` of something else: the finds still
        needed for the executor's pick up or slice to act on ``obj`` (none: it does now; ``obj``:
        a find of its own name walks to it), or None when neither holds."""
        if self.env.sim.sees(obj) and self._choice(action, obj, None) is obj:
            return []
        return [obj] if self._find_goes_to(obj) is obj else None

    def _put_first(self, receptacle: WorldObject) -> Skill | None:
        """The ``find`` that the put into ``receptacle`` needs first (None: it is due now): of the
        receptacle when it is not the remembered one; of a route's first object when the held
        object, which the plan picks up again, would land out of every view from here."""
        if self.env.executor.receptacle is not receptacle:
            if self.found == receptacle.object_id:
                return None
            self.found = receptacle.object_id
            return self._find(receptacle)
        if self.adjusted or not self._picked_again() or put_lands_in_view(self.env.sim, receptacle):
            return None
        self.adjusted = True

        def lands_in_view() -> list[WorldObject] | None:
            seen = self.env.sim.sees(receptacle) and put_lands_in_view(self.env.sim, receptacle)
            return [receptacle] if seen else None

        route = self._route(lands_in_view, receptacle, RELOCATION_FINDS)
        if route is None:
            return None
        self.route.extend(route[1:])
        return self._find(route[0])

    def _picked_again(self) -> bool:
        """Whether a later step of the plan picks up the held object."""
        held = self.env.world.held
        return held is not None and any(
            action == Action.PickupObject and self._object(object_id).object_id == held
            for action, object_id in list(self.plan)[1:]
        )

    def _next_skill(self) -> Skill | None:
        env = self.env
        while self.plan:
            action, object_id = self.plan[0]
            obj = self._object(object_id)
            if action is None:
                self.plan.popleft()
                return self._find(obj)
            if action == Action.OpenObject and obj.flags["isOpen"]:
                self.plan.popleft()
                continue
            verb = Verb.PUT_DOWN if action == Action.PutObject else INTERACTION_VERBS[action]
            if self.route:
                return self._find(self.route.popleft())
            if action == Action.PutObject:
                first = self._put_first(obj)
                if first is not None:
                    return first
            elif action not in TYPE_CHOICES:
                if not env.sim.sees(obj) and self.found != obj.object_id:
                    self.found = obj.object_id
                    return self._find(obj)
            elif action == Action.SliceObject and self._slices_of_another(obj):
                self.plan.popleft()
                continue
            elif action == Action.PickupObject and self._closes_over(obj):
                continue
            else:
                first = self._typed(action, object_id)
                if first is not None:
                    return first
                obj = self._object(object_id)
            self.plan.popleft()
            self.found = None
            self.adjusted = False
            if action == Action.PutObject:
                return Skill(Verb.PUT_DOWN)
            self.used.add(obj.object_id)
            if action == Action.PickupObject:
                self.picking = object_id
            name = env.executor.names.name_of(obj.object_id) if verb in BY_INSTANCE else type_name(obj.object_id)
            return Skill(verb, name)
        return None

    def act(self, obs: dict[str, Any]) -> int | None:
        self._take_role()
        skill = self._next_skill()
        if skill is None:
            return None
        if skill.text not in obs["skills"]:
            raise ValueError(f"the episode's skill list lacks {skill.text!r}, a skill of the expert's plan")
        self.skills_run += 1
        return obs["skills"].index(skill.text)

    def debug_state(self) -> AgentDebug:
        return AgentDebug(expert_step=self.skills_run)
