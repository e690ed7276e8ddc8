"""Checks a results.json against the benchmark (``vsgm-bench results verify``): what a maintainer
runs on a submitted row before it goes on the leaderboard.

A results.json passes when its manifest (``runner.Manifest``) agrees with its config and versions,
names the episode list (and capability subset) this installation has, byte for byte (SHA-256); when
its rows are the evaluations its spec selects (``RunSpec.jobs``), each present once; and when every
aggregate, recomputed from the rows as the runner computes it (``runner.aggregates_of``), equals the
stored one, and every row's ``expert_length`` (PLW's L*) is its listed episode's. With ``complete``,
the spec must also select every listed episode of every task type under every annotation, as a
leaderboard row must, and not be a shard. A shard's results (``run --shard``) verify as the shard's
share (its spec selects it); ``results merge`` joins the shards into the whole run's. Error rows
(``EpisodeResult.error``) are rows like any, failures in the recomputed aggregates.
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vsgm_bench.agents.base import ActionLevel
from vsgm_bench.evaluation.metrics import SubgoalResult
from vsgm_bench.evaluation.runner import EPISODE_RESULTS, MANIFEST_KEY, RESULTS_NAME, Manifest, aggregates_of


@dataclass(frozen=True)
class Verification:
    """What ``verify_results`` found: the evaluations checked and every problem, each a sentence."""

    evaluations: int
    problems: tuple[str, ...]

    @property
    def passed(self) -> bool:
        return not self.problems


def verify_results(path: Path, complete: bool = False) -> Verification:
    """Checks the results.json at ``path`` (or in the run folder ``path``); a file that is not one
    is a problem too, never an exception."""
    file = path / RESULTS_NAME if path.is_dir() else path
    try:
        report = json.loads(file.read_text())
        manifest = Manifest.from_dict(report[MANIFEST_KEY])
        rows, stored = report["episodes"], (report["aggregates"], report["subgoals"])
    except FileNotFoundError:
        return Verification(0, (f"{file} does not exist",))
    except (json.JSONDecodeError, UnicodeDecodeError):
        return Verification(0, (f"{file} is not JSON",))
    except (KeyError, TypeError, ValueError) as err:
        return Verification(
            0, (f"{file} is not a vsgm-bench results.json with a manifest ({err!r} is missing or wrong)",)
        )
    problems = [
        *_manifest_problems(report, manifest),
        *_coverage_problems(rows, manifest, complete),
        *_expert_length_problems(rows, report.get("subgoal_results", []), manifest),
        *_aggregate_problems(report, manifest.spec.level, stored),
    ]
    return Verification(len(rows), tuple(problems))


def _manifest_problems(report: dict[str, Any], manifest: Manifest) -> list[str]:
    spec, head, config = manifest.spec, report[MANIFEST_KEY], report.get("config", {})
    problems = [
        f"the manifest's {name} {head.get(name)!r} is not its settings' {value!r}"
        for name, value in (("agent", spec.agent), ("track", spec.track.value), ("level", spec.level.value))
        if head.get(name) != value
    ]
    problems += [
        f"config's {name} {config.get(name)!r} is not the manifest's {value!r}"
        for name, value in spec.to_dict().items()
        if name in config and config[name] != value
    ]
    version = report.get("versions", {}).get("vsgm-bench")
    if version != manifest.version:
        problems.append(f"the manifest's version {manifest.version!r} is not the versions' vsgm-bench {version!r}")
    try:
        listed, subsets = spec.list_digests()
    except FileNotFoundError:
        return [*problems, f"its episode list {spec.list_path} is not here to check it against"]
    if manifest.list_sha256 != listed:
        problems.append(
            f"measured on another {spec.split} episode list (SHA-256 {manifest.list_sha256[:12]}...) than this "
            f"installation's ({listed[:12]}...): CHANGELOG.md says which version has which list"
        )
    if manifest.subset_sha256 != subsets:
        problems.append(f"measured on other {spec.split} capability subsets than this installation's")
    return problems


def _coverage_problems(rows: list[dict[str, Any]], manifest: Manifest, complete: bool) -> list[str]:
    spec = manifest.spec
    try:
        expected = Counter((job.episode_name, job.repeat_idx) for job in spec.jobs())
    except (ValueError, FileNotFoundError) as err:
        return [f"the manifest's settings select no evaluations here: {err}"]
    found = Counter((row.get("episode_name"), row.get("repeat_idx", 0)) for row in rows)
    problems = []
    for label, keys in (
        ("missing", [key for key in expected if key not in found]),
        ("listed more than once", [key for key, count in found.items() if count > 1]),
        ("not selected by its settings", [key for key in found if key not in expected]),
    ):
        if keys:
            shown = ", ".join(f"{name} (annotation {repeat})" for name, repeat in keys[:3])
            problems.append(f"{len(keys)} evaluations {label}: {shown}{', ...' if len(keys) > 3 else ''}")
    if complete:
        from vsgm_bench.tasks.definitions import TASK_TYPES

        partial = {
            "tasks": set(spec.tasks) != set(TASK_TYPES),
            "episodes_per_type": spec.episodes_per_type is not None,
            "annotations": spec.annotations is not None,
            "subset": spec.subset is not None,
            "shard": spec.shard is not None,
        }
        problems += [
            f"not every listed evaluation: its settings restrict {name} ({spec.to_dict()[name]!r})"
            for name, restricted in partial.items()
            if restricted
        ]
    return problems


def _expert_length_problems(
    rows: list[dict[str, Any]], subgoal_rows: list[dict[str, Any]], manifest: Manifest
) -> list[str]:
    """Rows whose ``expert_length`` is not their listed episode's (``Episode.expert_length``), and
    subgoal rows whose ``expert_length`` is not their subgoal's (``Episode.subgoal_expert_length``): it
    is the L* that PLW weighs the row's steps against (``metrics.EpisodeResult.path_weight``; at the
    skill and text levels the board's, ``results.alfred_view``), so a row cannot set its own. Rows of
    episodes the list does not have are the coverage check's."""
    from vsgm_bench.tasks.episodes import load_episodes

    try:
        listed = {e.id: e for e in load_episodes(manifest.spec.split, manifest.spec.episode_list)}
    except (ValueError, FileNotFoundError):
        return []
    wrong = [
        str(row.get("episode_name"))
        for row in rows
        if row.get("episode_name") in listed and row.get("expert_length") != listed[row["episode_name"]].expert_length
    ]
    wrong_subgoals = [
        f"{row.get('episode_name')} subgoal {row.get('index')}"
        for row in subgoal_rows
        if row.get("episode_name") in listed
        and isinstance(row.get("index"), int)
        and row.get("expert_length") != listed[row["episode_name"]].subgoal_expert_length(row["index"])
    ]
    found = (("rows'", "episode's", wrong), ("subgoal rows'", "subgoal's", wrong_subgoals))
    return [
        f"{len(names)} {rows_of} expert_length (PLW's L*) is not their listed {whose}: "
        + ", ".join(names[:3])
        + (", ..." if len(names) > 3 else "")
        for rows_of, whose, names in found
        if names
    ]


def _aggregate_problems(report: dict[str, Any], level: ActionLevel, stored: tuple[dict, dict]) -> list[str]:
    try:
        episodes = [EPISODE_RESULTS[level].from_dict(row) for row in report["episodes"]]
        subgoals = [SubgoalResult.from_dict(row) for row in report.get("subgoal_results", [])]
    except (KeyError, TypeError, ValueError) as err:
        return [f"a row is not a {level}-level result ({err!r})"]
    recomputed = json.loads(json.dumps(aggregates_of(level, episodes, subgoals)))
    problems = []
    for name, mine, theirs in zip(("aggregates", "subgoals"), recomputed, stored):
        wrong = sorted(key for key in mine.keys() | theirs.keys() if mine.get(key) != theirs.get(key))
        if wrong:
            problems.append(f"{name} differ from those recomputed from its rows: {', '.join(wrong)}")
    return problems
