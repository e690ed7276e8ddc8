"""VSGM-Household-v0: observations, every action in every room type, bad input, determinism.

One environment is shared by the whole module (the first build of a SAPIEN render pipeline costs
seconds); each test resets it to the floor plan and seed it needs.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import vsgm_bench  # noqa: F401  (registers the envs)
from vsgm_bench.envs.actions import Action, NavState
from vsgm_bench.envs.camera import pixel_to_world

ROOMS = {"Kitchen": 1, "LivingRoom": 201, "Bedroom": 301, "Bathroom": 401}
OPENABLE_ROOMS = {"Kitchen": 1, "LivingRoom": 201, "Bedroom": 302, "Bathroom": 401}
"""Floor plans of each room type that have a cabinet, drawer or fridge (checked in a test)."""

REQUIRED = {
    "Kitchen": {"Apple": 1, "Knife": 1, "Mug": 1},
    "LivingRoom": {"RemoteControl": 1, "Book": 1},
    "Bedroom": {"Book": 1, "CellPhone": 1},
    "Bathroom": {"SoapBar": 1, "Cloth": 1},
}


@pytest.fixture(scope="module")
def env():
    environment = gym.make("VSGM-Household-v0", render_mode="rgb_array")
    yield environment.unwrapped
    environment.close()


def start(env, room: str, seed: int = 0, plan: int | None = None):
    obs, info = env.reset(seed=seed, options={"floor_plan": plan or ROOMS[room], "required_objects": REQUIRED[room]})
    return obs, info


def objects(env, predicate) -> list:
    return [o for o in env.world.active() if predicate(o)]


def mask_for(env, obs, obj) -> np.ndarray:
    return obs["segmentation"] == obj.instance_id


def act(env, action: Action, obs, obj=None):
    mask = mask_for(env, obs, obj) if obj is not None else np.zeros(env.mask_shape, dtype=bool)
    obs, reward, terminated, truncated, info = env.step({"action": int(action), "mask": mask})
    return obs, info


def view(env, obj):
    obs = env.teleport_to_view(obj.object_id)
    assert obs is not None, f"no view of {obj.object_id}"
    return obs


def first_viewable(env, predicate):
    """The first active object satisfying ``predicate`` that the robot can see from some pose."""
    for obj in objects(env, predicate):
        obs = env.teleport_to_view(obj.object_id)
        if obs is not None:
            return obj, obs
    pytest.fail("no such object can be seen")


def open_parent(env, obj) -> None:
    """Opens the closed receptacle an object is inside, with a real OpenObject action."""
    parent = env.world.objects[obj.parent]
    obs = view(env, parent)
    _, info = act(env, Action.OpenObject, obs, parent)
    assert info["last_action_success"], info["error"]


def pick_any(env, predicate=lambda o: True):
    """Picks up the first reachable pickupable object that satisfies ``predicate`` (opening the
    receptacle it is shut in first)."""
    for obj in objects(env, lambda o: o.cls.pickupable and predicate(o)):
        if env.world._inside_closed(obj):
            open_parent(env, obj)
        obs = env.teleport_to_view(obj.object_id)
        if obs is None:
            continue
        obs, info = act(env, Action.PickupObject, obs, obj)
        assert info["last_action_success"], info["error"]
        return obj, obs
    pytest.fail("no pickupable object could be seen")


# ---------------------------------------------------------------------------------------------- API


def test_observation_matches_the_space(env):
    obs, info = start(env, "Kitchen")
    assert env.observation_space.contains(obs)
    assert obs["rgb"].shape == (300, 300, 3) and obs["rgb"].dtype == np.uint8
    assert obs["depth"].dtype == np.float32 and 0.05 < float(np.median(obs["depth"])) < 10
    table = env.instance_table()
    assert set(np.unique(obs["segmentation"])) <= set(table) | {0}
    for instance_id in np.unique(obs["segmentation"]):
        if instance_id:
            assert env.class_names[obs["instance_class"][instance_id]] == table[instance_id][0]
    assert obs["camera_intrinsics"][0, 0] == pytest.approx(150.0, rel=0.02)  # 90° vertical fov at 300 px
    assert info["room_type"] == "Kitchen" and info["last_action_success"]


def test_depth_and_pose_unproject_onto_the_floor(env):
    obs, _ = start(env, "Bedroom")
    floor = env.sim.structure_instances["Floor"]
    rows, cols = np.nonzero(obs["segmentation"] == floor)
    assert rows.size, "the camera should see the floor at horizon 30°"
    k = len(rows) // 2
    r, c = rows[k], cols[k]
    world = pixel_to_world(r, c, obs["depth"][r, c], obs["camera_intrinsics"], obs["camera_pose"])
    assert abs(world[2]) < 0.05, "a floor pixel must unproject to height 0"


def test_gymnasium_env_checker_passes(env):
    start(env, "Bathroom")
    check_env(env, skip_render_check=False)


def test_rgb_only_mode_has_no_privileged_channels():
    environment = gym.make("VSGM-Household-v0", obs_mode="rgb", width=64, height=48, floor_plan=401)
    try:
        obs, _ = environment.reset(seed=1)
        assert set(obs) == {"rgb"} and obs["rgb"].shape == (48, 64, 3)
        assert environment.action_space["mask"].shape == (48, 64)
        obs, *_ = environment.step({"action": int(Action.RotateLeft), "mask": np.zeros((48, 64), bool)})
        assert environment.observation_space.contains(obs)
    finally:
        environment.close()


def test_third_person_render_shows_the_room(env):
    start(env, "LivingRoom")
    frame = env.render()
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8 and frame.std() > 10


def test_bad_constructor_arguments():
    with pytest.raises(ValueError, match="floor plan 99 does not exist"):
        gym.make("VSGM-Household-v0", floor_plan=99)
    with pytest.raises(ValueError, match="unknown obs_mode 'depth'"):
        gym.make("VSGM-Household-v0", obs_mode="depth")
    with pytest.raises(ValueError, match="obs_mode 'rgb' lacks depth and segmentation"):
        gym.make("VSGM-HouseholdSim-v0", obs_mode="rgb")


def test_the_maniskill_layer_alone_keeps_visibility():
    """VSGM-HouseholdSim-v0 without its gymnasium face sets the world's ``visible`` flags after
    every step (a goal condition reads them): turning to face an object makes it visible, turning
    away hides it again."""
    environment = gym.make("VSGM-HouseholdSim-v0", floor_plan=ROOMS["Kitchen"])
    sim = environment.unwrapped
    try:
        environment.reset(seed=0, options={"required_objects": REQUIRED["Kitchen"]})
        for obj in (o for o in sim.world.active() if o.cls.pickupable):
            facing = next((v for v in sim.candidate_views(obj) if sim.sees(obj, sim.preview(v))), None)
            if facing is None:
                continue
            away = NavState(facing.i, facing.j, (facing.heading + 1) % 4, facing.horizon)
            if not sim.sees(obj, sim.preview(away)):
                break
        else:
            pytest.fail("no object is seen from a view and unseen a quarter turn away")
        environment.step({"action": int(Action.RotateRight), "mask": None})
        assert obj.flags["visible"], "turning to face the object did not make it visible"
        environment.step({"action": int(Action.RotateLeft), "mask": None})
        assert not obj.flags["visible"], "turning away left the object visible"
    finally:
        environment.close()


# ---------------------------------------------------------------------------------------------- navigation


@pytest.mark.parametrize("room", ROOMS)
def test_navigation_moves_on_the_grid_and_respects_limits(env, room):
    obs, _ = start(env, room)
    pose = obs["agent_pose"].copy()
    obs, info = act(env, Action.RotateLeft, obs)
    assert info["last_action_success"] and obs["agent_pose"][2] == (pose[2] + 90) % 360
    obs, info = act(env, Action.RotateRight, obs)
    assert obs["agent_pose"][2] == pose[2]
    moved = blocked = False
    for _ in range(4):
        for _ in range(30):
            before = obs["agent_pose"].copy()
            obs, info = act(env, Action.MoveAhead, obs)
            if info["last_action_success"]:
                assert np.linalg.norm(obs["agent_pose"][:2] - before[:2]) == pytest.approx(0.25)
                moved = True
            else:
                assert "blocked" in info["error"] and np.array_equal(obs["agent_pose"], before)
                blocked = True
                break
        obs, _ = act(env, Action.RotateLeft, obs)
    assert moved and blocked
    for look, limit in ((Action.LookDown, 60.0), (Action.LookUp, -30.0)):
        for _ in range(8):
            obs, info = act(env, look, obs)
        assert obs["agent_pose"][3] == limit and not info["last_action_success"] and "limit" in info["error"]


def test_stop_ends_the_episode(env):
    obs, _ = start(env, "Kitchen")
    _, _, terminated, truncated, info = env.step({"action": int(Action.Stop), "mask": None})
    assert terminated and not truncated and info["last_action_success"]


# ---------------------------------------------------------------------------------------------- interaction


@pytest.mark.parametrize("room", ROOMS)
def test_pickup_and_put(env, room):
    obs, _ = start(env, room)
    held, obs = pick_any(env)
    assert env.world.held == held.object_id and held.flags["isPickedUp"]
    obs = env.step({"action": int(Action.RotateLeft)})[0]
    assert obs["held"] == held.instance_id
    other = next(o for o in objects(env, lambda o: o.cls.pickupable and o is not held))
    seen = env.teleport_to_view(other.object_id)
    if seen is not None:
        _, info = act(env, Action.PickupObject, seen, other)
        assert not info["last_action_success"] and "already holding" in info["error"]
    targets = objects(env, lambda o: o.fixed and o.cls.can_hold(held.cls.name) and "openable" not in o.cls.affordances)
    for receptacle in targets:
        obs = env.teleport_to_view(receptacle.object_id)
        if obs is None:
            continue
        obs, info = act(env, Action.PutObject, obs, receptacle)
        if info["last_action_success"]:
            break
    assert info["last_action_success"], info["error"]
    assert env.world.held is None and held.parent == receptacle.object_id
    zmin = min(np.asarray(z.min)[2] for z in receptacle.cls.receptacle.zones)
    assert held.pose().p[2] > receptacle.pose().p[2] + zmin - 0.03, "the put object fell through"
    obs, info = act(env, Action.PutObject, obs, receptacle)
    assert not info["last_action_success"] and "hand is empty" in info["error"]


@pytest.mark.parametrize("room", ROOMS)
def test_pickup_failures_change_nothing(env, room):
    obs, _ = start(env, room)
    furniture, obs = first_viewable(env, lambda o: o.fixed and not o.cls.pickupable and o.interactable)
    before = {o.object_id: o.pose().p.copy() for o in env.world.active() if not o.fixed}
    obs, info = act(env, Action.PickupObject, obs, furniture)
    assert not info["last_action_success"] and "not pickupable" in info["error"]
    obs, info = act(env, Action.PickupObject, obs, None)
    assert not info["last_action_success"] and "Bad interact mask" in info["error"]
    assert env.world.held is None
    after = {o.object_id: o.pose().p for o in env.world.active() if not o.fixed}
    assert all(np.allclose(before[k], after[k], atol=5e-3) for k in before)


@pytest.mark.parametrize("room", ROOMS)
def test_open_close_and_put_into_closed(env, room):
    obs, _ = start(env, room, plan=OPENABLE_ROOMS[room])
    openables = objects(env, lambda o: "openable" in o.cls.affordances)
    assert openables, f"floor plan {OPENABLE_ROOMS[room]} has nothing to open"
    target = openables[0]
    obs = view(env, target)
    closed_q = float(target.entity.get_qpos()[0, 0])
    obs, info = act(env, Action.CloseObject, obs, target)
    assert not info["last_action_success"] and "already closed" in info["error"]
    obs, info = act(env, Action.OpenObject, obs, target)
    assert info["last_action_success"] and target.flags["isOpen"]
    order = list(env.world.catalog.attribute_order)
    assert target.attributes(env.world.catalog)[order.index("isOpen")] == 1, "the 23-d vector follows the state"
    assert float(target.entity.get_qpos()[0, 0]) > closed_q + 0.2, "the joint did not move"
    obs, info = act(env, Action.OpenObject, obs, target)
    assert not info["last_action_success"] and "already open" in info["error"]
    obs = view(env, target)
    obs, info = act(env, Action.CloseObject, obs, target)
    assert info["last_action_success"] and not target.flags["isOpen"]
    assert float(target.entity.get_qpos()[0, 0]) == pytest.approx(closed_q, abs=0.02)


def test_put_into_closed_fridge_fails_and_cooling_counts(env):
    obs, _ = start(env, "Kitchen")
    apple, _ = pick_any(env, lambda o: o.cls.name == "Apple")
    fridge = env.world.by_class("Fridge")[0]
    obs = view(env, fridge)
    obs, info = act(env, Action.PutObject, obs, fridge)
    assert not info["last_action_success"] and "closed" in info["error"]
    obs, info = act(env, Action.OpenObject, obs, fridge)
    obs = view(env, fridge)
    obs, info = act(env, Action.PutObject, obs, fridge)
    assert info["last_action_success"], info["error"]
    assert apple.parent == fridge.object_id and apple.object_id not in env.world.cooled
    obs = view(env, fridge)
    obs, info = act(env, Action.CloseObject, obs, fridge)
    assert info["last_action_success"] and apple.object_id in env.world.cooled and apple.temperature == "Cold"


@pytest.mark.parametrize("room", ROOMS)
def test_toggle_on_and_off(env, room):
    obs, _ = start(env, room)
    target = objects(env, lambda o: "toggleable" in o.cls.affordances and "openable" not in o.cls.affordances)[0]
    obs = view(env, target)
    brightness_off = env.render().mean()
    obs, info = act(env, Action.ToggleObjectOff, obs, target)
    assert not info["last_action_success"] and "already off" in info["error"]
    obs, info = act(env, Action.ToggleObjectOn, obs, target)
    assert info["last_action_success"] and target.flags["isToggled"]
    if target.light is not None:
        assert env.render().mean() > brightness_off, "a lamp switched on must light the room"
    obs = view(env, target)
    obs, info = act(env, Action.ToggleObjectOff, obs, target)
    assert info["last_action_success"] and not target.flags["isToggled"]
    plain, obs = first_viewable(env, lambda o: o.fixed and "toggleable" not in o.cls.affordances and o.interactable)
    obs, info = act(env, Action.ToggleObjectOn, obs, plain)
    assert not info["last_action_success"] and "cannot be toggled" in info["error"]


def test_microwave_heats_and_faucet_cleans(env):
    obs, _ = start(env, "Kitchen", seed=3)
    mug, _ = pick_any(env, lambda o: o.cls.name == "Mug")
    microwave = env.world.by_class("Microwave")[0]
    obs = view(env, microwave)
    for action in (Action.OpenObject, Action.PutObject, Action.CloseObject, Action.ToggleObjectOn):
        obs, info = act(env, action, obs, microwave)
        assert info["last_action_success"], (action, info["error"])
    assert mug.object_id in env.world.heated and mug.temperature == "Hot"
    obs, info = act(env, Action.OpenObject, obs, microwave)
    assert not info["last_action_success"] and "turn" in info["error"]
    obs, info = act(env, Action.ToggleObjectOff, obs, microwave)
    obs, info = act(env, Action.OpenObject, obs, microwave)
    obs = view(env, mug)
    obs, info = act(env, Action.PickupObject, obs, mug)
    assert info["last_action_success"], info["error"]
    mug.flags["isDirty"] = True
    mug.materials.set_dirty(True)
    sink = env.world.by_class("SinkBasin")[0]
    obs = view(env, sink)
    obs, info = act(env, Action.PutObject, obs, sink)
    assert info["last_action_success"], info["error"]
    faucet = env.world.by_class("Faucet")[0]
    obs = view(env, faucet)
    obs, info = act(env, Action.ToggleObjectOn, obs, faucet)
    assert info["last_action_success"] and mug.object_id in env.world.cleaned
    assert not mug.flags["isDirty"] and not mug.materials.is_dirty and mug.flags["isFilledWithLiquid"]


def test_slicing_needs_a_knife_and_makes_pieces(env):
    obs, _ = start(env, "Kitchen")
    apple = env.world.by_class("Apple")[0]
    obs = view(env, apple)
    obs, info = act(env, Action.SliceObject, obs, apple)
    assert not info["last_action_success"] and "knife" in info["error"]
    pick_any(env, lambda o: o.cls.name == "Knife")
    obs = view(env, apple)
    obs, info = act(env, Action.SliceObject, obs, apple)
    assert info["last_action_success"], info["error"]
    pieces = [env.world.objects[p] for p in apple.pieces]
    assert not apple.active and apple.flags["isSliced"] and all(p.active and p.parent == apple.parent for p in pieces)
    assert all("AppleSliced" in p.object_id for p in pieces)
    seen = [p for p in pieces if p.instance_id in np.unique(obs["segmentation"])]
    assert seen, "the slices must be visible"
    obs, info = act(env, Action.SliceObject, obs, seen[0])
    assert not info["last_action_success"] and "not sliceable" in info["error"]


@pytest.mark.parametrize("room", ["LivingRoom", "Bedroom", "Bathroom"])
def test_slicing_fails_without_a_knife_in_other_rooms(env, room):
    obs, _ = start(env, room)
    target, obs = first_viewable(env, lambda o: o.cls.pickupable)
    obs, info = act(env, Action.SliceObject, obs, target)
    assert not info["last_action_success"] and "knife" in info["error"]


def test_objects_beyond_reach_cannot_be_used(env):
    obs, _ = start(env, "LivingRoom")
    for _ in range(8):
        far = [
            i
            for i in np.unique(obs["segmentation"])
            if i in env.sim.instances
            and env.sim.instances[i].interactable
            and env.sim.instances[i].distance_to(env.sim.agent.camera_pose().p) > 1.5
        ]
        if far:
            break
        obs, _ = act(env, Action.RotateLeft, obs)
    assert far, "some furniture should be farther than 1.5 m"
    obj = env.sim.instances[far[0]]
    obs, info = act(env, Action.OpenObject, obs, obj)
    assert not info["last_action_success"] and "too far away" in info["error"]


# ---------------------------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "action, message",
    [
        ({"action": 13, "mask": None}, "unknown action id 13"),
        ({"action": -1}, "unknown action id -1"),
        ({"action": "PickupObject"}, "must be an integer id"),
        ({"action": 1.5}, "must be an integer id"),
        (3, "must be a dict"),
        ({"action": int(Action.PickupObject)}, "needs an interaction mask"),
        ({"action": int(Action.PickupObject), "mask": np.zeros((10, 10), bool)}, "mask has shape"),
        ({"action": int(Action.PutObject), "mask": np.full((300, 300), np.nan)}, "NaN"),
        ({"action": int(Action.PutObject), "mask": np.zeros((300, 300), np.float32)}, "dtype"),
        ({"action": int(Action.PutObject), "mask": np.full((300, 300), 2, np.uint8)}, "only 0 and 1"),
        ({"action": np.timedelta64(1, "s")}, "must be an integer id"),
        ({"action": int(Action.PutObject), "mask": np.zeros((300, 300), "m8")}, "dtype .*timedelta64"),
    ],
)
def test_malformed_actions_raise_and_leave_the_env_usable(env, action, message):
    obs, _ = start(env, "Bathroom")
    with pytest.raises(ValueError, match=message):
        env.step(action)
    obs, _, _, _, info = env.step({"action": int(Action.RotateLeft), "mask": np.zeros((300, 300), bool)})
    assert info["last_action_success"] and env.observation_space.contains(obs)


@pytest.mark.parametrize(
    "seed, options, message",
    [
        (-1, None, r"seed must be an integer in \[0, 4294967296\), got -1"),
        (1.5, None, "seed must be an integer, got 1.5 of type float"),
        (True, None, "seed must be an integer, got the bool True"),
        (0, [1], "options must be a dict, got list"),
        (0, {"floor_plan": 1.5}, "floor_plan must be an integer, got 1.5"),
        (0, {"floor_plan": None}, "floor_plan must be an integer, got None"),
        (0, {"required_objects": {"Nope": 1}}, "'Nope', which is no object class"),
        (0, {"required_objects": {"Apple": -1}}, r"required_objects\['Apple'\] must be an integer >= 0, got -1"),
        (0, {"required_objects": [1]}, "required_objects must be a dict of class -> count"),
    ],
)
def test_malformed_resets_raise_and_leave_the_env_usable(env, seed, options, message):
    start(env, "Bathroom")
    with pytest.raises(ValueError, match=message):
        env.reset(seed=seed, options=options)
    obs, info = env.reset(seed=np.int64(0))
    assert info["floor_plan"] == ROOMS["Bathroom"] and env.observation_space.contains(obs)


# ---------------------------------------------------------------------------------------------- determinism


def test_same_seed_same_episode(env):
    first, _ = start(env, "Kitchen", seed=11)
    poses = {o.object_id: o.pose().p.copy() for o in env.world.active() if not o.fixed}
    act(env, Action.RotateLeft, first)
    pick_any(env)
    second, _ = start(env, "Kitchen", seed=11)
    assert set(poses) == {o.object_id for o in env.world.active() if not o.fixed}
    for o in env.world.active():
        if not o.fixed:
            assert np.allclose(o.pose().p, poses[o.object_id], atol=1e-4), o.object_id
    for key in ("rgb", "depth", "segmentation", "agent_pose"):
        assert np.array_equal(first[key], second[key]), key
    third, _ = start(env, "Kitchen", seed=12)
    assert not np.array_equal(first["rgb"], third["rgb"])


def test_reset_closes_what_the_last_episode_opened(env):
    """An episode opens a drawer, the next one on the same floor plan must not see it (open, or
    swinging open again under the drive that held it) while its flags say closed."""
    first, _ = start(env, "Kitchen", seed=11)
    target = objects(env, lambda o: "openable" in o.cls.affordances)[0]
    obs = view(env, target)
    obs, info = act(env, Action.OpenObject, obs, target)
    assert info["last_action_success"]
    second, _ = start(env, "Kitchen", seed=11)
    for key in ("rgb", "depth", "segmentation"):
        assert np.array_equal(first[key], second[key]), key
    for _ in range(3):
        act(env, Action.RotateLeft, second)
    for obj in env.world.objects.values():
        if obj.articulated:
            assert not obj.flags["isOpen"] and np.abs(obj.entity.get_qpos()).max() < 1e-6, obj.object_id
            assert all(joint.stiffness == 0.0 for joint in obj.entity.active_joints), obj.object_id


def test_floor_plan_change_rebuilds_the_room(env):
    obs, info = start(env, "Kitchen")
    kitchen_classes = {o.cls.name for o in env.world.objects.values()}
    obs, info = start(env, "Bathroom")
    classes = {o.cls.name for o in env.world.objects.values()}
    assert info["floor_plan"] == 401 and "Toilet" in classes and "Fridge" not in classes and "Fridge" in kitchen_classes


@pytest.mark.parametrize("room", ROOMS)
def test_settled_objects_do_not_interpenetrate(env, room):
    start(env, room, seed=4)
    env.sim.scene.step()
    active = {o.entity._objs[0] for o in env.world.active() if not o.fixed}
    worst = 0.0
    for contact in env.sim.scene.get_contacts():
        entities = {body.entity for body in contact.bodies}
        if entities & active:
            worst = min([worst] + [point.separation for point in contact.points])
    assert worst > -5e-3, f"objects interpenetrate by {-worst * 1000:.1f} mm"
    for obj in env.world.active():
        if not obj.fixed:
            assert obj.parent is not None and obj.pose().p[2] > 0.0, obj.object_id


def _walk(env, moves, framed: bool):
    obs, _ = start(env, "Kitchen")
    before = env.sim.instance_segmentation().copy()
    for move in moves[:-1]:
        if framed:
            act(env, move, obs)
        else:
            env.sim.step_without_frame(move)
            assert np.array_equal(env.sim.instance_segmentation(), before), "the last frame stays the one before"
    obs, _ = act(env, moves[-1], obs)
    return obs, env.sim.get_state_dict()


def test_moves_without_frames_end_in_the_world_that_steps_end_in(env):
    moves = [
        Action.RotateLeft,
        Action.MoveAhead,
        Action.MoveAhead,
        Action.LookDown,
        Action.RotateRight,
        Action.MoveAhead,
    ]
    framed_obs, framed = _walk(env, moves, framed=True)
    obs, state = _walk(env, moves, framed=False)
    assert torch.equal(state["nav"], framed["nav"])
    for key, value in framed["world"].items():
        assert torch.equal(state["world"][key], value), key
    for group in ("actors", "articulations"):
        for name, value in framed[group].items():
            assert torch.equal(state[group][name], value), name
    assert np.array_equal(obs["segmentation"], framed_obs["segmentation"])
    assert np.array_equal(obs["rgb"], framed_obs["rgb"])
    with pytest.raises(ValueError, match="PickupObject is an interaction"):
        env.sim.step_without_frame(Action.PickupObject)
