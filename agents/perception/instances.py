"""Instances in one frame: what an SGG model predicts and what the oracle reads from the simulator.

The VSGM paper's SGG (§3, Figure 2) gives, from the RGB frame, the objects O with class c, a mask
and the attributes A; feat^V and the relations r follow from the mask, the frame's backbone map and
the sensor's depth. ``Instances`` is that per-frame output, one row per object, in the catalog's
class vocabulary (``classes.class_vocabulary``) and the catalog's state flags (``STATE_FLAGS``),
so that the oracle source and a learned one hand perception's later steps the same thing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from vsgm_bench.envs.catalog import STATE_FLAGS

SGG_TRAIN_COMMAND = "vsgm-bench sgg train"
"""The command that trains (and so makes) the instance predictor the sgg perception loads by default
(``vsgm_bench.agents.sgg``)."""


@dataclass(frozen=True)
class Instances:
    """The objects found in one (H, W) frame.

    Raises:
        ValueError: arrays whose lengths or shapes disagree, or scores / states outside [0, 1].
    """

    masks: np.ndarray
    """(N, H, W) bool: each instance's pixels."""
    classes: np.ndarray
    """(N,) int64: each instance's index in ``class_vocabulary()``."""
    scores: np.ndarray
    """(N,) float32 in [0, 1]: the confidence of each instance (1 for the oracle)."""
    states: np.ndarray
    """(N, len(STATE_FLAGS)) float32 in [0, 1]: each instance's state flags (probabilities for a
    learned model), the state part of A."""
    ids: np.ndarray | None = None
    """(N,) int64: the source's id of each instance (the oracle's segmentation ids, on which the
    global graph's ``oracle`` matching relies); None numbers them 1..N in order (a learned model's)."""

    def __post_init__(self):
        n = len(self.masks)
        if self.masks.ndim != 3 or self.masks.dtype != bool:
            raise ValueError(f"masks must be (N, H, W) bool, got {self.masks.dtype} of shape {self.masks.shape}")
        for name, array, shape in (
            ("classes", self.classes, (n,)),
            ("scores", self.scores, (n,)),
            ("states", self.states, (n, len(STATE_FLAGS))),
            ("ids", self.instance_ids, (n,)),
        ):
            if array.shape != shape:
                raise ValueError(f"{name} must have shape {shape} for {n} masks, got {array.shape}")
        for name, array in (("scores", self.scores), ("states", self.states)):
            if array.size and (array.min() < 0 or array.max() > 1):
                raise ValueError(f"{name} must lie in [0, 1], got values in [{array.min()}, {array.max()}]")

    def __len__(self) -> int:
        return len(self.masks)

    @property
    def instance_ids(self) -> np.ndarray:
        """(N,) int64: ``ids``, else 1..N."""
        return np.arange(1, len(self.masks) + 1, dtype=np.int64) if self.ids is None else np.asarray(self.ids)

    @classmethod
    def empty(cls, shape: tuple[int, int]) -> Instances:
        """No instance in a frame of ``shape`` (H, W)."""
        return cls(
            np.zeros((0, *shape), dtype=bool),
            np.zeros(0, dtype=np.int64),
            np.zeros(0, dtype=np.float32),
            np.zeros((0, len(STATE_FLAGS)), dtype=np.float32),
        )


class InstancePredictor(Protocol):
    """A learned SGG model: an RGB-D frame in, its instances out."""

    class_names: tuple[str, ...]
    """The classes it was trained on, in order; must equal ``class_vocabulary()`` to be used."""

    def predict(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> Instances:
        """The instances of one frame: ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32 metres."""
