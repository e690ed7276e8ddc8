"""The ``llm`` agent: a language-model planner of the skill level over an OpenAI-compatible API.

It follows EmbodiedBench's EB-ALFRED planner (commit ``b24793607b7c5f1f236dad6d9c3f3c94d0bd4b04``):
``embodiedbench/planner/vlm_planner.py`` ``VLMPlanner`` for the prompt (``process_prompt``: the skill
rules, the numbered skill list, in-context examples, the instruction and, after the first plan, the
history of skills with the env's feedback; ``get_message``: one user message, the head image ahead of
the text) and for reading the reply (``json_to_action``: JSON with an ``executable_plan`` of
``{action_id, action_name}``, cut before its first unknown id), and
``embodiedbench/evaluator/eb_alfred_evaluator.py`` ``EB_AlfredEvaluator.evaluate`` for running it:
the plan's skills in order until one fails, then a new plan with the history; a new plan too when
every skill succeeded and the episode goes on. The reply schema is EB's
(``planner/planner_utils.py`` ``ActionPlan_1``; ``planner/remote_model.py`` sends it as a
``json_schema`` response format). The prompt's wording and the examples are this module's, in EB's
structure; their ids are looked up in EB's global skills (``tasks.skills.names.EB_SKILLS``), which
every episode's list begins with.

Not privileged: it reads only the observation (``goal``, ``skills``, ``feedback``, ``rgb``).
"""

from __future__ import annotations

import base64
import io
import ipaddress
import json
import os
import queue
import threading
import time
import warnings
from collections import deque
from dataclasses import dataclass, replace
from typing import Any

import httpx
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
from vsgm_bench.tasks.skills.env import MAX_INVALID_ACTIONS
from vsgm_bench.tasks.skills.executor import SUCCESS_FEEDBACK
from vsgm_bench.tasks.skills.names import EB_SKILLS

DEFAULT_API_KEY_ENV = "OPENAI_API_KEY"
"""The environment variable that holds the API key, unless the agent is told another."""
DEFAULT_TIMEOUT_S = 120.0
"""Seconds one chat completion may take, from connecting to the body's last byte."""
DEFAULT_MAX_TOKENS = 2048
"""The reply's token limit (EB's ``max_completion_tokens``, ``planner/remote_model.py``)."""
MAX_RESPONSE_BYTES = 1 << 20
"""The most of a server's HTTP body the client reads (1 MiB). A reply of ``DEFAULT_MAX_TOKENS`` tokens
is some 10 kB of JSON, so a longer body is no model's reply but a failed exchange (``ChatError.TOO_LARGE``)."""
KEPT_REPLY_CHARS = 8 * DEFAULT_MAX_TOKENS
"""The most of a reply (or of an error's body) an exchange keeps for the results' trace: twice the about
4 characters a token of a reply within ``DEFAULT_MAX_TOKENS``, so a model's reply is kept whole and a
server's flood is cut (an act() keeps up to ``MAX_CONSECUTIVE_FAILURES`` exchanges)."""
LOOPBACK_NAMES = frozenset({"localhost"})
"""Host names that reach this machine without the network, besides loopback addresses."""
MAX_CONSECUTIVE_FAILURES = 3
"""Failed exchanges in a row (no usable plan) after which the agent gives up (returns None)."""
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


def build_prompt(goal: str, skills: tuple[str, ...], history: list[HistoryStep], images: bool, schema: bool) -> str:
    """The prompt text of one planning call (EB's ``process_prompt`` without chat history): the skill
    rules, the skill list, the examples, the guidelines and the instruction, then the history of
    skills and feedback once there is one, and the request for a JSON plan. Without ``schema`` (the
    server gets no response format) the reply's fields are spelled out, as EB does for models
    without schema support (``planner_utils.py`` ``template``)."""
    last = len(skills) - 1
    instruction = goal.rstrip(".")
    examples = "\n\n".join(
        f"## Task Execution Example {i}: \n {example.render()}" for i, example in enumerate(EXAMPLES)
    )
    parts = [
        "## You are a robot in a home. Given a human instruction, accomplish it with the actions below.",
        SKILL_RULES,
        f"## The available action id (0 ~ {last}) and action names are: {skill_list_text(skills)}.",
        examples,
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
    an empty ``executable_plan`` is the model's empty plan (no ids, no error). Unlike EB, a reply
    wrapped in one Markdown code fence is read too. Whatever the text, the result is a plan or an
    error, never an exception (an id of thousands of digits, nesting beyond the recursion limit:
    ``MALFORMED_JSON``)."""
    text = reply.strip()
    if text.startswith(CODE_FENCE) and text.endswith(CODE_FENCE) and len(text) > 2 * len(CODE_FENCE):
        text = text[len(CODE_FENCE) : -len(CODE_FENCE)].removeprefix("json")
    try:
        data = json.loads(text)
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


def kept_reply(text: str) -> str:
    """``text`` as an exchange keeps it: whole up to ``KEPT_REPLY_CHARS``, else cut there with a note
    of how many characters were left out."""
    if len(text) <= KEPT_REPLY_CHARS:
        return text
    return f"{text[:KEPT_REPLY_CHARS]} [... {len(text) - KEPT_REPLY_CHARS} more characters not kept]"


def _is_loopback(host: str) -> bool:
    if host.lower() in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def api_key_headers(base_url: str, api_key_env: str | None) -> dict[str, str]:
    """The requests' Authorization header: the key in the environment variable ``api_key_env``
    (``DEFAULT_API_KEY_ENV`` when None), sent only where no one on the way can read it: over https,
    or to a loopback host (``127.0.0.0/8``, ``::1``, ``localhost``). A key that would go over plain
    http to another host is not sent: ValueError when ``api_key_env`` was named, a warning (and no
    header) for the default variable's, which is often set for other tools. No header when the
    variable is unset. ValueError for a ``base_url`` that is not an http(s) URL with a host."""
    try:
        url = httpx.URL(base_url)
    except httpx.InvalidURL as err:
        raise ValueError(f"base_url {base_url!r} is not a URL: {err}") from err
    if url.scheme not in ("http", "https") or not url.host:
        raise ValueError(f"base_url must be an http:// or https:// URL with a host, got {base_url!r}")
    name = api_key_env or DEFAULT_API_KEY_ENV
    key = os.environ.get(name)
    if not key:
        return {}
    if url.scheme == "https" or _is_loopback(url.host):
        return {"Authorization": f"Bearer {key}"}
    refusal = (
        f"the API key in ${name} is not sent to {base_url}: plain http to {url.host}, not a loopback address, "
        "would carry it in the clear; use an https:// base URL or a server on 127.0.0.1"
    )
    if api_key_env is not None:
        raise ValueError(refusal)
    warnings.warn(f"{refusal} (requests go without it)", stacklevel=3)
    return {}


@dataclass(frozen=True)
class HttpReply:
    """What ``post_json`` got: the body, or why there is none to read."""

    status: int | None
    """The HTTP status; None when no response came (a timeout, a transport error)."""
    body: bytes
    """The body read (its first ``max_bytes`` for ``TOO_LARGE``)."""
    error: ChatError | None
    """``TIMEOUT``, ``TOO_LARGE``, ``HTTP_ERROR`` (transport); None when the whole body came in time."""
    detail: str | None
    """The transport error, for ``HTTP_ERROR``."""
    seconds: float = 0.0


def _read_reply(
    url: str, payload: dict[str, Any], headers: dict[str, str], timeout_s: float, max_bytes: int, deadline: float
) -> HttpReply:
    body = bytearray()
    try:
        with httpx.stream("POST", url, json=payload, headers=headers, timeout=timeout_s) as response:
            for chunk in response.iter_bytes():
                body += chunk
                if len(body) > max_bytes:
                    return HttpReply(response.status_code, bytes(body[:max_bytes]), ChatError.TOO_LARGE, None)
                if time.monotonic() > deadline:
                    return HttpReply(response.status_code, b"", ChatError.TIMEOUT, None)
            return HttpReply(response.status_code, bytes(body), None, None)
    except httpx.TimeoutException:
        return HttpReply(None, b"", ChatError.TIMEOUT, None)
    except (httpx.HTTPError, httpx.StreamError) as error:
        return HttpReply(None, b"", ChatError.HTTP_ERROR, repr(error))


def post_json(
    url: str, payload: dict[str, Any], headers: dict[str, str], timeout_s: float, max_bytes: int = MAX_RESPONSE_BYTES
) -> HttpReply:
    """POSTs ``payload`` as JSON and reads the body, the whole exchange (connecting, sending, every
    read) within ``timeout_s``: httpx's timeout bounds each read, which a server sending a byte at a
    time renews forever. The request runs in a daemon thread, which stops once past the deadline or
    ``max_bytes``; the caller waits for it until the deadline and then leaves it (its socket closes
    within one more read timeout)."""
    start = time.monotonic()
    outcome: queue.Queue[HttpReply] = queue.Queue(maxsize=1)

    def request() -> None:
        outcome.put(_read_reply(url, payload, headers, timeout_s, max_bytes, start + timeout_s))

    threading.Thread(target=request, name="llm-request", daemon=True).start()
    try:
        reply = outcome.get(timeout=timeout_s)
    except queue.Empty:
        reply = HttpReply(None, b"", ChatError.TIMEOUT, None)
    return replace(reply, seconds=time.monotonic() - start)


def png_data_url(rgb: np.ndarray) -> str:
    """An (H, W, 3) uint8 image as a base64 PNG data URL (EB's ``local_image_to_data_url``)."""
    buffer = io.BytesIO()
    Image.fromarray(rgb).save(buffer, format="PNG")
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode("ascii")


@register_agent("llm")
class LlmAgent:
    """EB-ALFRED's planner over an OpenAI-compatible chat-completions server.

    Args:
        base_url: the API's root, e.g. ``http://127.0.0.1:8000/v1``; requests go to
            ``{base_url}/chat/completions``.
        model: the server's model name.
        api_key_env: the environment variable that holds the key (read when the agent is made;
            default ``DEFAULT_API_KEY_ENV``); when it is unset, requests carry no Authorization
            header (local servers). The key goes only over https or to a loopback host
            (``api_key_headers``).
        timeout_s: seconds one exchange may take, the whole of it (``post_json``).
        temperature: sampling temperature (EB's 0).
        images: send the head RGB as a PNG data URL ahead of the text (OpenAI's vision format);
            False for text-only models (the prompt then asks for no visual description).
        max_tokens: the reply's token limit.
        json_schema: send the reply schema as a ``json_schema`` response format (EB does so for
            models that take one); False spells the fields out in the prompt instead.
        max_failures: failed exchanges in a row after which the agent returns None (an empty plan).
        max_invalid_actions: as in EB, every failed exchange counts as an invalid action with the
            failed skills; the agent returns None when they reach this many (EB's 10).
    """

    requirements = AgentRequirements(frozenset({"goal", "skills", "feedback", "rgb"}), level=ActionLevel.SKILL)
    """With ``images`` (the default); an agent made without them does not read ``rgb``."""

    def __init__(
        self,
        base_url: str,
        model: str,
        api_key_env: str | None = None,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        temperature: float = 0.0,
        images: bool = True,
        max_tokens: int = DEFAULT_MAX_TOKENS,
        json_schema: bool = True,
        max_failures: int = MAX_CONSECUTIVE_FAILURES,
        max_invalid_actions: int = MAX_INVALID_ACTIONS,
    ):
        if not base_url or not model:
            raise ValueError(f"the llm agent needs a base_url and a model, got {base_url!r} and {model!r}")
        if timeout_s <= 0 or max_tokens < 1 or max_failures < 1 or max_invalid_actions < 1:
            raise ValueError(
                f"timeout_s must be positive and max_tokens, max_failures, max_invalid_actions at least 1, got "
                f"timeout_s={timeout_s}, max_tokens={max_tokens}, max_failures={max_failures}, "
                f"max_invalid_actions={max_invalid_actions}"
            )
        self.url = base_url.rstrip("/") + "/chat/completions"
        self.model = model
        self.headers = api_key_headers(base_url, api_key_env)
        self.timeout_s = timeout_s
        self.temperature = temperature
        self.images = images
        self.max_tokens = max_tokens
        self.json_schema = json_schema
        self.max_failures = max_failures
        self.max_invalid_actions = max_invalid_actions
        if not images:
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
        """Asks the model until a reply gives a plan (EB re-prompts after an invalid output, with the
        same history), at most ``max_failures`` times in a row and while the episode's invalid
        actions stay under ``max_invalid_actions``."""
        failed: list[ChatExchange] = []
        while True:
            exchange = self._exchange(obs)
            if exchange.error is None or exchange.plan:
                self.chat = replace(exchange, retried=tuple(failed))
                return exchange.plan
            failed.append(exchange)
            self.failed_replies += 1
            invalid = self.failed_replies + sum(step.failed for step in self.history)
            if len(failed) >= self.max_failures or invalid >= self.max_invalid_actions:
                self.chat = replace(exchange, retried=tuple(failed[:-1]))
                return ()

    def _messages(self, obs: dict[str, Any]) -> tuple[list[dict[str, Any]], tuple[dict[str, Any], ...]]:
        """The request's messages and their record (images replaced by ``IMAGE_PLACEHOLDER``)."""
        skills = tuple(obs["skills"])
        prompt = build_prompt(obs["goal"], skills, self.history, self.images, self.json_schema)
        if not self.images:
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
        payload: dict[str, Any] = {
            "model": self.model,
            "messages": messages,
            "temperature": self.temperature,
            "max_tokens": self.max_tokens,
        }
        if self.json_schema:
            schema = {"name": SCHEMA_NAME, "schema": plan_schema(self.images)}
            payload["response_format"] = {"type": "json_schema", "json_schema": schema}
        response = post_json(self.url, payload, self.headers, self.timeout_s)

        def failed(error: ChatError, text: str | None) -> ChatExchange:
            return ChatExchange(record, None if text is None else kept_reply(text), error, response.seconds, ())

        if response.error is not None:
            return failed(response.error, response.detail or response.body.decode("utf-8", "replace") or None)
        body = response.body.decode("utf-8", "replace")
        if response.status is None or response.status >= 400:
            return failed(ChatError.HTTP_ERROR, body)
        try:
            reply = json.loads(body)["choices"][0]["message"]["content"]
        except (ValueError, RecursionError, KeyError, IndexError, TypeError):
            return failed(ChatError.HTTP_ERROR, body)
        if not isinstance(reply, str):
            return failed(ChatError.MISSING_PLAN, body)
        plan, error = parse_plan(reply, len(obs["skills"]))
        return ChatExchange(record, kept_reply(reply), error, response.seconds, plan)
