"""The modular map-and-program agent ``modular`` (issue 30): FILM's pipeline on the agent's own senses.

FILM (Min et al., ICLR 2022, arXiv:2110.07342) in four parts, with Prompter's (arXiv:2211.03267)
and CAPEAM's (ICCV 2023) deterministic-policy fixes (reference note ``modular-agents.md`` §4):

1. the goal and step instructions become a subgoal program (``program``: a learned classifier and
   FILM's template of the *predicted* type);
2. every frame goes through the perception source (``oracle``: the simulator's segmentation, or
   ``sgg``: the learned SGG on RGB-D) into the semantic map (``semantic_map``) and an object memory
   (the perceived instances' world points, merged across frames);
3. each subgoal's target class is looked up in the memory; when it is not there, the agent walks
   to the frontier the prior graph ranks best (``search.rank_frontiers``) and looks around;
4. it walks by A* on its own map to a pose from which the target is within reach and in view,
   pitches the camera to frame it, and acts with the perceived instance's mask.

Action outcomes are read from the observation only, as FILM's ``approx_last_action_success``: the
agent pose (a MoveAhead that did not move was blocked: the cell ahead goes on the map), the held
flag (Pickup, Put), and for Open / Close / Toggle / Slice the perceived state flags of the target
where the source gives them (the oracle's), else a change of the frame. A failed interaction is
retried through a recovery ladder (CAPEAM's and Prompter's): another view (the camera re-aimed), another
instance of the class, another pose, then the subgoal is given up. A failed episode is classified
by cause (``FailureCause``).

The agent is not privileged: it is handed the goal, the instructions and the camera intrinsics, and
reads only its perception source's channels (``requirements``), through the source.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import StrEnum
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch

from vsgm_bench.agents.base import AgentDebug, AgentRequirements, AgentTask, EpisodeSummary, register_agent
from vsgm_bench.agents.memory.prior_graph import SemanticPriorGraph
from vsgm_bench.agents.modular.program import PROGRAM_MODEL, ProgramModel, ProgramStep, load_program_model, program_of
from vsgm_bench.agents.modular.search import (
    Pose,
    SearchSettings,
    class_affinity,
    framing_horizon,
    interaction_poses,
    path_cells,
    plan_path,
    rank_frontiers,
)
from vsgm_bench.agents.modular.semantic_map import MapSettings, SemanticMap
from vsgm_bench.agents.perception import PerceivedObject, SceneGraph, make_perception, perception_source
from vsgm_bench.agents.perception.classes import class_vocabulary
from vsgm_bench.envs.actions import HEADINGS, HORIZON_STEP, INTERACTION_DISTANCE, Action
from vsgm_bench.envs.catalog import load_catalog
from vsgm_bench.envs.objects import load_manifest
from vsgm_bench.envs.robot import EYE_HEIGHT, HORIZON_LIMITS
from vsgm_bench.tasks.definitions import TaskParams


class FailureCause(StrEnum):
    """Why an episode the agent ended did not succeed (its last word: ``AgentDebug.plan.cause``)."""

    WRONG_PROGRAM = "wrong_program"
    """Set by evaluation only, where the true parameters are known: the predicted program differs."""
    TARGET_NOT_FOUND = "target_not_found"
    """A subgoal's target class was never mapped, and no frontier was left to explore."""
    NAVIGATION_FAILED = "navigation_failed"
    """The target was mapped but no pose within reach of it could be reached."""
    INTERACTION_FAILED = "interaction_failed"
    """An interaction kept failing through the whole recovery ladder."""
    LIMIT = "limit"
    """The episode's step or failure limit ended it (or the agent's own step budget ran out)."""


def classify_failure(success: bool, summary: EpisodeSummary, truth: TaskParams) -> FailureCause | None:
    """The cause of an evaluated episode's failure (None when it succeeded), for analysis where the
    episode's true parameters are known (never by the agent), from the agent's own account of it
    (``ModularAgent.episode_summary``, its results.json row): a predicted program other than the true
    parameters' is ``WRONG_PROGRAM`` whatever happened next (FILM's open loop: nothing repairs it);
    else the agent's last word (``PlanTrace.cause``); without one, an episode whose program the agent
    ran to its end had the goal unmet, an interaction that seemed to work but did not
    (``INTERACTION_FAILED``), and one it did not finish hit the env's step or failure limit."""
    if success:
        return None
    if summary.program != tuple(str(s) for s in program_of(truth)):
        return FailureCause.WRONG_PROGRAM
    if summary.cause is not None:
        return FailureCause(summary.cause)
    return FailureCause.INTERACTION_FAILED if summary.finished else FailureCause.LIMIT


class Recovery(StrEnum):
    """The rungs of the recovery ladder after a failed interaction, in order."""

    ANOTHER_VIEW = "another_view"
    """Re-perceive from a re-aimed camera (one pitch step, Prompter's look up/down)."""
    ANOTHER_INSTANCE = "another_instance"
    """Exclude the instance and go to another of its class (CAPEAM's object re-selection)."""
    ANOTHER_POSE = "another_pose"
    """Walk to another pose within reach of the same instance (FILM's move-behind)."""


RECOVERY_LADDER = tuple(Recovery)
"""The order the rungs are tried in; one more failure gives the subgoal up."""

OPENABLE = frozenset(n for n in class_vocabulary() if "openable" in load_catalog()[n].affordances)
"""Classes a put into is wrapped in Open ... Close (FILM's ``add_target``)."""

TRANSFORMS = frozenset({"HeatObject", "CoolObject", "CleanObject"})
"""Subgoals that put their object into a receptacle and pick it up there again."""

FAUCET = "Faucet"
"""What CleanObject switches on and off (ALFRED's sink faucet)."""

HELD_CLEARANCE = 0.8
"""Points nearer the camera than this (metres) are the held object while the hand is full: they
enter neither the map nor the memory (the object is carried 0.56 m from the camera)."""

LOOK_AROUND = 4
"""Turns of the look-around at the start and at each reached frontier (Prompter's)."""

CHANGED_FRACTION = 0.002
"""Share of pixels that must change for an Open/Close/Toggle/Slice without exact state flags to
count as done (FILM's pixel-change rule, ``approx_last_action_success``)."""

PIXEL_CHANGE = 8
"""Change of an RGB channel (of 255) beyond which a pixel counts as changed between two frames."""

STATE_FLAG = {
    Action.OpenObject: ("isOpen", True),
    Action.CloseObject: ("isOpen", False),
    Action.ToggleObjectOn: ("isToggled", True),
    Action.ToggleObjectOff: ("isToggled", False),
}
"""The state flag an interaction sets, and its value after it."""

EXACT_STATE_SOURCES = frozenset({"oracle"})
"""Perception sources whose state flags are the simulator's (the others' are predictions)."""

EXACT_MASK_SOURCES = frozenset({"oracle"})
"""Perception sources whose masks and ids are the simulator's: an instance's nearest point is its
distance, and its id names the object across frames (the memory matches on it).
A learned mask bleeds onto what lies around the object, so its distance is a percentile of its
points' (``MASK_DISTANCE_PERCENTILE``)."""

MASK_DISTANCE_PERCENTILE = 20.0
"""The percentile of a learned mask's point distances taken as the object's distance."""

INSPECTED_RADIUS = 0.6
"""Metres around an opened receptacle within which another of the search's candidates is the same one."""

PLACED_RADIUS = 0.3
"""Metres around where an object was put within which an instance counts as that placed one (a
second pick of the two-object task takes another, CAPEAM's masking of the first)."""

REACH_SLACK = 0.05
"""Metres kept inside ``INTERACTION_DISTANCE`` before acting on a visible instance."""


def interactions_of(step: ProgramStep) -> list[tuple[Action, str | None]]:
    """The low-level interactions of one program step, (action, class of the object acted on), as the
    expert's subgoals expand (``tasks.expert``): a put into an openable class is wrapped in Open and
    Close, heating is ALFRED's microwave cycle, cleaning puts into the basin and runs the faucet.
    GotoLocation has none; the PutObject of the knife (receptacle None) puts onto any receptacle in reach."""
    kind, target, receptacle = step.kind, step.target, step.receptacle
    if kind == "GotoLocation":
        return []
    if kind == "PickupObject":
        return [(Action.PickupObject, target)]
    if kind == "SliceObject":
        return [(Action.SliceObject, target)]
    if kind == "ToggleObject":
        return [(Action.ToggleObjectOn, target)]
    if kind == "PutObject":
        if receptacle in OPENABLE:
            return [(Action.OpenObject, receptacle), (Action.PutObject, receptacle), (Action.CloseObject, receptacle)]
        return [(Action.PutObject, receptacle)]
    if kind == "HeatObject":
        return [
            (Action.OpenObject, receptacle),
            (Action.PutObject, receptacle),
            (Action.CloseObject, receptacle),
            (Action.ToggleObjectOn, receptacle),
            (Action.ToggleObjectOff, receptacle),
            (Action.OpenObject, receptacle),
            (Action.PickupObject, target),
            (Action.CloseObject, receptacle),
        ]
    if kind == "CoolObject":
        return [
            (Action.OpenObject, receptacle),
            (Action.PutObject, receptacle),
            (Action.CloseObject, receptacle),
            (Action.OpenObject, receptacle),
            (Action.PickupObject, target),
            (Action.CloseObject, receptacle),
        ]
    if kind == "CleanObject":
        return [
            (Action.PutObject, receptacle),
            (Action.ToggleObjectOn, FAUCET),
            (Action.ToggleObjectOff, FAUCET),
            (Action.PickupObject, target),
        ]
    raise ValueError(f"unknown subgoal kind {kind!r}")


@dataclass(frozen=True)
class PlanTrace:
    """The agent's state after a decision: its program, where it is in it, its target, its map of
    where it may stand and its recovery."""

    program: tuple[str, ...]
    """The subgoal program, one subgoal each (``ProgramStep``'s text)."""
    position: int
    """Index of the current subgoal in ``program`` (its length once the program is done)."""
    target: str | None
    """The class the agent is going to or acting on."""
    target_point: tuple[float, float, float] | None
    """World point of the remembered target instance, when one is chosen."""
    pose_grid: np.ndarray
    """(n, n) int8 per cell of the agent's pose grid: 1 free, 0 unknown, -1 blocked
    (``SemanticMap.pose_free``)."""
    pose: tuple[int, int]
    """The agent's cell in ``pose_grid``."""
    frontier: tuple[int, int] | None
    """The frontier cell it is exploring towards, if any."""
    recovery: str | None
    """The recovery rung it is on after a failed interaction (``Recovery``), if any."""
    cause: str | None
    """On the final Stop of a program given up: why (``FailureCause``)."""
    path: tuple[tuple[int, int], ...] = ()
    """The pose-grid cells of the path this decision planned, the agent's first (``search.path_cells``)."""
    target_cell: tuple[int, int] | None = None
    """The pose-grid cell of ``target_point``."""


@dataclass
class ModularDebug(AgentDebug):
    """``AgentDebug`` with the modular agent's trace: replays read the base fields as for any agent
    (the action, class, mask, the semantic map as ``spatial_map``, the perceived classes)."""

    plan: PlanTrace | None = None


# ---------------------------------------------------------------------------------------------- object memory


@dataclass
class Remembered:
    """One object instance the agent has seen: its class and world points, merged across frames."""

    class_index: int
    points: np.ndarray
    """(n, 3) world points (at most ``MEMORY_POINTS``)."""
    last_seen: int
    instance_id: int
    """The source's id of the instance when last seen (an object's own id for the oracle)."""
    sightings: int = 1
    """Frames it was perceived in (a learned source's false detections are seen in few)."""
    excluded: bool = False
    """Left out of target choice: failed interactions, an unreachable pose, or already placed."""
    inspected: bool = False
    """An openable receptacle the search has opened (or tried to) to look inside."""

    @property
    def centre(self) -> np.ndarray:
        return self.points.mean(axis=0)

    @property
    def bounds(self) -> np.ndarray:
        return np.stack([self.points.min(axis=0), self.points.max(axis=0)])


MEMORY_POINTS = 800
"""Points kept per remembered object (a regular subsample)."""

MATCH_OVERLAP = 0.3
"""Share of the smaller horizontal footprint two views of one class must share to be one object."""

MATCH_SLACK = 0.02
"""Metres added to every footprint side before comparing (thin objects, one-pixel-wide views)."""

CONFIRMED_SIGHTINGS = 3
"""Frames after which a remembered object is as trusted as any other: targets seen in fewer come after
those seen in as many, nearest first within each."""

MOVED_DISTANCE = 0.5
"""Metres a re-identified object's points may move before they replace its remembered ones."""


MIN_SIGHTINGS = 2
"""Frames a learned source must perceive an object in before its class counts as found there (FILM's
``cat_pred_threshold``, raised from 5 to 10 points with learned perception: evidence accumulated
over views, so that a one-frame false detection is never a target)."""

SIZE_SLACK = 1.25
"""How much larger than its class's meshes a detection's robust extent may be (a learned mask bleeds)."""

SIZE_MARGIN = 0.05
"""Metres added to the slack bound (depth steps at a mask's edge)."""

SIZE_PERCENTILES = (10.0, 90.0)
"""The percentiles of a detection's points whose spread is its robust extent (outliers of a bled mask cut)."""


def class_sizes(classes: list[str]) -> np.ndarray:
    """(C, 2): each class's horizontal diagonal and height, from the bounds of its meshes as built
    (``envs.objects.load_manifest``; rotation about the vertical cannot widen the diagonal); inf for
    an articulated class (an open door widens it) or one without meshes."""
    manifest, catalog = load_manifest(), load_catalog()
    sizes = np.full((len(classes), 2), np.inf)
    for k, name in enumerate(classes):
        if name in manifest and not catalog[name].articulated:
            low, high = np.asarray(manifest[name]["bounds"], dtype=np.float64)
            extent = high - low
            sizes[k] = math.hypot(extent[0], extent[1]), extent[2]
    return sizes


@dataclass(frozen=True)
class Evidence:
    """What a learned source's detection must show before the memory trusts it (FILM's and Prompter's
    thresholds for learned segmentation, ``modular-agents.md`` §2, §6b): a size its class can have,
    and ``min_sightings`` frames before it is a target."""

    sizes: np.ndarray
    """``class_sizes``."""
    min_sightings: int = MIN_SIGHTINGS

    def plausible(self, class_index: int, points: np.ndarray) -> bool:
        """Whether world ``points`` of a detection of ``class_index`` fit the class's size: their
        robust horizontal spread and height within ``SIZE_SLACK`` (plus ``SIZE_MARGIN``) of its meshes'
        (a "Cup" mask over a spatula, a "Tomato" over a toaster fail)."""
        low, high = np.percentile(points, SIZE_PERCENTILES, axis=0)
        extent = high - low
        diagonal, height = self.sizes[class_index]
        return bool(
            math.hypot(extent[0], extent[1]) <= SIZE_SLACK * diagonal + SIZE_MARGIN
            and extent[2] <= SIZE_SLACK * height + SIZE_MARGIN
        )


class ObjectMemory:
    """The perceived instances of the episode, by class: a perceived object is a remembered one of
    its class with the same source id when the source's ids name objects (the oracle's segmentation
    ids, ``by_id``), else the one whose horizontal footprint it overlaps most, by at least
    ``MATCH_OVERLAP`` of the smaller one (adjacent cabinets stay apart). With ``evidence`` (a
    learned source), a detection of a size its class cannot have is not remembered, and an object
    is a target (``of_class``) once seen in ``evidence.min_sightings`` frames."""

    def __init__(self, by_id: bool, evidence: Evidence | None = None):
        self.by_id = by_id
        self.evidence = evidence
        self.objects: list[Remembered] = []

    def update(self, objects: list[PerceivedObject], step: int, camera: np.ndarray, holding: bool) -> None:
        for seen in objects:
            points = seen.points
            if holding:
                points = points[np.linalg.norm(points - camera, axis=1) > HELD_CLEARANCE]
            if len(points) < 3:
                continue
            if self.evidence is not None and not self.evidence.plausible(seen.class_index, points):
                continue
            points = points[:: max(1, len(points) // MEMORY_POINTS)]
            match = self._match(seen, points)
            if match is None:
                self.objects.append(Remembered(seen.class_index, points, step, seen.instance_id))
                continue
            moved = np.linalg.norm(points.mean(axis=0) - match.centre) > MOVED_DISTANCE and self.by_id
            merged = points if moved else np.concatenate([match.points, points])
            match.points = merged[:: max(1, len(merged) // MEMORY_POINTS)]
            match.last_seen = step
            match.sightings += 1

    def _match(self, seen: PerceivedObject, points: np.ndarray) -> Remembered | None:
        same = [o for o in self.objects if o.class_index == seen.class_index]
        if self.by_id:
            return next((o for o in same if o.instance_id == seen.instance_id), None)
        low, high = points[:, :2].min(axis=0), points[:, :2].max(axis=0)
        best, best_overlap = None, MATCH_OVERLAP
        for obj in same:
            bounds = obj.bounds[:, :2]
            sides = np.clip(np.minimum(high, bounds[1]) - np.maximum(low, bounds[0]) + MATCH_SLACK, 0.0, None)
            smaller = min(np.prod(high - low + MATCH_SLACK), np.prod(bounds[1] - bounds[0] + MATCH_SLACK))
            overlap = float(np.prod(sides) / smaller)
            if overlap >= best_overlap:
                best, best_overlap = obj, overlap
        return best

    def of_class(self, class_index: int) -> list[Remembered]:
        """The class's remembered objects that may be targets: not excluded, seen often enough."""
        enough = 1 if self.evidence is None else self.evidence.min_sightings
        return [o for o in self.objects if o.class_index == class_index and not o.excluded and o.sightings >= enough]

    def forget(self, obj: Remembered) -> None:
        self.objects = [o for o in self.objects if o is not obj]


# ---------------------------------------------------------------------------------------------- the agent


@dataclass
class _Pending:
    """The last action sent, to read its outcome off the next observation."""

    action: Action
    pose: tuple[float, float, float, float]
    held: int
    rgb: np.ndarray | None = None
    target: PerceivedObject | None = None
    aim: np.ndarray | None = None
    """World point under the mask's centroid (where a put lands)."""
    inspection: bool = False
    """An OpenObject of the search (looking inside a receptacle), not of the program."""
    held_pixels: np.ndarray | None = None
    """(H, W) bool: the pixels within ``HELD_CLEARANCE`` of the camera when it was sent (the held object)."""


@dataclass(frozen=True)
class PutView:
    """Where the last put object appeared in view (a learned source): the pickup out of the
    receptacle takes it there when made from the same pose."""

    mask: np.ndarray
    """(H, W) bool: ``ModularAgent._put_mask``."""
    pose: tuple[float, float, float, float]
    """The agent pose the put was made from."""
    receptacle: PerceivedObject
    """The instance put into."""


@dataclass
class _Progress:
    """Where the agent is in its program."""

    step: int = 0
    """Index of the current program step."""
    interaction: int = 0
    """Index of the next interaction of the current step."""
    recovery: int = 0
    """Failures of the current interaction (index into ``RECOVERY_LADDER`` + 1)."""
    looks: int = LOOK_AROUND
    """Look-around turns still to make."""
    frontier: tuple[int, int] | None = None
    tried_frontiers: set[tuple[int, int]] = field(default_factory=set)
    avoid_poses: set[Pose] = field(default_factory=set)
    inspected: list[np.ndarray] = field(default_factory=list)
    """Where the receptacles the search opened stand (a learned source may remember one twice)."""
    placed: list[np.ndarray] = field(default_factory=list)
    """Where the objects put so far went (a second pick takes another instance)."""
    reaim: bool = False
    """The next decision re-aims the camera (the ``ANOTHER_VIEW`` rung)."""
    must_move: bool = False
    """Act again only from a newly reached pose (the ``ANOTHER_INSTANCE`` and ``ANOTHER_POSE`` rungs)."""
    cause: FailureCause | None = None
    done: bool = False


@register_agent("modular")
class ModularAgent:
    """FILM-style agent over a perception source (module docstring).

    Args:
        perception: the perception source's name (``oracle`` or ``sgg``).
        use_prior: rank frontiers by the prior graph (False: nearest frontier, the ablation).
        program_model: a trained ``ProgramModel`` (default: the shipped one).
        checkpoint: a program model file to load instead (``vsgm-bench train-program``; ``run --checkpoint``).
        max_steps: the agent's own step budget; it stops with ``FailureCause.LIMIT`` after it.
        map_settings: the semantic map's size and thresholds.
    """

    SHIPPED_FILE: ClassVar[Path] = PROGRAM_MODEL
    """The program model it loads without ``checkpoint``: its SHA-256 is the run manifest's checkpoint."""

    def __init__(
        self,
        perception: str = "oracle",
        use_prior: bool = True,
        program_model: ProgramModel | None = None,
        max_steps: int = 1000,
        map_settings: MapSettings | None = None,
        checkpoint: str | None = None,
    ):
        if program_model is None and checkpoint is not None:
            program_model = load_program_model(str(checkpoint))
        source = perception_source(perception)
        self.requirements = AgentRequirements(frozenset(source.channels))
        self.perception_name = perception
        self._perception = None
        self._program_model = program_model
        self.search = SearchSettings(use_prior=use_prior)
        self.affinity = class_affinity(SemanticPriorGraph()) if use_prior else None
        self.max_steps = int(max_steps)
        self.map = SemanticMap(map_settings or MapSettings())
        self.classes = class_vocabulary()
        self.index = {name: k for k, name in enumerate(self.classes)}
        self.catalog = load_catalog()
        exact = perception in EXACT_MASK_SOURCES
        self.evidence = None if exact else Evidence(class_sizes(self.classes))
        self.program: tuple[ProgramStep, ...] = ()
        self._debug = AgentDebug()

    @property
    def perception(self):
        if self._perception is None:
            self._perception = make_perception(self.perception_name)
        return self._perception

    @property
    def program_model(self) -> ProgramModel:
        if self._program_model is None:
            self._program_model = load_program_model()
        return self._program_model

    # ------------------------------------------------------------------ protocol
    def reset(self, task: AgentTask) -> None:
        self.params = self.program_model.predict(task.goal, task.instructions)
        self.program = program_of(self.params)
        self.memory = ObjectMemory(by_id=self.perception_name in EXACT_MASK_SOURCES, evidence=self.evidence)
        self.last_done: dict[int, tuple[PerceivedObject, tuple[float, ...]]] = {}
        self.put_view: PutView | None = None
        self.progress = _Progress()
        self.steps = 0
        self.pending: _Pending | None = None
        self.target: Remembered | None = None
        self.target_class: str | None = None
        self.map_reset = False
        self._debug = AgentDebug()

    def act(self, obs: dict[str, Any]) -> dict[str, Any]:
        graph = self.perception.perceive(obs, frame_features=torch.zeros(1, 1, 1))
        pose = tuple(float(v) for v in np.asarray(obs["agent_pose"])[:4])
        held = int(obs["held"])
        if not self.map_reset:
            self.map.reset(pose[:2])
            self.map_reset = True
        self._observe(graph, held)
        if self.pending is not None:
            self._outcome(obs, graph, pose, held)
        action, mask, recovery = self._decide(graph, pose, held)
        self.steps += 1
        if self.steps >= self.max_steps and action != Action.Stop:
            self.progress.cause = self.progress.cause or FailureCause.LIMIT
            action, mask = Action.Stop, None
        if action == Action.Stop:
            self.pending = None
        else:
            target = self._acted_on if action.interactive else None
            aim = None
            if target is not None:
                row, col = (int(v) for v in target.pixel_centroid)
                aim = graph.points[row, col].astype(np.float64) if graph.valid[row, col] else target.centroid
            camera = np.asarray(graph.camera_pose, dtype=np.float64)[:3, 3]
            near = graph.valid & (np.linalg.norm(graph.points - camera, axis=-1) <= HELD_CLEARANCE)
            self.pending = _Pending(action, pose, held, np.asarray(obs["rgb"]), target, aim, self._inspecting, near)
        self._record(graph, action, mask, recovery)
        return {"action": int(action), "mask": mask}

    def debug_state(self) -> AgentDebug:
        return self._debug

    def episode_summary(self) -> EpisodeSummary:
        """Its account of the episode: the predicted program, its last word on why it gave up
        (``FailureCause``), and whether it ran the program to its end (``classify_failure`` reads it)."""
        progress = self.progress
        return EpisodeSummary(
            program=tuple(str(s) for s in self.program),
            cause=None if progress.cause is None else progress.cause.value,
            finished=progress.done and progress.cause is None,
        )

    # ------------------------------------------------------------------ perception into memory
    def _observe(self, graph: SceneGraph, held: int) -> None:
        camera = np.asarray(graph.camera_pose, dtype=np.float64)[:3, 3]
        if held:
            near = np.linalg.norm(graph.points - camera, axis=-1) <= HELD_CLEARANCE
            graph = SceneGraph(
                graph.objects,
                graph.relations,
                graph.frame_features,
                graph.points,
                graph.valid & ~near,
                np.where(near, -1, graph.class_map),
                graph.camera_pose,
                graph.agent_pose,
            )
        self.map.update(graph)
        self.memory.update(graph.objects, self.steps, camera, bool(held))

    # ------------------------------------------------------------------ outcomes
    def _outcome(self, obs: dict[str, Any], graph: SceneGraph, pose, held: int) -> None:
        last, self.pending = self.pending, None
        if last.action == Action.MoveAhead and math.dist(last.pose[:2], pose[:2]) < 0.05:
            self.map.mark_blocked_ahead(last.pose[0], last.pose[1], int(round(last.pose[2] / 90.0)) % len(HEADINGS))
            return
        if not last.action.interactive:
            return
        if last.inspection:
            return
        if self._succeeded(last, obs, graph, held):
            if last.action == Action.PutObject and last.target is not None and self.evidence is not None:
                self.put_view = PutView(self._put_mask(last, obs, graph), last.pose, last.target)
            self._interaction_done(last, pose)
        else:
            self._interaction_failed(last)

    @staticmethod
    def _put_mask(last: _Pending, obs: dict[str, Any], graph: SceneGraph) -> np.ndarray:
        """(H, W) bool: where the put object appeared (FILM's retry of a Pickup with the mask of the
        last Put, from the frames' difference): the pixels that changed, beyond the held object's
        ``HELD_CLEARANCE`` in both frames (not where the held object was)."""
        camera = np.asarray(graph.camera_pose, dtype=np.float64)[:3, 3]
        changed = np.any(np.abs(np.asarray(obs["rgb"], dtype=np.int16) - last.rgb) > PIXEL_CHANGE, axis=-1)
        far = graph.valid & (np.linalg.norm(graph.points - camera, axis=-1) > HELD_CLEARANCE)
        return changed & far & ~last.held_pixels

    def _succeeded(self, last: _Pending, obs: dict[str, Any], graph: SceneGraph, held: int) -> bool:
        if last.action == Action.PickupObject:
            return held != 0 and held != last.held
        if last.action == Action.PutObject:
            return held == 0 and last.held != 0
        flag = STATE_FLAG.get(last.action)
        if flag is not None and self.perception_name in EXACT_STATE_SOURCES and last.target is not None:
            state = self._state_of(graph, last.target, flag[0])
            if state is not None:
                return state == flag[1]
        if last.rgb is None:
            return True
        changed = np.any(np.abs(np.asarray(obs["rgb"], dtype=np.int16) - last.rgb) > PIXEL_CHANGE, axis=-1).mean()
        if changed >= CHANGED_FRACTION:
            return True
        if self.evidence is None or last.target is None:
            return False
        # a learned source's witnesses when few pixels change (a microwave's light, a faucet): its
        # predicted state, or a toggle from a pose where an interaction of the subgoal succeeded
        verified = any(np.allclose(done_pose, last.pose, atol=1e-3) for _, done_pose in self.last_done.values())
        if verified and last.action in (Action.ToggleObjectOn, Action.ToggleObjectOff):
            return True
        return flag is not None and self._state_of(graph, last.target, flag[0]) == flag[1]

    def _state_of(self, graph: SceneGraph, target: PerceivedObject, flag: str) -> bool | None:
        """The perceived state flag of the object that ``target`` was (the same instance id, else the
        most overlapping mask of its class)."""
        position = self.catalog.attribute_order.index(flag)
        same = [o for o in graph.objects if o.instance_id == target.instance_id and o.class_index == target.class_index]
        if not same:
            overlap = [(int((o.mask & target.mask).sum()), o) for o in graph.of_class(target.class_index)]
            same = [o for n, o in sorted(overlap, key=lambda item: -item[0]) if n > 0][:1]
        return bool(same[0].attributes[position] > 0.5) if same else None

    def _interaction_done(self, last: _Pending, pose) -> None:
        progress = self.progress
        if last.target is not None and last.action == Action.PickupObject:
            self.last_done.pop(last.target.class_index, None)  # the object left: its mask names nothing now
        elif last.target is not None:
            self.last_done[last.target.class_index] = (last.target, last.pose)
        if last.action == Action.PickupObject and self.target is not None:
            self.memory.forget(self.target)
            self.target = None
        if last.action == Action.PutObject and last.aim is not None:
            progress.placed.append(last.aim)
        progress.interaction += 1
        progress.recovery = 0
        progress.avoid_poses = set()
        self._advance_if_done()

    def _interaction_failed(self, last: _Pending) -> None:
        """The next rung of the recovery ladder after ``last`` failed; past the last rung the
        subgoal, and so the program, is given up (``FailureCause.INTERACTION_FAILED``)."""
        progress = self.progress
        progress.recovery += 1
        if progress.recovery > len(RECOVERY_LADDER):
            progress.cause = FailureCause.INTERACTION_FAILED
            progress.done = True
            return
        rung = RECOVERY_LADDER[progress.recovery - 1]
        if rung == Recovery.ANOTHER_VIEW:
            progress.reaim = True
        elif rung == Recovery.ANOTHER_INSTANCE:
            failed = self._remembered(last.target) if last.target is not None else self.target
            for obj in {id(o): o for o in (failed, self.target) if o is not None}.values():
                obj.excluded = True
            self.target = None
        else:
            progress.must_move = True
            progress.avoid_poses.add(self._pose_now)

    def _remembered(self, seen: PerceivedObject) -> Remembered | None:
        """The remembered object a perceived one is (of its class, its centroid in the footprint)."""
        return next(
            (o for o in self.memory.objects if o.class_index == seen.class_index and _inside(seen.centroid, o.bounds)),
            None,
        )

    def _advance_if_done(self) -> None:
        progress = self.progress
        while progress.step < len(self.program) and progress.interaction >= len(
            interactions_of(self.program[progress.step])
        ):
            if interactions_of(self.program[progress.step]) or self._at_goal:
                progress.step += 1
                progress.interaction = 0
                self._at_goal = False
                self.target = None
            else:
                break
        if progress.step >= len(self.program):
            progress.done = True

    # ------------------------------------------------------------------ decisions
    _at_goal = False
    _inspecting = False
    _acted_on: PerceivedObject | None = None
    _pose_now: Pose = Pose(0, 0, 0)
    _path: tuple[tuple[int, int], ...] = ()

    def _decide(self, graph: SceneGraph, pose, held: int) -> tuple[Action, np.ndarray | None, str | None]:
        progress = self.progress
        cell = self.map.pose_cell(pose[0], pose[1])
        self._pose_now = Pose(cell[0], cell[1], int(round(pose[2] / 90.0)) % len(HEADINGS))
        self._acted_on = None
        self._inspecting = False
        self._path = ()
        recovery = (
            RECOVERY_LADDER[min(progress.recovery, len(RECOVERY_LADDER)) - 1].value if progress.recovery else None
        )
        if progress.looks > 0:
            progress.looks -= 1
            return Action.RotateLeft, None, recovery
        if progress.done:
            return Action.Stop, None, recovery
        step = self.program[progress.step]
        interactions = interactions_of(step)
        if progress.interaction < len(interactions):
            action, cls = interactions[progress.interaction]
        else:
            action, cls = None, step.target
        if cls is None:  # a put onto any receptacle in reach (the knife after slicing)
            choice = self._any_receptacle(graph, pose)
            if choice is None:
                progress.cause, progress.done = FailureCause.INTERACTION_FAILED, True
                return Action.Stop, None, recovery
            self._acted_on = choice
            return action, choice.mask, recovery
        self.target_class = cls
        if progress.reaim:
            progress.reaim = False
            return self._reaim(pose), None, recovery
        another = self._another(step)
        if action is not None and not progress.must_move:
            visible = self._visible_instance(graph, cls, pose, another=another and action == Action.PickupObject)
            if visible is not None:
                self._acted_on = visible
                return action, visible.mask, recovery
        nav = self._navigate(graph, cls, pose, another=another)
        if nav is None and progress.must_move:
            progress.must_move = False
            return self._decide(graph, pose, held)
        if nav is None:  # at a pose facing the target
            if action is None:
                self._at_goal = True
                self._advance_if_done()
                return self._decide(graph, pose, held)
            return self._look_for(pose), None, recovery
        return nav[0], nav[1], recovery

    def _another(self, step: ProgramStep) -> bool:
        """Whether the step's object must be another instance than those placed: its own flag, or,
        for a GotoLocation, the flag of the pickup it leads to."""
        following = self.progress.step + 1
        if step.kind == "GotoLocation" and following < len(self.program):
            return self.program[following].another
        return step.another

    def _reaim(self, pose) -> Action:
        """Another view: one pitch step toward the middle of the camera's range."""
        middle = sum(HORIZON_LIMITS) / 2
        return Action.LookUp if pose[3] > middle else Action.LookDown

    def _visible_instance(self, graph: SceneGraph, cls: str, pose, another: bool) -> PerceivedObject | None:
        """The perceived instance of ``cls`` in the frame to act on: within reach of the camera
        (``_distance``), not one already placed when ``another``, not excluded; the one nearest the
        chosen target, else the largest."""
        index = self.index[cls]
        camera = np.array([pose[0], pose[1], EYE_HEIGHT])
        excluded = [o for o in self.memory.objects if o.class_index == index and o.excluded]
        candidates = [
            obj
            for obj in graph.of_class(index)
            if self._distance(obj, camera) <= INTERACTION_DISTANCE - REACH_SLACK
            and not (another and any(np.linalg.norm(obj.centroid - p) < PLACED_RADIUS for p in self.progress.placed))
            and not any(_inside(obj.centroid, o.bounds) for o in excluded)
        ]
        if self.evidence is not None:
            return self._verified_instance(candidates, index, pose)
        if not candidates:
            return None
        if self.target is not None and self.target.class_index == index:
            return min(candidates, key=lambda o: float(np.linalg.norm(o.centroid - self.target.centre)))
        return max(candidates, key=lambda o: o.pixels)

    def _verified_instance(self, candidates: list[PerceivedObject], index: int, pose) -> PerceivedObject | None:
        """A learned source's instance to act on, re-verified where it is approached (CAPEAM's and
        FILM's same-object interactions): the one acted on last, when the agent has not moved since a
        success on its class (the mask that opened the fridge is where the put goes; ``last_done``):
        the candidate most overlapping that mask, else that mask itself; otherwise the candidates of
        a size the class can have (``Evidence.plausible``); for the pickup out of a heating, cooling or
        cleaning receptacle, from the pose of the put, the one overlapping where the object appeared
        (``PutView``), else that mask itself, and from elsewhere the one nearest where it was put;
        else the one nearest the target, else the largest."""
        done = self.last_done.get(index)
        if done is not None and np.allclose(done[1], pose, atol=1e-3):
            overlaps = [(int((o.mask & done[0].mask).sum()), o) for o in candidates]
            best = max(overlaps, key=lambda item: item[0], default=(0, None))
            return best[1] if best[0] > 0 else done[0]
        step = self.program[self.progress.step]
        taking_back = step.kind in TRANSFORMS and step.target == self.classes[index] and bool(self.progress.placed)
        if taking_back and self.put_view is not None and np.allclose(self.put_view.pose, pose, atol=1e-3):
            overlaps = [(int((o.mask & self.put_view.mask).sum()), o) for o in candidates]
            best = max(overlaps, key=lambda item: item[0], default=(0, None))
            if best[0] > 0:
                return best[1]
            if self.put_view.mask.any():
                return replace(
                    self.put_view.receptacle, class_index=index, class_name=self.classes[index], mask=self.put_view.mask
                )
        candidates = [o for o in candidates if self.evidence.plausible(index, o.points)]
        if not candidates:
            return None
        if taking_back:
            put = self.progress.placed[-1]
            return min(candidates, key=lambda o: float(np.linalg.norm(o.centroid - put)))
        if self.target is not None and self.target.class_index == index:
            return min(candidates, key=lambda o: float(np.linalg.norm(o.centroid - self.target.centre)))
        return max(candidates, key=lambda o: o.pixels)

    def _distance(self, obj: PerceivedObject, camera: np.ndarray) -> float:
        """The object's distance from the camera: its nearest point's for exact masks, else a
        percentile of its points' (``EXACT_MASK_SOURCES``)."""
        distances = np.linalg.norm(obj.points - camera, axis=1)
        exact = self.perception_name in EXACT_MASK_SOURCES
        return float(distances.min() if exact else np.percentile(distances, MASK_DISTANCE_PERCENTILE))

    def _any_receptacle(self, graph: SceneGraph, pose) -> PerceivedObject | None:
        held_class = self.program[self.progress.step].target
        camera = np.array([pose[0], pose[1], EYE_HEIGHT])
        fits = [
            o
            for o in graph.objects
            if self.catalog[o.class_name].can_hold(held_class)
            and self._distance(o, camera) <= INTERACTION_DISTANCE - REACH_SLACK
        ]
        return max(fits, key=lambda o: o.pixels, default=None)

    def _choose_target(self, cls: str, another: bool) -> Remembered | None:
        candidates = self.memory.of_class(self.index[cls])
        if another:
            candidates = [
                o
                for o in candidates
                if not any(np.linalg.norm(o.centre - p) < PLACED_RADIUS for p in self.progress.placed)
            ]
        if not candidates:
            return None
        here = self.map.pose_point(self._pose_now.cell)
        return min(
            candidates,
            key=lambda o: (-min(o.sightings, CONFIRMED_SIGHTINGS), float(np.linalg.norm(o.centre[:2] - here))),
        )

    def _navigate(self, graph: SceneGraph, cls: str, pose, another: bool) -> tuple[Action, np.ndarray | None] | None:
        """The next move toward a pose within reach of the target class (None: already at one,
        facing it, the camera framing it); explores when the class is not mapped."""
        free = self.map.pose_free()
        if self.target is None or self.target.excluded or self.target.class_index != self.index[cls]:
            self.target = self._choose_target(cls, another)
        while self.target is not None:
            move = self._approach(self.target, free, pose)
            if move is not False:
                return None if move is None else (move, None)
            self.target.excluded = True
            self.target = self._choose_target(cls, another)
        return self._explore(graph, free, cls, pose)

    def _approach(self, obj: Remembered, free: np.ndarray, pose) -> Action | None | bool:
        """The next move toward a pose within reach of ``obj`` that frames it; None when at one;
        False when none can be reached. With a learned source, the receptacle a heating, cooling or
        cleaning puts into is approached until its centre is in reach, where one is reachable: the
        object put inside lands deeper than the receptacle's nearest point and must be taken back."""
        goals = set()
        if self.evidence is not None and self._transform_receptacle(obj):
            goals = interaction_poses(self.map, obj.centre, free) - self.progress.avoid_poses
            if not plan_path(free, self._pose_now, goals) and self._pose_now not in goals:
                goals = set()
        goals = goals or interaction_poses(self.map, obj.points, free) - self.progress.avoid_poses
        if self._pose_now in goals:
            centre = obj.centre
            forward = float(np.linalg.norm(centre[:2] - np.asarray(pose[:2])))
            wanted = framing_horizon(forward, float(centre[2]))
            if abs(wanted - pose[3]) >= HORIZON_STEP / 2:
                return Action.LookDown if wanted > pose[3] else Action.LookUp
            return None
        path = plan_path(free, self._pose_now, goals)
        if path:
            self._path = path_cells(self._pose_now, path)
        return path[0] if path else False

    def _explore(self, graph: SceneGraph, free: np.ndarray, cls: str, pose) -> tuple[Action, np.ndarray | None]:
        """The next move of the search for ``cls``: toward the best frontier (``rank_frontiers``),
        with a look-around at each one reached; once no frontier is left, open the mapped closed
        receptacles one by one, the prior's likeliest first (EPA's and CAPEAM's objects hidden in
        receptacles); then the target is given up as not found."""
        progress = self.progress
        if progress.frontier is not None and (progress.frontier == self._pose_now.cell or free[progress.frontier] < 0):
            progress.tried_frontiers.add(progress.frontier)
            progress.frontier = None
            if free[self._pose_now.cell] > 0:
                progress.looks = LOOK_AROUND - 1
                return Action.RotateLeft, None
        for _ in range(8):
            if progress.frontier is None:
                ranked = rank_frontiers(
                    self.map,
                    free,
                    self._pose_now,
                    self.index[cls],
                    self.affinity,
                    self.search,
                    frozenset(progress.tried_frontiers),
                )
                if not ranked:
                    break
                progress.frontier = ranked[0]
            goals = {Pose(*progress.frontier, h) for h in range(len(HEADINGS))}
            path = plan_path(free, self._pose_now, goals)
            if path:
                self._path = path_cells(self._pose_now, path)
                return path[0], None
            progress.tried_frontiers.add(progress.frontier)
            progress.frontier = None
        while (container := self._next_container(cls)) is not None:
            move = self._approach(container, free, pose)
            if move is False:
                container.inspected = True
                continue
            if move is not None:
                return move, None
            container.inspected = True
            progress.inspected.append(container.centre)
            seen = [
                o
                for o in graph.of_class(container.class_index)
                if self._distance(o, np.array([pose[0], pose[1], EYE_HEIGHT])) <= INTERACTION_DISTANCE - REACH_SLACK
            ]
            if seen:
                chosen = min(seen, key=lambda o: float(np.linalg.norm(o.centroid - container.centre)))
                self._acted_on, self._inspecting = chosen, True
                return Action.OpenObject, chosen.mask
        mapped = any(o.class_index == self.index[cls] for o in self.memory.objects)
        progress.cause = FailureCause.NAVIGATION_FAILED if mapped else FailureCause.TARGET_NOT_FOUND
        progress.done = True
        return Action.Stop, None

    def _next_container(self, cls: str) -> Remembered | None:
        """The next mapped openable receptacle to look inside for ``cls``: the prior's likeliest
        (its affinity with the target class), else the nearest."""
        here = self.map.pose_point(self._pose_now.cell)
        target = self.index[cls]
        candidates = [
            o
            for o in self.memory.objects
            if self.classes[o.class_index] in OPENABLE
            and not o.inspected
            and not o.excluded
            and not any(np.linalg.norm(o.centre[:2] - p[:2]) < INSPECTED_RADIUS for p in self.progress.inspected)
        ]
        if not candidates:
            return None

        def rank(obj: Remembered) -> tuple[float, float]:
            prior = float(self.affinity[target, obj.class_index]) if self.affinity is not None else 0.0
            return -prior, float(np.linalg.norm(obj.centre[:2] - here))

        return min(candidates, key=rank)

    def _transform_receptacle(self, obj: Remembered) -> bool:
        """Whether ``obj`` is of the receptacle that the next heating, cooling or cleaning step puts
        into, before that step's first interaction (not while it runs: the pose of its put is kept)."""
        step = self.progress.step
        upcoming = self.program[step + 1 : step + 2] if self.progress.interaction == 0 else ()
        steps = (*self.program[step : step + 1], *upcoming) if self.progress.interaction == 0 else ()
        return any(s.kind in TRANSFORMS and self.index[s.receptacle] == obj.class_index for s in steps)

    def _look_for(self, pose) -> Action:
        """At an interaction pose but the instance is not in the frame within reach: another pose
        next time (the current one is avoided), and the camera re-aimed now."""
        self.progress.avoid_poses.add(self._pose_now)
        return self._reaim(pose)

    # ------------------------------------------------------------------ trace
    def _record(self, graph: SceneGraph, action: Action, mask: np.ndarray | None, recovery: str | None) -> None:
        progress = self.progress
        free = self.map.pose_free()
        target = self.target.centre if self.target is not None else None
        self._debug = ModularDebug(
            predicted_action=action.name,
            predicted_class=self.target_class,
            mask=mask,
            spatial_map=self.map.dominant_classes(),
            perceived=graph.class_map if graph.objects else None,
            plan=PlanTrace(
                program=tuple(str(s) for s in self.program),
                position=progress.step,
                target=self.target_class,
                target_point=None if target is None else tuple(float(v) for v in target),
                pose_grid=free.copy(),
                pose=self._pose_now.cell,
                frontier=progress.frontier,
                recovery=recovery,
                cause=progress.cause.value if progress.cause and action == Action.Stop else None,
                path=self._path,
                target_cell=None if target is None else self.map.pose_cell(float(target[0]), float(target[1])),
            ),
        )


def _inside(point: np.ndarray, bounds: np.ndarray, margin: float = 0.05) -> bool:
    return bool(np.all(point >= bounds[0] - margin) and np.all(point <= bounds[1] + margin))
