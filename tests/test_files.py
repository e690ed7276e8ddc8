"""``vsgm_bench.core.files``: atomic writes leave the complete file or the old one, never a partial one; a
JSON-lines record reads back its complete lines and resumes after a torn one; a folder lock has one
holder at a time and is released when its holder dies."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from vsgm_bench.core.files import (
    append_json_line,
    atomic_path,
    exclusive_lock,
    json_lines,
    resume_json_lines,
    temp_path,
    temp_pattern,
    write_json,
    write_text,
)


def test_a_write_replaces_the_file_and_leaves_no_temp_file(tmp_path):
    target = tmp_path / "index.json"
    write_text(target, "old\n")
    assert write_json(target, {"a": [1, 2]}) == target
    assert target.read_text() == json.dumps({"a": [1, 2]}, indent=1) + "\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["index.json"]


def test_a_failed_write_keeps_the_old_file_and_removes_its_temp_file(tmp_path):
    target = tmp_path / "traj_3.h5"
    write_text(target, "complete")
    with pytest.raises(RuntimeError, match="writer died"):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("writer died")
    assert target.read_text() == "complete" and sorted(p.name for p in tmp_path.iterdir()) == ["traj_3.h5"]


def test_temp_files_are_hidden_per_process_and_found_by_their_pattern(tmp_path):
    tmp = temp_path(tmp_path / "traj_3.h5")
    assert tmp.parent == tmp_path and tmp.name == f".traj_3.h5.{os.getpid()}.tmp"
    tmp.write_text("left by a killed writer")
    assert list(tmp_path.glob(temp_pattern("traj_*.h5"))) == [tmp]
    assert not list(tmp_path.glob(temp_pattern("trajectories.json")))


HOLD = "import fcntl, os, sys; fd = os.open(sys.argv[1], os.O_RDONLY); fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)"
"""Takes the flock of the folder sys.argv[1] (a BlockingIOError when it is held)."""


class Held(Exception):
    """What the tests' locks raise when they are held."""


def test_a_json_lines_record_reads_its_complete_lines_and_resumes_after_a_torn_one(tmp_path):
    record = tmp_path / "train.jsonl"
    assert resume_json_lines(record) == []
    with open(record, "ab") as file:
        written = append_json_line(file, {"id": "a", "solved": True}) + append_json_line(file, [1, 2])
    assert record.read_bytes() == b'{"id":"a","solved":true}\n[1,2]\n' and written == record.stat().st_size
    with open(record, "ab") as file:
        file.write(b'{"id":"b","sol')  # the writer killed while appending its third line
    assert json_lines(record) == ([{"id": "a", "solved": True}, [1, 2]], written)
    assert record.stat().st_size > written  # reading leaves the file as it is; resuming cuts the torn line
    assert resume_json_lines(record) == [{"id": "a", "solved": True}, [1, 2]] and record.stat().st_size == written
    with open(record, "ab") as file:
        append_json_line(file, "c")
    assert json_lines(record)[0] == [{"id": "a", "solved": True}, [1, 2], "c"]


def test_a_damaged_line_before_the_last_is_an_error_naming_it(tmp_path):
    record = tmp_path / "train.jsonl"
    record.write_bytes(b'{"id":"a"}\n{"id":\n"c"\n')
    with pytest.raises(ValueError, match=r"train.jsonl line 2 is not valid JSON"):
        json_lines(record)
    with pytest.raises(ValueError, match="line 2"):
        resume_json_lines(record)
    assert record.read_bytes() == b'{"id":"a"}\n{"id":\n"c"\n'


def test_a_lock_is_exclusive_to_one_open_file_and_released_with_the_block(tmp_path):
    with exclusive_lock(tmp_path, Held(f"{tmp_path} is held")):
        with pytest.raises(Held, match=f"{tmp_path} is held"), exclusive_lock(tmp_path, Held(f"{tmp_path} is held")):
            pass
        other = subprocess.run([sys.executable, "-c", HOLD, str(tmp_path)], capture_output=True, text=True)
        assert other.returncode != 0 and "BlockingIOError" in other.stderr
    with exclusive_lock(tmp_path, Held(f"{tmp_path} is held")):
        pass


def test_a_lock_is_released_when_its_holder_is_killed(tmp_path):
    holder = subprocess.Popen(
        [sys.executable, "-c", f"{HOLD}; print('held', flush=True); sys.stdin.read()", str(tmp_path)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline() == "held\n"
        with pytest.raises(Held), exclusive_lock(tmp_path, Held("held by the other process")):
            pass
    finally:
        holder.kill()
        holder.wait()
    with exclusive_lock(tmp_path, Held("still held after its holder was killed")):
        pass
