"""The ``llm`` agent (agents/skills/llm.py) against a local OpenAI-compatible server on 127.0.0.1 that
serves scripted chat-completion replies: plans, re-planning, the prompt, and every failure kind."""

from __future__ import annotations

import base64
import io
import json
import time
from dataclasses import asdict

import numpy as np
import pytest
from llm_scripted_server import Reply, Script, scripted_server  # noqa: F401  (the fixture "server")
from PIL import Image

from vsgm_bench.agents.base import ChatError, ChatExchange, make_agent
from vsgm_bench.agents.skills.llm import GLOBAL_IDS, SCHEMA_NAME, LlmAgent, parse_plan
from vsgm_bench.agents.skills.scripted import SkillExpertAgent
from vsgm_bench.evaluation.skill import evaluate_skill_episode
from vsgm_bench.tasks.skills.executor import INVALID_FEEDBACK, SUCCESS_FEEDBACK
from vsgm_bench.tasks.skills.names import EB_SKILLS

MODEL = "scripted-model"
RESOLUTION = 300
"""The real episode's head camera (tests/test_skills.py's)."""
TINY_TIMEOUT_S = 0.2
"""The agent's timeout in the timeout test; the server sleeps ``SLOW_REPLY_S`` past it."""
SLOW_REPLY_S = 1.0
IMAGE_SIZE = (6, 8)
"""(height, width) of the synthetic head image."""
EXTRA_SKILLS = ("find a Cabinet_2", "open the Cabinet_2", "close the Cabinet_2")
"""Instance skills after EB's global ones, ids 162-164."""
SKILLS = (*(skill.text for skill in EB_SKILLS), *EXTRA_SKILLS)
GOAL = "Put a chilled apple on the counter."
FAILED = INVALID_FEEDBACK.format(reason="Robot is currently holding Tomato")


def plan_reply(*ids: int) -> Reply:
    plan = [{"action_id": i, "action_name": SKILLS[i] if 0 <= i < len(SKILLS) else "?"} for i in ids]
    reply = {
        "visual_state_description": "a kitchen",
        "reasoning_and_reflection": "scripted",
        "language_plan": "scripted",
        "executable_plan": plan,
    }
    return Reply(json.dumps(reply))


def observation(feedback: str = "", seed: int = 0) -> dict:
    rgb = np.random.default_rng(seed).integers(0, 256, (*IMAGE_SIZE, 3), dtype=np.uint8)
    return {"goal": GOAL, "skills": SKILLS, "feedback": feedback, "rgb": rgb}


def agent_for(server: Script, **kwargs) -> LlmAgent:
    """The agent without retries (the retry tests give their own)."""
    options = {"retries": 0} | kwargs
    return make_agent("llm", base_url=server.url, model=MODEL, api_key_env="VSGM_TEST_LLM_KEY", **options)


def prompt_text(body: dict) -> str:
    content = body["messages"][-1]["content"]
    return content if isinstance(content, str) else next(part["text"] for part in content if part["type"] == "text")


def test_good_plan_runs_in_order_then_replans_on_a_failed_skill(server):
    find_apple, pick_apple, find_counter = GLOBAL_IDS["find a Apple"], GLOBAL_IDS["pick up the Apple"], 39
    server.replies.extend([plan_reply(find_apple, pick_apple, find_counter), plan_reply(163, 5)])
    agent = agent_for(server)
    assert agent.act(observation()) == find_apple
    chat = agent.debug_state().chat
    assert isinstance(chat, ChatExchange)
    assert chat.plan == (find_apple, pick_apple, find_counter) and chat.error is None and chat.retried == ()
    assert json.loads(chat.reply)["executable_plan"][0]["action_id"] == find_apple
    assert agent.act(observation(SUCCESS_FEEDBACK)) == pick_apple
    assert agent.debug_state().chat is None, "the second skill comes from the current plan"
    assert len(server.requests) == 1
    # the pick up failed: the rest of the plan (find a CounterTop) is dropped and the model asked again
    assert agent.act(observation(FAILED)) == 163
    assert len(server.requests) == 2
    prompt = prompt_text(server.requests[1][1])
    assert f"Step 0, action id {find_apple}, find a Apple, env feedback: {SUCCESS_FEEDBACK}" in prompt
    assert f"Step 1, action id {pick_apple}, pick up the Apple, env feedback: {FAILED}" in prompt
    assert "Step 2" not in prompt
    assert agent.debug_state().chat.plan == (163, 5)
    assert agent.act(observation(SUCCESS_FEEDBACK)) == 5


def test_a_plan_that_succeeded_without_ending_the_episode_is_followed_by_a_new_one(server):
    server.replies.extend([plan_reply(22), plan_reply(107)])
    agent = agent_for(server)
    assert agent.act(observation()) == 22
    assert agent.act(observation(SUCCESS_FEEDBACK)) == 107
    assert len(server.requests) == 2
    assert "The action history:" not in prompt_text(server.requests[0][1])
    assert "The action history:" in prompt_text(server.requests[1][1])


def test_the_prompt_lists_the_skills_with_ids_and_sends_the_image(server):
    server.replies.append(plan_reply(22))
    obs = observation()
    agent_for(server).act(obs)
    headers, body = server.requests[0]
    assert body["model"] == MODEL and body["temperature"] == 0
    assert body["response_format"]["json_schema"]["name"] == SCHEMA_NAME
    assert "executable_plan" in body["response_format"]["json_schema"]["schema"]["required"]
    prompt = prompt_text(body)
    assert f"(0 ~ {len(SKILLS) - 1})" in prompt
    assert "\naction id 0: find a Cart, " in prompt
    assert "\naction id 22: find a Apple, " in prompt
    assert f"\naction id 164: {EXTRA_SKILLS[-1]}." in prompt
    assert f"Now the human instruction is: {GOAL}" in prompt
    image = body["messages"][0]["content"][0]
    assert image["type"] == "image_url"
    prefix = "data:image/png;base64,"
    assert image["image_url"]["url"].startswith(prefix)
    png = Image.open(io.BytesIO(base64.b64decode(image["image_url"]["url"][len(prefix) :])))
    np.testing.assert_array_equal(np.asarray(png), obs["rgb"])


def test_the_record_holds_a_placeholder_for_the_image_and_text_only_sends_none(server):
    server.replies.extend([plan_reply(22), plan_reply(22)])
    agent = agent_for(server)
    agent.act(observation())
    chat = agent.debug_state().chat
    recorded = chat.messages[0]["content"][0]["image_url"]["url"]
    assert "base64," not in recorded and f"{IMAGE_SIZE[1]}x{IMAGE_SIZE[0]} pixels" in recorded
    row = json.loads(json.dumps(asdict(chat)))  # as results keep it (vsgm_bench.evaluation.skill.SkillStep.chat)
    assert row["plan"] == [22] and row["error"] is None and "base64," not in json.dumps(row)
    text_only = agent_for(server, images=False, json_schema=False)
    assert "rgb" not in text_only.requirements.channels
    text_only.act(observation())
    body = server.requests[1][1]
    assert "response_format" not in body
    assert isinstance(body["messages"][0]["content"], str)
    assert "visual" not in body["messages"][0]["content"]
    assert "executable_plan: " in body["messages"][0]["content"], "without a schema the fields are spelled out"


def test_a_malformed_reply_is_recorded_and_the_model_asked_again(server):
    server.replies.extend([Reply("I would find the apple first."), plan_reply(22)])
    agent = agent_for(server)
    assert agent.act(observation()) == 22
    chat = agent.debug_state().chat
    assert chat.plan == (22,) and len(chat.retried) == 1
    failed = chat.retried[0]
    assert failed.error == ChatError.MALFORMED_JSON and failed.reply == "I would find the apple first."
    assert failed.plan == ()
    # EB re-prompts with the same history: the two prompts are the same
    assert prompt_text(server.requests[0][1]) == prompt_text(server.requests[1][1])


def test_a_reply_without_an_executable_plan_is_a_missing_plan(server):
    server.replies.extend([Reply(json.dumps({"language_plan": "find the apple"})), plan_reply(22)])
    agent = agent_for(server)
    assert agent.act(observation()) == 22
    assert agent.debug_state().chat.retried[0].error == ChatError.MISSING_PLAN


def test_an_unknown_id_first_is_a_failure_and_later_cuts_the_plan(server):
    server.replies.extend([plan_reply(len(SKILLS)), plan_reply(22, -1, 107)])
    agent = agent_for(server)
    assert agent.act(observation()) == 22
    chat = agent.debug_state().chat
    assert chat.retried[0].error == ChatError.UNKNOWN_ID and chat.retried[0].plan == ()
    assert chat.error == ChatError.UNKNOWN_ID and chat.plan == (22,), "EB cuts the plan before an unknown id"
    server.replies.append(plan_reply(107))
    assert agent.act(observation(SUCCESS_FEEDBACK)) == 107, "107 came after the unknown id: a new plan"


def test_a_timeout_is_recorded_and_the_model_asked_again(server):
    server.replies.extend([Reply(plan_reply(5).content, delay_s=SLOW_REPLY_S), plan_reply(22)])
    agent = agent_for(server, timeout_s=TINY_TIMEOUT_S)
    start = time.monotonic()
    assert agent.act(observation()) == 22
    assert time.monotonic() - start < SLOW_REPLY_S, "the agent waited for the slow reply"
    failed = agent.debug_state().chat.retried[0]
    assert failed.error == ChatError.TIMEOUT and failed.reply is None
    assert TINY_TIMEOUT_S <= failed.seconds < SLOW_REPLY_S


def test_http_errors_end_in_an_empty_plan_after_the_failure_limit(server):
    server.replies.extend([Reply(status=500)] * 3)
    agent = agent_for(server, max_failures=3)
    assert agent.act(observation()) is None
    chat = agent.debug_state().chat
    assert chat.error == ChatError.HTTP_ERROR and chat.reply == "scripted failure"
    assert [failed.error for failed in chat.retried] == [ChatError.HTTP_ERROR] * 2
    assert len(server.requests) == 3


def test_failed_replies_count_with_failed_skills_towards_eb_s_invalid_action_limit(server):
    server.replies.extend([plan_reply(22), Reply("not json"), Reply("not json")])
    agent = agent_for(server, max_invalid_actions=2)
    assert agent.act(observation()) == 22
    # one failed skill and one failed reply make two invalid actions: the agent stops
    assert agent.act(observation(FAILED)) is None
    assert len(server.requests) == 2 and agent.debug_state().chat.error == ChatError.MALFORMED_JSON


def test_an_empty_plan_ends_the_episode_as_eb_s(server):
    server.replies.append(plan_reply())
    agent = agent_for(server)
    assert agent.act(observation()) is None
    chat = agent.debug_state().chat
    assert chat.error is None and chat.plan == () and chat.retried == ()


def test_the_key_comes_from_the_environment_variable(server, monkeypatch):
    server.replies.extend([plan_reply(22), plan_reply(22)])
    monkeypatch.delenv("VSGM_TEST_LLM_KEY", raising=False)
    agent_for(server).act(observation())
    monkeypatch.setenv("VSGM_TEST_LLM_KEY", "sk-scripted")
    agent_for(server).act(observation())
    assert "Authorization" not in server.requests[0][0]
    assert server.requests[1][0]["Authorization"] == "Bearer sk-scripted"


def test_parse_plan_reads_eb_s_schema():
    reply = '```json\n{"executable_plan": [{"action_id": 3, "action_name": "x"}, {"action_id": 1}]}\n```'
    assert parse_plan(reply, 5) == ((3, 1), None)
    assert parse_plan('{"executable_plan": [{"action_id": "3"}]}', 5) == ((), ChatError.MISSING_PLAN)
    assert parse_plan('{"executable_plan": [{"action_id": true}]}', 5) == ((), ChatError.MISSING_PLAN)
    assert parse_plan("[1, 2]", 5) == ((), ChatError.MALFORMED_JSON)
    assert parse_plan('{"executable_plan": [{"action_id": 4}, {"action_id": 5}]}', 5) == ((4,), ChatError.UNKNOWN_ID)


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="base_url and a model"):
        LlmAgent(base_url="", model=MODEL)
    with pytest.raises(ValueError, match="timeout_s must be positive"):
        LlmAgent(base_url="http://127.0.0.1:1/v1", model=MODEL, timeout_s=0)
    with pytest.raises(ValueError, match="the skill level's base set has 5"):
        LlmAgent(base_url="http://127.0.0.1:1/v1", model=MODEL, examples=9)
    with pytest.raises(TypeError):
        LlmAgent(base_url="http://127.0.0.1:1/v1", model=MODEL, colour="blue")


@pytest.mark.slow
def test_the_llm_agent_solves_a_real_episode_with_the_skill_expert_s_plan(server):
    from vsgm_bench.tasks.skills.env import make_skill_env

    env = make_skill_env(split="valid_seen", episode=0, resolution=RESOLUTION)
    try:
        expert = SkillExpertAgent()
        ids: list[int] = []
        expert_result = evaluate_skill_episode(env, _Recorder(expert, ids), 0)
        assert expert_result.success and len(ids) >= 2
        half = len(ids) // 2
        server.replies.extend([plan_reply(*ids[:half]), plan_reply(*ids[half:])])
        agent = agent_for(server, timeout_s=30.0)
        result = evaluate_skill_episode(env, agent, 0)
    finally:
        env.close()
    assert result.success and result.steps == len(ids) and result.invalid_actions == 0
    assert len(server.requests) == 2, "the first plan succeeded without ending the episode: one new plan"
    prompt = prompt_text(server.requests[1][1])
    assert f"Step {half - 1}, action id {ids[half - 1]}" in prompt and f"Step {half}," not in prompt


class _Recorder:
    """Passes the skill expert through, keeping the ids it chose."""

    def __init__(self, agent, ids: list[int]):
        self.agent, self.ids = agent, ids
        self.requirements = agent.requirements

    def reset(self, task):
        self.agent.reset(task)

    def act(self, obs):
        action = self.agent.act(obs)
        if action is not None:
            self.ids.append(action)
        return action

    def debug_state(self):
        return self.agent.debug_state()
