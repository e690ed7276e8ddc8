"""The household world as a ManiSkill environment, and its gymnasium face.

Two layers, one direction of data:

* ``HouseholdSimEnv`` is a ManiSkill ``BaseEnv``: its scene builder (``envs.scene_builder``) builds
  a floor plan (``_load_scene``) and places an episode's objects (``_initialize_episode``); the env
  executes ALFRED's actions in ``_step_action`` and keeps the world's ``visible`` flags up to date
  after every reset and step. Its observations are ManiSkill's batched torch sensor data. It is
  registered with ManiSkill as ``VSGM-HouseholdSim-v0``.
* ``HouseholdEnv`` is the gymnasium env users make with ``gymnasium.make("VSGM-Household-v0")``.
  Like ALFRED's ThorEnv it speaks numpy, unbatched: the action is
  ``Dict(action=Discrete(13), mask=MultiBinary((H, W)))`` and the observation holds RGB, depth in
  metres, instance segmentation with its class table and state flags, camera intrinsics and pose,
  the robot's pose and the held object; ``obs_mode="rgbd"`` leaves out the privileged channels
  (segmentation, class table, state flags: what an RGB-D robot has) and tells only whether the
  hand holds something (``held`` 0/1, not the instance id), ``obs_mode="rgb"`` gives RGB
  only, for leaderboard-style evaluation.
  Malformed actions raise ``ValueError``; semantically invalid ones fail as in ALFRED, with
  ``info["last_action_success"] = False`` and ``info["error"]``.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector.utils import batch_space
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import common, sapien_utils
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs.types import SimConfig

from vsgm_bench.envs import robot as _robot  # noqa: F401  (registers the agent)
from vsgm_bench.envs.actions import (
    HEADINGS,
    HORIZON_STEP,
    INTERACTION_DISTANCE,
    Action,
    NavState,
    action_space,
    rank_instances,
    validate_action,
)
from vsgm_bench.envs.camera import (
    HEAD_CAMERA,
    HiddenFromHeadCamera,
    camera_to_world,
    depth_to_metres,
    head_camera_config,
    mask_centroid_point,
)
from vsgm_bench.envs.catalog import STATE_FLAGS, Catalog, load_catalog
from vsgm_bench.envs.floor_plans import WALL_HEIGHT, FloorPlan, load_floor_plan, room_type_of
from vsgm_bench.envs.robot import EYE_HEIGHT, HORIZON_LIMITS, HouseholdRobot
from vsgm_bench.envs.scene_builder import MAX_INSTANCES, HouseholdSceneBuilder, instance_class_names
from vsgm_bench.envs.world import SETTLE_STEPS, ActionResult, HouseholdWorld, WorldObject

MAX_STEPS = 1000
"""ALFRED's episode limit (its ``max_steps``): the registered envs truncate after this many steps."""

MIN_VISIBLE_PIXELS = 10
"""ALFRED's MIN_VISIBLE_PIXELS: fewer pixels in the frame and an object does not count as seen."""

NAV_SETTLE_STEPS = 5
"""Physics substeps after a navigation action (objects still falling keep falling)."""

SIM_TEXTURES = ("depth", "segmentation")
"""Camera textures the sim itself needs: segmentation resolves interaction masks and visibility,
depth the point a put aims at."""


@register_env("VSGM-HouseholdSim-v0", max_episode_steps=MAX_STEPS)
class HouseholdSimEnv(BaseEnv):
    """**Task Description:** a numbered household room (AI2-THOR-style floor plan) that a robot
    explores and changes with ALFRED's 13 low-level actions. No goal: task envs add one.

    **Randomizations:** the floor plan is fixed by its number; per episode (seeded), which small
    objects appear, on/in which receptacles, whether dishes are dirty, and the robot's start cell,
    heading and camera horizon.

    **Success Conditions:** none (the base world never succeeds).

    The ManiSkill layer, for ManiSkill users (batched torch observations, one sub-scene); most users
    want its numpy face ``HouseholdEnv`` (``VSGM-Household-v0``) or a task env. Tasks and the expert
    read and change object states through ``world``. Its action is the benchmark's
    (``single_action_space``; ``action_space`` is ManiSkill's batched layout of it, and ``step`` takes
    either), and ``get_state_dict`` holds the whole episode, the world's state with the physics
    (docs/WORLD.md).

    Args:
        floor_plan: AI2-THOR-style floor plan number (1-30, 201-230, 301-330, 401-430).
        width, height: head-camera resolution.
        render_size: side of the third-person view of ``render()``.
        **kwargs: ManiSkill's ``BaseEnv`` arguments; ``obs_mode`` must include depth and
            segmentation (default ``"rgb+depth+segmentation"``).
    """

    SUPPORTED_ROBOTS = ["vsgm_household_robot"]
    SUPPORTED_REWARD_MODES = ("sparse", "none")
    agent: HouseholdRobot

    def __init__(
        self, *args, floor_plan: int = 1, width: int = 300, height: int = 300, render_size: int = 480, **kwargs
    ):
        room_type_of(floor_plan)
        if kwargs.get("num_envs", 1) != 1:
            raise ValueError(f"the household sim has one sub-scene (num_envs=1), got num_envs={kwargs['num_envs']}")
        kwargs.setdefault("obs_mode", "rgb+depth+segmentation")
        missing = [t for t in SIM_TEXTURES if t not in kwargs["obs_mode"].split("+")]
        if missing:
            raise ValueError(
                f"obs_mode {kwargs['obs_mode']!r} lacks {' and '.join(missing)}; the household sim "
                f"needs {'+'.join(SIM_TEXTURES)} (e.g. obs_mode='rgb+depth+segmentation')"
            )
        self.scene_builder = HouseholdSceneBuilder(self, load_floor_plan(floor_plan), load_catalog())
        """Builds the floor plan and sets up each episode (ManiSkill's ``SceneBuilder`` hooks)."""
        self.image_size = (int(height), int(width))
        self.render_size = int(render_size)
        self.nav = NavState(0, 0, 0)
        """The robot's grid pose."""
        self.last_result = ActionResult(True)
        """The outcome of the last action (AI2-THOR's lastActionSuccess and errorMessage)."""
        kwargs.setdefault("sim_backend", "physx_cpu")
        kwargs.setdefault("render_backend", "cpu")
        super().__init__(*args, robot_uids="vsgm_household_robot", **kwargs)
        # BaseEnv gives the env its agent's action space (the robot's joint targets, which only the
        # sim sets); what the env takes is ALFRED's action.
        self.single_action_space = action_space(self.image_size)
        """The unbatched action: ``Dict(action=Discrete(13), mask=MultiBinary((H, W)))``."""
        self.action_space = batch_space(self.single_action_space, n=self.num_envs)
        """The batched action (ManiSkill's layout): an id of shape (1,), a mask of shape (1, H, W).
        ``step`` takes either."""

    @property
    def layout(self) -> FloorPlan:
        """The floor plan in the scene (after ``set_floor_plan``: the one the next reconfiguring
        reset builds)."""
        return self.scene_builder.layout

    @property
    def world(self) -> HouseholdWorld | None:
        """The objects of the built floor plan and their AI2-THOR states (None before the first build)."""
        return self.scene_builder.world

    # ------------------------------------------------------------------ configuration
    @property
    def _default_sim_config(self):
        return SimConfig(sim_freq=100, control_freq=20)

    @property
    def _default_sensor_configs(self):
        height, width = self.image_size
        return [head_camera_config(width, height, self.agent.camera_link)]

    @property
    def _default_human_render_camera_configs(self):
        sx, sy = self.layout.size
        eye = [0.25, 0.25, WALL_HEIGHT - 0.15]
        target = [sx * 0.6, sy * 0.6, 0.4]
        return CameraConfig(
            "third_person",
            sapien_utils.look_at(eye, target),
            self.render_size,
            self.render_size,
            math.radians(75),
            0.05,
            30.0,
        )

    def set_floor_plan(self, number: int) -> bool:
        """Selects the floor plan the next reconfiguring reset builds; True if it changed."""
        room_type_of(number)
        changed = number != self.layout.number
        self.scene_builder.layout = load_floor_plan(number)
        return changed

    # ------------------------------------------------------------------ building (per floor plan)
    def _load_agent(self, options: dict):
        super()._load_agent(options, self.scene_builder.robot_initial_pose)

    def _load_scene(self, options: dict):
        self.scene_builder.build()

    def _load_lighting(self, options: dict):
        if self.scene_builder.builds_lighting:
            return
        super()._load_lighting(options)

    def _after_reconfigure(self, options: dict):
        """Maps SAPIEN's per-scene segmentation ids to benchmark instance ids, once per build."""
        index = self.scene_builder.instance_index()
        self.segmentation_lookup = index.segmentation_lookup
        """SAPIEN per-scene segmentation id -> instance id."""
        self.instance_class = index.instance_class
        """(MAX_INSTANCES,) class index per instance id (-1: unused)."""
        self.structure_instances = index.structure_instances
        """Instance id of the floor, the walls and the robot."""
        self.instances = {o.instance_id: o for o in self.world.objects.values()}
        """Instance id -> the world's object."""
        self._hidden_objects = [HiddenFromHeadCamera(self.agent.robot)]

    # ------------------------------------------------------------------ episodes
    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        rng = np.random.default_rng(int(self._episode_seed[0]))
        self.nav = self.scene_builder.initialize(env_idx, rng, options.get("required_objects"))
        self._apply_nav()
        self.last_result = ActionResult(True)

    def reset(self, seed: int | list[int] | None = None, options: dict | None = None):
        """ManiSkill's reset (``options``: ``reconfigure``, ``required_objects``, or
        ``reset_to_env_states`` with a state of ``get_state_dict``), then the world's ``visible``
        flags from the first frame (a restored state brings its own). ValueError for a seed that is no
        integer in [0, 2**32) (or a list of one) and for a malformed ``required_objects``."""
        if isinstance(seed, list | tuple):
            if len(seed) != self.num_envs:
                raise ValueError(f"a list of seeds needs one per sub-scene ({self.num_envs}), got {len(seed)}")
            seed = [as_integer(one, "seed", SEED_LIMIT) for one in seed]
        elif seed is not None:
            seed = as_integer(seed, "seed", SEED_LIMIT)
        options = reset_options(options)
        if "required_objects" in options:
            check_required_objects(options["required_objects"], self.scene_builder.catalog)
        obs, info = super().reset(seed=seed, options=options)
        if "reset_to_env_states" not in options:
            self._update_visibility(obs)
        return obs, info

    def _apply_nav(self) -> None:
        x, y = self.layout.grid_point(self.nav.i, self.nav.j)
        self.agent.teleport(float(x), float(y), self.nav.yaw, math.radians(self.nav.horizon))
        self.world.follow_hand(self.agent.hand_pose())

    # ------------------------------------------------------------------ actions
    def step(self, action):
        """ManiSkill's step (``_step_action`` executes the action), then the world's ``visible``
        flags from the new frame."""
        obs, reward, terminated, truncated, info = super().step(action)
        self._update_visibility(obs)
        return obs, reward, terminated, truncated, info

    def step_without_frame(self, act: Action) -> ActionResult:
        """A navigation action exactly as ``step`` executes it, its physics included, but without
        rendering the frame after it: the last frame and the ``visible`` flags stay those of the
        frame before. Privileged: for the expert's walk to a pose it has already previewed, where
        only the frame at the end is looked at (``tasks.expert.ExpertRunner.goto``); rendering
        moves nothing, so the world ends as after ``step``. ValueError for an interaction, whose
        mask needs the frame it was drawn on."""
        if act.interactive:
            raise ValueError(f"{act.name} is an interaction: it needs a frame to draw its mask on (use step)")
        self._step_action({"action": int(act), "mask": None})
        self._elapsed_steps += 1
        return self.last_result

    def _step_action(self, action):
        """Executes one ALFRED action, ``{"action": id, "mask": (H, W) bool array}`` or a batch of one
        (``action_space``); ValueError for a malformed one (``validate_action``), before anything moves."""
        act, mask = validate_action(action, self.image_size, batched=True)
        self.last_result = self._execute(act, mask)
        steps = SETTLE_STEPS if act.interactive else NAV_SETTLE_STEPS
        for _ in range(steps):
            self.scene.step()
        self.world.finish_settling(after_action=True)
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
            if not self.layout.is_reachable(nav.i + di, nav.j + dj):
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
        raw = obs["sensor_data"][HEAD_CAMERA]["segmentation"][0, ..., 0].cpu().numpy()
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

    def _update_visibility(self, obs) -> None:
        """AI2-THOR's ``visible`` flag of every object, from a frame: in it (``MIN_VISIBLE_PIXELS``)
        and within reach."""
        ids, counts = np.unique(self.instance_segmentation(obs), return_counts=True)
        seen = {int(i) for i, c in zip(ids, counts) if c >= MIN_VISIBLE_PIXELS}
        camera = self.agent.camera_pose().p
        for obj in self.world.objects.values():
            obj.flags["visible"] = (
                obj.instance_id in seen and obj.active and obj.distance_to(camera) <= INTERACTION_DISTANCE
            )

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
                return ActionResult(
                    False,
                    f"{obj.object_id} is too far away ({distance:.2f} m > {INTERACTION_DISTANCE} m)",
                    obj.object_id,
                )
            return obj
        return ActionResult(False, "Bad interact mask. Couldn't locate target object")

    def _gaze_point(self, mask: np.ndarray) -> np.ndarray:
        """World point under the mask's centroid in the last frame (where a put should land)."""
        depth = self._last_obs["sensor_data"][HEAD_CAMERA]["depth"][0, ..., 0].cpu().numpy()
        params = self._last_obs["sensor_param"][HEAD_CAMERA]
        return mask_centroid_point(
            mask, depth, params["intrinsic_cv"][0].cpu().numpy(), params["extrinsic_cv"][0].cpu().numpy()
        )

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
        for i, j in self.layout.approach_points(furniture.name):
            x, y = self.layout.grid_point(i, j)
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

    # ------------------------------------------------------------------ state
    def get_state_dict(self):
        """ManiSkill's state (the scene's physics: poses and velocities of the bodies, joint positions)
        and the rest of the episode's state, batched (1, D) as ManiSkill's: ``nav``, the robot's grid
        pose (i, j, heading, horizon), and ``world``, every object's ``HouseholdWorld.state_dict``
        vector (flags, temperature, parent, held, logs, rest pose, sleep, joint drive). Restoring it
        (``set_state_dict``, ``reset_to_env_states``) and stepping on equals never having left; see
        docs/WORLD.md for what it covers and what not."""
        state = super().get_state_dict()
        nav = self.nav
        state["nav"] = torch.tensor([[nav.i, nav.j, nav.heading, nav.horizon]], dtype=torch.float64)
        state["world"] = {k: torch.from_numpy(v)[None] for k, v in self.world.state_dict().items()}
        return state

    def set_state_dict(self, state: dict, env_idx: torch.Tensor | None = None):
        """Restores a ``get_state_dict`` state of this floor plan: the world's object states (and what
        shows them), then ManiSkill's physics, then sleep for the bodies that slept, the robot's pose
        (and the held object in its hand), and the frame that the next action's mask refers to."""
        for key in ("nav", "world"):
            if key not in state:
                raise ValueError(
                    f"the state has no {key!r}: a physics-only state cannot restore the household "
                    "(use one from this env's get_state_dict)"
                )
        nav = np.asarray(common.to_numpy(state["nav"]), dtype=np.float64).reshape(-1)
        if nav.shape != (4,) or not np.isfinite(nav).all() or (nav[:3] != np.round(nav[:3])).any():
            raise ValueError(f"state['nav'] must be (i, j, heading, horizon) with integer i, j, heading, got {nav}")
        if not 0 <= nav[2] < len(HEADINGS):
            raise ValueError(f"state['nav'] has heading {nav[2]:g}, expected 0..{len(HEADINGS) - 1}")
        world = {k: np.asarray(common.to_numpy(v), dtype=np.float64).reshape(-1) for k, v in state["world"].items()}
        now = self.scene.get_sim_state()
        for group in ("actors", "articulations"):
            unknown = sorted(set(state.get(group, {})) - set(now.get(group, {})))
            if unknown:
                raise ValueError(f"the state's {group} are not this scene's: {', '.join(unknown[:3])} ...")
        self.world.set_state_dict(world)
        physics = self._moved_physics(state)
        joints = physics.pop("articulations")
        super().set_state_dict(physics, env_idx)
        for name, value in joints.items():
            self._set_joints(self.scene.articulations[name], torch.as_tensor(value).reshape(1, -1))
        self.world.put_back_to_rest(world)
        self.nav = NavState(int(nav[0]), int(nav[1]), int(nav[2]), float(nav[3]))
        x, y = self.layout.grid_point(self.nav.i, self.nav.j)
        self.agent.hold(float(x), float(y), self.nav.yaw, math.radians(self.nav.horizon))
        self.world.follow_hand(self.agent.hand_pose())
        self.last_result = ActionResult(True)
        self._last_obs = self.get_obs()

    def _moved_physics(self, state: dict) -> dict[str, dict[str, torch.Tensor]]:
        """The actors and articulations of ``state`` whose physics differs from the scene's now. The
        others are left alone: in PhysX, setting a body to the pose it reads back is no no-op (the
        pose is kept about the centre of mass, and the round trip moves it in the last bits)."""
        now = self.scene.get_sim_state()
        moved = {}
        for group in ("actors", "articulations"):
            moved[group] = {
                name: value
                for name, value in state.get(group, {}).items()
                if not torch.equal(torch.as_tensor(value).double().reshape(-1), now[group][name].double().reshape(-1))
            }
        return moved

    @staticmethod
    def _set_joints(articulation, state: torch.Tensor) -> None:
        """Sets a fixed-root articulation's joints from its ManiSkill state ([root pose, root velocities,
        qpos, qvel]), leaving the root alone: every articulation here (the robot, the furniture) stands
        fixed, and a root pose read back and set again would move it in the last bits."""
        dof = articulation.max_dof
        articulation.set_qpos(state[:, -2 * dof : -dof].float())
        articulation.set_qvel(state[:, -dof:].float())

    def set_state(self, state, env_idx: torch.Tensor | None = None):
        """ManiSkill's flat-vector form of ``set_state_dict`` (the vector of ``get_state``). ManiSkill's
        own rebuilds only the physics from the vector; this one rebuilds the whole state dict, in the
        order of this floor plan's ``get_state_dict``, so that the vector restores all of it."""
        flat = torch.as_tensor(common.to_numpy(state))
        flat = flat[None] if flat.ndim == 1 else flat
        template = self.get_state_dict()
        state_dict, width = _unflatten(template, flat, 0)
        if flat.shape != (1, width):
            raise ValueError(f"the state vector has shape {tuple(flat.shape)}; this floor plan's has (1, {width})")
        self.set_state_dict(state_dict, env_idx)

    # ------------------------------------------------------------------ evaluation
    def evaluate(self):
        false = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        return dict(success=false, fail=false.clone())


SEED_LIMIT = 2**32
"""Seeds are integers in [0, 2**32), as gymnasium's and ManiSkill's generators take them."""


def integer_of(raw: Any, name: str, expected: str = "an integer") -> int:
    """``raw`` as an int, else ValueError "``name`` must be ``expected``, got ...": ints, numpy
    integers and integer 0-d arrays or tensors pass (``operator.index``); bools (which pass it),
    floats, strings, None and timedelta64 do not."""
    if isinstance(raw, bool) or "bool" in str(getattr(raw, "dtype", "")):
        raise ValueError(f"{name} must be {expected}, got the bool {raw!r}")
    try:
        return operator.index(raw)
    except TypeError:
        raise ValueError(f"{name} must be {expected}, got {raw!r} of type {type(raw).__name__}") from None


def as_integer(raw: Any, name: str, limit: int | None = None) -> int:
    """``raw`` as an integer >= 0 (and < ``limit``), else ValueError naming ``name`` (``integer_of``)."""
    value = integer_of(raw, name)
    if value < 0 or (limit is not None and value >= limit):
        bound = f"in [0, {limit})" if limit is not None else ">= 0"
        raise ValueError(f"{name} must be an integer {bound}, got {value}")
    return value


def reset_options(options: Any) -> dict[str, Any]:
    """A copy of ``reset``'s ``options`` (None: none); ValueError for anything but a mapping with
    string keys (gymnasium's ``options: dict[str, Any] | None``)."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(f"options must be a dict, got {type(options).__name__} {options!r:.60} (or None)")
    if not all(isinstance(key, str) for key in options):
        raise ValueError(f"options must be a dict of names, got the keys {sorted(map(repr, options))}")
    return dict(options)


def check_required_objects(required: Any, catalog: Catalog) -> None:
    """The ``required_objects`` reset option: catalog object class -> integer count >= 0, else ValueError."""
    if not isinstance(required, Mapping):
        raise ValueError(f"required_objects must be a dict of class -> count, got {type(required).__name__}")
    known = set(catalog.names("object"))
    for cls_name, count in required.items():
        if cls_name not in known:
            raise ValueError(f"required_objects names {cls_name!r}, which is no object class of the catalog")
        as_integer(count, f"required_objects[{cls_name!r}]")


def _unflatten(template: dict, flat: torch.Tensor, start: int) -> tuple[dict, int]:
    """The inverse of ManiSkill's ``flatten_state_dict`` for a state dict laid out as ``template``:
    the dict of column blocks of ``flat`` from column ``start``, and the column after the last."""
    out = {}
    for key, value in template.items():
        if isinstance(value, dict):
            out[key], start = _unflatten(value, flat, start)
            continue
        width = value.shape[-1] if value.ndim > 1 else 1
        out[key] = flat[:, start : start + width]
        start += width
    return out, start


FULL_OBS_MODE = "rgb+depth+segmentation"
"""Every channel, the privileged ones included (the oracle track; training and analysis)."""

PRIVILEGED_CHANNELS = frozenset({"segmentation", "instance_class", "instance_state"})
"""The simulator's ground truth about objects: only ``FULL_OBS_MODE`` gives them."""

RGB_CHANNELS = frozenset({"rgb"})
"""What ``obs_mode="rgb"`` gives (ALFRED's leaderboard rule)."""

OBS_MODES = (FULL_OBS_MODE, "rgbd", "rgb")
"""Full observations (privileged channels for training and analysis), what an RGB-D robot has
(``rgbd``: the full observation less ``PRIVILEGED_CHANNELS``), or RGB only (leaderboard)."""


def _observation_space(mode: str, height: int, width: int, num_classes: int) -> spaces.Dict:
    """The observation space of ``mode`` (one of ``OBS_MODES``): the full one, restricted to the
    mode's channels (``observation_channels``)."""
    full = {
        "rgb": spaces.Box(0, 255, (height, width, 3), np.uint8),
        "depth": spaces.Box(0.0, np.inf, (height, width), np.float32),
        "segmentation": spaces.Box(0, MAX_INSTANCES - 1, (height, width), np.int32),
        "instance_class": spaces.Box(-1, num_classes - 1, (MAX_INSTANCES,), np.int32),
        "instance_state": spaces.Box(0.0, 1.0, (MAX_INSTANCES, len(STATE_FLAGS)), np.float32),
        "camera_intrinsics": spaces.Box(-np.inf, np.inf, (3, 3), np.float32),
        "camera_pose": spaces.Box(-np.inf, np.inf, (4, 4), np.float32),
        "agent_pose": spaces.Box(-np.inf, np.inf, (4,), np.float32),
        "held": spaces.Discrete(MAX_INSTANCES if mode == FULL_OBS_MODE else 2),
    }
    if mode != FULL_OBS_MODE:
        kept = RGB_CHANNELS if mode == "rgb" else set(full) - PRIVILEGED_CHANNELS
        full = {name: space for name, space in full.items() if name in kept}
    return spaces.Dict(**full)  # keywords keep this order (a dict argument would be sorted)


def observation_channels(obs_mode: str) -> frozenset[str]:
    """The channels an observation of ``obs_mode`` holds (its observation space's keys); ValueError
    for an unknown mode."""
    if obs_mode not in OBS_MODES:
        raise ValueError(f"unknown obs_mode {obs_mode!r}; choose from {', '.join(OBS_MODES)}")
    return frozenset(_observation_space(obs_mode, 1, 1, 1).spaces)


class HouseholdEnv(gym.Env):
    """``VSGM-Household-v0``: the household world with ALFRED's action interface, in numpy.

    The layer users touch (``gymnasium.make("VSGM-Household-v0")``; the task envs wrap it as their
    ``household``). It speaks numpy over its ManiSkill layer ``sim`` (``HouseholdSimEnv``); tasks
    and the expert read object states through ``world``.

    Args:
        floor_plan: AI2-THOR-style floor plan number (1-30, 201-230, 301-330, 401-430).
        obs_mode: ``"rgb+depth+segmentation"`` (default), ``"rgbd"`` (no privileged channel) or
            ``"rgb"`` (``OBS_MODES``).
        width, height: head-camera resolution (300x300 as ALFRED by default).
        render_mode: ``"rgb_array"`` for the third-person view from ``render()``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(
        self,
        floor_plan: int = 1,
        obs_mode: str = FULL_OBS_MODE,
        width: int = 300,
        height: int = 300,
        render_mode: str | None = None,
        render_size: int = 480,
    ):
        if obs_mode not in OBS_MODES:
            raise ValueError(f"unknown obs_mode {obs_mode!r}; choose from {', '.join(OBS_MODES)}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"unknown render_mode {render_mode!r}; only 'rgb_array' is supported")
        if width < 16 or height < 16:
            raise ValueError(f"resolution {width}x{height} is too small (at least 16x16)")
        self.obs_mode = obs_mode
        self.render_mode = render_mode
        self.sim = HouseholdSimEnv(
            floor_plan=floor_plan, width=width, height=height, render_size=render_size, render_mode="rgb_array"
        )
        """The ManiSkill layer underneath (``VSGM-HouseholdSim-v0``)."""
        self.mask_shape = (height, width)
        self.class_names = instance_class_names()
        self.observation_space = _observation_space(obs_mode, height, width, len(self.class_names))
        self.action_space = action_space(self.mask_shape)

    @property
    def world(self) -> HouseholdWorld:
        """The object states (``HouseholdSimEnv.world``)."""
        return self.sim.world

    @property
    def layout(self) -> FloorPlan:
        """The floor plan in the scene."""
        return self.sim.layout

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Starts an episode. ``options``: ``floor_plan`` (rebuilds the room when it changes),
        ``required_objects`` (class -> minimum count, for task samplers). ValueError for a seed that is
        no integer in [0, 2**32) and for malformed options."""
        if seed is not None:
            seed = as_integer(seed, "seed", SEED_LIMIT)
        super().reset(seed=seed)
        options = reset_options(options)
        if "required_objects" in options:
            check_required_objects(options["required_objects"], self.world.catalog)
        if "floor_plan" in options and self.sim.set_floor_plan(as_integer(options.pop("floor_plan"), "floor_plan")):
            options["reconfigure"] = True
        raw, _ = self.sim.reset(seed=seed, options=options)
        return self._observation(raw), self._info()

    def step(self, action):
        act, mask = validate_action(action, self.mask_shape)
        raw, _, _, _, _ = self.sim.step({"action": act, "mask": mask})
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

    def view(self, nav: NavState) -> dict[str, Any]:
        """Moves the robot to ``nav`` and returns the observation there, the objects' ``visible``
        flags updated from it as after a step. Privileged (it teleports): for data generation and
        tests, never for agents under evaluation."""
        raw = self.sim.preview(nav)
        self.sim._update_visibility(raw)
        return self._observation(raw)

    def _info(self) -> dict[str, Any]:
        result = self.sim.last_result
        return {
            "last_action_success": result.success,
            "error": result.error,
            "target": result.target,
            "floor_plan": self.sim.layout.number,
            "room_type": self.sim.layout.room_type,
            "held": self.world.held,
        }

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
        camera = raw["sensor_data"][HEAD_CAMERA]
        rgb = camera["rgb"][0].cpu().numpy()
        if self.obs_mode == "rgb":
            return {"rgb": rgb}
        params = raw["sensor_param"][HEAD_CAMERA]
        nav = self.sim.nav
        x, y = self.sim.layout.grid_point(nav.i, nav.j)
        obs = {"rgb": rgb, "depth": depth_to_metres(camera["depth"][0, ..., 0].cpu().numpy())}
        if self.obs_mode == FULL_OBS_MODE:  # the privileged channels are not even computed otherwise
            obs |= {
                "segmentation": self.sim.instance_segmentation(raw),
                "instance_class": self.sim.instance_class.copy(),
                "instance_state": self._instance_state(),
            }
        return obs | {
            "camera_intrinsics": params["intrinsic_cv"][0].cpu().numpy().astype(np.float32),
            "camera_pose": camera_to_world(params["extrinsic_cv"][0].cpu().numpy()).astype(np.float32),
            "agent_pose": np.array([x, y, nav.heading * 90.0, nav.horizon], dtype=np.float32),
            "held": self._held(),
        }

    def _held(self) -> int:
        """The observation's ``held``: the held object's instance id (0: none) with the privileged
        channels, else 0/1, whether the hand is full. An instance id is the simulator's knowledge:
        ids follow the build order, so in a known floor plan one names the object (issue 31)."""
        if self.world.held is None:
            return 0
        return self.world.objects[self.world.held].instance_id if self.obs_mode == FULL_OBS_MODE else 1


gym.register("VSGM-Household-v0", entry_point=HouseholdEnv, max_episode_steps=MAX_STEPS)
