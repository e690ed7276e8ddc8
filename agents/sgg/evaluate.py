"""Evaluating an SGG on a frame set (``vsgm-bench sgg eval``): COCO mask AP through pycocotools.

* COCO segm AP (IoU 0.50:0.95), AP50, AP_small / medium / large, computed by pycocotools'
  ``COCOeval`` (``evaluate``, ``accumulate``); the figures are read from its ``eval["precision"]``
  as its ``summarize`` does (mean over the valid entries, 100 detections per image), for the
  standard area ranges and one more, ``OBJECT_AREA_RANGE``: objects of at least 100 pixels (issue
  15's targets), where smaller ground truth and unmatched smaller detections are ignored, as COCO
  does for its own ranges.
* per-class IoU of the class map painted from the predicted instances (lowest score first);
* state-flag accuracy over the predicted instances matched to a ground-truth one (same class,
  mask IoU >= 0.5, greedily by score), flags thresholded at 0.5.
"""

from __future__ import annotations

import contextlib
import copy
import io
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from pycocotools import mask as mask_utils
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from vsgm_bench.agents.perception.classes import class_vocabulary
from vsgm_bench.agents.perception.frames import Frame, FrameSet, encode_masks
from vsgm_bench.agents.perception.instances import InstancePredictor, Instances
from vsgm_bench.core.files import write_json
from vsgm_bench.envs.catalog import STATE_FLAGS

OBJECT_AREA_RANGE = (100.0, 1e10)
"""Area range (pixels) of the "objects >= 100 px" figures: the issue's AP50 targets."""
COCO_AREA_RANGES = {
    "all": (0.0, 1e10),
    "small": (0.0, 32.0**2),
    "medium": (32.0**2, 96.0**2),
    "large": (96.0**2, 1e10),
    "ge100": OBJECT_AREA_RANGE,
}
"""COCOeval's area ranges (its defaults) plus ``OBJECT_AREA_RANGE``."""
MATCH_IOU = 0.5
"""Mask IoU at which a prediction matches a ground-truth object for the state-flag accuracy."""
PICTURE_FRAMES = 4
"""Frames shown in the predictions-beside-ground-truth picture."""


@dataclass(frozen=True)
class SGGEvaluation:
    """An SGG's figures on one frame set (``nan`` where COCOeval has no ground truth in a range)."""

    frames: int
    instances: int
    """Ground-truth instances."""
    predictions: int
    ap: float
    ap50: float
    ap_small: float
    ap_medium: float
    ap_large: float
    ap_ge100: float
    """AP over objects of at least 100 pixels (``OBJECT_AREA_RANGE``)."""
    ap50_ge100: float
    class_iou: dict[str, float]
    """IoU per class present in the ground truth or the predictions."""
    mean_iou: float
    """Mean of ``class_iou``."""
    state_accuracy: dict[str, float]
    """Accuracy per state flag over matched instances."""
    state_majority: dict[str, float]
    """Per state flag, the accuracy of always answering its more common ground-truth value over the
    same matched instances: the baseline ``state_accuracy`` is to be read against (most flags are
    rarely set, so a model that never sets them scores near 1.0)."""
    matched: int
    """Predictions matched to a ground-truth object (the state accuracy's sample)."""
    ms_per_frame: float
    """Median ``predict`` time."""

    def to_dict(self) -> dict:
        return asdict(self)


def coco_segm(
    truths: list[Frame], predictions: list[Instances], shape: tuple[int, int]
) -> dict[str, tuple[float, float]]:
    """(AP, AP50) per ``COCO_AREA_RANGES`` name, from pycocotools' COCOeval on these frames."""
    height, width = shape
    images, annotations, detections = [], [], []
    for image_id, (truth, predicted) in enumerate(zip(truths, predictions), start=1):
        images.append({"id": image_id, "width": width, "height": height})
        for cls, rle in zip(truth.classes, encode_masks(truth.masks)):
            annotations.append(
                {
                    "id": len(annotations) + 1,
                    "image_id": image_id,
                    "category_id": int(cls) + 1,
                    "segmentation": rle,
                    "area": float(mask_utils.area(rle)),
                    "bbox": [float(v) for v in mask_utils.toBbox(rle)],
                    "iscrowd": 0,
                }
            )
        for cls, score, rle in zip(predicted.classes, predicted.scores, encode_masks(predicted.masks)):
            detections.append(
                {"image_id": image_id, "category_id": int(cls) + 1, "segmentation": rle, "score": float(score)}
            )
    categories = [{"id": k + 1, "name": name} for k, name in enumerate(class_vocabulary())]
    nan = (float("nan"), float("nan"))
    if not detections or not annotations:
        return dict.fromkeys(COCO_AREA_RANGES, nan)
    with contextlib.redirect_stdout(io.StringIO()):  # pycocotools prints its progress
        gt = COCO()
        gt.dataset = {"images": images, "annotations": annotations, "categories": categories}
        gt.createIndex()
        evaluator = COCOeval(gt, gt.loadRes(copy.deepcopy(detections)), "segm")
        evaluator.params.areaRng = [list(r) for r in COCO_AREA_RANGES.values()]
        evaluator.params.areaRngLbl = list(COCO_AREA_RANGES)
        evaluator.evaluate()
        evaluator.accumulate()
    precision = evaluator.eval["precision"]  # [IoU thresholds, recall, classes, area ranges, max detections]
    result = {}
    for a, name in enumerate(COCO_AREA_RANGES):
        every, at50 = precision[:, :, :, a, -1], precision[0, :, :, a, -1]
        result[name] = tuple(float(p[p > -1].mean()) if (p > -1).any() else float("nan") for p in (every, at50))
    return result


def _paint(instances: Instances, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) class index + 1 (0 = none), the highest-scoring instance on top."""
    labels = np.zeros(shape, dtype=np.int64)
    for k in np.argsort(instances.scores, kind="stable"):
        labels[instances.masks[k]] = instances.classes[k] + 1
    return labels


def _match(truth: Frame, predicted: Instances) -> list[tuple[int, int]]:
    """(prediction, ground truth) pairs of one frame: same class, IoU >= ``MATCH_IOU``, greedy by score."""
    if not len(predicted) or not len(truth.classes):
        return []
    ious = mask_utils.iou(encode_masks(predicted.masks), encode_masks(truth.masks), [0] * len(truth.classes))
    taken, pairs = set(), []
    for p in np.argsort(-predicted.scores, kind="stable"):
        candidates = [
            (ious[p, g], g)
            for g in range(len(truth.classes))
            if g not in taken and truth.classes[g] == predicted.classes[p] and ious[p, g] >= MATCH_IOU
        ]
        if candidates:
            g = max(candidates)[1]
            taken.add(g)
            pairs.append((int(p), int(g)))
    return pairs


def _picture(truths: list[Frame], predictions: list[Instances], path: Path) -> None:
    """Frames (rows): RGB, ground truth, prediction, instances coloured by index."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = np.random.default_rng(0).uniform(0.2, 1.0, (256, 3))
    fig, axes = plt.subplots(len(truths), 3, figsize=(9, 3 * len(truths)), squeeze=False)
    names = class_vocabulary()
    for row, (truth, predicted) in enumerate(zip(truths, predictions)):
        axes[row, 0].imshow(truth.rgb)
        axes[row, 0].set_title(f"frame {truth.index}")
        for col, (masks, classes, title) in enumerate(
            ((truth.masks, truth.classes, "ground truth"), (predicted.masks, predicted.classes, "prediction")), start=1
        ):
            overlay = truth.rgb.astype(np.float32) / 255 * 0.35
            for k, mask in enumerate(masks):
                overlay[mask] = colours[k % len(colours)]
            axes[row, col].imshow(overlay)
            axes[row, col].set_title(f"{title} ({len(masks)})")
            for mask, cls in zip(masks, classes):
                ys, xs = np.nonzero(mask)
                if len(ys) >= 50:
                    axes[row, col].text(xs.mean(), ys.mean(), names[cls], fontsize=6, ha="center", color="black")
    for ax in axes.ravel():
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def evaluate_sgg(
    model: InstancePredictor, frames_dir: Path, out: Path | None = None, progress: bool = True
) -> SGGEvaluation:
    """An SGG's figures on every frame of a frame set (see the module docstring); with ``out``,
    writes ``out/metrics.json`` and ``out/predictions.png`` (``PICTURE_FRAMES`` frames, spread
    over the set, predictions beside the ground truth)."""
    from tqdm import tqdm

    frames = FrameSet(frames_dir)
    if tuple(model.class_names) != class_vocabulary():
        raise ValueError("the SGG was trained on another class list than the catalog's class_vocabulary()")
    truths, predictions, times = [], [], []
    for k in tqdm(range(len(frames)), desc="sgg eval", disable=not progress):
        frame = frames.frame(k)
        started = time.perf_counter()
        predictions.append(model.predict(frame.rgb, frame.depth))
        times.append(time.perf_counter() - started)
        truths.append(frame)
    coco = coco_segm(truths, predictions, frames.shape)
    labels = len(class_vocabulary()) + 1
    confusion = np.zeros((labels, labels), dtype=np.int64)
    correct, positives, matched = np.zeros(len(STATE_FLAGS)), np.zeros(len(STATE_FLAGS)), 0
    for truth, predicted in zip(truths, predictions):
        truth_map, predicted_map = (
            _paint(
                Instances(truth.masks, truth.classes, np.ones(len(truth.classes), np.float32), truth.states),
                frames.shape,
            ),
            _paint(predicted, frames.shape),
        )
        confusion += np.bincount(truth_map.ravel() * labels + predicted_map.ravel(), minlength=labels**2).reshape(
            labels, labels
        )
        for p, g in _match(truth, predicted):
            correct += (predicted.states[p] > 0.5) == (truth.states[g] > 0.5)
            positives += truth.states[g] > 0.5
            matched += 1
    inter = np.diag(confusion)
    union = confusion.sum(0) + confusion.sum(1) - inter
    class_iou = {name: float(inter[k + 1] / union[k + 1]) for k, name in enumerate(class_vocabulary()) if union[k + 1]}
    result = SGGEvaluation(
        frames=len(truths),
        instances=int(sum(len(t.classes) for t in truths)),
        predictions=int(sum(len(p) for p in predictions)),
        ap=coco["all"][0],
        ap50=coco["all"][1],
        ap_small=coco["small"][0],
        ap_medium=coco["medium"][0],
        ap_large=coco["large"][0],
        ap_ge100=coco["ge100"][0],
        ap50_ge100=coco["ge100"][1],
        class_iou=class_iou,
        mean_iou=float(np.mean(list(class_iou.values()))) if class_iou else float("nan"),
        state_accuracy={
            flag: float(correct[i] / matched) if matched else float("nan") for i, flag in enumerate(STATE_FLAGS)
        },
        state_majority={
            flag: float(max(positives[i], matched - positives[i]) / matched) if matched else float("nan")
            for i, flag in enumerate(STATE_FLAGS)
        },
        matched=matched,
        ms_per_frame=1e3 * float(np.median(times)),
    )
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / "metrics.json", result.to_dict())
        shown = np.unique(np.linspace(0, len(truths) - 1, min(PICTURE_FRAMES, len(truths))).round().astype(int))
        _picture([truths[k] for k in shown], [predictions[k] for k in shown], out / "predictions.png")
    return result
