"""The policy's frame input, the VSGM paper's • (Table 2: "• means segmentation and depth image").

The paper replaces the RGB frame with "a semantic segmentation image I^seg_t ∈ R^{h×w×3} and a
depth image" (§4.3, "Semantic Graph") in five of Table 2's eight rows (MOCA •, Oracle Semantic
Graph •, Semantic Graph •*, Semantic Graph •* + SLAM, VSGM •*). Its segmentation image is the
class map painted in class colours; here the class map itself is the input, each class its own
channel, so that no colour has to be decoded. ``FRAME_INPUTS`` names the two inputs a training
config chooses between (``FeatureSettings.frame_input``):

* ``rgb``: the frozen backbone's map of the RGB frame (1280 × h × w, the MOCA and VSGM rows);
* ``seg_depth``: ``seg_depth_stream`` of the scene graph, the class map and depth perception gave:
  the oracle's segmentation in the oracle track, the learned SGG's predicted instances in the rgbd
  track (the "*"), so the stream reads nothing but perception's output.

The stream has the backbone map's side (``backbone.feature_map_size``), so a policy's sizes are
those of its RGB variant but for the frame's channels: per cell of a side × side grid over the
frame, the fraction of its pixels perceived as each vocabulary class (c channels), its mean depth
over the pixels that have one, clipped to ``DEPTH_RANGE`` and divided by it, and the fraction of
its pixels that have depth (2 channels).
"""

from __future__ import annotations

import numpy as np
import torch

from vsgm_bench.agents.perception.scene_graph import SceneGraph

FRAME_INPUTS = ("rgb", "seg_depth")
"""The policy's frame inputs: the backbone's RGB map, or the segmentation and depth stream (•)."""

DEPTH_RANGE = 5.0
"""Metres at which the stream's depth channel saturates (1): FILM's and ALFRED's agents' 5 m vision
range; the rooms are at most 6 m a side."""

DEPTH_CHANNELS = 2
"""The stream's channels after the classes: mean depth and depth coverage."""


def check_frame_input(name: str) -> str:
    """``name`` when it is one of ``FRAME_INPUTS``; else ValueError naming them."""
    if name not in FRAME_INPUTS:
        raise ValueError(f"unknown frame input {name!r}; choose from {', '.join(FRAME_INPUTS)}")
    return name


def stream_channels(num_classes: int) -> int:
    """Channels of ``seg_depth_stream`` for a vocabulary of ``num_classes`` classes."""
    return num_classes + DEPTH_CHANNELS


def camera_depth(scene: SceneGraph) -> np.ndarray:
    """(H, W) float32 depth along the optical axis of every pixel (0 where ``valid`` is False): the
    scene graph's world points brought back to the camera, the inverse of ``envs.camera.back_project``
    (its z axis, the pose's third column, points forward)."""
    pose = np.asarray(scene.camera_pose, dtype=np.float64)
    depth = ((scene.points - pose[:3, 3]) @ pose[:3, 2]).astype(np.float32)
    return np.where(scene.valid, depth, np.float32(0.0))


def seg_depth_stream(scene: SceneGraph, side: int, num_classes: int) -> torch.Tensor:
    """(num_classes + 2, side, side) float32: the • frame stream of one frame (see the module doc).
    Pixel (i, j) of an H × W frame falls in cell (i · side // H, j · side // W); a cell's class
    channels sum to the share of its pixels that perception assigned a class."""
    class_map = np.asarray(scene.class_map)
    height, width = class_map.shape
    if side < 1 or side > min(height, width):
        raise ValueError(f"a stream of side {side} for a frame of {height} x {width} pixels: need 1 <= side <= both")
    cells = side * side
    cell = ((np.arange(height) * side // height)[:, None] * side + (np.arange(width) * side // width)[None, :]).ravel()
    pixels = np.bincount(cell, minlength=cells).astype(np.float32)
    classes = class_map.ravel()
    known = (classes >= 0) & (classes < num_classes)
    per_class = np.bincount(cell[known] * num_classes + classes[known], minlength=cells * num_classes)
    fractions = per_class.reshape(cells, num_classes).astype(np.float32) / pixels[:, None]
    valid = np.asarray(scene.valid).ravel()
    depth = np.minimum(camera_depth(scene).ravel(), DEPTH_RANGE) / DEPTH_RANGE
    with_depth = np.bincount(cell[valid], minlength=cells).astype(np.float32)
    depth_sum = np.bincount(cell[valid], weights=depth[valid], minlength=cells).astype(np.float32)
    mean_depth = np.divide(depth_sum, with_depth, out=np.zeros(cells, dtype=np.float32), where=with_depth > 0)
    stream = np.concatenate([fractions, mean_depth[:, None], (with_depth / pixels)[:, None]], axis=1)
    return torch.from_numpy(np.ascontiguousarray(stream.T.reshape(-1, side, side)))
