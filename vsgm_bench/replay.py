"""Rerun replays of episodes: one ``.rrd`` per episode, laid out like the VSGM paper's figure 6.

``EpisodeRecorder`` reads only what the evaluation loop sees: the env's observations and infos,
the actions, and the agent's ``debug_state()``. On the timeline ``step`` (a sequence), step ``t``
holds observation ``t`` (step 0 is the reset) together with the agent's decision on it: the action
it chose, that action's outcome, its interaction mask and its internals (graphs, attention,
spatial map). An episode of ``n`` env steps therefore has ``n + 1`` steps of camera frames.

Entities (every frame is logged on ``step``; ``static`` data once):

* ``camera/rgb`` (JPEG), ``camera/depth`` (metres), ``camera/segmentation`` (class ids, named by
  the static ``AnnotationContext`` at ``/``; the oracle track's observation only), ``camera/mask``
  (the interaction mask: the agent's predicted one, or the action's), ``camera/perceived`` (the
  classes of the instances the agent's perception found, the oracle's or a learned SGG's, when the
  agent provides them: ``AgentDebug.perceived``);
* ``map/room``, ``map/furniture`` (static top-down floor plan), ``map/path`` and ``map/agent``
  (the robot's path and pose; the map's y axis points up, as the floor plan's);
* ``log/actions``, ``log/subgoals`` (text logs), ``language`` (goal and instructions, the current
  one in bold), ``progress/goal_conditions`` and ``progress/subgoals`` (fractions done);
* when the agent provides them: ``agent/graphs/<prior|current|global>`` (graph nodes and edges,
  node radius growing with attention), ``agent/attention/<name>`` (bar charts: figure 6(d)) and
  ``agent/spatial_map`` (class-id image: figure 6(e));
* for the modular agent (its ``ModularDebug.plan``): ``agent/plan/map`` (its own pose grid, free /
  unknown / blocked, with the planned path, its cell, the frontier and the target's cell:
  ``plan_image``) and ``agent/plan/program`` (the subgoal program, the current subgoal in bold, the
  target, the recovery rung and why it gave up: ``program_markdown``).

The default blueprint puts the camera views and the map on top, the agent's graphs and map (only
when it provides them) in the middle, and language, logs and progress at the bottom.
"""

from __future__ import annotations

import colorsys
import contextlib
import re
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from vsgm_bench.agents.base import AgentDebug
from vsgm_bench.core.files import atomic_path
from vsgm_bench.core.net import free_port
from vsgm_bench.envs.actions import Action

if TYPE_CHECKING:
    from vsgm_bench.agents.modular.agent import PlanTrace

APPLICATION_ID = "vsgm-bench"
TIMELINE = "step"
SKILL_TIMELINE = "skill"
"""The skill level's second timeline: skills, where ``step`` counts low-level frames."""
GRAPH_NAMES = ("prior", "current", "global")
"""The VSGM paper's three semantic graphs, in its order."""

GRAPH_COLORS = {"global": (31, 119, 180), "current": (255, 127, 14), "prior": (44, 160, 44)}
"""Figure 6(d)'s bar colours: blue for the global, orange for the current, green for the prior graph."""

BAR_WIDTH = 0.28
"""Width of one attention bar; a node's three bars (one per graph) sit side by side."""

PLAN_COLORS = {
    "free": (205, 205, 205),
    "unknown": (45, 45, 45),
    "blocked": (190, 60, 60),
    "path": (60, 180, 75),
    "frontier": (240, 200, 40),
    "target": (230, 40, 230),
    "agent": (30, 120, 230),
}
"""Colours of ``plan_image``'s cells (later entries drawn over earlier ones)."""

JPEG_QUALITY = 90
MASK_ID = 1
"""Class id of masked pixels in ``camera/mask`` (0 is transparent)."""


def replay_file_name(episode_name: str, repeat_idx: int = 0) -> str:
    """A file name for an episode id and annotation: ``valid_seen/pick_and_place_simple-Tomato-None-Fridge-13/0``
    with ``repeat_idx`` 1 becomes ``valid_seen__pick_and_place_simple-Tomato-None-Fridge-13__0__repeat1.rrd``."""
    return re.sub(r"[^A-Za-z0-9._-]", "_", episode_name.replace("/", "__")) + f"__repeat{repeat_idx}.rrd"


def class_colors(count: int) -> np.ndarray:
    """(count, 3) uint8 colours, well apart: hues stepped by the golden ratio."""
    hues = (np.arange(count) * 0.618033988749895) % 1.0
    return np.array([[round(255 * c) for c in colorsys.hsv_to_rgb(h, 0.65, 0.95)] for h in hues], dtype=np.uint8)


def class_annotations(class_names: list[str]) -> rr.AnnotationContext:
    """Class index -> name and colour, and ``len(class_names)`` for 'none' (no class, empty cell)."""
    colors = class_colors(len(class_names))
    infos = [
        rr.AnnotationInfo(id=i, label=name, color=tuple(int(c) for c in colors[i]))
        for i, name in enumerate(class_names)
    ]
    return rr.AnnotationContext(infos + [rr.AnnotationInfo(id=len(class_names), label="none", color=(0, 0, 0))])


def _progress_view() -> rrb.TimeSeriesView:
    """The goal-condition and subgoal fractions, on a fixed 0-1 axis."""
    return rrb.TimeSeriesView(
        name="Progress", origin="/progress", axis_y=rrb.ScalarAxis(range=(0.0, 1.05), zoom_lock=True)
    )


def _rgb_and_map_views(room_size: tuple[float, float] | None) -> tuple[rrb.Spatial2DView, rrb.Spatial2DView]:
    """The head camera with the action and its mask, and the top-down map framing the room."""
    bounds = None
    if room_size is not None:
        margin = 0.3
        bounds = rrb.VisualBounds2D(x_range=(-margin, room_size[0] + margin), y_range=(-room_size[1] - margin, margin))
    return (
        rrb.Spatial2DView(
            name="RGB, action and interaction mask",
            origin="/camera",
            contents=["/camera/rgb", "/camera/mask", "/camera/action"],
        ),
        rrb.Spatial2DView(name="Top-down map and path", origin="/map", visual_bounds=bounds),
    )


def base_blueprint(
    agent_views: dict[str, Any] | None = None, room_size: tuple[float, float] | None = None
) -> rrb.Blueprint:
    """Figure 6's layout: cameras and map on top (with perception's instances beside the camera when
    ``agent_views`` has ``perceived``), the agent's internals (only the views in ``agent_views``:
    graph names, ``attention``, ``spatial_map``), then language, logs, progress. ``room_size``
    (metres) frames the whole room in the map view."""
    rgb, map_view = _rgb_and_map_views(room_size)
    perceived = (
        [rrb.Spatial2DView(name="Perceived instances", origin="/camera", contents="/camera/perceived")]
        if agent_views and agent_views.get("perceived")
        else []
    )
    cameras = rrb.Horizontal(
        rgb,
        *perceived,
        rrb.Spatial2DView(name="Depth", origin="/camera", contents="/camera/depth"),
        rrb.Spatial2DView(name="Segmentation", origin="/camera", contents="/camera/segmentation"),
        map_view,
    )
    text = rrb.Horizontal(
        rrb.TextDocumentView(name="Language", origin="/language"),
        rrb.TextLogView(name="Actions and subgoals", origin="/log"),
        _progress_view(),
        column_shares=[2, 2, 1.5],
    )
    rows: list[rrb.Container] = [cameras]
    internals = []
    for name in GRAPH_NAMES:
        if name in (agent_views or {}):
            internals.append(rrb.GraphView(name=f"Semantic {name} graph", origin=f"/agent/graphs/{name}"))
    if agent_views and agent_views.get("attention"):
        internals.append(rrb.BarChartView(name="Attention per node", origin="/agent/attention"))
    if agent_views and agent_views.get("spatial_map"):
        internals.append(rrb.Spatial2DView(name="Spatial semantic map", origin="/agent/spatial_map"))
    if agent_views and agent_views.get("plan"):
        internals.append(rrb.Spatial2DView(name="Agent's map and path", origin="/agent/plan/map"))
        internals.append(rrb.TextDocumentView(name="Program", origin="/agent/plan/program"))
    if internals:
        rows.append(rrb.Horizontal(*internals))
    rows.append(text)
    shares = [4, 3.5, 3.5] if internals else [4, 3.4]
    return rrb.Blueprint(
        rrb.Vertical(*rows, row_shares=shares),
        rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
        collapse_panels=True,
    )


def _agent_views(debug: AgentDebug) -> dict[str, Any]:
    views: dict[str, Any] = {name: True for name in debug.graphs if name in GRAPH_NAMES}
    views["attention"] = any(g.attention is not None for g in debug.graphs.values())
    views["spatial_map"] = debug.spatial_map is not None
    views["perceived"] = debug.perceived is not None
    views["plan"] = getattr(debug, "plan", None) is not None
    return views


def plan_image(plan: PlanTrace) -> np.ndarray:
    """(n, n, 3) uint8 of the modular agent's pose grid (row i, column j of ``PlanTrace.pose_grid``):
    free, unknown and blocked cells, then its planned path, the frontier it explores toward, the
    target's cell and its own cell (``PLAN_COLORS``; a cell off the grid is not drawn)."""
    grid = np.asarray(plan.pose_grid)
    image = np.empty((*grid.shape, 3), dtype=np.uint8)
    image[grid > 0], image[grid == 0], image[grid < 0] = (
        PLAN_COLORS["free"],
        PLAN_COLORS["unknown"],
        PLAN_COLORS["blocked"],
    )
    marks = [("path", cell) for cell in plan.path]
    marks += [("frontier", plan.frontier), ("target", plan.target_cell), ("agent", plan.pose)]
    for name, cell in marks:
        if cell is not None and 0 <= cell[0] < grid.shape[0] and 0 <= cell[1] < grid.shape[1]:
            image[cell] = PLAN_COLORS[name]
    return image


def program_markdown(plan: PlanTrace) -> str:
    """The modular agent's program, its current subgoal in bold, then its target, recovery rung and cause."""
    lines = _numbered(plan.program, plan.position)
    details = (("Target", plan.target), ("Recovery", plan.recovery), ("Gave up", plan.cause))
    lines += ["", *(f"**{label}:** {value}" for label, value in details if value is not None)]
    return "\n".join(lines) + "\n"


class EpisodeRecorder:
    """Writes one episode to ``path`` as a Rerun recording (see the module docstring for what is
    logged where). Use as a context manager, or call ``close()``: closing writes the file's footer.

    The recording goes to a temp file (``vsgm_bench.core.files.atomic_path``) that ``close()`` renames
    to ``path``: a file of that name is always a whole recording. A ``with`` block that raises
    removes the temp file; a writer killed outright leaves it (``files.temp_pattern`` finds it).

    Args:
        path: the ``.rrd`` file to write (its folder must exist).
        episode_name: the recording's id and name in the viewer.
        class_names: class index -> name of the env's ``instance_class`` table
            (default: ``vsgm_bench.envs.scene_builder.instance_class_names()``).
        track: the run's track (``agents.base.Track``), named in the recording's name and logged
            static as ``track``; None for a recording outside a run.
    """

    def __init__(
        self, path: str | Path, episode_name: str, class_names: list[str] | None = None, track: str | None = None
    ):
        if class_names is None:
            from vsgm_bench.envs.scene_builder import instance_class_names

            class_names = instance_class_names()
        self.path = Path(path)
        self.class_names = list(class_names)
        self.none_class = len(self.class_names)
        self.class_dtype = np.uint8 if self.none_class < 256 else np.uint16
        self.step = 0
        self.path_points: list[tuple[float, float]] = []
        self.subgoal_index: int | None = None
        self.subgoal = ""
        """The subgoal the agent is on at the current step (the info's after the last observation)."""
        self.blueprint_sent = False
        self.image_width = 0
        self.room_size: tuple[float, float] | None = None
        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=episode_name)
        self.rec.set_log_time_enabled(False)
        self._file = contextlib.ExitStack()
        self.rec.save(self._file.enter_context(atomic_path(self.path)))
        self.rec.send_recording_name(episode_name if track is None else f"{episode_name} ({track} track)")
        if track is not None:
            self.rec.log("track", rr.TextDocument(f"{track} track"), static=True)
        self._log_static()

    def __enter__(self) -> EpisodeRecorder:
        return self

    def __exit__(self, *exc) -> None:
        if exc[0] is None:
            self.close()
        else:
            self.rec.disconnect()
            self._file.__exit__(*exc)

    # ------------------------------------------------------------------ the evaluation loop's calls
    def log_reset(self, obs: dict[str, Any], info: dict[str, Any]) -> None:
        """Step 0: the first observation, the floor plan and the language."""
        self._log_floor_plan(int(info["floor_plan"]))
        self._set_step(0)
        self._log_observation(obs, info)

    def log_step(
        self, obs: dict[str, Any], action: dict[str, Any], info: dict[str, Any], debug: AgentDebug | None = None
    ) -> None:
        """One env step: the decision on the current observation (``action``, its outcome in
        ``info`` and the agent's ``debug``), then the next observation on the next step."""
        self._log_decision(action, info, debug or AgentDebug())
        self._set_step(self.step + 1)
        self._log_observation(obs, info)

    def log_stop(self, debug: AgentDebug | None = None) -> None:
        """The agent chose Stop on the current observation: no env step follows."""
        self._log_decision({"action": int(Action.Stop), "mask": None}, None, debug or AgentDebug())

    def close(self) -> None:
        """Finishes the file (footer included); the recording can be read back from then on."""
        if not self.blueprint_sent:
            self._send_blueprint({})
        self.rec.disconnect()
        self._file.close()

    # ------------------------------------------------------------------ what is logged
    def _set_step(self, step: int) -> None:
        self.step = step
        self.rec.set_time(TIMELINE, sequence=step)

    def _send_blueprint(self, agent_views: dict[str, Any]) -> None:
        self.rec.send_blueprint(base_blueprint(agent_views, self.room_size), make_active=True, make_default=True)
        self.blueprint_sent = True

    def _log_static(self) -> None:
        self.rec.log("/", class_annotations(self.class_names), static=True)
        self.rec.log(
            "camera/mask",
            rr.AnnotationContext(
                [
                    rr.AnnotationInfo(id=0, label="", color=(0, 0, 0, 0)),
                    rr.AnnotationInfo(id=MASK_ID, label="interaction mask", color=(255, 0, 255, 150)),
                ]
            ),
            static=True,
        )
        self.rec.log(
            "progress/goal_conditions",
            rr.SeriesLines(names="goal conditions (s/ts)", colors=(31, 119, 180)),
            static=True,
        )
        self.rec.log("progress/subgoals", rr.SeriesLines(names="subgoals done", colors=(255, 127, 14)), static=True)

    def _log_floor_plan(self, number: int) -> None:
        """The floor plan's room and furniture footprints, static (a recording holds one episode)."""
        from vsgm_bench.envs.floor_plans import load_floor_plan

        layout = load_floor_plan(number)
        width, depth = self.room_size = layout.size
        self.rec.log(
            "map/room",
            rr.Boxes2D(
                mins=[(0.0, -depth)], sizes=[(width, depth)], colors=(110, 110, 110), radii=rr.Radius.ui_points(1.5)
            ),
            static=True,
        )
        boxes = np.array([item.footprint() for item in layout.furniture])
        index = {name: i for i, name in enumerate(self.class_names)}
        self.rec.log(
            "map/furniture",
            rr.Boxes2D(
                mins=np.stack([boxes[:, 0, 0], -boxes[:, 1, 1]], axis=1),
                sizes=boxes[:, 1] - boxes[:, 0],
                class_ids=[index.get(item.cls, self.none_class) for item in layout.furniture],
                labels=["" if item.host else item.cls for item in layout.furniture],
                show_labels=True,
                radii=rr.Radius.ui_points(1.0),
            ),
            static=True,
        )

    def _log_observation(self, obs: dict[str, Any], info: dict[str, Any]) -> None:
        self._log_frame(obs, info)
        self._log_subgoal(obs, info)

    def _log_frame(self, obs: dict[str, Any], info: dict[str, Any]) -> None:
        """The cameras, the robot's pose and the goal conditions (a text view's observation has no camera)."""
        if "rgb" in obs:
            self.image_width = obs["rgb"].shape[1]
            self.rec.log("camera/rgb", rr.Image(obs["rgb"]).compress(jpeg_quality=JPEG_QUALITY))
        if "depth" in obs:
            self.rec.log("camera/depth", rr.DepthImage(obs["depth"], meter=1.0, depth_range=(0.0, 5.0)))
        if "segmentation" in obs:
            self.rec.log("camera/segmentation", rr.SegmentationImage(self._class_image(obs)))
        if "agent_pose" in obs:
            self._log_pose(np.asarray(obs["agent_pose"], dtype=float))
        self._log_goal_conditions(info)

    def _log_goal_conditions(self, info: dict[str, Any]) -> None:
        s, ts = info["goal_conditions"]
        self.rec.log("progress/goal_conditions", rr.Scalars(s / ts if ts else 1.0))

    def _log_subgoal(self, obs: dict[str, Any], info: dict[str, Any]) -> None:
        """The subgoal progress, and the language with the current instruction when it changes."""
        instructions = list(obs.get("instructions", ()))
        index = int(info["subgoal_index"])
        self.subgoal = info["subgoal"]
        self.rec.log("progress/subgoals", rr.Scalars(min(index, len(instructions)) / max(len(instructions), 1)))
        if index != self.subgoal_index:
            self.subgoal_index = index
            self.rec.log(
                "language",
                rr.TextDocument(
                    _language_markdown(obs.get("goal", ""), instructions, index), media_type=rr.MediaType.MARKDOWN
                ),
            )
            text = (
                f"subgoal {index + 1}/{len(instructions)}: {info['subgoal']}"
                if index < len(instructions)
                else "all subgoals done"
            )
            self.rec.log("log/subgoals", rr.TextLog(text, level=rr.TextLogLevel.INFO))

    def _class_image(self, obs: dict[str, Any]) -> np.ndarray:
        """Instance ids -> class indices (``none_class`` where the instance has no class)."""
        return self._class_ids(np.asarray(obs["instance_class"])[np.asarray(obs["segmentation"])])

    def _log_pose(self, pose: np.ndarray) -> None:
        x, y, heading = pose[0], -pose[1], np.radians(pose[2])
        if not self.path_points:
            self.rec.log(
                "map/start",
                rr.Points2D(
                    [(x, y)], colors=(40, 200, 80), radii=rr.Radius.ui_points(5.0), labels=["start"], show_labels=True
                ),
                static=True,
            )
        if not self.path_points or self.path_points[-1] != (x, y):
            self.path_points.append((x, y))
        self.rec.log(
            "map/path", rr.LineStrips2D([self.path_points], colors=(220, 30, 30), radii=rr.Radius.ui_points(2.0))
        )
        self.rec.log(
            "map/agent",
            rr.Arrows2D(
                origins=[(x, y)],
                vectors=[(0.4 * np.cos(heading), -0.4 * np.sin(heading))],
                colors=(220, 30, 30),
                radii=rr.Radius.ui_points(3.0),
            ),
        )

    def _log_decision(self, action: dict[str, Any], info: dict[str, Any] | None, debug: AgentDebug) -> None:
        if not self.blueprint_sent:
            self._send_blueprint(_agent_views(debug))
        act = Action(int(action["action"]))
        text = act.name
        if debug.predicted_class:
            text += f" {debug.predicted_class}"
        level = rr.TextLogLevel.INFO
        if info is not None and info["last_action_success"]:
            text += f": ok{' -> ' + info['target'] if info.get('target') else ''}"
        elif info is not None:
            text += f": failed ({info['error']})"
            level = rr.TextLogLevel.WARN
        self.rec.log("log/actions", rr.TextLog(f"[{self.subgoal}] {text}", level=level))
        self.rec.log(
            "camera/action",
            rr.Points2D(
                [(self.image_width / 2, 14.0)],
                radii=0.0,
                labels=[text.split(":")[0]],
                show_labels=True,
                colors=(255, 255, 255),
            ),
        )
        mask = debug.mask
        if mask is None and act.interactive:
            mask = action.get("mask")
        if mask is None:
            self.rec.log("camera/mask", rr.Clear(recursive=False))
        else:
            self.rec.log("camera/mask", rr.SegmentationImage(np.asarray(mask, dtype=np.uint8) * MASK_ID, opacity=0.6))
        self._log_debug(debug)

    def _log_debug(self, debug: AgentDebug) -> None:
        if debug.perceived is not None:
            self.rec.log("camera/perceived", rr.SegmentationImage(self._class_ids(debug.perceived)))
        for name, graph in debug.graphs.items():
            labels = list(graph.labels)
            attention = graph.attention
            weights = np.asarray(attention, dtype=float) if attention is not None else np.zeros(len(labels))
            peak = weights.max() if weights.size and weights.max() > 0 else 1.0
            ids = [str(i) for i in range(len(labels))]
            self.rec.log(
                f"agent/graphs/{name}",
                rr.GraphNodes(
                    ids,
                    labels=labels,
                    radii=8.0 + 22.0 * weights / peak,
                    colors=GRAPH_COLORS.get(name, (128, 128, 128)),
                ),
                rr.GraphEdges([(str(a), str(b)) for a, b in graph.edges], graph_type="directed"),
            )
            if attention is not None:
                # Grouped bars as in figure 6(d): node k's bars of the three graphs side by side around x = k.
                offset = BAR_WIDTH * (GRAPH_NAMES.index(name) - 1) if name in GRAPH_NAMES else 0.0
                self.rec.log(
                    f"agent/attention/{name}",
                    rr.BarChart(
                        weights,
                        abscissa=np.arange(len(weights)) + offset,
                        widths=np.full(len(weights), BAR_WIDTH),
                        color=GRAPH_COLORS.get(name, (128, 128, 128)),
                    ),
                )
        if debug.spatial_map is not None:
            self.rec.log("agent/spatial_map", rr.SegmentationImage(self._class_ids(debug.spatial_map)))
        plan = getattr(debug, "plan", None)
        if plan is not None:
            self.rec.log("agent/plan/map", rr.Image(plan_image(plan)))
            program = rr.TextDocument(program_markdown(plan), media_type=rr.MediaType.MARKDOWN)
            self.rec.log("agent/plan/program", program)

    def _class_ids(self, classes: np.ndarray) -> np.ndarray:
        """Class indices as a segmentation image of the recording's classes (-1: ``none_class``)."""
        classes = np.asarray(classes)
        return np.where(classes < 0, self.none_class, classes).astype(self.class_dtype)


def skill_blueprint(chat: bool, room_size: tuple[float, float] | None = None) -> rrb.Blueprint:
    """The skill level's layout: the head camera and the map on top; the skill list (and, for an
    agent that talks to a language model, its last exchange) in the middle; the instruction, the
    log of skills, feedback and low-level actions, and the progress at the bottom."""
    cameras = rrb.Horizontal(*_rgb_and_map_views(room_size))
    middle = [rrb.TextDocumentView(name="Skills (the chosen one in bold)", origin="/skills")]
    if chat:
        middle.append(rrb.TextDocumentView(name="Language model: last prompt and reply", origin="/agent/chat"))
    text = rrb.Horizontal(
        rrb.TextDocumentView(name="Instruction", origin="/language"),
        rrb.TextLogView(name="Skills, feedback and actions", origin="/log"),
        _progress_view(),
        column_shares=[1.5, 2.5, 1.5],
    )
    return rrb.Blueprint(
        rrb.Vertical(cameras, rrb.Horizontal(*middle), text, row_shares=[4, 3, 3]),
        rrb.TimePanel(timeline=SKILL_TIMELINE, state="collapsed"),
        collapse_panels=True,
    )


class SkillEpisodeRecorder(EpisodeRecorder):
    """One skill-level episode (``tasks.skills``; or one of ALFWorld's text view, whose commands
    stand for skills) as a Rerun recording: ``EpisodeRecorder``'s camera, map and progress for
    every low-level frame the skills executed, and the skill level's own entities:

    * ``skills``: the episode's skill list with its ids, the chosen skill in bold (in the text
      view: the admissible commands of each step, the chosen one in bold);
    * ``log/skills``: each chosen skill and EB's feedback on it (a warning when it failed);
      ``log/actions`` holds the low-level actions, each tagged with its skill;
    * ``agent/chat``: the agent's last exchange with a language model (``AgentDebug.chat``);
    * ``language``: the instruction the agent was given (in the text view with the text observation).

    Timelines: ``step`` counts low-level frames (0 is the reset), ``skill`` counts skills (skill
    ``k``'s choice, its low-level frames and its feedback are at ``skill = k``).
    """

    def __init__(self, path: str | Path, episode_name: str, class_names: list[str] | None = None):
        super().__init__(path, episode_name, class_names)
        self.goal = ""
        self.skill_number = 0

    def log_reset(self, obs: dict[str, Any], info: dict[str, Any]) -> None:
        """The skill env's first observation: the frame, the instruction and the skill list."""
        self.goal = obs["goal"]
        self.rec.set_time(SKILL_TIMELINE, sequence=0)
        super().log_reset(obs, info)
        self._log_text(obs)
        self._log_skill_list(obs, None)

    def log_choice(self, obs: dict[str, Any], action: int | str | None, debug: AgentDebug) -> None:
        """The agent's decision on ``obs``: skill id ``action`` (a text command in the text view;
        None: it has no skill left)."""
        if not self.blueprint_sent:
            self._send_blueprint({"chat": debug.chat is not None})
        if action is None:
            self.subgoal = "no skill left"
        else:
            self.subgoal = action if isinstance(action, str) else obs["skills"][action]
        self._log_skill_list(obs, self.subgoal if action is not None else None)
        self.rec.log(
            "log/skills",
            rr.TextLog(f"skill {self.skill_number + 1}: {self.subgoal}", level=rr.TextLogLevel.INFO),
        )
        if debug.chat is not None:
            self.rec.log("agent/chat", rr.TextDocument(_chat_markdown(debug.chat), media_type=rr.MediaType.MARKDOWN))

    def log_low_level_step(self, obs: dict[str, Any], command: dict[str, Any], info: dict[str, Any]) -> None:
        """One low-level action of the skill being run (``SkillExecutor.observer``)."""
        self.log_step(obs, command, info)

    def log_feedback(self, obs: dict[str, Any], info: dict[str, Any]) -> None:
        """The skill env's observation and step info after the skill: EB's feedback (and the text
        view's new text); the next skill's time starts."""
        level = rr.TextLogLevel.INFO if info["last_skill_success"] else rr.TextLogLevel.WARN
        self.rec.log("log/skills", rr.TextLog(info["feedback"], level=level))
        if "text" in obs:
            self._log_text(obs)
        self._log_goal_conditions(info)
        self.skill_number += 1
        self.rec.set_time(SKILL_TIMELINE, sequence=self.skill_number)

    def _send_blueprint(self, agent_views: dict[str, Any]) -> None:
        """The skill level's layout (``skill_blueprint``), with the language-model view when
        ``agent_views["chat"]``."""
        self.rec.send_blueprint(
            skill_blueprint(bool(agent_views.get("chat")), self.room_size), make_active=True, make_default=True
        )
        self.blueprint_sent = True

    def _log_observation(self, obs: dict[str, Any], info: dict[str, Any]) -> None:
        self._log_frame(obs, info)

    def _log_skill_list(self, obs: dict[str, Any], chosen: str | None) -> None:
        listed = obs["skills"] if "skills" in obs else obs["admissible_commands"]
        lines = [f"{k}. **→ {text}**" if text == chosen else f"{k}. {text}" for k, text in enumerate(listed)]
        self.rec.log("skills", rr.TextDocument("\n".join(lines) + "\n", media_type=rr.MediaType.MARKDOWN))

    def _log_text(self, obs: dict[str, Any]) -> None:
        text = f"**Instruction:** {self.goal}\n"
        if "text" in obs:
            text += f"\n```\n{obs['text']}\n```\n"
        self.rec.log("language", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN))


def _chat_markdown(chat: Any) -> str:
    """The last user message of a ``ChatExchange`` and the model's reply (or its error)."""
    exchange = asdict(chat)
    prompt = next((m for m in reversed(exchange["messages"]) if m.get("role") == "user"), {})
    content = prompt.get("content", "")
    if not isinstance(content, str):
        content = "\n".join(part.get("text", "") for part in content if isinstance(part, dict))
    reply = exchange.get("reply") or f"(no reply: {exchange.get('error')})"
    return f"**Prompt (last user message)**\n\n```\n{content}\n```\n\n**Reply**\n\n```\n{reply}\n```\n"


def _numbered(items: Sequence[str], current: int | None) -> list[str]:
    """Markdown list lines of ``items``, the ``current`` one in bold with an arrow."""
    return [f"{k + 1}. **→ {item}**" if k == current else f"{k + 1}. {item}" for k, item in enumerate(items)]


def _language_markdown(goal: str, instructions: list[str], current: int) -> str:
    return "\n".join([f"**Goal:** {goal}", "", *_numbered(instructions, current)]) + "\n"


def recording_error(path: Path) -> str | None:
    """Why ``path`` is not a readable episode recording, or None."""
    from rerun.chunk import RrdReader

    if path.suffix != ".rrd":
        return f"{path} is not a Rerun recording (.rrd)"
    if not path.is_file():
        return f"{path} does not exist"
    try:
        if not RrdReader(path).recordings():
            return f"{path} holds no recording"
    except (RuntimeError, ValueError) as err:
        return f"{path} is not a readable Rerun recording: {str(err).splitlines()[0]}"
    return None


def rerun_binary() -> str:
    """The viewer binary itself, not the ``rerun`` Python wrapper around it: stopping the wrapper
    would leave the viewer running."""
    import rerun_cli

    return str(Path(rerun_cli.__file__).with_name("rerun"))


def viewer_command(recording: Path, bind: str = "127.0.0.1", web: bool = False) -> list[str]:
    """The viewer on ``recording``; its servers (gRPC, and the web viewer with ``web``) listen on ``bind``."""
    return [rerun_binary(), str(recording), "--bind", bind] + (["--web-viewer"] if web else [])


def screenshot(
    recording: Path,
    png: Path,
    window_size: tuple[int, int] = (1600, 900),
    step: int | None = None,
    bind: str = "127.0.0.1",
    timeout: float = 120.0,
) -> Path:
    """Renders the viewer headless on ``recording`` at ``step`` (default: the last) into ``png``.

    ``rerun --headless --screenshot-to`` shoots ten frames after start-up, loaded or not (on a busy
    CPU the views are often still empty), and always at the last step. So the headless viewer is
    started as a server on ``bind`` instead and driven through rerun's ``ViewerClient``: wait until
    the file is loaded, pause at ``step``, and keep the first screenshot that a second one equals
    (the views still fetching chunks change from frame to frame)."""
    import os
    import subprocess
    import time

    from rerun.experimental import ViewerClient

    port = free_port(bind)
    command = [
        rerun_binary(),
        "--headless",
        "--bind",
        bind,
        "--port",
        str(port),
        "--window-size",
        f"{window_size[0]}x{window_size[1]}",
        str(recording),
    ]
    # RUST_LOG=error: the viewer would show its warnings (software rasterizer) as toasts over the views.
    viewer = subprocess.Popen(
        command, env={**os.environ, "RUST_LOG": "error"}, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    deadline = time.monotonic() + timeout
    try:
        client, state = None, None
        while True:
            if viewer.poll() is not None:
                lines = viewer.stderr.read().strip().splitlines()
                raise RuntimeError(
                    f"the headless viewer exited ({viewer.returncode}): {lines[-1] if lines else 'no output'}"
                )
            if time.monotonic() > deadline:
                raise RuntimeError(f"the headless viewer did not load {recording} in {timeout:.0f} s")
            try:
                client = client or ViewerClient.connect(f"rerun+http://{bind}:{port}/proxy")
                state = client.get_state()
            except ConnectionError:  # its server is not up yet
                state = None
            if state is not None and state.recordings and not state.loading:
                break
            time.sleep(0.2)
        timeline = next(t for t in state.recordings[0].timelines if t.name == TIMELINE)
        client.set_time(
            TIMELINE, sequence=timeline.end if step is None else min(step, timeline.end), play_state="paused"
        )
        previous = None
        while (image := client.take_screenshot()) != previous:
            if time.monotonic() > deadline:
                raise RuntimeError(f"the headless viewer did not settle on {recording} in {timeout:.0f} s")
            previous = image
            time.sleep(0.5)
        png.write_bytes(image)
    finally:
        viewer.terminate()
        try:
            viewer.wait(10)
        except subprocess.TimeoutExpired:
            viewer.kill()
            viewer.wait()
    return png
