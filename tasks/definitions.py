"""ALFRED's seven task types, one declarative ``TaskType`` each, and their goal conditions.

``TASK_TYPES`` is the one home of everything the benchmark knows about a type: its env id and
rooms, ALFRED's frequencies, its goal conditions, the sampler's constraints, the planner's PDDL
goal, the goal-description templates and the text of its env's docstring. The sampler
(``tasks.sampler``), the planner (``tasks.planner``), the language (``tasks.language``) and the
task envs (``tasks.env``) read these fields; none of them dispatches on a type's name.

``goal_conditions_met(world, params) -> (s, ts)`` follows ALFRED's ``env/tasks.py`` exactly,
quirks included: objects are matched by *substring of their object id* (``"Knife"`` also matches a
ButterKnife, ``"Apple"`` matches ``Apple|1|AppleSliced_2``), "in a receptacle" means being one of
the receptacle's direct contents (AI2-THOR's ``receptacleObjectIds``), a sliced target adds one
condition (two for the two-object task) met by a slice of the target class existing (two slices for
two objects; a slice of another class meets none), and heated / cooled / cleaned are the world's
ThorEnv-style sets (microwave switched on with the object inside, fridge closed with it inside,
faucet switched on with it in the basin).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, replace
from functools import partial
from typing import TYPE_CHECKING

from unified_planning.model import FNode, Object
from unified_planning.shortcuts import And, Equals, Exists, Not, Variable

from vsgm_bench.envs.actions import INTERACTION_DISTANCE
from vsgm_bench.envs.floor_plans import ROOM_NUMBERS
from vsgm_bench.envs.world import HouseholdWorld, WorldObject

if TYPE_CHECKING:
    from vsgm_bench.tasks.planner import PddlDomain


@dataclass(frozen=True)
class TaskParams:
    """ALFRED's ``pddl_params`` of one episode."""

    task_type: str
    object_target: str
    parent_target: str | None = None
    toggle_target: str | None = None
    mrecep_target: str | None = None
    object_sliced: bool = False

    @property
    def object_class(self) -> str:
        """The class the goal is about: ``AppleSliced`` when sliced (ALFRED's ``get_targets``)."""
        return self.object_target + ("Sliced" if self.object_sliced else "")

    def to_dict(self) -> dict:
        return asdict(self)


GoalConditions = Callable[[HouseholdWorld, TaskParams], tuple[int, int]]
"""A type's own goal conditions ``(satisfied, total)``, without the sliced ones."""

PlannerGoal = Callable[["PddlDomain", TaskParams, Mapping[str, Object]], FNode]
"""A type's PDDL goal over classes (ALFRED's ``goal_library``): the planner's domain, the episode's
parameters and the PDDL object of each class name -> a unified-planning formula."""


# ---------------------------------------------------------------------------------------------- goal conditions


def _named(name: str, object_id: str) -> bool:
    """ALFRED's match of a name to an object: a substring of its id. A ``name`` with a ``|`` is one
    object's id (``goal_conditions_met``'s ``instance``): that object and its pieces
    (``Apple|1|AppleSliced_2``)."""
    if "|" in name:
        return object_id == name or object_id.startswith(f"{name}|")
    return name in object_id


def _with(world: HouseholdWorld, name: str, prop: Callable[[WorldObject], bool]) -> list[WorldObject]:
    """ALFRED's ``get_objects_with_name_and_prop``: the name matched (``_named``), and a property."""
    return [o for o in world.active() if _named(name, o.object_id) and prop(o)]


def _pickupable(o: WorldObject) -> bool:
    return o.cls.pickupable


def _receptacle(o: WorldObject) -> bool:
    return o.cls.receptacle is not None


def _inside(obj: WorldObject, receptacle: WorldObject) -> bool:
    return obj.parent == receptacle.object_id


def _sliced_conditions(world: HouseholdWorld, params: TaskParams, weight: int) -> tuple[int, int]:
    """ALFRED's extra conditions of a sliced target: ``weight`` of them (the type's ``object_count``),
    met by that many slices *of the target class*. ALFRED filters its pickupables by the target
    (``object_target + "Sliced"``, e.g. ``AppleSliced``, a substring of ``Apple|1|AppleSliced_2``)
    before it counts those with ``Sliced`` in their id, so a sliced potato meets no condition of an
    AppleSliced episode."""
    if "Sliced" not in params.object_class:
        return 0, 0
    sliced = _with(world, params.object_class, _pickupable)
    return min(len(sliced), weight), weight


def _placed(world: HouseholdWorld, params: TaskParams) -> list[WorldObject]:
    """Target objects directly in a receptacle of the parent class."""
    receptacles = _with(world, params.parent_target, _receptacle)
    return [p for p in _with(world, params.object_class, _pickupable) if any(_inside(p, r) for r in receptacles)]


def _simple(world: HouseholdWorld, params: TaskParams) -> tuple[int, int]:
    return int(bool(_placed(world, params))), 1


def _two(world: HouseholdWorld, params: TaskParams) -> tuple[int, int]:
    receptacles = _with(world, params.parent_target, _receptacle)
    targets = _with(world, params.object_class, _pickupable)
    best = max([sum(_inside(p, r) for p in targets) for r in receptacles], default=0)
    return min(best, 2), 2


def _look_at(world: HouseholdWorld, params: TaskParams) -> tuple[int, int]:
    held = world.objects.get(world.held) if world.held else None
    s = int(held is not None and _named(params.object_class, held.object_id) and held.cls.pickupable)
    lamps = _with(world, params.toggle_target, lambda o: "toggleable" in o.cls.affordances)
    s += int(any(lamp.flags["isToggled"] and lamp.flags["visible"] for lamp in lamps))
    return s, 2


def _changed_then_placed(log_name: str, world: HouseholdWorld, params: TaskParams) -> tuple[int, int]:
    """Placed, changed (the world's ``heated`` / ``cooled`` / ``cleaned`` set), and both at once."""
    log = getattr(world, log_name)
    placed = _placed(world, params)
    changed = [p for p in _with(world, params.object_class, _pickupable) if p.object_id in log]
    both = [p for p in placed if p.object_id in log]
    return int(bool(placed)) + int(bool(changed)) + int(bool(both)), 3


def _movable(world: HouseholdWorld, params: TaskParams) -> tuple[int, int]:
    receptacles = _with(world, params.parent_target, _receptacle)
    containers = _with(world, params.mrecep_target, _pickupable)
    targets = _with(world, params.object_class, _pickupable)
    s = int(any(_inside(p, m) for p in targets for m in containers))
    s += int(any(_inside(m, r) for m in containers for r in receptacles))
    s += int(any(_inside(p, m) and _inside(m, r) for p in targets for m in containers for r in receptacles))
    return s, 3


# ---------------------------------------------------------------------------------------------- planner goals


def _placed_goal(d: PddlDomain, params: TaskParams, classes: Mapping[str, Object]) -> FNode:
    o, r = Variable("o", d.Thing), Variable("r", d.Thing)
    target, parent = classes[params.object_class], classes[params.parent_target]
    return Exists(And(d.of_class(o, target), d.of_class(r, parent), d.inside(o, r)), o, r)


def _two_goal(d: PddlDomain, params: TaskParams, classes: Mapping[str, Object]) -> FNode:
    o, o2, r = Variable("o", d.Thing), Variable("o2", d.Thing), Variable("r", d.Thing)
    target, parent = classes[params.object_class], classes[params.parent_target]
    return Exists(
        And(
            d.of_class(o, target),
            d.of_class(o2, target),
            Not(Equals(o, o2)),
            d.of_class(r, parent),
            d.inside(o, r),
            d.inside(o2, r),
        ),
        o,
        o2,
        r,
    )


def _look_at_goal(d: PddlDomain, params: TaskParams, classes: Mapping[str, Object]) -> FNode:
    o, t, loc = Variable("o", d.Thing), Variable("t", d.Thing), Variable("l", d.Location)
    target, lamp = classes[params.object_class], classes[params.toggle_target]
    return Exists(
        And(
            d.of_class(o, target),
            d.flags["holds"](o),
            d.of_class(t, lamp),
            d.flags["isToggled"](t),
            d.at_loc(t, loc),
            d.at(loc),
        ),
        o,
        t,
        loc,
    )


def _movable_goal(d: PddlDomain, params: TaskParams, classes: Mapping[str, Object]) -> FNode:
    o, m, r = Variable("o", d.Thing), Variable("m", d.Thing), Variable("r", d.Thing)
    target, holder, parent = (
        classes[params.object_class],
        classes[params.mrecep_target],
        classes[params.parent_target],
    )
    return Exists(
        And(d.of_class(o, target), d.of_class(m, holder), d.of_class(r, parent), d.inside(o, m), d.inside(m, r)),
        o,
        m,
        r,
    )


def _changed_then_placed_goal(state: str, d: PddlDomain, params: TaskParams, classes: Mapping[str, Object]) -> FNode:
    """The target has the domain's ``state`` flag (``isHot`` / ``isCool`` / ``isClean``) and is in the parent."""
    o, r = Variable("o", d.Thing), Variable("r", d.Thing)
    target, parent = classes[params.object_class], classes[params.parent_target]
    return Exists(And(d.of_class(o, target), d.flags[state](o), d.of_class(r, parent), d.inside(o, r)), o, r)


# ---------------------------------------------------------------------------------------------- the table

MOVABLE_RECEPTACLES = ("Bowl", "Box", "Cup", "Mug", "Plate", "Pan", "Pot")
"""ALFRED's movable receptacles (``pick_and_place_with_movable_recep``'s ``mrecep_target``)."""

LAMPS = ("DeskLamp", "FloorLamp")
"""ALFRED's light sources (``look_at_obj_in_light``'s ``toggle_target``)."""


@dataclass(frozen=True)
class SamplingRules:
    """ALFRED's constraints on a type's parameters (``generate_trajectories``), read by ``TaskSampler``."""

    role: str | None = None
    """ALFRED attribute the object (the slice, when sliced) must have: Heatable, Coolable, Cleanable."""
    invalid_parents: frozenset[str] = frozenset()
    """Receptacle classes never drawn as the parent (ALFRED's per-type exclusions)."""
    movable_receptacles: tuple[str, ...] = ()
    """Classes of the movable receptacle the object travels in; empty when the type has none. These
    classes are never the object itself."""
    lamps: tuple[str, ...] = ()
    """Classes of the lamp to switch on; non-empty for a type that has a lamp instead of a parent."""


@dataclass(frozen=True)
class TaskType:
    """One of ALFRED's task types: everything the benchmark knows about it, in one place."""

    name: str
    """ALFRED's name, e.g. ``pick_and_place_simple``."""
    env_id: str
    """The gymnasium id of its env, e.g. ``VSGM-PickPlace-v0``."""
    rooms: frozenset[str]
    """ALFRED's ``GOALS_VALID``: room types the task is sampled in."""
    alfred_frequency: int
    """Training trajectories of the type in ALFRED (json_2.1.0); ``VSGM-Mixed-v0`` draws types by these."""
    alfred_sliced: int
    """How many of those trajectories are sliced variants."""
    alfred_valid: tuple[int, int]
    """ALFRED's valid_seen and valid_unseen trajectories of the type (json_2.1.0)."""
    object_count: int
    """Target objects the goal is about (two for ``pick_two_obj_and_place``): the room must hold
    that many, and a sliced target adds as many goal conditions."""
    conditions: GoalConditions
    """The type's goal conditions without the sliced ones (``goal_conditions_met`` adds those)."""
    sampling: SamplingRules
    """The sampler's constraints on the parameters."""
    planner_goal: PlannerGoal
    """The PDDL goal the expert's planner solves for (plus ALFRED's "every receptacle closed")."""
    goal_templates: tuple[str, ...]
    """Paraphrases of the goal description (``Describer.goal``); the last ``language.HELD_OUT`` are
    for the unseen splits only. Fields: obj, objs, a, recep, prep, lamp, mrecep, a2, a3."""
    summary: str
    """One line: what the robot must do (``vsgm-bench list``, the first line of the env's docstring)."""
    success_conditions: tuple[str, ...]
    """The goal conditions in words, one per condition of ``conditions``' total, in its order."""

    @property
    def sliceable(self) -> bool:
        """Whether ALFRED's data has sliced variants of this type."""
        return self.alfred_sliced > 0

    @property
    def sliced_frequency(self) -> float:
        """Share of the type's ALFRED training trajectories that are sliced (``sliced=None`` samples this)."""
        return self.alfred_sliced / self.alfred_frequency


ALL_ROOMS = frozenset(ROOM_NUMBERS)
"""ALFRED's four room types."""

NOT_A_PARENT = frozenset({"Toaster"})
"""Receptacle classes no type draws as its parent: ALFRED's trajectory generation removes Toaster
from the receptacle candidates of every type."""

SLICED_OBJECTS = frozenset({"Apple", "Bread", "Lettuce", "Potato", "Tomato"})
"""The classes sliced variants slice: those of ALFRED's data. Its ``VAL_ACTION_OBJECTS['Sliceable']``
also names Egg, but AI2-THOR's egg cracks rather than slices, and no ALFRED trajectory has one."""

_PLACED = "an object of the target class is directly in a receptacle of the parent class"

TASK_TYPES: dict[str, TaskType] = {
    t.name: t
    for t in (
        TaskType(
            name="pick_and_place_simple",
            env_id="VSGM-PickPlace-v0",
            rooms=ALL_ROOMS,
            alfred_frequency=1034,
            alfred_sliced=28,
            alfred_valid=(46, 30),
            object_count=1,
            conditions=_simple,
            sampling=SamplingRules(invalid_parents=NOT_A_PARENT),
            planner_goal=_placed_goal,
            goal_templates=(
                "Put {a} {obj} {prep} the {recep}.",
                "Place {a} {obj} {prep} the {recep}.",
                "Move {a} {obj} to the {recep}.",
                "Take {a} {obj} and leave it {prep} the {recep}.",
            ),
            summary="Put an object of the target class in or on a receptacle of the parent class.",
            success_conditions=(_PLACED,),
        ),
        TaskType(
            name="pick_and_place_with_movable_recep",
            env_id="VSGM-StackPlace-v0",
            rooms=frozenset({"Kitchen", "LivingRoom", "Bedroom"}),
            alfred_frequency=988,
            alfred_sliced=157,
            alfred_valid=(34, 33),
            object_count=1,
            conditions=_movable,
            sampling=SamplingRules(invalid_parents=NOT_A_PARENT, movable_receptacles=MOVABLE_RECEPTACLES),
            planner_goal=_movable_goal,
            goal_templates=(
                "Put {a} {mrecep} with {a2} {obj} in it {prep} the {recep}.",
                "Place {a} {obj} in {a3} {mrecep} and move it to the {recep}.",
                "Move {a} {obj} in {a3} {mrecep} to the {recep}.",
                "Carry {a} {obj} inside {a3} {mrecep} over to the {recep}.",
            ),
            summary="Put an object of the target class in a movable receptacle, and that in or on a receptacle "
            "of the parent class.",
            success_conditions=(
                "an object of the target class is directly in a movable receptacle of its class",
                "a movable receptacle of that class is directly in a receptacle of the parent class",
                "both at once: a target object in a movable receptacle that is in a parent receptacle",
            ),
        ),
        TaskType(
            name="pick_two_obj_and_place",
            env_id="VSGM-PlaceTwo-v0",
            rooms=ALL_ROOMS,
            alfred_frequency=1108,
            alfred_sliced=22,
            alfred_valid=(33, 24),
            object_count=2,
            conditions=_two,
            sampling=SamplingRules(invalid_parents=NOT_A_PARENT | {"CoffeeMachine"}),
            planner_goal=_two_goal,
            goal_templates=(
                "Put two {objs} {prep} the {recep}.",
                "Place a pair of {objs} {prep} the {recep}.",
                "Move two {objs} to the {recep}.",
                "Leave two {objs} {prep} the {recep}.",
            ),
            summary="Put two objects of the target class in or on one receptacle of the parent class.",
            success_conditions=(
                "a receptacle of the parent class directly holds an object of the target class",
                "that receptacle directly holds a second one",
            ),
        ),
        TaskType(
            name="look_at_obj_in_light",
            env_id="VSGM-Examine-v0",
            rooms=frozenset({"LivingRoom", "Bedroom"}),
            alfred_frequency=711,
            alfred_sliced=0,
            alfred_valid=(29, 54),
            object_count=1,
            conditions=_look_at,
            sampling=SamplingRules(lamps=LAMPS),
            planner_goal=_look_at_goal,
            goal_templates=(
                "Examine {a} {obj} under the {lamp}.",
                "Look at {a} {obj} in the light of the {lamp}.",
                "Pick up {a} {obj} and turn on the {lamp}.",
                "Study {a} {obj} by the {lamp}.",
            ),
            summary="Hold an object of the target class and switch on a lamp of the toggle class in view.",
            success_conditions=(
                "an object of the target class is held",
                f"a lamp of the toggle class is switched on and visible (in view, within {INTERACTION_DISTANCE} m)",
            ),
        ),
        TaskType(
            name="pick_heat_then_place_in_recep",
            env_id="VSGM-HeatPlace-v0",
            rooms=frozenset({"Kitchen"}),
            alfred_frequency=918,
            alfred_sliced=351,
            alfred_valid=(34, 42),
            object_count=1,
            conditions=partial(_changed_then_placed, "heated"),
            sampling=SamplingRules(role="Heatable", invalid_parents=NOT_A_PARENT | {"Microwave"}),
            planner_goal=partial(_changed_then_placed_goal, "isHot"),
            goal_templates=(
                "Put a heated {obj} {prep} the {recep}.",
                "Warm {a} {obj} and place it {prep} the {recep}.",
                "Heat {a} {obj} in the microwave, then put it {prep} the {recep}.",
                "Cook {a} {obj} and set it {prep} the {recep}.",
            ),
            summary="Heat an object of the target class in the microwave, then put it in/on a receptacle of the "
            "parent class.",
            success_conditions=(
                _PLACED,
                "an object of the target class has been heated (inside a microwave when it was switched on)",
                "one and the same object is heated and placed",
            ),
        ),
        TaskType(
            name="pick_cool_then_place_in_recep",
            env_id="VSGM-CoolPlace-v0",
            rooms=frozenset({"Kitchen"}),
            alfred_frequency=920,
            alfred_sliced=254,
            alfred_valid=(38, 36),
            object_count=1,
            conditions=partial(_changed_then_placed, "cooled"),
            sampling=SamplingRules(role="Coolable", invalid_parents=NOT_A_PARENT | {"Fridge"}),
            planner_goal=partial(_changed_then_placed_goal, "isCool"),
            goal_templates=(
                "Put a chilled {obj} {prep} the {recep}.",
                "Cool {a} {obj} and place it {prep} the {recep}.",
                "Chill {a} {obj} in the fridge, then put it {prep} the {recep}.",
                "Refrigerate {a} {obj} and leave it {prep} the {recep}.",
            ),
            summary="Cool an object of the target class in the fridge, then put it in/on a receptacle of the "
            "parent class.",
            success_conditions=(
                _PLACED,
                "an object of the target class has been cooled (inside a fridge when it was closed)",
                "one and the same object is cooled and placed",
            ),
        ),
        TaskType(
            name="pick_clean_then_place_in_recep",
            env_id="VSGM-CleanPlace-v0",
            rooms=frozenset({"Kitchen", "Bathroom"}),
            alfred_frequency=895,
            alfred_sliced=92,
            alfred_valid=(37, 36),
            object_count=1,
            conditions=partial(_changed_then_placed, "cleaned"),
            sampling=SamplingRules(role="Cleanable", invalid_parents=NOT_A_PARENT | {"SinkBasin"}),
            planner_goal=partial(_changed_then_placed_goal, "isClean"),
            goal_templates=(
                "Put a clean {obj} {prep} the {recep}.",
                "Wash {a} {obj} and place it {prep} the {recep}.",
                "Rinse {a} {obj} in the sink, then put it {prep} the {recep}.",
                "Clean {a} {obj} and leave it {prep} the {recep}.",
            ),
            summary="Rinse an object of the target class in the sink, then put it in/on a receptacle of the "
            "parent class.",
            success_conditions=(
                _PLACED,
                "an object of the target class has been cleaned (in a sink basin when its faucet was switched on)",
                "one and the same object is cleaned and placed",
            ),
        ),
    )
}
"""The seven types, in the order of the paper's appendix."""


def check_instance(params: TaskParams, instance: str) -> None:
    """ValueError unless ``instance`` is the object id of an unsliced target of ``params``' class in a
    one-object task (a sliced target's slices are new objects, which no id names before the slice;
    pick two needs two objects, which one id cannot be)."""
    if params.object_sliced or TASK_TYPES[params.task_type].object_count != 1:
        raise ValueError(
            f"a target instance names the one unsliced target of a one-object task, not of a "
            f"{'sliced ' if params.object_sliced else ''}{params.task_type} episode (got {instance!r})"
        )
    if instance.split("|")[0] != params.object_target:
        raise ValueError(
            f"a target instance must be the object id of an unsliced {params.object_target} "
            f"({params.task_type}), got {instance!r}"
        )


def goal_conditions_met(world: HouseholdWorld, params: TaskParams, instance: str | None = None) -> tuple[int, int]:
    """(satisfied, total) goal conditions of the episode now, as ALFRED's ``goal_conditions_met``.

    ``instance``: the object id of the one target object that counts (a capability subset that names
    one of several instances, ``tasks.skills.subsets``); None: any object of the target class, as
    ALFRED. The conditions are ALFRED's with the id in place of the class, which ``_with`` matches as
    that object and its pieces (``check_instance`` checks the id)."""
    if instance is not None:
        check_instance(params, instance)
        params = replace(params, object_target=instance)
    kind = TASK_TYPES[params.task_type]
    s, ts = kind.conditions(world, params)
    sliced_s, sliced_ts = _sliced_conditions(world, params, kind.object_count)
    return s + sliced_s, ts + sliced_ts


def goal_satisfied(world: HouseholdWorld, params: TaskParams, instance: str | None = None) -> bool:
    s, ts = goal_conditions_met(world, params, instance)
    return s == ts
