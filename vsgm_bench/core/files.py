"""Atomic file writes: a file of its final name is always complete, whenever the writer dies.

A file is written to a hidden temp file next to its target (``.{name}.{pid}.tmp``: the same
folder, so the rename stays on one file system; the pid, so that parallel writers never share
one), fsynced, then ``os.replace``d over the target, and the folder is fsynced so that the new
name survives a crash too. A write that raises removes its temp file; one killed outright leaves
it behind, and ``temp_pattern`` finds such stale files. ``exclusive_lock`` keeps two writers
out of one folder, so that neither removes the other's temp files as stale.

A resumable record is a JSON-lines file, one value per line, appended (``append_json_line``: flushed
and fsynced line by line) and read back by ``json_lines``, which leaves out a torn last line (its
writer killed while appending it); ``resume_json_lines`` also cuts that line off the file, so that
the next one starts on a line of its own. This module imports only the standard library, so that
every layer (envs, tasks, agents, the app) can use it.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO

TEMP_SUFFIX = ".tmp"
"""How every temp file's name ends."""


def file_sha256(path: str | Path) -> str:
    """The SHA-256 of the file at ``path`` (hex), read in blocks: how checkpoints, episode lists and
    subsets are named in run folders, results manifests and verification summaries."""
    digest = hashlib.sha256()
    with Path(path).open("rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def temp_path(path: str | Path) -> Path:
    """The temp file an atomic write of ``path`` goes through in this process."""
    path = Path(path)
    return path.with_name(f".{path.name}.{os.getpid()}{TEMP_SUFFIX}")


def temp_pattern(name: str) -> str:
    """The glob pattern of the temp files of targets named ``name`` (itself a glob pattern, e.g.
    ``traj_*.h5``), any process's: what a writer killed mid-write leaves behind."""
    return f".{name}.*{TEMP_SUFFIX}"


def fsync_path(path: str | Path) -> None:
    """Flushes a file's or a folder's content to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yields the temp path to write ``path``'s content to; when the block ends without an error,
    the temp file is made durable and renamed to ``path``; when it raises, it is removed.

    Args:
        path: the target file; its folder must exist.
    """
    path = Path(path)
    tmp = temp_path(path)
    try:
        yield tmp
        fsync_path(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_path(path.parent)


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Writes ``data`` to ``path`` atomically; returns ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | Path, text: str) -> Path:
    """Writes ``text`` (UTF-8) to ``path`` atomically; returns ``path``."""
    return write_bytes(path, text.encode())


def write_json(path: str | Path, payload: Any, indent: int | None = 1) -> Path:
    """Writes ``payload`` as JSON (``indent`` spaces per level, a final newline) to ``path``
    atomically; returns ``path``."""
    return write_text(path, json.dumps(payload, indent=indent) + "\n")


def json_lines(path: str | Path) -> tuple[list[Any], int]:
    """The JSON values of a JSON-lines file's complete lines, and those lines' length in bytes (a
    torn last line, one without its newline, is not read). ValueError naming the file and the first
    line that is not valid JSON."""
    path = Path(path)
    data = path.read_bytes()
    whole = data[: data.rfind(b"\n") + 1]
    values = []
    for number, line in enumerate(whole.splitlines(), start=1):
        try:
            values.append(json.loads(line))
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise ValueError(f"{path} line {number} is not valid JSON ({err})") from err
    return values, len(whole)


def cut_to(path: str | Path, length: int) -> None:
    """Cuts a file to its first ``length`` bytes, durably, if it is longer (``json_lines``'s length:
    a torn last line off the file, so that the next line appended starts on a line of its own)."""
    path = Path(path)
    if path.stat().st_size > length:
        with open(path, "r+b") as file:
            file.truncate(length)
            os.fsync(file.fileno())


def resume_json_lines(path: str | Path) -> list[Any]:
    """``json_lines``'s values of a record about to be appended to, its torn last line cut off
    (``cut_to``); [] when there is no file yet."""
    path = Path(path)
    if not path.exists():
        return []
    values, length = json_lines(path)
    cut_to(path, length)
    return values


def json_line(value: Any) -> bytes:
    """``value`` as one line of a JSON-lines file: compact JSON, UTF-8, a final newline."""
    return (json.dumps(value, separators=(",", ":")) + "\n").encode()


def append_json_line(file: BinaryIO, value: Any) -> int:
    """Appends ``value`` as one line (``json_line``) to a file open for binary appending, flushed and
    fsynced (durable before the next starts); returns the bytes written."""
    line = json_line(value)
    file.write(line)
    file.flush()
    os.fsync(file.fileno())
    return len(line)


@contextlib.contextmanager
def exclusive_lock(path: str | Path, held_error: Exception) -> Iterator[None]:
    """Holds an exclusive ``flock`` on ``path`` for the block, or raises ``held_error`` at once,
    without waiting, when another open file description holds it: another process, or another
    ``exclusive_lock`` of the path in this one.

    The lock belongs to the open file, so the kernel releases it when the block ends and when its
    holder dies, ``kill -9`` included: a killed writer never leaves the path locked. It is
    advisory: it keeps out only the writers that take it too.

    Args:
        path: the file or folder to lock; it must exist.
        held_error: what to raise when the lock is held (naming the path and its holder's kind).
    """
    fd = os.open(path, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise held_error from None
        yield
    finally:
        os.close(fd)
