"""The process pool of ``vsgm-bench run --workers`` and ``vsgm-bench generate --workers``.

Workers are spawned (a fresh interpreter: no forked SAPIEN or torch state), run one torch thread
each (``runtime.configure_threads``: lavapipe and torch otherwise fight for the cores) and exit as
soon as their parent dies instead of finishing orphaned work. A worker runs many items: what it
builds once (an env) the mapped function keeps in a per-process cache (``functools.lru_cache``).
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")

ORPHAN_POLL_S = 0.5
"""How often a worker checks that its parent is alive."""


def _exit_when_orphaned(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(ORPHAN_POLL_S)
    os._exit(1)


def init_process() -> None:
    """What every process that renders needs first (a pool worker, a Ray task's process)."""
    from vsgm_bench.core.runtime import configure_threads

    configure_threads()


def _init_worker(parent: int) -> None:
    init_process()
    threading.Thread(target=_exit_when_orphaned, args=(parent,), daemon=True).start()


def map_in_processes(function: Callable[[T], R], items: Sequence[T], workers: int, ordered: bool = True) -> Iterator[R]:
    """``function`` of each item, computed in ``min(workers, len(items))`` spawned processes.

    Args:
        function: a module-level function (workers import it by name).
        items: its arguments, each picklable.
        workers: processes at most.
        ordered: yield the results in the items' order; otherwise as each one ends.
    """
    if not items:
        return
    context = multiprocessing.get_context("spawn")
    with context.Pool(min(workers, len(items)), initializer=_init_worker, initargs=(os.getpid(),)) as pool:
        yield from (pool.imap if ordered else pool.imap_unordered)(function, items)
