"""A real multi-node Ray run on this machine (issue 33, item 1): a head and a second node, each a
``ray start --block`` process on 127.0.0.1 with its own temp dir, ports, one CPU and a small object
store; ``vsgm-bench run --ray`` lands episodes on both (each row names its node), and with the
second node killed while it runs an episode the run still ends with the serial run's results.
Nothing listens beyond loopback.

Ray keeps a node on 127.0.0.1 only with ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` (its servers bind
127.0.0.1 when the node address is exactly that), and then ``ray start`` refuses to start a second
node; without it, it replaces 127.0.0.1 by the machine's network address and its servers bind every
interface. So the second node is ``ray start``'s own entry point (``ray.scripts.scripts.main``) in a
process where that refusal and that replacement are off (``SECOND_NODE``), and its children, with
the variable at 0, keep 127.0.0.1 as the head's do.

The nodes run in their own sessions and are stopped by the fixture's finalizer (SIGTERM to each
``--block`` process, then SIGKILL to whatever of its process tree outlives it), also when the test
fails. They share a throwaway ``RAY_AUTH_TOKEN`` with the drivers, as in ``test_ray``.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import psutil
import pytest
from test_ray import RAY, _listening, _stop, _tree

from vsgm_bench.core.net import free_port
from vsgm_bench.core.workers import is_loopback
from vsgm_bench.evaluation.metrics import EpisodeResult
from vsgm_bench.evaluation.runner import EPISODES_NAME, JOBS_DIR, RESULTS_NAME

VSGM_BENCH = Path(sys.executable).parent / "vsgm-bench"
NODE_CPUS = 1
OBJECT_STORE_BYTES = 100 * 1024 * 1024
"""Ray's smallest object store is 75 MiB; results are a few kB."""
WORKER_PORTS = 8
"""Ports per node for its Ray worker processes (``--min-worker-port`` .. ``--max-worker-port``)."""
START_S = 120
"""How long a node may take to start on a loaded machine."""
RUN_S = 900
"""How long one run of the test's episodes may take."""
EPISODES = 5
RUN = [
    "run",
    "--agent",
    "expert",
    "--split",
    "valid_seen",
    "--tasks",
    "pick_and_place_simple",
    "--episodes",
    str(EPISODES),
    "--annotations",
    "1",
]
SECOND_NODE = (
    "import ray._private.ray_constants as constants, ray._private.services as services; "
    "constants.ENABLE_RAY_CLUSTER = True; services.resolve_ip_for_localhost = lambda host: host; "
    "from ray.scripts.scripts import main; main()"
)
"""``ray start`` for a node that joins a head on 127.0.0.1 and stays there (the module's doc)."""
TASK_TITLE = "ray::_ray_task"
"""The process title of a Ray worker while it runs one of ``core.workers``' tasks."""


def _free_range(count: int) -> int:
    """The first of ``count`` consecutive ports that are free now."""
    while True:
        first = free_port()
        if first + count < 65536 and all(_port_free(first + k) for k in range(count)):
            return first


def _port_free(port: int) -> bool:
    with socket.socket() as probe:
        try:
            probe.bind(("127.0.0.1", port))
        except OSError:
            return False
        return True


@dataclass
class Node:
    """A ``ray start --block`` process and its log."""

    process: subprocess.Popen
    log: Path

    def tree(self) -> list[psutil.Process]:
        return _tree(psutil.Process(self.process.pid)) if self.process.poll() is None else []

    def running_a_task(self) -> bool:
        """One of its Ray worker processes runs a task now."""
        for process in self.tree():
            try:
                if " ".join(process.cmdline()).startswith(TASK_TITLE):
                    return True
            except psutil.NoSuchProcess:
                continue
        return False

    def kill(self) -> None:
        """SIGKILL to the node's whole process tree (raylet, object store, workers): a machine lost."""
        for process in self.tree():
            try:
                process.send_signal(signal.SIGKILL)
            except psutil.NoSuchProcess:
                continue
        self.process.wait(timeout=30)


@dataclass
class LoopbackCluster:
    """A head and more nodes on 127.0.0.1, each started by ``add``; ``stop`` ends them all."""

    root: Path
    env: dict[str, str]
    port: int = field(default_factory=free_port)
    nodes: list[Node] = field(default_factory=list)

    @property
    def address(self) -> str:
        return f"127.0.0.1:{self.port}"

    def add(self) -> Node:
        """Starts the head (the first call) or a node joining it, and waits until it is up."""
        name = f"node{len(self.nodes)}"
        temp = self.root / name
        workers = _free_range(WORKER_PORTS)
        ports = {
            "--node-manager-port": free_port(),
            "--object-manager-port": free_port(),
            "--metrics-export-port": free_port(),
            "--dashboard-agent-listen-port": free_port(),
            "--dashboard-agent-grpc-port": free_port(),
            "--runtime-env-agent-port": free_port(),
            "--min-worker-port": workers,
            "--max-worker-port": workers + WORKER_PORTS - 1,
        }
        role = (
            [
                "--head",
                f"--port={self.port}",
                "--include-dashboard=false",
            ]
            if not self.nodes
            else [f"--address={self.address}"]
        )
        command = [
            *([str(RAY)] if not self.nodes else [sys.executable, "-c", SECOND_NODE]),
            "start",
            *role,
            "--node-ip-address=127.0.0.1",
            f"--num-cpus={NODE_CPUS}",
            f"--object-store-memory={OBJECT_STORE_BYTES}",
            f"--temp-dir={temp}",
            "--disable-usage-stats",
            *(f"{option}={value}" for option, value in ports.items()),
            "--block",
        ]
        log = self.root / f"{name}.log"
        with open(log, "w") as handle:
            process = subprocess.Popen(
                command, env=self.env, stdout=handle, stderr=subprocess.STDOUT, start_new_session=True
            )
        node = Node(process, log)
        self.nodes.append(node)
        deadline = time.monotonic() + START_S
        while "Ray runtime started" not in log.read_text():
            assert process.poll() is None, f"{name}: ray start exited with {process.returncode}: {log.read_text()}"
            assert time.monotonic() < deadline, f"{name} not started after {START_S} s: {log.read_text()[-2000:]}"
            time.sleep(0.5)
        return node

    def stop(self) -> None:
        for node in reversed(self.nodes):
            _stop(node.process)
        shutil.rmtree(self.root, ignore_errors=True)


@pytest.fixture
def cluster(monkeypatch, request):
    """A ``LoopbackCluster`` with no node yet: the test adds them; the finalizer stops them all."""
    monkeypatch.setenv("RAY_AUTH_TOKEN", secrets.token_hex(32))
    env = os.environ | {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_USAGE_STATS_ENABLED": "0"}
    root = Path(tempfile.mkdtemp(prefix="vsgm-ray-", dir="/tmp"))  # Ray's socket paths must stay short
    started = LoopbackCluster(root, env)
    request.addfinalizer(started.stop)
    return started


def _run(out: Path, *options: str) -> subprocess.Popen:
    env = os.environ | {"OMP_NUM_THREADS": "1"}
    return subprocess.Popen(
        [str(VSGM_BENCH), *RUN, "--out", str(out), *options],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def _finish(run: subprocess.Popen) -> None:
    try:
        output, _ = run.communicate(timeout=RUN_S)
    except subprocess.TimeoutExpired:
        run.kill()
        output, _ = run.communicate()
    assert run.returncode == 0, output[-3000:]


def _comparable(out: Path) -> dict:
    """A run's results.json without what differs from machine to machine: where each row ran, how
    long the run took and the ``--workers`` / ``--ray`` settings."""
    report = json.loads((out / RESULTS_NAME).read_text())
    del report["timing"]
    report["config"] = {key: value for key, value in report["config"].items() if key not in ("workers", "ray")}
    report["episodes"] = [{key: value for key, value in row.items() if key != "node"} for row in report["episodes"]]
    return report


def _nodes(out: Path) -> list[str]:
    return [row["node"] for row in json.loads((out / RESULTS_NAME).read_text())["episodes"]]


@pytest.mark.slow
def test_episodes_land_on_two_nodes_and_a_killed_node_changes_no_result(cluster, tmp_path):
    cluster.add()
    second = cluster.add()
    serial = tmp_path / "serial"
    _finish(_run(serial))

    both = tmp_path / "both"
    _finish(_run(both, "--ray", cluster.address))
    nodes = _nodes(both)
    hostname = socket.gethostname()
    assert len(set(nodes)) == 2 and all(node.startswith(f"{hostname}/") for node in nodes), nodes
    assert _comparable(both) == _comparable(serial)
    assert "node" in (both / EPISODES_NAME).read_text().splitlines()[0].split(",")

    pids = {p.pid for node in cluster.nodes for p in node.tree()}
    assert [s for s in _listening(pids) if not is_loopback(s[1])] == []

    killed = tmp_path / "killed"
    run = _run(killed, "--ray", cluster.address)
    deadline = time.monotonic() + RUN_S
    while not second.running_a_task():
        assert run.poll() is None, f"the run ended before the second node ran a task: {run.communicate()[0][-3000:]}"
        assert time.monotonic() < deadline, "the second node ran no task"
        time.sleep(0.2)
    done_before = len(list((killed / JOBS_DIR).glob("*.json")))
    second.kill()
    _finish(run)
    assert done_before < EPISODES
    assert _comparable(killed) == _comparable(serial)
    assert set(_nodes(killed)) <= set(nodes)


def test_a_row_names_its_node_only_when_it_has_one_and_equality_ignores_it():
    serial = EpisodeResult("valid_seen/x/0", "pick_and_place_simple", True, 1, 1, 5, 5)
    on_ray = EpisodeResult("valid_seen/x/0", "pick_and_place_simple", True, 1, 1, 5, 5, node="host/abc")
    assert "node" not in serial.to_dict() and on_ray.to_dict()["node"] == "host/abc"
    assert on_ray == serial
    assert EpisodeResult.from_dict(on_ray.to_dict()).node == "host/abc"
    assert EpisodeResult.from_dict(serial.to_dict()).node is None
