"""The SLAM baseline's map (the VSGM paper's Table 2 row "Semantic Graph •* + SLAM"): an egocentric
occupancy and explored-area map from depth and pose, in place of the Spatial Semantic Map.

The paper "combined the SLAM of [Chaplot et al. 2020] with the Semantic graph" (§4.3, "Semantic Map
performance"): Active Neural SLAM (Chaplot, Gandhi, Gupta, Gupta, Salakhutdinov, "Learning to
Explore using Active Neural SLAM", ICLR 2020, arXiv:2004.05155), whose mapper gives a two-channel
top-down map, obstacles and explored area, accumulated over the episode in world coordinates and
read by its policy as an egocentric crop around the agent. It holds no object classes: "only the
information of space and obstacles" (§4.3).

Here the pose is given (as the VSGM agent's spatial map reads it), so there is no pose estimation,
and the map is built as ANS's depth projection builds it: every depth point in range, seen from
above (``perception.geometry.points_in_range``, the projection the modular agent's map uses, with its
height band: floor below ``floor_height``, obstacle up to ``obstacle_height``), counts toward the
explored channel of its cell, and the points in the obstacle band toward its obstacle channel. The
world memory, the egocentric s × s view and the graph the policy reads are the Spatial Semantic
Map's (``SpatialSemanticMap``, Algorithm 3's G^M_t) with these two channels for its c classes: one
node per cell that holds either, x = (obstacle, explored) flags || cell coordinates in [-1, 1],
4-neighbour edges, so that the policy reads it as it reads the spatial map (its ``map`` graph).
"""

from __future__ import annotations

import numpy as np

from vsgm_bench.agents.memory.spatial_map import SpatialSemanticMap
from vsgm_bench.agents.modular.semantic_map import MapSettings
from vsgm_bench.agents.perception import SceneGraph
from vsgm_bench.agents.perception.geometry import points_in_range

OCCUPANCY_CHANNELS = ("obstacle", "explored")
"""Active Neural SLAM's map channels, in the order of the map's c layers."""
OBSTACLE, EXPLORED = range(len(OCCUPANCY_CHANNELS))


class OccupancyMap(SpatialSemanticMap):
    """Active Neural SLAM's obstacle and explored-area map as an egocentric graph (see the module doc).

    Args:
        size, cell, min_points, world_cell, world_extent, pixel_stride: ``SpatialSemanticMap``'s.
        floor_height, obstacle_height, max_depth: the height band and the range of the depth points
            counted (the modular agent's ``MapSettings`` defaults).
    """

    def __init__(
        self,
        size: int = 10,
        cell: float = 0.5,
        min_points: int = 3,
        world_cell: float = 0.25,
        world_extent: float = 24.0,
        pixel_stride: int = 2,
        floor_height: float = MapSettings.floor_height,
        obstacle_height: float = MapSettings.obstacle_height,
        max_depth: float = MapSettings.max_depth,
    ):
        super().__init__(
            size,
            cell,
            num_classes=len(OCCUPANCY_CHANNELS),
            min_points=min_points,
            world_cell=world_cell,
            world_extent=world_extent,
            pixel_stride=pixel_stride,
        )
        self.floor_height = float(floor_height)
        self.obstacle_height = float(obstacle_height)
        self.max_depth = float(max_depth)

    def channel_names(self) -> tuple[str, ...]:
        return OCCUPANCY_CHANNELS

    def update(self, scene: SceneGraph) -> None:
        """Adds one frame's depth points in range: each to the explored channel of its cell, those in
        the obstacle band also to the obstacle channel; then moves the map to the agent's pose."""
        self.move_to(scene.agent_pose)
        camera = np.asarray(scene.camera_pose, dtype=np.float64)[:3, 3]
        seen = points_in_range(scene.points, scene.valid, scene.class_map, camera, self.pixel_stride, self.max_depth)
        _, obstacle = seen.height_bands(self.floor_height, self.obstacle_height)
        points = np.concatenate([seen.points, seen.points[obstacle]])
        channels = np.concatenate([np.full(len(seen.points), EXPLORED), np.full(int(obstacle.sum()), OBSTACLE)])
        self.add_points(points, channels)
