"""Axis-aligned boxes: the one home of gap, distance and overlap tests between them.

A box is a ``(2, D)`` array ``[low, high]`` (D = 2 for footprints, 3 for world bounds). The floor
plans lay furniture out with them, the world finds free spots and reach with them, and the agents'
memory and scene-graph relations measure how far apart perceived objects are with them.
"""

from __future__ import annotations

import numpy as np


def box_gaps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, 2, D) x (M, 2, D) boxes -> (N, M) distances between them (0 when they overlap)."""
    gap = np.maximum(np.maximum(a[:, None, 0] - b[None, :, 1], b[None, :, 0] - a[:, None, 1]), 0.0)
    return np.linalg.norm(gap, axis=-1)


def point_box_distance(point: np.ndarray, box: np.ndarray) -> float:
    """Distance from a (D,) point to a (2, D) box (0 inside)."""
    return float(np.linalg.norm(np.maximum(np.maximum(box[0] - point, point - box[1]), 0.0)))


def boxes_overlap(a: np.ndarray, b: np.ndarray, margin: float = 0.0) -> bool:
    """Whether two (2, D) boxes overlap on every axis, a gap smaller than ``margin`` counting as
    overlap (with ``margin`` 0, boxes that only touch do not overlap)."""
    return bool(np.all(a[0] < b[1] + margin) and np.all(b[0] < a[1] + margin))


def overlaps_any(box: np.ndarray, boxes: np.ndarray, margin: float = 0.0) -> bool:
    """Whether a (2, D) box overlaps any of the (N, 2, D) ``boxes`` (``boxes_overlap`` with each of
    them, the same comparisons at once; False for none)."""
    low, high = boxes[:, 0], boxes[:, 1]
    return bool(np.any(np.all(box[0] < high + margin, axis=1) & np.all(low < box[1] + margin, axis=1)))
