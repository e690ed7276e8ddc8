"""Numbered floor plans, as ALFRED's 120 rooms, and the benchmark's splits.

A floor plan is a pure function of its number: ``load_floor_plan(n)`` draws the room size and places
the furniture with ``numpy.random.default_rng`` seeded by ``n`` (and an attempt counter when a
layout fails validation), so every machine builds the same rooms. Numbers follow AI2-THOR:
kitchens 1-30, living rooms 201-230, bedrooms 301-330, bathrooms 401-430.

Layout rules:

* wall furniture stands against a wall with its front (+x in the object frame) facing the room,
  and keeps a clearance box in front of it free of other furniture (doors swing there, the robot
  stands there);
* centre furniture (tables, ottomans) stands in the open with room to walk around it;
* mounted items sit on their host: a microwave, coffee machine or toaster on a counter top, a
  faucet behind a sink, a desk lamp on a side table or desk;
* the navigation grid is the 0.25 m lattice of points where the robot's disc touches no
  furniture or wall; the layout is accepted only when every interactable piece of furniture can
  be approached from one connected component of the grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from vsgm_bench.envs.boxes import boxes_overlap, point_box_distance
from vsgm_bench.envs.catalog import load_catalog
from vsgm_bench.envs.objects import load_manifest

GRID = 0.25
"""Navigation grid step (ALFRED's AGENT_STEP_SIZE)."""

ROBOT_RADIUS = 0.2
"""Radius of the robot's footprint disc."""

WALL_HEIGHT = 2.6
WALL_THICKNESS = 0.1
FRONT_CLEARANCE = 0.8
"""Depth of the free box kept in front of wall furniture."""

FAUCET_OFFSET = -0.22
"""Where a faucet stands on its sink, along the sink's depth: on the back ledge, spout over the basin."""

REACH = 0.85
"""Largest distance from a grid point to a piece of furniture's footprint for it to be approachable."""

ROOM_NUMBERS = {
    "Kitchen": range(1, 31),
    "LivingRoom": range(201, 231),
    "Bedroom": range(301, 331),
    "Bathroom": range(401, 431),
}
"""AI2-THOR's floor-plan numbers per room type."""

UNSEEN = {
    "valid_unseen": (10, 219, 308, 424),
    "tests_unseen": (9, 29, 215, 226, 315, 325, 404, 425),
}
"""ALFRED's held-out floor plans: one per room type for valid_unseen, two for tests_unseen."""

SPLITS = ("train", "valid_seen", "valid_unseen", "tests_seen", "tests_unseen")


def all_floor_plans() -> list[int]:
    return [n for numbers in ROOM_NUMBERS.values() for n in numbers]


def split_floor_plans(split: str) -> list[int]:
    """Floor plans of a split. Seen splits use the training rooms with new episodes, as ALFRED."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; choose from {', '.join(SPLITS)}")
    if split in UNSEEN:
        return list(UNSEEN[split])
    held_out = {n for numbers in UNSEEN.values() for n in numbers}
    return [n for n in all_floor_plans() if n not in held_out]


def room_type_of(number: int) -> str:
    for room, numbers in ROOM_NUMBERS.items():
        if number in numbers:
            return room
    raise ValueError(
        f"floor plan {number} does not exist; kitchens are 1-30, living rooms 201-230, "
        f"bedrooms 301-330, bathrooms 401-430"
    )


@dataclass(frozen=True)
class RoomRecipe:
    """What a room type is furnished with: (class, min count, max count) per placement kind."""

    size_x: tuple[float, float]
    size_y: tuple[float, float]
    wall: tuple[tuple[str, int, int], ...]
    centre: tuple[tuple[str, int, int], ...] = ()
    mounted: tuple[tuple[str, tuple[str, ...]], ...] = ()
    """(class, host classes it may stand on)."""
    floor_color: tuple[float, float, float, float] = (0.6, 0.5, 0.4, 1)
    wall_color: tuple[float, float, float, float] = (0.9, 0.88, 0.82, 1)


ROOM_RECIPES: dict[str, RoomRecipe] = {
    "Kitchen": RoomRecipe(
        size_x=(4.0, 5.5),
        size_y=(3.5, 5.0),
        wall=(
            ("Fridge", 1, 1),
            ("CounterTop", 2, 3),
            ("StoveBurner", 1, 1),
            ("SinkBasin", 1, 1),
            ("Cabinet", 1, 2),
            ("Drawer", 1, 1),
            ("GarbageCan", 1, 1),
            ("Shelf", 0, 1),
        ),
        centre=(("DiningTable", 0, 1),),
        mounted=(
            ("Microwave", ("CounterTop",)),
            ("CoffeeMachine", ("CounterTop",)),
            ("Toaster", ("CounterTop",)),
            ("Faucet", ("SinkBasin",)),
        ),
        floor_color=(0.72, 0.7, 0.66, 1),
        wall_color=(0.93, 0.9, 0.8, 1),
    ),
    "LivingRoom": RoomRecipe(
        size_x=(4.5, 6.0),
        size_y=(4.0, 5.5),
        wall=(
            ("Sofa", 1, 1),
            ("TVStand", 1, 1),
            ("Shelf", 1, 1),
            ("SideTable", 1, 2),
            ("FloorLamp", 1, 1),
            ("ArmChair", 0, 1),
            ("Dresser", 0, 1),
            ("GarbageCan", 0, 1),
            ("Drawer", 0, 1),
            ("Cabinet", 0, 1),
        ),
        centre=(("CoffeeTable", 1, 1), ("Ottoman", 0, 1)),
        mounted=(("DeskLamp", ("SideTable",)),),
        floor_color=(0.55, 0.4, 0.28, 1),
        wall_color=(0.85, 0.88, 0.9, 1),
    ),
    "Bedroom": RoomRecipe(
        size_x=(4.0, 5.5),
        size_y=(3.75, 5.0),
        wall=(
            ("Bed", 1, 1),
            ("SideTable", 1, 1),
            ("Desk", 1, 1),
            ("Dresser", 1, 1),
            ("GarbageCan", 1, 1),
            ("Shelf", 0, 1),
            ("ArmChair", 0, 1),
            ("Drawer", 0, 1),
            ("FloorLamp", 0, 1),
        ),
        mounted=(("DeskLamp", ("SideTable", "Desk")),),
        floor_color=(0.62, 0.48, 0.34, 1),
        wall_color=(0.88, 0.84, 0.9, 1),
    ),
    "Bathroom": RoomRecipe(
        size_x=(3.0, 4.0),
        size_y=(2.75, 3.75),
        wall=(
            ("BathtubBasin", 1, 1),
            ("Toilet", 1, 1),
            ("SinkBasin", 1, 1),
            ("GarbageCan", 1, 1),
            ("Cabinet", 0, 1),
            ("Shelf", 0, 1),
            ("CounterTop", 0, 1),
            ("Drawer", 0, 1),
        ),
        mounted=(("Faucet", ("SinkBasin",)),),
        floor_color=(0.82, 0.84, 0.86, 1),
        wall_color=(0.8, 0.9, 0.92, 1),
    ),
}

WALL_YAWS = {"west": 0.0, "south": math.pi / 2, "east": math.pi, "north": -math.pi / 2}
"""Yaw that turns an object's front (+x) away from each wall into the room."""


@dataclass(frozen=True)
class Placement:
    """One piece of furniture in a floor plan."""

    name: str
    """Instance name, unique in the floor plan (``CounterTop_2``)."""
    cls: str
    x: float
    y: float
    z: float
    yaw: float
    host: str | None = None
    """For mounted items: the instance they stand on."""

    def footprint(self) -> np.ndarray:
        """World-frame (2, 2) axis-aligned footprint [[xmin, ymin], [xmax, ymax]]."""
        return footprint_of(self.cls, self.x, self.y, self.yaw)


def footprint_of(cls: str, x: float, y: float, yaw: float) -> np.ndarray:
    """Axis-aligned world footprint of a class placed at (x, y) with a yaw that is a multiple of 90°."""
    low, high = np.asarray(load_manifest()[cls]["bounds"])[:, :2]
    corners = np.array([[low[0], low[1]], [low[0], high[1]], [high[0], low[1]], [high[0], high[1]]])
    c, s = math.cos(yaw), math.sin(yaw)
    rotated = corners @ np.array([[c, s], [-s, c]]) + [x, y]
    return np.stack([rotated.min(axis=0), rotated.max(axis=0)])


@dataclass
class FloorPlan:
    """A generated room: its size, furniture and navigation grid."""

    number: int
    room_type: str
    size: tuple[float, float]
    furniture: list[Placement]
    attempt: int = 0
    """How many layouts were rejected before this one (kept for reproducibility reports)."""
    reachable: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=bool))
    """(nx, ny) bool: grid points the robot can stand on and reach from the others."""
    _approach: dict[str, tuple[tuple[int, int], ...]] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )
    """Furniture name -> its approach points, computed once (the planner and the expert ask for
    them at every episode and every GotoLocation)."""

    @property
    def recipe(self) -> RoomRecipe:
        return ROOM_RECIPES[self.room_type]

    def grid_point(self, i: int, j: int) -> np.ndarray:
        return np.array([(i + 1) * GRID, (j + 1) * GRID])

    def is_reachable(self, i: int, j: int) -> bool:
        nx, ny = self.reachable.shape
        return 0 <= i < nx and 0 <= j < ny and bool(self.reachable[i, j])

    def reachable_points(self) -> list[tuple[int, int]]:
        return [tuple(int(v) for v in p) for p in np.argwhere(self.reachable)]

    def approach_points(self, name: str) -> list[tuple[int, int]]:
        """Reachable grid points within reach of a piece of furniture's footprint."""
        if name not in self._approach:
            box = self.placement(name).footprint()
            self._approach[name] = tuple(
                (i, j) for i, j in self.reachable_points() if point_box_distance(self.grid_point(i, j), box) <= REACH
            )
        return list(self._approach[name])

    def placement(self, name: str) -> Placement:
        for item in self.furniture:
            if item.name == name:
                return item
        raise KeyError(f"floor plan {self.number} has no furniture {name!r}")


def _grid_free(size: tuple[float, float], boxes: list[np.ndarray]) -> np.ndarray:
    nx, ny = int(round(size[0] / GRID)) - 1, int(round(size[1] / GRID)) - 1
    free = np.zeros((nx, ny), dtype=bool)
    for i in range(nx):
        for j in range(ny):
            point = np.array([(i + 1) * GRID, (j + 1) * GRID])
            if min(point[0], point[1], size[0] - point[0], size[1] - point[1]) < ROBOT_RADIUS:
                continue
            free[i, j] = all(point_box_distance(point, box) > ROBOT_RADIUS for box in boxes)
    return free


def _largest_component(free: np.ndarray) -> np.ndarray:
    """The largest 4-connected component of free grid points (breadth-first search)."""
    labels = np.zeros(free.shape, dtype=int)
    best, best_size, label = 0, 0, 0
    for start in map(tuple, np.argwhere(free)):
        if labels[start]:
            continue
        label += 1
        queue, size = [start], 0
        labels[start] = label
        while queue:
            i, j = queue.pop()
            size += 1
            for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                n = (i + di, j + dj)
                if 0 <= n[0] < free.shape[0] and 0 <= n[1] < free.shape[1] and free[n] and not labels[n]:
                    labels[n] = label
                    queue.append(n)
        if size > best_size:
            best, best_size = label, size
    return labels == best if best else np.zeros_like(free)


class _Layout:
    """Places one room's furniture; ``None`` from ``place_*`` means that item did not fit."""

    def __init__(self, size: tuple[float, float], rng: np.random.Generator):
        self.size = size
        self.rng = rng
        self.items: list[Placement] = []
        self.boxes: list[np.ndarray] = []
        self.clearances: list[np.ndarray] = []
        self.counts: dict[str, int] = {}

    def _name(self, cls: str) -> str:
        self.counts[cls] = self.counts.get(cls, 0) + 1
        return f"{cls}_{self.counts[cls]}"

    def _fits(self, box: np.ndarray, clearance: np.ndarray | None, gap: float) -> bool:
        if any(boxes_overlap(box, other, gap) for other in self.boxes):
            return False
        if any(boxes_overlap(box, c) for c in self.clearances):
            return False
        return clearance is None or not any(boxes_overlap(clearance, other) for other in self.boxes)

    def _accept(self, placement: Placement, box: np.ndarray, clearance: np.ndarray | None) -> Placement:
        self.items.append(placement)
        self.boxes.append(box)
        if clearance is not None:
            self.clearances.append(clearance)
        return placement

    def place_on_wall(self, cls: str, tries: int = 60) -> Placement | None:
        low, high = np.asarray(load_manifest()[cls]["bounds"])
        depth_back, width = -low[0], high[1] - low[1]
        sx, sy = self.size
        for _ in range(tries):
            wall = self.rng.choice(list(WALL_YAWS))
            length = sy if wall in ("west", "east") else sx
            if length < width + 0.2:
                continue
            along = float(self.rng.uniform(width / 2 + 0.1, length - width / 2 - 0.1))
            inset = depth_back + 0.02
            x, y = {
                "west": (inset, along),
                "east": (sx - inset, along),
                "south": (along, inset),
                "north": (along, sy - inset),
            }[wall]
            yaw = WALL_YAWS[wall]
            box = footprint_of(cls, x, y, yaw)
            front = np.array([math.cos(yaw), math.sin(yaw)])
            clearance = box.copy()
            edge = box[1] if front.sum() > 0 else box[0]
            axis = int(np.argmax(np.abs(front)))
            span = sorted([edge[axis], edge[axis] + front[axis] * FRONT_CLEARANCE])
            clearance[:, axis] = span
            if self._fits(box, clearance, gap=0.05):
                return self._accept(Placement(self._name(cls), cls, float(x), float(y), 0.0, yaw), box, clearance)
        return None

    def place_in_centre(self, cls: str, tries: int = 60) -> Placement | None:
        sx, sy = self.size
        for _ in range(tries):
            yaw = float(self.rng.choice([0.0, math.pi / 2]))
            x, y = float(self.rng.uniform(1.2, sx - 1.2)), float(self.rng.uniform(1.2, sy - 1.2))
            box = footprint_of(cls, x, y, yaw)
            if self._fits(box, None, gap=0.7):
                return self._accept(Placement(self._name(cls), cls, x, y, 0.0, yaw), box, None)
        return None

    def place_mounted(self, cls: str, hosts: tuple[str, ...]) -> Placement | None:
        """Stands ``cls`` on a host with a free slot: a faucet on the sink's back ledge, anything
        else against the back of the host's top, at one end (two items at most per host)."""
        low, high = np.asarray(load_manifest()[cls]["bounds"])
        catalog = load_catalog()
        candidates = [p for p in self.items if p.cls in hosts and p.host is None]
        self.rng.shuffle(candidates)
        for host in candidates:
            taken = [p for p in self.items if p.host == host.name]
            if cls == "Faucet":
                local_x, local_y = FAUCET_OFFSET, 0.0
                z = float(np.asarray(load_manifest()[host.cls]["bounds"])[1][2])
            elif len(taken) < 2:
                zone = catalog[host.cls].receptacle.zones[0]
                local_x = zone.min[0] - low[0] + 0.01
                local_y = zone.min[1] - low[1] + 0.02 if not taken else zone.max[1] - high[1] - 0.02
                z = zone.min[2]
            else:
                continue
            c, s = math.cos(host.yaw), math.sin(host.yaw)
            x = host.x + c * local_x - s * local_y
            y = host.y + s * local_x + c * local_y
            placement = Placement(self._name(cls), cls, float(x), float(y), float(z), host.yaw, host=host.name)
            self.items.append(placement)
            return placement
        return None


def _generate(number: int, attempt: int) -> FloorPlan | None:
    room = room_type_of(number)
    recipe = ROOM_RECIPES[room]
    rng = np.random.default_rng([number, attempt])
    size = tuple(float(np.round(rng.uniform(*r) / GRID) * GRID) for r in (recipe.size_x, recipe.size_y))
    layout = _Layout(size, rng)
    wall_items = [cls for cls, lo, hi in recipe.wall for _ in range(int(rng.integers(lo, hi + 1)))]
    wall_items.sort(key=lambda c: -float(np.ptp(np.asarray(load_manifest()[c]["bounds"])[:, 1])))
    required = {cls for cls, lo, _ in recipe.wall if lo > 0} | {cls for cls, lo, _ in recipe.centre if lo > 0}
    for cls in wall_items:
        if layout.place_on_wall(cls) is None and cls in required:
            return None
    for cls, lo, hi in recipe.centre:
        for _ in range(int(rng.integers(lo, hi + 1))):
            if layout.place_in_centre(cls) is None and lo > 0:
                return None
    for cls, hosts in recipe.mounted:
        if layout.place_mounted(cls, hosts) is None:
            return None
    reachable = _largest_component(_grid_free(size, layout.boxes))
    generated = FloorPlan(number, room, size, layout.items, attempt, reachable)
    catalog = load_catalog()
    for item in generated.furniture:
        interactable = catalog[item.cls].affordances & {"receptacle", "openable", "toggleable"}
        if interactable and not generated.approach_points(item.name):
            return None
    return generated


@lru_cache(maxsize=256)
def load_floor_plan(number: int) -> FloorPlan:
    """The floor plan with this number (deterministic; cached)."""
    room_type_of(number)
    for attempt in range(200):
        generated = _generate(number, attempt)
        if generated is not None:
            return generated
    raise RuntimeError(f"could not lay out floor plan {number} in 200 attempts")
