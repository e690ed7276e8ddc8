"""Fixed, versioned episode lists per split, and their deterministic generation.

A list (``assets/episodes/<split>.json``) holds, per episode: the task parameters, floor plan and
reset seed, the objects the room must contain, the expert's subgoals and low-level actions (its
length is ALFRED's L*), and the language: ``language.ANNOTATIONS`` annotations (goal and step-by-step
instructions), as an ALFRED trajectory has about three, each evaluated once (ALFRED's
``repeat_idx``). Every run of the benchmark evaluates the same episodes.
``generate_split`` rebuilds a list from its split name and a seed: episodes are sampled
(``tasks.sampler``), placed, checked (goal not met at the start) and solved by the expert; only
solved ones are listed. Generation is resumable: the file is rewritten atomically after each
accepted episode, and a rerun continues from what is there. With ``workers`` it solves tries in
spawned processes and lists the same episodes (``generate_split``).
"""

from __future__ import annotations

import gc
import json
import queue
import warnings
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from vsgm_bench.core.files import write_text
from vsgm_bench.envs.catalog import assets_dir
from vsgm_bench.envs.floor_plans import SPLITS
from vsgm_bench.tasks.definitions import TASK_TYPES, TaskParams
from vsgm_bench.tasks.expert import ExpertFailed, ExpertRunner, Subgoal, expert_mask
from vsgm_bench.tasks.language import ANNOTATIONS, Annotation, Annotator
from vsgm_bench.tasks.planner import PlanningFailed
from vsgm_bench.tasks.sampler import SampledTask, TaskSampler, accept, rule_violations

LIST_VERSION = 2
"""2: each episode lists its ``annotations``; version 1 listed one goal and its instructions, read as
the first annotation (``vsgm-bench episodes annotate`` writes the others)."""
EPISODES_DIR = "episodes"
PRIVATE_SPLIT = "private"
"""``vsgm-bench episodes generate --split private``: a fresh test list that only its holder's seed
draws, for scoring submitted agents on episodes no one trained or tuned on."""
PRIVATE_OF = "tests_unseen"
"""The split a private list is a list of: its held-out floor plans and its ALFRED counts per type."""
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

    def subgoal_expert_length(self, index: int) -> int:
        """The expert's low-level actions of subgoal ``index`` (the L* of its subgoal evaluation's PLW)."""
        return sum(1 for _, _, high_idx in self.expert_actions if high_idx == index)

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


def read_list(path: Path) -> list[Episode]:
    """The episodes of a list file; [] when there is none. ValueError for a version it cannot read."""
    if not path.exists():
        return []
    data = json.loads(path.read_text())
    if data.get("version") not in READABLE_VERSIONS:
        readable = ", ".join(map(str, READABLE_VERSIONS))
        raise ValueError(f"{path} is episode-list version {data.get('version')}, expected one of {readable}")
    return [Episode.from_dict(e) for e in data["episodes"]]


@lru_cache(maxsize=16)
def load_episodes(split: str, path: str | None = None) -> tuple[Episode, ...]:
    """The shipped episode list of a split, or the list file at ``path`` (a list of that split
    drawn with another seed: a maintainer's private test list, ``vsgm-bench episodes generate
    --split private``); ValueError when that file is a list of another split."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; choose from {', '.join(SPLITS)}")
    file = episodes_path(split) if path is None else Path(path)
    episodes = read_list(file)
    if not episodes:
        raise FileNotFoundError(f"no episode list for {split} at {file}; run `vsgm-bench episodes --split {split}`")
    if path is not None and json.loads(file.read_text()).get("split") != split:
        raise ValueError(f"{file} is not a list of {split}'s episodes")
    return tuple(episodes)


def select_episodes(
    split: str,
    task_types: Sequence[str] | None = None,
    per_type: int | Mapping[str, int] | None = None,
    path: str | None = None,
) -> list[int]:
    """The first ``per_type`` listed episodes of each task type (all types when None), type after
    type, as indices into the split's list: the one index space of an episode, shared by
    ``vsgm-bench run`` and the demo files (``VSGM-Mixed-v0``'s ``options={"episode": i}``).
    ``per_type`` caps every type alike (an int), or each type it names (a mapping: a type it does
    not name keeps all its listed episodes); None keeps all. ``path``: the list file read instead
    of the shipped one (``load_episodes``).

    Raises:
        ValueError: an unknown task type.
    """
    names = list(dict.fromkeys(TASK_TYPES if task_types is None else task_types))
    unknown = [name for name in names if name not in TASK_TYPES]
    if unknown:
        raise ValueError(f"unknown task type {unknown[0]!r}; choose from {', '.join(TASK_TYPES)}")
    episodes = load_episodes(split, path)
    selected = []
    for name in names:
        cap = per_type.get(name) if isinstance(per_type, Mapping) else per_type
        selected.extend([i for i, e in enumerate(episodes) if e.params.task_type == name][:cap])
    return selected


ALFRED_TEST_TRAJECTORIES = {"tests_seen": ("valid_seen", 483), "tests_unseen": ("valid_unseen", 488)}
"""ALFRED's test splits: the validation split of the same rooms and the test trajectories (ALFRED does
not publish the test lists' task types, so ``alfred_sizes`` gives them the validation split's
proportions)."""


def alfred_sizes(split: str) -> dict[str, int]:
    """ALFRED's trajectories per task type of ``split``: train's (``TaskType.alfred_frequency``, 6,574
    in all) and the validation splits' (``TaskType.alfred_valid``, 251 and 255); a test split's total
    in its validation split's proportions, rounded by largest remainder (ties in ``TASK_TYPES``
    order), so that the counts add up to the total."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; choose from {', '.join(SPLITS)}")
    if split == "train":
        return {name: kind.alfred_frequency for name, kind in TASK_TYPES.items()}
    if split in ("valid_seen", "valid_unseen"):
        seen = split == "valid_seen"
        return {name: kind.alfred_valid[0 if seen else 1] for name, kind in TASK_TYPES.items()}
    valid, total = ALFRED_TEST_TRAJECTORIES[split]
    shares = alfred_sizes(valid)
    quotas = {name: count * total / sum(shares.values()) for name, count in shares.items()}
    sizes = {name: int(quota) for name, quota in quotas.items()}
    by_remainder = sorted(quotas, key=lambda name: sizes[name] - quotas[name])
    for name in by_remainder[: total - sum(sizes.values())]:
        sizes[name] += 1
    return sizes


def _compact(payload: Any) -> str:
    return json.dumps(payload, indent=None, separators=(",", ":"))


class _ListFile:
    """A list file written again after every change to its episodes, as ``json.dumps`` of
    ``{"version", **meta, "episodes"}`` writes it, byte for byte. Each episode's entry is encoded
    once, so a write after an episode costs the writing of a list of thousands, not its encoding
    (about 1.4 s per write at train's 6,574 episodes)."""

    def __init__(self, path: Path, episodes: list[Episode]):
        self.path = path
        self.entries = [_compact(e.to_dict()) for e in episodes]

    def append(self, episode: Episode) -> None:
        self.entries.append(_compact(episode.to_dict()))

    def __setitem__(self, index: int, episode: Episode) -> None:
        self.entries[index] = _compact(episode.to_dict())

    def write(self, meta: dict[str, Any]) -> None:
        head = _compact({"version": LIST_VERSION, **meta})[:-1]
        self.path.parent.mkdir(parents=True, exist_ok=True)
        write_text(self.path, f'{head},"episodes":[{",".join(self.entries)}]}}')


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


def list_seed(path: Path) -> int:
    """The seed the list file at ``path`` was drawn with (``generate_split``'s)."""
    return int(json.loads(path.read_text())["seed"])


def listed_per_type(path: Path) -> dict[str, int]:
    """Episodes per task type already in the list at ``path`` (none when there is no list yet), so
    a progress bar of a grown list starts where the list stands."""
    return _counts(read_list(path))


def slot_stream(seed: int, split: str, task_type: str, slot: int) -> np.random.Generator:
    """The random stream of one listed slot (the ``slot``-th episode of a type): each slot has its
    own, so an interrupted list resumes exactly and a repaired slot draws as a fresh one would."""
    return np.random.default_rng([seed, SPLITS.index(split), list(TASK_TYPES).index(task_type), slot])


def _next_try(sampler: TaskSampler, task_type: str, rng: np.random.Generator) -> tuple[SampledTask, int] | None:
    """The next try of a slot from its stream: the sampled task and the reset seed it is placed
    with, or None when the drawn room offers no valid parameters. Only ``rng`` changes (the
    sampler's counts change when an episode is recorded), so a slot's tries can all be drawn before
    any of them is solved."""
    task = sampler.sample(task_type, rng)
    return None if task is None else (task, int(rng.integers(2**31)))


def _draw(
    env, split: str, sampler: TaskSampler, task_type: str, rng: np.random.Generator, slot: int
) -> tuple[SampledTask, Episode] | None:
    """One try at a slot: the sampled task and its solved episode, or None."""
    drawn = _next_try(sampler, task_type, rng)
    if drawn is None:
        return None
    task, seed = drawn
    episode = solve_episode(env, split, task, seed, slot)
    return None if episode is None else (task, episode)


@contextmanager
def _frozen_heap() -> Iterator[None]:
    """Moves the objects alive now (the imported modules' hundreds of thousands) out of the cyclic
    garbage collector's reach while generating, and back after. ManiSkill collects garbage at every
    rebuild of the scene (``BaseEnv._clear``: ``gc.collect()``, a new floor plan nearly every try),
    which otherwise walks all of them: about 0.4 s per try on this machine, a tenth of an episode.
    Objects made later (the scenes) are collected as before; nothing simulated depends on it."""
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


@lru_cache(maxsize=1)
def worker_env():
    """The env of this worker process (generation's, verification's): built once (with the heap
    frozen, ``_frozen_heap``), it lives as long as the process."""
    import gymnasium as gym

    gc.freeze()
    return gym.make("VSGM-Household-v0").unwrapped


TryKey = tuple[str, int, int]
"""(task type, slot, index of the try in the slot): which try a solved result answers."""


def _solve_in_worker(item: tuple[TryKey, str, SampledTask, int]) -> tuple[TryKey, Episode | None]:
    """A try's solved episode (or None), with its key (workers return them as each one ends)."""
    key, split, task, seed = item
    return key, solve_episode(worker_env(), split, task, seed, key[1])


class _TryFeed:
    """The items of ``map_in_processes`` when they are not known in advance: the pool takes the
    tries put here as they come (its task thread waits for them) until ``close``. Its length is the
    number of worker processes it asks for."""

    _END = None

    def __init__(self, workers: int):
        self.workers = workers
        self._queue: queue.SimpleQueue = queue.SimpleQueue()

    def __len__(self) -> int:
        return self.workers

    def __iter__(self):
        while (item := self._queue.get()) is not self._END:
            yield item

    def put(self, item: tuple[TryKey, str, SampledTask, int]) -> None:
        self._queue.put(item)

    def close(self) -> None:
        self._queue.put(self._END)


class _Solver:
    """Solves tries in this process (``workers`` 1, in the order they are submitted) or in
    ``workers`` spawned processes (``vsgm_bench.core.workers.map_in_processes``, results as each one
    ends). Use as a context manager: the pool (or the env) is closed on exit."""

    def __init__(self, split: str, workers: int):
        self.split = split
        self.workers = workers
        self.in_flight = 0
        self._done: deque[tuple[TryKey, Episode | None]] = deque()
        self._env = None
        self._feed: _TryFeed | None = None
        self._results: Iterator[tuple[TryKey, Episode | None]] | None = None

    def __enter__(self) -> _Solver:
        if self.workers == 1:
            import gymnasium as gym

            self._env = gym.make("VSGM-Household-v0").unwrapped
        else:
            from vsgm_bench.core.workers import map_in_processes

            self._feed = _TryFeed(self.workers)
            self._results = map_in_processes(_solve_in_worker, self._feed, self.workers, ordered=False)
        return self

    def submit(self, key: TryKey, task: SampledTask, seed: int) -> None:
        self.in_flight += 1
        if self._env is not None:
            self._done.append((key, solve_episode(self._env, self.split, task, seed, key[1])))
        else:
            self._feed.put((key, self.split, task, seed))

    def result(self) -> tuple[TryKey, Episode | None]:
        """The next solved try (one must be in flight)."""
        if self.in_flight == 0:
            raise ValueError("no try is in flight: submit one before asking for a result")
        self.in_flight -= 1
        return self._done.popleft() if self._env is not None else next(self._results)

    def __exit__(self, *exc) -> None:
        if self._env is not None:
            self._env.close()
        else:
            self._feed.close()
            self._results.close()


@dataclass
class _Chain:
    """One task type's slots as generation fills them: its current slot's stream, the tries drawn
    from it and their outcomes so far, and the episodes accepted but not yet written (a later
    type's, while an earlier type is still being filled)."""

    task_type: str
    target: int
    """Episodes of the type the list is to hold."""
    count: int
    """Episodes of the type listed or accepted so far: the index of the current slot."""
    budget: int
    """Tries the type may still take (``max_tries * target`` in all, as a serial run counts)."""
    rng: np.random.Generator | None = None
    tries: list[tuple[SampledTask, int] | None] = field(default_factory=list)
    """The current slot's tries drawn so far, in stream order."""
    outcomes: dict[int, Episode | None] = field(default_factory=dict)
    """Index of a try -> its solved episode or None, for the tries whose outcome is known."""
    accepted: list[Episode] = field(default_factory=list)

    def can_draw(self) -> bool:
        return self.count < self.target and len(self.tries) < self.budget

    def done(self) -> bool:
        """Whether the type needs no more tries and none of the current slot's is unresolved."""
        return not self.can_draw() and len(self.outcomes) == len(self.tries)


def _resolve(chain: _Chain, sampler: TaskSampler) -> None:
    """Takes the current slot's first solved try, in stream order, once every earlier try is known
    to have failed: records its task and moves the chain to its next slot."""
    for index, drawn in enumerate(chain.tries):
        if index not in chain.outcomes:
            return
        episode = chain.outcomes[index]
        if episode is not None:
            sampler.record(drawn[0])
            chain.accepted.append(episode)
            chain.count += 1
            chain.budget -= index + 1
            chain.rng, chain.tries, chain.outcomes = None, [], {}
            return


def generate_split(
    split: str,
    per_type: int | Mapping[str, int],
    seed: int = 0,
    out: Path | None = None,
    progress: Callable[[Episode], None] | None = None,
    max_tries: int = 40,
    task_types: Sequence[str] | None = None,
    workers: int = 1,
) -> list[Episode]:
    """Builds (or completes) a split's list: ``per_type`` solved episodes of each task type, or
    ``per_type[name]`` of each type it names (``alfred_sizes``: ALFRED's), of ``task_types`` only
    when given (a training list grows type by type, as the paper's pick & place first). New
    episodes are appended; each slot has its own random stream, so an interrupted run resumes
    exactly.

    With ``workers`` > 1 the tries are solved in that many spawned processes and the list is the
    same, byte for byte. A type's slots depend on the episodes of that type accepted before them
    (the sampler's counts are per type), and a slot's tries are drawn from its stream before any of
    them is solved (``_next_try``). So the types are filled side by side, and when there are fewer
    types left than workers, a slot's next tries are solved ahead; a slot takes its first solved try
    in stream order, and a type takes ``max_tries`` tries per episode it is to hold at most, as a
    serial run. The list is written in the serial run's order, after each episode: a later type's
    accepted episodes wait in memory until the types before it are complete (a kill loses them,
    not the list's consistency: the rerun draws them again).

    Raises:
        ValueError: ``workers`` below 1, or a ``per_type`` mapping that names an unknown task type.
    """
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    targets = dict.fromkeys(TASK_TYPES, per_type) if isinstance(per_type, int) else dict(per_type)
    unknown = sorted(set(targets) - set(TASK_TYPES))
    if unknown:
        raise ValueError(f"per_type names unknown task type {unknown[0]!r}; choose from {', '.join(TASK_TYPES)}")
    path = out or episodes_path(split)
    episodes = read_list(path)
    listed = _ListFile(path, episodes)
    sampler = TaskSampler(split)
    for episode in episodes:
        sampler.record(SampledTask(episode.floor_plan, episode.params, episode.required_objects))
    chains = [
        _Chain(name, targets[name], sum(e.params.task_type == name for e in episodes), max_tries * targets[name])
        for name in TASK_TYPES
        if name in targets and (task_types is None or name in task_types)
    ]
    by_type = {chain.task_type: chain for chain in chains}
    with _frozen_heap(), _Solver(split, workers) as solver:
        while chains:
            for episode in chains[0].accepted:
                episodes.append(episode)
                listed.append(episode)
                listed.write({"split": split, "seed": seed, "per_type": _counts(episodes)})
                if progress is not None:
                    progress(episode)
            chains[0].accepted.clear()
            if chains[0].done():
                chains.pop(0)
                continue
            while solver.in_flight < workers and (chain := _least_busy(chains)) is not None:
                if chain.rng is None:
                    chain.rng = slot_stream(seed, split, chain.task_type, chain.count)
                drawn = _next_try(sampler, chain.task_type, chain.rng)
                chain.tries.append(drawn)
                if drawn is None:
                    chain.outcomes[len(chain.tries) - 1] = None
                else:
                    solver.submit((chain.task_type, chain.count, len(chain.tries) - 1), *drawn)
            if solver.in_flight:
                (task_type, slot, index), episode = solver.result()
                chain = by_type[task_type]
                if slot == chain.count:
                    chain.outcomes[index] = episode
                    _resolve(chain, sampler)
    return episodes


def _least_busy(chains: list[_Chain]) -> _Chain | None:
    """The chain to draw the next try from: of those that may draw, the one with the fewest tries
    being solved, the earliest in the list's order among equals (a serial run's only one)."""
    ready = [chain for chain in chains if chain.can_draw()]
    return min(ready, key=lambda chain: len(chain.tries) - len(chain.outcomes), default=None)


def reset_to(env, episode: Episode):
    """Resets ``env`` to a listed episode's start (its seed, floor plan and required objects);
    returns what ``reset`` returns."""
    return env.reset(
        seed=episode.seed, options={"floor_plan": episode.floor_plan, "required_objects": episode.required_objects}
    )


def replays_cleanly(env, episode: Episode) -> bool:
    """Whether every listed expert action still succeeds and the replay ends solved."""
    from vsgm_bench.tasks.definitions import goal_satisfied

    reset_to(env, episode)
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
    episodes = read_list(path)
    listed = _ListFile(path, episodes)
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
                episodes[k] = listed[k] = fresh
                listed.write(meta)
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
    episodes = read_list(path)
    listed = _ListFile(path, episodes)
    env = gym.make("VSGM-Household-v0").unwrapped
    annotated, differs = [], []
    try:
        for k, episode in enumerate(episodes):
            if len(episode.annotations) < count:
                reset_to(env, episode)
                annotator = Annotator(env.world, episode.seed, split, count)
                for action, target, _ in episode.expert_actions:
                    mask = None if target is None else expert_mask(env.sim, target)
                    env.step({"action": action, "mask": mask})
                written = annotator.annotations(episode.params, episode.subgoals)
                if written[0] != episode.annotations[0]:
                    differs.append(episode.id)
                episodes[k] = listed[k] = replace(
                    episode, annotations=episode.annotations + written[len(episode.annotations) :]
                )
                annotated.append(episode.id)
                listed.write(meta)
            if progress is not None:
                progress(episodes[k])
    finally:
        env.close()
    if data.get("version") != LIST_VERSION:
        listed.write(meta)
    return Annotated(tuple(annotated), tuple(differs))


def _replan(env, split: str, episode: Episode, slot: int) -> Episode | None:
    """The listed task planned again by the expert, or None when it no longer solves it."""
    task = SampledTask(episode.floor_plan, episode.params, episode.required_objects)
    return solve_episode(env, split, task, episode.seed, slot)


def replay(env, episode: Episode):
    """Replays an episode's expert actions (masks from the current segmentation); returns the last info."""
    reset_to(env, episode)
    info = {}
    for action, target, _ in episode.expert_actions:
        mask = None if target is None else expert_mask(env.sim, target)
        _, _, _, _, info = env.step({"action": action, "mask": mask})
    return info
