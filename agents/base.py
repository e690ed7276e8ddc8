"""The agent protocol and the agent registry (``vsgm-bench run --agent NAME``).

An agent is reset with the episode's language and camera model, then maps observations to
ALFRED actions ``{"action": id, "mask": (H, W) bool}``. ``debug_state()`` returns what replays
show (graphs, maps, predicted masks); simple agents return an empty dict.
"""

from __future__ import annotations

from typing import Any, Callable, Protocol

import numpy as np

from vsgm_bench.envs.actions import ACTIONS, Action


class Agent(Protocol):
    def reset(self, task: dict[str, Any]) -> None:
        """``task``: ``goal``, ``instructions``, ``camera_intrinsics``, and, for privileged agents, ``env``."""

    def act(self, obs: dict[str, Any]) -> dict[str, Any]:
        """The next action for an observation."""

    def debug_state(self) -> dict[str, Any]:
        """What a replay shows about the agent's internals."""

    # Optional: ``follow(obs, action)``: ``action`` was taken on ``obs`` for the agent (the
    # expert's prefix of ALFRED's subgoal evaluation, teacher forcing); agents with memory or
    # recurrent state update them as if they had chosen it.


AGENTS: dict[str, Callable[..., Agent]] = {}
"""Registered agent factories, by name."""


def register_agent(name: str):
    """Class decorator: makes an agent available as ``--agent name``."""
    def decorate(cls):
        if name in AGENTS:
            raise ValueError(f"agent {name!r} is already registered")
        AGENTS[name] = cls
        return cls
    return decorate


def make_agent(name: str, **kwargs) -> Agent:
    if name not in AGENTS:
        raise ValueError(f"unknown agent {name!r}; registered agents: {', '.join(sorted(AGENTS))}")
    return AGENTS[name](**kwargs)


@register_agent("random")
class RandomAgent:
    """Uniform over the 13 actions; interactions use a random segment-sized square mask."""

    def __init__(self, seed: int = 0, stop_probability: float = 0.01):
        self.rng = np.random.default_rng(seed)
        self.stop_probability = stop_probability

    def reset(self, task: dict[str, Any]) -> None:
        pass

    def act(self, obs: dict[str, Any]) -> dict[str, Any]:
        if self.rng.random() < self.stop_probability:
            return {"action": int(Action.Stop), "mask": None}
        action = Action(int(self.rng.integers(1, len(ACTIONS))))
        height, width = obs["rgb"].shape[:2]
        mask = np.zeros((height, width), dtype=bool)
        if action.interactive:
            r, c = int(self.rng.integers(height)), int(self.rng.integers(width))
            mask[max(r - 15, 0):r + 15, max(c - 15, 0):c + 15] = True
        return {"action": int(action), "mask": mask}

    def debug_state(self) -> dict[str, Any]:
        return {}


@register_agent("expert")
class ExpertAgent:
    """Replays the episode's listed expert actions (privileged: masks from the true segmentation)."""

    def reset(self, task: dict[str, Any]) -> None:
        self.env = task["env"]
        self.step = 0

    def follow(self, obs: dict[str, Any], action: dict[str, Any]) -> None:
        """The expert's own action was taken for it (subgoal evaluation's prefix)."""
        self.step += 1

    def act(self, obs: dict[str, Any]) -> dict[str, Any]:
        if self.step >= self.env.episode.expert_length:
            return {"action": int(Action.Stop), "mask": None}
        action = self.env.expert_action(self.step)
        self.step += 1
        return action

    def debug_state(self) -> dict[str, Any]:
        return {"expert_step": self.step}


LEARNED_AGENTS = ("seq2seq", "moca", "vsgm")
"""The behaviour-cloned agents (``agents/learned.py``)."""


def _learned_factory(name: str) -> Callable[..., Agent]:
    def make(**kwargs) -> Agent:
        from vsgm_bench.agents import learned

        return {cls.name: cls for cls in (learned.Seq2SeqAgent, learned.MocaAgent, learned.VsgmAgent)}[name](**kwargs)

    make.__doc__ = f"The {name!r} agent from a checkpoint (its networks load only when it is made)."
    return make


def register_learned_agents() -> None:
    """Registers the learned agents by name without importing their networks (PyG, the backbone)
    until one is made, so that listing agents stays fast."""
    for name in LEARNED_AGENTS:
        if name not in AGENTS:
            AGENTS[name] = _learned_factory(name)
