"""``vsgm-bench leaderboard``: the board from run collections, its markdown rendered again equal,
its web page sorted in a real headless browser."""

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from typer.testing import CliRunner

from vsgm_bench.cli import app
from vsgm_bench.evaluation.metrics import EpisodeResult
from vsgm_bench.evaluation.runner import JobResult, Manifest, RunSpec, write_results
from vsgm_bench.leaderboard import NO_MANIFEST, load_board

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ["docs/results_expert_alfred/runs", "docs/results_pp1034/runs", "docs/results_pp1034_all/runs",
             "docs/results_sgg/runs", "docs/results_shipped_alfred/runs", "docs/results_modular/runs",
             "docs/results_baselines/runs"]  # fmt: skip
"""The collections docs/LEADERBOARD.md is rendered from (its header names them)."""


def _results(successes: list[bool]) -> list[JobResult]:
    return [
        JobResult(EpisodeResult(f"valid_seen/e{k}", "pick_and_place_simple", ok, int(ok), 1, 10, 12), [])
        for k, ok in enumerate(successes)
    ]


@pytest.fixture
def collection(tmp_path) -> Path:
    runs = tmp_path / "round" / "runs"
    spec = RunSpec(agent="vsgm", split="valid_seen", tasks=("pick_and_place_simple",))
    manifest = Manifest(spec=spec, checkpoint_sha256="c" * 64, list_sha256="f" * 64, subset_sha256=None, version="9.9")
    config = {"agent": "vsgm", "split": "valid_seen", "track": "oracle"}
    write_results(runs / "vsgm-s1" / "valid_seen", config, _results([True, True, False, True]), manifest)
    write_results(runs / "vsgm-s2" / "valid_seen", config, _results([True, False, True, True]), manifest)
    write_results(runs / "moca-s1" / "valid_seen", config | {"agent": "moca"}, _results([False, False, True, False]))
    (runs / "board.json").write_text(json.dumps({"vsgm": {"training": "4 demos", "hours": 0.1}}))
    return runs


def test_rows_carry_their_cells_seeds_training_and_manifests(collection):
    rows = {row.key: row for row in load_board([collection], resamples=200)}
    moca, vsgm = rows["round/moca"], rows["round/vsgm"]
    assert vsgm.splits["valid_seen"]["sr"][0] == 0.75 and moca.splits["valid_seen"]["sr"][0] == 0.25
    assert vsgm.splits["valid_seen"]["seeds"] == [1, 2] and vsgm.training["training"] == "4 demos"
    assert vsgm.checkpoints == ("c" * 64,) and vsgm.lists == {"valid_seen": "f" * 64} and vsgm.versions == ("9.9",)
    assert moca.checkpoints == () and moca.lists == {} and vsgm.evaluations == "valid_seen 4"


def test_the_board_renders_every_list_and_says_what_is_missing(collection, tmp_path):
    out = tmp_path / "docs" / "LEADERBOARD.md"
    result = CliRunner().invoke(app, ["leaderboard", str(collection), "--out", str(out), "--resamples", "200"])
    assert result.exit_code == 0, result.output
    text = out.read_text()
    vsgm = next(line for line in text.splitlines() if line.startswith("| VSGM"))
    assert "| 75.0 [" in vsgm and vsgm.count("not run") == 9 and "`cccccccccccc`" in vsgm and "| 9.9 |" in vsgm
    moca = next(line for line in text.splitlines() if line.startswith("| MOCA"))
    assert moca.endswith(f"| - | {NO_MANIFEST} | {NO_MANIFEST} |")
    assert (out.parent / "leaderboard" / "per_type.md").is_file() and (
        out.parent / "leaderboard" / "leaderboard.png"
    ).is_file()
    again = tmp_path / "again.md"
    CliRunner().invoke(app, ["leaderboard", str(collection), "--out", str(again), "--resamples", "200"])
    assert again.read_text() == text


def test_bad_collections_are_one_line_errors(tmp_path):
    result = CliRunner().invoke(app, ["leaderboard", str(tmp_path / "absent")])
    assert result.exit_code == 2 and "is not a folder" in result.output
    result = CliRunner().invoke(app, ["leaderboard", str(tmp_path)])
    assert result.exit_code == 2 and "hold no <row>-s<seed>/<split>/results.json runs" in result.output


@pytest.mark.slow
def test_the_committed_board_renders_again_byte_identical(tmp_path):
    out = tmp_path / "LEADERBOARD.md"
    result = CliRunner().invoke(app, ["leaderboard", *(str(ROOT / c) for c in COMMITTED), "--out", str(out)])
    assert result.exit_code == 0, result.output
    committed = (ROOT / "docs" / "LEADERBOARD.md").read_text()
    assert out.read_text().split("\n", 3)[3] == committed.split("\n", 3)[3]  # the header names the folders' paths


def _chromium() -> str:
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found is None:
        pytest.skip("Chromium is not installed (make test-all installs Debian's chromium)")
    return found


def _browse(chromium: str, url: str, *flags: str) -> subprocess.CompletedProcess:
    command = [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--enable-logging=stderr", "--v=0", *flags, url]
    return subprocess.run(command, capture_output=True, text=True, timeout=120, check=True)


@pytest.mark.slow
def test_the_web_page_loads_and_sorts_in_a_headless_browser(collection, tmp_path):
    chromium = _chromium()
    html = tmp_path / "html"
    result = CliRunner().invoke(
        app, ["leaderboard", str(collection), "--out", str(tmp_path / "LB.md"), "--html", str(html)]
    )
    assert result.exit_code == 0, result.output
    page = (html / "index.html").as_uri()

    def order(query: str) -> list[str]:
        shown = _browse(chromium, page + query, "--dump-dom")
        assert "Uncaught" not in shown.stderr, shown.stderr
        return re.findall(r'<tr data-row="([^"]+)"', shown.stdout)

    assert order("") == ["round/moca", "round/vsgm"]  # the collection's order, the paper's
    assert order("?sort=sr_valid_seen") == ["round/vsgm", "round/moca"]  # 75% before 25%
    assert order("?sort=sr_valid_seen&order=asc") == ["round/moca", "round/vsgm"]
    assert order("?sort=row") == ["round/vsgm", "round/moca"]  # by title, Z to A
    screenshot = tmp_path / "board.png"
    _browse(chromium, page, f"--screenshot={screenshot}", "--window-size=1400,700")
    assert screenshot.stat().st_size > 10_000
