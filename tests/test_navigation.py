"""Grid navigation: A* paths and the breadth-first lengths the expert ranks its views by."""

from __future__ import annotations

import numpy as np

from vsgm_bench.envs.floor_plans import load_floor_plan
from vsgm_bench.tasks.navigation import path_lengths, shortest_path


def test_path_lengths_are_the_lengths_of_the_shortest_paths():
    layout = load_floor_plan(1)
    cells = layout.reachable_points()
    start = (*cells[0], 0)
    lengths = path_lengths(layout, start)
    assert lengths[start] == 0
    assert set(lengths) == {(i, j, h) for i, j in cells for h in range(4)}, "every reachable state is reached"
    rng = np.random.default_rng(0)
    for k in rng.choice(len(cells), size=25, replace=False):
        goal = (*cells[k], int(rng.integers(4)))
        assert lengths[goal] == len(shortest_path(layout, start, goal))
    assert (-1, -1, 0) not in lengths
