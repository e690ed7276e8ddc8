"""The paired difference of two rows as a two-level bootstrap (issue 34, item 4): each row's seeds
resampled independently, the episodes jointly for both rows, each with all its annotations."""

from __future__ import annotations

import json
from dataclasses import replace
from itertools import product

import numpy as np
import pytest

from vsgm_bench.evaluation.metrics import EpisodeResult
from vsgm_bench.results import SplitRuns, paired_difference, results_markdown, summarise_runs


def _runs(outcomes: dict[int, dict[int, list[bool]]]) -> SplitRuns:
    """seed -> episode -> its outcomes (one per annotation)."""
    return SplitRuns(
        episodes={
            seed: [
                replace(EpisodeResult(f"valid_seen/e/{i}", "pick_and_place_simple", s, int(s), 1, 10, 20), repeat_idx=k)
                for i, values in per_episode.items()
                for k, s in enumerate(values)
            ]
            for seed, per_episode in outcomes.items()
        }
    )


NONE = _runs({1: {0: [False], 1: [False]}, 2: {0: [False], 1: [False]}})
"""A baseline of 2 seeds x 2 episodes that never succeeds: the difference is the other row's SR."""
OTHER = _runs({1: {0: [True], 1: [False]}, 2: {0: [True], 1: [True]}})
"""Seed 1 solves episode 0 only, seed 2 both."""


def test_the_two_level_interval_is_worked_by_hand():
    """OTHER's SR over every (seed draw, episode draw), each of the 4 x 4 ordered draws equally likely:

    | seeds \\ episodes | (0, 0) | (0, 1) or (1, 0) | (1, 1) |
    |---|---|---|---|
    | (1, 1)           | 1      | 1/2              | 0      |
    | (1, 2) or (2, 1) | 1      | 3/4              | 1/2    |
    | (2, 2)           | 1      | 1                | 1      |

    SR 0 has probability 1/4 * 1/4 = 1/16 and SR 1 has 1/16 + 1/8 + 1/4 = 7/16, both above 2.5%:
    the interval is [0, 1] around the estimate 3/4. Pooling the seeds (an episode's rate over both,
    episodes resampled) would give [1/2, 1]: resampling the seeds widens it."""
    table = {
        (a, b, e, f): np.mean([[[True, False], [True, True]][s - 1][x] for s in (a, b) for x in (e, f)])
        for a, b, e, f in product((1, 2), (1, 2), (0, 1), (0, 1))
    }
    values = sorted(table.values())
    assert values.count(0.0) / len(values) == 1 / 16 and values.count(1.0) / len(values) == 7 / 16
    difference = paired_difference(NONE, OTHER, resamples=4000)
    assert difference.sr == (0.75, 0.0, 1.0)
    assert difference.episodes == 2 and difference.seeds == (2, 2) and difference.seeds_resampled


def test_the_episode_draw_is_shared_by_both_rows():
    """Both rows solve exactly the same evaluations: every joint episode draw gives them the same SR,
    so the difference is 0 with no width (independent episode draws would spread it)."""
    same = _runs({1: {0: [True, True], 1: [False, True], 2: [False, False]}})
    assert paired_difference(same, same, resamples=500).sr == (0.0, 0.0, 0.0)


def test_one_seed_per_row_resamples_the_episodes_with_their_annotations():
    """Episode 0 gains 2 of 2 annotations, episode 1 none: the episode draws give +1, +1/2, +1/2 and 0."""
    mixed = _runs({1: {0: [True, True], 1: [False, False]}})
    none = _runs({1: {0: [False, False], 1: [False, False]}})
    difference = paired_difference(none, mixed, resamples=1000)
    assert difference.sr == (0.5, 0.0, 1.0) and difference.seeds == (1, 1) and not difference.seeds_resampled


def test_only_the_episodes_every_seed_of_both_rows_evaluated_are_compared():
    partial = _runs({1: {0: [True], 1: [True]}, 2: {0: [True]}})
    assert paired_difference(NONE, partial, resamples=200).episodes == 1
    with pytest.raises(ValueError, match="share no episode that every seed of both evaluated"):
        paired_difference(NONE, _runs({1: {5: [True]}}))


def test_a_seeded_bootstrap_is_reproducible_and_the_seed_matters():
    first, again = (paired_difference(NONE, OTHER, resamples=300, seed=7) for _ in range(2))
    assert first == again
    skewed = _runs({1: {i: [i % 3 == 0] for i in range(12)}, 2: {i: [i % 2 == 0] for i in range(12)}})
    base = _runs({1: {i: [i % 4 == 0] for i in range(12)}, 2: {i: [False] for i in range(12)}})
    intervals = {paired_difference(base, skewed, resamples=300, seed=s).sr for s in (1, 2, 3)}
    assert len(intervals) > 1, "other bootstrap seeds draw other resamples"


def test_the_paired_table_says_the_seeds_were_resampled():
    summary = summarise_runs({"moca": {"valid_seen": NONE}, "vsgm": {"valid_seen": OTHER}}, 400, paired="moca")
    assert summary["vsgm"]["valid_seen"]["paired"]["seeds"] == [2, 2]
    text = results_markdown(summary)
    assert "two-level bootstrap: each row's seeds resampled independently, the episodes jointly" in text
    assert "| VSGM (all SGs + map) | +75.0 [+0.0, +100.0] (2) |" in text
    single = {"moca": {"valid_seen": _runs({1: {0: [False]}})}, "vsgm": {"valid_seen": _runs({1: {0: [True]}})}}
    assert "one seed per row: the episodes resampled" in results_markdown(summarise_runs(single, 200, paired="moca"))


A_SPREAD = _runs({1: {0: [True], 1: [False]}, 2: {0: [False], 1: [False]}})
B_SPREAD = _runs({1: {0: [True], 1: [True]}, 2: {0: [True], 1: [False]}})
"""Two rows whose seeds differ (task success 1/2 and 0; 1 and 1/2) but whose pooled difference is +1/2
on both episodes."""


def test_the_seed_projection_is_worked_by_hand():
    """Each row's seeds: SR 1/2 and 0 (A), 1 and 1/2 (B): σ² = 1/8 each. Pooled per episode, A (1/2, 0)
    and B (1, 1/2): the difference is 1/2 on both episodes, no variance. Within an episode the seeds'
    variance is 1/2 on one episode and 0 on the other in each row (mean 1/4), over 2 seeds x 2 episodes:
    1/16 a row, 1/8 in all, more than the 0 between: the floor is 0. So half-width(n) =
    1.96 · sqrt(1/4 / n): at 6 seeds 1.96 x 0.2041 = 0.400; for ±0.05, n >= 1/4 / (0.05/1.96)² = 384.1: 385."""
    projection = paired_difference(A_SPREAD, B_SPREAD, resamples=200).projection
    assert projection.seed_sd == pytest.approx((np.sqrt(1 / 8), np.sqrt(1 / 8)))
    assert projection.floor == 0.0 and projection.episodes == 2
    assert projection.half_width(6) == pytest.approx(1.959964 * np.sqrt(1 / 24))
    assert projection.seeds_for(0.05) == 385
    assert projection.seeds_for(projection.half_width(6)) == 6


def test_a_floor_wider_than_the_target_asks_for_episodes_not_seeds():
    """Seeds identical within each row (σ = 0): A solves episode 0 of 4, B episodes 0 and 1. The
    differences (0, 1, 0, 0) have variance 1/4, over 4 episodes 1/16: the floor is 1/4, so ±0.05 takes
    no seed count, but 4 x (1/16) / (0.05/1.96)² = 384.1 -> 385 episodes of this spread; ±0.5 takes 1 seed."""
    a = _runs({s: {0: [True], 1: [False], 2: [False], 3: [False]} for s in (1, 2)})
    b = _runs({s: {0: [True], 1: [True], 2: [False], 3: [False]} for s in (1, 2)})
    projection = paired_difference(a, b, resamples=200).projection
    assert projection.seed_sd == (0.0, 0.0) and projection.floor == pytest.approx(0.25)
    assert projection.seeds_for(0.05) is None and projection.episodes_for(0.05) == 385
    assert projection.seeds_for(0.5) == 1
    summary = summarise_runs({"moca": {"valid_seen": a}, "vsgm": {"valid_seen": b}}, 200, paired="moca")
    text = results_markdown(summary)
    assert (
        "| VSGM (all SGs + map) | valid_seen | 2, 2 | 0.0, 0.0 | ±49.0 | ±49.0 | none: the floor is wider; ~385" in text
    )
    assert results_markdown(json.loads(json.dumps(summary))) == text, "a results.json renders the same table"


def test_two_seeds_that_score_alike_on_different_episodes_still_project_a_spread():
    """A's seeds solve 1 of 2 episodes each, not the same one: their task successes agree (variance 0)
    but within each episode the seeds differ (variance 1/2 each, W = 1/2), so σ_A = sqrt(W / E) =
    sqrt(1/4) = 1/2. B never succeeds (σ 0). Pooled, A is 1/2 on both episodes: the floor is 0, and
    half-width(n) = 1.96 · sqrt(1/4 / n), at 2 seeds ±0.69."""
    a = _runs({1: {0: [True], 1: [False]}, 2: {0: [False], 1: [True]}})
    projection = paired_difference(NONE, a, resamples=200).projection
    assert projection.seed_sd == (0.0, pytest.approx(0.5)) and projection.floor == 0.0
    assert projection.half_width(2) == pytest.approx(1.959964 * np.sqrt(1 / 8))


def test_one_seed_in_a_row_projects_nothing():
    assert paired_difference(_runs({1: {0: [False], 1: [False]}}), OTHER, resamples=200).projection is None
    summary = summarise_runs(
        {"moca": {"valid_seen": _runs({1: {0: [False]}})}, "vsgm": {"valid_seen": OTHER}}, 200, paired="moca"
    )
    assert "Seeds a row for" not in results_markdown(summary)
