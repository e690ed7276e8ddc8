"""A local OpenAI-compatible chat-completions server on 127.0.0.1 that answers scripted replies,
for the language-model agents' tests (``test_llm_*.py``): ``server`` is its pytest fixture."""

from __future__ import annotations

import json
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

POLL_S = 0.01
"""The server's shutdown poll interval (http.server's default 0.5 s would dominate the tests)."""
NO_REPLY_LEFT = 500
"""The status of a request the script has no reply for (a test that asked more than it scripted)."""
REFUSED_FORMAT = b'{"error": {"message": "response_format json_schema is not supported", "code": 400}}'


@dataclass(frozen=True)
class Reply:
    """One scripted answer: a chat completion whose message content is ``content``, or an HTTP error
    ``status`` (its body ``body``, else "scripted failure"), after ``delay_s``."""

    content: str = ""
    status: int = 200
    delay_s: float = 0.0
    body: bytes | None = None


@dataclass
class Script:
    replies: deque[Reply] = field(default_factory=deque)
    requests: list[tuple[dict, dict]] = field(default_factory=list)
    """(headers, JSON body) of every request, in order."""
    url: str = ""
    """The server's API root (``base_url``)."""
    refuse_response_format: bool = False
    """Answer HTTP 400 to every request with a ``response_format`` (without using a reply), as servers
    without structured outputs do."""


def completion(content: str) -> bytes:
    return json.dumps({"choices": [{"index": 0, "message": {"role": "assistant", "content": content}}]}).encode()


@pytest.fixture(name="server")
def scripted_server():
    script = Script()

    class Handler(BaseHTTPRequestHandler):
        def do_POST(self):
            body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
            script.requests.append((dict(self.headers), body))
            if script.refuse_response_format and "response_format" in body:
                reply = Reply(status=400, body=REFUSED_FORMAT)
            elif script.replies:
                reply = script.replies.popleft()
            else:
                reply = Reply(status=NO_REPLY_LEFT, body=b"no scripted reply left")
            time.sleep(reply.delay_s)
            if reply.status == 200:
                data = completion(reply.content) if reply.body is None else reply.body
            else:
                data = b"scripted failure" if reply.body is None else reply.body
            try:
                self.send_response(reply.status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)
            except (BrokenPipeError, ConnectionResetError):
                pass  # the client gave up (the timeout tests)

        def log_message(self, *args):
            pass

    httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    httpd.daemon_threads = True
    thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": POLL_S}, daemon=True)
    thread.start()
    script.url = f"http://127.0.0.1:{httpd.server_address[1]}/v1"
    yield script
    httpd.shutdown()
    httpd.server_close()
