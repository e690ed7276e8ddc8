"""Process-level settings every rendering process needs on a small CPU-only machine."""

from __future__ import annotations

import os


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
