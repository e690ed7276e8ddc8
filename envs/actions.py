"""ALFRED's 13 low-level actions, the navigation grid moves, and interaction-mask resolution.

The index order is the benchmark's action space: ``Discrete(13)`` over ``ACTIONS``. Navigation
follows ALFRED's constants (0.25 m steps, 90° turns, 15° camera pitch within AI2-THOR's
[-30°, 60°]); an interaction's mask is resolved to one object as ALFRED's ``ThorEnv.va_interact``
does: IoU of the mask with each instance under it, best first, the held object dropped, objects
that afford no interaction pruned.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from gymnasium import spaces

ACTIONS = (
    "Stop",
    "MoveAhead",
    "RotateLeft",
    "RotateRight",
    "LookUp",
    "LookDown",
    "PickupObject",
    "PutObject",
    "OpenObject",
    "CloseObject",
    "ToggleObjectOn",
    "ToggleObjectOff",
    "SliceObject",
)
"""ALFRED's low-level actions in the benchmark's index order."""


class Action(IntEnum):
    """Index of each action in ``ACTIONS``."""

    Stop = 0
    MoveAhead = 1
    RotateLeft = 2
    RotateRight = 3
    LookUp = 4
    LookDown = 5
    PickupObject = 6
    PutObject = 7
    OpenObject = 8
    CloseObject = 9
    ToggleObjectOn = 10
    ToggleObjectOff = 11
    SliceObject = 12

    @property
    def interactive(self) -> bool:
        """ALFRED's ``has_interaction``: everything but Stop, moves, turns and looks."""
        return self >= Action.PickupObject


HORIZON_STEP = 15.0
"""Degrees per LookUp/LookDown (ALFRED's AGENT_HORIZON_ADJ)."""

INTERACTION_DISTANCE = 1.5
"""ALFRED's VISIBILITY_DISTANCE: an object farther than this from the camera cannot be acted on."""

HEADINGS = ((1, 0), (0, 1), (-1, 0), (0, -1))
"""Grid step of MoveAhead for headings 0..3 (yaw 0°, 90°, 180°, 270°; yaw turns left)."""

START_HORIZON = 30.0
"""Camera horizon (degrees, positive looks down) at the start of an episode, as ALFRED's."""


@dataclass
class NavState:
    """The robot's pose on the grid: cell (i, j), heading 0..3 and camera horizon in degrees."""

    i: int
    j: int
    heading: int
    horizon: float = START_HORIZON

    @property
    def yaw(self) -> float:
        return self.heading * np.pi / 2


def action_space(mask_shape: tuple[int, int]) -> spaces.Dict:
    """The benchmark's action space for a ``mask_shape`` (H, W) head camera: an action id and an
    interaction mask, ``Dict(action=Discrete(13), mask=MultiBinary((H, W)))``."""
    return spaces.Dict(action=spaces.Discrete(len(ACTIONS)), mask=spaces.MultiBinary(list(mask_shape)))


def validate_action(action, mask_shape: tuple[int, int], batched: bool = False) -> tuple[Action, np.ndarray | None]:
    """Checks a raw action, raising ValueError that names what is wrong.

    Accepts ``{"action": int, "mask": (H, W) bool/integer array}``; the mask may be omitted or None
    for non-interactive actions. With ``batched``, each of the two may also come as a batch of one,
    the layout of ManiSkill's batched ``action_space`` for one sub-scene: an id of shape (1,), a mask
    of shape (1, H, W). Returns the action and the mask as an (H, W) bool array.
    """
    if not isinstance(action, dict) or "action" not in action:
        raise ValueError(f"action must be a dict with keys 'action' and 'mask', got {type(action).__name__}")
    raw_id = _as_array(action["action"])
    if batched and raw_id is not None and raw_id.shape == (1,):
        raw_id = raw_id[0]
    # dtype kinds, not np.integer: numpy counts timedelta64 as an integer type.
    if raw_id is None or raw_id.shape != () or raw_id.dtype.kind not in "iu":
        batch = " (or a batch of one, shape (1,))" if batched else ""
        raise ValueError(
            f"action['action'] must be an integer id in [0, {len(ACTIONS)}){batch}, got {_describe(action['action'])}"
        )
    if not 0 <= int(raw_id) < len(ACTIONS):
        raise ValueError(f"unknown action id {int(raw_id)}; valid ids are 0..{len(ACTIONS) - 1} ({', '.join(ACTIONS)})")
    act = Action(int(raw_id))
    mask = action.get("mask")
    if isinstance(mask, np.ndarray) and mask.shape == () and mask.dtype == object and mask.item() is None:
        mask = None  # ManiSkill's CPUGymWrapper (common.to_numpy) hands a None mask on as a 0-d object array
    if mask is None:
        if act.interactive:
            raise ValueError(f"{act.name} needs an interaction mask of shape {tuple(mask_shape)}")
        return act, None
    raw_mask, mask = mask, _as_array(mask)
    if mask is None:
        raise ValueError(
            f"mask must be a {tuple(mask_shape)} bool or integer 0/1 array, got {_describe(raw_mask)}"
            " (not convertible to a numpy array)"
        )
    if batched and mask.shape == (1, *mask_shape):
        mask = mask[0]
    if mask.shape != tuple(mask_shape):
        batch = f" (or {(1, *mask_shape)}, a batch of one)" if batched else ""
        raise ValueError(f"mask has shape {mask.shape}, expected {tuple(mask_shape)}{batch}")
    if np.issubdtype(mask.dtype, np.floating):
        if np.isnan(mask).any():
            raise ValueError("mask contains NaN")
        raise ValueError(f"mask dtype must be bool or integer 0/1, got {mask.dtype}")
    if mask.dtype.kind not in "biu":
        raise ValueError(f"mask dtype must be bool or integer 0/1, got {mask.dtype}")
    if mask.dtype != bool and ((mask < 0) | (mask > 1)).any():
        raise ValueError("an integer mask must contain only 0 and 1")
    return act, mask.astype(bool)


def _as_array(value) -> np.ndarray | None:
    """``np.asarray(value)``, or None where numpy cannot convert it (a bfloat16 or CUDA tensor, ragged lists)."""
    try:
        return np.asarray(value)
    except (TypeError, ValueError, RuntimeError):
        return None


def _describe(value) -> str:
    """A short account of a bad input for an error message: its repr, with its dtype where it has one;
    an array's or tensor's type, shape and dtype."""
    dtype, shape = getattr(value, "dtype", None), getattr(value, "shape", None)
    if dtype is not None and shape is not None and len(tuple(shape)) > 0:
        return f"a {type(value).__name__} of shape {tuple(shape)} with dtype {dtype}"
    text = " ".join(repr(value).split())
    if len(text) > 80:
        text = text[:77] + "..."
    return f"{text} of type {type(value).__name__}" + (f" with dtype {dtype}" if dtype is not None else "")


def rank_instances(mask: np.ndarray, segmentation: np.ndarray) -> list[int]:
    """Instance ids under the mask, sorted by IoU with the mask, best first (ALFRED's va_interact)."""
    under = segmentation[mask]
    if under.size == 0:
        return []
    ids, inter = np.unique(under, return_counts=True)
    sizes = np.bincount(segmentation.ravel(), minlength=int(ids.max()) + 1)[ids]
    iou = inter / (sizes + mask.sum() - inter)
    order = np.argsort(-iou, kind="stable")
    return [int(ids[k]) for k in order if ids[k] != 0]
