"""Process-level settings every rendering process needs on a small CPU-only machine."""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager


def configure_threads() -> None:
    """One torch/OpenMP thread: with two, lavapipe and torch fight for the cores and camera capture
    gets ~10x slower (measured on this machine, see DESIGN.md)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)


RENDER_DEVICE = "cpu"
"""SAPIEN render device: lavapipe on CPU machines. SAPIEN allows one render device per process,
and ManiSkill's ``render_backend="cpu"`` asks for this one, so bare scenes must use it too."""


def bare_scene():
    """A SAPIEN scene outside ManiSkill (asset tests, contact sheet) on the process's render device."""
    import sapien

    return sapien.Scene([sapien.physx.PhysxCpuSystem(), sapien.render.RenderSystem(sapien.Device(RENDER_DEVICE))])


@contextmanager
def sigterm_as_exit() -> Iterator[None]:
    """Inside the block, SIGTERM (a test runner's or a scheduler's timeout) raises ``SystemExit(143)``
    instead of ending the process at once, so that the ``finally`` clauses around it run (a server
    that leads its own session is stopped, not orphaned); the previous handler is back after the
    block. Outside the main thread (where Python runs signal handlers) it changes nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def leave(signum, frame):
        raise SystemExit(128 + signum)

    previous = signal.signal(signal.SIGTERM, leave)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
