"""The learned perception source: the scene graph from an SGG model's instances on RGB-D.

The VSGM paper's own setting ("Semantic Graph •*" and "VSGM •*" rows of its Table 2, * = SGG
model): an instance predictor (``InstancePredictor``, the SGG of ``vsgm_bench.agents.sgg``) finds
the objects O with mask, class, score and state flags in the RGB frame, and ``build_scene_graph``
turns them, as it turns the oracle's, into the scene graph: feat^V pooled in the predicted masks,
the relations r from the predicted masks and the sensor's depth. It reads the rgbd track's channels
only, never the simulator's segmentation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vsgm_bench.agents.base import Track
from vsgm_bench.agents.perception.backbone import Backbone
from vsgm_bench.agents.perception.classes import check_class_names
from vsgm_bench.agents.perception.instances import SGG_TRAIN_COMMAND, InstancePredictor, Instances
from vsgm_bench.agents.perception.scene_graph import InstancePerception


def check_predictor(predictor: InstancePredictor) -> InstancePredictor:
    """``predictor`` when it predicts the vocabulary's classes (``class_vocabulary()``, in order);
    else ValueError naming the first difference (``check_class_names``)."""
    check_class_names(predictor.class_names, f"the SGG model (retrain it with `{SGG_TRAIN_COMMAND}`)")
    return predictor


def load_shipped_predictor() -> InstancePredictor:
    """The SGG model shipped with the package (``vsgm_bench.agents.sgg.load_sgg()``), checked
    against the vocabulary (``check_predictor``); ValueError naming ``SGG_TRAIN_COMMAND`` when it is
    missing."""
    try:
        from vsgm_bench.agents.sgg import load_sgg
    except ImportError as err:
        raise ValueError(
            f"the sgg perception needs the SGG model (vsgm_bench.agents.sgg.load_sgg), which this install "
            f"lacks ({err}); train one with `{SGG_TRAIN_COMMAND}`"
        ) from None
    try:
        return check_predictor(load_sgg())
    except FileNotFoundError as err:
        raise ValueError(str(err)) from None


class SGGPerception(InstancePerception):
    """SGG on RGB-D: ``perceive(obs)`` -> the scene graph of ``predictor``'s instances (numbered
    1..N in its order).

    Args:
        backbone: the feature extractor of feat^V and the frame features (``InstancePerception``).
        predictor: the instance predictor; None loads the shipped model on first use
            (``load_shipped_predictor``).
        **kwargs: ``InstancePerception``'s ``min_pixels``, ``relation_thresholds``, ``relation_points``.

    Raises:
        ValueError: a predictor of another class list than ``class_vocabulary()``.
    """

    name = "sgg"
    channels = Track.RGBD.channels

    def __init__(self, backbone: Backbone | None = None, predictor: InstancePredictor | None = None, **kwargs):
        super().__init__(backbone, **kwargs)
        self._predictor = None if predictor is None else check_predictor(predictor)

    @property
    def predictor(self) -> InstancePredictor:
        """The instance predictor (the shipped one is loaded on first use)."""
        if self._predictor is None:
            self._predictor = load_shipped_predictor()
        return self._predictor

    def instances(self, obs: dict[str, Any]) -> Instances:
        """The predictor's instances of the frame's ``rgb`` and ``depth``, numbered 1..N."""
        depth = obs.get("depth")
        predicted = self.predictor.predict(np.asarray(obs["rgb"]), None if depth is None else np.asarray(depth))
        return (
            predicted
            if predicted.ids is None
            else Instances(predicted.masks, predicted.classes, predicted.scores, predicted.states)
        )
