"""The paper's experiments as tables: runs of every configuration and seed, summarised with 95%
confidence intervals, beside the VSGM paper's numbers (``vsgm-bench results``).

Layout read: ``RUNS/<row>-s<seed>/<split>/results.json`` — one training run per ``<row>-s<seed>``
folder (``<row>`` is a training config name, e.g. ``moca`` or ``vsgm_prior``) and one
``vsgm-bench run`` per split inside it. A row's score pools every (seed, evaluation) pair; its 95%
interval is a hierarchical bootstrap that resamples seeds, then listed episodes within each drawn
seed, each drawn with all of its evaluations (one per annotation, ALFRED's ``repeat_idx``; its
subgoals), and recomputes the metric exactly as ``metrics.aggregate`` does (SR, micro-averaged GC,
path-length-weighted scores), so that seed-to-seed and episode-to-episode variation both count and
three annotations of one episode count as one episode's evidence, not three.
Each row and split is of one track (``agents.base.Track``, results.json's ``config.track``): the
tables name it, and a row whose runs mix tracks is refused. The skill and text levels are tracks
of their own (their observation is the level's: ../shared/DESIGN.md's track table), and their
rows are scored in ALFRED's terms as the low level's are (``alfred_view``).
"""

from __future__ import annotations

import json
import re
from collections import defaultdict
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from vsgm_bench.agents.base import Track
from vsgm_bench.evaluation.metrics import (
    Accounting,
    EpisodeResult,
    SubgoalResult,
    accounting_of,
    aggregate,
    aggregate_subgoals,
)
from vsgm_bench.evaluation.runner import (
    MANIFEST_KEY,
    RESULTS_NAME,
    SUBGOAL_COLUMNS,
    TIMING_KEY,
    RunTiming,
    is_skill_level,
)
from vsgm_bench.evaluation.skill import SkillEpisodeResult

T = TypeVar("T")

RUN_FOLDER = re.compile(r"^(?P<row>.+)-s(?P<seed>\d+)$")
SPLITS_SHOWN = ("valid_seen", "valid_unseen", "tests_seen", "tests_unseen")
EPISODE_METRICS = ("sr", "gc", "plw_sr", "plw_gc")
TARGET_HALF_WIDTH = 0.05
"""The paired difference's 95% half-width that issue 34 asks the headline comparisons for (±5 points)."""
HEADLINE_SEEDS = 6
"""The seeds a row issue 34 asks of the headline rows (MOCA, VSGM, VSGM •*): the projection's other column."""
Z95 = 1.959964
"""The standard normal's 97.5th percentile: a 95% interval is ±Z95 standard errors."""
PAPER_SCOPE = ("pick_and_place_simple",)
"""The task types the paper's numbers are for; runs over other types are shown without them."""

ROW_TITLES = {
    "seq2seq": "Seq2Seq+PM",
    "moca": "MOCA",
    "moca_sgg": "MOCA + SGG",
    "vsgm_prior": "MOCA + prior SG",
    "vsgm_prior_current": "MOCA + prior + current SG",
    "vsgm_global": "MOCA + global SG",
    "vsgm_graphs": "MOCA + all three SGs",
    "vsgm": "VSGM (all SGs + map)",
    "vsgm_sgg": "VSGM + SGG",
}
"""Rows in the paper's order (Table 2, then Table 4's ablations); a ``_sgg`` row is its namesake
with the learned SGG's perception (evaluated in the rgbd track, docs/SGG.md)."""

PAPER_MOCA = {"valid_seen": (5, 5), "valid_unseen": (0, 0), "subgoals_seen": (40, 65, 6), "table4_task": 2}
"""Table 2's MOCA row: MOCA as published, its interaction masks from its own Mask R-CNN."""

PAPER_VSGM = {"valid_seen": (15, 15), "valid_unseen": (1, 1), "subgoals_seen": (54, 60, 16)}
"""Table 2's "VSGM •*" row: semantic graphs and map from the paper's SGG model (the "*")."""

PAPER = {
    "seq2seq": {"valid_seen": (0, 0), "valid_unseen": (0, 0), "subgoals_seen": (20, 31, 64)},
    "moca": PAPER_MOCA,
    "moca_sgg": PAPER_MOCA,
    "vsgm_global": {"table4_task": 6},
    "vsgm_prior": {"table4_task": 6},
    "vsgm_prior_current": {"table4_task": 5},
    "vsgm_graphs": {"table4_task": 8},
    "vsgm": PAPER_VSGM,
    "vsgm_sgg": PAPER_VSGM,
}
"""The VSGM paper's pick & place numbers (%): Table 2 Task (GC) seen/unseen and seen subgoal
Goto/Pickup/Put; Table 4's task success of the graph ablations (seen). The paper measured MOCA
and VSGM with learned perception only: the oracle-track ``moca`` and ``vsgm`` rows are set beside
the same numbers as their ``_sgg`` rows, which are the like-for-like comparison."""


@dataclass
class SplitRuns:
    """One row's evaluations of one split: per seed, its episode and subgoal results."""

    episodes: dict[int, list[EpisodeResult]] = field(default_factory=dict)
    subgoals: dict[int, list[SubgoalResult]] = field(default_factory=dict)
    tracks: dict[int, str] = field(default_factory=dict)
    """Per seed, the run's track (an oracle run when results.json predates the tracks)."""
    manifests: dict[int, dict] = field(default_factory=dict)
    """Per seed, results.json's manifest (``runner.Manifest``'s values; {} before manifests)."""
    timings: dict[int, RunTiming] = field(default_factory=dict)
    """Per seed, how long its run evaluated (results.json's ``timing``); absent for files written before it."""
    checkpoints: dict[int, str | None] = field(default_factory=dict)
    """Per seed, the SHA-256 of the checkpoint its run evaluated (its manifest's, else its ``config``'s,
    which named it before manifests came; None: the run evaluated none); absent where neither says."""


def load_runs(root: Path) -> dict[str, dict[str, SplitRuns]]:
    """row -> split -> SplitRuns, from ``root/<row>-s<seed>/<split>/results.json``."""
    rows: dict[str, dict[str, SplitRuns]] = defaultdict(lambda: defaultdict(SplitRuns))
    for path in sorted(root.glob(f"*/*/{RESULTS_NAME}")):
        match = RUN_FOLDER.match(path.parent.parent.name)
        if match is None:
            continue
        report = json.loads(path.read_text())
        config = report["config"]
        runs = rows[match["row"]][config["split"]]
        seed = int(match["seed"])
        try:
            runs.episodes[seed] = episode_results(report)
        except ValueError as err:
            raise ValueError(f"{path}: {err}") from None
        runs.subgoals[seed] = [SubgoalResult.from_dict(row) for row in report.get("subgoal_results", [])]
        runs.tracks[seed] = run_track(config)
        runs.manifests[seed] = report.get(MANIFEST_KEY, {})
        if TIMING_KEY in report:
            runs.timings[seed] = RunTiming.from_dict(report[TIMING_KEY])
        stated = next((source for source in (runs.manifests[seed], config) if "checkpoint_sha256" in source), None)
        if stated is not None:
            runs.checkpoints[seed] = stated["checkpoint_sha256"]
    return {row: dict(splits) for row, splits in rows.items()}


def run_track(config: dict) -> str:
    """The track a run's results are tabled under, from results.json's ``config``: its track at the low
    level (an oracle run when the config predates the tracks), its level's name at the skill and text
    levels, whose observation is the level's own."""
    return config["level"] if is_skill_level(config) else Track(config.get("track", Track.ORACLE)).value


def episode_results(report: dict) -> list[EpisodeResult]:
    """A results.json's rows as ALFRED's episode results: the low level's as written, the skill and
    text levels' through ``alfred_view``."""
    if not is_skill_level(report["config"]):
        return [EpisodeResult.from_dict(row) for row in report["episodes"]]
    return [alfred_view(SkillEpisodeResult.from_dict(row)) for row in report["episodes"]]


def alfred_view(result: SkillEpisodeResult) -> EpisodeResult:
    """A skill- or text-level episode in ALFRED's terms, so that Task SR, GC and PLW mean one thing
    on every level: its success and goal conditions as they are, L* the episode's low-level expert
    demonstration and t the low-level actions its skills (commands) executed. ALFRED's path weight
    is p = s · L* / max(L*, t) with L* "the number of actions in the expert demonstration"
    (``eval_task.py``: ``path_len_weight = len(traj_data['plan']['low_actions'])``), counted in the
    action space the agent's t is counted in; a skill agent's skills run as real low-level actions,
    so ALFRED's own L* and the actions executed are that pair. (A skill-plan length would be a new
    L*, not ALFRED's, and would count a long "find" walk as one step.) An error row keeps t = 0.
    ValueError for a row without L* (``SkillEpisodeResult.expert_length``: written before skill rows
    carried it)."""
    if result.expert_length is None:
        raise ValueError(
            f"the skill-level row of {result.episode_name} has no expert_length (written before skill rows "
            "carried L*): run it again to score it in ALFRED's terms"
        )
    return EpisodeResult(
        result.episode_name,
        result.task_type,
        result.success,
        result.conditions_met,
        result.conditions_total,
        result.expert_length,
        result.low_level_steps,
        repeat_idx=result.repeat_idx,
        error=result.error,
    )


def _clusters(items: Sequence[T], cluster: Callable[[T], Hashable] | None) -> list[list[T]]:
    """``items`` gathered by their ``cluster`` key, in order of first appearance; each item alone
    without one."""
    if cluster is None:
        return [[item] for item in items]
    gathered: dict[Hashable, list[T]] = {}
    for item in items:
        gathered.setdefault(cluster(item), []).append(item)
    return list(gathered.values())


def hierarchical_bootstrap(
    groups: Sequence[Sequence[T]],
    statistic: Callable[[list[T]], float],
    resamples: int = 2000,
    seed: int = 0,
    cluster: Callable[[T], Hashable] | None = None,
) -> tuple[float, float, float]:
    """(point estimate on all items, 2.5th and 97.5th percentiles) resampling groups, then the
    clusters within each drawn group, with replacement. A cluster is the items that share their
    ``cluster`` key and are drawn together: a trajectory's evaluations under its annotations share
    its scene, start and goal, so they are not independent draws, and resampling them one by one
    would narrow the interval as if each annotation were another episode. Without ``cluster`` each
    item is its own (and the draws are those of the items themselves)."""
    clustered = [_clusters(g, cluster) for g in groups if len(g)]
    pooled = [item for g in clustered for c in g for item in c]
    if not pooled:
        return float("nan"), float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    values = []
    for _ in range(resamples):
        drawn = [clustered[i] for i in rng.integers(len(clustered), size=len(clustered))]
        values.append(statistic([item for g in drawn for j in rng.integers(len(g), size=len(g)) for item in g[j]]))
    low, high = np.percentile(values, [2.5, 97.5])
    return statistic(pooled), float(low), float(high)


def trajectory(result: EpisodeResult | SubgoalResult) -> str:
    """The bootstrap's cluster of an evaluation: the listed episode it ran (``Episode.id``), whatever
    its annotation (``repeat_idx``) or subgoal."""
    return result.episode_name


def summarise_split(runs: SplitRuns, resamples: int = 2000) -> dict:
    """Seeds, episodes, the track and every metric with its interval for one row and split;
    ValueError when the seeds' runs are of different tracks."""
    seeds = sorted(runs.episodes)
    groups = [runs.episodes[s] for s in seeds]
    tracks = sorted(set(runs.tracks.values()) or {Track.ORACLE.value})
    if len(tracks) > 1:
        raise ValueError(f"the seeds' runs mix the tracks {', '.join(tracks)}: {runs.tracks}")
    summary = {
        "seeds": seeds,
        "track": tracks[0],
        "episodes": sum(len({trajectory(e) for e in g}) for g in groups) // max(len(seeds), 1),
        "evaluations": sum(len(g) for g in groups),
        "accounting": accounting_of([e for g in groups for e in g]).value,
        "dropped": sum(e.dropped for g in groups for e in g),
        "errors": sum(e.error is not None for g in groups for e in g),
    }
    for metric in EPISODE_METRICS:
        summary[metric] = hierarchical_bootstrap(
            groups, lambda items, m=metric: aggregate(items)[m], resamples, cluster=trajectory
        )
    summary["task_types"] = sorted({e.task_type for g in groups for e in g})
    if len(summary["task_types"]) > 1:
        summary["per_task"] = {
            task: hierarchical_bootstrap(
                [[e for e in g if e.task_type == task] for g in groups],
                lambda items: aggregate(items)["sr"],
                resamples,
                cluster=trajectory,
            )
            for task in summary["task_types"]
        }
    subgoal_groups = [runs.subgoals.get(s, []) for s in seeds]
    summary["subgoals"], summary["subgoal_evaluations"] = {}, {}
    for kind in SUBGOAL_COLUMNS:
        chosen = [[r for r in g if r.kind == kind] for g in subgoal_groups]
        if any(chosen):
            summary["subgoals"][kind] = hierarchical_bootstrap(
                chosen, lambda items, k=kind: aggregate_subgoals(items)[k]["sr"], resamples, cluster=trajectory
            )
            summary["subgoal_evaluations"][kind] = sum(len(g) for g in chosen)
    return summary


@dataclass(frozen=True)
class PairedDifference:
    """Task success of one row minus another's on the episodes both evaluated (``paired_difference``)."""

    sr: tuple[float, float, float]
    """(point estimate, 2.5th and 97.5th percentiles) of the difference, as fractions."""
    episodes: int
    """Listed episodes that every seed of both rows evaluated: the ones compared."""
    seeds: tuple[int, int]
    """Seeds of the baseline row and of the other row."""

    projection: SeedProjection | None = None
    """How the interval would narrow with more seeds; None unless both rows have two or more."""

    @property
    def seeds_resampled(self) -> bool:
        """Whether the interval resampled seeds: a row had several (with one each, only episodes)."""
        return max(self.seeds) > 1

    def to_dict(self, against: str) -> dict[str, Any]:
        """The summary's ``"paired"`` entry (results.json)."""
        entry = {"against": against, "sr": list(self.sr), "episodes": self.episodes, "seeds": list(self.seeds)}
        return entry | ({} if self.projection is None else {"projection": self.projection.to_dict()})


@dataclass(frozen=True)
class SeedProjection:
    """The paired difference's 95% half-width as a function of the seeds a row, from the variance
    components of the runs at hand (issue 34, item 3: how many seeds make the interval ±5 points).
    A normal approximation of the two-level bootstrap, with ``n`` seeds in each row:

        half-width(n) = Z95 · sqrt((σ_A² + σ_B²) / n + F²)

    ``σ_row``: the between-seed standard deviation of the row's task success on the compared episodes,
    at least ``sqrt(W_row / E)`` (``W_row = mean_e Var_s(r_row,s,e)``, the seeds' variance within an
    episode: r = episode + seed + noise gives Var_s(SR) = σ_seed² + σ_noise²/E and W = σ_seed² +
    σ_noise², so σ_seed² >= 0 means Var_s(SR) >= W/E; W has E·(S−1) degrees of freedom where
    Var_s(SR) has S−1, which keeps two seeds that happen to score alike, on different episodes, from
    projecting no spread); ``F``: the floor, the standard error that the episodes alone leave, which
    no number of seeds removes: the variance of the mean per-episode difference of the seed-pooled
    rates, less the seeds' noise within it:

        F² = max(0, Var_e(p_B,e − p_A,e) / E − Σ_row W_row / (S_row · E))

    (``r_row,s,e``: seed ``s``'s success rate on episode ``e`` over its annotations; ``p_row,e``: the
    row's seeds pooled; variances with one degree of freedom removed; E episodes, S_row seeds)."""

    seed_sd: tuple[float, float]
    """σ of the baseline row and of the other row, as fractions."""
    floor: float
    """F, as a fraction."""
    episodes: int
    """E: the episodes the components were measured on."""

    def half_width(self, seeds: int) -> float:
        """The projected 95% half-width with ``seeds`` seeds in each row."""
        return Z95 * float(np.sqrt((self.seed_sd[0] ** 2 + self.seed_sd[1] ** 2) / seeds + self.floor**2))

    def seeds_for(self, half_width: float = TARGET_HALF_WIDTH) -> int | None:
        """The fewest seeds a row whose projected half-width is at most ``half_width``; None when the
        floor alone is wider (then only more episodes help: ``episodes_for``)."""
        room = (half_width / Z95) ** 2 - self.floor**2
        if room <= 0:
            return None
        return max(1, int(np.ceil((self.seed_sd[0] ** 2 + self.seed_sd[1] ** 2) / room - 1e-9)))

    def episodes_for(self, half_width: float = TARGET_HALF_WIDTH) -> int:
        """The episodes (of the same spread) whose floor alone is ``half_width``: E · F² / (half-width / Z95)²."""
        return int(np.ceil(self.episodes * self.floor**2 / (half_width / Z95) ** 2 - 1e-9))

    def to_dict(self) -> dict[str, Any]:
        return {"seed_sd": list(self.seed_sd), "floor": self.floor, "episodes": self.episodes}

    @classmethod
    def from_dict(cls, entry: dict[str, Any]) -> SeedProjection:
        """The inverse of ``to_dict`` (a results.json's ``"projection"``)."""
        return cls(tuple(entry["seed_sd"]), entry["floor"], entry["episodes"])


def seed_projection(tables: Sequence[tuple[np.ndarray, np.ndarray]]) -> SeedProjection | None:
    """``SeedProjection`` of the baseline's and the other row's (successes, evaluations) tables (each
    (seeds, episodes), ``_success_table``); None unless both have two or more seeds."""
    if min(len(successes) for successes, _ in tables) < 2:
        return None
    episodes = tables[0][0].shape[1]
    within = [float(np.mean(np.var(successes / evaluations, axis=0, ddof=1))) for successes, evaluations in tables]
    seed_sd = tuple(
        float(np.sqrt(max(np.var(successes.sum(1) / evaluations.sum(1), ddof=1), w / episodes)))
        for (successes, evaluations), w in zip(tables, within)
    )
    pooled = [successes.sum(0) / evaluations.sum(0) for successes, evaluations in tables]
    between = float(np.var(pooled[1] - pooled[0], ddof=1)) / episodes if episodes > 1 else 0.0
    noise = sum(w / (len(successes) * episodes) for (successes, _), w in zip(tables, within))
    return SeedProjection(seed_sd, float(np.sqrt(max(between - noise, 0.0))), episodes)


def _success_table(runs: SplitRuns, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """(successes, evaluations), each (seeds, episodes): per seed of ``runs`` (in seed order) and
    listed episode of ``names``, its successful evaluations and its evaluations (one per annotation)."""
    column = {name: j for j, name in enumerate(names)}
    shape = (len(runs.episodes), len(names))
    successes, evaluations = np.zeros(shape), np.zeros(shape)
    for i, seed in enumerate(sorted(runs.episodes)):
        for result in runs.episodes[seed]:
            j = column.get(trajectory(result))
            if j is not None:
                successes[i, j] += result.success
                evaluations[i, j] += 1
    return successes, evaluations


def paired_difference(baseline: SplitRuns, other: SplitRuns, resamples: int = 2000, seed: int = 0) -> PairedDifference:
    """Task success of ``other`` minus ``baseline`` on the listed episodes that every seed of both
    rows evaluated, with a 95% two-level bootstrap interval (issue 34, item 4). Each resample draws,
    with replacement, the episodes once for both rows (an episode with all its evaluations, one per
    annotation: the pairing), and each row's seeds independently (the rows were trained apart); a
    row's task success on the draw is SR as ``metrics.aggregate`` computes it, its successes over its
    evaluations in the drawn seeds × drawn episodes, each drawn as often as it was drawn:

        SR_row = (w_row · S_row · c) / (w_row · N_row · c)

    with ``S_row``, ``N_row`` the (seeds, episodes) successes and evaluations, ``w_row`` the seeds'
    draw counts and ``c`` the episodes'. Resampling the seeds is what lets seed-to-seed variation
    (two MOCA seeds solving 34 and 19 of the same 138 evaluations) widen the interval; pooled seeds
    would treat each row's seeds as the only ones it could have had. With one seed per row it is
    the episode-clustered bootstrap of the difference. ValueError when the rows share no episode."""
    seeds = [sorted(runs.episodes) for runs in (baseline, other)]
    names_of = [{trajectory(r) for r in runs.episodes[s]} for runs, row in zip((baseline, other), seeds) for s in row]
    shared = sorted(set.intersection(*names_of)) if names_of else []
    if not shared:
        raise ValueError("the two rows share no episode that every seed of both evaluated")
    tables = [_success_table(runs, shared) for runs in (baseline, other)]

    def rate(table: tuple[np.ndarray, np.ndarray], w: np.ndarray, c: np.ndarray) -> np.ndarray:
        successes, evaluations = table
        return np.einsum("rs,se,re->r", w, successes, c) / np.einsum("rs,se,re->r", w, evaluations, c)

    rng = np.random.default_rng(seed)

    def counts(size: int) -> np.ndarray:
        """(resamples, size): how often each of ``size`` items is drawn in each resample."""
        drawn = rng.integers(size, size=(resamples, size)) + size * np.arange(resamples)[:, None]
        return np.bincount(drawn.ravel(), minlength=resamples * size).reshape(resamples, size).astype(float)

    episodes = counts(len(shared))
    draws = [counts(len(row)) for row in seeds]
    values = rate(tables[1], draws[1], episodes) - rate(tables[0], draws[0], episodes)
    ones = [np.ones((1, len(row))) for row in seeds]
    everything = np.ones((1, len(shared)))
    estimate = float((rate(tables[1], ones[1], everything) - rate(tables[0], ones[0], everything))[0])
    low, high = np.percentile(values, [2.5, 97.5])
    return PairedDifference(
        (estimate, float(low), float(high)), len(shared), (len(seeds[0]), len(seeds[1])), seed_projection(tables)
    )


def summarise(root: Path, resamples: int = 2000, paired: str | None = None) -> dict[str, dict[str, dict]]:
    """row -> split -> ``summarise_split``; rows in the paper's order, then any others. With
    ``paired`` (a row), every other row's split that shares episodes with it also gets
    ``"paired"``: ``paired_difference`` against it. ValueError when the runs mix accountings
    (``metrics.accounting_of``: one table counts t one way), or when ``paired`` names no row."""
    return summarise_runs(load_runs(root), resamples, paired)


def summarise_runs(
    runs: dict[str, dict[str, SplitRuns]], resamples: int = 2000, paired: str | None = None
) -> dict[str, dict[str, dict]]:
    """``summarise`` of runs already read (``load_runs``)."""
    accounting_of(
        [e for splits in runs.values() for split in splits.values() for g in split.episodes.values() for e in g]
    )
    if paired is not None and paired not in runs:
        raise ValueError(f"--paired {paired!r} is not a row of these runs ({', '.join(sorted(runs))})")
    order = [r for r in ROW_TITLES if r in runs] + sorted(set(runs) - set(ROW_TITLES))
    summary = {
        row: {split: summarise_split(runs[row][split], resamples) for split in SPLITS_SHOWN if split in runs[row]}
        for row in order
    }
    for row in [r for r in order if paired is not None and r != paired]:
        for split, stats in summary[row].items():
            if split not in runs[paired]:
                continue
            try:
                difference = paired_difference(runs[paired][split], runs[row][split], resamples)
            except ValueError:
                continue
            stats["paired"] = difference.to_dict(paired)
    return summary


def row_title(row: str, by_split: dict[str, dict]) -> str:
    """How tables and plots name a row: the paper's name (``ROW_TITLES``), and its track when it is
    not the oracle's."""
    title = ROW_TITLES.get(row, row)
    tracks = sorted({split.get("track", Track.ORACLE.value) for split in by_split.values()} - {Track.ORACLE.value})
    return f"{title} ({', '.join(tracks)} track)" if tracks else title


def interval_cell(estimate: Sequence[float], signed: bool = False) -> str:
    """``mean [low, high]`` in %, each with its sign when ``signed`` (a difference); "-" for none."""
    point, low, high = (100 * v for v in estimate)
    form = "+.1f" if signed else ".1f"
    return "-" if np.isnan(point) else f"{point:{form}} [{low:{form}}, {high:{form}}]"


def task_scope(summary: dict[str, dict[str, dict]]) -> tuple[str, ...]:
    """The task types evaluated in any row and split."""
    return tuple(sorted({t for splits in summary.values() for split in splits.values() for t in split["task_types"]}))


def scope_title(scope: Sequence[str]) -> str:
    """How tables and plots name the task types: "pick & place", "all 7 task types", or the names."""
    from vsgm_bench.tasks.definitions import TASK_TYPES

    if tuple(scope) == PAPER_SCOPE:
        return "pick & place"
    return f"all {len(TASK_TYPES)} task types" if set(scope) == set(TASK_TYPES) else ", ".join(scope)


def _subgoal_name(kind: str) -> str:
    """A subgoal kind as tables and plots label it: ``GotoLocation`` -> "Goto", ``HeatObject`` -> "Heat"."""
    return kind.removesuffix("Location").removesuffix("Object")


def _evaluated_kinds(summary: dict[str, dict[str, dict]], splits: Sequence[str]) -> list[str]:
    """The subgoal kinds some row evaluated on one of ``splits``, in column order."""
    return [
        k
        for k in SUBGOAL_COLUMNS
        if any(k in by_split.get(s, {}).get("subgoals", {}) for by_split in summary.values() for s in splits)
    ]


def _paper_cell(row: str, split: str) -> str:
    pair = PAPER.get(row, {}).get(split)
    return f"{pair[0]} ({pair[1]})" if pair else "-"


def _paper_task(row: str, split: str) -> float:
    """The paper's task success for a row: Table 2, else (seen) Table 4; NaN where it has none."""
    paper = PAPER.get(row, {})
    if split in paper:
        return paper[split][0]
    return paper.get("table4_task", np.nan) if split == "valid_seen" else np.nan


def _episode_count(split: dict | None) -> str:
    """Listed episodes per seed, and the evaluations per seed where an episode was evaluated more
    than once (once per annotation): "251 (753 evaluations)"."""
    if split is None:
        return "0"
    per_seed = split["evaluations"] // len(split["seeds"])
    return f"{split['episodes']}" if per_seed == split["episodes"] else f"{split['episodes']} ({per_seed} evaluations)"


def _episode_table(summary: dict[str, dict[str, dict]], splits: tuple[str, str], paper_scope: bool) -> list[str]:
    """Table 2's layout for a seen/unseen pair of splits: Task and GC, PLW Task seen, and the
    paper's Task (GC) where the runs cover its task types."""
    seen_name, unseen_name = splits
    paper_header = ["paper Task (GC) seen", "paper unseen"] if paper_scope else []
    header = [
        "model",
        "seeds",
        "episodes/seed (seen, unseen)",
        "Task seen",
        "GC seen",
        "Task unseen",
        "GC unseen",
        "PLW Task seen",
    ] + paper_header
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    for row, by_split in summary.items():
        seen, unseen = by_split.get(seen_name), by_split.get(unseen_name)
        if not (seen or unseen):
            continue
        seeds = len((seen or unseen)["seeds"])
        counts = f"{_episode_count(seen)}, {_episode_count(unseen)}"
        cells = [
            interval_cell(s[m]) if s else "-"
            for s, m in ((seen, "sr"), (seen, "gc"), (unseen, "sr"), (unseen, "gc"), (seen, "plw_sr"))
        ]
        if paper_scope:
            cells += [_paper_cell(row, seen_name), _paper_cell(row, unseen_name)]
        lines.append(f"| {row_title(row, by_split)} | {seeds} | {counts} | " + " | ".join(cells) + " |")
    return lines


def _subgoal_table(summary: dict[str, dict[str, dict]], paper_scope: bool) -> list[str]:
    """Subgoal success per kind and split (those evaluated), each cell with its number of (seed,
    subgoal) evaluations, and the paper's seen columns where the runs cover its task types."""
    splits = [s for s in ("valid_seen", "valid_unseen") if any(b.get(s, {}).get("subgoals") for b in summary.values())]
    kinds = _evaluated_kinds(summary, splits)
    if not kinds:
        return []
    header = [f"{_subgoal_name(k)} {split.removeprefix('valid_')}" for split in splits for k in kinds]
    paper_header = ["paper Goto / Pickup / Put seen", "paper Table 4 Task"] if paper_scope else []
    lines = [
        "| model | " + " | ".join(header + paper_header) + " |",
        "|---" * (len(header) + len(paper_header) + 1) + "|",
    ]
    for row, by_split in summary.items():
        cells = [
            f"{interval_cell(by_split[split]['subgoals'][kind])} ({by_split[split]['subgoal_evaluations'][kind]})"
            if kind in by_split.get(split, {}).get("subgoals", {})
            else "-"
            for split in splits
            for kind in kinds
        ]
        if paper_scope:
            paper = PAPER.get(row, {})
            cells += [
                " / ".join(str(v) for v in paper["subgoals_seen"]) if "subgoals_seen" in paper else "-",
                str(paper.get("table4_task", "-")),
            ]
        lines.append(f"| {row_title(row, by_split)} | " + " | ".join(cells) + " |")
    return lines


def _per_task_table(summary: dict[str, dict[str, dict]], scope: tuple[str, ...]) -> list[str]:
    """Task success per task type (rows x types), for each validation split."""
    lines = []
    for split in ("valid_seen", "valid_unseen"):
        rows = [(row, by_split[split]) for row, by_split in summary.items() if "per_task" in by_split.get(split, {})]
        if not rows:
            continue
        lines += [
            "",
            f"Task SR per task type, {split}:",
            "",
            "| model | " + " | ".join(scope) + " |",
            "|---" * (len(scope) + 1) + "|",
        ]
        for row, stats in rows:
            cells = [interval_cell(stats["per_task"][t]) if t in stats["per_task"] else "-" for t in scope]
            lines.append(f"| {row_title(row, summary[row])} | " + " | ".join(cells) + " |")
    return lines


def results_markdown(summary: dict[str, dict[str, dict]]) -> str:
    """Table 2's layout (Task and GC seen/unseen, subgoals) and Table 4's rows, measured beside the
    paper where the runs cover the paper's task types; then task success per task type when there
    are several, and the test splits when the final models were evaluated on them. Every cell is
    ``mean [95% CI]`` in %."""
    scope = task_scope(summary)
    paper_scope = scope == PAPER_SCOPE
    alfred = [s for splits in summary.values() for s in splits.values() if s.get("accounting") == Accounting.ALFRED]
    tracks = sorted({s.get("track", Track.ORACLE.value) for splits in summary.values() for s in splits.values()})
    lines = [
        f"Task types: {scope_title(scope)}."
        + (
            f" Tracks: {', '.join(tracks)} (a row names its track when it is not the oracle's)."
            if tracks != [Track.ORACLE.value]
            else ""
        )
        + ("" if paper_scope else " The paper reports pick & place only: no paper columns.")
        + (
            f" t counted as ALFRED's eval_task.py: {sum(s['dropped'] for s in alfred)} (seed, episode) "
            "evaluations dropped (first action Stop)."
            if alfred
            else ""
        )
        + (
            f" {errors} (seed, episode) evaluations ended in an error (a hung or dead worker: "
            "`run --episode-timeout`), counted as failures."
            if (errors := sum(s.get("errors", 0) for splits in summary.values() for s in splits.values()))
            else ""
        ),
        "",
    ]
    lines += _episode_table(summary, ("valid_seen", "valid_unseen"), paper_scope)
    subgoals = _subgoal_table(summary, paper_scope)
    lines += [""] + subgoals if subgoals else []
    lines += _per_task_table(summary, scope)
    if any(split.startswith("tests") for by_split in summary.values() for split in by_split):
        lines += ["", "Test splits (final models):", ""] + _episode_table(
            summary, ("tests_seen", "tests_unseen"), False
        )
    lines += _paired_table(summary)
    return "\n".join(lines) + "\n"


def _paired_table(summary: dict[str, dict[str, dict]]) -> list[str]:
    """Each row's paired task-success difference against the ``--paired`` row, per split, with the
    episodes both evaluated; nothing when the summary has none."""
    cells = {
        (row, split): stats["paired"]
        for row, by_split in summary.items()
        for split, stats in by_split.items()
        if "paired" in stats
    }
    if not cells:
        return []
    against = next(iter(cells.values()))["against"]
    splits = [s for s in SPLITS_SHOWN if any(split == s for _, split in cells)]
    several = any(max(cell["seeds"]) > 1 for cell in cells.values())
    method = (
        "two-level bootstrap: each row's seeds resampled independently, the episodes jointly for both rows, "
        "each with all its annotations"
        if several
        else "one seed per row: the episodes resampled, each with all its annotations"
    )
    lines = [
        "",
        f"Task success minus {ROW_TITLES.get(against, against)}'s, paired on the episodes every seed of both "
        f"evaluated ({method}):",
        "",
        "| model | " + " | ".join(splits) + " |",
        "|---" * (len(splits) + 1) + "|",
    ]
    for row in summary:
        if any((row, s) in cells for s in splits):
            row_cells = [
                f"{interval_cell(cells[row, s]['sr'], signed=True)} ({cells[row, s]['episodes']})"
                if (row, s) in cells
                else "-"
                for s in splits
            ]
            lines.append(f"| {row_title(row, summary[row])} | " + " | ".join(row_cells) + " |")
    return lines + _projection_table(summary, cells)


def _projection_table(summary: dict[str, dict[str, dict]], cells: dict[tuple[str, str], dict]) -> list[str]:
    """The seeds each paired comparison would need for a ±5-point interval (``SeedProjection``), where
    both rows have several seeds; nothing otherwise."""
    projected = {
        key: SeedProjection.from_dict(cell["projection"]) for key, cell in cells.items() if "projection" in cell
    }
    if not projected:
        return []
    against = next(iter(cells.values()))["against"]
    base, target = ROW_TITLES.get(against, against), f"±{100 * TARGET_HALF_WIDTH:.0f}"
    lines = [
        "",
        f"Seeds a row for a {target}-point interval (normal approximation from the seeds at hand, `SeedProjection`: "
        f"the between-seed SD of each row, and the floor that the episodes alone leave, which only more episodes "
        f"narrow):",
        "",
        f"| model | split | seeds ({base}, model) | seed SD ({base}, model) | floor "
        f"| half-width at {HEADLINE_SEEDS} seeds | seeds for {target} |",
        "|---|---|---|---|---|---|---|",
    ]
    for (row, split), projection in projected.items():
        needed = projection.seeds_for()
        answer = (
            str(needed)
            if needed is not None
            else f"none: the floor is wider; ~{projection.episodes_for()} episodes (now {projection.episodes})"
        )
        sd = ", ".join(f"{100 * v:.1f}" for v in projection.seed_sd)
        seeds = ", ".join(str(n) for n in cells[row, split]["seeds"])
        lines.append(
            f"| {row_title(row, summary[row])} | {split} | {seeds} | {sd} | ±{100 * Z95 * projection.floor:.1f} | "
            f"±{100 * projection.half_width(HEADLINE_SEEDS):.1f} | {answer} |"
        )
    return lines


def plot_results(summary: dict[str, dict[str, dict]], out: Path) -> Path:
    """Task success and GC per row with 95% intervals, seen and unseen, beside the paper's where
    the runs cover the paper's task types; then seen subgoal success per kind, when evaluated (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = list(summary)
    scope = task_scope(summary)
    paper_scope = scope == PAPER_SCOPE
    kinds = _evaluated_kinds(summary, ("valid_seen",))
    fig, axes = plt.subplots(1, 3 if kinds else 2, figsize=(17 if kinds else 11, 4))
    x = np.arange(len(rows))
    for ax, split in zip(axes, ("valid_seen", "valid_unseen")):
        for offset, metric, label in ((-0.27, "sr", "Task SR"), (0.0, "gc", "GC")):
            _bars(ax, x + offset, [summary[r].get(split, {}).get(metric) for r in rows], 0.27, label)
        if paper_scope:
            ax.bar(
                x + 0.27,
                [_paper_task(r, split) for r in rows],
                0.27,
                label="paper Task SR",
                color="lightgray",
                edgecolor="gray",
            )
        ax.set_xticks(x, [row_title(r, summary[r]) for r in rows], rotation=30, ha="right", fontsize=8)
        ax.set_title(f"{scope_title(scope)}, {split}")
        ax.set_ylabel("% (95% CI over seeds and episodes)")
        ax.legend(fontsize=8)
    if kinds:
        ax, width = axes[2], 0.8 / len(kinds)
        for i, kind in enumerate(kinds):
            _bars(
                ax,
                x - 0.4 + (i + 0.5) * width,
                [summary[r].get("valid_seen", {}).get("subgoals", {}).get(kind) for r in rows],
                width,
                _subgoal_name(kind),
            )
        ax.set_xticks(x, [row_title(r, summary[r]) for r in rows], rotation=30, ha="right", fontsize=8)
        ax.set_title("subgoal success, valid_seen")
        ax.set_ylabel("% (95% CI)")
        ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def _bars(ax, x: np.ndarray, stats: list[tuple[float, float, float] | None], width: float, label: str) -> None:
    """Bars at the point estimates (%) with their 95% intervals as error bars; None is no bar."""
    stats = [s if s is not None else (np.nan,) * 3 for s in stats]
    point = np.array([100 * s[0] for s in stats])
    error = np.array([[100 * (s[0] - s[1]) for s in stats], [100 * (s[2] - s[0]) for s in stats]])
    ax.bar(x, point, width, yerr=error, capsize=3, label=label)


def skill_success_interval(rows: list[dict[str, Any]], resamples: int = 2000) -> tuple[float, float, float]:
    """Success rate of skill-level result rows with its 95% bootstrap interval (listed episodes
    resampled, each with all of its rows: its annotations, a subset's instructions for it;
    ``results.hierarchical_bootstrap`` with one group)."""
    return hierarchical_bootstrap(
        [rows],
        lambda items: sum(r["success"] for r in items) / len(items),
        resamples,
        cluster=lambda r: r["episode_name"],
    )


def skill_table(report: dict) -> str:
    """EB-ALFRED's figures per task type: success (with its 95% interval), progress, invalid
    actions and skills per episode."""
    config = report["config"]
    subset = config.get("subset") or "listed episodes"
    lines = [
        f"| task type ({config['split']}, {subset}) | episodes | success % [95% CI] | progress | "
        "invalid actions / episode | skills / episode |",
        "|---|---|---|---|---|---|",
    ]
    for kind, row in report["aggregates"].items():
        rows = [r for r in report["episodes"] if kind == "all" or r["task_type"] == kind]
        lines.append(f"| {kind} | {_skill_cells(row, rows)} |")
    lines += planner_lines(report)
    return "\n".join(lines + error_lines(report))


def planner_lines(report: dict) -> list[str]:
    """A language-model agent's requests and unusable replies over a skill or text run (EB's
    ``planner_steps`` and ``planner_output_error``), under its table; none for other agents."""
    requests = sum(row.get("planner_steps", 0) for row in report["episodes"])
    if not requests:
        return []
    unusable = sum(row.get("planner_output_errors", 0) for row in report["episodes"])
    return [
        "",
        f"planner: {requests} requests, {unusable} unusable replies ({100 * unusable / requests:.1f}% planner "
        "error rate), each counted as an invalid action",
    ]


def error_lines(report: dict) -> list[str]:
    """A results.json's error rows (``EpisodeResult.error``), counted and each named with why,
    under its table; none when it has none."""
    errors = [row for row in report["episodes"] if row.get("error")]
    if not errors:
        return []
    lines = ["", f"{len(errors)} evaluation(s) ended in an error, counted as failures:"]
    return lines + [f"- {r['episode_name']} (annotation {r.get('repeat_idx', 0)}): {r['error']}" for r in errors]


def table(report: dict) -> str:
    """The paper's layout: Task SR (GC), PLW SR (PLW GC), and subgoal success per type; at the skill
    and text levels, ``skill_table``."""
    if is_skill_report(report):
        return skill_table(report)
    split, track = report["config"]["split"], report["config"].get("track", Track.ORACLE)
    lines = [
        f"| task type ({split}, {track} track) | episodes | Task SR (GC) | PLW SR (PLW GC) |",
        "|---|---|---|---|",
    ]
    for kind, row in report["aggregates"].items():
        lines.append(
            f"| {kind} | {row['episodes']} | {100 * row['sr']:.1f} ({100 * row['gc']:.1f}) | "
            f"{100 * row['plw_sr']:.1f} ({100 * row['plw_gc']:.1f}) |"
        )
    if report["config"].get("accounting") == Accounting.ALFRED:
        dropped = report["aggregates"]["all"]["dropped"]
        lines += ["", f"t counted as ALFRED's eval_task.py: {dropped} episode(s) dropped (first action Stop, t = 0)"]
    if report["subgoals"]:
        names = [c.replace("Object", "").replace("Location", "") for c in SUBGOAL_COLUMNS]
        lines += ["", "| subgoal | " + " | ".join(names) + " | all |", "|---" * (len(names) + 2) + "|"]
        cells = [
            f"{100 * report['subgoals'][c]['sr']:.1f}" if c in report["subgoals"] else "-" for c in SUBGOAL_COLUMNS
        ]
        lines.append("| SR | " + " | ".join(cells) + f" | {100 * report['subgoals']['all']['sr']:.1f} |")
        cells = [
            f"{100 * report['subgoals'][c]['plw_sr']:.1f}" if c in report["subgoals"] else "-" for c in SUBGOAL_COLUMNS
        ]
        lines.append("| PLW | " + " | ".join(cells) + f" | {100 * report['subgoals']['all']['plw_sr']:.1f} |")
        failed = report["subgoals"]["all"].get("prefix_failed", 0)
        if failed:
            lines += ["", f"{failed} subgoal evaluation(s) failed in the expert's prefix (counted as failures)"]
    return "\n".join(lines + error_lines(report))


def is_skill_report(report: dict) -> bool:
    """Whether a results.json report is of the skill or text level."""
    return is_skill_level(report["config"])


def _skill_cells(row: dict[str, float], episodes: list[dict[str, Any]]) -> str:
    """EB-ALFRED's figures of an aggregate ``row`` as table cells: episodes, success with its 95%
    interval over the ``episodes`` rows, progress, invalid actions and skills per episode."""
    point, low, high = (100 * v for v in skill_success_interval(episodes))
    return (
        f"{row['episodes']} | {point:.1f} [{low:.1f}, {high:.1f}] | {row['progress']:.3f} | "
        f"{row['invalid_actions']:.2f} | {row['steps']:.1f}"
    )


def merge_skill_reports(reports: list[dict], labels: list[str]) -> str:
    """One markdown table of skill-level runs: a row per run, EB-ALFRED's figures over all its
    episodes, success with its 95% bootstrap interval."""
    lines = [
        "| run | episodes | success % [95% CI] | progress | invalid actions / episode | skills / episode |",
        "|---|---|---|---|---|---|",
    ]
    for label, report in zip(labels, reports):
        lines.append(f"| {label} | {_skill_cells(report['aggregates']['all'], report['episodes'])} |")
    return "\n".join(lines) + "\n"


def plot_skill_reports(reports: list[dict], labels: list[str], out: Path) -> Path:
    """Success per skill-level run with its 95% interval, and mean progress (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    estimates = np.array([skill_success_interval(r["episodes"]) for r in reports]) * 100
    progress = [100 * r["aggregates"]["all"]["progress"] for r in reports]
    y = np.arange(len(reports))
    fig, ax = plt.subplots(figsize=(8, 0.9 + 0.32 * len(reports)))
    errors = [estimates[:, 0] - estimates[:, 1], estimates[:, 2] - estimates[:, 0]]
    ax.barh(y - 0.2, estimates[:, 0], 0.4, xerr=errors, capsize=2, label="success (95% CI)")
    ax.barh(y + 0.2, progress, 0.4, label="progress")
    ax.set_yticks(y, labels, fontsize=7)
    return save_percent_bars(fig, ax, "%", out)


def save_percent_bars(fig, ax, xlabel: str, out: Path) -> Path:
    """Finishes a horizontal bar chart of percentages (rows top to bottom, 0-105 on the x axis,
    ``xlabel``, the legend), writes it to ``out`` (PNG) and closes it."""
    import matplotlib.pyplot as plt

    ax.invert_yaxis()
    ax.set_xlim(0, 105)
    ax.set_xlabel(xlabel)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def run_label(config: dict[str, Any]) -> str:
    """A run's row name in merged reports (``vsgm-bench report``), from results.json's ``config``:
    agent and split, then the level and subset (skill and text levels) or the track and a learned
    agent's perception source when they are not the oracle's, and ALFRED's accounting."""
    details = [config["split"]]
    if is_skill_level(config):
        details += [config["level"], config.get("subset") or "listed"]
    else:
        perception = config.get("agent_options", {}).get("perception")
        if config.get("track", Track.ORACLE) != Track.ORACLE:
            details.append(f"{config['track']} track")
        if perception not in (None, "oracle"):
            details.append(f"{perception} perception")
    if config.get("accounting") == Accounting.ALFRED:
        details.append("ALFRED accounting")
    return f"{config['agent']} ({', '.join(details)})"


def merge_reports(reports: list[dict], labels: list[str]) -> str:
    """One markdown table of several runs: a row per run, SR (GC) and PLW per task type."""
    kinds = sorted({k for r in reports for k in r["aggregates"] if k != "all"}) + ["all"]
    header = "| run | " + " | ".join(kinds) + " |"
    lines = [header, "|---" * (len(kinds) + 1) + "|"]
    for label, report in zip(labels, reports):
        cells = []
        for kind in kinds:
            row = report["aggregates"].get(kind)
            cells.append(
                "-" if row is None else f"{100 * row['sr']:.1f} ({100 * row['gc']:.1f}) / {100 * row['plw_sr']:.1f}"
            )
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
