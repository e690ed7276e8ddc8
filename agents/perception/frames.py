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

from vsgm_bench.agents.perception.classes import check_vocabulary, class_vocabulary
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


REMAKE = "delete the folder and rerun `vsgm-bench sgg data`"
"""What to do about a damaged frame set."""
DEPTH_DTYPE = np.uint16
"""The depth PNGs' pixels: whole millimetres, 16 bits (``envs.camera.depth_to_metres``)."""


class FrameSetError(ValueError):
    """A frame set that cannot be read or resumed: a damaged ``meta.json``, ``frames.jsonl``,
    ``coco.json`` or PNG, settings other than a resumed run's, or a folder that another run is
    writing."""


def _json_file(path: Path) -> Any:
    """``path``'s JSON value; FrameSetError naming the file when it cannot be read or parsed."""
    try:
        return json.loads(path.read_bytes())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as err:
        raise FrameSetError(f"{path} is not a readable JSON file ({err}); {REMAKE}") from None


def check_record(record: dict[str, Any], shape: tuple[int, int], where: str) -> None:
    """FrameSetError naming ``where`` (a ``frames.jsonl`` line) unless ``record`` is a frame of this
    set: PNG names, and annotations whose RLE masks are of the set's (H, W), whose ``category_id``
    is a class of ``class_vocabulary()`` (+ 1) and whose state row has one entry per flag."""
    classes = len(class_vocabulary())
    if not all(isinstance(record.get(key), str) for key in ("rgb", "depth")):
        raise FrameSetError(f"{where} names no rgb and depth PNG; {REMAKE}")
    annotations = record.get("annotations")
    if not isinstance(annotations, list):
        raise FrameSetError(f"{where} has no list of annotations; {REMAKE}")
    for number, annotation in enumerate(annotations):
        what = f"{where}, annotation {number}"
        segmentation = annotation.get("segmentation") if isinstance(annotation, dict) else None
        if not isinstance(segmentation, dict) or not isinstance(segmentation.get("counts"), str):
            raise FrameSetError(f"{what} has no RLE segmentation; {REMAKE}")
        if segmentation.get("size") != list(shape):
            raise FrameSetError(
                f"{what}: an RLE of size {segmentation.get('size')} in a set of {list(shape)}; {REMAKE}"
            )
        category = annotation.get("category_id")
        if isinstance(category, bool) or not isinstance(category, int) or not 1 <= category <= classes:
            raise FrameSetError(f"{what}: category_id {category!r} is not in 1..{classes}; {REMAKE}")
        state = annotation.get("state")
        if not isinstance(state, list) or len(state) != len(STATE_FLAGS):
            raise FrameSetError(f"{what}: its state is not a row of {len(STATE_FLAGS)} flags; {REMAKE}")


def _image(path: Path, shape: tuple[int, int], kind: str) -> np.ndarray:
    """The pixels of the frame set's PNG ``path``: RGB (H, W, 3) uint8 or depth (H, W) uint16
    millimetres; FrameSetError naming the file when it is missing, damaged or of another size."""
    try:
        with Image.open(path) as image:
            pixels = np.asarray(image.convert("RGB") if kind == RGB_DIR else image)
    except (OSError, SyntaxError, ValueError) as err:  # PIL: missing, truncated or not an image at all
        raise FrameSetError(f"{path} is not a readable PNG ({err}); {REMAKE}") from None
    expected = (*shape, 3) if kind == RGB_DIR else shape
    if pixels.shape != expected or (kind == DEPTH_DIR and pixels.dtype != DEPTH_DTYPE):
        raise FrameSetError(
            f"{path} holds a {pixels.dtype} image of shape {pixels.shape}, not the set's {expected}"
            f"{' 16-bit depth' if kind == DEPTH_DIR else ''}; {REMAKE}"
        )
    return pixels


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
            FrameSetError (a ValueError): a damaged ``meta.json``, ``frames.jsonl``
            (``finished_frames``, ``check_record``) or ``coco.json``, a missing PNG; ``frame(k)``
            raises it for a PNG that is damaged or of another size.
    """

    def __init__(self, directory: Path):
        self.directory = Path(directory)
        meta_file, lines_file = self.directory / META_NAME, self.directory / FRAMES_NAME
        for file in (meta_file, lines_file):
            if not file.is_file():
                raise FileNotFoundError(f"{file} is missing: make a frame set with `vsgm-bench sgg data`")
        meta = _json_file(meta_file)
        if not isinstance(meta, dict) or meta.get("version") != FRAME_SET_VERSION:
            found = meta.get("version") if isinstance(meta, dict) else type(meta).__name__
            raise ValueError(f"{meta_file}: frame-set version {found}, this reader reads {FRAME_SET_VERSION}")
        try:
            check_vocabulary(meta["classes"], meta["state_flags"], f"frame set {self.directory}")
            self.meta = FrameSetMeta(
                str(meta["split"]), int(meta["seed"]), int(meta["frames"]), int(meta["width"]), int(meta["height"])
            )
        except KeyError as err:
            raise FrameSetError(f"{meta_file} has no {err.args[0]!r}; {REMAKE}") from None
        except (TypeError, ValueError) as err:
            raise FrameSetError(f"{meta_file} is not a frame set's meta.json ({err}); {REMAKE}") from None
        self.records, _ = finished_frames(lines_file)
        if not self.records:
            raise ValueError(f"{lines_file} holds no finished frame")
        for number, record in enumerate(self.records, start=1):
            check_record(record, self.shape, f"{lines_file} line {number}")
            for kind in (RGB_DIR, DEPTH_DIR):
                if not (self.directory / record[kind]).is_file():
                    raise FrameSetError(f"{self.directory / record[kind]} is missing (frame {number - 1}); {REMAKE}")
        coco_file = self.directory / COCO_NAME
        if coco_file.exists():
            coco = _json_file(coco_file)
            images = coco.get("images") if isinstance(coco, dict) else None
            if not isinstance(images, list) or len(images) != len(self.records):
                count = len(images) if isinstance(images, list) else "no"
                raise FrameSetError(
                    f"{coco_file} lists {count} images for the {len(self.records)} frames of {lines_file}; {REMAKE}"
                )

    def __len__(self) -> int:
        return len(self.records)

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of every frame."""
        return self.meta.height, self.meta.width

    def check(self) -> None:
        """Reads every frame's PNGs and masks once (``frame``), so that a damaged one is a
        FrameSetError naming it before a long job (``sgg train``) rather than in its middle."""
        for k in range(len(self)):
            self.frame(k)

    def frame(self, k: int) -> Frame:
        """The ``k``-th finished frame (position in ``frames.jsonl``, not its ``index``)."""
        record = self.records[k]
        annotations = record["annotations"]
        rgb = _image(self.directory / record["rgb"], self.shape, RGB_DIR)
        depth = depth_to_metres(_image(self.directory / record["depth"], self.shape, DEPTH_DIR))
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
