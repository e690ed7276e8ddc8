"""``episodes.generate_split`` with workers lists the same episodes as a serial run: the tries of a
slot are drawn before any of them is solved, solved out of order (speculatively, types side by
side) and the first solved try in stream order is taken; the list is written in serial order, so an
interrupted run resumes to the same list."""

from __future__ import annotations

import json
from collections import deque

import pytest

from vsgm_bench.tasks import episodes as generation
from vsgm_bench.tasks.definitions import TASK_TYPES
from vsgm_bench.tasks.episodes import Episode, generate_split, slot_stream
from vsgm_bench.tasks.planner import SAS_FILE, PrivateFastDownward
from vsgm_bench.tasks.sampler import TaskSampler

SPLIT = "valid_unseen"
SOLVED_EVERY = 3
"""The fake expert solves a try when its reset seed is a multiple of this (about one try in three)."""
FEW_TRIES = 2
"""Few tries per slot, so that some types run out of tries (the budget is exercised too)."""
PER_TYPE = 3


def _fake_solve(task, seed: int, slot: int) -> Episode | None:
    """A stand-in for ``solve_episode``: a pure function of the try, no simulator."""
    if seed % SOLVED_EVERY:
        return None
    return Episode(
        f"{SPLIT}/{task.params.task_type}-{task.floor_plan}/{slot}",
        SPLIT,
        task.floor_plan,
        seed,
        task.params,
        task.required_objects,
        (),
        (),
        (),
    )


class _OutOfOrderSolver:
    """``episodes._Solver`` without processes: tries end last-submitted first, as a slow first try
    in one worker would let a later one end before it."""

    def __init__(self, split: str, workers: int):
        self.in_flight = 0
        self._pending: deque = deque()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        assert self.in_flight == 0 or self._pending, "a try was lost"

    def submit(self, key, task, seed: int) -> None:
        self.in_flight += 1
        self._pending.append((key, _fake_solve(task, seed, key[1])))

    def result(self):
        self.in_flight -= 1
        return self._pending.pop()


def _serial_reference(seed: int, max_tries: int) -> list[dict]:
    """The serial algorithm of ``generate_split`` (slot by slot, try by try), with the fake expert."""
    sampler = TaskSampler(SPLIT)
    listed = []
    for task_type in TASK_TYPES:
        count = tries = 0
        rng = None
        while count < PER_TYPE and tries < max_tries * PER_TYPE:
            rng = rng or slot_stream(seed, SPLIT, task_type, count)
            tries += 1
            drawn = generation._next_try(sampler, task_type, rng)
            episode = None if drawn is None else _fake_solve(drawn[0], drawn[1], count)
            if episode is None:
                continue
            sampler.record(drawn[0])
            listed.append(episode.to_dict())
            count += 1
            rng = None
    return listed


@pytest.fixture
def out_of_order(monkeypatch):
    monkeypatch.setattr(generation, "_Solver", _OutOfOrderSolver)


@pytest.mark.parametrize("workers", [1, 2, 5])
def test_tries_solved_out_of_order_list_the_serial_episodes(tmp_path, out_of_order, workers):
    reference = _serial_reference(seed=0, max_tries=FEW_TRIES)
    counts = {name: sum(e["params"]["task_type"] == name for e in reference) for name in TASK_TYPES}
    assert min(counts.values()) < PER_TYPE == max(counts.values()), "both a full and a short type are exercised"
    path = tmp_path / "list.json"
    listed = generate_split(SPLIT, PER_TYPE, seed=0, out=path, max_tries=FEW_TRIES, workers=workers)
    assert [e.to_dict() for e in listed] == reference
    assert json.loads(path.read_text())["episodes"] == reference


def test_an_interrupted_parallel_run_resumes_to_the_same_list(tmp_path, out_of_order):
    """(Each run gives a type ``max_tries * per_type`` tries: a list resumes exactly when no type
    ran out of them, with the default ``max_tries`` the rule.)"""
    full = tmp_path / "full.json"
    generate_split(SPLIT, PER_TYPE, seed=4, out=full, workers=3)
    assert len(json.loads(full.read_text())["episodes"]) == PER_TYPE * len(TASK_TYPES)
    data = json.loads(full.read_text())
    cut = tmp_path / "cut.json"
    cut.write_text(json.dumps({**data, "episodes": data["episodes"][:4]}))
    generate_split(SPLIT, PER_TYPE, seed=4, out=cut, workers=3)
    assert cut.read_text() == full.read_text()


def test_drawing_a_try_leaves_the_sampler_counts_alone():
    sampler = TaskSampler(SPLIT)
    rng = slot_stream(0, SPLIT, "pick_clean_then_place_in_recep", 0)
    before = dict(sampler.counts)
    tries = [generation._next_try(sampler, "pick_clean_then_place_in_recep", rng) for _ in range(5)]
    assert dict(sampler.counts) == before
    assert len({t[1] for t in tries if t is not None}) > 1, "the tries are distinct draws"


def test_workers_below_one_are_refused(tmp_path):
    with pytest.raises(ValueError, match="workers must be at least 1, got 0"):
        generate_split(SPLIT, 1, out=tmp_path / "list.json", workers=0)


@pytest.mark.slow
def test_two_worker_processes_list_what_one_lists(tmp_path):
    """The real expert in spawned processes (minutes: every process builds its env)."""
    chosen = ["look_at_obj_in_light", "pick_clean_then_place_in_recep"]
    serial, parallel = tmp_path / "serial.json", tmp_path / "parallel.json"
    generate_split(SPLIT, 2, seed=3, out=serial, task_types=chosen)
    generate_split(SPLIT, 2, seed=3, out=parallel, task_types=chosen, workers=2)
    assert parallel.read_text() == serial.read_text()


def test_each_plan_has_its_own_translator_file(tmp_path):
    """Fast Downward's default ``output.sas`` lies in the working directory, which the workers
    share: each call's goes next to its own plan file instead."""
    plan = tmp_path / "call" / "plan.txt"
    command = PrivateFastDownward()._get_cmd("domain.pddl", "problem.pddl", str(plan))
    assert command[command.index("--sas-file") + 1] == str(plan.parent / SAS_FILE)
    assert command.index("--sas-file") < command.index("domain.pddl"), "a driver option, before the task"


def test_episodes_generate_refuses_zero_workers_in_one_line(tmp_path):
    from typer.testing import CliRunner

    from vsgm_bench.cli import app

    command = ["episodes", "generate", "--split", SPLIT, "--out", str(tmp_path / "list.json"), "--workers", "0"]
    result = CliRunner().invoke(app, command)
    assert result.exit_code == 2 and result.output.startswith("error: ") and "--workers" in result.output
    assert not (tmp_path / "list.json").exists()


def test_per_type_targets_fill_each_named_type_to_its_own_count(tmp_path, out_of_order):
    """A mapping (``alfred_sizes``) fills each type it names to its count, in the serial order, and
    leaves the others out; growing a list to larger targets keeps what it listed."""
    targets = {"look_at_obj_in_light": 2, "pick_and_place_simple": 1}
    path = tmp_path / "list.json"
    listed = generate_split(SPLIT, targets, seed=0, out=path)
    assert [e.params.task_type for e in listed] == [
        "pick_and_place_simple",
        "look_at_obj_in_light",
        "look_at_obj_in_light",
    ]
    grown = generate_split(SPLIT, {**targets, "pick_and_place_simple": 2}, seed=0, out=path)
    assert [e.to_dict() for e in grown[:3]] == [e.to_dict() for e in listed] and len(grown) == 4
    with pytest.raises(ValueError, match="unknown task type 'pick_three'"):
        generate_split(SPLIT, {"pick_three": 1}, out=tmp_path / "other.json")


def test_episodes_generate_grows_to_alfreds_sizes(tmp_path, monkeypatch, out_of_order):
    from typer.testing import CliRunner

    from vsgm_bench.cli import app

    monkeypatch.setattr(
        generation, "alfred_sizes", lambda split: dict.fromkeys(TASK_TYPES, 1) | {"look_at_obj_in_light": 2}
    )
    path = tmp_path / "list.json"
    command = ["episodes", "generate", "--split", SPLIT, "--alfred-sizes", "--tasks", "look_at_obj_in_light"]
    result = CliRunner().invoke(app, [*command, "--out", str(path)])
    assert result.exit_code == 0 and "2 episodes in" in result.output and "2/2" in result.output


def test_a_list_file_is_written_as_json_dumps_writes_it_after_appends_and_replacements(tmp_path):
    listed = list(generation.load_episodes(SPLIT)[:3])
    meta = {"split": SPLIT, "seed": 0, "per_type": {"pick_and_place_simple": 2}}
    path = tmp_path / "list.json"
    written = generation._ListFile(path, listed[:2])
    written.append(listed[2])
    written[0] = listed[1]
    written.write(meta)
    episodes = [listed[1], listed[1], listed[2]]
    expected = {"version": generation.LIST_VERSION, **meta, "episodes": [e.to_dict() for e in episodes]}
    assert path.read_text() == json.dumps(expected, indent=None, separators=(",", ":"))
    assert generation.read_list(path) == episodes


@pytest.mark.parametrize("split", ["valid_seen", "valid_unseen", "tests_seen", "tests_unseen"])
def test_the_shipped_evaluation_lists_have_alfreds_per_type_counts(split):
    assert generation.listed_per_type(generation.episodes_path(split)) == generation.alfred_sizes(split)
