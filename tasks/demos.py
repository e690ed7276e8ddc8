"""The expert demonstration format, and ``DemoDataset``, its reader.

``vsgm-bench generate`` (``vsgm_bench.data.demos``) writes the format; training (``agents``) reads
it through ``DemoDataset``. A dataset is a folder in ManiSkill's trajectory convention
(``RecordEpisode``: HDF5 data plus a JSON of the same layout), with one HDF5 file per trajectory::

    OUT/trajectories.json   env_info {env_id, env_kwargs, max_episode_steps}, source_type, source_desc,
                            format, action_names, class_names, and episodes: per trajectory episode_id,
                            episode_seed, reset_kwargs, control_mode, elapsed_steps, success, info (last
                            step), file, and the language (goal, instructions: the first annotation,
                            which training reads; annotations: every one, with its repeat_idx) and the
                            ALFRED-style plan (plan.high_pddl: subgoals with their target classes;
                            plan.low_actions).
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
per-step arrays (``instance_state`` among them) in h5py's own chunks.

Two ids name a trajectory's episode: ``episode_id``, ManiSkill's integer, is the episode's index
in the split's list (``tasks.episodes.select_episodes``' index space), and
``gym.make(env_id, **env_kwargs).reset(**reset_kwargs)`` (``VSGM-Mixed-v0`` with
``options={"episode": episode_id}``) restarts it exactly; ``id`` is the episode's listed name
(``Episode.id``), which results rows call ``episode_name``; ``task_env`` names the episode's task
type env and its index among that type's listed episodes. Each file also carries its JSON entry
(``attrs["episode"]``), so the index is a function of the files.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import torch
from torch.utils.data import Dataset

from vsgm_bench.envs.camera import DEPTH_SCALE, depth_to_metres

FORMAT_NAME = "vsgm-bench-demos"
FORMAT_VERSION = 1
INDEX_NAME = "trajectories.json"
TRAJECTORY_FILES = "traj_*.h5"
"""The glob pattern of a folder's trajectory files."""
FRAME_KEYS = (
    "rgb",
    "depth",
    "segmentation",
    "instance_class",
    "instance_state",
    "camera_pose",
    "camera_intrinsics",
    "agent_pose",
    "held",
)
"""Observation keys stored per frame, in ``obs/``."""
STEP_ARRAYS = {"actions": "actions/action", "high_idx": "plan/high_idx", "target_class": "plan/target_class"}
"""Item key -> the per-step integer array of a trajectory's group it is read from."""
ENTRY_KEYS = ("episode_id", "id", "file", "goal", "instructions")
"""The entries of a trajectory's ``trajectories.json`` record that items and ``check`` read."""
REGENERATE = "rerun the `vsgm-bench generate` that made the folder to record it again"
"""What to do about a missing trajectory file (after deleting a damaged one)."""


def trajectory_name(episode_id: int) -> str:
    """The HDF5 group of the trajectory of episode ``episode_id``, and its file's stem."""
    return f"traj_{episode_id}"


def trajectory_file(episode_id: int) -> str:
    """The file name of the trajectory of episode ``episode_id``."""
    return f"{trajectory_name(episode_id)}.h5"


def depth_to_stored(depth: np.ndarray) -> np.ndarray:
    """Metres -> the stored uint16 sensor units (the camera's own ``DEPTH_SCALE``, millimetres), which
    ``envs.camera.depth_to_metres`` turns back into the same metres; raises ValueError where that
    is not exact."""
    stored = np.round(depth * DEPTH_SCALE).astype(np.uint16)
    if not np.array_equal(depth_to_metres(stored), depth):
        raise ValueError("depth is not a whole number of millimetres below 65.5 m; it cannot be stored exactly")
    return stored


def _open(path: Path) -> h5py.File:
    """``path`` opened for reading; ValueError naming it when it is missing, empty or not a whole
    HDF5 file (truncated, garbage)."""
    if not path.is_file():
        raise ValueError(f"{path} is listed in {INDEX_NAME} but does not exist; {REGENERATE}")
    if path.stat().st_size == 0:
        raise ValueError(f"{path} is empty; delete it and {REGENERATE}")
    try:
        return h5py.File(path, "r")
    except OSError as err:
        raise ValueError(f"{path} is not a readable HDF5 file ({err}); delete it and {REGENERATE}") from err


@contextmanager
def _reading(path: Path) -> Iterator[None]:
    """Turns an HDF5 read error inside the block (a damaged chunk, a missing array) into a
    ValueError naming ``path``."""
    try:
        yield
    except KeyError as err:
        raise ValueError(f"{path} is incomplete ({err.args[0]}); delete it and {REGENERATE}") from err
    except OSError as err:
        raise ValueError(f"{path} cannot be read ({err}); delete it and {REGENERATE}") from err


class DemoDataset(Dataset):
    """A generated demo folder as a torch ``Dataset`` of trajectories, read lazily from HDF5.

    Item ``i`` is a dict: ``episode_id``, ``id``, ``task_type``, ``goal``, ``instructions`` (one per
    subgoal; the first annotation's), ``annotations`` (every one: ``repeat_idx``, ``goal``,
    ``instructions``; empty in datasets written before episodes had several), the chosen
    observation sequences as tensors of length T+1 (``rgb`` uint8 [T+1,H,W,3],
    ``depth`` float32 metres [T+1,H,W], ``segmentation`` int32 [T+1,H,W], ``instance_class``,
    ``instance_state``, ``camera_pose``, ``camera_intrinsics``, ``agent_pose``, ``held``) and the step sequences of
    length T: ``actions`` (int64 action ids), ``high_idx``, ``target_class`` (int64, -1 for moves),
    ``success`` (bool), and ``masks`` (bool [T,H,W]) unless ``masks=False``.

    Files are opened on first use in each process and never pickled, so the dataset goes to
    ``DataLoader`` workers (fork or spawn) as is. Trajectories differ in length: batch them with
    ``collate_fn=list`` (or pad). ``steps()`` walks every step's metadata without reading images;
    ``check()`` opens every file before a long job. A folder or file that cannot be read raises a
    ValueError naming the file.

    Args:
        root: the folder ``vsgm-bench generate`` wrote.
        obs_keys: observation sequences to load per item (any of ``FRAME_KEYS``).
        masks: also load the interaction masks.
        task_types: keep only these ALFRED types.
        success_only: keep only trajectories whose expert replay ended in success.
    """

    def __init__(
        self,
        root: str | Path,
        obs_keys: Sequence[str] = ("rgb", "depth", "segmentation"),
        masks: bool = True,
        task_types: Sequence[str] | None = None,
        success_only: bool = False,
    ):
        self.root = Path(root)
        unknown = [k for k in obs_keys if k not in FRAME_KEYS]
        if unknown:
            raise ValueError(f"unknown observation keys {unknown}; choose from {', '.join(FRAME_KEYS)}")
        index_path = self.root / INDEX_NAME
        try:
            index = json.loads(index_path.read_text())
            self.env_info: dict[str, Any] = index["env_info"]
            self.action_names: list[str] = index["action_names"]
            self.class_names: list[str] = index["class_names"]
            self.episodes: list[dict[str, Any]] = [
                e
                for e in index["episodes"]
                if (task_types is None or e["task_type"] in task_types) and (e["success"] or not success_only)
            ]
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise ValueError(f"{index_path} is not valid JSON ({err})") from err
        except KeyError as err:
            raise ValueError(f"{index_path} is not a demo index (no {err.args[0]!r} entry)") from err
        except TypeError as err:
            raise ValueError(f"{index_path} is not a demo index ({err})") from err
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
            self._files[name] = _open(self.root / name)
        with _reading(self.root / name):
            return self._files[name][trajectory_name(self.episodes[i]["episode_id"])]

    def _arrays(self) -> list[str]:
        """The arrays of a trajectory's group that items are read from."""
        return [
            *(f"obs/{key}" for key in self.obs_keys),
            *STEP_ARRAYS.values(),
            "success",
            *(["actions/mask"] if self.masks else []),
        ]

    def check(self, indices: Sequence[int] | None = None) -> None:
        """Opens every listed trajectory file (or those of ``indices`` only, positions in ``episodes``)
        and checks what items are read from, reading only the
        small per-step arrays (cheap: run it before a long job): the arrays are there, every frame
        array holds one frame per step and one more (T+1), every step array and the masks T steps,
        the action ids are in ``action_names``, the target classes in ``class_names`` (or -1) and
        the subgoal indices in the trajectory's instructions. ValueError naming the first file that
        is missing, empty, not HDF5, incomplete or inconsistent, and what is wrong. Each file is
        closed again."""
        for number in range(len(self.episodes)) if indices is None else indices:
            entry = self.episodes[number]
            lacking = [key for key in ENTRY_KEYS if key not in entry]
            if lacking:
                raise ValueError(
                    f"{self.root / INDEX_NAME}: episode entry {number} has no {', '.join(lacking)}; {REGENERATE}"
                )
            path = self.root / entry["file"]
            with _open(path) as file, _reading(path):
                group = file[trajectory_name(entry["episode_id"])]
                missing = [name for name in self._arrays() if name not in group]
                if missing:
                    raise ValueError(f"{path} is incomplete (no {', '.join(missing)}); delete it and {REGENERATE}")
                problem = self._inconsistency(group, entry)
                if problem:
                    raise ValueError(f"{path}: {problem}; delete it and {REGENERATE}")

    def _inconsistency(self, group: h5py.Group, entry: dict[str, Any]) -> str | None:
        """What is wrong with a trajectory's lengths or ids (``check``), or None."""
        steps = group[STEP_ARRAYS["actions"]].shape[0]
        lengths = {f"obs/{key}": steps + 1 for key in self.obs_keys}
        lengths |= {name: steps for name in (*STEP_ARRAYS.values(), "success")}
        if self.masks:
            lengths["actions/mask"] = steps
        for name, expected in lengths.items():
            found = group[name].shape[0] if group[name].shape else None
            if found != expected:
                return f"{name} holds {found} entries for {steps} actions (expected {expected})"
        ranges = {
            "actions": (0, len(self.action_names)),
            "target_class": (-1, len(self.class_names)),
            "high_idx": (0, max(len(entry["instructions"]), 1)),
        }
        for key, (low, high) in ranges.items():
            values = group[STEP_ARRAYS[key]][()]
            bad = values[(values < low) | (values >= high)]
            if bad.size:
                return f"{STEP_ARRAYS[key]} holds {int(bad[0])}, outside [{low}, {high})"
        return None

    def __getitem__(self, i: int) -> dict[str, Any]:
        entry = self.episodes[i]
        group = self.trajectory(i)
        item = {
            "episode_id": entry["episode_id"],
            "id": entry["id"],
            "task_type": entry["task_type"],
            "goal": entry["goal"],
            "instructions": list(entry["instructions"]),
            "annotations": [{**a, "instructions": list(a["instructions"])} for a in entry.get("annotations", [])],
        }
        with _reading(self.root / entry["file"]):
            for key in self.obs_keys:
                values = group[f"obs/{key}"][()]
                item[key] = torch.from_numpy(depth_to_metres(values) if key == "depth" else values)
            for key, name in STEP_ARRAYS.items():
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
            with _reading(self.root / entry["file"]):
                actions, high, target, success = (group[n][()] for n in (*STEP_ARRAYS.values(), "success"))
            for step, (action, high_idx, target_class) in enumerate(zip(actions, high, target)):
                yield {
                    "trajectory": i,
                    "episode_id": entry["episode_id"],
                    "step": step,
                    "action": int(action),
                    "action_name": self.action_names[action],
                    "high_idx": int(high_idx),
                    "instruction": entry["instructions"][high_idx] if high_idx < len(entry["instructions"]) else None,
                    "target_class": int(target_class),
                    "target_class_name": self.class_names[target_class] if target_class >= 0 else None,
                    "success": bool(success[step]),
                }

    def close(self) -> None:
        for file in self._files.values():
            file.close()
        self._files = {}
