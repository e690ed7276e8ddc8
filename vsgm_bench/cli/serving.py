"""``vsgm-bench serve-agent``: a registered agent served over the network (``vsgm_bench.serving``,
docs/SERVING.md), and the checks of ``run --agent remote``'s options."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from vsgm_bench.cli.common import (
    AgentOptions,
    Checkpoint,
    PerceptionName,
    check_agent,
    fail,
    parse_agent_options,
    takes_perception,
)

if TYPE_CHECKING:
    from vsgm_bench.agents.base import Track

app = typer.Typer()


def token_of(variable: str | None, option: str) -> str | None:
    """The token held by the environment variable ``variable`` (``option`` names it); None when no
    variable is named; a one-line error when it is named but not set."""
    from vsgm_bench.agents.remote import RemoteAgentError, token_from_env

    try:
        return token_from_env(variable)
    except RemoteAgentError as err:
        fail(f"{option} {variable}: {err}")


@app.command("serve-agent")
def serve_agent(
    agent: str = typer.Option(..., "--agent", help="Registered agent to serve (a low-level one, not privileged)."),
    port: int = typer.Option(..., "--port", min=0, max=65535, help="Port to listen on (0: a free one, printed)."),
    checkpoint: Checkpoint = None,
    perception: PerceptionName = None,
    agent_option: AgentOptions = None,
    host: str = typer.Option(
        "127.0.0.1",
        "--host",
        help="Address to listen on; any but a loopback one needs --token-env (other machines could reach it).",
    ),
    token_env: str | None = typer.Option(
        None,
        "--token-env",
        metavar="NAME",
        help="The environment variable holding the token every request must carry (Authorization: Bearer).",
    ),
    session_timeout: float = typer.Option(
        600.0, "--session-timeout", min=1.0, metavar="SECONDS", help="Drop a session idle this long (a dead client's)."
    ),
) -> None:
    """Serves an agent over HTTP (docs/SERVING.md) for `vsgm-bench run --agent remote --agent-url URL`
    and for clients in any language: one session per episode, several at once."""
    from vsgm_bench.core.runtime import configure_threads
    from vsgm_bench.serving import AgentServer, ServedAgent, check_bind, serve_forever

    if perception is not None and not takes_perception(agent):
        fail(f"--perception is an option of the learned agents and the modular agent, which perceive; not of {agent}")
    check_agent(agent, checkpoint, None, perception)
    options: dict[str, Any] = ({"checkpoint": str(checkpoint)} if checkpoint else {}) | (
        {"perception": perception} if perception else {}
    )
    options |= parse_agent_options(agent, agent_option or [], options)
    token = token_of(token_env, "--token-env")
    try:
        check_bind(host, token)
    except ValueError as err:
        fail(str(err))
    configure_threads()
    try:
        served = ServedAgent.load(agent, options)
    except (ValueError, TypeError) as err:
        fail(str(err))
    server = AgentServer(served, token, session_timeout)

    def ready(url: str) -> None:
        digest = served.info.checkpoint_sha256
        typer.echo(
            f"serving {agent}{f' (checkpoint {digest[:12]})' if digest else ''} at {url}"
            f"{' (token required)' if token else ''}; evaluate it with "
            f"`vsgm-bench run --agent remote --agent-url {url}{' --agent-token-env NAME' if token else ''}`; "
            "Ctrl-C stops it"
        )

    try:
        serve_forever(server, host, port, ready)
    except OSError as err:
        fail(f"cannot listen on {host}:{port}: {err.strerror or err}")


def remote_agent_options(url: str | None, token_env: str | None, track: Track) -> dict[str, Any]:
    """``run --agent remote``'s agent options: the server's URL and token variable, and the agent it
    serves (name, checkpoint digest), which the run's settings and manifest record. The served
    agent's declared requirements are checked against ``track`` as a local agent's are
    (``check_track``, which the runner calls again on each episode's agent). A one-line error for
    a server that is unreachable, refuses the token or speaks another protocol version."""
    from vsgm_bench.agents.base import check_track
    from vsgm_bench.agents.remote import RemoteAgent, RemoteAgentError

    if url is None:
        fail("the remote agent needs --agent-url, its server's (`vsgm-bench serve-agent`), e.g. http://127.0.0.1:8765")
    token_of(token_env, "--agent-token-env")
    options = {"url": url} | ({"token_env": token_env} if token_env else {})
    try:
        remote = RemoteAgent(**options)
    except RemoteAgentError as err:
        fail(str(err))
    served = remote.info
    remote.client.close()
    try:
        check_track(f"{served.agent} (served at {url})", served.requirements, track)
    except ValueError as err:
        fail(str(err))
    return options | {"served_agent": served.agent, "served_checkpoint_sha256": served.checkpoint_sha256}


def check_remote_flags(agent: str, url: str | None, token_env: str | None, checkpoint: Path | None) -> None:
    """``--agent-url`` and ``--agent-token-env`` go with ``--agent remote`` only, ``--checkpoint`` not
    with it (the server's own option); a one-line error otherwise."""
    from vsgm_bench.agents.remote import AGENT_NAME

    if agent != AGENT_NAME and (url is not None or token_env is not None):
        fail(f"--agent-url and --agent-token-env are options of --agent {AGENT_NAME}, not of {agent}")
    if agent == AGENT_NAME and checkpoint is not None:
        fail("--checkpoint of a served agent is the server's: `vsgm-bench serve-agent --agent NAME --checkpoint PATH`")
