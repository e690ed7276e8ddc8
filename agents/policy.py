"""The policies: MOCA's two-stream decoder with VSGM's graph features (paper Fig. 3), and Seq2Seq.

``MocaPolicy`` follows MOCA (Singh et al. 2021) as VSGM extends it (``vnn5_graph_map.MOCAGRAPHMAP``):

- two language encoders, goal and step-by-step instructions, each a BiLSTM with self-attention
  that gives the decoder's initial state;
- per step, scaled dot attention over each language stream, and language-conditioned dynamic
  filters on the frozen backbone's frame features (3 filters → 3·h·w features);
- an action LSTM (instructions) whose head is LAPM over the 13 actions, and an object-class LSTM
  (goal) whose head is MOPM over the object classes;
- VSGM: the GraphEmbed readouts (Eq. 2) of the enabled graphs — prior, current, global, map —
  queried with the action LSTM's previous hidden state ``H^lang``, concatenated to both LSTMs'
  inputs. With no graphs enabled this is MOCA.

``Seq2SeqPolicy`` is ALFRED's Seq2Seq+PM with the object-class head in place of the mask decoder
(one encoder over goal ‖ instructions, a convolutional frame encoder, one LSTM).

Both expose ``forward(batch) -> PolicyOutput`` (teacher forcing over whole trajectories) and
``start``/``step`` for acting one observation at a time with the same code. ``forward`` (training,
validation) computes once per batch what does not depend on the recurrent state — the graphs'
Eq. 1 and the nodes' projections of Eq. 2, the language's attention keys and dynamic-filter heads,
the previous actions' embeddings, Seq2Seq's frame encoder, every step's dropout masks — runs only
the recurrence step by step, over the trajectories still running (padding is never computed),
reading the graphs of every reader with one query projection and one grouped readout per step
(``gnn.JoinedGraphs``),
sums the per-step layers' weight gradients once (``RecurrentWeights``) and applies the heads
(LAPM, MOPM, progress) once to every step's features. Its values are those of ``step`` at every
real step, dropout masks included: ``tests/test_batched_encoders.py`` checks outputs and
gradients against ``step`` over the whole padded batch.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn.utils.rnn import pack_padded_sequence, pad_packed_sequence
from torch_geometric.data import Batch

from vsgm_bench.agents.gnn import EncodedGraphs, GraphReader, JoinedGraphs, Linear
from vsgm_bench.agents.perception.backbone import VISUAL_DIM, feature_map_size
from vsgm_bench.envs.actions import ACTIONS
from vsgm_bench.envs.scene_builder import instance_class_names

GRAPH_NAMES = ("prior", "current", "global", "map")
"""The VSGM graphs, in the order their embeddings are concatenated."""


@dataclass
class PolicyConfig:
    """Sizes and switches of a policy; saved in every checkpoint.

    MOCA's sizes are demb 100, dhid 512 (decoder 1024); the defaults here are smaller so that
    behaviour cloning fits a 2-core CPU (docs/AGENTS.md lists what was used).
    """

    arch: str = "moca"
    """``"seq2seq"`` or ``"moca"`` (VSGM is ``"moca"`` with graphs)."""
    graphs: tuple[str, ...] = ()
    """Enabled VSGM graphs, a subset of ``GRAPH_NAMES`` (Table 4's ablation rows)."""
    vocab_size: int = 1
    num_actions: int = len(ACTIONS)
    """LAPM's outputs: ALFRED's 13 actions."""
    num_classes: int = field(default_factory=lambda: len(instance_class_names()))
    """MOPM's outputs: the ``instance_class`` table's classes."""
    frame_channels: int = VISUAL_DIM
    """Channels of the backbone's frame features."""
    frame_hw: tuple[int, int] = (feature_map_size(), feature_map_size())
    """Side of the backbone's frame features at ``BACKBONE_INPUT_SIZE``."""
    node_dims: dict[str, int] = field(default_factory=dict)
    """Node feature size of each enabled graph."""
    demb: int = 64
    dhid: int = 128
    """Encoder LSTM size per direction; the decoder LSTMs have ``2 * dhid``."""
    graph_hidden: int = 32
    graph_out: int = 64
    conv: str = "gcn"
    dropout: float = 0.3
    """MOCA's vis_dropout and hstate_dropout."""
    progress_aux: bool = True
    """MOCA's subgoal and overall progress heads (auxiliary losses)."""

    def __post_init__(self):
        if self.arch not in ("seq2seq", "moca"):
            raise ValueError(f"unknown policy architecture {self.arch!r}; choose 'seq2seq' or 'moca'")
        unknown = set(self.graphs) - set(GRAPH_NAMES)
        if unknown:
            raise ValueError(f"unknown graphs {sorted(unknown)}; choose from {', '.join(GRAPH_NAMES)}")
        if self.graphs and self.arch != "moca":
            raise ValueError("graphs are read by the MOCA decoder only (arch='moca')")
        missing = [g for g in self.graphs if g not in self.node_dims]
        if missing:
            raise ValueError(f"node_dims lacks the feature size of graphs {missing}")
        self.graphs = tuple(g for g in GRAPH_NAMES if g in self.graphs)
        self.frame_hw = tuple(self.frame_hw)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class PolicyBatch:
    """Padded trajectories, time-major: step ``t`` of trajectory ``b`` is ``[t, b]``."""

    goal: torch.Tensor
    """(B, Lg) goal token ids, 0-padded."""
    instructions: torch.Tensor
    """(B, Li) step-by-step instruction token ids, 0-padded."""
    frames: torch.Tensor
    """(T, B, C, h, w) backbone feature maps (float32, or the feature cache's float16: ``forward``
    converts the real steps' only)."""
    prev_actions: torch.Tensor
    """(T, B) the action before each step; ``num_actions`` marks the first step."""
    graphs: dict[str, Batch] = field(default_factory=dict)
    """Per enabled graph: T·B graphs, time-major (graph ``t * B + b``); the prior graph is one graph.
    A batch may hold each distinct node feature row once, with ``node_row`` (``features.sequence_batch``)."""
    lengths: torch.Tensor | None = None
    """(B,) real steps of each trajectory (the steps after them are padding, with empty graphs and
    ignored targets); None: every step is real."""

    def step_counts(self) -> torch.Tensor:
        """(B,) real steps of each trajectory; ValueError where a padded step holds graph nodes."""
        steps, size = self.prev_actions.shape
        if self.lengths is None:
            return torch.full((size,), steps)
        if self.lengths.shape != (size,) or int(self.lengths.min()) < 1 or int(self.lengths.max()) != steps:
            raise ValueError(
                f"lengths {self.lengths.tolist()} must give each of the {size} trajectories 1 to {steps} steps, "
                f"the longest {steps}"
            )
        padded = torch.arange(steps)[:, None] >= self.lengths[None, :]
        for name, graphs in self.graphs.items():
            if graphs.num_graphs == steps * size and graphs.ptr.diff().view(steps, size)[padded].any():
                raise ValueError(f"the {name} graphs of padded steps (after a trajectory's length) must be empty")
        return self.lengths


@dataclass
class PolicyOutput:
    action_logits: torch.Tensor
    """(T, B, num_actions) LAPM."""
    class_logits: torch.Tensor
    """(T, B, num_classes) MOPM."""
    subgoal_progress: torch.Tensor | None = None
    """(T, B) predicted fraction of subgoals done (MOCA's auxiliary head)."""
    progress: torch.Tensor | None = None
    """(T, B) predicted fraction of the trajectory done."""
    attention: dict[str, torch.Tensor] = field(default_factory=dict)
    """Per graph, GraphEmbed's node weights α of the last step (for replays)."""


class LanguageEncoder(nn.Module):
    """BiLSTM over token embeddings with self-attention (MOCA's ``enc_goal`` / ``enc_instr``)."""

    def __init__(self, embedding: nn.Embedding, dhid: int):
        super().__init__()
        self.embedding = embedding
        self.lstm = nn.LSTM(embedding.embedding_dim, dhid, batch_first=True, bidirectional=True)
        self.score = nn.Linear(2 * dhid, 1)

    def forward(self, tokens: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """tokens (B, L) -> per-token encodings (B, L, 2·dhid), pad mask (B, L), summary (B, 2·dhid)."""
        mask = tokens != 0
        lengths = mask.sum(1).clamp(min=1).cpu()
        packed = pack_padded_sequence(self.embedding(tokens), lengths, batch_first=True, enforce_sorted=False)
        encoded, _ = pad_packed_sequence(self.lstm(packed)[0], batch_first=True, total_length=tokens.shape[1])
        scores = self.score(encoded).squeeze(-1).masked_fill(~mask, -1e9)
        summary = (torch.softmax(scores, dim=1).unsqueeze(-1) * encoded).sum(1)
        return encoded, mask, summary


class ScaledDotAttention(nn.Module):
    """Attention of a decoder state over encoded tokens (MOCA's ``ScaledDotAttn``)."""

    def __init__(self, key_dim: int, query_dim: int, inner: int = 128):
        super().__init__()
        self.key = nn.Linear(key_dim, inner)
        self.query = nn.Linear(query_dim, inner)
        self.scale = math.sqrt(inner)

    def prepare(self, encoded: torch.Tensor, mask: torch.Tensor) -> EncodedLanguage:
        """The tokens with their keys, which do not change from step to step."""
        return EncodedLanguage(encoded, mask, self.key(encoded))

    def attend(
        self, language: EncodedLanguage, state: torch.Tensor, linear: Linear | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(the attended language (B, 2·dhid), the weights over the tokens (B, L)); ``linear``
        applies ``query`` (``DecoderState.linear``)."""
        query = self.query(state) if linear is None else linear(self.query, state)
        scores = (language.keys @ query.unsqueeze(-1)).squeeze(-1) / self.scale
        weights = torch.softmax(scores.masked_fill(~language.mask, -1e9), dim=1)
        # one batched product, forward and back, instead of a (B, L, 2·dhid) product and its sum
        return (weights.unsqueeze(1) @ language.tokens).squeeze(1), weights


class DynamicFilters(nn.Module):
    """MOCA's language-guided dynamic convolution: 3 filters from the attended language, each
    dotted with every spatial feature of the frame, scaled by √C → 3·h·w features."""

    def __init__(self, lang_dim: int, channels: int, filters: int = 3):
        super().__init__()
        self.heads = nn.Linear(lang_dim, filters * channels)
        self.filters, self.channels = filters, channels

    def forward(self, frame: torch.Tensor, lang: torch.Tensor) -> torch.Tensor:
        return self.respond(frame, self.heads(lang))

    def respond(self, frame: torch.Tensor, heads: torch.Tensor) -> torch.Tensor:
        """The features from ``heads`` = ``self.heads(lang)``, the filters before tanh."""
        kernels = nn.functional.normalize(torch.tanh(heads).view(-1, self.filters, self.channels), dim=-1)
        responses = kernels @ frame.flatten(2) / math.sqrt(self.channels)
        return responses.flatten(1)


class FrameEncoder(nn.Module):
    """ALFRED's ``ResnetVisualEncoder``: 1×1 convolutions C→256→64 and a linear layer."""

    def __init__(self, channels: int, hw: tuple[int, int], out_dim: int):
        super().__init__()
        self.convs = nn.Sequential(nn.Conv2d(channels, 256, 1), nn.ReLU(), nn.Conv2d(256, 64, 1), nn.ReLU())
        self.fc = nn.Linear(64 * hw[0] * hw[1], out_dim)

    def forward(self, frame: torch.Tensor) -> torch.Tensor:
        return self.fc(self.convs(frame).flatten(1))


Rows = torch.Tensor | slice
"""Rows of a batch: indices, or its first rows (``slice(0, n)``: views, no copies)."""


@dataclass
class EncodedLanguage:
    """One language stream as the decoder attends to it (``LanguageEncoder`` and the attention's
    keys, computed once per episode or batch)."""

    tokens: torch.Tensor
    """(B, L, 2·dhid) per-token encodings."""
    mask: torch.Tensor
    """(B, L) True at real tokens."""
    keys: torch.Tensor
    """(B, L, inner) ``ScaledDotAttention.key`` of the tokens."""
    filter_heads: torch.Tensor | None = None
    """(B', L, filters·C) ``DynamicFilters.heads`` of every token, when teacher forcing: the heads
    are affine and the attention weights sum to 1, so the heads of the attended language are the
    attention-weighted sum of these rows (a (B, L)·(B, L, 3·C) product per step instead of a
    (B, 2·dhid)·(2·dhid, 3·C) one). Its first B rows are the B tokens' (``RecurrentWeights.mix``
    reads as many as a step has), so that a batch's first rows keep the one tensor of them all."""

    def select(self, rows: Rows) -> EncodedLanguage:
        """The rows ``rows``; the first ones (a slice) as views, the filter heads' tensor unchanged."""
        heads = self.filter_heads if self.filter_heads is None or isinstance(rows, slice) else self.filter_heads[rows]
        return EncodedLanguage(self.tokens[rows], self.mask[rows], self.keys[rows], heads)


class _StepGradients:
    """What one linear layer saw at every step of a recurrence: its inputs and output gradients."""

    def __init__(self):
        self.inputs: list[torch.Tensor] = []
        self.grads: list[torch.Tensor] = []


class _SumStepGradients(torch.autograd.Function):
    """A zero that every step of the layer reads; its backward runs once all the steps' have (it
    waits for all its consumers) and returns the weight and bias gradients summed over the steps."""

    @staticmethod
    def forward(ctx, weight: torch.Tensor, bias: torch.Tensor, record: _StepGradients) -> torch.Tensor:
        ctx.record = record
        return weight.new_zeros(())

    @staticmethod
    def backward(ctx, _):
        grads, inputs = torch.cat(ctx.record.grads), torch.cat(ctx.record.inputs)
        ctx.record.grads.clear()
        ctx.record.inputs.clear()
        return grads.T @ inputs, grads.sum(0), None


class _StepLinear(torch.autograd.Function):
    """``x · Wᵀ + b`` at one step; its backward returns the input's gradient and records the
    input and output gradient for ``_SumStepGradients``."""

    @staticmethod
    def forward(
        ctx, x: torch.Tensor, token: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor, record: _StepGradients
    ) -> torch.Tensor:
        ctx.save_for_backward(x, weight)
        ctx.record = record
        return nn.functional.linear(x, weight, bias)

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        x, weight = ctx.saved_tensors
        ctx.record.inputs.append(x)
        ctx.record.grads.append(grad)
        return grad @ weight, grad.new_zeros(()), None, None, None


class _SumStepMixtures(torch.autograd.Function):
    """``_SumStepGradients`` for ``RecurrentWeights.mix``: the gradient of the mixed rows summed
    over the steps, one batched product (the steps that mixed fewer rows padded with zero weights)."""

    @staticmethod
    def forward(ctx, values: torch.Tensor, record: _StepGradients) -> torch.Tensor:
        ctx.record = record
        ctx.rows = values.shape[0]
        return values.new_zeros(())

    @staticmethod
    def backward(ctx, _):
        inputs, grads = ctx.record.inputs, ctx.record.grads
        weights = inputs[0].new_zeros(len(inputs), ctx.rows, inputs[0].shape[1])
        mixed = grads[0].new_zeros(len(grads), ctx.rows, grads[0].shape[1])
        for t, (w, g) in enumerate(zip(inputs, grads)):
            weights[t, : len(w)], mixed[t, : len(g)] = w, g
        ctx.record.grads.clear()
        ctx.record.inputs.clear()
        return weights.permute(1, 2, 0) @ mixed.transpose(0, 1), None


class _StepMix(torch.autograd.Function):
    """``Σ_l weights_l · values_l`` per row at one step (the first ``len(weights)`` rows of
    ``values``); records the weights and output gradient for ``_SumStepMixtures``."""

    @staticmethod
    def forward(
        ctx, weights: torch.Tensor, token: torch.Tensor, values: torch.Tensor, record: _StepGradients
    ) -> torch.Tensor:
        values = values[: len(weights)]
        ctx.save_for_backward(weights, values)
        ctx.record = record
        return (weights.unsqueeze(1) @ values).squeeze(1)

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        weights, values = ctx.saved_tensors
        ctx.record.inputs.append(weights)
        ctx.record.grads.append(grad)
        # (B, 1, D) x (B, D, L) reads ``values`` row-major: 9x faster than (B, L, D) x (B, D, 1)
        return (grad.unsqueeze(1) @ values.transpose(1, 2)).squeeze(1), grad.new_zeros(()), None, None


class _LSTMGates(torch.autograd.Function):
    """An LSTM cell's state update from its gates (PyTorch's order: input, forget, cell, output),
    ``c' = σ(f)·c + σ(i)·tanh(g)``, ``h' = σ(o)·tanh(c')``, as one autograd node: its backward is the
    chain rule of the same ten operations written out, instead of the engine visiting each."""

    @staticmethod
    def forward(ctx, gates: torch.Tensor, c: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        i, f, g, o = gates.chunk(4, 1)
        i, f, g, o = torch.sigmoid(i), torch.sigmoid(f), torch.tanh(g), torch.sigmoid(o)
        c_next = f * c + i * g
        squashed = torch.tanh(c_next)
        ctx.save_for_backward(i, f, g, o, c, squashed)
        return o * squashed, c_next

    @staticmethod
    def backward(ctx, grad_h: torch.Tensor, grad_c: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        i, f, g, o, c, squashed = ctx.saved_tensors
        grad_c = grad_c + grad_h * o * (1 - squashed * squashed)
        grad_gates = torch.cat(
            [
                grad_c * g * i * (1 - i),
                grad_c * c * f * (1 - f),
                grad_c * i * (1 - g * g),
                grad_h * squashed * o * (1 - o),
            ],
            1,
        )
        return grad_gates, grad_c * f


class RecurrentWeights:
    """The linear layers a recurrence applies at every step, with their weight gradients computed
    once per batch: autograd would compute a (out × in) weight gradient per step from a handful of
    rows and add it up, which is most of a backward pass for MOCA's dynamic filters (256 → 3·1280)
    and LSTM cells; here every step's inputs and output gradients are kept and multiplied once.
    The gradients are the same sums in another order."""

    def __init__(self):
        self._layers: dict[int, tuple[torch.Tensor, torch.Tensor, _StepGradients]] = {}
        """id of the weight (or mixed rows) -> (it, kept alive so that the id stays its own, the
        zero its steps read, their record)."""

    def linear(self, weight: torch.Tensor, bias: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        if id(weight) not in self._layers:
            record = _StepGradients()
            self._layers[id(weight)] = (weight, _SumStepGradients.apply(weight, bias, record), record)
        _, token, record = self._layers[id(weight)]
        return _StepLinear.apply(x, token, weight.detach(), bias.detach(), record)

    def mix(self, values: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
        """(B', L, D) rows that stay the same over the steps, (B, L) one step's weights of their first
        B rows (B <= B') -> (B, D)."""
        if id(values) not in self._layers:
            record = _StepGradients()
            self._layers[id(values)] = (values, _SumStepMixtures.apply(values, record), record)
        _, token, record = self._layers[id(values)]
        return _StepMix.apply(weights, token, values.detach(), record)


@dataclass
class DecoderState:
    """Recurrent state between steps (one per policy stream) and the encoded language."""

    lstm: dict[str, tuple[torch.Tensor, torch.Tensor]]
    language: dict[str, EncodedLanguage]
    rows: Rows | None = None
    """Which trajectories of the batch the state holds, in order (the ones still running); None:
    all of them."""
    masks: dict[str, torch.Tensor] | None = None
    """This step's dropout masks of the rows held, per stream (``_PolicyBase.dropout_masks``);
    None: dropout draws them."""
    weights: RecurrentWeights | None = None
    """Set while training on whole trajectories: the per-step layers' weight gradients are summed
    once (``RecurrentWeights``); None: plain layers (acting, validation)."""

    def select(self, keep: Rows) -> DecoderState:
        """The state of the rows ``keep`` (indices into the rows held now, or the first of them) only."""
        rows = keep if self.rows is None or isinstance(self.rows, slice) else self.rows[keep]
        return DecoderState(
            {s: (h[keep], c[keep]) for s, (h, c) in self.lstm.items()},
            {s: language.select(keep) for s, language in self.language.items()},
            rows,
            weights=self.weights,
        )

    def linear(self, layer: nn.Linear, x: torch.Tensor) -> torch.Tensor:
        return self.affine(x, layer.weight, layer.bias)

    def affine(self, x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
        """``x · weightᵀ + bias`` (``gnn.Affine``), through ``weights`` where set (``weight`` then the
        same tensor at every step)."""
        return nn.functional.linear(x, weight, bias) if self.weights is None else self.weights.linear(weight, bias, x)

    def lstm_cell(
        self, cell: nn.LSTMCell, x: torch.Tensor, hx: tuple[torch.Tensor, torch.Tensor]
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``cell(x, hx)``; with ``weights``, the same gates (PyTorch's ``LSTMCell``: input, forget,
        cell, output) from ``RecurrentWeights`` linears."""
        if self.weights is None:
            return cell(x, hx)
        h, c = hx
        gates = self.weights.linear(cell.weight_ih, cell.bias_ih, x) + self.weights.linear(
            cell.weight_hh, cell.bias_hh, h
        )
        return _LSTMGates.apply(gates, c)


StepGraphs = dict[str, EncodedGraphs] | JoinedGraphs
"""One step's encoded graphs as ``recurrent_step`` reads them: per graph (``step``), or joined (``forward``)."""
StepFeatures = tuple[torch.Tensor, torch.Tensor]
"""What the heads read after a decoder step: LAPM's and the progress heads' context, MOPM's input."""


class _PolicyBase(nn.Module):
    """What both policies share: token embeddings, action embeddings, heads and the time loop."""

    streams: tuple[str, ...]
    """The LSTM streams, in the order a step applies dropout to their states."""

    def __init__(self, config: PolicyConfig):
        super().__init__()
        self.config = config
        self.embedding = nn.Embedding(config.vocab_size, config.demb, padding_idx=0)
        self.action_embedding = nn.Embedding(config.num_actions + 1, config.demb)
        self.dropout = SeededDropout(config.dropout)
        self.dec = 2 * config.dhid

    def action_scores(self, features: torch.Tensor) -> torch.Tensor:
        """LAPM: a projection dotted with the embeddings of the 13 actions (ALFRED's actor)."""
        return self.actor(features) @ self.action_embedding.weight[: self.config.num_actions].T

    def forward(self, batch: PolicyBatch) -> PolicyOutput:
        """Teacher forcing over ``batch``; outputs at padded steps are zeros."""
        steps, size = batch.prev_actions.shape
        lengths = batch.step_counts()
        state = self.start(batch.goal, batch.instructions)
        if torch.is_grad_enabled():
            self.prepare_training(state)
        encoded = self.encode_graphs(batch.graphs)
        running = [(lengths > t).nonzero().squeeze(1) for t in range(steps)]
        # trajectories in decreasing length (as ``collate`` orders them): the running ones are always
        # the batch's first, and their rows are views (no copies of the language, masks or frames);
        # their masks are the first rows of the whole batch's, drawn alone
        first = bool((lengths[1:] <= lengths[:-1]).all())
        picked = [slice(None) if len(rows) == size else slice(0, len(rows)) if first else rows for rows in running]
        masks = self.dropout_masks(batch.frames, [len(rows) for rows in running] if first else None)
        slot = torch.cat([t * size + rows for t, rows in enumerate(running)])
        frames = [batch.frames[t][rows] for t, rows in enumerate(picked)]
        if masks is None:
            frames = [frame.float() for frame in frames]
        else:
            frames = [
                self.dropout.masked(frame, mask if first else mask[rows])
                for frame, mask, rows in zip(frames, masks.pop("frame"), picked)
            ]
        visual = self.step_frame_features(frames)
        prev = self.action_embedding(batch.prev_actions.flatten()[slot]).split([len(rows) for rows in running])
        by_step = self.join_graphs(encoded, steps, size)
        features, attention = [], {}
        row_of, held = None, size
        for t, rows in enumerate(running):
            if len(rows) < held:
                if first:
                    state = state.select(picked[t])
                else:
                    still = (lengths if state.rows is None else lengths[state.rows]) > t
                    state = state.select(still.nonzero().squeeze(1))
                    row_of = torch.full((size,), -1).index_put_((rows,), torch.arange(len(rows)))
                held = len(rows)
            if masks is not None:
                state.masks = {s: m[t] if first or state.rows is None else m[t][state.rows] for s, m in masks.items()}
            graphs = by_step[t] if row_of is None else by_step[t].renumbered(row_of)
            out, attention = self.recurrent_step(state, visual[t], prev[t], graphs)
            features.append(out)
        heads = self.heads(tuple(torch.cat(part) for part in zip(*features)))
        padded = [None if h is None else _unpack(h, slot, steps, size) for h in heads]
        return PolicyOutput(*padded, attention)

    def step(
        self, state: DecoderState, frame: torch.Tensor, prev_action: torch.Tensor, graphs: dict[str, EncodedGraphs]
    ) -> PolicyOutput:
        """One decoder step; updates ``state`` in place. ``graphs``: this step's encoded graphs
        (``encode_graph``, or ``EncodedGraphs.at_step`` of a time-major batch)."""
        visual = self.frame_features(self.dropout(frame))
        features, attention = self.recurrent_step(state, visual, self.action_embedding(prev_action), graphs)
        return PolicyOutput(*self.heads(features), attention)

    def frame_features(self, frames: torch.Tensor) -> torch.Tensor:
        """What a step reads of its (dropped-out) frame features, for any number of frames."""
        return frames

    def step_frame_features(self, frames: list[torch.Tensor]) -> list[torch.Tensor]:
        """``frame_features`` of each step's frames (``forward``): the frames themselves, step by step
        (no batch-sized copy of them is made)."""
        return frames

    def recurrent_step(
        self, state: DecoderState, visual: torch.Tensor, prev: torch.Tensor, graphs: StepGraphs
    ) -> tuple[StepFeatures, dict[str, torch.Tensor]]:
        """The recurrence of one step (``visual``: ``frame_features`` of the frame, ``prev``: the
        previous action's embedding, ``graphs``: the step's encoded graphs) -> what the heads read and
        the graphs' attention α; updates ``state`` in place."""
        raise NotImplementedError

    def heads(
        self, features: StepFeatures
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None, torch.Tensor | None]:
        """LAPM, MOPM and the progress heads of any number of steps' features."""
        context, class_input = features
        return (self.action_scores(context), self.classifier(class_input), *self.progress_heads(context))

    def prepare_training(self, state: DecoderState) -> None:
        """Teacher forcing with gradients: the per-step layers' weight gradients are summed once."""
        state.weights = RecurrentWeights()

    def dropout_masks(
        self, frames: torch.Tensor, rows: list[int] | None = None
    ) -> dict[str, list[torch.Tensor]] | None:
        """The dropout masks (``SeededDropout.mask``) of every step of a batch: per step, (B, ...) for
        ``frame`` and each stream's state, drawn in the order the steps would draw them (the frame,
        then ``streams``), so that they are the per-step ones; with ``rows``, only the first
        ``rows[t]`` rows of step ``t``'s (the same values). None without dropout."""
        if not self.training or self.dropout.p == 0:
            return None
        shape = tuple(frames.shape[1:])
        drawn = [
            [self.dropout.mask(shape, n)] + [self.dropout.mask((shape[0], self.dec), n) for _ in self.streams]
            for n in (rows or [shape[0]] * frames.shape[0])
        ]
        return {name: [step[i] for step in drawn] for i, name in enumerate(("frame", *self.streams))}

    def drop(self, x: torch.Tensor, state: DecoderState, stream: str) -> torch.Tensor:
        """Dropout on a stream's state, with the step's mask where ``state`` holds one."""
        return self.dropout(x) if state.masks is None else self.dropout.masked(x, state.masks[stream])

    def encode_graphs(self, graphs: dict[str, Batch]) -> dict[str, EncodedGraphs]:
        return {}

    def join_graphs(self, encoded: dict[str, EncodedGraphs], steps: int, size: int) -> list[JoinedGraphs]:
        """``encoded`` (``encode_graphs`` of a time-major batch) as ``forward``'s steps read them."""
        return JoinedGraphs.by_step({}, encoded, steps, size)

    def progress_heads(self, features: torch.Tensor) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        if not self.config.progress_aux:
            return None, None
        return torch.sigmoid(self.subgoal_head(features)).squeeze(-1), torch.sigmoid(
            self.progress_head(features)
        ).squeeze(-1)


class MocaPolicy(_PolicyBase):
    """MOCA's decoder; with ``config.graphs`` it is VSGM's (paper Fig. 3)."""

    streams = ("goal", "instr")

    def __init__(self, config: PolicyConfig):
        super().__init__(config)
        c = config
        lang, dframe = 2 * c.dhid, 3 * c.frame_hw[0] * c.frame_hw[1]
        self.readers = nn.ModuleDict(
            {
                g: GraphReader(c.node_dims[g], self.dec, c.graph_hidden, c.graph_hidden, c.graph_out, c.conv)
                for g in c.graphs
            }
        )
        graph_dim = c.graph_out * len(c.graphs)
        self.encoders = nn.ModuleDict({s: LanguageEncoder(self.embedding, c.dhid) for s in ("goal", "instr")})
        self.attention = nn.ModuleDict({s: ScaledDotAttention(lang, self.dec) for s in ("goal", "instr")})
        self.filters = nn.ModuleDict({s: DynamicFilters(lang, c.frame_channels) for s in ("goal", "instr")})
        self.cells = nn.ModuleDict(
            {s: nn.LSTMCell(dframe + lang + c.demb + graph_dim, self.dec) for s in ("goal", "instr")}
        )
        context = self.dec + dframe + lang + c.demb
        self.actor = nn.Linear(context, c.demb)
        self.classifier = nn.Sequential(nn.Linear(self.dec, self.dec), nn.ReLU(), nn.Linear(self.dec, c.num_classes))
        if c.progress_aux:
            self.subgoal_head = nn.Linear(context, 1)
            self.progress_head = nn.Linear(context, 1)

    def start(self, goal: torch.Tensor, instructions: torch.Tensor) -> DecoderState:
        language, lstm = {}, {}
        for stream, tokens in (("goal", goal), ("instr", instructions)):
            encoded, mask, summary = self.encoders[stream](tokens)
            language[stream] = self.attention[stream].prepare(encoded, mask)
            lstm[stream] = (summary, torch.zeros_like(summary))
        return DecoderState(lstm, language)

    def prepare_training(self, state: DecoderState) -> None:
        """Also the dynamic filters' heads of every token (``EncodedLanguage.filter_heads``)."""
        super().prepare_training(state)
        for stream, language in state.language.items():
            language.filter_heads = self.filters[stream].heads(language.tokens)

    def encode_graphs(self, graphs: dict[str, Batch]) -> dict[str, EncodedGraphs]:
        missing = [g for g in self.config.graphs if g not in graphs]
        if missing:
            raise ValueError(f"the policy reads graphs {list(self.config.graphs)} but the batch lacks {missing}")
        return {g: self.encode_graph(g, graphs[g]) for g in self.config.graphs}

    def encode_graph(self, name: str, graphs: Batch) -> EncodedGraphs:
        """Eq. 1 for the graphs of one kind (the prior graph is one graph that every step shares)."""
        return self.readers[name].encode(graphs, shared=name == "prior")

    def read_graphs(
        self, state: DecoderState, graphs: StepGraphs
    ) -> tuple[list[torch.Tensor], dict[str, torch.Tensor]]:
        """Eq. 2 of every enabled graph queried by the action LSTM's previous hidden state ``H^lang``
        -> (the ``X^GE`` in ``config.graphs`` order, α per graph); the joined graphs of ``forward``
        with their readers' ``W_3`` stacked into one projection."""
        lang_hidden = state.lstm["instr"][0]
        if not isinstance(graphs, JoinedGraphs):
            reads = {g: self.readers[g].read(graphs[g], lang_hidden, state.linear) for g in self.config.graphs}
        else:
            reads = {g: self.readers[g].read(e, lang_hidden, state.linear) for g, e in graphs.shared.items()}
            reads |= graphs.read(lang_hidden, self.config.graph_out, state.affine)
        return [reads[g][0] for g in self.config.graphs], {g: reads[g][1] for g in self.config.graphs}

    def join_graphs(self, encoded: dict[str, EncodedGraphs], steps: int, size: int) -> list[JoinedGraphs]:
        return JoinedGraphs.by_step(self.readers, encoded, steps, size)

    def recurrent_step(
        self, state: DecoderState, frame: torch.Tensor, prev: torch.Tensor, graphs: StepGraphs
    ) -> tuple[StepFeatures, dict[str, torch.Tensor]]:
        """Both LSTMs' step (MOCA's ``step``; ``frame``: the dropped-out frame features) with the
        graph readouts of Eq. 2 (``read_graphs``)."""
        graph_features, attention = self.read_graphs(state, graphs)
        for stream in self.streams:
            h, c = state.lstm[stream]
            language = state.language[stream]
            attended, weights = self.attention[stream].attend(language, h, state.linear)
            if language.filter_heads is None:
                visual = self.filters[stream](frame, attended)
            else:
                visual = self.filters[stream].respond(frame, state.weights.mix(language.filter_heads, weights))
            inputs = torch.cat([visual, attended, prev, *graph_features], dim=-1)
            h, c = state.lstm_cell(self.cells[stream], inputs, (h, c))
            state.lstm[stream] = (self.drop(h, state, stream), c)
            if stream == "instr":  # LAPM's context: the action stream's
                context = torch.cat([h, visual, attended, prev], dim=-1)
        return (context, state.lstm["goal"][0]), attention


class Seq2SeqPolicy(_PolicyBase):
    """ALFRED's Seq2Seq+PM: one encoder over goal ‖ instructions, a frame encoder, one LSTM."""

    streams = ("lang",)

    def __init__(self, config: PolicyConfig, dframe: int = 256):
        super().__init__(config)
        c = config
        lang = 2 * c.dhid
        self.encoder = LanguageEncoder(self.embedding, c.dhid)
        self.attention = ScaledDotAttention(lang, self.dec)
        self.frame_encoder = FrameEncoder(c.frame_channels, c.frame_hw, dframe)
        self.cell = nn.LSTMCell(dframe + lang + c.demb, self.dec)
        context = self.dec + dframe + lang + c.demb
        self.actor = nn.Linear(context, c.demb)
        self.classifier = nn.Sequential(nn.Linear(context, self.dec), nn.ReLU(), nn.Linear(self.dec, c.num_classes))
        if c.progress_aux:
            self.subgoal_head = nn.Linear(context, 1)
            self.progress_head = nn.Linear(context, 1)

    def start(self, goal: torch.Tensor, instructions: torch.Tensor) -> DecoderState:
        tokens = _concatenate_padded(goal, instructions)
        encoded, mask, summary = self.encoder(tokens)
        return DecoderState(
            {"lang": (summary, torch.zeros_like(summary))},
            {"lang": self.attention.prepare(encoded, mask)},
        )

    def frame_features(self, frames: torch.Tensor) -> torch.Tensor:
        return self.frame_encoder(frames)

    def step_frame_features(self, frames: list[torch.Tensor]) -> list[torch.Tensor]:
        """The frame encoder over every step's frames at once."""
        return list(self.frame_encoder(torch.cat(frames)).split([len(frame) for frame in frames]))

    def recurrent_step(
        self, state: DecoderState, visual: torch.Tensor, prev: torch.Tensor, graphs: StepGraphs
    ) -> tuple[StepFeatures, dict[str, torch.Tensor]]:
        """ALFRED's Seq2Seq step (it reads no graphs); MOPM reads the same context as LAPM."""
        h, c = state.lstm["lang"]
        attended = self.attention.attend(state.language["lang"], h, state.linear)[0]
        h, c = state.lstm_cell(self.cell, torch.cat([visual, attended, prev], dim=-1), (h, c))
        state.lstm["lang"] = (self.drop(h, state, "lang"), c)
        context = torch.cat([h, visual, attended, prev], dim=-1)
        return (context, context), {}


class SeededDropout(nn.Dropout):
    """``nn.Dropout`` (zero an element with probability ``p``, scale the rest by ``1 / (1 - p)``) whose
    masks come from NumPy's PCG64 generator, seeded by one draw of torch's global generator per mask
    (so ``torch.manual_seed`` still fixes every mask): 32 random bits an element, kept where they are
    below ``(1 - p) · 2³²``. Torch's CPU dropout draws a double from its serial Mersenne Twister per
    element and its boolean-to-float products are scalar loops, ~5x the time of this; they were a
    sixth of a training step (the frame features' masks)."""

    def mask(self, shape: tuple[int, ...], rows: int | None = None) -> torch.Tensor:
        """One mask of ``shape`` (float32: ``1 / (1 - p)`` where kept, 0 where dropped); with ``rows``,
        only its first ``rows`` rows, the same values (the bits are drawn row after row), for what a
        batch would draw for its padding."""
        rows = shape[0] if rows is None else rows
        count = rows * math.prod(shape[1:])
        bits = np.random.PCG64(int(torch.randint(2**63 - 1, ()))).random_raw((count + 1) // 2).view(np.uint32)
        kept = bits[:count] < np.uint32(min(round((1 - self.p) * 2**32), 2**32 - 1))
        return torch.from_numpy(np.multiply(kept, np.float32(1 / (1 - self.p)), dtype=np.float32)).view(
            rows, *shape[1:]
        )

    def masked(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """``x`` (any float type) as float32 times ``mask``, in a new tensor."""
        return x.to(torch.float32, copy=True).mul_(mask)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or self.p == 0:
            return x
        return self.masked(x, self.mask(tuple(x.shape)))


def _unpack(values: torch.Tensor, slot: torch.Tensor, steps: int, batch: int) -> torch.Tensor:
    """Rows of the real steps (row ``i`` is step-major slot ``slot[i]`` = ``t * batch + b``) ->
    (steps, batch, ...) with zeros at the padded steps."""
    padded = values.new_zeros(steps * batch, *values.shape[1:]).index_copy(0, slot, values)
    return padded.view(steps, batch, *values.shape[1:])


def _concatenate_padded(first: torch.Tensor, second: torch.Tensor) -> torch.Tensor:
    """Row-wise concatenation of two 0-padded token batches, padding moved to the end."""
    rows = [torch.cat([a[a != 0], b[b != 0]]) for a, b in zip(first, second)]
    return nn.utils.rnn.pad_sequence(rows, batch_first=True)


def build_policy(config: PolicyConfig) -> _PolicyBase:
    return MocaPolicy(config) if config.arch == "moca" else Seq2SeqPolicy(config)
