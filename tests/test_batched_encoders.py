"""Teacher forcing on a padded batch (graph encoders run once over every step, padding skipped,
heads applied once, per-step weight gradients summed once) against the per-step computation it
replaces: ``policy.step`` over every step of the whole padded batch, in training mode with the
same seed, so that dropout is on and must draw the same masks."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch
from test_gnn_policy import CONFIGS, _config  # the same tiny policies
from torch_geometric.data import Batch, Data

from vsgm_bench.agents.features import IGNORE, GraphSequence, empty_graph, graph_batch, sequence_batch
from vsgm_bench.agents.gnn import GraphEmbed, JoinedGraphs
from vsgm_bench.agents.policy import (
    PolicyBatch,
    PolicyConfig,
    PolicyOutput,
    ScaledDotAttention,
    SeededDropout,
    _LSTMGates,
    build_policy,
)
from vsgm_bench.agents.training import behaviour_cloning_loss

LENGTHS = (5, 2, 4)
"""Real steps of each trajectory of the test batch: the second and third end before the first."""
LONGEST_FIRST = (5, 4, 2)
"""The same in decreasing order, as ``collate`` orders a batch: the running trajectories are always the
first rows, which ``forward`` reads as views."""
RTOL, ATOL = 1e-5, 1e-6


def _graph(nodes: int, dim: int, generator: torch.Generator) -> Data:
    chain = torch.stack([torch.arange(nodes - 1), torch.arange(1, nodes)]) if nodes > 1 else torch.zeros(2, 0)
    edges = torch.cat([chain, chain.flip(0)], 1).long()
    return Data(x=torch.randn(nodes, dim, generator=generator), edge_index=edges)


def _batch(config: PolicyConfig, lengths: tuple[int, ...] = LENGTHS) -> tuple[PolicyBatch, dict[str, torch.Tensor]]:
    """A random padded batch as ``collate`` makes it: empty graphs and ignored targets after each
    trajectory's length."""
    generator = torch.Generator().manual_seed(7)
    steps, size = max(lengths), len(lengths)
    real = torch.arange(steps)[:, None] < torch.tensor(lengths)[None, :]
    graphs = {}
    for name in config.graphs:
        dim = config.node_dims[name]
        if name == "prior":
            graphs[name] = graph_batch([_graph(7, dim, generator)])
            continue
        graphs[name] = graph_batch(
            [
                _graph(1 + (t + b) % 3, dim, generator) if real[t, b] else empty_graph(dim)
                for t in range(steps)
                for b in range(size)
            ]
        )
    actions = torch.randint(0, 13, (steps, size), generator=generator)
    classes = torch.where(actions >= 6, torch.randint(0, 11, (steps, size), generator=generator), IGNORE)
    targets = {
        "actions": torch.where(real, actions, IGNORE),
        "classes": torch.where(real, classes, IGNORE),
        "subgoal_progress": torch.rand(steps, size, generator=generator) * real,
        "progress": torch.rand(steps, size, generator=generator) * real,
    }
    batch = PolicyBatch(
        torch.randint(1, 20, (size, 5), generator=generator),
        torch.randint(1, 20, (size, 9), generator=generator),
        torch.randn(steps, size, 8, 2, 2, generator=generator) * real[:, :, None, None, None],
        torch.randint(0, 14, (steps, size), generator=generator),
        graphs,
        torch.tensor(lengths),
    )
    return batch, targets


def _per_step(policy, batch: PolicyBatch) -> PolicyOutput:
    """The reference: every step of the padded batch, one ``step`` call each, graphs encoded per step."""
    steps, size = batch.prev_actions.shape
    state = policy.start(batch.goal, batch.instructions)
    encoded = policy.encode_graphs(batch.graphs)
    outputs = [
        policy.step(state, batch.frames[t], batch.prev_actions[t], {g: e.at_step(t, size) for g, e in encoded.items()})
        for t in range(steps)
    ]
    fields = ("action_logits", "class_logits", "subgoal_progress", "progress")
    return PolicyOutput(*(torch.stack([getattr(o, name) for o in outputs]) for name in fields))


def _loss_and_grads(policy, batch, targets, run) -> tuple[PolicyOutput, torch.Tensor, dict[str, torch.Tensor]]:
    torch.manual_seed(11)
    policy.zero_grad()
    output = run(policy, batch)
    loss, _ = behaviour_cloning_loss(output, targets, aux_weight=0.2)
    loss.backward()
    return output, loss.detach(), {n: p.grad.clone() for n, p in policy.named_parameters() if p.grad is not None}


@pytest.mark.parametrize("lengths", [LENGTHS, LONGEST_FIRST])
@pytest.mark.parametrize("kind", sorted(CONFIGS))
def test_batched_forward_and_gradients_equal_the_per_step_computation_with_dropout_on(kind, lengths):
    torch.manual_seed(0)
    config = _config(kind)
    policy = build_policy(config).train()
    batch, targets = _batch(config, lengths)
    output, loss, grads = _loss_and_grads(policy, batch, targets, lambda p, b: p(b))
    reference, reference_loss, reference_grads = _loss_and_grads(policy, batch, targets, _per_step)
    real = torch.arange(max(lengths))[:, None] < torch.tensor(lengths)[None, :]
    for name in ("action_logits", "class_logits", "subgoal_progress", "progress"):
        torch.testing.assert_close(getattr(output, name)[real], getattr(reference, name)[real], rtol=RTOL, atol=ATOL)
        assert not getattr(output, name)[~real].any(), f"{name} at padded steps"
    torch.testing.assert_close(loss, reference_loss, rtol=RTOL, atol=ATOL)
    assert grads.keys() == reference_grads.keys()
    for name, grad in grads.items():
        torch.testing.assert_close(grad, reference_grads[name], rtol=RTOL, atol=ATOL, msg=f"gradient of {name}")


def test_a_different_seed_draws_other_dropout_masks():
    """The comparison above can fail: with another seed for the reference the losses differ."""
    torch.manual_seed(0)
    config = _config("vsgm")
    policy = build_policy(config).train()
    batch, targets = _batch(config)
    _, loss, _ = _loss_and_grads(policy, batch, targets, lambda p, b: p(b))
    torch.manual_seed(12)
    other, _ = behaviour_cloning_loss(_per_step(policy, batch), targets, aux_weight=0.2)
    assert abs(other.item() - loss.item()) > 1e-4


def test_graphs_at_padded_steps_must_be_empty():
    config = _config("vsgm")
    batch, _ = _batch(config)
    batch.lengths = torch.tensor([5, 1, 4])
    with pytest.raises(ValueError, match="graphs of padded steps"):
        build_policy(config)(batch)


def test_graph_batch_equals_pyg_batching():
    generator = torch.Generator().manual_seed(1)
    graphs = [_graph(n, 3, generator) for n in (2, 0, 3, 1)]
    ours, pyg = graph_batch(graphs), Batch.from_data_list(graphs)
    for key in ("x", "edge_index", "batch", "ptr"):
        assert torch.equal(ours[key], pyg[key]), key


def test_shared_readout_equals_the_readout_of_one_copy_per_row():
    torch.manual_seed(0)
    embed = GraphEmbed(node_dim=3, query_dim=2, out_dim=4)
    keys, values = embed.project(torch.randn(5, 3))
    query = embed.query(torch.randn(3, 2))
    pooled, alpha = embed.readout_shared(keys, values, query)
    nodes_of = torch.arange(3).repeat_interleave(5)
    copies, copies_alpha = embed.readout(keys.repeat(3, 1), values.repeat(3, 1), nodes_of, query)
    torch.testing.assert_close(pooled, copies, rtol=RTOL, atol=ATOL)
    torch.testing.assert_close(alpha, copies_alpha.view(3, 5), rtol=RTOL, atol=ATOL)


def test_joined_graphs_read_each_step_like_each_reader_alone():
    torch.manual_seed(0)
    config = _config("vsgm")
    batch, _ = _batch(config)
    steps, size = batch.prev_actions.shape
    policy = build_policy(config)
    encoded = policy.encode_graphs(batch.graphs)
    joined = JoinedGraphs.by_step(policy.readers, encoded, steps, size)
    row_of, lang = torch.tensor([0, -1, 1]), torch.randn(size, policy.dec)  # the second trajectory has ended
    assert set(joined[0].shared) == {"prior"} and joined[0].names == ("current", "global", "map")
    for t, step in enumerate(joined):
        cases = [(step, lang, None)] + [(step.renumbered(row_of), lang[:2], row_of)] * (t >= LENGTHS[1])
        for graphs, rows, renumber in cases:
            reads = graphs.read(rows, config.graph_out)
            for name in graphs.names:
                alone = policy.readers[name].read(encoded[name].at_step(t, size, renumber), rows)
                for mine, expected in zip(reads[name], alone):
                    torch.testing.assert_close(mine, expected, rtol=RTOL, atol=ATOL, msg=f"{name} at step {t}")


def test_seeded_dropout_keeps_one_minus_p_scaled_and_torch_seeds_it():
    dropout = SeededDropout(0.3)
    torch.manual_seed(5)
    mask = dropout.mask((200, 8, 5, 5))
    assert mask.dtype == torch.float32 and mask.shape == (200, 8, 5, 5)
    assert mask.unique().tolist() == pytest.approx([0.0, 1 / 0.7])
    assert (mask > 0).float().mean().item() == pytest.approx(0.7, abs=0.01)  # 40,000 draws: sd 0.0023
    torch.manual_seed(5)
    assert torch.equal(dropout.mask((200, 8, 5, 5)), mask)
    assert not torch.equal(dropout.mask((200, 8, 5, 5)), mask)
    torch.manual_seed(5)
    assert torch.equal(dropout.mask((200, 8, 5, 5), rows=3), mask[:3]), "the first rows alone, the same values"
    x = torch.randn(200, 8, 5, 5)
    torch.manual_seed(5)
    dropped = dropout(x.half())
    assert dropped.dtype == torch.float32
    torch.testing.assert_close(dropped, x.half().float() * mask)
    assert torch.equal(dropout.eval()(x), x)


def _growing_graphs(steps: int, dim: int, generator: torch.Generator) -> list[Data]:
    """A global graph's life: a node added every other step, one node's features changed at every
    third; the rest repeat the step before."""
    graphs, x = [], torch.zeros(0, dim)
    for t in range(steps):
        if t % 2 == 0:
            x = torch.cat([x, torch.randn(1, dim, generator=generator)])
        if t % 3 == 2:
            x = x.clone()
            x[0] = torch.randn(dim, generator=generator)
        graph = _graph(x.shape[0], dim, generator)
        graphs.append(Data(x=x.half(), edge_index=graph.edge_index))
    return graphs


def test_sequence_batch_equals_graph_batch_and_stores_repeated_rows_once():
    generator = torch.Generator().manual_seed(3)
    lengths = (5, 2, 4)
    trajectories = [_growing_graphs(n, 4, generator) for n in lengths]
    sequences = [GraphSequence.of(graphs) for graphs in trajectories]
    for graphs, sequence in zip(trajectories, sequences):
        assert torch.equal(sequence.rows[sequence.node_row], torch.cat([g.x for g in graphs]))
        assert len(sequence.rows) < len(sequence.node_row)
    steps = max(lengths)
    empty = empty_graph(4)
    padded = [trajectories[b][t] if t < lengths[b] else empty for t in range(steps) for b in range(len(lengths))]
    ours, reference = sequence_batch(sequences, steps), graph_batch(padded)
    assert torch.equal(ours.x[ours.node_row], reference.x)
    for key in ("edge_index", "batch", "ptr"):
        assert torch.equal(ours[key], reference[key]), key


def test_collated_batch_with_distinct_rows_trains_like_the_plain_graph_batch():
    """``collate``'s graphs (``sequence_batch``, each repeated row projected once) against the same
    graphs node by node (``graph_batch``): outputs, loss and gradients, dropout on."""
    torch.manual_seed(0)
    config = _config("vsgm")
    generator = torch.Generator().manual_seed(4)
    batch, targets = _batch(config)
    steps, size = batch.prev_actions.shape
    plain = {}
    for name in ("current", "global", "map"):
        trajectories = [_growing_graphs(n, config.node_dims[name], generator) for n in LENGTHS]
        batch.graphs[name] = sequence_batch([GraphSequence.of(graphs) for graphs in trajectories], steps)
        empty = empty_graph(config.node_dims[name])
        plain[name] = graph_batch(
            [trajectories[b][t] if t < LENGTHS[b] else empty for t in range(steps) for b in range(size)]
        )
    policy = build_policy(config).train()
    output, loss, grads = _loss_and_grads(policy, batch, targets, lambda p, b: p(b))
    reference, reference_loss, reference_grads = _loss_and_grads(
        policy, replace(batch, graphs=batch.graphs | plain), targets, lambda p, b: p(b)
    )
    for name in ("action_logits", "class_logits", "subgoal_progress", "progress"):
        torch.testing.assert_close(getattr(output, name), getattr(reference, name), rtol=RTOL, atol=ATOL)
    torch.testing.assert_close(loss, reference_loss, rtol=RTOL, atol=ATOL)
    assert grads.keys() == reference_grads.keys()
    for name, grad in grads.items():
        torch.testing.assert_close(grad, reference_grads[name], rtol=RTOL, atol=ATOL, msg=f"gradient of {name}")


def test_lstm_gates_node_equals_the_cell_it_replaces():
    generator = torch.Generator().manual_seed(6)
    gates = torch.randn(3, 8, generator=generator, dtype=torch.float64, requires_grad=True)
    c = torch.randn(3, 2, generator=generator, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(_LSTMGates.apply, (gates, c))
    i, f, g, o = gates.chunk(4, 1)
    c_next = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
    for mine, expected in zip(_LSTMGates.apply(gates, c), (torch.sigmoid(o) * torch.tanh(c_next), c_next)):
        torch.testing.assert_close(mine, expected)


def test_attention_sums_the_tokens_with_their_weights():
    torch.manual_seed(0)
    attention = ScaledDotAttention(key_dim=6, query_dim=4)
    tokens, mask = torch.randn(3, 5, 6), torch.tensor([[True] * 5, [True] * 3 + [False] * 2, [True] + [False] * 4])
    attended, weights = attention.attend(attention.prepare(tokens, mask), torch.randn(3, 4))
    assert not weights[~mask].any()
    torch.testing.assert_close(attended, (weights.unsqueeze(-1) * tokens).sum(1), rtol=RTOL, atol=ATOL)
