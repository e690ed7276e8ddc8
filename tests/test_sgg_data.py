"""SGG frame sets (``vsgm_bench.data.sgg``): determinism, exact resumption, the COCO export read by
pycocotools, masks and attributes checked against the simulator, and clear errors. Small frames of
valid_unseen (four floor plans) and one shared env keep it fast."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np
import pytest
from pycocotools import mask as mask_util
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval
from typer.testing import CliRunner

import vsgm_bench  # noqa: F401  (registers the envs)
from vsgm_bench.agents.perception.classes import attribute_vectors, class_vocabulary
from vsgm_bench.agents.perception.frames import FrameSet, FrameSetError
from vsgm_bench.cli import app
from vsgm_bench.data.sgg import (
    BLOCK_FRAMES,
    COCO_NAME,
    DEPTH_DIR,
    FRAMES_NAME,
    RGB_DIR,
    block_frames,
    frame_name,
    render_frames,
)
from vsgm_bench.envs.catalog import STATE_FLAGS
from vsgm_bench.tasks.demos import depth_to_stored

SPLIT = "valid_unseen"
SIZE = 64
FRAMES = BLOCK_FRAMES + BLOCK_FRAMES // 2
"""One whole block and a part of the next."""
SEED = 2
"""Block 0 is a random-pose block, block 1 an expert block (``block_plan``)."""


class Killed(Exception):
    """Stands in for a kill: raised from the progress callback after some frames."""


@pytest.fixture(scope="module")
def env():
    env = gym.make("VSGM-Household-v0", width=SIZE, height=SIZE).unwrapped
    yield env
    env.close()


@pytest.fixture(scope="module")
def reference(env, tmp_path_factory) -> Path:
    """An uninterrupted frame set."""
    out = tmp_path_factory.mktemp("sgg") / "reference"
    summary = render_frames(SPLIT, FRAMES, out, seed=SEED, size=SIZE, env=env)
    assert (summary.frames, summary.written) == (FRAMES, FRAMES)
    return out


def _files(out: Path) -> dict[str, bytes]:
    """Every frame-set file but ``meta.json`` and ``coco.json``, by relative path."""
    paths = [out / FRAMES_NAME, *sorted((out / RGB_DIR).glob("*.png")), *sorted((out / DEPTH_DIR).glob("*.png"))]
    return {str(p.relative_to(out)): p.read_bytes() for p in paths}


def _records(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / FRAMES_NAME).read_text().splitlines()]


def test_same_seed_writes_identical_frames_and_another_seed_does_not(env, reference, tmp_path):
    render_frames(SPLIT, FRAMES, tmp_path / "again", seed=SEED, size=SIZE, env=env)
    files = _files(reference)
    assert len(files) == 1 + 2 * FRAMES
    assert _files(tmp_path / "again") == files
    render_frames(SPLIT, BLOCK_FRAMES, tmp_path / "other", seed=SEED + 1, size=SIZE, env=env)
    first_block = files[FRAMES_NAME].splitlines()[:BLOCK_FRAMES]
    assert (tmp_path / "other" / FRAMES_NAME).read_bytes().splitlines() != first_block


def test_killed_run_resumes_to_the_uninterrupted_one(env, reference, tmp_path):
    out = tmp_path / "resumed"
    stop = BLOCK_FRAMES + 2  # inside the second block

    def kill(done: int, total: int) -> None:
        if done == stop:
            raise Killed

    with pytest.raises(Killed):
        render_frames(SPLIT, FRAMES, out, seed=SEED, size=SIZE, env=env, progress=kill)
    assert len(_records(out)) == stop and not (out / COCO_NAME).exists()
    # A kill -9 while appending: a torn last line, and the PNGs of a frame never listed.
    with open(out / FRAMES_NAME, "ab") as file:
        file.write(b'{"index": 12, "rgb": "rgb/0000')
    (out / RGB_DIR / frame_name(stop)).write_bytes(b"torn")
    (out / RGB_DIR / frame_name(FRAMES + 5)).write_bytes(b"stale")
    seen = []
    summary = render_frames(SPLIT, FRAMES, out, seed=SEED, size=SIZE, env=env, progress=lambda d, t: seen.append(d))
    assert seen[0] == stop and seen[-1] == FRAMES and summary.written == FRAMES - stop
    assert _files(out) == _files(reference)
    assert (out / COCO_NAME).read_bytes() == (reference / COCO_NAME).read_bytes()
    again = render_frames(SPLIT, FRAMES, out, seed=SEED, size=SIZE, env=env)
    assert again.written == 0 and _files(out) == _files(reference)


@pytest.mark.slow
def test_kill_9_mid_block_then_resume_gives_the_uninterrupted_set(env, reference, tmp_path, kill_9):
    """A real ``kill -9`` of a run in its own process (its own, fresh env), resumed here."""
    out = tmp_path / "killed"
    code = (
        "import time; from vsgm_bench.core.runtime import configure_threads; configure_threads(); "
        "from vsgm_bench.data.sgg import render_frames; "
        f"render_frames({SPLIT!r}, {FRAMES}, {str(out)!r}, seed={SEED}, size={SIZE}, "
        "progress=lambda done, total: time.sleep(0.3))"
    )
    jsonl = out / FRAMES_NAME
    kill_9(
        code,
        lambda: jsonl.exists() and jsonl.read_bytes().count(b"\n") > BLOCK_FRAMES,
        "the second block's first frame",
    )
    done = len(_records(out))
    assert BLOCK_FRAMES < done < FRAMES and not (out / COCO_NAME).exists()
    summary = render_frames(SPLIT, FRAMES, out, seed=SEED, size=SIZE, env=env)
    assert summary.written == FRAMES - done
    assert _files(out) == _files(reference)


def test_coco_export_loads_and_a_perfect_prediction_scores_ap_one(reference):
    coco = COCO(str(reference / COCO_NAME))
    assert sorted(coco.getImgIds()) == list(range(FRAMES))
    assert [c["name"] for c in coco.loadCats(coco.getCatIds())] == list(class_vocabulary())
    anns = coco.loadAnns(coco.getAnnIds())
    assert anns and all(a["area"] >= 1 for a in anns)
    assert coco.loadImgs(0)[0]["file_name"] == f"{RGB_DIR}/{frame_name(0)}"

    def segm_ap(detections: list[dict]) -> float:
        evaluator = COCOeval(coco, coco.loadRes(detections), "segm")
        evaluator.evaluate()
        evaluator.accumulate()
        evaluator.summarize()
        return float(evaluator.stats[0])

    perfect = [
        {"image_id": a["image_id"], "category_id": a["category_id"], "segmentation": a["segmentation"]} for a in anns
    ]
    assert segm_ap([{**d, "score": 1.0} for d in perfect]) == pytest.approx(1.0)
    half = [{**d, "score": 1.0} for d in perfect[::2]]
    assert segm_ap(half) < 0.9


def test_masks_images_and_attributes_match_the_simulator(env, reference):
    records = _records(reference)
    num_classes = len(class_vocabulary())
    assert [r["source"] for r in records[:: FRAMES - 1]] == ["random", "expert"]
    frames = [*block_frames(env, SPLIT, SEED, 0, FRAMES), *block_frames(env, SPLIT, SEED, 1, FRAMES)]
    assert [f.index for f in frames] == list(range(FRAMES))
    for frame in frames:
        record, obs = records[frame.index], frame.obs
        assert (record["floor_plan"], record["episode"], record["source"]) == (
            frame.floor_plan,
            frame.episode,
            frame.source,
        )
        rgb = cv2.imread(str(reference / record["rgb"]), cv2.IMREAD_UNCHANGED)[..., ::-1]
        depth = cv2.imread(str(reference / record["depth"]), cv2.IMREAD_UNCHANGED)
        assert np.array_equal(rgb, obs["rgb"]) and np.array_equal(depth, depth_to_stored(obs["depth"]))
        seg, table, state = obs["segmentation"], obs["instance_class"], obs["instance_state"]
        ids = [i for i in np.unique(seg) if i > 0 and 0 <= table[i] < num_classes]
        assert len(record["annotations"]) == len(ids)
        for i, ann in zip(ids, record["annotations"]):
            assert np.array_equal(mask_util.decode(ann["segmentation"]).astype(bool), seg == i)
            assert ann["category_id"] == table[i] + 1
            assert ann["state"] == state[i].tolist()
            expected = attribute_vectors(np.array([table[i]]), state[i][None])[0]
            assert np.array_equal(np.array(ann["attributes"], dtype=np.float32), expected)
    states = np.array([a["state"] for r in records for a in r["annotations"]])
    varied = [STATE_FLAGS.index(f) for f in ("isToggled", "isOpen", "isPickedUp", "isDirty")]
    assert states[:, varied].any(), "no frame shows an object opened, on, held or dirty"


def test_bad_settings_and_mismatched_resumes_are_refused(reference, tmp_path):
    with pytest.raises(ValueError, match="unknown split 'nowhere'"):
        render_frames("nowhere", FRAMES, tmp_path / "x")
    with pytest.raises(ValueError, match="frames must be an integer of at least 1, got 0"):
        render_frames(SPLIT, 0, tmp_path / "x")
    with pytest.raises(FrameSetError, match=rf"other settings: seed {SEED} \(asked {SEED + 1}\)"):
        render_frames(SPLIT, FRAMES, reference, seed=SEED + 1, size=SIZE)
    with pytest.raises(FrameSetError, match=r"frames 15 \(asked 30\)"):
        render_frames(SPLIT, 2 * FRAMES, reference, seed=SEED, size=SIZE)
    with pytest.raises(FrameSetError, match="split 'valid_unseen' \\(asked 'valid_seen'\\)"):
        render_frames("valid_seen", FRAMES, reference, seed=SEED, size=SIZE)
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / FRAMES_NAME).write_text('{"index": 0}\nnot json\n')
    with pytest.raises(FrameSetError, match="line 2 is not valid JSON"):
        render_frames(SPLIT, FRAMES, broken, seed=SEED, size=SIZE)


def test_the_reader_reads_frames_jsonl_as_a_resumed_writer_does(reference, tmp_path):
    """``FrameSet`` (``sgg train`` / ``eval``) skips a torn last line, as a resumed run does, and
    refuses a damaged line before it instead of training on a set with a hole."""
    copy = tmp_path / "copy"
    shutil.copytree(reference, copy)
    lines = (reference / FRAMES_NAME).read_bytes()
    (copy / FRAMES_NAME).write_bytes(lines + b'{"index": 99, "rgb": "rgb/00')
    frames = FrameSet(copy)
    assert len(frames) == FRAMES and frames.records == [json.loads(line) for line in lines.splitlines()]
    first, second, *rest = lines.splitlines(keepends=True)
    (copy / FRAMES_NAME).write_bytes(b"".join([first, *rest]))
    with pytest.raises(FrameSetError, match="line 2 is not frame 1"):
        FrameSet(copy)


def test_cli_reports_bad_input_in_one_line(tmp_path):
    result = CliRunner().invoke(app, ["sgg", "data", "--split", "nowhere", "--frames", "5", "--out", str(tmp_path)])
    assert result.exit_code == 2 and "unknown split 'nowhere'" in result.output
    result = CliRunner().invoke(app, ["sgg", "data", "--split", SPLIT, "--frames", "0", "--out", str(tmp_path)])
    assert result.exit_code == 2 and "at least 1" in result.output
