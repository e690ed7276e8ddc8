"""The modular agent's semantic map: a world-frame top-down grid built from depth and perception.

FILM's map (Min et al., ICLR 2022, arXiv:2110.07342, §4.2, after Chaplot et al.'s OGN,
``models/sem_mapping.py``; reference note ``modular-agents.md`` §2): every frame's depth is
back-projected with the camera's intrinsics and pose (the perception's ``SceneGraph.points``),
and each point falls into a cell of a top-down grid; points in the obstacle height band mark
obstacles, points on the floor mark free space, any point marks the cell explored, and the points
of a perceived object add evidence to its class's channel. Channels accumulate by max over the
episode (FILM's element-wise max: nothing seen is erased). As FILM's collision map, a MoveAhead
that did not move the agent marks the pose cell ahead as blocked.

Differences from FILM, from this world: the pose is given (no dead reckoning), the map is in world
coordinates around the start pose, and the robot moves on a grid of ``GRID`` steps, so the map
also answers which *pose cells* of that grid are free (``pose_free``): no obstacle within the
robot's radius of the cell's point, the world's own rule for where the robot may stand
(``envs.floor_plans``: a grid point is reachable when every piece of furniture is farther than
``ROBOT_RADIUS``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vsgm_bench.agents.perception.classes import class_vocabulary
from vsgm_bench.agents.perception.geometry import SeenPoints, points_in_range
from vsgm_bench.agents.perception.scene_graph import SceneGraph
from vsgm_bench.envs.actions import HEADINGS
from vsgm_bench.envs.floor_plans import GRID, ROBOT_RADIUS

CELLS_PER_STEP = 5
"""Map cells per grid step: FILM's 5 cm cells on the 0.25 m grid."""

CELL = GRID / CELLS_PER_STEP
"""Side of a map cell (metres)."""


@dataclass(frozen=True)
class MapSettings:
    """The map's size and the thresholds of its channels (FILM's ``map_pred_threshold``,
    ``cat_pred_threshold``, ``min_z``/``max_z``, ``vision_range``)."""

    steps: int = 50
    """Side of the map in grid steps (50 x 0.25 m = 12.5 m, FILM's 12 m): any room of the world
    (at most 6 m a side) fits around any start pose."""
    floor_height: float = 0.05
    """Points below this height are floor (free space)."""
    obstacle_height: float = 2.0
    """Points between ``floor_height`` and this height are obstacles (walls and furniture up to
    above the 1.5 m camera, FILM's camera height + 0.5 m)."""
    max_depth: float = 6.0
    """Points farther from the camera are ignored (FILM's 5 m vision range; the rooms are smaller)."""
    obstacle_hits: int = 2
    """Points a cell needs to count as an obstacle."""
    class_hits: int = 3
    """Points of a class a cell needs to count as holding that class (FILM: 5 with true depth)."""
    pixel_stride: int = 2
    """Every ``pixel_stride``-th pixel row and column is projected (FILM maps at half resolution)."""

    @property
    def cells(self) -> int:
        """Side of the map in cells."""
        return self.steps * CELLS_PER_STEP


class SemanticMap:
    """The grid of one episode, centred on the start pose (``reset``), in world coordinates.

    Channels (each (cells, cells), index [ix, iy] with x = ``origin[0] + (ix + 0.5) * CELL``):
    ``obstacle`` and ``floor`` point counts, ``explored``, per-class point counts (``class_counts``,
    allocated for classes seen), ``visited`` pose cells and ``blocked`` pose cells (failed moves).

    Args:
        settings: size and thresholds.
    """

    def __init__(self, settings: MapSettings = MapSettings()):
        self.settings = settings
        self.classes = class_vocabulary()
        self.reset((0.0, 0.0))

    def reset(self, start: tuple[float, float]) -> None:
        """An empty map whose centre pose cell is the grid point nearest ``start`` (x, y)."""
        n, steps = self.settings.cells, self.settings.steps
        centre = np.round(np.asarray(start, dtype=np.float64) / GRID) * GRID
        self.origin = centre - (steps // 2) * GRID
        """(x, y) of pose cell (0, 0), the map's corner."""
        self.obstacle = np.zeros((n, n), dtype=np.int32)
        self.floor = np.zeros((n, n), dtype=np.int32)
        self.explored = np.zeros((n, n), dtype=bool)
        self.class_counts: dict[int, np.ndarray] = {}
        self.visited = np.zeros((steps, steps), dtype=bool)
        self.blocked = np.zeros((steps, steps), dtype=bool)

    # ------------------------------------------------------------------ coordinates
    def pose_cell(self, x: float, y: float) -> tuple[int, int]:
        """The pose cell (grid point) nearest world (x, y)."""
        return int(round((x - self.origin[0]) / GRID)), int(round((y - self.origin[1]) / GRID))

    def pose_point(self, cell: tuple[int, int]) -> np.ndarray:
        """World (x, y) of a pose cell's grid point."""
        return self.origin + np.asarray(cell, dtype=np.float64) * GRID

    def map_cell(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Map cell indices of world coordinates (may fall outside the map)."""
        return (
            np.floor((np.asarray(x) - self.origin[0]) / CELL + CELLS_PER_STEP / 2).astype(np.int64),
            np.floor((np.asarray(y) - self.origin[1]) / CELL + CELLS_PER_STEP / 2).astype(np.int64),
        )

    def in_pose_grid(self, cell: tuple[int, int]) -> bool:
        return 0 <= cell[0] < self.settings.steps and 0 <= cell[1] < self.settings.steps

    # ------------------------------------------------------------------ updates
    def update(self, graph: SceneGraph) -> None:
        """Adds one frame: its points (``graph.points`` where ``graph.valid``, within ``max_depth``
        of the camera) to the obstacle / floor / explored channels, and each perceived object's
        points to its class channel; the agent's pose cell is marked visited. The projection and
        the height bands are ``perception.geometry``'s (``points_in_range``), which the SLAM
        baseline's occupancy map shares."""
        s = self.settings
        camera = np.asarray(graph.camera_pose, dtype=np.float64)[:3, 3]
        seen = points_in_range(graph.points, graph.valid, graph.class_map, camera, s.pixel_stride, s.max_depth)
        ix, iy = self.map_cell(seen.points[:, 0], seen.points[:, 1])
        inside = (ix >= 0) & (ix < s.cells) & (iy >= 0) & (iy < s.cells)
        seen = SeenPoints(seen.points[inside], seen.classes[inside])
        ix, iy, classes = ix[inside], iy[inside], seen.classes
        flat = ix * s.cells + iy
        size = s.cells * s.cells
        self.explored.reshape(-1)[flat] = True
        floor, obstacle = seen.height_bands(s.floor_height, s.obstacle_height)
        self.floor += np.bincount(flat[floor], minlength=size).reshape(s.cells, s.cells).astype(np.int32)
        self.obstacle += np.bincount(flat[obstacle], minlength=size).reshape(s.cells, s.cells).astype(np.int32)
        for c in np.unique(classes[classes >= 0]):
            counts = np.bincount(flat[classes == c], minlength=size).reshape(s.cells, s.cells).astype(np.int32)
            self.class_counts[int(c)] = self.class_counts.get(int(c), 0) + counts
        x, y, _ = graph.agent_pose
        cell = self.pose_cell(x, y)
        if self.in_pose_grid(cell):
            self.visited[cell] = True
            self.blocked[cell] = False

    def mark_blocked_ahead(self, x: float, y: float, heading: int) -> tuple[int, int] | None:
        """A MoveAhead from (x, y) with ``heading`` (0..3) did not move the agent: the pose cell
        ahead is blocked (FILM's collision map). Returns it (None when it is off the map)."""
        i, j = self.pose_cell(x, y)
        di, dj = HEADINGS[heading % len(HEADINGS)]
        ahead = (i + di, j + dj)
        if not self.in_pose_grid(ahead):
            return None
        self.blocked[ahead] = True
        return ahead

    # ------------------------------------------------------------------ queries
    def obstacles(self) -> np.ndarray:
        """(cells, cells) bool: cells with at least ``obstacle_hits`` obstacle points."""
        return self.obstacle >= self.settings.obstacle_hits

    def class_mask(self, class_index: int) -> np.ndarray:
        """(cells, cells) bool: cells with at least ``class_hits`` points of the class."""
        counts = self.class_counts.get(int(class_index))
        if counts is None:
            return np.zeros((self.settings.cells, self.settings.cells), dtype=bool)
        return counts >= self.settings.class_hits

    def dominant_classes(self) -> np.ndarray:
        """(cells, cells) int32: the class with most points in each cell that holds one, -1 elsewhere
        (``AgentDebug.spatial_map``'s layout)."""
        n = self.settings.cells
        out = np.full((n, n), -1, dtype=np.int32)
        best = np.zeros((n, n), dtype=np.int32)
        for c, counts in self.class_counts.items():
            better = (counts >= self.settings.class_hits) & (counts > best)
            out[better], best[better] = c, counts[better]
        return out

    def _disk_offsets(self) -> np.ndarray:
        """(k, 2) map-cell offsets from the cell centred on a pose point to the cells whose centres
        lie within ``ROBOT_RADIUS`` of it."""
        reach = int(np.ceil(ROBOT_RADIUS / CELL))
        d = np.arange(-reach, reach + 1)
        di, dj = np.meshgrid(d, d, indexing="ij")
        inside = np.hypot(di * CELL, dj * CELL) < ROBOT_RADIUS
        return np.stack([di[inside], dj[inside]], axis=1)

    def pose_map_cell(self, cell: tuple[int, int]) -> tuple[int, int]:
        """The map cell centred on a pose cell's grid point."""
        return cell[0] * CELLS_PER_STEP + CELLS_PER_STEP // 2, cell[1] * CELLS_PER_STEP + CELLS_PER_STEP // 2

    def pose_free(self) -> np.ndarray:
        """(steps, steps) int8 per pose cell: 1 free (its point's neighbourhood was seen and holds no
        obstacle within ``ROBOT_RADIUS``), 0 unknown (not seen), -1 blocked (an obstacle within the
        radius, or a failed move into it). Visited cells are free."""
        s = self.settings
        obstacles, seen = self.obstacles(), self.explored
        centres = np.arange(s.steps) * CELLS_PER_STEP + CELLS_PER_STEP // 2
        out = np.zeros((s.steps, s.steps), dtype=np.int8)
        near_obstacle = np.zeros((s.steps, s.steps), dtype=bool)
        near_seen = np.zeros((s.steps, s.steps), dtype=bool)
        for di, dj in self._disk_offsets():
            ii, jj = np.clip(centres + di, 0, s.cells - 1), np.clip(centres + dj, 0, s.cells - 1)
            near_obstacle |= obstacles[np.ix_(ii, jj)]
            near_seen |= seen[np.ix_(ii, jj)]
        centre_seen = seen[np.ix_(np.clip(centres, 0, s.cells - 1), np.clip(centres, 0, s.cells - 1))]
        out[near_seen & centre_seen] = 1
        out[near_obstacle | self.blocked] = -1
        out[self.visited] = 1
        return out
