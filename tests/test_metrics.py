"""ALFRED's aggregates on hand-built results whose numbers are worked out here, and how the evaluator
counts t under each accounting."""

from __future__ import annotations

import json
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from typer.testing import CliRunner

import vsgm_bench  # noqa: F401
from vsgm_bench.agents.base import AgentDebug, AgentRequirements
from vsgm_bench.cli import app
from vsgm_bench.envs.actions import Action
from vsgm_bench.evaluation.low import evaluate_episode
from vsgm_bench.evaluation.metrics import (
    Accounting,
    EpisodeResult,
    SubgoalResult,
    accounting_of,
    aggregate,
    aggregate_by_type,
    aggregate_subgoals,
)


def result(kind, success, s, ts, expert, steps, name="e"):
    return EpisodeResult(name, kind, success, s, ts, expert, steps)


RESULTS = [
    result("pick_and_place_simple", True, 1, 1, 10, 20, "a"),  # weight min(1, 10/20) = 0.5
    result("pick_and_place_simple", False, 0, 1, 30, 15, "b"),  # weight 1
    result("pick_heat_then_place_in_recep", True, 3, 3, 20, 20, "c"),  # weight 1
    result("pick_heat_then_place_in_recep", False, 2, 3, 40, 80, "d"),  # weight 0.5
]


def test_success_rate_and_micro_averaged_goal_conditions():
    report = aggregate(RESULTS)
    assert report["sr"] == pytest.approx(2 / 4)
    # micro average: (1 + 0 + 3 + 2) / (1 + 1 + 3 + 3) = 6/8, not the mean of ratios (1 + 0 + 1 + 2/3)/4
    assert report["gc"] == pytest.approx(6 / 8)
    assert report["gc"] != pytest.approx((1 + 0 + 1 + 2 / 3) / 4)


def test_path_length_weighting_by_expert_length():
    report = aggregate(RESULTS)
    total = 10 + 30 + 20 + 40
    # PLW SR: successes a (0.5 * 10) and c (1 * 20)
    assert report["plw_sr"] == pytest.approx((0.5 * 10 + 1.0 * 20) / total)
    # PLW GC: a 1*0.5*10, b 0, c 1*1*20, d (2/3)*0.5*40
    assert report["plw_gc"] == pytest.approx((5 + 0 + 20 + (2 / 3) * 0.5 * 40) / total)


def test_per_type_breakdown_and_zero_step_episodes():
    report = aggregate_by_type(RESULTS)
    assert set(report) == {"pick_and_place_simple", "pick_heat_then_place_in_recep", "all"}
    assert report["pick_heat_then_place_in_recep"]["gc"] == pytest.approx(5 / 6)
    assert report["pick_and_place_simple"]["plw_sr"] == pytest.approx(5 / 40)
    assert result("x", True, 1, 1, 5, 0).path_weight == 1.0
    assert aggregate([])["episodes"] == 0


def test_subgoal_aggregates():
    results = [
        SubgoalResult("a", 0, "GotoLocation", True, 10, 20),
        SubgoalResult("a", 1, "PickupObject", True, 1, 1),
        SubgoalResult("b", 0, "GotoLocation", False, 8, 50),
    ]
    report = aggregate_subgoals(results)
    assert report["GotoLocation"]["sr"] == pytest.approx(0.5)
    assert report["GotoLocation"]["plw_sr"] == pytest.approx((0.5 * 10) / (10 + 8))
    assert report["PickupObject"]["plw_sr"] == pytest.approx(1.0)
    assert report["all"]["evaluations"] == 3


# ---------------------------------------------------------------------------------------------- t at the edges

STOPPED = result("pick_heat_then_place_in_recep", False, 0, 3, 30, 0, "z")
"""First action Stop: t = 0, no condition met of 3, L* = 30."""


def test_a_first_action_stop_is_kept_by_the_benchmark_and_dropped_by_alfred():
    """Episodes a (success, 1/1, L* 10, t 20) and z (Stop first: 0/3, L* 30, t 0).

    Benchmark: z is scored with t = 1, weight min(1, 30/1) = 1, and kept: SR = 1/2,
    GC = (1 + 0)/(1 + 3) = 1/4, PLW SR = (1 · 0.5 · 10 + 0)/(10 + 30) = 5/40,
    PLW GC = (1 · 0.5 · 10 + 0 · 1 · 30)/40 = 5/40.
    ALFRED: min(1, 30/0) raises ZeroDivisionError before z is logged, so z is in no sum:
    SR = 1/1, GC = 1/1, PLW SR = PLW GC = 0.5 · 10 / 10 = 0.5; one episode dropped."""
    a = RESULTS[0]
    benchmark = aggregate([a, STOPPED])
    assert benchmark == pytest.approx(
        {"episodes": 2, "dropped": 0, "sr": 1 / 2, "gc": 1 / 4, "plw_sr": 5 / 40, "plw_gc": 5 / 40}
    )
    assert STOPPED.path_weight == 1.0 and not STOPPED.dropped
    alfred = [replace(a, accounting=Accounting.ALFRED), replace(STOPPED, accounting=Accounting.ALFRED)]
    assert alfred[1].dropped and not alfred[0].dropped
    assert aggregate(alfred) == pytest.approx(
        {"episodes": 1, "dropped": 1, "sr": 1.0, "gc": 1.0, "plw_sr": 0.5, "plw_gc": 0.5}
    )
    with pytest.raises(ValueError, match="dropped by ALFRED's accounting"):
        _ = alfred[1].path_weight
    assert aggregate(alfred[1:]) == {"episodes": 0, "dropped": 1, "sr": 0.0, "gc": 0.0, "plw_sr": 0.0, "plw_gc": 0.0}
    assert aggregate_by_type(alfred)["pick_heat_then_place_in_recep"]["dropped"] == 1


def test_the_action_that_reaches_max_fails_is_not_in_alfreds_t():
    """25 actions executed, the 25th the 10th failure: ALFRED breaks before ``t += 1``, t = 24;
    the benchmark counts it, t = 25. With L* = 12 and GC 1/2 (failed), PLW GC is
    0.5 · min(1, 12/25) · 12 = 0.5 · 0.48 · 12 = 2.88 against 0.5 · min(1, 12/24) · 12 = 3.0.
    An episode that ends otherwise (Stop, 1000 steps) has the same t in both."""
    assert Accounting.BENCHMARK.steps(25, failed_out=True) == 25
    assert Accounting.ALFRED.steps(25, failed_out=True) == 24
    assert Accounting.ALFRED.steps(10, failed_out=True) == 9, "ten failures in a row: t = 9"
    assert Accounting.ALFRED.steps(25, failed_out=False) == Accounting.BENCHMARK.steps(25, failed_out=False) == 25
    benchmark = result("pick_two_obj_and_place", False, 1, 2, 12, 25)
    alfred = replace(benchmark, steps=24, accounting=Accounting.ALFRED)
    assert benchmark.plw_gc == pytest.approx(2.88) and alfred.plw_gc == pytest.approx(3.0)


def test_accountings_are_never_pooled():
    with pytest.raises(ValueError, match="different accountings"):
        aggregate([RESULTS[0], replace(RESULTS[1], accounting=Accounting.ALFRED)])
    assert accounting_of([]) is Accounting.BENCHMARK


def test_rows_round_trip_and_rows_without_an_accounting_are_the_benchmarks():
    """Rows written before accountings existed (the runs behind docs/RESULTS.md) load as the
    benchmark's; a dropped row has no PLW scores (ALFRED logs none)."""
    old = {k: v for k, v in RESULTS[0].to_dict().items() if k not in ("accounting", "dropped")}
    assert (
        EpisodeResult.from_dict(old) == RESULTS[0] and EpisodeResult.from_dict(old).accounting is Accounting.BENCHMARK
    )
    dropped = replace(STOPPED, accounting=Accounting.ALFRED)
    row = json.loads(json.dumps(dropped.to_dict()))
    assert row["accounting"] == "alfred" and row["dropped"] and row["plw_success"] is None and row["plw_gc"] is None
    assert EpisodeResult.from_dict(row) == dropped and EpisodeResult.from_dict(row).accounting is Accounting.ALFRED


# ---------------------------------------------------------------------------------------------- the evaluator's t


class _Scripted:
    """An agent that repeats one action: Stop (t = 0), or a Pickup with an empty mask, which fails."""

    requirements = AgentRequirements(frozenset())

    def __init__(self, action: Action):
        self.action = action

    def reset(self, task) -> None:
        pass

    def act(self, obs):
        mask = np.zeros((300, 300), bool) if self.action == Action.PickupObject else None
        return {"action": int(self.action), "mask": mask}

    def debug_state(self) -> AgentDebug:
        return AgentDebug()


@pytest.fixture(scope="module")
def pick_place():
    env = gym.make("VSGM-PickPlace-v0", split="valid_seen").unwrapped
    yield env
    env.close()


def test_the_evaluator_counts_t_by_its_accounting(pick_place):
    """Ten failed pickups end the episode: the benchmark's t = 10, ALFRED's t = 9. A Stop first:
    t = 0 in both; the benchmark keeps the episode, ALFRED's accounting drops it."""
    failing = {a: evaluate_episode(pick_place, _Scripted(Action.PickupObject), 0, accounting=a) for a in Accounting}
    assert failing[Accounting.BENCHMARK].steps == pick_place.max_fails == 10
    assert failing[Accounting.ALFRED].steps == 9 and failing[Accounting.ALFRED].accounting is Accounting.ALFRED
    stopped = {a: evaluate_episode(pick_place, _Scripted(Action.Stop), 0, accounting=a) for a in Accounting}
    assert stopped[Accounting.BENCHMARK].steps == stopped[Accounting.ALFRED].steps == 0
    assert not stopped[Accounting.BENCHMARK].dropped and stopped[Accounting.ALFRED].dropped
    assert evaluate_episode(pick_place, _Scripted(Action.Stop), 0, accounting="alfred").dropped


def test_run_carries_the_accounting_into_results_json(tmp_path):
    runner = CliRunner()
    out = tmp_path / "run"
    args = ["run", "--agent", "expert", "--tasks", "VSGM-PickPlace-v0", "--episodes", "1", "--annotations", "1"]
    args += ["--out", str(out)]
    result = runner.invoke(app, [*args, "--accounting", "alfred"])
    assert result.exit_code == 0, result.output
    report = json.loads((out / "results.json").read_text())
    assert report["config"]["accounting"] == "alfred" and report["episodes"][0]["accounting"] == "alfred"
    assert report["aggregates"]["all"] == {
        "episodes": 1,
        "dropped": 0,
        "sr": 1.0,
        "gc": 1.0,
        "plw_sr": 1.0,
        "plw_gc": 1.0,
    }
    assert "t counted as ALFRED's eval_task.py: 0 episode(s) dropped" in result.output
    result = runner.invoke(app, ["report", str(out), "--out", str(tmp_path / "report")])
    assert result.exit_code == 0 and "| expert (valid_seen, ALFRED accounting) |" in result.output, result.output
    result = runner.invoke(app, [*args, "--accounting", "thor"])
    assert result.exit_code == 2 and "unknown accounting 'thor'; choose from benchmark, alfred" in result.output
    assert "Traceback" not in result.output
