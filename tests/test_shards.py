"""Shards without a cluster (issue 33, item 4): ``run --shard I/N`` evaluates a fixed share of the
jobs, and ``vsgm-bench results merge`` joins the N shards into the files that the unsharded run
writes, refusing shards that are not the N shares of one run."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest
from typer.testing import CliRunner

from vsgm_bench.cli import app
from vsgm_bench.evaluation.metrics import EpisodeResult, SubgoalResult
from vsgm_bench.evaluation.runner import (
    EPISODES_NAME,
    MANIFEST_KEY,
    RESULTS_NAME,
    JobResult,
    RunSettings,
    RunSpec,
    Shard,
    error_result,
    write_results,
)
from vsgm_bench.evaluation.shards import MergeError, merge_shards
from vsgm_bench.evaluation.verify import verify_results
from vsgm_bench.tasks.episodes import load_episodes

SPEC = RunSpec(
    agent="expert",
    split="valid_seen",
    tasks=("pick_and_place_simple", "look_at_obj_in_light"),
    episodes_per_type=2,
    annotations=2,
    subgoals=True,
)


def _measured(job) -> JobResult:
    """A result that differs per job (what a real agent's would), and one error row."""
    if (job.episode_index + job.repeat_idx) % 5 == 0:
        return error_result(job, "no result within the 60 s time limit (2 tries)")
    k = job.episode_index + 3 * job.repeat_idx
    listed = load_episodes(job.spec.split)[job.episode_index]  # results verify checks the L*s
    episode = EpisodeResult(
        job.episode_name, "t", k % 2 == 0, k % 3, 2, listed.expert_length, 12 + k, repeat_idx=job.repeat_idx
    )
    subgoal_length = listed.subgoal_expert_length(0)
    return JobResult(
        episode,
        [SubgoalResult(job.episode_name, 0, "GotoLocation", k % 2 == 1, subgoal_length, 5, repeat_idx=job.repeat_idx)],
    )


def _write(out: Path, spec: RunSpec, workers: int = 1) -> Path:
    settings = RunSettings.create(spec)
    write_results(out, settings.config(workers, None), [_measured(job) for job in spec.jobs()], settings.manifest())
    return out


def test_the_shards_partition_the_jobs_in_their_order():
    jobs = SPEC.jobs()
    shares = [replace(SPEC, shard=Shard(i, 3)).jobs() for i in range(3)]
    keys = [[(j.episode_name, j.repeat_idx) for j in share] for share in shares]
    assert sorted(k for share in keys for k in share) == sorted((j.episode_name, j.repeat_idx) for j in jobs)
    assert sorted(len(share) for share in shares) == [2, 3, 3]
    order = [(j.episode_name, j.repeat_idx) for j in jobs]
    assert all(share == sorted(share, key=order.index) for share in keys)
    assert RunSpec.from_dict(replace(SPEC, shard=Shard(1, 3)).to_dict()).shard == Shard(1, 3)
    assert "shard" not in SPEC.to_dict()


@pytest.mark.parametrize("text", ["2/2", "1", "a/2", "-1/2", "1/0"])
def test_a_malformed_shard_is_refused(text):
    with pytest.raises(ValueError, match="is not I/N"):
        Shard.parse(text)


def test_two_shards_merge_into_the_unsharded_runs_files(tmp_path):
    whole = _write(tmp_path / "whole", SPEC)
    shards = [_write(tmp_path / f"s{i}", replace(SPEC, shard=Shard(i, 2)), workers=1) for i in (1, 0)]
    assert all(verify_results(shard).passed for shard in shards)
    merge_shards(shards, tmp_path / "merged")
    assert (tmp_path / "merged" / EPISODES_NAME).read_text() == (whole / EPISODES_NAME).read_text()
    merged, expected = (json.loads((folder / RESULTS_NAME).read_text()) for folder in (tmp_path / "merged", whole))
    assert merged == expected
    assert verify_results(tmp_path / "merged").passed
    assert merged["aggregates"]["all"]["errors"] >= 1


def _tampered(folder: Path, change) -> Path:
    report = json.loads((folder / RESULTS_NAME).read_text())
    change(report)
    (folder / RESULTS_NAME).write_text(json.dumps(report))
    return folder


def test_shards_that_are_not_one_runs_are_refused(tmp_path):
    halves = [replace(SPEC, shard=Shard(i, 2)) for i in range(2)]
    first, second = (_write(tmp_path / f"s{i}", spec) for i, spec in enumerate(halves))
    with pytest.raises(MergeError, match=r"shard 0/2 is given 2 times \(they overlap\); shard 1/2 missing \(a gap\)"):
        merge_shards([first, first], tmp_path / "out")
    with pytest.raises(MergeError, match=r"shard 1/2 missing \(a gap\)"):
        merge_shards([first], tmp_path / "out")
    other = _write(tmp_path / "other", replace(halves[1], annotations=1))
    with pytest.raises(MergeError, match=r"are not shards of one run: annotations 2 \(.*: 1\)"):
        merge_shards([first, other], tmp_path / "out")
    thirds = _write(tmp_path / "third", replace(SPEC, shard=Shard(1, 3)))
    with pytest.raises(MergeError, match=r"of different counts \(2, 3\)"):
        merge_shards([first, thirds], tmp_path / "out")
    digest = _tampered(tmp_path / "s1", lambda r: r[MANIFEST_KEY].update(checkpoint_sha256="0" * 64))
    with pytest.raises(MergeError, match="checkpoint_sha256 None"):
        merge_shards([first, digest], tmp_path / "out")
    assert not (tmp_path / "out" / RESULTS_NAME).exists()


def test_results_merge_refuses_in_one_line(tmp_path):
    first = _write(tmp_path / "s0", replace(SPEC, shard=Shard(0, 2)))
    result = CliRunner().invoke(app, ["results", "merge", str(first), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    assert result.output.strip().splitlines() == ["error: these shards do not make one run: shard 1/2 missing (a gap)"]


@pytest.mark.slow
def test_the_expert_run_in_two_shards_merges_into_the_unsharded_run(tmp_path):
    command = ["run", "--agent", "expert", "--tasks", "pick_and_place_simple", "--episodes", "2", "--annotations", "2"]
    for name, shard in (("whole", []), ("s0", ["--shard", "0/2"]), ("s1", ["--shard", "1/2"])):
        result = CliRunner().invoke(app, [*command, *shard, "--out", str(tmp_path / name)])
        assert result.exit_code == 0, result.output
    result = CliRunner().invoke(
        app, ["results", "merge", str(tmp_path / "s1"), str(tmp_path / "s0"), "--out", str(tmp_path / "merged")]
    )
    assert result.exit_code == 0, result.output
    for name in (RESULTS_NAME, EPISODES_NAME):
        assert (tmp_path / "merged" / name).read_text() == (tmp_path / "whole" / name).read_text()
    shard_rows = [json.loads((tmp_path / s / RESULTS_NAME).read_text())["episodes"] for s in ("s0", "s1")]
    assert sorted(len(rows) for rows in shard_rows) == [2, 2]
    result = CliRunner().invoke(app, ["results", "verify", str(tmp_path / "merged")])
    assert result.exit_code == 0, result.output
