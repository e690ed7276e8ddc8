"""The SGG perception's results do not depend on the worker count (issue 31, item 4's comparison):
the modular agent perceiving through the learned SGG in the rgbd track, on a heat episode (whose
Microwave's RGB once depended on what the process had run before) and one of another type, gives
the same results serially (one env runs both) and in two workers (one each)."""

from __future__ import annotations

import pytest

from vsgm_bench.agents.base import Track
from vsgm_bench.evaluation.runner import RunSpec, run_jobs

SGG_SPEC = RunSpec(
    agent="modular",
    split="valid_seen",
    tasks=("pick_and_place_simple", "pick_heat_then_place_in_recep"),
    episodes_per_type=1,
    annotations=1,
    agent_options={"perception": "sgg"},
    track=Track.RGBD,
)
"""Two episodes, the heat one second: serially it runs in the env the first one used."""


@pytest.mark.slow
def test_sgg_perception_in_two_workers_equals_the_serial_run():
    jobs = SGG_SPEC.jobs()
    serial = run_jobs(jobs)
    parallel = run_jobs(jobs, workers=2)
    assert [r.to_dict() for r in serial] == [r.to_dict() for r in parallel]
