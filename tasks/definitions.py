"""ALFRED's seven task types: parameters, valid room types, and goal conditions.

``goal_conditions_met(world, params) -> (s, ts)`` follows ALFRED's ``env/tasks.py`` exactly,
quirks included: objects are matched by *substring of their object id* (``"Knife"`` also matches a
ButterKnife, ``"Apple"`` matches ``Apple|1|AppleSliced_2``), "in a receptacle" means being one of
the receptacle's direct contents (AI2-THOR's ``receptacleObjectIds``), a sliced target adds one
condition (two for the two-object task) satisfied by any sliced object existing, and heated /
cooled / cleaned are the world's ThorEnv-style sets (microwave switched on with the object inside,
fridge closed with it inside, faucet switched on with it in the basin).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Callable

from vsgm_bench.envs.world import HouseholdWorld, WorldObject


@dataclass(frozen=True)
class TaskType:
    """One of ALFRED's task types and its benchmark env id."""

    name: str
    """ALFRED's name, e.g. ``pick_and_place_simple``."""
    env_id: str
    rooms: frozenset[str]
    """ALFRED's ``GOALS_VALID``: room types the task is sampled in."""
    sliceable: bool
    """Whether ALFRED's data has sliced variants of this type."""


TASK_TYPES: dict[str, TaskType] = {t.name: t for t in (
    TaskType("pick_and_place_simple", "VSGM-PickPlace-v0",
             frozenset({"Kitchen", "LivingRoom", "Bathroom", "Bedroom"}), True),
    TaskType("pick_and_place_with_movable_recep", "VSGM-StackPlace-v0",
             frozenset({"Kitchen", "LivingRoom", "Bedroom"}), True),
    TaskType("pick_two_obj_and_place", "VSGM-PlaceTwo-v0",
             frozenset({"Kitchen", "LivingRoom", "Bathroom", "Bedroom"}), True),
    TaskType("look_at_obj_in_light", "VSGM-Examine-v0", frozenset({"LivingRoom", "Bedroom"}), False),
    TaskType("pick_heat_then_place_in_recep", "VSGM-HeatPlace-v0", frozenset({"Kitchen"}), True),
    TaskType("pick_cool_then_place_in_recep", "VSGM-CoolPlace-v0", frozenset({"Kitchen"}), True),
    TaskType("pick_clean_then_place_in_recep", "VSGM-CleanPlace-v0", frozenset({"Kitchen", "Bathroom"}), True),
)}
"""The seven types, in the order of the paper's appendix."""

ALFRED_FREQUENCIES = {
    "pick_and_place_simple": 1034, "pick_two_obj_and_place": 1108, "look_at_obj_in_light": 711,
    "pick_clean_then_place_in_recep": 895, "pick_heat_then_place_in_recep": 918,
    "pick_cool_then_place_in_recep": 920, "pick_and_place_with_movable_recep": 988,
}
"""Training trajectories per type in ALFRED (json_2.1.0); ``VSGM-Mixed-v0`` samples types by these."""

SLICED_FREQUENCIES = {
    "pick_and_place_simple": 28 / 1034, "pick_two_obj_and_place": 22 / 1108, "look_at_obj_in_light": 0.0,
    "pick_clean_then_place_in_recep": 92 / 895, "pick_heat_then_place_in_recep": 351 / 918,
    "pick_cool_then_place_in_recep": 254 / 920, "pick_and_place_with_movable_recep": 157 / 988,
}
"""Share of each type's ALFRED training trajectories that are sliced (``sliced=None`` samples this)."""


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


def _with(world: HouseholdWorld, name: str, prop: Callable[[WorldObject], bool]) -> list[WorldObject]:
    """ALFRED's ``get_objects_with_name_and_prop``: substring of the object id, and a property."""
    return [o for o in world.active() if name in o.object_id and prop(o)]


def _pickupable(o: WorldObject) -> bool:
    return o.cls.pickupable


def _receptacle(o: WorldObject) -> bool:
    return o.cls.receptacle is not None


def _inside(world: HouseholdWorld, obj: WorldObject, receptacle: WorldObject) -> bool:
    return obj.parent == receptacle.object_id


def _sliced_conditions(world: HouseholdWorld, params: TaskParams, weight: int) -> tuple[int, int]:
    if "Sliced" not in params.object_class:
        return 0, 0
    sliced = _with(world, "Sliced", _pickupable)
    return min(len(sliced), weight), weight


def _placed(world: HouseholdWorld, params: TaskParams) -> list[WorldObject]:
    """Target objects directly in a receptacle of the parent class."""
    receptacles = _with(world, params.parent_target, _receptacle)
    return [p for p in _with(world, params.object_class, _pickupable)
            if any(_inside(world, p, r) for r in receptacles)]


def _simple(world, params):
    return int(bool(_placed(world, params))), 1


def _two(world, params):
    receptacles = _with(world, params.parent_target, _receptacle)
    targets = _with(world, params.object_class, _pickupable)
    best = max([sum(_inside(world, p, r) for p in targets) for r in receptacles], default=0)
    return min(best, 2), 2


def _look_at(world, params):
    held = world.objects.get(world.held) if world.held else None
    s = int(held is not None and params.object_class in held.object_id and held.cls.pickupable)
    lamps = _with(world, params.toggle_target, lambda o: "toggleable" in o.cls.affordances)
    s += int(any(lamp.flags["isToggled"] and lamp.flags["visible"] for lamp in lamps))
    return s, 2


def _changed_then_placed(log_name: str):
    def conditions(world, params):
        log = getattr(world, log_name)
        placed = _placed(world, params)
        changed = [p for p in _with(world, params.object_class, _pickupable) if p.object_id in log]
        both = [p for p in placed if p.object_id in log]
        return int(bool(placed)) + int(bool(changed)) + int(bool(both)), 3
    return conditions


def _movable(world, params):
    receptacles = _with(world, params.parent_target, _receptacle)
    containers = _with(world, params.mrecep_target, _pickupable)
    targets = _with(world, params.object_class, _pickupable)
    s = int(any(_inside(world, p, m) for p in targets for m in containers))
    s += int(any(_inside(world, m, r) for m in containers for r in receptacles))
    s += int(any(_inside(world, p, m) and _inside(world, m, r) for p in targets for m in containers for r in receptacles))
    return s, 3


GOAL_CONDITIONS = {
    "pick_and_place_simple": _simple,
    "pick_two_obj_and_place": _two,
    "look_at_obj_in_light": _look_at,
    "pick_heat_then_place_in_recep": _changed_then_placed("heated"),
    "pick_cool_then_place_in_recep": _changed_then_placed("cooled"),
    "pick_clean_then_place_in_recep": _changed_then_placed("cleaned"),
    "pick_and_place_with_movable_recep": _movable,
}


def goal_conditions_met(world: HouseholdWorld, params: TaskParams) -> tuple[int, int]:
    """(satisfied, total) goal conditions of the episode now, as ALFRED's ``goal_conditions_met``."""
    s, ts = GOAL_CONDITIONS[params.task_type](world, params)
    sliced_s, sliced_ts = _sliced_conditions(world, params, 2 if params.task_type == "pick_two_obj_and_place" else 1)
    return s + sliced_s, ts + sliced_ts


def goal_satisfied(world: HouseholdWorld, params: TaskParams) -> bool:
    s, ts = goal_conditions_met(world, params)
    return s == ts
