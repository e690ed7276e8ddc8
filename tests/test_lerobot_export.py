"""``vsgm-bench export-demos --format lerobot``: the round trip through lerobot's own loader (slow: it
records demos and needs the ``lerobot`` extra), and the one-line errors (fast, without lerobot)."""

from __future__ import annotations

import json
import sys
import types

import numpy as np
import pytest
from typer.testing import CliRunner

from vsgm_bench.cli import app
from vsgm_bench.data.lerobot import (
    ACTION_KEY,
    DEPTH_KEY,
    IMAGE_KEY,
    LEROBOT_INFO,
    MASK_KEY,
    NO_TARGET,
    SIDECAR,
    LeRobotExportError,
    export_lerobot,
    lerobot_dataset_class,
)
from vsgm_bench.envs.actions import Action
from vsgm_bench.envs.camera import DEPTH_SCALE
from vsgm_bench.tasks.definitions import TASK_TYPES
from vsgm_bench.tasks.demos import INDEX_NAME, DemoDataset
from vsgm_bench.tasks.episodes import load_episodes, select_episodes

SPLIT = "valid_seen"
SIZE = 48
TRAJECTORIES = 2
runner = CliRunner()


def _one_line_error(result, text: str) -> None:
    assert result.exit_code == 2, result.output
    assert text in result.output and "Traceback" not in result.output
    assert len(result.output.strip().splitlines()) == 1, result.output


# ---------------------------------------------------------------------------- errors (no lerobot needed)
def test_a_folder_without_an_index_is_refused(tmp_path):
    with pytest.raises(LeRobotExportError, match="is not a demo folder"):
        export_lerobot(tmp_path / "missing", tmp_path / "out", progress=False)
    _one_line_error(
        runner.invoke(app, ["export-demos", "--demos", str(tmp_path), "--out", str(tmp_path / "out")]),
        "is not a demo folder",
    )
    assert not (tmp_path / "out").exists()


def test_a_corrupt_index_or_a_missing_trajectory_is_refused(tmp_path):
    (tmp_path / INDEX_NAME).write_text("{not json")
    with pytest.raises(LeRobotExportError, match="is not valid JSON"):
        export_lerobot(tmp_path, tmp_path / "out", progress=False)
    index = {"env_info": {}, "action_names": [], "class_names": [], "episodes": []}
    (tmp_path / INDEX_NAME).write_text(json.dumps(index))
    with pytest.raises(LeRobotExportError, match="lists no trajectories"):
        export_lerobot(tmp_path, tmp_path / "out", progress=False)
    entry = {
        "episode_id": 3,
        "file": "traj_3.h5",
        "id": "x",
        "task_type": "t",
        "success": True,
        "goal": "g",
        "instructions": ["i"],
    }
    (tmp_path / INDEX_NAME).write_text(json.dumps(index | {"episodes": [entry]}))
    with pytest.raises(LeRobotExportError, match="traj_3.h5 is listed in trajectories.json but does not exist"):
        export_lerobot(tmp_path, tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()


def test_unknown_format_and_a_full_output_folder_are_refused(tmp_path, monkeypatch):
    from vsgm_bench.data import lerobot as lerobot_export

    demos, out = tmp_path / "demos", tmp_path / "out"
    monkeypatch.setattr(lerobot_export, "_demos", lambda folder: None)  # a demo folder, as far as _check_out goes
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    args = ["export-demos", "--demos", str(demos), "--out", str(out)]
    _one_line_error(runner.invoke(app, [*args, "--format", "rlds"]), "unknown format 'rlds'")
    _one_line_error(runner.invoke(app, args), "is not empty; choose another --out, or --overwrite")
    _one_line_error(runner.invoke(app, [*args, "--overwrite"]), "is not a LeRobot dataset")
    assert (out / "notes.txt").read_text() == "mine"
    (out / "notes.txt").unlink()
    (out / "file").write_text("")
    _one_line_error(runner.invoke(app, [*args[:-1], str(out / "file")]), "exists and is not a folder")


def test_missing_lerobot_names_the_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "lerobot.datasets.lerobot_dataset", None)  # import raises ImportError
    with pytest.raises(LeRobotExportError, match=r"pip install 'vsgm-bench\[lerobot\]'"):
        lerobot_dataset_class()


class _LeRobotModule(types.ModuleType):
    """A stand-in for ``lerobot.datasets.lerobot_dataset`` whose ``LeRobotDataset`` raises ``errors``
    in turn (as an import that fails does), then is a class."""

    def __init__(self, errors: list[Exception]):
        super().__init__("lerobot.datasets.lerobot_dataset")
        self.errors = errors

    def __getattr__(self, name: str):
        if self.errors:
            raise self.errors.pop(0)
        return type(name, (), {"finalize": None})


def test_torchvisions_missing_ops_are_declared_and_other_import_errors_name_the_install(monkeypatch):
    from vsgm_bench.data import lerobot as lerobot_export

    declared = []
    monkeypatch.setattr(lerobot_export, "_declare_torchvision_ops", lambda: declared.append(True))
    missing = RuntimeError("operator torchvision::nms does not exist")
    monkeypatch.setitem(sys.modules, "lerobot.datasets.lerobot_dataset", _LeRobotModule([missing]))
    assert lerobot_dataset_class().__name__ == "LeRobotDataset" and declared == [True]
    declared.clear()
    other = RuntimeError("Couldn't load custom C++ ops")
    monkeypatch.setitem(sys.modules, "lerobot.datasets.lerobot_dataset", _LeRobotModule([other]))
    with pytest.raises(LeRobotExportError, match=r"cannot be imported \(Couldn't load custom C\+\+ ops\).*--no-deps"):
        lerobot_dataset_class()
    assert declared == []


# ---------------------------------------------------------------------------- the round trip
def _shortest_types(count: int) -> list[str]:
    """The task types whose first listed episode is shortest."""
    episodes = load_episodes(SPLIT)
    first = {name: select_episodes(SPLIT, [name], 1)[0] for name in TASK_TYPES}
    return sorted(first, key=lambda name: len(episodes[first[name]].expert_actions))[:count]


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    pytest.importorskip("lerobot")
    lerobot_dataset_class()  # with PyPI's torchvision (a CUDA build), after declaring the ops its import needs
    from vsgm_bench.data.demos import generate_demos

    root = tmp_path_factory.mktemp("lerobot")
    demos, out = root / "demos", root / "out"
    generate_demos(SPLIT, demos, _shortest_types(TRAJECTORIES), 1, progress=False, width=SIZE, height=SIZE)
    return demos, out, export_lerobot(demos, out, repo_id="local/test", progress=False)


@pytest.mark.slow
def test_lerobots_loader_reads_back_every_frame_action_and_task(exported, monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    demos_folder, out, summary = exported
    demos = DemoDataset(demos_folder, obs_keys=("rgb", "depth"))
    loaded = lerobot_dataset_class()("local/test", root=out)
    items = [demos[i] for i in range(len(demos))]
    assert loaded.num_episodes == summary.episodes == len(demos) == TRAJECTORIES
    assert loaded.num_frames == summary.frames == sum(len(item["actions"]) + 1 for item in items)
    assert loaded.fps == 1 and not loaded.meta.video_keys
    sidecar = json.loads((out / SIDECAR).read_text())
    frame = 0
    for episode, item in enumerate(items):
        steps = len(item["actions"])
        rows = [loaded[frame + t] for t in range(steps + 1)]
        frame += steps + 1
        assert {int(r["episode_index"]) for r in rows} == {episode}
        assert [int(r["frame_index"]) for r in rows] == list(range(steps + 1))
        assert {r["task"] for r in rows} == {item["goal"]}
        actions = np.stack([r[ACTION_KEY].numpy() for r in rows])
        assert actions[:steps, 0].tolist() == item["actions"].tolist()
        assert actions[:steps, 1].tolist() == item["target_class"].tolist()
        assert actions[steps].tolist() == [int(Action.Stop), NO_TARGET]
        masks = np.stack([r[MASK_KEY].numpy() for r in rows])
        assert np.array_equal(masks[:steps], item["masks"].numpy()) and not masks[steps].any()
        assert masks[:steps].any(), "the episodes interact, so some mask is set"
        rgb = np.stack([(r[IMAGE_KEY].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8) for r in rows])
        assert np.array_equal(rgb, item["rgb"].numpy())
        depth = np.stack([r[DEPTH_KEY].numpy() for r in rows]) / DEPTH_SCALE
        assert np.allclose(depth, item["depth"].numpy(), atol=0.5 / DEPTH_SCALE)
        record = sidecar["episodes"][episode]
        assert (record["episode_id"], record["id"]) == (demos.episodes[episode]["episode_id"], item["id"])
        assert len(record["high_idx"]) == steps + 1 and record["annotations"] == item["annotations"]


@pytest.mark.slow
def test_overwrite_replaces_an_export_and_the_cli_refuses_without_it(exported):
    demos, out, summary = exported
    args = ["export-demos", "--demos", str(demos), "--out", str(out), "--repo-id", "local/test"]
    _one_line_error(runner.invoke(app, args), "is not empty")
    info = (out / LEROBOT_INFO).read_text()
    result = runner.invoke(app, [*args, "--overwrite"])
    assert result.exit_code == 0, result.output
    assert f"{summary.episodes} episodes, {summary.frames} frames" in result.output
    assert (out / LEROBOT_INFO).read_text() == info
    assert not list(out.parent.glob(f".{out.name}.*"))
