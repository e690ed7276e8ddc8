"""Rerun replays: recordings of real episodes, read back with rerun's own reader (pyarrow only)."""

from __future__ import annotations

import json
import time

import gymnasium as gym
import numpy as np
import pytest
from rerun.chunk import RrdReader
from typer.testing import CliRunner

import vsgm_bench  # noqa: F401
from vsgm_bench.agents import make_agent
from vsgm_bench.agents.base import AgentDebug, GraphView
from vsgm_bench.cli import app
from vsgm_bench.envs.scene_builder import instance_class_names
from vsgm_bench.evaluation.low import evaluate_episode
from vsgm_bench.evaluation.runner import RunSpec, run_jobs
from vsgm_bench.replay import EpisodeRecorder, replay_file_name
from vsgm_bench.tasks.episodes import load_episodes

runner = CliRunner()

GRAPH_LABELS = {
    "prior": ["Tomato", "Fridge", "CounterTop"],
    "current": ["Tomato", "CounterTop"],
    "global": ["Tomato", "Fridge", "CounterTop", "Cabinet"],
}


class GraphAgent:
    """The expert, with a VSGM-like ``debug_state``: three graphs with attention, a map, a mask."""

    def __init__(self):
        self.expert = make_agent("expert")
        self.requirements = self.expert.requirements

    def reset(self, task):
        self.expert.reset(task)

    def act(self, obs):
        return self.expert.act(obs)

    def debug_state(self):
        graphs = {
            name: GraphView(labels, [(0, k) for k in range(1, len(labels))], list(np.linspace(1.0, 0.1, len(labels))))
            for name, labels in GRAPH_LABELS.items()
        }
        spatial_map = np.full((10, 10), -1, dtype=np.int32)
        spatial_map[4:6, 4:6] = instance_class_names().index("Fridge")
        mask = np.zeros((300, 300), dtype=bool)
        mask[100:150, 120:180] = True
        return AgentDebug(
            predicted_action="OpenObject", predicted_class="Fridge", mask=mask, graphs=graphs, spatial_map=spatial_map
        )


@pytest.fixture(scope="module")
def env():
    env = gym.make("VSGM-PickPlace-v0", split="valid_seen").unwrapped
    yield env
    env.close()


def _record(env, agent, path):
    with EpisodeRecorder(path, env.episodes[0].id) as recorder:
        return evaluate_episode(env, agent, 0, recorder=recorder)


@pytest.fixture(scope="module")
def expert_replay(env, tmp_path_factory):
    path = tmp_path_factory.mktemp("replays") / "expert.rrd"
    return path, _record(env, make_agent("expert"), path)


@pytest.fixture(scope="module")
def graph_replay(env, tmp_path_factory):
    path = tmp_path_factory.mktemp("replays") / "graphs.rrd"
    return path, _record(env, GraphAgent(), path)


def _rows(path, entity: str, column: str, store=None) -> list:
    """(step or None, value) of every row of ``entity`` that holds ``column``, in step order."""
    rows = []
    for chunk in RrdReader(path).stream(store=store):
        if chunk.entity_path != entity:
            continue
        batch = chunk.to_record_batch()
        if column not in batch.schema.names:
            continue
        steps = batch.column("step").to_pylist() if "step" in batch.schema.names else [None] * batch.num_rows
        rows.extend(zip(steps, batch.column(column).to_pylist()))
    return sorted(rows, key=lambda row: -1 if row[0] is None else row[0])


def _entities(path) -> set[str]:
    return {chunk.entity_path for chunk in RrdReader(path).stream()}


def test_expert_replay_logs_every_step(expert_replay):
    path, result = expert_replay
    assert result.success and result.steps > 5
    assert {
        "/camera/rgb",
        "/camera/depth",
        "/camera/segmentation",
        "/camera/mask",
        "/map/furniture",
        "/map/path",
        "/map/agent",
        "/log/actions",
        "/log/subgoals",
        "/language",
        "/progress/goal_conditions",
    } <= _entities(path)
    assert not any(entity.startswith("/agent/") for entity in _entities(path))
    for entity, column in (
        ("/camera/rgb", "EncodedImage:blob"),
        ("/camera/depth", "DepthImage:buffer"),
        ("/camera/segmentation", "SegmentationImage:buffer"),
    ):
        assert [step for step, _ in _rows(path, entity, column)] == list(range(result.steps + 1)), entity
    actions = [text[0] for _, text in _rows(path, "/log/actions", "TextLog:text")]
    assert len(actions) == result.steps + 1 and actions[-1].endswith("Stop")
    assert any("PickupObject: ok -> Tomato" in text for text in actions)
    progress = [value[0] for _, value in _rows(path, "/progress/goal_conditions", "Scalars:scalars")]
    assert progress[0] == 0.0 and progress[-1] == 1.0
    path_points = _rows(path, "/map/path", "LineStrips2D:strips")[-1][1][0]
    assert len(path_points) > 2


def test_segmentation_holds_named_class_ids(env, expert_replay):
    path, _ = expert_replay
    ((_, context),) = _rows(path, "/", "AnnotationContext:context")
    labels = {entry["class_id"]: entry["class_description"]["info"]["label"] for entry in context[0]}
    names = instance_class_names()
    assert [labels[i] for i in range(len(names))] == names and labels[len(names)] == "none"
    obs, _ = env.reset(options={"episode": 0})
    _, buffer = _rows(path, "/camera/segmentation", "SegmentationImage:buffer")[0]
    logged = np.array(buffer[0], dtype=np.uint8).reshape(obs["segmentation"].shape)
    expected = obs["instance_class"][obs["segmentation"]]
    assert np.array_equal(logged, np.where(expected < 0, len(names), expected))
    assert names.index("Floor") in logged


def test_expert_blueprint_has_camera_views_and_no_graph_views(expert_replay):
    path, _ = expert_replay
    views = _blueprint_views(path)
    assert {
        "RGB, action and interaction mask",
        "Depth",
        "Segmentation",
        "Top-down map and path",
        "Language",
        "Actions and subgoals",
        "Progress",
    } <= set(views)
    assert "Graph" not in views.values()


def _blueprint_views(path) -> dict[str, str]:
    """View name -> view class of the recording's blueprint."""
    reader = RrdReader(path)
    (store,) = reader.blueprints()
    views = {}
    for chunk in reader.stream(store=store):
        batch = chunk.to_record_batch()
        if "ViewBlueprint:display_name" in batch.schema.names:
            name = batch.column("ViewBlueprint:display_name").to_pylist()[0]
            views[name[0] if isinstance(name, list) else name] = batch.column(
                "ViewBlueprint:class_identifier"
            ).to_pylist()[0][0]
    return views


def test_agent_graphs_map_and_mask_are_logged(graph_replay):
    path, result = graph_replay
    for name, labels in GRAPH_LABELS.items():
        nodes = _rows(path, f"/agent/graphs/{name}", "GraphNodes:labels")
        assert len(nodes) == result.steps + 1 and nodes[0][1] == labels
        edges = _rows(path, f"/agent/graphs/{name}", "GraphEdges:edges")[0][1]
        assert [(e["first"], e["second"]) for e in edges] == [("0", str(k)) for k in range(1, len(labels))]
        radii = _rows(path, f"/agent/graphs/{name}", "GraphNodes:radii")[0][1]
        assert radii[0] > radii[-1]
        bars = _rows(path, f"/agent/attention/{name}", "BarChart:values")
        assert len(bars) == result.steps + 1
    spatial = _rows(path, "/agent/spatial_map", "SegmentationImage:buffer")[0][1][0]
    assert sorted(set(spatial)) == [instance_class_names().index("Fridge"), len(instance_class_names())]
    masks = _rows(path, "/camera/mask", "SegmentationImage:buffer")
    assert len(masks) == result.steps + 1 and sum(masks[0][1][0]) == 50 * 60
    assert "[GotoLocation] MoveAhead Fridge: ok" in _rows(path, "/log/actions", "TextLog:text")[0][1][0]
    views = _blueprint_views(path)
    assert [views[f"Semantic {name} graph"] for name in ("prior", "current", "global")] == ["Graph"] * 3
    assert views["Attention per node"] == "BarChart" and views["Spatial semantic map"] == "2D"


def test_run_writes_one_replay_per_evaluation(tmp_path):
    result = runner.invoke(
        app,
        [
            "run",
            "--tasks",
            "VSGM-PickPlace-v0",
            "--episodes",
            "1",
            "--annotations",
            "2",
            "--out",
            str(tmp_path / "run"),
            "--replay",
            str(tmp_path / "replays"),
        ],
    )
    assert result.exit_code == 0, result.output
    first, second = sorted((tmp_path / "replays").iterdir())
    assert first.name == "valid_seen__pick_and_place_simple-Tomato-None-Fridge-13__0__repeat0.rrd"
    assert second.name == "valid_seen__pick_and_place_simple-Tomato-None-Fridge-13__0__repeat1.rrd"
    assert RrdReader(first).recordings()[0].recording_id == "valid_seen/pick_and_place_simple-Tomato-None-Fridge-13/0"
    languages = [_rows(path, "/language", "TextDocument:text")[0][1] for path in (first, second)]
    goals = [a.goal for a in load_episodes("valid_seen")[0].annotations[:2]]
    assert all(f"**Goal:** {goal}" in str(text) for goal, text in zip(goals, languages))
    rows = json.loads((tmp_path / "run" / "results.json").read_text())["episodes"]
    assert [row["repeat_idx"] for row in rows] == [0, 1]


def test_replay_file_names_are_filesystem_safe():
    assert (
        replay_file_name("valid_seen/look_at_obj_in_light-Book-None-DeskLamp-301/0")
        == "valid_seen__look_at_obj_in_light-Book-None-DeskLamp-301__0__repeat0.rrd"
    )
    assert replay_file_name("a b:c/1", 2) == "a_b_c__1__repeat2.rrd"


@pytest.mark.slow
def test_workers_record_replays(tmp_path):
    jobs = RunSpec(
        agent="expert",
        split="valid_seen",
        tasks=("pick_and_place_simple", "look_at_obj_in_light"),
        episodes_per_type=1,
        replay=str(tmp_path),
        annotations=1,
    ).jobs()
    results = run_jobs(jobs, workers=2)
    for result, _ in results:
        replay = tmp_path / replay_file_name(result.episode_name, result.repeat_idx)
        steps = [step for step, _ in _rows(replay, "/camera/rgb", "EncodedImage:blob")]
        assert steps == list(range(result.steps + 1))


def test_screenshot_renders_the_views(expert_replay, tmp_path):
    from PIL import Image

    path, _ = expert_replay
    png = tmp_path / "replay.png"
    start = time.monotonic()
    result = runner.invoke(
        app, ["replay", str(path), "--screenshot", str(png), "--step", "3", "--window-size", "1200x700"]
    )
    elapsed = time.monotonic() - start
    assert result.exit_code == 0, result.output
    image = np.asarray(Image.open(png).convert("RGB"))
    assert image.shape == (700, 1200, 3)
    top_left_view = image[60:330, 0:300]
    assert top_left_view.std() > 20, "the RGB view is blank"
    assert elapsed < 60


@pytest.mark.parametrize(
    "name, content, message",
    [
        ("missing.rrd", None, "does not exist"),
        ("garbage.rrd", b"not a recording", "is not a readable Rerun recording"),
        ("episode.txt", b"", "is not a Rerun recording (.rrd)"),
    ],
)
def test_replay_rejects_bad_files_in_one_line(tmp_path, name, content, message):
    path = tmp_path / name
    if content is not None:
        path.write_bytes(content)
    result = runner.invoke(app, ["replay", str(path), "--screenshot", str(tmp_path / "x.png")])
    assert result.exit_code == 2 and message in result.output and "Traceback" not in result.output
    assert len(result.output.strip().splitlines()) == 1
