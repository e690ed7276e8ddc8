"""The shipped SGG (assets/sgg/sgg.pt, docs/SGG.md) finds the object an expert picks up.

The frames are fixed: the view just before the expert's PickupObject in the first valid_seen pick &
place episodes, rendered as the episode lists replay them. The ground truth is the object's
instance segment (the expert's own mask); the SGG must predict an instance of its class that
overlaps it with IoU > 0.5.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import vsgm_bench  # noqa: F401  (registers the envs)
from vsgm_bench.agents.perception.classes import class_vocabulary
from vsgm_bench.agents.sgg import default_sgg_path, load_sgg
from vsgm_bench.envs.actions import Action
from vsgm_bench.tasks.episodes import load_episodes, reset_to, select_episodes
from vsgm_bench.tasks.expert import expert_mask

PICKUP_VIEWS = 4
"""Fixed valid_seen pick & place episodes whose pickup view is checked."""


def _pickup_view(env, episode) -> tuple[np.ndarray, np.ndarray, int]:
    """(rgb, target mask, target class index) of the frame the expert's PickupObject acts on."""
    obs, _ = reset_to(env, episode)
    for action, target, _ in episode.expert_actions:
        mask = None if target is None else expert_mask(env.sim, target)
        if action == Action.PickupObject:
            return obs["rgb"], mask, class_vocabulary().index(env.world.objects[target].cls.name)
        obs, *_ = env.step({"action": action, "mask": mask})
    raise AssertionError(f"episode {episode.id} has no PickupObject")


@pytest.fixture(scope="module")
def pickup_views() -> list[tuple[np.ndarray, np.ndarray, int]]:
    episodes = load_episodes("valid_seen")
    chosen = select_episodes("valid_seen", ["pick_and_place_simple"], PICKUP_VIEWS)
    env = gym.make("VSGM-Household-v0").unwrapped
    try:
        return [_pickup_view(env, episodes[k]) for k in chosen]
    finally:
        env.close()


def test_the_shipped_sgg_is_in_the_package():
    assert default_sgg_path().is_file(), "assets/sgg/sgg.pt: `vsgm-bench sgg export` writes it"


def test_the_shipped_sgg_finds_the_object_the_expert_picks_up(pickup_views):
    model = load_sgg()
    for rgb, truth, cls in pickup_views:
        predicted = model.predict(rgb)
        same_class = predicted.masks[predicted.classes == cls]
        inter = (same_class & truth).sum(axis=(1, 2))
        union = (same_class | truth).sum(axis=(1, 2))
        best = float((inter / union).max(initial=0.0))
        assert best > 0.5, f"{class_vocabulary()[cls]}: best IoU {best:.2f} among {len(same_class)} predictions"
