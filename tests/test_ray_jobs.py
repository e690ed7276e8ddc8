"""The long jobs besides ``run`` on Ray (issue 33, item 3): ``generate``'s demos, ``episodes verify``'s
record, ``sgg data``'s frame set and the training feature cache written through Ray tasks
(``core.workers.map_in_processes`` with a ``ray_address``; the cache also in the process pool) are
byte-identical to the serial ones, and each command's ``--ray`` is checked before any work starts.

The Ray runs share one loopback head for the module (``test_ray``'s ``ray start --block``, stopped
by pid when the module ends).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from test_ray import AUTH_TOKEN, _stop, start_head
from typer.testing import CliRunner

from vsgm_bench.cli import app
from vsgm_bench.tasks.episodes import episodes_path

SPLIT = "valid_seen"
TASK = "pick_and_place_simple"
SIZE = 32
"""Head-camera side of the demos and frames: the bytes, not the pictures, are compared."""
HEAD_CPUS = 2


def _files(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` by relative path."""
    return {str(path.relative_to(folder)): path.read_bytes() for path in sorted(folder.rglob("*")) if path.is_file()}


@pytest.fixture(scope="module")
def head(tmp_path_factory):
    """A loopback Ray head for the module: its ``HOST:PORT``."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("RAY_AUTH_TOKEN", AUTH_TOKEN)
        process, port = start_head(tmp_path_factory.mktemp("ray") / "head.log", cpus=HEAD_CPUS)
        try:
            yield f"127.0.0.1:{port}"
        finally:
            _stop(process)


@pytest.fixture(scope="module")
def demo_folders(head, tmp_path_factory) -> tuple[Path, Path]:
    """valid_seen's first 2 pick & place demos, recorded serially and on Ray."""
    from vsgm_bench.data.demos import generate_demos

    root = tmp_path_factory.mktemp("demos")
    options = {"progress": False, "width": SIZE, "height": SIZE}
    generate_demos(SPLIT, root / "serial", [TASK], 2, **options)
    generate_demos(SPLIT, root / "ray", [TASK], 2, ray_address=head, **options)
    return root / "serial", root / "ray"


@pytest.mark.slow
def test_demos_on_ray_are_the_serial_files(demo_folders):
    serial, on_ray = demo_folders
    assert len(list(serial.glob("traj_*.h5"))) == 2
    assert _files(on_ray) == _files(serial)


@pytest.mark.slow
def test_the_feature_cache_on_ray_is_the_serial_one(demo_folders, head, tmp_path):
    from vsgm_bench.agents.features import build_feature_cache

    data = demo_folders[0]
    serial = build_feature_cache(data, tmp_path / "serial", progress=False)
    on_ray = build_feature_cache(data, tmp_path / "ray", progress=False, ray_address=head)
    in_pool = build_feature_cache(data, tmp_path / "pool", progress=False, workers=2)
    assert [p.name for p in on_ray] == [p.name for p in in_pool] == [p.name for p in serial] and len(serial) == 2
    assert _files(tmp_path / "ray") == _files(tmp_path / "pool") == _files(tmp_path / "serial")


@pytest.mark.slow
def test_a_verification_record_on_ray_is_the_serial_one(head, tmp_path):
    from vsgm_bench.tasks.verification import verify_split

    listed = json.loads(episodes_path(SPLIT).read_text())
    small = tmp_path / f"{SPLIT}.json"
    small.write_text(json.dumps(listed | {"episodes": listed["episodes"][:3]}))
    serial = verify_split(SPLIT, tmp_path / "serial", path=small)
    on_ray = verify_split(SPLIT, tmp_path / "ray", path=small, ray_address=head)
    assert on_ray == serial and serial.solved == 3
    assert _files(tmp_path / "ray") == _files(tmp_path / "serial")


@pytest.mark.slow
def test_a_frame_set_on_ray_is_the_serial_one(head, tmp_path):
    from vsgm_bench.data.sgg import BLOCK_FRAMES, render_frames

    frames = 2 * BLOCK_FRAMES + BLOCK_FRAMES // 2
    serial = render_frames(SPLIT, frames, tmp_path / "serial", seed=1, size=SIZE)
    on_ray = render_frames(SPLIT, frames, tmp_path / "ray", seed=1, size=SIZE, ray_address=head)
    assert on_ray.frames == serial.frames == frames
    assert _files(tmp_path / "ray") == _files(tmp_path / "serial")


def test_a_feature_cache_file_is_the_same_bytes_whatever_wrote_it(tmp_path):
    """The bytes of ``TrajectoryFeatures.save`` depend on the features only, not on the file's name
    (``torch.save`` to a path names the archive's records after it, and the atomic write's temp name
    holds the pid: a cache written by workers was other bytes than a serial one)."""
    import torch

    from vsgm_bench.agents.features import IGNORE, TrajectoryFeatures

    features = TrajectoryFeatures(
        "trial_0",
        "put the apple in the fridge",
        ["go to the fridge"],
        frames=torch.zeros(2, 1, 2, 2, dtype=torch.float16),
        actions=torch.tensor([3, 0]),
        classes=torch.tensor([IGNORE, IGNORE]),
        subgoal_progress=torch.tensor([0.0, 1.0]),
    )
    features.save(tmp_path / "traj_0.pt")
    features.save(tmp_path / "traj_1.pt")
    assert (tmp_path / "traj_0.pt").read_bytes() == (tmp_path / "traj_1.pt").read_bytes()
    loaded = TrajectoryFeatures.load(tmp_path / "traj_1.pt")
    assert loaded.instructions == features.instructions and torch.equal(loaded.actions, features.actions)


def test_a_frame_set_in_workers_refuses_an_env_of_this_process_before_writing(tmp_path):
    from vsgm_bench.data.sgg import render_frames

    with pytest.raises(ValueError, match="env= renders in this process"):
        render_frames(SPLIT, 10, tmp_path / "out", env=object(), workers=2)
    assert not (tmp_path / "out").exists()


def _train_args(tmp_path: Path) -> list[str]:
    data = tmp_path / "data"
    data.mkdir()
    (data / "trajectories.json").write_text("{}")
    return ["train", "--agent", "vsgm", "--data", str(data), "--out", str(tmp_path / "out")]


COMMANDS = {
    "generate": lambda tmp: ["generate", "--split", SPLIT, "--out", str(tmp / "out")],
    "episodes verify": lambda tmp: ["episodes", "verify", "--split", SPLIT, "--record", str(tmp / "out")],
    "sgg data": lambda tmp: ["sgg", "data", "--split", "train", "--frames", "10", "--out", str(tmp / "out")],
    "train": _train_args,
}
"""Each long job's command line, but for ``--ray``: it writes into ``tmp/out``."""


@pytest.mark.parametrize("command", COMMANDS)
def test_a_long_job_with_an_unreachable_head_fails_in_one_line_before_any_work(command, tmp_path):
    result = CliRunner().invoke(app, [*COMMANDS[command](tmp_path), "--ray", "nohost:1"])
    assert result.exit_code == 2 and result.output.startswith("error: no Ray head answers at nohost:1"), result.output
    assert "Traceback" not in result.output and len(result.output.strip().splitlines()) == 1
    assert [p for p in (tmp_path / "out").rglob("*") if p.is_file()] == []


@pytest.mark.parametrize("command", COMMANDS)
def test_a_long_job_rejects_a_malformed_ray_address(command, tmp_path):
    result = CliRunner().invoke(app, [*COMMANDS[command](tmp_path), "--ray", "host:port"])
    assert result.exit_code == 2 and "is neither HOST:PORT nor 'local'" in result.output
