"""The OpenAI-compatible chat-completions client of the language-model agents (``llm`` at the skill
level, ``text-llm`` in ALFWorld's text view) and their settings.

One home for what both agents share: ``LlmSettings`` (every option, the CLI's ``--llm-*``), the
API key's header (``api_key_headers``), one request with one deadline (``post_json``), retries with
exponential backoff on what a server's next answer may fix (connection errors, HTTP 429 and 5xx,
timeouts; ``ChatClient.complete``), the reply's text with a reasoning model's ``<think>`` block and
a Markdown fence taken off (``reply_content``), and the pre-flight request that a run makes before
its first episode (``ChatClient.preflight``), so that an unreachable server or an unknown model is
one line, not a run of failed episodes.

EmbodiedBench's planner (``embodiedbench/planner/remote_model.py``, commit ``b247936``) sleeps
20-60 s after an API exception and tries once more, and its evaluator retries whatever is left
every 30 s forever; here a request is retried ``retries`` times, after ``backoff_s``, twice that,
..., and what is still a failure is the agent's failed exchange, counted as EB counts an unusable
reply.
"""

from __future__ import annotations

import ipaddress
import json
import os
import queue
import re
import threading
import time
import warnings
from dataclasses import asdict, dataclass, fields, replace
from enum import StrEnum
from typing import Any

import httpx

from vsgm_bench.agents.base import ActionLevel, ChatError
from vsgm_bench.tasks.skills.env import MAX_INVALID_ACTIONS

DEFAULT_API_KEY_ENV = "OPENAI_API_KEY"
"""The environment variable that holds the API key, unless the agent is told another."""
DEFAULT_TIMEOUT_S = 120.0
"""Seconds one chat completion may take, from connecting to the body's last byte."""
DEFAULT_MAX_TOKENS = 2048
"""The reply's token limit (EB's ``max_completion_tokens``, ``planner/remote_model.py``)."""
DEFAULT_RETRIES = 3
"""Requests retried after a connection error, an HTTP 429 or 5xx, or a timeout, before the exchange fails."""
DEFAULT_BACKOFF_S = 2.0
"""The wait before the first retry; it doubles before each next one (2, 4, 8 s: 14 s in all)."""
MAX_RESPONSE_BYTES = 1 << 20
"""The most of a server's HTTP body the client reads (1 MiB). A reply of ``DEFAULT_MAX_TOKENS`` tokens
is some 10 kB of JSON, so a longer body is no model's reply but a failed exchange (``ChatError.TOO_LARGE``)."""
KEPT_REPLY_CHARS = 8 * DEFAULT_MAX_TOKENS
"""The most of a reply (or of an error's body) an exchange keeps for the results' trace: twice the about
4 characters a token of a reply within ``DEFAULT_MAX_TOKENS``, so a model's reply is kept whole and a
server's flood is cut."""
SHOWN_ANSWER_CHARS = 300
"""The most of a server's answer that the pre-flight's one-line error quotes."""
LOOPBACK_NAMES = frozenset({"localhost"})
"""Host names that reach this machine without the network, besides loopback addresses."""
RETRIED_STATUSES = frozenset({429})
"""HTTP statuses below 500 that a later request may not get (too many requests); every 5xx is retried too."""
CODE_FENCE = "```"
THINK_BLOCK = re.compile(r"^\s*<think>.*?(</think>|$)", re.DOTALL)
"""A reasoning model's thoughts ahead of its answer (DeepSeek-R1, Qwen3); unterminated when the
token limit cut them, and then nothing of the answer is left."""
FENCED = re.compile(r"```[A-Za-z]*\s*\n?(.*?)```", re.DOTALL)
PREFLIGHT_PROMPT = "Reply with the word OK."


LLM_AGENTS = {ActionLevel.SKILL: "llm", ActionLevel.TEXT: "text-llm"}
"""The language-model agent of each level, both made with ``LlmSettings``'s keywords (``vsgm-bench run
--agent llm`` names the one of its ``--level``)."""


class ExampleSet(StrEnum):
    """Which in-context examples the skill-level planner shows (EB's ``alfred_examples.json``, or
    ``alfred_long_horizon_examples.json`` for its ``long_horizon`` subset)."""

    BASE = "base"
    LONG_HORIZON = "long_horizon"


@dataclass(frozen=True, kw_only=True)
class LlmSettings:
    """Every setting of the language-model agents: the server, the request, the prompt and the
    policy on unusable replies. ``vsgm-bench run`` builds it from its ``--llm-*`` options
    (``cli.common.llm_options``) and a run's ``run.json`` keeps the options given
    (``options``); the agents are made with the same keywords."""

    base_url: str
    """The API's root, e.g. ``http://127.0.0.1:8000/v1``; requests go to ``{base_url}/chat/completions``."""
    model: str
    """The server's model name."""
    api_key_env: str | None = None
    """The environment variable that holds the key (``DEFAULT_API_KEY_ENV`` when None); see ``api_key_headers``."""
    timeout_s: float = DEFAULT_TIMEOUT_S
    """Seconds one request may take, the whole of it (``post_json``)."""
    max_tokens: int = DEFAULT_MAX_TOKENS
    temperature: float = 0.0
    """EB's 0."""
    retries: int = DEFAULT_RETRIES
    backoff_s: float = DEFAULT_BACKOFF_S
    images: bool = True
    """Skill level: send the head RGB ahead of the text (OpenAI's vision format); False for text-only
    models. The text level sends none."""
    json_schema: bool = True
    """Send the reply's schema as a ``json_schema`` response format; False spells its fields out in
    the prompt instead, as EB does for models without schema support."""
    examples: int | None = None
    """In-context examples shown, the first N of the agent's set; None: all of them."""
    example_set: ExampleSet = ExampleSet.BASE
    """Skill level: the examples for EB's long chains (``long_horizon``) or the others."""
    max_failures: int | None = None
    """Unusable replies in a row after which the agent gives up; None (EB's policy): it asks again
    until the episode's invalid actions reach ``max_invalid_actions``."""
    max_invalid_actions: int = MAX_INVALID_ACTIONS
    """EB's 10: failed skills and unusable replies together (the text level: unusable replies)."""

    def __post_init__(self):
        object.__setattr__(self, "example_set", ExampleSet(self.example_set))
        if not self.base_url or not self.model:
            raise ValueError(f"the llm agent needs a base_url and a model, got {self.base_url!r} and {self.model!r}")
        problems = [
            f"{name} must be {rule}, got {value}"
            for name, value, rule, ok in (
                ("timeout_s", self.timeout_s, "positive", self.timeout_s > 0),
                ("max_tokens", self.max_tokens, "at least 1", self.max_tokens >= 1),
                ("temperature", self.temperature, "in [0, 2]", 0 <= self.temperature <= 2),
                ("retries", self.retries, "at least 0", self.retries >= 0),
                ("backoff_s", self.backoff_s, "at least 0", self.backoff_s >= 0),
                ("examples", self.examples, "at least 0", self.examples is None or self.examples >= 0),
                ("max_failures", self.max_failures, "at least 1", self.max_failures is None or self.max_failures >= 1),
                ("max_invalid_actions", self.max_invalid_actions, "at least 1", self.max_invalid_actions >= 1),
            )
            if not ok
        ]
        if problems:
            raise ValueError("; ".join(problems))

    @property
    def url(self) -> str:
        """Where the chat completions are posted."""
        return self.base_url.rstrip("/") + "/chat/completions"

    def options(self) -> dict[str, Any]:
        """The settings that differ from the defaults, as JSON values: what ``run.json`` keeps and
        the agents are made with (``LlmSettings(**options)`` gives these settings back)."""
        values = asdict(self) | {"example_set": self.example_set.value}
        defaults = {f.name: f.default for f in fields(self) if f.name not in ("base_url", "model")}
        return {name: value for name, value in values.items() if name not in defaults or value != defaults[name]}


def kept_reply(text: str) -> str:
    """``text`` as an exchange keeps it: whole up to ``KEPT_REPLY_CHARS``, else cut there with a note
    of how many characters were left out."""
    if len(text) <= KEPT_REPLY_CHARS:
        return text
    return f"{text[:KEPT_REPLY_CHARS]} [... {len(text) - KEPT_REPLY_CHARS} more characters not kept]"


def reply_content(reply: str) -> str:
    """The answer in a model's reply text: without a leading ``<think>...</think>`` block (nothing
    when the block is unterminated), and the inside of its first Markdown code fence when it has
    one (EB's ``json.loads`` of the raw text rejects both)."""
    text = THINK_BLOCK.sub("", reply, count=1).strip()
    fenced = FENCED.search(text)
    if fenced is not None:
        return fenced.group(1).strip()
    if text.startswith(CODE_FENCE):  # a fence the token limit cut before its end
        return text[len(CODE_FENCE) :].removeprefix("json").strip()
    return text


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
    warnings.warn(f"{refusal} (requests go without it)", stacklevel=4)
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
    attempts: int = 1
    """Requests made for it (``ChatClient.complete``'s retries)."""

    @property
    def transient(self) -> bool:
        """Whether another request may get an answer: a connection error, a timeout, HTTP 429 or 5xx."""
        if self.error in (ChatError.TIMEOUT, ChatError.HTTP_ERROR):
            return True
        return self.status is not None and (self.status >= 500 or self.status in RETRIED_STATUSES)

    def text(self) -> str:
        return self.body.decode("utf-8", "replace")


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


@dataclass(frozen=True)
class Completion:
    """A chat completion's outcome: the message's text, or why there is none."""

    content: str | None
    """The assistant message's content (None when there is no text to read)."""
    error: ChatError | None
    """Why there is no content: ``HTTP_ERROR``, ``TIMEOUT``, ``TOO_LARGE``, or ``MISSING_PLAN`` for
    a completion whose content is not a string."""
    detail: str | None
    """For a failure: the server's body or the transport error."""
    seconds: float
    attempts: int


def completion_content(reply: HttpReply) -> Completion:
    """The message content of ``post_json``'s reply, or the failure it is."""

    def failed(error: ChatError, detail: str | None) -> Completion:
        return Completion(None, error, detail, reply.seconds, reply.attempts)

    if reply.error is not None:
        return failed(reply.error, reply.detail or reply.text() or None)
    body = reply.text()
    if reply.status is None or reply.status >= 400:
        return failed(ChatError.HTTP_ERROR, body)
    try:
        content = json.loads(body)["choices"][0]["message"]["content"]
    except (ValueError, RecursionError, KeyError, IndexError, TypeError):
        return failed(ChatError.HTTP_ERROR, body)
    if not isinstance(content, str):
        return failed(ChatError.MISSING_PLAN, body)
    return Completion(content, None, None, reply.seconds, reply.attempts)


class ChatClient:
    """Chat completions from the server of ``settings``, retried with exponential backoff."""

    def __init__(self, settings: LlmSettings, sleep=time.sleep):
        self.settings = settings
        self.headers = api_key_headers(settings.base_url, settings.api_key_env)
        self.sleep = sleep

    def post(self, payload: dict[str, Any]) -> HttpReply:
        """``payload`` posted, and posted again after ``backoff_s``, ``2 * backoff_s``, ... while the
        answer is transient (``HttpReply.transient``), at most ``retries`` times; the last answer,
        its ``seconds`` those of every request and wait."""
        start = time.monotonic()
        settings = self.settings
        for attempt in range(settings.retries + 1):
            reply = post_json(settings.url, payload, self.headers, settings.timeout_s)
            if not reply.transient or attempt == settings.retries:
                break
            self.sleep(settings.backoff_s * 2**attempt)
        return replace(reply, seconds=time.monotonic() - start, attempts=attempt + 1)

    def complete(self, messages: list[dict[str, Any]], response_format: dict[str, Any] | None) -> Completion:
        """One chat completion of ``messages`` (with ``response_format`` when given)."""
        payload: dict[str, Any] = {
            "model": self.settings.model,
            "messages": messages,
            "temperature": self.settings.temperature,
            "max_tokens": self.settings.max_tokens,
        }
        if response_format is not None:
            payload["response_format"] = response_format
        return completion_content(self.post(payload))

    def preflight(self) -> str | None:
        """One short request before a run's first episode (a one-word answer, the response format
        a run sends when ``json_schema``): None when the server answers with a completion, else
        the line that says what is wrong, naming the URL and quoting the server's answer
        (unreachable, an unknown model, a rejected response format, a body that is no completion)."""
        schema = {"type": "object", "properties": {"answer": {"type": "string"}}, "required": ["answer"]}
        response_format = (
            {"type": "json_schema", "json_schema": {"name": "preflight", "schema": schema}}
            if self.settings.json_schema
            else None
        )
        payload: dict[str, Any] = {
            "model": self.settings.model,
            "messages": [{"role": "user", "content": PREFLIGHT_PROMPT}],
            "temperature": self.settings.temperature,
            "max_tokens": 16,
        }
        if response_format is not None:
            payload["response_format"] = response_format
        reply = self.post(payload)
        where = f"the llm server at {self.settings.url}"
        tries = f" (after {reply.attempts} requests)" if reply.attempts > 1 else ""
        if reply.error == ChatError.TIMEOUT:
            return f"{where} sent no answer within --llm-timeout {self.settings.timeout_s:g} s{tries}"
        if reply.error == ChatError.HTTP_ERROR:
            return f"{where} is unreachable{tries}: {reply.detail}"
        answer = " ".join(reply.text().split())[:SHOWN_ANSWER_CHARS]
        if reply.error == ChatError.TOO_LARGE:
            return f"{where} sent more than {MAX_RESPONSE_BYTES} bytes for a one-word answer: {answer}"
        if reply.status is not None and reply.status >= 400:
            hint = ""
            if reply.status == 404:
                hint = f"; is --llm-model {self.settings.model!r} a model it serves, and --llm-base-url its API root?"
            elif response_format is not None and reply.status in (400, 422):
                hint = "; if it rejects the json_schema response format, run with --no-llm-json-schema"
            return f"{where} answered HTTP {reply.status}{tries} for model {self.settings.model!r}: {answer}{hint}"
        if completion_content(reply).error is not None:
            return f"{where} answered HTTP {reply.status} with no chat completion: {answer}"
        return None
