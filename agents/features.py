"""What a learned agent computes from observations before its policy: frame features and graphs.

``AgentMemory`` is the VSGM agent's per-episode pipeline — perception (the paper's SGG), the
Semantic Current Graph (Algorithm 1), the Semantic Global Graph (Algorithm 2) and the Spatial
Semantic Map (Algorithm 3), or in its place the SLAM baseline's occupancy map
(``FeatureSettings.spatial_map``); the Semantic Prior Graph is static. The policy's frame input is
the RGB backbone's map or the paper's • stream of perception's class map and depth
(``FeatureSettings.frame_input``, ``perception.frame_stream``). The same code runs while acting
and while turning demonstrations into the training feature cache, so that a policy is trained on
exactly the inputs it will see.

The cache holds one ``TrajectoryFeatures`` file per demonstration (``<trajectory>.pt``), written
atomically and skipped when present, so building it resumes after an interruption.
"""

from __future__ import annotations

import io
import pickle
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field, fields
from functools import lru_cache
from pathlib import Path
from typing import Any

import torch
from torch_geometric.data import Batch, Data

from vsgm_bench.agents.memory.current_graph import build_current_graph
from vsgm_bench.agents.memory.global_graph import SemanticGlobalGraph, check_method
from vsgm_bench.agents.memory.occupancy_map import OccupancyMap
from vsgm_bench.agents.memory.prior_graph import SemanticPriorGraph
from vsgm_bench.agents.memory.spatial_map import SpatialSemanticMap
from vsgm_bench.agents.perception import (
    BACKBONE_INPUT_SIZE,
    Backbone,
    Perception,
    SceneGraph,
    class_vocabulary,
    make_perception,
    perception_source,
    word_vectors,
)
from vsgm_bench.agents.perception.backbone import feature_map_size
from vsgm_bench.agents.perception.frame_stream import check_frame_input, seg_depth_stream
from vsgm_bench.core.files import write_bytes, write_json
from vsgm_bench.core.workers import map_in_processes
from vsgm_bench.envs.actions import Action

IGNORE = -100
"""Target value of steps without a label (no interaction, padding): cross-entropy's ``ignore_index``."""

MEMORY_GRAPHS = ("current", "global", "map")
"""The graphs built along an episode (the prior graph is fixed)."""

SPATIAL_MAPS = {"semantic": SpatialSemanticMap, "occupancy": OccupancyMap}
"""What the ``map`` graph can be built from (``FeatureSettings.spatial_map``)."""


@dataclass(frozen=True)
class FeatureSettings:
    """Everything that changes the cached features; stored in caches and checkpoints, and set by a
    training config's ``features`` section."""

    perception: str = "oracle"
    """The perception source (``PERCEPTION_SOURCES``) that turns observations into scene graphs."""
    backbone_size: int = BACKBONE_INPUT_SIZE
    """Side of the frame the backbone sees."""
    global_threshold: float = 0.7
    """Algorithm 2's similarity threshold for merging an object into a global-graph node."""
    global_method: str = "cosine"
    """Algorithm 2's matching (``SemanticGlobalGraph``): ``cosine`` (the paper's), ``jaccard`` (Method
    2), ``spatial`` or ``oracle``."""
    map_size: int = 10
    """s, the spatial semantic map's side in cells (Algorithm 3)."""
    frame_input: str = "rgb"
    """The policy's frame input (``FRAME_INPUTS``): ``rgb``, the backbone's map of the RGB frame, or
    ``seg_depth``, the paper's • (``seg_depth_stream`` of perception's class map and depth)."""
    spatial_map: str = "semantic"
    """The ``map`` graph's source (``SPATIAL_MAPS``): ``semantic``, the Spatial Semantic Map
    (Algorithm 3), or ``occupancy``, the SLAM baseline's obstacle and explored-area map."""

    def __post_init__(self):
        perception_source(self.perception)
        check_method(self.global_method)
        check_frame_input(self.frame_input)
        if self.spatial_map not in SPATIAL_MAPS:
            raise ValueError(f"unknown spatial map {self.spatial_map!r}; choose from {', '.join(SPATIAL_MAPS)}")

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)

    @property
    def cache_name(self) -> str:
        """The feature cache folder's name for these settings (a cache never mixes settings):
        ``features`` for the defaults, else ``features_`` and every setting that differs from its
        default, in field order, a text value as itself and any other as name and value
        (``features_sgg``, ``features_seg_depth``, ``features_sgg_seg_depth_occupancy``,
        ``features_backbone_size224``)."""
        default = FeatureSettings()
        parts = [
            value if isinstance(value, str) else f"{f.name}{value}"
            for f in fields(self)
            if (value := getattr(self, f.name)) != getattr(default, f.name)
        ]
        return "_".join(["features", *parts])


@dataclass
class StepFeatures:
    frame: torch.Tensor
    """(C, h, w) the policy's frame input: the backbone's map of the RGB frame, or the • stream
    (``FeatureSettings.frame_input``)."""
    graphs: dict[str, Data]
    """The requested memory graphs (current, global, map) after this observation."""
    scene: SceneGraph | None
    """What perception found (None when only frame features were asked for)."""


def empty_graph(dim: int) -> Data:
    """A graph without nodes (nothing seen yet, or padding)."""
    return Data(x=torch.zeros(0, dim), edge_index=torch.zeros(2, 0, dtype=torch.long))


class AgentMemory:
    """Perception and the VSGM memory of one episode; ``reset`` at every episode start."""

    def __init__(self, settings: FeatureSettings = FeatureSettings(), perception: Perception | None = None):
        self.settings = settings
        self.perception = perception or make_perception(
            settings.perception, Backbone(input_size=settings.backbone_size)
        )
        self.global_graph = SemanticGlobalGraph(threshold=settings.global_threshold, method=settings.global_method)
        self.spatial_map = SPATIAL_MAPS[settings.spatial_map](size=settings.map_size)

    def reset(self) -> None:
        self.global_graph.reset()
        self.spatial_map.reset()

    def observe(self, obs: dict[str, Any], graphs: Iterable[str] = MEMORY_GRAPHS) -> StepFeatures:
        """Perceives ``obs`` and updates the memory; ``graphs`` names the graphs to return (a
        policy without graphs on RGB needs only the frame features, and perception's scene graph and
        the memory are then skipped; on the • stream it needs the scene graph, not the memory)."""
        wanted = [g for g in graphs if g in MEMORY_GRAPHS]
        if not wanted and self.settings.frame_input == "rgb":
            return StepFeatures(self.perception.frame_features(obs), {}, None)
        scene = self.perception.perceive(obs)
        if wanted:
            self.global_graph.update(scene)
            self.spatial_map.update(scene)
        built = {
            "current": lambda: build_current_graph(scene),
            "global": self.global_graph.as_data,
            "map": self.spatial_map.as_data,
        }
        return StepFeatures(self.frame_input(scene), {g: built[g]() for g in wanted}, scene)

    def frame_input(self, scene: SceneGraph) -> torch.Tensor:
        """The policy's frame input of a perceived frame (``FeatureSettings.frame_input``): the
        scene graph's backbone map, or the • stream of its class map and depth, of the backbone
        map's side."""
        if self.settings.frame_input == "rgb":
            return scene.frame_features
        return seg_depth_stream(scene, feature_map_size(self.settings.backbone_size), len(class_vocabulary()))


def prior_graph_data() -> Data:
    """The Semantic Prior Graph as the policy reads it (node features from the word vectors)."""
    prior = SemanticPriorGraph()
    return Data(
        x=torch.as_tensor(prior.node_features(word_vectors()), dtype=torch.float32),
        edge_index=prior.edge_index,
        edge_weight=prior.edge_weight,
        labels=class_vocabulary(),
    )


def node_dims(prior: Data, example: StepFeatures | TrajectoryFeatures) -> dict[str, int]:
    """Node feature size of every graph, read from real graphs."""
    dims = {name: g.x.shape[1] if isinstance(g, Data) else g.rows.shape[1] for name, g in example.graphs.items()}
    return {"prior": prior.num_features, **{name: dims[name] for name in MEMORY_GRAPHS}}


@dataclass
class TrajectoryFeatures:
    """One demonstration as the trainer reads it: a row per observation, the last one → Stop."""

    trajectory_id: str
    goal: str
    instructions: list[str]
    frames: torch.Tensor
    """(S, C, h, w) float16 frame features."""
    actions: torch.Tensor
    """(S,) expert action per observation; the last is Stop."""
    classes: torch.Tensor
    """(S,) class index of the interaction target at interactive steps, ``IGNORE`` elsewhere."""
    subgoal_progress: torch.Tensor
    """(S,) fraction of subgoals completed before the step."""
    graphs: dict[str, GraphSequence] = field(default_factory=dict)
    """Per memory graph, the graph after each observation as one ``GraphSequence`` (float16 node
    feature rows, each stored once for the steps that keep it: what ``collate`` batches)."""

    def sequence(self, name: str) -> GraphSequence:
        """The graphs ``name`` of every step."""
        return self.graphs[name]

    def save(self, path: Path) -> None:
        """Writes the trajectory as tensors and plain containers (each graph sequence as its
        ``GraphSequence`` tensors), which ``load`` reads with ``torch.load(weights_only=True)``. The
        archive is built in memory: ``torch.save`` names a file's records after the file, and an atomic
        write's temp name holds the writer's pid, so the bytes would depend on the process."""
        payload = {f.name: getattr(self, f.name) for f in fields(self)}
        payload["graphs"] = {name: asdict(sequence) for name, sequence in self.graphs.items()}
        archive = io.BytesIO()
        torch.save(payload, archive)
        write_bytes(path, archive.getvalue())

    @classmethod
    def load(cls, path: Path) -> TrajectoryFeatures:
        """Reads a file ``save`` wrote, its tensors memory-mapped (``torch.load(mmap=True)``): a training
        set of thousands of trajectories holds only the pages its batches touch, which the kernel can
        drop again. A feature cache comes with a shared demo folder, so nothing but tensors and plain
        containers is unpickled; ValueError naming the file for anything else (an object whose loading
        could run code, a cache of an older vsgm-bench, a truncated file)."""
        rebuild = "delete it and `vsgm-bench train` rebuilds it"
        try:
            payload = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
        except pickle.UnpicklingError as err:
            raise ValueError(f"feature cache file {path} is refused: {unsafe_pickle_reason(err)}; {rebuild}") from err
        except Exception as err:  # torch raises several kinds for a truncated or foreign file
            raise ValueError(f"{path} is not a readable feature cache file ({type(err).__name__}); {rebuild}") from err
        names = {f.name for f in fields(cls)}
        if not isinstance(payload, dict) or set(payload) != names:
            raise ValueError(f"{path} is not a feature cache file (expected the entries {sorted(names)}); {rebuild}")
        problem = _payload_problem(payload)
        if problem:
            raise ValueError(f"{path} is not a whole feature cache file ({problem}); {rebuild}")
        graphs = {name: GraphSequence(**sequence) for name, sequence in payload["graphs"].items()}
        return cls(**{**payload, "graphs": graphs})


def _payload_problem(payload: dict[str, Any]) -> str | None:
    """What is wrong with a loaded ``TrajectoryFeatures`` payload's types and lengths (one row per
    observation, S, in every per-step entry; each graph sequence's ``GraphSequence`` tensors, S
    graphs long), or None."""
    tensors = ("frames", "actions", "classes", "subgoal_progress")
    if not all(isinstance(payload[name], torch.Tensor) and payload[name].dim() >= 1 for name in tensors):
        return f"{', '.join(tensors)} must be tensors of one row per observation"
    rows = payload["frames"].shape[0]
    lengths = {name: payload[name].shape[0] for name in tensors}
    graphs = payload["graphs"]
    entries = {f.name for f in fields(GraphSequence)}
    if not isinstance(graphs, dict) or not all(
        isinstance(s, dict) and set(s) == entries and all(isinstance(t, torch.Tensor) for t in s.values())
        for s in graphs.values()
    ):
        return f"graphs must map each memory graph to a graph sequence's tensors ({', '.join(sorted(entries))})"
    lengths |= {f"graphs[{name!r}]": len(sequence["nodes"]) for name, sequence in graphs.items()}
    wrong = {name: length for name, length in lengths.items() if length != rows}
    if wrong:
        return f"{rows} frames but " + ", ".join(f"{length} {name}" for name, length in wrong.items())
    return None


def unsafe_pickle_reason(err: pickle.UnpicklingError) -> str:
    """Why ``torch.load(weights_only=True)`` refused a file, in one line (torch's message spans a
    screen): the object it would not unpickle (a global such as ``posix.system``: loading it could run
    code), else the damage it met (an unknown pickle operation)."""
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    refused = [line for line in lines if "GLOBAL" in line or line.startswith("Unsupported global")]
    if refused:
        return f"it holds an object besides tensors and plain containers, whose loading could run code ({refused[0]})"
    damage = [line for line in lines if line.startswith("Unsupported")]
    return f"it is damaged or not a torch file ({(damage or lines or [type(err).__name__])[0]})"


def policy_graph(graph: Data, dtype: torch.dtype = torch.float32) -> Data:
    """The part of a memory graph the policy reads: node features and edges."""
    return Data(x=graph.x.to(dtype), edge_index=graph.edge_index)


def graph_batch(graphs: list[Data]) -> Batch:
    """A PyG batch of memory graphs (node features as float32) with what the graph networks read
    (``x``, ``edge_index``, ``batch``, ``ptr``), built directly: ``Batch.from_data_list`` costs
    about 1 ms per call for one graph and a fifth of a training step for a batch's graphs."""
    nodes = torch.tensor([g.x.shape[0] for g in graphs])
    edges = torch.tensor([g.edge_index.shape[1] for g in graphs])
    ptr = torch.cat([nodes.new_zeros(1), nodes.cumsum(0)])
    return Batch(
        x=torch.cat([g.x for g in graphs]).float(),
        edge_index=torch.cat([g.edge_index for g in graphs], 1) + ptr[:-1].repeat_interleave(edges),
        batch=torch.arange(len(graphs)).repeat_interleave(nodes),
        ptr=ptr,
    )


@dataclass(frozen=True)
class GraphSequence:
    """One memory graph at every step of a trajectory, concatenated step after step, each node
    feature row stored once for the run of steps in which the node keeps it: a node whose features
    equal those of the node at its position the step before reads that step's row. Algorithm 2's
    global graph keeps its nodes in order and changes only the ones a frame merges into, so most of
    its rows repeat from step to step (8.6 nodes per distinct row over 21 train demos);
    ``GraphEncoder`` projects each row once."""

    rows: torch.Tensor
    """(R, D) the distinct node feature rows, in the cache's dtype."""
    node_row: torch.Tensor
    """(N,) the row of every node, step after step."""
    nodes: torch.Tensor
    """(S,) nodes of each step's graph."""
    edge_index: torch.Tensor
    """(2, E) every step's edges, step after step, numbered within their step's graph."""
    edges: torch.Tensor
    """(S,) edges of each step's graph."""

    @classmethod
    def of(cls, graphs: list[Data]) -> GraphSequence:
        """The sequence of a trajectory's graphs of one kind (one per step, in order)."""
        rows, node_rows = [], []
        previous, previous_rows, count = None, None, 0
        for graph in graphs:
            x = graph.x
            node_row = torch.full((x.shape[0],), -1)
            if previous is not None:
                overlap = min(x.shape[0], previous.shape[0])
                same = (x[:overlap] == previous[:overlap]).all(1)
                node_row[:overlap] = torch.where(same, previous_rows[:overlap], -1)
            new = node_row < 0
            node_row[new] = torch.arange(count, count + int(new.sum()))
            rows.append(x[new])
            node_rows.append(node_row)
            previous, previous_rows, count = x, node_row, count + int(new.sum())
        return cls(
            torch.cat(rows),
            torch.cat(node_rows),
            torch.tensor([g.x.shape[0] for g in graphs]),
            torch.cat([g.edge_index for g in graphs], 1),
            torch.tensor([g.edge_index.shape[1] for g in graphs]),
        )


def sequence_batch(sequences: list[GraphSequence], steps: int) -> Batch:
    """``graph_batch`` of ``steps`` steps of each sequence, time-major (graph ``t * B + b`` is step
    ``t`` of sequence ``b``; empty after a sequence's last step), built without a per-graph loop and
    holding each sequence's distinct rows only: ``x`` (R, D) float32 and ``node_row`` (N,), node
    ``j``'s features being ``x[node_row[j]]`` (``GraphEncoder``'s ``node_row``)."""
    size = len(sequences)

    def time_major(counts: list[torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """(the graph of every item, time-major; the order that sorts the items by it)."""
        graph = torch.cat([torch.arange(len(c)).repeat_interleave(c) * size + b for b, c in enumerate(counts)])
        return graph, torch.argsort(graph, stable=True)

    per_graph = torch.zeros(steps, size, dtype=torch.long)
    for b, sequence in enumerate(sequences):
        per_graph[: len(sequence.nodes), b] = sequence.nodes
    ptr = torch.cat([per_graph.new_zeros(1), per_graph.flatten().cumsum(0)])
    offsets = torch.tensor([0] + [len(s.rows) for s in sequences]).cumsum(0)
    node_graph, node_order = time_major([s.nodes for s in sequences])
    edge_graph, edge_order = time_major([s.edges for s in sequences])
    edge_graph = edge_graph[edge_order]
    return Batch(
        x=torch.cat([s.rows for s in sequences]).float(),
        node_row=torch.cat([s.node_row + offsets[b] for b, s in enumerate(sequences)])[node_order],
        edge_index=torch.cat([s.edge_index for s in sequences], 1)[:, edge_order] + ptr[edge_graph],
        batch=node_graph[node_order],
        ptr=ptr,
    )


def single_graph_batch(graph: Data) -> Batch:
    """A PyG batch of one memory graph (what the policy reads at act())."""
    return graph_batch([graph])


def featurize_trajectory(
    memory: AgentMemory,
    trajectory_id: str,
    goal: str,
    instructions: list[str],
    observations: Iterable[dict[str, Any]],
    actions: list[int],
    classes: list[int],
    subgoal_progress: list[float],
) -> TrajectoryFeatures:
    """Runs the memory along a demonstration's observations (len(actions) + 1 of them)."""
    memory.reset()
    frames, graphs = [], {name: [] for name in MEMORY_GRAPHS}
    for obs in observations:
        step = memory.observe(obs)
        frames.append(step.frame.half())
        for name in MEMORY_GRAPHS:
            graphs[name].append(policy_graph(step.graphs[name], torch.float16))
    if len(frames) != len(actions) + 1:
        raise ValueError(f"{trajectory_id}: {len(frames)} observations for {len(actions)} actions (expected one more)")
    return TrajectoryFeatures(
        trajectory_id,
        goal,
        list(instructions),
        torch.stack(frames),
        torch.tensor(list(actions) + [int(Action.Stop)]),
        torch.tensor(list(classes) + [IGNORE]),
        torch.tensor(list(subgoal_progress) + [1.0], dtype=torch.float32),
        {name: GraphSequence.of(steps) for name, steps in graphs.items()},
    )


CACHE_SETTINGS = "settings.json"
"""The feature settings a cache was built with (a cache is never mixed across settings)."""


def _featurize_item(dataset, memory: AgentMemory, index: int) -> TrajectoryFeatures:
    """Trajectory ``index`` of a ``DemoDataset`` (of the perception source's channels) featurized."""
    item = dataset[index]
    frames = len(item["actions"]) + 1
    observations = ({key: item[key][s].numpy() for key in dataset.obs_keys} for s in range(frames))
    subgoals = max(len(item["instructions"]), 1)
    classes = [int(c) if c >= 0 else IGNORE for c in item["target_class"]]
    return featurize_trajectory(
        memory,
        item["id"],
        item["goal"],
        item["instructions"],
        observations,
        item["actions"].tolist(),
        classes,
        (item["high_idx"] / subgoals).tolist(),
    )


def _open_dataset(data: Path, settings: FeatureSettings):
    from vsgm_bench.tasks.demos import DemoDataset

    return DemoDataset(data, obs_keys=sorted(perception_source(settings.perception).channels), masks=False)


@dataclass(frozen=True)
class FeatureJob:
    """Trajectory ``index`` of the demo folder ``data`` featurized with ``settings`` into ``path``:
    a unit of work for a worker process or a Ray task."""

    data: str
    settings: FeatureSettings
    index: int
    path: str


@lru_cache(maxsize=1)
def _process_featurizer(data: str, settings: FeatureSettings):
    """This worker process's dataset and memory: opened and built once, they live as long as it."""
    return _open_dataset(Path(data), settings), AgentMemory(settings)


def _featurize_in_worker(job: FeatureJob) -> str:
    dataset, memory = _process_featurizer(job.data, job.settings)
    _featurize_item(dataset, memory, job.index).save(Path(job.path))
    return job.path


def cache_paths(episodes: list[dict[str, Any]], cache: Path) -> list[Path]:
    """The feature cache files of a demo folder's ``episodes`` (its index's entries) in ``cache``, in order."""
    return [cache / f"traj_{entry['episode_id']}.pt" for entry in episodes]


def build_feature_cache(
    data: Path,
    cache: Path,
    settings: FeatureSettings = FeatureSettings(),
    progress: bool = True,
    workers: int = 1,
    ray_address: str | None = None,
) -> list[Path]:
    """Featurizes every trajectory of a ``vsgm-bench generate`` folder into ``cache``; trajectories
    already cached are skipped (resumable). Returns the cache files in dataset order. With
    ``workers`` > 1 or a ``ray_address`` (``HOST:PORT`` or ``"local"``) the trajectories are
    featurized in spawned processes or as Ray tasks (``core.workers.map_in_processes``), each of which
    reads ``data`` and writes its file into ``cache`` itself (on a cluster of several machines, folders
    that every node mounts); the files do not depend on it."""
    import json

    from tqdm import tqdm

    cache.mkdir(parents=True, exist_ok=True)
    marker = cache / CACHE_SETTINGS
    if marker.exists():
        try:
            built = FeatureSettings(**json.loads(marker.read_text()))
        except (ValueError, TypeError, UnicodeDecodeError) as err:
            raise ValueError(
                f"{marker} is not a feature cache's settings file ({err}); remove the cache folder {cache}, "
                "or use another (--cache)"
            ) from None
        if built != settings:
            raise ValueError(f"{cache} holds features built with other settings ({marker}); use another cache folder")
    else:
        write_json(marker, settings.to_dict(), indent=None)
    dataset = _open_dataset(data, settings)
    paths = cache_paths(dataset.episodes, cache)
    todo = [i for i, path in enumerate(paths) if not path.exists()]
    with tqdm(total=len(todo), desc="features", unit="traj", disable=not progress) as bar:
        if workers <= 1 and ray_address is None:
            memory = AgentMemory(settings) if todo else None
            for i in todo:
                _featurize_item(dataset, memory, i).save(paths[i])
                bar.update()
        else:
            jobs = [FeatureJob(str(data), settings, i, str(paths[i])) for i in todo]
            for _ in map_in_processes(_featurize_in_worker, jobs, workers, ordered=False, ray_address=ray_address):
                bar.update()
    dataset.close()
    return paths
