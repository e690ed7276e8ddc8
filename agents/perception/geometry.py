"""The 3-D geometry of perception: world points per instance, the agent's pose, and the relations r.

Back-projection and box distances are the world's camera and box primitives (``envs/camera.py``
``back_project``, ``envs/boxes.py`` ``box_gaps``).

The VSGM paper's SGG predicts relations with a network; here they are computed in 3-D from depth,
masks and the camera's intrinsics and pose (``spatial_relations``), never from simulator state, so
that every perception source (the oracle's masks or a learned model's) gets them the same way.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from vsgm_bench.envs.boxes import box_gaps

RELATION_KINDS = ("on", "in", "next_to")
"""Relation labels r, in the order of edge-attribute one-hot vectors."""


@dataclass(frozen=True)
class Relation:
    """One relation r of the scene graph: ``subject`` is on/in/next to ``object`` (indices into
    ``SceneGraph.objects``)."""

    subject: int
    object: int
    kind: str
    """One of ``RELATION_KINDS``."""


@dataclass(frozen=True)
class RelationThresholds:
    """Geometric tolerances of ``spatial_relations`` (metres, or fractions)."""

    overlap: float = 0.5
    """Share of the subject's horizontal footprint that must lie over the object's (on, in)."""
    on_gap: float = 0.06
    """Largest vertical gap between the subject's bottom and the support surface under it (on)."""
    support_margin: float = 0.05
    """Ring around the subject's footprint in which the support surface is looked for (the surface
    right under the subject is hidden by it)."""
    in_margin: float = 0.03
    """How far the subject's bottom may reach below the container's lowest point (in)."""
    next_to: float = 0.3
    """Largest gap between two bounding boxes (next_to)."""


def _support_heights(
    points: np.ndarray, low: np.ndarray, high: np.ndarray, margin: float, ceiling: np.ndarray
) -> np.ndarray:
    """Per subject k: the highest of ``points`` over its footprint [low_k, high_k] (grown by
    ``margin``) not above ``ceiling_k``; NaN where there is none. ``low``, ``high`` (k, 3)."""
    xy, z = points[None, :, :2], points[None, :, 2]
    inside = np.all((xy >= low[:, None, :2] - margin) & (xy <= high[:, None, :2] + margin), axis=2) & (
        z <= ceiling[:, None]
    )
    top = np.where(inside, z, -np.inf).max(axis=1)
    return np.where(inside.any(axis=1), top, np.nan)


def spatial_relations(
    points: Sequence[np.ndarray], containers: Sequence[bool], thresholds: RelationThresholds = RelationThresholds()
) -> list[Relation]:
    """Relations r between objects from their world points (z up), as the paper's SGG relation head
    predicts them, here from geometry:

    * ``in``: the object is a container, the subject is smaller, lies (``overlap``) inside its
      horizontal extent, above its lowest point and with its centre below its top;
    * ``on``: the subject lies over the object and its bottom is within ``on_gap`` above the
      object's highest point around the subject's footprint (a table top, a shelf board);
    * ``next_to``: the gap between the two boxes is below ``next_to`` (once per unordered pair).

    Each subject gets at most one support (on/in): the smallest container, else the highest support
    surface. A pair related by on/in is not also next_to.

    Args:
        points: one (n_i, 3) world point array per object (n_i > 0).
        containers: per object, whether its class is a container receptacle.
    """
    count = len(points)
    if count < 2:
        return []
    sizes = np.array([len(p) for p in points])
    stacked, starts = np.concatenate(points), np.cumsum(sizes) - sizes
    low, high = np.minimum.reduceat(stacked, starts, axis=0), np.maximum.reduceat(stacked, starts, axis=0)
    centre_z = np.add.reduceat(stacked[:, 2], starts, dtype=np.float64) / sizes
    size = np.maximum(high[:, :2] - low[:, :2], 1e-3)
    area = size.prod(axis=1)
    overlap = (
        np.clip(
            np.minimum(high[:, None, :2], high[None, :, :2]) - np.maximum(low[:, None, :2], low[None, :, :2]), 0.0, None
        ).prod(axis=-1)
        / area[:, None]
    )
    over = (overlap >= thresholds.overlap) & ~np.eye(count, dtype=bool)  # [subject, object]
    inside = (
        over
        & np.asarray(containers, dtype=bool)[None, :]
        & (area[:, None] < area[None, :])
        & (low[:, None, 2] >= low[None, :, 2] - thresholds.in_margin)
        & (centre_z[:, None] < high[None, :, 2])
    )
    top = np.full((count, count), np.nan)
    for o in range(count):
        subjects = np.flatnonzero(over[:, o] & ~inside[:, o])
        if len(subjects):
            top[subjects, o] = _support_heights(
                points[o],
                low[subjects],
                high[subjects],
                thresholds.support_margin,
                low[subjects, 2] + thresholds.on_gap,
            )
    with np.errstate(invalid="ignore"):  # NaN: no support surface, which compares False
        on = over & ~inside & (low[:, None, 2] - top <= thresholds.on_gap) & (centre_z[:, None] > top)
    relations, supported = [], set()
    for s in range(count):
        containing, supporting = np.flatnonzero(inside[s]), np.flatnonzero(on[s])
        if len(containing):
            support, kind = int(containing[np.argmin(area[containing])]), "in"
        elif len(supporting):
            support, kind = int(supporting[np.argmax(top[s, supporting])]), "on"
        else:
            continue
        relations.append(Relation(s, support, kind))
        supported.add(frozenset((s, support)))
    boxes = np.stack([low, high], axis=1)
    gap = box_gaps(boxes, boxes)
    for s, o in zip(*np.nonzero(np.triu(gap <= thresholds.next_to, k=1))):
        if frozenset((int(s), int(o))) not in supported:
            relations.append(Relation(int(s), int(o), "next_to"))
    return relations


@dataclass(frozen=True)
class InstancePoints:
    """The world points of some instances' pixels that have depth, grouped by instance."""

    points: list[np.ndarray]
    """Per instance, its (n_i, 3) points in image (row-major) order; n_i may be 0."""
    centroids: np.ndarray
    """(N, 3) mean point per instance (meaningless where n_i = 0)."""
    bounds: np.ndarray
    """(N, 2, 3) min and max point per instance (meaningless where n_i = 0)."""


def instance_points(
    segmentation: np.ndarray, points: np.ndarray, valid: np.ndarray, instance_ids: np.ndarray
) -> InstancePoints:
    """Groups the frame's world points by instance with one stable radix sort of the pixels (small
    integer keys), and reduces each group with ``reduceat``: indexing ``points`` with one
    full-frame boolean mask per instance and reducing each copy cost 0.5 ms per object at 300x300."""
    flat = segmentation.ravel()
    rank = np.full(max(int(flat.max()), int(instance_ids.max(initial=0))) + 1, -1, dtype=np.int16)
    rank[instance_ids] = np.arange(len(instance_ids), dtype=np.int16)
    pixel_rank = rank[flat]
    chosen = np.flatnonzero((pixel_rank >= 0) & valid.ravel())
    order = chosen[np.argsort(pixel_rank[chosen], kind="stable")]
    counts = np.bincount(pixel_rank[chosen], minlength=len(instance_ids))
    grouped = points.reshape(-1, 3)[order]
    stops = np.cumsum(counts)
    starts = np.minimum(stops - counts, max(len(grouped) - 1, 0))
    if len(grouped) == 0:
        empty = np.zeros((len(instance_ids), 3), dtype=np.float32)
        return InstancePoints([grouped] * len(instance_ids), empty, np.stack([empty, empty], axis=1))
    centroids = np.add.reduceat(grouped, starts, axis=0, dtype=np.float64) / np.maximum(counts, 1)[:, None]
    bounds = np.stack(
        [np.minimum.reduceat(grouped, starts, axis=0), np.maximum.reduceat(grouped, starts, axis=0)], axis=1
    )
    return InstancePoints([grouped[a:b] for a, b in zip(stops - counts, stops)], centroids.astype(np.float32), bounds)


def agent_pose_2d(obs: dict[str, Any]) -> tuple[float, float, float]:
    """(x, y, yaw in radians, counter-clockwise from +x) of the agent: ``agent_pose`` when the
    observation has it, else the camera's position and heading (its x axis points right)."""
    if "agent_pose" in obs:
        x, y, yaw = (float(v) for v in np.asarray(obs["agent_pose"])[:3])
        return x, y, math.radians(yaw)
    pose = np.asarray(obs["camera_pose"], dtype=np.float64)
    right = pose[:3, 0]
    return float(pose[0, 3]), float(pose[1, 3]), math.atan2(right[0], -right[1])


@dataclass(frozen=True)
class SeenPoints:
    """A frame's depth points that a top-down map counts: those within range of the camera, with
    the class perception gave their pixel (``points_in_range``)."""

    points: np.ndarray
    """(n, 3) world points (z up)."""
    classes: np.ndarray
    """(n,) the vocabulary class of each point's pixel, -1 where perception assigned none."""

    def height_bands(self, floor_height: float, obstacle_height: float) -> tuple[np.ndarray, np.ndarray]:
        """(floor, obstacle) (n,) bool: points below ``floor_height`` are floor (free space), points
        from it up to ``obstacle_height`` obstacles (Active Neural SLAM's and FILM's height band);
        points above it (a ceiling) are neither."""
        z = self.points[:, 2]
        floor = z < floor_height
        return floor, ~floor & (z < obstacle_height)


def points_in_range(
    points: np.ndarray,
    valid: np.ndarray,
    class_map: np.ndarray,
    camera_position: np.ndarray,
    stride: int,
    max_depth: float,
) -> SeenPoints:
    """The projection of depth to a top-down map, shared by the maps built from depth (the modular
    agent's ``SemanticMap``, the SLAM baseline's ``OccupancyMap``): every ``stride``-th pixel row and
    column of a frame's (H, W, 3) world ``points``, where ``valid`` (it has depth) and within
    ``max_depth`` of ``camera_position``, with its ``class_map`` class, in row-major order."""
    step = slice(None, None, int(stride))
    kept = points[step, step].reshape(-1, 3)
    seen = valid[step, step].reshape(-1).copy()
    classes = class_map[step, step].reshape(-1)
    seen &= np.linalg.norm(kept - np.asarray(camera_position, dtype=np.float64), axis=1) <= max_depth
    return SeenPoints(kept[seen], classes[seen])
