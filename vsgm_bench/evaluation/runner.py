"""The benchmark runner behind ``vsgm-bench run``: agents on a split's fixed episodes.

A job is one evaluation: a listed episode of the selected task types
(``tasks.episodes.select_episodes``: the first N per type), named by its index in the split's
list, the index space of the demo files too, with one of its annotations (``repeat_idx``: each
episode is evaluated once per annotation, as ALFRED's are). At the low level each is evaluated in
``VSGM-Mixed-v0`` with ``evaluation.evaluate_episode`` (and, with ``subgoals``, every subgoal with
``evaluate_subgoal``); at the skill level (``ActionLevel.SKILL``) in the skill env over it with
``vsgm_bench.evaluation.skill.evaluate_skill_episode``, on the listed episodes or a capability
subset's entries (``tasks.skills.subsets``), its results EB-ALFRED's. ``workers > 1`` runs jobs in spawned
processes (``vsgm_bench.core.workers``); results are ordered like the serial run's and equal to it;
``ray_address`` runs them as Ray tasks, one per episode, on a cluster or a one-machine Ray
listening on 127.0.0.1. At the low level the env is made with the run's track's ``obs_mode``
(``agents.base.Track``: what the track forbids is absent), and an agent that needs more than the
track gives is refused before its episode (``check_track``). ``accounting``
(``metrics.Accounting``) is how each episode's t is counted: the benchmark's by default, or
ALFRED's exact one, whose dropped episodes leave the aggregates. A job whose worker passes
``Limits.timeout_s`` (``--episode-timeout``) or dies is tried again in a fresh worker, in the
process pool as on Ray, and ends as an error row (``error_result``) when every try faulted. A
``Shard`` (``--shard I/N``) runs a fixed share of the jobs; ``evaluation.shards`` merges the shares
into the unsharded run's results. Outputs: ``results.json``
(config, versions, per-episode rows, aggregates), ``episodes.csv`` and the paper-style table,
written atomically.

A run's folder is resumable as ``vsgm-bench generate``'s (``vsgm_bench.data.demos``): ``run.json``
holds the settings that define the jobs and their results (``RunSettings``), and each finished
job is recorded at once, atomically (``vsgm_bench.core.files``), as ``jobs/{episode index}-{repeat_idx}.json``; the
records are the run's state. ``start_run`` refuses a folder that holds a run of other settings
(unless told to overwrite it), removes the previous results files (so that none is left looking
current) and the temp files of writers killed mid-write, and returns the jobs already done;
``run_in_folder`` runs the rest and records each as it ends. A kill at any moment loses at most
the jobs in flight, and a rerun ends with the files of an uninterrupted run. Replays are written
atomically too (``EpisodeRecorder``). The three run under the folder's lock
(``run_folder_lock``), so that a second run on the folder is refused at once with RunFolderError
instead of removing the first one's temp files as stale; the kernel releases the lock when its
holder dies.
"""

from __future__ import annotations

import csv
import io
import json
import platform
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, nullcontext
from dataclasses import asdict, dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from typing import Any, NamedTuple

from vsgm_bench.agents.base import ActionLevel, Track
from vsgm_bench.core.files import exclusive_lock, file_sha256, temp_pattern, write_json, write_text
from vsgm_bench.core.workers import ItemFailed, Limits, iter_items, ray_node
from vsgm_bench.evaluation.metrics import (
    Accounting,
    EpisodeResult,
    SubgoalResult,
    aggregate_by_type,
    aggregate_subgoals,
)
from vsgm_bench.evaluation.skill import SkillEpisodeResult, aggregate_skill_results

RESULTS_NAME = "results.json"
EPISODES_NAME = "episodes.csv"
RUN_NAME = "run.json"
"""A run folder's ``RunSettings``."""
JOBS_DIR = "jobs"
"""A run folder's sub-folder of job records, one ``{episode index}-{repeat_idx}.json`` per finished job."""
SUBGOAL_COLUMNS = (
    "GotoLocation",
    "PickupObject",
    "PutObject",
    "HeatObject",
    "CoolObject",
    "CleanObject",
    "SliceObject",
    "ToggleObject",
)
"""The paper's subgoal columns, in its order."""


@dataclass(frozen=True)
class Shard:
    """Shard ``index`` of ``count`` (``run --shard I/N``, I from 0): a deterministic share of a
    run's jobs, so that N machines (a SLURM array's tasks) evaluate a run between them and
    ``vsgm-bench results merge`` joins their results into the unsharded run's."""

    index: int
    count: int

    def __post_init__(self):
        if not 0 <= self.index < self.count:
            raise ValueError(f"shard {self.index}/{self.count} is not I/N with 0 <= I < N")

    @classmethod
    def parse(cls, text: str) -> Shard:
        """``"I/N"`` -> Shard(I, N); ValueError saying what a shard is otherwise."""
        index, slash, count = text.partition("/")
        if not (slash and index.isdigit() and count.isdigit()):
            raise ValueError(f"shard {text!r} is not I/N (e.g. 0/4: the first of 4 shards)")
        return cls(int(index), int(count))

    def __str__(self) -> str:
        return f"{self.index}/{self.count}"

    def select(self, jobs: list[Job]) -> list[Job]:
        """The jobs of this shard, in their order: ranked by (episode name, annotation), every
        ``count``-th from rank ``index``. It depends on the jobs only (not on ``--workers`` or on
        what a resumed run has done), its shares differ in size by one at most, and the ``count``
        shares of a run are disjoint and cover it."""
        ranked = sorted(range(len(jobs)), key=lambda k: (jobs[k].episode_name, jobs[k].repeat_idx))
        mine = {k for rank, k in enumerate(ranked) if rank % self.count == self.index}
        return [job for k, job in enumerate(jobs) if k in mine]


@dataclass(frozen=True, kw_only=True)
class RunSpec:
    """Everything that defines a run: which agent, on which episodes, through which interface, and
    what is measured. Built once by the CLI (or by a caller of the Python API); a ``Job`` is a spec
    and one of its evaluations, ``RunSettings`` (a folder's ``run.json``) a spec and the digests and
    versions it ran with. ``--workers`` and ``--ray`` are not part of it: the results do not depend
    on them. Adding a setting is a field here and an option of ``vsgm-bench run``."""

    agent: str
    """The registered agent's name."""
    split: str
    tasks: tuple[str, ...]
    """ALFRED task-type names, in order."""
    checkpoint: str | None = None
    """The agent's checkpoint file; None: the shipped one of a learned agent."""
    episodes_per_type: int | None = None
    """The first N listed episodes (or subset entries) of each type; None: all."""
    annotations: int | None = None
    """Annotations evaluated per episode (the first N); None: every listed one."""
    subgoals: bool = False
    """Also run ALFRED's subgoal evaluation of every episode (``evaluate_subgoal``)."""
    replay: str | None = None
    """Write each evaluation's Rerun replay (``Job.replay_name``) into this folder."""
    accounting: Accounting = Accounting.BENCHMARK
    """How an episode's t is counted (``evaluate_episode``'s ``accounting``)."""
    level: ActionLevel = ActionLevel.LOW
    """The interface the agent acts through: a task env, or the skill or text env over it."""
    subset: str | None = None
    """The skill level's capability subset (``tasks.skills.subsets.SubsetRef``: ``name@version``, as
    ``vsgm-bench run`` records it, so that a folder begun on one version's list does not resume on
    another's; a bare ``name`` reads the current version); None: the listed episodes."""
    resolution: int | None = None
    """At the skill level, the head camera's size in pixels (square); None: the level env's default."""
    agent_options: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of the agent's constructor besides the checkpoint (the ``llm`` agent's
    server, a learned agent's perception); never a key or other secret: run.json keeps them."""
    track: Track = Track.ORACLE
    """At the low level, what the agent may see (the env's ``obs_mode``)."""
    episode_list: str | None = None
    """A list file of ``split`` to evaluate on instead of the shipped list (a maintainer's private
    test list, drawn with a seed only its holder knows: ``vsgm-bench episodes generate --split private``)."""
    shard: Shard | None = None
    """Evaluate only this shard's share of the jobs (``Shard.select``; ``run --shard I/N``); None: all."""

    def __post_init__(self):
        for name, kind in (("tasks", tuple), ("accounting", Accounting), ("level", ActionLevel), ("track", Track)):
            object.__setattr__(self, name, kind(getattr(self, name)))
        object.__setattr__(self, "agent_options", dict(self.agent_options))
        if isinstance(self.shard, str):
            object.__setattr__(self, "shard", Shard.parse(self.shard))

    def to_dict(self) -> dict[str, Any]:
        """The spec as JSON values (``run.json`` and results.json's ``config`` hold it); ``shard``
        only in a shard's (an unsharded spec's values are those written before shards)."""
        values = asdict(self) | {
            "tasks": list(self.tasks),
            "accounting": self.accounting.value,
            "level": self.level.value,
            "track": self.track.value,
        }
        del values["shard"]
        return values | ({} if self.shard is None else {"shard": str(self.shard)})

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunSpec:
        """Reads ``to_dict``'s values back; a spec of before the levels is a low-level run, one of
        before the tracks an oracle run (their defaults). TypeError or ValueError when it is not one."""
        return cls(**data)

    def jobs(self) -> list[Job]:
        """The run's evaluations (``select_jobs``), a shard's share of them (``Shard.select``)."""
        jobs = select_jobs(self)
        return jobs if self.shard is None else self.shard.select(jobs)

    @property
    def list_path(self) -> Path:
        """The episode list file the run reads: ``episode_list``, else the split's shipped list."""
        from vsgm_bench.tasks.episodes import episodes_path

        return episodes_path(self.split) if self.episode_list is None else Path(self.episode_list)

    def list_digests(self) -> tuple[str, str | None]:
        """The SHA-256 of the episode list the run reads (``list_path``) and, for a run of a
        capability subset, of the split's subset file (else None); FileNotFoundError when the list
        is not there."""
        if self.subset is None:
            return file_sha256(self.list_path), None
        from vsgm_bench.tasks.skills.subsets import SubsetRef, subsets_path

        return file_sha256(self.list_path), file_sha256(subsets_path(self.split, SubsetRef.parse(self.subset).version))


@dataclass(frozen=True, kw_only=True)
class Job:
    """One evaluation of a run: a listed episode under one of its annotations."""

    spec: RunSpec
    episode_index: int
    """The episode's index in the split's list (``VSGM-Mixed-v0``'s ``options={"episode": ...}``, the
    demo files' ``episode_id``)."""
    episode_name: str
    """The episode's listed name (``Episode.id``), as results and replay files name it."""
    repeat_idx: int = 0
    """The episode's annotation the agent is given (ALFRED's ``repeat_idx``)."""
    instruction: str | None = None
    """At the skill level, a capability subset's instruction, observed in place of the listed goal."""
    target: str | None = None
    """A capability subset's one target instance (``SubsetEntry.target``), the only one the goal
    conditions count; None: any object of the target class."""

    @property
    def replay_name(self) -> str:
        """The file name of the job's replay."""
        from vsgm_bench.replay import replay_file_name

        return replay_file_name(self.episode_name, self.repeat_idx)


class JobResult(NamedTuple):
    """What a job measured: the episode's result and, with ``Job.subgoals``, each subgoal's. At the
    skill level, the episode's result is a ``SkillEpisodeResult`` (EB-ALFRED's fields)."""

    episode: EpisodeResult | SkillEpisodeResult
    subgoals: list[SubgoalResult]

    def to_dict(self) -> dict[str, Any]:
        """The job's record (``record_path``)."""
        return {"episode": self.episode.to_dict(), "subgoals": [s.to_dict() for s in self.subgoals]}

    @classmethod
    def from_dict(cls, record: dict[str, Any], level: ActionLevel = ActionLevel.LOW) -> JobResult:
        """Reads ``to_dict``'s record of a job at ``level`` back."""
        episode = EPISODE_RESULTS[ActionLevel(level)].from_dict(record["episode"])
        return cls(episode, [SubgoalResult.from_dict(s) for s in record["subgoals"]])


EPISODE_RESULTS: dict[ActionLevel, type[EpisodeResult] | type[SkillEpisodeResult]] = {
    ActionLevel.LOW: EpisodeResult,
    ActionLevel.SKILL: SkillEpisodeResult,
    ActionLevel.TEXT: SkillEpisodeResult,
}
"""The episode result of each level."""


def select_jobs(spec: RunSpec) -> list[Job]:
    """The first ``episodes_per_type`` listed episodes of each task type (all when None), type after
    type, each once per annotation (its first ``annotations``; all when None), ALFRED's evaluations;
    with a ``subset`` (skill level), the first ``episodes_per_type`` of each type among the subset's
    entries, in the subset's order, each once, with its instruction."""
    from vsgm_bench.tasks.episodes import load_episodes, select_episodes

    episodes = load_episodes(spec.split, spec.episode_list)
    if spec.subset is None:
        return [
            Job(spec=spec, episode_index=index, episode_name=episodes[index].id, repeat_idx=repeat_idx)
            for index in select_episodes(spec.split, list(spec.tasks), spec.episodes_per_type, spec.episode_list)
            for repeat_idx in range(len(episodes[index].annotations[: spec.annotations]))
        ]
    from vsgm_bench.tasks.skills.subsets import load_subset

    listed = load_subset(spec.split, spec.subset)
    jobs = []
    for task_type in dict.fromkeys(spec.tasks):
        of_type = [e for e in listed if episodes[e.index].params.task_type == task_type]
        jobs += [
            Job(
                spec=spec,
                episode_index=e.index,
                episode_name=episodes[e.index].id,
                instruction=e.instruction,
                target=e.target,
            )
            for e in of_type[: spec.episodes_per_type]
        ]
    return jobs


def checkpoint_sha256(agent: str, checkpoint: str | None) -> str | None:
    """The SHA-256 of the checkpoint file ``agent`` acts with: ``checkpoint``, else the file its class
    declares it loads without one (``SHIPPED_FILE``: the modular agent's program model), else the one
    shipped for a learned agent (``skill-bc`` included); None for an agent that has none."""
    if checkpoint is None:
        from vsgm_bench.agents import AGENTS
        from vsgm_bench.agents.learned import shipped_checkpoint

        path = getattr(AGENTS.get(agent), "SHIPPED_FILE", None) or shipped_checkpoint(agent)
        if path is None:
            return None
    else:
        path = Path(checkpoint)
    return file_sha256(path)


@dataclass(frozen=True, kw_only=True)
class RunSettings:
    """A run folder's ``run.json``: the run's ``RunSpec`` and what its results also depend on, the
    checkpoint's content and the package versions. A rerun into the folder must have the same."""

    spec: RunSpec
    checkpoint_sha256: str | None
    """``checkpoint_sha256(agent, checkpoint)``: a checkpoint rewritten at its path is another one."""
    versions: dict[str, str]
    """``versions()``."""

    @classmethod
    def create(cls, spec: RunSpec) -> RunSettings:
        """The settings of ``spec`` run now: with its checkpoint's digest and this environment's versions."""
        return cls(spec=spec, checkpoint_sha256=checkpoint_sha256(spec.agent, spec.checkpoint), versions=versions())

    def to_dict(self) -> dict[str, Any]:
        """``run.json``'s content: the spec's values beside the digest and the versions."""
        return self.spec.to_dict() | {"checkpoint_sha256": self.checkpoint_sha256, "versions": dict(self.versions)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunSettings:
        """Reads ``to_dict``'s content back (``RunSpec.from_dict`` for the spec); TypeError, KeyError or
        ValueError when it is not that."""
        spec = {name: value for name, value in data.items() if name not in ("checkpoint_sha256", "versions")}
        return cls(spec=RunSpec.from_dict(spec), checkpoint_sha256=data["checkpoint_sha256"], versions=data["versions"])

    def manifest(self) -> Manifest:
        """What the run's results are measured with (results.json's ``manifest``), the episode list
        and capability subset read now."""
        listed, subsets = self.spec.list_digests()
        return Manifest(
            spec=self.spec,
            checkpoint_sha256=self.checkpoint_sha256,
            list_sha256=listed,
            subset_sha256=subsets,
            version=self.versions["vsgm-bench"],
        )

    def config(self, workers: int, ray: str | None) -> dict[str, Any]:
        """results.json's ``config``: the settings without the versions (results.json has its
        own), and how this command ran the jobs."""
        settings = self.to_dict()
        del settings["versions"]
        return settings | {"workers": workers, "ray": ray}

    def differences(self, other: RunSettings) -> list[str]:
        """Each setting (each package's version) where ``other`` differs: ``name this (other: that)``."""

        def flat(settings: RunSettings) -> dict[str, Any]:
            values = settings.to_dict()
            return values | {f"{name} version": version for name, version in values.pop("versions").items()}

        mine, theirs = flat(self), flat(other)
        return [
            f"{name} {mine.get(name)!r} (this command: {theirs.get(name)!r})"
            for name in dict.fromkeys([*mine, *theirs])
            if mine.get(name) != theirs.get(name)
        ]


MANIFEST_KEY = "manifest"
"""results.json's key of its ``Manifest``."""


@dataclass(frozen=True, kw_only=True)
class Manifest:
    """What a results.json was measured with, so that anyone can check it and compare it with
    another (``vsgm-bench results verify``, the leaderboard): the run's spec, the checkpoint's and
    the episode list's (and capability subset's) SHA-256, and the package version."""

    spec: RunSpec
    checkpoint_sha256: str | None
    list_sha256: str
    """The SHA-256 of the split's episode list file the run read."""
    subset_sha256: str | None
    """The SHA-256 of the split's capability-subset file, for a run of a subset."""
    version: str
    """The vsgm-bench version (CHANGELOG.md: it changes with every rule that can move a score)."""

    def to_dict(self) -> dict[str, Any]:
        """The manifest as JSON values: the spec's agent, track and level first, where a reader
        groups results by them, then the digests, the version and the whole spec."""
        head = {"agent": self.spec.agent, "track": self.spec.track.value, "level": self.spec.level.value}
        digests = {name: value for name, value in asdict(self).items() if name != "spec"}
        return head | digests | {"settings": self.spec.to_dict()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Manifest:
        """Reads ``to_dict``'s values back (the heads are not read: ``verify`` compares them with the
        spec); TypeError, KeyError or ValueError when it is not one."""
        return cls(
            spec=RunSpec.from_dict(data["settings"]),
            checkpoint_sha256=data["checkpoint_sha256"],
            list_sha256=data["list_sha256"],
            subset_sha256=data["subset_sha256"],
            version=data["version"],
        )


class _JobRunner:
    """Keeps one ``VSGM-Mixed-v0`` per split, level and track in a process (building an env is the
    expensive part)."""

    def __init__(self):
        self.envs = {}

    def _env(self, job: Job):
        import gymnasium as gym

        import vsgm_bench  # noqa: F401
        from vsgm_bench.tasks.episodes import MIXED_ENV_ID

        spec = job.spec
        key = (spec.split, spec.episode_list, spec.level, spec.resolution, spec.track)
        if key not in self.envs:
            if spec.level == ActionLevel.LOW:
                self.envs[key] = gym.make(
                    MIXED_ENV_ID, split=spec.split, obs_mode=spec.track.obs_mode, episode_list=spec.episode_list
                ).unwrapped
            else:
                from vsgm_bench.evaluation.skill import make_level_env

                self.envs[key] = make_level_env(spec.level, spec.split, spec.resolution, spec.episode_list)
        return self.envs[key]

    def __call__(self, job: Job) -> JobResult:
        from vsgm_bench.agents import make_agent
        from vsgm_bench.agents.base import check_track
        from vsgm_bench.evaluation.low import evaluate_episode, evaluate_subgoal

        kwargs = dict(job.spec.agent_options) | ({"checkpoint": job.spec.checkpoint} if job.spec.checkpoint else {})
        agent = make_agent(job.spec.agent, **kwargs)
        if job.spec.level != ActionLevel.LOW:
            return JobResult(self._skill_episode(self._env(job), agent, job), [])
        check_track(job.spec.agent, agent.requirements, job.spec.track)
        env = self._env(job)
        if job.spec.replay is None:
            result = evaluate_episode(
                env, agent, job.episode_index, accounting=job.spec.accounting, repeat_idx=job.repeat_idx
            )
        else:
            from vsgm_bench.replay import EpisodeRecorder

            path = Path(job.spec.replay) / job.replay_name
            with EpisodeRecorder(path, job.episode_name, track=job.spec.track.value) as recorder:
                result = evaluate_episode(
                    env,
                    agent,
                    job.episode_index,
                    recorder=recorder,
                    accounting=job.spec.accounting,
                    repeat_idx=job.repeat_idx,
                )
        subgoal_results = (
            [
                evaluate_subgoal(
                    env, make_agent(job.spec.agent, **kwargs), job.episode_index, index, repeat_idx=job.repeat_idx
                )
                for index in range(len(env.episode.subgoals))
            ]
            if job.spec.subgoals
            else []
        )
        return JobResult(result, subgoal_results)

    @staticmethod
    def _skill_episode(env, agent, job: Job) -> SkillEpisodeResult:
        from vsgm_bench.evaluation.skill import evaluate_skill_episode

        options = {
            "instruction": job.instruction,
            "target": job.target,
            "level": job.spec.level,
            "repeat_idx": job.repeat_idx,
        }
        if job.spec.replay is None:
            return evaluate_skill_episode(env, agent, job.episode_index, **options)
        from vsgm_bench.replay import SkillEpisodeRecorder

        with SkillEpisodeRecorder(Path(job.spec.replay) / job.replay_name, job.episode_name) as recorder:
            return evaluate_skill_episode(env, agent, job.episode_index, recorder=recorder, **options)

    def close(self) -> None:
        for env in self.envs.values():
            env.close()
        self.envs = {}


@lru_cache(maxsize=1)
def _process_runner() -> _JobRunner:
    """The runner of this worker process: its envs live as long as the process."""
    return _JobRunner()


def _run_in_process(job: Job) -> JobResult:
    """``job``'s result in a worker process, with the envs it keeps (``_process_runner``)."""
    return _process_runner()(job)


def error_result(job: Job, reason: str) -> JobResult:
    """The record of a job that faulted on every try (its worker passed ``--episode-timeout`` or
    died): a failed episode with no goal condition met, its ``error`` saying why, no subgoal rows.
    The aggregates count it as a failure and say how many there are (``metrics.aggregate``)."""
    from vsgm_bench.tasks.episodes import load_episodes

    episode = load_episodes(job.spec.split, job.spec.episode_list)[job.episode_index]
    task_type, named = episode.params.task_type, {"repeat_idx": job.repeat_idx, "error": reason}
    if job.spec.level == ActionLevel.LOW:
        return JobResult(
            EpisodeResult(
                job.episode_name, task_type, False, 0, 0, episode.expert_length, 0, job.spec.accounting, **named
            ),
            [],
        )
    instruction = episode.annotation(job.repeat_idx).goal if job.instruction is None else job.instruction
    named |= {"expert_length": episode.expert_length}
    return JobResult(
        SkillEpisodeResult(job.episode_name, task_type, False, 0, 0, 0, 0, 0, False, instruction, **named), []
    )


def _run_on_ray_node(job: Job) -> JobResult:
    """``_run_in_process`` in a Ray task, its episode's row naming the node it ran on (``ray_node``)."""
    result = _run_in_process(job)
    return result._replace(episode=replace(result.episode, node=ray_node()))


def _run_serially(jobs: list[Job]) -> Iterator[tuple[int, JobResult]]:
    runner = _JobRunner()
    try:
        yield from enumerate(map(runner, jobs))
    finally:
        runner.close()


def iter_jobs(
    jobs: list[Job], workers: int = 1, ray_address: str | None = None, limits: Limits | None = None
) -> Iterator[tuple[int, JobResult]]:
    """Evaluates the jobs, serially, in ``workers`` spawned processes, or as Ray tasks at
    ``ray_address`` (``"local"`` or a head's ``HOST:PORT``; the cluster's CPUs then set the
    parallelism and ``workers`` is unused); yields (position in ``jobs``, result) as each job ends.
    In processes and on Ray, a job whose worker dies or passes ``limits.timeout_s`` is tried again
    (``limits.retries`` times) in a fresh worker, and ends as ``error_result`` when every try
    faulted; with a time limit, a serial run is a pool of one worker process (this process cannot
    stop a hung agent of its own)."""
    limits = Limits() if limits is None else limits
    if ray_address is None and workers <= 1 and limits.timeout_s is None:
        return _run_serially(jobs)
    function = _run_in_process if ray_address is None else _run_on_ray_node
    outcomes = iter_items(function, jobs, workers, limits, ray_address)
    return (
        (position, error_result(jobs[position], str(outcome)) if isinstance(outcome, ItemFailed) else outcome)
        for position, outcome in outcomes
    )


def run_jobs(
    jobs: list[Job],
    workers: int = 1,
    progress: Callable[[EpisodeResult], None] | None = None,
    ray_address: str | None = None,
    limits: Limits | None = None,
) -> list[JobResult]:
    """``iter_jobs``' results in job order; ``progress`` gets each episode's result as it ends."""
    results: list[JobResult | None] = [None] * len(jobs)
    for position, result in iter_jobs(jobs, workers, ray_address, limits):
        results[position] = result
        if progress is not None:
            progress(result.episode)
    return results


def versions() -> dict[str, str]:
    """The versions a run's results depend on: this package's (``vsgm_bench.__version__``, read from
    the code rather than the install's metadata, which an editable install keeps from its install
    time), its simulator's, torch's, gymnasium's and Python's."""
    from importlib.metadata import version

    import vsgm_bench

    others = {name: version(name) for name in ("mani-skill", "sapien", "torch", "gymnasium")}
    return {"vsgm-bench": vsgm_bench.__version__} | others | {"python": platform.python_version()}


def aggregates_of(
    level: ActionLevel, episodes: list[EpisodeResult | SkillEpisodeResult], subgoals: list[SubgoalResult]
) -> tuple[dict[str, dict[str, float]], dict[str, dict[str, float]]]:
    """results.json's ``aggregates`` and ``subgoals`` of a run's results at ``level``: ALFRED's
    per type (``aggregate_by_type``, ``aggregate_subgoals``), or EB-ALFRED's at the skill and text
    levels (``aggregate_skill_results``)."""
    by_type = aggregate_by_type(episodes) if level == ActionLevel.LOW else aggregate_skill_results(episodes)
    return by_type, aggregate_subgoals(subgoals) if subgoals else {}


TIMING_KEY = "timing"
"""results.json's key of its ``RunTiming``."""


@dataclass(frozen=True)
class RunTiming:
    """How long the ``vsgm-bench run`` command that wrote a results.json spent evaluating
    (results.json's ``timing``; the leaderboard's evaluation minutes). Files written before it
    existed have none."""

    seconds: float
    """Wall-clock seconds of the evaluations this command ran (``run_in_folder``), env building included."""
    workers: int
    """The worker processes it ran them in (1: serially); a Ray run's CPUs are not counted."""
    evaluations: int
    """The evaluations it ran; fewer than the file's rows when it resumed a run whose earlier call was
    interrupted (that call wrote no results.json, so its part is not in ``seconds``)."""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunTiming:
        return cls(**data)

    def after(self, earlier: RunTiming | None) -> RunTiming:
        """This call's timing added to ``earlier``, the timing of the results.json an earlier call wrote
        in the same folder (its seconds and evaluations), when both ran with the same workers: a
        finished run run again keeps what it cost. Otherwise this call's alone."""
        if earlier is None or earlier.workers != self.workers:
            return self
        return RunTiming(earlier.seconds + self.seconds, self.workers, earlier.evaluations + self.evaluations)


def written_timing(out: Path) -> RunTiming | None:
    """The ``RunTiming`` of the results.json in run folder ``out``; None where there is none (no file,
    an unreadable one, or one written before timings)."""
    try:
        return RunTiming.from_dict(json.loads((out / RESULTS_NAME).read_text())[TIMING_KEY])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def write_results(
    out: Path,
    config: dict,
    results: list[JobResult],
    manifest: Manifest | None = None,
    measured_versions: dict[str, str] | None = None,
    timing: RunTiming | None = None,
) -> dict:
    """Writes episodes.csv (a row per episode), then results.json, each atomically: a results.json
    means that both are complete. Returns the report. At the skill level the aggregates are
    ``aggregate_skill_results``' (EB-ALFRED's), and a row's ``trace`` (each skill, its feedback and
    the agent's exchanges with a language model) is in results.json only. ``manifest``: what the
    run was measured with (``RunSettings.manifest``), for ``vsgm-bench results verify``;
    ``measured_versions``: the versions the results were measured with, when not this process's
    (``versions()``; merged shards keep theirs); ``timing``: how long the command evaluated (``RunTiming``)."""
    episodes = [r.episode for r in results]
    subgoals = [s for r in results for s in r.subgoals]
    rows = [r.to_dict() for r in episodes]
    level = ActionLevel.SKILL if is_skill_level(config) else ActionLevel.LOW
    aggregates, subgoal_aggregates = aggregates_of(level, episodes, subgoals)
    report = {
        "config": config,
        "versions": versions() if measured_versions is None else dict(measured_versions),
        "aggregates": aggregates,
        "subgoals": subgoal_aggregates,
        "episodes": rows,
        "subgoal_results": [s.to_dict() for s in subgoals],
    } | ({} if manifest is None else {MANIFEST_KEY: manifest.to_dict()})
    report |= {} if timing is None else {TIMING_KEY: timing.to_dict()}
    out.mkdir(parents=True, exist_ok=True)
    columns = [name for name in rows[0] if name not in CSV_OMITTED] if rows else ["episode_name"]
    buffer = io.StringIO(newline="")
    writer = csv.DictWriter(buffer, fieldnames=columns, extrasaction="ignore")
    writer.writeheader()
    writer.writerows(rows)
    write_text(out / EPISODES_NAME, buffer.getvalue())
    write_json(out / RESULTS_NAME, report)
    return report


CSV_OMITTED = frozenset({"trace"})
"""Row fields that episodes.csv leaves out: a skill episode's trace is a list, not a cell."""


class RunFolderError(ValueError):
    """The ``--out`` folder cannot take this run: another run is using it, or it holds another run's
    files, or unreadable ones."""


def run_folder_lock(out: Path) -> AbstractContextManager[None]:
    """Holds the run folder's lock (the folder must exist) for ``start_run``, ``run_in_folder`` and
    ``write_results``; RunFolderError at once when another run holds it."""
    return exclusive_lock(
        out, RunFolderError(f"another vsgm-bench run is using {out}; wait for it to end, or use another --out")
    )


def replay_folder_lock(replay: Path | None, out: Path) -> AbstractContextManager[None]:
    """Holds the ``--replay`` folder's lock (the folder must exist) beside ``run_folder_lock(out)``:
    two runs writing replays into one folder would overwrite each other's replays and remove each
    other's temp files as stale. RunFolderError at once when another run holds it; nothing to hold
    without replays or when they go into ``out`` itself, which its own lock covers."""
    if replay is None or Path(replay).resolve() == Path(out).resolve():
        return nullcontext()
    return exclusive_lock(
        replay,
        RunFolderError(
            f"another vsgm-bench run writes its replays to {replay}; wait for it to end, or use another --replay"
        ),
    )


def read_settings(out: Path) -> RunSettings | None:
    """The settings of the run in ``out``; None when it has no ``run.json``."""
    path = out / RUN_NAME
    if not path.exists():
        return None
    try:
        return RunSettings.from_dict(json.loads(path.read_text()))
    except (TypeError, KeyError, ValueError):
        raise RunFolderError(f"{path} is not a vsgm-bench run.json; use --overwrite, or another --out") from None


def record_path(out: Path, job: Job) -> Path:
    """Where ``job``'s record is once it has finished: ``jobs/{episode index}-{repeat_idx}.json``."""
    return out / JOBS_DIR / f"{job.episode_index}-{job.repeat_idx}.json"


def _load_record(path: Path, level: ActionLevel) -> JobResult:
    try:
        return JobResult.from_dict(json.loads(path.read_text()), level)
    except (TypeError, KeyError, ValueError, AttributeError):
        raise RunFolderError(f"{path} is not a vsgm-bench job record; use --overwrite, or another --out") from None


def read_record(out: Path, job: Job) -> JobResult:
    """``job``'s recorded result; RunFolderError when the record is not one of this job."""
    path = record_path(out, job)
    result = _load_record(path, job.spec.level)
    if (result.episode.episode_name, result.episode.repeat_idx) != (job.episode_name, job.repeat_idx):
        raise RunFolderError(
            f"{path} records {result.episode.episode_name}, but episode {job.episode_index} of {job.spec.split} is "
            f"{job.episode_name} now (its list changed); use --overwrite, or another --out"
        )
    return result


def _clear_run(out: Path, previous: RunSettings | None) -> None:
    """Removes a previous run's files: its replays (those its records name), records, results and settings."""
    from vsgm_bench.replay import replay_file_name

    records = sorted((out / JOBS_DIR).glob("*.json"))
    if previous is not None and previous.spec.replay is not None:
        for path in records:
            try:
                episode = _load_record(path, previous.spec.level).episode
            except RunFolderError:
                continue
            (Path(previous.spec.replay) / replay_file_name(episode.episode_name, episode.repeat_idx)).unlink(
                missing_ok=True
            )
    for path in [*records, out / RESULTS_NAME, out / EPISODES_NAME, out / RUN_NAME]:
        path.unlink(missing_ok=True)


def _remove_stale_temp_files(out: Path, jobs: list[Job]) -> None:
    """What writers killed mid-write left: temp files of the folder's files and of the jobs' replays."""
    patterns = [(out, temp_pattern(name)) for name in (RESULTS_NAME, EPISODES_NAME, RUN_NAME)]
    patterns.append((out / JOBS_DIR, temp_pattern("*.json")))
    patterns += [(Path(job.spec.replay), temp_pattern(job.replay_name)) for job in jobs if job.spec.replay]
    for folder, pattern in patterns:
        for path in folder.glob(pattern):
            path.unlink(missing_ok=True)


def start_run(out: Path, settings: RunSettings, overwrite: bool = False) -> tuple[list[Job], dict[int, JobResult]]:
    """Prepares ``out`` for the run of ``settings``; returns its jobs and the results of those that
    an earlier run of the same settings finished, by position in the jobs (not its error rows:
    a rerun tries those jobs again).

    A folder that holds another run (other settings, or results without ``run.json``) is refused
    with RunFolderError, naming the difference, unless ``overwrite``: then the previous run's files
    (records, results, replays) are removed first. The previous results files go in any case (they
    are rewritten when every job is done), and so do the temp files of writers killed mid-write.
    Call it under ``run_folder_lock``.
    """
    out.mkdir(parents=True, exist_ok=True)
    try:
        previous = read_settings(out)
    except RunFolderError:
        if not overwrite:
            raise
        previous = None
    if overwrite:
        _clear_run(out, previous)
    elif previous is None:
        found = [name for name in (RESULTS_NAME, EPISODES_NAME, JOBS_DIR) if (out / name).exists()]
        if found:
            raise RunFolderError(
                f"{out} holds {', '.join(found)} but no {RUN_NAME} (a run of an earlier vsgm-bench?); "
                f"use --overwrite to replace them, or another --out"
            )
    elif previous != settings:
        raise RunFolderError(
            f"{out} holds a run of other settings: {'; '.join(previous.differences(settings))}; "
            f"use --overwrite to replace it, or another --out"
        )
    for name in (RESULTS_NAME, EPISODES_NAME):
        (out / name).unlink(missing_ok=True)
    jobs = settings.spec.jobs()
    (out / JOBS_DIR).mkdir(exist_ok=True)
    _remove_stale_temp_files(out, jobs)
    write_json(out / RUN_NAME, settings.to_dict())
    recorded = {position: read_record(out, job) for position, job in enumerate(jobs) if record_path(out, job).exists()}
    return jobs, {position: result for position, result in recorded.items() if result.episode.error is None}


def run_in_folder(
    out: Path,
    jobs: list[Job],
    finished: dict[int, JobResult],
    workers: int = 1,
    progress: Callable[[EpisodeResult], None] | None = None,
    ray_address: str | None = None,
    limits: Limits | None = None,
) -> list[JobResult]:
    """Runs the jobs that are not ``finished`` (``start_run``'s) as ``iter_jobs`` (with ``limits``),
    recording each one in ``out`` as soon as it ends, an error row too; returns every job's result,
    in job order. ``progress`` gets each newly finished episode's result."""
    results = [finished.get(position) for position in range(len(jobs))]
    todo = [position for position, result in enumerate(results) if result is None]
    for k, result in iter_jobs([jobs[position] for position in todo], workers, ray_address, limits):
        write_json(record_path(out, jobs[todo[k]]), result.to_dict())
        results[todo[k]] = result
        if progress is not None:
            progress(result.episode)
    return results


def is_skill_level(config: dict) -> bool:
    """Whether a run's config (results.json's) is of the skill or text level (EB-ALFRED's figures);
    configs written before the levels are the low level's."""
    return ActionLevel(config.get("level", ActionLevel.LOW)) != ActionLevel.LOW
