"""The expert's high-level planner: a PDDL domain of ALFRED's high-level actions, solved by Fast
Downward through unified-planning.

The domain mirrors ALFRED's ``PutTaskExtended_domain.pddl``: GotoLocation between furniture
locations (cost = grid steps, so plans are short walks), OpenObject, CloseObject, PickupObject,
PutObject, ToggleObject, SliceObject (a knife in hand; the object is replaced by a slice), and the
macro actions HeatObject (microwave), CoolObject (fridge), CleanObject (sink basin). The problem
is built from the world state; the goal is the task type's ``planner_goal`` (``tasks.definitions``:
its conditions over classes), plus ALFRED's clause that every receptacle is closed at the end. No
plan is scripted per task type.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from unified_planning.exceptions import UPException
from unified_planning.shortcuts import (
    And,
    BoolType,
    Equals,
    Fluent,
    Forall,
    InstantaneousAction,
    IntType,
    MinimizeActionCosts,
    Not,
    Object,
    Or,
    Problem,
    UserType,
    Variable,
)
from up_fast_downward import FastDownwardPDDLPlanner

from vsgm_bench.envs.floor_plans import FloorPlan
from vsgm_bench.envs.world import HouseholdWorld, WorldObject
from vsgm_bench.tasks.definitions import TASK_TYPES, TaskParams

SAS_FILE = "output.sas"
"""The translator's output, written next to the plan file in the call's own temporary folder."""
PLAN_TIMEOUT = 60.0
"""Seconds the planner may take before an episode is declared unsolvable."""

START = "start"
"""The location name of the robot's start pose."""

NO_PATH_COST = 10000
"""GotoLocation's cost between locations with no grid path (the distance fluent's upper bound)."""


@dataclass(frozen=True)
class HighLevelAction:
    """One step of the expert's plan: ALFRED's ``planner_action`` with object ids as arguments."""

    name: str
    args: tuple[str, ...]


class PlanningFailed(RuntimeError):
    """The planner found no plan (or timed out) for an episode."""


def _token(prefix: str, index: int, text: str) -> str:
    """A PDDL name: lower case (Fast Downward lowercases what it prints), unique by its index."""
    return f"{prefix}{index}_" + "".join(ch if ch.isalnum() else "_" for ch in text.lower())


def grid_distances(layout: FloorPlan, sources: list[tuple[int, int]]) -> np.ndarray:
    """Breadth-first grid steps from any of ``sources`` to every reachable cell (inf elsewhere)."""
    dist = np.full(layout.reachable.shape, np.inf)
    queue = deque()
    for cell in sources:
        dist[cell] = 0
        queue.append(cell)
    while queue:
        i, j = queue.popleft()
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            n = (i + di, j + dj)
            if layout.is_reachable(*n) and dist[n] == np.inf:
                dist[n] = dist[i, j] + 1
                queue.append(n)
    return dist


class PddlDomain:
    """The PDDL types, fluents and actions (one instance per problem: unified-planning objects);
    a task type's ``planner_goal`` writes its goal with them."""

    def __init__(self):
        self.Thing, self.Location, self.Klass = UserType("Thing"), UserType("Location"), UserType("Klass")
        T, L, K = self.Thing, self.Location, self.Klass
        boolean = BoolType()
        self.at = Fluent("atLocation", boolean, l=L)
        self.at_loc = Fluent("objectAtLocation", boolean, t=T, l=L)
        self.inside = Fluent("inReceptacle", boolean, t=T, r=T)
        self.of_class = Fluent("objectType", boolean, t=T, k=K)
        self.can_hold = Fluent("canContain", boolean, r=T, t=T)
        self.flags = {
            name: Fluent(name, boolean, t=T)
            for name in (
                "pickupable",
                "openable",
                "toggleable",
                "sliceable",
                "knife",
                "microwave",
                "fridge",
                "sink",
                "holds",
                "opened",
                "isToggled",
                "isSliced",
                "present",
                "isHot",
                "isCool",
                "isClean",
            )
        }
        self.hand_empty = Fluent("handEmpty", boolean)
        self.slice_of = Fluent("sliceOf", boolean, p=T, o=T)
        self.distance = Fluent("distance", IntType(0, NO_PATH_COST), a=L, b=L)
        self.actions = self._actions()

    def fluents(self):
        return [
            self.at,
            self.at_loc,
            self.inside,
            self.of_class,
            self.can_hold,
            self.hand_empty,
            self.slice_of,
            *self.flags.values(),
        ]

    def _accessible(self, r):
        f = self.flags
        return Or(f["opened"](r), Not(f["openable"](r)))

    def _actions(self) -> dict[str, InstantaneousAction]:
        T, L = self.Thing, self.Location
        f, at, at_loc, inside = self.flags, self.at, self.at_loc, self.inside
        goto = InstantaneousAction("GotoLocation", a=L, b=L)
        a, b = goto.parameters
        goto.add_precondition(at(a))
        goto.add_precondition(Not(Equals(a, b)))
        goto.add_effect(at(a), False)
        goto.add_effect(at(b), True)

        open_ = InstantaneousAction("OpenObject", l=L, r=T)
        l, r = open_.parameters
        for c in (at(l), at_loc(r, l), f["openable"](r), Not(f["opened"](r))):
            open_.add_precondition(c)
        open_.add_effect(f["opened"](r), True)

        close = InstantaneousAction("CloseObject", l=L, r=T)
        l, r = close.parameters
        for c in (at(l), at_loc(r, l), f["opened"](r)):
            close.add_precondition(c)
        close.add_effect(f["opened"](r), False)

        pickup = InstantaneousAction("PickupObject", l=L, o=T, r=T)
        l, o, r = pickup.parameters
        for c in (
            at(l),
            at_loc(o, l),
            inside(o, r),
            f["pickupable"](o),
            f["present"](o),
            self.hand_empty(),
            self._accessible(r),
        ):
            pickup.add_precondition(c)
        for eff, value in (
            (f["holds"](o), True),
            (self.hand_empty(), False),
            (inside(o, r), False),
            (at_loc(o, l), False),
        ):
            pickup.add_effect(eff, value)

        put = InstantaneousAction("PutObject", l=L, o=T, r=T)
        l, o, r = put.parameters
        for c in (at(l), at_loc(r, l), f["holds"](o), self.can_hold(r, o), self._accessible(r), Not(f["holds"](r))):
            put.add_precondition(c)
        for eff, value in (
            (inside(o, r), True),
            (at_loc(o, l), True),
            (self.hand_empty(), True),
            (f["holds"](o), False),
        ):
            put.add_effect(eff, value)

        toggle = InstantaneousAction("ToggleObject", l=L, t=T)
        l, t = toggle.parameters
        for c in (at(l), at_loc(t, l), f["toggleable"](t), Not(f["isToggled"](t))):
            toggle.add_precondition(c)
        toggle.add_effect(f["isToggled"](t), True)

        slice_ = InstantaneousAction("SliceObject", l=L, o=T, r=T, k=T, p=T)
        l, o, r, k, p = slice_.parameters
        for c in (
            at(l),
            at_loc(o, l),
            inside(o, r),
            f["sliceable"](o),
            f["present"](o),
            f["holds"](k),
            f["knife"](k),
            self.slice_of(p, o),
            self._accessible(r),
        ):
            slice_.add_precondition(c)
        for eff, value in (
            (f["isSliced"](o), True),
            (f["present"](o), False),
            (inside(o, r), False),
            (at_loc(o, l), False),
            (f["present"](p), True),
            (inside(p, r), True),
            (at_loc(p, l), True),
        ):
            slice_.add_effect(eff, value)

        actions = {
            "GotoLocation": goto,
            "OpenObject": open_,
            "CloseObject": close,
            "PickupObject": pickup,
            "PutObject": put,
            "ToggleObject": toggle,
            "SliceObject": slice_,
        }
        for name, appliance, result in (
            ("HeatObject", "microwave", "isHot"),
            ("CoolObject", "fridge", "isCool"),
            ("CleanObject", "sink", "isClean"),
        ):
            change = InstantaneousAction(name, l=L, o=T, m=T)
            l, o, m = change.parameters
            for c in (at(l), at_loc(m, l), f[appliance](m), f["holds"](o), self.can_hold(m, o)):
                change.add_precondition(c)
            change.add_effect(f[result](o), True)
            actions[name] = change
        return actions


def _relevant(world: HouseholdWorld, params: TaskParams) -> list[WorldObject]:
    """The objects the problem needs: furniture, and small objects of the classes the task names."""
    classes = {params.object_target, params.parent_target, params.toggle_target, params.mrecep_target} - {None}
    needs_knife = params.object_sliced
    chosen = []
    for obj in world.active():
        if obj.fixed:
            if obj.interactable:
                chosen.append(obj)
        elif obj.cls.name in classes or (needs_knife and "Knife" in obj.cls.name):
            chosen.append(obj)
    return chosen


def build_problem(world: HouseholdWorld, layout: FloorPlan, params: TaskParams, start_cell: tuple[int, int]):
    """The PDDL problem of an episode from the world state; returns (problem, domain, names)."""
    d = PddlDomain()
    problem = Problem(f"{params.task_type}_{layout.number}")
    for fluent in d.fluents():
        problem.add_fluent(fluent, default_initial_value=False)
    problem.add_fluent(d.distance, default_initial_value=NO_PATH_COST)
    problem.add_actions(d.actions.values())
    things = _relevant(world, params)
    pieces = []
    for obj in things:
        if obj.cls.slices_into and params.object_sliced and obj.pieces:
            pieces.append((world.objects[obj.pieces[0]], obj))
    names: dict[str, str] = {}
    pddl: dict[str, Object] = {}
    for index, obj in enumerate(things + [p for p, _ in pieces]):
        pddl[obj.object_id] = Object(_token("t", index, obj.object_id), d.Thing)
        names[pddl[obj.object_id].name] = obj.object_id
    class_names = sorted(
        {o.cls.name for o in things}
        | {p.cls.name for p, _ in pieces}
        | {params.object_class, params.parent_target or "", params.toggle_target or "", params.mrecep_target or ""}
        - {""}
    )
    classes = {c: Object(_token("k", k, c), d.Klass) for k, c in enumerate(class_names)}
    furniture = [o for o in things if o.fixed and layout.approach_points(o.name)]
    locations = {o.object_id: Object(_token("l", k, o.name), d.Location) for k, o in enumerate(furniture)}
    start = Object(START, d.Location)
    problem.add_objects(list(pddl.values()) + list(classes.values()) + list(locations.values()) + [start])
    for loc in locations.values():
        names[loc.name] = loc.name
    names[START] = START
    init = problem.set_initial_value
    init(d.at(start), True)
    init(d.hand_empty(), world.held is None)
    all_objects = things + [p for p, _ in pieces]
    for obj in all_objects:
        x = pddl[obj.object_id]
        init(d.of_class(x, classes[obj.cls.name]), True)
        aff = obj.cls.affordances
        for flag, value in (
            ("pickupable", obj.cls.pickupable),
            ("openable", "openable" in aff),
            ("toggleable", "toggleable" in aff),
            ("sliceable", "sliceable" in aff and bool(obj.pieces)),
            ("knife", "Knife" in obj.cls.name),
            ("microwave", obj.cls.name == "Microwave"),
            ("fridge", obj.cls.name == "Fridge"),
            ("sink", obj.cls.name == "SinkBasin"),
            ("opened", obj.flags["isOpen"]),
            ("isToggled", obj.flags["isToggled"]),
            ("present", obj.active and not obj.flags["isSliced"]),
            ("holds", world.held == obj.object_id),
        ):
            if value:
                init(d.flags[flag](x), True)
        if obj.object_id in locations:
            init(d.at_loc(x, locations[obj.object_id]), True)
    for obj in all_objects:
        if obj.fixed or obj.object_id == world.held:
            continue
        holder = obj
        while holder is not None and not holder.fixed:
            holder = world.objects.get(holder.parent) if holder.parent else None
        if holder is not None and holder.object_id in locations and obj.active:
            init(d.at_loc(pddl[obj.object_id], locations[holder.object_id]), True)
        if obj.parent in pddl and obj.active:
            init(d.inside(pddl[obj.object_id], pddl[obj.parent]), True)
    for receptacle in all_objects:
        if receptacle.cls.receptacle is None:
            continue
        for obj in all_objects:
            if obj is not receptacle and receptacle.cls.can_hold(obj.cls.name):
                init(d.can_hold(pddl[receptacle.object_id], pddl[obj.object_id]), True)
    for piece, whole in pieces:
        init(d.slice_of(pddl[piece.object_id], pddl[whole.object_id]), True)
    _set_distances(problem, d, layout, furniture, locations, start, start_cell)
    goal = TASK_TYPES[params.task_type].planner_goal(d, params, classes)
    x = Variable("x", d.Thing)
    problem.add_goal(And(goal, Forall(Not(d.flags["opened"](x)), x)))
    problem.add_quality_metric(
        MinimizeActionCosts({d.actions["GotoLocation"]: d.distance(*d.actions["GotoLocation"].parameters)}, default=1)
    )
    return problem, d, names


def _set_distances(problem, d: PddlDomain, layout: FloorPlan, furniture, locations, start, start_cell) -> None:
    """GotoLocation costs: grid steps between the furniture's approach cells (and from the start)."""
    approach = {o.object_id: layout.approach_points(o.name) for o in furniture}
    fields = {key: grid_distances(layout, cells) for key, cells in approach.items()}
    fields[START] = grid_distances(layout, [start_cell])
    objects = {**{k: locations[k] for k in approach}, START: start}
    for a, field in fields.items():
        for b, cells in approach.items():
            if a == b:
                continue
            steps = min(field[c] for c in cells)
            if np.isfinite(steps):
                problem.set_initial_value(d.distance(objects[a], objects[b]), int(steps) + 1)


class PrivateFastDownward(FastDownwardPDDLPlanner):
    """unified-planning's Fast Downward engine (``OneshotPlanner(name="fast-downward")``: the same
    class, its default ``lama-first``), with the translator's output in the call's own temporary
    folder instead of ``output.sas`` in the working directory (``SAS_FILE``). Planners running side
    by side in one folder (``vsgm-bench episodes generate --workers``, ``run --workers``) overwrote
    each other's file there, and one read the other's task: "The name l0_sofa_1 does not correspond
    to any item" for a kitchen, an episode rejected at random. The plan does not change."""

    def __init__(self):
        super().__init__()
        self.error_on_failed_checks = False
        """As the factory sets it for a planner asked for by name: a problem kind the engine does
        not declare (the cost fluent here) warns and is tried."""

    def _base_cmd(self, plan_filename: str) -> list[str]:
        return [*super()._base_cmd(plan_filename), "--sas-file", str(Path(plan_filename).with_name(SAS_FILE))]


def solve(problem, names: dict[str, str]) -> list[HighLevelAction]:
    """Runs Fast Downward; the plan's arguments are mapped back to object ids / location names."""
    try:
        with PrivateFastDownward() as planner:
            result = planner.solve(problem, timeout=PLAN_TIMEOUT)
    except UPException as err:
        raise PlanningFailed(f"{problem.name}: {err}") from err
    if result.plan is None:
        raise PlanningFailed(f"no plan ({result.status.name}) for {problem.name}")
    return [
        HighLevelAction(step.action.name, tuple(names[str(arg)] for arg in step.actual_parameters))
        for step in result.plan.actions
    ]


def plan_episode(
    world: HouseholdWorld, layout: FloorPlan, params: TaskParams, start_cell: tuple[int, int]
) -> list[HighLevelAction]:
    """Builds and solves the episode's PDDL problem."""
    problem, _, names = build_problem(world, layout, params, start_cell)
    return solve(problem, names)
