"""A maintainer's private test list: drawn like tests_unseen from a seed only its holder knows,
verified by the expert, and evaluated with ``run --list`` (docs/SUBMITTING.md)."""

import json

import pytest
from typer.testing import CliRunner

from vsgm_bench.cli import app
from vsgm_bench.core.files import file_sha256
from vsgm_bench.evaluation.verify import verify_results
from vsgm_bench.tasks.episodes import PRIVATE_OF, episodes_path, list_seed, load_episodes, read_list

cli = CliRunner()


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ([], "--split private writes a list that only its holder keeps: give --out FILE"),
        (["--out", str(episodes_path(PRIVATE_OF))], "is the shipped tests_unseen list; a private list goes elsewhere"),
        (
            ["--out", "private.json", "--seed", str(list_seed(episodes_path(PRIVATE_OF)))],
            "it would draw that list again",
        ),
    ],
)
def test_a_private_list_needs_its_own_file_and_seed(arguments, message):
    result = cli.invoke(app, ["episodes", "generate", "--split", "private", *arguments])
    assert result.exit_code == 2 and message in result.output


def test_run_refuses_a_list_of_another_split(tmp_path):
    other = tmp_path / "valid_seen.json"
    other.write_bytes(episodes_path("valid_seen").read_bytes())
    result = cli.invoke(app, ["run", "--agent", "expert", "--split", "tests_unseen", "--list", str(other)])
    assert (
        result.exit_code == 2 and f"--list {other}: {other} is not a list of tests_unseen's episodes" in result.output
    )
    result = cli.invoke(app, ["run", "--split", "tests_unseen", "--list", str(tmp_path / "absent.json")])
    assert result.exit_code == 2 and "no episode list for tests_unseen" in result.output


@pytest.mark.slow
def test_a_private_list_is_drawn_verified_and_evaluated(tmp_path):
    private = tmp_path / "private.json"
    generate = ["episodes", "generate", "--split", "private", "--seed", "4242", "--out", str(private)]
    result = cli.invoke(app, [*generate, "--per-type", "1", "--tasks", "pick_and_place_simple"])
    assert result.exit_code == 0, result.output
    (episode,) = read_list(private)
    shipped = load_episodes(PRIVATE_OF)
    assert json.loads(private.read_text())["split"] == PRIVATE_OF and list_seed(private) == 4242
    assert episode.floor_plan in {e.floor_plan for e in shipped} and episode not in shipped
    verify = ["episodes", "verify", "--split", PRIVATE_OF, "--list", str(private), "--record", str(tmp_path / "v")]
    result = cli.invoke(app, verify)
    assert result.exit_code == 0 and "1/1 solved by the expert replay" in result.output
    out = tmp_path / "run"
    run = ["run", "--agent", "expert", "--split", PRIVATE_OF, "--list", str(private), "--annotations", "1"]
    result = cli.invoke(app, [*run, "--out", str(out)])
    assert result.exit_code == 0, result.output
    report = json.loads((out / "results.json").read_text())
    assert report["aggregates"]["all"]["sr"] == 1.0 and report["manifest"]["list_sha256"] == file_sha256(private)
    assert verify_results(out).passed
