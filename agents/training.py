"""Behaviour cloning of the learned agents on expert demonstrations (the VSGM paper's Eq. 3).

``L = - Σ_t y^a_t · log p^a_t - Σ_t y^c_t · log p^c_t``: cross-entropy of LAPM against the
expert's action at every step and of MOPM against the class of the expert's interaction target
at interactive steps (both averaged over their steps here, which rescales Eq. 3's sums), plus
optionally MOCA's auxiliary progress terms (MSE, weight ``aux_weight``).

The frozen parts — backbone frame features and every graph the memory builds along a
demonstration — are computed once per dataset into a feature cache (``agents/features.py``);
training reads only the cache. The loop is ``agents/trainer.py``'s, shared with ``skill-bc`` and the
SGG: seeded, a progress bar with the loss, the validation loss each epoch, ``last.pt`` every epoch
and ``best.pt`` by validation loss (as MOCA picks its checkpoints), written atomically with
``history.json``, and resuming from ``last.pt``.

A training sample is a ``Demonstration``: a trajectory's cached features under one of its
annotations. ALFRED trains on every annotation of a trajectory as its own sample (the frames and
graphs are the same, only the language differs); ``TrainConfig.annotations`` says how many of each
trajectory's annotations are trained on (None: all, as ALFRED; 1: the first, as the first rounds here).
"""

from __future__ import annotations

import math
import random
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch
import yaml
from torch_geometric.data import Data

from vsgm_bench.agents.features import IGNORE, FeatureSettings, TrajectoryFeatures, graph_batch, sequence_batch
from vsgm_bench.agents.learned import load_checkpoint
from vsgm_bench.agents.policy import PolicyBatch, PolicyConfig, PolicyOutput, build_policy
from vsgm_bench.agents.trainer import (
    LAST_CHECKPOINT,
    EpochResult,
    LoopSettings,
    RunFiles,
    StepLoss,
    TrainerState,
    fit,
    resume_point,
)
from vsgm_bench.agents.vocabulary import Vocabulary

CONFIG_DIR = Path(__file__).parent / "configs"
"""The shipped training configurations: one per agent and per ablation row of Table 4."""
CLIP_NORM = 5.0
"""The norm behaviour cloning clips each step's gradient to."""
LENGTH_POOL = 50
"""``batching: length`` sorts the shuffled demonstrations by length in pools of this many batches."""
BATCHINGS = {
    "random": "the shuffled demonstrations cut into batches in their order (MOCA's)",
    "length": f"the shuffled demonstrations in pools of {LENGTH_POOL} batches, each pool sorted by length and cut "
    "into batches, the batches shuffled: batches of similar lengths, so less padding (fewer decoder steps and "
    "dropout draws per frame trained)",
}
"""How an epoch's demonstrations form its batches (``TrainConfig.batching``)."""


@dataclass
class TrainConfig:
    """A training run; loaded from ``agents/configs/<name>.yaml`` or a YAML path."""

    agent: str = "moca"
    """Registered agent name the checkpoint is for (``seq2seq``, ``moca`` or ``vsgm``)."""
    policy: dict[str, Any] = field(default_factory=dict)
    """``PolicyConfig`` fields (arch, graphs, sizes)."""
    features: dict[str, Any] = field(default_factory=dict)
    """``FeatureSettings`` fields: the perception source, the backbone's input size, Algorithm 2's
    ``global_threshold`` and ``global_method`` (``jaccard`` is Method 2), the map's ``map_size``."""
    epochs: int = 20
    batch_size: int = 4
    lr: float = 1e-3
    lr_decay_epoch: int = 10
    """Multiply the learning rate by 0.1 every this many epochs (MOCA's ``adjust_lr``)."""
    aux_weight: float = 0.2
    seed: int = 123
    threads: int = 1
    annotations: int | None = 1
    """Annotations of each trajectory trained (and validated) on, each its own sample: the first N, or
    None for every one (ALFRED's training)."""
    batching: str = "random"
    """How an epoch's demonstrations form its batches, a key of ``BATCHINGS`` (validation batches are
    always ``random``'s, unshuffled, so that validation losses compare)."""

    def __post_init__(self):
        if self.annotations is not None and self.annotations < 1:
            raise ValueError(f"annotations must be at least 1 (or None: every one), got {self.annotations}")
        if self.batching not in BATCHINGS:
            raise ValueError(f"unknown batching {self.batching!r}; choose from {', '.join(BATCHINGS)}")

    @classmethod
    def load(cls, name_or_path: str, **overrides: Any) -> TrainConfig:
        path = Path(name_or_path)
        if not path.suffix:
            path = CONFIG_DIR / f"{name_or_path}.yaml"
        if not path.is_file():
            shipped = ", ".join(sorted(p.stem for p in CONFIG_DIR.glob("*.yaml")))
            raise ValueError(f"no training config {name_or_path!r} (shipped: {shipped}; or give a YAML path)")
        values = yaml.safe_load(path.read_text()) or {}
        unknown = set(values) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"{path}: unknown training config keys {sorted(unknown)}")
        values.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**values)

    def feature_settings(self) -> FeatureSettings:
        """The ``FeatureSettings`` of this run; ValueError naming a key they do not have."""
        unknown = set(self.features) - set(FeatureSettings.__dataclass_fields__)
        if unknown:
            raise ValueError(
                f"unknown feature settings {sorted(unknown)}; known: {', '.join(FeatureSettings.__dataclass_fields__)}"
            )
        return FeatureSettings(**self.features)


def behaviour_cloning_loss(
    output: PolicyOutput, targets: dict[str, torch.Tensor], aux_weight: float
) -> tuple[torch.Tensor, dict[str, float]]:
    """Eq. 3 (+ MOCA's auxiliary progress terms when the heads exist)."""
    ce = torch.nn.functional.cross_entropy
    action = ce(output.action_logits.flatten(0, 1), targets["actions"].flatten(), ignore_index=IGNORE)
    labelled = targets["classes"] != IGNORE
    obj = ce(output.class_logits[labelled], targets["classes"][labelled]) if labelled.any() else action * 0
    loss = action + obj
    parts = {"action": action.item(), "class": obj.item()}
    if output.progress is not None and aux_weight > 0:
        valid = targets["actions"] != IGNORE
        mse = torch.nn.functional.mse_loss
        aux = mse(output.subgoal_progress[valid], targets["subgoal_progress"][valid]) + mse(
            output.progress[valid], targets["progress"][valid]
        )
        loss = loss + aux_weight * aux
        parts["aux"] = aux.item()
    parts["loss"] = loss.item()
    return loss, parts


@dataclass(frozen=True)
class Demonstration:
    """One training sample: a trajectory's cached features read under one of its annotations."""

    features: TrajectoryFeatures
    """Shared by every annotation of the trajectory."""
    goal: str
    instructions: tuple[str, ...]
    """One per subgoal, as the cached ``features.subgoal_progress`` counts them."""
    repeat_idx: int = 0
    """The annotation's index in the episode's list."""

    @classmethod
    def first(cls, features: TrajectoryFeatures) -> Demonstration:
        """The trajectory under the annotation its cache file holds (the first)."""
        return cls(features, features.goal, tuple(features.instructions))

    @property
    def steps(self) -> int:
        return len(self.features.actions)


def demonstrations(
    features: list[TrajectoryFeatures], annotations: list[list[dict[str, Any]]], count: int | None
) -> list[Demonstration]:
    """Each trajectory under the first ``count`` of its annotations (None: all), trajectory by
    trajectory; ``annotations[i]``: trajectory ``i``'s (``DemoDataset``'s ``annotations`` entries:
    ``repeat_idx``, ``goal``, ``instructions``), empty for a folder recorded before episodes had several
    (then the cached one). ValueError naming the trajectory where an annotation gives another number
    of instructions than the cached subgoal progress was computed with."""
    samples = []
    for trajectory, listed in zip(features, annotations, strict=True):
        if not listed:
            samples.append(Demonstration.first(trajectory))
            continue
        for annotation in listed[:count]:
            if len(annotation["instructions"]) != len(trajectory.instructions):
                raise ValueError(
                    f"trajectory {trajectory.trajectory_id}: annotation {annotation['repeat_idx']} has "
                    f"{len(annotation['instructions'])} instructions, its cached features "
                    f"{len(trajectory.instructions)}"
                )
            samples.append(
                Demonstration(
                    trajectory, annotation["goal"], tuple(annotation["instructions"]), annotation["repeat_idx"]
                )
            )
    return samples


def collate(
    samples: list[Demonstration], vocab: Vocabulary, config: PolicyConfig, prior: Data | None
) -> tuple[PolicyBatch, dict[str, torch.Tensor]]:
    """Pads demonstrations into a time-major ``PolicyBatch`` and its targets, longest first (the
    loss is a mean over the steps; ``forward`` then reads the running trajectories as views)."""
    samples = sorted(samples, key=lambda sample: sample.steps, reverse=True)
    trajectories = [sample.features for sample in samples]
    steps = max(len(t.actions) for t in trajectories)
    batch = len(trajectories)
    pad = torch.nn.utils.rnn.pad_sequence
    goal = pad([vocab.goal(sample.goal) for sample in samples], batch_first=True)
    instructions = pad([vocab.instructions(list(sample.instructions)) for sample in samples], batch_first=True)
    frames = torch.empty(steps, batch, *trajectories[0].frames.shape[1:], dtype=trajectories[0].frames.dtype)
    targets = {
        "actions": torch.full((steps, batch), IGNORE),
        "classes": torch.full((steps, batch), IGNORE),
        "subgoal_progress": torch.zeros(steps, batch),
        "progress": torch.zeros(steps, batch),
    }
    prev_actions = torch.full((steps, batch), config.num_actions)
    for b, t in enumerate(trajectories):
        n = len(t.actions)
        frames[:n, b] = t.frames
        frames[n:, b] = 0
        targets["actions"][:n, b] = t.actions
        targets["classes"][:n, b] = t.classes
        targets["subgoal_progress"][:n, b] = t.subgoal_progress
        targets["progress"][:n, b] = torch.arange(1, n + 1) / n
        prev_actions[1:n, b] = t.actions[:-1]
    graphs = {}
    for name in config.graphs:
        if name == "prior":
            graphs[name] = graph_batch([prior])
            continue
        graphs[name] = sequence_batch([t.sequence(name) for t in trajectories], steps)
    lengths = torch.tensor([len(t.actions) for t in trajectories])
    return PolicyBatch(goal, instructions, frames, prev_actions, graphs, lengths), targets


def _batches(
    items: list[Demonstration], size: int, rng: random.Random | None, batching: str = "random"
) -> Iterator[list[Demonstration]]:
    """``items`` in batches of ``size`` as ``BATCHINGS[batching]`` says, shuffled with ``rng`` (None: in order)."""
    order = list(range(len(items)))
    if rng is not None:
        rng.shuffle(order)
    if batching == "length":
        pool = size * LENGTH_POOL
        order = [
            i
            for start in range(0, len(order), pool)
            for i in sorted(order[start : start + pool], key=lambda i: items[i].steps)
        ]
    batches = [[items[i] for i in order[start : start + size]] for start in range(0, len(order), size)]
    if batching == "length" and rng is not None:
        rng.shuffle(batches)
    yield from batches


def _without_epochs(values: dict[str, Any]) -> dict[str, Any]:
    """A run's configuration minus its length: resuming may train for more epochs."""
    return {k: v for k, v in values.items() if k != "epochs"}


def resume_checkpoint(out: Path, config: TrainConfig) -> dict[str, Any] | None:
    """The checkpoint ``out/last.pt`` that ``config`` resumes from, None where there is none;
    ValueError naming the file when it is not a readable training checkpoint of ``config``'s agent
    (truncated, corrupt, exported) or was trained with another configuration (``trainer.resume_point``)."""
    return resume_point(
        out / LAST_CHECKPOINT,
        lambda path: load_checkpoint(path, config.agent),
        _without_epochs(asdict(config)),
        lambda saved: _without_epochs(asdict(TrainConfig(**saved["train_config"]))),
    )


class _PolicyTraining:
    """Behaviour cloning of a policy as ``trainer.fit``'s ``Training``: batches of ``batch_size``
    demonstrations (shuffled each epoch), Eq. 3's loss, MOCA's step decay of the learning rate."""

    def __init__(
        self,
        config: TrainConfig,
        train_set: list[Demonstration],
        valid_set: list[Demonstration],
        prior: Data | None,
        node_dims: dict[str, int],
        feature_settings: dict[str, Any],
        saved: dict[str, Any] | None,
    ):
        self.config, self.train_set, self.valid_set, self.prior = config, train_set, valid_set, prior
        self.feature_settings = feature_settings
        self.vocab = (
            Vocabulary(tuple(saved["vocab"]))
            if saved is not None
            else Vocabulary.build([d.goal for d in train_set] + [s for d in train_set for s in d.instructions])
        )
        frame_shape = tuple(train_set[0].features.frames.shape[1:])
        self.policy_config = PolicyConfig(
            **{
                **config.policy,
                "vocab_size": len(self.vocab),
                "frame_channels": frame_shape[0],
                "frame_hw": frame_shape[1:],
                "node_dims": {g: node_dims[g] for g in config.policy.get("graphs", ())},
            }
        )
        self.model = build_policy(self.policy_config)
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=config.lr)
        self.steps_per_epoch = math.ceil(len(train_set) / config.batch_size)

    def batches(self, epoch: int, rng: random.Random | None) -> list[list[Demonstration]]:
        return list(_batches(self.train_set, self.config.batch_size, rng, self.config.batching))

    def loss(self, batch: list[Demonstration]) -> StepLoss:
        inputs, targets = collate(batch, self.vocab, self.policy_config, self.prior)
        loss, parts = behaviour_cloning_loss(self.model(inputs), targets, self.config.aux_weight)
        return StepLoss(loss, parts, sum(d.steps for d in batch))

    def learning_rate(self, epoch: int) -> float:
        return self.config.lr * 0.1 ** (epoch // self.config.lr_decay_epoch)

    def validate(self) -> dict[str, float]:
        if not self.valid_set:
            return {}
        return evaluate_loss(self.model, self.valid_set, self.vocab, self.policy_config, self.prior, self.config)

    def record(self, result: EpochResult) -> dict[str, Any]:
        return {
            "epoch": result.epoch,
            "train_loss": result.train_loss,
            "seconds": result.seconds,
            "frames": result.items,
            "seconds_per_1k_frames": 1000 * result.seconds / max(result.items, 1),
            **{f"valid_{k}": v for k, v in result.valid.items()},
        }

    def restore(self, saved: dict[str, Any]) -> TrainerState:
        state = saved["state"]
        scores = [h.get("valid_loss", h["train_loss"]) for h in state["history"]]
        best_epoch = next((i + 1 for i, s in enumerate(scores) if s == state["best_valid"]), 0)
        return TrainerState(state["epoch"], state["history"], state["best_valid"], best_epoch, state["seconds"])

    def payload(self, state: TrainerState) -> dict[str, Any]:
        return {
            "agent": self.config.agent,
            "policy_config": self.policy_config.to_dict(),
            "train_config": self.config.__dict__,
            "vocab": list(self.vocab.words),
            "features": self.feature_settings,
            "state": _policy_state(state),
            "versions": _versions(),
        }


def _policy_state(state: TrainerState) -> dict[str, Any]:
    """A policy checkpoint's ``state`` entry (and what ``train`` returns)."""
    return {"epoch": state.epoch, "history": state.history, "best_valid": state.best_loss, "seconds": state.seconds}


def train(
    config: TrainConfig,
    train_set: list[Demonstration],
    valid_set: list[Demonstration],
    out: Path,
    prior: Data | None,
    node_dims: dict[str, int],
    feature_settings: dict[str, Any],
    progress: bool = True,
) -> dict[str, Any]:
    """Trains (or resumes from ``out/last.pt``) with ``trainer.fit`` and returns the state (``epoch``,
    ``history``, ``best_valid``, ``seconds``); writes ``last.pt``, ``best.pt`` and ``history.json`` in ``out``."""
    settings = LoopSettings(
        name=config.agent, seed=config.seed, epochs=config.epochs, clip_norm=CLIP_NORM, threads=config.threads
    )
    saved = resume_checkpoint(out, config)
    result = fit(
        lambda saved: _PolicyTraining(config, train_set, valid_set, prior, node_dims, feature_settings, saved),
        settings,
        RunFiles.folder(out),
        saved,
        progress=progress,
    )
    return _policy_state(result.state)


@torch.no_grad()
def evaluate_loss(
    policy,
    items: list[Demonstration],
    vocab: Vocabulary,
    policy_config: PolicyConfig,
    prior: Data | None,
    config: TrainConfig,
) -> dict[str, float]:
    """Mean loss terms over ``items`` (the validation loss), with dropout off."""
    policy.eval()
    sums: dict[str, float] = {}
    batches = 0
    for chunk in _batches(items, config.batch_size, None):
        inputs, targets = collate(chunk, vocab, policy_config, prior)
        _, parts = behaviour_cloning_loss(policy(inputs), targets, config.aux_weight)
        for key, value in parts.items():
            sums[key] = sums.get(key, 0.0) + value
        batches += 1
    policy.train()
    return {k: v / batches for k, v in sums.items()}


def _versions() -> dict[str, str]:
    from importlib.metadata import version

    return {name: version(name) for name in ("vsgm-bench", "torch", "torch-geometric")}


def train_from_demos(
    config: TrainConfig,
    data: Path,
    valid: Path | None,
    out: Path,
    cache: Path | None = None,
    progress: bool = True,
    workers: int = 1,
    ray_address: str | None = None,
) -> dict[str, Any]:
    """Featurizes the demos (cached, resumable; in ``workers`` processes or as Ray tasks at
    ``ray_address``: ``build_feature_cache``) and trains; the CLI's ``vsgm-bench train``. Every
    listed trajectory file not cached yet and the checkpoint to resume from are checked before
    featurizing, so a bad one is a ValueError naming it at the start, not after hours; a cached
    trajectory's file is not read again (it may be deleted once cached: the cache is the training set)."""
    from vsgm_bench.agents.features import build_feature_cache, cache_paths, node_dims, prior_graph_data
    from vsgm_bench.agents.perception import perception_source
    from vsgm_bench.tasks.demos import DemoDataset

    settings = config.feature_settings()
    channels = perception_source(settings.perception).channels
    folders = {folder: cache / folder.name if cache else folder / "features" for folder in (data, valid) if folder}
    for folder, folder_cache in folders.items():
        dataset = DemoDataset(folder, obs_keys=sorted(channels), masks=False)
        uncached = [i for i, path in enumerate(cache_paths(dataset.episodes, folder_cache)) if not path.exists()]
        dataset.check(uncached)
    resume_checkpoint(out, config)
    sets = []
    for folder in (data, valid):
        if folder is None:
            sets.append([])
            continue
        paths = build_feature_cache(folder, folders[folder], settings, progress, workers, ray_address)
        listed = [entry.get("annotations", []) for entry in DemoDataset(folder, masks=False).episodes]
        sets.append(demonstrations([TrajectoryFeatures.load(p) for p in paths], listed, config.annotations))
    if not sets[0]:
        raise ValueError(f"{data} holds no trajectories")
    prior = prior_graph_data()
    dims = node_dims(prior, sets[0][0].features)
    return train(config, sets[0], sets[1], out, prior, dims, settings.to_dict(), progress)
