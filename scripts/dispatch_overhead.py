"""What the engine of the long jobs costs per item, apart from the work (docs/SCALE.md): items that
take no time (``_echo``) through ``core.workers.iter_items`` in the process pool and on Ray, in one
run, so the two compare on one load.

    OMP_NUM_THREADS=1 .venv/bin/python scripts/dispatch_overhead.py [--items N] [--slots K] [--ray ADDRESS]

Prints one JSON object: per engine, the seconds to the first result (start-up: processes spawned,
or Ray started / joined and its workers started) and the seconds per further item (what the engine
costs per result on top of the work: on Ray the driver's own cost, as it does not fall with more
tasks in flight, docs/SCALE.md), and the Ray-to-pool ratio of each.
``--ray`` defaults to ``local`` (a one-machine Ray started here, with this machine's CPUs as slots).
"""

from __future__ import annotations

import argparse
import json
import os
import time


def _echo(item: int) -> int:
    return item


def _timed(items: int, slots: int, ray_address: str | None) -> dict[str, float]:
    from vsgm_bench.core.workers import iter_items

    start = time.perf_counter()
    first = None
    for _ in iter_items(_echo, range(items), slots, ray_address=ray_address):
        first = first or time.perf_counter()
    end = time.perf_counter()
    return {"startup_s": first - start, "per_item_ms": 1000 * (end - first) / (items - 1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--items", type=int, default=400)
    parser.add_argument("--slots", type=int, default=2, help="Pool processes.")
    parser.add_argument("--ray", default="local", help="A Ray head's HOST:PORT, or local.")
    args = parser.parse_args()
    if args.items < 2:
        parser.error(f"--items: at least 2 (the first result times the start-up), got {args.items}")
    load = os.getloadavg()[0]
    pool = _timed(args.items, args.slots, None)
    ray = _timed(args.items, args.slots, args.ray)
    report = {
        "items": args.items,
        "slots": args.slots,
        "ray": args.ray,
        "load_before": load,
        "load_after": os.getloadavg()[0],
        "pool": pool,
        "ray_tasks": ray,
        "ray_to_pool": {key: ray[key] / pool[key] for key in pool},
    }
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
