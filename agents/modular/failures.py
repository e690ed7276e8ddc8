"""The failure taxonomy of evaluated episodes (issue 30: which part fails most, per track and type).

Each evaluation's results.json row carries the agent's own account (``EpisodeSummary``: its
predicted program, its last word ``FailureCause``); here, at analysis time where the episode's true
parameters are known, ``classify_failure`` sorts every failed one into wrong program, target never
found, navigation failed, interaction failed, or step / failure limit (EPA's failure analysis,
``modular-agents.md`` §5b, by the modular agent's parts). The agent never sees the truth.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Iterable
from dataclasses import dataclass

from vsgm_bench.agents.base import EpisodeSummary
from vsgm_bench.agents.modular.agent import FailureCause, classify_failure
from vsgm_bench.tasks.definitions import TaskParams

ALL_TYPES = "all"
"""The row of a track that pools its task types."""

NO_ACCOUNT = "no_account"
"""A failed evaluation whose row holds no agent summary (another agent, or a row of before summaries)."""

SUCCESS = "success"


@dataclass(frozen=True)
class Evaluated:
    """One evaluation as the taxonomy reads it: its row's outcome and agent summary, and the truth."""

    track: str
    task_type: str
    success: bool
    summary: EpisodeSummary | None
    truth: TaskParams
    """The episode's true parameters (from its episode list, never the agent's)."""

    @property
    def outcome(self) -> str:
        """``success``, the failure's ``FailureCause`` value, or ``no_account``."""
        if self.success:
            return SUCCESS
        if self.summary is None:
            return NO_ACCOUNT
        cause = classify_failure(False, self.summary, self.truth)
        assert cause is not None  # a failure always has one
        return cause.value


COLUMNS = (SUCCESS, *(c.value for c in FailureCause), NO_ACCOUNT)
"""The taxonomy's columns, in order."""


def failure_counts(evaluations: Iterable[Evaluated]) -> dict[tuple[str, str], Counter[str]]:
    """(track, task type or ``all``) -> outcome counts (``Evaluated.outcome``)."""
    counts: dict[tuple[str, str], Counter[str]] = defaultdict(Counter)
    for item in evaluations:
        outcome = item.outcome
        counts[item.track, item.task_type][outcome] += 1
        counts[item.track, ALL_TYPES][outcome] += 1
    return dict(counts)


def failure_table(evaluations: Iterable[Evaluated]) -> str:
    """The taxonomy as a markdown table: a row per track and task type (then the track's ``all``),
    the evaluations, the successes and each cause's count; ``no_account`` only where some row lacks
    a summary."""
    counts = failure_counts(evaluations)
    columns = [c for c in COLUMNS if c != NO_ACCOUNT or any(n[NO_ACCOUNT] for n in counts.values())]
    lines = [
        "| track | task type | evaluations | " + " | ".join(columns) + " |",
        "|---|---|---|" + "---|" * len(columns),
    ]
    for track, kind in sorted(counts, key=lambda key: (key[0], key[1] == ALL_TYPES, key[1])):
        row = counts[track, kind]
        cells = " | ".join(str(row[c]) for c in columns)
        lines.append(f"| {track} | {kind} | {sum(row.values())} | {cells} |")
    return "\n".join(lines) + "\n"
