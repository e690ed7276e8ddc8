"""The text-level language-model agent ``text-llm`` (agents/skills/text_llm.py; issue 32, item 3)
against a scripted server on 127.0.0.1: the ReAct-style prompt (examples, the game so far, the
admissible commands), the reply's command and thought, the error accounting shared with the skill
level; slow: it solves a real episode when the server answers the text expert's commands, and fails
cleanly when it answers nonsense."""

from __future__ import annotations

import json

import pytest
from llm_scripted_server import Reply, scripted_server  # noqa: F401  (the fixture "server")

from vsgm_bench.agents.base import ActionLevel, ChatError, make_agent
from vsgm_bench.agents.skills.text_llm import EXAMPLE_GAMES, SCHEMA_NAME, THOUGHT_ANSWER, parse_turn
from vsgm_bench.evaluation.skill import evaluate_skill_episode
from vsgm_bench.tasks.skills.text import MAX_TEXT_STEPS, NOTHING_HAPPENS

WELCOME = "-= Welcome to TextWorld, ALFRED! =-\n\nYou are in the middle of a room.\n\nYour task is to: Cool a mug."
ADMISSIBLE = ("go to cabinet 1", "go to fridge 1", "inventory", "look")
EPISODE = 0
"""valid_seen's first listed episode."""


def observation(text: str = WELCOME) -> dict:
    return {"goal": "Cool a mug.", "text": text, "admissible_commands": ADMISSIBLE}


def agent_for(server, **kwargs):
    options = {"base_url": server.url, "model": "m", "retries": 0, "json_schema": False} | kwargs
    return make_agent("text-llm", **options)


def prompt_of(server, request: int = -1) -> str:
    return server.requests[request][1]["messages"][0]["content"]


def test_the_prompt_is_react_s_with_the_game_so_far_and_the_admissible_commands(server):
    server.replies.extend([Reply("think: The mug may be in the fridge.\ngo to fridge 1"), Reply("> Look.")])
    agent = agent_for(server)
    assert agent.requirements.level == ActionLevel.TEXT and "rgb" not in agent.requirements.channels
    assert agent.act(observation()) == "go to fridge 1"
    first = prompt_of(server)
    assert first.startswith(f"Interact with a household to solve a task. Here are {len(EXAMPLE_GAMES)} examples.")
    assert all(game in first for game in EXAMPLE_GAMES)
    assert f"Here is the task.\n{WELCOME}\n\nAdmissible commands: {', '.join(ADMISSIBLE)}." in first
    assert "response_format" not in server.requests[0][1] and "begin with 'think:'" in first
    assert agent.act(observation("You arrive at fridge 1. The fridge 1 is closed.")) == "look"
    second = prompt_of(server)
    turn = (
        f"> think: The mug may be in the fridge.\n{THOUGHT_ANSWER}\n> go to fridge 1\n"
        "You arrive at fridge 1. The fridge 1 is closed."
    )
    assert f"{WELCOME}\n{turn}\n\nAdmissible commands" in second


def test_with_the_schema_the_reply_is_json_and_examples_can_be_fewer(server):
    server.replies.append(Reply(json.dumps({"thought": "check the fridge", "command": "Go to fridge 1."})))
    agent = agent_for(server, json_schema=True, examples=1)
    assert agent.act(observation()) == "go to fridge 1"
    body = server.requests[0][1]
    assert body["response_format"]["json_schema"]["name"] == SCHEMA_NAME
    assert "Here are 1 examples." in prompt_of(server) and EXAMPLE_GAMES[1] not in prompt_of(server)
    with pytest.raises(ValueError, match="the text level has 2"):
        agent_for(server, examples=3)
    with pytest.raises(ValueError, match="one example set"):
        agent_for(server, example_set="long_horizon")


@pytest.mark.parametrize(
    ("reply", "command", "thought"),
    [
        ("think: a\nthink: b\n> take mug 1 from cabinet 1", "take mug 1 from cabinet 1", "a b"),
        ("<think>private</think>Action: open fridge 1", "open fridge 1", None),
        ("```\ngo to cabinet 1\n```", "go to cabinet 1", None),
        ('{"thought": "t", "command": "  LOOK "}', "look", "t"),
    ],
    ids=["react-thoughts", "think-block", "fenced", "json"],
)
def test_a_reply_s_command_and_thought_are_read(reply, command, thought):
    assert parse_turn(reply) == (command, thought, None)


def test_a_reply_without_a_command_is_unusable_and_asked_again_within_the_limit(server):
    server.replies.extend([Reply("think: I am not sure yet."), Reply(""), Reply("inventory")])
    agent = agent_for(server)
    assert agent.act(observation()) == "inventory"
    chat = agent.debug_state().chat
    assert [exchange.error for exchange in chat.retried] == [ChatError.NO_COMMAND, ChatError.NO_COMMAND]
    assert chat.usable and agent.failed_replies == 2
    server.replies.extend([Reply("")] * 3)
    limited = agent_for(server, max_invalid_actions=3)
    assert limited.act(observation()) is None
    assert limited.failed_replies == 3 and not limited.debug_state().chat.usable


class _Recorder:
    """Passes the text expert through, keeping its commands."""

    def __init__(self, agent, commands: list[str]):
        self.agent, self.commands, self.requirements = agent, commands, agent.requirements

    def reset(self, task):
        self.agent.reset(task)

    def act(self, obs):
        command = self.agent.act(obs)
        if command is not None:
            self.commands.append(command)
        return command

    def debug_state(self):
        return self.agent.debug_state()


@pytest.mark.slow
def test_it_solves_a_real_episode_with_the_expert_s_commands_and_fails_cleanly_on_nonsense(server):
    from vsgm_bench.tasks.skills.text import make_text_env

    env = make_text_env(split="valid_seen", episode=EPISODE)
    try:
        commands: list[str] = []
        expert = evaluate_skill_episode(env, _Recorder(make_agent("text-expert"), commands), EPISODE, level="text")
        assert expert.success and commands
        server.replies.extend(Reply(f"think: step {i} of the plan.\n{command}") for i, command in enumerate(commands))
        solved = evaluate_skill_episode(env, agent_for(server), EPISODE, level=ActionLevel.TEXT)
        assert solved.success and solved.steps == len(commands) and solved.invalid_actions == 0
        assert (solved.planner_steps, solved.planner_output_errors) == (len(commands), 0)
        assert f"> think: step 0 of the plan.\n{THOUGHT_ANSWER}\n> {commands[0]}" in prompt_of(server)
        server.replies.extend([Reply("banana"), Reply("")] * MAX_TEXT_STEPS)
        nonsense = evaluate_skill_episode(env, agent_for(server), EPISODE, level=ActionLevel.TEXT)
    finally:
        env.close()
    assert not nonsense.success and nonsense.progress < 1
    replies = [step.chat for step in nonsense.trace if step.chat is not None]
    assert all(step.feedback == NOTHING_HAPPENS for step in nonsense.trace if step.skill == "banana")
    assert nonsense.planner_output_errors == sum(len(chat["retried"]) + (chat["error"] is not None) for chat in replies)
    assert nonsense.invalid_actions == nonsense.steps + nonsense.planner_output_errors
    assert nonsense.steps == MAX_TEXT_STEPS or nonsense.empty_plan
