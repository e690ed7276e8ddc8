"""The household's object state: what each object is, where it is, and what ALFRED's actions do.

``HouseholdWorld`` owns every object of a built floor plan (furniture, appliances, and a pool of
small objects that episodes place or park) and keeps AI2-THOR's state for each: the flags of the
23-d attribute vector, temperature, and which receptacle it is in. Its action methods implement
AI2-THOR's preconditions and effects on the SAPIEN scene; each returns an ``ActionResult``, and a
failed action changes nothing. Task code reads the state (``objects``, ``contents``, the
``heated``/``cooled``/``cleaned`` sets kept as ALFRED's ThorEnv wrapper does); it never touches
the rendering.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from itertools import accumulate
from types import MappingProxyType
from typing import Any

import numpy as np
import sapien

from vsgm_bench.envs.boxes import boxes_overlap, overlaps_any, point_box_distance
from vsgm_bench.envs.catalog import STATE_FLAGS, Catalog, ObjectClass, Zone
from vsgm_bench.envs.objects import JOINT_DAMPING, StateMaterials, load_manifest

PARK_Z = -5.0
"""Height at which objects that are not in the episode wait, hidden and without collisions."""

REST_TOLERANCE = 0.01
"""An object that moved less than this while settling was at rest where it was put: the solver
nudges a body a few millimetres out of a curved receptacle (a round in a bowl) or a neighbour's
convex hull, differently from one replay to the next; such a body goes back to its pose."""

SETTLE_STEPS = 25
"""Physics substeps run after an interaction (0.25 s at 100 Hz), so put objects come to rest."""

FREE_MARGIN = 0.01
"""Clearance of a free spot: its box collides with another object's box when the two are closer
than this along every axis."""

TEMPERATURES = ("RoomTemp", "Hot", "Cold")
"""AI2-THOR's object temperatures; a saved object state numbers them in this order."""

POSE_SIZE = 7
"""A pose in a saved object state: position (3), then quaternion (w, x, y, z)."""

OBJECT_STATE_LAYOUT: tuple[tuple[str, int], ...] = (
    ("flags", len(STATE_FLAGS)),
    ("temperature", 1),
    ("parent", 1),
    ("active", 1),
    ("held", 1),
    ("logs", 3),
    ("rest_pose", 1 + POSE_SIZE),
    ("hold_offset", 1 + POSE_SIZE),
    ("asleep", 1),
    ("joint", 2),
)
"""One object's saved state (``HouseholdWorld.state_dict``), part by part: its ``STATE_FLAGS`` (0/1),
its temperature (index in ``TEMPERATURES``), its parent receptacle (instance id, 0: none), whether it
is active, whether it is the held object, whether it is in the world's ``heated``, ``cooled`` and
``cleaned`` logs, its rest pose and its hold offset (each a presence bit, then the pose), whether its
body sleeps, and an articulated object's joint value and whether a drive holds the joint there."""

OBJECT_STATE_PARTS: Mapping[str, slice] = MappingProxyType(
    {
        name: slice(start - size, start)
        for (name, size), start in zip(OBJECT_STATE_LAYOUT, accumulate(size for _, size in OBJECT_STATE_LAYOUT))
    }
)
"""Where each part of ``OBJECT_STATE_LAYOUT`` lies in an object's state vector."""

OBJECT_STATE_SIZE = sum(size for _, size in OBJECT_STATE_LAYOUT)
"""Length of one object's saved state vector."""

SLICE_GAP = 0.005
"""Space between neighbouring pieces of a sliced object, which lie side by side."""

ZONE_FLOOR_TOLERANCE = 0.01
"""How far a piece's bottom may be from a zone's floor and still rest on it."""


@dataclass(frozen=True)
class ActionResult:
    """Outcome of one action: AI2-THOR's lastActionSuccess and errorMessage."""

    success: bool
    error: str = ""
    target: str | None = None
    """Object id the action acted on, when it resolved one."""


@dataclass
class WorldObject:
    """One object of the floor plan and its AI2-THOR state."""

    object_id: str
    cls: ObjectClass
    name: str
    instance_id: int
    entity: Any
    """ManiSkill Actor (rigid) or Articulation."""
    materials: StateMaterials
    fixed: bool
    host: str | None = None
    """Object id of the furniture a mounted item stands on (a faucet's sink)."""
    flags: dict[str, bool] = field(default_factory=lambda: {f: False for f in STATE_FLAGS})
    temperature: str = "RoomTemp"
    parent: str | None = None
    """Object id of the receptacle it is in or on."""
    active: bool = True
    """False for pool objects parked out of the episode, and for objects that were sliced."""
    pieces: tuple[str, ...] = ()
    """Object ids of the slices this object turns into."""
    light: Any = None
    """The point light of a lamp."""
    water: Any = None
    """The render-only water stream of a faucet."""
    base_pose: sapien.Pose | None = None
    """Where fixed furniture stands (from the floor plan): exact, unlike poses read back from PhysX."""
    joint_value: float = 0.0
    """The value the world last set on an articulated object's joint (0 = closed)."""
    rest_pose: sapien.Pose | None = None
    """Where a free object last came to rest (see ``HouseholdWorld.finish_settling``)."""

    @property
    def articulated(self) -> bool:
        return self.cls.articulated

    def pose(self) -> sapien.Pose:
        """The simulated pose. A rigid object's is read from its one SAPIEN entity (``Actor._objs``,
        as ManiSkill's CPU ``Actor.pose`` reads it before wrapping it in tensors): the same pose,
        bit for bit, at a fortieth of the cost (placement reads every object's at every try)."""
        return self.entity.pose.sp if self.articulated else self.entity._objs[0].pose

    def exact_pose(self) -> sapien.Pose:
        """The pose the world last gave a resting object (bit-exact), else the simulated one.
        Reading a pose back from PhysX can differ in the last bits from what was set, depending
        on the body's history; decisions and offsets computed from it would too."""
        return self.rest_pose if self.rest_pose is not None else self.pose()

    def link_pose(self, link: str) -> sapien.Pose:
        """World pose of a link. For fixed furniture it is computed from the floor plan and the
        joint value the world set, so that placements do not pick up float noise from PhysX."""
        if self.base_pose is None:
            return self.pose() if not self.articulated else self.entity.links_map[link].pose.sp
        spec = next(spec for spec in self.cls.links if spec.name == link)
        if spec.joint is None:
            return self.base_pose
        joint = spec.joint
        q = self.joint_value
        axis = np.asarray(joint.axis, dtype=float)
        if joint.type == "prismatic":
            motion = sapien.Pose(list(axis * q))
        else:
            motion = sapien.Pose(q=[math.cos(q / 2), *(axis * math.sin(q / 2))])
        return self.base_pose * sapien.Pose(list(joint.origin)) * motion

    def world_aabb(self) -> np.ndarray:
        """(2, 3) world bounds of the object's visuals in its current pose (joints closed)."""
        return box_at(self.cls.name, self.pose())

    def distance_to(self, point: np.ndarray) -> float:
        """Distance from a world point to the object's box (0 inside)."""
        return point_box_distance(point, self.world_aabb())

    @property
    def interactable(self) -> bool:
        """ALFRED's ``prune_by_any_interaction``: pickupable, receptacle, openable, toggleable or sliceable."""
        return bool(self.cls.affordances & {"pickupable", "receptacle", "openable", "toggleable", "sliceable"})

    def attributes(self, catalog: Catalog) -> np.ndarray:
        """The VSGM paper's 23-d attribute vector of this object now."""
        return catalog.attribute_vector(self.cls.name, self.flags)


BOX_CORNERS = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)])
"""(8, 3): which row of a (2, 3) box, low or high, each coordinate of each of its corners takes."""


def box_at(cls_name: str, pose: sapien.Pose) -> np.ndarray:
    """(2, 3) world axis-aligned bounds of a class's closed visuals placed at ``pose``."""
    return placed_box(np.asarray(load_manifest()[cls_name]["bounds"]), pose)


def placed_box(bounds: np.ndarray, pose: sapien.Pose) -> np.ndarray:
    """(2, 3) world axis-aligned bounds of the (2, 3) local box ``bounds`` placed at ``pose``."""
    corners = bounds[BOX_CORNERS, np.arange(3)]
    matrix = pose.to_transformation_matrix()
    world = corners @ matrix[:3, :3].T + matrix[:3, 3]
    return np.stack([world.min(axis=0), world.max(axis=0)])


def _stacked(boxes: list[np.ndarray]) -> np.ndarray:
    """(N, 2, 3): a list of (2, 3) world boxes as one array (``overlaps_any``), (0, 2, 3) for none."""
    return np.reshape(boxes, (-1, 2, 3))


def zone_walls(cls: ObjectClass, zone: Zone, link_pose: sapien.Pose) -> list[np.ndarray]:
    """World boxes of the class's own colliding box and cylinder parts that reach into ``zone``
    above its floor (a basin's side wall, a screen on a stand), with the zone's link at
    ``link_pose``: a put there would stand in them."""
    link = next(link for link in cls.links if link.name == zone.link)
    region = np.array([[*zone.min[:2], zone.min[2] + 1e-3], zone.max])
    walls = []
    for part in link.parts:
        bounds = part_bounds(part)
        if bounds is None or part.get("collide") is False or part.get("role") == "stain":
            continue
        if boxes_overlap(bounds, region):
            walls.append(placed_box(bounds, link_pose))
    return walls


def part_bounds(part: dict[str, Any]) -> np.ndarray | None:
    """(2, 3) bounds of a catalog box or cylinder part in its link's frame (None for other shapes)."""
    size = np.asarray(part["size"], dtype=float)
    if part["shape"] == "cylinder":
        size = np.array([2 * size[0], 2 * size[0], size[1]])
    elif part["shape"] != "box":
        return None
    at = np.asarray(part.get("at", (0.0, 0.0, 0.0)), dtype=float)
    return np.stack([at - size / 2, at + size / 2])


def _rigid_body(entity) -> sapien.physx.PhysxRigidBodyComponent:
    return entity._bodies[0]


def set_collisions(entity, enabled: bool) -> None:
    """Turns every collision shape of a rigid actor on or off (held and parked objects collide with nothing)."""
    for shape in _rigid_body(entity).get_collision_shapes():
        shape.set_collision_groups([1, 1, 0, 0] if enabled else [0, 0, 0, 0])


def _collides(entity) -> bool:
    """Whether a rigid actor's collision shapes are on (``set_collisions``)."""
    return any(shape.get_collision_groups()[0] for shape in _rigid_body(entity).get_collision_shapes())


def set_kinematic(entity, kinematic: bool) -> None:
    body = _rigid_body(entity)
    body.kinematic = kinematic
    if not kinematic:
        body.wake_up()


def set_visible(entity, visible: bool) -> None:
    for obj in entity._objs:
        obj.find_component_by_type(sapien.render.RenderBodyComponent).visibility = 1.0 if visible else 0.0


class HouseholdWorld:
    """All objects of one built floor plan, with AI2-THOR's semantics for ALFRED's actions.

    The object-state layer, reached as ``.world`` from every env: what tasks, goal conditions and
    the expert read and change. The scene builder fills it; ``HouseholdSimEnv`` calls its action
    methods and keeps its objects' ``visible`` flags.
    """

    def __init__(self, catalog: Catalog, scene):
        self.catalog = catalog
        self.scene = scene
        self.objects: dict[str, WorldObject] = {}
        self.held: str | None = None
        self.heated: set[str] = set()
        self.cooled: set[str] = set()
        self.cleaned: set[str] = set()
        self._held_offsets: dict[str, sapien.Pose] = {}

    # ------------------------------------------------------------------ registry
    def add(self, obj: WorldObject) -> WorldObject:
        self.objects[obj.object_id] = obj
        return obj

    def active(self) -> list[WorldObject]:
        return [o for o in self.objects.values() if o.active]

    def by_class(self, cls: str) -> list[WorldObject]:
        return [o for o in self.active() if o.cls.name == cls]

    def contents(self, receptacle_id: str) -> list[WorldObject]:
        """Objects directly in or on a receptacle (AI2-THOR's receptacleObjectIds)."""
        return [o for o in self.active() if o.parent == receptacle_id]

    def reset_state(self) -> None:
        """Clears per-episode state; object poses are set by the episode's placement."""
        self.held = None
        self._held_offsets.clear()
        self.heated.clear()
        self.cooled.clear()
        self.cleaned.clear()
        for obj in self.objects.values():
            obj.flags = {f: False for f in STATE_FLAGS}
            obj.temperature = "RoomTemp"
            obj.parent = None
            obj.rest_pose = None
            obj.materials.set_dirty(False)
            obj.materials.set_lit(False)
            if obj.light is not None:
                obj.light.color = [0.0, 0.0, 0.0]
            if obj.water is not None:
                set_visible(obj.water, False)
            if obj.articulated:
                self._close_and_free(obj)

    # ------------------------------------------------------------------ saved state
    def state_dict(self) -> dict[str, np.ndarray]:
        """The episode's state of every object, beyond the scene's physics: object id ->
        (``OBJECT_STATE_SIZE``,) float64 vector laid out as ``OBJECT_STATE_LAYOUT`` (float64 holds
        the float32 poses and the joint values bit-exactly). ``set_state_dict`` puts it back."""
        return {object_id: self._object_state(obj) for object_id, obj in self.objects.items()}

    def _object_state(self, obj: WorldObject) -> np.ndarray:
        part = OBJECT_STATE_PARTS
        vector = np.zeros(OBJECT_STATE_SIZE)
        vector[part["flags"]] = [obj.flags[flag] for flag in STATE_FLAGS]
        vector[part["temperature"]] = TEMPERATURES.index(obj.temperature)
        vector[part["parent"]] = self.objects[obj.parent].instance_id if obj.parent is not None else 0
        vector[part["active"]] = obj.active
        vector[part["held"]] = obj.object_id == self.held
        vector[part["logs"]] = [obj.object_id in log for log in (self.heated, self.cooled, self.cleaned)]
        vector[part["rest_pose"]] = _pose_entry(obj.rest_pose)
        vector[part["hold_offset"]] = _pose_entry(self._held_offsets.get(obj.object_id))
        vector[part["asleep"]] = self._resting_body(obj) and _rigid_body(obj.entity).is_sleeping
        if obj.articulated:
            vector[part["joint"]] = [obj.joint_value, bool(obj.entity.active_joints[0].stiffness[0] > 0)]
        return vector

    def _resting_body(self, obj: WorldObject) -> bool:
        """Whether the object is a dynamic body in the scene: a free object, active and not carried."""
        return not obj.fixed and obj.active and obj.object_id not in self._held_offsets

    def set_state_dict(self, state: Mapping[str, np.ndarray]) -> None:
        """Puts back every object's state from a ``state_dict`` of this floor plan, and makes the scene
        show it: stains, glow, lamp lights and running water from the flags; visibility, body type
        and collisions from whether an object is active and carried; the joint drives that hold
        what was opened. ValueError when the state's objects are not this world's or a vector is
        malformed. Poses and velocities are the scene's physics state, to be set after this (which
        wakes the bodies it touches); then ``put_back_to_rest`` puts back to sleep what slept."""
        missing, extra = sorted(set(self.objects) - set(state)), sorted(set(state) - set(self.objects))
        if missing or extra:
            raise ValueError(
                f"the saved world state is not of this floor plan: {len(missing)} of its objects are missing "
                f"({', '.join(missing[:3])}{', ...' if len(missing) > 3 else ''}), {len(extra)} are unknown "
                f"({', '.join(extra[:3])}{', ...' if len(extra) > 3 else ''})"
            )
        vectors = {object_id: _state_vector(object_id, state[object_id]) for object_id in self.objects}
        by_instance = {obj.instance_id: obj.object_id for obj in self.objects.values()}
        part = OBJECT_STATE_PARTS
        held = [object_id for object_id, vector in vectors.items() if vector[part["held"]][0]]
        if len(held) > 1:
            raise ValueError(f"the saved world state holds {len(held)} objects at once: {', '.join(held)}")
        temperatures, parents = {}, {}
        for object_id, vector in vectors.items():
            temperatures[object_id] = TEMPERATURES[_index(vector[part["temperature"]][0], len(TEMPERATURES), object_id)]
            parent = _index(vector[part["parent"]][0], max(by_instance) + 1, object_id)  # ids are 1..n
            parents[object_id] = by_instance[parent] if parent else None
        self.held = held[0] if held else None
        self._held_offsets = {
            object_id: _pose_of(vector[part["hold_offset"]])
            for object_id, vector in vectors.items()
            if vector[part["hold_offset"]][0]
        }
        logs = [{object_id for object_id, v in vectors.items() if v[part["logs"]][k]} for k in range(3)]
        self.heated, self.cooled, self.cleaned = logs
        for object_id, obj in self.objects.items():
            vector = vectors[object_id]
            obj.flags = {flag: bool(value) for flag, value in zip(STATE_FLAGS, vector[part["flags"]])}
            obj.temperature = temperatures[object_id]
            obj.parent = parents[object_id]
            obj.active = bool(vector[part["active"]][0])
            obj.rest_pose = _pose_of(vector[part["rest_pose"]]) if vector[part["rest_pose"]][0] else None
            self._show_flags(obj)
            if obj.articulated:
                joint_value, driven = vector[part["joint"]]
                joint = obj.entity.active_joints[0]
                held_at = float(joint.drive_target[0]) if joint.stiffness[0] > 0 else None
                # a drive set again wakes the articulation and what rests on it: only what differs
                if driven and held_at != np.float32(joint_value):
                    self._hold_joint(obj, float(joint_value))
                elif not driven and held_at is not None:
                    self._close_and_free(obj)
                obj.joint_value = float(joint_value)
            elif not obj.fixed:
                carried = object_id in self._held_offsets
                kinematic = carried or not obj.active
                collides = obj.active and not carried
                # switching wakes the body, and new collision groups wake what it touches: only what differs
                if _rigid_body(obj.entity).kinematic != kinematic:
                    set_kinematic(obj.entity, kinematic)
                if _collides(obj.entity) != collides:
                    set_collisions(obj.entity, collides)
                set_visible(obj.entity, obj.active)

    def put_back_to_rest(self, state: Mapping[str, np.ndarray]) -> None:
        """After the physics of ``state`` is set (which wakes the bodies it sets): the bodies that
        slept when ``state`` was saved sleep again, where the physics state put them (a sleeping body
        reads back the pose it was given), so that a save/restore round trip moves nothing."""
        asleep = OBJECT_STATE_PARTS["asleep"]
        for object_id, obj in self.objects.items():
            body_asleep = self._resting_body(obj) and _state_vector(object_id, state[object_id])[asleep][0]
            if body_asleep and not _rigid_body(obj.entity).is_sleeping:
                _rigid_body(obj.entity).put_to_sleep()

    @staticmethod
    def _show_flags(obj: WorldObject) -> None:
        """Makes the scene show an object's flags: its stains, its glow, a lamp's light, a faucet's water."""
        obj.materials.set_dirty(obj.flags["isDirty"])
        on = obj.flags["isToggled"]
        obj.materials.set_lit(on)
        if obj.light is not None:
            obj.light.color = list(LAMP_LIGHT) if on else [0.0, 0.0, 0.0]
        if obj.water is not None:
            set_visible(obj.water, on)

    # ------------------------------------------------------------------ placement
    def park(self, obj: WorldObject, slot: int) -> None:
        """Takes a pool object out of the episode: hidden, collision-free, below the floor."""
        obj.active = False
        obj.parent = None
        set_kinematic(obj.entity, True)
        set_collisions(obj.entity, False)
        set_visible(obj.entity, False)
        obj.entity.set_pose(sapien.Pose([0.3 * (slot % 30), 0.3 * (slot // 30), PARK_Z]))

    def release(self, obj: WorldObject, pose: sapien.Pose, parent: str | None, asleep: bool = False) -> None:
        """Puts an object into the scene as a dynamic body at ``pose``, resting on ``parent``.

        ``asleep`` puts the body to sleep where it stands (episode start): placed upright on its
        support it is already at rest, and a sleeping body keeps exactly the pose it was given, so
        a seed always gives the same scene, whatever the physics engine did before."""
        obj.active = True
        obj.parent = parent
        set_kinematic(obj.entity, False)  # dynamic first: a pose set on a dynamic body reads back alike
        body = _rigid_body(obj.entity)
        obj.entity.set_pose(pose)
        body.set_linear_velocity([0.0, 0.0, 0.0])
        body.set_angular_velocity([0.0, 0.0, 0.0])
        set_collisions(obj.entity, True)
        set_visible(obj.entity, True)
        if asleep:
            body.put_to_sleep()
        obj.rest_pose = pose

    def finish_settling(self, after_action: bool = False) -> None:
        """Called after every burst of physics: a free object that stayed within
        ``REST_TOLERANCE`` of its resting pose goes back to exactly that pose and to sleep (a door
        swinging next to it wakes it for nothing), so the same actions from the same seed give the
        same scene whatever the solver did before. An object that really moved and stopped rests
        at its new pose from then on: at the episode start, where placed objects fall into place.

        ``after_action``: after an action's burst every free object goes back, however far the
        solver moved it, since an action moves only what it acts on and gives that its rest pose
        (a put's objects, slice pieces, a drawer's contents, what a held object carries). The
        solver may otherwise push an object that the start left asleep in a contact it does not
        rest in (a card's corner in a bowl's curved floor, a spoon in a sink's wall) once an action
        wakes it, by a different amount on each replay of the same actions."""
        for obj in self.objects.values():
            if not obj.active or obj.fixed or obj.object_id in self._held_offsets or obj.rest_pose is None:
                continue
            body = _rigid_body(obj.entity)
            pose = obj.pose()
            drift = max(float(np.abs(pose.p - obj.rest_pose.p).max()), float(np.abs(pose.q - obj.rest_pose.q).max()))
            if after_action or np.linalg.norm(pose.p - obj.rest_pose.p) < REST_TOLERANCE:
                if not body.is_sleeping or drift > 1e-7:
                    obj.entity.set_pose(obj.rest_pose)
                    body.set_linear_velocity([0.0, 0.0, 0.0])
                    body.set_angular_velocity([0.0, 0.0, 0.0])
                    body.put_to_sleep()
            elif np.linalg.norm(body.linear_velocity) < 1e-3:
                obj.rest_pose = obj.pose()

    def zones_world(self, receptacle: WorldObject) -> list[tuple[np.ndarray, np.ndarray, sapien.Pose]]:
        """The receptacle's put zones as (min, max, link pose): min/max in the link frame."""
        return [
            (np.asarray(z.min), np.asarray(z.max), receptacle.link_pose(z.link))
            for z in receptacle.cls.receptacle.zones
        ]

    def _occupied_boxes(self, exclude: set[str]) -> list[np.ndarray]:
        boxes = []
        for other in self.active():
            if other.object_id in exclude or other.object_id == self.held:
                continue
            if other.cls.kind in ("object", "slice") or other.host is not None:
                boxes.append(other.world_aabb())
        return boxes

    def find_free_spot(
        self,
        obj: WorldObject,
        receptacle: WorldObject,
        rng: np.random.Generator | None = None,
        near: np.ndarray | None = None,
        tries: int = 40,
    ) -> sapien.Pose | None:
        """A pose where ``obj`` rests in a zone of ``receptacle`` without touching other objects.

        Candidates are upright on the zone's floor (at rest), turned like the receptacle
        (0/90/180/270° more when sampled), with the object's footprint inside the zone and its top
        below the zone's top. Objects that do not fit (a spatula in a mug) are not put: leaning on
        a rim is an unstable rest that physics resolves differently from run to run. Free means its
        box overlaps no other object's box. Without ``rng`` the candidates are a grid and the one
        nearest ``near`` wins (a put lands where the robot is looking) among those also clear of
        the receptacle's own walls (``zone_walls``): two zones of the catalog reach into them (a
        sink basin's side, a TV stand's screen). Sampled start placements keep to the zones as
        they are, which the listed episodes were drawn from.
        """
        low, high = np.asarray(load_manifest()[obj.cls.name]["bounds"])
        exclude = {obj.object_id} | {o.object_id for o in self.contents(obj.object_id)}
        occupied = self._occupied_boxes(exclude | {receptacle.object_id})
        candidates = []
        for zone, (zmin, zmax, link_pose) in zip(receptacle.cls.receptacle.zones, self.zones_world(receptacle)):
            if high[2] - low[2] > zmax[2] - zmin[2]:
                continue
            walls = zone_walls(receptacle.cls, zone, link_pose) if rng is None else []
            blocking = _stacked(occupied + walls)
            for quarter in [int(rng.integers(4))] if rng is not None else [0, 1]:
                c, s = math.cos(quarter * math.pi / 2), math.sin(quarter * math.pi / 2)
                corners = np.array([[x, y] for x in (low[0], high[0]) for y in (low[1], high[1])]) @ np.array(
                    [[c, s], [-s, c]]
                )
                half_lo, half_hi = corners.min(axis=0), corners.max(axis=0)
                lo_xy, hi_xy = zmin[:2] - half_lo, zmax[:2] - half_hi
                if np.any(lo_xy > hi_xy):
                    continue
                if rng is not None:
                    points = rng.uniform(lo_xy, hi_xy, size=(tries, 2))
                else:
                    gx = np.linspace(lo_xy[0], hi_xy[0], 6)
                    gy = np.linspace(lo_xy[1], hi_xy[1], 6)
                    points = np.array([[x, y] for x in gx for y in gy])
                local_q = sapien.Pose(q=[math.cos(quarter * math.pi / 4), 0, 0, math.sin(quarter * math.pi / 4)])
                for px, py in points:
                    pose = link_pose * sapien.Pose([px, py, zmin[2]]) * local_q
                    candidates.append((pose, blocking))
        free = (p for p, blocking in candidates if not self._collides(obj, p, blocking))
        if near is None:
            return next(free, None)
        return min(free, key=lambda p: float(np.linalg.norm(p.p - near)), default=None)

    def _collides(self, obj: WorldObject, pose: sapien.Pose, occupied: np.ndarray) -> bool:
        """Whether ``obj`` at ``pose`` overlaps any of the (N, 2, 3) ``occupied`` boxes (``FREE_MARGIN``)."""
        return overlaps_any(box_at(obj.cls.name, pose), occupied, FREE_MARGIN)

    # ------------------------------------------------------------------ holding
    def follow_hand(self, hand: sapien.Pose) -> None:
        """Moves the held object (and what it carries) to the hand."""
        if self.held is None:
            return
        for object_id, offset in self._held_offsets.items():
            self.objects[object_id].entity.set_pose(hand * offset)

    def inside(self, receptacle_id: str) -> list[WorldObject]:
        """Everything in or on a receptacle, containers there included with what they hold: what
        a microwave heats, a fridge cools and a running faucet rinses (one rule for the three)."""
        return [item for obj in self.contents(receptacle_id) for item in self._carried(obj)]

    def _carried(self, root: WorldObject) -> list[WorldObject]:
        """The object and, recursively, everything in or on it."""
        stack, out = [root], []
        while stack:
            obj = stack.pop()
            out.append(obj)
            stack.extend(self.contents(obj.object_id))
        return out

    # ------------------------------------------------------------------ actions
    def pickup(self, target: WorldObject, hand: sapien.Pose) -> ActionResult:
        if self.held is not None:
            return ActionResult(
                False, f"cannot pick up {target.object_id}: already holding {self.held}", target.object_id
            )
        if not target.cls.pickupable:
            return ActionResult(False, f"{target.object_id} is not pickupable", target.object_id)
        if self._inside_closed(target):
            return ActionResult(False, f"{target.object_id} is inside a closed receptacle", target.object_id)
        carried = self._carried(target)
        origin = target.exact_pose()
        grip = sapien.Pose(q=(hand.inv() * origin).q)
        base = grip * sapien.Pose(-self._hold_point(target))
        for obj in carried:
            self._held_offsets[obj.object_id] = base * (origin.inv() * obj.exact_pose())
            obj.rest_pose = None
            set_kinematic(obj.entity, True)
            set_collisions(obj.entity, False)
        target.parent = None
        target.flags["isPickedUp"] = True
        self.held = target.object_id
        self.follow_hand(hand)
        return ActionResult(True, target=target.object_id)

    def _hold_point(self, obj: WorldObject) -> np.ndarray:
        low, high = np.asarray(load_manifest()[obj.cls.name]["bounds"])
        return (low + high) / 2

    def _inside_closed(self, obj: WorldObject) -> bool:
        parent = self.objects.get(obj.parent) if obj.parent else None
        return parent is not None and "openable" in parent.cls.affordances and not parent.flags["isOpen"]

    def put(self, receptacle: WorldObject, near: np.ndarray) -> ActionResult:
        if self.held is None:
            return ActionResult(False, "nothing to put: the hand is empty", receptacle.object_id)
        held = self.objects[self.held]
        rule = receptacle.cls.receptacle
        if rule is None:
            return ActionResult(False, f"{receptacle.object_id} is not a receptacle", receptacle.object_id)
        if not receptacle.cls.can_hold(held.cls.name):
            return ActionResult(
                False, f"{held.cls.name} cannot be put in/on {receptacle.cls.name}", receptacle.object_id
            )
        if "openable" in receptacle.cls.affordances and not receptacle.flags["isOpen"]:
            return ActionResult(False, f"{receptacle.object_id} is closed", receptacle.object_id)
        if receptacle.flags["isPickedUp"]:
            return ActionResult(False, f"cannot put into the held object {receptacle.object_id}", receptacle.object_id)
        pose = self.find_free_spot(held, receptacle, near=near)
        if pose is None:
            return ActionResult(
                False, f"no free space for {held.cls.name} in/on {receptacle.object_id}", receptacle.object_id
            )
        carried = self._carried(held)
        held_offset = self._held_offsets[held.object_id]
        for obj in carried:
            relative = held_offset.inv() * self._held_offsets[obj.object_id]
            self.release(obj, pose * relative, obj.parent if obj is not held else receptacle.object_id, asleep=True)
        held.flags["isPickedUp"] = False
        self.held = None
        self._held_offsets.clear()
        return ActionResult(True, target=receptacle.object_id)

    def open(self, target: WorldObject, opening: bool) -> ActionResult:
        if "openable" not in target.cls.affordances:
            return ActionResult(False, f"{target.object_id} cannot be opened or closed", target.object_id)
        if target.flags["isOpen"] == opening:
            return ActionResult(
                False, f"{target.object_id} is already {'open' if opening else 'closed'}", target.object_id
            )
        if target.flags["isToggled"] and target.cls.name == "Microwave" and opening:
            return ActionResult(False, f"turn {target.object_id} off before opening it", target.object_id)
        moving = target.cls.links[1].name
        before = target.link_pose(moving)
        upper = target.cls.links[1].joint.limits[1]
        target.joint_value = upper if opening else 0.0
        target.entity.set_qpos(np.array([[target.joint_value]], dtype=np.float32))
        target.entity.set_qvel(np.zeros((1, 1), dtype=np.float32))
        self._hold_joint(target, upper if opening else 0.0)
        after = target.link_pose(moving)
        self._carry_with_link(target, moving, before, after)
        target.flags["isOpen"] = opening
        if not opening and "canChangeTempToCold" in target.cls.affordances:
            self._change_temperature(target, "Cold", self.cooled)
        return ActionResult(True, target=target.object_id)

    @staticmethod
    def _close_and_free(obj: WorldObject) -> None:
        """Back to the articulation as built: its root at the floor plan's pose, the joint closed, at
        rest and held by no drive. Setting the position alone is not enough: the drive that ``open``
        left would swing a door opened in the last episode open again, while its flags say closed.
        The root is put back too: while the joints move, every PhysX step rewrites a fixed root's pose
        in its last bits (the Microwave's height and rotation flip between two float32 values, step
        after step), so where a root starts an episode depended on how many steps the episodes before
        had taken, and so, at the Microwave's door edge, did the RGB frames (depth and segmentation
        stayed equal; issue 31)."""
        obj.joint_value = 0.0
        for joint in obj.entity.active_joints:
            joint.set_drive_properties(stiffness=0.0, damping=JOINT_DAMPING)
            joint.set_drive_target(0.0)
        obj.entity.set_root_pose(obj.base_pose)
        obj.entity.set_qpos(np.zeros((1, obj.entity.max_dof), dtype=np.float32))
        obj.entity.set_qvel(np.zeros((1, obj.entity.max_dof), dtype=np.float32))

    @staticmethod
    def _hold_joint(target: WorldObject, value: float) -> None:
        joint = target.entity.active_joints[0]
        joint.set_drive_properties(stiffness=1e4, damping=1e3)
        joint.set_drive_target(value)

    def _carry_with_link(self, target: WorldObject, link: str, before: sapien.Pose, after: sapien.Pose) -> None:
        """Objects resting in a drawer move with it."""
        zone_links = {z.link for z in target.cls.receptacle.zones} if target.cls.receptacle else set()
        if link not in zone_links:
            return
        delta = after * before.inv()
        for obj in self.contents(target.object_id):
            for carried in self._carried(obj):
                moved = delta * carried.exact_pose()
                carried.entity.set_pose(moved)
                if carried.rest_pose is not None:
                    carried.rest_pose = moved

    def toggle(self, target: WorldObject, on: bool) -> ActionResult:
        if "toggleable" not in target.cls.affordances:
            return ActionResult(False, f"{target.object_id} cannot be toggled", target.object_id)
        if target.flags["isToggled"] == on:
            return ActionResult(False, f"{target.object_id} is already {'on' if on else 'off'}", target.object_id)
        if on and "openable" in target.cls.affordances and target.flags["isOpen"]:
            return ActionResult(False, f"close {target.object_id} before turning it on", target.object_id)
        target.flags["isToggled"] = on
        target.materials.set_lit(on)
        if target.light is not None:
            target.light.color = list(LAMP_LIGHT) if on else [0.0, 0.0, 0.0]
        if target.water is not None:
            set_visible(target.water, on)
        if on:
            self._toggle_on_effects(target)
        return ActionResult(True, target=target.object_id)

    def _toggle_on_effects(self, target: WorldObject) -> None:
        name = target.cls.name
        if name == "Microwave":
            self._change_temperature(target, "Hot", self.heated)
        elif name in ("StoveBurner", "Toaster"):
            self._change_temperature(target, "Hot", None)
        elif name == "Faucet" and target.host is not None:
            for obj in self.inside(target.host):
                if "dirtyable" in obj.cls.affordances:
                    obj.flags["isDirty"] = False
                    obj.materials.set_dirty(False)
                if "canFillWithLiquid" in obj.cls.affordances:
                    obj.flags["isFilledWithLiquid"] = True
                self.cleaned.add(obj.object_id)
        elif name == "CoffeeMachine":
            for obj in self.contents(target.object_id):
                if "canFillWithLiquid" in obj.cls.affordances:
                    obj.flags["isFilledWithLiquid"] = True

    def _change_temperature(self, receptacle: WorldObject, temperature: str, log: set[str] | None) -> None:
        """Heats or cools everything ``inside`` a receptacle."""
        for item in self.inside(receptacle.object_id):
            item.temperature = temperature
            if temperature == "Hot" and "cookable" in item.cls.affordances:
                item.flags["isCooked"] = True
            if log is not None:
                log.add(item.object_id)

    def slice(self, target: WorldObject) -> ActionResult:
        held = self.objects.get(self.held) if self.held else None
        if held is None or "Knife" not in held.cls.name:
            return ActionResult(False, "slicing needs a knife in hand", target.object_id)
        if "sliceable" not in target.cls.affordances:
            return ActionResult(False, f"{target.object_id} is not sliceable", target.object_id)
        if target.flags["isSliced"] or not target.pieces:
            return ActionResult(False, f"{target.object_id} is already sliced", target.object_id)
        spots = self._slice_spots(target)
        supports = self._supports(target)
        target.flags["isSliced"] = True
        target.active = False
        set_visible(target.entity, False)
        set_kinematic(target.entity, True)
        set_collisions(target.entity, False)
        target.entity.set_pose(sapien.Pose([0, 0, PARK_Z - 1]))
        others = self._occupied_boxes(set(target.pieces))
        for piece_id, spot in zip(target.pieces, spots):
            piece = self.objects[piece_id]
            pose, parent = spot, target.parent
            if supports and not self._rests_at(piece, spot, supports[0], others):
                free = ((self.find_free_spot(piece, support, near=spot.p), support) for support in supports)
                pose, parent = next(((p, s.object_id) for p, s in free if p is not None), (spot, target.parent))
                others.append(box_at(piece.cls.name, pose))
            self.release(piece, pose, parent, asleep=True)
            piece.temperature = target.temperature
        return ActionResult(True, target=target.object_id)

    def _supports(self, obj: WorldObject) -> list[WorldObject]:
        """The receptacle ``obj`` is in, the one that receptacle is in, and so on outwards."""
        chain = []
        while obj.parent is not None:
            obj = self.objects[obj.parent]
            chain.append(obj)
        return chain

    def _slice_spots(self, target: WorldObject) -> list[sapien.Pose]:
        """Where the pieces of ``target`` should rest: upright and side by side, ``SLICE_GAP``
        apart, in the grid (columns along the object's x, rows along its y) whose longer side is
        the shortest (a loaf's slices stand in a row along the loaf, an apple's rounds lie two by
        two), centred where the object stood, turned like it, on the surface it stood on."""
        low, high = np.asarray(load_manifest()[target.cls.slices_into[0]]["bounds"])
        count = len(target.pieces)
        pitch = (high - low)[:2] + SLICE_GAP

        def grid(columns: int) -> np.ndarray:
            return np.array([columns, math.ceil(count / columns)])

        columns = min(range(1, count + 1), key=lambda c: float(np.max(grid(c) * pitch)))
        shape = grid(columns)
        origin = target.exact_pose()
        floor = box_at(target.cls.name, origin)[0, 2]
        frame = sapien.Pose([origin.p[0], origin.p[1], floor], _yaw_quaternion(origin))
        centre = (low + high) / 2
        spots = []
        for k in range(count):
            x, y = (np.array([k % columns, k // columns]) - (shape - 1) / 2) * pitch - centre[:2]
            spots.append(frame * sapien.Pose([x, y, -low[2]]))
        return spots

    def _rests_at(self, obj: WorldObject, pose: sapien.Pose, support: WorldObject, others: list[np.ndarray]) -> bool:
        """Whether ``obj`` at ``pose`` stands on the floor of a zone of ``support``, inside it, clear
        of its walls and of the boxes ``others``."""
        for zone, (zmin, zmax, link_pose) in zip(support.cls.receptacle.zones, self.zones_world(support)):
            if self._collides(obj, pose, _stacked(others + zone_walls(support.cls, zone, link_pose))):
                continue
            local = box_at(obj.cls.name, link_pose.inv() * pose)
            on_floor = abs(local[0, 2] - zmin[2]) < ZONE_FLOOR_TOLERANCE
            if on_floor and np.all(local[0, :2] >= zmin[:2]) and np.all(local[1] <= zmax):
                return True
        return False


LAMP_LIGHT = (2.5, 2.3, 1.8)
"""Point-light colour of a switched-on lamp."""


def _pose_entry(pose: sapien.Pose | None) -> list[float]:
    """A pose as a saved state stores it: a presence bit, then position and quaternion (zeros for None)."""
    if pose is None:
        return [0.0] * (1 + POSE_SIZE)
    return [1.0, *pose.p, *pose.q]


def _pose_of(entry: np.ndarray) -> sapien.Pose:
    """The pose of a present ``_pose_entry``."""
    return sapien.Pose(entry[1:4], entry[4 : 1 + POSE_SIZE])


def _state_vector(object_id: str, value) -> np.ndarray:
    """One object's saved state as a float64 vector; ValueError naming the object when it is malformed."""
    vector = np.asarray(value, dtype=np.float64)
    if vector.shape != (OBJECT_STATE_SIZE,) or not np.isfinite(vector).all():
        raise ValueError(
            f"the saved state of {object_id} must be {OBJECT_STATE_SIZE} finite numbers "
            f"(OBJECT_STATE_LAYOUT), got shape {vector.shape}"
        )
    return vector


def _index(value: float, count: int, object_id: str) -> int:
    """A saved index in [0, count); ValueError naming the object otherwise."""
    if value != int(value) or not 0 <= value < count:
        raise ValueError(f"the saved state of {object_id} has index {value}, expected an integer in [0, {count})")
    return int(value)


def _yaw_quaternion(pose: sapien.Pose) -> list[float]:
    """The rotation about z of a pose, as a quaternion (pieces lie flat where the object stood)."""
    matrix = pose.to_transformation_matrix()
    yaw = math.atan2(matrix[1, 0], matrix[0, 0])
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
