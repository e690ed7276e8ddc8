"""The learned SGG (agents/sgg/): training, resuming, COCO evaluation, checkpoint errors.

The frame sets here are synthetic (coloured shapes on a noisy background) in the format of
``vsgm-bench sgg data`` (docs/SGG.md), small (64 px) so that the tests stay fast.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image
from pycocotools import mask as mask_utils
from typer.testing import CliRunner

from vsgm_bench.agents.perception.classes import class_vocabulary
from vsgm_bench.agents.perception.frames import FrameSet
from vsgm_bench.agents.perception.instances import Instances
from vsgm_bench.agents.sgg import SGGConfig, evaluate_sgg, load_sgg, train_sgg
from vsgm_bench.agents.sgg.model import DenseMaps, group_instances, read_checkpoint
from vsgm_bench.agents.sgg.pyramid import normalise, padded_side
from vsgm_bench.cli import app
from vsgm_bench.envs.catalog import STATE_FLAGS

SIDE = 64
SHAPE_CLASSES = {3: (220, 40, 40), 11: (40, 60, 220), 25: (40, 200, 60)}
"""Synthetic objects: class index -> colour (each class has its own state row, ``_state``)."""


def _state(cls: int) -> list[float]:
    return [1.0] + [float((cls >> bit) & 1) for bit in range(len(STATE_FLAGS) - 1)]


def write_frame_set(directory: Path, frames: int, seed: int) -> Path:
    """A frame set of ``frames`` synthetic frames: 1-3 rectangles of ``SHAPE_CLASSES``, not touching."""
    rng = np.random.default_rng(seed)
    (directory / "rgb").mkdir(parents=True)
    (directory / "depth").mkdir()
    meta = {
        "version": 1,
        "split": "synthetic",
        "seed": seed,
        "frames": frames,
        "width": SIDE,
        "height": SIDE,
        "classes": list(class_vocabulary()),
        "state_flags": list(STATE_FLAGS),
    }
    (directory / "meta.json").write_text(json.dumps(meta))
    lines = []
    for index in range(frames):
        rgb = rng.integers(90, 140, (SIDE, SIDE, 3)).astype(np.uint8)
        annotations = []
        for slot, cls in enumerate(rng.permutation(list(SHAPE_CLASSES))[: rng.integers(1, 4)]):
            y0, x0 = rng.integers(2, 14), 2 + 21 * slot + rng.integers(0, 3)
            h, w = rng.integers(10, 40), rng.integers(8, 16)
            mask = np.zeros((SIDE, SIDE), dtype=bool)
            mask[y0 : y0 + h, x0 : x0 + w] = True
            rgb[mask] = SHAPE_CLASSES[int(cls)]
            rle = mask_utils.encode(np.asfortranarray(mask.astype(np.uint8)))
            rle["counts"] = rle["counts"].decode("ascii")
            annotations.append(
                {
                    "category_id": int(cls) + 1,
                    "segmentation": rle,
                    "area": float(mask.sum()),
                    "bbox": [float(v) for v in mask_utils.toBbox(rle)],
                    "iscrowd": 0,
                    "attributes": [0.0] * 23,
                    "state": _state(int(cls)),
                }
            )
        name = f"{index:06d}.png"
        Image.fromarray(rgb).save(directory / "rgb" / name)
        Image.fromarray(np.full((SIDE, SIDE), 1500, dtype=np.uint16)).save(directory / "depth" / name)
        lines.append(
            {
                "index": index,
                "rgb": f"rgb/{name}",
                "depth": f"depth/{name}",
                "floor_plan": 1,
                "episode": None,
                "source": "random",
                "annotations": annotations,
            }
        )
    (directory / "frames.jsonl").write_text("".join(json.dumps(line) + "\n" for line in lines))
    return directory


TINY = SGGConfig(steps=40, batch=4, points=1024, lr=1e-2, warmup=5, flip=False, checkpoint_every=20)


@pytest.fixture(scope="module")
def frame_set(tmp_path_factory) -> Path:
    return write_frame_set(tmp_path_factory.mktemp("sgg") / "frames", frames=6, seed=3)


@pytest.fixture(scope="module")
def trained(frame_set, tmp_path_factory):
    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("sgg-run") / "dense.pt"
    return out, train_sgg(frame_set, out, TINY, seed=0, progress=False)


class _Oracle:
    """A test double of a perfect SGG: the frame set's own instances, looked up by the image."""

    class_names = class_vocabulary()

    def __init__(self, frames: FrameSet, drop_every: int | None = None):
        self.answers = {}
        for k in range(len(frames)):
            frame = frames.frame(k)
            keep = np.arange(len(frame.classes))
            if drop_every:
                keep = keep[keep % drop_every != 0]
            scores = np.ones(len(keep), dtype=np.float32)
            self.answers[frame.rgb.tobytes()] = Instances(
                frame.masks[keep], frame.classes[keep], scores, frame.states[keep]
            )

    def predict(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> Instances:
        return self.answers[rgb.tobytes()]


def test_tiny_sgg_loss_falls(trained):
    out, result = trained
    losses = np.array(result.losses)
    assert result.finished and result.step == TINY.steps == len(losses)
    assert losses[-5:].mean() < 0.5 * losses[:5].mean(), losses
    assert out.is_file()


def test_prediction_is_valid_instances_and_reloads(trained, frame_set):
    out, _ = trained
    model = load_sgg(out)
    frame = FrameSet(frame_set).frame(0)
    instances = model.predict(frame.rgb)
    assert isinstance(instances, Instances)
    assert instances.masks.shape[1:] == (SIDE, SIDE)
    assert instances.masks.sum(axis=(1, 2)).min(initial=TINY.min_pixels) >= TINY.min_pixels
    assert set(instances.classes) <= set(range(len(class_vocabulary())))
    # 40 steps on these shapes find at least one of the frame's objects with its class
    assert set(instances.classes) & set(frame.classes)
    again = load_sgg(out).predict(frame.rgb)
    np.testing.assert_array_equal(again.masks, instances.masks)


def test_the_decoder_in_onnx_runtime_gives_the_torch_decoders_maps(trained, frame_set):
    model = load_sgg(trained[0])
    rgbs = np.stack([FrameSet(frame_set).frame(k).rgb for k in range(2)])
    side = padded_side(SIDE, SIDE)
    image = normalise(rgbs, side)
    levels = model.pyramid(side).features(image)
    with torch.inference_mode():
        expected = model.decoder.heads(image, *levels).numpy()
    feed = dict(zip(("image", "c3", "c4", "c5"), (t.numpy() for t in (image, *levels))))
    np.testing.assert_allclose(model.heads(side).run(None, feed)[0], expected, atol=1e-4)


def test_an_exported_sgg_predicts_the_same_and_cannot_be_resumed(trained, frame_set, tmp_path):
    out, _ = trained
    shipped = tmp_path / "assets" / "sgg.pt"
    result = CliRunner().invoke(app, ["sgg", "export", str(out), "--out", str(shipped)])
    assert result.exit_code == 0 and f"wrote {shipped}" in result.output, result.output
    payload = read_checkpoint(shipped)
    assert "optimizer" not in payload and "rng" not in payload and payload["source"] == str(out)
    assert shipped.stat().st_size < out.stat().st_size
    rgb = FrameSet(frame_set).frame(1).rgb
    mine, theirs = load_sgg(out).predict(rgb), load_sgg(shipped).predict(rgb)
    np.testing.assert_array_equal(mine.masks, theirs.masks)
    np.testing.assert_array_equal(mine.scores, theirs.scores)
    with pytest.raises(ValueError, match="holds no optimizer state"):
        train_sgg(frame_set, shipped, TINY, seed=0, progress=False)
    missing = CliRunner().invoke(app, ["sgg", "export", str(tmp_path / "none.pt"), "--out", str(shipped)])
    assert missing.exit_code == 2 and "vsgm-bench sgg train" in missing.output


def test_training_resumes_where_it_stopped(frame_set, tmp_path):
    config = SGGConfig(
        candidate="centre", steps=6, batch=2, points=256, warmup=2, flip=True, jitter=0.2, checkpoint_every=3
    )
    whole = train_sgg(frame_set, tmp_path / "whole.pt", config, seed=5, progress=False)
    first = train_sgg(frame_set, tmp_path / "split.pt", config, seed=5, max_steps=4, progress=False)
    assert first.step == 4 and not first.finished
    second = train_sgg(frame_set, tmp_path / "split.pt", config, seed=5, progress=False)
    assert second.step == 6 and second.finished
    np.testing.assert_allclose(second.losses, whole.losses, rtol=1e-5)
    a = torch.load(tmp_path / "whole.pt", weights_only=True)["state_dict"]
    b = torch.load(tmp_path / "split.pt", weights_only=True)["state_dict"]
    for key in a:
        torch.testing.assert_close(a[key], b[key], rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="another configuration or seed"):
        train_sgg(frame_set, tmp_path / "split.pt", config, seed=6, progress=False)


def test_sgg_train_command_takes_the_decoder_sizes_and_refuses_other_ones_on_resume(frame_set, tmp_path):
    out = tmp_path / "small.pt"
    sizes = ["--width", "8", "--stem", "4", "--fused", "8", "--batch", "2", "--threads", "1"]
    args = ["sgg", "train", "--frames", str(frame_set), "--out", str(out), "--steps", "2", *sizes]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    saved = read_checkpoint(out)
    assert (saved["config"]["width"], saved["config"]["stem"], saved["config"]["fused"]) == (8, 4, 8)
    assert saved["config"]["batch"] == 2 and saved["step"] == 2
    other = CliRunner().invoke(app, [*args[: -len(sizes)], "--width", "16"])
    assert other.exit_code != 0 and "another configuration" in other.output
    unknown = CliRunner().invoke(app, [*args, "--candidate", "mask-rcnn"])
    assert unknown.exit_code == 2 and "unknown SGG candidate 'mask-rcnn'" in unknown.output


def test_perfect_prediction_scores_ap_one(frame_set, tmp_path):
    frames = FrameSet(frame_set)
    perfect = evaluate_sgg(_Oracle(frames), frame_set, out=tmp_path / "eval", progress=False)
    assert perfect.ap == pytest.approx(1.0) and perfect.ap50 == pytest.approx(1.0)
    assert perfect.ap_ge100 == pytest.approx(1.0) and perfect.mean_iou == pytest.approx(1.0)
    assert perfect.matched == perfect.instances and all(v == 1.0 for v in perfect.state_accuracy.values())
    flags = np.concatenate([frames.frame(k).states for k in range(len(frames))]) > 0.5
    share = flags.mean(0)  # the majority baseline over all objects (every one is matched here)
    assert perfect.state_majority == pytest.approx(dict(zip(STATE_FLAGS, np.maximum(share, 1 - share))))
    assert (tmp_path / "eval" / "predictions.png").stat().st_size > 0
    assert json.loads((tmp_path / "eval" / "metrics.json").read_text())["ap"] == pytest.approx(1.0)
    missing = evaluate_sgg(_Oracle(frames, drop_every=2), frame_set, progress=False)
    assert missing.ap < 0.9 and missing.matched < perfect.matched


def test_centre_grouping_splits_touching_objects():
    labels = np.zeros((20, 40), dtype=np.int64)
    labels[5:15, 5:35] = 4  # two objects of one class side by side: one connected component
    offsets = np.zeros((2, 20, 40), dtype=np.float32)
    xs = np.arange(40)
    offsets[1] = np.where(xs < 20, 12 - xs, 27 - xs)[None]
    offsets[0] = 10 - np.arange(20)[:, None]
    maps = DenseMaps(
        labels, np.full(labels.shape, 0.8, np.float32), np.zeros((len(STATE_FLAGS), 20, 40), np.float32), None, None
    )
    assert len(group_instances(maps, min_pixels=10)) == 1
    centred = DenseMaps(maps.labels, maps.confidence, maps.states, np.array([[10.0, 12.0], [10.0, 27.0]]), offsets)
    split = group_instances(centred, min_pixels=10)
    assert len(split) == 2 and set(split.masks.sum(axis=(1, 2))) == {150}
    assert np.all(split.classes == 3) and np.allclose(split.scores, 0.8)


def test_missing_or_mismatched_checkpoint_is_a_clear_error(trained, tmp_path):
    with pytest.raises(FileNotFoundError, match="vsgm-bench sgg train"):
        load_sgg(tmp_path / "nothing.pt")
    out, _ = trained
    payload = torch.load(out, weights_only=True)
    other = dict(payload, classes=[*payload["classes"][:-1], "Unicorn"])
    torch.save(other, tmp_path / "other_classes.pt")
    with pytest.raises(ValueError, match="another class list"):
        load_sgg(tmp_path / "other_classes.pt")
    torch.save(dict(payload, state_flags=list(STATE_FLAGS[:-1])), tmp_path / "other_flags.pt")
    with pytest.raises(ValueError, match="other state flags"):
        load_sgg(tmp_path / "other_flags.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a readable SGG checkpoint"):
        load_sgg(tmp_path / "junk.pt")
