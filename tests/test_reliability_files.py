"""Files users share (checkpoints, a demo folder's feature cache) are read with
``torch.load(weights_only=True)``: a pickle that would run code is refused in one line, and the
committed checkpoints still load (issue 31, item 1)."""

from __future__ import annotations

import os
import pickle
from dataclasses import asdict

import pytest
import torch
from torch_geometric.data import Data

from vsgm_bench.agents.features import GraphSequence, TrajectoryFeatures
from vsgm_bench.agents.learned import load_checkpoint, shipped_checkpoint_path
from vsgm_bench.agents.sgg import default_sgg_path
from vsgm_bench.agents.sgg import model as sgg_model


class _RunsCode:
    """Unpickles as a call of ``os.mkdir(marker)``: a visible side effect, were it ever loaded."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.mkdir, (self.marker,))


def _features() -> TrajectoryFeatures:
    graph = Data(x=torch.arange(6.0).reshape(3, 2).half(), edge_index=torch.tensor([[0, 1], [1, 2]]))
    return TrajectoryFeatures(
        "t0",
        "Put a mug on the table.",
        ["Go to the counter."],
        torch.zeros(2, 4, 1, 1, dtype=torch.float16),
        torch.tensor([3, 0]),
        torch.tensor([-100, -100]),
        torch.tensor([0.0, 1.0]),
        {"current": GraphSequence.of([graph, graph])},
    )


@pytest.mark.parametrize("legacy", [False, True], ids=["zip", "legacy-pickle"])
def test_a_checkpoint_that_would_run_code_is_refused_in_one_line(tmp_path, legacy):
    marker, path = tmp_path / "ran", tmp_path / "shared.pt"
    payload = {"agent": "vsgm", "policy_config": _RunsCode(marker)}
    torch.save(payload, path, _use_new_zipfile_serialization=not legacy)
    with pytest.raises(ValueError) as err:
        load_checkpoint(path, "vsgm")
    message = str(err.value)
    assert "\n" not in message and str(path) in message and "could run code" in message
    assert "mkdir" in message
    assert not marker.exists()


def test_a_damaged_checkpoint_is_not_called_code(tmp_path):
    path = tmp_path / "damaged.pt"
    path.write_bytes(pickle.dumps({"agent": "vsgm"})[:-3])
    with pytest.raises(ValueError, match="damaged or not a torch file") as err:
        load_checkpoint(path, "vsgm")
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("agent", ["vsgm", "skill-bc"])
def test_the_committed_checkpoints_still_load(agent):
    payload = load_checkpoint(shipped_checkpoint_path(agent), agent)
    assert payload["agent"] == agent and payload["state_dict"]


def test_the_committed_sgg_checkpoint_still_loads():
    assert sgg_model.read_checkpoint(default_sgg_path())["state_dict"]


def test_feature_cache_round_trips_as_plain_tensors(tmp_path):
    features = _features()
    features.save(tmp_path / "traj.pt")
    torch.load(tmp_path / "traj.pt", weights_only=True)  # nothing but tensors and containers
    loaded = TrajectoryFeatures.load(tmp_path / "traj.pt")
    assert loaded.trajectory_id == "t0" and loaded.instructions == features.instructions
    for name in ("frames", "actions", "classes", "subgoal_progress"):
        assert torch.equal(getattr(loaded, name), getattr(features, name))
    assert loaded.graphs["current"].rows.shape == (3, 2)  # the second step's rows repeat the first's
    for got, want in zip(asdict(loaded.graphs["current"]).values(), asdict(features.graphs["current"]).values()):
        assert torch.equal(got, want)


def test_a_feature_cache_file_that_would_run_code_is_refused(tmp_path):
    marker, path = tmp_path / "ran", tmp_path / "traj.pt"
    torch.save({"trajectory_id": _RunsCode(marker)}, path)
    with pytest.raises(ValueError, match="could run code") as err:
        TrajectoryFeatures.load(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value) and "rebuild" in str(err.value)
    assert not marker.exists()


def test_a_feature_cache_file_of_pickled_graphs_is_refused_with_what_to_do(tmp_path):
    path = tmp_path / "traj.pt"
    features = _features()
    torch.save({name: getattr(features, name) for name in features.__dataclass_fields__}, path)
    with pytest.raises(ValueError, match="delete it") as err:
        TrajectoryFeatures.load(path)
    assert str(path) in str(err.value)
