"""The one training loop (agents/trainer.py) on a tiny regression: resuming after an interruption,
the history's atomic writes, the best checkpoint, and refusing another run's checkpoint."""

from __future__ import annotations

import json
import random
from pathlib import Path
from typing import Any

import pytest
import torch

from vsgm_bench.agents.trainer import (
    BEST_CHECKPOINT,
    HISTORY_FILE,
    LAST_CHECKPOINT,
    Budget,
    EpochResult,
    LoopSettings,
    RunFiles,
    StepLoss,
    TrainerState,
    fit,
    resume_point,
)
from vsgm_bench.core import files

EPOCHS = 6
INPUTS = torch.linspace(-1, 1, 60).reshape(20, 3)
TARGETS = INPUTS @ torch.tensor([[0.5], [-1.0], [2.0]])


class Interrupted(Exception):
    """What the test raises to kill a run mid-epoch."""


class Regression:
    """A tiny ``Training``: a dropout MLP fit to a linear map, in shuffled batches of 4."""

    steps_per_epoch = 5

    def __init__(self, lr: float, valid_losses: list[float] | None = None, die_at_step: int | None = None):
        self.model = torch.nn.Sequential(torch.nn.Linear(3, 8), torch.nn.Dropout(0.2), torch.nn.Linear(8, 1))
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=lr)
        self.lr, self.valid_losses, self.die_at_step = lr, valid_losses, die_at_step
        self.steps = self.epoch = 0

    def batches(self, epoch: int, rng: random.Random | None) -> list[list[int]]:
        order = list(range(len(INPUTS)))
        rng.shuffle(order)
        return [order[k : k + 4] for k in range(0, len(order), 4)]

    def loss(self, batch: list[int]) -> StepLoss:
        self.steps += 1
        if self.steps == self.die_at_step:
            raise Interrupted
        loss = torch.nn.functional.mse_loss(self.model(INPUTS[batch]), TARGETS[batch])
        return StepLoss(loss, {"loss": loss.item()}, len(batch))

    def learning_rate(self, epoch: int) -> float:
        return self.lr * 0.5 ** (epoch // 3)

    def validate(self) -> dict[str, float]:
        """A scripted validation loss per epoch (none without a script)."""
        return {} if self.valid_losses is None else {"loss": self.valid_losses[self.epoch]}

    def record(self, result: EpochResult) -> dict[str, Any]:
        self.epoch = result.epoch
        return {"epoch": result.epoch, "train_loss": result.train_loss, **result.valid, "seconds": result.seconds}

    def restore(self, saved: dict[str, Any]) -> TrainerState:
        state = saved["state"]
        self.epoch = state["epoch"]
        return TrainerState(state["epoch"], state["history"], state["best_loss"], state["best_epoch"])

    def payload(self, state: TrainerState) -> dict[str, Any]:
        return {
            "lr": self.lr,
            "state": {
                "epoch": state.epoch,
                "history": state.history,
                "best_loss": state.best_loss,
                "best_epoch": state.best_epoch,
            },
        }


def _run(out: Path, epochs: int = EPOCHS, lr: float = 0.01, **training: Any) -> TrainerState:
    """A run in folder ``out``, resumed from its last checkpoint when there is one."""
    run = RunFiles.folder(out)
    saved = resume_point(run.last, _read, {"lr": lr}, lambda saved: {"lr": saved["lr"]})
    settings = LoopSettings(name="regression", seed=3, epochs=epochs, clip_norm=1.0)
    return fit(lambda saved: Regression(lr, **training), settings, run, saved, progress=False).state


def _read(path: Path) -> dict[str, Any]:
    """A checkpoint; ValueError naming the file when it is not one (as ``learned.load_checkpoint``)."""
    try:
        return torch.load(path, weights_only=False)
    except (RuntimeError, EOFError) as err:
        raise ValueError(f"{path} is not a checkpoint ({err})") from err


def _weights(path: Path) -> dict[str, torch.Tensor]:
    return torch.load(path, weights_only=False)["state_dict"]


def _without_seconds(history: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in entry.items() if k != "seconds"} for entry in history]


def test_a_run_killed_mid_epoch_resumes_to_the_uninterrupted_runs_weights_and_losses(tmp_path):
    whole = _run(tmp_path / "whole")
    with pytest.raises(Interrupted):
        _run(tmp_path / "split", die_at_step=3 * Regression.steps_per_epoch + 2)  # in the 4th epoch
    assert torch.load(tmp_path / "split" / LAST_CHECKPOINT, weights_only=False)["state"]["epoch"] == 3
    resumed = _run(tmp_path / "split")
    assert resumed.epoch == EPOCHS and _without_seconds(resumed.history) == _without_seconds(whole.history)
    a, b = _weights(tmp_path / "whole" / LAST_CHECKPOINT), _weights(tmp_path / "split" / LAST_CHECKPOINT)
    assert all(torch.equal(a[k], b[k]) for k in a)
    losses = [entry["train_loss"] for entry in whole.history]
    assert losses[-1] < losses[0]


def test_the_history_is_complete_after_every_epoch_and_never_torn(tmp_path, monkeypatch):
    state = _run(tmp_path / "run", epochs=2)
    history = json.loads((tmp_path / "run" / HISTORY_FILE).read_text())
    assert history == json.loads(json.dumps(state.history)) and [h["epoch"] for h in history] == [1, 2]
    real_fsync = files.fsync_path

    def fail_on_the_history(path):
        if Path(path).name.startswith(f".{HISTORY_FILE}."):
            raise OSError("disk full")
        real_fsync(path)

    monkeypatch.setattr(files, "fsync_path", fail_on_the_history)
    with pytest.raises(OSError, match="disk full"):
        _run(tmp_path / "run", epochs=3)
    assert json.loads((tmp_path / "run" / HISTORY_FILE).read_text()) == history
    assert not list((tmp_path / "run").glob(files.temp_pattern("*")))


def test_the_best_checkpoint_holds_the_epoch_of_the_lowest_validation_loss(tmp_path):
    scripted = [3.0, 1.0, 2.0, 0.5, 0.5, 4.0]
    state = _run(tmp_path / "valid", valid_losses=scripted)
    best = torch.load(tmp_path / "valid" / BEST_CHECKPOINT, weights_only=False)
    assert state.best_epoch == 4 and best["state"]["epoch"] == 4 and best["state"]["best_loss"] == 0.5
    assert not all(
        torch.equal(w, best["state_dict"][k]) for k, w in _weights(tmp_path / "valid" / LAST_CHECKPOINT).items()
    )
    train = _run(tmp_path / "train")  # no validation set: the train loss picks it
    losses = [entry["train_loss"] for entry in train.history]
    assert train.best_epoch == 1 + losses.index(min(losses))
    saved = torch.load(tmp_path / "train" / BEST_CHECKPOINT, weights_only=False)
    assert saved["state"]["epoch"] == train.best_epoch


def test_a_last_checkpoint_of_another_configuration_is_refused_and_kept(tmp_path):
    _run(tmp_path / "run", epochs=1)
    last = tmp_path / "run" / LAST_CHECKPOINT
    before = last.read_bytes()
    with pytest.raises(ValueError, match="trained with another configuration") as err:
        _run(tmp_path / "run", epochs=2, lr=0.5)
    assert str(last) in str(err.value) and "lr 0.01 there, 0.5 here" in str(err.value)
    assert last.read_bytes() == before
    _run(tmp_path / "run", epochs=2)  # a longer run of the same configuration resumes
    exported = {k: v for k, v in torch.load(last, weights_only=False).items() if k != "optimizer"}
    torch.save(exported, last)
    with pytest.raises(ValueError, match="holds no optimizer state"):
        _run(tmp_path / "run", epochs=3)
    last.write_bytes(before[: len(before) // 2])
    with pytest.raises(ValueError, match="cannot resume") as err:
        _run(tmp_path / "run", epochs=3)
    assert str(last) in str(err.value)


def test_a_budget_stops_the_call_and_saves_where_it_stopped(tmp_path):
    run = RunFiles(tmp_path / "stream.pt")
    settings = LoopSettings(name="stream", seed=0, epochs=4, save_every=3)

    def build(saved: dict[str, Any] | None) -> Regression:
        return Regression(0.01)

    stopped = fit(build, settings, run, budget=Budget(minutes=0), progress=False)
    assert stopped.state.epoch == 0 and run.last.is_file()
    saved = torch.load(run.last, weights_only=False)
    two = fit(build, settings, run, saved, Budget(epochs=2), progress=False)
    assert two.state.epoch == 2 and len(two.this_call) == 2
    assert torch.load(run.last, weights_only=False)["state"]["epoch"] == 2
    assert not (tmp_path / HISTORY_FILE).exists()
