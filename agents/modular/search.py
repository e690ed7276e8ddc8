"""Path planning and search on the modular agent's own map.

* ``plan_path``: A* (Hart, Nilsson, Raphael 1968) over the robot's poses (pose cell, heading) with
  the world's moves, MoveAhead one ``GRID`` step, RotateLeft / RotateRight 90°, each of cost 1, on
  the map's pose grid (``SemanticMap.pose_free``): free cells cost 1 to enter, unknown cells
  ``unknown_cost`` (FILM plans optimistically through the unexplored, then replans), blocked cells
  are walls. FILM uses the fast marching method on 5 cm cells (``fmm_planner.py``); on a grid of
  discrete moves A* gives the action sequence itself.
* ``interaction_poses``: the poses from which a target's points are within reach
  (``INTERACTION_DISTANCE`` from the camera, less a margin, as Prompter's 1.45 m gate) and in view
  (within the camera's horizontal field, at a camera pitch of ``HORIZON_STEP`` steps that frames
  them: ``framing_horizon``).
* ``rank_frontiers``: frontier exploration (Yamauchi 1997) for a target not yet on the map, the
  frontiers (free pose cells next to unknown ones) ranked by the VSGM prior graph's statistics:
  how strongly the target class goes with the classes mapped near each frontier (Prompter's
  landmark-weighted search, ``sem_map_model.py``, with the paper's prior graph G^SP in place of a
  language model's scores), discounted by path length; ``use_prior=False`` ranks by path length
  alone (the ablation).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vsgm_bench.agents.memory.prior_graph import SemanticPriorGraph
from vsgm_bench.agents.modular.semantic_map import SemanticMap
from vsgm_bench.envs.actions import HEADINGS, HORIZON_STEP, INTERACTION_DISTANCE, Action
from vsgm_bench.envs.camera import HEAD_FOV
from vsgm_bench.envs.floor_plans import GRID
from vsgm_bench.envs.robot import EYE_HEIGHT, HORIZON_LIMITS


@dataclass(frozen=True)
class Pose:
    """A robot pose on the agent's pose grid: cell (i, j) and heading 0..3 (``HEADINGS``)."""

    i: int
    j: int
    heading: int

    @property
    def cell(self) -> tuple[int, int]:
        return self.i, self.j

    def ahead(self) -> tuple[int, int]:
        di, dj = HEADINGS[self.heading]
        return self.i + di, self.j + dj


def _neighbours(pose: Pose) -> list[tuple[Action, Pose]]:
    i, j = pose.ahead()
    return [
        (Action.MoveAhead, Pose(i, j, pose.heading)),
        (Action.RotateLeft, Pose(pose.i, pose.j, (pose.heading + 1) % len(HEADINGS))),
        (Action.RotateRight, Pose(pose.i, pose.j, (pose.heading - 1) % len(HEADINGS))),
    ]


def plan_path(
    free: np.ndarray, start: Pose, goals: set[Pose], unknown_cost: float = 1.5, max_expansions: int = 200_000
) -> list[Action] | None:
    """The cheapest action sequence from ``start`` to any of ``goals`` over the pose grid ``free``
    ((n, n) int8: 1 free, 0 unknown, -1 blocked; ``SemanticMap.pose_free``); None when none is
    reachable. The heuristic, the breadth-first grid steps to the nearest goal cell over non-blocked
    cells (``grid_steps``), is admissible: every move costs at least 1 and turns come on top."""
    if not goals:
        return None
    if start in goals:
        return []
    n_i, n_j = free.shape
    lower_bound = grid_steps(free, *{g.cell for g in goals})

    def heuristic(pose: Pose) -> float:
        return float(lower_bound[pose.cell])

    if not np.isfinite(heuristic(start)):
        return None
    frontier = [(heuristic(start), 0.0, 0, start)]
    came: dict[Pose, tuple[Pose, Action] | None] = {start: None}
    cost = {start: 0.0}
    tie = 0
    while frontier and tie < max_expansions:
        _, g, _, pose = heapq.heappop(frontier)
        if pose in goals:
            actions = []
            while came[pose] is not None:
                pose, action = came[pose]
                actions.append(action)
            return actions[::-1]
        if g > cost[pose]:
            continue
        for action, nxt in _neighbours(pose):
            step = 1.0
            if action == Action.MoveAhead:
                if not (0 <= nxt.i < n_i and 0 <= nxt.j < n_j) or free[nxt.cell] < 0:
                    continue
                step = 1.0 if free[nxt.cell] > 0 else unknown_cost
            new = g + step
            if new < cost.get(nxt, math.inf):
                cost[nxt], came[nxt] = new, (pose, action)
                tie += 1
                heapq.heappush(frontier, (new + heuristic(nxt), new, tie, nxt))
    return None


REACH_MARGIN = 0.15
"""Metres kept inside ``INTERACTION_DISTANCE`` when choosing where to stand (Prompter gates at
1.45 m of ALFRED's 1.5 m "to account for depth errors"; here the map cells add 5 cm more)."""


def path_cells(start: Pose, actions: Sequence[Action]) -> tuple[tuple[int, int], ...]:
    """The cells a ``plan_path`` action sequence passes through, ``start``'s first (what a replay
    draws as the planned path)."""
    pose, cells = start, [start.cell]
    for action in actions:
        pose = dict(_neighbours(pose))[action]
        if pose.cell != cells[-1]:
            cells.append(pose.cell)
    return tuple(cells)


def framing_horizon(forward: float, height: float) -> float:
    """The camera horizon (degrees, positive down, a multiple of ``HORIZON_STEP`` within
    ``HORIZON_LIMITS``) that looks at a point ``forward`` metres ahead at ``height`` metres, from the
    camera at ``EYE_HEIGHT`` (the expert's ``candidate_views`` rule)."""
    pitch = math.degrees(math.atan2(EYE_HEIGHT - height, max(forward, 0.05)))
    return float(np.clip(round(pitch / HORIZON_STEP) * HORIZON_STEP, *HORIZON_LIMITS))


def in_view(pose_xy: np.ndarray, heading: int, point: np.ndarray) -> bool:
    """Whether a point's horizontal direction lies within the head camera's horizontal field
    (``HEAD_FOV``, square frames) for a robot at ``pose_xy`` with ``heading``."""
    dx, dy = point[0] - pose_xy[0], point[1] - pose_xy[1]
    angle = math.atan2(dy, dx) - heading * math.pi / 2
    angle = (angle + math.pi) % (2 * math.pi) - math.pi
    return abs(angle) < HEAD_FOV / 2 - math.radians(5)


def interaction_poses(
    semantic_map: SemanticMap, points: np.ndarray, free: np.ndarray, margin: float = REACH_MARGIN
) -> set[Pose]:
    """The poses on non-blocked pose cells from which some of the target's world ``points`` (n, 3)
    lie within ``INTERACTION_DISTANCE - margin`` of the camera and the target's centre is in view."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if not len(points):
        return set()
    reach = INTERACTION_DISTANCE - margin
    centre = points.mean(axis=0)
    centre_cell = semantic_map.pose_cell(centre[0], centre[1])
    span = int(math.ceil((reach + np.ptp(points[:, :2], axis=0).max()) / GRID)) + 1
    sample = points[:: max(1, len(points) // 400)]
    poses = set()
    for i in range(centre_cell[0] - span, centre_cell[0] + span + 1):
        for j in range(centre_cell[1] - span, centre_cell[1] + span + 1):
            if not semantic_map.in_pose_grid((i, j)) or free[i, j] < 0:
                continue
            xy = semantic_map.pose_point((i, j))
            camera = np.array([xy[0], xy[1], EYE_HEIGHT])
            if np.linalg.norm(sample - camera, axis=1).min() > reach:
                continue
            for heading in range(len(HEADINGS)):
                if in_view(xy, heading, centre):
                    poses.add(Pose(i, j, heading))
    return poses


def frontier_cells(free: np.ndarray) -> list[tuple[int, int]]:
    """Free pose cells with an unknown 4-neighbour."""
    unknown = free == 0
    near = np.zeros_like(unknown)
    near[1:] |= unknown[:-1]
    near[:-1] |= unknown[1:]
    near[:, 1:] |= unknown[:, :-1]
    near[:, :-1] |= unknown[:, 1:]
    return [tuple(int(v) for v in c) for c in np.argwhere((free > 0) & near)]


def class_affinity(prior: SemanticPriorGraph) -> np.ndarray:
    """(C, C) symmetric: the prior graph's edge weight between every two classes (receptacle
    placements, mounted furniture, co-occurrence; ``SemanticPriorGraph.relations``), 0 without an edge."""
    affinity = np.zeros((len(prior), len(prior)), dtype=np.float32)
    for subject, obj, _, weight in prior.relations:
        affinity[subject, obj] = affinity[obj, subject] = max(affinity[subject, obj], weight)
    return affinity


@dataclass(frozen=True)
class SearchSettings:
    """How frontiers are ranked."""

    use_prior: bool = True
    """Rank by the prior graph (else by path length alone: the ablation)."""
    radius: float = 2.0
    """Metres from a landmark within which a frontier gains from it (falling linearly to 0 there)."""
    prior_weight: float = 12.0
    """How many path steps a frontier beside a landmark of affinity 1 is worth."""


def rank_frontiers(
    semantic_map: SemanticMap,
    free: np.ndarray,
    start: Pose,
    target: int,
    affinity: np.ndarray | None,
    settings: SearchSettings = SearchSettings(),
    tried: frozenset[tuple[int, int]] = frozenset(),
) -> list[tuple[int, int]]:
    """The frontier cells, best first, for finding class ``target``: utility =
    ``prior_weight * max_c affinity(target, c) * max(0, 1 - d_c / radius) - path steps``, d_c the
    distance to the nearest mapped cell of landmark class c and path steps by breadth-first search
    over non-blocked cells; without the prior (``use_prior`` False or no ``affinity``) by path steps
    alone. Frontiers in ``tried`` and unreachable ones are left out."""
    cells = [c for c in frontier_cells(free) if c not in tried]
    if not cells:
        return []
    steps = grid_steps(free, start.cell)
    cells = [c for c in cells if np.isfinite(steps[c])]
    bonus = np.zeros(len(cells))
    if settings.use_prior and affinity is not None and cells:
        at = np.array(cells, dtype=np.float64)
        reach = settings.radius / GRID
        for c in semantic_map.class_counts:
            weight = float(affinity[target, c])
            landmark = np.argwhere(_pose_cells_of(semantic_map.class_mask(c), free.shape)) if weight > 0 else []
            if len(landmark):
                distance = np.linalg.norm(at[:, None, :] - landmark[None, :, :], axis=2).min(axis=1)
                bonus = np.maximum(bonus, weight * np.clip(1.0 - distance / reach, 0.0, None))
    utility = settings.prior_weight * bonus - np.array([steps[c] for c in cells])
    order = sorted(range(len(cells)), key=lambda k: (-utility[k], cells[k]))
    return [cells[k] for k in order]


def grid_steps(free: np.ndarray, *sources: tuple[int, int]) -> np.ndarray:
    """Breadth-first grid steps from the nearest of ``sources`` over non-blocked pose cells (inf
    elsewhere; sources off the grid are ignored)."""
    dist = np.full(free.shape, np.inf)
    queue = [c for c in sources if 0 <= c[0] < free.shape[0] and 0 <= c[1] < free.shape[1]]
    for cell in queue:
        dist[cell] = 0
    for i, j in queue:
        for di, dj in HEADINGS:
            n = (i + di, j + dj)
            if 0 <= n[0] < free.shape[0] and 0 <= n[1] < free.shape[1] and free[n] >= 0 and dist[n] == np.inf:
                dist[n] = dist[i, j] + 1
                queue.append(n)
    return dist


def _pose_cells_of(mask: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(steps, steps) bool: pose cells whose block of map cells holds any of ``mask``."""
    steps = shape[0]
    per = mask.shape[0] // steps
    return mask[: steps * per, : steps * per].reshape(steps, per, steps, per).any(axis=(1, 3))
