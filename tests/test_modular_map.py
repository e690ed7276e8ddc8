"""The modular agent's semantic map, built from synthetic depth: a camera over a flat floor with a box."""

import math

import numpy as np
import pytest

from vsgm_bench.agents.modular.semantic_map import CELL, CELLS_PER_STEP, MapSettings, SemanticMap
from vsgm_bench.agents.perception import SceneGraph
from vsgm_bench.agents.perception.classes import class_vocabulary
from vsgm_bench.envs.camera import back_project
from vsgm_bench.envs.floor_plans import GRID

SIZE = 300
EYE = 1.5
BOX = (1.0, 1.5, -0.25, 0.25, 0.8)
"""x from 1.0 to 1.5, y from -0.25 to 0.25, top at 0.8 m."""


def _camera(pitch_degrees: float, yaw: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV intrinsics (90° field) and the camera-to-world pose of a camera at (0, 0, EYE) looking
    along yaw, pitched down."""
    f = SIZE / 2
    intrinsics = np.array([[f, 0, SIZE / 2], [0, f, SIZE / 2], [0, 0, 1]], dtype=np.float32)
    pitch = math.radians(pitch_degrees)
    forward = np.array([math.cos(yaw) * math.cos(pitch), math.sin(yaw) * math.cos(pitch), -math.sin(pitch)])
    right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
    down = np.cross(forward, right)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = right, down, forward, [0, 0, EYE]
    return intrinsics, pose


def _ray_depth(intrinsics: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Depth along the optical axis of the floor (z = 0) and the box, ray-traced per pixel."""
    u, v = np.meshgrid(np.arange(SIZE) + 0.5, np.arange(SIZE) + 0.5)
    rays_cam = np.stack(
        [(u - intrinsics[0, 2]) / intrinsics[0, 0], (v - intrinsics[1, 2]) / intrinsics[1, 1], np.ones_like(u)], -1
    )
    rays = rays_cam @ pose[:3, :3].T
    origin = pose[:3, 3]
    depth = np.full((SIZE, SIZE), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_floor = np.where(rays[..., 2] < 0, -origin[2] / rays[..., 2], np.inf)
        depth = np.minimum(depth, t_floor)
        x0, x1, y0, y1, top = BOX
        t_top = np.where(rays[..., 2] < 0, (top - origin[2]) / rays[..., 2], np.inf)
        hit = origin[:2] + t_top[..., None] * rays[..., :2]
        on_top = (hit[..., 0] >= x0) & (hit[..., 0] <= x1) & (hit[..., 1] >= y0) & (hit[..., 1] <= y1)
        t_side = np.where(rays[..., 0] > 0, (x0 - origin[0]) / rays[..., 0], np.inf)
        side = origin + t_side[..., None] * rays
        on_side = (side[..., 1] >= y0) & (side[..., 1] <= y1) & (side[..., 2] >= 0) & (side[..., 2] <= top)
        depth = np.minimum(depth, np.where(on_top, t_top, np.inf))
        depth = np.minimum(depth, np.where(on_side, t_side, np.inf))
    return depth.astype(np.float32)  # t along a ray of unit optical-axis component is the depth


def _graph(pitch: float = 30.0, box_class: int | None = None) -> SceneGraph:
    intrinsics, pose = _camera(pitch)
    depth = _ray_depth(intrinsics, pose)
    valid = np.isfinite(depth)
    points = back_project(np.where(valid, depth, 0), intrinsics, pose)
    class_map = np.full(depth.shape, -1, dtype=np.int32)
    if box_class is not None:
        class_map[valid & (points[..., 2] > 0.05)] = box_class
    return SceneGraph([], [], None, points, valid, class_map, pose.astype(np.float32), (0.0, 0.0, 0.0))


def _cell_of(semantic_map: SemanticMap, x: float, y: float) -> tuple[int, int]:
    ix, iy = semantic_map.map_cell(np.array([x]), np.array([y]))
    return int(ix[0]), int(iy[0])


def test_synthetic_depth_marks_floor_free_and_the_box_an_obstacle_of_its_class():
    table = class_vocabulary().index("SideTable")
    semantic_map = SemanticMap(MapSettings())
    semantic_map.reset((0.0, 0.0))
    semantic_map.update(_graph(box_class=table))
    obstacles = semantic_map.obstacles()
    assert obstacles[_cell_of(semantic_map, 1.1, 0.0)]
    assert obstacles[_cell_of(semantic_map, 1.3, 0.1)]
    assert not obstacles[_cell_of(semantic_map, 0.6, 0.0)]
    assert semantic_map.floor[_cell_of(semantic_map, 0.6, 0.0)] > 0
    assert semantic_map.explored[_cell_of(semantic_map, 0.6, 0.0)]
    assert not semantic_map.explored[_cell_of(semantic_map, -1.0, 0.0)]  # behind the camera
    assert semantic_map.class_mask(table)[_cell_of(semantic_map, 1.2, 0.0)]
    assert not semantic_map.class_mask(table)[_cell_of(semantic_map, 0.6, 0.0)]
    dominant = semantic_map.dominant_classes()
    assert dominant[_cell_of(semantic_map, 1.2, 0.0)] == table
    assert dominant[_cell_of(semantic_map, 0.6, 0.0)] == -1


def test_pose_cells_near_the_box_are_blocked_and_seen_floor_is_free():
    semantic_map = SemanticMap(MapSettings())
    semantic_map.reset((0.0, 0.0))
    semantic_map.update(_graph())
    free = semantic_map.pose_free()
    start = semantic_map.pose_cell(0.0, 0.0)
    assert free[start] == 1  # visited
    assert free[semantic_map.pose_cell(0.75, 0.0)] == 1  # the floor 0.25 m short of the box: clear of it
    assert free[semantic_map.pose_cell(1.0, 0.0)] == -1  # at the box's edge: within the robot radius
    assert free[semantic_map.pose_cell(-1.0, 0.0)] == 0  # never seen


def test_evidence_accumulates_and_is_never_erased():
    semantic_map = SemanticMap(MapSettings())
    semantic_map.reset((0.0, 0.0))
    semantic_map.update(_graph())
    first = semantic_map.obstacle.copy()
    semantic_map.update(_graph(pitch=45.0))
    assert (semantic_map.obstacle >= first).all()
    assert semantic_map.obstacle.sum() > first.sum()


def test_a_failed_move_blocks_the_cell_ahead_until_the_agent_stands_there():
    semantic_map = SemanticMap(MapSettings())
    semantic_map.reset((0.0, 0.0))
    ahead = semantic_map.mark_blocked_ahead(0.0, 0.0, heading=1)  # +y
    assert ahead == (semantic_map.pose_cell(0.0, GRID))
    assert semantic_map.pose_free()[ahead] == -1


def test_the_map_is_centred_on_the_start_and_its_cells_nest_in_the_grid():
    semantic_map = SemanticMap(MapSettings(steps=10))
    semantic_map.reset((1.3, 2.2))
    assert semantic_map.pose_cell(1.25, 2.25) == (5, 5)
    np.testing.assert_allclose(semantic_map.pose_point((5, 5)), [1.25, 2.25])
    assert semantic_map.pose_map_cell((5, 5)) == _cell_of(semantic_map, 1.25, 2.25)
    assert CELL * CELLS_PER_STEP == pytest.approx(GRID)
