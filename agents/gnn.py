"""The VSGM paper's graph networks: the GCN of Eq. 1 and the language-conditioned GraphEmbed of Eq. 2.

Every graph the agent keeps (prior, current, global, spatial map) is read by its own
``GraphReader`` = ``GraphEncoder`` (Eq. 1, node embeddings that do not depend on language, so
they are computed once for all the graphs of a batch of trajectories) followed by ``GraphEmbed``
(Eq. 2, an attention readout queried by the language LSTM's hidden state at every step).

The VSGM paper: Cheng Yu Tsai, Mu-Chun Su, "VSGM - Enhance robot task understanding ability
through visual semantic graph" (National Central University; no arXiv id published; code
https://github.com/roy402/VSGM).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace

import torch
from torch import nn
from torch_geometric.data import Batch
from torch_geometric.nn import GATConv, GCNConv
from torch_geometric.nn.conv.gcn_conv import gcn_norm
from torch_geometric.utils import scatter, softmax, to_torch_csr_tensor

Linear = Callable[[nn.Linear, torch.Tensor], torch.Tensor]
"""How a caller applies a linear layer at one step of a recurrence (plain ``layer(x)``, or a
version that sums the layer's weight gradient over the steps once)."""
Affine = Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]
"""``Linear`` for a weight and bias that are no layer's own: ``(x, weight, bias) -> x · weightᵀ + bias``."""


class GraphEncoder(nn.Module):
    """Eq. 1: ``h^i = softmax(Â · σ(Â · h^{i-1} · W_1) · W_2)``, two graph convolutions.

    The node features (``feat^N`` = feat^V ‖ A ‖ feat^word, 1687-d, or a map cell's features) are
    first projected to ``hidden`` (as VSGM's code shrinks word and visual features to 8-d each
    before its GCN), then ``W_1`` (``conv1``), σ = ReLU, ``W_2`` (``conv2``) and a softmax over the
    output features. ``Â`` is the normalised adjacency with self-loops, computed once per graph
    and shared by both ``GCNConv`` layers (each would otherwise normalise it again), a sparse matrix
    on large batches (``SPARSE_PRODUCT_EDGES``); with ``conv="gat"`` the two layers are graph
    attention layers instead.

    Args:
        in_dim: node feature size.
        hidden: projected and hidden size.
        out_dim: node embedding size ``h^i``.
        conv: ``"gcn"`` (the paper) or ``"gat"``.
        dropout: dropout on the projected features.
    """

    def __init__(self, in_dim: int, hidden: int = 32, out_dim: int = 32, conv: str = "gcn", dropout: float = 0.1):
        super().__init__()
        if conv not in ("gcn", "gat"):
            raise ValueError(f"unknown graph convolution {conv!r}; choose 'gcn' or 'gat'")
        self.project = nn.Sequential(nn.Linear(in_dim, hidden), nn.ReLU(), nn.Dropout(dropout))
        self.conv = conv
        if conv == "gcn":
            self.conv1, self.conv2 = GCNConv(hidden, hidden, normalize=False), GCNConv(hidden, out_dim, normalize=False)
        else:
            self.conv1, self.conv2 = GATConv(hidden, hidden), GATConv(hidden, out_dim)
        self.out_dim = out_dim

    def forward(self, x: torch.Tensor, edge_index: torch.Tensor, node_row: torch.Tensor | None = None) -> torch.Tensor:
        """Node embeddings ``h^i`` (N, out_dim) of the nodes of ``edge_index``; ``node_row`` (N,): node
        ``j``'s features are ``x[node_row[j]]`` (each distinct row projected once, ``GraphSequence``;
        dropout still draws a mask per node); None: row ``j``."""
        linear, relu, dropout = self.project
        h = relu(linear(x))
        h = dropout(h if node_row is None else h[node_row])
        if self.conv == "gat":
            return torch.softmax(self.conv2(torch.relu(self.conv1(h, edge_index)), edge_index), dim=-1)
        edge_index, weight = gcn_norm(edge_index, None, h.shape[0], add_self_loops=True)
        if edge_index.shape[1] < SPARSE_PRODUCT_EDGES:
            h = torch.relu(self.conv1(h, edge_index, weight))
            return torch.softmax(self.conv2(h, edge_index, weight), dim=-1)
        adjacency = _adjacency(edge_index, weight, h.shape[0])
        h = torch.relu(self.conv1(h, adjacency))
        return torch.softmax(self.conv2(h, adjacency), dim=-1)


SPARSE_PRODUCT_EDGES = 16_384
"""From this many edges (self-loops included) ``GraphEncoder`` sums each layer's messages as one product
of ``Â`` as a CSR matrix (a row per target node) instead of PyG's gather, product and scatter over
every edge: the same sums in another order. Measured on this machine, one thread: a layer pair forward
and back at a training batch's 180k edges 156 -> 50 ms (plus 36 ms to build the matrix, once for both
layers); forward only, where the graphs of one step are small (``act``), building the matrix costs more
than it saves: 0.73 against 1.02 ms at 80 edges, 2.4 against 3.1 ms at 8,000, and 17.2 against 8.3 ms
at 20,000."""


def _adjacency(edge_index: torch.Tensor, weight: torch.Tensor, nodes: int) -> torch.Tensor:
    """The weighted edges as a (nodes, nodes) CSR matrix whose row ``i`` holds the edges into node ``i``
    (PyG's ``adj_t``); torch's one-time notes that CSR tensors are a beta feature and skip their
    invariant checks (PyG's constructor does not ask for them) are not shown."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "Sparse CSR tensor support is in beta state", UserWarning)
        warnings.filterwarnings("ignore", "Sparse invariant checks are implicitly disabled", UserWarning)
        return to_torch_csr_tensor(edge_index.flip(0), weight, size=(nodes, nodes))


class GraphEmbed(nn.Module):
    """Eq. 2: ``X^GE = σ(Σ_j α_j · W_1 h_j)``, ``α = softmax_j(e_j)``, ``e_j = <W_2 h_j, W_3 H^lang>``.

    ``a`` is the inner product (the paper's suggestion and VSGM's ``WeightedSoftmaxSum``); σ is
    ReLU. The softmax runs over the nodes of each graph separately; a graph without nodes embeds
    to zeros and has no attention weights.

    Args:
        node_dim: size of the node embeddings ``h_j``.
        query_dim: size of the language hidden state ``H^lang``.
        out_dim: size of ``X^GE``.
    """

    def __init__(self, node_dim: int, query_dim: int, out_dim: int = 64):
        super().__init__()
        self.value = nn.Linear(node_dim, out_dim)  # W_1
        self.key = nn.Linear(node_dim, node_dim)  # W_2
        self.query = nn.Linear(query_dim, node_dim)  # W_3
        self.out_dim = out_dim

    def project(self, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The parts of Eq. 2 that do not depend on language: ``W_2 h_j`` (keys) and ``W_1 h_j``
        (values), computed once for the nodes of every step of a batch."""
        return self.key(h), self.value(h)

    def readout(
        self, keys: torch.Tensor, values: torch.Tensor, graph_of_node: torch.Tensor, query: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Eq. 2 from projected nodes: ``keys``, ``values`` (N, ·) of ``project``, ``graph_of_node``
        (N,) in [0, G), ``query`` (G, node_dim) = ``W_3 H^lang`` -> (``X^GE`` (G, out_dim), α (N,))."""
        graphs = query.shape[0]
        if keys.shape[0] == 0:
            return query.new_zeros(graphs, self.out_dim), keys.new_zeros(0)
        scores = (keys * query[graph_of_node]).sum(-1)
        if graphs == 1:  # what act() reads: the grouped softmax and sum are plain ones, at 2.5x the speed
            alpha = torch.softmax(scores, dim=0)
            return torch.relu((alpha.unsqueeze(-1) * values).sum(0, keepdim=True)), alpha
        alpha = softmax(scores, graph_of_node, num_nodes=graphs)
        pooled = scatter(alpha.unsqueeze(-1) * values, graph_of_node, dim=0, dim_size=graphs, reduce="sum")
        return torch.relu(pooled), alpha

    def readout_shared(
        self, keys: torch.Tensor, values: torch.Tensor, query: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Eq. 2 of one graph (N nodes) read with each of G queries: the same sums as ``readout``
        over G copies of the graph, as two matrix products -> ((G, out_dim), α (G, N))."""
        alpha = torch.softmax(query @ keys.T, dim=-1)
        return torch.relu(alpha @ values), alpha

    def forward(
        self, h: torch.Tensor, graph_of_node: torch.Tensor, lang_hidden: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``h`` (N, node_dim), ``graph_of_node`` (N,) in [0, G), ``lang_hidden`` (G, query_dim) ->
        (``X^GE`` (G, out_dim), attention α (N,))."""
        return self.readout(*self.project(h), graph_of_node, self.query(lang_hidden))


class GraphReader(nn.Module):
    """One graph type's GCN (Eq. 1) and readout (Eq. 2), over a time-major batch of graphs.

    ``encode`` takes the graphs of ``steps`` time steps × ``batch`` trajectories, ordered
    time-major (graph ``t * batch + b``), and embeds and projects all their nodes at once (one GCN
    call for the whole batch); ``read`` then embeds one step's graphs (``EncodedGraphs.at_step``)
    with the language state of that step.
    """

    def __init__(
        self, in_dim: int, query_dim: int, hidden: int = 32, node_dim: int = 32, out_dim: int = 64, conv: str = "gcn"
    ):
        super().__init__()
        self.encoder = GraphEncoder(in_dim, hidden, node_dim, conv)
        self.embed = GraphEmbed(node_dim, query_dim, out_dim)
        self.out_dim = out_dim

    def encode(self, graphs: Batch, shared: bool = False) -> EncodedGraphs:
        """Embeds every node; ``shared``: ``graphs`` holds one graph that every step and trajectory
        reads (the prior graph), encoded once instead of once per step."""
        nodes = self.encoder(graphs.x, graphs.edge_index, getattr(graphs, "node_row", None))
        keys, values = self.embed.project(nodes)
        return EncodedGraphs(keys, values, graphs.batch, graphs.ptr, shared)

    def read(
        self, encoded: EncodedGraphs, lang_hidden: torch.Tensor, linear: Linear | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(``X^GE`` (rows, out_dim), α over the nodes of one step's graphs: ``encoded`` holds
        that step's graphs, one per row of ``lang_hidden`` (``EncodedGraphs.at_step``); for a
        shared graph α is (rows, N)). ``linear`` applies ``W_3`` (default: the layer itself)."""
        query = self.embed.query(lang_hidden) if linear is None else linear(self.embed.query, lang_hidden)
        if encoded.shared:
            return self.embed.readout_shared(encoded.keys, encoded.values, query)
        return self.embed.readout(encoded.keys, encoded.values, encoded.graph_of_node, query)


@dataclass
class EncodedGraphs:
    """Projected node embeddings of a time-major batch of graphs with PyG's node→graph index and
    offsets."""

    keys: torch.Tensor
    """(N, node_dim) ``W_2 h_j`` of Eq. 2, ``h_j`` the node embeddings of Eq. 1."""
    values: torch.Tensor
    """(N, out_dim) ``W_1 h_j`` of Eq. 2."""
    graph_of_node: torch.Tensor
    """(N,) index of each node's graph in the batch."""
    ptr: torch.Tensor
    """(graphs + 1,) offsets of each graph's first node."""
    shared: bool = False
    """One graph read by every step of every trajectory."""

    def at_step(self, step: int, batch: int, row_of: torch.Tensor | None = None) -> EncodedGraphs:
        """The ``batch`` graphs of time step ``step`` (graphs ``step * batch`` to ``(step + 1) *
        batch - 1``), indexed from 0; a shared graph is every step's. ``row_of`` (batch,) renumbers
        the graphs when only some trajectories are still running (-1 for a finished one, whose
        graph must be empty): graph ``b`` becomes graph ``row_of[b]``."""
        if self.shared:
            return self
        first, last = step * batch, (step + 1) * batch
        start = int(self.ptr[first])
        stop = int(self.ptr[last])
        graph_of_node = self.graph_of_node[start:stop] - first
        if row_of is not None:
            graph_of_node = row_of[graph_of_node]
        return EncodedGraphs(
            self.keys[start:stop], self.values[start:stop], graph_of_node, self.ptr[first : last + 1] - start
        )


@dataclass
class JoinedGraphs:
    """One step's graphs of several readers side by side, for ``forward``'s teacher forcing: the
    readers' encoded nodes (``shared`` ones apart) reader after reader, so that Eq. 2 for all of
    them is one query projection (their ``W_3`` stacked), one grouped softmax and one sum per step
    instead of one of each per reader (``GraphReader.read``); the same sums, grouped by (row,
    reader) instead of by row."""

    names: tuple[str, ...]
    """The joined readers (none shared), in the order their nodes and features come."""
    keys: torch.Tensor
    """(N, node_dim) the step's nodes' ``W_2 h_j``, reader after reader."""
    values: torch.Tensor
    """(N, out_dim) their ``W_1 h_j``."""
    graph_of_node: torch.Tensor
    """(N,) each node's graph (the row of the decoder state reading it)."""
    reader_of_node: torch.Tensor
    """(N,) each node's reader, an index into ``names``."""
    sizes: list[int]
    """Nodes of each reader at this step."""
    query: tuple[torch.Tensor, torch.Tensor]
    """The joined readers' ``W_3`` and bias, stacked (the same tensors at every step of a batch)."""
    shared: dict[str, EncodedGraphs]
    """The readers whose one graph every row reads (the prior graph), read alone."""

    @classmethod
    def by_step(
        cls, readers: Mapping[str, GraphReader], encoded: dict[str, EncodedGraphs], steps: int, batch: int
    ) -> list[JoinedGraphs]:
        """``encoded`` (time-major, as ``GraphReader.encode`` gives it) joined step by step, from one
        gather and one split of the node tensors; ``readers``: the graphs' readers."""
        shared = {g: e for g, e in encoded.items() if e.shared}
        names = tuple(g for g, e in encoded.items() if not e.shared)
        parts = [encoded[g] for g in names]
        layers = [readers[g].embed.query for g in names]
        if not parts:
            empty, index = torch.zeros(0), torch.zeros(0, dtype=torch.long)
            return [cls(names, empty, empty, index, index, [], (empty, empty), shared)] * steps
        query = torch.cat([layer.weight for layer in layers]), torch.cat([layer.bias for layer in layers])
        graph = torch.cat([e.graph_of_node for e in parts])
        reader = torch.cat([torch.full((len(e.keys),), k) for k, e in enumerate(parts)])
        slot = (graph // batch) * len(parts) + reader
        order = torch.argsort(slot, stable=True)
        per_slot = torch.bincount(slot, minlength=steps * len(parts)).view(steps, len(parts))
        sizes = per_slot.sum(1).tolist()
        columns = (
            torch.cat([e.keys for e in parts])[order],
            torch.cat([e.values for e in parts])[order],
            (graph % batch)[order],
            reader[order],
        )
        split = zip(*(column.split(sizes) for column in columns))
        return [cls(names, *step, counts, query, shared) for step, counts in zip(split, per_slot.tolist())]

    def renumbered(self, row_of: torch.Tensor) -> JoinedGraphs:
        """The step's graphs with graph ``b`` renumbered ``row_of[b]`` (``EncodedGraphs.at_step``'s)."""
        return replace(self, graph_of_node=row_of[self.graph_of_node])

    def read(
        self, lang_hidden: torch.Tensor, out_dim: int, affine: Affine = nn.functional.linear
    ) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """Eq. 2 of every joined reader -> per reader (``X^GE`` (rows, out_dim), α over its nodes), as
        ``GraphReader.read`` gives them; ``affine(x, weight, bias)`` applies the stacked ``W_3``."""
        if not self.names:
            return {}
        query = affine(lang_hidden, *self.query)
        rows, readers = query.shape[0], len(self.names)
        queries = query.reshape(rows * readers, -1)
        group = self.graph_of_node * readers + self.reader_of_node
        scores = (self.keys * queries[group]).sum(-1)
        alpha = softmax(scores, group, num_nodes=rows * readers)
        pooled = scatter(alpha.unsqueeze(-1) * self.values, group, dim=0, dim_size=rows * readers, reduce="sum")
        features = torch.relu(pooled).view(rows, readers, out_dim).unbind(1)
        return dict(zip(self.names, zip(features, alpha.split(self.sizes))))
