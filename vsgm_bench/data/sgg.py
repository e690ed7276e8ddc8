"""Labelled frames from the simulator for the learned SGG (``vsgm-bench sgg data``).

A frame set is the folder docs/SGG.md's format describes (the contract with the SGG model's
reader): ``meta.json``, ``rgb/{index:06d}.png``, ``depth/{index:06d}.png`` (16-bit, mm),
``frames.jsonl`` (one line per finished frame: its instances as COCO RLE masks with class, the
23-d attribute vector A and the ``STATE_FLAGS`` row) and, once complete, ``coco.json``.

The mix (VSGM's SGG is pre-trained on ALFRED frames, paper §3; ALFRED renders such frames by
replaying a trajectory's ``plan.low_actions`` and saving RGB, depth and instance masks per step,
``gen/scripts/augment_trajectories.py``, ``augment_traj``):

* Frames come in blocks of ``BLOCK_FRAMES``, and blocks in floor-plan groups of ``PLAN_BLOCKS``, so
  a room is built once per group and reset once per block, never per frame.
* ``EXPERT_SHARE`` of the blocks replay a listed episode of the group's floor plan
  (``Episode.expert_actions``, as ``tasks.episodes.replay`` does) and keep ``BLOCK_FRAMES`` of its
  observations at random steps (the expert itself opens, toggles, slices, holds and cleans).
* The other blocks reset the floor plan with a fresh seed (new placements), vary object states
  through the world's action API (``HouseholdWorld.open`` / ``toggle`` / ``pickup`` / ``slice``,
  and dirt as ``envs.placement`` sets it), settle the physics with one ``Stop`` step, then render
  at random poses: ``VIEW_SHARE`` at a candidate view of a random object (``candidate_views``, close
  objects; ``CHANGED_SHARE`` of them one whose state was varied), the rest at a random reachable
  grid cell, heading and camera horizon. An expert trajectory shorter than a block is completed
  with such random poses after its last step (still ``"source": "expert"``).

Determinism: group ``g`` draws from ``default_rng([seed, split index, g])``, block ``b`` from
``default_rng([seed, split index, g, b])``, and each block starts from a reset, so frame ``k`` is a
function of (seed, split, k) alone (a seed gives a bit-identical scene whatever ran before,
docs/WORLD.md). A killed run resumes exactly: ``frames.jsonl`` is cut after its last whole line,
the images of unfinished frames are deleted, and the unfinished block is rendered again from its
start, writing only the frames not yet listed. Since a block depends on nothing that ran before
it, blocks render in any process: with ``workers`` or ``ray_address`` in spawned processes or Ray
tasks (``core.workers.map_in_processes``), which send each block back encoded (``EncodedFrame``),
and this process writes them in order, so the folder is byte-identical. Data generation is
privileged (like the demos): it reads and changes the world.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import lru_cache
from itertools import chain
from pathlib import Path
from typing import Any

import numpy as np
from pycocotools import mask as mask_util

from vsgm_bench.agents.perception.classes import attribute_vectors, class_vocabulary
from vsgm_bench.agents.perception.frames import (
    COCO_NAME,
    DEPTH_DIR,
    FRAME_SET_VERSION,
    FRAMES_NAME,
    META_NAME,
    RGB_DIR,
    FrameSetError,
    encode_masks,
    finished_frames,
)
from vsgm_bench.core.files import (
    append_json_line,
    cut_to,
    exclusive_lock,
    fsync_path,
    temp_pattern,
    write_bytes,
    write_json,
)
from vsgm_bench.core.workers import map_in_processes
from vsgm_bench.envs.actions import HEADINGS, HORIZON_STEP, Action, NavState
from vsgm_bench.envs.catalog import STATE_FLAGS
from vsgm_bench.envs.floor_plans import SPLITS
from vsgm_bench.envs.robot import HORIZON_LIMITS
from vsgm_bench.tasks.demos import depth_to_stored
from vsgm_bench.tasks.episodes import Episode, load_episodes, reset_to
from vsgm_bench.tasks.expert import expert_mask

FRAME_SIZE = 300
"""Head-camera side in pixels: ALFRED's 300x300 frames."""
BLOCK_FRAMES = 10
"""Frames per block: one reset (and one expert replay) per block."""
PLAN_BLOCKS = 4
"""Blocks per floor-plan group: the room is built once per group."""
EXPERT_SHARE = 0.5
"""Share of blocks rendered along a listed expert trajectory; the rest are random-pose blocks."""
VIEW_SHARE = 0.5
"""Share of a random block's frames taken at a candidate view of a random object (close, centred
objects); the rest at a random reachable cell, heading and horizon."""
CHANGED_SHARE = 0.5
"""Share of those views aimed at an object whose state was varied (opened, on, dirty, a slice)."""
OPEN_PROBABILITY = 0.5
"""Per openable object of a random block: opened before the frames."""
TOGGLE_PROBABILITY = 0.5
"""Per toggleable object (lamps, faucets, stove burners, microwaves ...): turned on."""
DIRTY_PROBABILITY = 0.5
"""Per clean dirtyable object: made dirty (the placement starts 35 % dirty, ``envs.placement``)."""
SLICE_PROBABILITY = 0.5
"""Per random block: a knife is picked up and one sliceable object sliced (the knife stays held)."""
HOLD_PROBABILITY = 0.5
"""Per random block without a slice: one pickupable object is held."""
SEED_RANGE = 2**31
"""Reset seeds of random blocks are drawn in [0, SEED_RANGE)."""
PNG_COMPRESSION = 3
"""zlib level of the PNGs (OpenCV's ``IMWRITE_PNG_COMPRESSION``): lossless at any level."""

SOURCES = ("expert", "random")
META_KEYS = ("version", "split", "seed", "frames", "width", "height", "classes", "state_flags")
"""The settings a resumed run must share with the folder's ``meta.json``."""


@dataclass(frozen=True)
class RenderedFrame:
    """One rendered frame, before it is written (``sgg_frames.Frame`` is one read back)."""

    index: int
    floor_plan: int
    episode: int | None
    """Index of the replayed episode in the split's list (expert blocks), else None."""
    source: str
    """``"expert"`` or ``"random"`` (``SOURCES``)."""
    obs: dict[str, Any]
    """The env's full observation (rgb, depth, segmentation, instance_class, instance_state, ...)."""


@dataclass(frozen=True)
class FrameSetSummary:
    """What ``render_frames`` did."""

    out: Path
    frames: int
    """Frames in the folder now (the target when complete)."""
    written: int
    """Frames this run rendered and wrote."""
    seconds: float
    """Wall time of this run's rendering and writing (env construction excluded)."""
    bytes_written: int
    """Bytes of this run's PNGs and ``frames.jsonl`` lines."""

    @property
    def frames_per_second(self) -> float:
        return self.written / self.seconds if self.seconds > 0 else 0.0

    @property
    def bytes_per_frame(self) -> float:
        return self.bytes_written / self.written if self.written else 0.0


def frame_name(index: int) -> str:
    """The file name of frame ``index``'s PNGs."""
    return f"{index:06d}.png"


def _stream(seed: int, split: str, *keys: int) -> np.random.Generator:
    return np.random.default_rng([seed, SPLITS.index(split), *keys])


@dataclass(frozen=True)
class BlockPlan:
    """What a block renders: its group's floor plan, and the listed episode it replays (None for a
    random-pose block)."""

    floor_plan: int
    episode: int | None


def block_plan(seed: int, split: str, block: int) -> BlockPlan:
    """Block ``block``'s plan, drawn from its group's stream: the group's floor plan is that of a
    listed episode drawn uniformly (plans come in the proportions of the split's episodes); each
    block is an expert block with probability ``EXPERT_SHARE``, and the group's expert blocks replay
    the plan's listed episodes in a random order (repeating only when the plan has fewer)."""
    episodes = load_episodes(split)
    group, position = divmod(block, PLAN_BLOCKS)
    rng = _stream(seed, split, group)
    floor_plan = episodes[int(rng.integers(len(episodes)))].floor_plan
    expert = rng.random(PLAN_BLOCKS) < EXPERT_SHARE
    listed = [k for k, episode in enumerate(episodes) if episode.floor_plan == floor_plan]
    order = [listed[k] for k in rng.permutation(len(listed))]
    if not expert[position]:
        return BlockPlan(floor_plan, None)
    return BlockPlan(floor_plan, order[int(expert[:position].sum()) % len(order)])


def _horizons() -> np.ndarray:
    low, high = HORIZON_LIMITS
    return np.arange(low, high + HORIZON_STEP / 2, HORIZON_STEP)


def _random_pose(env, rng: np.random.Generator, changed: tuple[str, ...] = ()) -> NavState:
    """A random reachable cell, heading and horizon, or (``VIEW_SHARE``) a candidate view of a random
    active object (``HouseholdSimEnv.candidate_views``), one of the ``changed`` ones with probability
    ``CHANGED_SHARE``; the grid pose when the object has no view."""
    world = env.world
    if rng.random() < VIEW_SHARE:
        if changed and rng.random() < CHANGED_SHARE:
            objects = [world.objects[object_id] for object_id in changed]
        else:
            objects = [o for o in world.active() if o.object_id != world.held]
        views = env.sim.candidate_views(objects[int(rng.integers(len(objects)))]) if objects else []
        if views:
            return views[int(rng.integers(len(views)))]
    cells = env.layout.reachable_points()
    i, j = cells[int(rng.integers(len(cells)))]
    horizons = _horizons()
    return NavState(i, j, int(rng.integers(len(HEADINGS))), float(horizons[int(rng.integers(len(horizons)))]))


def _vary_states(env, rng: np.random.Generator) -> tuple[str, ...]:
    """Turns on, opens, dirties, slices and holds objects at random (the ``*_PROBABILITY``
    constants) through the world's action API, then settles the physics with one ``Stop`` step;
    returns the ids of the objects whose state shows (the changed ones and the slices, not the
    held one)."""
    world = env.world
    objects = [o for o in world.active() if o.cls.kind != "slice"]
    changed = []
    for obj in objects:
        affordances = obj.cls.affordances
        if "toggleable" in affordances and rng.random() < TOGGLE_PROBABILITY and world.toggle(obj, True).success:
            changed.append(obj.object_id)
        if "openable" in affordances and rng.random() < OPEN_PROBABILITY and world.open(obj, True).success:
            changed.append(obj.object_id)
        if "dirtyable" in affordances and not obj.flags["isDirty"] and rng.random() < DIRTY_PROBABILITY:
            obj.flags["isDirty"] = True
            obj.materials.set_dirty(True)
            changed.append(obj.object_id)
    hand = env.sim.agent.hand_pose()
    pickable = [o for o in objects if o.cls.pickupable]
    if rng.random() < SLICE_PROBABILITY:
        knives = [o for o in pickable if "Knife" in o.cls.name]
        sliceable = [o for o in objects if "sliceable" in o.cls.affordances and o.pieces]
        for knife in rng.permutation(len(knives)):
            if world.pickup(knives[knife], hand).success:
                break
        for target in rng.permutation(len(sliceable)):
            if world.held and world.slice(sliceable[target]).success:
                changed.extend(sliceable[target].pieces)
                break
    elif rng.random() < HOLD_PROBABILITY:
        for held in rng.permutation(len(pickable)):
            if world.pickup(pickable[held], hand).success:
                break
    env.step({"action": int(Action.Stop), "mask": None})
    return tuple(dict.fromkeys(o for o in changed if o != world.held))


def _expert_frames(env, episode: Episode, rng: np.random.Generator, count: int) -> Iterator[dict[str, Any]]:
    """Observations of a replay of ``episode``'s expert actions at ``count`` random steps (in step
    order), then, when the trajectory has fewer, at random poses after its last step."""
    obs, _ = reset_to(env, episode)
    steps = episode.expert_length + 1
    keep = set(rng.choice(steps, size=min(BLOCK_FRAMES, steps), replace=False).tolist())
    kept = 0
    for step in range(steps):
        if step:
            _, target, _ = episode.expert_actions[step - 1]
            mask = None if target is None else expert_mask(env.sim, target)
            obs, *_ = env.step({"action": episode.expert_actions[step - 1][0], "mask": mask})
        if step in keep:
            yield obs
            kept += 1
            if kept == count:
                return
    while kept < count:
        yield env.view(_random_pose(env, rng))
        kept += 1


def _random_frames(env, floor_plan: int, rng: np.random.Generator, count: int) -> Iterator[dict[str, Any]]:
    """Observations of ``floor_plan`` reset with a fresh seed, states varied, at random poses."""
    env.reset(seed=int(rng.integers(SEED_RANGE)), options={"floor_plan": floor_plan})
    changed = _vary_states(env, rng)
    for _ in range(count):
        yield env.view(_random_pose(env, rng, changed))


def block_frames(env, split: str, seed: int, block: int, frames: int) -> Iterator[RenderedFrame]:
    """The frames of block ``block`` (indices ``block * BLOCK_FRAMES`` up to ``frames``), rendered
    from a reset in ``env`` (an unwrapped ``VSGM-Household-v0`` of the set's resolution)."""
    plan = block_plan(seed, split, block)
    rng = _stream(seed, split, block // PLAN_BLOCKS, block)
    start = block * BLOCK_FRAMES
    count = min(BLOCK_FRAMES, frames - start)
    if count <= 0:
        return
    if plan.episode is not None:
        observations = _expert_frames(env, load_episodes(split)[plan.episode], rng, count)
    else:
        observations = _random_frames(env, plan.floor_plan, rng, count)
    source = SOURCES[plan.episode is None]
    for offset, obs in enumerate(observations):
        yield RenderedFrame(start + offset, plan.floor_plan, plan.episode, source, obs)


def annotations(obs: dict[str, Any]) -> list[dict[str, Any]]:
    """The frame's catalog-object instances (class index < ``len(class_vocabulary())``, at least one
    pixel) in instance-id order, as the format's annotations: COCO RLE (``counts`` an ASCII str),
    area, bbox, class, A (``attribute_vectors``) and the ``STATE_FLAGS`` row."""
    seg, table, state = obs["segmentation"], obs["instance_class"], obs["instance_state"]
    ids = [int(i) for i in np.unique(seg) if i > 0 and 0 <= table[i] < len(class_vocabulary())]
    if not ids:
        return []
    rles = encode_masks(np.stack([seg == i for i in ids]))
    classes = table[ids]
    attributes = attribute_vectors(classes, state[ids])
    return [
        {
            "category_id": int(classes[k]) + 1,
            "segmentation": rle,
            "area": float(mask_util.area(rle)),
            "bbox": [float(v) for v in mask_util.toBbox(rle)],
            "iscrowd": 0,
            "attributes": [float(v) for v in attributes[k]],
            "state": [float(v) for v in state[ids[k]]],
        }
        for k, rle in enumerate(rles)
    ]


def _png(image: np.ndarray) -> bytes:
    import cv2

    ok, buffer = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, PNG_COMPRESSION])
    if not ok:
        raise RuntimeError("OpenCV could not encode a PNG")
    return buffer.tobytes()


@dataclass(frozen=True)
class EncodedFrame:
    """A rendered frame as what it is written as: its two PNGs and its ``frames.jsonl`` record (what a
    worker process or Ray task sends back, a few hundred kB instead of the whole observation)."""

    index: int
    rgb: bytes
    depth: bytes
    record: dict[str, Any]


def encode_frame(frame: RenderedFrame) -> EncodedFrame:
    """The frame's PNGs (RGB, 16-bit depth in mm) and record."""
    name = frame_name(frame.index)
    record = {
        "index": frame.index,
        "rgb": f"{RGB_DIR}/{name}",
        "depth": f"{DEPTH_DIR}/{name}",
        "floor_plan": frame.floor_plan,
        "episode": frame.episode,
        "source": frame.source,
        "annotations": annotations(frame.obs),
    }
    rgb = _png(np.ascontiguousarray(frame.obs["rgb"][..., ::-1]))
    return EncodedFrame(frame.index, rgb, _png(depth_to_stored(frame.obs["depth"])), record)


def write_frame(out: Path, frame: EncodedFrame, jsonl) -> int:
    """Writes a frame's PNGs, then appends its line to the open ``frames.jsonl`` (flush + fsync);
    returns the bytes written."""
    write_bytes(out / frame.record["rgb"], frame.rgb)
    write_bytes(out / frame.record["depth"], frame.depth)
    return len(frame.rgb) + len(frame.depth) + append_json_line(jsonl, frame.record)


@dataclass(frozen=True)
class BlockJob:
    """Block ``block`` of a frame set, its frames from index ``first`` on (a resumed block's
    unlisted ones): a unit of work for a worker process or a Ray task."""

    split: str
    seed: int
    block: int
    frames: int
    """The set's frame count (the last block stops there)."""
    size: int
    first: int


def _encoded_frames(env, job: BlockJob) -> Iterator[EncodedFrame]:
    for frame in block_frames(env, job.split, job.seed, job.block, job.frames):
        if frame.index >= job.first:
            yield encode_frame(frame)


@lru_cache(maxsize=1)
def _process_env(size: int):
    """The env of this worker process (``VSGM-Household-v0`` at ``size``): it lives as long as the
    process."""
    return _household_env(size)


def _household_env(size: int):
    import gymnasium as gym

    import vsgm_bench  # noqa: F401  (registers the envs)

    return gym.make("VSGM-Household-v0", width=size, height=size).unwrapped


def _encode_block_in_worker(job: BlockJob) -> list[EncodedFrame]:
    return list(_encoded_frames(_process_env(job.size), job))


def read_frames(out: Path) -> list[dict[str, Any]]:
    """The finished frames of ``out/frames.jsonl`` (``finished_frames``), cutting a torn last line (a
    run killed while appending it) off the file so that the next frame is appended after them."""
    path = out / FRAMES_NAME
    if not path.exists():
        return []
    records, length = finished_frames(path)
    cut_to(path, length)
    return records


def _meta(split: str, seed: int, frames: int, width: int, height: int) -> dict[str, Any]:
    return {
        "version": FRAME_SET_VERSION,
        "split": split,
        "seed": seed,
        "frames": frames,
        "width": width,
        "height": height,
        "classes": list(class_vocabulary()),
        "state_flags": list(STATE_FLAGS),
    }


def _check_meta(out: Path, meta: dict[str, Any]) -> None:
    """Writes ``meta.json``, or checks that the folder's has the same settings (FrameSetError
    naming each one that differs)."""
    path = out / META_NAME
    if not path.exists():
        write_json(path, meta)
        return
    try:
        found = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise FrameSetError(f"{path} is not valid JSON ({err}); delete the folder and rerun") from err
    differ = [key for key in META_KEYS if found.get(key) != meta[key]]
    if differ:
        shown = ", ".join(
            f"{key} {found.get(key)!r} (asked {meta[key]!r})" if key not in ("classes", "state_flags") else key
            for key in differ
        )
        raise FrameSetError(
            f"{out} holds a frame set made with other settings: {shown}; "
            "resume it with its own settings or write to another --out"
        )


def _remove_unfinished(out: Path, done: int) -> None:
    """Deletes the PNGs of frames past the last listed one, and stale temp files."""
    for folder in (RGB_DIR, DEPTH_DIR):
        for path in (out / folder).glob("*.png"):
            if not path.stem.isdigit() or int(path.stem) >= done:
                path.unlink()
    for name in (META_NAME, COCO_NAME):
        for path in out.glob(temp_pattern(name)):
            path.unlink(missing_ok=True)


def coco_dataset(records: list[dict[str, Any]], width: int, height: int) -> dict[str, Any]:
    """The COCO instances dict of a frame set's records (``pycocotools.coco.COCO`` reads it as is)."""
    images, anns = [], []
    for record in records:
        images.append(
            {
                "id": record["index"],
                "file_name": record["rgb"],
                "depth_file_name": record["depth"],
                "width": width,
                "height": height,
                "floor_plan": record["floor_plan"],
            }
        )
        for ann in record["annotations"]:
            anns.append({**ann, "id": len(anns) + 1, "image_id": record["index"]})
    categories = [{"id": k + 1, "name": name} for k, name in enumerate(class_vocabulary())]
    return {"images": images, "annotations": anns, "categories": categories}


def check_settings(split: str, frames: int, seed: int) -> None:
    """ValueError for an unknown split, a target below one frame or a negative seed."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; choose from {', '.join(SPLITS)}")
    if isinstance(frames, bool) or not isinstance(frames, int | np.integer) or frames < 1:
        raise ValueError(f"frames must be an integer of at least 1, got {frames!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")


def render_frames(
    split: str,
    frames: int,
    out: str | Path,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
    *,
    size: int = FRAME_SIZE,
    env=None,
    workers: int = 1,
    ray_address: str | None = None,
) -> FrameSetSummary:
    """Renders the frame set of ``split`` (``frames`` frames, from ``seed``) into ``out``, resuming
    what an earlier run left there, and writes ``coco.json`` when it is complete.

    Any split is allowed: train's floor plans are for training, valid_seen / valid_unseen's for
    evaluation only (docs/SGG.md), tests_* for nothing but a final report.

    Args:
        progress: called with (frames done, frames) once when rendering starts (after the env is
            made) and after each frame.
        size: the head camera's side in pixels (``FRAME_SIZE``, ALFRED's, by default).
        env: an unwrapped ``VSGM-Household-v0`` of that size to render with (default: one made and
            closed here); only for a run in this process.
        workers: render the blocks in so many spawned processes (each with its env), or
        ray_address: as Ray tasks on this cluster (``HOST:PORT`` or ``"local"``,
            ``vsgm_bench.core.workers.map_in_processes``). The blocks come back encoded and are
            written here in order, so the folder is the one a run in this process writes.

    Raises:
        ValueError: bad settings (``check_settings``), or ``env`` with ``workers`` or
            ``ray_address`` (before anything is written); FrameSetError: a folder of other settings,
            a damaged ``frames.jsonl``, or one that another run is writing.
    """
    check_settings(split, frames, seed)
    here = workers <= 1 and ray_address is None
    if env is not None and not here:
        raise ValueError("env= renders in this process; it does not go with workers or ray_address")
    frames, seed = int(frames), int(seed)
    load_episodes(split)
    out = Path(out)
    for folder in (out, out / RGB_DIR, out / DEPTH_DIR):
        folder.mkdir(parents=True, exist_ok=True)
    busy = FrameSetError(f"another `vsgm-bench sgg data` run is writing {out}")
    with exclusive_lock(out, busy):
        _check_meta(out, _meta(split, seed, frames, size, size))
        records = read_frames(out)
        if len(records) > frames:
            raise FrameSetError(f"{out / FRAMES_NAME} lists {len(records)} frames, more than the {frames} asked")
        _remove_unfinished(out, len(records))
        done, written, nbytes, seconds = len(records), 0, 0, 0.0
        if done == frames and progress is not None:
            progress(done, frames)
        if done < frames:
            jobs = [
                BlockJob(split, seed, block, frames, size, done)
                for block in range(done // BLOCK_FRAMES, math.ceil(frames / BLOCK_FRAMES))
            ]
            own_env = here and env is None
            if own_env:
                env = _household_env(size)
            if here and env.mask_shape != (size, size):
                raise ValueError(f"env renders {env.mask_shape[1]}x{env.mask_shape[0]}, the set is {size}x{size}")
            if here and "segmentation" not in env.observation_space.spaces:
                raise ValueError(f"env has obs_mode {env.obs_mode!r}; labelled frames need the full (privileged) one")
            if progress is not None:
                progress(done, frames)
            start = time.perf_counter()
            encoded = (
                chain.from_iterable(_encoded_frames(env, job) for job in jobs)
                if here
                else chain.from_iterable(
                    map_in_processes(_encode_block_in_worker, jobs, workers, ray_address=ray_address)
                )
            )
            try:
                with open(out / FRAMES_NAME, "ab") as jsonl:
                    for frame in encoded:
                        nbytes += write_frame(out, frame, jsonl)
                        written += 1
                        if progress is not None:
                            progress(done + written, frames)
            finally:
                seconds = time.perf_counter() - start
                if own_env:
                    env.close()
            fsync_path(out)
            records = read_frames(out)
        write_json(out / COCO_NAME, coco_dataset(records, size, size), indent=None)
    return FrameSetSummary(out, len(records), written, seconds, nbytes)
