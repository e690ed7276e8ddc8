"""Procedural geometry: primitives, hollow collision, and deterministic asset builds."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from vsgm_bench.cli.assets import stale_asset_files
from vsgm_bench.envs.geometry import Part, part_collision, part_mesh
from vsgm_bench.envs.objects import load_manifest, meshes_dir

SHAPES = [
    {"shape": "box", "size": [0.1, 0.2, 0.3]},
    {"shape": "cylinder", "size": [0.05, 0.2]},
    {"shape": "tube", "size": [0.05, 0.04, 0.1]},
    {"shape": "sphere", "size": [0.05]},
    {"shape": "sphere", "size": [0.05, 0.03, 0.02]},
    {"shape": "capsule", "size": [0.02, 0.1]},
    {"shape": "cone", "size": [0.03, 0.1]},
    {"shape": "torus", "size": [0.05, 0.01]},
    {"shape": "revolve", "profile": [[0.03, 0.0], [0.05, 0.05], [0.02, 0.1]]},
    {"shape": "revolve", "size": [0.005], "hollow": True, "profile": [[0.03, 0.0], [0.05, 0.1]]},
    {"shape": "revolve", "size": [0.005], "hollow": True, "open_ends": True, "profile": [[0.05, 0.0], [0.03, 0.1]]},
]


@pytest.mark.parametrize("spec", SHAPES, ids=lambda s: s["shape"] + ("-hollow" if s.get("hollow") else ""))
def test_each_shape_meshes_and_collides_convexly(spec):
    part = Part.from_recipe({**spec, "at": [0.1, 0, 0.2], "rpy": [0, 0, 30]})
    mesh = part_mesh(part)
    assert len(mesh.faces) > 0 and np.isfinite(mesh.vertices).all()
    pieces = part_collision(part)
    assert pieces and all(p.is_convex and p.volume > 0 for p in pieces)
    assert np.allclose(mesh.bounds.mean(axis=0)[:2], [0.1, 0], atol=0.03)


def inside_convex(mesh: trimesh.Trimesh, point) -> bool:
    """Whether a point lies inside a convex mesh: behind every face plane."""
    offsets = np.einsum("ij,ij->i", np.asarray(point) - mesh.triangles[:, 0], mesh.face_normals)
    return bool((offsets < 0).all())


def test_hollow_vessel_leaves_room_inside():
    """A mug's collision must not fill its inside, or nothing could be put in it."""
    part = Part.from_recipe(
        {"shape": "revolve", "size": [0.006], "hollow": True, "profile": [[0.04, 0.0], [0.04, 0.1]]}
    )
    pieces = part_collision(part)
    assert not any(inside_convex(p, [0.0, 0.0, 0.05]) for p in pieces)
    assert any(inside_convex(p, [0.0, 0.0, 0.003]) for p in pieces)
    assert any(inside_convex(p, [0.037 * np.cos(0.25), 0.037 * np.sin(0.25), 0.05]) for p in pieces)


def test_unknown_shape_is_rejected():
    with pytest.raises(ValueError, match="unknown part shape 'blob'"):
        part_mesh(Part(shape="blob"))


def test_committed_meshes_equal_a_fresh_build():
    assert stale_asset_files(meshes_dir()) == []


def test_manifest_covers_every_link(catalog):
    manifest = load_manifest()
    assert set(manifest) == set(catalog.classes)
    for cls in catalog:
        assert set(manifest[cls.name]["links"]) == {link.name for link in cls.links}
        low, high = manifest[cls.name]["bounds"]
        assert abs(low[2]) < 2e-3, f"{cls.name}: object frame origin must be on its bottom face"
        for entry in manifest[cls.name]["links"].values():
            assert entry["collision"] and entry["collision_volume"] > 0
            assert all((meshes_dir() / v["file"]).exists() for v in entry["visuals"])


def test_obj_text_has_no_negative_zeros(tmp_path):
    """Noise like -1e-17 in a normal differs between numpy builds; the OBJ text must not."""
    from vsgm_bench.envs.geometry import _export_obj

    mesh = trimesh.Trimesh(vertices=[[-1e-17, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], faces=[[0, 1, 2]])
    mirrored = trimesh.Trimesh(vertices=[[1e-17, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], faces=[[0, 1, 2]])
    _export_obj([mesh], tmp_path / "a.obj", normals=True)
    _export_obj([mirrored], tmp_path / "b.obj", normals=True)
    text = (tmp_path / "a.obj").read_text()
    assert "-0.0" not in text and text == (tmp_path / "b.obj").read_text()
