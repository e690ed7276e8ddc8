"""End to end on real data: expert demos from ``generate_demos`` -> the feature cache -> behaviour
cloning of each learned agent -> a reloaded checkpoint acting in the household env, and
``vsgm-bench train``'s errors. Small frames and one short trajectory keep it fast."""

from __future__ import annotations

import json
import shutil

import gymnasium as gym
import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from vsgm_bench.agents import make_agent
from vsgm_bench.agents.base import LEARNED_AGENTS, AgentTask
from vsgm_bench.agents.features import CACHE_SETTINGS, TrajectoryFeatures, build_feature_cache
from vsgm_bench.agents.training import TrainConfig, train_from_demos
from vsgm_bench.cli import app
from vsgm_bench.data.demos import generate_demos
from vsgm_bench.envs.actions import Action

SIZE = 64
TASK = "pick_and_place_simple"


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    """The train split's first three pick & place demos (45 steps), 64x64; they also serve as the
    validation set."""
    root = tmp_path_factory.mktemp("demos")
    generate_demos("train", root / "train", [TASK], 3, progress=False, width=SIZE, height=SIZE)
    return root


@pytest.fixture(scope="module")
def env():
    env = gym.make("VSGM-PickPlace-v0", split="valid_seen", width=SIZE, height=SIZE).unwrapped
    yield env
    env.close()


@pytest.fixture(scope="module")
def trained(demos, tmp_path_factory):
    """Each learned agent trained for a few epochs; agent name -> (run folder, final state)."""
    runs = {}
    for agent in LEARNED_AGENTS:
        out = tmp_path_factory.mktemp(f"run_{agent}")
        config = TrainConfig.load(agent, epochs=4, lr=3e-3)
        runs[agent] = (
            out,
            train_from_demos(config, demos / "train", demos / "train", out, demos / "cache", progress=False),
        )
    return runs


def test_feature_cache_matches_the_demos(demos):
    paths = build_feature_cache(demos / "train", demos / "cache_check", progress=False)
    index = json.loads((demos / "train" / "trajectories.json").read_text())
    assert len(paths) == len(index["episodes"])
    features = TrajectoryFeatures.load(paths[0])
    steps = index["episodes"][0]["elapsed_steps"]
    assert features.frames.shape[0] == steps + 1 and features.frames.shape[1] == 1280
    assert features.actions[-1] == Action.Stop
    assert features.actions[:-1].tolist() == [a["action_id"] for a in index["episodes"][0]["plan"]["low_actions"]]
    assert all(len(features.graphs[name].nodes) == steps + 1 for name in ("current", "global", "map"))
    assert features.graphs["current"].rows.shape[1] == 1687
    assert json.loads((demos / "cache_check" / CACHE_SETTINGS).read_text())["map_size"] == 10
    before = paths[0].stat().st_mtime_ns
    build_feature_cache(demos / "train", demos / "cache_check", progress=False)
    assert paths[0].stat().st_mtime_ns == before, "a cached trajectory is featurized again"


@pytest.mark.parametrize("agent", LEARNED_AGENTS)
def test_training_lowers_the_loss_and_the_checkpoint_acts(agent, trained, env):
    out, state = trained[agent]
    history = state["history"]
    assert len(history) == 4 and history[-1]["train_loss"] < history[0]["train_loss"]
    assert all(np.isfinite(h["valid_loss"]) for h in history)
    checkpoint = torch.load(out / "best.pt", weights_only=False)
    assert checkpoint["agent"] == agent and "versions" in checkpoint
    policy_agent = make_agent(agent, checkpoint=str(out / "best.pt"))
    obs, _ = env.reset(seed=0, options={"episode": 0})
    policy_agent.reset(AgentTask(obs["goal"], tuple(obs["instructions"])))
    for _ in range(3):
        action = policy_agent.act(obs)
        assert 0 <= action["action"] < len(Action)
        if Action(action["action"]) == Action.Stop:
            break
        obs, *_ = env.step(action)
    debug = policy_agent.debug_state()
    assert debug.predicted_action in Action.__members__
    if agent == "vsgm":
        assert set(debug.graphs) == {"prior", "current", "global", "map"}
        assert debug.spatial_map.shape == (10, 10)
        for graph in debug.graphs.values():
            assert len(graph.attention) == len(graph.labels)


def test_following_the_expert_moves_the_memory_and_the_decoder(trained, env):
    out, _ = trained["vsgm"]
    agent = make_agent("vsgm", checkpoint=str(out / "best.pt"))
    obs, _ = env.reset(seed=0, options={"episode": 0})
    agent.reset(AgentTask(obs["goal"], tuple(obs["instructions"])))
    fresh = [t.clone() for t in agent.state.lstm["instr"]]
    agent.follow(obs, env.expert_action(0))
    assert agent.prev_action == env.episode.expert_actions[0][0]
    assert agent.memory.global_graph.step == 1
    assert not torch.equal(fresh[0], agent.state.lstm["instr"][0])


def test_exported_checkpoint_is_small_and_acts_like_the_original(trained, env, tmp_path):
    out, _ = trained["vsgm"]
    runner = CliRunner()
    result = runner.invoke(app, ["export", str(out / "best.pt"), "--agent", "vsgm", "--out", str(tmp_path / "vsgm.pt")])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "vsgm.pt").stat().st_size < 0.4 * (out / "best.pt").stat().st_size
    obs, _ = env.reset(seed=0, options={"episode": 1})
    task = AgentTask(obs["goal"], tuple(obs["instructions"]))
    original, exported = (
        make_agent("vsgm", checkpoint=str(out / "best.pt")),
        make_agent("vsgm", checkpoint=str(tmp_path / "vsgm.pt")),
    )
    original.reset(task)
    exported.reset(task)
    assert original.act(obs)["action"] == exported.act(obs)["action"]
    assert original.debug_state().predicted_class == exported.debug_state().predicted_class
    result = runner.invoke(app, ["export", str(out / "best.pt"), "--agent", "moca", "--out", str(tmp_path / "m.pt")])
    assert result.exit_code != 0 and "not 'moca'" in result.output


def test_vsgm_without_a_checkpoint_acts_with_the_shipped_one(env):
    agent = make_agent("vsgm")
    assert set(agent.config.graphs) == {"prior", "current", "global", "map"}
    obs, _ = env.reset(seed=0, options={"episode": 0})
    agent.reset(AgentTask(obs["goal"], tuple(obs["instructions"])))
    assert 0 <= agent.act(obs)["action"] < len(Action)
    assert agent.debug_state().spatial_map.shape == (10, 10)


def test_train_cli_rejects_bad_input_in_one_line(demos, tmp_path):
    runner = CliRunner()
    cases = [
        (["--agent", "nope", "--data", str(demos / "train")], "unknown learned agent"),
        (["--agent", "moca", "--data", str(tmp_path)], "not a demo folder"),
        (["--agent", "moca", "--data", str(demos / "train"), "--config", "seq2seq"], "trains agent 'seq2seq'"),
        (["--agent", "moca", "--data", str(demos / "train"), "--annotations", "0"], "annotations must be at least 1"),
        (["--agent", "moca", "--data", str(demos / "train"), "--annotations", "two"], "not 'two'"),
        (["--agent", "moca", "--data", str(demos / "train"), "--batching", "sorted"], "unknown batching 'sorted'"),
    ]
    for args, message in cases:
        result = runner.invoke(app, ["train", *args, "--out", str(tmp_path / "run")])
        assert result.exit_code != 0 and message in result.output, result.output
        assert "Traceback" not in result.output


def test_training_reads_cached_trajectories_only_and_checks_the_uncached_files(demos, tmp_path):
    """The campaign's order at scale (docs/AGENTS.md): record, cache, delete the trajectory files; a
    later `train` trains from the cache alone and checks only the files it has not cached."""
    data, cache = tmp_path / "train", tmp_path / "cache"
    shutil.copytree(demos / "train", data, ignore=shutil.ignore_patterns("features"))
    config = TrainConfig.load("seq2seq", epochs=1)
    first = train_from_demos(config, data, None, tmp_path / "first", cache, progress=False)
    episodes = json.loads((data / "trajectories.json").read_text())["episodes"]
    for entry in episodes:
        (data / entry["file"]).unlink(missing_ok=True)
    again = train_from_demos(config, data, None, tmp_path / "again", cache, progress=False)
    assert again["history"][0]["train_loss"] == first["history"][0]["train_loss"]
    (cache / "train" / f"traj_{episodes[1]['episode_id']}.pt").unlink()
    with pytest.raises(ValueError, match=str(data / episodes[1]["file"])):
        train_from_demos(config, data, None, tmp_path / "third", cache, progress=False)


def test_training_on_every_annotation_trains_each_as_its_own_sample(demos, tmp_path):
    """``--annotations all``: ALFRED's training, each trajectory once per annotation (the cached frames
    shared), so an epoch trains on every annotation's frames (the default, the first only)."""
    index = json.loads((demos / "train" / "trajectories.json").read_text())
    frames = [entry["elapsed_steps"] + 1 for entry in index["episodes"]]
    counts = [len(entry["annotations"]) for entry in index["episodes"]]
    assert min(counts) == 3
    args = ["train", "--agent", "moca", "--data", str(demos / "train"), "--cache", str(demos / "cache")]
    result = CliRunner().invoke(app, [*args, "--out", str(tmp_path), "--epochs", "1", "--annotations", "all"])
    assert result.exit_code == 0, result.output
    assert json.loads((tmp_path / "history.json").read_text())[0]["frames"] == sum(
        f * c for f, c in zip(frames, counts)
    )
    assert torch.load(tmp_path / "last.pt", weights_only=False)["train_config"]["annotations"] is None
