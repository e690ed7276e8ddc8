"""Expert demonstration datasets: ``vsgm-bench generate`` writes them, ``DemoDataset`` reads them.

A dataset is a folder in ManiSkill's trajectory convention (``RecordEpisode``: HDF5 data plus a
JSON of the same layout), with one HDF5 file per trajectory::

    OUT/trajectories.json   env_info {env_id, env_kwargs, max_episode_steps}, source_type, source_desc,
                            format, action_names, class_names, and episodes: per trajectory episode_id,
                            episode_seed, reset_kwargs, control_mode, elapsed_steps, success, info (last
                            step), file, and the language (goal, instructions) and ALFRED-style plan
                            (plan.high_pddl: subgoals with their target classes; plan.low_actions).
    OUT/traj_{id}.h5        group traj_{id}, T = elapsed_steps:
        obs/rgb [T+1,H,W,3] uint8, obs/depth [T+1,H,W] uint16 (mm, as ManiSkill stores camera depth),
        obs/segmentation [T+1,H,W] int32 (instance ids), obs/instance_class [T+1,256] int32, obs/instance_state
        [T+1,256,11] float32 (each instance's catalog STATE_FLAGS), obs/camera_pose [T+1,4,4] (cam2world),
        obs/camera_intrinsics [T+1,3,3], obs/agent_pose [T+1,4], obs/held [T+1];
        actions/action [T] (ALFRED action id), actions/mask [T,H,W] bool (the interaction mask, all
        False for moves); plan/high_idx [T], plan/target_instance [T], plan/target_class [T] (the
        target's class index, what a policy's object head predicts; -1 for moves); terminated,
        truncated, success [T]; info/last_action_success, info/subgoal_index [T], info/goal_conditions [T,2].

Frame ``t`` is the observation the action ``t`` was chosen on; frame ``T`` is the last one. Every
dataset is gzip- (or lzf-) compressed: the images and masks in chunks of one frame, the small
per-step arrays (``instance_state`` among them) in h5py's own chunks. ``episode_id`` is the episode's index
in the split's list, and ``gym.make(env_id, **env_kwargs).reset(**reset_kwargs)`` (``VSGM-Mixed-v0``
with ``options={"episode": episode_id}``) restarts it exactly.

Why one file per trajectory: ManiSkill's single growing HDF5 is broken by a ``kill -9`` during a
write. Here a trajectory is written, frame by frame (a 1000-step episode would not fit in memory),
to a hidden temp file, fsynced and then ``os.replace``d to ``traj_{id}.h5``: a file of that name is
always complete. Each file also carries its JSON entry (``attrs["episode"]``), so the index is a
function of the files: a run starts by deleting stale temp files and re-reading the complete
ones, and rewrites ``trajectories.json`` atomically (temp, fsync, replace) after every trajectory.
Killing a run at any moment therefore loses at most the trajectories in flight, and a rerun skips
what is done and ends with the same files as an uninterrupted run: recording is deterministic
(the same episode gives the same arrays in any process, after any other episode) and HDF5
timestamps are off, so the files are byte-identical. A folder lock (``flock`` on the folder,
released by the kernel when its holder dies) keeps two runs from writing one folder, and spawned
workers exit when their parent dies instead of finishing orphaned work.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import threading
import time
from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterator, Sequence

import h5py
import numpy as np
import torch
from torch.utils.data import Dataset

from vsgm_bench.envs.actions import ACTIONS
from vsgm_bench.envs.household import instance_class_names
from vsgm_bench.tasks.definitions import TASK_TYPES
from vsgm_bench.tasks.env import MAX_STEPS
from vsgm_bench.tasks.episodes import load_episodes

FORMAT_VERSION = 1
INDEX_NAME = "trajectories.json"
ENV_ID = "VSGM-Mixed-v0"
"""The env the index's ``env_info`` names: it holds every listed episode of a split, by list index."""
CONTROL_MODE = "alfred_action_mask"
"""How ``actions`` are applied: ALFRED's action id plus an interaction mask, not a joint controller."""
SOURCE_TYPE = "motionplanning"
SOURCE_DESC = ("vsgm-bench's planning expert (Fast Downward task plan, A* navigation): the split's listed expert "
               "actions, each interaction mask taken from the current frame's instance segmentation")
COMPRESSIONS = ("gzip", "lzf")
DEPTH_SCALE = 1000.0
"""Stored depth units per metre: the camera's own millimetres, so metres are restored exactly."""
FRAME_KEYS = ("rgb", "depth", "segmentation", "instance_class", "instance_state", "camera_pose", "camera_intrinsics",
              "agent_pose", "held")
"""Observation keys stored per frame, in ``obs/``."""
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
        return {"env_id": ENV_ID, "env_kwargs": {"split": self.split, "width": self.width, "height": self.height},
                "max_episode_steps": MAX_STEPS}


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
        return asdict(self) | {"frames_per_second": self.frames_per_second,
                               "trajectories_per_minute": self.trajectories_per_minute,
                               "mb_per_trajectory": self.mb_per_trajectory}

    def describe(self) -> str:
        line = (f"{self.recorded} trajectories recorded, {self.skipped} already there ({self.trajectories} in "
                f"{self.out}); {self.frames} frames, {self.bytes / 1e6:.1f} MB on disk, {self.seconds:.1f} s "
                f"({self.frames_per_second:.1f} frames/s)")
        if self.unsolved:
            line += f"; not solved by the expert: {', '.join(self.unsolved)}"
        return line


# ---------------------------------------------------------------------------- selection
def select_episodes(split: str, task_types: Sequence[str] | None = None, per_type: int | None = None) -> list[int]:
    """Indices into the split's list: the first ``per_type`` listed episodes (all when None) of each
    task type (all types when None), as ``vsgm-bench run`` selects them."""
    episodes = load_episodes(split)
    names = list(dict.fromkeys(TASK_TYPES if task_types is None else task_types))
    for name in names:
        if name not in TASK_TYPES:
            raise ValueError(f"unknown task type {name!r}; choose from {', '.join(TASK_TYPES)}")
    selected = []
    for name in names:
        selected.extend([i for i, e in enumerate(episodes) if e.params.task_type == name][:per_type])
    return selected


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
            self.group.create_dataset(name, shape=(0, *value.shape), maxshape=(None, *value.shape), dtype=value.dtype,
                                      chunks=(1, *value.shape), compression=self.compression, track_times=False)
        data = self.group[name]
        data.resize(len(data) + 1, axis=0)
        data[-1] = value

    def add_frame(self, obs: dict[str, Any]) -> None:
        for key in FRAME_KEYS:
            self.add(f"obs/{key}", _depth_to_stored(obs[key]) if key == "depth" else obs[key])

    def close(self) -> None:
        for name, values in self.buffers.items():
            self.group.create_dataset(name, data=np.stack(values), compression=self.compression, track_times=False)


def _depth_to_stored(depth: np.ndarray) -> np.ndarray:
    stored = np.round(depth * DEPTH_SCALE).astype(np.uint16)
    if not np.array_equal(_depth_from_stored(stored), depth):
        raise ValueError("depth is not a whole number of millimetres below 65.5 m; it cannot be stored exactly")
    return stored


def _depth_from_stored(stored: np.ndarray) -> np.ndarray:
    return stored.astype(np.float32) / DEPTH_SCALE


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
        group = file.create_group(f"traj_{index}", track_order=True)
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
            low_actions.append({"high_idx": int(high_idx), "action": ACTIONS[action_id], "action_id": int(action_id),
                                "object_id": target, "target_class": target_class})
        writer.close()
        s, ts = info["goal_conditions"]
        task_type = episode.params.task_type
        entry = {
            "episode_id": index, "episode_seed": episode.seed, "reset_kwargs": reset_kwargs,
            "control_mode": CONTROL_MODE, "elapsed_steps": len(low_actions), "success": bool(info["success"]),
            "info": {"success": bool(info["success"]), "goal_conditions": [int(s), int(ts)],
                     "subgoal_index": int(info["subgoal_index"]), "fails": int(info["fails"])},
            "file": f"traj_{index}.h5", "id": episode.id, "task_type": task_type, "floor_plan": episode.floor_plan,
            "task_env": {"env_id": TASK_TYPES[task_type].env_id,
                         "episode": sum(e.params.task_type == task_type for e in env.episodes[:index])},
            "goal": episode.goal, "instructions": list(episode.instructions),
            "plan": {"high_pddl": [{"high_idx": i, **subgoal, "target_class": _class_of(env.world, subgoal["target"]),
                                    "receptacle_class": _class_of(env.world, subgoal["receptacle"])}
                                   for i, subgoal in enumerate(episode.subgoals)],
                     "low_actions": low_actions}}
        group.attrs["episode"] = json.dumps(entry)
        group.attrs["env_info"] = json.dumps(settings.env_info())
        group.attrs["compression"] = settings.compression
    return entry


def _fsync_path(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _publish(tmp: Path, final: Path) -> None:
    """Makes a finished temp file durable and gives it its final name in one atomic step."""
    _fsync_path(tmp)
    os.replace(tmp, final)
    _fsync_path(final.parent)


def _temp_name(final: Path) -> Path:
    return final.with_name(f".{final.name}.{os.getpid()}.tmp")


def _record_into(env, index: int, settings: DemoSettings, out: Path) -> tuple[dict[str, Any], int]:
    final = out / f"traj_{index}.h5"
    tmp = _temp_name(final)
    entry = record_trajectory(env, index, settings, tmp)
    _publish(tmp, final)
    return entry, final.stat().st_size


def _make_env(settings: DemoSettings):
    import gymnasium as gym

    import vsgm_bench  # noqa: F401  (registers the envs)

    kwargs = settings.env_info()["env_kwargs"]
    return gym.make(ENV_ID, **kwargs).unwrapped


# ---------------------------------------------------------------------------- the folder
@contextlib.contextmanager
def _exclusive(folder: Path) -> Iterator[None]:
    """Holds an exclusive ``flock`` on the folder; the kernel drops it when the holder dies."""
    fd = os.open(folder, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise DemoFolderError(f"another vsgm-bench generate is writing to {folder}") from None
        yield
    finally:
        os.close(fd)


def _remove_stale_temp_files(folder: Path) -> None:
    for path in [*folder.glob(".traj_*.h5.*.tmp"), *folder.glob(f".{INDEX_NAME}.*.tmp")]:
        path.unlink(missing_ok=True)


def read_entries(folder: Path, settings: DemoSettings | None = None) -> dict[int, dict[str, Any]]:
    """The JSON entries of the folder's complete trajectory files, by episode id; with ``settings``,
    raises DemoFolderError when a file was recorded with others."""
    entries = {}
    for path in sorted(folder.glob("traj_*.h5")):
        try:
            with h5py.File(path, "r") as file:
                attrs = file[path.stem].attrs
                entry, env_info, compression = json.loads(attrs["episode"]), json.loads(attrs["env_info"]), attrs["compression"]
        except (OSError, KeyError, json.JSONDecodeError):
            raise DemoFolderError(f"{path} is not a vsgm-bench trajectory file") from None
        if settings is not None and (env_info != settings.env_info() or compression != settings.compression):
            raise DemoFolderError(f"{folder} holds demos recorded with {env_info['env_kwargs']} ({compression}); "
                                  f"use another folder for {settings.env_info()['env_kwargs']} ({settings.compression})")
        entries[entry["episode_id"]] = entry
    return entries


def write_index(folder: Path, settings: DemoSettings, entries: dict[int, dict[str, Any]]) -> Path:
    """Rewrites ``trajectories.json`` atomically from the entries (ordered by episode id)."""
    payload = {"env_info": settings.env_info(), "source_type": SOURCE_TYPE, "source_desc": SOURCE_DESC,
               "format": {"name": "vsgm-bench-demos", "version": FORMAT_VERSION, "compression": settings.compression,
                          "depth_scale": DEPTH_SCALE, "layout": "one traj_{episode_id}.h5 per trajectory"},
               "action_names": list(ACTIONS), "class_names": instance_class_names(),
               "episodes": [entries[k] for k in sorted(entries)]}
    final = folder / INDEX_NAME
    tmp = _temp_name(final)
    tmp.write_text(json.dumps(payload, indent=1) + "\n")
    _publish(tmp, final)
    return final


def _folder_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in [*folder.glob("traj_*.h5"), folder / INDEX_NAME] if p.exists())


# ---------------------------------------------------------------------------- workers
@lru_cache(maxsize=1)
def _process_env(settings: DemoSettings):
    """The env of this worker process: built once, it lives as long as the process."""
    return _make_env(settings)


def _exit_when_orphaned(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(1)


def _init_worker(parent: int) -> None:
    from vsgm_bench.runtime import configure_threads

    configure_threads()
    threading.Thread(target=_exit_when_orphaned, args=(parent,), daemon=True).start()


def _record_in_worker(job: tuple[DemoSettings, int, str]) -> tuple[dict[str, Any], int]:
    settings, index, out = job
    return _record_into(_process_env(settings), index, settings, Path(out))


def _record_all(todo: list[int], settings: DemoSettings, out: Path, workers: int) -> Iterator[tuple[dict, int]]:
    """Records the episodes serially or in ``workers`` spawned processes; yields as each one ends."""
    if not todo:
        return
    if workers <= 1:
        env = _make_env(settings)
        try:
            for index in todo:
                yield _record_into(env, index, settings, out)
        finally:
            env.close()
        return
    import multiprocessing

    context = multiprocessing.get_context("spawn")
    with context.Pool(min(workers, len(todo)), initializer=_init_worker, initargs=(os.getpid(),)) as pool:
        yield from pool.imap_unordered(_record_in_worker, [(settings, index, str(out)) for index in todo])


def generate_demos(split: str, out: str | Path, task_types: Sequence[str] | None = None,
                   episodes_per_type: int | None = None, workers: int = 1, progress: bool = True,
                   width: int = 300, height: int = 300, compression: str = "gzip") -> DemoSummary:
    """Records the expert demonstrations of a split's listed episodes into ``out`` (see the module
    docstring for the layout); resumes a folder an earlier run left, skipping finished trajectories.

    Args:
        split: train, valid_seen, valid_unseen, tests_seen or tests_unseen.
        out: dataset folder (created).
        task_types: ALFRED type names (all when None).
        episodes_per_type: the first N listed episodes of each type (all when None).
        workers: spawned recording processes (one torch thread each); the files do not depend on it.
        progress: show a tqdm bar (trajectories, frames).
        width, height: head-camera resolution.
        compression: HDF5 filter, ``"gzip"`` or ``"lzf"``.
    """
    from tqdm import tqdm

    settings = DemoSettings(split, width, height, compression)
    selected = select_episodes(split, task_types, episodes_per_type)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    with _exclusive(out):
        _remove_stale_temp_files(out)
        entries = read_entries(out, settings)
        write_index(out, settings, entries)
        todo = [i for i in selected if i not in entries]
        frames = 0
        with tqdm(total=len(selected), initial=len(selected) - len(todo), desc=f"demos {split}", unit="traj",
                  disable=not progress) as bar:
            for entry, _ in _record_all(todo, settings, out, workers):
                entries[entry["episode_id"]] = entry
                write_index(out, settings, entries)
                frames += entry["elapsed_steps"] + 1
                bar.update()
                bar.set_postfix(frames=frames)
    unsolved = tuple(entries[i]["id"] for i in selected if not entries[i]["success"])
    return DemoSummary(str(out), len(selected), len(todo), len(selected) - len(todo), frames, len(entries),
                       _folder_bytes(out), time.perf_counter() - start, unsolved)


def demo_throughput(split: str = "valid_seen", task_types: Sequence[str] | None = None, episodes_per_type: int = 1,
                    workers: int = 1, width: int = 300, height: int = 300) -> dict[str, Any]:
    """Times demo generation into a temporary folder (for ``vsgm-bench bench``): trajectories per
    minute, frames per second and MB per trajectory, env start-up included."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="vsgm-demos-") as folder:
        summary = generate_demos(split, folder, task_types, episodes_per_type, workers, progress=False,
                                 width=width, height=height)
    return summary.to_dict() | {"workers": workers}


# ---------------------------------------------------------------------------- reading
class DemoDataset(Dataset):
    """A generated demo folder as a torch ``Dataset`` of trajectories, read lazily from HDF5.

    Item ``i`` is a dict: ``episode_id``, ``id``, ``task_type``, ``goal``, ``instructions`` (one per
    subgoal), the chosen observation sequences as tensors of length T+1 (``rgb`` uint8 [T+1,H,W,3],
    ``depth`` float32 metres [T+1,H,W], ``segmentation`` int32 [T+1,H,W], ``instance_class``,
    ``instance_state``, ``camera_pose``, ``camera_intrinsics``, ``agent_pose``, ``held``) and the step sequences of
    length T: ``actions`` (int64 action ids), ``high_idx``, ``target_class`` (int64, -1 for moves),
    ``success`` (bool), and ``masks`` (bool [T,H,W]) unless ``masks=False``.

    Files are opened on first use in each process and never pickled, so the dataset goes to
    ``DataLoader`` workers (fork or spawn) as is. Trajectories differ in length: batch them with
    ``collate_fn=list`` (or pad). ``steps()`` walks every step's metadata without reading images.

    Args:
        root: the folder ``generate_demos`` wrote.
        obs_keys: observation sequences to load per item (any of ``FRAME_KEYS``).
        masks: also load the interaction masks.
        task_types: keep only these ALFRED types.
        success_only: keep only trajectories whose expert replay ended in success.
    """

    def __init__(self, root: str | Path, obs_keys: Sequence[str] = ("rgb", "depth", "segmentation"),
                 masks: bool = True, task_types: Sequence[str] | None = None, success_only: bool = False):
        self.root = Path(root)
        unknown = [k for k in obs_keys if k not in FRAME_KEYS]
        if unknown:
            raise ValueError(f"unknown observation keys {unknown}; choose from {', '.join(FRAME_KEYS)}")
        index = json.loads((self.root / INDEX_NAME).read_text())
        self.env_info: dict[str, Any] = index["env_info"]
        self.action_names: list[str] = index["action_names"]
        self.class_names: list[str] = index["class_names"]
        self.episodes: list[dict[str, Any]] = [
            e for e in index["episodes"]
            if (task_types is None or e["task_type"] in task_types) and (e["success"] or not success_only)]
        self.obs_keys = tuple(obs_keys)
        self.masks = masks
        self._files: dict[str, h5py.File] = {}
        self._pid = os.getpid()

    def __len__(self) -> int:
        return len(self.episodes)

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_files": {}}

    def trajectory(self, i: int) -> h5py.Group:
        """The HDF5 group of trajectory ``i``, its file opened once per process."""
        if self._pid != os.getpid():  # a forked worker must not share the parent's HDF5 handles
            self._files, self._pid = {}, os.getpid()
        name = self.episodes[i]["file"]
        if name not in self._files:
            self._files[name] = h5py.File(self.root / name, "r")
        return self._files[name][f"traj_{self.episodes[i]['episode_id']}"]

    def __getitem__(self, i: int) -> dict[str, Any]:
        entry = self.episodes[i]
        group = self.trajectory(i)
        item = {"episode_id": entry["episode_id"], "id": entry["id"], "task_type": entry["task_type"],
                "goal": entry["goal"], "instructions": list(entry["instructions"])}
        for key in self.obs_keys:
            values = group[f"obs/{key}"][()]
            item[key] = torch.from_numpy(_depth_from_stored(values) if key == "depth" else values)
        for key, name in (("actions", "actions/action"), ("high_idx", "plan/high_idx"),
                          ("target_class", "plan/target_class")):
            item[key] = torch.from_numpy(group[name][()].astype(np.int64))
        item["success"] = torch.from_numpy(group["success"][()])
        if self.masks:
            item["masks"] = torch.from_numpy(group["actions/mask"][()])
        return item

    def steps(self) -> Iterator[dict[str, Any]]:
        """Every step of every trajectory as a dict of metadata (action, subgoal, its instruction,
        target class, success), reading only the small arrays of each file, never the images."""
        for i, entry in enumerate(self.episodes):
            group = self.trajectory(i)
            actions, high, target, success = (group[n][()] for n in ("actions/action", "plan/high_idx",
                                                                      "plan/target_class", "success"))
            for step, (action, high_idx, target_class) in enumerate(zip(actions, high, target)):
                yield {"trajectory": i, "episode_id": entry["episode_id"], "step": step, "action": int(action),
                       "action_name": self.action_names[action], "high_idx": int(high_idx),
                       "instruction": entry["instructions"][high_idx] if high_idx < len(entry["instructions"]) else None,
                       "target_class": int(target_class),
                       "target_class_name": self.class_names[target_class] if target_class >= 0 else None,
                       "success": bool(success[step])}

    def close(self) -> None:
        for file in self._files.values():
            file.close()
        self._files = {}
