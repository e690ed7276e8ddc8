"""A real model end to end (issue 32, item 4): SmolLM2-135M-Instruct served by ``vsgm_bench.local_llm``
(transformers' OpenAI-compatible server on 127.0.0.1, the ``local-llm`` extra), the llm agent run on it at
the skill and text levels through ``vsgm-bench run``. The test asserts that each run completes with its
accounting (EB's planner_steps, planner_output_errors and invalid actions, consistent with the recorded
exchanges), not a score; the server is stopped when the test ends, on a failure too. Fast: the run
options, and the missing extra's one-line error."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from vsgm_bench.agents.base import ActionLevel
from vsgm_bench.cli import app
from vsgm_bench.core.net import free_port
from vsgm_bench.local_llm import (
    LOCAL_EXTRA,
    LOCAL_MAX_TOKENS,
    LocalModelError,
    LocalServer,
    local_model_file,
    serving,
)

cli = CliRunner()
ONE_EPISODE = ["--split", "valid_seen", "--tasks", "pick_and_place_simple", "--episodes", "1", "--annotations", "1"]
CHEAP = ["--llm-examples", "1", "--llm-max-failures", "1"]
"""One in-context example and one unusable reply per episode: the run's cost bounded, its accounting whole."""


def test_the_run_options_point_the_agents_at_the_local_server(tmp_path):
    server = LocalServer(tmp_path / "weights" / "model.gguf", port=8123)
    assert server.model == f"{tmp_path / 'weights'}:model.gguf"
    assert server.command()[-8:-5] == ["serve", server.model, "--host"]
    options = server.run_options()
    assert options[:4] == ["--llm-base-url", "http://127.0.0.1:8123/v1", "--llm-model", server.model]
    assert {"--no-llm-images", "--no-llm-json-schema"} <= set(options)
    assert options[options.index("--llm-max-tokens") + 1] == str(LOCAL_MAX_TOKENS)
    text = server.run_options(ActionLevel.TEXT)  # the text level's agent sends no image and refuses the flag
    assert text == [option for option in options if option != "--no-llm-images"]
    with pytest.raises(ValueError, match="not the low level"):
        server.run_options(ActionLevel.LOW)
    result = cli.invoke(app, ["llm", "local-options", "--level", "low"])
    assert (
        result.exit_code == 2
        and result.output == "error: --level low: the llm agents act at the skill and text levels\n"
    )


def test_a_missing_model_wheel_is_a_one_line_error(monkeypatch):
    from importlib import metadata

    def not_installed(name):
        raise metadata.PackageNotFoundError(name)

    monkeypatch.setattr(metadata, "distribution", not_installed)
    with pytest.raises(LocalModelError, match=f"install the local model with .*{LOCAL_EXTRA}"):
        local_model_file()
    result = cli.invoke(app, ["llm", "local-options"])
    assert result.exit_code == 2 and result.output.startswith("error: ") and "Traceback" not in result.output


def installed_server() -> LocalServer:
    try:
        return LocalServer.installed(port=free_port())
    except LocalModelError as err:
        pytest.skip(f"the {LOCAL_EXTRA} extra is not installed ({err})")


def check_accounting(run: Path, level: str) -> None:
    """The run wrote its results, and each episode's counts agree with its recorded exchanges: every
    request is a planner step, each unusable reply (a retried one, or a last one with no plan) a planner
    output error and an invalid action, as is each skill or command that failed."""
    settings = json.loads((run / "run.json").read_text())
    assert settings["level"] == level
    rows = json.loads((run / "results.json").read_text())["episodes"]
    assert rows, "the run has no episode"
    for row in rows:
        chats = [step["chat"] for step in row["trace"] if step["chat"] is not None]
        retried = sum(len(chat["retried"]) for chat in chats)
        unusable = retried + sum(1 for chat in chats if not chat["plan"])
        failed = sum(1 for step in row["trace"] if step["skill"] is not None and not step["success"])
        assert row["planner_steps"] == len(chats) + retried >= 1
        assert row["planner_output_errors"] == unusable
        assert row["invalid_actions"] == failed + unusable
        assert all(chat["reply"] or chat["error"] for chat in chats), "every exchange has the model's reply"


@pytest.mark.slow
def test_the_llm_agent_runs_on_the_local_model_at_the_skill_and_text_levels(tmp_path):
    server = installed_server()
    with serving(server, tmp_path / "server.log"):
        for level in ("skill", "text"):
            run = tmp_path / level
            command = [
                "run",
                "--level",
                level,
                "--agent",
                "llm",
                *server.run_options(ActionLevel(level)),
                *CHEAP,
                *ONE_EPISODE,
            ]
            result = cli.invoke(app, [*command, "--out", str(run)])
            assert result.exit_code in (0, 2), result.output
            assert "planner: " in result.output, result.output
            if result.exit_code == 2:
                assert "were unusable, more than 50%" in result.output, result.output
            check_accounting(run, level)
    assert not server.ready(), "the server was stopped"


STAND_IN = """
import os, subprocess, sys, time
from pathlib import Path
from vsgm_bench.local_llm import LocalServer, serving

SERVER = '''
import os, subprocess, sys, time
model = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
open(sys.argv[1], "w").write(f"{os.getpid()} {model.pid}")
time.sleep(600)
'''

class StandIn(LocalServer):
    def command(self):
        return [sys.executable, "-c", SERVER, sys.argv[1]]

    def ready(self):
        return Path(sys.argv[1]).exists()

with serving(StandIn(Path("stand-in.gguf")), Path(sys.argv[2])):
    print("serving", flush=True)
    time.sleep(600)
"""
"""A process that serves a stand-in server (it starts a "model" child and writes both pids) until killed."""


def _running(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (this container's init may not reap them)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_a_sigterm_to_the_process_serving_stops_the_server_and_its_model(tmp_path):
    """A test runner's timeout (SIGTERM) must not orphan the server, which leads its own session."""
    import signal
    import subprocess
    import sys
    import time

    pids = tmp_path / "pids"
    outer = subprocess.Popen(
        [sys.executable, "-c", STAND_IN, str(pids), str(tmp_path / "server.log")], stdout=subprocess.PIPE, text=True
    )
    assert outer.stdout.readline().strip() == "serving"
    server, model = (int(pid) for pid in pids.read_text().split())
    assert _running(server) and _running(model)
    outer.send_signal(signal.SIGTERM)
    assert outer.wait(30) == 128 + signal.SIGTERM
    deadline = time.monotonic() + 15
    while (_running(server) or _running(model)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _running(server) and not _running(model), "the server or its model outlived the serving process"
