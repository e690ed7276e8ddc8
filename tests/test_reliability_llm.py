"""The ``llm`` agent's client against a misbehaving local server (issue 31, items 2 and 3): every
reply, however malformed, deep, long or slow, ends as a recorded exchange with its ``ChatError``,
never an exception; the request has one deadline; the trace keeps a capped reply; the API key goes
only over https or to a loopback host."""

from __future__ import annotations

import json
import threading
import time
import warnings
from collections import deque
from collections.abc import Callable
from dataclasses import asdict
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import pytest

from vsgm_bench.agents.base import ChatError, make_agent
from vsgm_bench.agents.skills.chat import KEPT_REPLY_CHARS, MAX_RESPONSE_BYTES, api_key_headers
from vsgm_bench.agents.skills.llm import MAX_CONSECUTIVE_FAILURES, LlmAgent, parse_plan
from vsgm_bench.tasks.skills.names import EB_SKILLS

SKILLS = tuple(skill.text for skill in EB_SKILLS)
KEY_ENV = "VSGM_TEST_LLM_KEY"
DEEP = 100_000
"""Nesting depth of the deep replies: far beyond Python's recursion limit."""
TIMEOUT_S = 1.0
"""The agent's deadline in the trickle test."""
TRICKLE_S = 0.2
"""Seconds between the trickling server's bytes (each within httpx's per-read timeout)."""

Handler = Callable[[BaseHTTPRequestHandler], None]


def completion(content: str) -> bytes:
    return json.dumps({"choices": [{"index": 0, "message": {"role": "assistant", "content": content}}]}).encode()


def body(data: bytes) -> Handler:
    """A 200 answer with ``data`` as its whole body."""

    def send(handler: BaseHTTPRequestHandler) -> None:
        handler.send_response(200)
        handler.send_header("Content-Type", "application/json")
        handler.send_header("Content-Length", str(len(data)))
        handler.end_headers()
        handler.wfile.write(data)

    return send


def trickle(handler: BaseHTTPRequestHandler) -> None:
    """Headers at once, then one byte of a long body every ``TRICKLE_S`` (a read never times out)."""
    handler.send_response(200)
    handler.send_header("Content-Length", "100000")
    handler.end_headers()
    for _ in range(int(20 * TIMEOUT_S / TRICKLE_S)):
        handler.wfile.write(b" ")
        handler.wfile.flush()
        time.sleep(TRICKLE_S)


def plan(*ids: int | str) -> str:
    """A reply with these action ids (a ``str`` id is written as the raw JSON number)."""
    steps = ", ".join(f'{{"action_id": {i}, "action_name": "x"}}' for i in ids)
    return f'{{"language_plan": "scripted", "executable_plan": [{steps}]}}'


class Script(deque):
    """The server's answers, in order, and its API root."""

    url = ""


@pytest.fixture
def server():
    script = Script()

    class Serve(BaseHTTPRequestHandler):
        def do_POST(self):
            self.rfile.read(int(self.headers["Content-Length"]))
            try:
                script.popleft()(self)
            except (BrokenPipeError, ConnectionResetError):
                pass  # the client gave up

        def log_message(self, *args):
            pass

    httpd = ThreadingHTTPServer(("127.0.0.1", 0), Serve)
    httpd.daemon_threads = True
    thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.01}, daemon=True)
    thread.start()
    script.url = f"http://127.0.0.1:{httpd.server_address[1]}/v1"
    yield script
    httpd.shutdown()
    httpd.server_close()


def observation() -> dict:
    return {"goal": "Heat a cup.", "skills": SKILLS, "feedback": "", "rgb": np.zeros((4, 4, 3), dtype=np.uint8)}


def agent_for(server, **kwargs) -> LlmAgent:
    """The agent with the bound of ``MAX_CONSECUTIVE_FAILURES`` unusable replies in a row and no retries."""
    options = {"max_failures": MAX_CONSECUTIVE_FAILURES, "retries": 0} | kwargs
    return make_agent("llm", base_url=server.url, model="m", api_key_env=KEY_ENV, images=False, **options)


@pytest.mark.parametrize(
    ("reply", "error"),
    [
        ("[" * DEEP + "]" * DEEP, ChatError.MALFORMED_JSON),
        ('{"executable_plan": ' + "[" * DEEP + "]" * DEEP + "}", ChatError.MALFORMED_JSON),
        (plan("9" * 5000), ChatError.MALFORMED_JSON),
        (plan(22, "1" * 5000), ChatError.MALFORMED_JSON),
    ],
    ids=["deep-reply", "deep-plan", "long-id", "long-second-id"],
)
def test_replies_python_cannot_parse_are_malformed_json_not_exceptions(reply, error):
    assert parse_plan(reply, len(SKILLS)) == ((), error)


@pytest.mark.parametrize(
    ("answer", "error"),
    [
        (body(b'{"choices": ' + b"[" * DEEP + b"]" * DEEP + b"}"), ChatError.HTTP_ERROR),
        (body(completion("[" * DEEP + "]" * DEEP)), ChatError.MALFORMED_JSON),
        (body(completion(plan("7" * 10_000))), ChatError.MALFORMED_JSON),
        (body(b"\xff\xfe not utf-8"), ChatError.HTTP_ERROR),
        (body(json.dumps({"choices": [{"message": {"content": {"deep": 1}}}]}).encode()), ChatError.MISSING_PLAN),
    ],
    ids=["deep-body", "deep-content", "long-id", "bad-bytes", "object-content"],
)
def test_each_unusable_reply_is_a_recorded_failed_exchange(server, answer, error):
    server.extend([answer] * MAX_CONSECUTIVE_FAILURES)
    agent = agent_for(server)
    assert agent.act(observation()) is None, "no plan: the agent gives up after its failures, no exception"
    chat = agent.debug_state().chat
    assert [exchange.error for exchange in (*chat.retried, chat)] == [error] * MAX_CONSECUTIVE_FAILURES
    assert agent.failed_replies == MAX_CONSECUTIVE_FAILURES
    json.dumps(asdict(chat))  # the trace entry is writable


def test_a_trickling_server_is_cut_at_the_request_deadline(server):
    server.append(trickle)
    agent = agent_for(server, timeout_s=TIMEOUT_S, max_failures=1)
    start = time.monotonic()
    assert agent.act(observation()) is None
    elapsed = time.monotonic() - start
    assert agent.debug_state().chat.error == ChatError.TIMEOUT
    assert elapsed < TIMEOUT_S + 4 * TRICKLE_S, f"held {elapsed:.1f} s by a byte every {TRICKLE_S} s"


def test_a_flood_is_cut_and_its_trace_is_capped(server):
    flood = body(completion("x" * (10 * MAX_RESPONSE_BYTES)))
    server.extend([flood] * MAX_CONSECUTIVE_FAILURES)
    agent = agent_for(server)
    assert agent.act(observation()) is None
    chat = agent.debug_state().chat
    exchanges = (*chat.retried, chat)
    assert [exchange.error for exchange in exchanges] == [ChatError.TOO_LARGE] * MAX_CONSECUTIVE_FAILURES
    assert all(len(exchange.reply) < KEPT_REPLY_CHARS + 100 and "not kept" in exchange.reply for exchange in exchanges)
    replies = sum(len(json.dumps(exchange.reply)) for exchange in exchanges)
    assert replies < MAX_CONSECUTIVE_FAILURES * (KEPT_REPLY_CHARS + 100), "the trace holds 3 capped replies, not 30 MB"


def test_a_long_usable_reply_is_run_and_kept_cut(server):
    padded = plan(22, 107)[:-1] + ', "reasoning_and_reflection": "' + "y" * (4 * KEPT_REPLY_CHARS) + '"}'
    server.append(body(completion(padded)))
    agent = agent_for(server)
    assert agent.act(observation()) == 22
    chat = agent.debug_state().chat
    assert chat.error is None and chat.plan == (22, 107)
    assert chat.reply.startswith(padded[:KEPT_REPLY_CHARS]) and f"{len(padded) - KEPT_REPLY_CHARS} more" in chat.reply


def test_a_server_that_is_not_there_is_an_http_error():
    agent = make_agent("llm", base_url="http://127.0.0.1:9/v1", model="m", images=False, max_failures=1, retries=0)
    assert agent.act(observation()) is None
    assert agent.debug_state().chat.error == ChatError.HTTP_ERROR


def test_the_key_goes_only_over_https_or_to_loopback(monkeypatch):
    monkeypatch.setenv(KEY_ENV, "sk-test")
    bearer = {"Authorization": "Bearer sk-test"}
    for url in ("https://api.example.com/v1", "http://127.0.0.1:8000/v1", "http://127.8.0.1/v1", "http://[::1]:80/v1"):
        assert api_key_headers(url, KEY_ENV) == bearer, url
    assert api_key_headers("http://localhost:8000/v1", KEY_ENV) == bearer
    with pytest.raises(ValueError, match=r"\$VSGM_TEST_LLM_KEY is not sent to http://10\.0\.0\.5:8000/v1: plain http"):
        api_key_headers("http://10.0.0.5:8000/v1", KEY_ENV)
    with pytest.raises(ValueError, match="plain http"):
        LlmAgent(base_url="http://llm.example.com/v1", model="m", api_key_env=KEY_ENV)


def test_the_default_key_is_withheld_from_plain_http_with_a_warning(monkeypatch):
    monkeypatch.setenv("OPENAI_API_KEY", "sk-default")
    with pytest.warns(UserWarning, match=r"\$OPENAI_API_KEY is not sent .*requests go without it"):
        agent = LlmAgent(base_url="http://192.168.1.20:8000/v1", model="m")
    assert agent.client.headers == {}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert LlmAgent(base_url="https://api.example.com/v1", model="m").client.headers == {
            "Authorization": "Bearer sk-default"
        }


@pytest.mark.parametrize("url", ["ftp://127.0.0.1/v1", "127.0.0.1:8000/v1", "http:///v1"])
def test_a_base_url_that_is_not_http_is_refused(url):
    with pytest.raises(ValueError, match="base_url"):
        LlmAgent(base_url=url, model="m")
