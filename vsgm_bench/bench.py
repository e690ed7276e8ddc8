"""The speed benchmark of the household world (``vsgm-bench bench``).

Measures, with one torch thread and the head camera at the given resolution (RGB + depth +
segmentation): step time of navigation and of interaction actions (median and p95), reset time for
a new floor plan (a scene rebuild) and for a new episode on the same plan, and ManiSkill's own
``PickCube-v1`` stepped with the same camera resolution in the same process, so that the ratios
compare like with like on a shared, noisy machine. ``--agent`` adds an agent's ``act()`` time on
real episode observations in a track (``--track``; with the ``sgg`` perception, the SGG's own
``predict`` time too); ``--throughput`` adds items per minute, with one and two workers, of
the expert's and VSGM's evaluation, demo recording and episode generation, with each one's
2-worker speed-up; ``--training`` adds behaviour cloning's seconds per 1,000 frames of MOCA and VSGM
trained in turn on the same demos (``bench_training``). Numbers are written down, never asserted.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from vsgm_bench.agents.base import AgentDebug, AgentTask, Track, check_track
from vsgm_bench.envs.actions import Action

if TYPE_CHECKING:
    from torch_geometric.data import Data

    from vsgm_bench.agents.training import Demonstration

NAVIGATION = (Action.MoveAhead, Action.RotateLeft, Action.RotateRight, Action.LookUp, Action.LookDown)


@dataclass
class Timings:
    """Seconds per call of each measured operation."""

    navigation: list[float] = field(default_factory=list)
    interaction: list[float] = field(default_factory=list)
    interaction_succeeded: list[float] = field(default_factory=list)
    reset_new_plan: list[float] = field(default_factory=list)
    reset_same_plan: list[float] = field(default_factory=list)
    pickcube: list[float] = field(default_factory=list)
    first_make: float = 0.0


def _stats(samples: list[float]) -> dict[str, float]:
    values = np.asarray(samples) * 1000.0
    if values.size == 0:
        return {"median_ms": float("nan"), "p95_ms": float("nan"), "n": 0}
    return {"median_ms": float(np.median(values)), "p95_ms": float(np.percentile(values, 95)), "n": int(values.size)}


def _sensible_interaction(env, obs, rng: np.random.Generator) -> tuple[Action, np.ndarray]:
    """An interaction an agent would try on a random interactable instance in view: pick it up,
    put the held object on it, open or close it, switch it. Most succeed, some fail (too far,
    full receptacle), as in an episode."""
    ids = [i for i in np.unique(obs["segmentation"]) if i in env.sim.instances and env.sim.instances[i].interactable]
    if not ids:
        return Action.PickupObject, np.zeros(env.mask_shape, dtype=bool)
    obj = env.sim.instances[ids[int(rng.integers(len(ids)))]]
    affordances = obj.cls.affordances
    if env.world.held is None and obj.cls.pickupable:
        action = Action.PickupObject
    elif env.world.held is not None and obj.cls.receptacle is not None:
        action = Action.PutObject
    elif "openable" in affordances:
        action = Action.CloseObject if obj.flags["isOpen"] else Action.OpenObject
    elif "toggleable" in affordances:
        action = Action.ToggleObjectOff if obj.flags["isToggled"] else Action.ToggleObjectOn
    else:
        action = Action.PickupObject
    return action, obs["segmentation"] == obj.instance_id


def bench_world(
    floor_plans: list[int], steps: int, width: int, height: int, seed: int, timings: Timings, progress=None
) -> None:
    """Times resets and a random mix of navigation and interaction actions in each floor plan."""
    import gymnasium as gym

    import vsgm_bench  # noqa: F401

    rng = np.random.default_rng(seed)
    start = time.perf_counter()
    env = gym.make("VSGM-Household-v0", floor_plan=floor_plans[0], width=width, height=height).unwrapped
    timings.first_make = time.perf_counter() - start
    try:
        for number in floor_plans:
            begin = time.perf_counter()
            obs, _ = env.reset(seed=seed, options={"floor_plan": number})
            timings.reset_new_plan.append(time.perf_counter() - begin)
            for episode in range(3):
                begin = time.perf_counter()
                obs, _ = env.reset(seed=seed + episode + 1)
                timings.reset_same_plan.append(time.perf_counter() - begin)
            for _ in range(steps):
                interactive = rng.random() < 0.3
                if interactive:
                    action, mask = _sensible_interaction(env, obs, rng)
                else:
                    action, mask = NAVIGATION[int(rng.integers(len(NAVIGATION)))], None
                begin = time.perf_counter()
                obs, _, _, _, info = env.step({"action": int(action), "mask": mask})
                elapsed = time.perf_counter() - begin
                (timings.interaction if interactive else timings.navigation).append(elapsed)
                if interactive and info["last_action_success"]:
                    timings.interaction_succeeded.append(elapsed)
                if progress is not None:
                    progress()
    finally:
        env.close()


def bench_pickcube(steps: int, width: int, height: int, seed: int, timings: Timings, progress=None) -> None:
    """ManiSkill's PickCube-v1 with its camera at the same resolution, on the CPU, random actions."""
    import gymnasium as gym
    import mani_skill.envs  # noqa: F401

    env = gym.make(
        "PickCube-v1",
        obs_mode="rgb+depth+segmentation",
        sim_backend="physx_cpu",
        render_backend="cpu",
        sensor_configs=dict(width=width, height=height),
    )
    try:
        env.reset(seed=seed)
        env.action_space.seed(seed)
        for _ in range(10):
            env.step(env.action_space.sample())
        for _ in range(steps):
            action = env.action_space.sample()
            begin = time.perf_counter()
            env.step(action)
            timings.pickcube.append(time.perf_counter() - begin)
            if progress is not None:
                progress()
    finally:
        env.close()


def summarise(timings: Timings, width: int, height: int) -> dict:
    """The benchmark's report: statistics per operation and the ratios to PickCube-v1."""
    stats = {
        name: _stats(getattr(timings, name))
        for name in (
            "navigation",
            "interaction",
            "interaction_succeeded",
            "reset_new_plan",
            "reset_same_plan",
            "pickcube",
        )
    }
    pickcube = stats["pickcube"]["median_ms"]
    return {
        "resolution": [width, height],
        "stats": stats,
        "first_make_s": timings.first_make,
        "interaction_success_rate": len(timings.interaction_succeeded) / max(len(timings.interaction), 1),
        "ratio_navigation_to_pickcube": stats["navigation"]["median_ms"] / pickcube,
        "ratio_interaction_to_pickcube": stats["interaction"]["median_ms"] / pickcube,
        "targets": {
            "navigation_median_ms": 20,
            "interaction_median_ms": 60,
            "reset_new_plan_s": 2.0,
            "ratio_navigation": 0.5,
            "ratio_interaction": 1.5,
        },
    }


def run_benchmark(floor_plans: list[int], steps: int, width: int, height: int, seed: int) -> dict:
    """Runs the world and PickCube benchmarks in this process, with a progress bar."""
    from tqdm import tqdm

    timings = Timings()
    total = steps * len(floor_plans) + steps
    with tqdm(total=total, desc="bench", unit="step") as bar:
        bench_world(floor_plans, steps, width, height, seed, timings, progress=lambda: bar.update())
        bench_pickcube(steps, width, height, seed, timings, progress=lambda: bar.update())
    report = summarise(timings, width, height)
    report["floor_plans"] = floor_plans
    report["steps_per_plan"] = steps
    return report


class _TimedAgent:
    """Forwards to an agent and records the seconds each ``act()`` takes, so that the evaluation
    loop itself (``evaluate_episode``) drives the agent exactly as a benchmark run does; with
    ``frames``, it also keeps every observation's RGB and depth (to time the SGG on them)."""

    def __init__(self, agent, samples: list[float], frames: list[tuple[np.ndarray, np.ndarray]] | None = None):
        self.agent = agent
        self.requirements = agent.requirements
        self.samples = samples
        self.frames = frames

    def reset(self, task: AgentTask) -> None:
        self.agent.reset(task)

    def act(self, obs: dict) -> dict:
        if self.frames is not None:
            self.frames.append((obs["rgb"], obs["depth"]))
        begin = time.perf_counter()
        action = self.agent.act(obs)
        self.samples.append(time.perf_counter() - begin)
        return action

    def debug_state(self) -> AgentDebug:
        return self.agent.debug_state()


def _time_predictor(frames: list[tuple[np.ndarray, np.ndarray]]) -> dict[str, float]:
    """``_stats`` of the shipped SGG's ``predict`` on each (rgb, depth) frame."""
    from vsgm_bench.agents.perception.sgg import load_shipped_predictor

    predictor = load_shipped_predictor()
    samples = []
    for rgb, depth in frames:
        begin = time.perf_counter()
        predictor.predict(rgb, depth)
        samples.append(time.perf_counter() - begin)
    return _stats(samples)


@dataclass(frozen=True)
class AgentBench:
    """What ``bench --agent`` times: the agent (registered name, checkpoint, perception), the first
    ``episodes`` valid_seen pick_and_place_simple episodes at ``width`` x ``height``, in ``track``
    (its env's ``obs_mode``). ``bench_agent`` and ``bench_remote`` read it."""

    agent: str
    checkpoint: str | None = None
    episodes: int = 1
    width: int = 300
    height: int = 300
    track: Track = Track.ORACLE
    perception: str | None = None

    def agent_kwargs(self) -> dict[str, str]:
        """``make_agent``'s keywords (and ``ServedAgent.load``'s)."""
        given = {"checkpoint": self.checkpoint, "perception": self.perception}
        return {key: value for key, value in given.items() if value}

    def jobs(self) -> list:
        """The episodes' jobs, as a run of them would select them (``RunSpec.jobs``)."""
        from vsgm_bench.evaluation.runner import RunSpec

        return RunSpec(
            agent=self.agent,
            checkpoint=self.checkpoint,
            split="valid_seen",
            tasks=("pick_and_place_simple",),
            episodes_per_type=self.episodes,
            annotations=1,
        ).jobs()

    def make_env(self):
        """The mixed task env of the episodes' split, at the bench's resolution and track."""
        import gymnasium as gym

        import vsgm_bench  # noqa: F401
        from vsgm_bench.tasks.episodes import MIXED_ENV_ID

        return gym.make(
            MIXED_ENV_ID, split="valid_seen", width=self.width, height=self.height, obs_mode=self.track.obs_mode
        ).unwrapped

    def describe(self, episodes: int) -> dict:
        """The report's fields that name what was timed (``episodes``: how many ran)."""
        return {
            "agent": self.agent,
            "checkpoint": self.checkpoint,
            "track": self.track.value,
            "perception": self.perception,
            "episodes": episodes,
            "resolution": [self.width, self.height],
        }


def bench_agent(bench: AgentBench, progress=None) -> dict:
    """Times ``agent.act(obs)`` on real observations: ``bench``'s agent runs its episodes through
    ``evaluate_episode``; the Stop is timed too. A fresh agent per episode, as the runner makes them.
    With the ``sgg`` perception, the SGG's ``predict`` is also timed alone on every observation seen.

    Raises:
        ValueError: unknown agent, unusable checkpoint or perception (from ``make_agent``), or an
            agent that needs what the track lacks (``check_track``).
    """
    import torch

    from vsgm_bench.agents import make_agent
    from vsgm_bench.agents.perception import SGGPerception
    from vsgm_bench.evaluation.low import evaluate_episode

    env = bench.make_env()
    samples: list[float] = []
    frames = [] if bench.perception == SGGPerception.name else None
    results = []
    try:
        for job in bench.jobs():
            made = make_agent(bench.agent, **bench.agent_kwargs())
            check_track(bench.agent, made.requirements, bench.track)
            results.append(evaluate_episode(env, _TimedAgent(made, samples, frames), job.episode_index))
            if progress is not None:
                progress()
    finally:
        env.close()
    report = bench.describe(len(results)) | {
        "torch_threads": torch.get_num_threads(),
        "act": _stats(samples),
        "success_rate": sum(r.success for r in results) / len(results),
    }
    if frames is not None:
        report["sgg"] = _time_predictor(frames)
    return report


def bench_remote(bench: AgentBench, progress=None) -> dict:
    """The per-step cost of serving ``bench``'s agent over the network (issue 33, item 5): each of
    ``bench_agent``'s episodes is played twice in turn, by the agent in this process and by the
    ``remote`` agent through ``vsgm-bench serve-agent``'s server on 127.0.0.1 (``RunningServer``, a
    thread of this process), both driven by ``evaluate_episode``; act() is timed both ways in the
    same run, so that their ratio holds on a loaded machine. ``same_results``: every episode's
    result was the same both ways (a served agent must act as it does in-process).

    Raises:
        ValueError: as ``bench_agent``; an agent that cannot be served (``ServedAgent.load``).
    """
    import os

    from vsgm_bench.agents import make_agent
    from vsgm_bench.agents.remote import RemoteAgent
    from vsgm_bench.evaluation.low import evaluate_episode
    from vsgm_bench.serving import AgentServer, RunningServer, ServedAgent

    served = ServedAgent.load(bench.agent, bench.agent_kwargs())
    check_track(bench.agent, served.info.requirements, bench.track)
    jobs = bench.jobs()
    env = bench.make_env()
    local: list[float] = []
    remote: list[float] = []
    same = True
    load_before = os.getloadavg()
    try:
        with RunningServer(AgentServer(served)) as server:
            for job in jobs:
                made = make_agent(bench.agent, **bench.agent_kwargs())
                here = evaluate_episode(env, _TimedAgent(made, local), job.episode_index)
                far = RemoteAgent(server.url)
                check_track(bench.agent, far.requirements, bench.track)
                same &= evaluate_episode(env, _TimedAgent(far, remote), job.episode_index) == here
                far.client.close()
                if progress is not None:
                    progress()
    finally:
        env.close()
    in_process, served_stats = _stats(local), _stats(remote)
    return bench.describe(len(jobs)) | {
        "in_process": in_process,
        "remote": served_stats,
        "overhead_ms": served_stats["median_ms"] - in_process["median_ms"],
        "ratio": served_stats["median_ms"] / in_process["median_ms"],
        "same_results": same,
        "load_average_before": list(load_before),
        "load_average_after": list(os.getloadavg()),
    }


def _per_minute(count: int, seconds: float) -> float:
    return 60.0 * count / seconds if seconds else 0.0


@dataclass(frozen=True)
class ThroughputSizes:
    """How much work each run of ``bench --throughput`` times: enough that a worker's start-up (its
    render pipeline's compile, 6-11 s) is a small part of the run."""

    expert_per_type: int = 10
    """valid_seen episodes per task type the expert is evaluated on (70 with 10)."""
    vsgm_episodes: int = 10
    """valid_seen pick & place episodes the shipped VSGM checkpoint is evaluated on (its task)."""
    demos_per_type: int = 4
    """valid_seen trajectories per task type recorded as demos."""
    generated_per_type: int = 2
    """valid_seen episodes per task type generated (sampled, planned, expert-verified, written)."""

    def __post_init__(self):
        for name, value in vars(self).items():
            if value < 1:
                raise ValueError(f"throughput sizes must be at least 1, got {name}={value}")


@dataclass(frozen=True)
class ThroughputRun:
    """One timed run: ``items`` of a kind of work done by ``workers`` processes in ``seconds``,
    process and env start-up included (what a user waits for)."""

    work: str
    workers: int
    items: int
    unit: str
    seconds: float
    success_rate: float | None = None

    @property
    def per_minute(self) -> float:
        return _per_minute(self.items, self.seconds)

    def to_dict(self) -> dict:
        return {**vars(self), "per_minute": self.per_minute}


THROUGHPUT_WORKERS = (1, 2)
"""Worker counts of every throughput run: one, and one per core of a 2-core machine."""


def _evaluation_run(work: str, jobs: list, workers: int, ray_address: str | None = None) -> ThroughputRun:
    from vsgm_bench.evaluation.runner import run_jobs

    begin = time.perf_counter()
    results = run_jobs(jobs, workers, ray_address=ray_address)
    seconds = time.perf_counter() - begin
    return ThroughputRun(
        work, workers, len(results), "episodes", seconds, sum(r.episode.success for r in results) / len(results)
    )


def _generation_run(per_type: int, workers: int) -> ThroughputRun:
    import tempfile

    from vsgm_bench.tasks.episodes import generate_split

    with tempfile.TemporaryDirectory(prefix="vsgm-episodes-") as folder:
        begin = time.perf_counter()
        episodes = generate_split("valid_seen", per_type, out=Path(folder) / "valid_seen.json", workers=workers)
        seconds = time.perf_counter() - begin
    return ThroughputRun("episode generation", workers, len(episodes), "episodes", seconds)


def bench_throughput(sizes: ThroughputSizes = ThroughputSizes(), progress=None) -> dict:
    """Items per minute, with 1 and 2 workers, of the work that makes a benchmark round: the expert's
    evaluation on valid_seen (all task types; also on a one-machine Ray), the shipped VSGM
    checkpoint's on valid_seen pick & place, demo recording (``datasets.demo_throughput``) and
    episode generation (``tasks.episodes.generate_split`` into a temporary list); and each work's
    2-worker speed-up, measured in the same run."""
    from vsgm_bench.core.workers import RAY_LOCAL
    from vsgm_bench.data.demos import demo_throughput
    from vsgm_bench.evaluation.runner import RunSpec
    from vsgm_bench.tasks.definitions import TASK_TYPES

    expert = RunSpec(
        agent="expert",
        split="valid_seen",
        tasks=tuple(TASK_TYPES),
        episodes_per_type=sizes.expert_per_type,
        annotations=1,
    ).jobs()
    vsgm = RunSpec(
        agent="vsgm",
        split="valid_seen",
        tasks=("pick_and_place_simple",),
        episodes_per_type=sizes.vsgm_episodes,
        annotations=1,
    ).jobs()
    runs: list[ThroughputRun] = []

    def timed(run: ThroughputRun) -> None:
        runs.append(run)
        if progress is not None:
            progress()

    for workers in THROUGHPUT_WORKERS:
        timed(_evaluation_run("expert evaluation", expert, workers))
    timed(_evaluation_run("expert evaluation, Ray local", expert, max(THROUGHPUT_WORKERS), RAY_LOCAL))
    for workers in THROUGHPUT_WORKERS:
        timed(_evaluation_run("vsgm evaluation", vsgm, workers))
    for workers in THROUGHPUT_WORKERS:
        demo = demo_throughput(episodes_per_type=sizes.demos_per_type, workers=workers)
        timed(ThroughputRun("demo recording", workers, demo["recorded"], "trajectories", demo["seconds"]))
    for workers in THROUGHPUT_WORKERS:
        timed(_generation_run(sizes.generated_per_type, workers))
    return {"sizes": vars(sizes), "runs": [run.to_dict() for run in runs], "speedups": speedups(runs)}


THROUGHPUT_RUNS = 4 * len(THROUGHPUT_WORKERS) + 1
"""Timed runs of ``bench_throughput`` (for a progress bar): four kinds of work with each worker
count, and the expert's evaluation on Ray."""


def speedups(runs: list[ThroughputRun]) -> dict[str, float]:
    """Per kind of work timed with both ``THROUGHPUT_WORKERS``: the items per minute of the run with
    more workers over those of the run with fewer."""
    by_work = {(run.work, run.workers): run.per_minute for run in runs}
    one, two = THROUGHPUT_WORKERS
    return {
        work: by_work[(work, two)] / by_work[(work, one)]
        for work, workers in by_work
        if workers == one and (work, two) in by_work and by_work[(work, one)] > 0
    }


TRAINING_AGENTS = ("moca", "vsgm")
"""The agents ``bench --training`` trains side by side, the first being the reference of the ratios."""
WALL, CPU = "wall_s_per_1k_frames", "cpu_s_per_1k_frames"
"""The two speed figures of a training run (``TrainingRun``'s fields of those names)."""


@dataclass(frozen=True)
class TrainingSizes:
    """How much ``bench --training`` trains: every agent of ``TRAINING_AGENTS`` with its shipped
    configuration (sizes, one torch thread; its batch size, or each of ``batch_sizes``) on the same demos,
    in turn."""

    demos_per_type: int = 3
    """train trajectories per task type recorded when no demo folder is given (21 with 3, about 740
    frames)."""
    epochs: int = 3
    """Epochs of each training run (the CPU figure includes a run's set-up and checkpoint writes,
    which three epochs make a small part of)."""
    rounds: int = 2
    """Runs of each agent, alternating (moca, vsgm, moca, vsgm, ...), so that a change of the
    machine's load reaches both."""
    batch_sizes: tuple[int, ...] = ()
    """Trajectories per batch of each setting timed, every agent at each in turn within a round (per-step
    costs spread over more trajectories; the batch size is part of the training, not of its speed);
    empty: each configuration's own."""
    batchings: tuple[str, ...] = ()
    """How batches are formed in each setting timed (``agents.training.BATCHINGS``), every agent and batch
    size at each in turn; empty: each configuration's own."""

    def __post_init__(self):
        from vsgm_bench.agents.training import BATCHINGS

        counts = {name: value for name, value in vars(self).items() if name != "batchings"}
        for name, value in counts.items():
            for number in value if isinstance(value, tuple) else (value,):
                if number < 1:
                    raise ValueError(f"training sizes must be at least 1, got {name}={value}")
        unknown = [b for b in self.batchings if b not in BATCHINGS]
        if unknown:
            raise ValueError(f"unknown batchings {unknown}; choose from {', '.join(BATCHINGS)}")

    def settings(self) -> list[tuple[str | None, int | None, str]]:
        """(batching, batch size, agent) of each training run of a round, in the order they run; None:
        the configuration's own."""
        return list(itertools.product(self.batchings or (None,), self.batch_sizes or (None,), TRAINING_AGENTS))

    @property
    def runs(self) -> int:
        """Training runs in all (every round's ``settings``)."""
        return self.rounds * len(self.settings())


@dataclass(frozen=True)
class TrainingRun:
    """One timed training run of one agent."""

    agent: str
    batch_size: int
    """Trajectories per batch."""
    batching: str
    """How the batches were formed (``agents.training.BATCHINGS``)."""
    frames: int
    """Frames (expert steps) per epoch."""
    wall_s_per_1k_frames: tuple[float, ...]
    """Each epoch's wall-clock seconds per 1,000 frames, from the run's history (validation and
    checkpoint writes excluded)."""
    cpu_s_per_1k_frames: float
    """The process's CPU seconds over the whole run per 1,000 frames trained (its checkpoint writes
    included): less moved by other processes on the cores than wall-clock time."""
    train_loss: tuple[float, ...]
    """Each epoch's train loss: the same in every run of an agent, and a check that a faster
    version of the code computes what the previous one did."""

    @property
    def setting(self) -> str:
        """What the report's medians and ratios are keyed by: the agent, its batch size and, unless random,
        its batching (``vsgm batch 4``, ``vsgm batch 32 by length``)."""
        by = "" if self.batching == "random" else f" by {self.batching}"
        return f"{self.agent} batch {self.batch_size}{by}"

    @property
    def reference(self) -> tuple[int, str]:
        """The runs its ratio compares with: the first of ``TRAINING_AGENTS`` at the same batch size and batching."""
        return self.batch_size, self.batching


def time_training(
    train_set: list[Demonstration],
    prior: Data,
    node_dims: dict[str, int],
    feature_settings: dict,
    sizes: TrainingSizes = TrainingSizes(),
    progress=None,
) -> dict:
    """Trains each of ``TRAINING_AGENTS`` ``sizes.rounds`` times in turn on ``train_set`` with
    ``agents.training.train`` (``prior``, ``node_dims`` and ``feature_settings`` as it takes them), no
    validation set, into temporary folders, and reports seconds per 1,000 frames of each (wall clock
    per epoch, CPU per run), their medians and each agent's ratio to the first agent's medians, with
    the load average (``os.getloadavg``) before and after: compare ratios measured in one run, never
    figures of runs at different loads."""
    import os
    import tempfile

    from vsgm_bench.agents.training import TrainConfig, train

    frames = sum(d.steps for d in train_set)
    load_before = os.getloadavg()
    runs: list[TrainingRun] = []
    for _ in range(sizes.rounds):
        for batching, batch_size, agent in sizes.settings():
            config = TrainConfig.load(agent, epochs=sizes.epochs, batch_size=batch_size, batching=batching)
            with tempfile.TemporaryDirectory(prefix="vsgm-bench-train-") as out:
                begin = time.process_time()
                state = train(config, train_set, [], Path(out), prior, node_dims, feature_settings, progress=False)
                cpu = time.process_time() - begin
            history = state["history"]
            runs.append(
                TrainingRun(
                    agent,
                    config.batch_size,
                    config.batching,
                    frames,
                    tuple(h["seconds_per_1k_frames"] for h in history),
                    1000 * cpu / (frames * len(history)),
                    tuple(h["train_loss"] for h in history),
                )
            )
            if progress is not None:
                progress()
    return {
        "sizes": vars(sizes),
        "trajectories": len(train_set),
        "frames_per_epoch": frames,
        "load_average_before": list(load_before),
        "load_average_after": list(os.getloadavg()),
        "runs": [vars(run) for run in runs],
        **training_summary(runs),
    }


def training_summary(runs: list[TrainingRun]) -> dict:
    """Per setting (``TrainingRun.setting``, in the order the runs first give them) the median seconds per
    1,000 frames (wall over every epoch, CPU over every run), and its medians over those of the first of
    ``TRAINING_AGENTS`` at the same batch size and batching."""
    settings = {run.setting: run for run in runs}
    medians = {}
    for setting in settings:
        mine = [run for run in runs if run.setting == setting]
        medians[setting] = {
            WALL: float(np.median([seconds for run in mine for seconds in run.wall_s_per_1k_frames])),
            CPU: float(np.median([run.cpu_s_per_1k_frames for run in mine])),
        }
    reference = {
        run.reference: medians[setting] for setting, run in settings.items() if run.agent == TRAINING_AGENTS[0]
    }
    return {
        "median": medians,
        "ratio": {
            setting: {key: medians[setting][key] / reference[run.reference][key] for key in (WALL, CPU)}
            for setting, run in settings.items()
        },
        "targets": {"vsgm_s_per_1k_frames": 2.0},
    }


def bench_training(sizes: TrainingSizes = TrainingSizes(), data: Path | None = None, progress=None) -> dict:
    """``time_training`` on the demos of ``data`` (a ``vsgm-bench generate`` folder; its feature cache in
    ``data/features``, where ``vsgm-bench train`` keeps it, built when missing), or, with no folder, on
    ``sizes.demos_per_type`` train demos of every task type recorded into a temporary folder.

    Raises:
        ValueError: the agents' configurations ask for different features, or ``data`` is not a demo
            folder (from ``build_feature_cache``).
    """
    import tempfile

    from vsgm_bench.agents.features import TrajectoryFeatures, build_feature_cache, node_dims, prior_graph_data
    from vsgm_bench.agents.training import Demonstration, TrainConfig
    from vsgm_bench.data.demos import generate_demos

    settings = {TrainConfig.load(agent).feature_settings() for agent in TRAINING_AGENTS}
    if len(settings) != 1:
        raise ValueError(f"the configurations of {', '.join(TRAINING_AGENTS)} ask for different features: {settings}")
    (feature_settings,) = settings
    with tempfile.TemporaryDirectory(prefix="vsgm-bench-demos-") as folder:
        if data is None:
            data = Path(folder) / "train"
            generate_demos("train", data, None, sizes.demos_per_type, progress=False)
        paths = build_feature_cache(data, data / "features", feature_settings, progress=False)
        train_set = [Demonstration.first(TrajectoryFeatures.load(path)) for path in paths]
    prior = prior_graph_data()
    dims = node_dims(prior, train_set[0].features)
    report = time_training(train_set, prior, dims, feature_settings.to_dict(), sizes, progress)
    report["data"] = None if data.is_relative_to(folder) else str(data)
    return report


def _training_lines(training: dict) -> list[str]:
    reference = TRAINING_AGENTS[0]
    load = (training["load_average_before"][0], training["load_average_after"][0])
    lines = [
        "",
        f"| training ({training['trajectories']} trajectories, {training['frames_per_epoch']} frames per epoch, "
        f"load {load[0]:.1f} -> {load[1]:.1f}) | wall s per 1k frames | CPU s per 1k frames | wall / {reference} "
        f"| CPU / {reference} |",
        "|---|---|---|---|---|",
    ]
    for agent, figures in training["median"].items():
        ratio = training["ratio"][agent]
        lines.append(f"| {agent} | {figures[WALL]:.2f} | {figures[CPU]:.2f} | {ratio[WALL]:.2f}x | {ratio[CPU]:.2f}x |")
    return lines


def _agent_lines(bench: dict) -> list[str]:
    episodes = f"{bench['episodes']} episode{'s' * (bench['episodes'] != 1)}"
    track = bench.get("track", Track.ORACLE)
    perception = f", {bench['perception']} perception" if bench.get("perception") else ""
    rows = [(f"{bench['agent']} act()", bench["act"])]
    if "sgg" in bench:
        rows.append(("SGG predict()", bench["sgg"]))
    return [
        "",
        f"| agent ({bench['agent']}, {track} track{perception}, {episodes}) | median | p95 | n |",
        "|---|---|---|---|",
        *(f"| {label} | {s['median_ms']:.3f} ms | {s['p95_ms']:.3f} ms | {s['n']} |" for label, s in rows),
    ]


def _remote_lines(bench: dict) -> list[str]:
    load = (bench["load_average_before"][0], bench["load_average_after"][0])
    rows = [("in process", bench["in_process"]), ("served on 127.0.0.1", bench["remote"])]
    return [
        "",
        f"| {bench['agent']} act() ({bench['track']} track, {bench['episodes']} episodes, load {load[0]:.1f} -> "
        f"{load[1]:.1f}) | median | p95 | n |",
        "|---|---|---|---|",
        *(f"| {label} | {s['median_ms']:.3f} ms | {s['p95_ms']:.3f} ms | {s['n']} |" for label, s in rows),
        f"| served / in process (median) | {bench['ratio']:.2f}x (+{bench['overhead_ms']:.3f} ms per step; "
        f"same results: {'yes' if bench['same_results'] else 'NO'}) | | |",
    ]


def _throughput_lines(throughput: dict) -> list[str]:
    speedups = throughput["speedups"]
    lines = [
        "",
        "| throughput (valid_seen) | workers | done | seconds | per minute | 2-worker speed-up |",
        "|---|---|---|---|---|---|",
    ]
    for run in throughput["runs"]:
        shown = run["workers"] == max(THROUGHPUT_WORKERS) and run["work"] in speedups
        speedup = f"{speedups[run['work']]:.2f}x" if shown else ""
        lines.append(
            f"| {run['work']} | {run['workers']} | {run['items']} {run['unit']} | {run['seconds']:.1f} | "
            f"{run['per_minute']:.1f} | {speedup} |"
        )
    return lines


def report_table(report: dict) -> str:
    """Markdown table of a benchmark report (README / docs), with the agent, remote-agent and
    throughput sections when the report has them."""
    rows = [
        ("navigation step", "navigation", "ms"),
        ("interaction step (all)", "interaction", "ms"),
        ("interaction step (succeeded)", "interaction_succeeded", "ms"),
        ("reset, new floor plan", "reset_new_plan", "ms"),
        ("reset, same floor plan", "reset_same_plan", "ms"),
        ("PickCube-v1 step (same camera)", "pickcube", "ms"),
    ]
    lines = ["| operation | median | p95 | n |", "|---|---|---|---|"]
    for label, key, unit in rows:
        s = report["stats"][key]
        lines.append(f"| {label} | {s['median_ms']:.1f} {unit} | {s['p95_ms']:.1f} {unit} | {s['n']} |")
    lines.append(f"| navigation / PickCube (median) | {report['ratio_navigation_to_pickcube']:.2f}x | | |")
    lines.append(f"| interaction / PickCube (median) | {report['ratio_interaction_to_pickcube']:.2f}x | | |")
    if "agent" in report:
        lines += _agent_lines(report["agent"])
    if "remote" in report:
        lines += _remote_lines(report["remote"])
    if "throughput" in report:
        lines += _throughput_lines(report["throughput"])
    if "training" in report:
        lines += _training_lines(report["training"])
    return "\n".join(lines)
