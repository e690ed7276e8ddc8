"""Damaged input to ``train``, ``export-demos``, ``sgg train`` and ``sgg eval`` (issue 31, item 6): a demo folder whose
arrays disagree in length or hold ids out of range, a feature cache of the wrong shapes or a
``settings.json`` that is not JSON, and frame sets with a mask of another size, a missing, truncated
or textual PNG, a truncated ``coco.json`` or ``meta.json``, or an empty folder: each is one
``error: ...`` line naming the file and what is wrong, exit 2, no traceback."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from test_reliability_files import _features
from test_sgg_model import write_frame_set
from typer.testing import CliRunner

from vsgm_bench.agents.features import CACHE_SETTINGS, TrajectoryFeatures
from vsgm_bench.agents.perception.frames import COCO_NAME, FRAMES_NAME, META_NAME, FrameSet, FrameSetError
from vsgm_bench.cli import app
from vsgm_bench.tasks.demos import DemoDataset, trajectory_name

runner = CliRunner()


def _one_line_error(arguments: list[str]) -> str:
    """The command's output, checked to be one ``error: ...`` line with exit status 2."""
    result = runner.invoke(app, arguments)
    assert result.exit_code == 2, result.output
    assert result.output.splitlines() == [result.output.strip()], result.output
    assert result.output.startswith("error: ") and "Traceback" not in result.output, result.output
    return result.output


# ---------------------------------------------------------------------------------------------- demos


def _rewrite(folder: Path, name: str, change: Callable[[np.ndarray], np.ndarray]) -> Path:
    """Replaces array ``name`` of the folder's one trajectory by ``change`` of it; the file's path."""
    (entry,) = DemoDataset(folder, obs_keys=()).episodes
    path = folder / entry["file"]
    with h5py.File(path, "r+") as file:
        group = file[trajectory_name(entry["episode_id"])]
        values = change(group[name][()])
        del group[name]
        group.create_dataset(name, data=values)
    return path


@pytest.mark.parametrize(
    ("name", "change", "problem"),
    [
        ("obs/rgb", lambda rgb: rgb[:-1], "obs/rgb holds {T} entries for {T} actions (expected {T1})"),
        (
            "actions/action",
            lambda a: np.where(np.arange(len(a)) == 0, 99, a),
            "actions/action holds 99, outside [0, 13)",
        ),
        ("plan/target_class", lambda c: c - 5, "plan/target_class holds -"),
        ("plan/high_idx", lambda h: h + 50, "plan/high_idx holds 5"),
        ("plan/high_idx", lambda h: h[:-2], "plan/high_idx holds {T2} entries for {T} actions"),
    ],
    ids=["short-rgb", "action-id", "class-id", "subgoal-index", "short-step-array"],
)
def test_check_finds_lengths_and_ids_out_of_range_and_train_says_so(demos, tmp_path, name, change, problem):
    steps = len(DemoDataset(demos, obs_keys=())[0]["actions"])
    path = _rewrite(demos, name, change)
    expected = problem.format(T=steps, T1=steps + 1, T2=steps - 2)
    with pytest.raises(ValueError, match="delete it and rerun") as err:
        DemoDataset(demos, obs_keys=("rgb",), masks=True).check()
    assert str(path) in str(err.value) and expected in str(err.value), err.value
    message = _one_line_error(["train", "--agent", "seq2seq", "--data", str(demos), "--out", str(tmp_path / "run")])
    assert str(path) in message and expected in message
    assert not (demos / "features").exists(), "featurizing started before the check"


def test_export_demos_refuses_a_damaged_folder_before_writing_anything(demos, tmp_path):
    path = _rewrite(demos, "actions/action", lambda a: np.where(np.arange(len(a)) == 0, 99, a))
    out = tmp_path / "lerobot"
    message = _one_line_error(["export-demos", "--demos", str(demos), "--out", str(out)])
    assert str(path) in message and "actions/action holds 99, outside [0, 13)" in message
    assert not out.exists(), "the export started before the check"


def test_an_index_entry_without_its_file_is_one_line(demos, tmp_path):
    index = demos / "trajectories.json"
    content = json.loads(index.read_text())
    del content["episodes"][0]["file"]
    index.write_text(json.dumps(content))
    message = _one_line_error(["train", "--agent", "seq2seq", "--data", str(demos), "--out", str(tmp_path / "run")])
    assert f"{index}: episode entry 0 has no file" in message


def test_an_intact_folder_passes_the_check(recorded_demos):
    DemoDataset(recorded_demos, obs_keys=("rgb", "depth", "segmentation"), masks=True).check()


def test_a_feature_cache_settings_file_that_is_not_json_names_it(demos, tmp_path):
    marker = demos / "features" / CACHE_SETTINGS
    marker.parent.mkdir()
    marker.write_text('{"perception": "ora')
    message = _one_line_error(["train", "--agent", "seq2seq", "--data", str(demos), "--out", str(tmp_path / "run")])
    assert str(marker) in message and "not a feature cache's settings file" in message


@pytest.mark.parametrize(
    ("damage", "problem"),
    [
        (lambda p: {**p, "actions": p["actions"][:-1]}, "2 frames but 1 actions"),
        (
            lambda p: {**p, "graphs": {"current": {**p["graphs"]["current"], "nodes": torch.tensor([3])}}},
            "2 frames but 1 graphs['current']",
        ),
        (lambda p: {**p, "classes": "nope"}, "must be tensors"),
        (lambda p: {**p, "graphs": {"current": [{"x": 1}, {"x": 1}]}}, "a graph sequence's tensors"),
    ],
    ids=["short-actions", "short-graphs", "not-a-tensor", "not-a-graph"],
)
def test_a_feature_cache_file_of_the_wrong_shapes_is_refused(tmp_path, damage, problem):
    path = tmp_path / "traj_0.pt"
    _features().save(path)
    torch.save(damage(torch.load(path, weights_only=True)), path)
    with pytest.raises(ValueError, match="is not a whole feature cache file") as err:
        TrajectoryFeatures.load(path)
    assert str(path) in str(err.value) and problem in str(err.value)


def test_an_empty_demo_folder_is_one_line(tmp_path):
    (tmp_path / "empty").mkdir()
    message = _one_line_error(
        ["train", "--agent", "seq2seq", "--data", str(tmp_path / "empty"), "--out", str(tmp_path / "r")]
    )
    assert "is not a demo folder" in message


# ---------------------------------------------------------------------------------------------- frame sets


@pytest.fixture
def frame_set(tmp_path) -> Path:
    return write_frame_set(tmp_path / "frames", frames=3, seed=1)


def _edit_record(folder: Path, k: int, edit: Callable[[dict], None]) -> None:
    lines = [json.loads(line) for line in (folder / FRAMES_NAME).read_text().splitlines()]
    edit(lines[k])
    (folder / FRAMES_NAME).write_text("".join(json.dumps(line) + "\n" for line in lines))


def _tiny_rle(record: dict) -> None:
    record["annotations"][0]["segmentation"] = {"size": [1, 1], "counts": "01"}


def _bad_category(record: dict) -> None:
    record["annotations"][0]["category_id"] = 10_000


OPEN_DAMAGE = {
    "tiny-rle": (lambda f: _edit_record(f, 1, _tiny_rle), "annotation 0: an RLE of size [1, 1] in a set of [64, 64]"),
    "category": (lambda f: _edit_record(f, 0, _bad_category), "category_id 10000 is not in 1.."),
    "missing-png": (lambda f: (f / "rgb" / "000002.png").unlink(), "000002.png is missing (frame 2)"),
    "coco": (lambda f: (f / COCO_NAME).write_text('{"images": [{"id": 0}'), f"{COCO_NAME} is not a readable JSON"),
    "coco-count": (lambda f: (f / COCO_NAME).write_text('{"images": []}'), "lists 0 images for the 3 frames"),
    "meta": (lambda f: (f / META_NAME).write_text('{"version": 1, "spl'), f"{META_NAME} is not a readable JSON"),
    "meta-key": (lambda f: (f / META_NAME).write_text('{"version": 1}'), f"{META_NAME} has no 'classes'"),
}
"""Damage found when a frame set is opened: its name -> (what does it, what the error says)."""

READ_DAMAGE = {
    "truncated-png": (lambda f: _truncate(f / "rgb" / "000001.png"), "000001.png is not a readable PNG"),
    "text-depth": (lambda f: (f / "depth" / "000000.png").write_text("not a png"), "000000.png is not a readable PNG"),
    "depth-8-bit": (lambda f: _eight_bit(f / "depth" / "000002.png"), "000002.png holds a uint8 image"),
}
"""Damage found when a frame's PNGs are read (``FrameSet.frame``, ``check``)."""


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _eight_bit(path: Path) -> None:
    from PIL import Image

    Image.fromarray(np.zeros((64, 64), dtype=np.uint8)).save(path)


@pytest.mark.parametrize("case", sorted(OPEN_DAMAGE))
def test_a_frame_set_damaged_where_it_is_opened_is_refused(frame_set, case):
    damage, problem = OPEN_DAMAGE[case]
    damage(frame_set)
    with pytest.raises(FrameSetError, match="delete the folder and rerun") as err:
        FrameSet(frame_set)
    assert problem in str(err.value), err.value


@pytest.mark.parametrize("case", sorted(READ_DAMAGE))
def test_a_damaged_png_is_refused_when_read_and_by_sgg_train(frame_set, tmp_path, case):
    damage, problem = READ_DAMAGE[case]
    damage(frame_set)
    frames = FrameSet(frame_set)
    with pytest.raises(FrameSetError, match=problem):
        frames.check()
    out = tmp_path / "sgg.pt"
    message = _one_line_error(["sgg", "train", "--frames", str(frame_set), "--out", str(out), "--steps", "2"])
    assert problem in message and not out.exists()


@pytest.mark.parametrize("command", ["train", "eval"])
def test_sgg_commands_on_a_damaged_or_empty_frame_set_are_one_line(frame_set, tmp_path, command):
    from vsgm_bench.agents.sgg import default_sgg_path

    damage, problem = OPEN_DAMAGE["tiny-rle"]
    damage(frame_set)
    (tmp_path / "empty").mkdir()
    base = {
        "train": ["sgg", "train", "--out", str(tmp_path / "sgg.pt"), "--steps", "2"],
        "eval": ["sgg", "eval", "--model", str(default_sgg_path()), "--out", str(tmp_path / "eval")],
    }[command]
    assert problem in _one_line_error([*base, "--frames", str(frame_set)])
    assert f"{META_NAME} is missing" in _one_line_error([*base, "--frames", str(tmp_path / "empty")])
