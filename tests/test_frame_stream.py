"""The paper's • frame input (issue 34, item 1): the segmentation (class map) and depth stream on a
hand-made frame, and how the memory hands it to the policy in place of the RGB backbone's map."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vsgm_bench.agents.features import AgentMemory, FeatureSettings
from vsgm_bench.agents.perception import OraclePerception, SceneGraph, class_vocabulary
from vsgm_bench.agents.perception.backbone import VISUAL_DIM, feature_map_size
from vsgm_bench.agents.perception.frame_stream import DEPTH_RANGE, camera_depth, seg_depth_stream, stream_channels
from vsgm_bench.envs.camera import back_project

INTRINSICS = np.array([[2.0, 0.0, 2.0], [0.0, 2.0, 2.0], [0.0, 0.0, 1.0]], dtype=np.float32)
POSE = np.array([[0, 0, 1, 0.5], [-1, 0, 0, 1.0], [0, -1, 0, 1.5], [0, 0, 0, 1]], dtype=np.float32)
"""A camera at (0.5, 1, 1.5) looking along world +x (its z), its x axis world -y, its y axis down."""


def _scene(class_map: np.ndarray, depth: np.ndarray) -> SceneGraph:
    points = back_project(depth, INTRINSICS, POSE)
    return SceneGraph([], [], None, points, depth > 0, class_map.astype(np.int32), POSE, (0.5, 1.0, 0.0))


def test_the_stream_of_a_hand_made_frame():
    """A 4 x 4 frame on a 2 x 2 grid, 3 classes: per cell, the class shares of its 4 pixels, then
    its mean depth (clipped at DEPTH_RANGE = 5 m, over 5 m) and the share of pixels with depth."""
    class_map = np.array([[0, 0, -1, -1], [0, 1, -1, -1], [2, 2, 2, 2], [2, 2, 2, 2]])
    depth = np.array([[1, 1, 2, 2], [1, 1, 2, 2], [4, 4, 10, 10], [4, 4, 0, 10]], dtype=np.float32)
    scene = _scene(class_map, depth)
    assert np.allclose(camera_depth(scene), depth, atol=1e-5), "depth along the optical axis, back again"
    stream = seg_depth_stream(scene, 2, 3)
    assert DEPTH_RANGE == 5.0 and stream.shape == (stream_channels(3), 2, 2) == (5, 2, 2)
    expected = [
        [[0.75, 0.0], [0.0, 0.0]],  # class 0: 3 of the top-left cell's 4 pixels
        [[0.25, 0.0], [0.0, 0.0]],  # class 1
        [[0.0, 0.0], [1.0, 1.0]],  # class 2: the bottom half
        [[0.2, 0.4], [0.8, 1.0]],  # mean depth: 1, 2, 4 m over 5; 10 m clipped to 5
        [[1.0, 1.0], [1.0, 0.75]],  # one bottom-right pixel has no depth
    ]
    assert torch.allclose(stream, torch.tensor(expected), atol=1e-6)
    with pytest.raises(ValueError, match="a stream of side 5 for a frame of 4 x 4 pixels"):
        seg_depth_stream(scene, 5, 3)


class _Backbone:
    """A backbone map of zeros (the stream must not depend on it)."""

    def feature_map(self, rgb: np.ndarray) -> torch.Tensor:
        return torch.zeros(VISUAL_DIM, feature_map_size(), feature_map_size())


def _oracle_obs(size: int = 10) -> dict:
    """An oracle-track frame: instance 3 (a vocabulary class) fills the left half, the rest is
    background, the floor 2 m ahead everywhere."""
    segmentation = np.zeros((size, size), dtype=np.int32)
    segmentation[:, : size // 2] = 3
    table = np.full(8, -1, dtype=np.int64)
    table[3] = 4
    return {
        "rgb": np.zeros((size, size, 3), dtype=np.uint8),
        "depth": np.full((size, size), 2.0, dtype=np.float32),
        "segmentation": segmentation,
        "instance_class": table,
        "camera_intrinsics": INTRINSICS,
        "camera_pose": POSE,
    }


def test_the_memory_gives_the_stream_of_what_perception_saw_in_place_of_the_rgb_map():
    """With ``frame_input: seg_depth`` the frame is the stream of the scene graph's class map (the
    oracle's segmentation here), even for a policy that reads no graph; with RGB it is the
    backbone's map and such a policy skips perception."""
    perception = OraclePerception(_Backbone(), min_pixels=1)
    memory = AgentMemory(FeatureSettings(frame_input="seg_depth"), perception=perception)
    step = memory.observe(_oracle_obs(), graphs=())
    side, classes = feature_map_size(), len(class_vocabulary())
    assert step.graphs == {} and step.scene is not None
    assert step.frame.shape == (stream_channels(classes), side, side)
    assert torch.equal(step.frame, seg_depth_stream(step.scene, side, classes))
    assert step.frame[4, :, :2].eq(1).all() and step.frame[4, :, 3:].eq(0).all(), "class 4 fills the left cells"
    assert torch.allclose(step.frame[classes], torch.full((side, side), 2.0 / DEPTH_RANGE))
    rgb = AgentMemory(FeatureSettings(), perception=perception).observe(_oracle_obs(), graphs=())
    assert rgb.scene is None and rgb.frame.shape == (VISUAL_DIM, side, side)


def test_settings_name_the_frame_input_and_map_and_key_the_cache():
    assert FeatureSettings().cache_name == "features"
    assert FeatureSettings(perception="sgg").cache_name == "features_sgg", "the name caches had before"
    assert FeatureSettings(frame_input="seg_depth").cache_name == "features_seg_depth"
    slam = FeatureSettings(perception="sgg", frame_input="seg_depth", spatial_map="occupancy")
    assert slam.cache_name == "features_sgg_seg_depth_occupancy"
    assert FeatureSettings(backbone_size=224).cache_name == "features_backbone_size224"
    with pytest.raises(ValueError, match="unknown frame input 'seg'; choose from rgb, seg_depth"):
        FeatureSettings(frame_input="seg")
    with pytest.raises(ValueError, match="unknown spatial map 'slam'; choose from semantic, occupancy"):
        FeatureSettings(spatial_map="slam")
