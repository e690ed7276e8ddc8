"""``vsgm-bench train`` on damaged input: a truncated, empty, garbage or missing trajectory file, a
corrupt ``trajectories.json`` or a truncated ``last.pt`` is one ``error: ...`` line naming the file,
found before any featurizing, and nothing in the run folder is written. One short recorded demo,
32x32, keeps it fast."""

from __future__ import annotations

from pathlib import Path

import h5py
import pytest
import torch
from typer.testing import CliRunner

from vsgm_bench.agents.training import LAST_CHECKPOINT
from vsgm_bench.cli import app
from vsgm_bench.tasks.demos import INDEX_NAME, DemoDataset, trajectory_name

runner = CliRunner()


def _trajectory(folder: Path) -> tuple[Path, str]:
    """The folder's one trajectory file and its group's name."""
    (entry,) = DemoDataset(folder, obs_keys=()).episodes
    return folder / entry["file"], trajectory_name(entry["episode_id"])


def _train(demos: Path, out: Path) -> str:
    """``vsgm-bench train`` on ``demos``; checks that it failed with one ``error: ...`` line and
    returns that line."""
    result = runner.invoke(app, ["train", "--agent", "seq2seq", "--data", str(demos), "--out", str(out)])
    assert result.exit_code != 0
    assert result.output.splitlines() == [result.output.strip()], result.output
    assert result.output.startswith("error: "), result.output
    return result.output


@pytest.mark.parametrize(
    "damage, problem",
    [
        (lambda path: path.write_bytes(path.read_bytes()[: path.stat().st_size // 2]), "truncated file"),
        (lambda path: path.write_bytes(b""), "is empty"),
        (lambda path: path.write_bytes(bytes(range(256)) * 8), "not a readable HDF5 file"),
        (Path.unlink, "is listed in trajectories.json but does not exist"),
    ],
    ids=["truncated", "empty", "garbage", "missing"],
)
def test_a_damaged_trajectory_file_is_one_line_naming_it(demos, tmp_path, damage, problem):
    path, _ = _trajectory(demos)
    damage(path)
    message = _train(demos, tmp_path / "run")
    assert str(path) in message and problem in message, message
    assert not (demos / "features").exists(), "featurizing started before the files were checked"
    assert list((tmp_path / "run").iterdir()) == []


def test_a_corrupt_index_is_one_line_naming_it(demos, tmp_path):
    index = demos / INDEX_NAME
    index.write_text(index.read_text()[:200])
    message = _train(demos, tmp_path / "run")
    assert str(index) in message and "not valid JSON" in message, message


def test_a_truncated_last_checkpoint_is_one_line_naming_it_and_kept(demos, tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    last = out / LAST_CHECKPOINT
    torch.save({"state_dict": {"w": torch.zeros(4096)}}, last)
    truncated = last.read_bytes()[: last.stat().st_size // 2]
    last.write_bytes(truncated)
    message = _train(demos, out)
    assert str(last) in message and "cannot resume" in message, message
    assert last.read_bytes() == truncated and sorted(p.name for p in out.iterdir()) == [LAST_CHECKPOINT]
    assert not (demos / "features").exists()


def test_a_damaged_chunk_read_later_is_a_value_error_naming_the_file(demos):
    path, group = _trajectory(demos)
    with h5py.File(path, "r") as file:
        chunk = file[f"{group}/obs/rgb"].id.get_chunk_info(0)
    with path.open("r+b") as raw:
        raw.seek(chunk.byte_offset)
        raw.write(b"\xff" * chunk.size)
    dataset = DemoDataset(demos, obs_keys=("rgb",), masks=False)
    dataset.check()  # the file opens and holds every array: only reading the chunk finds the damage
    with pytest.raises(ValueError, match="cannot be read") as err:
        dataset[0]
    assert str(path) in str(err.value)
    dataset.close()
