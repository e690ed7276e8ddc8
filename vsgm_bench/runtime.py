"""Process-level settings every rendering process needs on a small CPU-only machine."""

from __future__ import annotations

import os


def configure_threads() -> None:
    """One torch/OpenMP thread: with two, lavapipe and torch fight for the cores and camera capture
    gets ~10x slower (measured on this machine, see DESIGN.md)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
