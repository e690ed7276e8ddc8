"""The process pool of ``vsgm-bench run --workers`` and ``vsgm-bench generate --workers``.

Workers are spawned (a fresh interpreter: no forked SAPIEN or torch state), run one torch thread
each (``runtime.configure_threads``: lavapipe and torch otherwise fight for the cores) and exit as
soon as their parent dies instead of finishing orphaned work. A worker runs many items: what it
builds once (an env) the mapped function keeps in a per-process cache (``functools.lru_cache``).

Faults are handled, not hoped for: the parent hands each worker one item at a time and watches
both its pipe and its process, so a worker that dies (SIGKILL, ``os._exit``, the kernel's OOM
killer) or that passes ``Limits.timeout_s`` on an item is killed and replaced by a fresh one, and
the item is tried again, ``Limits.retries`` times at most; an item whose every try failed ends as an
``ItemFailed`` saying why. (``multiprocessing.Pool`` replaces a dead worker but loses its task: its
``imap`` then waits forever, which a run once did.) An exception the function raises is not a fault
of the worker: it is raised in the parent, as ``Pool`` does.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sized
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Any, TypeVar

T = TypeVar("T")
R = TypeVar("R")

ORPHAN_POLL_S = 0.5
"""How often a worker checks that its parent is alive."""

EXIT_WAIT_S = 5.0
"""How long a worker whose pipe closed is given to exit before it counts as alive."""

DEFAULT_RETRIES = 1
"""Tries after an item's first one that faulted (``vsgm-bench run --episode-retries``' default)."""


@dataclass(frozen=True)
class Limits:
    """How long an item may take in a worker and how often a faulted item is tried again."""

    timeout_s: float | None = None
    """Wall-clock seconds from an item's hand-over to its result (the worker's first item includes
    what the function builds once, an env); None: no limit."""
    retries: int = DEFAULT_RETRIES
    """Tries after the first one when a try faults (timeout or a dead worker)."""

    def __post_init__(self):
        if self.timeout_s is not None and self.timeout_s <= 0:
            raise ValueError(f"a time limit is a positive number of seconds, got {self.timeout_s}")
        if self.retries < 0:
            raise ValueError(f"retries are a count, got {self.retries}")


@dataclass(frozen=True)
class ItemFailed:
    """An item whose every try faulted: why the last one did, and how many there were."""

    reason: str
    tries: int

    def __str__(self) -> str:
        return f"{self.reason} ({self.tries} {'try' if self.tries == 1 else 'tries'})"


class WorkerFailed(RuntimeError):
    """``map_in_processes``: an item whose every try faulted (``ItemFailed``)."""


def _exit_when_orphaned(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(ORPHAN_POLL_S)
    os._exit(1)


def init_process() -> None:
    """What every process that renders needs first (a pool worker, a Ray task's process)."""
    from vsgm_bench.core.runtime import configure_threads

    configure_threads()


_READY = ("ready",)
"""A worker's first message: it has started (``init_process``) and takes items."""

_END = ("end",)
"""The feed's last message."""


def _worker_main(connection: Connection, function: Callable[[Any], Any], parent: int) -> None:
    """A worker: ``_READY``, then items from ``connection`` until it closes; each one's (True,
    result), or (False, the exception) when ``function`` raised."""
    init_process()
    threading.Thread(target=_exit_when_orphaned, args=(parent,), daemon=True).start()
    connection.send(_READY)
    while True:
        try:
            item = connection.recv()
        except EOFError:
            return
        try:
            outcome = (True, function(item))
        except Exception as err:  # the parent raises it
            outcome = (False, err)
        try:
            connection.send(outcome)
        except Exception as err:  # a result or exception that does not pickle
            connection.send((False, RuntimeError(f"{type(outcome[1]).__name__} does not pickle: {err}")))


def _feed(items: Iterable[Any], connection: Connection) -> None:
    """Sends the items one by one, then ``_END``: items that are not known in advance (a queue's)
    arrive while the pool works."""
    for item in items:
        connection.send(("item", item))
    connection.send(_END)


def _exit_status(code: int) -> str:
    """A dead process's exit code in words: ``killed by SIGKILL`` or ``exit code 1``."""
    return f"killed by {signal.Signals(-code).name}" if code < 0 else f"exit code {code}"


@dataclass
class _Try:
    index: int
    item: Any
    tries: int
    """Tries before this one."""
    deadline: float | None = None


class _Worker:
    """A spawned worker process, its end of the pipe, whether it has started, and the try it runs."""

    def __init__(self, context, function: Callable[[Any], Any]):
        self.connection, theirs = context.Pipe()
        self.process = context.Process(target=_worker_main, args=(theirs, function, os.getpid()), daemon=True)
        self.process.start()
        theirs.close()
        self.ready = False
        self.running: _Try | None = None

    @property
    def idle(self) -> bool:
        return self.ready and self.running is None

    def start(self, attempt: _Try, limits: Limits) -> None:
        attempt.deadline = None if limits.timeout_s is None else time.monotonic() + limits.timeout_s
        self.running = attempt
        try:
            self.connection.send(attempt.item)
        except OSError:  # it died idle: the pool sees its sentinel and tries the item again
            pass

    def receive(self) -> tuple[bool, Any] | None:
        """The worker's message (``_READY`` is taken here); None when there was none to read."""
        try:
            message = self.connection.recv()
        except (EOFError, OSError):  # it died: its sentinel is (or is about to be) ready
            self.process.join(EXIT_WAIT_S)
            return None
        if message == _READY:
            self.ready = True
            return None
        return message

    def stop(self) -> None:
        if self.process.is_alive():
            self.process.kill()
        self.process.join()
        self.connection.close()


def iter_in_processes(
    function: Callable[[T], R], items: Iterable[T], workers: int, limits: Limits = Limits()
) -> Iterator[tuple[int, R | ItemFailed]]:
    """(index, ``function`` of item ``index``) as each ends, computed in ``workers`` spawned
    processes (fewer when ``items`` is sized and shorter), or (index, ``ItemFailed``) for an item
    whose every try faulted (``Limits``): its worker died or passed the time limit (counted from the
    hand-over to a started worker). A faulted worker is replaced when there is an item for it;
    one that dies as it starts raises ``WorkerFailed`` (the next would too). ``function`` is
    module-level (workers import it by name) and the items picklable; items that are an iterator are
    read as they come, in a thread."""
    count = min(workers, len(items)) if isinstance(items, Sized) else workers
    if count < 1:
        return
    context = multiprocessing.get_context("spawn")
    feed, fed = context.Pipe(duplex=False)
    threading.Thread(target=_feed, args=(items, fed), daemon=True).start()
    pool: list[_Worker | None] = [_Worker(context, function) for _ in range(count)]
    waiting: deque[_Try] = deque()
    fed_all, next_index = False, 0
    try:
        while True:
            for position, worker in enumerate(pool):
                if worker is None and waiting:
                    pool[position] = _Worker(context, function)
                elif worker is not None and worker.idle and waiting:
                    worker.start(waiting.popleft(), limits)
            live = [w for w in pool if w is not None]
            if fed_all and not waiting and not any(w.running for w in live):
                return
            deadlines = [w.running.deadline for w in live if w.running and w.running.deadline is not None]
            timeout = max(0.0, min(deadlines) - time.monotonic()) if deadlines else None
            watched = [w.connection for w in live] + [w.process.sentinel for w in live]
            ready = wait(watched if fed_all else [feed, *watched], timeout)
            if feed in ready:
                message = feed.recv()
                if message == _END:
                    fed_all = True
                else:
                    waiting.append(_Try(next_index, message[1], 0))
                    next_index += 1
            for position, worker in enumerate(pool):
                if worker is None:
                    continue
                attempt = worker.running
                message = worker.receive() if worker.connection in ready else None
                if message is not None:
                    ok, value = message
                    if not ok:
                        raise value
                    worker.running = None
                    yield attempt.index, value
                    continue
                if not worker.process.is_alive():
                    worker.process.join()
                    status = _exit_status(worker.process.exitcode)
                    if not worker.ready:
                        raise WorkerFailed(f"a worker process died as it started ({status})")
                    if attempt is None:  # idle: a fresh one comes when there is an item for it
                        worker.stop()
                        pool[position] = None
                        continue
                    reason = f"its worker process died ({status})"
                elif attempt is not None and attempt.deadline is not None and time.monotonic() >= attempt.deadline:
                    reason = f"no result within the {limits.timeout_s:g} s time limit"
                else:
                    continue
                worker.stop()
                pool[position] = None
                if attempt.tries < limits.retries:
                    waiting.appendleft(_Try(attempt.index, attempt.item, attempt.tries + 1))
                else:
                    yield attempt.index, ItemFailed(reason, attempt.tries + 1)
    finally:
        for worker in pool:
            if worker is not None:
                worker.stop()
        feed.close()


def map_in_processes(
    function: Callable[[T], R], items: Iterable[T], workers: int, ordered: bool = True, limits: Limits = Limits()
) -> Iterator[R]:
    """``function`` of each item, computed in ``workers`` spawned processes at most
    (``iter_in_processes``: a worker that dies is replaced and its item tried again).

    Args:
        function: a module-level function (workers import it by name).
        items: its arguments, each picklable.
        workers: processes at most.
        ordered: yield the results in the items' order; otherwise as each one ends.
        limits: the time limit of an item and the tries after a fault; an item whose every try
            faulted raises ``WorkerFailed``.
    """
    pending: dict[int, R] = {}
    next_index = 0
    for index, result in iter_in_processes(function, items, workers, limits):
        if isinstance(result, ItemFailed):
            raise WorkerFailed(f"item {index} of {getattr(function, '__name__', function)} failed: {result}")
        if not ordered:
            yield result
            continue
        pending[index] = result
        while next_index in pending:
            yield pending.pop(next_index)
            next_index += 1
