"""``SkillEnv``: EB-ALFRED's interface on a task env.

A wrapper, not an ``action_level`` argument of the task env ids: the task envs' constructor,
spaces, registration and docstrings stay as they are; gymnasium's ``TimeLimit`` of a made task env
would count low-level steps, not skills; and the skill level's action space changes with each
episode (``Discrete(len(skill list))``, as EB-ALFRED's), which a registered env id's spec does not
say. ``make_skill_env`` builds one over any task env id.

Observation: ``rgb`` (the head camera, EB's ``head_rgb``; its size is the task env's), ``goal`` (the
instruction), ``skills`` (the episode's skill texts; the action is an index into them) and
``feedback`` (EB's text about the last skill; empty after reset). ``info`` is the task env's step
info (goal conditions, success, ...) with ``SkillStepInfo``'s fields. An episode ends as EB-ALFRED's
(``EBAlfEnv.step``): terminated on success or the ``max_invalid_actions``-th failed skill, truncated
after ``max_steps`` skills.
"""

from __future__ import annotations

import operator
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from vsgm_bench.envs.household import reset_options
from vsgm_bench.tasks.env import TEXT, AlfredTaskEnv
from vsgm_bench.tasks.episodes import MIXED_ENV_ID
from vsgm_bench.tasks.skills.executor import SkillExecutor
from vsgm_bench.tasks.skills.names import EB_SKILLS, Skill, episode_skills

MAX_SKILL_STEPS = 30
"""EB-ALFRED's step limit: skills per episode (``EBAlfEnv._max_episode_steps``)."""
MAX_INVALID_ACTIONS = 10
"""EB-ALFRED's limit of failed skills per episode (``EBAlfEnv._max_invalid_actions``)."""
EB_RESOLUTION = 500
"""EB-ALFRED's head-camera resolution (square; ``resolution`` in ``configs/eb-alf.yaml``)."""


@dataclass(frozen=True)
class SkillStepInfo:
    """The skill level's part of a step's ``info``."""

    skill: str
    """The text of the skill just run ("" after reset)."""
    feedback: str
    """EB's feedback text about it ("" after reset)."""
    last_skill_success: bool
    """Whether it succeeded (EB's ``last_action_success``)."""
    skill_steps: int
    """Skills run so far (EB's ``env_step``)."""
    invalid_actions: int
    """Skills that failed so far (EB's ``num_invalid_actions``)."""
    progress: float
    """The goal-condition fraction s/ts now (EB's ``task_progress``)."""
    low_level_steps: int
    """Low-level actions the skills executed so far."""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class TaskEnvDriver(gym.Env):
    """A gymnasium env that drives a task env (``tasks.env.AlfredTaskEnv``) with its own actions:
    the skill level and ALFWorld's text view. It gives the task env's episode, world, simulation,
    rendering and closing, and lifts the task env's ALFRED limits (``max_steps``, ``max_fails``):
    the driver's own (skills, invalid skills) end its episodes.

    Args:
        env: a task env (a made one is unwrapped).
        interface: what the subclass is, for the error a wrong ``env`` raises.
    """

    def __init__(self, env: gym.Env, interface: str):
        task_env = env.unwrapped
        if not isinstance(task_env, AlfredTaskEnv):
            raise ValueError(f"the {interface} wraps a task env (AlfredTaskEnv), got {type(task_env).__name__}")
        task_env.max_steps = task_env.max_fails = None  # the driver counts its own limits, not ALFRED's low-level ones
        self.task_env = task_env
        self.metadata = task_env.metadata
        self.render_mode = task_env.render_mode

    @property
    def episode(self):
        """The listed episode (``tasks.episodes.Episode``)."""
        return self.task_env.episode

    @property
    def world(self):
        return self.task_env.world

    @property
    def sim(self):
        return self.task_env.sim

    def render(self):
        return self.task_env.render()

    def close(self):
        self.task_env.close()


class SkillEnv(TaskEnvDriver):
    """The skill level of a task env: EB-ALFRED's skills, observation, feedback and limits.

    Args:
        env: a task env (``tasks.env.AlfredTaskEnv``; a made one is unwrapped). The skill env drives
            it; its own step and failure limits do not apply.
        max_steps: skills per episode (EB-ALFRED's 30).
        max_invalid_actions: failed skills that end an episode (EB-ALFRED's 10).
    """

    def __init__(self, env: gym.Env, max_steps: int = MAX_SKILL_STEPS, max_invalid_actions: int = MAX_INVALID_ACTIONS):
        super().__init__(env, "skill level")
        task_env = self.task_env
        if max_steps < 1 or max_invalid_actions < 1:
            raise ValueError(
                f"limits must be at least 1, got max_steps={max_steps}, max_invalid_actions={max_invalid_actions}"
            )
        self.max_steps = max_steps
        self.max_invalid_actions = max_invalid_actions
        self.observation_space = spaces.Dict(
            {
                "rgb": task_env.observation_space["rgb"],
                "goal": TEXT,
                "skills": spaces.Sequence(TEXT, stack=False),
                "feedback": TEXT,
            }
        )
        self.skills: tuple[Skill, ...] = EB_SKILLS
        """The episode's skills (EB's global ones before the first reset)."""
        self.action_space = spaces.Discrete(len(self.skills))
        self.executor: SkillExecutor | None = None
        self._rgb = None
        self._instruction: str | None = None
        """The reset's ``instruction`` option, observed instead of the episode's goal (None: the goal)."""
        self._step_info = SkillStepInfo("", "", True, 0, 0, 0.0, 0)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Resets the task env (``options`` as its own: ``episode``, ``sample``) and builds the
        episode's skill list; the action space becomes ``Discrete(len(skill list))``.

        ``options["instruction"]`` (a non-empty string) replaces the observed goal text until the
        next reset, as EB-ALFRED's ``EBAlfEnv._reset_controller`` replaces a trial's ``task_desc``
        with a subset's instruction (``tasks.skills.subsets``): the task and its goal conditions
        stay the episode's. ValueError for an instruction that is not a non-empty string."""
        options = reset_options(options)
        instruction = options.pop("instruction", None)
        if instruction is not None and (not isinstance(instruction, str) or not instruction.strip()):
            raise ValueError(f"options['instruction'] must be a non-empty string, got {instruction!r}")
        super().reset(seed=seed)
        obs, info = self.task_env.reset(seed=seed, options=options)
        self._instruction = instruction
        self.skills, names = episode_skills(self.world)
        self.action_space = spaces.Discrete(len(self.skills))
        self.executor = SkillExecutor(self.task_env, names)
        self._rgb = obs["rgb"]
        self._step_info = SkillStepInfo("", "", True, 0, 0, self._progress(info), 0)
        return self._observation(), {**info, **self._step_info.to_dict()}

    @staticmethod
    def _progress(info: dict[str, Any]) -> float:
        s, ts = info["goal_conditions"]
        return s / ts

    def step(self, action):
        if self.executor is None:
            raise ResetNeeded("the skill env was stepped before reset(): call reset() first")
        try:
            index = operator.index(action)
        except TypeError:
            raise ValueError(f"a skill id is an integer, got {action!r} of type {type(action).__name__}") from None
        if not 0 <= index < len(self.skills):
            raise ValueError(f"skill id {index} is out of range: the episode has {len(self.skills)} skills")
        skill = self.skills[index]
        outcome = self.executor.run(skill)
        if self.executor.last_obs is not None:
            self._rgb = self.executor.last_obs["rgb"]
        task_info = self.task_env.step_info().to_dict()
        previous = self._step_info
        self._step_info = SkillStepInfo(
            skill=skill.text,
            feedback=outcome.feedback,
            last_skill_success=outcome.success,
            skill_steps=previous.skill_steps + 1,
            invalid_actions=previous.invalid_actions + (not outcome.success),
            progress=self._progress(task_info),
            low_level_steps=previous.low_level_steps + outcome.low_level_steps,
        )
        info = {**task_info, **self._step_info.to_dict()}
        terminated = info["success"] or self._step_info.invalid_actions >= self.max_invalid_actions
        truncated = not terminated and self._step_info.skill_steps >= self.max_steps
        return self._observation(), float(info["success"]), terminated, truncated, info

    def _observation(self) -> dict[str, Any]:
        return {
            "rgb": self._rgb.copy(),  # a skill without low-level actions has no new frame of its own
            "goal": self.task_env.annotation.goal if self._instruction is None else self._instruction,
            "skills": tuple(skill.text for skill in self.skills),
            "feedback": self._step_info.feedback,
        }


def make_skill_env(env_id: str = MIXED_ENV_ID, resolution: int = EB_RESOLUTION, **kwargs) -> SkillEnv:
    """The skill level of the task env ``env_id`` (``split``, ``episode`` ... in ``kwargs``), its
    head camera ``resolution`` pixels square, RGB only; ``max_steps`` and ``max_invalid_actions`` in
    ``kwargs`` are the skill level's."""
    limits = {key: kwargs.pop(key) for key in ("max_steps", "max_invalid_actions") if key in kwargs}
    task_env = gym.make(env_id, width=resolution, height=resolution, obs_mode="rgb", **kwargs)
    return SkillEnv(task_env, **limits)
