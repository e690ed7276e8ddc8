"""Ray scale-out: episodes run as Ray tasks on a head listening on 127.0.0.1 equal the serial run;
bad ``--ray`` addresses are one-line errors.

The head is ``ray start --head --block`` in its own session, so the test stops it (and every
process it started) by pid. This Ray enables token authentication by default: the head and the
driver share a throwaway token through ``RAY_AUTH_TOKEN``, so nothing is written to ``~/.ray``.
"""

from __future__ import annotations

import os
import secrets
import socket
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from typer.testing import CliRunner

from vsgm_bench.cli import app
from vsgm_bench.core.net import free_port
from vsgm_bench.core.workers import RayAddressError, check_ray_address, is_loopback, parse_ray_address
from vsgm_bench.evaluation.runner import RunSpec, run_jobs

RAY = Path(sys.executable).parent / "ray"

AUTH_TOKEN = secrets.token_hex(32)
"""The token of every test's loopback head (``RAY_AUTH_TOKEN``): a process reads its Ray token once,
so a pytest process that joined one head is refused by a later head with another token."""


def _tree(process: psutil.Process) -> list[psutil.Process]:
    try:
        return [process, *process.children(recursive=True)]
    except psutil.NoSuchProcess:
        return []


def _listening(pids: set[int]) -> list[tuple[int, str, int]]:
    return [
        (c.pid, c.laddr.ip, c.laddr.port)
        for c in psutil.net_connections("inet")
        if c.pid in pids and c.status == psutil.CONN_LISTEN
    ]


def _stop(head: subprocess.Popen) -> None:
    """SIGTERM to the ``--block`` process, which stops the servers it started; whatever of its
    process tree outlives that gets SIGKILL."""
    started = _tree(psutil.Process(head.pid)) if head.poll() is None else []
    head.terminate()
    try:
        head.wait(timeout=60)
    except subprocess.TimeoutExpired:
        pass
    _, alive = psutil.wait_procs(started, timeout=10)
    for process in alive:
        process.kill()
    psutil.wait_procs(alive, timeout=10)
    head.wait()


HEAD_START_S = 120
"""How long ``start_head`` waits for ``ray start`` to report the runtime started."""


def start_head(log: Path, cpus: int) -> tuple[subprocess.Popen, int]:
    """``ray start --head --block`` on 127.0.0.1 (a free port, no dashboard, ``cpus`` CPUs) in its own
    session, its output in ``log``: (the process, its port) once it reports the runtime started.
    The caller sets ``RAY_AUTH_TOKEN`` to ``AUTH_TOKEN`` first and stops it with ``_stop``."""
    env = os.environ | {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_USAGE_STATS_ENABLED": "0"}
    port = free_port()
    with open(log, "w") as handle:
        head = subprocess.Popen(
            [
                str(RAY),
                "start",
                "--head",
                "--node-ip-address=127.0.0.1",
                f"--port={port}",
                "--include-dashboard=false",
                f"--num-cpus={cpus}",
                "--block",
            ],
            env=env,
            stdout=handle,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    deadline = time.monotonic() + HEAD_START_S
    while "Ray runtime started" not in log.read_text():
        if head.poll() is not None or time.monotonic() > deadline:
            _stop(head)
            raise AssertionError(f"no Ray head on port {port} (exit code {head.returncode}): {log.read_text()[-2000:]}")
        time.sleep(0.5)
    return head, port


@pytest.fixture
def ray_head(tmp_path, monkeypatch, request):
    """A one-machine Ray head on 127.0.0.1 with 2 CPUs: (port, its process)."""
    monkeypatch.setenv("RAY_AUTH_TOKEN", AUTH_TOKEN)
    head, port = start_head(tmp_path / "ray.log", cpus=2)
    request.addfinalizer(lambda: _stop(head))
    return port, head


@pytest.mark.slow
def test_ray_tasks_on_a_loopback_head_match_the_serial_run(ray_head):
    port, head = ray_head
    jobs = RunSpec(
        agent="expert", split="valid_seen", tasks=("pick_and_place_simple",), episodes_per_type=2, annotations=1
    ).jobs()
    on_ray = [r for r, _ in run_jobs(jobs, ray_address=f"127.0.0.1:{port}")]
    listening = _listening({p.pid for p in _tree(psutil.Process(head.pid))} | {os.getpid()})
    serial = [r for r, _ in run_jobs(jobs, workers=1)]
    assert len(on_ray) == 2 and on_ray == serial
    assert port in {p for _, _, p in listening}
    assert [s for s in listening if not is_loopback(s[1])] == []


@pytest.mark.parametrize("address", ["nohost", "host:", ":6379", "host:0", "host:65536", "host:port", "[::1]"])
def test_malformed_ray_addresses_are_rejected(address):
    with pytest.raises(RayAddressError, match="is neither HOST:PORT nor 'local'"):
        parse_ray_address(address)


def test_ray_addresses_parse():
    assert parse_ray_address("local") is None
    assert parse_ray_address("127.0.0.1:6379") == ("127.0.0.1", 6379)
    assert parse_ray_address("[::1]:10001") == ("::1", 10001)


def test_an_address_where_no_head_listens_is_rejected():
    with socket.socket() as bound:
        bound.bind(("127.0.0.1", 0))
        port = bound.getsockname()[1]
        with pytest.raises(RayAddressError, match=f"no Ray head answers at 127.0.0.1:{port}"):
            check_ray_address(f"127.0.0.1:{port}")


def test_run_with_an_unreachable_head_fails_in_one_line():
    result = CliRunner().invoke(app, ["run", "--ray", "nohost:1", "--episodes", "1"])
    assert result.exit_code == 2 and result.output.startswith("error: no Ray head answers at nohost:1")
    assert "Traceback" not in result.output and len(result.output.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "host, loopback",
    [
        ("127.0.0.1", True),
        ("::1", True),
        ("::ffff:127.0.0.1", True),
        ("localhost", True),
        ("10.0.0.5", False),
        ("::ffff:10.0.0.5", False),
        ("nohost", False),
    ],
)
def test_loopback_includes_ipv4_mapped_addresses(host, loopback):
    assert is_loopback(host) is loopback
