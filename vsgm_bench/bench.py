"""The speed benchmark of the household world (``vsgm-bench bench``).

Measures, with one torch thread and the head camera at the given resolution (RGB + depth +
segmentation): step time of navigation and of interaction actions (median and p95), reset time for
a new floor plan (a scene rebuild) and for a new episode on the same plan, and ManiSkill's own
``PickCube-v1`` stepped with the same camera resolution in the same process, so that the ratios
compare like with like on a shared, noisy machine. Numbers are written down, never asserted.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from vsgm_bench.envs.actions import Action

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


def bench_world(floor_plans: list[int], steps: int, width: int, height: int, seed: int, timings: Timings,
                progress=None) -> None:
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

    env = gym.make("PickCube-v1", obs_mode="rgb+depth+segmentation", sim_backend="physx_cpu",
                   render_backend="cpu", sensor_configs=dict(width=width, height=height))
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
    stats = {name: _stats(getattr(timings, name))
             for name in ("navigation", "interaction", "interaction_succeeded", "reset_new_plan",
                          "reset_same_plan", "pickcube")}
    pickcube = stats["pickcube"]["median_ms"]
    return {
        "resolution": [width, height],
        "stats": stats,
        "first_make_s": timings.first_make,
        "interaction_success_rate": len(timings.interaction_succeeded) / max(len(timings.interaction), 1),
        "ratio_navigation_to_pickcube": stats["navigation"]["median_ms"] / pickcube,
        "ratio_interaction_to_pickcube": stats["interaction"]["median_ms"] / pickcube,
        "targets": {"navigation_median_ms": 20, "interaction_median_ms": 60, "reset_new_plan_s": 2.0,
                    "ratio_navigation": 0.5, "ratio_interaction": 1.5},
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


def report_table(report: dict) -> str:
    """Markdown table of a benchmark report (README / docs)."""
    rows = [("navigation step", "navigation", "ms"), ("interaction step (all)", "interaction", "ms"),
            ("interaction step (succeeded)", "interaction_succeeded", "ms"),
            ("reset, new floor plan", "reset_new_plan", "ms"), ("reset, same floor plan", "reset_same_plan", "ms"),
            ("PickCube-v1 step (same camera)", "pickcube", "ms")]
    lines = ["| operation | median | p95 | n |", "|---|---|---|---|"]
    for label, key, unit in rows:
        s = report["stats"][key]
        lines.append(f"| {label} | {s['median_ms']:.1f} {unit} | {s['p95_ms']:.1f} {unit} | {s['n']} |")
    lines.append(f"| navigation / PickCube (median) | {report['ratio_navigation_to_pickcube']:.2f}x | | |")
    lines.append(f"| interaction / PickCube (median) | {report['ratio_interaction_to_pickcube']:.2f}x | | |")
    return "\n".join(lines)

