"""Per-episode scene randomisation: which small objects appear, where, and in what state.

Given a built world and an episode's random generator, ``populate`` parks the whole object pool,
then brings back a sample of it: each class of the room appears 0-2 times (classes a task needs
are forced in), every object on or in a receptacle that may hold it (ALFRED's receptacle rules),
at a free spot. Dirtyable objects are dirty with probability ``DIRTY_PROBABILITY``; some
objects end up inside closed fridges, cabinets, drawers and microwaves, which start closed.
Physics then settles everything.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from vsgm_bench.envs.world import HouseholdWorld, WorldObject

DIRTY_PROBABILITY = 0.35
INSTANCE_PROBABILITIES = (0.2, 0.55, 0.25)
"""Probability that a class of the room appears 0, 1 or 2 times."""


def _receptacles_for(world: HouseholdWorld, obj: WorldObject) -> list[WorldObject]:
    return [r for r in world.active() if r.fixed and r.cls.can_hold(obj.cls.name) and r.cls.receptacle.zones]


def populate(world: HouseholdWorld, rng: np.random.Generator, required: Mapping[str, int] | None = None,
             settle_steps: int = 60) -> list[WorldObject]:
    """Places this episode's objects; returns those placed. ``required``: class -> minimum count."""
    required = dict(required or {})
    pool = [o for o in world.objects.values() if o.cls.kind in ("object", "slice")]
    for slot, obj in enumerate(pool):
        world.park(obj, slot)
    by_class: dict[str, list[WorldObject]] = {}
    for obj in pool:
        if obj.cls.kind == "object":
            by_class.setdefault(obj.cls.name, []).append(obj)
    placed = []
    for cls_name in sorted(by_class):
        instances = by_class[cls_name]
        count = int(rng.choice(len(INSTANCE_PROBABILITIES), p=INSTANCE_PROBABILITIES))
        count = min(max(count, required.get(cls_name, 0)), len(instances))
        for obj in instances[:count]:
            if _place(world, obj, rng):
                placed.append(obj)
            elif required.get(cls_name, 0) > sum(p.cls.name == cls_name for p in placed):
                raise RuntimeError(f"no receptacle had room for a required {cls_name}")
    for obj in placed:
        if "dirtyable" in obj.cls.affordances and rng.random() < DIRTY_PROBABILITY:
            obj.flags["isDirty"] = True
            obj.materials.set_dirty(True)
    for _ in range(settle_steps):
        world.scene.step()
    return placed


def _place(world: HouseholdWorld, obj: WorldObject, rng: np.random.Generator) -> bool:
    receptacles = _receptacles_for(world, obj)
    rng.shuffle(receptacles)
    for receptacle in receptacles:
        pose = world.find_free_spot(obj, receptacle, rng=rng)
        if pose is not None:
            world.release(obj, pose, receptacle.object_id)
            return True
    return False
