"""The benchmark's board (``vsgm-bench leaderboard``): every row an agent in a track and level, on
the four lists, from committed run folders.

A board is read from one or more run collections, each laid out as ``vsgm-bench results`` reads
them (``RUNS/<row>-s<seed>/<split>/results.json``, one training run per ``<row>-s<seed>``), with an
optional ``RUNS/board.json`` that says, per row, what it was trained on (``{"<row>": {"training":
"...", "frames": N, "hours": H}}``). A row's cells are ``results.summarise_split``'s: the metric
pooled over its seeds with the hierarchical bootstrap's 95% interval (seeds resampled, then listed
episodes with all their annotations). Its manifest columns come from its results.json files'
``manifest`` (checkpoint and list SHA-256, package version); files written before manifests say so.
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

from vsgm_bench.results import (
    SPLITS_SHOWN,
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
    """The collection's ``board.json`` entry: what the row was trained on, frames, hours."""

    @property
    def seeds(self) -> int:
        """The most seeds any of its splits has."""
        return max(len(stats["seeds"]) for stats in self.splits.values())

    @property
    def evaluations(self) -> str:
        """Listed episodes and evaluations per seed of each split it ran: "valid_seen 46 x 3", and
        its error rows over all seeds when there are any (counted as failures in its cells)."""
        counts = []
        for split, stats in self.splits.items():
            per_seed = stats["evaluations"] // len(stats["seeds"])
            annotations = per_seed / stats["episodes"]
            errors = f" ({stats['errors']} errors)" if stats.get("errors") else ""
            counts.append(f"{split} {stats['episodes']}" + (f" x {annotations:g}" if annotations != 1 else "") + errors)
        return ", ".join(counts)

    @property
    def scope(self) -> str:
        return scope_title(sorted({t for split in self.splits.values() for t in split["task_types"]}))


def load_board(collections: list[Path], resamples: int = 2000) -> list[BoardRow]:
    """The rows of every collection, in each collection's order (``results.summarise``'s)."""
    rows = []
    for root in collections:
        notes = json.loads((root / BOARD_FILE).read_text()) if (root / BOARD_FILE).is_file() else {}
        runs = load_runs(root)
        for row, by_split in summarise_runs(runs, resamples).items():
            manifests = {split: list(seeds.manifests.values()) for split, seeds in runs[row].items()}
            every = [m for ms in manifests.values() for m in ms]
            tracks = {s["track"] for s in by_split.values()}
            rows.append(
                BoardRow(
                    key=f"{root.parent.name}/{row}",
                    title=row_title(row, by_split),
                    track=", ".join(sorted(tracks)),
                    level=", ".join(sorted({m.get("level", "low") for m in every})) or "low",
                    splits=by_split,
                    versions=tuple(sorted({m["version"] for m in every if "version" in m})),
                    checkpoints=tuple(sorted({m["checkpoint_sha256"] for m in every if m.get("checkpoint_sha256")})),
                    lists={s: ms[0]["list_sha256"] for s, ms in manifests.items() if ms and "list_sha256" in ms[0]},
                    training=notes.get(row, {}),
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
    header = ["row", "track", "level", "task types", "seeds", "evaluations per seed", "trained on"]
    for split in SPLITS_SHOWN:
        header += [f"{label} {split}" for _, label in METRICS]
    header += ["checkpoint SHA-256", "list SHA-256", "version"]
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    for row in rows:
        training = row.training.get("training", "-")
        cells = [row.title, row.track, row.level, row.scope, str(row.seeds), row.evaluations, training]
        for split in SPLITS_SHOWN:
            cells += _split_cells(row, split)
        lists = _short(sorted(set(row.lists.values()))) if row.lists else NO_MANIFEST
        versions = ", ".join(row.versions) or NO_MANIFEST
        cells += [_short(row.checkpoints), lists, versions]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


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
    keys = ["row", "track", "level", "types", "seeds", "evaluations", "training"]
    labels = ["row", "track", "level", "task types", "seeds", "evaluations per seed", "trained on"]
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
        cells = [html.escape(c) for c in text]
        cells = [f"<td>{c}</td>" for c in cells]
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
