"""Agents over the network (issue 33, item 5): the protocol's encoding, a served agent's sessions
through ``RemoteAgent``, the token, the bind rule, concurrent sessions, the one-line errors, and the
track check of a served agent's requirements; slow: the shipped VSGM served gives the rows it
gives in-process."""

from __future__ import annotations

import json
import os
import runpy
import subprocess
import sys
import threading
from dataclasses import replace
from pathlib import Path

import httpx
import numpy as np
import pytest
from typer.testing import CliRunner

from vsgm_bench.agents.base import AGENTS, AgentDebug, AgentRequirements, AgentTask, EpisodeSummary, GraphView
from vsgm_bench.agents.remote import (
    PROTOCOL_HEADER,
    PROTOCOL_VERSION,
    AgentClient,
    ErrorKind,
    RemoteAgent,
    RemoteAgentError,
    pack,
    unpack,
)
from vsgm_bench.bench import AgentBench, _remote_lines, bench_remote
from vsgm_bench.cli import app
from vsgm_bench.envs.actions import Action
from vsgm_bench.serving import AgentServer, RunningServer, ServedAgent, check_bind

cli = CliRunner()
TOKEN_ENV = "VSGM_TEST_AGENT_TOKEN"
TASK = AgentTask("put an apple in the fridge", ("walk to the apple", "pick it up"), np.eye(3, dtype=np.float32))


def observation(seed: int = 0) -> dict:
    """A synthetic observation with every kind of value a task env's holds."""
    rng = np.random.default_rng(seed)
    return {
        "rgb": rng.integers(0, 256, (6, 5, 3), dtype=np.uint8),
        "depth": rng.random((6, 5), dtype=np.float32),
        "segmentation": rng.integers(0, 9, (6, 5), dtype=np.int32),
        "agent_pose": np.array([1.5, -2.0, 90.0, 30.0], dtype=np.float32),
        "held": np.int64(3),
        "goal": "put an apple in the fridge",
        "instructions": ["walk to the apple", "pick it up"],
    }


class EchoAgent:
    """A stateful stand-in: it counts its acts; its mask is where the red channel is above 127, so
    the action shows the observation arrived intact; it stops at its ``stop_after``-th act."""

    requirements = AgentRequirements(frozenset({"rgb"}))

    def __init__(self, stop_after: int = 3):
        self.stop_after = stop_after

    def reset(self, task: AgentTask) -> None:
        self.task, self.acts, self.followed = task, 0, []

    def act(self, obs: dict) -> dict:
        self.acts += 1
        if self.acts >= self.stop_after:
            return {"action": int(Action.Stop), "mask": None}
        return {"action": int(Action.PickupObject), "mask": obs["rgb"][..., 0] > 127}

    def follow(self, obs: dict, action: dict) -> None:
        self.followed.append(action["action"])

    def debug_state(self) -> AgentDebug:
        return AgentDebug(
            predicted_action="PickupObject",
            mask=np.ones((2, 2), dtype=bool),
            graphs={"current": GraphView(["Apple", "Fridge"], [(0, 1)], [0.25, 0.75])},
            spatial_map=np.full((2, 2), -1, dtype=np.int32),
            expert_step=len(self.followed),
        )

    def episode_summary(self) -> EpisodeSummary:
        return EpisodeSummary((self.task.goal, *self.task.instructions), None, self.acts >= self.stop_after)


class OracleOnlyAgent(EchoAgent):
    requirements = AgentRequirements(frozenset({"rgb", "segmentation", "instance_class"}))


class FailingAgent(EchoAgent):
    def act(self, obs: dict) -> dict:
        raise ValueError(f"no plan for {obs['goal']!r}")


class MeetingAgent(EchoAgent):
    """Acts only once another session's act() is in flight too (``MEETING``): a server that ran
    sessions one after another would time its barrier out."""

    MEETING = threading.Barrier(2, timeout=20)

    def act(self, obs: dict) -> dict:
        self.MEETING.wait()
        return super().act(obs)


@pytest.fixture
def served(monkeypatch):
    """Serves a stand-in (registered under its class name for the test) in this process: ``serve(cls,
    token=None)`` -> a ``RunningServer`` to enter."""
    for stand_in in (EchoAgent, OracleOnlyAgent, FailingAgent, MeetingAgent):
        monkeypatch.setitem(AGENTS, stand_in.__name__, stand_in)

    def serve(stand_in: type, token: str | None = None, **options) -> RunningServer:
        return RunningServer(AgentServer(ServedAgent.load(stand_in.__name__, options), token))

    return serve


def test_messages_round_trip_with_typed_arrays():
    obs = observation()
    back = unpack(pack({"obs": obs, "nothing": None, "nested": [{"flag": True, "ratio": np.float32(0.5)}]}))
    assert back["nothing"] is None and back["nested"] == [{"flag": True, "ratio": 0.5}]
    for key, value in obs.items():
        if isinstance(value, np.ndarray):
            assert back["obs"][key].dtype == value.dtype and back["obs"][key].shape == value.shape
            np.testing.assert_array_equal(back["obs"][key], value)
            assert back["obs"][key].flags.writeable, "agents get writable arrays, as the env's"
        else:
            assert back["obs"][key] == value
    assert unpack(pack({"m": np.zeros((0, 3), dtype=bool)}))["m"].shape == (0, 3)
    with pytest.raises(TypeError, match="no MessagePack form"):
        pack({"x": np.array([object()])})
    with pytest.raises(ValueError, match="not a MessagePack body"):
        unpack(b"\xc1")


def test_an_episode_round_trips_through_a_served_agent(served):
    with served(EchoAgent, stop_after=2) as server:
        remote = RemoteAgent(server.url)
        assert remote.requirements == EchoAgent.requirements
        assert (remote.info.agent, remote.info.checkpoint_sha256, remote.info.options) == (
            "EchoAgent",
            None,
            {"stop_after": 2},
        )
        remote.reset(TASK)
        session = server.server.sessions[remote.session].agent
        assert session.task.goal == TASK.goal and session.task.instructions == TASK.instructions
        np.testing.assert_array_equal(session.task.camera_intrinsics, TASK.camera_intrinsics)
        obs = observation(1)
        remote.follow(obs, {"action": int(Action.MoveAhead), "mask": None})
        action = remote.act(obs)
        assert action["action"] == Action.PickupObject
        np.testing.assert_array_equal(action["mask"], obs["rgb"][..., 0] > 127)
        debug = remote.debug_state()
        assert debug.graphs["current"] == GraphView(["Apple", "Fridge"], [(0, 1)], [0.25, 0.75])
        assert debug.expert_step == 1 and debug.spatial_map.dtype == np.int32 and debug.mask.all()
        assert remote.act(obs) == {"action": int(Action.Stop), "mask": None}
        assert remote.episode_summary() == EpisodeSummary((TASK.goal, *TASK.instructions), None, True)
        assert remote.session is None and server.server.sessions == {}, "the episode's end closes its session"


def test_the_token_is_required_and_checked(served, monkeypatch):
    with served(EchoAgent, token="s3cret") as server:
        with pytest.raises(RemoteAgentError, match="refused the token"):
            RemoteAgent(server.url)
        monkeypatch.setenv(TOKEN_ENV, "wrong")
        with pytest.raises(RemoteAgentError, match="refused the token"):
            RemoteAgent(server.url, token_env=TOKEN_ENV)
        monkeypatch.setenv(TOKEN_ENV, "s3cret")
        remote = RemoteAgent(server.url, token_env=TOKEN_ENV)
        remote.reset(TASK)
        assert remote.act(observation())["action"] == Action.PickupObject
        bare = httpx.post(f"{server.url}/sessions/{remote.session}/act", headers={PROTOCOL_HEADER: "1"}, content=b"")
        assert bare.status_code == 401 and unpack(bare.content)["error"] == ErrorKind.UNAUTHORIZED
    monkeypatch.delenv(TOKEN_ENV)
    with pytest.raises(RemoteAgentError, match=f"{TOKEN_ENV}.*not set"):
        RemoteAgent("http://127.0.0.1:9", token_env=TOKEN_ENV)


def test_only_loopback_listens_without_a_token(monkeypatch):
    check_bind("127.0.0.1", None)
    check_bind("::1", None)
    check_bind("0.0.0.0", "s3cret")
    with pytest.raises(ValueError, match="--token-env"):
        check_bind("0.0.0.0", None)
    result = cli.invoke(app, ["serve-agent", "--agent", "random", "--port", "0", "--host", "0.0.0.0"])
    assert result.exit_code == 2 and "--token-env" in result.output and "Traceback" not in result.output
    monkeypatch.delenv(TOKEN_ENV, raising=False)
    result = cli.invoke(app, ["serve-agent", "--agent", "random", "--port", "0", "--token-env", TOKEN_ENV])
    assert result.exit_code == 2 and f"${TOKEN_ENV}" in result.output


def test_two_sessions_run_at_once_each_with_its_own_agent(served):
    with served(MeetingAgent, stop_after=2) as server:
        remotes = [RemoteAgent(server.url) for _ in range(2)]
        actions: dict[int, list] = {0: [], 1: []}

        def episode(k: int) -> None:
            remotes[k].reset(replace(TASK, goal=f"episode {k}"))
            for _ in range(2):
                actions[k].append(remotes[k].act(observation(k))["action"])

        threads = [threading.Thread(target=episode, args=(k,)) for k in range(2)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        assert actions == {k: [Action.PickupObject, Action.Stop] for k in range(2)}
        goals = {session.agent.task.goal for session in server.server.sessions.values()}
        assert goals == {"episode 0", "episode 1"}
        assert [r.episode_summary().program[0] for r in remotes] == ["episode 0", "episode 1"]


def test_errors_say_what_is_wrong(served):
    with pytest.raises(RemoteAgentError, match="unreachable"):
        RemoteAgent("http://127.0.0.1:9")
    with pytest.raises(RemoteAgentError, match="not a URL|http:// or https://"):
        RemoteAgent("ftp://127.0.0.1:9")
    with served(FailingAgent) as server:
        remote = RemoteAgent(server.url)
        remote.reset(TASK)
        with pytest.raises(RemoteAgentError, match="served agent failed.*ValueError: no plan for 'put an apple"):
            remote.act(observation())
        old = httpx.get(f"{server.url}/info", headers={PROTOCOL_HEADER: str(PROTOCOL_VERSION + 1)})
        assert old.status_code == 400 and unpack(old.content)["error"] == ErrorKind.PROTOCOL
        nonsense = httpx.post(f"{server.url}/sessions", headers={PROTOCOL_HEADER: "1"}, content=b"\xc1")
        assert nonsense.status_code == 400 and unpack(nonsense.content)["error"] == ErrorKind.BAD_REQUEST
        with pytest.raises(RemoteAgentError, match="no session"):
            AgentClient(server.url).request("POST", "/sessions/nobody/act", {"obs": {}})
    with served(EchoAgent) as server:
        with pytest.raises(RemoteAgentError, match="serves EchoAgent.*started against vsgm"):
            RemoteAgent(server.url, served_agent="vsgm", served_checkpoint_sha256="0" * 64)
        server.server.served = ServedAgent(replace(server.server.served.info, protocol=PROTOCOL_VERSION + 1))
        with pytest.raises(
            RemoteAgentError, match=f"speaks protocol {PROTOCOL_VERSION + 1}, this client {PROTOCOL_VERSION}"
        ):
            RemoteAgent(server.url)
    with pytest.raises(ValueError, match="privileged"):
        ServedAgent.load("expert", {})
    with pytest.raises(ValueError, match="skill level"):
        ServedAgent.load("skill-random", {})


def test_run_checks_a_served_agents_requirements_against_the_track(served, tmp_path):
    with served(OracleOnlyAgent) as server:
        common = ["run", "--agent", "remote", "--agent-url", server.url, "--out", str(tmp_path), "--episodes", "1"]
        result = cli.invoke(app, [*common, "--track", "rgbd"])
        assert result.exit_code == 2 and "Traceback" not in result.output
        assert "OracleOnlyAgent (served at" in result.output and "instance_class, segmentation" in result.output
        assert "which the rgbd track does not give" in result.output
    with served(EchoAgent, token="s3cret") as server:
        result = cli.invoke(app, ["run", "--agent", "remote", "--agent-url", server.url, "--out", str(tmp_path)])
        assert result.exit_code == 2 and "refused the token" in result.output and "Traceback" not in result.output
    result = cli.invoke(app, ["run", "--agent", "remote", "--agent-url", "http://127.0.0.1:9", "--out", str(tmp_path)])
    assert result.exit_code == 2 and "unreachable" in result.output
    result = cli.invoke(app, ["run", "--agent", "random", "--agent-url", "http://127.0.0.1:9", "--out", str(tmp_path)])
    assert result.exit_code == 2 and "options of --agent remote" in result.output
    result = cli.invoke(app, ["run", "--agent", "remote", "--out", str(tmp_path)])
    assert result.exit_code == 2 and "needs --agent-url" in result.output


def test_the_reference_client_plays_a_step_with_the_documented_schema_alone(capsys):
    """scripts/agent_client.py (docs/SERVING.md's client, without vsgm_bench) against a served ``random``."""
    client = runpy.run_path(str(Path(__file__).resolve().parents[1] / "scripts" / "agent_client.py"))
    with RunningServer(AgentServer(ServedAgent.load("random", {"stop_probability": 0.0}))) as server:
        action = client["main"](server.url)
    assert 1 <= action["action"] < len(Action) and action["mask"].shape == (300, 300)
    assert capsys.readouterr().out.splitlines() == [
        "random reads rgb",
        f"action {action['action']}, mask {int(action['mask'].sum())} pixels",
        "summary None",
    ]


def test_bench_reports_the_served_agents_overhead_in_its_table():
    stats = {"median_ms": 2.0, "p95_ms": 3.0, "n": 40}
    remote = {"agent": "vsgm", "track": "oracle", "episodes": 2, "in_process": stats, "ratio": 1.5}
    remote |= {"remote": stats | {"median_ms": 3.0}, "overhead_ms": 1.0, "same_results": True}
    remote |= {"load_average_before": [4.0, 3.0, 2.0], "load_average_after": [5.5, 3.0, 2.0]}
    assert _remote_lines(remote)[1:] == [
        "| vsgm act() (oracle track, 2 episodes, load 4.0 -> 5.5) | median | p95 | n |",
        "|---|---|---|---|",
        "| in process | 2.000 ms | 3.000 ms | 40 |",
        "| served on 127.0.0.1 | 3.000 ms | 3.000 ms | 40 |",
        "| served / in process (median) | 1.50x (+1.000 ms per step; same results: yes) | | |",
    ]
    result = cli.invoke(app, ["bench", "--remote"])
    assert result.exit_code == 2 and "--remote is an option of --agent" in result.output


@pytest.mark.slow
def test_bench_remote_times_the_same_episodes_both_ways():
    report = bench_remote(AgentBench("random", episodes=1, width=64, height=64))
    assert report["same_results"] and report["in_process"]["n"] == report["remote"]["n"] > 0
    assert report["ratio"] == report["remote"]["median_ms"] / report["in_process"]["median_ms"]


@pytest.mark.slow
def test_run_relays_the_served_agents_exception_in_one_line(served, tmp_path):
    with served(FailingAgent) as server:
        command = ["run", "--agent", "remote", "--agent-url", server.url, "--out", str(tmp_path), "--episodes", "1"]
        result = cli.invoke(app, [*command, "--tasks", "pick_and_place_simple", "--annotations", "1"])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert "error: the served agent failed" in result.output and "ValueError: no plan for" in result.output


def _served_vsgm(tmp_path: Path) -> tuple[subprocess.Popen, str]:
    """``vsgm-bench serve-agent --agent vsgm`` on a free port, and the URL it prints."""
    command = [sys.executable, "-m", "vsgm_bench.cli", "serve-agent", "--agent", "vsgm", "--port", "0"]
    server = subprocess.Popen(command, stdout=subprocess.PIPE, text=True, env=os.environ | {"OMP_NUM_THREADS": "1"})
    line = server.stdout.readline()
    assert " at http://" in line, line
    return server, line.split(" at ")[1].split(";")[0]


@pytest.mark.slow
def test_vsgm_served_gives_the_rows_it_gives_in_process(tmp_path):
    server, url = _served_vsgm(tmp_path)
    try:
        common = ["--split", "valid_seen", "--tasks", "pick_and_place_simple", "--episodes", "2", "--annotations", "1"]
        for name, agent in (("local", ["--agent", "vsgm"]), ("remote", ["--agent", "remote", "--agent-url", url])):
            run = [sys.executable, "-m", "vsgm_bench.cli", "run", *agent, *common, "--out", str(tmp_path / name)]
            done = subprocess.run(run, capture_output=True, text=True, env=os.environ | {"OMP_NUM_THREADS": "1"})
            assert done.returncode == 0, done.stderr[-2000:]
    finally:
        server.terminate()
        server.wait(timeout=30)
    local, remote = (json.loads((tmp_path / name / "results.json").read_text()) for name in ("local", "remote"))
    assert len(local["episodes"]) == 2 and remote["episodes"] == local["episodes"]
    assert remote["aggregates"] == local["aggregates"]
    options = remote["manifest"]["settings"]["agent_options"]
    assert options["served_agent"] == "vsgm"
    assert options["served_checkpoint_sha256"] == local["manifest"]["checkpoint_sha256"] is not None
