"""The oracle perception source: the scene graph from the simulator's segmentation channels.

This is the VSGM code's evaluation setting (its ``models/eval_moca/eval_task.py`` reads AI2-THOR's
ground-truth ``instance_segmentation_frame`` and depth; the "Oracle Semantic Graph" rows of the
paper's Table 2): instance masks and classes come from the privileged ``segmentation`` and
``instance_class`` channels and A's state flags from ``instance_state``, so perception is exact and
the learned parts sit downstream. feat^V, the relations and the points
are computed from RGB, depth and the camera as any source computes them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vsgm_bench.agents.base import Track
from vsgm_bench.agents.perception.classes import class_vocabulary
from vsgm_bench.agents.perception.instances import Instances
from vsgm_bench.agents.perception.scene_graph import InstancePerception
from vsgm_bench.envs.catalog import STATE_FLAGS

ORACLE_CHANNELS = Track.ORACLE.channels
"""The observation channels the oracle reads: the oracle track's (``instance_state`` and
``agent_pose`` only if present)."""


class OraclePerception(InstancePerception):
    """SGG on privileged observations: ``perceive(obs)`` -> the objects, relations and frame map,
    from the ``Instances`` that ``instances`` reads off the segmentation channels (the arguments
    are ``InstancePerception``'s)."""

    name = "oracle"
    channels = ORACLE_CHANNELS

    def instances(self, obs: dict[str, Any]) -> Instances:
        """Every instance of a vocabulary class with at least ``min_pixels`` pixels in
        ``segmentation``, by increasing id: its mask, ``instance_class`` and ``instance_state`` row
        (no state: none set, A is the class's affordances), score 1, its segmentation id."""
        segmentation = np.asarray(obs["segmentation"])
        table = np.asarray(obs["instance_class"])
        ids, counts = np.unique(segmentation, return_counts=True)
        ids = ids[
            (ids > 0) & (table[ids] >= 0) & (table[ids] < len(class_vocabulary())) & (counts >= self.min_pixels)
        ].astype(np.int64)
        state = obs.get("instance_state")
        states = (
            np.zeros((len(ids), len(STATE_FLAGS)), dtype=np.float32)
            if state is None
            else np.asarray(state, dtype=np.float32)[ids]
        )
        return Instances(
            masks=segmentation[None] == ids[:, None, None],
            classes=table[ids].astype(np.int64),
            scores=np.ones(len(ids), dtype=np.float32),
            states=states,
            ids=ids,
        )
