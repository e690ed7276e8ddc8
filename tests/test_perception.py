"""SGG perception: vocabulary and word vectors, attributes, back-projection, mask pooling, the
backbone, 3-D relations on hand-built point sets and frames, one real household frame, and the one
direction through the agent (only perception reads the segmentation channels; a source swaps in by
configuration; only privileged agents get the env)."""

from __future__ import annotations

import ast
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

import vsgm_bench  # noqa: F401  (registers the envs)
import vsgm_bench.agents.perception.frames
from vsgm_bench.agents import make_agent
from vsgm_bench.agents.perception import (
    ATTRIBUTE_DIM,
    NODE_FEATURE_DIM,
    PERCEPTION_SOURCES,
    VISUAL_DIM,
    WORD_DIM,
    Backbone,
    OraclePerception,
    attribute_vectors,
    back_project,
    class_phrase,
    class_visual_features,
    class_vocabulary,
    node_features,
    pool_in_masks,
    spatial_relations,
    word_vectors,
)
from vsgm_bench.agents.perception.backbone import load_efficientnet
from vsgm_bench.envs.actions import Action
from vsgm_bench.envs.catalog import STATE_FLAGS
from vsgm_bench.envs.scene_builder import MAX_INSTANCES, instance_class_names
from vsgm_bench.evaluation.low import agent_task, evaluate_episode

# ---------------------------------------------------------------------------------------------- classes and words


def test_vocabulary_indices_are_the_observation_class_indices():
    vocabulary = class_vocabulary()
    names = instance_class_names()
    assert len(vocabulary) == 77 and list(vocabulary) == names[: len(vocabulary)]
    assert set(names[len(vocabulary) :]) == {"Floor", "Wall", "Robot"}


@pytest.mark.parametrize(
    "name, phrase",
    [
        ("ButterKnife", "butter knife"),
        ("StoveBurner", "stove burner"),
        ("TVStand", "tv stand"),
        ("AppleSliced", "sliced apple"),
        ("CD", "cd"),
        ("CounterTop", "countertop"),
        ("Apple", "apple"),
    ],
)
def test_class_phrases_are_readable(name, phrase):
    assert class_phrase(name) == phrase


def test_word_vectors_are_unit_minilm_embeddings_of_the_phrases():
    vectors = word_vectors()
    assert vectors.shape == (77, WORD_DIM) and vectors.dtype == np.float32
    assert np.allclose(np.linalg.norm(vectors, axis=1), 1.0, atol=1e-5)
    with np.load(vectors_file()) as data:
        assert list(data["phrases"]) == [class_phrase(n) for n in class_vocabulary()], (
            "rebuild: vsgm-bench assets vectors"
        )
    index = {n: i for i, n in enumerate(class_vocabulary())}

    def similarity(a, b):
        return float(vectors[index[a]] @ vectors[index[b]])

    # what all-MiniLM-L6-v2 does (it also puts "apple" near "laptop": the company)
    assert similarity("Knife", "ButterKnife") > similarity("Knife", "Pillow") + 0.3
    assert similarity("Mug", "Cup") > similarity("Mug", "Book") + 0.3
    assert similarity("Apple", "AppleSliced") > similarity("Apple", "Tomato")
    assert similarity("Apple", "Potato") > similarity("Apple", "Sofa")
    assert similarity("Fridge", "Microwave") > similarity("Fridge", "Bed")


def vectors_file():
    from vsgm_bench.agents.perception import vectors_dir

    return vectors_dir() / "word_vectors.npz"


def test_run_time_does_not_load_the_language_model():
    code = (
        "import sys; from vsgm_bench.agents.perception import word_vectors; word_vectors(); "
        "import vsgm_bench.agents.memory; print('sentence_transformers' in sys.modules)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "False"


def test_class_visual_features_are_rendered_backbone_features():
    visual = class_visual_features()
    assert visual.shape == (77, VISUAL_DIM) and np.isfinite(visual).all()
    unit = visual / np.linalg.norm(visual, axis=1, keepdims=True)
    index = {n: i for i, n in enumerate(class_vocabulary())}
    assert unit[index["Apple"]] @ unit[index["Tomato"]] > unit[index["Apple"]] @ unit[index["Fridge"]]


# ---------------------------------------------------------------------------------------------- attributes and geometry


def test_attribute_vectors_equal_the_catalog_vector(catalog):
    rng = np.random.default_rng(0)
    classes = rng.integers(0, 77, size=40)
    states = (rng.random((40, len(STATE_FLAGS))) < 0.3).astype(np.float32)
    vectors = attribute_vectors(classes, states)
    assert vectors.shape == (40, ATTRIBUTE_DIM)
    for cls, state, vector in zip(classes, states, vectors):
        flags = {flag: bool(v) for flag, v in zip(STATE_FLAGS, state)}
        assert np.array_equal(vector, catalog.attribute_vector(class_vocabulary()[cls], flags))
    assert np.array_equal(
        attribute_vectors(classes[:3], None),
        np.stack([catalog.attribute_vector(class_vocabulary()[c]) for c in classes[:3]]),
    )


def looking_down(height: float = 2.0, x: float = 0.0, y: float = 0.0) -> np.ndarray:
    """Camera-to-world pose of a camera at (x, y, height) looking straight down; image right is
    world +x, image down is world -y."""
    pose = np.eye(4, dtype=np.float32)
    pose[:3, :3] = [[1, 0, 0], [0, -1, 0], [0, 0, -1]]
    pose[:3, 3] = [x, y, height]
    return pose


K = np.array([[50.0, 0, 50.0], [0, 50.0, 50.0], [0, 0, 1]], dtype=np.float32)
"""Intrinsics of the hand-built 100x100 frames (90 degree field of view)."""


def test_back_projection_uses_intrinsics_and_pose():
    depth = np.full((100, 100), 2.0, dtype=np.float32)
    points = back_project(depth, K, looking_down(2.0, x=1.0, y=3.0))
    assert np.allclose(points[50, 50], [1.0, 3.0, 0.0], atol=1e-6)
    assert np.allclose(points[50, 75], [2.0, 3.0, 0.0], atol=1e-6), "25 px right at f=50, 2 m away: 1 m along +x"
    assert np.allclose(points[25, 50], [1.0, 4.0, 0.0], atol=1e-6), "25 px up: 1 m along +y"


def test_pooling_averages_the_map_inside_each_mask():
    fmap = torch.zeros(2, 2, 2)
    fmap[0] = torch.tensor([[1.0, 2.0], [3.0, 4.0]])
    fmap[1] = 10.0
    masks = np.zeros((3, 8, 8), dtype=bool)
    masks[0, :4, :4] = True  # the top-left cell only
    masks[1, :4, :] = True  # the top row of cells
    masks[2, :4, 3:5] = True  # straddles two cells equally
    pooled = pool_in_masks(fmap, masks)
    assert pooled.shape == (3, 2)
    assert np.allclose(pooled[:, 0], [1.0, 1.5, 1.5]) and np.allclose(pooled[:, 1], 10.0)
    assert pool_in_masks(fmap, np.zeros((0, 8, 8), bool)).shape == (0, 2)


# ---------------------------------------------------------------------------------------------- backbone


@pytest.fixture(scope="module")
def backbone():
    return Backbone()


def test_backbone_maps_frames_to_1280_channel_maps(backbone):
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, size=(2, 300, 300, 3), dtype=np.uint8)
    maps = backbone.feature_maps(frames)
    side = backbone.map_size
    assert maps.shape == (2, VISUAL_DIM, side, side) and not maps.requires_grad
    assert torch.allclose(backbone.feature_map(frames[1]), maps[1], atol=1e-4)
    assert not torch.allclose(maps[0], maps[1])


def test_onnx_backbone_gives_the_pytorch_networks_features(backbone):
    frames = np.random.default_rng(1).integers(0, 256, size=(2, 300, 300, 3), dtype=np.uint8)
    with torch.no_grad():
        expected = load_efficientnet().extract_features(backbone.preprocess(frames))
    assert torch.allclose(backbone.feature_maps(frames), expected, atol=1e-4)


def test_backbone_reuses_its_export_and_replaces_a_damaged_one(tmp_path):
    first = Backbone(input_size=64, cache_dir=tmp_path)
    exported = first.path.stat().st_mtime_ns
    assert Backbone(input_size=64, cache_dir=tmp_path).path.stat().st_mtime_ns == exported
    first.path.write_bytes(b"not a model")
    frame = np.zeros((1, 32, 32, 3), dtype=np.uint8)
    assert Backbone(input_size=64, cache_dir=tmp_path).feature_maps(frame).shape == (1, VISUAL_DIM, 2, 2)
    assert sorted(p.name for p in tmp_path.iterdir()) == [first.path.name]


def test_pooled_features_tell_two_different_crops_apart(backbone):
    frame = np.zeros((300, 300, 3), dtype=np.uint8)
    frame[:, :150] = [200, 30, 30]  # a plain red half
    checker = ((np.arange(150)[:, None] // 10 + np.arange(150)[None, :] // 10) % 2).astype(np.uint8) * 255
    frame[75:225, 150:] = checker[..., None]  # a checkerboard
    masks = np.zeros((3, 300, 300), dtype=bool)
    masks[0, 90:210, 10:120] = True
    masks[1, 90:210, 180:290] = True
    masks[2, 100:200, 20:110] = True  # inside the red half too
    pooled = pool_in_masks(backbone.feature_map(frame), masks)
    unit = pooled / np.linalg.norm(pooled, axis=1, keepdims=True)
    assert unit[0] @ unit[1] < 0.9
    assert unit[0] @ unit[2] > unit[0] @ unit[1]


# ---------------------------------------------------------------------------------------------- relations


def box_points(low, high, step=0.02) -> np.ndarray:
    """Points on the faces of a box (what a camera could see of it)."""
    low, high = np.asarray(low, float), np.asarray(high, float)
    axes = [np.arange(low[d], high[d] + 1e-9, step) for d in range(3)]
    faces = []
    for d in range(3):
        others = [axes[e] for e in range(3) if e != d]
        grid = np.stack(np.meshgrid(*others, indexing="ij"), axis=-1).reshape(-1, 2)
        for value in (low[d], high[d]):
            face = np.insert(grid, d, value, axis=1)
            faces.append(face)
    return np.concatenate(faces)


def test_relations_on_in_and_next_to_from_points():
    table = box_points([0, 0, 0.70], [1.2, 0.8, 0.75])
    apple = box_points([0.20, 0.20, 0.755], [0.28, 0.28, 0.83])
    bowl = box_points([0.60, 0.30, 0.755], [0.80, 0.50, 0.85])
    egg = box_points([0.66, 0.36, 0.765], [0.71, 0.41, 0.81])  # in the bowl
    mug = box_points([0.92, 0.30, 0.755], [1.00, 0.40, 0.86])  # on the table, 12 cm from the bowl
    lamp = box_points([3.0, 3.0, 0.0], [3.2, 3.2, 1.5])  # far away
    shelf = np.concatenate([box_points([2, 0, 0.1], [2.6, 0.4, 0.12]), box_points([2, 0, 0.9], [2.6, 0.4, 0.92])])
    book = box_points([2.1, 0.1, 0.125], [2.3, 0.3, 0.16])  # on the lower board
    points = [table, apple, bowl, egg, mug, lamp, shelf, book]
    containers = [False, False, True, False, False, False, False, False]
    relations = {(r.subject, r.object, r.kind) for r in spatial_relations(points, containers)}
    assert (1, 0, "on") in relations and (2, 0, "on") in relations and (4, 0, "on") in relations
    assert (3, 2, "in") in relations and (3, 0, "on") not in relations, "one support: the bowl"
    assert (7, 6, "on") in relations, "the support is the board under the book, not the shelf's top"
    assert (2, 4, "next_to") in relations
    assert not any(5 in (s, o) for s, o, _ in relations), "the far lamp is related to nothing"
    assert not any(s == 0 and k in ("on", "in") for s, _, k in relations), "the table rests on nothing seen"
    assert (1, 0, "next_to") not in relations and (0, 1, "next_to") not in relations


def test_no_relations_for_fewer_than_two_objects():
    assert spatial_relations([box_points([0, 0, 0], [1, 1, 1])], [False]) == []


# -------------------------------------------------------------------------------------- perceive on a hand-built frame


def hand_built_obs() -> dict:
    """A 100x100 frame from 2 m above: a table top (depth 1.25 m, z 0.75), an apple on it (depth
    1.20 m), a 4-pixel crumb (too small), and the floor around (a structure class)."""
    names = instance_class_names()
    segmentation = np.full((100, 100), 30, dtype=np.int32)  # floor
    depth = np.full((100, 100), 2.0, dtype=np.float32)
    segmentation[20:80, 20:80] = 5  # table
    depth[20:80, 20:80] = 1.25
    segmentation[40:50, 40:50] = 7  # apple
    depth[40:50, 40:50] = 1.20
    segmentation[70:72, 70:72] = 9  # crumb
    table = np.full(MAX_INSTANCES, -1, dtype=np.int32)
    table[5], table[7], table[9], table[30] = (
        names.index("DiningTable"),
        names.index("Apple"),
        names.index("Egg"),
        names.index("Floor"),
    )
    state = np.zeros((MAX_INSTANCES, len(STATE_FLAGS)), dtype=np.float32)
    state[7, STATE_FLAGS.index("visible")] = 1
    state[7, STATE_FLAGS.index("isDirty")] = 1  # flags outside affordances are masked
    rgb = np.zeros((100, 100, 3), dtype=np.uint8)
    return {
        "rgb": rgb,
        "depth": depth,
        "segmentation": segmentation,
        "instance_class": table,
        "instance_state": state,
        "camera_intrinsics": K,
        "camera_pose": looking_down(2.0),
    }


def test_perceive_a_hand_built_frame(catalog):
    obs = hand_built_obs()
    frame_features = torch.arange(VISUAL_DIM * 4, dtype=torch.float32).reshape(VISUAL_DIM, 2, 2)
    percept = OraclePerception().perceive(obs, frame_features=frame_features)
    assert [(o.instance_id, o.class_name) for o in percept.objects] == [(5, "DiningTable"), (7, "Apple")]
    table, apple = percept.objects
    assert table.pixels == 3600 - 100 - 4 and apple.pixels == 100
    assert np.allclose(apple.bounds[:, 2], 0.8) and np.allclose(table.bounds[:, 2], 0.75)
    assert np.allclose(apple.centroid[:2], [-0.132, 0.132], atol=1e-5), "pixel 44.5 at f=50, 1.2 m away"
    assert [(r.subject, r.object, r.kind) for r in percept.relations] == [(1, 0, "on")]
    order = catalog.attribute_order
    assert apple.attributes[order.index("visible")] == 1 and apple.attributes[order.index("isDirty")] == 1
    assert apple.attributes[order.index("pickupable")] == 1 and table.attributes[order.index("isDirty")] == 0
    assert np.allclose(apple.visual, frame_features[:, 0, 0].numpy()), "the apple's pixels all fall in map cell (0, 0)"
    assert np.array_equal(apple.word, word_vectors()[class_vocabulary().index("Apple")])
    assert apple.node_feature.shape == (NODE_FEATURE_DIM,)
    assert node_features(percept.objects).shape == (2, NODE_FEATURE_DIM) and node_features([]).shape == (
        0,
        NODE_FEATURE_DIM,
    )
    assert set(np.unique(percept.class_map)) == {
        -1,
        class_vocabulary().index("DiningTable"),
        class_vocabulary().index("Apple"),
    }
    assert percept.frame_features is frame_features


def test_perceive_nothing_in_view():
    obs = hand_built_obs()
    obs["segmentation"][:] = 30
    percept = OraclePerception().perceive(obs, frame_features=torch.zeros(VISUAL_DIM, 2, 2))
    assert percept.objects == [] and percept.relations == [] and (percept.class_map == -1).all()


# ---------------------------------------------------------------------------------------------- a real frame


@pytest.fixture(scope="module")
def kitchen():
    environment = gym.make("VSGM-Household-v0", floor_plan=1)
    obs, _ = environment.reset(seed=0)
    yield environment.unwrapped, obs
    environment.close()


def test_instance_state_channel_follows_the_world(kitchen):
    env, obs = kitchen
    assert obs["instance_state"].shape == (MAX_INSTANCES, len(STATE_FLAGS))
    assert env.observation_space.contains(obs)
    for obj in env.world.objects.values():
        assert list(obs["instance_state"][obj.instance_id]) == [float(obj.flags[f]) for f in STATE_FLAGS], obj.object_id
    assert obs["instance_state"][:, STATE_FLAGS.index("visible")].sum() >= 1


def test_perceive_a_household_frame(kitchen, backbone):
    env, obs = kitchen
    perception = OraclePerception(backbone)
    percept = perception.perceive(obs)
    table = env.instance_table()
    assert len(percept.objects) > 3
    for obj in percept.objects:
        assert obj.class_name == table[obj.instance_id][0]
        assert obj.pixels >= 10 and obj.visual.shape == (VISUAL_DIM,) and np.isfinite(obj.visual).all()
        world = env.world.objects[table[obj.instance_id][1]]
        box = world.world_aabb()
        assert np.all(obj.centroid > box[0] - 0.1) and np.all(obj.centroid < box[1] + 0.1), obj.class_name
    assert percept.frame_features.shape == (VISUAL_DIM, backbone.map_size, backbone.map_size)
    supports = [
        (percept.objects[r.subject], percept.objects[r.object]) for r in percept.relations if r.kind in ("on", "in")
    ]
    placed = [(env.world.objects[table[s.instance_id][1]], o) for s, o in supports]
    placed = [(truth, support) for truth, support in placed if not truth.fixed]
    assert placed, "small objects rest on furniture in view"
    for truth, support in placed:
        assert env.world.objects[truth.parent].instance_id == support.instance_id, truth.object_id
    start = time.perf_counter()
    for _ in range(3):
        perception.perceive(obs)
    per_frame = (time.perf_counter() - start) / 3
    assert per_frame < 1.0, f"perceive takes {per_frame * 1000:.0f} ms per frame"


# ---------------------------------------------------------------------------------------------- one direction


PERCEPTION_ONLY_CHANNELS = ("segmentation", "instance_class", "instance_state")
"""Channels that only perception may read in agents/ (the expert reads the env, not these)."""


def _channel_reads(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, channel) of every ``x["channel"]`` and ``x.get("channel")`` of those channels."""
    reads = []
    for node in ast.walk(tree):
        key = None
        if isinstance(node, ast.Subscript) and isinstance(node.slice, ast.Constant):
            key = node.slice.value
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "get"
            and node.args
            and isinstance(node.args[0], ast.Constant)
        ):
            key = node.args[0].value
        if key in PERCEPTION_ONLY_CHANNELS:
            reads.append((node.lineno, key))
    return reads


def test_no_module_of_agents_but_perception_reads_the_segmentation_channels():
    agents = Path(vsgm_bench.agents.__file__).parent
    readers = {}
    for path in sorted(agents.rglob("*.py")):
        reads = _channel_reads(ast.parse(path.read_text()))
        if reads:
            readers[path.relative_to(agents).as_posix()] = reads
    assert all(name.startswith("perception/") for name in readers), readers
    assert "perception/oracle.py" in readers, "the check finds the oracle's reads"
    # the SGG's training labels (a COCO annotation's segmentation) are read outside the agents
    labels = Path(vsgm_bench.agents.perception.frames.__file__)
    assert _channel_reads(ast.parse(labels.read_text())), "the check finds the frame set's label reads"


class _DoublePerception:
    """A stand-in learned perception: the oracle's output through the interface, counted."""

    name = "double"
    channels = frozenset({"rgb", "depth", "camera_intrinsics", "camera_pose", "segmentation", "instance_class"})

    def __init__(self, backbone=None):
        self.oracle = OraclePerception(backbone)
        self.calls = 0

    @property
    def backbone(self):
        return self.oracle.backbone

    def frame_features(self, obs):
        return self.oracle.frame_features(obs)

    def perceive(self, obs, frame_features=None):
        self.calls += 1
        return self.oracle.perceive(obs, frame_features)


def _actions(agent, env, episode: int, steps: int) -> list[tuple[int, bytes | None]]:
    obs, _ = env.reset(options={"episode": episode})
    agent.reset(agent_task(env, agent, obs))
    taken = []
    for _ in range(steps):
        action = agent.act(obs)
        taken.append((action["action"], None if action["mask"] is None else np.packbits(action["mask"]).tobytes()))
        if action["action"] == Action.Stop:
            break
        obs, *_ = env.step(action)
    return taken


@pytest.fixture(scope="module")
def pick_place():
    env = gym.make("VSGM-PickPlace-v0", split="valid_seen").unwrapped
    yield env
    env.close()


def test_a_learned_perception_replaces_the_oracle_by_one_config_value(monkeypatch, pick_place):
    monkeypatch.setitem(PERCEPTION_SOURCES, "double", _DoublePerception)
    env = pick_place
    oracle, double = make_agent("vsgm"), make_agent("vsgm", perception="double")
    assert isinstance(double.memory.perception, _DoublePerception)
    assert double.requirements.channels == {"rgb"} | _DoublePerception.channels
    assert _actions(double, env, 0, 12) == _actions(oracle, env, 0, 12)
    assert double.memory.perception.calls >= 12
    with pytest.raises(ValueError, match="unknown perception source 'detector'"):
        make_agent("vsgm", perception="detector")


def test_the_evaluator_refuses_an_agent_that_reads_what_the_env_does_not_give():
    env = gym.make("VSGM-PickPlace-v0", split="valid_seen", obs_mode="rgb").unwrapped
    with pytest.raises(
        ValueError, match=r"reads observation channels \[.*'segmentation'.*\] that this env does not give"
    ):
        evaluate_episode(env, make_agent("vsgm"), 0)
    env.close()


def test_only_a_privileged_agent_is_handed_the_env(pick_place):
    obs, _ = pick_place.reset(options={"episode": 0})
    assert agent_task(pick_place, make_agent("expert"), obs).env is pick_place
    assert agent_task(pick_place, make_agent("random"), obs).env is None
    assert agent_task(pick_place, make_agent("vsgm"), obs).env is None
