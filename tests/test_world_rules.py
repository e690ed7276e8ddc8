"""The world's rules that keep replays exact: slices and puts land at rest, puts keep out of a
receptacle's own walls, and heating, cooling and rinsing reach everything inside an appliance.

The cases step listed valid_seen episodes of one shared ``VSGM-Mixed-v0`` env.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import vsgm_bench  # noqa: F401
from vsgm_bench.envs.actions import Action
from vsgm_bench.envs.boxes import boxes_overlap
from vsgm_bench.envs.world import _rigid_body, box_at, zone_walls
from vsgm_bench.tasks.episodes import MIXED_ENV_ID, load_episodes

SLICED_APPLE = "pick_cool_then_place_in_recep-AppleSliced-None-CounterTop-18/3"
"""An apple sliced on a counter top."""
SLICED_IN_BOWL = "pick_and_place_with_movable_recep-AppleSliced-Bowl-Shelf-7/8"
"""An apple sliced in a bowl too small for its rounds: the others go onto the shelf."""
KITCHEN = "pick_heat_then_place_in_recep-Cup-None-SinkBasin-1/0"
"""A kitchen with a sink basin and its faucet, a microwave, a fridge, a bowl and a potato."""


@pytest.fixture(scope="module")
def env():
    env = gym.make(MIXED_ENV_ID, split="valid_seen").unwrapped
    yield env
    env.close()


def index_of(name: str) -> int:
    return next(k for k, e in enumerate(load_episodes("valid_seen")) if e.id.endswith(name))


def slice_in(env, name: str) -> dict[str, np.ndarray]:
    """Replays ``name`` until its slice; the pieces' poses (position and quaternion) by id."""
    env.reset(seed=0, options={"episode": index_of(name)})
    for k, (action, target, _) in enumerate(env.episode.expert_actions):
        assert env.step(env.expert_action(k))[-1]["last_action_success"]
        if action == Action.SliceObject:
            pieces = env.world.objects[target].pieces
            return {p: np.r_[env.world.objects[p].pose().p, env.world.objects[p].pose().q] for p in pieces}
    raise AssertionError(f"{name} slices nothing")


@pytest.mark.parametrize("name", [SLICED_APPLE, SLICED_IN_BOWL])
def test_slices_rest_apart_and_asleep(env, name):
    poses = slice_in(env, name)
    world = env.world
    pieces = [world.objects[p] for p in poses]
    for piece in pieces:
        assert piece.active and piece.parent is not None
        assert _rigid_body(piece.entity).is_sleeping, f"{piece.object_id} was left moving"
        assert np.allclose(piece.pose().p, piece.rest_pose.p, atol=1e-6)
    boxes = [p.world_aabb() for p in pieces]
    assert not any(boxes_overlap(a, b) for i, a in enumerate(boxes) for b in boxes[i + 1 :]), "pieces overlap"


def test_a_slice_lands_alike_on_every_replay(env):
    first = slice_in(env, SLICED_IN_BOWL)
    slice_in(env, SLICED_APPLE)
    again = slice_in(env, SLICED_IN_BOWL)
    assert all(np.array_equal(first[p], again[p]) for p in first)


def test_rounds_that_do_not_fit_the_bowl_go_onto_the_shelf(env):
    poses = slice_in(env, SLICED_IN_BOWL)
    parents = {env.world.objects[p].parent.split("|")[0] for p in poses}
    assert parents == {"Bowl", "Shelf"}


def test_a_put_keeps_out_of_the_sink_basins_wall(env):
    env.reset(seed=0, options={"episode": index_of(KITCHEN)})
    world = env.world
    sink = world.by_class("SinkBasin")[0]
    zone = sink.cls.receptacle.zones[0]
    link_pose = sink.link_pose(zone.link)
    walls = zone_walls(sink.cls, zone, link_pose)
    assert walls, "the catalog's sink basin zone reaches into its side wall"
    potato = world.by_class("Potato")[0]
    wall_centre = walls[0].mean(axis=0)
    pose = world.find_free_spot(potato, sink, near=wall_centre)
    assert pose is not None
    assert not any(boxes_overlap(box_at("Potato", pose), wall) for wall in walls)


def test_only_two_zones_of_the_catalog_reach_into_walls(catalog):
    """Known and handled (``find_free_spot``): a new clash is a catalog bug."""
    import sapien

    clashing = {
        cls.name
        for cls in catalog
        for zone in (cls.receptacle.zones if cls.receptacle else ())
        if zone_walls(cls, zone, sapien.Pose())
    }
    assert clashing == {"SinkBasin", "TVStand"}


@pytest.mark.parametrize(
    ("appliance", "act", "log"),
    [
        ("Microwave", lambda world, obj: world.toggle(obj, True), "heated"),
        ("Fridge", lambda world, obj: world.open(obj, False), "cooled"),
        (
            "SinkBasin",
            lambda world, obj: world.toggle(next(f for f in world.by_class("Faucet") if f.host == obj.object_id), True),
            "cleaned",
        ),
    ],
)
def test_an_appliance_reaches_what_lies_in_a_container_inside_it(env, appliance, act, log):
    """One rule for heat, cool and clean (``HouseholdWorld.inside``): a potato in a bowl in the
    appliance changes as one lying there directly does."""
    env.reset(seed=0, options={"episode": index_of(KITCHEN)})
    world = env.world
    target = world.by_class(appliance)[0]
    if appliance == "Fridge":
        world.open(target, True)
    bowl, potato = world.by_class("Bowl")[0], world.by_class("Potato")[0]
    bowl.parent, potato.parent = target.object_id, bowl.object_id
    assert act(world, target).success
    assert {bowl.object_id, potato.object_id} <= getattr(world, log)


SPOON_BY_THE_SLICE = "pick_and_place_with_movable_recep-PotatoSliced-Plate-SinkBasin-2/9"
"""A spoon that the start placement leaves asleep in the sink basin's wall band, woken when the
potato on the plate beside it is sliced (it was pushed out by about 7 cm, differently per replay)."""


def final_poses(env, name: str) -> dict[str, np.ndarray]:
    """Replays ``name`` to its end; every free object's final pose by id."""
    env.reset(seed=0, options={"episode": index_of(name)})
    for k in range(len(env.episode.expert_actions)):
        assert env.step(env.expert_action(k))[-1]["last_action_success"]
    objects = env.world.objects.values()
    return {o.object_id: np.r_[o.pose().p, o.pose().q] for o in objects if o.active and not o.fixed}


def test_an_action_moves_only_what_it_acts_on(env):
    """A free object the solver pushed (set 5 cm along its support and woken, as the solver does
    to one woken in a contact it does not rest in) is back at its rest pose after the next action."""
    env.reset(seed=0, options={"episode": index_of(KITCHEN)})
    world = env.world
    obj = next(o for o in world.active() if not o.fixed and o.rest_pose is not None and o.object_id != world.held)
    rest = obj.rest_pose
    obj.entity.set_pose(rest * type(rest)([0.05, 0.0, 0.0]))
    _rigid_body(obj.entity).wake_up()
    env.step({"action": int(Action.RotateLeft), "mask": None})
    assert np.allclose(obj.pose().p, rest.p, atol=1e-6) and _rigid_body(obj.entity).is_sleeping
    assert obj.rest_pose is rest


def test_a_woken_neighbour_replays_alike():
    """The spoon's episode in a fresh env, then again in the same env: before actions put back
    what they did not act on, the spoon ended 1 cm elsewhere on the second replay."""
    fresh = gym.make(MIXED_ENV_ID, split="valid_seen").unwrapped
    try:
        first = final_poses(fresh, SPOON_BY_THE_SLICE)
        again = final_poses(fresh, SPOON_BY_THE_SLICE)
    finally:
        fresh.close()
    assert first.keys() == again.keys()
    assert all(np.array_equal(first[o], again[o]) for o in first), "the replay ended elsewhere"
