"""Task sampling with ALFRED's constraints and inverse-frequency weighting.

``TaskSampler.sample(task_type, rng)`` draws a floor plan of the split whose room type the task
allows (``GOALS_VALID``), then the parameters: the object (Heatable / Coolable / Cleanable for
the state-change tasks, sliceable for sliced variants), a parent receptacle class present in the
room that may hold it (never Microwave/Fridge/SinkBasin for heat/cool/clean, as ALFRED), a lamp
for look-at, a movable receptacle for stack-place. The constraints are the type's
``TaskType.sampling`` and ``rooms`` (``tasks.definitions``). Each choice is weighted ``1 / (1 +
count + noise)`` over what was chosen before (ALFRED's ``generate_trajectories``), which spreads a
split's episodes over classes, rooms and receptacles. ``accept`` rejects episodes whose goal is already
(partly) met at the start; the episode generator also rejects those the expert cannot solve.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from vsgm_bench.envs.catalog import Catalog, load_catalog
from vsgm_bench.envs.floor_plans import load_floor_plan, room_type_of, split_floor_plans
from vsgm_bench.envs.objects import load_manifest
from vsgm_bench.envs.world import HouseholdWorld
from vsgm_bench.tasks.definitions import SLICED_OBJECTS, TASK_TYPES, TaskParams, TaskType, goal_conditions_met

INJECT_NOISE = 10
"""ALFRED's noise on the inverse-frequency counts."""


@dataclass
class SampledTask:
    """A sampled episode: where, what, and the objects the room must contain."""

    floor_plan: int
    params: TaskParams
    required_objects: dict[str, int]


@dataclass
class TaskSampler:
    """Draws task parameters for one split, keeping the counts for inverse-frequency weights."""

    split: str
    catalog: Catalog = field(default_factory=load_catalog)
    counts: Counter = field(default_factory=Counter)

    def _weighted(self, key: str, options: list, rng: np.random.Generator):
        if not options:
            return None
        weights = np.array([1.0 / (1 + self.counts[(key, o)] + rng.integers(0, INJECT_NOISE + 1)) for o in options])
        choice = options[int(rng.choice(len(options), p=weights / weights.sum()))]
        return choice

    def record(self, task: SampledTask) -> None:
        """Counts an accepted episode's choices, so later draws favour the rarer ones."""
        p = task.params
        for key, value in (
            ("plan", task.floor_plan),
            ("object", p.object_class),
            ("parent", p.parent_target),
            ("mrecep", p.mrecep_target),
            ("toggle", p.toggle_target),
        ):
            self.counts[(f"{p.task_type}:{key}", value)] += 1

    def _objects(self, kind: TaskType, room: str, sliced: bool) -> list[str]:
        """The object classes of the room the type may target (by the class that is sliced, when sliced)."""
        role = kind.sampling.role
        out = []
        for cls in self.catalog:
            if cls.kind != "object" or room not in cls.rooms:
                continue
            if sliced:
                if "sliceable" not in cls.affordances or cls.name not in SLICED_OBJECTS:
                    continue
                target = self.catalog[cls.slices_into[0]]
            else:
                target = cls
            if role and role not in target.alfred:
                continue
            if cls.name in kind.sampling.movable_receptacles:
                continue
            out.append(cls.name)
        return sorted(out)

    def sample(
        self, task_type: str, rng: np.random.Generator, sliced: bool | None = None, number: int | None = None
    ) -> SampledTask | None:
        """One candidate episode (None when the drawn room offers no valid parameters).

        Args:
            task_type: ALFRED's type name; its ``TaskType.sampling`` holds the constraints.
            rng: the draws' random generator.
            sliced: a sliced (True) or unsliced (False) variant; None draws it with the type's
                ``sliced_frequency`` when the room has a knife.
            number: the floor plan; None draws one of the split's plans of the type's rooms.
        """
        kind = TASK_TYPES[task_type]
        rules = kind.sampling
        plans = [n for n in split_floor_plans(self.split) if room_type_of(n) in kind.rooms]
        number = number if number is not None else self._weighted(f"{task_type}:plan", plans, rng)
        room = room_type_of(number)
        furniture = {p.cls for p in load_floor_plan(number).furniture}
        if sliced is None:
            sliced = kind.sliceable and bool(rng.random() < kind.sliced_frequency) and "Knife" in self._present(room)
        objects = self._objects(kind, room, sliced)
        obj = self._weighted(f"{task_type}:object", objects, rng)
        if obj is None:
            return None
        target_cls = self.catalog[obj].slices_into[0] if sliced else obj
        required = {obj: kind.object_count}
        if sliced:
            required["Knife"] = 1
        toggle = mrecep = parent = None
        if rules.lamps:
            toggle = self._weighted(f"{task_type}:toggle", sorted(furniture & set(rules.lamps)), rng)
            if toggle is None:
                return None
        else:
            holder = target_cls
            if rules.movable_receptacles:
                options = [
                    m
                    for m in rules.movable_receptacles
                    if room in self.catalog[m].rooms
                    and self.catalog[m].can_hold(target_cls)
                    and fits(self.catalog, target_cls, m)
                ]
                mrecep = self._weighted(f"{task_type}:mrecep", options, rng)
                if mrecep is None:
                    return None
                required[mrecep] = 1
                holder = mrecep
            parents = sorted(
                c
                for c in furniture
                if self.catalog[c].can_hold(holder)
                and fits(self.catalog, holder, c)
                and c not in rules.invalid_parents
                and self.catalog[c].kind != "object"
            )
            parent = self._weighted(f"{task_type}:parent", parents, rng)
            if parent is None:
                return None
        params = TaskParams(task_type, obj, parent, toggle, mrecep, bool(sliced))
        return SampledTask(number, params, required)

    def _present(self, room: str) -> set[str]:
        return {c.name for c in self.catalog if c.kind == "object" and room in c.rooms}


def rule_violations(params: TaskParams) -> list[str]:
    """The sampling rules a listed episode's parameters break (``SamplingRules.invalid_parents``,
    ``SLICED_OBJECTS``): none for an episode the sampler draws today. Lists made before a rule was
    adopted are repaired slot by slot (``tasks.episodes.replan``)."""
    broken = []
    if params.parent_target in TASK_TYPES[params.task_type].sampling.invalid_parents:
        broken.append(f"{params.parent_target} is never the parent of {params.task_type}")
    if params.object_sliced and params.object_target not in SLICED_OBJECTS:
        broken.append(f"{params.object_target} is never sliced (ALFRED slices {', '.join(sorted(SLICED_OBJECTS))})")
    return broken


def fits(catalog: Catalog, obj: str, receptacle: str) -> bool:
    """Whether ``obj`` can stand in some zone of ``receptacle`` (either way round)."""
    cls = catalog[receptacle]
    low, high = np.asarray(load_manifest()[obj]["bounds"])
    size = high - low
    return any(zone.fits_upright(size) for zone in cls.receptacle.zones)


def accept(world: HouseholdWorld, task: SampledTask) -> bool:
    """ALFRED-style sanity of a placed episode: nothing of the goal holds yet, the objects exist,
    and no target object already sits in a receptacle of the parent class."""
    params = task.params
    s, _ = goal_conditions_met(world, params)
    if s > 0:
        return False
    for cls, count in task.required_objects.items():
        if len(world.by_class(cls)) < count:
            return False
    parents = {o.object_id for o in world.active() if o.cls.name == params.parent_target}
    blockers = {params.object_target, params.mrecep_target} - {None}
    return not any(o.parent in parents for o in world.active() if o.cls.name in blockers)
