"""Path planning, interaction poses and prior-ranked frontiers of the modular agent, on hand-made grids."""

import numpy as np

from vsgm_bench.agents.modular.search import (
    Pose,
    SearchSettings,
    framing_horizon,
    frontier_cells,
    grid_steps,
    in_view,
    interaction_poses,
    plan_path,
    rank_frontiers,
)
from vsgm_bench.agents.modular.semantic_map import MapSettings, SemanticMap
from vsgm_bench.agents.perception.classes import class_vocabulary
from vsgm_bench.envs.actions import HEADINGS, INTERACTION_DISTANCE, Action


def _walk(start: Pose, actions: list[Action]) -> Pose:
    pose = start
    for action in actions:
        if action == Action.MoveAhead:
            i, j = pose.ahead()
            pose = Pose(i, j, pose.heading)
        else:
            turn = 1 if action == Action.RotateLeft else -1
            pose = Pose(pose.i, pose.j, (pose.heading + turn) % len(HEADINGS))
    return pose


def _room() -> np.ndarray:
    """7 x 7 free cells with a wall along i = 3 open only at j = 6."""
    free = np.ones((7, 7), dtype=np.int8)
    free[3, :6] = -1
    return free


def test_a_star_goes_around_the_wall_through_the_gap():
    free = _room()
    start, goal = Pose(0, 0, 0), Pose(6, 0, 0)
    path = plan_path(free, start, {goal})
    assert path is not None and _walk(start, path) == goal
    moves = [a for a in path if a == Action.MoveAhead]
    assert len(moves) == 6 + 6 + 6  # up to the gap, through it, back down
    pose = start
    for action in path:  # never enters a wall
        pose = _walk(pose, [action])
        assert free[pose.cell] >= 0


def test_a_star_prefers_known_floor_and_reports_no_path():
    free = np.ones((3, 5), dtype=np.int8)
    free[1, 1:4] = 0  # unknown in the middle row
    path = plan_path(free, Pose(1, 0, 1), {Pose(1, 4, 1)})
    assert path == [Action.MoveAhead] * 4  # unknown costs more but the detour costs more still
    free[1, 1:4] = -1
    free[0, 2] = free[2, 2] = -1
    assert plan_path(free, Pose(1, 0, 1), {Pose(1, 4, 1)}) is None
    assert plan_path(free, Pose(1, 0, 1), {Pose(1, 0, 1)}) == []


def test_grid_steps_is_a_lower_bound_from_the_nearest_source():
    free = _room()
    steps = grid_steps(free, (0, 0), (6, 6))
    assert steps[0, 0] == 0 and steps[6, 6] == 0
    assert steps[6, 0] == 6
    assert np.isinf(steps[3, 0])


def test_interaction_poses_are_within_reach_and_face_the_target():
    semantic_map = SemanticMap(MapSettings(steps=20))
    semantic_map.reset((2.5, 2.5))
    free = np.ones((20, 20), dtype=np.int8)
    target = np.array([[2.5, 2.5, 0.9], [2.6, 2.5, 0.9]])
    poses = interaction_poses(semantic_map, target, free)
    assert poses
    for pose in poses:
        xy = semantic_map.pose_point(pose.cell)
        camera = np.array([xy[0], xy[1], 1.5])
        assert np.linalg.norm(target - camera, axis=1).min() <= INTERACTION_DISTANCE
        assert in_view(xy, pose.heading, target.mean(axis=0))
    west = semantic_map.pose_cell(1.75, 2.5)
    assert Pose(*west, 0) in poses and Pose(*west, 2) not in poses  # facing +x toward it, not away
    free[west] = -1
    assert not any(p.cell == west for p in interaction_poses(semantic_map, target, free))


def test_framing_horizon_looks_down_at_low_things_and_up_at_high_ones():
    assert framing_horizon(1.0, 0.5) == 45.0
    assert framing_horizon(1.0, 1.5) == 0.0
    assert framing_horizon(1.0, 2.2) == -30.0
    assert framing_horizon(0.1, 0.0) == 60.0  # the camera's limit


def test_frontiers_are_free_cells_beside_unknown_ones():
    free = np.zeros((4, 4), dtype=np.int8)
    free[:2, :2] = 1
    assert sorted(frontier_cells(free)) == [(0, 1), (1, 0), (1, 1)]


def test_the_prior_sends_search_toward_landmarks_that_go_with_the_target():
    names = class_vocabulary()
    apple, fridge, sofa = names.index("Apple"), names.index("Fridge"), names.index("Sofa")
    affinity = np.zeros((len(names), len(names)), dtype=np.float32)
    affinity[apple, fridge] = affinity[fridge, apple] = 1.0
    semantic_map = SemanticMap(MapSettings(steps=12))
    semantic_map.reset((1.5, 1.5))
    free = np.zeros((12, 12), dtype=np.int8)
    free[4:8, :] = 1  # a free corridor along j; unknown on both sides
    start = Pose(5, 1, 1)
    cells = semantic_map.settings.cells
    fridge_counts = np.zeros((cells, cells), dtype=np.int32)
    fridge_counts[5 * 5 : 6 * 5, 10 * 5 : 11 * 5] = 10  # a fridge mapped at pose cell (5, 10), far along
    semantic_map.class_counts[fridge] = fridge_counts
    sofa_counts = np.zeros((cells, cells), dtype=np.int32)
    sofa_counts[5 * 5 : 6 * 5, 2 * 5 : 3 * 5] = 10  # a sofa next to the start: no affinity with apples
    semantic_map.class_counts[sofa] = sofa_counts
    with_prior = rank_frontiers(semantic_map, free, start, apple, affinity, SearchSettings(use_prior=True))
    without = rank_frontiers(semantic_map, free, start, apple, affinity, SearchSettings(use_prior=False))
    assert abs(with_prior[0][1] - 10) <= 2  # toward the fridge
    assert abs(without[0][1] - 1) <= 1  # the nearest frontier
    tried = frozenset({with_prior[0]})
    assert with_prior[0] not in rank_frontiers(semantic_map, free, start, apple, affinity, tried=tried)
