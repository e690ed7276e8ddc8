"""Checks that SAPIEN finds a Vulkan rendering device (lavapipe on a CPU-only machine).

Run as ``python -m vsgm_bench.render_check``; exits non-zero with a message when no device is found,
so that set-up fails early instead of the first ``gym.make`` failing deep inside ManiSkill.
"""

from __future__ import annotations

import sys


def find_render_device() -> str:
    """Returns the name of the render device SAPIEN uses, or raises RuntimeError."""
    import sapien

    from vsgm_bench.core.runtime import RENDER_DEVICE

    try:
        device = sapien.Device(RENDER_DEVICE)
        sapien.render.RenderSystem(device)
    except RuntimeError as err:
        raise RuntimeError(f"SAPIEN could not create a render system: {err}") from err
    return device.name


def main() -> int:
    try:
        name = find_render_device()
    except RuntimeError as err:
        print(f"[render-check] {err}", file=sys.stderr)
        return 1
    print(f"[render-check] SAPIEN renders on: {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
