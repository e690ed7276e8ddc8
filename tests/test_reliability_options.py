"""``vsgm-bench run --llm-api-key-env NAME`` (issue 31, item 3's option): the named variable must be
set and its key must be sendable to ``--llm-base-url`` (https or loopback), checked before any
episode in one line; the option reaches the agent as ``api_key_env``; other agents refuse it."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from vsgm_bench.cli import app
from vsgm_bench.cli.common import llm_options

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
