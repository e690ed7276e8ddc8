"""ALFRED's evaluation metrics, exactly as ``models/eval/eval_task.py`` and ``eval_subgoals.py``.

Per episode: success, GC = s/ts, expert length L*, steps taken t, and path-length-weighted scores
``score · min(1, L*/t)``. Aggregates: SR = mean success; GC micro-averaged over conditions
(Σs / Σts, not a mean of ratios); PLW SR and PLW GC weighted by L* (Σ plw / Σ L*, with
plw = weighted score · L*); per task type and overall. Subgoals: per subgoal type, SR and PLW with
the expert's subgoal length as weight.

How t is counted at its two edges is an ``Accounting``: the benchmark's (the default) or ALFRED's
exact one, which drops an episode whose first action is Stop. Every result carries its accounting,
and an aggregate is over results of one accounting only.

Results name an episode by ``episode_name``, its listed name (``tasks.episodes.Episode.id``, e.g.
``valid_seen/pick_and_place_simple-Tomato-None-Fridge-13/0``); demo files' integer ``episode_id``
(ManiSkill's) is the episode's index in the split's list, another thing.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable
from dataclasses import MISSING, asdict, dataclass, field, fields
from enum import StrEnum
from typing import Any, TypeVar

from vsgm_bench.agents.base import EpisodeSummary

R = TypeVar("R")

RENAMED_KEYS = {"episode_id": "episode_name"}
"""Row keys of results.json files written by earlier versions, and their names now: the runs behind
``docs/RESULTS.md`` are such files, and ``scripts/results.sh`` re-reads a run's results.json
instead of evaluating it again."""


def row_fields(result: Any) -> dict[str, Any]:
    """A result dataclass's fields as a results.json row's first keys; ``node`` only when set (a run
    on Ray), so that a serial or process-pool run writes the rows it always wrote."""
    return {key: value for key, value in asdict(result).items() if key != "node" or value is not None}


def _from_row(cls: type[R], row: dict[str, Any]) -> R:
    """A result from a results.json row, old or new; the row's derived keys (``gc``, ...) are
    ignored, and a field that older rows lack (``accounting``) takes its default."""
    row = {RENAMED_KEYS.get(key, key): value for key, value in row.items()}
    return cls(**{f.name: row[f.name] for f in fields(cls) if f.name in row or f.default is MISSING})


class Accounting(StrEnum):
    """How an episode's t (steps taken; Stop is never one) is counted at its two edges.

    ``BENCHMARK`` (the default, and every table in ``docs/RESULTS.md`` so far): t counts every action
    the env executed, the one that reaches ``max_fails`` (the 10th failed action) included, and an
    episode whose first action is Stop (t = 0) is scored and kept with t = 1: path weight
    min(1, L*/max(t, 1)) = 1, so its PLW terms are its success and GC times L*.

    ``ALFRED``: ``models/eval/eval_task.py`` exactly. Its loop breaks on the ``max_fails``-th failed
    action before ``t += 1``, so that action is not in t (t = executed actions - 1 when the episode
    ended on failures). An episode whose first action is Stop has t = 0, and
    ``min(1., L* / float(t))`` raises ZeroDivisionError before the episode is logged; the worker's
    ``except Exception`` swallows it, so the episode is in neither ``successes`` nor ``failures``:
    it is *dropped* from every aggregate (SR's denominator, Σts, Σ L* included), and counted here
    as ``dropped``.
    """

    BENCHMARK = "benchmark"
    ALFRED = "alfred"

    def steps(self, executed: int, failed_out: bool) -> int:
        """t of an episode that executed ``executed`` actions, ``failed_out`` when the last of them
        was the ``max_fails``-th failed one: ALFRED's t = executed - 1 then, the benchmark's t = executed."""
        return executed - 1 if self is Accounting.ALFRED and failed_out else executed


@dataclass(frozen=True)
class EpisodeResult:
    """What an agent achieved in one episode."""

    episode_name: str
    """The episode's listed name (``Episode.id``)."""
    task_type: str
    success: bool
    conditions_met: int
    conditions_total: int
    expert_length: int
    steps: int
    """t, as ``accounting`` counts it."""
    accounting: Accounting = Accounting.BENCHMARK
    """How ``steps`` was counted; rows written before accountings existed are ``BENCHMARK``'s."""
    repeat_idx: int = 0
    """The annotation the agent was given (ALFRED's ``repeat_idx``); rows written before episodes
    had several annotations read as 0, the one they had."""
    agent_summary: EpisodeSummary | None = None
    """The agent's own account of the episode (``EpisodeSummary``: its plan, why it gave up), None
    for an agent without one and in rows written before it existed."""
    error: str | None = None
    """Why the evaluation has no result (``runner.error_result``: its worker passed
    ``--episode-timeout`` or died on every try); None for an evaluation that ran, and in rows written
    before error rows existed. An error row is a failure with no goal condition met (of none
    counted: GC pools the conditions of the evaluations that ran) and no steps."""
    node: str | None = field(default=None, compare=False)
    """The Ray node that evaluated it (``core.workers.ray_node``: ``hostname/node id``) in a run on
    Ray; None in a serial or process-pool run, whose rows leave the key out. Not compared: where an
    evaluation ran is not part of its result."""

    def __post_init__(self):
        object.__setattr__(self, "accounting", Accounting(self.accounting))
        if isinstance(self.agent_summary, dict):
            object.__setattr__(self, "agent_summary", EpisodeSummary.from_dict(self.agent_summary))

    @property
    def dropped(self) -> bool:
        """ALFRED's accounting with t = 0 (the first action was Stop): ALFRED logs no result. An
        error row is never dropped: it counts as a failure."""
        return self.accounting is Accounting.ALFRED and self.steps == 0 and self.error is None

    @property
    def gc(self) -> float:
        """s / ts; 0 for an error row, which counted no condition."""
        return self.conditions_met / self.conditions_total if self.conditions_total else 0.0

    @property
    def path_weight(self) -> float:
        """min(1, L*/t); the benchmark's accounting takes t = 0 as t = 1: min(1, L*/max(t, 1)).
        ValueError for an episode ALFRED's accounting dropped (ALFRED divides by t = 0)."""
        if self.dropped:
            raise ValueError(f"{self.episode_name} was dropped by ALFRED's accounting (t = 0): it has no path weight")
        return min(1.0, self.expert_length / max(self.steps, 1))

    @property
    def plw_success(self) -> float:
        """success · min(1, L*/t) · L* (ALFRED's ``plw_s_spl``)."""
        return float(self.success) * self.path_weight * self.expert_length

    @property
    def plw_gc(self) -> float:
        """GC · min(1, L*/t) · L* (ALFRED's ``plw_pc_spl``)."""
        return self.gc * self.path_weight * self.expert_length

    def to_dict(self) -> dict[str, Any]:
        """The results.json / episodes.csv row: the fields, then ``dropped`` and the derived scores
        (None for a dropped episode, which has none)."""
        scores = (None, None) if self.dropped else (self.plw_success, self.plw_gc)
        return {
            **row_fields(self),
            "accounting": self.accounting.value,
            "dropped": self.dropped,
            "gc": self.gc,
            "plw_success": scores[0],
            "plw_gc": scores[1],
        }

    @classmethod
    def from_dict(cls, row: dict[str, Any]) -> EpisodeResult:
        """Reads a ``to_dict`` row back, also one written before ``episode_id`` became ``episode_name``
        or before ``accounting`` existed (then the benchmark's)."""
        return _from_row(cls, row)


def accounting_of(results: list[EpisodeResult]) -> Accounting:
    """The one accounting of ``results`` (the benchmark's when there are none). ValueError when they
    mix accountings: their t are not the same quantity, and no aggregate pools them."""
    accountings = {r.accounting for r in results} or {Accounting.BENCHMARK}
    if len(accountings) > 1:
        raise ValueError(f"results of different accountings ({', '.join(sorted(accountings))}) cannot be pooled")
    return accountings.pop()


def aggregate(results: list[EpisodeResult]) -> dict[str, float]:
    """SR, GC (micro-averaged), PLW SR, PLW GC over a set of episodes, as ``EvalTask.get_metrics``,
    over the episodes that are not ``dropped`` (N of them, ``episodes``):

        SR = Σ success / N            GC = Σ s / Σ ts
        PLW SR = Σ success · min(1, L*/t) · L* / Σ L*
        PLW GC = Σ (s/ts) · min(1, L*/t) · L* / Σ L*

    ``dropped`` counts the others (ALFRED's accounting, t = 0). Error rows (``error``) are among
    the N, as failures (their L* in the PLW sums, no condition in GC's), and ``errors`` counts them
    when there are any. ValueError when the results mix accountings (``accounting_of``)."""
    accounting_of(results)
    scored = [r for r in results if not r.dropped]
    dropped = len(results) - len(scored)
    errors = sum(r.error is not None for r in scored)
    counts = {"episodes": len(scored), "dropped": dropped} | ({"errors": errors} if errors else {})
    if not scored:
        return counts | {"sr": 0.0, "gc": 0.0, "plw_sr": 0.0, "plw_gc": 0.0}
    total_length = sum(r.expert_length for r in scored)
    conditions = sum(r.conditions_total for r in scored)
    return counts | {
        "sr": sum(r.success for r in scored) / len(scored),
        "gc": sum(r.conditions_met for r in scored) / conditions if conditions else 0.0,
        "plw_sr": sum(r.plw_success for r in scored) / total_length,
        "plw_gc": sum(r.plw_gc for r in scored) / total_length,
    }


def aggregate_by_type(results: list[EpisodeResult]) -> dict[str, dict[str, float]]:
    """``aggregate`` per task type, plus ``"all"``."""
    groups: dict[str, list[EpisodeResult]] = defaultdict(list)
    for result in results:
        groups[result.task_type].append(result)
    report = {kind: aggregate(group) for kind, group in sorted(groups.items())}
    report["all"] = aggregate(results)
    return report


@dataclass(frozen=True)
class SubgoalResult:
    """One subgoal evaluation: the agent acted from the expert's state before subgoal ``index``."""

    episode_name: str
    """The episode's listed name (``Episode.id``)."""
    index: int
    kind: str
    success: bool
    expert_length: int
    """Expert low-level actions of this subgoal."""
    steps: int
    """Actions the agent took (ALFRED's pl = t - len(expert_init) + 1)."""
    prefix_failed: bool = False
    """An action of the expert's prefix failed, so the agent never acted and the subgoal counts as
    failed (``eval_subgoals.py``: "expert initialization failed"); rows written before this field
    existed read as False."""
    repeat_idx: int = 0
    """The annotation the agent was given (ALFRED's ``repeat_idx``; 0 in rows written before there were several)."""

    @property
    def plw(self) -> float:
        return float(self.success) * min(1.0, self.expert_length / max(self.steps, 1)) * self.expert_length

    def to_dict(self) -> dict[str, Any]:
        """The results.json row."""
        return asdict(self)

    @classmethod
    def from_dict(cls, row: dict[str, Any]) -> SubgoalResult:
        """Reads a ``to_dict`` row back, also one written before ``episode_id`` became ``episode_name``
        or before ``prefix_failed`` existed."""
        return _from_row(cls, row)


def groups_and_all(results: list[R], key: Callable[[R], str]) -> list[tuple[str, list[R]]]:
    """The results grouped by ``key``, with all of them as ``"all"``, in the order of the names."""
    groups: dict[str, list[R]] = defaultdict(list)
    for result in results:
        groups[key(result)].append(result)
        groups["all"].append(result)
    return sorted(groups.items())


def aggregate_subgoals(results: list[SubgoalResult]) -> dict[str, dict[str, float]]:
    """Per subgoal type: SR and PLW SR (Σ plw / Σ expert length), plus ``"all"``; ``prefix_failed``
    counts the evaluations whose expert prefix failed (failures in SR)."""
    return {
        kind: {
            "evaluations": len(group),
            "prefix_failed": sum(r.prefix_failed for r in group),
            "sr": sum(r.success for r in group) / len(group),
            "plw_sr": sum(r.plw for r in group) / max(sum(r.expert_length for r in group), 1),
        }
        for kind, group in groups_and_all(results, lambda r: r.kind)
    }
