"""The episode loop every level's evaluation runs: the agent acts until it stops, the env ends the
episode, or the evaluation's own end or step limit comes.

ALFRED's ``eval_task.py`` and ``eval_subgoals.py`` and EB-ALFRED's ``eb_alfred_evaluator.py`` share
this loop and differ only in what a stop is (ALFRED's Stop action; EB's empty plan), what else ends
it (ALFRED's subgoal evaluation: the subgoal done, or ``max_fails`` failures), and what is recorded
on the way (``on_choice`` before the stop check, ``on_stop``, ``on_step`` after each step). Once it
ends, an agent with an ``episode_summary()`` hook is asked for its own account of the episode.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from vsgm_bench.agents.base import Agent, EpisodeSummary

ActType = TypeVar("ActType")


@dataclass(frozen=True)
class Played:
    """Where an episode loop ended."""

    obs: dict[str, Any]
    """The last observation (the reset's when the agent stopped at once)."""
    info: dict[str, Any]
    """The last step's info (the reset's when no step was taken)."""
    steps: int
    """The actions the env executed (a stop is not one)."""
    stopped: bool
    """The agent stopped: it chose ALFRED's Stop, or had no skill left."""
    summary: EpisodeSummary | None = None
    """The agent's account of the episode (its ``episode_summary()``), None for an agent without one."""


@dataclass(frozen=True)
class EpisodeLoop(Generic[ActType]):
    """How one level's evaluation plays: ``stops(action)`` tells a stop, ``ends(info)`` ends the
    loop after a step (besides the env's ``terminated`` / ``truncated``), ``max_steps`` caps the
    executed actions (None: the env's own limit alone)."""

    stops: Callable[[ActType], bool]
    ends: Callable[[dict[str, Any]], bool] = lambda info: False
    max_steps: int | None = None

    def play(
        self,
        env,
        agent: Agent[dict[str, Any], ActType],
        obs: dict[str, Any],
        info: dict[str, Any],
        on_choice: Callable[[dict[str, Any], ActType], None] | None = None,
        on_stop: Callable[[], None] | None = None,
        on_step: Callable[[dict[str, Any], ActType, dict[str, Any]], None] | None = None,
    ) -> Played:
        """``agent`` from the reset's ``obs`` and ``info`` on: act, record, step, until it ends."""
        steps = 0
        while self.max_steps is None or steps < self.max_steps:
            action = agent.act(obs)
            if on_choice is not None:
                on_choice(obs, action)
            if self.stops(action):
                if on_stop is not None:
                    on_stop()
                return Played(obs, info, steps, stopped=True, summary=summary_of(agent))
            obs, _, terminated, truncated, info = env.step(action)
            steps += 1
            if on_step is not None:
                on_step(obs, action, info)
            if terminated or truncated or self.ends(info):
                break
        return Played(obs, info, steps, stopped=False, summary=summary_of(agent))


def summary_of(agent) -> EpisodeSummary | None:
    """The agent's ``episode_summary()`` of the episode it just played; None when it has no such hook."""
    hook = getattr(agent, "episode_summary", None)
    return None if hook is None else hook()
