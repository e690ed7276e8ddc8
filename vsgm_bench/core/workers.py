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

The same items run as Ray tasks on a cluster (``iter_on_ray``, ``--ray ADDRESS`` of ``run``,
``generate``, ``episodes verify``, ``sgg data`` and ``train``'s feature cache), under the same
``Limits`` and with the same results: a task whose node or worker dies, or that passes the time
limit, is tried again and finally an ``ItemFailed``. ``map_in_processes`` and ``iter_items`` pick
the process pool or Ray, so that every long job has one engine. Ray is imported only there.
"""

from __future__ import annotations

import ipaddress
import logging
import multiprocessing
import os
import signal
import socket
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


RAY_LOCAL = "local"
"""``--ray local``: start a one-machine Ray inside this process instead of joining a cluster."""

LOOPBACK = "127.0.0.1"

_RAY_SINGLE_MACHINE = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_USAGE_STATS_ENABLED": "0"}
"""Read by Ray when it is imported. The first keeps 127.0.0.1 as the node address: otherwise Ray
replaces a loopback ``--node-ip-address`` / ``_node_ip_address`` / bootstrap host by the machine's
network address (``services.resolve_ip_for_localhost``) and its servers listen there. The second
stops usage-stats reports."""


class RayAddressError(RuntimeError):
    """A ``--ray`` address that is malformed or where no Ray head answers: a user error."""


def parse_ray_address(address: str) -> tuple[str, int] | None:
    """``"local"`` -> None; ``"HOST:PORT"`` (IPv6 as ``[::1]:PORT``) -> (host, port)."""
    if address == RAY_LOCAL:
        return None
    host, colon, port = address.rpartition(":")
    host = host.removeprefix("[").removesuffix("]")
    if not colon or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise RayAddressError(f"Ray address {address!r} is neither HOST:PORT nor {RAY_LOCAL!r}")
    return host, int(port)


def is_loopback(host: str) -> bool:
    """``localhost`` or a loopback address, IPv4-mapped IPv6 included (``::ffff:127.0.0.1``, how
    Ray's gRPC servers report theirs, which ``is_loopback`` rejects before Python 3.13)."""
    if host == "localhost":
        return True
    try:
        address = ipaddress.ip_address(host)
    except ValueError:
        return False
    return (getattr(address, "ipv4_mapped", None) or address).is_loopback


def check_ray_address(address: str, timeout_s: float = 3.0) -> tuple[str, int] | None:
    """Parses ``address`` and checks that a head accepts connections there: given an unreachable
    head, ``ray.init`` retries for minutes before it fails."""
    endpoint = parse_ray_address(address)
    if endpoint is not None:
        try:
            with socket.create_connection(endpoint, timeout=timeout_s):
                pass
        except OSError as err:
            raise RayAddressError(f"no Ray head answers at {address} ({err.strerror or err})") from None
    return endpoint


def connect_ray(address: str):
    """Starts (``local``) or joins a Ray cluster; returns the ``ray`` module, initialised.

    ``local`` and loopback heads run with node address 127.0.0.1 and no dashboard, so nothing
    listens on the network. Any other address is a real cluster that this machine has joined
    (``ray start --address``); there the node address is the one that ``ray start`` chose.
    """
    endpoint = check_ray_address(address)
    single_machine = endpoint is None or is_loopback(endpoint[0])
    if single_machine:
        for name, value in _RAY_SINGLE_MACHINE.items():
            os.environ.setdefault(name, value)
    import ray

    if single_machine and not is_loopback(ray.util.get_node_ip_address()):
        raise RayAddressError(
            f"Ray would listen on {ray.util.get_node_ip_address()}, not {LOOPBACK}: import ray "
            f"only after RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 is set"
        )
    quiet = {"logging_level": logging.WARNING, "log_to_driver": False}
    if endpoint is None:
        ray.init(address=RAY_LOCAL, include_dashboard=False, _node_ip_address=LOOPBACK, **quiet)
    else:
        try:
            ray.init(address=address, **({"_node_ip_address": LOOPBACK} if single_machine else {}), **quiet)
        except (ConnectionError, RuntimeError, ValueError) as err:
            raise RayAddressError(f"cannot join the Ray cluster at {address}: {str(err).splitlines()[0]}") from None
    return ray


def ray_node() -> str:
    """Where this Ray task runs, as a user reads it: ``hostname/node id`` (the id that
    ``ray list nodes`` shows; two nodes of one machine share the hostname)."""
    import ray

    return f"{socket.gethostname()}/{ray.get_runtime_context().get_node_id()}"


def _ray_task(function: Callable[[T], R], item: T) -> R:
    """A Ray task: ``function`` of ``item`` in a Ray worker process, set up as a pool worker
    (``init_process``); the process keeps what ``function`` caches across the tasks it runs."""
    init_process()
    return function(item)


def iter_on_ray(
    function: Callable[[T], R], items: Iterable[T], address: str, limits: Limits = Limits()
) -> Iterator[tuple[int, R | ItemFailed]]:
    """``iter_in_processes`` on the Ray cluster at ``address`` (``connect_ray``): one task per
    item, as many in flight as the live nodes have CPUs (read again before each submission, so a
    node that dies or joins changes it, and a task's time limit runs from its start, not from a wait
    in Ray's queue; the start includes a Ray worker process's when Ray starts one for it). Yields
    (index, result) as results arrive, or (index, ``ItemFailed``) for an item whose every try
    faulted: its task passed the time limit (it is then cancelled, which kills its worker process),
    its worker or its node died, or its result was lost with its node. Ray's own retries are off:
    this loop makes the tries, as the process pool does. An exception ``function`` raises is raised
    here (Ray's error is also an instance of the exception's class)."""
    items = list(items)
    if not items:
        return
    ray = connect_ray(address)
    faults = (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError, ray.exceptions.ObjectLostError)
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(_ray_task)
        waiting = deque((index, 0) for index in range(len(items)))
        running: dict[Any, tuple[int, int, float | None]] = {}
        while waiting or running:
            slots = max(1, int(ray.cluster_resources().get("CPU", 1))) if waiting else 0
            while waiting and len(running) < slots:
                index, tries = waiting.popleft()
                deadline = None if limits.timeout_s is None else time.monotonic() + limits.timeout_s
                running[task.remote(function, items[index])] = (index, tries, deadline)
            deadlines = [deadline for _, _, deadline in running.values() if deadline is not None]
            timeout = max(0.0, min(deadlines) - time.monotonic()) if deadlines else None
            ready, _ = ray.wait(list(running), num_returns=1, timeout=timeout)
            faulted = []
            for ref in ready:
                index, tries, _ = running.pop(ref)
                try:
                    yield index, ray.get(ref)
                except faults as err:
                    faulted.append((index, tries, f"its Ray worker or node died ({type(err).__name__})"))
            now = time.monotonic()
            for ref, (index, tries, deadline) in list(running.items()):
                if deadline is not None and now >= deadline:
                    ray.cancel(ref, force=True)
                    del running[ref]
                    faulted.append((index, tries, f"no result within the {limits.timeout_s:g} s time limit"))
            for index, tries, reason in faulted:
                if tries < limits.retries:
                    waiting.appendleft((index, tries + 1))
                else:
                    yield index, ItemFailed(reason, tries + 1)
    finally:
        ray.shutdown()


def iter_items(
    function: Callable[[T], R],
    items: Iterable[T],
    workers: int = 1,
    limits: Limits = Limits(),
    ray_address: str | None = None,
) -> Iterator[tuple[int, R | ItemFailed]]:
    """(index, ``function`` of item ``index``, or ``ItemFailed``) as each ends: as Ray tasks at
    ``ray_address`` (``iter_on_ray``; the cluster's CPUs set the parallelism and ``workers`` is
    unused; items that are an iterator are read to their end first), else in ``workers`` spawned
    processes (``iter_in_processes``)."""
    if ray_address is not None:
        return iter_on_ray(function, items, ray_address, limits)
    return iter_in_processes(function, items, max(workers, 1), limits)


def map_in_processes(
    function: Callable[[T], R],
    items: Iterable[T],
    workers: int,
    ordered: bool = True,
    limits: Limits = Limits(),
    ray_address: str | None = None,
) -> Iterator[R]:
    """``function`` of each item, computed in ``workers`` spawned processes at most, or as Ray
    tasks at ``ray_address`` (``iter_items``: a worker that dies is replaced and its item tried
    again).

    Args:
        function: a module-level function (workers import it by name).
        items: its arguments, each picklable (on Ray, read to their end before the first task).
        workers: processes at most (unused with ``ray_address``).
        ordered: yield the results in the items' order; otherwise as each one ends.
        limits: the time limit of an item and the tries after a fault; an item whose every try
            faulted raises ``WorkerFailed``.
        ray_address: a Ray head's ``HOST:PORT``, or ``"local"`` (``connect_ray``); None: processes.
    """
    pending: dict[int, R] = {}
    next_index = 0
    for index, result in iter_items(function, items, workers, limits, ray_address):
        if isinstance(result, ItemFailed):
            raise WorkerFailed(f"item {index} of {getattr(function, '__name__', function)} failed: {result}")
        if not ordered:
            yield result
            continue
        pending[index] = result
        while next_index in pending:
            yield pending.pop(next_index)
            next_index += 1
