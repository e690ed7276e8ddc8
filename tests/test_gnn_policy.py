"""The graph networks (Eq. 1, Eq. 2), the policies, the loss (Eq. 3) and behaviour cloning, on
small hand-built inputs (no rendering)."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest
import torch
from torch_geometric.data import Batch, Data

from vsgm_bench.agents.features import FeatureSettings, GraphSequence, TrajectoryFeatures
from vsgm_bench.agents.gnn import GraphEmbed, GraphEncoder, GraphReader
from vsgm_bench.agents.policy import PolicyBatch, PolicyConfig, PolicyOutput, build_policy
from vsgm_bench.agents.training import (
    BATCHINGS,
    IGNORE,
    Demonstration,
    TrainConfig,
    _batches,
    behaviour_cloning_loss,
    collate,
    demonstrations,
    train,
)
from vsgm_bench.agents.vocabulary import Vocabulary

NODE_DIMS = {"prior": 6, "current": 5, "global": 5, "map": 4}


def _graph(nodes: int, dim: int, seed: int) -> Data:
    generator = torch.Generator().manual_seed(seed)
    edges = (
        torch.stack([torch.arange(nodes - 1), torch.arange(1, nodes)])
        if nodes > 1
        else torch.zeros(2, 0, dtype=torch.long)
    )
    return Data(x=torch.randn(nodes, dim, generator=generator), edge_index=torch.cat([edges, edges.flip(0)], 1))


def test_gcn_matches_equation_1_on_a_path_graph():
    torch.manual_seed(0)
    encoder = GraphEncoder(in_dim=3, hidden=4, out_dim=2, dropout=0.0).eval()
    graph = _graph(3, 3, seed=1)
    adjacency = torch.eye(3)
    adjacency[0, 1] = adjacency[1, 0] = adjacency[1, 2] = adjacency[2, 1] = 1
    degree = adjacency.sum(1).rsqrt()
    a_hat = degree[:, None] * adjacency * degree[None, :]
    h0 = encoder.project(graph.x)
    h1 = torch.relu(a_hat @ h0 @ encoder.conv1.lin.weight.T + encoder.conv1.bias)
    expected = torch.softmax(a_hat @ h1 @ encoder.conv2.lin.weight.T + encoder.conv2.bias, dim=-1)
    assert torch.allclose(encoder(graph.x, graph.edge_index), expected, atol=1e-5)
    assert torch.allclose(expected.sum(1), torch.ones(3))


def test_graph_embed_matches_equation_2_and_normalises_per_graph():
    torch.manual_seed(0)
    embed = GraphEmbed(node_dim=3, query_dim=2, out_dim=4)
    h = torch.randn(5, 3)
    graph_of_node = torch.tensor([0, 0, 0, 1, 1])
    lang = torch.randn(2, 2)
    pooled, alpha = embed(h, graph_of_node, lang)
    assert torch.allclose(alpha[:3].sum(), torch.tensor(1.0)) and torch.allclose(alpha[3:].sum(), torch.tensor(1.0))
    e = embed.key(h[:3]) @ embed.query(lang[0])
    a = torch.softmax(e, 0)
    assert torch.allclose(alpha[:3], a, atol=1e-6)
    assert torch.allclose(pooled[0], torch.relu((a[:, None] * embed.value(h[:3])).sum(0)), atol=1e-6)
    empty, no_weights = embed(torch.zeros(0, 3), torch.zeros(0, dtype=torch.long), lang)
    assert empty.shape == (2, 4) and not empty.any() and no_weights.numel() == 0


def test_graph_embed_of_one_graph_equals_its_row_in_a_batch_of_graphs():
    torch.manual_seed(0)
    embed = GraphEmbed(node_dim=3, query_dim=2, out_dim=4)
    h, lang = torch.randn(5, 3), torch.randn(2, 2)
    pooled, alpha = embed(h, torch.tensor([0, 0, 0, 1, 1]), lang)
    alone, alone_alpha = embed(h[:3], torch.zeros(3, dtype=torch.long), lang[:1])
    assert torch.allclose(alone, pooled[:1], atol=1e-6) and torch.allclose(alone_alpha, alpha[:3], atol=1e-6)


def test_reader_reads_each_step_of_a_time_major_batch_like_the_graphs_alone():
    torch.manual_seed(0)
    reader = GraphReader(in_dim=5, query_dim=3).eval()
    steps, batch = 3, 2
    graphs = [_graph(n, 5, seed=k) for k, n in enumerate([2, 3, 0, 4, 1, 2])]
    lang = torch.randn(batch, 3)
    encoded = reader.encode(Batch.from_data_list(graphs))
    for t in range(steps):
        together, _ = reader.read(encoded.at_step(t, batch), lang)
        alone, _ = reader.read(reader.encode(Batch.from_data_list(graphs[t * batch : (t + 1) * batch])), lang)
        assert torch.allclose(together, alone, atol=1e-6)
    assert not reader.read(encoded.at_step(1, batch), lang)[0][0].any()  # graph 2 has no nodes


def _policy_batch(config: PolicyConfig, steps: int = 4, batch: int = 2) -> PolicyBatch:
    generator = torch.Generator().manual_seed(3)
    graphs = {}
    for name in config.graphs:
        dim = config.node_dims[name]
        graphs[name] = (
            Batch.from_data_list([_graph(7, dim, 0)])
            if name == "prior"
            else Batch.from_data_list([_graph(k % 3, dim, k) for k in range(steps * batch)])
        )
    return PolicyBatch(
        torch.randint(1, 20, (batch, 5), generator=generator),
        torch.randint(1, 20, (batch, 9), generator=generator),
        torch.randn(steps, batch, 8, 2, 2, generator=generator),
        torch.randint(0, 14, (steps, batch), generator=generator),
        graphs,
    )


CONFIGS = {
    "seq2seq": dict(arch="seq2seq"),
    "moca": dict(arch="moca"),
    "vsgm": dict(arch="moca", graphs=("prior", "current", "global", "map")),
}


def _config(kind: str) -> PolicyConfig:
    return PolicyConfig(
        **CONFIGS[kind],
        vocab_size=20,
        num_classes=11,
        frame_channels=8,
        frame_hw=(2, 2),
        node_dims=NODE_DIMS,
        demb=8,
        dhid=8,
        graph_hidden=6,
        graph_out=5,
    )


@pytest.mark.parametrize("kind", sorted(CONFIGS))
def test_teacher_forced_forward_equals_stepping_one_observation_at_a_time(kind):
    torch.manual_seed(0)
    config = _config(kind)
    policy = build_policy(config).eval()
    batch = _policy_batch(config)
    with torch.no_grad():
        full = policy(batch)
        assert full.action_logits.shape == (4, 2, 13) and full.class_logits.shape == (4, 2, 11)
        for b in range(2):
            state = policy.start(batch.goal[b : b + 1], batch.instructions[b : b + 1])
            for t in range(4):
                graphs = {}
                for name in config.graphs:
                    graphs[name] = (
                        batch.graphs[name]
                        if name == "prior"
                        else Batch.from_data_list([batch.graphs[name].get_example(t * 2 + b)])
                    )
                out = policy.step(
                    state, batch.frames[t, b : b + 1], batch.prev_actions[t, b : b + 1], policy.encode_graphs(graphs)
                )
                assert torch.allclose(out.action_logits[0], full.action_logits[t, b], atol=1e-5)
                assert torch.allclose(out.class_logits[0], full.class_logits[t, b], atol=1e-5)


def test_vsgm_attention_covers_every_graph_and_moca_reads_none():
    vsgm = build_policy(_config("vsgm")).eval()
    out = vsgm(_policy_batch(vsgm.config))
    assert set(out.attention) == {"prior", "current", "global", "map"}
    assert torch.allclose(out.attention["prior"].sum(-1), torch.ones(2))
    assert build_policy(_config("moca")).eval()(_policy_batch(_config("moca"))).attention == {}


def test_policy_config_rejects_bad_switches():
    with pytest.raises(ValueError, match="unknown graphs"):
        PolicyConfig(graphs=("prior", "history"), node_dims=NODE_DIMS)
    with pytest.raises(ValueError, match="MOCA decoder only"):
        PolicyConfig(arch="seq2seq", graphs=("prior",), node_dims=NODE_DIMS)
    with pytest.raises(ValueError, match="unknown policy architecture"):
        PolicyConfig(arch="transformer")
    with pytest.raises(ValueError, match="node_dims"):
        PolicyConfig(graphs=("map",))


def test_loss_is_equation_3_with_the_class_term_on_interactive_steps_only():
    actions = torch.tensor([[1], [6], [0]])
    classes = torch.tensor([[IGNORE], [4], [IGNORE]])
    torch.manual_seed(0)
    output = PolicyOutput(torch.randn(3, 1, 13), torch.randn(3, 1, 11))
    loss, parts = behaviour_cloning_loss(output, {"actions": actions, "classes": classes}, aux_weight=0.2)
    expected_action = -torch.log_softmax(output.action_logits[:, 0], -1)[torch.arange(3), actions[:, 0]].mean()
    expected_class = -torch.log_softmax(output.class_logits[1, 0], -1)[4]
    assert torch.isclose(loss, expected_action + expected_class, atol=1e-6)
    assert parts["class"] == pytest.approx(float(expected_class), abs=1e-6)


def test_vocabulary_maps_unseen_words_to_unknown_and_joins_steps():
    vocab = Vocabulary.build(["Put the apple in the fridge.", "Go to the fridge."])
    assert vocab.words[:4] == ("<pad>", "<unk>", "<<seg>>", "<<stop>>")
    goal = vocab.goal("Put the banana in the fridge")
    assert goal.tolist() == vocab.ids(["put", "the"]) + [1] + vocab.ids(["in", "the", "fridge"]) + [3]
    steps = vocab.instructions(["Go to the fridge.", "Open it."]).tolist()
    assert steps.count(2) == 2 and steps[-1] == 3


def _trajectory(k: int, steps: int, config: PolicyConfig) -> TrajectoryFeatures:
    generator = torch.Generator().manual_seed(k)
    actions = torch.tensor([1, 2, 6, 1, 7, 0][: steps - 1] + [0])
    classes = torch.where(actions >= 6, torch.tensor(3 + k % 2), torch.tensor(IGNORE))
    graphs = {
        name: GraphSequence.of([_graph(s % 3 + 1, config.node_dims[name], s + 10 * k) for s in range(steps)])
        for name in ("current", "global", "map")
    }
    return TrajectoryFeatures(
        f"t{k}",
        "Put an apple in the fridge." if k % 2 else "Put a mug on the table.",
        ["Go to the counter.", "Pick up the thing.", "Put it down."],
        torch.randn(steps, 8, 2, 2, generator=generator).half(),
        actions,
        classes,
        torch.linspace(0, 1, steps),
        graphs,
    )


def _demonstrations(count: int, steps: int, config: PolicyConfig) -> list[Demonstration]:
    """``_trajectory`` 0 to ``count - 1``, each under its cached (first) annotation."""
    return [Demonstration.first(_trajectory(k, steps, config)) for k in range(count)]


def test_collate_pads_time_major_and_ignores_padding():
    config = _config("vsgm")
    items = [Demonstration.first(_trajectory(0, 6, config)), Demonstration.first(_trajectory(1, 4, config))]
    vocab = Vocabulary.build([d.goal for d in items])
    batch, targets = collate(items, vocab, config, _graph(7, NODE_DIMS["prior"], 0))
    assert batch.frames.shape == (6, 2, 8, 2, 2)
    assert (targets["actions"][4:, 1] == IGNORE).all() and targets["actions"][3, 1] == 0
    assert batch.prev_actions[0].tolist() == [13, 13] and batch.prev_actions[1, 0] == 1
    assert batch.lengths.tolist() == [6, 4]
    nodes = {name: batch.graphs[name].ptr.diff() for name in ("current", "map")}
    assert nodes["current"].numel() == 12
    assert nodes["current"][1 * 2 + 1] == items[1].features.graphs["current"].nodes[1]
    assert nodes["map"][5 * 2 + 1] == 0


def test_collate_puts_the_longest_trajectory_first():
    config = _config("vsgm")
    items = [Demonstration.first(_trajectory(k, steps, config)) for k, steps in enumerate((3, 6, 4))]
    vocab = Vocabulary.build([d.goal for d in items])
    batch, targets = collate(items, vocab, config, _graph(7, NODE_DIMS["prior"], 0))
    assert batch.lengths.tolist() == [6, 4, 3]
    assert torch.equal(targets["actions"][:6, 0], items[1].features.actions)
    assert torch.equal(batch.frames[:3, 2], items[0].features.frames)


@pytest.mark.parametrize("size", [2, 3])
def test_length_batching_groups_similar_lengths_and_keeps_every_demonstration_once(size):
    import random

    config = _config("moca")
    lengths = [2, 7, 3, 6, 2, 5, 7, 3, 4, 6]
    items = [Demonstration.first(_trajectory(k, steps, config)) for k, steps in enumerate(lengths)]
    spread = {}
    for batching in BATCHINGS:
        batches = list(_batches(items, size, random.Random(3), batching))
        assert sorted(d.features.trajectory_id for b in batches for d in b) == sorted(
            d.features.trajectory_id for d in items
        )
        spread[batching] = sum(max(d.steps for d in b) - min(d.steps for d in b) for b in batches)
    assert spread["length"] < spread["random"]
    shuffled = [[d.steps for d in b] for b in _batches(items, size, random.Random(4), "length")]
    assert shuffled != sorted(shuffled), "the batches of a pool come in a shuffled order"
    with pytest.raises(ValueError, match="unknown batching 'sorted'; choose from random, length"):
        TrainConfig(batching="sorted")


def _annotation(k: int, goal: str, steps: int = 3) -> dict:
    return {"repeat_idx": k, "goal": goal, "instructions": [f"step {i} of {goal}" for i in range(steps)]}


def test_every_annotation_of_a_trajectory_is_its_own_sample_sharing_the_features():
    config = _config("vsgm")
    first, second = _trajectory(0, 6, config), _trajectory(1, 4, config)
    listed = [[_annotation(0, "Chill a mug."), _annotation(1, "Cool a cup."), _annotation(2, "Fridge the mug.")], []]
    samples = demonstrations([first, second], listed, None)
    assert [(d.features.trajectory_id, d.repeat_idx, d.goal) for d in samples] == [
        ("t0", 0, "Chill a mug."),
        ("t0", 1, "Cool a cup."),
        ("t0", 2, "Fridge the mug."),
        ("t1", 0, second.goal),  # a folder recorded before episodes had several: the cached annotation
    ]
    assert samples[0].features is samples[2].features and samples[1].instructions[0] == "step 0 of Cool a cup."
    assert [d.repeat_idx for d in demonstrations([first, second], listed, 2)] == [0, 1, 0]
    vocab = Vocabulary.build([d.goal for d in samples])
    batch, targets = collate(samples[:2], vocab, config, _graph(7, NODE_DIMS["prior"], 0))
    assert torch.equal(batch.frames[:, 0], batch.frames[:, 1]) and torch.equal(targets["actions"][:, 0], first.actions)
    assert batch.goal[0].tolist() == vocab.goal("Chill a mug.").tolist() != batch.goal[1].tolist()
    with pytest.raises(ValueError, match="trajectory t0: annotation 1 has 2 instructions, its cached features 3"):
        demonstrations([first], [[_annotation(0, "a"), _annotation(1, "b", steps=2)]], None)
    with pytest.raises(ValueError, match="annotations must be at least 1"):
        TrainConfig(annotations=0)


def test_behaviour_cloning_lowers_the_loss_saves_and_resumes(tmp_path):
    config = _config("vsgm")
    items = _demonstrations(4, 6, config)
    prior = _graph(7, NODE_DIMS["prior"], 0)
    policy = {
        k: v
        for k, v in config.to_dict().items()
        if k in ("arch", "graphs", "demb", "dhid", "graph_hidden", "graph_out", "num_classes")
    }
    run = TrainConfig(agent="vsgm", policy=policy, epochs=10, batch_size=2, lr=3e-3)
    state = train(run, items, items[:2], tmp_path, prior, NODE_DIMS, {"backbone_size": 0}, progress=False)
    history = json.loads((tmp_path / "history.json").read_text())
    assert len(history) == 10 and history[-1]["train_loss"] < 0.6 * history[0]["train_loss"]
    assert history[-1]["valid_loss"] < history[0]["valid_loss"]
    saved = torch.load(tmp_path / "last.pt", weights_only=False)
    assert saved["state"]["epoch"] == 10 and saved["agent"] == "vsgm"
    assert tuple(saved["policy_config"]["graphs"]) == config.graphs
    reloaded = build_policy(PolicyConfig(**saved["policy_config"]))
    reloaded.load_state_dict(saved["state_dict"])
    other = TrainConfig(**{**run.__dict__, "lr": 1e-4})
    with pytest.raises(ValueError, match="another configuration"):
        train(other, items, items[:2], tmp_path, prior, NODE_DIMS, {}, progress=False)
    again = train(run, items, items[:2], tmp_path, prior, NODE_DIMS, {}, progress=False)
    assert again["epoch"] == 10 and len(again["history"]) == 10  # nothing left to do: resumed at the end
    assert state["history"] == again["history"]


def test_an_interrupted_training_resumes_to_the_same_weights(tmp_path):
    config = _config("moca")
    items = _demonstrations(3, 5, config)
    policy = {"arch": "moca", "demb": 8, "dhid": 8, "num_classes": 11}
    straight = TrainConfig(agent="moca", policy=policy, epochs=4, batch_size=2, lr_decay_epoch=2)
    train(straight, items, [], tmp_path / "straight", None, NODE_DIMS, {}, progress=False)
    first_half = TrainConfig(**{**straight.__dict__, "epochs": 2})
    train(first_half, items, [], tmp_path / "resumed", None, NODE_DIMS, {}, progress=False)
    train(straight, items, [], tmp_path / "resumed", None, NODE_DIMS, {}, progress=False)
    a = torch.load(tmp_path / "straight" / "last.pt", weights_only=False)
    b = torch.load(tmp_path / "resumed" / "last.pt", weights_only=False)
    assert [h["train_loss"] for h in a["state"]["history"]] == [h["train_loss"] for h in b["state"]["history"]]
    assert all(torch.equal(a["state_dict"][k], b["state_dict"][k]) for k in a["state_dict"])


def test_shipped_training_configs_load_and_name_their_ablation():
    from vsgm_bench.agents.training import CONFIG_DIR

    names = sorted(p.stem for p in CONFIG_DIR.glob("*.yaml"))
    assert names == [
        "moca",
        "moca_seg",
        "moca_sgg",
        "oracle_sg_seg",
        "seq2seq",
        "sg_sgg_seg",
        "sg_sgg_slam_seg",
        "vsgm",
        "vsgm_global",
        "vsgm_graphs",
        "vsgm_jaccard",
        "vsgm_prior",
        "vsgm_prior_current",
        "vsgm_sgg",
        "vsgm_sgg_seg",
    ]
    assert TrainConfig.load("vsgm").policy["graphs"] == ["prior", "current", "global", "map"]
    assert TrainConfig.load("vsgm").feature_settings() == FeatureSettings()
    assert TrainConfig.load("vsgm_jaccard").feature_settings() == FeatureSettings(global_method="jaccard")
    for name in ("moca", "vsgm"):  # the paper's * rows: the same policy on the learned SGG's instances
        sgg = TrainConfig.load(f"{name}_sgg")
        assert sgg.feature_settings() == FeatureSettings(perception="sgg")
        assert replace(sgg, features={}) == TrainConfig.load(name)
    with pytest.raises(ValueError, match="unknown feature settings .'map_side'."):
        TrainConfig(features={"map_side": 8}).feature_settings()
    assert TrainConfig(features={"perception": "sgg"}).feature_settings() == FeatureSettings(perception="sgg")
    with pytest.raises(ValueError, match="unknown perception source 'detector'"):
        TrainConfig(features={"perception": "detector"}).feature_settings()
    with pytest.raises(ValueError, match="unknown global-graph method 'dice'"):
        TrainConfig(features={"global_method": "dice"}).feature_settings()
    assert TrainConfig.load("moca", epochs=3).epochs == 3
    with pytest.raises(ValueError, match="no training config"):
        TrainConfig.load("gpt")


def test_gcn_sums_a_large_batch_as_a_sparse_product_with_the_same_values(monkeypatch):
    """``SPARSE_PRODUCT_EDGES``: above it Eq. 1's sums are a CSR matrix product, below it PyG's message
    passing; the same embeddings and gradients either way."""
    from vsgm_bench.agents import gnn

    generator = torch.Generator().manual_seed(2)
    nodes = 3000
    edges = torch.randint(0, nodes, (2, gnn.SPARSE_PRODUCT_EDGES), generator=generator)
    x = torch.randn(nodes, 6, generator=generator)
    encoder = GraphEncoder(6).eval()
    results = []
    for threshold in (gnn.SPARSE_PRODUCT_EDGES, 10 * gnn.SPARSE_PRODUCT_EDGES):
        monkeypatch.setattr(gnn, "SPARSE_PRODUCT_EDGES", threshold)
        encoder.zero_grad()
        embedded = encoder(x, edges)
        (embedded * torch.linspace(0, 1, embedded.numel()).view_as(embedded)).sum().backward()
        results.append((embedded.detach(), encoder.conv1.lin.weight.grad.clone()))
    (sparse, sparse_grad), (passed, passed_grad) = results
    torch.testing.assert_close(sparse, passed)
    torch.testing.assert_close(sparse_grad, passed_grad)
