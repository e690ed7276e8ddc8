"""The SGG's frame-set format and its reader: the folder ``vsgm-bench sgg data`` writes
(``sgg_data``; docs/SGG.md, "Frame sets"), which ``sgg train`` and ``sgg eval`` read. Its labels are
privileged (the simulator's instance segments), so the format lives with the data tooling, not with
the agents: the SGG itself never reads it when it predicts.

A frame set holds ``meta.json``, ``rgb/*.png``, ``depth/*.png`` (16-bit, whole millimetres) and
``frames.jsonl``, one JSON line per finished frame whose annotations are COCO instances (RLE masks,
``category_id`` = class index + 1) with the 23-d attributes and the ``STATE_FLAGS`` row of each
object. Only catalog objects are annotated; floor, wall and robot pixels are background here.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image
from pycocotools import mask as mask_utils

from vsgm_bench.agents.perception.classes import check_vocabulary
from vsgm_bench.core.files import json_lines
from vsgm_bench.envs.camera import depth_to_metres
from vsgm_bench.envs.catalog import STATE_FLAGS

FRAME_SET_VERSION = 1
"""``meta.json``'s ``version``: the format ``vsgm-bench sgg data`` writes and this reader reads."""

META_NAME = "meta.json"
FRAMES_NAME = "frames.jsonl"
COCO_NAME = "coco.json"
RGB_DIR = "rgb"
DEPTH_DIR = "depth"


class FrameSetError(ValueError):
    """A frame set that cannot be read or resumed: a damaged ``frames.jsonl``, settings other than a
    resumed run's, or a folder that another run is writing."""


def finished_frames(path: Path) -> tuple[list[dict[str, Any]], int]:
    """The records of a ``frames.jsonl``'s complete lines and those lines' length in bytes
    (``files.json_lines``: a torn last line, its writer killed while appending it, is not a frame).
    FrameSetError for a damaged line before it, or a line that is not the next frame."""
    try:
        records, length = json_lines(path)
    except ValueError as err:
        raise FrameSetError(f"{err}; delete the folder and rerun") from err
    for number, record in enumerate(records, start=1):
        if not isinstance(record, dict) or record.get("index") != number - 1:
            raise FrameSetError(f"{path} line {number} is not frame {number - 1}; delete the folder and rerun")
    return records, length


@dataclass(frozen=True)
class FrameSetMeta:
    """``meta.json`` of a frame set."""

    split: str
    seed: int
    frames: int
    """The number of frames the set was asked for (``frames.jsonl`` may hold fewer while it grows)."""
    width: int
    height: int


@dataclass(frozen=True)
class Frame:
    """One labelled frame."""

    index: int
    rgb: np.ndarray
    """(H, W, 3) uint8."""
    depth: np.ndarray
    """(H, W) float32 metres (0 = no reading)."""
    masks: np.ndarray
    """(N, H, W) bool instance masks (not overlapping: they come from one segmentation)."""
    classes: np.ndarray
    """(N,) int64 class indices in ``class_vocabulary()``."""
    states: np.ndarray
    """(N, len(STATE_FLAGS)) float32 ground-truth state flags."""
    floor_plan: str | int | None


def encode_masks(masks: np.ndarray) -> list[dict]:
    """COCO RLEs (``counts`` an ASCII str, JSON-ready) of (N, H, W) masks; ``decode_masks``'s inverse."""
    if not len(masks):
        return []
    rles = mask_utils.encode(np.asfortranarray(np.moveaxis(masks.astype(np.uint8), 0, -1)))
    return [{"size": [int(v) for v in rle["size"]], "counts": rle["counts"].decode("ascii")} for rle in rles]


def decode_masks(annotations: list[dict], shape: tuple[int, int]) -> np.ndarray:
    """(N, H, W) bool masks of COCO annotations with RLE ``segmentation``s."""
    if not annotations:
        return np.zeros((0, *shape), dtype=bool)
    rles = [
        {"size": a["segmentation"]["size"], "counts": a["segmentation"]["counts"].encode("ascii")} for a in annotations
    ]
    return np.moveaxis(mask_utils.decode(rles), -1, 0).astype(bool)


class FrameSet:
    """The finished frames of a frame-set folder, read lazily (``frame(k)``).

    Args:
        directory: the folder (``meta.json``, ``frames.jsonl``, ``rgb/``, ``depth/``).

    Raises:
        FileNotFoundError: no ``meta.json`` or ``frames.jsonl`` in it.
        ValueError: another format version, another class list or state flags, or no frame;
            FrameSetError (a ValueError): a damaged ``frames.jsonl`` (``finished_frames``).
    """

    def __init__(self, directory: Path):
        self.directory = Path(directory)
        meta_file, lines_file = self.directory / META_NAME, self.directory / FRAMES_NAME
        for file in (meta_file, lines_file):
            if not file.is_file():
                raise FileNotFoundError(f"{file} is missing: make a frame set with `vsgm-bench sgg data`")
        meta = json.loads(meta_file.read_text())
        if meta.get("version") != FRAME_SET_VERSION:
            raise ValueError(
                f"{meta_file}: frame-set version {meta.get('version')}, this reader reads {FRAME_SET_VERSION}"
            )
        check_vocabulary(meta["classes"], meta["state_flags"], f"frame set {self.directory}")
        self.meta = FrameSetMeta(
            meta["split"], int(meta["seed"]), int(meta["frames"]), int(meta["width"]), int(meta["height"])
        )
        self.records, _ = finished_frames(lines_file)
        if not self.records:
            raise ValueError(f"{lines_file} holds no finished frame")

    def __len__(self) -> int:
        return len(self.records)

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of every frame."""
        return self.meta.height, self.meta.width

    def frame(self, k: int) -> Frame:
        """The ``k``-th finished frame (position in ``frames.jsonl``, not its ``index``)."""
        record = self.records[k]
        annotations = record["annotations"]
        rgb = np.asarray(Image.open(self.directory / record["rgb"]).convert("RGB"))
        depth = depth_to_metres(np.asarray(Image.open(self.directory / record["depth"])))
        states = np.array([a["state"] for a in annotations], dtype=np.float32).reshape(-1, len(STATE_FLAGS))
        return Frame(
            index=int(record["index"]),
            rgb=rgb,
            depth=depth,
            masks=decode_masks(annotations, self.shape),
            classes=np.array([a["category_id"] - 1 for a in annotations], dtype=np.int64),
            states=states,
            floor_plan=record.get("floor_plan"),
        )
