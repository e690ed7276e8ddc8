"""A sharded run's results joined into the unsharded run's (``vsgm-bench results merge``).

``run --shard I/N`` evaluates shard I's share of the run's jobs (``runner.Shard.select``) and
writes a results.json whose manifest names the shard; N such runs (on N machines, a SLURM array's
tasks) are one run between them. ``merge_shards`` refuses shards that are not the N shares of one
run (``MergeError``, naming what is wrong): other specs than one another's apart from the shard,
other checkpoint, episode-list or capability-subset digests, other versions, other shard counts,
a shard twice (an overlap) or a shard missing (a gap), or rows that are not their shard's share.
Otherwise it writes what the unsharded run writes (``runner.write_results``): the rows in the
unsharded run's job order, the aggregates recomputed from them, the manifest of the spec without
its shard, which ``vsgm-bench results verify`` checks as any run's, and the shards' timings added
(``_merged_timing``).
"""

from __future__ import annotations

import json
from collections import Counter, defaultdict
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from vsgm_bench.evaluation.metrics import SubgoalResult
from vsgm_bench.evaluation.runner import (
    EPISODE_RESULTS,
    MANIFEST_KEY,
    RESULTS_NAME,
    TIMING_KEY,
    JobResult,
    Manifest,
    RunTiming,
    Shard,
    write_results,
)


class MergeError(ValueError):
    """Shards that do not merge into one run's results."""


@dataclass(frozen=True)
class ShardReport:
    """A shard's results.json, read."""

    path: Path
    report: dict[str, Any]
    manifest: Manifest

    @property
    def shard(self) -> Shard:
        """The shard the run was (an unsharded run is the one shard of one)."""
        return self.manifest.spec.shard or Shard(0, 1)

    @classmethod
    def read(cls, path: Path) -> ShardReport:
        """The results.json at ``path`` (or in the run folder ``path``); MergeError when it is not one
        with a manifest."""
        file = path / RESULTS_NAME if path.is_dir() else path
        try:
            report = json.loads(file.read_text())
            return cls(file, report, Manifest.from_dict(report[MANIFEST_KEY]))
        except FileNotFoundError:
            raise MergeError(f"{file} does not exist") from None
        except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, ValueError) as err:
            raise MergeError(f"{file} is not a vsgm-bench results.json with a manifest ({err!r})") from None

    def unsharded(self) -> Manifest:
        """The manifest of the whole run this shard is a share of."""
        return replace(self.manifest, spec=replace(self.manifest.spec, shard=None))


def _measured_with(shard: ShardReport) -> dict[str, Any]:
    """What a shard's results depend on, by name: the unsharded spec's settings, the digests and the versions."""
    whole = shard.unsharded()
    digests = {
        "checkpoint_sha256": whole.checkpoint_sha256,
        "list_sha256": whole.list_sha256,
        "subset_sha256": whole.subset_sha256,
    }
    versions = {f"{name} version": version for name, version in shard.report.get("versions", {}).items()}
    return whole.spec.to_dict() | digests | versions


def _differences(first: ShardReport, other: ShardReport) -> list[str]:
    mine, theirs = _measured_with(first), _measured_with(other)
    return [
        f"{name} {mine.get(name)!r} ({other.path}: {theirs.get(name)!r})"
        for name in dict.fromkeys([*mine, *theirs])
        if mine.get(name) != theirs.get(name)
    ]


def _shard_problems(shards: list[ShardReport]) -> list[str]:
    counts = sorted({s.shard.count for s in shards})
    if len(counts) > 1:
        return [f"they are shards of different counts ({', '.join(map(str, counts))})"]
    taken = Counter(s.shard.index for s in shards)
    problems = [
        f"shard {index}/{counts[0]} is given {n} times (they overlap)" for index, n in sorted(taken.items()) if n > 1
    ]
    missing = [f"{index}/{counts[0]}" for index in range(counts[0]) if index not in taken]
    if missing:
        problems.append(f"shard{'s' if len(missing) > 1 else ''} {', '.join(missing)} missing (a gap)")
    return problems


def merge_shards(paths: list[Path], out: Path) -> dict[str, Any]:
    """Writes the results.json and episodes.csv of the run that ``paths``' shards are the shares of
    into ``out``; returns the report. MergeError, before anything is written, naming each reason
    when they are not one run's shards."""
    shards = [ShardReport.read(path) for path in paths]
    first = shards[0]
    for other in shards[1:]:
        differ = _differences(first, other)
        if differ:
            raise MergeError(f"{first.path} and {other.path} are not shards of one run: {'; '.join(differ)}")
    problems = _shard_problems(shards)
    if problems:
        raise MergeError(f"these shards do not make one run: {'; '.join(problems)}")
    whole = first.unsharded()
    try:
        jobs = whole.spec.jobs()
    except (ValueError, FileNotFoundError) as err:
        raise MergeError(f"the shards' settings select no evaluations here: {err}") from None
    level = whole.spec.level
    rows: dict[tuple[str, int], dict[str, Any]] = {}
    subgoals: dict[tuple[str, int], list[SubgoalResult]] = defaultdict(list)
    for shard in shards:
        expected = {(job.episode_name, job.repeat_idx) for job in shard.manifest.spec.jobs()}
        found = [(row.get("episode_name"), row.get("repeat_idx", 0)) for row in shard.report["episodes"]]
        if sorted(found) != sorted(expected):
            raise MergeError(
                f"{shard.path} does not hold shard {shard.shard}'s evaluations ({len(found)} rows, "
                f"{len(expected)} selected): `vsgm-bench results verify` it"
            )
        rows.update(zip(found, shard.report["episodes"]))
        for row in shard.report.get("subgoal_results", []):
            subgoal = SubgoalResult.from_dict(row)
            subgoals[(subgoal.episode_name, subgoal.repeat_idx)].append(subgoal)
    results = []
    for job in jobs:
        key = (job.episode_name, job.repeat_idx)
        results.append(JobResult(EPISODE_RESULTS[level].from_dict(rows[key]), subgoals[key]))
    config = {name: value for name, value in first.report["config"].items() if name != "shard"}
    return write_results(out, config, results, whole, first.report["versions"], _merged_timing(shards))


def _merged_timing(shards: list[ShardReport]) -> RunTiming | None:
    """The shards' ``RunTiming``s as one: their seconds and evaluations added (the compute the run
    took, not the time it took on N machines at once); None unless every shard has one and all ran
    in the same number of workers."""
    if not all(TIMING_KEY in shard.report for shard in shards):
        return None
    timings = [RunTiming.from_dict(shard.report[TIMING_KEY]) for shard in shards]
    if len({timing.workers for timing in timings}) > 1:
        return None
    seconds = sum(timing.seconds for timing in timings)
    return RunTiming(seconds, timings[0].workers, sum(timing.evaluations for timing in timings))
