"""A visual tour of a floor plan: what the robot sees at each piece of furniture, and what changes.

The tour visits every interactable piece of furniture of a floor plan (privileged teleports to a
view of it, as an expert's GotoLocation would end), opens what opens and switches on what switches,
and saves each moment as a frame: head camera on the left, third-person view on the right. It
writes the frames, an animated GIF and a tiled overview PNG. ``render_rooms`` saves one head and
one third-person picture per room type for the docs.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from vsgm_bench.envs.actions import Action

LANDMARKS = {"Kitchen": "CounterTop", "LivingRoom": "Sofa", "Bedroom": "Bed", "Bathroom": "SinkBasin"}
"""The furniture each room type's docs picture looks at."""

DEFAULT_ROOMS = {"Kitchen": 1, "LivingRoom": 201, "Bedroom": 301, "Bathroom": 401}


def _frame(head: np.ndarray, third: np.ndarray, caption: str) -> Image.Image:
    size = head.shape[0]
    third_image = Image.fromarray(third).resize((size, size))
    frame = Image.new("RGB", (2 * size, size + 20), "white")
    frame.paste(Image.fromarray(head), (0, 0))
    frame.paste(third_image, (size, 0))
    ImageDraw.Draw(frame).text((4, size + 4), caption, fill="black")
    return frame


def _act(env, obs, action: Action, obj):
    mask = obs["segmentation"] == obj.instance_id
    obs, _, _, _, info = env.step({"action": int(action), "mask": mask})
    return obs, info


def tour_frames(env, floor_plan: int, seed: int = 0, progress=None) -> list[Image.Image]:
    """Frames of a tour of ``floor_plan`` (the env must be a VSGM-Household-v0 with rgb_array render)."""
    obs, info = env.reset(seed=seed, options={"floor_plan": floor_plan})
    frames = [_frame(obs["rgb"], env.render(), f"FloorPlan{floor_plan} ({info['room_type']}): start")]
    stops = [o for o in env.world.active() if o.fixed and o.interactable]
    for obj in stops:
        obs = env.teleport_to_view(obj.object_id)
        if progress is not None:
            progress()
        if obs is None:
            continue
        frames.append(_frame(obs["rgb"], env.render(), f"at {obj.name}"))
        affordances = obj.cls.affordances
        if "openable" in affordances:
            obs, info = _act(env, obs, Action.OpenObject, obj)
            if info["last_action_success"]:
                frames.append(_frame(obs["rgb"], env.render(), f"OpenObject {obj.name}"))
                obs, info = _act(env, obs, Action.CloseObject, obj)
        elif "toggleable" in affordances:
            obs, info = _act(env, obs, Action.ToggleObjectOn, obj)
            if info["last_action_success"]:
                frames.append(_frame(obs["rgb"], env.render(), f"ToggleObjectOn {obj.name}"))
    return frames


def write_tour(frames: list[Image.Image], out: Path, columns: int = 4) -> dict[str, Path]:
    """Writes the frames, ``tour.gif`` and the tiled ``tour.png`` into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    for index, frame in enumerate(frames):
        frame.save(out / f"frame_{index:03d}.png")
    gif = out / "tour.gif"
    frames[0].save(gif, save_all=True, append_images=frames[1:], duration=900, loop=0)
    width, height = frames[0].size
    scale = 0.5
    tile = (int(width * scale), int(height * scale))
    rows = math.ceil(len(frames) / columns)
    sheet = Image.new("RGB", (columns * tile[0], rows * tile[1]), "white")
    for index, frame in enumerate(frames):
        sheet.paste(frame.resize(tile), ((index % columns) * tile[0], (index // columns) * tile[1]))
    overview = out / "tour.png"
    sheet.save(overview)
    return {"gif": gif, "overview": overview}


def render_rooms(env, out: Path, rooms: dict[str, int] = DEFAULT_ROOMS, seed: int = 0) -> list[Path]:
    """One head-camera and one third-person PNG per room type, the head camera facing a landmark."""
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for room, number in rooms.items():
        obs, _ = env.reset(seed=seed, options={"floor_plan": number})
        landmark = next(o for o in env.world.active() if o.cls.name == LANDMARKS[room])
        obs = env.teleport_to_view(landmark.object_id, min_pixels=1) or obs
        for suffix, image in (("head", obs["rgb"]), ("third_person", env.render())):
            path = out / f"FloorPlan{number}_{room}_{suffix}.png"
            Image.fromarray(image).save(path)
            written.append(path)
    return written
