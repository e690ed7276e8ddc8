"""The agent protocol and the agent registry (``vsgm-bench run --agent NAME``).

An agent declares what it needs (``AgentRequirements``: the observation channels it reads and
whether it is privileged), is reset with the episode's ``AgentTask`` (language and camera model;
the env itself only for a privileged agent), then maps observations to ALFRED actions
``{"action": id, "mask": (H, W) bool}``. ``debug_state()`` returns an ``AgentDebug``: what
replays show (graphs, maps, predicted masks); simple agents return an empty one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Protocol, TypedDict, TypeVar

import numpy as np

from vsgm_bench.core.registry import Registry
from vsgm_bench.envs.actions import ACTIONS, Action


class ActionLevel(StrEnum):
    """The interface an agent acts through (``vsgm-bench run --level``)."""

    LOW = "low"
    """ALFRED's 13 actions with interaction masks, in a task env (``tasks.env``)."""
    SKILL = "skill"
    """EB-ALFRED's text skills, in the skill env (``tasks.skills.env.SkillEnv``; docs/SKILLS.md)."""
    TEXT = "text"
    """ALFWorld's text commands, in the text env (``tasks.skills.text.TextEnv``; docs/SKILLS.md)."""


class Track(StrEnum):
    """What an agent may see at the low level (``vsgm-bench run --track``; ../shared/DESIGN.md
    "Tracks"): the env is made with the track's ``obs_mode``, so that what it forbids is absent."""

    ORACLE = "oracle"
    """Every channel, the simulator's segmentation, class table and state flags included: the VSGM
    code's evaluation setting (the "Oracle Semantic Graph" rows of the paper's Table 2)."""
    RGBD = "rgbd"
    """What a robot with an RGB-D camera has: RGB, depth, camera intrinsics and pose, agent pose,
    the held flag; perception is learned (the paper's SGG)."""
    RGB = "rgb"
    """RGB only: ALFRED's leaderboard rule."""

    @property
    def obs_mode(self) -> str:
        """The household env's ``obs_mode`` of the track."""
        from vsgm_bench.envs.household import FULL_OBS_MODE

        return FULL_OBS_MODE if self == Track.ORACLE else self.value

    @property
    def channels(self) -> frozenset[str]:
        """The observation channels the track gives (its env's observation space's keys)."""
        from vsgm_bench.envs.household import observation_channels

        return observation_channels(self.obs_mode)


@dataclass(frozen=True)
class AgentRequirements:
    """What an agent needs from the benchmark; the evaluator checks it before an episode."""

    channels: frozenset[str]
    """The observation channels the agent reads (through its perception)."""
    privileged: bool = False
    """Whether the agent is handed the env itself (the planning expert); no agent under test is."""
    level: ActionLevel = ActionLevel.LOW
    """The interface the agent acts through."""


@dataclass(frozen=True)
class AgentTask:
    """What an agent is told at an episode's start."""

    goal: str
    """The goal description (ALFRED's ``task_desc``)."""
    instructions: tuple[str, ...]
    """The step-by-step instructions (ALFRED's ``high_descs``)."""
    camera_intrinsics: np.ndarray | None = None
    """(3, 3) OpenCV intrinsics of the head camera, when the track gives them."""
    env: Any = None
    """The task env, given to privileged agents only."""


@dataclass(frozen=True)
class GraphView:
    """One of the agent's graphs as a replay draws it."""

    labels: list[str]
    """Class name of each node."""
    edges: list[tuple[int, int]]
    """Directed (source, target) node pairs."""
    attention: list[float] | None = None
    """GraphEmbed's weight α of each node at this step (Eq. 2), if the policy read the graph."""


class ChatError(StrEnum):
    """Why a language model's reply gave no plan to run (``agents/skills/llm.py``, ``text_llm.py``)."""

    MALFORMED_JSON = "malformed_json"
    """The reply is not a JSON object (EmbodiedBench's ``json.JSONDecodeError`` in ``VLMPlanner.json_to_action``)."""
    MISSING_PLAN = "missing_plan"
    """The JSON has no ``executable_plan`` list of ``{action_id: int, ...}`` entries (EB's other exceptions)."""
    UNKNOWN_ID = "unknown_id"
    """A plan's action id is outside the skill list (EB's invalid action)."""
    TIMEOUT = "timeout"
    """No whole reply within the client's deadline (the request's, not each read's)."""
    HTTP_ERROR = "http_error"
    """The server could not be reached, answered with an HTTP error status, or sent a body that is
    not a chat completion."""
    TOO_LARGE = "too_large"
    """The server's body is longer than the client reads (``agents/skills/chat.py``'s ``MAX_RESPONSE_BYTES``)."""
    NO_COMMAND = "no_command"
    """At the text level, the reply holds no command line (``agents/skills/text_llm.py``)."""


@dataclass(frozen=True)
class ChatExchange:
    """One chat-completions request of a language-model agent and what came of it."""

    messages: tuple[dict[str, Any], ...]
    """The request's messages, images replaced by a placeholder that gives their size."""
    reply: str | None
    """The model's raw reply text; for an HTTP error the server's body or the transport error; None
    after a timeout. At most ``agents/skills/chat.py``'s ``KEPT_REPLY_CHARS`` of it, a longer text
    cut there with a note of how much was left out."""
    error: ChatError | None
    """Why the reply gave no plan; or ``UNKNOWN_ID`` with a non-empty ``plan`` when the plan was cut
    before its first unknown id (EB's rule); None when the whole plan is usable."""
    seconds: float
    """Wall-clock time of the exchange: its requests and the waits between them."""
    plan: tuple[int | str, ...]
    """The skill ids the agent runs from this reply, or at the text level its one command (empty when
    none; with ``error`` None, the model's empty plan, which ends the episode as EB's does)."""
    retried: tuple[ChatExchange, ...] = ()
    """The failed exchanges that the same ``act()`` made before this one, oldest first."""
    attempts: int = 1
    """HTTP requests the exchange took: more than one when the client retried a connection error, an
    HTTP 429 or 5xx, or a timeout, with exponential backoff (``agents/skills/chat.py``)."""

    @property
    def usable(self) -> bool:
        """Whether the reply gave the agent something to run (or EB's deliberate empty plan); an
        unusable one is EB's invalid planner output (its ``-1``)."""
        return bool(self.plan) or self.error is None


@dataclass
class AgentDebug:
    """What a replay shows of an agent's internals after a decision; every field is optional."""

    predicted_action: str | None = None
    """LAPM's choice (an ``Action`` name)."""
    predicted_class: str | None = None
    """MOPM's choice of the interaction's object class."""
    mask: np.ndarray | None = None
    """(H, W) bool: the interaction mask the agent chose."""
    graphs: dict[str, GraphView] = field(default_factory=dict)
    """The graphs the policy read, by name (prior, current, global, map)."""
    spatial_map: np.ndarray | None = None
    """(s, s) int32: the dominant class of each spatial-map cell, -1 where empty."""
    expert_step: int | None = None
    """The planning expert's position in its listed actions."""
    chat: ChatExchange | None = None
    """The exchange this act() made; None when it answered from its current plan."""
    perceived: np.ndarray | None = None
    """(H, W) int32: what perception found in the frame, the vocabulary class of each of its
    instances' pixels (``SceneGraph.class_map``), -1 elsewhere; None when it perceived none."""


@dataclass(frozen=True)
class EpisodeSummary:
    """An agent's own account of the episode it just played: asked for once at the episode's end
    (an agent's optional ``episode_summary()``) and written in its results.json row
    (``EpisodeResult.agent_summary``). It holds only what the agent itself knew; the truth it is
    judged against (the episode's parameters) is brought in at analysis time."""

    program: tuple[str, ...] = ()
    """The plan the agent followed, one step each (the modular agent: its predicted subgoal program)."""
    cause: str | None = None
    """Its last word on why it gave up (the modular agent: a ``FailureCause`` value); None when it did not."""
    finished: bool = False
    """It ran its plan to the end and stopped of its own accord (not given up, not cut off by a limit)."""

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EpisodeSummary:
        """Reads a results.json row's ``agent_summary`` back."""
        return cls(tuple(data["program"]), data["cause"], bool(data["finished"]))


ObsType = TypeVar("ObsType", contravariant=True)
ActType = TypeVar("ActType", covariant=True)


class LowAction(TypedDict):
    """A low-level action: one of ALFRED's 13 (``Action``) and, for an interaction, its mask."""

    action: int
    mask: np.ndarray | None
    """(H, W) bool: the pixels of the object to interact with; None for a move or Stop."""


class Agent(Protocol[ObsType, ActType]):
    """An agent of one level, typed as gymnasium's ``Env[ObsType, ActType]`` is: it observes
    ``ObsType`` and answers ``ActType`` (``LowLevelAgent``, ``SkillAgent``, ``TextAgent``)."""

    requirements: AgentRequirements
    """The observation channels the agent reads and whether it is privileged."""

    def reset(self, task: AgentTask) -> None:
        """Starts an episode."""

    def act(self, obs: ObsType) -> ActType:
        """The next action for an observation."""

    def debug_state(self) -> AgentDebug:
        """What a replay shows about the agent's internals."""

    # Optional: ``follow(obs, action)``: ``action`` was taken on ``obs`` for the agent (the
    # expert's prefix of ALFRED's subgoal evaluation, teacher forcing); agents with memory or
    # recurrent state update them as if they had chosen it.
    # Optional: ``episode_summary() -> EpisodeSummary | None``: the agent's account of the episode,
    # asked for by the episode loop once it ends (``evaluation.loop``).


LowLevelAgent = Agent[dict[str, Any], LowAction]
"""ALFRED's level: an observation of the task env in, a ``LowAction`` out."""
SkillAgent = Agent[dict[str, Any], "int | None"]
"""EB-ALFRED's level: the skill env's observation in, a skill's id out (None: the agent gives up)."""
TextAgent = Agent[dict[str, Any], "str | None"]
"""ALFWorld's level: the text env's observation in, an admissible command out (None: it gives up)."""


def check_track(agent: str, requirements: AgentRequirements, track: Track, hint: str = "") -> None:
    """ValueError unless ``track`` gives what ``agent`` needs: a privileged agent (handed the env)
    runs in the oracle track only, and every channel it reads must be the track's. ``hint``, when
    given, ends the message (how to make the agent fit)."""
    if requirements.privileged and track != Track.ORACLE:
        raise ValueError(f"agent {agent!r} is privileged (it reads the simulator): it runs in the oracle track only")
    missing = requirements.channels - track.channels
    if missing:
        raise ValueError(
            f"agent {agent!r} reads {', '.join(sorted(missing))}, which the {track} track does not give "
            f"(it gives {', '.join(sorted(track.channels))}){'; ' + hint if hint else ''}"
        )


AGENTS: Registry[Callable[..., Agent]] = Registry("agent")
"""Registered agent factories, by name (``register_agent``; the learned agents by entry point)."""


def register_agent(name: str):
    """Class decorator: makes an agent available as ``--agent name``."""
    return AGENTS.register(name)


def agent_level(name: str) -> ActionLevel:
    """The level the registered agent ``name`` acts through (its class's ``requirements``; the
    learned agents, whose requirements depend on their checkpoint, act at the low level)."""
    requirements = getattr(AGENTS[name], "requirements", None)
    return ActionLevel.LOW if requirements is None else requirements.level


def make_agent(name: str, **kwargs) -> Agent:
    """The registered agent ``name``, made with ``kwargs``; ValueError naming the registered ones
    when there is none of that name."""
    return AGENTS[name](**kwargs)


@register_agent("random")
class RandomAgent:
    """Uniform over the 13 actions; interactions use a random segment-sized square mask."""

    requirements = AgentRequirements(frozenset({"rgb"}))

    def __init__(self, seed: int = 0, stop_probability: float = 0.01):
        self.rng = np.random.default_rng(seed)
        self.stop_probability = stop_probability

    def reset(self, task: AgentTask) -> None:
        pass

    def act(self, obs: dict[str, Any]) -> dict[str, Any]:
        if self.rng.random() < self.stop_probability:
            return {"action": int(Action.Stop), "mask": None}
        action = Action(int(self.rng.integers(1, len(ACTIONS))))
        height, width = obs["rgb"].shape[:2]
        mask = np.zeros((height, width), dtype=bool)
        if action.interactive:
            r, c = int(self.rng.integers(height)), int(self.rng.integers(width))
            mask[max(r - 15, 0) : r + 15, max(c - 15, 0) : c + 15] = True
        return {"action": int(action), "mask": mask}

    def debug_state(self) -> AgentDebug:
        return AgentDebug()


@register_agent("expert")
class ExpertAgent:
    """Replays the episode's listed expert actions (privileged: masks from the true segmentation)."""

    requirements = AgentRequirements(frozenset(), privileged=True)

    def reset(self, task: AgentTask) -> None:
        if task.env is None:
            raise ValueError("the expert is privileged: its task must carry the env")
        self.env = task.env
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

    def debug_state(self) -> AgentDebug:
        return AgentDebug(expert_step=self.step)


LEARNED_AGENTS = {
    "seq2seq": "vsgm_bench.agents.learned:Seq2SeqAgent",
    "moca": "vsgm_bench.agents.learned:MocaAgent",
    "vsgm": "vsgm_bench.agents.learned:VsgmAgent",
}
"""The behaviour-cloned agents (``agents/learned.py``) and their entry points: registered without
importing their networks (PyG, the backbone) until one is made, so that listing agents stays fast."""
