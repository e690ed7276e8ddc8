"""The benchmark runner behind ``vsgm-bench run``: agents on a split's fixed episodes.

Jobs are (task env id, episode index) pairs over the selected task types; each is evaluated with
``evaluation.evaluate_episode`` (and, with ``subgoals``, every subgoal with ``evaluate_subgoal``).
``workers > 1`` runs jobs in spawned processes with one torch thread each; results are ordered
like the serial run's and equal to it. Outputs: ``results.json`` (config, versions, per-episode
rows, aggregates), ``episodes.csv`` and the paper-style table.
"""

from __future__ import annotations

import csv
import json
import platform
from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path
from typing import Callable

from vsgm_bench.metrics import EpisodeResult, SubgoalResult, aggregate_by_type, aggregate_subgoals

SUBGOAL_COLUMNS = ("GotoLocation", "PickupObject", "PutObject", "HeatObject", "CoolObject", "CleanObject",
                   "SliceObject", "ToggleObject")
"""The paper's subgoal columns, in its order."""


@dataclass(frozen=True)
class Job:
    env_id: str
    split: str
    episode: int
    agent: str
    checkpoint: str | None
    subgoals: bool


def select_jobs(task_types: list[str], split: str, per_type: int | None, agent: str, checkpoint: str | None,
                subgoals: bool) -> list[Job]:
    """The first ``per_type`` listed episodes of each task type (all when None)."""
    from vsgm_bench.tasks.definitions import TASK_TYPES
    from vsgm_bench.tasks.episodes import load_episodes

    episodes = load_episodes(split)
    jobs = []
    for name in task_types:
        count = sum(e.params.task_type == name for e in episodes)
        for index in range(count if per_type is None else min(per_type, count)):
            jobs.append(Job(TASK_TYPES[name].env_id, split, index, agent, checkpoint, subgoals))
    return jobs


class _JobRunner:
    """Keeps one env per env id in a process (building an env is the expensive part)."""

    def __init__(self):
        self.envs = {}

    def __call__(self, job: Job) -> tuple[EpisodeResult, list[SubgoalResult]]:
        import gymnasium as gym

        import vsgm_bench  # noqa: F401
        from vsgm_bench.agents import make_agent
        from vsgm_bench.evaluation import evaluate_episode, evaluate_subgoal

        key = (job.env_id, job.split)
        if key not in self.envs:
            self.envs[key] = gym.make(job.env_id, split=job.split).unwrapped
        env = self.envs[key]
        kwargs = {"checkpoint": job.checkpoint} if job.checkpoint else {}
        result = evaluate_episode(env, make_agent(job.agent, **kwargs), job.episode)
        subgoal_results = []
        if job.subgoals:
            for index in range(len(env.episode.subgoals)):
                subgoal_results.append(evaluate_subgoal(env, make_agent(job.agent, **kwargs), job.episode, index))
        return result, subgoal_results


@lru_cache(maxsize=1)
def _process_runner() -> _JobRunner:
    """The runner of this worker process: its envs live as long as the process."""
    return _JobRunner()


def _init_worker() -> None:
    from vsgm_bench.runtime import configure_threads

    configure_threads()


def _run_in_worker(job: Job):
    return _process_runner()(job)


def run_jobs(jobs: list[Job], workers: int = 1, progress: Callable[[EpisodeResult], None] | None = None):
    """Evaluates the jobs, serially or in ``workers`` spawned processes; results in job order."""
    results: list[tuple[EpisodeResult, list[SubgoalResult]]] = []
    if workers <= 1:
        runner = _JobRunner()
        for job in jobs:
            results.append(runner(job))
            if progress is not None:
                progress(results[-1][0])
        return results
    import multiprocessing

    with multiprocessing.get_context("spawn").Pool(workers, initializer=_init_worker) as pool:
        for item in pool.imap(_run_in_worker, jobs):
            results.append(item)
            if progress is not None:
                progress(item[0])
    return results


def versions() -> dict[str, str]:
    from importlib.metadata import version

    return {name: version(name) for name in ("vsgm-bench", "mani-skill", "sapien", "torch", "gymnasium")} | {
        "python": platform.python_version()}


def write_results(out: Path, config: dict, results) -> dict:
    """Writes results.json and episodes.csv; returns the report."""
    episodes = [r for r, _ in results]
    subgoals = [s for _, group in results for s in group]
    report = {"config": config, "versions": versions(), "aggregates": aggregate_by_type(episodes),
              "subgoals": aggregate_subgoals(subgoals) if subgoals else {},
              "episodes": [r.to_dict() for r in episodes], "subgoal_results": [asdict(s) for s in subgoals]}
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(report, indent=1) + "\n")
    with open(out / "episodes.csv", "w", newline="") as handle:
        rows = [r.to_dict() for r in episodes]
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]) if rows else ["episode_id"])
        writer.writeheader()
        writer.writerows(rows)
    return report


def table(report: dict) -> str:
    """The paper's layout: Task SR (GC), PLW SR (PLW GC), and subgoal success per type."""
    split = report["config"]["split"]
    lines = [f"| task type ({split}) | episodes | Task SR (GC) | PLW SR (PLW GC) |", "|---|---|---|---|"]
    for kind, row in report["aggregates"].items():
        lines.append(f"| {kind} | {row['episodes']} | {100 * row['sr']:.1f} ({100 * row['gc']:.1f}) | "
                     f"{100 * row['plw_sr']:.1f} ({100 * row['plw_gc']:.1f}) |")
    if report["subgoals"]:
        names = [c.replace("Object", "").replace("Location", "") for c in SUBGOAL_COLUMNS]
        lines += ["", "| subgoal | " + " | ".join(names) + " | all |", "|---" * (len(names) + 2) + "|"]
        cells = [f"{100 * report['subgoals'][c]['sr']:.1f}" if c in report["subgoals"] else "-" for c in SUBGOAL_COLUMNS]
        lines.append("| SR | " + " | ".join(cells) + f" | {100 * report['subgoals']['all']['sr']:.1f} |")
        cells = [f"{100 * report['subgoals'][c]['plw_sr']:.1f}" if c in report["subgoals"] else "-" for c in SUBGOAL_COLUMNS]
        lines.append("| PLW | " + " | ".join(cells) + f" | {100 * report['subgoals']['all']['plw_sr']:.1f} |")
    return "\n".join(lines)


def merge_reports(reports: list[dict], labels: list[str]) -> str:
    """One markdown table of several runs: a row per run, SR (GC) and PLW per task type."""
    kinds = sorted({k for r in reports for k in r["aggregates"] if k != "all"}) + ["all"]
    header = "| run | " + " | ".join(kinds) + " |"
    lines = [header, "|---" * (len(kinds) + 1) + "|"]
    for label, report in zip(labels, reports):
        cells = []
        for kind in kinds:
            row = report["aggregates"].get(kind)
            cells.append("-" if row is None else f"{100 * row['sr']:.1f} ({100 * row['gc']:.1f}) / {100 * row['plw_sr']:.1f}")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n\ncells: Task SR (GC) / PLW SR, in %\n"


def plot_reports(reports: list[dict], labels: list[str], out: Path) -> Path:
    """A grouped bar plot of SR and GC per run (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    metrics = ("sr", "gc", "plw_sr", "plw_gc")
    x = np.arange(len(metrics))
    width = 0.8 / max(len(reports), 1)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for k, (label, report) in enumerate(zip(labels, reports)):
        overall = report["aggregates"]["all"]
        ax.bar(x + k * width, [100 * overall[m] for m in metrics], width, label=label)
    ax.set_xticks(x + width * (len(reports) - 1) / 2, ["Task SR", "GC", "PLW SR", "PLW GC"])
    ax.set_ylabel("%")
    ax.set_ylim(0, 105)
    ax.legend()
    ax.set_title(f"{reports[0]['config']['split']}: all task types")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
