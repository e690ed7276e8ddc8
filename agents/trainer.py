"""The one training loop of every learned part: behaviour cloning of the policies (``agents/training.py``,
the VSGM paper's Eq. 3), of ``skill-bc`` (``agents/skills/bc.py``) and the SGG's decoder (``agents/sgg/train.py``).

A training supplies what is its own (a ``Training``): its model and optimizer, its batches, its
``loss(batch)``, its validation, its learning rate, its history entry and its checkpoint's entries. The
loop (``fit``) owns the rest, as LeRobot's ``lerobot_train.py`` does around its ``update_policy``
(forward, backward, gradient clip, optimizer step):

* seeding: ``torch.manual_seed(seed)`` before the model is built, and, where the training draws afresh
  each epoch (``LoopSettings.reseed_epochs``), ``torch.manual_seed`` and a ``random.Random`` of
  ``epoch_seed(seed, epoch)`` at each epoch's start, so that an epoch's shuffle, dropout and sampling are
  the same whether the run was resumed before it or not;
* the epoch loop; a training that streams batches without epochs (the SGG, whose random streams live
  in its checkpoint) runs epochs of one optimizer step each;
* the optimizer step (``optimizer_step``), with the gradient clipped to ``LoopSettings.clip_norm``;
* checkpoints written atomically (``vsgm_bench.core.files``): the last one every ``save_every`` epochs and
  when a call stops (``LAST_CHECKPOINT``, which a rerun resumes from), and the best one, by validation
  loss (train loss without a validation set), as MOCA picks its checkpoint (``BEST_CHECKPOINT``);
* resuming: ``resume_point`` reads the last checkpoint and refuses, with a ValueError naming the file,
  one that is unreadable, holds no optimizer state, or was trained with other settings (the run's
  length aside: a resumed run may train longer);
* the history (one entry per epoch) written atomically after every epoch (``HISTORY_FILE``);
* a tqdm progress bar over the run's optimizer steps, showing the recent loss.
"""

from __future__ import annotations

import random
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any, Generic, Protocol, TypeVar

import numpy as np
import torch

from vsgm_bench.core.files import atomic_path, write_json

LAST_CHECKPOINT = "last.pt"
"""A run folder's checkpoint of its last epoch, which training resumes from."""
BEST_CHECKPOINT = "best.pt"
"""A run folder's checkpoint of its lowest validation loss (train loss without a validation set)."""
HISTORY_FILE = "history.json"
"""A run folder's history: one entry per epoch."""
PROGRESS_WINDOW = 50
"""The progress bar shows the mean loss of this many last optimizer steps."""

BatchT = TypeVar("BatchT")


def epoch_seed(seed: int, epoch: int) -> int:
    """The seed of epoch ``epoch`` (0-based) of a run seeded ``seed``."""
    return seed * 1000 + epoch


class TrainMean(Enum):
    """How an epoch's train loss averages its optimizer steps' losses."""

    BATCH = "batch"
    """Each batch counts once (the mean of the steps' losses)."""
    ITEM = "item"
    """Each item counts once: the steps' losses weighted by their ``StepLoss.items``."""


@dataclass(frozen=True)
class LoopSettings:
    """How ``fit`` runs a training."""

    name: str
    """Names the run in the progress bar and the epoch messages."""
    seed: int
    epochs: int
    """The run's length; a resumed run may be longer than the one it resumes."""
    clip_norm: float | None = None
    """Clip the gradient's norm to this before each optimizer step; None: no clipping."""
    reseed_epochs: bool = True
    """Seed torch and the epoch's ``random.Random`` with ``epoch_seed`` at each epoch's start; False for a
    training that keeps its own random streams in its checkpoint (it is given no ``random.Random``)."""
    train_mean: TrainMean = TrainMean.BATCH
    save_every: int = 1
    """Write the last checkpoint every this many epochs (and always when a call stops)."""
    best_keeps_optimizer: bool = True
    """The best checkpoint holds the optimizer state too (False: it is the model to evaluate or ship)."""
    threads: int | None = None
    """``torch.set_num_threads``; None leaves it as it is."""
    report_epochs: bool = True
    """Write a line per epoch (train and validation loss, seconds) above the progress bar."""

    def __post_init__(self):
        if self.epochs < 0 or self.save_every < 1 or (self.clip_norm is not None and self.clip_norm <= 0):
            raise ValueError(
                f"need epochs >= 0, save_every >= 1 and clip_norm > 0 or None; got epochs={self.epochs}, "
                f"save_every={self.save_every}, clip_norm={self.clip_norm}"
            )


@dataclass(frozen=True)
class RunFiles:
    """Where ``fit`` writes."""

    last: Path
    """The last checkpoint, resumed from."""
    best: Path | None = None
    """The best checkpoint; None: not written."""
    history: Path | None = None
    """The history's JSON; None: not written (the checkpoint still holds it)."""

    @classmethod
    def folder(cls, out: Path) -> RunFiles:
        """A run folder's files: ``LAST_CHECKPOINT``, ``BEST_CHECKPOINT`` and ``HISTORY_FILE``."""
        return cls(out / LAST_CHECKPOINT, out / BEST_CHECKPOINT, out / HISTORY_FILE)


@dataclass(frozen=True)
class Budget:
    """When a call stops before the run's end (the next call continues)."""

    epochs: int | None = None
    """Stop after this many epochs of this call."""
    minutes: float | None = None
    """Stop before the first epoch that starts after this much wall-clock time."""


@dataclass(frozen=True)
class StepLoss:
    """What a training's ``loss`` gives for one batch."""

    loss: torch.Tensor
    """The scalar to minimise."""
    parts: dict[str, float]
    """Its value (``loss``) and its terms, for the history."""
    items: int = 1
    """The items the batch holds (frames, expert steps): ``TrainMean.ITEM``'s weight, and speed figures."""


@dataclass(frozen=True)
class EpochResult:
    """One epoch, for a training's history entry."""

    epoch: int
    """1-based."""
    train_loss: float
    items: int
    """Items trained on (``StepLoss.items`` summed)."""
    seconds: float
    """Training time, validation excluded."""
    valid: dict[str, float]
    """The validation's terms (``loss`` first of all); empty without a validation set."""

    @property
    def score(self) -> float:
        """What the best checkpoint minimises: the validation loss, else the train loss."""
        return self.valid.get("loss", self.train_loss)


@dataclass
class TrainerState:
    """Where a run stands; each training keeps it in its checkpoint in its own form (``Training.restore``)."""

    epoch: int = 0
    """Epochs done."""
    history: list[dict[str, Any]] = field(default_factory=list)
    """One ``Training.record`` per epoch done."""
    best_loss: float = float("inf")
    best_epoch: int = 0
    """The epoch the best checkpoint holds (0: none yet)."""
    seconds: float = 0.0
    """Training seconds of all calls."""


class Training(Protocol[BatchT]):
    """What a training supplies to ``fit``."""

    model: torch.nn.Module
    optimizer: torch.optim.Optimizer
    steps_per_epoch: int
    """Optimizer steps per epoch (the progress bar's unit)."""

    def batches(self, epoch: int, rng: random.Random | None) -> Iterable[BatchT]:
        """Epoch ``epoch``'s batches (0-based), drawn with ``rng`` (None unless ``reseed_epochs``)."""

    def loss(self, batch: BatchT) -> StepLoss:
        """The loss of a batch, with the model in training mode."""

    def learning_rate(self, epoch: int) -> float:
        """The learning rate of epoch ``epoch`` (0-based)."""

    def validate(self) -> dict[str, float]:
        """The validation loss (``loss``) and its terms, with the model back in training mode after;
        empty without a validation set."""

    def record(self, result: EpochResult) -> dict[str, Any]:
        """The history's entry of an epoch."""

    def restore(self, saved: dict[str, Any]) -> TrainerState:
        """The state of a checkpoint written with ``payload``, and the training's own state (random
        streams) set from it; the model and the optimizer are loaded by ``fit``."""

    def payload(self, state: TrainerState) -> dict[str, Any]:
        """A checkpoint's entries besides the model's (``state_dict``) and the optimizer's (``optimizer``)."""


@dataclass(frozen=True)
class FitResult(Generic[BatchT]):
    """What a ``fit`` call did."""

    training: Training[BatchT]
    state: TrainerState
    epochs_before: int
    """Epochs already done when the call started (resumed)."""

    @property
    def this_call(self) -> list[dict[str, Any]]:
        """The history entries of the epochs this call trained."""
        return self.state.history[self.epochs_before :]


def resume_point(
    path: Path,
    read: Callable[[Path], dict[str, Any]],
    settings: dict[str, Any],
    saved_settings: Callable[[dict[str, Any]], dict[str, Any]],
) -> dict[str, Any] | None:
    """The checkpoint ``path`` that a run of ``settings`` resumes from, None where there is none.

    Args:
        path: the run's last checkpoint.
        read: reads a checkpoint of the training's kind; ValueError naming the file when it cannot.
        settings: the run's settings that must match, its length left out.
        saved_settings: the same settings, of a checkpoint that ``read`` returned.

    Raises:
        ValueError: naming ``path``, when it cannot be read (truncated, corrupt, of another kind), holds no
            optimizer state (an exported checkpoint) or was trained with other settings (naming them).
    """
    if not path.exists():
        return None
    fix = "delete it to train from scratch"
    try:
        saved = read(path)
    except ValueError as err:
        raise ValueError(f"cannot resume: {err}; {fix}") from err
    if "optimizer" not in saved:
        raise ValueError(f"cannot resume: {path} holds no optimizer state (an exported checkpoint?); {fix}")
    theirs = saved_settings(saved)
    differing = sorted(k for k in settings.keys() | theirs.keys() if settings.get(k) != theirs.get(k))
    if differing:
        shown = ", ".join(f"{k} {theirs.get(k)!r} there, {settings.get(k)!r} here" for k in differing)
        raise ValueError(
            f"{path} was trained with another configuration or seed ({shown}); use another --out or delete it"
        )
    return saved


def save_checkpoint(payload: dict[str, Any], path: Path) -> None:
    """``torch.save`` of ``payload`` to ``path``, atomically."""
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)


def optimizer_step(
    model: torch.nn.Module, optimizer: torch.optim.Optimizer, loss: torch.Tensor, clip_norm: float | None
) -> None:
    """One update: gradients of ``loss`` (the previous ones dropped), their norm clipped to
    ``clip_norm`` (None: not clipped), the optimizer's step."""
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    if clip_norm is not None:
        torch.nn.utils.clip_grad_norm_(model.parameters(), clip_norm)
    optimizer.step()


def _epoch_loss(losses: list[float], items: list[int], mean: TrainMean) -> float:
    """An epoch's train loss from its steps' losses and items."""
    if mean is TrainMean.BATCH:
        return float(np.mean(losses))
    total = 0.0
    for loss, count in zip(losses, items):
        total += loss * count
    return total / sum(items)


def fit(
    build: Callable[[dict[str, Any] | None], Training[BatchT]],
    settings: LoopSettings,
    files: RunFiles,
    saved: dict[str, Any] | None = None,
    budget: Budget = Budget(),
    progress: bool = True,
) -> FitResult[BatchT]:
    """Trains a run to ``settings.epochs`` epochs or until ``budget`` stops it; see the module docstring.

    Args:
        build: makes the training (its model initialised from the seeded torch generator) for the
            checkpoint it resumes from (``resume_point``), or None for a new run.
        settings: the loop's settings.
        files: where the checkpoints and the history go; the last checkpoint's folder is made.
        saved: the checkpoint to resume from (``resume_point``'s).
        budget: when this call stops early.
        progress: show the progress bar and the epoch messages.
    """
    from tqdm import tqdm

    if settings.threads is not None:
        torch.set_num_threads(settings.threads)
    torch.manual_seed(settings.seed)
    training = build(saved)
    state = TrainerState()
    if saved is not None:
        training.model.load_state_dict(saved["state_dict"])
        training.optimizer.load_state_dict(saved["optimizer"])
        state = training.restore(saved)
    files.last.parent.mkdir(parents=True, exist_ok=True)

    def payload(with_optimizer: bool) -> dict[str, Any]:
        optimizer = {"optimizer": training.optimizer.state_dict()} if with_optimizer else {}
        return {**training.payload(state), "state_dict": training.model.state_dict(), **optimizer}

    before, saved_at = state.epoch, state.epoch if saved is not None else None
    started = time.perf_counter()
    recent: deque[float] = deque(maxlen=PROGRESS_WINDOW)
    spe = training.steps_per_epoch
    with tqdm(
        total=settings.epochs * spe, initial=state.epoch * spe, desc=settings.name, disable=not progress, leave=False
    ) as bar:
        for epoch in range(state.epoch, settings.epochs):
            if budget.epochs is not None and epoch - before >= budget.epochs:
                break
            if budget.minutes is not None and time.perf_counter() - started > 60 * budget.minutes:
                break
            epoch_started = time.perf_counter()
            rng = None
            if settings.reseed_epochs:
                torch.manual_seed(epoch_seed(settings.seed, epoch))
                rng = random.Random(epoch_seed(settings.seed, epoch))
            for group in training.optimizer.param_groups:
                group["lr"] = training.learning_rate(epoch)
            training.model.train()
            losses, items = [], []
            for batch in training.batches(epoch, rng):
                step = training.loss(batch)
                optimizer_step(training.model, training.optimizer, step.loss, settings.clip_norm)
                losses.append(step.parts["loss"])
                items.append(step.items)
                recent.append(step.parts["loss"])
                bar.update()
                bar.set_postfix(loss=f"{np.mean(recent):.3f}")
            seconds = time.perf_counter() - epoch_started
            result = EpochResult(
                epoch + 1,
                _epoch_loss(losses, items, settings.train_mean),
                sum(items),
                seconds,
                training.validate(),
            )
            state.history.append(training.record(result))
            state.epoch, state.seconds = epoch + 1, state.seconds + seconds
            if result.score < state.best_loss:
                state.best_loss, state.best_epoch = result.score, epoch + 1
                if files.best is not None:
                    save_checkpoint(payload(settings.best_keeps_optimizer), files.best)
            if state.epoch % settings.save_every == 0:
                save_checkpoint(payload(True), files.last)
                saved_at = state.epoch
            if files.history is not None:
                write_json(files.history, state.history)
            if progress and settings.report_epochs:
                valid = f", valid loss {result.valid['loss']:.3f}" if "loss" in result.valid else ""
                loss = f"train loss {result.train_loss:.3f}{valid}"
                tqdm.write(f"{settings.name} epoch {epoch + 1}: {loss} ({seconds:.1f} s)")
    if saved_at != state.epoch:
        save_checkpoint(payload(True), files.last)
    return FitResult(training, state, before)
