"""The household world as a ManiSkill environment, and its gymnasium face.

Two layers, one direction of data:

* ``HouseholdSimEnv`` is a ManiSkill ``BaseEnv``: it builds a floor plan (``_load_scene``), places an
  episode's objects (``_initialize_episode``) and executes ALFRED's actions in ``_step_action``;
  its observations are ManiSkill's batched torch sensor data. It is registered with ManiSkill as
  ``VSGM-HouseholdSim-v0``.
* ``HouseholdEnv`` is the gymnasium env users make with ``gymnasium.make("VSGM-Household-v0")``.
  Like ALFRED's ThorEnv it speaks numpy, unbatched: the action is
  ``Dict(action=Discrete(13), mask=MultiBinary((H, W)))`` and the observation holds RGB, depth in
  metres, instance segmentation with its class table and state flags, camera intrinsics and pose,
  the robot's pose and the held object (or RGB only, ``obs_mode="rgb"``, for leaderboard-style
  evaluation).
  Malformed actions raise ``ValueError``; semantically invalid ones fail as in ALFRED, with
  ``info["last_action_success"] = False`` and ``info["error"]``.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import sapien
import torch
from gymnasium import spaces

from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs.types import SimConfig

from vsgm_bench.envs import robot as _robot  # noqa: F401  (registers the agent)
from vsgm_bench.envs.actions import (ACTIONS, HEADINGS, HORIZON_STEP, INTERACTION_DISTANCE, Action,
                                     NavState, rank_instances, validate_action)
from vsgm_bench.envs.catalog import STATE_FLAGS, load_catalog
from vsgm_bench.envs.floor_plans import WALL_HEIGHT, WALL_THICKNESS, FloorPlan, Placement, room_type_of
from vsgm_bench.envs.floor_plans import floor_plan as build_floor_plan
from vsgm_bench.envs.objects import configure_actor_builder, configure_articulation_builder
from vsgm_bench.envs.placement import populate
from vsgm_bench.envs.robot import EYE_HEIGHT, HORIZON_LIMITS, HouseholdRobot
from vsgm_bench.envs.world import SETTLE_STEPS, ActionResult, HouseholdWorld, WorldObject, set_visible

POOL_INSTANCES = 2
"""Instances of each small-object class built per floor plan (episodes place 0-2 of them)."""

MAX_INSTANCES = 256
"""Size of the instance-class table in observations; instance ids are < this."""

STRUCTURE_CLASSES = ("Floor", "Wall", "Robot")
"""Segmentation classes that are not catalog objects."""

HEAD_FOV = math.radians(90)
"""Vertical field of view of the head camera (AI2-THOR's default)."""

MIN_VISIBLE_PIXELS = 10
"""ALFRED's MIN_VISIBLE_PIXELS: fewer pixels in the frame and an object does not count as seen."""

NAV_SETTLE_STEPS = 5
"""Physics substeps after a navigation action (objects still falling keep falling)."""


class _HiddenFromHeadCamera:
    """Hides the robot's own body while the head camera captures (AI2-THOR's agent does not see
    itself); ManiSkill calls ``hide_visual``/``show_visual`` on everything in ``_hidden_objects``."""

    def __init__(self, robot: HouseholdRobot):
        self.bodies = [link._objs[0].entity.find_component_by_type(sapien.render.RenderBodyComponent)
                       for link in robot.robot.links]
        self.bodies = [b for b in self.bodies if b is not None]

    def hide_visual(self) -> None:
        for body in self.bodies:
            body.visibility = 0.0

    def show_visual(self) -> None:
        for body in self.bodies:
            body.visibility = 1.0


def instance_class_names() -> list[str]:
    """Class index -> name for ``instance_class`` and segmentation tables."""
    return list(load_catalog().names()) + list(STRUCTURE_CLASSES)


def _pose(x: float, y: float, z: float, yaw: float) -> sapien.Pose:
    return sapien.Pose([x, y, z], [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def _object_id(cls: str, x: float, y: float, z: float) -> str:
    """AI2-THOR-style object id: class and position, e.g. ``Fridge|+0.37|+2.31|+0.00``."""
    return f"{cls}|{x:+.2f}|{y:+.2f}|{z:+.2f}"


@register_env("VSGM-HouseholdSim-v0", max_episode_steps=1000)
class HouseholdSimEnv(BaseEnv):
    """**Task Description:** a numbered household room (AI2-THOR-style floor plan) that a robot
    explores and changes with ALFRED's 13 low-level actions. No goal: task envs add one.

    **Randomizations:** the floor plan is fixed by its number; per episode (seeded), which small
    objects appear, on/in which receptacles, whether dishes are dirty, and the robot's start cell,
    heading and camera horizon.

    **Success Conditions:** none (the base world never succeeds).
    """

    SUPPORTED_ROBOTS = ["vsgm_household_robot"]
    SUPPORTED_REWARD_MODES = ("sparse", "none")
    agent: HouseholdRobot

    def __init__(self, *args, floor_plan: int = 1, width: int = 300, height: int = 300,
                 render_size: int = 480, **kwargs):
        room_type_of(floor_plan)
        self.plan: FloorPlan = build_floor_plan(floor_plan)
        self.image_size = (int(height), int(width))
        self.render_size = int(render_size)
        self.catalog = load_catalog()
        self.world: HouseholdWorld | None = None
        self.nav = NavState(0, 0, 0)
        self.last_result = ActionResult(True)
        kwargs.setdefault("obs_mode", "rgb+depth+segmentation")
        kwargs.setdefault("sim_backend", "physx_cpu")
        kwargs.setdefault("render_backend", "cpu")
        super().__init__(*args, robot_uids="vsgm_household_robot", **kwargs)

    # ------------------------------------------------------------------ configuration
    @property
    def _default_sim_config(self):
        return SimConfig(sim_freq=100, control_freq=20)

    @property
    def _default_sensor_configs(self):
        height, width = self.image_size
        return [CameraConfig("head_camera", pose=sapien.Pose(), width=width, height=height, fov=HEAD_FOV,
                             near=0.05, far=25.0, mount=self.agent.camera_link)]

    @property
    def _default_human_render_camera_configs(self):
        sx, sy = self.plan.size
        eye = [0.25, 0.25, WALL_HEIGHT - 0.15]
        target = [sx * 0.6, sy * 0.6, 0.4]
        return CameraConfig("third_person", sapien_utils.look_at(eye, target), self.render_size,
                            self.render_size, math.radians(75), 0.05, 30.0)

    def set_floor_plan(self, number: int) -> bool:
        """Selects the floor plan the next reconfiguring reset builds; True if it changed."""
        room_type_of(number)
        changed = number != self.plan.number
        self.plan = build_floor_plan(number)
        return changed

    # ------------------------------------------------------------------ building (per floor plan)
    def _load_agent(self, options: dict):
        super()._load_agent(options, sapien.Pose())

    def _load_scene(self, options: dict):
        self.world = HouseholdWorld(self.catalog, self.scene)
        self._structure_ids: dict[int, str] = {}
        self._build_room()
        for placement in self.plan.furniture:
            self._build_furniture(placement)
        self._build_pool()

    def _static_box(self, name: str, half: list[float], center: list[float], rgba, structure: str) -> None:
        builder = self.scene.create_actor_builder()
        builder.add_box_collision(half_size=half)
        builder.add_box_visual(half_size=half, material=sapien.render.RenderMaterial(base_color=list(rgba), roughness=0.9))
        builder.initial_pose = sapien.Pose(center)
        actor = builder.build_static(name=name)
        self._structure_ids[int(actor.per_scene_id[0])] = structure

    def _build_room(self) -> None:
        sx, sy = self.plan.size
        recipe = self.plan.recipe
        t, h = WALL_THICKNESS, WALL_HEIGHT
        self._static_box("floor", [sx / 2 + t, sy / 2 + t, 0.05], [sx / 2, sy / 2, -0.05], recipe.floor_color, "Floor")
        walls = {"wall_west": ([t / 2, sy / 2 + t, h / 2], [-t / 2, sy / 2, h / 2]),
                 "wall_east": ([t / 2, sy / 2 + t, h / 2], [sx + t / 2, sy / 2, h / 2]),
                 "wall_south": ([sx / 2, t / 2, h / 2], [sx / 2, -t / 2, h / 2]),
                 "wall_north": ([sx / 2, t / 2, h / 2], [sx / 2, sy + t / 2, h / 2])}
        for name, (half, center) in walls.items():
            self._static_box(name, half, center, recipe.wall_color, "Wall")
        fixture = self.scene.create_actor_builder()
        fixture.add_cylinder_visual(sapien.Pose(q=[0.7071068, 0, 0.7071068, 0]), 0.25, 0.02,
                                    material=sapien.render.RenderMaterial(base_color=[1, 1, 1, 1], emission=[3, 3, 3, 1]))
        fixture.initial_pose = sapien.Pose([sx / 2, sy / 2, h - 0.05])
        ceiling_light = fixture.build_static(name="ceiling_light")
        self._structure_ids[int(ceiling_light.per_scene_id[0])] = "Wall"

    def _register(self, object_id: str, cls_name: str, name: str, entity, materials, fixed: bool,
                  host: str | None = None) -> WorldObject:
        obj = WorldObject(object_id=object_id, cls=self.catalog[cls_name], name=name,
                          instance_id=len(self.world.objects) + 1, entity=entity, materials=materials,
                          fixed=fixed, host=host)
        return self.world.add(obj)

    def _build_furniture(self, placement: Placement) -> None:
        cls = self.catalog[placement.cls]
        pose = _pose(placement.x, placement.y, placement.z, placement.yaw)
        if cls.articulated:
            builder = self.scene.create_articulation_builder()
            materials = configure_articulation_builder(builder, self.catalog, cls.name)
            builder.initial_pose = pose
            entity = builder.build(name=placement.name, fix_root_link=True)
        else:
            builder = self.scene.create_actor_builder()
            materials = configure_actor_builder(builder, self.catalog, cls.name)
            builder.initial_pose = pose
            entity = builder.build_static(name=placement.name)
        host = None
        if placement.host is not None:
            host_placement = self.plan.placement(placement.host)
            host = _object_id(host_placement.cls, host_placement.x, host_placement.y, host_placement.z)
        object_id = _object_id(cls.name, placement.x, placement.y, placement.z)
        obj = self._register(object_id, cls.name, placement.name, entity, materials, True, host)
        obj.base_pose = pose
        if cls.light:
            obj.light = self.scene.add_point_light((pose * sapien.Pose(cls.light["at"])).p, [0, 0, 0], shadow=False)
        if cls.name == "Faucet":
            obj.water = self._build_water(pose)

    def _build_water(self, faucet_pose: sapien.Pose):
        """The faucet's running-water stream: render-only, shown while the faucet is on."""
        builder = self.scene.create_actor_builder()
        builder.add_cylinder_visual(sapien.Pose([0.15, 0, 0.11], [0.7071068, 0, 0.7071068, 0]), 0.008, 0.11,
                                    material=sapien.render.RenderMaterial(base_color=[0.55, 0.75, 0.95, 1]))
        builder.initial_pose = faucet_pose
        water = builder.build_kinematic(name=f"water_{len(self.world.objects)}")
        set_visible(water, False)
        return water

    def _build_pool(self) -> None:
        """The small objects episodes draw from, and the slices of the sliceable ones."""
        room = self.plan.room_type
        for cls in self.catalog:
            if cls.kind != "object" or room not in cls.rooms:
                continue
            for k in range(POOL_INSTANCES):
                name = f"{cls.name}_{k + 1}"
                obj = self._build_free(f"{cls.name}|{k + 1}", cls.name, name)
                if cls.slices_into:
                    piece_cls, count = cls.slices_into
                    obj.pieces = tuple(
                        self._build_free(f"{obj.object_id}|{piece_cls}_{p + 1}", piece_cls, f"{name}_{piece_cls}_{p + 1}").object_id
                        for p in range(count))

    def _build_free(self, object_id: str, cls_name: str, name: str) -> WorldObject:
        """A pool object: dynamic, built parked below the floor (``populate`` places it)."""
        builder = self.scene.create_actor_builder()
        materials = configure_actor_builder(builder, self.catalog, cls_name)
        builder.initial_pose = sapien.Pose([0.3 * len(self.world.objects), 0.0, -5.0])
        entity = builder.build(name=name)
        return self._register(object_id, cls_name, name, entity, materials, False)

    def _load_lighting(self, options: dict):
        sx, sy = self.plan.size
        self.scene.set_ambient_light([0.32, 0.32, 0.34])
        self.scene.add_directional_light([0.3, 0.4, -1.0], [1.2, 1.15, 1.1], shadow=False)
        self.scene.add_point_light([sx / 2, sy / 2, WALL_HEIGHT - 0.2], [3.0, 2.9, 2.7], shadow=False)

    def _after_reconfigure(self, options: dict):
        """Maps SAPIEN's per-scene segmentation ids to benchmark instance ids, once per build."""
        lookup = np.zeros(int(max(self.segmentation_id_map) + 1), dtype=np.int32)
        names = instance_class_names()
        self.instance_class = np.full(MAX_INSTANCES, -1, dtype=np.int32)
        structure_instance = {}
        next_id = len(self.world.objects) + 1
        for structure in STRUCTURE_CLASSES:
            structure_instance[structure] = next_id
            self.instance_class[next_id] = names.index(structure)
            next_id += 1
        for seg_id, name in self._structure_ids.items():
            lookup[seg_id] = structure_instance[name]
        for link in self.agent.robot.links:
            lookup[int(link.per_scene_id[0])] = structure_instance["Robot"]
        for obj in self.world.objects.values():
            self.instance_class[obj.instance_id] = names.index(obj.cls.name)
            parts = obj.entity.links if obj.articulated else [obj.entity]
            for part in parts:
                lookup[int(part.per_scene_id[0])] = obj.instance_id
            if obj.water is not None:
                lookup[int(obj.water.per_scene_id[0])] = obj.instance_id
        if next_id >= MAX_INSTANCES:
            raise RuntimeError(f"floor plan {self.plan.number} has {next_id} instances, more than {MAX_INSTANCES}")
        self.segmentation_lookup = lookup
        self._hidden_objects = [_HiddenFromHeadCamera(self.agent)]
        self.instances = {o.instance_id: o for o in self.world.objects.values()}
        self.structure_instances = structure_instance

    # ------------------------------------------------------------------ episodes
    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        rng = np.random.default_rng(int(self._episode_seed[0]))
        self.world.reset_state()
        populate(self.world, rng, required=options.get("required_objects"))
        cells = self.plan.reachable_points()
        i, j = cells[int(rng.integers(len(cells)))]
        self.nav = NavState(i, j, int(rng.integers(4)), 30.0)
        self._apply_nav()
        self.last_result = ActionResult(True)

    def _apply_nav(self) -> None:
        x, y = self.plan.grid_point(self.nav.i, self.nav.j)
        self.agent.teleport(float(x), float(y), self.nav.yaw, math.radians(self.nav.horizon))
        self.world.follow_hand(self.agent.hand_pose())

    # ------------------------------------------------------------------ actions
    def _step_action(self, action):
        """Executes one ALFRED action (a validated ``{"action": Action, "mask": bool array}``)."""
        act, mask = action["action"], action.get("mask")
        self.last_result = self._execute(Action(int(act)), mask)
        steps = SETTLE_STEPS if Action(int(act)).interactive else NAV_SETTLE_STEPS
        for _ in range(steps):
            self.scene.step()
        self.world.finish_settling()
        self.world.follow_hand(self.agent.hand_pose())
        return None

    def _execute(self, act: Action, mask: np.ndarray | None) -> ActionResult:
        if act == Action.Stop:
            return ActionResult(True)
        if not act.interactive:
            return self._navigate(act)
        target = self.resolve_mask(mask)
        if isinstance(target, ActionResult):
            return target
        if act == Action.PickupObject:
            return self.world.pickup(target, self.agent.hand_pose())
        if act == Action.PutObject:
            return self.world.put(target, near=self._gaze_point(mask))
        if act in (Action.OpenObject, Action.CloseObject):
            return self.world.open(target, act == Action.OpenObject)
        if act in (Action.ToggleObjectOn, Action.ToggleObjectOff):
            return self.world.toggle(target, act == Action.ToggleObjectOn)
        return self.world.slice(target)

    def _navigate(self, act: Action) -> ActionResult:
        nav = self.nav
        if act == Action.MoveAhead:
            di, dj = HEADINGS[nav.heading]
            if not self.plan.is_reachable(nav.i + di, nav.j + dj):
                return ActionResult(False, "MoveAhead blocked: furniture or a wall is in the way")
            nav.i, nav.j = nav.i + di, nav.j + dj
        elif act in (Action.RotateLeft, Action.RotateRight):
            nav.heading = (nav.heading + (1 if act == Action.RotateLeft else -1)) % 4
        else:
            horizon = nav.horizon + (HORIZON_STEP if act == Action.LookDown else -HORIZON_STEP)
            if not HORIZON_LIMITS[0] <= horizon <= HORIZON_LIMITS[1]:
                return ActionResult(False, f"{act.name} would pass the camera limit ({horizon:+.0f}°)")
            nav.horizon = horizon
        self._apply_nav()
        return ActionResult(True)

    def instance_segmentation(self, obs=None) -> np.ndarray:
        """A frame's segmentation as benchmark instance ids (H, W) int32 (default: the last frame,
        the one the agent chose its mask on)."""
        obs = self._last_obs if obs is None else obs
        raw = obs["sensor_data"]["head_camera"]["segmentation"][0, ..., 0].cpu().numpy()
        return self.segmentation_lookup[np.clip(raw, 0, len(self.segmentation_lookup) - 1)]

    def sees(self, obj: WorldObject, obs=None, min_pixels: int = MIN_VISIBLE_PIXELS) -> bool:
        """Whether ``obj`` shows in a frame (default: the last one) with at least ``min_pixels``
        pixels and is within reach of the camera."""
        pixels = int((self.instance_segmentation(obs) == obj.instance_id).sum())
        return pixels >= min_pixels and obj.distance_to(self.agent.camera_pose().p) <= INTERACTION_DISTANCE

    def preview(self, nav: NavState):
        """Teleports to ``nav`` and captures the frame there, as the new last frame (privileged)."""
        self.set_nav(nav)
        self._last_obs = self.get_obs()
        return self._last_obs

    def update_visibility(self, obs) -> None:
        """AI2-THOR's ``visible`` flag: in the frame (``MIN_VISIBLE_PIXELS``) and within reach."""
        ids, counts = np.unique(self.instance_segmentation(obs), return_counts=True)
        seen = {int(i) for i, c in zip(ids, counts) if c >= MIN_VISIBLE_PIXELS}
        camera = self.agent.camera_pose().p
        for obj in self.world.objects.values():
            obj.flags["visible"] = (obj.instance_id in seen and obj.active
                                    and obj.distance_to(camera) <= INTERACTION_DISTANCE)

    def resolve_mask(self, mask: np.ndarray) -> WorldObject | ActionResult:
        """ALFRED's va_interact: the best-IoU interactable object under the mask, within reach."""
        ranked = rank_instances(mask, self.instance_segmentation())
        held = self.world.objects[self.world.held].instance_id if self.world.held else None
        camera = self.agent.camera_pose().p
        for instance_id in ranked:
            obj = self.instances.get(instance_id)
            if obj is None or instance_id == held or not obj.interactable or not obj.active:
                continue
            distance = obj.distance_to(camera)
            if distance > INTERACTION_DISTANCE:
                return ActionResult(False, f"{obj.object_id} is too far away ({distance:.2f} m > {INTERACTION_DISTANCE} m)",
                                    obj.object_id)
            return obj
        return ActionResult(False, "Bad interact mask. Couldn't locate target object")

    def _gaze_point(self, mask: np.ndarray) -> np.ndarray:
        """World point under the mask's centroid (where a put should land)."""
        rows, cols = np.nonzero(mask)
        depth = self._last_obs["sensor_data"]["head_camera"]["depth"][0, ..., 0].cpu().numpy() / 1000.0
        r, c = int(rows.mean()), int(cols.mean())
        params = self._last_obs["sensor_param"]["head_camera"]
        intrinsic = params["intrinsic_cv"][0].cpu().numpy()
        cam2world = np.linalg.inv(np.vstack([params["extrinsic_cv"][0].cpu().numpy(), [0, 0, 0, 1]]))
        z = float(depth[r, c]) or 1.0
        point = np.array([(c - intrinsic[0, 2]) * z / intrinsic[0, 0], (r - intrinsic[1, 2]) * z / intrinsic[1, 1], z, 1.0])
        return (cam2world @ point)[:3]

    # ------------------------------------------------------------------ privileged views (experts, tests)
    def furniture_of(self, obj: WorldObject) -> WorldObject:
        """The fixed piece of furniture an object rests on, following parents up."""
        while not obj.fixed and obj.parent is not None:
            obj = self.world.objects[obj.parent]
        if obj.host is not None:
            obj = self.world.objects[obj.host]
        return obj

    def candidate_views(self, obj: WorldObject) -> list[NavState]:
        """Grid poses near the object's furniture, turned and tilted towards the object, nearest first."""
        furniture = self.furniture_of(obj)
        if not furniture.fixed:
            return []
        centre = obj.world_aabb().mean(axis=0)
        views = []
        for i, j in self.plan.approach_points(furniture.name):
            x, y = self.plan.grid_point(i, j)
            dx, dy = centre[0] - x, centre[1] - y
            heading = int(round(math.atan2(dy, dx) / (math.pi / 2))) % 4
            forward = abs(dx) if heading % 2 == 0 else abs(dy)
            pitch = math.degrees(math.atan2(EYE_HEIGHT - centre[2], max(forward, 0.05)))
            horizon = float(np.clip(round(pitch / HORIZON_STEP) * HORIZON_STEP, *HORIZON_LIMITS))
            views.append((math.hypot(dx, dy), NavState(int(i), int(j), heading, horizon)))
        return [v for _, v in sorted(views, key=lambda item: item[0])]

    def set_nav(self, nav: NavState) -> None:
        """Teleports the robot to a grid pose (privileged: experts and tests, not agents)."""
        self.nav = NavState(nav.i, nav.j, nav.heading, nav.horizon)
        self._apply_nav()

    # ------------------------------------------------------------------ evaluation
    def evaluate(self):
        false = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        return dict(success=false, fail=false.clone())


def _observation_space(mode: str, height: int, width: int, num_classes: int) -> spaces.Dict:
    rgb = spaces.Box(0, 255, (height, width, 3), np.uint8)
    if mode == "rgb":
        return spaces.Dict(rgb=rgb)
    return spaces.Dict(
        rgb=rgb,
        depth=spaces.Box(0.0, np.inf, (height, width), np.float32),
        segmentation=spaces.Box(0, MAX_INSTANCES - 1, (height, width), np.int32),
        instance_class=spaces.Box(-1, num_classes - 1, (MAX_INSTANCES,), np.int32),
        instance_state=spaces.Box(0.0, 1.0, (MAX_INSTANCES, len(STATE_FLAGS)), np.float32),
        camera_intrinsics=spaces.Box(-np.inf, np.inf, (3, 3), np.float32),
        camera_pose=spaces.Box(-np.inf, np.inf, (4, 4), np.float32),
        agent_pose=spaces.Box(-np.inf, np.inf, (4,), np.float32),
        held=spaces.Discrete(MAX_INSTANCES),
    )


OBS_MODES = ("rgb+depth+segmentation", "rgb")
"""Full observations (privileged channels for training and analysis) or RGB only (leaderboard)."""


class HouseholdEnv(gym.Env):
    """``VSGM-Household-v0``: the household world with ALFRED's action interface, in numpy.

    Args:
        floor_plan: AI2-THOR-style floor plan number (1-30, 201-230, 301-330, 401-430).
        obs_mode: ``"rgb+depth+segmentation"`` (default) or ``"rgb"``.
        width, height: head-camera resolution (300x300 as ALFRED by default).
        render_mode: ``"rgb_array"`` for the third-person view from ``render()``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(self, floor_plan: int = 1, obs_mode: str = "rgb+depth+segmentation", width: int = 300,
                 height: int = 300, render_mode: str | None = None, render_size: int = 480):
        if obs_mode not in OBS_MODES:
            raise ValueError(f"unknown obs_mode {obs_mode!r}; choose from {', '.join(OBS_MODES)}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"unknown render_mode {render_mode!r}; only 'rgb_array' is supported")
        if width < 16 or height < 16:
            raise ValueError(f"resolution {width}x{height} is too small (at least 16x16)")
        self.obs_mode = obs_mode
        self.render_mode = render_mode
        self.sim = HouseholdSimEnv(floor_plan=floor_plan, width=width, height=height, render_size=render_size,
                                   render_mode="rgb_array")
        self.mask_shape = (height, width)
        self.class_names = instance_class_names()
        self.observation_space = _observation_space(obs_mode, height, width, len(self.class_names))
        self.action_space = spaces.Dict(action=spaces.Discrete(len(ACTIONS)), mask=spaces.MultiBinary([height, width]))

    @property
    def world(self) -> HouseholdWorld:
        return self.sim.world

    @property
    def floor_plan(self) -> FloorPlan:
        return self.sim.plan

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Starts an episode. ``options``: ``floor_plan`` (rebuilds the room when it changes),
        ``required_objects`` (class -> minimum count, for task samplers)."""
        super().reset(seed=seed)
        options = dict(options or {})
        if "floor_plan" in options and self.sim.set_floor_plan(int(options.pop("floor_plan"))):
            options["reconfigure"] = True
        raw, _ = self.sim.reset(seed=seed, options=options)
        self.sim.update_visibility(raw)
        return self._observation(raw), self._info()

    def step(self, action):
        act, mask = validate_action(action, self.mask_shape)
        raw, _, _, _, _ = self.sim.step({"action": act, "mask": mask})
        self.sim.update_visibility(raw)
        terminated = act == Action.Stop
        return self._observation(raw), 0.0, terminated, False, self._info()

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return self.sim.render()[0].cpu().numpy()

    def close(self):
        self.sim.close()

    def teleport_to_view(self, object_id: str, min_pixels: int = 30) -> dict[str, Any] | None:
        """Moves the robot to the nearest grid pose from which ``object_id`` is seen within reach and
        returns the new observation, or None. Privileged (it reads the world state): for experts,
        samplers and tests, never for agents under evaluation."""
        obj = self.world.objects[object_id]
        for view in self.sim.candidate_views(obj):
            raw = self.sim.preview(view)
            if self.sim.sees(obj, raw, min_pixels):
                return self._observation(raw)
        return None

    def _info(self) -> dict[str, Any]:
        result = self.sim.last_result
        return {"last_action_success": result.success, "error": result.error, "target": result.target,
                "floor_plan": self.sim.plan.number, "room_type": self.sim.plan.room_type,
                "held": self.world.held}

    def instance_table(self) -> dict[int, tuple[str, str]]:
        """Instance id -> (class, object id) for every instance of the current floor plan."""
        table = {o.instance_id: (o.cls.name, o.object_id) for o in self.world.objects.values()}
        table.update({i: (name, name) for name, i in self.sim.structure_instances.items()})
        return table

    def _instance_state(self) -> np.ndarray:
        """(MAX_INSTANCES, len(STATE_FLAGS)) float32: each instance's AI2-THOR state flags (catalog
        ``STATE_FLAGS`` order), the privileged state part of the VSGM attribute vector A."""
        state = np.zeros((MAX_INSTANCES, len(STATE_FLAGS)), dtype=np.float32)
        for obj in self.world.objects.values():
            state[obj.instance_id] = [obj.flags[flag] for flag in STATE_FLAGS]
        return state

    def _observation(self, raw) -> dict[str, Any]:
        camera = raw["sensor_data"]["head_camera"]
        rgb = camera["rgb"][0].cpu().numpy()
        if self.obs_mode == "rgb":
            return {"rgb": rgb}
        params = raw["sensor_param"]["head_camera"]
        extrinsic = np.vstack([params["extrinsic_cv"][0].cpu().numpy(), [0, 0, 0, 1]])
        nav = self.sim.nav
        x, y = self.sim.plan.grid_point(nav.i, nav.j)
        held = self.world.objects[self.world.held].instance_id if self.world.held else 0
        return {
            "rgb": rgb,
            "depth": (camera["depth"][0, ..., 0].cpu().numpy().astype(np.float32) / 1000.0),
            "segmentation": self.sim.instance_segmentation(raw),
            "instance_class": self.sim.instance_class.copy(),
            "instance_state": self._instance_state(),
            "camera_intrinsics": params["intrinsic_cv"][0].cpu().numpy().astype(np.float32),
            "camera_pose": np.linalg.inv(extrinsic).astype(np.float32),
            "agent_pose": np.array([x, y, nav.heading * 90.0, nav.horizon], dtype=np.float32),
            "held": held,
        }


gym.register("VSGM-Household-v0", entry_point=HouseholdEnv, max_episode_steps=1000)
