"""Table 2's • rows (issue 34, item 1): each new training config trains one step on a recorded demo
through the feature cache, with the • stream as the frame input (and the SLAM map for its row), and
the checkpoint acts on the demo's own observations."""

from __future__ import annotations

import json

import pytest
import torch

from vsgm_bench.agents import make_agent
from vsgm_bench.agents.base import AgentTask
from vsgm_bench.agents.features import CACHE_SETTINGS, TrajectoryFeatures
from vsgm_bench.agents.memory.occupancy_map import OCCUPANCY_CHANNELS
from vsgm_bench.agents.perception import class_vocabulary, perception_source
from vsgm_bench.agents.perception.frame_stream import stream_channels
from vsgm_bench.agents.training import TrainConfig, train_from_demos
from vsgm_bench.envs.actions import Action
from vsgm_bench.tasks.demos import DemoDataset

SEG_CONFIGS = ("moca_seg", "oracle_sg_seg", "sg_sgg_seg", "vsgm_sgg_seg", "sg_sgg_slam_seg")


@pytest.mark.parametrize("name", SEG_CONFIGS)
def test_a_bullet_config_trains_a_step_on_the_stream_and_acts(name, recorded_demos, tmp_path):
    config = TrainConfig.load(name, epochs=1)
    settings = config.feature_settings()
    assert settings.frame_input == "seg_depth"
    cache = tmp_path / settings.cache_name
    state = train_from_demos(config, recorded_demos, None, tmp_path / "run", cache, progress=False)
    assert len(state["history"]) == 1 and torch.isfinite(torch.tensor(state["history"][0]["train_loss"]))
    assert json.loads((cache / recorded_demos.name / CACHE_SETTINGS).read_text()) == settings.to_dict()
    features = TrajectoryFeatures.load(next((cache / recorded_demos.name).glob("traj_*.pt")))
    assert features.frames.shape[1] == stream_channels(len(class_vocabulary())), "the stream, not the RGB map"
    map_features = features.graphs["map"].rows.shape[1]
    slam = settings.spatial_map == "occupancy"
    assert map_features == (len(OCCUPANCY_CHANNELS) if slam else len(class_vocabulary())) + 2
    agent = make_agent(config.agent, checkpoint=str(tmp_path / "run" / "best.pt"))
    assert agent.memory.settings == settings
    dataset = DemoDataset(recorded_demos, obs_keys=sorted(perception_source(settings.perception).channels), masks=False)
    item = dataset[0]
    agent.reset(AgentTask(item["goal"], tuple(item["instructions"])))
    obs = {key: item[key][0].numpy() for key in perception_source(settings.perception).channels}
    action = agent.act(obs)
    dataset.close()
    assert 0 <= action["action"] < len(Action)
    assert (agent.debug_state().spatial_map is None) == (slam or "map" not in config.policy.get("graphs", ()))
