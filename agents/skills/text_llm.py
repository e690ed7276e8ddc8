"""The ``text-llm`` agent: a language model playing ALFWorld's text view (``tasks.skills.text``)
through an OpenAI-compatible server, ReAct-style (``vsgm-bench run --level text --agent llm``).

It follows ReAct's ALFWorld agent (Yao et al., ICLR 2023, arXiv:2210.03629; ``alfworld.ipynb`` of
github.com/ysymyth/ReAct): the prompt opens with "Interact with a household to solve a task.", then
in-context example games, then "Here is the task." and the game so far: the welcome text and every
turn as ``> command`` and its observation, the model's ``think:`` lines answered ``OK.``. ReAct
sends each reply (a thought or a command) to the game; here one reply is one turn: optional
``think:`` lines, then one command, so that every exchange moves the game and a thought is not an
ALFWorld step. The prompt also lists the admissible commands (ALFWorld's ``admissible_commands``,
which ReAct's prompt leaves out), and the examples are this module's, in ReAct's format, in the
text view's grammar (``move O to R``, ``You arrive at R.``).

The client, the settings, the error kinds and the accounting are the skill level's ``llm`` agent's
(``agents.skills.chat``, ``llm.ask_until_usable``): a reply without a command is an unusable
reply (``ChatError.NO_COMMAND``), asked again; a command that is not admissible goes to the game,
which answers "Nothing happens." as ALFWorld does. The text view has no invalid-action limit, so
the agent's own ``max_invalid_actions`` bounds its unusable replies.

Not privileged: it reads only the observation (``goal``, ``text``, ``admissible_commands``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from vsgm_bench.agents.base import (
    ActionLevel,
    AgentDebug,
    AgentRequirements,
    AgentTask,
    ChatError,
    ChatExchange,
    register_agent,
)
from vsgm_bench.agents.skills.chat import ChatClient, ExampleSet, LlmSettings, kept_reply, reply_content
from vsgm_bench.agents.skills.llm import ask_until_usable, failed_exchange

SCHEMA_NAME = "alfworld_command"
"""The response format's name."""
THINK = "think:"
"""ReAct's prefix of a thought (``alfworld.ipynb``); the game answers a thought with ``THOUGHT_ANSWER``."""
THOUGHT_ANSWER = "OK."
COMMAND_PREFIXES = (">", "action:", "command:")
"""Prefixes a model may write before its command, taken off."""
PREAMBLE = "Interact with a household to solve a task. Here are {count} examples."
NO_EXAMPLES_PREAMBLE = "Interact with a household to solve a task."

EXAMPLE_GAMES = (
    """You are in the middle of a room. Looking quickly around you, you see a cabinet 1, a countertop 1, a fridge 1, \
a microwave 1, a sinkbasin 1, and a stoveburner 1.

Your task is to: Put a hot mug in the cabinet.
> think: To solve the task, I need to find a mug, heat it with the microwave, then put it in the cabinet. A mug \
is likely on the countertop or in the cabinet.
OK.
> go to countertop 1
You arrive at countertop 1. On the countertop 1, you see a mug 1, and a spoon 1.
> take mug 1 from countertop 1
You pick up the mug 1 from the countertop 1.
> think: Now I have the mug. Next, I heat it with microwave 1.
OK.
> go to microwave 1
You arrive at microwave 1. The microwave 1 is closed.
> heat mug 1 with microwave 1
You heat the mug 1 using the microwave 1.
> go to cabinet 1
You arrive at cabinet 1. The cabinet 1 is closed.
> open cabinet 1
You open the cabinet 1. The cabinet 1 is open. In it, you see nothing.
> move mug 1 to cabinet 1
You move the mug 1 to the cabinet 1.""",
    """You are in the middle of a room. Looking quickly around you, you see a countertop 1, a drawer 1, a drawer 2, \
a shelf 1, a sinkbasin 1, and a toilet 1.

Your task is to: Put a clean cloth on the shelf.
> think: To solve the task, I need to find a cloth, clean it with the sinkbasin, then put it on the shelf. A \
cloth is likely in a drawer or on the countertop.
OK.
> go to drawer 1
You arrive at drawer 1. The drawer 1 is closed.
> open drawer 1
You open the drawer 1. The drawer 1 is open. In it, you see nothing.
> take cloth 1 from drawer 1
Nothing happens.
> think: Drawer 1 is empty; the cloth must be elsewhere. Next, the countertop.
OK.
> go to countertop 1
You arrive at countertop 1. On the countertop 1, you see a cloth 1, and a soapbar 1.
> take cloth 1 from countertop 1
You pick up the cloth 1 from the countertop 1.
> go to sinkbasin 1
You arrive at sinkbasin 1. On the sinkbasin 1, you see nothing.
> clean cloth 1 with sinkbasin 1
You clean the cloth 1 using the sinkbasin 1.
> go to shelf 1
You arrive at shelf 1. On the shelf 1, you see a vase 1.
> move cloth 1 to shelf 1
You move the cloth 1 to the shelf 1.""",
)
"""This module's in-context games, in ReAct's transcript format (two per prompt, as ReAct's): heat
then put in a closed receptacle; clean after a search that fails once."""

ANSWER_SCHEMA = {
    "type": "object",
    "properties": {
        "thought": {"type": "string", "description": "your reasoning about the game so far and what to do next"},
        "command": {"type": "string", "description": "one of the admissible commands"},
    },
    "required": ["thought", "command"],
}
"""The reply's fields with ``json_schema``: a thought and the command."""


@dataclass(frozen=True)
class Turn:
    """One turn of the game: the model's thought (None without one), its command and the game's answer."""

    thought: str | None
    command: str
    observation: str

    def render(self) -> str:
        thought = f"> {THINK} {self.thought}\n{THOUGHT_ANSWER}\n" if self.thought else ""
        return f"{thought}> {self.command}\n{self.observation}"


def normalise_command(line: str) -> str:
    """A command as the text view reads one: lower case, single spaces, no trailing period."""
    return " ".join(line.lower().split()).rstrip(".")


def parse_turn(reply: str) -> tuple[str | None, str | None, ChatError | None]:
    """The command and the thought of a reply, or why it has no command (``NO_COMMAND``). A JSON
    object's ``command`` and ``thought`` (the ``json_schema`` reply) are read first; otherwise the
    lines: ``think:`` lines are the thought, and the first other line is the command, without a
    leading ``>``, ``Action:`` or ``Command:``. A reasoning model's ``<think>`` block and a code
    fence are taken off first (``chat.reply_content``)."""
    text = reply_content(reply)
    try:
        data = json.loads(text)
    except (ValueError, RecursionError):
        data = None
    if isinstance(data, dict):
        command, thought = data.get("command"), data.get("thought")
        thought = thought if isinstance(thought, str) and thought.strip() else None
        if isinstance(command, str) and normalise_command(command):
            return normalise_command(command), thought, None
        return None, thought, ChatError.NO_COMMAND
    thoughts, command = [], None
    for raw in text.splitlines():
        line = raw.strip()
        for prefix in COMMAND_PREFIXES:
            if line.lower().startswith(prefix):
                line = line[len(prefix) :].strip()
        if line.lower().startswith(THINK):
            thoughts.append(line[len(THINK) :].strip())
        elif line and command is None:
            command = normalise_command(line)
    thought = " ".join(thoughts) or None
    return (command, thought, None) if command else (None, thought, ChatError.NO_COMMAND)


def build_text_prompt(
    welcome: str, turns: list[Turn], admissible: tuple[str, ...], examples: tuple[str, ...], schema: bool
) -> str:
    """The prompt of one turn: ReAct's preamble and example games, the game so far, the admissible
    commands and how to answer (without ``schema``, the reply's format spelled out)."""
    head = PREAMBLE.format(count=len(examples)) if examples else NO_EXAMPLES_PREAMBLE
    shown = "".join(f"\n\n{game}" for game in examples)
    game = "\n".join([welcome, *(turn.render() for turn in turns)])
    answer = (
        "Answer in JSON: a thought about the game so far and what to do next, and the next command."
        if schema
        else f"Answer with the next command on one line; you may write your reasoning before it, on lines that "
        f"begin with '{THINK}'. Write nothing else."
    )
    return (
        f"{head}{shown}\n\nHere is the task.\n{game}\n\n"
        f"Admissible commands: {', '.join(admissible)}.\n{answer} Choose the command from the admissible commands."
    )


@register_agent("text-llm")
class TextLlmAgent:
    """A language model playing ALFWorld's text view, ReAct-style, over an OpenAI-compatible server.

    Made with ``chat.LlmSettings``' keywords, as the skill level's ``llm`` agent is: ``images`` is
    not used (the text view shows none), ``examples`` takes the first N of ``EXAMPLE_GAMES``, and
    ``example_set`` must be the base one. ValueError otherwise.
    """

    requirements = AgentRequirements(frozenset({"goal", "text", "admissible_commands"}), level=ActionLevel.TEXT)

    def __init__(self, **options: Any):
        self.settings = LlmSettings(**options)
        if self.settings.example_set != ExampleSet.BASE:
            raise ValueError(f"the text level's llm agent has one example set, not {self.settings.example_set}")
        if self.settings.examples is not None and self.settings.examples > len(EXAMPLE_GAMES):
            raise ValueError(
                f"{self.settings.examples} in-context examples asked for; the text level has {len(EXAMPLE_GAMES)}"
            )
        self.client = ChatClient(self.settings)
        self.examples = EXAMPLE_GAMES[: self.settings.examples]
        self._start_episode()

    def reset(self, task: AgentTask) -> None:
        self._start_episode()

    def _start_episode(self) -> None:
        self.welcome: str | None = None
        self.turns: list[Turn] = []
        self.pending: tuple[str | None, str] | None = None
        """The thought and command returned last, whose observation the next ``act`` gets."""
        self.failed_replies = 0
        """Exchanges of this episode that gave no command."""
        self.chat: ChatExchange | None = None

    def act(self, obs: dict[str, Any]) -> str | None:
        if self.welcome is None:
            self.welcome = obs["text"]
        elif self.pending is not None:
            self.turns.append(Turn(*self.pending, obs["text"]))
        self.pending = None
        self.chat = None
        if self.failed_replies >= self.settings.max_invalid_actions:
            return None
        exchange, usable = ask_until_usable(lambda: self._exchange(obs), self.settings, lambda: self.failed_replies)
        self.failed_replies += len(exchange.retried) + (not usable)
        self.chat = exchange
        if not usable:
            return None
        command = exchange.plan[0]
        _, thought, _ = parse_turn(exchange.reply)  # the reply's thought, for the game's transcript
        self.pending = (thought, command)
        return command

    def debug_state(self) -> AgentDebug:
        return AgentDebug(chat=self.chat)

    def _exchange(self, obs: dict[str, Any]) -> ChatExchange:
        """One chat completion: the prompt, the reply and the command read from it."""
        schema = self.settings.json_schema
        prompt = build_text_prompt(self.welcome, self.turns, tuple(obs["admissible_commands"]), self.examples, schema)
        message = {"role": "user", "content": prompt}
        response_format = (
            {"type": "json_schema", "json_schema": {"name": SCHEMA_NAME, "schema": ANSWER_SCHEMA}} if schema else None
        )
        completion = self.client.complete([message], response_format)
        if completion.content is None:
            return failed_exchange(
                (message,), completion.error, completion.detail, completion.seconds, completion.attempts
            )
        command, _, error = parse_turn(completion.content)
        plan = () if command is None else (command,)
        return ChatExchange(
            (message,), kept_reply(completion.content), error, completion.seconds, plan, attempts=completion.attempts
        )
