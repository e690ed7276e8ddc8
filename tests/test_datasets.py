"""Expert demo datasets: the folder layout, ``DemoDataset``, resuming (also after ``kill -9``) and
``vsgm-bench generate``'s one-line errors. Small frames and the shortest listed episodes keep it fast."""

from __future__ import annotations

import fcntl
import json
import os
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from vsgm_bench.cli import app
from vsgm_bench.data import demos as datasets
from vsgm_bench.data.demos import DemoSettings, DemoSummary, generate_demos
from vsgm_bench.envs.catalog import STATE_FLAGS
from vsgm_bench.envs.scene_builder import MAX_INSTANCES
from vsgm_bench.tasks.definitions import TASK_TYPES
from vsgm_bench.tasks.demos import FRAME_KEYS, INDEX_NAME, DemoDataset
from vsgm_bench.tasks.episodes import load_episodes, select_episodes

SPLIT = "valid_seen"
SIZE = 64
runner = CliRunner()


def _shortest_types(count: int) -> list[str]:
    """The task types whose first listed episode (what ``per_type=1`` records) is shortest."""
    episodes = load_episodes(SPLIT)
    first = {name: select_episodes(SPLIT, [name], 1)[0] for name in TASK_TYPES}
    return sorted(first, key=lambda name: len(episodes[first[name]].expert_actions))[:count]


def _generate(folder: Path, types: list[str]) -> DemoSummary:
    return generate_demos(SPLIT, folder, types, 1, progress=False, width=SIZE, height=SIZE)


def _file_state(folder: Path) -> dict[str, tuple[bytes, int]]:
    return {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(folder.glob("traj_*.h5"))}


@pytest.fixture(scope="module")
def types() -> list[str]:
    return _shortest_types(3)


@pytest.fixture(scope="module")
def demos(tmp_path_factory, types) -> tuple[Path, DemoSummary]:
    folder = tmp_path_factory.mktemp("demos")
    return folder, _generate(folder, types)


@pytest.fixture(scope="module")
def index(demos) -> dict:
    return json.loads((demos[0] / INDEX_NAME).read_text())


def test_summary_counts_what_was_recorded(demos, types):
    folder, summary = demos
    episodes = load_episodes(SPLIT)
    chosen = [select_episodes(SPLIT, [name], 1)[0] for name in types]
    assert (summary.selected, summary.recorded, summary.skipped, summary.trajectories) == (3, 3, 0, 3)
    assert summary.frames == sum(len(episodes[i].expert_actions) + 1 for i in chosen)
    assert summary.unsolved == ()
    assert summary.bytes == sum(p.stat().st_size for p in folder.iterdir())
    assert "3 trajectories recorded" in summary.describe()


def test_index_has_maniskill_keys_plan_and_language(demos, index, types):
    folder, _ = demos
    assert index["env_info"] == {
        "env_id": "VSGM-Mixed-v0",
        "env_kwargs": {"split": SPLIT, "width": SIZE, "height": SIZE},
        "max_episode_steps": index["env_info"]["max_episode_steps"],
    }
    assert index["env_info"]["max_episode_steps"] > 0
    assert index["source_type"] == "motionplanning" and index["format"]["compression"] == "gzip"
    episodes = load_episodes(SPLIT)
    assert [e["episode_id"] for e in index["episodes"]] == sorted(select_episodes(SPLIT, types, 1))
    for entry in index["episodes"]:
        listed = episodes[entry["episode_id"]]
        assert entry["reset_kwargs"] == {"seed": 0, "options": {"episode": entry["episode_id"]}}
        assert entry["control_mode"] == "alfred_action_mask"
        assert entry["elapsed_steps"] == len(listed.expert_actions) == len(entry["plan"]["low_actions"])
        assert entry["file"] == f"traj_{entry['episode_id']}.h5" and (folder / entry["file"]).is_file()
        assert entry["success"] and entry["task_type"] in types and entry["id"] == listed.id
        assert entry["goal"] == listed.goal and entry["instructions"] == list(listed.instructions)
        assert [s["high_idx"] for s in entry["plan"]["high_pddl"]] == list(range(len(listed.subgoals)))
        assert [a["action_id"] for a in entry["plan"]["low_actions"]] == [a for a, _, _ in listed.expert_actions]
        assert [index["action_names"][a["action_id"]] for a in entry["plan"]["low_actions"]] == [
            a["action"] for a in entry["plan"]["low_actions"]
        ]


def test_h5_holds_every_frame_key_and_step_array_gzipped(demos, index):
    folder, _ = demos
    for entry in index["episodes"]:
        steps = entry["elapsed_steps"]
        with h5py.File(folder / entry["file"], "r") as file:
            group = file[f"traj_{entry['episode_id']}"]
            assert json.loads(group.attrs["episode"]) == entry
            for key in FRAME_KEYS:
                assert group[f"obs/{key}"].shape[0] == steps + 1, key
            assert group["obs/rgb"].shape == (steps + 1, SIZE, SIZE, 3) and group["obs/rgb"].dtype == np.uint8
            assert group["obs/depth"].dtype == np.uint16
            state = group["obs/instance_state"]
            assert state.shape == (steps + 1, MAX_INSTANCES, len(STATE_FLAGS)) and state.dtype == np.float32
            held, flags = group["obs/held"][()], state[()]
            picked = flags[np.arange(steps + 1), held, STATE_FLAGS.index("isPickedUp")]
            assert (held > 0).any() and np.all(picked[held > 0] == 1.0)
            assert group["actions/action"].shape == (steps,) and group["actions/mask"].shape == (steps, SIZE, SIZE)
            assert group["actions/mask"].dtype == bool and group["actions/mask"][()].any()
            for name in ("plan/high_idx", "plan/target_class", "success", "info/goal_conditions"):
                assert group[name].shape[0] == steps, name
            assert group["success"][-1] and not group["success"][0]
            datasets_in_file = _datasets(group)
            assert datasets_in_file and all(d.compression == "gzip" for d in datasets_in_file)


def _datasets(group: h5py.Group) -> list[h5py.Dataset]:
    """Every dataset under an HDF5 group."""
    found = []
    group.visititems(lambda _, obj: found.append(obj) if isinstance(obj, h5py.Dataset) else None)
    return found


def test_dataset_items_for_the_feature_cache(demos, index):
    folder, _ = demos
    expected = {
        "rgb": (torch.uint8, (SIZE, SIZE, 3)),
        "depth": (torch.float32, (SIZE, SIZE)),
        "segmentation": (torch.int32, (SIZE, SIZE)),
        "instance_class": (torch.int32, (MAX_INSTANCES,)),
        "instance_state": (torch.float32, (MAX_INSTANCES, len(STATE_FLAGS))),
        "camera_pose": (torch.float32, (4, 4)),
        "camera_intrinsics": (torch.float32, (3, 3)),
        "agent_pose": (torch.float32, (4,)),
    }
    dataset = DemoDataset(folder, obs_keys=tuple(expected), masks=False)
    assert len(dataset) == 3
    item = dataset[0]
    steps = index["episodes"][0]["elapsed_steps"]
    assert set(expected) <= set(item) and "masks" not in item
    for key, (dtype, shape) in expected.items():
        assert item[key].dtype == dtype and tuple(item[key].shape) == (steps + 1, *shape), key
    for key in ("actions", "high_idx", "target_class"):
        assert item[key].dtype == torch.int64 and tuple(item[key].shape) == (steps,)
    assert item["success"].dtype == torch.bool and bool(item["success"][-1])
    dataset.close()
    with_masks = DemoDataset(folder, task_types=[index["episodes"][1]["task_type"]])
    assert len(with_masks) == 1 and tuple(with_masks[0]["masks"].shape) == (
        index["episodes"][1]["elapsed_steps"],
        SIZE,
        SIZE,
    )
    with_masks.close()


def test_first_frame_round_trips_and_reset_kwargs_restart_the_episode(demos, index):
    """Depth comes back in metres exactly, and every stored channel equals a fresh reset's."""
    folder, _ = demos
    entry = index["episodes"][0]
    env = datasets._make_env(DemoSettings(SPLIT, SIZE, SIZE))
    try:
        obs, _ = env.reset(**entry["reset_kwargs"])
    finally:
        env.close()
    item = DemoDataset(folder, obs_keys=FRAME_KEYS, masks=False)[0]
    assert obs["depth"].dtype == np.float32 and obs["depth"].max() > 0.5
    for key in FRAME_KEYS:
        assert np.array_equal(item[key][0].numpy(), np.asarray(obs[key])), key


def test_steps_match_the_stored_actions(demos, index):
    folder, _ = demos
    dataset = DemoDataset(folder)
    steps = list(dataset.steps())
    assert len(steps) == sum(e["elapsed_steps"] for e in index["episodes"])
    for i, entry in enumerate(index["episodes"]):
        mine = [s for s in steps if s["trajectory"] == i]
        low = entry["plan"]["low_actions"]
        assert [s["action"] for s in mine] == dataset[i]["actions"].tolist() == [a["action_id"] for a in low]
        assert [s["action_name"] for s in mine] == [a["action"] for a in low]
        assert [s["target_class_name"] for s in mine] == [a["target_class"] for a in low]
        assert [s["high_idx"] for s in mine] == [a["high_idx"] for a in low]
        assert mine[-1]["success"] and mine[0]["instruction"] == entry["instructions"][0]
    dataset.close()


def test_unknown_observation_keys_are_refused(demos):
    with pytest.raises(ValueError, match="unknown observation keys.*'bogus'"):
        DemoDataset(demos[0], obs_keys=("rgb", "bogus"))


def test_rerun_into_a_finished_folder_records_nothing(demos, types):
    folder, _ = demos
    before, index_before = _file_state(folder), (folder / INDEX_NAME).read_text()
    summary = _generate(folder, types)
    assert (summary.recorded, summary.skipped, summary.frames, summary.trajectories) == (0, 3, 0, 3)
    assert _file_state(folder) == before and (folder / INDEX_NAME).read_text() == index_before


def test_kill_9_mid_trajectory_then_resume_gives_the_uninterrupted_files(demos, types, tmp_path, kill_9):
    reference, _ = demos
    folder = tmp_path / "killed"
    code = (
        "from vsgm_bench.core.runtime import configure_threads; configure_threads(); "
        "from vsgm_bench.data.demos import generate_demos; "
        f"generate_demos({SPLIT!r}, {str(folder)!r}, {types!r}, 1, progress=False, width={SIZE}, height={SIZE})"
    )
    kill_9(
        code,
        lambda: bool(list(folder.glob("traj_*.h5")) and list(folder.glob(".traj_*.tmp"))),
        "a trajectory file mid-write",
    )
    done = sorted(p.name for p in folder.glob("traj_*.h5"))
    assert 1 <= len(done) < 3 and list(folder.glob(".traj_*.tmp"))
    partial = json.loads((folder / INDEX_NAME).read_text())
    assert set(e["file"] for e in partial["episodes"]) <= set(done)

    summary = _generate(folder, types)
    assert (summary.recorded, summary.skipped, summary.trajectories) == (3 - len(done), len(done), 3)
    assert not [p for p in folder.iterdir() if p.name.endswith(".tmp")]
    index = json.loads((folder / INDEX_NAME).read_text())
    assert [e["episode_id"] for e in index["episodes"]] == sorted(select_episodes(SPLIT, types, 1))
    for entry in index["episodes"]:
        with h5py.File(folder / entry["file"], "r") as file:
            group = file[f"traj_{entry['episode_id']}"]
            assert group["obs/rgb"][()].shape[0] == entry["elapsed_steps"] + 1
        assert (folder / entry["file"]).read_bytes() == (reference / entry["file"]).read_bytes(), entry["file"]
    assert sorted(p.name for p in folder.iterdir()) == sorted(p.name for p in reference.iterdir())
    assert (folder / INDEX_NAME).read_text() == (reference / INDEX_NAME).read_text()


# ---------------------------------------------------------------------------- the command line
def _generate_args(folder: Path, *extra: str) -> list[str]:
    return [
        "generate",
        "--split",
        SPLIT,
        "--out",
        str(folder),
        "--per-type",
        "1",
        "--width",
        str(SIZE),
        "--height",
        str(SIZE),
        *extra,
    ]


def _one_line_error(result, text: str) -> None:
    assert result.exit_code == 2, result.output
    assert text in result.output and "Traceback" not in result.output
    assert len(result.output.strip().splitlines()) == 1, result.output


def test_cli_resumes_a_finished_folder_by_env_ids(demos, types):
    folder, _ = demos
    args = [a for name in types for a in ("--tasks", TASK_TYPES[name].env_id)]
    result = runner.invoke(app, _generate_args(folder, *args))
    assert result.exit_code == 0, result.output
    assert "0 trajectories recorded, 3 already there" in result.output and "warning" not in result.output


def test_cli_warns_about_unsolved_episodes_and_exits_0(monkeypatch, tmp_path):
    summary = DemoSummary(str(tmp_path), 2, 2, 0, 30, 2, 1000, 1.0, ("valid_seen-0042",))
    monkeypatch.setattr(datasets, "generate_demos", lambda *args, **kwargs: summary)
    result = runner.invoke(app, _generate_args(tmp_path, "--tasks", "all"))
    assert result.exit_code == 0, result.output
    warnings = [line for line in result.output.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and "valid_seen-0042" in warnings[0]


def test_per_type_caps_each_named_type_over_the_plain_cap(monkeypatch, tmp_path):
    """``--per-type 1 --per-type pick_and_place_simple=3`` (the second round's "100 pick & place, 15 of
    each other type"), and a capped type beside an uncapped one in ``select_episodes``."""
    calls = []
    summary = DemoSummary(str(tmp_path), 0, 0, 0, 0, 0, 0, 0.0, ())
    monkeypatch.setattr(datasets, "generate_demos", lambda *args, **kwargs: calls.append(args) or summary)
    pick, look = "pick_and_place_simple", "look_at_obj_in_light"
    tasks = ["--tasks", pick, "--tasks", TASK_TYPES[look].env_id]
    result = runner.invoke(app, _generate_args(tmp_path, *tasks, "--per-type", f"{TASK_TYPES[pick].env_id}=3"))
    assert result.exit_code == 0, result.output
    assert calls[-1][3] == {pick: 3, look: 1}
    result = runner.invoke(
        app, ["generate", "--split", SPLIT, "--out", str(tmp_path), "--per-type", f"{look}=2", *tasks]
    )
    assert result.exit_code == 0 and calls[-1][3] == {look: 2}, "a type not named keeps all its episodes"
    result = runner.invoke(app, _generate_args(tmp_path, *tasks, "--per-type", "all=4"))
    assert result.exit_code == 0 and calls[-1][3] == {pick: 4, look: 4}
    every_pick = select_episodes(SPLIT, [pick])
    assert select_episodes(SPLIT, [pick, look], {look: 2}) == every_pick + select_episodes(SPLIT, [look], 2)
    _one_line_error(runner.invoke(app, _generate_args(tmp_path, "--per-type", "0")), "--per-type '0': give N or")
    _one_line_error(runner.invoke(app, _generate_args(tmp_path, "--per-type", "juggle=2")), "unknown task 'juggle'")
    _one_line_error(
        runner.invoke(app, _generate_args(tmp_path, "--tasks", pick, "--per-type", f"{look}=2")),
        f"{look} is not one of the --tasks",
    )


def test_cli_bad_split_task_compression_and_out(tmp_path):
    _one_line_error(
        runner.invoke(app, ["generate", "--split", "validation", "--out", str(tmp_path)]), "unknown split 'validation'"
    )
    _one_line_error(runner.invoke(app, _generate_args(tmp_path, "--tasks", "juggle")), "unknown task 'juggle'")
    _one_line_error(runner.invoke(app, _generate_args(tmp_path, "--compression", "zstd")), "unknown compression 'zstd'")
    blocked = tmp_path / "file"
    blocked.write_text("")
    _one_line_error(runner.invoke(app, _generate_args(blocked / "sub")), "cannot write to")
    assert not list(tmp_path.glob("traj_*.h5"))


def test_cli_refuses_a_locked_folder_and_other_settings(demos, types):
    folder, _ = demos
    before = _file_state(folder)
    fd = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        _one_line_error(runner.invoke(app, _generate_args(folder, "--tasks", types[0])), "another vsgm-bench generate")
    finally:
        os.close(fd)
    result = runner.invoke(app, _generate_args(folder, "--tasks", types[0], "--width", "32"))
    _one_line_error(result, "holds demos recorded with")
    assert _file_state(folder) == before
