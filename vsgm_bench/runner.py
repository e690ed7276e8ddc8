"""The benchmark runner behind ``vsgm-bench run``: agents on a split's fixed episodes.

Jobs are (task env id, episode index) pairs over the selected task types; each is evaluated with
``evaluation.evaluate_episode`` (and, with ``subgoals``, every subgoal with ``evaluate_subgoal``).
``workers > 1`` runs jobs in spawned processes with one torch thread each; results are ordered
like the serial run's and equal to it; ``ray_address`` runs them as Ray tasks, one per episode, on
a cluster or a one-machine Ray listening on 127.0.0.1. Outputs: ``results.json`` (config, versions, per-episode
rows, aggregates), ``episodes.csv`` and the paper-style table.
"""

from __future__ import annotations

import csv
import ipaddress
import json
import logging
import os
import platform
import socket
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
    replay_dir: str | None = None
    """Write the episode's Rerun replay (``<episode id>.rrd``) into this folder."""


def select_jobs(task_types: list[str], split: str, per_type: int | None, agent: str, checkpoint: str | None,
                subgoals: bool, replay_dir: str | None = None) -> list[Job]:
    """The first ``per_type`` listed episodes of each task type (all when None)."""
    from vsgm_bench.tasks.definitions import TASK_TYPES
    from vsgm_bench.tasks.episodes import load_episodes

    episodes = load_episodes(split)
    jobs = []
    for name in task_types:
        count = sum(e.params.task_type == name for e in episodes)
        for index in range(count if per_type is None else min(per_type, count)):
            jobs.append(Job(TASK_TYPES[name].env_id, split, index, agent, checkpoint, subgoals, replay_dir))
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
        if job.replay_dir is None:
            result = evaluate_episode(env, make_agent(job.agent, **kwargs), job.episode)
        else:
            from vsgm_bench.replay import EpisodeRecorder, replay_file_name

            episode_id = env.episodes[job.episode].id
            with EpisodeRecorder(Path(job.replay_dir) / replay_file_name(episode_id), episode_id) as recorder:
                result = evaluate_episode(env, make_agent(job.agent, **kwargs), job.episode, recorder=recorder)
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


RAY_LOCAL = "local"
"""``--ray local``: start a one-machine Ray inside this process instead of joining a cluster."""

LOOPBACK = "127.0.0.1"

_RAY_SINGLE_MACHINE = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_USAGE_STATS_ENABLED": "0"}
"""Read by Ray when it is imported. The first keeps 127.0.0.1 as the node address: otherwise Ray
replaces a loopback ``--node-ip-address`` / ``_node_ip_address`` / bootstrap host by the machine's
network address (``services.resolve_ip_for_localhost``) and its servers listen there. The second
stops usage-stats reports."""


class RayAddressError(RuntimeError):
    """A ``--ray`` address that is malformed or where no Ray head answers: a user error."""


def parse_ray_address(address: str) -> tuple[str, int] | None:
    """``"local"`` -> None; ``"HOST:PORT"`` (IPv6 as ``[::1]:PORT``) -> (host, port)."""
    if address == RAY_LOCAL:
        return None
    host, colon, port = address.rpartition(":")
    host = host.removeprefix("[").removesuffix("]")
    if not colon or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise RayAddressError(f"Ray address {address!r} is neither HOST:PORT nor {RAY_LOCAL!r}")
    return host, int(port)


def is_loopback(host: str) -> bool:
    """``localhost`` or a loopback address, IPv4-mapped IPv6 included (``::ffff:127.0.0.1``, how
    Ray's gRPC servers report theirs, which ``is_loopback`` rejects before Python 3.13)."""
    if host == "localhost":
        return True
    try:
        address = ipaddress.ip_address(host)
    except ValueError:
        return False
    return (getattr(address, "ipv4_mapped", None) or address).is_loopback


def check_ray_address(address: str, timeout_s: float = 3.0) -> tuple[str, int] | None:
    """Parses ``address`` and checks that a head accepts connections there: given an unreachable
    head, ``ray.init`` retries for minutes before it fails."""
    endpoint = parse_ray_address(address)
    if endpoint is not None:
        try:
            with socket.create_connection(endpoint, timeout=timeout_s):
                pass
        except OSError as err:
            raise RayAddressError(f"no Ray head answers at {address} ({err.strerror or err})") from None
    return endpoint


def connect_ray(address: str):
    """Starts (``local``) or joins a Ray cluster; returns the ``ray`` module, initialised.

    ``local`` and loopback heads run with node address 127.0.0.1 and no dashboard, so nothing
    listens on the network. Any other address is a real cluster that this machine has joined
    (``ray start --address``); there the node address is the one that ``ray start`` chose.
    """
    endpoint = check_ray_address(address)
    single_machine = endpoint is None or is_loopback(endpoint[0])
    if single_machine:
        for name, value in _RAY_SINGLE_MACHINE.items():
            os.environ.setdefault(name, value)
    import ray

    if single_machine and not is_loopback(ray.util.get_node_ip_address()):
        raise RayAddressError(f"Ray would listen on {ray.util.get_node_ip_address()}, not {LOOPBACK}: import ray "
                              f"only after RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 is set")
    quiet = {"logging_level": logging.WARNING, "log_to_driver": False}
    if endpoint is None:
        ray.init(address=RAY_LOCAL, include_dashboard=False, _node_ip_address=LOOPBACK, **quiet)
    else:
        try:
            ray.init(address=address, **({"_node_ip_address": LOOPBACK} if single_machine else {}), **quiet)
        except (ConnectionError, RuntimeError, ValueError) as err:
            raise RayAddressError(f"cannot join the Ray cluster at {address}: {str(err).splitlines()[0]}") from None
    return ray


def _run_in_ray_task(job: Job):
    """A Ray task: the worker process keeps its runner (and envs) across the tasks it runs."""
    _init_worker()
    return _process_runner()(job)


def _run_on_ray(jobs: list[Job], address: str, progress: Callable[[EpisodeResult], None] | None):
    """One Ray task per job; ``progress`` as results arrive, the results in job order."""
    ray = connect_ray(address)
    try:
        task = ray.remote(num_cpus=1)(_run_in_ray_task)
        index_of = {task.remote(job): index for index, job in enumerate(jobs)}
        results: list = [None] * len(jobs)
        pending = list(index_of)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            index = index_of[ready[0]]
            results[index] = ray.get(ready[0])
            if progress is not None:
                progress(results[index][0])
        return results
    finally:
        ray.shutdown()


def run_jobs(jobs: list[Job], workers: int = 1, progress: Callable[[EpisodeResult], None] | None = None,
             ray_address: str | None = None):
    """Evaluates the jobs, serially, in ``workers`` spawned processes, or as Ray tasks at
    ``ray_address`` (``"local"`` or a head's ``HOST:PORT``; the cluster's CPUs then set the
    parallelism and ``workers`` is unused); results in job order."""
    if ray_address is not None:
        return _run_on_ray(jobs, ray_address, progress)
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
