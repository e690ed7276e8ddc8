"""Agents over the network: the agent-serving protocol and its client, the ``remote`` agent.

``vsgm-bench serve-agent`` (``vsgm_bench.serving``) serves a registered agent over HTTP;
``vsgm-bench run --agent remote --agent-url URL`` evaluates it with ``RemoteAgent``, which forwards
each observation and returns the served agent's action, so that the policy can live in its own
process or on its own (GPU) machine and serve several env workers at once, as openpi's websocket
policy server does (Black et al., "pi0", arXiv:2410.24164; its ``msgpack_numpy`` array encoding is
the one used here). The protocol (docs/SERVING.md gives it in full, for clients in any language):

- Every body is MessagePack (``pack``/``unpack``); a numpy array is the map
  ``{"__ndarray__": true, "data": <bin: C-order bytes>, "dtype": <numpy dtype str, e.g. "<f4">,
  "shape": [..]}``. Every request carries ``PROTOCOL_HEADER: PROTOCOL_VERSION`` and, when the
  server has a token, ``Authorization: Bearer TOKEN``.
- ``GET /info``: the served agent (``ServerInfo``: its name, options, checkpoint digest and
  declared ``AgentRequirements``), which the runner checks against the track as a local agent's.
- One session per episode: ``POST /sessions`` with the episode's ``AgentTask`` (the served agent
  is made and reset) -> ``{"session": ID}``; ``POST /sessions/ID/act`` with ``{"obs": ..}`` ->
  ``{"action": {"action": int, "mask": (H, W) bool array or nil}}``; ``POST /sessions/ID/follow``
  (teacher forcing, when the agent has the hook); ``GET /sessions/ID/debug`` (replays);
  ``DELETE /sessions/ID`` -> ``{"summary": EpisodeSummary or nil}`` ends it.
- An error is an HTTP status with ``{"error": ErrorKind, "message": str}``.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np

from vsgm_bench.agents.base import (
    ActionLevel,
    AgentDebug,
    AgentRequirements,
    AgentTask,
    EpisodeSummary,
    GraphView,
    LowAction,
    register_agent,
)

AGENT_NAME = "remote"
"""The registered name of the client agent (``run --agent remote``)."""
PROTOCOL_VERSION = 1
"""The protocol's version; a server answers a request of another version with ``ErrorKind.PROTOCOL``."""
PROTOCOL_HEADER = "VSGM-Protocol"
"""The request header that carries the client's ``PROTOCOL_VERSION``."""
CONTENT_TYPE = "application/msgpack"
"""Every body's media type."""
NDARRAY_KEY = "__ndarray__"
"""The key that marks an encoded numpy array (openpi's ``msgpack_numpy``)."""
DEFAULT_TIMEOUT_S = 120.0
"""A request's limit by default: a session's start makes the served agent (a learned one loads its
checkpoint), an act() of a loaded machine can take seconds."""


class ErrorKind(StrEnum):
    """Why a server refused a request (the error body's ``error``)."""

    UNAUTHORIZED = "unauthorized"
    """No token or a wrong one (HTTP 401)."""
    PROTOCOL = "protocol"
    """The request's ``PROTOCOL_HEADER`` is missing or another version (HTTP 400)."""
    BAD_REQUEST = "bad_request"
    """The body is not MessagePack of the endpoint's schema (HTTP 400)."""
    NO_SESSION = "no_session"
    """The session does not exist: never opened, closed, or dropped after ``--session-timeout`` idle (HTTP 404)."""
    AGENT_ERROR = "agent_error"
    """The served agent raised; the message is its exception's (HTTP 500)."""


class RemoteAgentError(RuntimeError):
    """The agent server cannot be used: unreachable, a wrong token, another protocol version, another
    served agent than the run's, or the served agent raised (its message relayed)."""


def _encode(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        if value.dtype.hasobject:
            raise TypeError(f"an array of Python objects ({value.dtype}) has no MessagePack form")
        return {NDARRAY_KEY: True, "data": value.tobytes(), "dtype": value.dtype.str, "shape": list(value.shape)}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    raise TypeError(f"a {type(value).__name__} has no MessagePack form")


def _decode(value: dict[str, Any]) -> Any:
    if value.get(NDARRAY_KEY) is True:
        # a copy: agents get writable arrays, as the env's are
        return np.frombuffer(value["data"], dtype=np.dtype(value["dtype"])).reshape(value["shape"]).copy()
    return value


def pack(value: Any) -> bytes:
    """``value`` as MessagePack: maps, lists (tuples too), strings, numbers, bools, nil, bytes, and
    numpy arrays as typed binary (``NDARRAY_KEY``); numpy scalars as numbers. TypeError otherwise."""
    import msgpack

    return msgpack.packb(value, default=_encode, use_bin_type=True)


def unpack(data: bytes) -> Any:
    """``pack``'s inverse (tuples come back as lists); ValueError when ``data`` is not MessagePack."""
    import msgpack

    try:
        return msgpack.unpackb(data, object_hook=_decode, raw=False)
    except (msgpack.ExtraData, msgpack.FormatError, msgpack.StackError, ValueError, TypeError, KeyError) as err:
        raise ValueError(f"not a MessagePack body of this protocol: {err}") from None


def requirements_to_wire(requirements: AgentRequirements) -> dict[str, Any]:
    """``AgentRequirements`` as the protocol sends it."""
    return {
        "channels": sorted(requirements.channels),
        "privileged": requirements.privileged,
        "level": requirements.level.value,
    }


def requirements_from_wire(data: dict[str, Any]) -> AgentRequirements:
    return AgentRequirements(frozenset(data["channels"]), bool(data["privileged"]), ActionLevel(data["level"]))


def task_to_wire(task: AgentTask) -> dict[str, Any]:
    """An episode's ``AgentTask`` as the protocol sends it (never the env: a served agent is not privileged)."""
    return {"goal": task.goal, "instructions": list(task.instructions), "camera_intrinsics": task.camera_intrinsics}


def task_from_wire(data: dict[str, Any]) -> AgentTask:
    return AgentTask(data["goal"], tuple(data["instructions"]), data.get("camera_intrinsics"))


def action_from_wire(data: dict[str, Any]) -> LowAction:
    """A low-level action back from the wire: ``action`` an int, ``mask`` a (H, W) bool array or None."""
    mask = data.get("mask")
    return {"action": int(data["action"]), "mask": None if mask is None else np.asarray(mask, dtype=bool)}


def debug_to_wire(debug: AgentDebug) -> dict[str, Any]:
    """An ``AgentDebug`` as the protocol sends it: every field but ``chat`` (the skill level's)."""
    values = {name: getattr(debug, name) for name in AgentDebug.__dataclass_fields__ if name not in ("chat", "graphs")}
    return values | {"graphs": {name: asdict(graph) for name, graph in debug.graphs.items()}}


def debug_from_wire(data: dict[str, Any]) -> AgentDebug:
    graphs = {
        name: GraphView(graph["labels"], [tuple(edge) for edge in graph["edges"]], graph["attention"])
        for name, graph in data["graphs"].items()
    }
    return AgentDebug(**{name: value for name, value in data.items() if name != "graphs"}, graphs=graphs)


def summary_to_wire(summary: EpisodeSummary | None) -> dict[str, Any] | None:
    return (
        None
        if summary is None
        else {"program": list(summary.program), "cause": summary.cause, "finished": summary.finished}
    )


@dataclass(frozen=True)
class ServerInfo:
    """What ``GET /info`` tells of the served agent."""

    protocol: int
    """The server's ``PROTOCOL_VERSION``."""
    agent: str
    """The served agent's registered name."""
    options: dict[str, Any]
    """The keywords it is made with (its checkpoint's path included, when one was given)."""
    checkpoint_sha256: str | None
    """The SHA-256 of the checkpoint it acts with (``evaluation.runner.checkpoint_sha256``); None when it has none."""
    requirements: AgentRequirements
    """What it declares it needs (``Agent.requirements``): the runner checks them against the track."""
    follows: bool = False
    """It has the ``follow(obs, action)`` hook (teacher forcing in the subgoal evaluation)."""
    summarizes: bool = False
    """It has the ``episode_summary()`` hook."""

    def to_wire(self) -> dict[str, Any]:
        return asdict(self) | {"requirements": requirements_to_wire(self.requirements)}

    @classmethod
    def from_wire(cls, data: dict[str, Any]) -> ServerInfo:
        """Reads ``to_wire``'s map back; KeyError, TypeError or ValueError when it is not one."""
        return cls(**(data | {"requirements": requirements_from_wire(data["requirements"])}))


@dataclass
class AgentClient:
    """The protocol's HTTP client: one server, one connection kept open (httpx)."""

    url: str
    """The server's base URL, e.g. ``http://127.0.0.1:8765``."""
    token: str | None = None
    """The server's token (``Authorization: Bearer``), None when it has none."""
    timeout_s: float = DEFAULT_TIMEOUT_S
    _http: Any = field(default=None, init=False, repr=False)

    def __post_init__(self):
        import httpx

        try:
            parsed = httpx.URL(self.url)
        except httpx.InvalidURL as err:
            raise RemoteAgentError(f"agent URL {self.url!r} is not a URL: {err}") from None
        if parsed.scheme not in ("http", "https") or not parsed.host:
            raise RemoteAgentError(f"agent URL must be http:// or https:// with a host, got {self.url!r}")
        headers = {PROTOCOL_HEADER: str(PROTOCOL_VERSION), "Content-Type": CONTENT_TYPE, "Accept": CONTENT_TYPE}
        if self.token is not None:
            headers["Authorization"] = f"Bearer {self.token}"
        self._http = httpx.Client(base_url=self.url.rstrip("/"), headers=headers, timeout=self.timeout_s)

    def request(self, method: str, path: str, body: dict[str, Any] | None = None) -> dict[str, Any]:
        """The server's answer to ``method path`` with ``body``; RemoteAgentError saying why when
        there is none: the server unreachable or too slow, a wrong token, another protocol version,
        an unknown session, or the served agent's exception (its message)."""
        import httpx

        try:
            reply = self._http.request(method, path, content=None if body is None else pack(body))
        except httpx.TimeoutException:
            raise RemoteAgentError(
                f"the agent server at {self.url} did not answer {method} {path} within {self.timeout_s:g} s"
            ) from None
        except httpx.HTTPError as err:
            raise RemoteAgentError(
                f"the agent server at {self.url} is unreachable: {err or type(err).__name__}"
            ) from None
        try:
            answer = unpack(reply.content)
        except ValueError:
            answer = None
        if not isinstance(answer, dict):
            raise RemoteAgentError(
                f"{self.url} is not a vsgm-bench agent server: {method} {path} answered HTTP {reply.status_code} "
                f"with a body that is not a MessagePack map"
            )
        if reply.is_success:
            return answer
        kind, message = answer.get("error"), answer.get("message", "")
        if kind == ErrorKind.UNAUTHORIZED:
            raise RemoteAgentError(
                f"the agent server at {self.url} refused the token: {message} (pass the server's token with "
                "--agent-token-env NAME, the environment variable that holds it)"
            )
        if kind == ErrorKind.AGENT_ERROR:
            raise RemoteAgentError(f"the served agent failed ({self.url}): {message}")
        raise RemoteAgentError(f"the agent server at {self.url} answered HTTP {reply.status_code}: {message}")

    def info(self) -> ServerInfo:
        """``GET /info``, checked for the protocol's version."""
        answer = self.request("GET", "/info")
        try:
            info = ServerInfo.from_wire(answer)
        except (KeyError, TypeError, ValueError):
            raise RemoteAgentError(
                f"the agent server at {self.url} sent an /info of another schema: {answer}"
            ) from None
        if info.protocol != PROTOCOL_VERSION:
            raise RemoteAgentError(
                f"the agent server at {self.url} speaks protocol {info.protocol}, this client {PROTOCOL_VERSION}; "
                "run the same vsgm-bench version on both sides"
            )
        return info

    def close(self) -> None:
        self._http.close()


def token_from_env(name: str | None) -> str | None:
    """The token held by the environment variable ``name`` (None: no token); RemoteAgentError when
    it is named but not set."""
    if name is None:
        return None
    token = os.environ.get(name)
    if not token:
        raise RemoteAgentError(f"the environment variable ${name}, named to hold the agent server's token, is not set")
    return token


@register_agent(AGENT_NAME)
class RemoteAgent:
    """An agent served by ``vsgm-bench serve-agent`` at ``url``: each observation goes to the server
    whole, as a local agent gets it, and the served agent's action comes back. Made, it fetches
    the server's ``ServerInfo``: its ``requirements`` are the served agent's, checked by the runner
    as a local agent's (``check_track``). One server session per episode: ``reset`` opens it
    (closing the previous one), ``episode_summary`` closes it.

    Args:
        url: the server's base URL (``run --agent-url``).
        token_env: the environment variable holding the server's token (``run --agent-token-env``);
            the run's settings keep the name, never the token.
        served_agent, served_checkpoint_sha256: what the run was started against (``run`` records
            them in the run's settings and manifest): a server that now serves another agent or
            checkpoint is refused, so that a resumed run cannot mix two agents' rows.
        timeout_s: one request's limit.
    """

    def __init__(
        self,
        url: str,
        token_env: str | None = None,
        served_agent: str | None = None,
        served_checkpoint_sha256: str | None = None,
        timeout_s: float = DEFAULT_TIMEOUT_S,
    ):
        self.client = AgentClient(url, token_from_env(token_env), timeout_s)
        self.info = self.client.info()
        served = (self.info.agent, self.info.checkpoint_sha256)
        if served_agent is not None and served != (served_agent, served_checkpoint_sha256):
            raise RemoteAgentError(
                f"the agent server at {url} serves {served[0]} (checkpoint {served[1]}), this run was started "
                f"against {served_agent} (checkpoint {served_checkpoint_sha256})"
            )
        self.requirements = self.info.requirements
        self.session: str | None = None
        self.summary: EpisodeSummary | None = None

    def _session_path(self, suffix: str = "") -> str:
        if self.session is None:
            raise RemoteAgentError("the remote agent has no session: reset() starts one")
        return f"/sessions/{self.session}{suffix}"

    def reset(self, task: AgentTask) -> None:
        if self.session is not None:
            self._close()
        self.summary = None
        self.session = str(self.client.request("POST", "/sessions", {"task": task_to_wire(task)})["session"])

    def act(self, obs: dict[str, Any]) -> LowAction:
        return action_from_wire(self.client.request("POST", self._session_path("/act"), {"obs": obs})["action"])

    def follow(self, obs: dict[str, Any], action: LowAction) -> None:
        """Teacher forcing (``evaluate_subgoal``): forwarded when the served agent has the hook."""
        if self.info.follows:
            self.client.request("POST", self._session_path("/follow"), {"obs": obs, "action": action})

    def debug_state(self) -> AgentDebug:
        return debug_from_wire(self.client.request("GET", self._session_path("/debug"))["debug"])

    def _close(self) -> None:
        answer = self.client.request("DELETE", self._session_path())
        self.session = None
        summary = answer.get("summary")
        self.summary = None if summary is None else EpisodeSummary.from_dict(summary)

    def episode_summary(self) -> EpisodeSummary | None:
        """The served agent's account of the episode (None when it has no such hook); ends the session."""
        if self.session is not None:
            self._close()
        return self.summary
