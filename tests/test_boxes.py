"""Axis-aligned box primitives: gaps, point distances and overlaps."""

from __future__ import annotations

import numpy as np

from vsgm_bench.envs.boxes import box_gaps, boxes_overlap, overlaps_any, point_box_distance

UNIT = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])


def test_box_gaps_are_pairwise_distances():
    others = np.stack([UNIT + [0.5, 0.0, 0.0], UNIT + [4.0, 0.0, 0.0], UNIT + [2.0, 2.0, 1.0]])
    gaps = box_gaps(UNIT[None], others)
    assert gaps.shape == (1, 3)
    assert np.allclose(gaps, [[0.0, 3.0, np.sqrt(2.0)]])
    assert np.allclose(box_gaps(others, others), box_gaps(others, others).T)


def test_point_box_distance_is_zero_inside():
    assert point_box_distance(np.array([0.5, 0.5, 0.5]), UNIT) == 0.0
    assert point_box_distance(np.array([4.0, 5.0, 0.5]), UNIT) == 5.0
    assert point_box_distance(np.array([3.0, 0.5]), UNIT[:, :2]) == 2.0


def test_touching_boxes_overlap_only_within_a_margin():
    touching = UNIT + [1.0, 0.0, 0.0]
    assert boxes_overlap(UNIT, UNIT + [0.5, 0.5, 0.5])
    assert not boxes_overlap(UNIT, touching)
    assert boxes_overlap(UNIT, touching + [0.005, 0.0, 0.0], margin=0.01)
    assert not boxes_overlap(UNIT, touching + [0.02, 0.0, 0.0], margin=0.01)


def test_overlaps_any_is_boxes_overlap_with_each():
    rng = np.random.default_rng(0)
    for _ in range(200):
        box = np.sort(rng.integers(0, 4, size=(2, 3)).astype(float), axis=0)
        others = np.sort(rng.integers(0, 4, size=(int(rng.integers(0, 5)), 2, 3)).astype(float), axis=1)
        for margin in (0.0, 0.5):
            assert overlaps_any(box, others, margin) == any(boxes_overlap(box, o, margin) for o in others)
    assert not overlaps_any(UNIT, np.zeros((0, 2, 3)))
