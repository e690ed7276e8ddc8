"""Floor plans are deterministic, furnished without overlap, navigable, and split like ALFRED's."""

from __future__ import annotations

import numpy as np
import pytest

from vsgm_bench.envs.boxes import boxes_overlap
from vsgm_bench.envs.catalog import load_catalog
from vsgm_bench.envs.floor_plans import (
    ROOM_NUMBERS,
    SPLITS,
    UNSEEN,
    _generate,
    all_floor_plans,
    load_floor_plan,
    room_type_of,
    split_floor_plans,
)


def test_there_are_120_plans_in_four_room_types():
    assert len(all_floor_plans()) == 120
    assert {room_type_of(n) for n in all_floor_plans()} == set(ROOM_NUMBERS)
    with pytest.raises(ValueError, match="floor plan 31 does not exist"):
        room_type_of(31)


def test_unseen_plans_never_appear_in_train():
    train = set(split_floor_plans("train"))
    assert len(train) == 108
    for split in ("valid_unseen", "tests_unseen"):
        plans = split_floor_plans(split)
        assert not train & set(plans)
        per_room = {room: sum(room_type_of(n) == room for n in plans) for room in ROOM_NUMBERS}
        assert set(per_room.values()) == ({1} if split == "valid_unseen" else {2})
    assert split_floor_plans("valid_seen") == split_floor_plans("tests_seen") == sorted(train)
    assert set(UNSEEN) | {"train", "valid_seen", "tests_seen"} == set(SPLITS)
    with pytest.raises(ValueError, match="unknown split 'test'"):
        split_floor_plans("test")


@pytest.mark.parametrize("number", [1, 215, 330, 427])
def test_plans_are_a_function_of_their_number(number):
    layout = load_floor_plan(number)
    again = _generate(number, layout.attempt)
    assert again.size == layout.size and again.furniture == layout.furniture
    assert np.array_equal(again.reachable, layout.reachable)


@pytest.mark.parametrize("number", all_floor_plans())
def test_layout_is_sound(number):
    layout = load_floor_plan(number)
    catalog = load_catalog()
    sx, sy = layout.size
    standing = [p for p in layout.furniture if p.host is None]
    for k, item in enumerate(standing):
        box = item.footprint()
        assert box[0].min() >= -1e-6 and box[1][0] <= sx + 1e-6 and box[1][1] <= sy + 1e-6, (
            f"{item.name} leaves the room"
        )
        for other in standing[k + 1 :]:
            assert not boxes_overlap(box, other.footprint()), f"{item.name} overlaps {other.name}"
    for item in layout.furniture:
        if item.host is not None:
            host = layout.placement(item.host).footprint()
            box = item.footprint()
            assert np.all(box[0] >= host[0] - 0.05) and np.all(box[1] <= host[1] + 0.05), f"{item.name} overhangs"
        if catalog[item.cls].affordances & {"receptacle", "openable", "toggleable"}:
            assert layout.approach_points(item.name), f"{item.name} cannot be approached"
    assert layout.reachable.sum() >= 20
    classes = {p.cls for p in layout.furniture}
    if layout.room_type in ("LivingRoom", "Bedroom"):
        assert classes & {"DeskLamp", "FloorLamp"}, "look_at_obj_in_light needs a lamp"
    if layout.room_type == "Kitchen":
        assert {"Fridge", "Microwave", "SinkBasin", "Faucet", "StoveBurner"} <= classes


def test_approach_points_are_computed_once_and_handed_out_as_copies():
    layout = load_floor_plan(2)
    name = next(p.name for p in layout.furniture if layout.approach_points(p.name))
    fresh = _generate(2, layout.attempt)
    first = layout.approach_points(name)
    assert first == fresh.approach_points(name)
    first.clear()
    assert layout.approach_points(name) == fresh.approach_points(name), "a caller's change leaves the cache alone"
