"""Renders the asset contact sheet: every catalog class through SAPIEN, tiled into one PNG.

This is how a person checks the asset library at a glance (an apple must read as an apple at
300x300), and the picture in ``docs/``. Each class is built in a bare SAPIEN scene on a floor,
lit by a sun and an ambient term, and framed by a camera sized to its bounds. State variants
follow the classes: dirty dishes, lamps on, doors and drawers open.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import sapien
from mani_skill.render.shaders import PREBUILT_SHADER_CONFIGS, set_shader_pack
from PIL import Image, ImageDraw

from vsgm_bench.core.runtime import bare_scene
from vsgm_bench.envs.catalog import Catalog, load_catalog
from vsgm_bench.envs.objects import configure_actor_builder, configure_articulation_builder, load_manifest

TILE = 256
"""Tile side in pixels."""

FOVY = math.radians(40)
"""Vertical field of view of the sheet's camera."""


@dataclass(frozen=True)
class Shot:
    """One tile of the sheet: a class in one state."""

    name: str
    dirty: bool = False
    lit: bool = False
    open_fraction: float = 0.0

    @property
    def label(self) -> str:
        states = [s for s, on in (("dirty", self.dirty), ("on", self.lit), ("open", self.open_fraction > 0)) if on]
        return self.name + (f" ({', '.join(states)})" if states else "")


def shots(catalog: Catalog) -> Iterator[Shot]:
    """Every class once, then one tile per visible state cue (dirty, lit, open)."""
    for cls in catalog:
        yield Shot(cls.name)
    for cls in catalog:
        if "dirtyable" in cls.affordances:
            yield Shot(cls.name, dirty=True)
        if cls.light or "toggleable" in cls.affordances and cls.name in ("StoveBurner", "Toaster"):
            yield Shot(cls.name, lit=True)
        if cls.articulated:
            yield Shot(cls.name, open_fraction=0.8)


def _look_at(eye: np.ndarray, target: np.ndarray) -> sapien.Pose:
    """Camera pose at ``eye`` looking at ``target`` (SAPIEN cameras: x forward, y left, z up)."""
    forward = (target - eye) / np.linalg.norm(target - eye)
    left = np.cross([0.0, 0.0, 1.0], forward)
    left /= np.linalg.norm(left)
    up = np.cross(forward, left)
    matrix = np.eye(4)
    matrix[:3, :3] = np.stack([forward, left, up], axis=1)
    matrix[:3, 3] = eye
    return sapien.Pose(matrix)


class SheetRenderer:
    """A bare SAPIEN scene with floor, lights and one camera, reused for every tile."""

    def __init__(self, catalog: Catalog, tile: int = TILE):
        self.catalog = catalog
        self.scene = bare_scene()
        self.scene.set_ambient_light([0.35, 0.35, 0.38])
        self.scene.add_directional_light([-0.4, -0.6, -1.0], [2.2, 2.1, 2.0], shadow=False)
        self.scene.add_directional_light([0.6, 0.3, -0.5], [0.6, 0.6, 0.7], shadow=False)
        floor = sapien.render.RenderMaterial(base_color=[0.78, 0.78, 0.74, 1])
        self.scene.add_ground(0.0, render_material=floor)
        set_shader_pack(PREBUILT_SHADER_CONFIGS["default"])  # ManiSkill envs in this process may have switched it
        self.camera = self.scene.add_camera("sheet", tile, tile, FOVY, 0.01, 20.0)
        self.lamp = self.scene.add_point_light([0, 0, 0], [0, 0, 0])

    def _build(self, shot: Shot):
        cls = self.catalog[shot.name]
        if cls.articulated:
            builder = self.scene.create_articulation_builder()
            materials = configure_articulation_builder(builder, self.catalog, shot.name)
            art = builder.build(fix_root_link=True)
            art.set_qpos([shot.open_fraction * j.limits[0][1] for j in art.active_joints])
            return [link.entity for link in art.links], materials
        builder = self.scene.create_actor_builder()
        materials = configure_actor_builder(builder, self.catalog, shot.name)
        return [builder.build_static(name=shot.name)], materials

    def render(self, shot: Shot) -> np.ndarray:
        """RGB uint8 (tile, tile, 3) image of one shot."""
        entities, materials = self._build(shot)
        materials.set_dirty(shot.dirty)
        materials.set_lit(shot.lit)
        cls = self.catalog[shot.name]
        if shot.lit and cls.light:
            self.lamp.pose = sapien.Pose(cls.light["at"])
            self.lamp.color = [1.5, 1.4, 1.1]
        low, high = np.asarray(load_manifest()[shot.name]["bounds"])
        center = (low + high) / 2
        radius = max(float(np.linalg.norm(high - low)) / 2, 0.03)
        distance = radius / math.sin(FOVY / 2) * 1.05
        direction = np.array([1.0, 0.75, 0.75]) / np.linalg.norm([1.0, 0.75, 0.75])
        self.camera.entity.set_pose(_look_at(center + direction * distance, center))
        self.scene.update_render()
        self.camera.take_picture()
        rgba = self.camera.get_picture("Color")
        for entity in entities:
            self.scene.remove_entity(entity)
        self.lamp.color = [0, 0, 0]
        return (np.clip(rgba[..., :3], 0, 1) * 255).astype(np.uint8)


def render_contact_sheet(
    out: Path, catalog: Catalog | None = None, columns: int = 10, tile: int = TILE, progress: bool = True
) -> Path:
    """Renders every shot and writes the tiled, labelled PNG to ``out``."""
    from tqdm import tqdm

    catalog = catalog or load_catalog()
    renderer = SheetRenderer(catalog, tile)
    all_shots = list(shots(catalog))
    rows = math.ceil(len(all_shots) / columns)
    label_h = 18
    sheet = Image.new("RGB", (columns * tile, rows * (tile + label_h)), "white")
    draw = ImageDraw.Draw(sheet)
    for index, shot in enumerate(tqdm(all_shots, desc="contact sheet", disable=not progress)):
        x, y = (index % columns) * tile, (index // columns) * (tile + label_h)
        sheet.paste(Image.fromarray(renderer.render(shot)), (x, y))
        draw.text((x + 4, y + tile + 3), shot.label, fill="black")
    out.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(out)
    return out
