"""Running agents on episodes: ALFRED's task evaluation and subgoal evaluation.

``evaluate_episode`` follows ``eval_task.py``: the agent acts until it stops (Stop is not
counted as a step), 1000 steps pass or 10 actions have failed; the result is scored against the
goal conditions, and the agent's own account of the episode (``EpisodeSummary``) goes in the result.
``evaluate_subgoal`` follows ``eval_subgoals.py``: the expert's actions are
replayed for every subgoal before ``index`` (teacher forcing: an agent with a ``follow(obs,
action)`` hook sees every prefix observation with the expert's action, its mask only in the
oracle track (``privileged_channels``), so that its memory and recurrent state reach the subgoal
as ALFRED's model does; a failing prefix action fails the evaluation), then the agent acts, with
1000 steps and 10 failures of its own, until the subgoal tracker reports subgoal ``index``
complete, the agent stops, or the limits hit.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from vsgm_bench.agents.base import ActionLevel, Agent, AgentTask, LowAction
from vsgm_bench.envs.actions import Action
from vsgm_bench.envs.household import PRIVILEGED_CHANNELS
from vsgm_bench.evaluation.loop import EpisodeLoop
from vsgm_bench.evaluation.metrics import Accounting, EpisodeResult, SubgoalResult

if TYPE_CHECKING:
    from vsgm_bench.replay import EpisodeRecorder


def agent_task(env, agent: Agent, obs: dict[str, Any], level: ActionLevel = ActionLevel.LOW) -> AgentTask:
    """The episode's ``AgentTask`` for ``agent`` after ``env``'s reset to ``obs``: the env itself
    only for a privileged agent. ValueError when the agent acts through another level than the
    env's ``level``, or reads channels the env does not give."""
    if agent.requirements.level != level:
        raise ValueError(
            f"the agent acts through the {agent.requirements.level} level, this env is the {level} level "
            f"(vsgm-bench run --level {agent.requirements.level})"
        )
    missing = agent.requirements.channels - set(env.observation_space.spaces)
    if missing:
        raise ValueError(
            f"the agent reads observation channels {sorted(missing)} that this env does not give "
            f"(it gives {sorted(env.observation_space.spaces)})"
        )
    return AgentTask(
        goal=obs["goal"],
        instructions=tuple(obs["instructions"]),
        camera_intrinsics=obs.get("camera_intrinsics"),
        env=env if agent.requirements.privileged else None,
    )


def privileged_channels(env) -> bool:
    """Whether ``env``'s observations carry the simulator's segmentation, class table and state
    flags (the oracle track). Only there does teacher forcing hand ``follow()`` the expert's
    interaction masks, which are cut from that segmentation; in the other tracks it gets the
    expert's actions alone, as ALFRED's subgoal evaluation feeds its model (issue 31)."""
    return PRIVILEGED_CHANNELS <= set(env.observation_space.spaces)


def is_stop(action: LowAction) -> bool:
    """ALFRED's end of an episode by the agent: its Stop action."""
    return int(action["action"]) == Action.Stop


def evaluate_episode(
    env,
    agent,
    episode: int,
    seed: int = 0,
    recorder: EpisodeRecorder | None = None,
    accounting: Accounting = Accounting.BENCHMARK,
    repeat_idx: int = 0,
) -> EpisodeResult:
    """Runs ``agent`` on the env's episode ``episode``; ``env`` is a task env (unwrapped).
    ``recorder`` (a ``replay.EpisodeRecorder``) gets the reset, every step with the agent's
    ``debug_state()``, and the Stop. ``accounting`` counts t: the benchmark's, every executed
    action; ALFRED's, all but the action that reached ``max_fails`` (its loop breaks before
    ``t += 1``), and a first-action Stop gives t = 0, an episode ALFRED drops."""
    accounting = Accounting(accounting)
    obs, info = env.reset(seed=seed, options={"episode": episode, "repeat_idx": repeat_idx})
    agent.reset(agent_task(env, agent, obs))
    hooks = {}
    if recorder is not None:
        recorder.log_reset(obs, info)
        hooks = {
            "on_stop": lambda: recorder.log_stop(agent.debug_state()),
            "on_step": lambda obs, action, info: recorder.log_step(obs, action, info, agent.debug_state()),
        }
    played = EpisodeLoop(stops=is_stop, max_steps=env.max_steps).play(env, agent, obs, info, **hooks)
    s, ts = played.info["goal_conditions"]
    failed_out = played.steps > 0 and not played.info["last_action_success"] and played.info["fails"] >= env.max_fails
    t = accounting.steps(played.steps, failed_out)
    return EpisodeResult(
        env.episode.id,
        env.params.task_type,
        s == ts,
        s,
        ts,
        env.episode.expert_length,
        t,
        accounting,
        repeat_idx,
        played.summary,
    )


def evaluate_subgoal(env, agent, episode: int, index: int, seed: int = 0, repeat_idx: int = 0) -> SubgoalResult:
    """ALFRED's subgoal evaluation of subgoal ``index`` of episode ``episode`` (``eval_subgoals.py``
    ``EvalSubgoals.evaluate``): the expert's prefix, then the agent with ``max_steps`` steps and
    ``max_fails`` failures of its own (``env.restart_limits``), until the tracker moves past
    ``index``. A prefix action that fails ends the evaluation as a failure with ``prefix_failed``
    (ALFRED's "expert initialization failed")."""
    obs, info = env.reset(seed=seed, options={"episode": episode, "repeat_idx": repeat_idx})
    expert = env.episode.expert_actions
    prefix = [k for k, (_, _, high_idx) in enumerate(expert) if high_idx < index]
    subgoal = env.episode.subgoals[index]
    expert_length = env.episode.subgoal_expert_length(index)
    agent.reset(agent_task(env, agent, obs))
    follow = getattr(agent, "follow", None)
    for k in prefix:
        action = env.expert_action(k)
        if follow is not None:
            follow(obs, action if privileged_channels(env) else {**action, "mask": None})
        obs, _, _, _, info = env.step(action)
        if not info["last_action_success"]:
            return SubgoalResult(
                env.episode.id, index, subgoal.kind, False, expert_length, 0, prefix_failed=True, repeat_idx=repeat_idx
            )
    env.restart_limits(index)

    def failed_out(info: dict[str, Any]) -> bool:
        return info["fails"] >= env.max_fails

    def done(info: dict[str, Any]) -> bool:
        return info["subgoal_index"] > index

    loop = EpisodeLoop(stops=is_stop, ends=lambda info: failed_out(info) or done(info), max_steps=env.max_steps)
    played = loop.play(env, agent, obs, info)
    # ALFRED breaks on the max_fails-th failure before its tracker check: that step fails the subgoal
    success = not played.stopped and not failed_out(played.info) and done(played.info)
    return SubgoalResult(
        env.episode.id, index, subgoal.kind, success, expert_length, played.steps, repeat_idx=repeat_idx
    )
