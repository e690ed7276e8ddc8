"""The agent server behind ``vsgm-bench serve-agent``: a registered agent served over HTTP with
the protocol of ``agents/remote.py`` (docs/SERVING.md), for ``run --agent remote`` and for clients
in any language.

``ServedAgent`` is what is served (an agent's name, keywords, checkpoint digest and declared
requirements; a privileged agent, which needs the env, or one of another level than the low one is
refused); ``AgentServer`` is the aiohttp application: one session per episode, each with its own
agent made as the runner makes one per episode, several sessions at once (several env workers),
each session's calls one at a time in a thread of the server's pool, so that a slow act() does not
hold the others. The server listens on 127.0.0.1 unless told otherwise, and on any other address
only with a token (``check_bind``), which every request must carry (compared in constant time).
``serve_forever`` runs it in the foreground (the CLI); ``RunningServer`` in a background thread of
the caller's process (the tests, ``vsgm-bench bench --remote``).
"""

from __future__ import annotations

import asyncio
import hmac
import logging
import secrets
import threading
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from typing import Any

from aiohttp import web

from vsgm_bench.agents.base import ActionLevel, Agent, make_agent
from vsgm_bench.agents.remote import (
    CONTENT_TYPE,
    PROTOCOL_HEADER,
    PROTOCOL_VERSION,
    ErrorKind,
    ServerInfo,
    action_from_wire,
    debug_to_wire,
    pack,
    summary_to_wire,
    task_from_wire,
    unpack,
)
from vsgm_bench.core.workers import is_loopback

LOGGER = logging.getLogger(__name__)

DEFAULT_HOST = "127.0.0.1"
"""Where the server listens unless ``--host`` says otherwise: this machine only."""
DEFAULT_SESSION_TIMEOUT_S = 600.0
"""A session idle this long is dropped (its client died mid-episode) when the next one opens."""
MAX_BODY_BYTES = 64 * 1024 * 1024
"""The largest request body read: an oracle-track observation at 300x300 is about 1 MiB, aiohttp's
default limit; this leaves room for larger cameras."""
STATUS = {
    ErrorKind.UNAUTHORIZED: 401,
    ErrorKind.PROTOCOL: 400,
    ErrorKind.BAD_REQUEST: 400,
    ErrorKind.NO_SESSION: 404,
    ErrorKind.AGENT_ERROR: 500,
}
"""The HTTP status of each refusal."""


def check_bind(host: str, token: str | None) -> None:
    """ValueError unless the server may listen on ``host``: a loopback address, or any other with a token."""
    if token is None and not is_loopback(host):
        raise ValueError(
            f"--host {host} would let other machines reach the agent: give a token with --token-env NAME "
            "(an environment variable holding it), or listen on 127.0.0.1"
        )


@dataclass(frozen=True)
class ServedAgent:
    """The agent a server serves: made once at the start (a bad name, checkpoint or keyword fails
    there, not at the first episode), then once per session."""

    info: ServerInfo
    """What ``GET /info`` answers."""

    @classmethod
    def load(cls, name: str, options: dict[str, Any]) -> ServedAgent:
        """The registered agent ``name`` made with ``options`` (its factory's keywords, the checkpoint
        included); ValueError when it cannot be made, is privileged or acts at another level."""
        from vsgm_bench.evaluation.runner import checkpoint_sha256

        agent = make_agent(name, **options)
        requirements = agent.requirements
        if requirements.privileged:
            raise ValueError(f"agent {name!r} is privileged (it is handed the env): it cannot be served")
        if requirements.level != ActionLevel.LOW:
            raise ValueError(
                f"agent {name!r} acts through the {requirements.level} level; agents are served at the low level only"
            )
        info = ServerInfo(
            protocol=PROTOCOL_VERSION,
            agent=name,
            options=dict(options),
            checkpoint_sha256=checkpoint_sha256(name, options.get("checkpoint")),
            requirements=requirements,
            follows=callable(getattr(agent, "follow", None)),
            summarizes=callable(getattr(agent, "episode_summary", None)),
        )
        return cls(info)

    def make(self) -> Agent:
        """A fresh agent for a session."""
        return make_agent(self.info.agent, **self.info.options)


@dataclass
class _Session:
    agent: Agent
    lock: threading.Lock = field(default_factory=threading.Lock)
    """One call of the session at a time: an episode's calls are a sequence."""
    used: float = field(default_factory=time.monotonic)


class _Refusal(Exception):
    """A request the server answers with an error body."""

    def __init__(self, kind: ErrorKind, message: str):
        super().__init__(message)
        self.kind = kind


def _answer(body: dict[str, Any], status: int = 200) -> web.Response:
    return web.Response(body=pack(body), status=status, content_type=CONTENT_TYPE)


def _refusal(kind: ErrorKind, message: str) -> web.Response:
    return _answer({"error": kind.value, "message": message}, STATUS[kind])


class AgentServer:
    """The protocol's server for ``served``; ``token``: what every request's ``Authorization:
    Bearer`` must hold (None: no token asked, for a loopback server only, ``check_bind``)."""

    def __init__(
        self, served: ServedAgent, token: str | None = None, session_timeout_s: float = DEFAULT_SESSION_TIMEOUT_S
    ):
        self.served = served
        self.token = token
        self.session_timeout_s = session_timeout_s
        self.sessions: dict[str, _Session] = {}
        self._sessions_lock = threading.Lock()

    def application(self) -> web.Application:
        """The aiohttp application: the routes of ``agents/remote.py``'s protocol behind the token
        and version checks."""
        app = web.Application(client_max_size=MAX_BODY_BYTES, middlewares=[self._checked])
        app.router.add_get("/info", self._info)
        app.router.add_post("/sessions", self._open)
        app.router.add_post("/sessions/{session}/act", self._act)
        app.router.add_post("/sessions/{session}/follow", self._follow)
        app.router.add_get("/sessions/{session}/debug", self._debug)
        app.router.add_delete("/sessions/{session}", self._close)
        return app

    @web.middleware
    async def _checked(
        self, request: web.Request, handler: Callable[[web.Request], Awaitable[web.StreamResponse]]
    ) -> web.StreamResponse:
        """Every request: the token (in constant time), then the protocol version; a refusal or an
        HTTP error (unknown route, body too large) as the protocol's error body."""
        if self.token is not None:
            given = request.headers.get("Authorization", "")
            if not hmac.compare_digest(given.encode(), f"Bearer {self.token}".encode()):
                return _refusal(ErrorKind.UNAUTHORIZED, "no token or a wrong one (Authorization: Bearer TOKEN)")
        version = request.headers.get(PROTOCOL_HEADER)
        if version != str(PROTOCOL_VERSION):
            return _refusal(
                ErrorKind.PROTOCOL,
                f"this server speaks protocol {PROTOCOL_VERSION}, the request {PROTOCOL_HEADER}: {version or 'none'}; "
                "run the same vsgm-bench version on both sides",
            )
        try:
            return await handler(request)
        except _Refusal as refusal:
            return _refusal(refusal.kind, str(refusal))
        except web.HTTPException as err:
            return _refusal(ErrorKind.BAD_REQUEST, f"{request.method} {request.path}: {err.reason}")

    async def _body(self, request: web.Request, *keys: str) -> dict[str, Any]:
        try:
            body = unpack(await request.read())
        except ValueError as err:
            raise _Refusal(ErrorKind.BAD_REQUEST, str(err)) from None
        if not isinstance(body, dict) or any(key not in body for key in keys):
            raise _Refusal(ErrorKind.BAD_REQUEST, f"{request.path}'s body is a map with {', '.join(keys)}")
        return body

    def _session(self, request: web.Request) -> _Session:
        name = request.match_info["session"]
        with self._sessions_lock:
            session = self.sessions.get(name)
        if session is None:
            raise _Refusal(
                ErrorKind.NO_SESSION, f"no session {name} (closed, or idle past {self.session_timeout_s:g} s)"
            )
        session.used = time.monotonic()
        return session

    async def _call(self, session: _Session | None, function: Callable[[], Any]) -> Any:
        """``function()`` in the pool, under the session's lock; the agent's exception as ``AGENT_ERROR``."""

        def run() -> Any:
            if session is None:
                return function()
            with session.lock:
                return function()

        try:
            return await asyncio.get_running_loop().run_in_executor(None, run)
        except Exception as err:
            LOGGER.exception("the served agent %s raised", self.served.info.agent)
            raise _Refusal(ErrorKind.AGENT_ERROR, f"{type(err).__name__}: {err}") from None

    def _drop_idle(self) -> None:
        limit = time.monotonic() - self.session_timeout_s
        with self._sessions_lock:
            for name in [name for name, session in self.sessions.items() if session.used < limit]:
                del self.sessions[name]

    async def _info(self, request: web.Request) -> web.Response:
        return _answer(self.served.info.to_wire())

    async def _open(self, request: web.Request) -> web.Response:
        body = await self._body(request, "task")
        try:
            task = task_from_wire(body["task"])
        except (KeyError, TypeError, AttributeError):
            raise _Refusal(ErrorKind.BAD_REQUEST, "task is a map with goal, instructions, camera_intrinsics") from None

        def start() -> Agent:
            agent = self.served.make()
            agent.reset(task)
            return agent

        agent = await self._call(None, start)
        self._drop_idle()
        name = secrets.token_hex(16)
        with self._sessions_lock:
            self.sessions[name] = _Session(agent)
        return _answer({"session": name})

    async def _act(self, request: web.Request) -> web.Response:
        session = self._session(request)
        obs = (await self._body(request, "obs"))["obs"]
        action = await self._call(session, lambda: session.agent.act(obs))
        return _answer({"action": {"action": int(action["action"]), "mask": action.get("mask")}})

    async def _follow(self, request: web.Request) -> web.Response:
        session = self._session(request)
        body = await self._body(request, "obs", "action")
        try:
            action = action_from_wire(body["action"])
        except (KeyError, TypeError, ValueError):
            raise _Refusal(ErrorKind.BAD_REQUEST, "action is a map with action (int) and mask (array or nil)") from None
        if self.served.info.follows:
            await self._call(session, lambda: session.agent.follow(body["obs"], action))
        return _answer({})

    async def _debug(self, request: web.Request) -> web.Response:
        session = self._session(request)
        debug = await self._call(session, session.agent.debug_state)
        return _answer({"debug": debug_to_wire(debug)})

    async def _close(self, request: web.Request) -> web.Response:
        session = self._session(request)
        with self._sessions_lock:
            self.sessions.pop(request.match_info["session"], None)
        hook = getattr(session.agent, "episode_summary", None)
        summary = None if hook is None else await self._call(session, hook)
        return _answer({"summary": summary_to_wire(summary)})


async def _serve(server: AgentServer, host: str, port: int, ready: Callable[[int], None], stop: asyncio.Event) -> None:
    runner = web.AppRunner(server.application(), access_log=None)
    await runner.setup()
    try:
        await web.TCPSite(runner, host, port).start()
        ready(runner.addresses[0][1])
        await stop.wait()
    finally:
        await runner.cleanup()


def url_of(host: str, port: int) -> str:
    """The base URL of a server on ``host:port`` (an IPv6 address in brackets)."""
    return f"http://[{host}]:{port}" if ":" in host else f"http://{host}:{port}"


def serve_forever(server: AgentServer, host: str, port: int, ready: Callable[[str], None]) -> None:
    """Runs ``server`` on ``host:port`` (0: a free port) until interrupted; ``ready`` gets its URL
    once it listens. OSError when it cannot listen there."""

    async def main() -> None:
        await _serve(server, host, port, lambda bound: ready(url_of(host, bound)), asyncio.Event())

    try:
        asyncio.run(main())
    except KeyboardInterrupt:
        pass


class RunningServer:
    """``server`` on ``host``, a free port, in a background thread of this process, for the ``with``
    block's time: ``url`` is where to reach it. OSError on entry when it cannot listen."""

    def __init__(self, server: AgentServer, host: str = DEFAULT_HOST):
        self.server = server
        self.host = host
        self.url: str | None = None
        self._loop = asyncio.new_event_loop()
        self._stop: asyncio.Event | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="agent-server", daemon=True)

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)

        def ready(port: int) -> None:
            self.url = url_of(self.host, port)
            self._ready.set()

        async def main() -> None:
            self._stop = asyncio.Event()
            await _serve(self.server, self.host, 0, ready, self._stop)

        try:
            self._loop.run_until_complete(main())
        except BaseException as err:  # handed to __enter__'s caller
            self._error = err
        finally:
            self._ready.set()
            self._loop.close()

    def __enter__(self) -> RunningServer:
        self._thread.start()
        self._ready.wait()
        if self._error is not None:
            raise self._error
        return self

    def __exit__(self, *exc_info) -> None:
        if self._stop is not None and self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join()
