"""Agents of ALFWorld's text view (``tasks.skills.text``): ``text-expert`` and ``text-random``.

A text agent's ``act`` returns a command (one of ``obs["admissible_commands"]`` for these two), or
None when it has nothing left to do (the episode ends, as an empty plan does at the skill level).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from vsgm_bench.agents.base import ActionLevel, AgentDebug, AgentRequirements, AgentTask, register_agent
from vsgm_bench.envs.actions import Action
from vsgm_bench.envs.world import WorldObject
from vsgm_bench.tasks.skills.text import NOTHING_HAPPENS, TextEnv, is_openable

TREATMENTS = {"HeatObject": "heat", "CoolObject": "cool", "CleanObject": "clean"}
"""ALFWorld's command of each subgoal that changes the held object's state with an appliance."""


@register_agent("text-random")
class TextRandomAgent:
    """Uniform over the admissible commands (``--seed``)."""

    requirements = AgentRequirements(frozenset({"admissible_commands"}), level=ActionLevel.TEXT)

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)

    def reset(self, task: AgentTask) -> None:
        pass

    def act(self, obs: dict[str, Any]) -> str:
        commands = obs["admissible_commands"]
        return commands[int(self.rng.integers(len(commands)))]

    def debug_state(self) -> AgentDebug:
        return AgentDebug()


@register_agent("text-expert")
class TextExpertAgent:
    """The listed expert's plan as ALFWorld commands (privileged: it reads the text env).

    It plays the episode's subgoals (``Episode.subgoals``, the plan the low-level ``expert`` and the
    ``skill-expert`` play), each as ALFWorld's command for it, read against the world when the
    command is due: a GotoLocation is ``go to`` the location its target is at (skipped when the
    agent is there); a heat, cool or clean is one ``heat/cool/clean O with R``; a pick up is ``take O
    from R``, a put ``move O to R``, a slice ``slice O with K`` with the knife in hand and a toggle
    ``use L``, each after a ``go to`` its place, with ``open R`` first when its receptacle is closed
    and the subgoal's ``close R`` after.
    """

    requirements = AgentRequirements(frozenset({"admissible_commands"}), privileged=True, level=ActionLevel.TEXT)

    def reset(self, task: AgentTask) -> None:
        if not isinstance(task.env, TextEnv):
            raise ValueError("the text expert is privileged: its task must carry the text env (TextEnv)")
        self.env = task.env
        self.plan = self._commands()
        self.commands_run = 0

    def _object(self, object_id: str) -> WorldObject:
        return self.env.world.objects[object_id]

    def _go(self, obj: WorldObject) -> Iterator[str]:
        """``go to`` the location of ``obj``, unless the agent is there."""
        location = self.env.location_of(obj)
        if location is None:
            raise ValueError(f"{obj.object_id} is at no location the text view can go to")
        if location is not self.env.location:
            yield f"go to {self.env.name_of(location)}"

    def _opened(self, receptacle: WorldObject) -> Iterator[str]:
        if is_openable(receptacle) and not receptacle.flags["isOpen"]:
            yield f"open {self.env.name_of(receptacle)}"

    def _commands(self) -> Iterator[str]:
        """The plan's commands; a generator, so each is made from the world as it is when it is due."""
        env = self.env
        for subgoal in env.episode.subgoals:
            target = self._object(subgoal.target)
            if subgoal.kind == "GotoLocation":
                yield from self._go(target)
                continue
            if subgoal.kind in TREATMENTS:
                appliance = self._object(subgoal.receptacle)
                yield from self._go(appliance)
                yield f"{TREATMENTS[subgoal.kind]} {env.name_of(target)} with {env.name_of(appliance)}"
                continue
            put = subgoal.kind == "PutObject"
            place = self._object(subgoal.receptacle) if put else target
            yield from self._go(place)
            receptacle = place if put else env.location_of(target)
            yield from self._opened(receptacle)
            if subgoal.kind == "PickupObject":
                yield f"take {env.name_of(target)} from {env.name_of(receptacle)}"
            elif put:
                yield f"move {env.name_of(target)} to {env.name_of(receptacle)}"
            elif subgoal.kind == "SliceObject":
                yield f"slice {env.name_of(target)} with {env.name_of(env.held())}"
            else:  # ToggleObject
                yield f"use {env.name_of(target)}"
            if any(action == Action.CloseObject for action, _ in subgoal.interactions):
                yield f"close {env.name_of(receptacle)}"

    def act(self, obs: dict[str, Any]) -> str | None:
        if obs["text"] == NOTHING_HAPPENS:
            return None  # a command of the plan failed physically: the rest of the plan does not hold
        command = next(self.plan, None)
        if command is None:
            return None
        if command not in obs["admissible_commands"]:
            raise ValueError(f"the expert's command {command!r} is not admissible here: {obs['admissible_commands']}")
        self.commands_run += 1
        return command

    def debug_state(self) -> AgentDebug:
        return AgentDebug(expert_step=self.commands_run)
