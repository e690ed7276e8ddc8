"""``vsgm-bench run``'s options at their edges (issue 31): ``--llm-api-key-env NAME`` (item 3's
option: the named variable must be set and its key sendable to ``--llm-base-url``, https or
loopback, checked before any episode in one line; it reaches the agent as ``api_key_env``; other
agents refuse it), and the ``--replay`` folder's lock (item 7: two runs cannot write one folder)."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from vsgm_bench.cli import app
from vsgm_bench.cli.common import llm_options
from vsgm_bench.evaluation.runner import RunFolderError, replay_folder_lock, run_folder_lock

cli = CliRunner()
KEY_ENV = "VSGM_TEST_OPTION_KEY"
LLM = ["run", "--agent", "llm", "--level", "skill", "--llm-model", "m"]


def test_a_named_key_variable_reaches_the_agent(monkeypatch):
    monkeypatch.setenv(KEY_ENV, "secret")
    options = llm_options("llm", "http://127.0.0.1:8000/v1", "m", KEY_ENV)
    assert options == {"base_url": "http://127.0.0.1:8000/v1", "model": "m", "api_key_env": KEY_ENV}
    assert llm_options("llm", "https://llm.example.com/v1", "m") == {
        "base_url": "https://llm.example.com/v1",
        "model": "m",
    }


@pytest.mark.parametrize(
    ("arguments", "key", "message"),
    [
        (["--llm-base-url", "http://127.0.0.1:8000/v1"], None, f"the environment variable ${KEY_ENV} is not set"),
        (["--llm-base-url", "http://llm.example.com/v1"], "secret", "plain http to llm.example.com"),
    ],
    ids=["unset", "plain-http"],
)
def test_a_named_key_that_cannot_be_sent_is_a_one_line_error(tmp_path, monkeypatch, arguments, key, message):
    monkeypatch.delenv(KEY_ENV, raising=False)
    if key is not None:
        monkeypatch.setenv(KEY_ENV, key)
    result = cli.invoke(app, [*LLM, *arguments, "--llm-api-key-env", KEY_ENV, "--out", str(tmp_path / "run")])
    assert result.exit_code == 2, result.output
    assert message in result.output
    assert "Traceback" not in result.output
    assert not (tmp_path / "run").exists()


def test_another_agent_refuses_the_key_option(tmp_path):
    result = cli.invoke(app, ["run", "--agent", "expert", "--llm-api-key-env", KEY_ENV, "--out", str(tmp_path / "r")])
    assert result.exit_code == 2
    assert "--llm-api-key-env: options of the llm agent, not of expert" in result.output


def test_a_replay_folder_that_another_run_writes_is_refused(tmp_path):
    replay = tmp_path / "replays"
    replay.mkdir()
    run = ["run", "--agent", "random", "--tasks", "pick_and_place_simple", "--episodes", "1"]
    with replay_folder_lock(replay, tmp_path / "other-run"):
        result = cli.invoke(app, [*run, "--out", str(tmp_path / "run"), "--replay", str(replay)])
    assert result.exit_code == 2, result.output
    assert f"another vsgm-bench run writes its replays to {replay}" in result.output
    assert "Traceback" not in result.output and not (tmp_path / "run" / "run.json").exists()


def test_replays_in_the_run_folder_take_its_lock_only(tmp_path):
    with run_folder_lock(tmp_path), replay_folder_lock(tmp_path, tmp_path):
        with pytest.raises(RunFolderError, match="another vsgm-bench run is using"):
            with run_folder_lock(tmp_path):
                pass
