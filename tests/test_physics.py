"""Every class builds in SAPIEN and rests stably on a floor; doors and drawers open and close."""

from __future__ import annotations

import numpy as np
import pytest
import sapien

from vsgm_bench.core.runtime import bare_scene
from vsgm_bench.envs.catalog import load_catalog
from vsgm_bench.envs.objects import configure_actor_builder, configure_articulation_builder

DROP_HEIGHT = 0.03
SETTLE_STEPS = 300
TIMESTEP = 1 / 200


def make_scene() -> sapien.Scene:
    scene = bare_scene()
    scene.set_timestep(TIMESTEP)
    scene.add_ground(0.0)
    return scene


def drop(scene: sapien.Scene, catalog, name: str):
    """Builds the class as a free body above the floor, lets it fall and settle."""
    if catalog[name].articulated:
        builder = scene.create_articulation_builder()
        configure_articulation_builder(builder, catalog, name)
        articulation = builder.build(fix_root_link=False)
        articulation.set_root_pose(sapien.Pose([0, 0, DROP_HEIGHT]))
        body = articulation.root

        def state():
            return articulation.root_pose, body.linear_velocity, body.angular_velocity
    else:
        builder = scene.create_actor_builder()
        configure_actor_builder(builder, catalog, name)
        builder.set_initial_pose(sapien.Pose([0, 0, DROP_HEIGHT]))
        entity = builder.build(name=name)
        body = entity.find_component_by_type(sapien.physx.PhysxRigidDynamicComponent)

        def state():
            return entity.pose, body.linear_velocity, body.angular_velocity

    for _ in range(SETTLE_STEPS):
        scene.step()
    return state()


@pytest.mark.parametrize("name", load_catalog().names())
def test_dropped_object_settles_without_exploding_or_sinking(catalog, name):
    pose, linear, angular = drop(make_scene(), catalog, name)
    assert np.linalg.norm(linear) < 1e-2 and np.linalg.norm(angular) < 5e-2, "still moving"
    assert -5e-3 < pose.p[2] < 5e-3, f"rests at z={pose.p[2]:.4f}, expected on the floor"
    assert np.linalg.norm(pose.p[:2]) < 0.05, "slid or bounced away"
    up = pose.to_transformation_matrix()[:3, 2]
    assert up[2] > np.cos(np.radians(10)), "tipped over"


def test_objects_have_their_catalog_mass(catalog):
    scene = make_scene()
    for name in ("Apple", "Mug", "Pot", "Laptop"):
        builder = scene.create_actor_builder()
        configure_actor_builder(builder, catalog, name)
        body = builder.build(name=name).find_component_by_type(sapien.physx.PhysxRigidDynamicComponent)
        assert body.mass == pytest.approx(catalog[name].mass, rel=0.05)


def test_put_object_rests_inside_a_container(catalog):
    """An apple dropped into a bowl stays inside it: hollow collision works under physics."""
    scene = make_scene()
    bowl_builder = scene.create_actor_builder()
    configure_actor_builder(bowl_builder, catalog, "Bowl")
    bowl_builder.set_initial_pose(sapien.Pose([0, 0, 0]))
    bowl_builder.build(name="bowl")
    apple_builder = scene.create_actor_builder()
    configure_actor_builder(apple_builder, catalog, "Apple")
    apple_builder.set_initial_pose(sapien.Pose([0, 0, 0.1]))
    apple = apple_builder.build(name="apple")
    for _ in range(SETTLE_STEPS):
        scene.step()
    assert np.linalg.norm(apple.pose.p[:2]) < 0.05 and 0.003 < apple.pose.p[2] < 0.03


@pytest.mark.parametrize("name", ["Fridge", "Microwave", "Cabinet", "Drawer"])
def test_articulated_parts_open_and_close(catalog, name):
    scene = make_scene()
    builder = scene.create_articulation_builder()
    configure_articulation_builder(builder, catalog, name)
    articulation = builder.build(fix_root_link=True)
    joint = articulation.active_joints[0]
    upper = catalog[name].links[1].joint.limits[1]
    joint.set_drive_properties(stiffness=2000.0, damping=200.0)
    moving = articulation.links[1]
    closed_pose = moving.entity_pose
    for target in (upper, 0.0):
        joint.set_drive_target(target)
        for _ in range(600):
            scene.step()
        assert articulation.qpos[0] == pytest.approx(target, abs=0.05), f"did not reach {target}"
        if target:
            moved = np.linalg.norm(moving.entity_pose.p - closed_pose.p)
            assert moved > 0.1, "the door or drawer did not move away from the body"
            if catalog[name].links[1].joint.type == "revolute":
                front = (moving.entity_pose * sapien.Pose([0, 0.2, 0])).p
                assert front[0] > closed_pose.p[0] + 0.1, "opening must swing the door outwards (+x)"


def receptacle_zones():
    catalog = load_catalog()
    return [(cls.name, index) for cls in catalog if cls.receptacle for index in range(len(cls.receptacle.zones))]


@pytest.mark.parametrize("name, index", receptacle_zones())
def test_zone_floor_is_the_receptacles_support_surface(catalog, name, index):
    """A put object starts 1 mm above a zone's floor: the floor must be a real surface there."""
    cls = catalog[name]
    zone = cls.receptacle.zones[index]
    scene = make_scene()
    if cls.articulated:
        builder = scene.create_articulation_builder()
        configure_articulation_builder(builder, catalog, name)
        articulation = builder.build(fix_root_link=True)
        frame = next(link for link in articulation.links if link.name == zone.link).entity_pose
    else:
        builder = scene.create_actor_builder()
        configure_actor_builder(builder, catalog, name)
        builder.build_static(name=name)
        frame = sapien.Pose()
    centre = (np.asarray(zone.min) + np.asarray(zone.max)) / 2
    start = frame * sapien.Pose([centre[0], centre[1], zone.min[2] + 0.011])
    probe_builder = scene.create_actor_builder()
    probe_builder.add_box_collision(half_size=[0.01, 0.01, 0.01])
    probe_builder.set_initial_pose(start)
    probe = probe_builder.build(name="probe")
    for _ in range(200):
        scene.step()
    assert abs(start.p[2] - probe.pose.p[2]) < 4e-3, "the zone floor is not where the receptacle's surface is"
