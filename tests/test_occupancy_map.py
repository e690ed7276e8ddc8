"""The SLAM baseline's map (issue 34, item 1: "Semantic Graph •* + SLAM"): Active Neural SLAM's
obstacle and explored channels from hand-made depth points, seen from the agent's pose."""

from __future__ import annotations

import numpy as np
import torch

from vsgm_bench.agents.memory.occupancy_map import OCCUPANCY_CHANNELS, OccupancyMap
from vsgm_bench.agents.modular.semantic_map import MapSettings
from vsgm_bench.agents.perception import SceneGraph

CAMERA = np.array([[1, 0, 0, 0.0], [0, 1, 0, 0.0], [0, 0, 1, 1.5], [0, 0, 0, 1]], dtype=np.float32)


def _frame(points: list[tuple[float, float, float]], pose=(0.0, 0.0, 0.0), copies: int = 4) -> SceneGraph:
    """A 1 x N frame of world points (each repeated ``copies`` times: a cell needs 3), every pixel
    with depth and no perceived class."""
    world = np.repeat(np.asarray(points, dtype=np.float32), copies, axis=0)[None]
    width = world.shape[1]
    return SceneGraph([], [], None, world, np.ones((1, width), bool), np.full((1, width), -1, np.int32), CAMERA, pose)


def test_floor_points_are_explored_and_points_in_the_band_are_obstacles_too():
    """The agent at the origin faces +x: 1 m ahead is row 5 - 2 = 3 (0.5 m cells, the agent in cell
    (5, 5)), 1 m to its right (world -y) column 7. A floor point (z 0) is explored free space, a
    point at 1 m an obstacle, a point above ``obstacle_height`` (a ceiling) explored only, and a
    point beyond ``max_depth`` of the camera not seen."""
    ahead, right, far_left, beyond = (1.0, 0.0, 0.0), (0.0, -1.0, 1.0), (0.0, 2.0, 2.4), (7.0, 0.0, 1.0)
    occupancy = OccupancyMap(pixel_stride=1)
    occupancy.update(_frame([ahead, right, far_left, beyond]))
    assert MapSettings.obstacle_height < 2.4 and MapSettings.max_depth < 7.2
    flags = occupancy.class_flags()
    obstacle, explored = (flags[..., OCCUPANCY_CHANNELS.index(c)] for c in ("obstacle", "explored"))
    assert {tuple(c) for c in np.argwhere(explored)} == {(3, 5), (5, 7), (5, 1)}
    assert {tuple(c) for c in np.argwhere(obstacle)} == {(5, 7)}


def test_the_map_accumulates_and_turns_with_the_agent_and_is_the_policys_map_graph():
    occupancy = OccupancyMap(pixel_stride=1)
    occupancy.update(_frame([(1.0, 0.0, 1.0)]))
    occupancy.update(_frame([(0.0, 1.0, 0.0)], pose=(0.0, 0.0, np.pi / 2)))
    flags = occupancy.class_flags()
    assert {tuple(c) for c in np.argwhere(flags[..., 1])} == {(3, 5), (5, 7)}, "facing +y: +x is to the right"
    assert {tuple(c) for c in np.argwhere(flags[..., 0])} == {(5, 7)}, "the first frame's obstacle, remembered"
    graph = occupancy.as_data()
    assert graph.num_nodes == 2 and graph.x.shape == (2, len(OCCUPANCY_CHANNELS) + 2)
    assert torch.equal(graph.x[:, :2], torch.tensor([[0.0, 1.0], [1.0, 1.0]])), "(obstacle, explored), row-major"
    assert graph.labels == ["explored", "obstacle"] and graph.edge_index.shape == (2, 0), "not neighbours"
    occupancy.reset()
    assert occupancy.as_data().num_nodes == 0
