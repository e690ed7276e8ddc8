"""The ``llm`` agent: a language-model planner of the skill level over an OpenAI-compatible API.

It follows EmbodiedBench's EB-ALFRED planner (commit ``b24793607b7c5f1f236dad6d9c3f3c94d0bd4b04``):
``embodiedbench/planner/vlm_planner.py`` ``VLMPlanner`` for the prompt (``process_prompt``: the skill
rules, the numbered skill list, in-context examples, the instruction and, after the first plan, the
history of skills with the env's feedback; ``get_message``: one user message, the head image ahead of
the text) and for reading the reply (``json_to_action``: JSON with an ``executable_plan`` of
``{action_id, action_name}``, cut before its first unknown id), and
``embodiedbench/evaluator/eb_alfred_evaluator.py`` ``EB_AlfredEvaluator.evaluate`` for running it:
the plan's skills in order until one fails, then a new plan with the history; a new plan too when
every skill succeeded and the episode goes on; after an unusable reply the same prompt again,
each one an invalid action, until the episode's 10 (``ask_until_usable``). The reply schema is EB's
(``planner/planner_utils.py`` ``ActionPlan_1``; ``planner/remote_model.py`` sends it as a
``json_schema`` response format). The prompt's wording and the examples are this module's, in EB's
structure, with a set for long chains (``LONG_HORIZON_EXAMPLES``) in place of EB's
``alfred_long_horizon_examples.json``; their ids are looked up in EB's global skills
(``tasks.skills.names.EB_SKILLS``), which every episode's list begins with. The client, its
settings and its retries are ``agents.skills.chat``'s, shared with the text level's ``text-llm``.

Not privileged: it reads only the observation (``goal``, ``skills``, ``feedback``, ``rgb``).
"""

from __future__ import annotations

import base64
import io
import json
from collections import deque
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from PIL import Image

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
from vsgm_bench.tasks.skills.executor import SUCCESS_FEEDBACK
from vsgm_bench.tasks.skills.names import EB_SKILLS

MAX_CONSECUTIVE_FAILURES = 3
"""The bound of ``--llm-max-failures`` that the agent had before EB's policy became the default:
unusable replies in a row after which it gives up."""
MAX_PLAN_ACTIONS = 20
"""The plan length the prompt asks for (EB's guideline 1 and schema; EB's code enforces none)."""
SCHEMA_NAME = "embodied_planning"
"""The response format's name (EB's ``remote_model.py``)."""
IMAGE_PLACEHOLDER = "<image/png as a base64 data URL: {chars} characters, {width}x{height} pixels>"
"""What a recorded prompt holds in place of an image."""
CODE_FENCE = "```"

SKILL_RULES = """\
## Skills and when they are valid
• Find: go to the object or receptacle the skill names. Valid whenever that object is in the scene.
• Pick up: take the named object. Valid only close to the object, with an empty hand, and when the \
object is not inside a closed receptacle.
• Put down: place the object in hand into or onto the receptacle found last. Valid only while \
holding an object.
• Drop: let go of the object in hand onto a nearby surface. Unlike Put down, it does not choose the \
receptacle.
• Open: open the named receptacle. Valid only when it is closed and the robot is close to it.
• Close: close the named receptacle. Valid only when it is open and the robot is close to it.
• Turn on: switch the named object on. Valid only when it is off and the robot is close to it.
• Turn off: switch the named object off. Valid only when it is on and the robot is close to it.
• Slice: cut the named object. Valid only for a sliceable object close to the robot, with a knife \
in hand."""
GUIDELINES = f"""\
## Guidelines
1. **Plan**: never answer with an empty plan. A plan has at most {MAX_PLAN_ACTIONS} actions.
2. **Find first**: find an object with a 'find' action before acting on it.
3. **Ids and names**: every action id must be the id of the action name next to it. To place an \
object in a receptacle, use 'put down', not 'drop'.
4. **No loops**: do not repeat an action or a sequence of actions that did not succeed; change the \
plan instead.
5. **Instances**: objects of one type are told apart by a number after the name, e.g. Cabinet_2, \
Cabinet_3. Try another instance when one does not hold what you look for.
6. **Feedback**: use the action history and the environment's feedback. When the last action was \
invalid, find out why (a rule not met, a step left out) and change the plan accordingly."""
FIELDS = {
    "visual_state_description": "a description of the current state seen in the image",
    "reasoning_and_reflection": (
        "a summary of the interaction history and the environment's feedback, and why the last "
        "action or plan failed or did not finish the task"
    ),
    "language_plan": "the plan in words: each step's number and action name",
    "executable_plan": (
        f"the plan's actions, each as {{'action_id': int, 'action_name': str}}; not empty, at most {MAX_PLAN_ACTIONS}"
    ),
}
"""The reply's fields and their purpose (EB's ``ActionPlan_1``; without an image, no visual state)."""


GLOBAL_IDS = {skill.text: index for index, skill in enumerate(EB_SKILLS)}
"""The id of each EB global skill, the same in every episode's list."""


@dataclass(frozen=True)
class Example:
    """An in-context example: an instruction and its plan (EB's ``alfred_examples.json`` entries)."""

    instruction: str
    language_plan: str
    skills: tuple[str, ...]
    """The plan's skill texts, all EB global skills (their ids are every episode's)."""

    def __post_init__(self):
        unknown = [text for text in self.skills if text not in GLOBAL_IDS]
        if unknown:
            raise ValueError(f"example skills {unknown} are not EB global skills (tasks.skills.names.EB_SKILLS)")

    def render(self) -> str:
        """The example as the prompt shows it: its output is a reply in the schema, one action a line."""
        steps = ",\n".join(json.dumps({"action_id": GLOBAL_IDS[text], "action_name": text}) for text in self.skills)
        output = f'{{"language_plan": {json.dumps(self.language_plan)}, "executable_plan": [\n{steps}\n]}}'
        return f"Human instruction: {self.instruction}\nOutput: {output}"


EXAMPLES = (
    Example(
        "Look at the alarm clock under the desk lamp.",
        "Find the alarm clock and pick it up, then find the desk lamp and turn it on.",
        ("find a AlarmClock", "pick up the AlarmClock", "find a DeskLamp", "turn on the DeskLamp"),
    ),
    Example(
        "Put a pen in a mug and set the mug on the desk.",
        "Find the pen and pick it up, find a mug and put the pen in it, pick the mug up, find the desk "
        "and put the mug down on it.",
        (
            "find a Pen",
            "pick up the Pen",
            "find a Mug",
            "put down the object in hand",
            "pick up the Mug",
            "find a Desk",
            "put down the object in hand",
        ),
    ),
    Example(
        "Rinse a cloth and leave it in the bathtub.",
        "Find the cloth and pick it up, put it in the sink, run the faucet and turn it off, pick the "
        "clean cloth up again, find the bathtub and put the cloth down in it.",
        (
            "find a Cloth",
            "pick up the Cloth",
            "find a Sink",
            "put down the object in hand",
            "find a Faucet",
            "turn on the Faucet",
            "turn off the Faucet",
            "find a Cloth",
            "pick up the Cloth",
            "find a Bathtub",
            "put down the object in hand",
        ),
    ),
    Example(
        "Put a warm potato on the counter.",
        "Find the potato and pick it up, find the microwave, open it, put the potato in, close it, "
        "turn it on and off, open it, take the potato, close the microwave, find the counter and put "
        "the potato down.",
        (
            "find a Potato",
            "pick up the Potato",
            "find a Microwave",
            "open the Microwave",
            "put down the object in hand",
            "close the Microwave",
            "turn on the Microwave",
            "turn off the Microwave",
            "open the Microwave",
            "find a Potato",
            "pick up the Potato",
            "close the Microwave",
            "find a CounterTop",
            "put down the object in hand",
        ),
    ),
    Example(
        "Chill a tomato slice in the fridge.",
        "Find a knife and pick it up, find the tomato and slice it, put the knife down on the counter, "
        "pick up a tomato slice, find the fridge, open it, put the slice in and close the fridge.",
        (
            "find a Knife",
            "pick up the Knife",
            "find a Tomato",
            "slice the Tomato",
            "find a CounterTop",
            "put down the object in hand",
            "find a Tomato",
            "pick up the Tomato",
            "find a Fridge",
            "open the Fridge",
            "put down the object in hand",
            "close the Fridge",
        ),
    ),
)
"""This module's in-context examples: look at, movable receptacle, clean, heat, slice then cool."""

LONG_HORIZON_EXAMPLES = (
    Example(
        "Put a warm slice of apple on the counter.",
        "Find a knife and pick it up, find the apple and slice it, put the knife down on the counter, pick "
        "up an apple slice, find the microwave, open it, put the slice in, close it, turn it on and off, "
        "open it, take the slice, close the microwave, find the counter and put the slice down.",
        (
            "find a Knife",
            "pick up the Knife",
            "find a Apple",
            "slice the Apple",
            "find a CounterTop",
            "put down the object in hand",
            "find a Apple",
            "pick up the Apple",
            "find a Microwave",
            "open the Microwave",
            "put down the object in hand",
            "close the Microwave",
            "turn on the Microwave",
            "turn off the Microwave",
            "open the Microwave",
            "find a Apple",
            "pick up the Apple",
            "close the Microwave",
            "find a CounterTop",
            "put down the object in hand",
        ),
    ),
    Example(
        "Chill a slice of bread and put it on the dining table.",
        "Find a knife and pick it up, find the bread and slice it, put the knife down on the counter, pick "
        "up a bread slice, find the fridge, open it, put the slice in and close it, open it again, take the "
        "cold slice, close the fridge, find the dining table and put the slice down.",
        (
            "find a Knife",
            "pick up the Knife",
            "find a Bread",
            "slice the Bread",
            "find a CounterTop",
            "put down the object in hand",
            "find a Bread",
            "pick up the Bread",
            "find a Fridge",
            "open the Fridge",
            "put down the object in hand",
            "close the Fridge",
            "open the Fridge",
            "find a Bread",
            "pick up the Bread",
            "close the Fridge",
            "find a DiningTable",
            "put down the object in hand",
        ),
    ),
    Example(
        "Put two slices of tomato in the fridge.",
        "Find a knife and pick it up, find the tomato and slice it, put the knife down on the counter, pick "
        "up a tomato slice, find the fridge, open it, put the slice in, close it, then find another tomato "
        "slice, pick it up, find the fridge, open it, put the second slice in and close the fridge.",
        (
            "find a Knife",
            "pick up the Knife",
            "find a Tomato",
            "slice the Tomato",
            "find a CounterTop",
            "put down the object in hand",
            "find a Tomato",
            "pick up the Tomato",
            "find a Fridge",
            "open the Fridge",
            "put down the object in hand",
            "close the Fridge",
            "find a Tomato",
            "pick up the Tomato",
            "find a Fridge",
            "open the Fridge",
            "put down the object in hand",
            "close the Fridge",
        ),
    ),
)
"""The examples for long chains (EB's ``alfred_long_horizon_examples.json`` for its ``long_horizon``
subset: sliced heat, cool and pick-two trials): 18-20 skills each, as many as those episodes need."""

EXAMPLE_SETS = {ExampleSet.BASE: EXAMPLES, ExampleSet.LONG_HORIZON: LONG_HORIZON_EXAMPLES}


def example_set(settings: LlmSettings) -> tuple[Example, ...]:
    """The examples the settings show: the first ``examples`` of ``example_set`` (all when None);
    ValueError when the set has fewer."""
    chosen = EXAMPLE_SETS[settings.example_set]
    if settings.examples is not None and settings.examples > len(chosen):
        raise ValueError(
            f"{settings.examples} in-context examples asked for; the skill level's {settings.example_set} set has "
            f"{len(chosen)}"
        )
    return chosen[: settings.examples]


@dataclass(frozen=True)
class HistoryStep:
    """A skill the agent ran and the env's feedback on it (EB's ``episode_act_feedback`` entry)."""

    skill_id: int
    skill: str
    feedback: str

    @property
    def failed(self) -> bool:
        return self.feedback != SUCCESS_FEEDBACK


def skill_list_text(skills: tuple[str, ...]) -> str:
    """The numbered skills as EB lists them (``get_availabel_action_prompt``)."""
    return ", ".join(f"\naction id {index}: {skill}" for index, skill in enumerate(skills))


def build_prompt(
    goal: str,
    skills: tuple[str, ...],
    history: list[HistoryStep],
    images: bool,
    schema: bool,
    examples: tuple[Example, ...] = EXAMPLES,
) -> str:
    """The prompt text of one planning call (EB's ``process_prompt`` without chat history): the skill
    rules, the skill list, the examples, the guidelines and the instruction, then the history of
    skills and feedback once there is one, and the request for a JSON plan. Without ``schema`` (the
    server gets no response format) the reply's fields are spelled out, as EB does for models
    without schema support (``planner_utils.py`` ``template``)."""
    last = len(skills) - 1
    instruction = goal.rstrip(".")
    shown = "\n\n".join(f"## Task Execution Example {i}: \n {example.render()}" for i, example in enumerate(examples))
    parts = [
        "## You are a robot in a home. Given a human instruction, accomplish it with the actions below.",
        SKILL_RULES,
        f"## The available action id (0 ~ {last}) and action names are: {skill_list_text(skills)}.",
        *([shown] if shown else []),
        GUIDELINES,
        f"## Now the human instruction is: {instruction}.",
    ]
    seen = "describe the current visual state from the image, " if images else ""
    if not history:
        ask = f" Answer in JSON: {seen}give your reasoning and your plan, and end with the executable plan"
        prompt = "\n\n".join(parts) + ask
    else:
        steps = "".join(
            f"\nStep {i}, action id {step.skill_id}, {step.skill}, env feedback: {step.feedback}"
            for i, step in enumerate(history)
        )
        image = " and the current image" if images else ""
        prompt = "\n\n".join(parts) + "\n\n The action history:" + steps
        prompt += (
            f"\n\n Considering the action history{image}, to achieve the human instruction '{instruction}', "
            f"answer in JSON: {seen}summarize the history and the environment's feedback, reason why the last "
            "action or plan failed or did not finish the task, and give a new plan from the current state, "
            "ending with the executable plan"
        )
    prompt += f" of action ids (0 ~ {last}) from the available actions."
    if not schema:
        fields = {key: text for key, text in FIELDS.items() if images or key != "visual_state_description"}
        prompt += "\n\nThe JSON object has these fields:" + "".join(
            f"\n- {key}: {text}" for key, text in fields.items()
        )
        prompt += f"\nOutput only the JSON object, with no other text and no {CODE_FENCE}json fence."
    return prompt


def plan_schema(images: bool) -> dict[str, Any]:
    """The reply's JSON schema (EB's ``ActionPlan_1``; ``ActionPlan_1_lang`` without an image)."""
    step = {
        "type": "object",
        "properties": {"action_id": {"type": "integer"}, "action_name": {"type": "string"}},
        "required": ["action_id", "action_name"],
    }
    properties: dict[str, Any] = {
        key: {"type": "string", "description": text}
        for key, text in FIELDS.items()
        if key != "executable_plan" and (images or key != "visual_state_description")
    }
    properties["executable_plan"] = {"type": "array", "items": step, "description": FIELDS["executable_plan"]}
    return {"type": "object", "properties": properties, "required": list(properties)}


def parse_plan(reply: str, skill_count: int) -> tuple[tuple[int, ...], ChatError | None]:
    """The skill ids of a reply and why it gave none (EB's ``json_to_action``). An id outside
    ``[0, skill_count)`` cuts the plan before it (``UNKNOWN_ID``, no ids left when it is the first);
    an empty ``executable_plan`` is the model's empty plan (no ids, no error). Unlike EB, the JSON is
    read after a reasoning model's ``<think>`` block and inside a Markdown code fence
    (``chat.reply_content``). Whatever the text, the result is a plan or an error, never an
    exception (an id of thousands of digits, nesting beyond the recursion limit: ``MALFORMED_JSON``)."""
    try:
        data = json.loads(reply_content(reply))
    except (ValueError, RecursionError):  # not JSON, an integer beyond Python's digit limit, too deep
        return (), ChatError.MALFORMED_JSON
    if not isinstance(data, dict):
        return (), ChatError.MALFORMED_JSON
    steps = data.get("executable_plan")
    if not isinstance(steps, list) or not all(
        isinstance(step, dict) and type(step.get("action_id")) is int for step in steps
    ):
        return (), ChatError.MISSING_PLAN
    ids = [step["action_id"] for step in steps]
    for position, skill_id in enumerate(ids):
        if not 0 <= skill_id < skill_count:
            return tuple(ids[:position]), ChatError.UNKNOWN_ID
    return tuple(ids), None


def png_data_url(rgb: np.ndarray) -> str:
    """An (H, W, 3) uint8 image as a base64 PNG data URL (EB's ``local_image_to_data_url``)."""
    buffer = io.BytesIO()
    Image.fromarray(rgb).save(buffer, format="PNG")
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode("ascii")


def failed_exchange(
    record: tuple[dict[str, Any], ...], error: ChatError, text: str | None, seconds: float, attempts: int
) -> ChatExchange:
    """An exchange that gave nothing to run, its text (the reply, the server's body) kept capped."""
    return ChatExchange(record, None if text is None else kept_reply(text), error, seconds, (), attempts=attempts)


def ask_until_usable(exchange, settings: LlmSettings, invalid_so_far) -> tuple[ChatExchange, bool]:
    """EB's re-prompting after an unusable reply (its evaluator calls the planner again after a
    ``-1``, counting it as an invalid action): ``exchange()`` until one is usable, at most
    ``settings.max_failures`` unusable ones in a row (no bound when None) and while
    ``invalid_so_far()`` plus this call's unusable replies stay under ``max_invalid_actions``.
    Returns the last exchange, the earlier unusable ones in its ``retried``, and whether it is usable."""
    failed: list[ChatExchange] = []
    while True:
        last = exchange()
        if last.usable:
            return replace(last, retried=tuple(failed)), True
        failed.append(last)
        if (settings.max_failures is not None and len(failed) >= settings.max_failures) or (
            invalid_so_far() + len(failed) >= settings.max_invalid_actions
        ):
            return replace(last, retried=tuple(failed[:-1])), False


@register_agent("llm")
class LlmAgent:
    """EB-ALFRED's planner over an OpenAI-compatible chat-completions server.

    Made with the keywords of ``chat.LlmSettings`` (``base_url`` and ``model`` required; the
    ``--llm-*`` options of ``vsgm-bench run``): the server, the request (``timeout_s``,
    ``max_tokens``, ``temperature``, ``retries``, ``backoff_s``), the prompt (``images``: the head
    RGB as a PNG ahead of the text, False for text-only models; ``json_schema``: EB's reply schema
    as a response format, or its fields spelled out in the prompt; ``examples``, ``example_set``),
    and the policy on unusable replies (``max_failures``, ``max_invalid_actions``). ValueError for
    a setting out of range, a ``base_url`` that is not http(s), a named key that cannot be sent
    there (``chat.api_key_headers``), or more examples than the set has.
    """

    requirements = AgentRequirements(frozenset({"goal", "skills", "feedback", "rgb"}), level=ActionLevel.SKILL)
    """With ``images`` (the default); an agent made without them does not read ``rgb``."""

    def __init__(self, **options: Any):
        self.settings = LlmSettings(**options)
        self.client = ChatClient(self.settings)
        self.examples = example_set(self.settings)
        if not self.settings.images:
            self.requirements = replace(self.requirements, channels=self.requirements.channels - {"rgb"})
        self._start_episode()

    def reset(self, task: AgentTask) -> None:
        self._start_episode()

    def _start_episode(self) -> None:
        self.history: list[HistoryStep] = []
        self.plan: deque[int] = deque()
        self.running: int | None = None
        """The skill id returned last, whose feedback the next observation carries."""
        self.failed_replies = 0
        """Exchanges of this episode that gave no plan (EB's invalid planner outputs)."""
        self.chat: ChatExchange | None = None

    def act(self, obs: dict[str, Any]) -> int | None:
        self.chat = None
        if self.running is not None:
            step = HistoryStep(self.running, obs["skills"][self.running], obs["feedback"])
            self.history.append(step)
            self.running = None
            if step.failed:
                self.plan.clear()
        if not self.plan:
            self.plan.extend(self._new_plan(obs))
        if not self.plan:
            return None
        self.running = self.plan.popleft()
        return self.running

    def debug_state(self) -> AgentDebug:
        return AgentDebug(chat=self.chat)

    def _new_plan(self, obs: dict[str, Any]) -> tuple[int, ...]:
        """Asks the model until a reply gives a plan, with the same history each time
        (``ask_until_usable``: EB's policy, or at most ``max_failures`` in a row); its invalid
        actions are this episode's unusable replies and failed skills: at EB's limit it asks no more."""
        invalid = lambda: self.failed_replies + sum(step.failed for step in self.history)  # noqa: E731
        if invalid() >= self.settings.max_invalid_actions:
            return ()
        exchange, usable = ask_until_usable(lambda: self._exchange(obs), self.settings, invalid)
        self.failed_replies += len(exchange.retried) + (not usable)
        self.chat = exchange
        return exchange.plan if usable else ()

    def _messages(self, obs: dict[str, Any]) -> tuple[list[dict[str, Any]], tuple[dict[str, Any], ...]]:
        """The request's messages and their record (images replaced by ``IMAGE_PLACEHOLDER``)."""
        skills = tuple(obs["skills"])
        images, schema = self.settings.images, self.settings.json_schema
        prompt = build_prompt(obs["goal"], skills, self.history, images, schema, self.examples)
        if not images:
            message = {"role": "user", "content": prompt}
            return [message], (message,)
        url = png_data_url(obs["rgb"])
        height, width = obs["rgb"].shape[:2]
        placeholder = IMAGE_PLACEHOLDER.format(chars=len(url), width=width, height=height)
        text = {"type": "text", "text": prompt}

        def user(image_url: str) -> dict[str, Any]:
            return {"role": "user", "content": [{"type": "image_url", "image_url": {"url": image_url}}, text]}

        return [user(url)], (user(placeholder),)

    def _exchange(self, obs: dict[str, Any]) -> ChatExchange:
        """One chat completion: the request, the reply and the plan read from it."""
        messages, record = self._messages(obs)
        response_format = None
        if self.settings.json_schema:
            schema = {"name": SCHEMA_NAME, "schema": plan_schema(self.settings.images)}
            response_format = {"type": "json_schema", "json_schema": schema}
        completion = self.client.complete(messages, response_format)
        if completion.content is None:
            return failed_exchange(record, completion.error, completion.detail, completion.seconds, completion.attempts)
        plan, error = parse_plan(completion.content, len(obs["skills"]))
        return ChatExchange(
            record, kept_reply(completion.content), error, completion.seconds, plan, attempts=completion.attempts
        )
