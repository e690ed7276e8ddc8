"""Expert demonstration datasets: ``vsgm-bench generate`` writes them (``generate_demos``).

The format, one HDF5 file per trajectory in ManiSkill's trajectory layout plus
``trajectories.json``, and its reader ``DemoDataset`` live in ``tasks.demos``; the episodes are
``tasks.episodes.select_episodes``' selection, recorded in ``VSGM-Mixed-v0`` by their index in
the split's list.

Why one file per trajectory: ManiSkill's single growing HDF5 is broken by a ``kill -9`` during a
write. Here a trajectory is written, frame by frame (an episode of ``MAX_STEPS`` steps would not fit
in memory), to a hidden temp file, fsynced and then ``os.replace``d to ``traj_{id}.h5``
(``vsgm_bench.core.files``): a file of that name is always complete. Each file also carries its JSON
entry (``attrs["episode"]``), so the index is a function of the files: a run starts by deleting
stale temp files and re-reading the complete ones, and rewrites ``trajectories.json`` atomically
after every trajectory. Killing a run at any moment therefore loses at most the trajectories in
flight, and a rerun skips what is done and ends with the same files as an uninterrupted run:
recording is deterministic (the same episode gives the same arrays in any process, after any
other episode) and HDF5 timestamps are off, so the files are byte-identical. A folder lock
(``files.exclusive_lock``, released by the kernel when its holder dies) keeps two runs from writing
one folder, and spawned workers (``vsgm_bench.core.workers``) exit when their parent dies instead of
finishing orphaned work.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from vsgm_bench.core.files import atomic_path, exclusive_lock, temp_pattern, write_json
from vsgm_bench.core.workers import map_in_processes
from vsgm_bench.envs.actions import ACTIONS
from vsgm_bench.envs.camera import DEPTH_SCALE
from vsgm_bench.envs.household import MAX_STEPS
from vsgm_bench.envs.scene_builder import instance_class_names
from vsgm_bench.tasks.definitions import TASK_TYPES
from vsgm_bench.tasks.demos import (
    FORMAT_NAME,
    FORMAT_VERSION,
    FRAME_KEYS,
    INDEX_NAME,
    TRAJECTORY_FILES,
    depth_to_stored,
    trajectory_file,
    trajectory_name,
)
from vsgm_bench.tasks.episodes import MIXED_ENV_ID, select_episodes

CONTROL_MODE = "alfred_action_mask"
"""How ``actions`` are applied: ALFRED's action id plus an interaction mask, not a joint controller."""
SOURCE_TYPE = "motionplanning"
SOURCE_DESC = (
    "vsgm-bench's planning expert (Fast Downward task plan, A* navigation): the split's listed expert "
    "actions, each interaction mask taken from the current frame's instance segmentation"
)
COMPRESSIONS = ("gzip", "lzf")
STREAMED = ("obs/rgb", "obs/depth", "obs/segmentation", "actions/mask")
"""Datasets written frame by frame; the small per-step arrays are buffered and written at the end."""


class DemoFolderError(ValueError):
    """The output folder cannot take this run: another run holds it, or it holds other settings' demos."""


@dataclass(frozen=True)
class DemoSettings:
    """What fixes a dataset folder's content; a rerun into a folder must use the same."""

    split: str
    width: int = 300
    height: int = 300
    compression: str = "gzip"

    def __post_init__(self):
        if self.compression not in COMPRESSIONS:
            raise ValueError(f"unknown compression {self.compression!r}; choose from {', '.join(COMPRESSIONS)}")

    def env_info(self) -> dict[str, Any]:
        """ManiSkill's ``env_info``: enough to rebuild the env the demonstrations were recorded in."""
        return {
            "env_id": MIXED_ENV_ID,
            "env_kwargs": {"split": self.split, "width": self.width, "height": self.height},
            "max_episode_steps": MAX_STEPS,
        }


@dataclass(frozen=True)
class DemoSummary:
    """What a ``generate_demos`` run did; ``seconds`` is its wall time, env start-up included."""

    out: str
    selected: int
    recorded: int
    skipped: int
    frames: int
    """Frames recorded by this run (each trajectory's actions + 1)."""
    trajectories: int
    """Trajectories in the folder after the run."""
    bytes: int
    """Size of the folder's trajectory files and index."""
    seconds: float
    unsolved: tuple[str, ...]
    """Selected episodes whose expert replay did not end in success (expected: none)."""

    @property
    def frames_per_second(self) -> float:
        return self.frames / self.seconds if self.seconds else 0.0

    @property
    def trajectories_per_minute(self) -> float:
        return 60.0 * self.recorded / self.seconds if self.seconds else 0.0

    @property
    def mb_per_trajectory(self) -> float:
        return self.bytes / 1e6 / self.trajectories if self.trajectories else 0.0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self) | {
            "frames_per_second": self.frames_per_second,
            "trajectories_per_minute": self.trajectories_per_minute,
            "mb_per_trajectory": self.mb_per_trajectory,
        }

    def describe(self) -> str:
        line = (
            f"{self.recorded} trajectories recorded, {self.skipped} already there ({self.trajectories} in "
            f"{self.out}); {self.frames} frames, {self.bytes / 1e6:.1f} MB on disk, {self.seconds:.1f} s "
            f"({self.frames_per_second:.1f} frames/s)"
        )
        if self.unsolved:
            line += f"; not solved by the expert: {', '.join(self.unsolved)}"
        return line


# ---------------------------------------------------------------------------- recording
class _TrajectoryWriter:
    """Fills one trajectory group: images appended frame by frame, small arrays at ``close``."""

    def __init__(self, group: h5py.Group, compression: str):
        self.group = group
        self.compression = compression
        self.buffers: dict[str, list[np.ndarray]] = {}
        for name in ("obs", "actions", "plan", "info"):
            group.create_group(name, track_order=True)

    def add(self, name: str, value) -> None:
        value = np.asarray(value)
        if name not in STREAMED:
            self.buffers.setdefault(name, []).append(value)
            return
        if name not in self.group:
            self.group.create_dataset(
                name,
                shape=(0, *value.shape),
                maxshape=(None, *value.shape),
                dtype=value.dtype,
                chunks=(1, *value.shape),
                compression=self.compression,
                track_times=False,
            )
        data = self.group[name]
        data.resize(len(data) + 1, axis=0)
        data[-1] = value

    def add_frame(self, obs: dict[str, Any]) -> None:
        for key in FRAME_KEYS:
            self.add(f"obs/{key}", depth_to_stored(obs[key]) if key == "depth" else obs[key])

    def close(self) -> None:
        for name, values in self.buffers.items():
            self.group.create_dataset(name, data=np.stack(values), compression=self.compression, track_times=False)


def _class_of(world, object_id: str | None) -> str | None:
    obj = world.objects.get(object_id) if object_id else None
    return obj.cls.name if obj else None


def record_trajectory(env, index: int, settings: DemoSettings, path: Path) -> dict[str, Any]:
    """Replays the listed expert on episode ``index`` of ``env`` (an unwrapped ``VSGM-Mixed-v0``)
    into a new HDF5 file at ``path``; returns the trajectory's JSON entry (also stored in the file)."""
    reset_kwargs = {"seed": 0, "options": {"episode": index}}
    obs, info = env.reset(**reset_kwargs)
    episode = env.episode
    names = env.household.class_names
    low_actions = []
    with h5py.File(path, "w", track_order=True) as file:
        group = file.create_group(trajectory_name(index), track_order=True)
        writer = _TrajectoryWriter(group, settings.compression)
        writer.add_frame(obs)
        for step, (action_id, target, high_idx) in enumerate(episode.expert_actions):
            action = env.expert_action(step)
            target_class = _class_of(env.world, target)
            mask = action["mask"] if action["mask"] is not None else np.zeros((settings.height, settings.width), bool)
            writer.add("actions/action", np.int32(action_id))
            writer.add("actions/mask", mask)
            writer.add("plan/high_idx", np.int32(high_idx))
            writer.add("plan/target_instance", np.int32(env.world.objects[target].instance_id if target else -1))
            writer.add("plan/target_class", np.int32(names.index(target_class) if target_class else -1))
            obs, _, terminated, truncated, info = env.step(action)
            writer.add_frame(obs)
            writer.add("terminated", bool(terminated))
            writer.add("truncated", bool(truncated))
            writer.add("success", bool(info["success"]))
            writer.add("info/last_action_success", bool(info["last_action_success"]))
            writer.add("info/subgoal_index", np.int32(info["subgoal_index"]))
            writer.add("info/goal_conditions", np.asarray(info["goal_conditions"], dtype=np.int32))
            low_actions.append(
                {
                    "high_idx": int(high_idx),
                    "action": ACTIONS[action_id],
                    "action_id": int(action_id),
                    "object_id": target,
                    "target_class": target_class,
                }
            )
        writer.close()
        s, ts = info["goal_conditions"]
        task_type = episode.params.task_type
        entry = {
            "episode_id": index,
            "episode_seed": episode.seed,
            "reset_kwargs": reset_kwargs,
            "control_mode": CONTROL_MODE,
            "elapsed_steps": len(low_actions),
            "success": bool(info["success"]),
            "info": {
                "success": bool(info["success"]),
                "goal_conditions": [int(s), int(ts)],
                "subgoal_index": int(info["subgoal_index"]),
                "fails": int(info["fails"]),
            },
            "file": trajectory_file(index),
            "id": episode.id,
            "task_type": task_type,
            "floor_plan": episode.floor_plan,
            "task_env": {
                "env_id": TASK_TYPES[task_type].env_id,
                "episode": sum(e.params.task_type == task_type for e in env.episodes[:index]),
            },
            "goal": episode.goal,
            "instructions": list(episode.instructions),
            "annotations": [{"repeat_idx": k, **a.to_dict()} for k, a in enumerate(episode.annotations)],
            "plan": {
                "high_pddl": [
                    {
                        "high_idx": i,
                        **subgoal.to_dict(),
                        "target_class": _class_of(env.world, subgoal.target),
                        "receptacle_class": _class_of(env.world, subgoal.receptacle),
                    }
                    for i, subgoal in enumerate(episode.subgoals)
                ],
                "low_actions": low_actions,
            },
        }
        group.attrs["episode"] = json.dumps(entry)
        group.attrs["env_info"] = json.dumps(settings.env_info())
        group.attrs["compression"] = settings.compression
    return entry


def _record_into(env, index: int, settings: DemoSettings, out: Path) -> dict[str, Any]:
    """Records episode ``index`` into ``out`` atomically; returns its JSON entry."""
    with atomic_path(out / trajectory_file(index)) as tmp:
        return record_trajectory(env, index, settings, tmp)


def _make_env(settings: DemoSettings):
    import gymnasium as gym

    import vsgm_bench  # noqa: F401  (registers the envs)

    kwargs = settings.env_info()["env_kwargs"]
    return gym.make(MIXED_ENV_ID, **kwargs).unwrapped


# ---------------------------------------------------------------------------- the folder
def _remove_stale_temp_files(folder: Path) -> None:
    for path in [*folder.glob(temp_pattern(TRAJECTORY_FILES)), *folder.glob(temp_pattern(INDEX_NAME))]:
        path.unlink(missing_ok=True)


def read_entries(folder: Path, settings: DemoSettings | None = None) -> dict[int, dict[str, Any]]:
    """The JSON entries of the folder's complete trajectory files, by episode id; with ``settings``,
    raises DemoFolderError when a file was recorded with others."""
    entries = {}
    for path in sorted(folder.glob(TRAJECTORY_FILES)):
        try:
            with h5py.File(path, "r") as file:
                attrs = file[path.stem].attrs
                entry, env_info, compression = (
                    json.loads(attrs["episode"]),
                    json.loads(attrs["env_info"]),
                    attrs["compression"],
                )
        except (OSError, KeyError, json.JSONDecodeError):
            raise DemoFolderError(f"{path} is not a vsgm-bench trajectory file") from None
        if settings is not None and (env_info != settings.env_info() or compression != settings.compression):
            raise DemoFolderError(
                f"{folder} holds demos recorded with {env_info['env_kwargs']} ({compression}); "
                f"use another folder for {settings.env_info()['env_kwargs']} ({settings.compression})"
            )
        entries[entry["episode_id"]] = entry
    return entries


def write_index(folder: Path, settings: DemoSettings, entries: dict[int, dict[str, Any]]) -> Path:
    """Rewrites ``trajectories.json`` atomically from the entries (ordered by episode id)."""
    payload = {
        "env_info": settings.env_info(),
        "source_type": SOURCE_TYPE,
        "source_desc": SOURCE_DESC,
        "format": {
            "name": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "compression": settings.compression,
            "depth_scale": DEPTH_SCALE,
            "layout": "one traj_{episode_id}.h5 per trajectory",
        },
        "action_names": list(ACTIONS),
        "class_names": instance_class_names(),
        "episodes": [entries[k] for k in sorted(entries)],
    }
    return write_json(folder / INDEX_NAME, payload)


def _folder_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in [*folder.glob(TRAJECTORY_FILES), folder / INDEX_NAME] if p.exists())


# ---------------------------------------------------------------------------- workers
@lru_cache(maxsize=1)
def _process_env(settings: DemoSettings):
    """The env of this worker process: built once, it lives as long as the process."""
    return _make_env(settings)


def _record_in_worker(job: tuple[DemoSettings, int, str]) -> dict[str, Any]:
    settings, index, out = job
    return _record_into(_process_env(settings), index, settings, Path(out))


def _record_all(
    todo: list[int], settings: DemoSettings, out: Path, workers: int, ray_address: str | None = None
) -> Iterator[dict[str, Any]]:
    """Records the episodes serially, in ``workers`` spawned processes or as Ray tasks at
    ``ray_address`` (``core.workers.map_in_processes``); yields their entries as each one ends."""
    if not todo:
        return
    if workers <= 1 and ray_address is None:
        env = _make_env(settings)
        try:
            for index in todo:
                yield _record_into(env, index, settings, out)
        finally:
            env.close()
        return
    yield from map_in_processes(
        _record_in_worker,
        [(settings, index, str(out)) for index in todo],
        workers,
        ordered=False,
        ray_address=ray_address,
    )


def generate_demos(
    split: str,
    out: str | Path,
    task_types: Sequence[str] | None = None,
    episodes_per_type: int | Mapping[str, int] | None = None,
    workers: int = 1,
    progress: bool = True,
    width: int = 300,
    height: int = 300,
    compression: str = "gzip",
    ray_address: str | None = None,
) -> DemoSummary:
    """Records the expert demonstrations of a split's listed episodes into ``out`` (the layout of
    ``tasks.demos``); resumes a folder an earlier run left, skipping finished trajectories.

    Args:
        split: train, valid_seen, valid_unseen, tests_seen or tests_unseen.
        out: dataset folder (created).
        task_types: ALFRED type names (all when None).
        episodes_per_type: the first N listed episodes of each type, or of each type a mapping
            names (``select_episodes``; all when None).
        workers: spawned recording processes (one torch thread each); the files do not depend on it.
        progress: show a tqdm bar (trajectories, frames).
        width, height: head-camera resolution.
        compression: HDF5 filter, ``"gzip"`` or ``"lzf"``.
        ray_address: record as Ray tasks on this cluster instead (``core.workers.connect_ray``:
            ``HOST:PORT`` or ``"local"``); a task writes its trajectory into ``out`` itself, so on a
            cluster of several machines ``out`` is a folder that every node mounts. The files do
            not depend on it.
    """
    from tqdm import tqdm

    settings = DemoSettings(split, width, height, compression)
    selected = select_episodes(split, task_types, episodes_per_type)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    with exclusive_lock(out, DemoFolderError(f"another vsgm-bench generate is writing to {out}")):
        _remove_stale_temp_files(out)
        entries = read_entries(out, settings)
        write_index(out, settings, entries)
        todo = [i for i in selected if i not in entries]
        frames = 0
        with tqdm(
            total=len(selected),
            initial=len(selected) - len(todo),
            desc=f"demos {split}",
            unit="traj",
            disable=not progress,
        ) as bar:
            for entry in _record_all(todo, settings, out, workers, ray_address):
                entries[entry["episode_id"]] = entry
                write_index(out, settings, entries)
                frames += entry["elapsed_steps"] + 1
                bar.update()
                bar.set_postfix(frames=frames)
    unsolved = tuple(entries[i]["id"] for i in selected if not entries[i]["success"])
    return DemoSummary(
        str(out),
        len(selected),
        len(todo),
        len(selected) - len(todo),
        frames,
        len(entries),
        _folder_bytes(out),
        time.perf_counter() - start,
        unsolved,
    )


def demo_throughput(
    split: str = "valid_seen",
    task_types: Sequence[str] | None = None,
    episodes_per_type: int = 1,
    workers: int = 1,
    width: int = 300,
    height: int = 300,
) -> dict[str, Any]:
    """Times demo generation into a temporary folder (for ``vsgm-bench bench``): trajectories per
    minute, frames per second and MB per trajectory, env start-up included."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="vsgm-demos-") as folder:
        summary = generate_demos(
            split, folder, task_types, episodes_per_type, workers, progress=False, width=width, height=height
        )
    return summary.to_dict() | {"workers": workers}
