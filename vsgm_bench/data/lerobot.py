"""Demo folders as LeRobot datasets: ``vsgm-bench export-demos --format lerobot`` (``export_lerobot``).

A ``vsgm-bench generate`` folder (``tasks.demos``: ManiSkill-layout HDF5, read here through
``DemoDataset``) becomes a ``LeRobotDataset`` (LeRobot's dataset format v3.0, written with the
``lerobot`` package's own ``LeRobotDataset.create`` / ``add_frame`` / ``save_episode`` /
``finalize``, as its ``examples/port_datasets`` converters do), on local disk only: nothing is
pushed or downloaded. ``LeRobotDataset(repo_id, root=OUT)`` reads it back.

One LeRobot episode per trajectory, in the demo index's order, and one frame per observation
(T actions give T + 1 frames). Frame ``t`` holds the observation the action ``t`` was chosen on and
that action; the last frame holds Stop, which ends an episode in the benchmark's protocol, as
training reads a demo too (``agents.features``: "a row per observation, the last one → Stop").
Per frame:

- ``observation.images.rgb``: the head camera, an image feature (PNG inside the parquet files; no
  video codec, ``use_videos=False``); the loader returns it as float32 [3, H, W] in [0, 1].
- ``observation.depth_mm``: uint16 [H, W], the stored sensor depth (``DEPTH_SCALE`` units per
  metre, millimetres; ``envs.camera.depth_to_metres`` turns it into metres).
- ``action``: int64 [2] = (ALFRED action id, index in ``ACTIONS``; the interaction target's class
  index in the demo's ``class_names``, -1 for moves and Stop), the policy's two outputs (LAPM and
  MOPM in MOCA's terms).
- ``action.mask``: bool [H, W], the interaction mask the expert acted with (all False for moves
  and Stop).
- ``task``: LeRobot's language field: the episode's goal text (its first annotation, the one
  training reads).

``FPS`` is 1: the actions are discrete, so a frame is a step and ``timestamp`` is the step index.
The ``action`` and per-frame integer features are vectors, never shape (1,): LeRobot 0.4.4 stacks a
(1,)-feature into (N, 1) rows, which ``datasets`` turns into scalars with ``int()``, an error
under NumPy >= 2.4. What LeRobot's schema has no field for is in ``meta/vsgm_bench.json``
(``SIDECAR``): the action and class names, and per LeRobot ``episode_index`` the demo's
``episode_id`` and listed ``id``, task type, floor plan, every annotation (``repeat_idx``, goal,
step-by-step instructions) and the subgoal index ``high_idx`` of every frame.

The dataset is built in a hidden temp folder beside ``OUT`` (``files.temp_path``) and renamed to it
when complete, so a folder of that name is never half written; an export killed outright leaves
that temp folder behind, to delete.
"""

from __future__ import annotations

import os
import shutil
import time
import warnings
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from vsgm_bench.core.files import temp_path, write_json
from vsgm_bench.envs.actions import Action
from vsgm_bench.envs.camera import DEPTH_SCALE
from vsgm_bench.tasks.demos import INDEX_NAME, DemoDataset, depth_to_stored

FORMATS = ("lerobot",)
"""The ``--format`` values ``export-demos`` writes."""
LEROBOT_VERSION = "0.4.4"
"""The ``lerobot`` release the export is tested with (pyproject's ``lerobot`` extra)."""
TORCHVISION_OPS_NAMESPACE = "torchvision"
TORCHVISION_IMPORT_OPS = (
    "nms(Tensor dets, Tensor scores, float iou_threshold) -> Tensor",
    "qnms(Tensor dets, Tensor scores, float iou_threshold) -> Tensor",
)
"""The torchvision C++ ops whose fake kernels ``import torchvision`` (0.28) registers even when its
C++ library did not load, which then fails ("operator torchvision::nms does not exist"): PyPI's
torchvision wheel is a CUDA build, whose library does not load beside torch's CPU build, and lerobot's
dataset module imports torchvision. It calls none of torchvision's C++ ops, so where they did not
load the export declares these two (``_declare_torchvision_ops``: schemas without a kernel; a call
raises torchvision's "Couldn't load custom C++ ops") and imports again. With a torchvision whose
library loads (the CPU build of download.pytorch.org) nothing is declared."""
INSTALL_HINT = f"pip install 'vsgm-bench[lerobot]' && pip install --no-deps lerobot=={LEROBOT_VERSION}"
"""How to install the export's dependencies (lerobot's own metadata pins an older torch and rerun-sdk)."""
FPS = 1
"""Frames per second of the exported dataset: one frame per discrete step."""
IMAGE_KEY = "observation.images.rgb"
DEPTH_KEY = "observation.depth_mm"
ACTION_KEY = "action"
MASK_KEY = "action.mask"
ACTION_NAMES = ("action_id", "target_class")
"""What the two entries of the ``action`` feature are."""
NO_TARGET = -1
"""``target_class`` of an action without an interaction target (as ``plan/target_class`` stores it)."""
SIDECAR = "meta/vsgm_bench.json"
"""The export's own metadata file, inside the LeRobot dataset folder."""
LEROBOT_INFO = "meta/info.json"
"""The file every LeRobot dataset folder has (what ``--overwrite`` checks before deleting one)."""
BOOL_STATS_WARNING = "Converting input from bool"
"""The start of the RuntimeWarning lerobot's statistics give for every episode's bool mask (harmless)."""


class LeRobotExportError(ValueError):
    """The export cannot run: a bad demo or output folder, or lerobot missing."""


@dataclass(frozen=True)
class LeRobotExport:
    """What an ``export_lerobot`` run wrote; ``seconds`` is its wall time."""

    out: str
    repo_id: str
    episodes: int
    frames: int
    bytes: int
    """Size of the dataset folder."""
    seconds: float

    def describe(self) -> str:
        return (
            f"{self.episodes} episodes, {self.frames} frames written to {self.out} as LeRobot dataset "
            f"{self.repo_id!r} ({self.bytes / 1e6:.1f} MB, {self.seconds:.1f} s); "
            f"read it with LeRobotDataset({self.repo_id!r}, root={self.out!r})"
        )


@lru_cache(maxsize=1)
def _declare_torchvision_ops():
    """Declares ``TORCHVISION_IMPORT_OPS`` (schemas, no kernel); the returned library holds the
    declarations, which last as long as it does (the cache keeps it)."""
    import torch

    library = torch.library.Library(TORCHVISION_OPS_NAMESPACE, "DEF")
    for schema in TORCHVISION_IMPORT_OPS:
        library.define(schema)
    return library


def _import_lerobot_dataset():
    """``LeRobotDataset``, imported; where torchvision's C++ ops did not load (``TORCHVISION_IMPORT_OPS``),
    after declaring the two its import needs."""
    try:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset
    except RuntimeError as err:
        if f"operator {TORCHVISION_OPS_NAMESPACE}::" not in str(err):
            raise
        _declare_torchvision_ops()
        from lerobot.datasets.lerobot_dataset import LeRobotDataset
    return LeRobotDataset


def lerobot_dataset_class():
    """lerobot's ``LeRobotDataset``; LeRobotExportError with the install command when it cannot be
    imported (lerobot or one of its dataset module's dependencies missing or broken)."""
    try:
        LeRobotDataset = _import_lerobot_dataset()
    except (ImportError, RuntimeError) as err:
        raise LeRobotExportError(
            f"the LeRobot export needs the lerobot package, which cannot be imported ({err}); {INSTALL_HINT}"
        ) from err
    if not hasattr(LeRobotDataset, "finalize"):
        raise LeRobotExportError(
            f"the installed lerobot is older than 0.4 (no LeRobotDataset.finalize); {INSTALL_HINT}"
        )
    return LeRobotDataset


def lerobot_features(height: int, width: int) -> dict[str, dict[str, Any]]:
    """The exported dataset's LeRobot ``features`` (its own index, time and task fields come on top)."""
    return {
        IMAGE_KEY: {"dtype": "image", "shape": (height, width, 3), "names": ["height", "width", "channels"]},
        DEPTH_KEY: {"dtype": "uint16", "shape": (height, width), "names": ["height", "width"]},
        ACTION_KEY: {"dtype": "int64", "shape": (len(ACTION_NAMES),), "names": list(ACTION_NAMES)},
        MASK_KEY: {"dtype": "bool", "shape": (height, width), "names": ["height", "width"]},
    }


def _demos(folder: Path) -> DemoDataset:
    """The demo folder, every listed file checked; LeRobotExportError when it is not a readable one."""
    if not (folder / INDEX_NAME).is_file():
        raise LeRobotExportError(
            f"{folder} is not a demo folder (no {INDEX_NAME}; make one with `vsgm-bench generate`)"
        )
    try:
        demos = DemoDataset(folder, obs_keys=("rgb", "depth"), masks=True)
        demos.check()
    except ValueError as err:
        raise LeRobotExportError(str(err)) from err
    if not len(demos):
        raise LeRobotExportError(f"{folder / INDEX_NAME} lists no trajectories; nothing to export")
    return demos


def _check_out(out: Path, overwrite: bool) -> None:
    """``out`` may be written: absent, empty, or (``overwrite``) a LeRobot dataset to replace."""
    if out.exists() and not out.is_dir():
        raise LeRobotExportError(f"{out} exists and is not a folder")
    if not out.exists() or not any(out.iterdir()):
        return
    if not overwrite:
        raise LeRobotExportError(f"{out} is not empty; choose another --out, or --overwrite to replace it")
    if not (out / LEROBOT_INFO).is_file():
        raise LeRobotExportError(f"{out} is not a LeRobot dataset (no {LEROBOT_INFO}); --overwrite does not delete it")


def _frames(item: dict[str, Any]) -> list[dict[str, np.ndarray | str]]:
    """The LeRobot frames of one ``DemoDataset`` item: one per observation, the last one acting Stop."""
    rgb, depth, masks = item["rgb"].numpy(), item["depth"].numpy(), item["masks"].numpy()
    steps = len(item["actions"])
    actions = np.full((steps + 1, len(ACTION_NAMES)), NO_TARGET, dtype=np.int64)
    actions[:steps, 0], actions[:steps, 1] = item["actions"].numpy(), item["target_class"].numpy()
    actions[steps, 0] = int(Action.Stop)
    no_mask = np.zeros(rgb.shape[1:3], dtype=bool)
    return [
        {
            IMAGE_KEY: rgb[t],
            DEPTH_KEY: depth_to_stored(depth[t]),
            ACTION_KEY: actions[t],
            MASK_KEY: masks[t] if t < steps else no_mask,
            "task": item["goal"],
        }
        for t in range(steps + 1)
    ]


def _episode_record(index: int, item: dict[str, Any], entry: dict[str, Any]) -> dict[str, Any]:
    """The sidecar's entry of LeRobot episode ``index``."""
    high_idx = item["high_idx"].tolist()
    return {
        "episode_index": index,
        "episode_id": entry["episode_id"],
        "id": entry["id"],
        "task_type": entry["task_type"],
        "floor_plan": entry.get("floor_plan"),
        "success": bool(entry["success"]),
        "goal": item["goal"],
        "instructions": item["instructions"],
        "annotations": item["annotations"],
        "high_idx": [*high_idx, high_idx[-1] if high_idx else 0],
    }


def _folder_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def export_lerobot(
    demos: str | Path,
    out: str | Path,
    repo_id: str | None = None,
    overwrite: bool = False,
    progress: bool = True,
) -> LeRobotExport:
    """Writes the demo folder ``demos`` as a LeRobot dataset in ``out`` (the module docstring says
    what a frame holds).

    Args:
        demos: a ``vsgm-bench generate`` folder.
        out: the dataset folder: absent or empty, or an earlier export with ``overwrite``.
        repo_id: the LeRobot repo id recorded (default ``local/<out's name>``); loading needs it
            only as a name: ``LeRobotDataset(repo_id, root=out)``.
        overwrite: replace an existing LeRobot dataset in ``out``.
        progress: show a tqdm bar (trajectories, frames).
    """
    from tqdm import tqdm

    demos, out = Path(demos), Path(out)
    dataset = _demos(demos)
    _check_out(out, overwrite)
    lerobot_dataset = lerobot_dataset_class()
    from lerobot.utils.utils import SuppressProgressBars

    repo_id = repo_id or f"local/{out.name}"
    kwargs = dataset.env_info["env_kwargs"]
    start = time.perf_counter()
    out.parent.mkdir(parents=True, exist_ok=True)
    building = temp_path(out)
    shutil.rmtree(building, ignore_errors=True)
    try:
        writer = lerobot_dataset.create(
            repo_id,
            fps=FPS,
            features=lerobot_features(kwargs["height"], kwargs["width"]),
            root=building,
            robot_type=dataset.env_info["env_id"],
            use_videos=False,
        )
        records, frames = [], 0
        with (
            SuppressProgressBars(),
            warnings.catch_warnings(),
            tqdm(total=len(dataset), desc="lerobot export", unit="traj", disable=not progress) as bar,
        ):
            warnings.filterwarnings("ignore", message=BOOL_STATS_WARNING, category=RuntimeWarning)
            for index, entry in enumerate(dataset.episodes):
                item = dataset[index]
                for frame in _frames(item):
                    writer.add_frame(frame)
                    frames += 1
                writer.save_episode()
                records.append(_episode_record(index, item, entry))
                bar.update()
                bar.set_postfix(frames=frames)
        writer.finalize()
        write_json(
            building / SIDECAR,
            {
                "source": str(demos.resolve()),
                "env_info": dataset.env_info,
                "fps": FPS,
                "features": {
                    IMAGE_KEY: "head camera RGB",
                    DEPTH_KEY: f"head camera depth, {DEPTH_SCALE:g} units per metre",
                    ACTION_KEY: "ALFRED action id (action_names), target class index (class_names; -1: none)",
                    MASK_KEY: "interaction mask (all False for moves and Stop)",
                },
                "action_names": dataset.action_names,
                "class_names": dataset.class_names,
                "episodes": records,
            },
        )
        if out.exists():
            shutil.rmtree(out)
        os.replace(building, out)
    finally:
        dataset.close()
        shutil.rmtree(building, ignore_errors=True)
    return LeRobotExport(str(out), repo_id, len(records), frames, _folder_bytes(out), time.perf_counter() - start)
