"""A* on the navigation grid: (cell i, cell j, heading) states, ALFRED's MoveAhead/Rotate moves.

Used by the expert for GotoLocation and by the subgoal evaluator (ALFRED counts GotoLocation as
reached within 3 steps of the expert's target pose, measured on this graph).
"""

from __future__ import annotations

import heapq
import itertools
from collections import deque

from vsgm_bench.envs.actions import HEADINGS, Action
from vsgm_bench.envs.floor_plans import FloorPlan

State = tuple[int, int, int]
"""(i, j, heading)."""


def _moves(layout: FloorPlan, state: State):
    i, j, heading = state
    di, dj = HEADINGS[heading]
    if layout.is_reachable(i + di, j + dj):
        yield Action.MoveAhead, (i + di, j + dj, heading)
    yield Action.RotateLeft, (i, j, (heading + 1) % 4)
    yield Action.RotateRight, (i, j, (heading - 1) % 4)


def _heuristic(state: State, goal: State) -> int:
    turns = min((state[2] - goal[2]) % 4, (goal[2] - state[2]) % 4)
    return abs(state[0] - goal[0]) + abs(state[1] - goal[1]) + turns


def shortest_path(layout: FloorPlan, start: State, goal: State) -> list[Action] | None:
    """The shortest MoveAhead/RotateLeft/RotateRight sequence from ``start`` to ``goal`` (None if unreachable)."""
    if start == goal:
        return []
    tie = itertools.count()
    frontier = [(_heuristic(start, goal), next(tie), start)]
    came: dict[State, tuple[State, Action] | None] = {start: None}
    cost = {start: 0}
    while frontier:
        _, _, state = heapq.heappop(frontier)
        if state == goal:
            actions = []
            while came[state] is not None:
                state, action = came[state][0], came[state][1]
                actions.append(action)
            return actions[::-1]
        for action, nxt in _moves(layout, state):
            new_cost = cost[state] + 1
            if new_cost < cost.get(nxt, 1 << 30):
                cost[nxt] = new_cost
                came[nxt] = (state, action)
                heapq.heappush(frontier, (new_cost + _heuristic(nxt, goal), next(tie), nxt))
    return None


def path_lengths(layout: FloorPlan, start: State) -> dict[State, int]:
    """The length of the shortest MoveAhead/RotateLeft/RotateRight sequence from ``start`` to every
    state one reaches (``len(shortest_path(layout, start, state))`` for all of them at once, by
    breadth-first search: every move costs one)."""
    lengths = {start: 0}
    frontier = deque([start])
    while frontier:
        state = frontier.popleft()
        for _, nxt in _moves(layout, state):
            if nxt not in lengths:
                lengths[nxt] = lengths[state] + 1
                frontier.append(nxt)
    return lengths


def path_length(layout: FloorPlan, start: State, goal: State) -> float:
    path = shortest_path(layout, start, goal)
    return float("inf") if path is None else float(len(path))
