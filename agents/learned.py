"""The behaviour-cloned agents ``seq2seq``, ``moca`` and ``vsgm``: memory → policy → action + mask.

The agents implement the VSGM paper (Cheng Yu Tsai, Mu-Chun Su, "VSGM - Enhance robot task
understanding ability through visual semantic graph", National Central University; code
github.com/roy402/VSGM; no arXiv id has been published, the upstream README says "Coming Soon")
and its baselines MOCA (Singh et al., "Factorizing Perception and Policy for Interactive
Instruction Following", ICCV 2021, arXiv:2012.03208) and ALFRED's Seq2Seq+PM (Shridhar et al.,
CVPR 2020, arXiv:1912.01734).

Each step the agent observes (``AgentMemory``: perception's scene graph, or only its frame
features for a policy without graphs, and for VSGM the memory graphs), runs one policy step,
takes LAPM's most likely action and, for interactions, MOPM's most likely class. The interaction
mask is a perceived instance of that class (the scene graph's objects; the agent never reads an
observation's segmentation), chosen as MOCA does: when the class differs from the previous
interaction's, the highest-scoring instance (MOCA's choice among the detector's), the largest
among equals (with the oracle every instance is certain, and the largest is the one an
IoU-resolved mask hits most surely), otherwise the instance whose centroid is nearest to the
previous one. No instance of the class in view gives an empty mask, which the environment counts
as a failed action, as in MOCA. MOCA's obstruction evasion is kept: when the frame did not change
after a MoveAhead and the next action is MoveAhead again, the more likely rotation is taken
instead.
"""

from __future__ import annotations

import pickle
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from vsgm_bench.agents.base import AgentDebug, AgentRequirements, AgentTask, GraphView
from vsgm_bench.agents.features import (
    AgentMemory,
    FeatureSettings,
    StepFeatures,
    prior_graph_data,
    single_graph_batch,
    unsafe_pickle_reason,
)
from vsgm_bench.agents.perception import SceneGraph, perception_source
from vsgm_bench.agents.policy import PolicyConfig, PolicyOutput, build_policy
from vsgm_bench.agents.vocabulary import Vocabulary
from vsgm_bench.envs.actions import Action
from vsgm_bench.envs.scene_builder import instance_class_names


def shipped_checkpoint_path(agent: str) -> Path:
    """Where the package keeps ``agent``'s default checkpoint (``vsgm-bench export`` writes it):
    ``assets/checkpoints/<agent>.pt``, a ``-`` of the name written ``_`` (``skill_bc.pt``)."""
    from importlib.resources import files

    return Path(str(files("vsgm_bench.assets"))) / "checkpoints" / f"{agent.replace('-', '_')}.pt"


def shipped_checkpoint(agent: str) -> Path | None:
    """The checkpoint that ships with the package for ``agent``, if any."""
    path = shipped_checkpoint_path(agent)
    return path if path.is_file() else None


def load_checkpoint(path: str | Path, agent: str) -> dict[str, Any]:
    """Reads a training checkpoint and checks that it is one for ``agent``.

    Checkpoints are files users share, so they are read with ``torch.load(weights_only=True)``: tensors
    and plain containers only, never a pickled object whose loading could run code (ValueError
    naming the file and the refused object)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"checkpoint {path} does not exist")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        reason = unsafe_pickle_reason(err)
        raise ValueError(f"{path} is not a vsgm-bench checkpoint that loads safely: {reason}") from err
    except Exception as err:  # torch raises several kinds for a file that is not a checkpoint
        raise ValueError(f"{path} is not a vsgm-bench checkpoint ({type(err).__name__})") from err
    if not isinstance(payload, dict) or "policy_config" not in payload:
        raise ValueError(f"{path} is not a vsgm-bench checkpoint")
    if payload["agent"] != agent:
        raise ValueError(f"{path} was trained for agent {payload['agent']!r}, not {agent!r}")
    return payload


def agent_checkpoint(agent: str, checkpoint: str | Path | None = None) -> dict[str, Any]:
    """``agent``'s checkpoint: ``checkpoint``, else the one shipped with the package; ValueError
    when there is neither or it is not a checkpoint of ``agent``."""
    if checkpoint is None:
        checkpoint = shipped_checkpoint(agent)
        if checkpoint is None:
            raise ValueError(
                f"agent {agent!r} needs --checkpoint (none ships with the package; "
                f"train one with `vsgm-bench train --agent {agent}`)"
            )
    return load_checkpoint(checkpoint, agent)


POLICY_CHANNELS = frozenset({"rgb"})
"""What a learned agent reads besides its perception's channels: the frame (MOCA's obstruction check)."""


def checkpoint_perception(agent: str, checkpoint: str | Path | None = None) -> str:
    """The perception source ``agent``'s checkpoint was trained on (its feature settings'; the
    oracle for a checkpoint of before the sources)."""
    return FeatureSettings(**agent_checkpoint(agent, checkpoint)["features"]).perception


def learned_requirements(agent: str, checkpoint: str | Path | None = None, perception: str | None = None):
    """What the learned ``agent`` needs when made with ``checkpoint`` and ``perception`` (default: the
    checkpoint's), read without building its networks; ValueError for a bad checkpoint or an
    unknown perception source."""
    name = perception or checkpoint_perception(agent, checkpoint)
    return AgentRequirements(POLICY_CHANNELS | perception_source(name).channels)


SHIPPED_KEYS = ("agent", "policy_config", "train_config", "vocab", "features", "versions")


def export_checkpoint(source: str | Path, target: str | Path, agent: str) -> Path:
    """Writes the part of a training checkpoint that acting needs, small enough to ship in the
    package: the weights in float16 (restored to float32 on load), the configs, vocabulary, feature
    settings, versions and the training history; no optimizer state."""
    payload = load_checkpoint(source, agent)
    shipped = {key: payload[key] for key in SHIPPED_KEYS}
    shipped["state_dict"] = {
        name: value.half() if value.is_floating_point() else value for name, value in payload["state_dict"].items()
    }
    shipped["state"] = {
        "epoch": payload["state"]["epoch"],
        "history": payload["state"]["history"],
        "source": str(source),
    }
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    torch.save(shipped, target)
    return target


class LearnedAgent:
    """A trained policy acting through the agent protocol; subclasses name the agent.

    Args:
        checkpoint: a training or exported checkpoint (default: the one shipped for the agent).
        memory: the perception and memory pipeline (default: the checkpoint's feature settings).
        perception: a registered perception source to use instead of the checkpoint's (e.g. the
            learned SGG, ``sgg``, for the rgbd track).
    """

    name = ""

    def __init__(
        self, checkpoint: str | Path | None = None, memory: AgentMemory | None = None, perception: str | None = None
    ):
        payload = agent_checkpoint(self.name, checkpoint)
        self.config = PolicyConfig(**payload["policy_config"])
        self.policy = build_policy(self.config)
        self.policy.load_state_dict(payload["state_dict"])
        self.policy.eval()
        self.vocab = Vocabulary(tuple(payload["vocab"]))
        settings = FeatureSettings(**payload["features"])
        if perception is not None:
            settings = replace(settings, perception=perception)
        self.memory = memory or AgentMemory(settings)
        self.requirements = AgentRequirements(POLICY_CHANNELS | self.memory.perception.channels)
        self.prior_data = prior_graph_data() if "prior" in self.config.graphs else None
        self.prior = None
        if self.prior_data is not None:  # Eq. 1 does not depend on language: the prior is embedded once
            with torch.inference_mode():
                self.prior = self.policy.encode_graph("prior", single_graph_batch(self.prior_data))
        self.class_names = instance_class_names()
        self.debug = AgentDebug()

    def reset(self, task: AgentTask) -> None:
        goal = self.vocab.goal(task.goal)[None]
        instructions = self.vocab.instructions(task.instructions)[None]
        with torch.no_grad():
            self.state = self.policy.start(goal, instructions)
        self.memory.reset()
        self.prev_action = self.config.num_actions
        self.prev_rgb: np.ndarray | None = None
        self.prev_class: int | None = None
        self.prev_centroid: np.ndarray | None = None
        self.debug = AgentDebug()

    def _policy_step(self, obs: dict[str, Any]) -> tuple[StepFeatures, PolicyOutput]:
        """Observes ``obs`` (memory, then one decoder step with the previous action)."""
        features = self.memory.observe(obs, graphs=self.config.graphs)
        encoded = {
            name: self.prior
            if name == "prior"
            else self.policy.encode_graph(name, single_graph_batch(features.graphs[name]))
            for name in self.config.graphs
        }
        out = self.policy.step(self.state, features.frame[None].float(), torch.tensor([self.prev_action]), encoded)
        return features, out

    def _scene(self, obs: dict[str, Any], features: StepFeatures) -> SceneGraph:
        """The frame's scene graph: the memory's, else perceived now on the step's frame features
        (a policy without graphs needs it only to choose an interaction mask)."""
        return features.scene or self.memory.perception.perceive(obs, features.frame)

    @torch.inference_mode()
    def follow(self, obs: dict[str, Any], action: dict[str, Any]) -> None:
        """Teacher forcing along the expert's prefix (ALFRED's subgoal evaluation): the memory and
        the decoder see ``obs``, and the expert's action becomes the previous action."""
        features, _ = self._policy_step(obs)
        self.prev_action, self.prev_rgb = int(action["action"]), obs["rgb"]
        mask = action.get("mask")
        if mask is None:
            return
        target = self._scene(obs, features).class_under(mask)
        if target is not None:  # the expert's interaction target, for the instance association that follows
            self.prev_class, self.prev_centroid = target, np.argwhere(mask).mean(0)

    @torch.inference_mode()
    def act(self, obs: dict[str, Any]) -> dict[str, Any]:
        features, out = self._policy_step(obs)
        logits = out.action_logits[0]
        action = Action(int(logits.argmax()))
        if self._obstructed(obs, action):
            action = max((Action.RotateLeft, Action.RotateRight), key=lambda a: float(logits[a]))
        mask, predicted, scene = None, int(out.class_logits[0].argmax()), features.scene
        if action.interactive:
            scene = self._scene(obs, features)
            mask = self._instance_mask(scene, predicted)
        self.prev_action, self.prev_rgb = int(action), obs["rgb"]
        self.debug = self._debug(features, out.attention, mask, predicted, action, scene)
        return {"action": int(action), "mask": mask}

    def _obstructed(self, obs: dict[str, Any], action: Action) -> bool:
        return (
            action == Action.MoveAhead
            and self.prev_action == Action.MoveAhead
            and self.prev_rgb is not None
            and np.array_equal(self.prev_rgb, obs["rgb"])
        )

    def _instance_mask(self, scene: SceneGraph, class_index: int) -> np.ndarray:
        """MOCA's instance association for the predicted class (see the module docstring)."""
        candidates = scene.of_class(class_index)
        if not candidates:
            return np.zeros(scene.class_map.shape, dtype=bool)
        if class_index != self.prev_class or self.prev_centroid is None:
            chosen = max(candidates, key=lambda o: (o.score, o.pixels))
        else:
            chosen = min(candidates, key=lambda o: float(np.linalg.norm(o.pixel_centroid - self.prev_centroid)))
        self.prev_class, self.prev_centroid = class_index, chosen.pixel_centroid
        return chosen.mask

    def _debug(
        self,
        features: StepFeatures,
        attention: dict[str, torch.Tensor],
        mask: np.ndarray | None,
        predicted: int,
        action: Action,
        scene: SceneGraph | None,
    ) -> AgentDebug:
        graphs = {}
        for name in self.config.graphs:
            graph = self.prior_data if name == "prior" else features.graphs[name]
            graphs[name] = GraphView(
                list(graph.labels),
                [tuple(e) for e in graph.edge_index.t().tolist()],
                attention[name].reshape(-1).tolist(),
            )
        semantic = "map" in self.config.graphs and self.memory.settings.spatial_map == "semantic"
        spatial_map = self.memory.spatial_map.class_grid() if semantic else None  # classes, not occupancy
        return AgentDebug(
            predicted_action=action.name,
            predicted_class=self.class_names[predicted],
            mask=mask,
            graphs=graphs,
            spatial_map=spatial_map,
            perceived=None if scene is None else scene.class_map,
        )

    def debug_state(self) -> AgentDebug:
        return self.debug


class Seq2SeqAgent(LearnedAgent):
    """ALFRED's Seq2Seq+PM (class head instead of the mask decoder)."""

    name = "seq2seq"


class MocaAgent(LearnedAgent):
    """MOCA: factorised action and object-class streams, no graphs."""

    name = "moca"


class VsgmAgent(LearnedAgent):
    """VSGM: MOCA with the semantic graphs and the spatial semantic map."""

    name = "vsgm"
