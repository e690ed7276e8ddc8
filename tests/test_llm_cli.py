"""``vsgm-bench run``'s language-model options (issue 32, items 1 and 2): every client setting as a
``--llm-*`` option reaching the agent, ``--agent llm`` at the text level, one-line errors before
any episode (a setting out of range, the pre-flight request's answer), and, slow: a run whose
replies were mostly unusable prints the planner error rate and exits 2."""

from __future__ import annotations

import json

import pytest
from llm_scripted_server import Reply, scripted_server  # noqa: F401  (the fixture "server")
from typer.testing import CliRunner

from vsgm_bench.cli import app
from vsgm_bench.cli.common import llm_agent_for, llm_options

cli = CliRunner()
UNREACHABLE = "http://127.0.0.1:9/v1"
SKILL_RUN = ["run", "--level", "skill", "--agent", "llm", "--llm-model", "m", "--llm-retries", "0"]


def test_every_setting_given_reaches_the_agent_options():
    options = llm_options(
        "llm", UNREACHABLE, "m", images=False, json_schema=False, timeout_s=5.0, max_tokens=64, temperature=0.7,
        examples=2, example_set="long_horizon", max_failures=3, retries=1, backoff_s=0.5,
    )  # fmt: skip
    assert options == {
        "base_url": UNREACHABLE, "model": "m", "images": False, "json_schema": False, "timeout_s": 5.0,
        "max_tokens": 64, "temperature": 0.7, "examples": 2, "example_set": "long_horizon", "max_failures": 3,
        "retries": 1, "backoff_s": 0.5,
    }  # fmt: skip
    assert llm_options("text-llm", UNREACHABLE, "m") == {"base_url": UNREACHABLE, "model": "m"}
    assert llm_agent_for("llm", "text") == "text-llm" and llm_agent_for("llm", "skill") == "llm"
    assert llm_agent_for("skill-expert", "text") == "skill-expert"


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--llm-base-url", UNREACHABLE], f"the llm server at {UNREACHABLE}/chat/completions is unreachable"),
        (["--llm-base-url", UNREACHABLE, "--llm-examples", "9"], "9 in-context examples asked for"),
        (["--llm-base-url", UNREACHABLE, "--level", "text", "--no-llm-images"], "the text level's llm agent sends no"),
        (["--llm-base-url", "ftp://127.0.0.1/v1"], "base_url must be an http:// or https:// URL"),
        (["--llm-base-url", UNREACHABLE, "--llm-timeout", "0"], "--llm-timeout"),
    ],
    ids=["unreachable", "too-many-examples", "text-images", "not-http", "timeout-range"],
)
def test_a_bad_setting_or_server_is_a_one_line_error_before_any_episode(tmp_path, arguments, message):
    result = cli.invoke(app, [*SKILL_RUN, *arguments, "--out", str(tmp_path / "run")])
    assert result.exit_code == 2, result.output
    assert message in result.output and "Traceback" not in result.output
    assert not (tmp_path / "run").exists()


def test_another_agent_refuses_the_new_options(tmp_path):
    result = cli.invoke(app, ["run", "--agent", "expert", "--llm-timeout", "5", "--no-llm-images", "--out", "x"])
    assert result.exit_code == 2
    assert "--llm-images, --llm-timeout: options of the llm agent, not of expert" in result.output


@pytest.mark.slow
def test_a_run_of_unusable_replies_prints_the_error_rate_and_exits_2(tmp_path, server):
    server.replies.append(Reply("OK"))  # the pre-flight request
    server.replies.extend([Reply("")] * 10)
    one = ["--tasks", "pick_and_place_simple", "--episodes", "1", "--annotations", "1"]
    arguments = ["run", "--level", "text", "--agent", "llm", "--llm-base-url", server.url, "--llm-model", "m"]
    result = cli.invoke(app, [*arguments, *one, "--no-llm-json-schema", "--llm-examples", "1", "--out", str(tmp_path)])
    assert result.exit_code == 2, result.output
    assert "planner: 10 requests, 10 unusable replies (100.0% planner error rate)" in result.output
    assert "10 of the model's 10 replies (100%) were unusable, more than 50% (most: no_command 10)" in result.output
    assert "measure the server, not the planner" in result.output
    settings = json.loads((tmp_path / "run.json").read_text())
    assert settings["agent"] == "text-llm"
    assert settings["agent_options"] == {"base_url": server.url, "model": "m", "json_schema": False, "examples": 1}
    row = json.loads((tmp_path / "results.json").read_text())["episodes"][0]
    assert (row["planner_steps"], row["planner_output_errors"], row["invalid_actions"]) == (10, 10, 10)
    assert row["empty_plan"], "the agent gave up at the invalid limit"
