"""Algorithm 3 of the VSGM paper: the Spatial Semantic Map M_t (s x s x c) and its graph G^M_t.

    for each object O, for each of its pixels (i, j):  depth <- I^d_t(i, j);
        (u, v) <- depth . M^T  (camera view -> top-down);   M_t(u, v, c) <- O's class c

The map here has two levels, so that it accumulates over the episode and yet stays egocentric:

* a world-frame memory: every perceived object pixel (every ``pixel_stride``-th row and column)
  is back-projected with depth, intrinsics and the camera pose, and counted per class in a
  ``world_cell`` grid of the floor (x, y) around where the episode started;
* the s x s egocentric map M_t: that memory seen from the agent's current pose, agent-centred
  (the agent stands in cell (s/2, s/2), row 0 is farthest ahead, columns run left to right) and
  heading-aligned, each cell ``cell`` metres wide. Cell (i, j) holds class c when at least
  ``min_points`` points of c fall in it.

G^M_t follows the paper's Appendix: the s x s x c layered grid in which layers of a cell are linked
and the first layer links 4-neighbours, of which only occupied nodes are embedded. The layers of a
cell are collapsed into one node per occupied cell, whose feature holds which layers (classes)
are occupied: ``features="occupancy"`` gives x = class flags (c) || cell coordinates in [-1, 1]
(2); ``features="word"`` gives x = mean feat^word of the cell's classes (384) || coordinates, the
word part of feat^N that the paper puts in the map's nodes. Edges link 4-neighbouring occupied
cells. The pose is the scene graph's ``agent_pose`` (x, y, yaw), which perception reads from the
observation's ``agent_pose`` as the VSGM code reads the simulator's agent pose.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch_geometric.data import Data

from vsgm_bench.agents.perception import SceneGraph, class_vocabulary, word_vectors

FEATURES = ("occupancy", "word")


class SpatialSemanticMap:
    """M_t and G^M_t (Algorithm 3).

    Args:
        size: s, the egocentric map's side in cells (the paper's s = 10).
        cell: side of an egocentric cell in metres (0.5: the map spans 5 m, twice ALFRED's step of
            0.25 m per cell, so that a room's worth of objects around the agent fits).
        num_classes: c (default: the vocabulary size).
        features: node features of the graph, ``"occupancy"`` or ``"word"`` (see the module doc).
        min_points: points of a class a cell needs to count as holding it.
        world_cell: resolution of the world-frame memory (divides ``cell``).
        world_extent: side in metres of the world-frame memory, centred on the first pose.
        pixel_stride: every this many rows/columns of the frame are mapped.
    """

    def __init__(
        self,
        size: int = 10,
        cell: float = 0.5,
        num_classes: int | None = None,
        features: str = "occupancy",
        min_points: int = 3,
        world_cell: float = 0.25,
        world_extent: float = 24.0,
        pixel_stride: int = 2,
    ):
        if features not in FEATURES:
            raise ValueError(f"unknown features {features!r}; choose from {', '.join(FEATURES)}")
        if size < 2 or cell <= 0 or world_cell <= 0:
            raise ValueError("size must be >= 2, cell and world_cell > 0")
        self.size = int(size)
        self.cell = float(cell)
        self.num_classes = int(num_classes or len(class_vocabulary()))
        self.features = features
        self.min_points = int(min_points)
        self.world_cell = float(world_cell)
        self.world_cells = int(round(world_extent / world_cell))
        self.pixel_stride = int(pixel_stride)
        self.reset()

    def reset(self) -> None:
        """Empties the map (a new episode); the next update fixes the world memory's origin."""
        self.counts = np.zeros((self.world_cells, self.world_cells, self.num_classes), dtype=np.int32)
        """World-frame memory: points per (x cell, y cell, class)."""
        self.occupied = np.zeros((self.world_cells, self.world_cells), dtype=bool)
        self.origin: np.ndarray | None = None
        """World (x, y) of the memory's corner."""
        self.pose = (0.0, 0.0, 0.0)
        """The agent's (x, y, yaw) at the last update."""

    # ------------------------------------------------------------------ Algorithm 3
    def update(self, scene: SceneGraph) -> None:
        """Adds one frame: the perceived objects' points to the memory, and moves the map to the
        agent's pose."""
        self.move_to(scene.agent_pose)
        step = self.pixel_stride
        points, valid, classes = (
            scene.points[::step, ::step],
            scene.valid[::step, ::step],
            scene.class_map[::step, ::step],
        )
        keep = valid & (classes >= 0) & (classes < self.num_classes)
        self.add_points(points[keep], classes[keep])

    def move_to(self, pose: tuple[float, float, float]) -> None:
        """Moves the egocentric map to the agent's ``pose`` (x, y, yaw); the first pose of an episode
        fixes the world memory's origin, the memory centred on it."""
        self.pose = pose
        if self.origin is None:
            half = self.world_cells * self.world_cell / 2
            self.origin = np.floor((np.array(self.pose[:2]) - half) / self.world_cell) * self.world_cell

    def add_points(self, points: np.ndarray, classes: np.ndarray) -> None:
        """Counts world points (n, 3) of the given classes (n,) into the world-frame memory."""
        if self.origin is None:
            raise RuntimeError("the map has no origin yet: call update(scene) first")
        cells = np.floor((np.asarray(points)[:, :2] - self.origin) / self.world_cell).astype(np.int64)
        inside = np.all((cells >= 0) & (cells < self.world_cells), axis=1)
        cells, classes = cells[inside], np.asarray(classes, dtype=np.int64)[inside]
        flat = (cells[:, 0] * self.world_cells + cells[:, 1]) * self.num_classes + classes
        unique, counts = np.unique(flat, return_counts=True)
        self.counts.reshape(-1)[unique] += counts.astype(np.int32)
        self.occupied[cells[:, 0], cells[:, 1]] = True

    def channel_names(self) -> tuple[str, ...]:
        """The name of each of the c channels (the graph's node ``labels``): the vocabulary's classes."""
        return tuple(class_vocabulary()[: self.num_classes])

    # ------------------------------------------------------------------ the egocentric map
    def grid(self) -> np.ndarray:
        """(s, s, c) int32: points per class in each egocentric cell at the last pose."""
        out = np.zeros((self.size, self.size, self.num_classes), dtype=np.int32)
        if self.origin is None:
            return out
        wx, wy = np.nonzero(self.occupied)
        centres = self.origin + (np.stack([wx, wy], axis=1) + 0.5) * self.world_cell
        x, y, yaw = self.pose
        offset = centres - [x, y]
        forward = offset @ np.array([math.cos(yaw), math.sin(yaw)])
        right = offset @ np.array([math.sin(yaw), -math.cos(yaw)])
        half = self.size // 2
        rows = half - np.floor(forward / self.cell + 0.5).astype(np.int64)
        cols = half + np.floor(right / self.cell + 0.5).astype(np.int64)
        inside = (rows >= 0) & (rows < self.size) & (cols >= 0) & (cols < self.size)
        np.add.at(out, (rows[inside], cols[inside]), self.counts[wx[inside], wy[inside]])
        return out

    def class_flags(self) -> np.ndarray:
        """(s, s, c) bool: M_t, whether each cell holds each class."""
        return self.grid() >= self.min_points

    def class_grid(self) -> np.ndarray:
        """(s, s) int32: the dominant class of each cell, -1 where none is held (for replays)."""
        grid = self.grid()
        dominant = grid.argmax(axis=-1).astype(np.int32)
        return np.where(grid.max(axis=-1) >= self.min_points, dominant, -1).astype(np.int32)

    def as_data(self) -> Data:
        """G^M_t as PyG ``Data``: one node per occupied cell (row-major), ``x`` (see ``features``),
        4-neighbour ``edge_index`` (both directions), ``cells`` (N, 2) row/column, ``labels`` and
        ``class_ids`` of the dominant class."""
        grid = self.grid()
        flags = grid >= self.min_points
        rows, cols = np.nonzero(flags.any(axis=-1))
        coords = np.stack([rows, cols], axis=1).astype(np.float32) * (2.0 / (self.size - 1)) - 1.0
        cell_flags = flags[rows, cols].astype(np.float32)
        if self.features == "word":
            words = word_vectors()[: self.num_classes]
            semantic = cell_flags @ words / np.maximum(cell_flags.sum(axis=1, keepdims=True), 1.0)
        else:
            semantic = cell_flags
        x = np.concatenate([semantic, coords], axis=1).astype(np.float32)
        node = -np.ones((self.size, self.size), dtype=np.int64)
        node[rows, cols] = np.arange(len(rows))
        sources, targets = [], []
        for dr, dc in ((0, 1), (1, 0)):
            a = node[: self.size - dr, : self.size - dc]
            b = node[dr:, dc:]
            linked = (a >= 0) & (b >= 0)
            sources.extend(a[linked].tolist())
            targets.extend(b[linked].tolist())
        edge_index = torch.tensor([sources + targets, targets + sources], dtype=torch.long).reshape(2, -1)
        dominant = grid[rows, cols].argmax(axis=1)
        names = self.channel_names()
        return Data(
            x=torch.from_numpy(x),
            edge_index=edge_index,
            cells=torch.from_numpy(np.stack([rows, cols], axis=1).astype(np.int64)),
            labels=[names[c] for c in dominant],
            class_ids=torch.from_numpy(np.asarray(dominant, dtype=np.int64)),
            num_nodes=len(rows),
        )
