"""Tracks (oracle / rgbd / rgb) and perception as a switch: the rgbd env has no privileged channel,
an agent that needs more than its track gives is refused before any episode, the learned agents'
interaction masks in the rgbd track come from the instance predictor, the oracle's scene graph is
the one the shared builder makes of its instances, and results, tables and replays name the track."""

from __future__ import annotations

import json
import sys
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from rerun.chunk import RrdReader
from typer.testing import CliRunner

import vsgm_bench  # noqa: F401  (registers the envs)
from vsgm_bench.agents import make_agent
from vsgm_bench.agents.base import AgentRequirements, Track, check_track
from vsgm_bench.agents.features import AgentMemory, FeatureSettings
from vsgm_bench.agents.learned import agent_checkpoint
from vsgm_bench.agents.perception import (
    VISUAL_DIM,
    Backbone,
    Instances,
    OraclePerception,
    SGGPerception,
    back_project,
    class_vocabulary,
    pool_in_masks,
    spatial_relations,
)
from vsgm_bench.agents.perception.classes import container_classes
from vsgm_bench.agents.perception.scene_graph import RELATION_POINTS
from vsgm_bench.agents.policy import PolicyOutput
from vsgm_bench.cli import app
from vsgm_bench.envs.actions import Action
from vsgm_bench.envs.catalog import STATE_FLAGS
from vsgm_bench.envs.household import MIN_VISIBLE_PIXELS, PRIVILEGED_CHANNELS
from vsgm_bench.evaluation.low import evaluate_episode
from vsgm_bench.evaluation.runner import RunSpec, run_jobs
from vsgm_bench.replay import EpisodeRecorder
from vsgm_bench.results import results_markdown, run_label, summarise

runner = CliRunner()

SIDE = 96
"""Head-camera side of the task envs here (small frames keep the tests fast)."""

# ---------------------------------------------------------------------------------------------- the rgbd env


def test_tracks_channels_are_their_envs_observation_spaces():
    assert PRIVILEGED_CHANNELS <= Track.ORACLE.channels
    assert Track.RGBD.channels == Track.ORACLE.channels - PRIVILEGED_CHANNELS
    assert Track.RGB.channels == {"rgb"}
    assert {"depth", "camera_intrinsics", "camera_pose", "agent_pose", "held"} <= Track.RGBD.channels


@pytest.fixture(scope="module")
def rgbd_pick_place():
    env = gym.make("VSGM-PickPlace-v0", split="valid_seen", obs_mode="rgbd", width=SIDE, height=SIDE).unwrapped
    yield env
    env.close()


def test_rgbd_env_has_no_privileged_channel_and_passes_the_env_checker(rgbd_pick_place):
    env = rgbd_pick_place.household  # the world env under the task env (one env build for the module)
    assert set(env.observation_space.spaces) == Track.RGBD.channels
    obs, _ = env.reset(seed=1)
    assert set(obs) == Track.RGBD.channels and not PRIVILEGED_CHANNELS & set(obs)
    assert obs["depth"].shape == (SIDE, SIDE) and env.observation_space.contains(obs)
    obs, _, _, _, info = env.step({"action": int(Action.LookDown), "mask": np.zeros((SIDE, SIDE), bool)})
    assert info["last_action_success"] and env.observation_space.contains(obs)
    assert not PRIVILEGED_CHANNELS & set(obs)
    check_env(env)


def test_task_env_passes_the_obs_mode_through(rgbd_pick_place):
    obs, _ = rgbd_pick_place.reset(options={"episode": 0})
    assert set(obs) == Track.RGBD.channels | {"goal", "instructions"}
    assert set(rgbd_pick_place.observation_space.spaces) == set(obs)


# ---------------------------------------------------------------------------------------------- refusals


def _run_args(tmp_path, *extra: str) -> list[str]:
    return [
        "run",
        "--tasks",
        "VSGM-PickPlace-v0",
        "--episodes",
        "1",
        "--annotations",
        "1",
        "--out",
        str(tmp_path / "run"),
        *extra,
    ]


def test_the_expert_is_refused_outside_the_oracle_track(tmp_path):
    result = runner.invoke(app, _run_args(tmp_path, "--agent", "expert", "--track", "rgbd"))
    assert result.exit_code == 2 and "privileged" in result.output and "oracle track only" in result.output
    assert "Traceback" not in result.output and not (tmp_path / "run" / "run.json").exists(), "before any episode"
    jobs = RunSpec(
        agent="expert",
        split="valid_seen",
        tasks=("pick_and_place_simple",),
        episodes_per_type=1,
        annotations=1,
        track="rgbd",
    ).jobs()
    with pytest.raises(ValueError, match="privileged"):
        run_jobs(jobs)  # the runner refuses it too, before its env is built


def test_an_oracle_perception_agent_is_refused_in_the_rgbd_track(tmp_path):
    result = runner.invoke(app, _run_args(tmp_path, "--agent", "vsgm", "--track", "rgbd", "--perception", "oracle"))
    assert result.exit_code == 2, result.output
    assert "instance_class, instance_state, segmentation" in result.output and "--perception sgg" in result.output
    assert not (tmp_path / "run" / "run.json").exists()
    result = runner.invoke(app, _run_args(tmp_path, "--agent", "random", "--perception", "sgg"))
    assert result.exit_code == 2 and "--perception is an option of the learned agents" in result.output


def test_check_track_names_what_is_missing():
    check_track("a", AgentRequirements(frozenset({"rgb", "depth"})), Track.RGBD)
    with pytest.raises(ValueError, match="reads depth, which the rgb track does not give"):
        check_track("a", AgentRequirements(frozenset({"rgb", "depth"})), Track.RGB)


def test_a_missing_sgg_model_is_a_clear_error_naming_the_command(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "vsgm_bench.agents.sgg", None)  # the package is not installed
    with pytest.raises(ValueError, match="vsgm-bench sgg train"):
        _ = SGGPerception().predictor
    result = runner.invoke(app, _run_args(tmp_path, "--agent", "vsgm", "--track", "rgbd"))
    assert result.exit_code == 2 and "vsgm-bench sgg train" in result.output, "the rgbd default is sgg"


# ---------------------------------------------------------------------------------------------- the predictor's path


class FixedPredictor:
    """A test double of the SGG: one fixed mask of one class in every frame; records its inputs."""

    def __init__(self, class_index: int, mask: np.ndarray, class_names: tuple[str, ...] | None = None):
        self.class_names = class_vocabulary() if class_names is None else class_names
        self.class_index, self.mask = class_index, mask
        self.inputs: list[tuple[np.ndarray, np.ndarray | None]] = []

    def predict(self, rgb, depth=None):
        self.inputs.append((rgb, depth))
        return Instances(
            self.mask[None],
            np.array([self.class_index]),
            np.array([0.8], dtype=np.float32),
            np.zeros((1, len(STATE_FLAGS)), dtype=np.float32),
        )


def test_a_predictor_of_another_class_list_is_refused():
    vocabulary = class_vocabulary()
    swapped = (vocabulary[1], vocabulary[0], *vocabulary[2:])
    with pytest.raises(ValueError, match=r"another class list .* class 0 is"):
        SGGPerception(predictor=FixedPredictor(0, np.ones((4, 4), bool), swapped))
    with pytest.raises(ValueError, match="another class list"):
        SGGPerception(predictor=FixedPredictor(0, np.ones((4, 4), bool), vocabulary[:-1]))


def _forced(policy_step, action: Action, class_index: int):
    """``policy_step`` with LAPM's and MOPM's outputs replaced: always ``action`` on ``class_index``."""

    def step(*args, **kwargs) -> PolicyOutput:
        out = policy_step(*args, **kwargs)
        actions, classes = torch.zeros_like(out.action_logits), torch.zeros_like(out.class_logits)
        actions[..., int(action)], classes[..., class_index] = 1.0, 1.0
        return replace(out, action_logits=actions, class_logits=classes)

    return step


def test_in_the_rgbd_track_the_interaction_mask_comes_from_the_predictor(rgbd_pick_place, monkeypatch, tmp_path):
    env = rgbd_pick_place
    env.reset(options={"episode": 0})
    target = class_vocabulary().index(env.params.object_class)
    mask = np.zeros((SIDE, SIDE), dtype=bool)
    mask[30:60, 20:50] = True
    double = FixedPredictor(target, mask)
    settings = replace(FeatureSettings(**agent_checkpoint("vsgm")["features"]), perception="sgg")
    perception = SGGPerception(Backbone(input_size=settings.backbone_size), predictor=double)
    agent = make_agent("vsgm", memory=AgentMemory(settings, perception))
    assert agent.requirements.channels <= Track.RGBD.channels
    monkeypatch.setattr(agent.policy, "step", _forced(agent.policy.step, Action.PickupObject, target))
    actions = []
    act = agent.act
    monkeypatch.setattr(agent, "act", lambda obs: actions.append((obs, act(obs))) or actions[-1][1])
    with EpisodeRecorder(tmp_path / "rgbd.rrd", "rgbd", track="rgbd") as recorder:
        result = evaluate_episode(env, agent, 0, recorder=recorder)
    assert 1 <= result.steps <= env.max_fails + 1 and len(actions) == result.steps
    for obs, action in actions:
        assert not PRIVILEGED_CHANNELS & set(obs)
        assert action["action"] == Action.PickupObject and np.array_equal(action["mask"], mask)
    assert len(double.inputs) >= len(actions)
    assert np.array_equal(double.inputs[0][0], actions[0][0]["rgb"]) and double.inputs[0][1] is not None
    perceived = agent.debug_state().perceived
    assert (perceived[mask] == target).all() and (perceived[~mask] == -1).all()
    entities = {chunk.entity_path for chunk in RrdReader(tmp_path / "rgbd.rrd").stream()}
    assert {"/camera/rgb", "/camera/perceived", "/camera/mask", "/track"} <= entities
    assert "/camera/segmentation" not in entities, "the rgbd track has no segmentation to show"


# ---------------------------------------------------------------------------------------------- one scene graph


@pytest.fixture(scope="module")
def frame():
    environment = gym.make("VSGM-Household-v0", floor_plan=1, width=160, height=160)
    obs, _ = environment.reset(seed=0)
    environment.close()
    return obs


FRAME_FEATURES = torch.from_numpy(np.random.default_rng(0).standard_normal((VISUAL_DIM, 5, 5)).astype(np.float32))
"""Fixed frame features: the scene graph's every part is then a function of the observation."""


def test_the_oracle_scene_graph_holds_the_frames_ground_truth(frame, catalog):
    percept = OraclePerception().perceive(frame, FRAME_FEATURES)
    segmentation, table = frame["segmentation"], frame["instance_class"]
    ids, counts = np.unique(segmentation, return_counts=True)
    vocabulary = class_vocabulary()
    expected = [i for i, n in zip(ids, counts) if i > 0 and 0 <= table[i] < len(vocabulary) and n >= MIN_VISIBLE_PIXELS]
    assert len(percept.objects) > 3 and [o.instance_id for o in percept.objects] == expected
    points = back_project(frame["depth"], frame["camera_intrinsics"], frame["camera_pose"])
    valid = np.isfinite(frame["depth"]) & (frame["depth"] > 0)
    order = catalog.attribute_order
    for obj in percept.objects:
        mask = segmentation == obj.instance_id
        assert np.array_equal(obj.mask, mask) and obj.pixels == mask.sum() and obj.class_index == table[obj.instance_id]
        assert np.array_equal(obj.points, points[mask & valid]), "the mask's points with depth, row-major"
        assert np.allclose(obj.centroid, obj.points.mean(0), atol=1e-4)
        assert np.array_equal(obj.bounds, np.stack([obj.points.min(0), obj.points.max(0)]))
        flags = {f: bool(frame["instance_state"][obj.instance_id, STATE_FLAGS.index(f)]) for f in STATE_FLAGS}
        assert np.array_equal(obj.attributes, catalog.attribute_vector(obj.class_name, flags)[: len(order)])
        assert np.allclose(obj.visual, pool_in_masks(FRAME_FEATURES, mask[None])[0], atol=1e-5)
        assert obj.score == 1.0 and (percept.class_map[mask] == obj.class_index).all()
    sampled = [o.points[:: max(1, -(-len(o.points) // RELATION_POINTS))] for o in percept.objects]
    containers = container_classes()[[o.class_index for o in percept.objects]]
    assert percept.relations == spatial_relations(sampled, containers) and percept.relations


def test_the_sgg_given_the_true_instances_builds_the_oracles_scene_graph(frame):
    oracle = OraclePerception()
    truth = oracle.instances(frame)

    class TruePredictor:
        class_names = class_vocabulary()

        def predict(self, rgb, depth=None):
            return replace(truth, ids=None, states=np.asarray(truth.states))

    rgbd = {key: value for key, value in frame.items() if key in Track.RGBD.channels}
    learned = SGGPerception(predictor=TruePredictor()).perceive(rgbd, FRAME_FEATURES)
    reference = oracle.perceive(frame, FRAME_FEATURES)
    assert len(learned.objects) == len(reference.objects) > 3
    kept = [k for k, n in enumerate(truth.masks.sum(axis=(1, 2))) if n >= MIN_VISIBLE_PIXELS]
    for k, (mine, theirs) in enumerate(zip(learned.objects, reference.objects)):
        assert mine.instance_id == kept[k] + 1, "a predicted instance is numbered by its place in the prediction"
        for name in ("mask", "visual", "attributes", "word", "points", "centroid", "bounds"):
            assert np.array_equal(getattr(mine, name), getattr(theirs, name)), name
        assert (mine.class_index, mine.pixels) == (theirs.class_index, theirs.pixels)
    assert learned.relations == reference.relations and np.array_equal(learned.class_map, reference.class_map)


def test_overlapping_predicted_masks_keep_their_own_points(frame):
    first = np.zeros(frame["depth"].shape, dtype=bool)
    first[40:80, 40:80] = True
    second = np.zeros_like(first)
    second[60:100, 60:100] = True
    instances = Instances(
        np.stack([first, second]),
        np.array([0, 1]),
        np.array([0.9, 0.6], dtype=np.float32),
        np.zeros((2, len(STATE_FLAGS)), dtype=np.float32),
    )

    class Overlapping:
        class_names = class_vocabulary()

        def predict(self, rgb, depth=None):
            return instances

    percept = SGGPerception(predictor=Overlapping()).perceive(frame, FRAME_FEATURES)
    points = back_project(frame["depth"], frame["camera_intrinsics"], frame["camera_pose"])
    assert [o.instance_id for o in percept.objects] == [1, 2] and [o.score for o in percept.objects] == [
        pytest.approx(0.9),
        pytest.approx(0.6),
    ]
    for obj, mask in zip(percept.objects, (first, second)):
        assert obj.pixels == 1600 and np.array_equal(obj.points, points[mask & (frame["depth"] > 0)])


# ---------------------------------------------------------------------------------------------- results name the track


def test_results_tables_and_resume_name_the_track(tmp_path):
    args = _run_args(tmp_path, "--agent", "random", "--track", "rgbd")
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "run" / "results.json").read_text())
    assert report["config"]["track"] == "rgbd" and "valid_seen, rgbd track" in result.output
    assert json.loads((tmp_path / "run" / "run.json").read_text())["track"] == "rgbd"
    result = runner.invoke(app, args[: args.index("--track")])
    assert result.exit_code == 2 and "track 'rgbd' (this command: 'oracle')" in result.output, result.output
    folder = tmp_path / "runs" / "random-s0" / "valid_seen"
    folder.mkdir(parents=True)
    (folder / "results.json").write_text(json.dumps(report))
    summary = summarise(tmp_path / "runs", resamples=100)
    assert summary["random"]["valid_seen"]["track"] == "rgbd"
    assert "| random (rgbd track) |" in results_markdown(summary)


def test_merged_reports_name_the_track_and_the_perception_source():
    base = {"agent": "vsgm", "split": "valid_seen", "level": "low", "track": "oracle", "agent_options": {}}
    assert run_label(base) == "vsgm (valid_seen)"
    assert run_label(base | {"agent_options": {"perception": "oracle"}}) == "vsgm (valid_seen)"
    sgg = base | {"track": "rgbd", "agent_options": {"perception": "sgg"}}
    assert run_label(sgg) == "vsgm (valid_seen, rgbd track, sgg perception)"
    assert run_label(base | {"agent_options": {"perception": "sgg"}}) == "vsgm (valid_seen, sgg perception)"
    skill = {"agent": "skill-bc", "split": "valid_unseen", "level": "skill", "subset": None, "accounting": "alfred"}
    assert run_label(skill) == "skill-bc (valid_unseen, skill, listed, ALFRED accounting)"
    assert run_label({"agent": "expert", "split": "valid_seen"}) == "expert (valid_seen)", "a run of before the tracks"
