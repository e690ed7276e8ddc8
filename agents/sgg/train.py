"""Training the SGG's decoder on a frame set (``vsgm-bench sgg train``).

The loss is taken at ``SGGConfig.points`` pixels per frame, a share of them on instance boundaries
(PointRend's point sampling, Kirillov et al., CVPR 2020), with the stride-4 maps sampled bilinearly
at the pixel centres: cross-entropy of the class, BCE of the state flags at object pixels, and for
the ``centre`` candidate Panoptic-DeepLab's centre-heatmap MSE and offset L1 (``loss.py`` of
bowenc0221/panoptic-deeplab). AdamW, linear warm-up then cosine decay over ``SGGConfig.steps``.

A run is seeded and resumable: every ``checkpoint_every`` steps (and when it stops) ``out`` is
written atomically with the decoder, the optimizer, the step and the state of both random
streams (frame choice, point sampling), so a rerun continues exactly where the last one stopped.
The frozen pyramid's features are computed in ONNX Runtime per step. A set of at most
``MEMORY_CACHE_FRAMES`` frames is kept in memory once read (decoded targets, 0.45 MB per 300x300
frame, and, without flips and jitter, its features, 282 kB in fp16); a larger one is read from disk
per step.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from vsgm_bench.agents.perception.classes import class_vocabulary
from vsgm_bench.agents.perception.frames import FrameSet
from vsgm_bench.agents.sgg.model import (
    BACKGROUND,
    OFFSET_UNIT,
    SGG_CHECKPOINT_FORMAT,
    Decoder,
    HeadOutput,
    SGGConfig,
    read_checkpoint,
)
from vsgm_bench.agents.sgg.pyramid import Pyramid, normalise, padded_side
from vsgm_bench.agents.trainer import (
    Budget,
    EpochResult,
    LoopSettings,
    RunFiles,
    StepLoss,
    TrainerState,
    fit,
    resume_point,
)
from vsgm_bench.envs.catalog import STATE_FLAGS

MEMORY_CACHE_FRAMES = 4000
"""Largest frame set kept in memory during training (about 3 GB with features)."""


def label_maps(masks: np.ndarray, classes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel targets of a frame's instances: (labels (H, W) int64, ``BACKGROUND`` or class index
    + 1; instance ids (H, W) int64, 0 or instance index + 1). Masks are painted largest first, so
    that a small object wins a pixel two masks would share."""
    labels = np.full(masks.shape[1:], BACKGROUND, dtype=np.int64)
    ids = np.zeros(masks.shape[1:], dtype=np.int64)
    for k in np.argsort(-masks.sum(axis=(1, 2)), kind="stable"):
        labels[masks[k]] = classes[k] + 1
        ids[masks[k]] = k + 1
    return labels, ids


@dataclass(frozen=True)
class FrameTargets:
    """One frame's training targets (flipped together with its image)."""

    rgb: np.ndarray
    """(H, W, 3) uint8."""
    labels: np.ndarray
    """(H, W) uint8 per-pixel label (``BACKGROUND`` or class index + 1)."""
    ids: np.ndarray
    """(H, W) int16 instance index + 1, 0 outside objects."""
    states: np.ndarray
    """(N, len(STATE_FLAGS)) float32 per instance."""

    @classmethod
    def of(cls, frames: FrameSet, k: int) -> FrameTargets:
        frame = frames.frame(k)
        labels, ids = label_maps(frame.masks, frame.classes)
        return cls(frame.rgb, labels.astype(np.uint8), ids.astype(np.int16), frame.states)

    def flipped(self) -> FrameTargets:
        return FrameTargets(
            np.ascontiguousarray(self.rgb[:, ::-1]),
            np.ascontiguousarray(self.labels[:, ::-1]),
            np.ascontiguousarray(self.ids[:, ::-1]),
            self.states,
        )

    def boundaries(self) -> np.ndarray:
        """(H, W) bool: pixels with a 4-neighbour of another instance id (background included)."""
        edge = np.zeros(self.ids.shape, dtype=bool)
        dy = self.ids[1:] != self.ids[:-1]
        dx = self.ids[:, 1:] != self.ids[:, :-1]
        edge[1:] |= dy
        edge[:-1] |= dy
        edge[:, 1:] |= dx
        edge[:, :-1] |= dx
        return edge

    def centroids(self) -> np.ndarray:
        """(N, 2) float32 (y, x) mean pixel of each instance (NaN for one with no pixel left)."""
        n = len(self.states)
        ys, xs = np.indices(self.ids.shape)
        count = np.bincount(self.ids.ravel(), minlength=n + 1)[1:].astype(np.float64)
        with np.errstate(invalid="ignore", divide="ignore"):
            cy = np.bincount(self.ids.ravel(), weights=ys.ravel(), minlength=n + 1)[1:] / count
            cx = np.bincount(self.ids.ravel(), weights=xs.ravel(), minlength=n + 1)[1:] / count
        return np.stack([cy, cx], 1).astype(np.float32)


def _jittered(rgb: np.ndarray, amount: float, rng: np.random.Generator) -> np.ndarray:
    """Brightness and contrast each scaled by a factor in [1 - amount, 1 + amount]."""
    brightness, contrast = rng.uniform(1 - amount, 1 + amount, 2)
    x = rgb.astype(np.float32)
    mean = x.mean()
    return np.clip((x - mean) * contrast + mean * brightness, 0, 255).astype(np.uint8)


def _sample_points(targets: list[FrameTargets], config: SGGConfig, generator: torch.Generator) -> torch.Tensor:
    """(B, P) flat pixel indices: uniform, plus ``boundary_share`` on instance boundaries."""
    height, width = targets[0].ids.shape
    on_edge = int(round(config.points * config.boundary_share))
    uniform = torch.randint(0, height * width, (len(targets), config.points - on_edge), generator=generator)
    if not on_edge:
        return uniform
    weights = torch.from_numpy(np.stack([t.boundaries().ravel() for t in targets])).float() + 1e-6
    return torch.cat([uniform, torch.multinomial(weights, on_edge, replacement=True, generator=generator)], 1)


def point_loss(
    out: HeadOutput, targets: list[FrameTargets], side: int, config: SGGConfig, generator: torch.Generator
) -> tuple[torch.Tensor, dict[str, float]]:
    """The training loss of a batch (see the module docstring) and its parts."""
    height, width = targets[0].ids.shape
    idx = _sample_points(targets, config, generator)
    v, u = (idx // width).float(), (idx % width).float()
    grid = torch.stack([(u + 0.5) / (side / 2) - 1, (v + 0.5) / (side / 2) - 1], -1)[:, :, None]

    def sample(t: torch.Tensor) -> torch.Tensor:
        return F.grid_sample(t, grid, mode="bilinear", align_corners=False)[..., 0]

    labels = torch.gather(torch.from_numpy(np.stack([t.labels.ravel() for t in targets])).long(), 1, idx)
    ids = torch.gather(torch.from_numpy(np.stack([t.ids.ravel() for t in targets])).long(), 1, idx)
    on_object = (ids > 0).float()
    objects = on_object.sum().clamp(min=1.0)
    most = max(len(t.states) for t in targets)
    table = torch.zeros(len(targets), most + 1, len(STATE_FLAGS))
    for b, t in enumerate(targets):
        table[b, 1 : len(t.states) + 1] = torch.from_numpy(t.states)
    state_target = torch.gather(table, 1, ids[..., None].expand(-1, -1, len(STATE_FLAGS)))
    ce = F.cross_entropy(sample(out.classes), labels)
    state_bce = F.binary_cross_entropy_with_logits(
        sample(out.states).transpose(1, 2), state_target, reduction="none"
    ).mean(-1)
    states = (state_bce * on_object).sum() / objects
    loss = ce + config.state_weight * states
    parts = {"ce": ce.item(), "states": states.item()}
    if out.centre is not None:
        centres = torch.full((len(targets), most + 1, 2), float("nan"))
        for b, t in enumerate(targets):
            centres[b, 1 : len(t.states) + 1] = torch.from_numpy(t.centroids())
        points = torch.stack([v, u], -1)
        distance2 = ((points[:, :, None] - centres[:, None, 1:]) ** 2).sum(-1).nan_to_num(nan=float("inf"))
        heat = torch.exp(-distance2 / (2 * config.centre_sigma**2)).amax(-1) if most else torch.zeros_like(v)
        centre = F.mse_loss(sample(out.centre)[:, 0], heat)
        own = torch.gather(centres, 1, ids[..., None].expand(-1, -1, 2)).nan_to_num(nan=0.0)
        offset_error = (sample(out.offset).transpose(1, 2) - (own - points) / OFFSET_UNIT).abs().sum(-1)
        offset = (offset_error * on_object).sum() / objects
        loss = loss + config.centre_weight * centre + config.offset_weight * offset
        parts |= {"centre": centre.item(), "offset": offset.item()}
    return loss, {"loss": loss.item(), **parts}


def learning_rate(config: SGGConfig, step: int) -> float:
    """Linear warm-up over ``warmup`` steps, then cosine decay to 0 at ``steps``."""
    warm = min(1.0, (step + 1) / max(config.warmup, 1))
    return config.lr * warm * 0.5 * (1 + math.cos(math.pi * min(step / config.steps, 1.0)))


@dataclass(frozen=True)
class TrainResult:
    """What a ``train_sgg`` call did."""

    out: Path
    step: int
    """Steps done in all calls so far."""
    steps: int
    """The run's length (``SGGConfig.steps``)."""
    losses: tuple[float, ...]
    """The loss of every step of the run, resumed ones included."""
    seconds: float
    """Training seconds of all calls."""
    seconds_per_step: float
    """Median seconds per step of this call (NaN when it did none)."""

    @property
    def finished(self) -> bool:
        return self.step >= self.steps


@dataclass(frozen=True)
class _FrameBatch:
    """A step's frames."""

    image: torch.Tensor
    """(B, 3, side, side) normalised (``pyramid.normalise``)."""
    levels: tuple[torch.Tensor, ...]
    """The frozen pyramid's features of ``image``."""
    targets: list[FrameTargets]


class _SGGTraining:
    """The SGG decoder's training as ``trainer.fit``'s ``Training``: an epoch is one optimizer step on
    ``config.batch`` frames drawn from the run's own random streams (frame choice, flips and jitter;
    point sampling), which its checkpoint keeps, so a run resumes at any step."""

    steps_per_epoch = 1

    def __init__(self, frames: FrameSet, frames_dir: Path, config: SGGConfig, seed: int):
        self.frames, self.frames_dir, self.config, self.seed = frames, frames_dir, config, seed
        self.model = Decoder(config).train()
        self.optimizer = torch.optim.AdamW(self.model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
        self.frame_rng = np.random.default_rng(seed)
        self.generator = torch.Generator().manual_seed(seed)
        self.side = padded_side(*self.frames.shape)
        self.pyramid = Pyramid(self.side)
        self.augment = config.flip or config.jitter > 0
        self.in_memory = len(self.frames) <= MEMORY_CACHE_FRAMES
        self.targets_cache: dict[int, FrameTargets] = {}
        self.features_cache: dict[int, tuple[torch.Tensor, ...]] = {}

    def batches(self, epoch: int, rng: random.Random | None) -> list[_FrameBatch]:
        """The step's one batch."""
        config, frames = self.config, self.frames
        chosen = np.sort(self.frame_rng.choice(len(frames), min(config.batch, len(frames)), replace=False))
        flips = self.frame_rng.random(len(chosen)) < 0.5 if config.flip else np.zeros(len(chosen), dtype=bool)
        batch = []
        for k, flip in zip(chosen, flips):
            one = self.targets_cache.get(int(k)) or FrameTargets.of(frames, int(k))
            if self.in_memory:
                self.targets_cache[int(k)] = one
            one = one.flipped() if flip else one
            if config.jitter > 0:
                one = FrameTargets(_jittered(one.rgb, config.jitter, self.frame_rng), one.labels, one.ids, one.states)
            batch.append(one)
        image = normalise(np.stack([t.rgb for t in batch]), self.side)
        if self.augment or not self.in_memory:
            levels = self.pyramid.features(image)
        else:
            for k, row in zip(chosen, image):
                if int(k) not in self.features_cache:
                    self.features_cache[int(k)] = tuple(f[0].half() for f in self.pyramid.features(row[None]))
            levels = tuple(torch.stack([self.features_cache[int(k)][i] for k in chosen]).float() for i in range(3))
        return [_FrameBatch(image, levels, batch)]

    def loss(self, batch: _FrameBatch) -> StepLoss:
        out = self.model(batch.image, *batch.levels)
        loss, parts = point_loss(out, batch.targets, self.side, self.config, self.generator)
        return StepLoss(loss, parts, len(batch.targets))

    def learning_rate(self, epoch: int) -> float:
        return learning_rate(self.config, epoch)

    def validate(self) -> dict[str, float]:
        return {}

    def record(self, result: EpochResult) -> dict[str, Any]:
        return {"step": result.epoch, "loss": result.train_loss, "seconds": result.seconds}

    def restore(self, saved: dict[str, Any]) -> TrainerState:
        self.frame_rng.bit_generator.state = saved["rng"]["frames"]
        self.generator.set_state(saved["rng"]["points"])
        history = [{"step": k + 1, "loss": loss} for k, loss in enumerate(saved["losses"])]
        return TrainerState(saved["step"], history, seconds=saved["seconds"])

    def payload(self, state: TrainerState) -> dict[str, Any]:
        return {
            "format": SGG_CHECKPOINT_FORMAT,
            "config": self.config.to_dict(),
            "seed": self.seed,
            "classes": list(class_vocabulary()),
            "state_flags": list(STATE_FLAGS),
            "step": state.epoch,
            "rng": {"frames": self.frame_rng.bit_generator.state, "points": self.generator.get_state()},
            "losses": [entry["loss"] for entry in state.history],
            "seconds": state.seconds,
            "frames": str(self.frames_dir),
            "versions": {name: version(name) for name in ("vsgm-bench", "torch", "onnxruntime")},
        }


def _settings(config: dict[str, Any], seed: int) -> dict[str, Any]:
    """What a resumed run must share with its checkpoint: the config (``SGGConfig.to_dict``) but its
    length, and the seed."""
    return {**{k: v for k, v in config.items() if k != "steps"}, "seed": seed}


def train_sgg(
    frames_dir: Path,
    out: Path,
    config: SGGConfig,
    seed: int = 0,
    minutes: float | None = None,
    max_steps: int | None = None,
    progress: bool = True,
) -> TrainResult:
    """Trains (or continues) an SGG on a frame set with ``trainer.fit``; writes the checkpoint ``out``.

    Args:
        frames_dir: a frame set (``vsgm-bench sgg data``).
        out: the checkpoint file: continued when it exists, written every ``checkpoint_every``
            steps and when this call stops.
        config: model and training settings.
        seed: seeds the decoder's initialisation, the frame choice and the point sampling.
        minutes: stop this call after this much wall-clock time (the next call continues).
        max_steps: stop this call after this many steps (the next call continues).
        progress: show a tqdm bar with the loss.
    """
    frames = FrameSet(frames_dir)
    out = Path(out)
    saved = resume_point(
        out, read_checkpoint, _settings(config.to_dict(), seed), lambda saved: _settings(saved["config"], saved["seed"])
    )
    settings = LoopSettings(
        name=f"sgg {config.candidate}",
        seed=seed,
        epochs=config.steps,
        reseed_epochs=False,
        save_every=config.checkpoint_every,
        report_epochs=False,
    )
    result = fit(
        lambda saved: _SGGTraining(frames, frames_dir, config, seed),
        settings,
        RunFiles(out),
        saved,
        Budget(max_steps, minutes),
        progress,
    )
    state = result.state
    times = [entry["seconds"] for entry in result.this_call]
    return TrainResult(
        out,
        state.epoch,
        config.steps,
        tuple(entry["loss"] for entry in state.history),
        state.seconds,
        float(np.median(times)) if times else float("nan"),
    )
