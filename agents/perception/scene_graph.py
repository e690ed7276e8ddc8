"""Perception's output, the one thing downstream of it reads: the scene graph of one frame.

The VSGM paper's SGG (§3 "Semantic Graph") gives, per frame, the objects O in view with class c,
visual feature feat^V and attributes A, and the relations r between them; each object's node
feature is the paper's Eq. (node feature)

    feat^N = feat^V || A || feat^word            (1280 + 23 + 384 = 1687 dimensions)

``SceneGraph`` adds what the memory (Algorithms 1-3), the policy and the interaction mask need of
the same frame: the backbone's frame features, every pixel's world point, the class map and the
camera's and agent's poses. Every perception source (``vsgm_bench.agents.perception``) fills it
the same way, so graphs, map, masks and replays never read observation channels: a source finds
the frame's ``Instances`` (the oracle from the simulator's channels, a learned SGG from RGB-D) and
``build_scene_graph`` turns them, the sensor's depth and camera and the frame's backbone map into
the scene graph (``InstancePerception`` is that pipeline).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from vsgm_bench.agents.perception.backbone import VISUAL_DIM, Backbone, pool_in_masks
from vsgm_bench.agents.perception.classes import (
    WORD_DIM,
    attribute_vectors,
    class_vocabulary,
    container_classes,
    word_vectors,
)
from vsgm_bench.agents.perception.geometry import (
    InstancePoints,
    Relation,
    RelationThresholds,
    agent_pose_2d,
    instance_points,
    spatial_relations,
)
from vsgm_bench.agents.perception.instances import Instances
from vsgm_bench.envs.camera import back_project
from vsgm_bench.envs.catalog import ATTRIBUTE_DIM
from vsgm_bench.envs.household import MIN_VISIBLE_PIXELS

NODE_FEATURE_DIM = VISUAL_DIM + ATTRIBUTE_DIM + WORD_DIM
"""feat^N = feat^V || A || feat^word."""


@dataclass
class PerceivedObject:
    """One object O in view, with the paper's per-object SGG outputs."""

    instance_id: int
    """The source's id of the instance in this frame: the segmentation id for the oracle (the
    global graph's ``oracle`` method matches on it)."""
    class_index: int
    """c, an index of ``class_vocabulary()``."""
    class_name: str
    mask: np.ndarray
    """(H, W) bool."""
    pixels: int
    """Pixels of the instance in the frame."""
    visual: np.ndarray
    """feat^V (1280,) float32."""
    attributes: np.ndarray
    """A (23,) float32."""
    word: np.ndarray
    """feat^word (384,) float32."""
    points: np.ndarray
    """(n, 3) world points of its pixels that have depth (n > 0)."""
    centroid: np.ndarray
    """(3,) world-frame mean of ``points``."""
    bounds: np.ndarray
    """(2, 3) world-frame min and max of ``points``."""
    score: float = 1.0
    """The source's confidence in the detection (1 for the oracle)."""

    @property
    def node_feature(self) -> np.ndarray:
        """feat^N = feat^V || A || feat^word (1687,)."""
        return np.concatenate([self.visual, self.attributes, self.word]).astype(np.float32)

    @property
    def pixel_centroid(self) -> np.ndarray:
        """(2,) mean (row, column) of the mask's pixels."""
        return np.argwhere(self.mask).mean(0)


def node_features(objects: Sequence[PerceivedObject]) -> np.ndarray:
    """(N, 1687) feat^N of each object (N may be 0)."""
    if not objects:
        return np.zeros((0, NODE_FEATURE_DIM), dtype=np.float32)
    return np.stack([o.node_feature for o in objects])


@dataclass
class SceneGraph:
    """What perception gives for one frame."""

    objects: list[PerceivedObject]
    """O, ordered by ``instance_id``."""
    relations: list[Relation]
    """r, between indices of ``objects``."""
    frame_features: torch.Tensor | None
    """(1280, h, w) backbone map of the whole frame (the policy's visual input)."""
    points: np.ndarray
    """(H, W, 3) world point of every pixel (meaningless where ``valid`` is False)."""
    valid: np.ndarray
    """(H, W) bool: pixels with a depth reading."""
    class_map: np.ndarray
    """(H, W) int32: the vocabulary class of each perceived object's pixels, -1 elsewhere."""
    camera_pose: np.ndarray
    """(4, 4) camera-to-world of the frame."""
    agent_pose: tuple[float, float, float]
    """The agent's (x, y, yaw in radians counter-clockwise from +x) at the frame."""

    @property
    def labels(self) -> list[str]:
        return [o.class_name for o in self.objects]

    def of_class(self, class_index: int) -> list[PerceivedObject]:
        """The perceived objects of one class, in ``objects`` order."""
        return [o for o in self.objects if o.class_index == class_index]

    def class_under(self, mask: np.ndarray) -> int | None:
        """The class most of the mask's perceived pixels belong to; None when it covers none."""
        classes = self.class_map[np.asarray(mask, dtype=bool)]
        classes = classes[classes >= 0]
        return int(np.bincount(classes).argmax()) if classes.size else None


RELATION_POINTS = 1500
"""At most this many points per object enter the relation rules (a regular subsample), which
bounds their cost on large furniture."""


def _grouped_points(masks: np.ndarray, pixels: np.ndarray, points: np.ndarray, valid: np.ndarray) -> InstancePoints:
    """The world points with depth under each of the (N, H, W) masks of ``pixels`` pixels each: one
    ``instance_points`` pass over their label map when they are disjoint (the oracle's), else one
    pass per mask."""
    ids = np.arange(1, len(masks) + 1)
    pixel_indices = [np.flatnonzero(mask) for mask in masks]
    if pixels.sum() == np.count_nonzero(masks.any(axis=0)):
        labels = np.zeros(valid.size, dtype=np.int32)
        for instance_id, indices in zip(ids, pixel_indices):
            labels[indices] = instance_id
        return instance_points(labels.reshape(valid.shape), points, valid, ids)
    parts = [instance_points(mask.astype(np.int32), points, valid, ids[:1]) for mask in masks]
    return InstancePoints(
        [part.points[0] for part in parts],
        np.concatenate([part.centroids for part in parts]),
        np.concatenate([part.bounds for part in parts]),
    )


def build_scene_graph(
    instances: Instances,
    obs: dict[str, Any],
    frame_features: torch.Tensor,
    min_pixels: int = MIN_VISIBLE_PIXELS,
    relation_thresholds: RelationThresholds = RelationThresholds(),
    relation_points: int = RELATION_POINTS,
) -> SceneGraph:
    """The scene graph of one frame from its ``instances`` (any source's), the observation's
    ``depth``, ``camera_intrinsics``, ``camera_pose`` (and ``agent_pose`` when present) and the
    frame's backbone map: the instances of at least ``min_pixels`` pixels (ALFRED's
    ``MIN_VISIBLE_PIXELS``) that have depth become the objects O, in the instances' order, with
    feat^V pooled in their masks, A from their class and state flags, feat^word, their world points,
    and the 3-D relations r between them (``spatial_relations``).

    Raises:
        ValueError: masks of another size than the depth frame, or classes outside the vocabulary.
    """
    depth = np.asarray(obs["depth"], dtype=np.float32)
    if instances.masks.shape[1:] != depth.shape:
        raise ValueError(f"instance masks of size {instances.masks.shape[1:]} for a depth frame of {depth.shape}")
    vocabulary = class_vocabulary()
    if len(instances) and not (0 <= instances.classes.min() and instances.classes.max() < len(vocabulary)):
        raise ValueError(f"instance classes must index the {len(vocabulary)}-class vocabulary, got {instances.classes}")
    pose = np.asarray(obs["camera_pose"], dtype=np.float32)
    points = back_project(depth, np.asarray(obs["camera_intrinsics"], dtype=np.float32), pose)
    valid = np.isfinite(depth) & (depth > 0)
    agent_pose = agent_pose_2d(obs)
    class_map = np.full(depth.shape, -1, dtype=np.int32)
    pixel_counts = np.count_nonzero(instances.masks.reshape(len(instances), depth.size), axis=1)
    large = np.flatnonzero(pixel_counts >= min_pixels)
    grouped = _grouped_points(instances.masks[large], pixel_counts[large], points, valid)
    seen = np.array([len(world) > 0 for world in grouped.points], dtype=bool)
    if not seen.any():
        return SceneGraph([], [], frame_features, points, valid, class_map, pose, agent_pose)
    kept = large[seen]
    object_points = [world for world, keep in zip(grouped.points, seen) if keep]
    masks, classes = instances.masks[kept], instances.classes[kept].astype(np.int64)
    attributes = attribute_vectors(classes, instances.states[kept])
    visual = pool_in_masks(frame_features, masks)
    words = word_vectors()
    objects = []
    for k, (index, centroid, bounds) in enumerate(zip(kept, grouped.centroids[seen], grouped.bounds[seen])):
        class_map[masks[k]] = classes[k]
        objects.append(
            PerceivedObject(
                instance_id=int(instances.instance_ids[index]),
                class_index=int(classes[k]),
                class_name=vocabulary[classes[k]],
                mask=masks[k],
                pixels=int(pixel_counts[index]),
                visual=visual[k],
                attributes=attributes[k],
                word=words[classes[k]],
                points=object_points[k],
                centroid=centroid,
                bounds=bounds,
                score=float(instances.scores[index]),
            )
        )
    sampled = [p[:: max(1, -(-len(p) // relation_points))] for p in object_points]
    relations = spatial_relations(sampled, container_classes()[classes], relation_thresholds)
    return SceneGraph(objects, relations, frame_features, points, valid, class_map, pose, agent_pose)


class InstancePerception:
    """A perception source that finds a frame's ``Instances`` (``instances``, a subclass's) and
    builds the scene graph from them with ``build_scene_graph``.

    Args:
        backbone: the feature extractor; ``None`` builds the default ``Backbone`` on first use (not
            at all when every call passes precomputed ``frame_features``).
        min_pixels: smallest mask perceived as an object (ALFRED's ``MIN_VISIBLE_PIXELS``).
        relation_thresholds: tolerances of the 3-D relation rules.
        relation_points: at most this many points per object enter the relation rules.
    """

    name = ""
    channels: frozenset[str] = frozenset()

    def __init__(
        self,
        backbone: Backbone | None = None,
        min_pixels: int = MIN_VISIBLE_PIXELS,
        relation_thresholds: RelationThresholds = RelationThresholds(),
        relation_points: int = RELATION_POINTS,
    ):
        self._backbone = backbone
        self.min_pixels = int(min_pixels)
        self.relation_thresholds = relation_thresholds
        self.relation_points = int(relation_points)

    @property
    def backbone(self) -> Backbone:
        if self._backbone is None:
            self._backbone = Backbone()
        return self._backbone

    def frame_features(self, obs: dict[str, Any]) -> torch.Tensor:
        """(1280, h, w): the backbone's map of the frame, without the scene graph."""
        return self.backbone.feature_map(obs["rgb"])

    def instances(self, obs: dict[str, Any]) -> Instances:
        """The frame's instances."""
        raise NotImplementedError

    def perceive(self, obs: dict[str, Any], frame_features: torch.Tensor | None = None) -> SceneGraph:
        """One frame's scene graph (``frame_features`` when already computed for this frame)."""
        if frame_features is None:
            frame_features = self.frame_features(obs)
        return build_scene_graph(
            self.instances(obs),
            obs,
            frame_features,
            self.min_pixels,
            self.relation_thresholds,
            self.relation_points,
        )
