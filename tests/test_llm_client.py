"""The language-model agents' client and settings (agents/skills/chat.py; issue 32, items 1 and 2)
against a scripted server on 127.0.0.1: the pre-flight request (unreachable, unknown model, a
rejected response format), retries with exponential backoff (503 then 200, a slow reply), the
replies of reasoning models and fences, EB's policy on unusable replies, the settings' options
and their accounting in an episode's result."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
import pytest
from llm_scripted_server import REFUSED_FORMAT, Reply, scripted_server  # noqa: F401  (the fixture "server")

from vsgm_bench.agents.base import ActionLevel, AgentRequirements, ChatError, make_agent
from vsgm_bench.agents.skills.chat import ChatClient, ExampleSet, LlmSettings, reply_content
from vsgm_bench.agents.skills.llm import (
    EXAMPLES,
    LONG_HORIZON_EXAMPLES,
    MAX_CONSECUTIVE_FAILURES,
    build_prompt,
    parse_plan,
)
from vsgm_bench.evaluation.skill import SkillEpisodeResult, aggregate_skill_results, evaluate_skill_episode
from vsgm_bench.tasks.skills.env import MAX_INVALID_ACTIONS
from vsgm_bench.tasks.skills.executor import INVALID_FEEDBACK, SUCCESS_FEEDBACK
from vsgm_bench.tasks.skills.names import EB_SKILLS

SKILLS = tuple(skill.text for skill in EB_SKILLS)
TINY_BACKOFF_S = 0.01
TINY_TIMEOUT_S = 0.2
SLOW_REPLY_S = 0.6
UNREACHABLE = "http://127.0.0.1:9/v1"
"""The discard port: nothing listens there."""


def plan(*ids: int) -> str:
    steps = [{"action_id": i, "action_name": SKILLS[i]} for i in ids]
    return json.dumps({"reasoning_and_reflection": "scripted", "language_plan": "scripted", "executable_plan": steps})


def observation(feedback: str = "") -> dict:
    return {"goal": "Put an apple away.", "skills": SKILLS, "feedback": feedback, "rgb": np.zeros((4, 4, 3), np.uint8)}


def settings_for(server, **kwargs) -> LlmSettings:
    return LlmSettings(**({"base_url": server.url, "model": "m", "backoff_s": TINY_BACKOFF_S} | kwargs))


def agent_for(server, **kwargs):
    return make_agent("llm", **settings_for(server, images=False, **kwargs).options())


def test_preflight_names_the_url_of_an_unreachable_server():
    problem = ChatClient(LlmSettings(base_url=UNREACHABLE, model="m", retries=1, backoff_s=TINY_BACKOFF_S)).preflight()
    assert problem.startswith(f"the llm server at {UNREACHABLE}/chat/completions is unreachable (after 2 requests)")
    assert "\n" not in problem


def test_preflight_quotes_the_server_s_answer_for_an_unknown_model(server):
    server.replies.append(Reply(status=404, body=b'{"error": {"message": "model \'nope\' not found"}}'))
    problem = ChatClient(settings_for(server, model="nope")).preflight()
    assert f"the llm server at {server.url}/chat/completions answered HTTP 404 for model 'nope'" in problem
    assert "model 'nope' not found" in problem and "--llm-model 'nope'" in problem
    assert len(server.requests) == 1, "a 404 is not retried"


def test_preflight_passes_on_a_completion_and_sends_the_response_format(server):
    server.replies.append(Reply('{"answer": "OK"}'))
    assert ChatClient(settings_for(server)).preflight() is None
    assert server.requests[0][1]["response_format"]["type"] == "json_schema"


def test_a_server_that_rejects_response_format_is_told_apart_and_runs_without_it(server):
    server.refuse_response_format = True
    problem = ChatClient(settings_for(server)).preflight()
    assert "answered HTTP 400" in problem and REFUSED_FORMAT.decode()[:40] in problem
    assert problem.endswith("run with --no-llm-json-schema")
    server.replies.extend([Reply("OK"), Reply(plan(22))])
    assert ChatClient(settings_for(server, json_schema=False)).preflight() is None
    agent = agent_for(server, json_schema=False)
    assert agent.act(observation()) == 22
    body = server.requests[-1][1]
    assert "response_format" not in body and "executable_plan: " in body["messages"][0]["content"]


def test_503_then_200_is_retried_with_exponential_backoff(server):
    server.replies.extend([Reply(status=503), Reply(status=503), Reply(plan(22))])
    waits: list[float] = []
    client = ChatClient(settings_for(server, retries=3, backoff_s=0.5), sleep=waits.append)
    completion = client.complete([{"role": "user", "content": "plan"}], None)
    assert completion.error is None and json.loads(completion.content)["executable_plan"][0]["action_id"] == 22
    assert completion.attempts == 3 and waits == [0.5, 1.0]


def test_retries_stop_at_their_bound_and_the_exchange_records_them(server):
    server.replies.extend([Reply(status=429)] * 3)
    agent = agent_for(server, retries=2, max_failures=1)
    assert agent.act(observation()) is None
    chat = agent.debug_state().chat
    assert chat.error == ChatError.HTTP_ERROR and chat.attempts == 3 and not chat.usable
    assert len(server.requests) == 3


def test_a_slow_reply_times_out_and_the_retry_gets_the_next(server):
    server.replies.extend([Reply(plan(5), delay_s=SLOW_REPLY_S), Reply(plan(22))])
    agent = agent_for(server, timeout_s=TINY_TIMEOUT_S, retries=1)
    assert agent.act(observation()) == 22
    chat = agent.debug_state().chat
    assert chat.usable and chat.attempts == 2 and chat.retried == ()


@pytest.mark.parametrize(
    ("reply", "ids"),
    [
        ("```json\n" + plan(22, 107) + "\n```", (22, 107)),
        ("Here is my plan:\n```\n" + plan(22) + "\n```\nGood luck.", (22,)),
        ("<think>The apple is on the table.\nI find it first.</think>\n" + plan(22), (22,)),
        ("<think>" + "thinking " * 50, ()),
        ("", ()),
    ],
    ids=["fenced", "fenced-in-prose", "think-prefix", "think-cut-off", "empty"],
)
def test_replies_of_reasoning_models_and_fences_are_read(reply, ids):
    got, error = parse_plan(reply, len(SKILLS))
    assert got == ids
    assert (error is None) == bool(ids), "an unterminated <think> or an empty content is malformed"
    assert reply_content("  plain  ") == "plain"


def test_eb_s_policy_asks_again_until_the_invalid_limit_and_the_old_bound_is_an_option(server):
    server.replies.extend([Reply("not json")] * (MAX_INVALID_ACTIONS + MAX_CONSECUTIVE_FAILURES))
    agent = agent_for(server)
    assert agent.act(observation()) is None
    chat = agent.debug_state().chat
    assert len(chat.retried) + 1 == MAX_INVALID_ACTIONS == agent.failed_replies == len(server.requests)
    bounded = agent_for(server, max_failures=MAX_CONSECUTIVE_FAILURES)
    assert bounded.act(observation()) is None
    assert bounded.failed_replies == MAX_CONSECUTIVE_FAILURES
    assert len(server.requests) == MAX_INVALID_ACTIONS + MAX_CONSECUTIVE_FAILURES


def test_the_settings_reach_the_request_and_the_prompt(server):
    server.replies.append(Reply(plan(22)))
    agent = agent_for(server, max_tokens=77, temperature=0.5, examples=2)
    agent.act(observation())
    body = server.requests[0][1]
    assert body["max_tokens"] == 77 and body["temperature"] == 0.5
    prompt = body["messages"][0]["content"]
    assert "Task Execution Example 1" in prompt and "Task Execution Example 2" not in prompt
    long = build_prompt("g", SKILLS, [], False, True, LONG_HORIZON_EXAMPLES)
    assert LONG_HORIZON_EXAMPLES[0].instruction in long and EXAMPLES[0].instruction not in long
    assert "Task Execution Example" not in build_prompt("g", SKILLS, [], False, True, ())


def test_options_keep_what_differs_from_the_defaults_and_give_the_settings_back():
    settings = LlmSettings(base_url=UNREACHABLE, model="m", images=False, example_set="long_horizon", examples=1)
    options = settings.options()
    assert options == {
        "base_url": UNREACHABLE,
        "model": "m",
        "images": False,
        "examples": 1,
        "example_set": "long_horizon",
    }
    assert json.loads(json.dumps(options)) == options and LlmSettings(**options) == settings
    assert settings.example_set is ExampleSet.LONG_HORIZON
    with pytest.raises(ValueError, match="temperature must be in \\[0, 2\\], got 3; retries must be at least 0"):
        LlmSettings(base_url=UNREACHABLE, model="m", temperature=3, retries=-1)


@dataclass
class _Episode:
    id: str = "scripted-episode"
    expert_length: int = 20
    params: object = field(default_factory=lambda: type("Params", (), {"task_type": "pick_and_place_simple"})())


class _SkillEnvStandIn:
    """The skill env's interface as the episode loop reads it: every skill fails until ``solves`` is
    chosen, which meets the one goal condition."""

    observation_space = SimpleNamespace(spaces=dict.fromkeys(observation()))

    def __init__(self, solves: int):
        self.solves, self.episode = solves, _Episode()

    def reset(self, seed=None, options=None):
        self.steps = self.invalid = 0
        return observation(), self._info(False, "")

    def _info(self, success: bool, feedback: str) -> dict:
        return {
            "low_level_steps": self.steps,
            "goal_conditions": (int(success), 1),
            "success": success,
            "skill_steps": self.steps,
            "invalid_actions": self.invalid,
            "skill": None,
            "feedback": feedback,
            "last_skill_success": success,
        }

    def step(self, skill: int):
        self.steps += 1
        success = skill == self.solves
        self.invalid += not success
        feedback = SUCCESS_FEEDBACK if success else INVALID_FEEDBACK.format(reason="scripted")
        info = self._info(success, feedback) | {"skill": SKILLS[skill]}
        return observation(feedback), float(success), success, False, info


def test_an_episode_counts_planner_steps_errors_and_invalid_actions_as_eb(server):
    server.replies.extend([Reply("no plan"), Reply(plan(5)), Reply(""), Reply(plan(22))])
    agent = agent_for(server)
    result = evaluate_skill_episode(_SkillEnvStandIn(solves=22), agent, 0)
    assert result.success and result.steps == 2
    assert result.planner_steps == 4 and result.planner_output_errors == 2
    assert result.invalid_actions == 1 + 2, "the failed skill and the two unusable replies (EB's -1s)"
    row = SkillEpisodeResult.from_dict(json.loads(json.dumps(result.to_dict())))
    assert (row.planner_steps, row.planner_output_errors, row.invalid_actions) == (4, 2, 3)
    assert [step["error"] for step in (*row.trace[0].chat["retried"], row.trace[0].chat)] == ["malformed_json", None]
    table = aggregate_skill_results([result])["all"]
    assert table["planner_steps"] == 4 and table["planner_output_errors"] == 2 and table["planner_error_rate"] == 0.5


def test_an_agent_without_a_model_has_no_planner_figures():
    requirements = AgentRequirements(frozenset({"skills"}), level=ActionLevel.SKILL)
    agent = type("Fixed", (), {"requirements": requirements, "reset": lambda self, task: None})()
    agent.act = lambda obs: 22
    agent.debug_state = lambda: make_agent("skill-random").debug_state()
    result = evaluate_skill_episode(_SkillEnvStandIn(solves=22), agent, 0)
    assert (result.planner_steps, result.planner_output_errors, result.invalid_actions) == (0, 0, 0)
    assert aggregate_skill_results([result])["all"]["planner_error_rate"] == 0.0
