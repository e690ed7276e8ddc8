"""An agent on skill-level episodes: EB-ALFRED's episode loop, its metrics and their aggregate.

``evaluate_skill_episode`` runs one episode as EmbodiedBench's evaluator does
(``embodiedbench/evaluator/eb_alfred_evaluator.py``): skill after skill until the env ends the
episode (success, the step limit, the invalid-action limit) or the agent has no skill left (EB's
empty plan). ``evaluate_skill_agent`` runs an agent on listed episodes of a split: the function
``vsgm-bench run --level skill`` needs.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, fields
from typing import TYPE_CHECKING, Any

from vsgm_bench.agents.base import ActionLevel, Agent, AgentTask, ChatExchange, make_agent
from vsgm_bench.evaluation.loop import EpisodeLoop
from vsgm_bench.evaluation.low import agent_task
from vsgm_bench.evaluation.metrics import groups_and_all, row_fields
from vsgm_bench.tasks.episodes import MIXED_ENV_ID, load_episodes
from vsgm_bench.tasks.skills.env import EB_RESOLUTION, SkillEnv, make_skill_env

if TYPE_CHECKING:
    from vsgm_bench.replay import SkillEpisodeRecorder
    from vsgm_bench.tasks.skills.text import TextEnv


@dataclass(frozen=True)
class SkillStep:
    """One decision of the agent in a skill-level episode, as results and replays keep it."""

    skill: str | None
    """The text of the skill it chose; None: it had no skill left (EB's empty plan)."""
    feedback: str
    """EB's feedback on the skill ("" when there was none)."""
    success: bool
    low_level_steps: int
    """The low-level actions the skill executed."""
    chat: dict[str, Any] | None = None
    """The agent's exchange with a language model on this decision (``AgentDebug.chat``, as a dict)."""

    @classmethod
    def from_dict(cls, row: dict[str, Any]) -> SkillStep:
        return cls(**row)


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
    """Skills (text level: commands) that failed, and the agent's unusable language-model replies,
    each one of EB's ``-1`` planner outputs (EB's ``num_invalid_actions``)."""
    low_level_steps: int
    """Low-level actions the skills executed."""
    empty_plan: bool
    """The agent ran out of skills before the env ended the episode (EB's ``empty_plan``)."""
    instruction: str = ""
    """The instruction the agent was given (the listed goal, or a capability subset's)."""
    trace: tuple[SkillStep, ...] = ()
    """Every decision: the skill, its feedback and the agent's language-model exchange."""
    repeat_idx: int = 0
    """The episode's annotation whose goal the agent was given (ALFRED's ``repeat_idx``)."""
    planner_steps: int = 0
    """A language-model agent's requests for a plan (EB's ``planner_steps``), unusable ones included;
    0 for the other agents."""
    planner_output_errors: int = 0
    """Those that gave nothing to run (``ChatExchange.usable`` false: a reply that is no plan or
    command, an unknown first id, a request that failed after its retries), each also an invalid
    action (EB's ``planner_output_error`` counts its JSON failures; its ``-1`` adds an invalid action)."""
    error: str | None = None
    """Why the evaluation has no result (``runner.error_result``: its worker passed
    ``--episode-timeout`` or died on every try), a failure with no progress; None for one that ran."""
    node: str | None = field(default=None, compare=False)
    """The Ray node that evaluated it in a run on Ray (``metrics.EpisodeResult.node``); None otherwise."""
    expert_length: int | None = None
    """The episode's L*: the low-level expert demonstration's length (``Episode.expert_length``, ALFRED's
    ``len(plan['low_actions'])``), against which ``low_level_steps`` is path-weighted on the board
    (``results.alfred_view``); None in rows written before skill rows carried it."""

    @property
    def progress(self) -> float:
        """The goal-condition fraction at the end (EB's ``task_progress``); 0 for an error row."""
        return self.conditions_met / self.conditions_total if self.conditions_total else 0.0

    def to_dict(self) -> dict[str, Any]:
        return {**row_fields(self), "trace": [asdict(step) for step in self.trace], "progress": self.progress}

    @classmethod
    def from_dict(cls, row: dict[str, Any]) -> SkillEpisodeResult:
        """Reads ``to_dict``'s row back (``progress`` is derived)."""
        names = {f.name for f in fields(cls)}
        values = {key: value for key, value in row.items() if key in names}
        return cls(**values | {"trace": tuple(SkillStep.from_dict(step) for step in row.get("trace", ()))})


def skill_agent_task(
    env: SkillEnv, agent: Agent, obs: dict[str, Any], level: ActionLevel = ActionLevel.SKILL
) -> AgentTask:
    """The episode's ``AgentTask`` at the skill level, or at ``level`` (the text view's,
    ``tasks.skills.text``), with ``evaluation.agent_task``'s checks: the goal, no step-by-step
    instructions (EB-ALFRED and ALFWorld give none), the env for a privileged agent."""
    return agent_task(env, agent, {**obs, "instructions": ()}, level)


class _Exchanges:
    """The language-model exchanges of an episode's decisions, as the trace keeps them and counted."""

    def __init__(self, agent: Agent):
        self.agent = agent
        self.exchanges: list[ChatExchange] = []

    def of_decision(self) -> dict[str, Any] | None:
        """The last decision's exchange as a trace dict (None when it made none), counted."""
        exchange = self.agent.debug_state().chat
        if exchange is None:
            return None
        self.exchanges += [*exchange.retried, exchange]
        return asdict(exchange)

    @property
    def unusable(self) -> int:
        return sum(not exchange.usable for exchange in self.exchanges)


def evaluate_skill_episode(
    env: SkillEnv,
    agent: Agent,
    episode: int,
    seed: int = 0,
    instruction: str | None = None,
    recorder: SkillEpisodeRecorder | None = None,
    level: ActionLevel = ActionLevel.SKILL,
    repeat_idx: int = 0,
    target: str | None = None,
) -> SkillEpisodeResult:
    """Runs ``agent`` on the skill env's episode ``episode`` (an index into the env's episodes),
    told the goal of annotation ``repeat_idx``, or ``instruction`` in its place when one is given
    (a capability subset's); with a ``target`` (a subset's one instance, ``SubsetEntry.target``) the
    goal conditions count that object only (the task env's ``target`` reset option).
    ``recorder`` (a ``replay.SkillEpisodeRecorder``) gets the reset, each decision with its
    feedback and every low-level frame the skills executed. ``level``: the interface the agent must
    act through (``ActionLevel.TEXT`` for ALFWorld's text view, whose env has the same step info)."""
    options: dict[str, Any] = {"episode": episode, "repeat_idx": repeat_idx}
    if instruction is not None:
        options["instruction"] = instruction
    if target is not None:
        options["target"] = target
    obs, info = env.reset(seed=seed, options=options)
    agent.reset(skill_agent_task(env, agent, obs, level))
    if recorder is not None:
        recorder.log_reset(obs, info)
        env.executor.observer = recorder.log_low_level_step
    trace = []
    executed = [info["low_level_steps"]]
    chats = _Exchanges(agent)

    def on_choice(obs: dict[str, Any], skill: Any) -> None:
        if recorder is not None:
            recorder.log_choice(obs, skill, agent.debug_state())

    def on_step(obs: dict[str, Any], skill: Any, info: dict[str, Any]) -> None:
        executed.append(info["low_level_steps"])
        trace.append(
            SkillStep(
                info["skill"],
                info["feedback"],
                info["last_skill_success"],
                executed[-1] - executed[-2],
                chats.of_decision(),
            )
        )
        if recorder is not None:
            recorder.log_feedback(obs, info)

    played = EpisodeLoop(stops=lambda skill: skill is None).play(env, agent, obs, info, on_choice, on_step=on_step)
    if played.stopped:
        trace.append(SkillStep(None, "", False, 0, chats.of_decision()))
    obs, info = played.obs, played.info
    s, ts = info["goal_conditions"]
    return SkillEpisodeResult(
        env.episode.id,
        env.episode.params.task_type,
        bool(info["success"]),
        s,
        ts,
        info["skill_steps"],
        info["invalid_actions"] + chats.unusable,
        info["low_level_steps"],
        played.stopped,
        obs["goal"],
        tuple(trace),
        repeat_idx,
        len(chats.exchanges),
        chats.unusable,
        expert_length=env.episode.expert_length,
    )


def make_level_env(
    level: ActionLevel, split: str, resolution: int | None = None, episode_list: str | None = None
) -> SkillEnv | TextEnv:
    """The env of ``level`` over ``VSGM-Mixed-v0``'s ``split`` (its shipped list, or the list file
    ``episode_list``): the skill env (EB-ALFRED's skills, its camera ``resolution`` pixels square,
    EB's 500 by default) or ALFWorld's text view (the task env's 300 by default, ALFWorld's THOR
    frames). ValueError for the low level, which has its task env."""
    listed = {"split": split, "episode_list": episode_list}
    if level == ActionLevel.SKILL:
        return make_skill_env(MIXED_ENV_ID, resolution=EB_RESOLUTION if resolution is None else resolution, **listed)
    if level == ActionLevel.TEXT:
        from vsgm_bench.tasks.skills.text import make_text_env

        size = {} if resolution is None else {"width": resolution, "height": resolution}
        return make_text_env(MIXED_ENV_ID, **listed, **size)
    raise ValueError(f"the {level} level has no skill or text env; its agents act in a task env")


def evaluate_skill_agent(
    agent_name: str,
    split: str = "valid_seen",
    indices: Sequence[int] | None = None,
    seed: int = 0,
    resolution: int | None = None,
    progress: Callable[[SkillEpisodeResult], None] | None = None,
    level: ActionLevel = ActionLevel.SKILL,
    **agent_kwargs,
) -> list[SkillEpisodeResult]:
    """The agent ``agent_name`` on the listed episodes ``indices`` of ``split`` (indices into the
    split's list, as ``tasks.episodes.select_episodes`` gives; all when None), in one env of
    ``level`` (``make_level_env``): the skill level, or ALFWorld's text view (``ActionLevel.TEXT``,
    where ``steps`` count commands and ``invalid_actions`` those that gave "Nothing happens.")."""
    env = make_level_env(level, split, resolution)
    agent = make_agent(agent_name, **agent_kwargs)
    results = []
    try:
        for index in range(len(load_episodes(split))) if indices is None else indices:
            result = evaluate_skill_episode(env, agent, index, seed, level=level)
            results.append(result)
            if progress is not None:
                progress(result)
    finally:
        env.close()
    return results


def aggregate_skill_results(results: list[SkillEpisodeResult]) -> dict[str, dict[str, float]]:
    """EB-ALFRED's headline figures per task type and over ``"all"``: success rate, mean progress
    (the mean of the episodes' s/ts, as EB averages ``task_progress``), mean invalid actions and
    mean skills per episode; for a language-model agent also its requests per episode
    (``planner_steps``), their unusable replies per episode (``planner_output_errors``) and the
    share of its replies that were unusable (``planner_error_rate``; 0 without requests). Error
    rows are failures among the episodes, and ``errors`` counts them when there are any."""
    return {
        kind: {
            "episodes": len(group),
            **({"errors": errors} if (errors := sum(r.error is not None for r in group)) else {}),
            "success": sum(r.success for r in group) / len(group),
            "progress": sum(r.progress for r in group) / len(group),
            "invalid_actions": sum(r.invalid_actions for r in group) / len(group),
            "steps": sum(r.steps for r in group) / len(group),
            "planner_steps": sum(r.planner_steps for r in group) / len(group),
            "planner_output_errors": sum(r.planner_output_errors for r in group) / len(group),
            "planner_error_rate": planner_error_rate(group),
        }
        for kind, group in groups_and_all(results, lambda r: r.task_type)
    }


MAX_UNUSABLE_SHARE = 0.5
"""The share of a language-model agent's replies above which a run's replies were mostly unusable
(``unusable_replies_problem``): ``vsgm-bench run`` then exits 2."""


def unusable_replies_problem(results: Sequence[SkillEpisodeResult]) -> str | None:
    """What is wrong when more than ``MAX_UNUSABLE_SHARE`` of the replies over ``results`` were
    unusable, with their most common error kinds (from the traces); None otherwise."""
    steps = sum(r.planner_steps for r in results)
    errors = sum(r.planner_output_errors for r in results)
    if not steps or errors / steps <= MAX_UNUSABLE_SHARE:
        return None
    kinds: Counter[str] = Counter()
    for result in results:
        for chat in (step.chat for step in result.trace if step.chat is not None):
            for exchange in (*chat["retried"], chat):
                if not exchange["plan"] and exchange["error"] is not None:
                    kinds[exchange["error"]] += 1
    common = ", ".join(f"{kind} {count}" for kind, count in kinds.most_common(3))
    return (
        f"{errors} of the model's {steps} replies ({errors / steps:.0%}) were unusable, more than "
        f"{MAX_UNUSABLE_SHARE:.0%} (most: {common})"
    )


def planner_error_rate(results: Sequence[SkillEpisodeResult]) -> float:
    """The share of a language-model agent's replies that were unusable, over ``results``; 0 when it
    made no request (an agent without a model)."""
    steps = sum(r.planner_steps for r in results)
    return sum(r.planner_output_errors for r in results) / steps if steps else 0.0
