"""Faults handled, not hoped for (issue 33, item 2): a worker that hangs past the time limit or dies
is replaced, its item tried again a bounded number of times, and finally reported as failed; the
runner records such a job as an error row that the aggregates, the tables and ``results verify``
count. The agents that fault are registered here (in the test, not in the package); a spawned
worker registers them too when it unpickles a job whose options hold a ``Fault`` of this module."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from vsgm_bench.core.workers import ItemFailed, Limits, WorkerFailed, iter_in_processes, map_in_processes


def _faulty(item: str) -> str:
    """``hang`` sleeps past any limit, ``die`` kills its process, ``flaky:PATH`` kills it on the
    first try only (PATH marks that try), anything else is returned."""
    if item == "hang":
        time.sleep(3600)
    if item == "die":
        os.kill(os.getpid(), signal.SIGKILL)
    kind, _, mark = item.partition(":")
    if kind == "flaky" and not Path(mark).exists():
        Path(mark).touch()
        os._exit(3)
    return item


@pytest.mark.slow
def test_a_dead_or_hung_worker_is_replaced_and_its_item_tried_again(tmp_path):
    flaky = f"flaky:{tmp_path / 'tried'}"
    items = ["a", "hang", "die", flaky, "b"]
    outcomes = dict(iter_in_processes(_faulty, items, workers=2, limits=Limits(timeout_s=2, retries=1)))
    assert sorted(outcomes) == list(range(len(items)))
    assert [outcomes[k] for k in (0, 3, 4)] == ["a", flaky, "b"]
    assert outcomes[1] == ItemFailed("no result within the 2 s time limit", 2)
    assert outcomes[2] == ItemFailed("its worker process died (killed by SIGKILL)", 2)


def test_map_in_processes_raises_when_an_item_faults_on_every_try():
    with pytest.raises(
        WorkerFailed, match=r"item 1 of _faulty failed: its worker process died \(killed by SIGKILL\) \(1 try\)"
    ):
        list(map_in_processes(_faulty, ["a", "die"], workers=1, limits=Limits(retries=0)))


def test_limits_are_checked():
    with pytest.raises(ValueError, match="positive number of seconds"):
        Limits(timeout_s=0)
    with pytest.raises(ValueError, match="retries are a count"):
        Limits(retries=-1)
