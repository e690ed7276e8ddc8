"""The expert replay that verifies a listed split, resumable and in worker processes
(``vsgm-bench episodes verify``).

An episode is verified by resetting its scene and replaying its listed expert actions: it passes
when the goal holds at the end (``solved_by_replay``). Each outcome is appended to the split's
record as it ends, a JSON-lines file of ``{"id", "entry", "solved"}`` per episode (``files.
append_json_line``), so that a run killed at any point, ``kill -9`` included, resumes where it
stopped. ``entry`` is a digest of the episode's listed entry: an episode whose entry the list has
changed since (``episodes repair``, a regenerated list) is verified again, one it no longer lists is
dropped from the record. At the end the split's summary (``Verification``) is written beside the
record: the list file's digest, solved / listed per task type, the ids that failed.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

from vsgm_bench.core.files import (
    append_json_line,
    exclusive_lock,
    file_sha256,
    json_line,
    resume_json_lines,
    write_bytes,
    write_json,
)
from vsgm_bench.envs.actions import Action
from vsgm_bench.tasks.episodes import Episode, episodes_path, read_list, reset_to, worker_env
from vsgm_bench.tasks.expert import expert_mask

RECORD_SUFFIX = ".jsonl"
"""A split's record: ``<folder>/<split>.jsonl``, a line per verified episode."""
SUMMARY_SUFFIX = ".json"
"""A split's summary: ``<folder>/<split>.json`` (``Verification.to_dict``)."""
DIGEST_CHARS = 16
"""Hex digits of an entry's SHA-256 kept in the record: 64 bits, no collision among a list's entries."""


class VerificationRecordError(ValueError):
    """A record that cannot be resumed: a damaged line, or another run verifying into it."""


@dataclass(frozen=True)
class Verification:
    """A split's verification: every listed episode replayed, now or by an earlier run."""

    split: str
    list_sha256: str
    """SHA-256 of the list file the episodes were read from."""
    per_type: dict[str, tuple[int, int]]
    """(solved, listed) per task type, in the list's order of first appearance."""
    failed: tuple[str, ...]
    """Ids of the episodes the expert replay does not solve, in the list's order."""
    resumed: int
    """Episodes whose outcome came from the record (an earlier run), not replayed again."""

    @property
    def listed(self) -> int:
        return sum(listed for _, listed in self.per_type.values())

    @property
    def solved(self) -> int:
        return self.listed - len(self.failed)

    def to_dict(self) -> dict:
        return asdict(self) | {"listed": self.listed, "solved": self.solved}


def entry_digest(episode: Episode) -> str:
    """The digest of an episode's listed entry (its ``to_dict`` as compact JSON, ``files.json_line``)."""
    return hashlib.sha256(json_line(episode.to_dict())).hexdigest()[:DIGEST_CHARS]


def solved_by_replay(env, episode: Episode) -> bool:
    """Whether the episode's listed expert actions, replayed from its reset, leave its goal satisfied.

    A move that another move follows is taken without rendering its frame
    (``HouseholdSimEnv.step_without_frame``), as the expert took it when the episode was generated:
    only the frame before an interaction is looked at (the interaction's mask is drawn on it), and
    rendering moves nothing.
    """
    from vsgm_bench.tasks.definitions import goal_satisfied

    reset_to(env, episode)
    actions = episode.expert_actions
    for k, (action, target, _) in enumerate(actions):
        upcoming = actions[k + 1][0] if k + 1 < len(actions) else None
        if not Action(action).interactive and upcoming is not None and not Action(upcoming).interactive:
            env.sim.step_without_frame(Action(action))
        else:
            mask = None if target is None else expert_mask(env.sim, target)
            env.step({"action": action, "mask": mask})
    return goal_satisfied(env.world, episode.params)


def _verify_in_worker(episode: Episode) -> tuple[str, bool]:
    return episode.id, solved_by_replay(worker_env(), episode)


def _outcomes(episodes: list[Episode], workers: int, ray_address: str | None = None) -> Iterator[tuple[str, bool]]:
    """(id, solved) of each episode, in their order (so the record is the same however it was
    made): in this process, in ``workers`` spawned ones, or as Ray tasks at ``ray_address``
    (``vsgm_bench.core.workers.map_in_processes``)."""
    if workers == 1 and ray_address is None:
        import gymnasium as gym

        env = gym.make("VSGM-Household-v0").unwrapped
        try:
            for episode in episodes:
                yield episode.id, solved_by_replay(env, episode)
        finally:
            env.close()
    else:
        from vsgm_bench.core.workers import map_in_processes

        yield from map_in_processes(_verify_in_worker, episodes, workers, ray_address=ray_address)


def record_path(folder: Path, split: str) -> Path:
    return folder / f"{split}{RECORD_SUFFIX}"


def _recorded(path: Path, digests: dict[str, str]) -> dict[str, bool]:
    """The outcomes in a record of the episodes listed now with the same entry (``digests``: id ->
    entry digest); the record is written again without the others' lines, so that it holds one line
    per listed episode. VerificationRecordError for a damaged line."""
    try:
        lines = resume_json_lines(path)
    except ValueError as err:
        raise VerificationRecordError(f"{err}; delete it to verify the split from the start") from err
    outcomes = {}
    for number, line in enumerate(lines, start=1):
        if not (isinstance(line, dict) and {"id", "entry", "solved"} <= line.keys()):
            raise VerificationRecordError(
                f"{path} line {number} is not an outcome (id, entry, solved); "
                "delete it to verify the split from the start"
            )
        if digests.get(line["id"]) == line["entry"]:
            outcomes[line["id"]] = bool(line["solved"])
    if len(outcomes) < len(lines):
        kept = [{"id": i, "entry": digests[i], "solved": s} for i, s in outcomes.items()]
        write_bytes(path, b"".join(json_line(value) for value in kept))
    return outcomes


def verify_split(
    split: str,
    folder: Path,
    workers: int = 1,
    progress: Callable[[int, int], None] | None = None,
    path: Path | None = None,
    ray_address: str | None = None,
) -> Verification:
    """Verifies every listed episode of ``split`` that ``folder``'s record does not hold yet, appends
    each outcome to the record as it ends, and writes the split's summary beside it.

    Args:
        split: the split whose list is verified.
        folder: where the record (``<split>.jsonl``) and the summary (``<split>.json``) go; created.
        workers: replaying processes (spawned, one env each) when more than 1.
        progress: called with (episodes done, episodes listed): first with those the record
            already held, then after each replay.
        path: the list file (default: the shipped one).
        ray_address: replay as Ray tasks on this cluster instead (``HOST:PORT`` or ``"local"``,
            ``vsgm_bench.core.workers.connect_ray``); the record does not depend on it.

    Raises:
        ValueError: a list of no episodes, or of another split's; VerificationRecordError (a
            ValueError): a damaged record, or another run verifying the split into ``folder``.
    """
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    path = path or episodes_path(split)
    episodes = read_list(path)
    if not episodes:
        raise ValueError(f"{path} lists no episodes")
    if other := sorted({episode.split for episode in episodes} - {split}):
        raise ValueError(f"{path} lists {', '.join(other)} episodes, not {split}'s")
    digests = {episode.id: entry_digest(episode) for episode in episodes}
    folder.mkdir(parents=True, exist_ok=True)
    record = record_path(folder, split)
    busy = VerificationRecordError(f"another `vsgm-bench episodes verify` is writing to {folder}")
    with exclusive_lock(folder, busy):
        outcomes = _recorded(record, digests)
        resumed = len(outcomes)
        if progress is not None:
            progress(resumed, len(episodes))
        todo = [episode for episode in episodes if episode.id not in outcomes]
        with open(record, "ab") as lines:
            for episode_id, solved in _outcomes(todo, workers, ray_address):
                append_json_line(lines, {"id": episode_id, "entry": digests[episode_id], "solved": solved})
                outcomes[episode_id] = solved
                if progress is not None:
                    progress(len(outcomes), len(episodes))
        per_type: dict[str, list[int]] = {}
        for episode in episodes:
            counts = per_type.setdefault(episode.params.task_type, [0, 0])
            counts[0] += outcomes[episode.id]
            counts[1] += 1
        verification = Verification(
            split=split,
            list_sha256=file_sha256(path),
            per_type={task_type: (solved, listed) for task_type, (solved, listed) in per_type.items()},
            failed=tuple(episode.id for episode in episodes if not outcomes[episode.id]),
            resumed=resumed,
        )
        write_json(folder / f"{split}{SUMMARY_SUFFIX}", verification.to_dict())
    return verification
