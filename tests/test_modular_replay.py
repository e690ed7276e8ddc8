"""The modular agent's trace in a Rerun replay (issue 30, item 4): its own map with the planned path,
its cell, the frontier and the target, and its program with the current subgoal."""

import numpy as np
import pytest

from vsgm_bench.agents.modular.agent import PlanTrace
from vsgm_bench.replay import PLAN_COLORS, plan_image, program_markdown


def _plan(**changes) -> PlanTrace:
    grid = np.zeros((6, 6), dtype=np.int8)
    grid[1:5, 1:5] = 1
    grid[0, 0] = -1
    fields = dict(
        program=("GotoLocation(Apple)", "PickupObject(Apple)"),
        position=1,
        target="Apple",
        target_point=(1.0, 1.0, 0.9),
        pose_grid=grid,
        pose=(1, 1),
        frontier=(4, 4),
        recovery="another_view",
        cause=None,
        path=((1, 1), (2, 1), (3, 1)),
        target_cell=(3, 2),
    )
    return PlanTrace(**(fields | changes))


def test_the_plan_image_draws_the_grid_path_agent_frontier_and_target():
    image = plan_image(_plan())
    assert image.shape == (6, 6, 3) and image.dtype == np.uint8
    expected = {
        (0, 0): "blocked",
        (0, 5): "unknown",
        (4, 1): "free",
        (2, 1): "path",
        (3, 1): "path",
        (1, 1): "agent",
        (4, 4): "frontier",
        (3, 2): "target",
    }
    for cell, name in expected.items():
        assert tuple(image[cell]) == PLAN_COLORS[name], (cell, name)


def test_the_program_shows_the_current_subgoal_the_target_and_the_recovery():
    text = program_markdown(_plan())
    assert "1. GotoLocation(Apple)" in text and "2. **→ PickupObject(Apple)**" in text
    assert "**Target:** Apple" in text and "**Recovery:** another_view" in text and "Gave up" not in text
    assert "**Gave up:** interaction_failed" in program_markdown(_plan(cause="interaction_failed"))


@pytest.mark.slow
def test_a_recorded_modular_episode_holds_its_map_path_and_program(tmp_path):
    import gymnasium as gym
    from test_replay import _blueprint_views, _rows

    import vsgm_bench  # noqa: F401
    from vsgm_bench.agents import make_agent
    from vsgm_bench.evaluation.low import evaluate_episode
    from vsgm_bench.replay import EpisodeRecorder
    from vsgm_bench.tasks.episodes import MIXED_ENV_ID

    env = gym.make(MIXED_ENV_ID, split="valid_unseen").unwrapped
    path = tmp_path / "modular.rrd"
    try:
        agent = make_agent("modular")
        with EpisodeRecorder(path, "modular") as recorder:
            result = evaluate_episode(env, agent, 30, recorder=recorder)  # the tissue box by a floor lamp
    finally:
        env.close()
    maps = _rows(path, "/agent/plan/map", "Image:buffer")
    programs = _rows(path, "/agent/plan/program", "TextDocument:text")
    assert len(maps) == len(programs) == result.steps + 1
    assert "**→ GotoLocation(" in programs[0][1][0] and "ToggleObject(FloorLamp)" in programs[-1][1][0]
    assert any(_shows_a_path(path)), "some step planned a path"
    views = _blueprint_views(path)
    assert views["Agent's map and path"] == "2D" and views["Program"] == "TextDocument"


def _shows_a_path(path) -> list[bool]:
    """Per logged step of ``path``'s plan map: whether it shows path cells."""
    from test_replay import _rows

    colour = np.array(PLAN_COLORS["path"], dtype=np.uint8)
    shown = []
    for _, buffer in _rows(path, "/agent/plan/map", "Image:buffer"):
        pixels = np.asarray(buffer[0], dtype=np.uint8).reshape(-1, 3)
        shown.append(bool((pixels == colour).all(axis=1).any()))
    return shown
