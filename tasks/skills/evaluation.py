"""An agent on skill-level episodes: EB-ALFRED's episode loop, its metrics and their aggregate.

``evaluate_skill_episode`` runs one episode as EmbodiedBench's evaluator does
(``embodiedbench/evaluator/eb_alfred_evaluator.py``): skill after skill until the env ends the
episode (success, the step limit, the invalid-action limit) or the agent has no skill left (EB's
empty plan). ``evaluate_skill_agent`` runs an agent on listed episodes of a split: the function
``vsgm-bench run --level skill`` needs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

from vsgm_bench.agents.base import Agent, AgentTask, make_agent
from vsgm_bench.evaluation import agent_task
from vsgm_bench.metrics import groups_and_all
from vsgm_bench.tasks.episodes import MIXED_ENV_ID, load_episodes
from vsgm_bench.tasks.skills.env import EB_RESOLUTION, SkillEnv, make_skill_env


@dataclass(frozen=True)
class SkillEpisodeResult:
    """What an agent achieved in one skill-level episode (EB-ALFRED's per-episode results)."""

    episode_name: str
    """The episode's listed name (``Episode.id``)."""
    task_type: str
    success: bool
    """Every goal condition holds at the end (EB's ``task_success``)."""
    conditions_met: int
    conditions_total: int
    steps: int
    """Skills run (EB's ``num_steps``)."""
    invalid_actions: int
    """Skills that failed (EB's ``num_invalid_actions``)."""
    low_level_steps: int
    """Low-level actions the skills executed."""
    empty_plan: bool
    """The agent ran out of skills before the env ended the episode (EB's ``empty_plan``)."""

    @property
    def progress(self) -> float:
        """The goal-condition fraction at the end (EB's ``task_progress``)."""
        return self.conditions_met / self.conditions_total

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "progress": self.progress}


def skill_agent_task(env: SkillEnv, agent: Agent, obs: dict[str, Any]) -> AgentTask:
    """The episode's ``AgentTask`` at the skill level (``evaluation.agent_task``'s checks): the goal,
    no step-by-step instructions (EB-ALFRED gives none), the env for a privileged agent."""
    return agent_task(env, agent, {**obs, "instructions": ()})


def evaluate_skill_episode(env: SkillEnv, agent: Agent, episode: int, seed: int = 0) -> SkillEpisodeResult:
    """Runs ``agent`` on the skill env's episode ``episode`` (an index into the env's episodes)."""
    obs, info = env.reset(seed=seed, options={"episode": episode})
    agent.reset(skill_agent_task(env, agent, obs))
    empty_plan = False
    while True:
        action = agent.act(obs)
        if action is None:
            empty_plan = True
            break
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    s, ts = info["goal_conditions"]
    return SkillEpisodeResult(
        env.episode.id,
        env.episode.params.task_type,
        bool(info["success"]),
        s,
        ts,
        info["skill_steps"],
        info["invalid_actions"],
        info["low_level_steps"],
        empty_plan,
    )


def evaluate_skill_agent(
    agent_name: str,
    split: str = "valid_seen",
    indices: Sequence[int] | None = None,
    seed: int = 0,
    resolution: int = EB_RESOLUTION,
    progress: Callable[[SkillEpisodeResult], None] | None = None,
    **agent_kwargs,
) -> list[SkillEpisodeResult]:
    """The agent ``agent_name`` on the listed episodes ``indices`` of ``split`` (indices into the
    split's list, as ``tasks.episodes.select_episodes`` gives; all when None), one skill env."""
    env = make_skill_env(MIXED_ENV_ID, resolution=resolution, split=split)
    agent = make_agent(agent_name, **agent_kwargs)
    results = []
    try:
        for index in range(len(load_episodes(split))) if indices is None else indices:
            result = evaluate_skill_episode(env, agent, index, seed)
            results.append(result)
            if progress is not None:
                progress(result)
    finally:
        env.close()
    return results


def aggregate_skill_results(results: list[SkillEpisodeResult]) -> dict[str, dict[str, float]]:
    """EB-ALFRED's headline figures per task type and over ``"all"``: success rate, mean progress
    (the mean of the episodes' s/ts, as EB averages ``task_progress``), mean invalid actions and
    mean skills per episode."""
    return {
        kind: {
            "episodes": len(group),
            "success": sum(r.success for r in group) / len(group),
            "progress": sum(r.progress for r in group) / len(group),
            "invalid_actions": sum(r.invalid_actions for r in group) / len(group),
            "steps": sum(r.steps for r in group) / len(group),
        }
        for kind, group in groups_and_all(results, lambda r: r.task_type)
    }
