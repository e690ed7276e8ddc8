"""Fixed, versioned episode lists per split, and their deterministic generation.

A list (``assets/episodes/<split>.json``) holds, per episode: the task parameters, floor plan and
reset seed, the objects the room must contain, the expert's subgoals and low-level actions (its
length is ALFRED's L*), and the language: ``language.ANNOTATIONS`` annotations (goal and step-by-step
instructions), as an ALFRED trajectory has about three, each evaluated once (ALFRED's
``repeat_idx``). Every run of the benchmark evaluates the same episodes.
``generate_split`` rebuilds a list from its split name and a seed: episodes are sampled
(``tasks.sampler``), placed, checked (goal not met at the start) and solved by the expert; only
solved ones are listed. Generation is resumable: the file is rewritten atomically after each
accepted episode, and a rerun continues from what is there.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from vsgm_bench.envs.catalog import assets_dir
from vsgm_bench.envs.floor_plans import SPLITS
from vsgm_bench.files import write_text
from vsgm_bench.tasks.definitions import TASK_TYPES, TaskParams
from vsgm_bench.tasks.expert import ExpertFailed, ExpertRunner, Subgoal, expert_mask
from vsgm_bench.tasks.language import ANNOTATIONS, Annotation, Annotator
from vsgm_bench.tasks.planner import PlanningFailed
from vsgm_bench.tasks.sampler import SampledTask, TaskSampler, accept, rule_violations

LIST_VERSION = 2
"""2: each episode lists its ``annotations``; version 1 listed one goal and its instructions, read as
the first annotation (``vsgm-bench episodes annotate`` writes the others)."""
EPISODES_DIR = "episodes"
MIXED_ENV_ID = "VSGM-Mixed-v0"
"""The task env that holds every listed episode of a split, by its index in the list
(``select_episodes``): ``gym.make(MIXED_ENV_ID, split=split).reset(options={"episode": index})``."""


@dataclass(frozen=True)
class Episode:
    """One listed episode."""

    id: str
    split: str
    floor_plan: int
    seed: int
    params: TaskParams
    required_objects: dict[str, int]
    expert_actions: tuple[tuple[int, str | None, int], ...]
    """(action id, target object id or None, subgoal index) per low-level step."""
    subgoals: tuple[Subgoal, ...]
    """The expert's subgoals, GotoLocations with the pose it reached; one instruction each."""
    annotations: tuple[Annotation, ...]
    """The language, by ``repeat_idx``."""

    @property
    def expert_length(self) -> int:
        return len(self.expert_actions)

    @property
    def goal(self) -> str:
        """The first annotation's goal (``repeat_idx`` 0)."""
        return self.annotations[0].goal

    @property
    def instructions(self) -> tuple[str, ...]:
        """The first annotation's instructions (``repeat_idx`` 0)."""
        return self.annotations[0].instructions

    def annotation(self, repeat_idx: int) -> Annotation:
        """Annotation ``repeat_idx``; ValueError naming the episode's count when it has none of that index."""
        if isinstance(repeat_idx, bool) or not isinstance(repeat_idx, int | np.integer):
            raise ValueError(f"repeat_idx is an integer, got {repeat_idx!r} of type {type(repeat_idx).__name__}")
        if not 0 <= repeat_idx < len(self.annotations):
            raise ValueError(
                f"repeat_idx {repeat_idx} is out of range: {self.id} has {len(self.annotations)} annotation(s)"
            )
        return self.annotations[int(repeat_idx)]

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "split": self.split,
            "floor_plan": self.floor_plan,
            "seed": self.seed,
            "params": self.params.to_dict(),
            "required_objects": self.required_objects,
            "expert_actions": [list(a) for a in self.expert_actions],
            "subgoals": [s.to_dict() for s in self.subgoals],
            "annotations": [a.to_dict() for a in self.annotations],
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Episode:
        """Reads ``to_dict``'s entry back; a version-1 entry's goal and instructions are its one annotation."""
        annotations = data["annotations"] if "annotations" in data else [data]
        return cls(
            id=data["id"],
            split=data["split"],
            floor_plan=int(data["floor_plan"]),
            seed=int(data["seed"]),
            params=TaskParams(**data["params"]),
            required_objects=dict(data["required_objects"]),
            expert_actions=tuple(tuple(a) for a in data["expert_actions"]),
            subgoals=tuple(Subgoal.from_dict(s) for s in data["subgoals"]),
            annotations=tuple(Annotation.from_dict(a) for a in annotations),
        )


def episodes_path(split: str, folder: Path | None = None) -> Path:
    return (folder or assets_dir() / EPISODES_DIR) / f"{split}.json"


READABLE_VERSIONS = (1, LIST_VERSION)
"""List versions the loader reads (``Episode.from_dict`` reads a version-1 entry as one annotation)."""


def _read(path: Path) -> list[Episode]:
    if not path.exists():
        return []
    data = json.loads(path.read_text())
    if data.get("version") not in READABLE_VERSIONS:
        readable = ", ".join(map(str, READABLE_VERSIONS))
        raise ValueError(f"{path} is episode-list version {data.get('version')}, expected one of {readable}")
    return [Episode.from_dict(e) for e in data["episodes"]]


@lru_cache(maxsize=16)
def load_episodes(split: str) -> tuple[Episode, ...]:
    """The shipped episode list of a split."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; choose from {', '.join(SPLITS)}")
    path = episodes_path(split)
    episodes = _read(path)
    if not episodes:
        raise FileNotFoundError(f"no episode list for {split} at {path}; run `vsgm-bench episodes --split {split}`")
    return tuple(episodes)


def select_episodes(split: str, task_types: Sequence[str] | None = None, per_type: int | None = None) -> list[int]:
    """The first ``per_type`` listed episodes (all when None) of each task type (all types when
    None), type after type, as indices into the split's list: the one index space of an episode,
    shared by ``vsgm-bench run`` and the demo files (``VSGM-Mixed-v0``'s ``options={"episode": i}``).

    Raises:
        ValueError: an unknown task type.
    """
    names = list(dict.fromkeys(TASK_TYPES if task_types is None else task_types))
    unknown = [name for name in names if name not in TASK_TYPES]
    if unknown:
        raise ValueError(f"unknown task type {unknown[0]!r}; choose from {', '.join(TASK_TYPES)}")
    episodes = load_episodes(split)
    selected = []
    for name in names:
        selected.extend([i for i, e in enumerate(episodes) if e.params.task_type == name][:per_type])
    return selected


def _write_atomic(path: Path, episodes: list[Episode], meta: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"version": LIST_VERSION, **meta, "episodes": [e.to_dict() for e in episodes]}
    write_text(path, json.dumps(payload, indent=None, separators=(",", ":")))


def solve_episode(env, split: str, task, seed: int, index: int) -> Episode | None:
    """Places a sampled task, checks it and runs the expert; the listed episode, or None."""
    env.reset(seed=seed, options={"floor_plan": task.floor_plan, "required_objects": task.required_objects})
    if not accept(env.world, task):
        return None
    annotator = Annotator(env.world, seed, split)
    runner = ExpertRunner(env)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            trajectory = runner.run(task.params)
    except (ExpertFailed, PlanningFailed):
        return None
    if not trajectory.success:
        return None
    p = task.params
    episode_id = (
        f"{split}/{p.task_type}-{p.object_class}-{p.mrecep_target}-{p.parent_target or p.toggle_target}"
        f"-{task.floor_plan}/{index}"
    )
    return Episode(
        episode_id,
        split,
        task.floor_plan,
        seed,
        p,
        task.required_objects,
        tuple((int(s.action), s.target, s.high_idx) for s in trajectory.steps),
        tuple(trajectory.subgoals),
        annotator.annotations(p, trajectory.subgoals),
    )


def _counts(episodes: list[Episode]) -> dict[str, int]:
    """Listed episodes per task type."""
    return {name: sum(e.params.task_type == name for e in episodes) for name in TASK_TYPES}


def listed_per_type(path: Path) -> dict[str, int]:
    """Episodes per task type already in the list at ``path`` (none when there is no list yet), so
    a progress bar of a grown list starts where the list stands."""
    return _counts(_read(path))


def slot_stream(seed: int, split: str, task_type: str, slot: int) -> np.random.Generator:
    """The random stream of one listed slot (the ``slot``-th episode of a type): each slot has its
    own, so an interrupted list resumes exactly and a repaired slot draws as a fresh one would."""
    return np.random.default_rng([seed, SPLITS.index(split), list(TASK_TYPES).index(task_type), slot])


def _draw(
    env, split: str, sampler: TaskSampler, task_type: str, rng: np.random.Generator, slot: int
) -> tuple[SampledTask, Episode] | None:
    """One try at a slot: the sampled task and its solved episode, or None."""
    task = sampler.sample(task_type, rng)
    if task is None:
        return None
    episode = solve_episode(env, split, task, int(rng.integers(2**31)), slot)
    return None if episode is None else (task, episode)


def generate_split(
    split: str,
    per_type: int,
    seed: int = 0,
    out: Path | None = None,
    progress: Callable[[Episode], None] | None = None,
    max_tries: int = 40,
    task_types: Sequence[str] | None = None,
) -> list[Episode]:
    """Builds (or completes) a split's list: ``per_type`` solved episodes of each task type (of
    ``task_types`` only, when given: a training list grows type by type, as the paper's pick & place
    first). New episodes are appended; each slot has its own random stream, so an interrupted run
    resumes exactly."""
    import gymnasium as gym

    path = out or episodes_path(split)
    episodes = _read(path)
    sampler = TaskSampler(split)
    for episode in episodes:
        sampler.record(SampledTask(episode.floor_plan, episode.params, episode.required_objects))
    env = gym.make("VSGM-Household-v0").unwrapped
    try:
        for task_type in TASK_TYPES:
            if task_types is not None and task_type not in task_types:
                continue
            count = sum(e.params.task_type == task_type for e in episodes)
            tries = 0
            rng = None
            while count < per_type and tries < max_tries * per_type:
                if rng is None:
                    rng = slot_stream(seed, split, task_type, count)
                tries += 1
                drawn = _draw(env, split, sampler, task_type, rng, count)
                if drawn is None:
                    continue
                task, episode = drawn
                sampler.record(task)
                episodes.append(episode)
                count += 1
                rng = None
                _write_atomic(path, episodes, {"split": split, "seed": seed, "per_type": _counts(episodes)})
                if progress is not None:
                    progress(episode)
    finally:
        env.close()
    return episodes


def verify(env, episodes: list[Episode], progress: Callable[[Episode, bool], None] | None = None) -> list[str]:
    """Replays every episode's expert actions; returns the ids of those that do not end solved."""
    from vsgm_bench.tasks.definitions import goal_satisfied

    failed = []
    for episode in episodes:
        replay(env, episode)
        solved = goal_satisfied(env.world, episode.params)
        if not solved:
            failed.append(episode.id)
        if progress is not None:
            progress(episode, solved)
    return failed


def replays_cleanly(env, episode: Episode) -> bool:
    """Whether every listed expert action still succeeds and the replay ends solved."""
    from vsgm_bench.tasks.definitions import goal_satisfied

    env.reset(
        seed=episode.seed, options={"floor_plan": episode.floor_plan, "required_objects": episode.required_objects}
    )
    for action, target, _ in episode.expert_actions:
        mask = None if target is None else expert_mask(env.sim, target)
        if not env.step({"action": action, "mask": mask})[-1]["last_action_success"]:
            return False
    return goal_satisfied(env.world, episode.params)


@dataclass(frozen=True)
class Repair:
    """What ``repair`` did to a list, by episode id."""

    replanned: tuple[str, ...]
    """Episodes whose expert replay no longer ran cleanly: the same task, planned again."""
    redrawn: tuple[str, ...]
    """Episodes whose parameters broke a sampling rule, or whose task the expert no longer solves:
    their slot drawn again."""
    unsolved: tuple[str, ...]
    """Episodes left as they were: their slot found no solved episode in ``max_tries`` draws."""


def repair(
    split: str, progress: Callable[[Episode], None] | None = None, out: Path | None = None, max_tries: int = 40
) -> Repair:
    """Brings a split's list up to today's rules, slot by slot, after a change to the sampler's
    rules (``sampler.rule_violations``) or the world's (an expert replay that no longer runs
    cleanly, ``replays_cleanly``). A replay that fails is planned again: the same floor plan, seed,
    parameters and objects, with the expert's new actions, subgoals and instructions. A slot whose
    episode breaks a rule, or whose task the expert no longer solves, is drawn again from its own
    stream (``slot_stream``), the sampler counting the episodes listed before it, as a fresh
    generation would. Every other episode stays byte-identical."""
    import gymnasium as gym

    path = out or episodes_path(split)
    data = json.loads(path.read_text())
    meta = {key: data[key] for key in ("split", "seed", "per_type")}
    episodes = _read(path)
    env = gym.make("VSGM-Household-v0").unwrapped
    replanned, redrawn, unsolved = [], [], []
    try:
        for k, episode in enumerate(episodes):
            slot = int(episode.id.rsplit("/", 1)[1])
            broken = bool(rule_violations(episode.params))
            if not broken and replays_cleanly(env, episode):
                fresh = episode
            elif not broken and (planned := _replan(env, split, episode, slot)) is not None:
                fresh = planned
                replanned.append(episode.id)
            else:
                sampler = TaskSampler(split)
                for earlier in episodes[:k]:
                    sampler.record(SampledTask(earlier.floor_plan, earlier.params, earlier.required_objects))
                rng = slot_stream(meta["seed"], split, episode.params.task_type, slot)
                tries = (_draw(env, split, sampler, episode.params.task_type, rng, slot) for _ in range(max_tries))
                drawn = next(filter(None, tries), None)
                fresh = episode if drawn is None else drawn[1]
                (unsolved if drawn is None else redrawn).append(episode.id)
            if fresh is not episode:
                episodes[k] = fresh
                _write_atomic(path, episodes, meta)
            if progress is not None:
                progress(fresh)
    finally:
        env.close()
    return Repair(tuple(replanned), tuple(redrawn), tuple(unsolved))


@dataclass(frozen=True)
class Annotated:
    """What ``annotate`` did to a list, by episode id."""

    annotated: tuple[str, ...]
    """Episodes given annotations up to ``language.ANNOTATIONS``."""
    first_differs: tuple[str, ...]
    """Of those, the episodes whose first annotation, written again, differs from the listed one
    (the listed one is kept): their expert replay does not end in the world it was listed from."""


def annotate(
    split: str, progress: Callable[[Episode], None] | None = None, out: Path | None = None, count: int = ANNOTATIONS
) -> Annotated:
    """Gives every episode of a split's list ``count`` annotations, keeping those it has: the others
    are written as ``solve_episode`` writes them, from describers made at the episode's start state
    and asked after the replay of its expert actions (``Annotator``). The list is rewritten (as
    version ``LIST_VERSION``) after each episode, so an interrupted run resumes where it stopped;
    nothing else in an entry changes."""
    import gymnasium as gym

    path = out or episodes_path(split)
    data = json.loads(path.read_text())
    meta = {key: data[key] for key in ("split", "seed", "per_type")}
    episodes = _read(path)
    env = gym.make("VSGM-Household-v0").unwrapped
    annotated, differs = [], []
    try:
        for k, episode in enumerate(episodes):
            if len(episode.annotations) < count:
                env.reset(
                    seed=episode.seed,
                    options={"floor_plan": episode.floor_plan, "required_objects": episode.required_objects},
                )
                annotator = Annotator(env.world, episode.seed, split, count)
                for action, target, _ in episode.expert_actions:
                    mask = None if target is None else expert_mask(env.sim, target)
                    env.step({"action": action, "mask": mask})
                written = annotator.annotations(episode.params, episode.subgoals)
                if written[0] != episode.annotations[0]:
                    differs.append(episode.id)
                episodes[k] = replace(episode, annotations=episode.annotations + written[len(episode.annotations) :])
                annotated.append(episode.id)
                _write_atomic(path, episodes, meta)
            if progress is not None:
                progress(episodes[k])
    finally:
        env.close()
    if data.get("version") != LIST_VERSION:
        _write_atomic(path, episodes, meta)
    return Annotated(tuple(annotated), tuple(differs))


def _replan(env, split: str, episode: Episode, slot: int) -> Episode | None:
    """The listed task planned again by the expert, or None when it no longer solves it."""
    task = SampledTask(episode.floor_plan, episode.params, episode.required_objects)
    return solve_episode(env, split, task, episode.seed, slot)


def replay(env, episode: Episode):
    """Replays an episode's expert actions (masks from the current segmentation); returns the last info."""
    env.reset(
        seed=episode.seed, options={"floor_plan": episode.floor_plan, "required_objects": episode.required_objects}
    )
    info = {}
    for action, target, _ in episode.expert_actions:
        mask = None if target is None else expert_mask(env.sim, target)
        _, _, _, _, info = env.step({"action": action, "mask": mask})
    return info
