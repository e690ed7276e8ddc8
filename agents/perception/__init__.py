"""Perception: the one place that reads an observation's channels (the VSGM paper's SGG, §3).

From one observation a perception source gives a ``SceneGraph``: the objects O in view with class
c, feat^V, A and feat^word, their masks and 3-D points, the relations r, and the frame's backbone
features. Memory (Algorithms 1-3), the policy, the interaction mask and replays read only that.

Sources are registered by name and chosen by configuration (``FeatureSettings.perception``):

* ``oracle`` (``OraclePerception``): masks, classes and state flags from the simulator's
  segmentation channels, the VSGM code's own evaluation setting;
* ``sgg`` (``SGGPerception``): an instance predictor's (the learned SGG's) masks, classes and
  state flags from RGB-D, the paper's own setting and the only source of the ``rgbd`` track.

Both find the frame's ``Instances`` and hand them to one function, ``build_scene_graph``, that
computes feat^V, A, the points and the relations r the same way for either.

A source implements the ``Perception`` protocol; ``register_perception`` makes it available to
``make_perception`` by name, so that a learned SGG replaces the oracle by one config value.

The parts, each in its own module:

* ``classes``: the class vocabulary, feat^word and A's per-class part;
* ``backbone``: the frozen EfficientNet-Lite0 behind feat^V and the frame features;
* ``geometry``: back-projection, points per instance, the agent's pose, the relations r;
* ``instances``: ``Instances`` (a source's per-frame objects) and the ``InstancePredictor`` protocol;
* ``scene_graph``: ``SceneGraph`` and ``PerceivedObject``, feat^N, ``build_scene_graph``;
* ``oracle``, ``sgg``: the two sources.

The VSGM paper: Cheng Yu Tsai, Mu-Chun Su, "VSGM - Enhance robot task understanding ability
through visual semantic graph" (National Central University; no arXiv id published; code
https://github.com/roy402/VSGM).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import torch

from vsgm_bench.agents.perception.backbone import BACKBONE_INPUT_SIZE, VISUAL_DIM, Backbone, pool_in_masks
from vsgm_bench.agents.perception.classes import (
    WORD_DIM,
    attribute_vectors,
    class_phrase,
    class_visual_features,
    class_vocabulary,
    container_classes,
    vectors_dir,
    word_vectors,
)
from vsgm_bench.agents.perception.geometry import (
    RELATION_KINDS,
    Relation,
    RelationThresholds,
    agent_pose_2d,
    instance_points,
    spatial_relations,
)
from vsgm_bench.agents.perception.instances import InstancePredictor, Instances
from vsgm_bench.agents.perception.oracle import ORACLE_CHANNELS, OraclePerception
from vsgm_bench.agents.perception.scene_graph import (
    NODE_FEATURE_DIM,
    PerceivedObject,
    SceneGraph,
    build_scene_graph,
    node_features,
)
from vsgm_bench.agents.perception.sgg import SGGPerception
from vsgm_bench.core.registry import Registry
from vsgm_bench.envs.camera import back_project
from vsgm_bench.envs.catalog import ATTRIBUTE_DIM


class Perception(Protocol):
    """A perception source: observations in, scene graphs out."""

    name: str
    """The name it is registered under."""
    channels: frozenset[str]
    """The observation channels it reads: an agent using it needs them from its track."""

    @property
    def backbone(self) -> Backbone:
        """The frozen feature extractor behind feat^V and the frame features."""

    def frame_features(self, obs: dict[str, Any]) -> torch.Tensor:
        """(1280, h, w): the frame's backbone map alone (a policy without graphs needs no more)."""

    def perceive(self, obs: dict[str, Any], frame_features: torch.Tensor | None = None) -> SceneGraph:
        """The frame's scene graph; ``frame_features`` when already computed for this frame."""


PERCEPTION_SOURCES: Registry[Callable[..., Perception]] = Registry("perception source")
"""Registered perception sources by name; ``register_perception`` adds to it."""


def register_perception(name: str):
    """Class decorator: makes a perception source available as ``FeatureSettings(perception=name)``."""
    return PERCEPTION_SOURCES.register(name)


for _source in (OraclePerception, SGGPerception):
    register_perception(_source.name)(_source)


def perception_source(name: str) -> Callable[..., Perception]:
    """The registered source ``name`` (its class: ``channels`` is a class attribute); ValueError
    naming the registered ones when none is registered under it."""
    return PERCEPTION_SOURCES[name]


def make_perception(name: str, backbone: Backbone | None = None) -> Perception:
    """The registered source ``name``, on ``backbone`` (default: built on first use)."""
    return perception_source(name)(backbone=backbone)


__all__ = [
    "ATTRIBUTE_DIM",
    "BACKBONE_INPUT_SIZE",
    "NODE_FEATURE_DIM",
    "ORACLE_CHANNELS",
    "PERCEPTION_SOURCES",
    "RELATION_KINDS",
    "VISUAL_DIM",
    "WORD_DIM",
    "Backbone",
    "InstancePredictor",
    "Instances",
    "OraclePerception",
    "PerceivedObject",
    "Perception",
    "Relation",
    "RelationThresholds",
    "SGGPerception",
    "SceneGraph",
    "agent_pose_2d",
    "attribute_vectors",
    "back_project",
    "build_scene_graph",
    "class_phrase",
    "class_visual_features",
    "class_vocabulary",
    "container_classes",
    "instance_points",
    "make_perception",
    "perception_source",
    "node_features",
    "pool_in_masks",
    "register_perception",
    "spatial_relations",
    "vectors_dir",
    "word_vectors",
]
