"""The benchmark's board (``vsgm-bench leaderboard``): every row an agent in a track and level, on
the four lists, from committed run folders.

A board is read from one or more run collections, each laid out as ``vsgm-bench results`` reads
them (``RUNS/<row>-s<seed>/<split>/results.json``, one training run per ``<row>-s<seed>``), with an
optional ``RUNS/board.json`` that says, per row, what it was trained on and what else a reader must
know (``{"<row>": {"training": "...", "note": "...", "frames": N, "hours": H}}``). A row's cells are
``results.summarise_split``'s: the metric pooled over its seeds with the hierarchical bootstrap's
95% interval (seeds resampled, then listed episodes with all their annotations); skill- and
text-level rows are scored in ALFRED's terms (``results.alfred_view``: PLW from the episode's
low-level expert length). Its manifest columns come from its results.json files' ``manifest``
(list SHA-256, package version; files written before manifests say so) and the checkpoint SHA-256
from the manifest or, before manifests, the ``config`` (``results.SplitRuns.checkpoints``). Its costs
(``TrainingCost``, ``EvaluationCost``) come from each seed's training ``history.json`` (else the
board.json's ``frames`` and ``hours``) and from its results.json files' ``timing``.
The board renders as markdown (``board_markdown``), a per-type page (``per_type_markdown``), a plot
(``plot_board``) and a static web page with a table sortable by any column (``write_html``).
"""

from __future__ import annotations

import html
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vsgm_bench.agents.base import ActionLevel, Track
from vsgm_bench.results import (
    SPLITS_SHOWN,
    SplitRuns,
    interval_cell,
    load_runs,
    row_title,
    save_percent_bars,
    scope_title,
    summarise_runs,
)

BOARD_FILE = "board.json"
"""A run collection's notes on its rows: what each was trained on."""
NO_MANIFEST = "before manifests"
"""The manifest cells of a row whose results.json files predate the manifest."""
METRICS = (("sr", "Task SR"), ("gc", "GC"), ("plw_sr", "PLW SR"))
"""The cells of each split: ALFRED's task success, goal-condition success and path-length-weighted SR."""
NOT_RECORDED = "not recorded"
"""A cost cell whose data no file of the row holds."""
NOT_TRAINED = "none"
"""The training cells of a row without a checkpoint or a training history: nothing was trained."""
COSTS = ("training frames per seed", "training hours per seed", "evaluation minutes")
"""The cost columns, after "trained on"."""


@dataclass(frozen=True)
class TrainingCost:
    """What training one seed of a row cost: the frames its epochs went through (every epoch's,
    each annotation's sample counted) and its training hours, the mean over the seeds that
    recorded them; None where nothing recorded it."""

    frames: float | None = None
    hours: float | None = None
    trained: bool = True
    """False for a row whose every run says it evaluated no checkpoint and that has no history nor
    board.json costs (an agent that learned nothing: the expert, the random agents)."""

    @classmethod
    def of_row(cls, root: Path, row: str, seeds: list[int], notes: dict[str, Any], trained: bool) -> TrainingCost:
        """From the seeds' ``<row>-s<seed>/history.json`` (``agents.trainer.HISTORY_FILE``), else the
        row's board.json ``frames`` and ``hours``; ``trained``: False when every run of the row says it
        evaluated no checkpoint (a file that does not say counts as trained)."""
        from vsgm_bench.agents.trainer import HISTORY_FILE

        histories = [root / f"{row}-s{seed}" / HISTORY_FILE for seed in seeds]
        read = [json.loads(path.read_text()) for path in histories if path.is_file()]
        if read:
            frames = [_history_frames(history) for history in read]
            hours = [sum(epoch["seconds"] for epoch in history) / 3600 for history in read]
            counted = [n for n in frames if n is not None]
            return cls(float(np.mean(counted)) if counted else None, float(np.mean(hours)))
        return cls(notes.get("frames"), notes.get("hours"), trained or "frames" in notes or "hours" in notes)

    def cells(self) -> list[str]:
        if not self.trained:
            return [NOT_TRAINED, NOT_TRAINED]
        frames = NOT_RECORDED if self.frames is None else f"{self.frames:,.0f}"
        return [frames, NOT_RECORDED if self.hours is None else f"{self.hours:.2f}"]


def _history_frames(history: list[dict[str, Any]]) -> float | None:
    """A training's frames, its epochs' summed: each entry's ``frames``, or, in histories written
    before it was recorded, the inverse of ``seconds_per_1k_frames`` (1000 · seconds / frames); None
    when an epoch records neither (``skill-bc`` trains on skill steps, not frames)."""
    frames = 0.0
    for epoch in history:
        if "frames" in epoch:
            frames += epoch["frames"]
        elif "seconds_per_1k_frames" in epoch:
            frames += round(1000 * epoch["seconds"] / epoch["seconds_per_1k_frames"])
        else:
            return None
    return frames


@dataclass(frozen=True)
class EvaluationCost:
    """The wall-clock minutes a row's ``vsgm-bench run`` commands spent evaluating, over all its
    seeds and lists (results.json's ``timing``, ``runner.RunTiming``)."""

    minutes: float | None
    """None when no file of the row recorded it (files written before ``timing``)."""
    complete: bool
    """Every file recorded its whole run (none predates ``timing``, none resumed an earlier run)."""
    workers: tuple[int, ...] = ()
    """The worker counts the timed runs used."""

    @classmethod
    def of_row(cls, runs: dict[str, SplitRuns]) -> EvaluationCost:
        """From the row's runs of every split and seed."""
        files = [
            (split.timings.get(seed), len(split.episodes[seed])) for split in runs.values() for seed in split.episodes
        ]
        timed = [(timing, rows) for timing, rows in files if timing is not None]
        if not timed:
            return cls(None, False)
        complete = len(timed) == len(files) and all(timing.evaluations == rows for timing, rows in timed)
        workers = tuple(sorted({timing.workers for timing, _ in timed}))
        return cls(sum(timing.seconds for timing, _ in timed) / 60, complete, workers)

    def cell(self) -> str:
        """The minutes; "at least" when some run's time is missing, its workers when not one."""
        if self.minutes is None:
            return NOT_RECORDED
        workers = "" if self.workers == (1,) else f" ({', '.join(map(str, self.workers))} workers)"
        return ("" if self.complete else "at least ") + f"{self.minutes:.1f}" + workers


@dataclass(frozen=True)
class BoardRow:
    """One row: a training configuration of one collection, all its seeds, every split it ran."""

    key: str
    """``<collection>/<row>``: unique over the board."""
    title: str
    track: str
    level: str
    splits: dict[str, dict]
    """split -> ``summarise_split``'s summary."""
    versions: tuple[str, ...]
    checkpoints: tuple[str, ...]
    """The SHA-256 of each seed's checkpoint (none for an agent without one)."""
    lists: dict[str, str] = field(default_factory=dict)
    """split -> the SHA-256 of the episode list its results were measured on."""
    training: dict[str, Any] = field(default_factory=dict)
    """The collection's ``board.json`` entry: what the row was trained on, a note, frames, hours."""
    training_cost: TrainingCost = TrainingCost()
    evaluation_cost: EvaluationCost = EvaluationCost(None, False)

    @property
    def costs(self) -> list[str]:
        """The ``COSTS`` cells."""
        return [*self.training_cost.cells(), self.evaluation_cost.cell()]

    @property
    def seeds(self) -> int:
        """The most seeds any of its splits has."""
        return max((len(stats["seeds"]) for stats in self.splits.values()), default=0)

    @property
    def evaluations(self) -> str:
        """Listed episodes and evaluations per seed of each split it ran: "valid_seen 46 x 3", and
        its error rows over all seeds when there are any (counted as failures in its cells); "-" for
        a row not run."""
        counts = []
        for split, stats in self.splits.items():
            per_seed = stats["evaluations"] // len(stats["seeds"])
            annotations = per_seed / stats["episodes"]
            errors = f" ({stats['errors']} errors)" if stats.get("errors") else ""
            counts.append(f"{split} {stats['episodes']}" + (f" x {annotations:g}" if annotations != 1 else "") + errors)
        return ", ".join(counts) or "-"

    @property
    def scope(self) -> str:
        return scope_title(sorted({t for split in self.splits.values() for t in split["task_types"]})) or "-"


def load_board(collections: list[Path], resamples: int = 2000) -> list[BoardRow]:
    """The rows of every collection, in each collection's order (``results.summarise``'s), then
    the rows its board.json names that have no runs (every cell "not run", the entry's ``note``
    saying why; its ``track`` and ``level``, oracle and low when it names none)."""
    rows = []
    for root in collections:
        notes = json.loads((root / BOARD_FILE).read_text()) if (root / BOARD_FILE).is_file() else {}
        runs = load_runs(root)
        for row, by_split in summarise_runs(runs, resamples).items():
            manifests = {split: list(seeds.manifests.values()) for split, seeds in runs[row].items()}
            every = [m for ms in manifests.values() for m in ms]
            tracks = {s["track"] for s in by_split.values()}
            stated = [c for split in runs[row].values() for c in split.checkpoints.values()]
            checkpoints = tuple(sorted({c for c in stated if c}))
            unstated = len(stated) < sum(len(split.episodes) for split in runs[row].values())
            seeds = sorted({seed for split in runs[row].values() for seed in split.episodes})
            entry = notes.get(row, {})
            rows.append(
                BoardRow(
                    key=f"{root.parent.name}/{row}",
                    title=row_title(row, by_split),
                    track=", ".join(sorted(tracks)),
                    level=", ".join(sorted({m.get("level", "low") for m in every})) or "low",
                    splits=by_split,
                    versions=tuple(sorted({m["version"] for m in every if "version" in m})),
                    checkpoints=checkpoints,
                    lists={s: ms[0]["list_sha256"] for s, ms in manifests.items() if ms and "list_sha256" in ms[0]},
                    training=entry,
                    training_cost=TrainingCost.of_row(root, row, seeds, entry, bool(checkpoints) or unstated),
                    evaluation_cost=EvaluationCost.of_row(runs[row]),
                )
            )
        for row in [name for name in notes if name not in runs]:
            entry = notes[row]
            rows.append(
                BoardRow(
                    key=f"{root.parent.name}/{row}",
                    title=row_title(row, {}),
                    track=entry.get("track", Track.ORACLE.value),
                    level=entry.get("level", ActionLevel.LOW.value),
                    splits={},
                    versions=(),
                    checkpoints=(),
                    training=entry,
                    training_cost=TrainingCost.of_row(root, row, [], entry, True),
                )
            )
    return rows


def _short(digests: tuple[str, ...] | list[str]) -> str:
    return ", ".join(f"`{d[:12]}`" for d in digests) if digests else "-"


def _split_cells(row: BoardRow, split: str) -> list[str]:
    stats = row.splits.get(split)
    return [interval_cell(stats[metric]) if stats else "not run" for metric, _ in METRICS]


def board_markdown(rows: list[BoardRow]) -> str:
    """The board: per row its track, level, scope, seeds and training, then Task SR, GC and PLW SR
    with their 95% intervals on each list, then its manifest: checkpoint and list digests, version."""
    header = ["row", "track", "level", "task types", "seeds", "evaluations per seed", "trained on", *COSTS]
    for split in SPLITS_SHOWN:
        header += [f"{label} {split}" for _, label in METRICS]
    header += ["checkpoint SHA-256", "list SHA-256", "version"]
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    for row in rows:
        training = row.training.get("training", "-")
        cells = [row.title, row.track, row.level, row.scope, str(row.seeds), row.evaluations, training, *row.costs]
        for split in SPLITS_SHOWN:
            cells += _split_cells(row, split)
        lists = _short(sorted(set(row.lists.values()))) if row.lists else NO_MANIFEST
        versions = ", ".join(row.versions) or NO_MANIFEST
        cells += [_short(row.checkpoints), lists, versions]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines + _notes(rows)) + "\n"


def _notes(rows: list[BoardRow]) -> list[str]:
    """What the cost columns mean, what the skill and text levels' cells mean (where the board has such
    rows), then each row's board.json note."""
    lines = [
        "",
        "Costs. Training frames and hours per seed come from the seed's `history.json` (every epoch's frames, "
        "each annotation's sample counted; its training seconds, validation excluded), else from the "
        f'collection\'s board.json; "{NOT_TRAINED}": every run of the row evaluated no checkpoint (nothing was '
        f'trained); "{NOT_RECORDED}": no file of the row holds it. Evaluation minutes: the wall-clock minutes '
        "of the row's `vsgm-bench run` commands over all its seeds and lists (results.json's `timing`, which runs "
        'record since the cost columns came, CHANGELOG.md; "at least" when a file predates it or resumed a run), '
        "one worker unless said, on the machine that ran them: compare them between rows run alike.",
    ]
    if any(row.level != ActionLevel.LOW.value for row in rows):
        lines += [
            "",
            "Skill and text levels (track skill / text). Task SR and GC as at the low level; PLW SR is ALFRED's, "
            "success · L* / max(L*, t), with L* the episode's low-level expert demonstration (ALFRED's "
            "`len(plan['low_actions'])`) and t the low-level actions the agent's skills or commands executed: the "
            "pair ALFRED's definition names, in the one action space both were executed in (a skill-plan length "
            "would be an L* ALFRED does not have).",
        ]
    noted = [f"- **{row.title}** ({row.key}): {row.training['note']}" for row in rows if row.training.get("note")]
    return lines + (["", "Row notes:", "", *noted] if noted else [])


def per_type_markdown(rows: list[BoardRow]) -> str:
    """Task success per task type, per row and list: the board's per-type page."""
    lines = []
    for split in SPLITS_SHOWN:
        kinds = sorted({t for row in rows for t in row.splits.get(split, {}).get("task_types", [])})
        if not kinds:
            continue
        lines += [f"### {split}", "", "| row | " + " | ".join(kinds) + " |", "|---" * (len(kinds) + 1) + "|"]
        for row in rows:
            stats = row.splits.get(split)
            if not stats:
                continue
            per_task = stats.get("per_task") or {stats["task_types"][0]: stats["sr"]}
            cells = [interval_cell(per_task[k]) if k in per_task else "-" for k in kinds]
            lines.append(f"| {row.title} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def plot_board(rows: list[BoardRow], out: Path) -> Path:
    """Task SR with its 95% interval, per row and list (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 1.2 + 0.45 * len(rows)))
    width = 0.8 / len(SPLITS_SHOWN)
    y = np.arange(len(rows))
    for k, split in enumerate(SPLITS_SHOWN):
        stats = [row.splits.get(split, {}).get("sr") for row in rows]
        point = np.array([100 * s[0] if s else np.nan for s in stats])
        errors = np.array([[100 * (s[0] - s[1]), 100 * (s[2] - s[0])] if s else [0, 0] for s in stats]).T
        ax.barh(y + k * width, point, width, xerr=errors, capsize=2, label=split)
    ax.set_yticks(y + width * (len(SPLITS_SHOWN) - 1) / 2, [row.title for row in rows], fontsize=7)
    return save_percent_bars(fig, ax, "Task SR, % (95% CI)", out)


_SORT_SCRIPT = """
function sortBy(table, column, descending) {
  const body = table.tBodies[0];
  const value = (row) => {
    const cell = row.cells[column];
    const number = parseFloat(cell.dataset.value ?? cell.textContent);
    return Number.isNaN(number) ? cell.textContent.trim() : number;
  };
  const rows = Array.from(body.rows).sort((a, b) => {
    const x = value(a), y = value(b);
    const order = typeof x === "number" && typeof y === "number" ? x - y : String(x).localeCompare(String(y));
    return descending ? -order : order;
  });
  rows.forEach((row) => body.appendChild(row));
  table.dataset.sorted = String(column);
  table.dataset.order = descending ? "desc" : "asc";
}
document.querySelectorAll("table.board").forEach((table) => {
  Array.from(table.tHead.rows[0].cells).forEach((header, column) => {
    header.addEventListener("click", () => {
      const again = table.dataset.sorted === String(column) && table.dataset.order === "desc";
      sortBy(table, column, !again);
    });
  });
});
const query = new URLSearchParams(location.search);
if (query.has("sort")) {
  const table = document.querySelector("table.board");
  const column = Array.from(table.tHead.rows[0].cells).findIndex((h) => h.dataset.key === query.get("sort"));
  if (column >= 0) sortBy(table, column, query.get("order") !== "asc");
}
"""


def _html_table(rows: list[BoardRow]) -> str:
    keys = ["row", "track", "level", "types", "seeds", "evaluations", "training", "frames", "hours", "minutes"]
    labels = ["row", "track", "level", "task types", "seeds", "evaluations per seed", "trained on", *COSTS]
    for split in SPLITS_SHOWN:
        keys += [f"{metric}_{split}" for metric, _ in METRICS]
        labels += [f"{label} {split}" for _, label in METRICS]
    head = "".join(f'<th data-key="{k}">{html.escape(label)}</th>' for k, label in zip(keys, labels))
    body = []
    for row in rows:
        text = (
            row.title,
            row.track,
            row.level,
            row.scope,
            str(row.seeds),
            row.evaluations,
            row.training.get("training", "-"),
        )
        cells = [f"<td>{html.escape(c)}</td>" for c in text]
        numbers = (row.training_cost.frames, row.training_cost.hours, row.evaluation_cost.minutes)
        for number, cost in zip(numbers, row.costs):
            value = "" if number is None else f"{number:g}"
            cells.append(f'<td data-value="{value}">{html.escape(cost)}</td>')
        for split in SPLITS_SHOWN:
            stats = row.splits.get(split)
            for metric, _ in METRICS:
                value = f"{100 * stats[metric][0]:.1f}" if stats else ""
                text = interval_cell(stats[metric]) if stats else "not run"
                cells.append(f'<td data-value="{value}">{html.escape(text)}</td>')
        body.append(f'<tr data-row="{html.escape(row.key)}">' + "".join(cells) + "</tr>")
    return f'<table class="board"><thead><tr>{head}</tr></thead><tbody>{"".join(body)}</tbody></table>'


def _manifest_html(rows: list[BoardRow]) -> str:
    items = []
    for row in rows:
        details = {
            "checkpoint SHA-256": ", ".join(row.checkpoints) or "-",
            "list SHA-256": ", ".join(f"{s}: {d}" for s, d in row.lists.items()) or NO_MANIFEST,
            "version": ", ".join(row.versions) or NO_MANIFEST,
            **{name: str(value) for name, value in row.training.items()},
        }
        entries = "".join(f"<dt>{html.escape(k)}</dt><dd>{html.escape(v)}</dd>" for k, v in details.items())
        items.append(f"<details><summary>{html.escape(row.title)}</summary><dl>{entries}</dl></details>")
    return "".join(items)


def write_html(rows: list[BoardRow], per_type: str, out: Path, replays: Sequence[str] = ()) -> Path:
    """A static page of the board in ``out/index.html``: the table (click a header to sort by it,
    again to reverse; ``?sort=KEY`` sorts on load, highest first, ``&order=asc`` lowest first, e.g.
    ``?sort=sr_valid_unseen``), each row's manifest, the per-type view and links to sample replays."""
    out.mkdir(parents=True, exist_ok=True)
    links = "".join(f'<li><a href="{html.escape(r)}">{html.escape(Path(r).name)}</a></li>' for r in replays)
    page = (
        '<!doctype html><html lang="en"><head><meta charset="utf-8"><title>vsgm-bench leaderboard</title>'
        "<style>body{font-family:sans-serif;margin:1.5em}table{border-collapse:collapse;font-size:13px}"
        "th,td{border:1px solid #ccc;padding:3px 6px}th{cursor:pointer;background:#f3f3f3}</style></head><body>"
        "<h1>vsgm-bench leaderboard</h1><p>Cells: mean [95% CI] in %, seeds and listed episodes resampled. "
        "Click a column to sort.</p>"
        f"{_html_table(rows)}<h2>Manifests</h2>{_manifest_html(rows)}"
        f"<h2>Per task type</h2><pre>{html.escape(per_type)}</pre>"
        + (f"<h2>Sample replays</h2><ul>{links}</ul>" if links else "")
        + f"<script>{_SORT_SCRIPT}</script></body></html>\n"
    )
    path = out / "index.html"
    path.write_text(page)
    return path
