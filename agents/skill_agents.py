"""Agents of the skill level (``tasks.skills``): ``skill-expert`` and ``skill-random``.

A skill agent's ``act`` returns the index of a skill in ``obs["skills"]``, or None when it has no
skill left to run (EB-ALFRED's empty plan, which ends the episode).
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

from vsgm_bench.agents.base import AgentDebug, AgentRequirements, AgentTask, register_agent
from vsgm_bench.envs.actions import Action
from vsgm_bench.envs.world import WorldObject
from vsgm_bench.tasks.skills.env import SkillEnv
from vsgm_bench.tasks.skills.names import Skill, Verb, type_name

INTERACTION_VERBS = {
    Action.PickupObject: Verb.PICK_UP,
    Action.OpenObject: Verb.OPEN,
    Action.CloseObject: Verb.CLOSE,
    Action.ToggleObjectOn: Verb.TURN_ON,
    Action.ToggleObjectOff: Verb.TURN_OFF,
    Action.SliceObject: Verb.SLICE,
}
"""The skill of each low-level interaction but PutObject (``put down the object in hand``)."""
BY_INSTANCE = frozenset({Verb.FIND, Verb.OPEN, Verb.CLOSE})
"""The verbs whose target may be an instance name (EB's find, open and close); the others name a type."""


@register_agent("skill-random")
class SkillRandomAgent:
    """Uniform over the episode's skills."""

    requirements = AgentRequirements(frozenset({"skills"}))

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)

    def reset(self, task: AgentTask) -> None:
        pass

    def act(self, obs: dict[str, Any]) -> int:
        return int(self.rng.integers(len(obs["skills"])))

    def debug_state(self) -> AgentDebug:
        return AgentDebug()


@register_agent("skill-expert")
class SkillExpertAgent:
    """The listed expert's plan at the skill level (privileged: it reads the skill env).

    It runs the episode's subgoals (``Episode.subgoals``, the planning expert's PDDL plan as ALFRED's
    subgoals) as skills: a GotoLocation is ``find`` of its target; each interaction is its skill,
    preceded by a ``find`` of its target when the target is out of sight (the low-level expert walks
    there too) and, for a put, when the receptacle is not the remembered one. As the low-level
    expert, it takes the object a type's ``pick up`` chose in place of the planned one (the two
    swap their roles in the plan) and skips opening what is open.
    """

    requirements = AgentRequirements(frozenset({"skills"}), privileged=True)

    def reset(self, task: AgentTask) -> None:
        if not isinstance(task.env, SkillEnv):
            raise ValueError("the skill expert is privileged: its task must carry the skill env (SkillEnv)")
        self.env = task.env
        self.plan: deque[tuple[Action | None, str]] = deque()
        """(interaction, object id) still to do; None: go to the object (a GotoLocation)."""
        for subgoal in self.env.episode.subgoals:
            if subgoal.kind == "GotoLocation":
                self.plan.append((None, subgoal.target))
            else:
                self.plan.extend(subgoal.interactions)
        self.alias: dict[str, str] = {}
        self.picking: str | None = None
        """The object id the last ``pick up`` was for."""
        self.found: str | None = None
        """The object id of the last ``find`` this agent inserted before an interaction."""
        self.skills_run = 0

    def _object(self, object_id: str) -> WorldObject:
        return self.env.world.objects[self.alias.get(object_id, object_id)]

    def _take_role(self) -> None:
        """After a pick up that took another object than the planned one, the two swap roles."""
        held, planned = self.env.world.held, self.picking
        self.picking = None
        if held is None or planned is None:
            return
        current = self.alias.get(planned, planned)
        if held == current:
            return
        role = next((key for key, value in self.alias.items() if value == held), held)
        self.alias[planned] = held
        self.alias[role] = current

    def _find(self, obj: WorldObject) -> Skill:
        return Skill(Verb.FIND, self.env.executor.names.name_of(obj.object_id))

    def _next_skill(self) -> Skill | None:
        env = self.env
        while self.plan:
            action, object_id = self.plan[0]
            obj = self._object(object_id)
            if action is None:
                self.plan.popleft()
                return self._find(obj)
            if action == Action.OpenObject and obj.flags["isOpen"]:
                self.plan.popleft()
                continue
            ready = env.executor.receptacle is obj if action == Action.PutObject else env.sim.sees(obj)
            if not ready and self.found != obj.object_id:
                self.found = obj.object_id
                return self._find(obj)
            self.plan.popleft()
            self.found = None
            if action == Action.PutObject:
                return Skill(Verb.PUT_DOWN)
            verb = INTERACTION_VERBS[action]
            if action == Action.PickupObject:
                self.picking = object_id
            name = env.executor.names.name_of(obj.object_id) if verb in BY_INSTANCE else type_name(obj.object_id)
            return Skill(verb, name)
        return None

    def act(self, obs: dict[str, Any]) -> int | None:
        self._take_role()
        skill = self._next_skill()
        if skill is None:
            return None
        if skill.text not in obs["skills"]:
            raise ValueError(f"the episode's skill list lacks {skill.text!r}, a skill of the expert's plan")
        self.skills_run += 1
        return obs["skills"].index(skill.text)

    def debug_state(self) -> AgentDebug:
        return AgentDebug(expert_step=self.skills_run)
