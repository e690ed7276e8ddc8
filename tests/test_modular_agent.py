"""The modular agent: what it may read, its recovery after a failed interaction, and real episodes."""

import ast
import math
from pathlib import Path

import numpy as np
import pytest

from vsgm_bench.agents import make_agent
from vsgm_bench.agents.base import AgentTask, Track, check_track
from vsgm_bench.agents.modular.agent import (
    RECOVERY_LADDER,
    FailureCause,
    ModularAgent,
    ModularDebug,
    Recovery,
    interactions_of,
)
from vsgm_bench.agents.modular.program import ProgramStep
from vsgm_bench.agents.perception import OraclePerception, PerceivedObject, SceneGraph, SGGPerception
from vsgm_bench.agents.perception.classes import WORD_DIM, class_vocabulary
from vsgm_bench.agents.perception.instances import Instances
from vsgm_bench.envs.actions import Action
from vsgm_bench.envs.camera import back_project
from vsgm_bench.envs.catalog import ATTRIBUTE_DIM, STATE_FLAGS
from vsgm_bench.tasks.definitions import TaskParams

MODULAR = Path(__file__).parents[1] / "agents" / "modular"
SIZE = 300


def test_requirements_are_the_perception_sources_and_the_rgbd_track_refuses_nothing():
    oracle = make_agent("modular", perception="oracle")
    sgg = make_agent("modular", perception="sgg")
    assert oracle.requirements.channels == OraclePerception.channels
    assert sgg.requirements.channels == SGGPerception.channels
    assert not oracle.requirements.privileged and not sgg.requirements.privileged
    check_track("modular", sgg.requirements, Track.RGBD)
    check_track("modular", oracle.requirements, Track.ORACLE)
    with pytest.raises(ValueError, match="segmentation"):
        check_track("modular", oracle.requirements, Track.RGBD)
    with pytest.raises(ValueError, match="unknown perception source"):
        ModularAgent(perception="lidar")


FORBIDDEN_NAMES = {"segmentation", "instance_class", "instance_state", "sim", "env", "world", "layout", "episode"}
"""What the agent's modules never name: the simulator's channels and objects, the episode record."""
FORBIDDEN_MODULES = (
    "vsgm_bench.envs.household",
    "vsgm_bench.envs.world",
    "vsgm_bench.tasks.env",
    "vsgm_bench.tasks.expert",
)


@pytest.mark.parametrize("module", sorted(p.name for p in MODULAR.glob("*.py")))
def test_the_modules_never_touch_segmentation_instance_tables_or_the_sim(module):
    tree = ast.parse((MODULAR / module).read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            names.add(node.id)
        elif isinstance(node, ast.Attribute):
            names.add(node.attr)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and len(node.value) < 40:
            names.add(node.value)
        elif isinstance(node, ast.ImportFrom):
            assert not (node.module or "").startswith(FORBIDDEN_MODULES), f"{module} imports {node.module}"
    assert not names & FORBIDDEN_NAMES, f"{module} names {sorted(names & FORBIDDEN_NAMES)}"


def test_programs_expand_to_the_experts_interactions():
    assert interactions_of(ProgramStep("GotoLocation", "Fridge")) == []
    assert interactions_of(ProgramStep("PutObject", "Egg", "Fridge")) == [
        (Action.OpenObject, "Fridge"),
        (Action.PutObject, "Fridge"),
        (Action.CloseObject, "Fridge"),
    ]
    heat = [a for a, _ in interactions_of(ProgramStep("HeatObject", "Egg", "Microwave"))]
    assert heat == [Action(a) for a in (8, 7, 9, 10, 11, 8, 6, 9)]  # the listed expert's HeatObject
    cool = [a for a, _ in interactions_of(ProgramStep("CoolObject", "Egg", "Fridge"))]
    assert cool == [Action(a) for a in (8, 7, 9, 8, 6, 9)]
    clean = interactions_of(ProgramStep("CleanObject", "Bowl", "SinkBasin"))
    assert [a for a, _ in clean] == [Action(a) for a in (7, 10, 11, 6)] and clean[1][1] == "Faucet"


# ---------------------------------------------------------------------------------------------- recovery


def _floor_frame() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Intrinsics, pose and world points of a camera at (0, 0, 1.5) facing +x, 30° down, over a floor."""
    f = SIZE / 2
    intrinsics = np.array([[f, 0, SIZE / 2], [0, f, SIZE / 2], [0, 0, 1]], dtype=np.float32)
    pitch = math.radians(30)
    forward = np.array([math.cos(pitch), 0.0, -math.sin(pitch)])
    right = np.array([0.0, -1.0, 0.0])
    pose = np.eye(4, dtype=np.float32)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = right, np.cross(forward, right), forward, [0, 0, 1.5]
    v = (np.arange(SIZE) + 0.5 - SIZE / 2) / f
    ray_down = np.sin(pitch) + v * np.cos(pitch)  # downward component per row (per unit depth)
    depth = np.where(ray_down > 0, 1.5 / np.maximum(ray_down, 1e-6), 0.0)[:, None].repeat(SIZE, axis=1)
    return intrinsics, pose, back_project(depth.astype(np.float32), intrinsics, pose)


def detection(name: str, mask: np.ndarray, points: np.ndarray, instance_id: int = 1) -> PerceivedObject:
    """A perceived ``name`` at world ``points`` with ``mask``; its features zero (the modular agent reads none)."""
    return PerceivedObject(
        instance_id=instance_id,
        class_index=class_vocabulary().index(name),
        class_name=name,
        mask=mask,
        pixels=int(mask.sum()),
        visual=np.zeros(1, dtype=np.float32),
        attributes=np.zeros(ATTRIBUTE_DIM, dtype=np.float32),
        word=np.zeros(WORD_DIM, dtype=np.float32),
        points=points,
        centroid=points.mean(axis=0),
        bounds=np.stack([points.min(axis=0), points.max(axis=0)]),
    )


def _apple(instance_id: int, y: float, columns: slice) -> PerceivedObject:
    mask = np.zeros((SIZE, SIZE), dtype=bool)
    mask[140:160, columns] = True
    points = np.array([[0.9, y + dy, 0.8 + dz] for dy in (-0.04, 0.0, 0.04) for dz in (0.0, 0.05)])
    return detection("Apple", mask, points, instance_id)


class _StillPerception:
    """Perceives the same frame whatever the agent does: a floor and two apples within reach."""

    name = "oracle"

    def __init__(self):
        _, pose, points = _floor_frame()
        self.objects = [_apple(1, 0.3, slice(100, 120)), _apple(2, -0.3, slice(180, 200))]
        class_map = np.full((SIZE, SIZE), -1, dtype=np.int32)
        for obj in self.objects:
            class_map[obj.mask] = obj.class_index
        self.graph = SceneGraph(self.objects, [], None, points, np.ones((SIZE, SIZE), bool), class_map, pose, (0, 0, 0))

    def perceive(self, obs, frame_features=None):
        return self.graph


class _Program:
    def predict(self, goal, instructions=()):
        return TaskParams("pick_and_place_simple", "Apple", parent_target="CounterTop")


def _obs(held: int = 0) -> dict:
    intrinsics, pose, _ = _floor_frame()
    return {
        "rgb": np.zeros((SIZE, SIZE, 3), dtype=np.uint8),
        "depth": np.ones((SIZE, SIZE), dtype=np.float32),
        "camera_intrinsics": intrinsics,
        "camera_pose": pose,
        "agent_pose": np.array([0.0, 0.0, 0.0, 30.0], dtype=np.float32),
        "held": held,
    }


def test_a_failed_pickup_is_retried_from_another_view_then_on_another_instance():
    agent = ModularAgent(perception="oracle", program_model=_Program())
    agent._perception = _StillPerception()
    agent.reset(AgentTask("Put an apple on the counter.", ()))
    first, second = agent._perception.objects
    actions = [agent.act(_obs()) for _ in range(5)]
    assert [a["action"] for a in actions[:4]] == [Action.RotateLeft] * 4  # the look-around
    assert actions[4]["action"] == Action.PickupObject
    assert (actions[4]["mask"] == first.mask).all()  # the nearer of two equal instances: the first
    retry_view = agent.act(_obs())  # held still 0: the pickup failed
    debug = agent.debug_state()
    assert isinstance(debug, ModularDebug) and debug.plan.recovery == Recovery.ANOTHER_VIEW
    assert retry_view["action"] == Action.LookUp
    again = agent.act(_obs())
    assert again["action"] == Action.PickupObject and (again["mask"] == first.mask).all()
    other = agent.act(_obs())  # failed again: another instance of the class
    assert agent.debug_state().plan.recovery == Recovery.ANOTHER_INSTANCE
    assert other["action"] == Action.PickupObject and (other["mask"] == second.mask).all()
    agent.act(_obs(held=2))  # picked up: the program moves on, the ladder starts again
    plan = agent.debug_state().plan
    assert plan.position == 2 and plan.program[2] == "GotoLocation(CounterTop)" and plan.recovery is None


def test_past_the_last_rung_the_program_is_given_up_as_an_interaction_failure():
    agent = ModularAgent(perception="oracle", program_model=_Program())
    agent._perception = _StillPerception()
    agent.reset(AgentTask("Put an apple on the counter.", ()))
    for _ in range(5):
        agent.act(_obs())
    for _ in range(len(RECOVERY_LADDER) + 1):
        agent._interaction_failed(agent.pending)
    assert agent.act(_obs())["action"] == Action.Stop
    assert agent.debug_state().plan.cause == FailureCause.INTERACTION_FAILED


class _OnePredictor:
    """An SGG stand-in: one apple in every frame."""

    class_names = class_vocabulary()

    def predict(self, rgb, depth=None):
        mask = np.zeros(rgb.shape[:2], dtype=bool)
        mask[140:160, 100:120] = True
        return Instances(
            mask[None],
            np.array([class_vocabulary().index("Apple")]),
            np.ones(1, dtype=np.float32),
            np.zeros((1, len(STATE_FLAGS)), dtype=np.float32),
        )


class _RgbdOnly(dict):
    """An observation that raises on any channel the rgbd track does not give."""

    def __getitem__(self, key):
        if key not in Track.RGBD.channels:
            raise AssertionError(f"the agent read {key!r}, which the rgbd track does not give")
        return super().__getitem__(key)

    def get(self, key, default=None):
        if key not in Track.RGBD.channels:
            raise AssertionError(f"the agent read {key!r}, which the rgbd track does not give")
        return super().get(key, default)


def test_with_the_sgg_it_reads_only_the_rgbd_channels():
    agent = ModularAgent(perception="sgg", program_model=_Program())
    agent._perception = SGGPerception(predictor=_OnePredictor())
    agent.reset(AgentTask("Put an apple on the counter.", ()))
    obs = _obs()
    obs["depth"] = np.full((SIZE, SIZE), 1.2, dtype=np.float32)
    for _ in range(6):
        action = agent.act(_RgbdOnly(obs))
        assert 0 <= action["action"] < len(Action)


# ---------------------------------------------------------------------------------------------- real episodes


@pytest.mark.slow
@pytest.mark.parametrize("track", [Track.ORACLE, Track.RGBD])
def test_one_real_episode_per_track(track):
    import gymnasium as gym

    import vsgm_bench  # noqa: F401
    from vsgm_bench.evaluation.low import evaluate_episode
    from vsgm_bench.tasks.episodes import MIXED_ENV_ID

    env = gym.make(MIXED_ENV_ID, split="valid_unseen", obs_mode=track.obs_mode).unwrapped
    try:
        agent = make_agent("modular", perception="oracle" if track == Track.ORACLE else "sgg")
        check_track("modular", agent.requirements, track)
        result = evaluate_episode(env, agent, 30)  # look at a tissue box by a floor lamp, solved in both
        assert result.success
        assert agent.program[-1] == ProgramStep("ToggleObject", "FloorLamp")
    finally:
        env.close()
