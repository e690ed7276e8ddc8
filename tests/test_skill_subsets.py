"""The capability subsets (tasks/skills/subsets.py): shipped lists of every version, their determinism
and invariants (complex_instruction is base's entries, long_horizon's expert plans are long, a
visual_appearance phrase is true of its target instance only and only that instance counts), and the
skill env's instruction and target options."""

from __future__ import annotations

import json
import math
import statistics
from dataclasses import replace

import numpy as np
import pytest

from vsgm_bench.agents.base import ActionLevel, AgentDebug, AgentRequirements, make_agent
from vsgm_bench.envs.floor_plans import SPLITS
from vsgm_bench.evaluation.runner import RunSpec
from vsgm_bench.evaluation.skill import evaluate_skill_episode
from vsgm_bench.tasks.definitions import TASK_TYPES, TaskParams, check_instance, goal_conditions_met
from vsgm_bench.tasks.episodes import load_episodes
from vsgm_bench.tasks.language import UNSEEN_SPLITS
from vsgm_bench.tasks.skills import subsets
from vsgm_bench.tasks.skills.env import make_skill_env
from vsgm_bench.tasks.skills.subsets import (
    COMPLEX_CLOSINGS,
    COMPLEX_OPENINGS,
    ENTRIES_PER_SUBSET,
    LONG_HORIZON_MIN_SKILLS,
    LONG_HORIZON_TYPES,
    NEAR_RATIO,
    POSITIONS,
    SIDE_MARGIN,
    SUBSET_LIST_VERSION,
    SUBSET_SPLITS,
    SUBSET_VERSIONS,
    SUBSETS,
    USES,
    WORLD_SUBSETS,
    ExpertRun,
    Sources,
    StartState,
    SubsetRef,
    Wording,
    generate_subsets,
    instance_positions,
    load_subset,
    long_horizon_candidates,
    read_subsets,
    state_of,
    subset_entries,
    subset_wording,
    subsets_path,
)

EB_SUBSETS = ("base", "common_sense", "complex_instruction", "spatial", "visual_appearance", "long_horizon")
"""EmbodiedBench's ``ValidEvalSets`` (``embodiedbench/envs/eb_alfred/EBAlfEnv.py``), in its order."""

UNCHANGED = ("base", "common_sense", "spatial")
"""The subsets whose version-2 lists are version 1's."""

RESOLUTION = 64
"""A small head camera: these tests read the world and the goal text, not the image."""


def no_start(index: int):
    raise AssertionError(f"a subset outside {WORLD_SUBSETS} read the start state of episode {index}")


def shipped_sources(split: str) -> Sources:
    """The shipped file's expert runs, and no start state."""
    return Sources(no_start, read_subsets(subsets_path(split)).expert_runs)


@pytest.fixture(scope="module")
def env():
    skill_env = make_skill_env(split="valid_seen", resolution=RESOLUTION)
    yield skill_env
    skill_env.close()


def start_of(env, index: int) -> StartState:
    env.reset(options={"episode": index})
    return state_of(env.task_env)


def test_the_subsets_are_eb_alfreds_six():
    assert tuple(SUBSETS) == EB_SUBSETS


@pytest.mark.parametrize("split", SUBSET_SPLITS)
def test_world_free_subsets_regenerate_as_shipped(split):
    shipped = read_subsets(subsets_path(split))
    assert shipped.version == SUBSET_LIST_VERSION and tuple(shipped.subsets) == EB_SUBSETS
    for name in SUBSETS:
        if name not in WORLD_SUBSETS:
            assert subset_entries(split, name, shipped_sources(split)) == shipped.subsets[name], name


@pytest.mark.parametrize("split", SUBSET_SPLITS)
def test_complex_instruction_is_base_rewritten(split):
    base, complex_ = load_subset(split, "base"), load_subset(split, "complex_instruction")
    assert [(e.index, e.name) for e in complex_] == [(e.index, e.name) for e in base]
    for plain, rewritten in zip(base, complex_, strict=True):
        assert rewritten.instruction != plain.instruction
        assert plain.instruction[1:].rstrip(".") in rewritten.instruction


@pytest.mark.parametrize("split", SUBSET_SPLITS)
def test_long_horizon_plans_are_long(split):
    runs = read_subsets(subsets_path(split)).expert_runs
    assert sorted(runs) == long_horizon_candidates(split)
    episodes = load_episodes(split)
    entries = load_subset(split, "long_horizon")
    eligible = [i for i, run in runs.items() if run.success and run.skills >= LONG_HORIZON_MIN_SKILLS]
    assert len(entries) == min(ENTRIES_PER_SUBSET, len(eligible)) > 0
    for entry in entries:
        params = episodes[entry.index].params
        assert params.task_type in LONG_HORIZON_TYPES and params.object_sliced, entry
        assert runs[entry.index].success and runs[entry.index].skills >= LONG_HORIZON_MIN_SKILLS, entry
    assert statistics.median(runs[e.index].skills for e in entries) >= LONG_HORIZON_MIN_SKILLS


def test_long_horizon_needs_a_long_successful_run():
    index = long_horizon_candidates("valid_seen")[0]
    for run, eligible in (
        (ExpertRun(LONG_HORIZON_MIN_SKILLS, True), True),
        (ExpertRun(LONG_HORIZON_MIN_SKILLS - 1, True), False),
        (ExpertRun(LONG_HORIZON_MIN_SKILLS + 5, False), False),
    ):
        wording = subset_wording("valid_seen", "long_horizon", index, Sources(no_start, {index: run}))
        assert (wording is not None) == eligible, run
    with pytest.raises(ValueError, match="no skill-expert run"):
        subset_wording("valid_seen", "long_horizon", index, Sources(no_start, {}))


def view(yaw: float = 0.0) -> StartState:
    return StartState(world=None, position=np.zeros(2), yaw=yaw)


@pytest.mark.parametrize(
    ("target", "other", "true_of_target", "true_of_other"),
    [
        ((1.0, 0.0), (NEAR_RATIO * 1.01, 0.0), {"nearest"}, {"farthest"}),
        ((1.0, 0.0), (NEAR_RATIO * 0.99, 0.0), set(), set()),  # too close in distance to tell apart
        ((2.0, 2.0 * math.tan(SIDE_MARGIN)), (2.0, 0.0), {"leftmost"}, {"rightmost"}),
        ((2.0, 0.5), (2.0, 0.0), set(), set()),  # side by side within the margin
        ((0.0, 3.0), (0.0, -3.0), set(), set()),  # beside the robot, out of its view: no side
        ((-1.0, 0.1), (-1.0, -0.1), set(), set()),  # behind it
    ],
)
def test_positions_hold_of_one_instance_only(target, other, true_of_target, true_of_other):
    start = view()
    target, other = np.array(target), np.array(other)
    assert {n for n, p in POSITIONS.items() if p.holds(start, target, [other])} == true_of_target
    assert {n for n, p in POSITIONS.items() if p.holds(start, other, [target])} == true_of_other


def test_positions_turn_with_the_robot():
    target, other = np.array([2.0, 0.0]), np.array([0.0, 2.0])
    facing_y = view(math.pi / 2)  # +x is now on the robot's right
    assert POSITIONS["rightmost"].holds(facing_y, np.array([1.0, 2.0]), [np.array([-1.0, 2.0])])
    assert not POSITIONS["leftmost"].holds(facing_y, np.array([1.0, 2.0]), [np.array([-1.0, 2.0])])
    assert POSITIONS["nearest"].holds(view(), target, [3 * other])


def test_visual_phrases_are_true_of_the_target_in_the_world(env):
    episodes = load_episodes("valid_seen")
    entries = load_subset("valid_seen", "visual_appearance")
    assert entries and all(e.target is not None for e in entries)
    for entry in entries[:3]:
        start = start_of(env, entry.index)
        target = start.world.objects[entry.target]
        twins = [o.object_id for o in start.world.active() if o.cls.name == target.cls.name and o is not target]
        assert twins and not episodes[entry.index].params.object_sliced
        named = [n for n, p in POSITIONS.items() if p.phrase.split(" ", 1)[1] in entry.instruction]
        assert len(named) == 1 and named[0] in instance_positions(start, entry.target), entry
        assert all(named[0] not in instance_positions(start, twin) for twin in twins), entry
        rebuilt = subset_wording("valid_seen", "visual_appearance", entry.index, Sources(lambda i, s=start: s, {}))
        assert rebuilt == Wording(entry.instruction, entry.target)


def test_a_target_option_counts_that_instance_only(env):
    episodes = load_episodes("valid_seen")
    entry = next(
        e
        for e in load_subset("valid_seen", "visual_appearance")
        if episodes[e.index].params.task_type == "look_at_obj_in_light"
    )
    env.reset(options={"episode": entry.index, "target": entry.target})
    assert env.task_env.target == entry.target
    world, params = env.world, env.episode.params
    cls = world.objects[entry.target].cls.name
    twin = next(o.object_id for o in world.active() if o.cls.name == cls and o.object_id != entry.target)
    for held, by_class, by_target in ((twin, 1, 0), (entry.target, 1, 1)):
        world.held = held  # look at: the held object is the first condition
        assert goal_conditions_met(world, params)[0] == by_class
        assert goal_conditions_met(world, params, entry.target)[0] == by_target
    with pytest.raises(ValueError, match="object id of an unsliced"):
        env.reset(options={"episode": entry.index, "target": "Fridge|1"})
    with pytest.raises(ValueError, match="must be an object id"):
        env.reset(options={"episode": entry.index, "target": 3})
    assert env.reset(options={"episode": entry.index})[0] and env.task_env.target is None


def test_a_target_instance_is_one_unsliced_target_of_a_one_object_task():
    apple = TaskParams("pick_and_place_simple", "Apple", parent_target="CounterTop")
    check_instance(apple, "Apple|2")
    for params, instance, message in (
        (apple, "Tomato|1", "object id of an unsliced Apple"),
        (apple, "Pineapple|1", "object id of an unsliced Apple"),  # a substring is not the class
        (replace(apple, object_sliced=True), "Apple|2", "not of a sliced pick_and_place_simple"),
        (replace(apple, task_type="pick_two_obj_and_place"), "Apple|2", "not of a pick_two_obj_and_place"),
    ):
        with pytest.raises(ValueError, match=message):
            check_instance(params, instance)


@pytest.mark.parametrize("split", SUBSET_SPLITS)
def test_counts_per_subset(split):
    episodes = load_episodes(split)
    for name in ("base", "common_sense"):
        assert len(load_subset(split, name)) == min(ENTRIES_PER_SUBSET, len(episodes)), name
    for name in ("spatial", "visual_appearance"):
        entries = load_subset(split, name)
        assert 0 < len(entries) <= ENTRIES_PER_SUBSET, name
        assert not any(episodes[e.index].params.object_sliced for e in entries), name


@pytest.mark.parametrize("split", SUBSET_SPLITS)
def test_every_entry_names_its_listed_episode(split):
    episodes = load_episodes(split)
    for name in SUBSETS:
        entries = load_subset(split, name)
        indices = [e.index for e in entries]
        assert indices == sorted(set(indices)), name
        assert all(e.name == episodes[e.index].id and e.instruction for e in entries), name
        assert all((e.target is not None) == (name == "visual_appearance") for e in entries), name
    base = load_subset(split, "base")
    assert all(e.instruction == episodes[e.index].goal for e in base)


@pytest.mark.parametrize("split", SUBSET_SPLITS)
def test_version_1_lists_still_load(split):
    old = {name: load_subset(split, f"{name}@1") for name in SUBSETS}
    assert read_subsets(subsets_path(split, 1)).version == 1
    episodes = load_episodes(split)
    assert any(episodes[e.index].params.task_type == "pick_clean_then_place_in_recep" for e in old["long_horizon"])
    assert all(e.target is None for entries in old.values() for e in entries)


@pytest.mark.parametrize("split", SUBSET_SPLITS)
def test_version_2_keeps_version_1s_other_subsets(split):
    for name in UNCHANGED:
        old = load_subset(split, f"{name}@1")
        assert old == load_subset(split, name) == load_subset(split, f"{name}@{SUBSET_LIST_VERSION}"), name
    assert load_subset(split, "long_horizon@1") != load_subset(split, "long_horizon")


def test_every_version_is_shipped_for_every_split():
    for version in SUBSET_VERSIONS:
        assert [read_subsets(subsets_path(split, version)).split for split in SUBSET_SPLITS] == list(SUBSET_SPLITS)


def test_a_missing_list_names_the_command_and_the_old_version(tmp_path, monkeypatch):
    monkeypatch.setattr(subsets, "assets_dir", lambda: tmp_path)
    missing = r"no subset list for tests_seen .* `vsgm-bench skills subsets --split tests_seen`"
    with pytest.raises(ValueError, match=missing):
        load_subset("tests_seen", "base")
    with pytest.raises(ValueError, match=r"version 1's lists are frozen as shipped"):
        load_subset("tests_seen", "base@1")


def test_subset_refs():
    assert SubsetRef.parse("long_horizon") == SubsetRef("long_horizon", SUBSET_LIST_VERSION)
    assert SubsetRef.parse("long_horizon@1") == SubsetRef("long_horizon", 1)
    assert str(SubsetRef.parse("spatial")) == f"spatial@{SUBSET_LIST_VERSION}"
    assert SUBSET_VERSIONS == tuple(range(1, SUBSET_LIST_VERSION + 1))
    for bad, message in (("long_horizon@9", "no version '9' of subset long_horizon"), ("colour@1", "unknown subset")):
        with pytest.raises(ValueError, match=message):
            SubsetRef.parse(bad)


def test_a_run_of_an_older_version_digests_its_file():
    spec = RunSpec(agent="skill-random", split="valid_seen", tasks=("pick_and_place_simple",), level=ActionLevel.SKILL)
    old, new, base = (
        replace(spec, subset=name).list_digests()[1] for name in ("long_horizon@1", "long_horizon", "base")
    )
    assert old != new == base


def test_visual_jobs_carry_their_target():
    spec = RunSpec(
        agent="skill-random",
        split="valid_seen",
        tasks=tuple(TASK_TYPES),
        level=ActionLevel.SKILL,
        subset="visual_appearance",
    )
    entries = {e.index: e for e in load_subset("valid_seen", "visual_appearance")}
    jobs = spec.jobs()
    assert jobs and all(job.target == entries[job.episode_index].target for job in jobs)


def _instructions(split: str) -> list[str]:
    return [e.instruction for name in SUBSETS for e in load_subset(split, name)]


def test_held_out_phrasings_only_on_unseen_splits():
    held_out = [" ".join(phrasings[-1]) for phrasings in USES.values()]
    held_out += [COMPLEX_OPENINGS[-1].split("{other}")[0], COMPLEX_CLOSINGS[-1]]
    for split in SUBSET_SPLITS:
        found = [text for text in held_out if any(text in i for i in _instructions(split))]
        if split in UNSEEN_SPLITS:
            assert found, split
        else:
            assert found == [], split


def test_common_sense_names_the_target_by_its_use():
    episodes = load_episodes("valid_seen")
    for entry in load_subset("valid_seen", "common_sense"):
        uses = USES[episodes[entry.index].params.object_class]
        assert any(rest in entry.instruction for _, rest in uses), entry


def test_uses_cover_every_listed_class(catalog):
    listed = set()
    for split in SPLITS:
        for e in load_episodes(split):
            p = e.params
            listed |= {p.object_class, p.parent_target, p.mrecep_target, p.toggle_target} - {None}
    assert sorted(listed - set(USES)) == []
    assert sorted(set(USES) - set(catalog.classes)) == []


def test_instruction_option_replaces_the_goal_text_only(env):
    obs, info = env.reset(options={"episode": 3})
    goal, conditions = obs["goal"], info["goal_conditions"]
    obs, info = env.reset(options={"episode": 3, "instruction": "Put the thing somewhere."})
    assert obs["goal"] == "Put the thing somewhere."
    assert env.episode.goal == goal and info["goal_conditions"] == conditions
    obs, _, _, _, step_info = env.step(0)
    assert obs["goal"] == "Put the thing somewhere." and step_info["goal_conditions"][1] == conditions[1]
    assert env.reset(options={"episode": 3})[0]["goal"] == goal


@pytest.mark.parametrize("bad", ["", "   ", 3, ["Put it there."]])
def test_a_bad_instruction_option_is_refused(env, bad):
    with pytest.raises(ValueError, match=r"options\['instruction'\] must be a non-empty string"):
        env.reset(options={"episode": 0, "instruction": bad})


class _Told:
    """An agent that remembers what it was told and has no skill to run."""

    def __init__(self):
        self.requirements = AgentRequirements(channels=frozenset({"goal"}), level=ActionLevel.SKILL)
        self.goal = None

    def reset(self, task):
        self.goal = task.goal

    def act(self, obs):
        return None

    def debug_state(self):
        return AgentDebug()


def test_evaluate_skill_episode_tells_the_subset_instruction(env):
    entry = load_subset("valid_seen", "common_sense")[0]
    agent = _Told()
    evaluate_skill_episode(env, agent, entry.index, instruction=entry.instruction)
    assert agent.goal == entry.instruction


def test_unknown_split_or_subset_is_refused():
    with pytest.raises(ValueError, match="no subset lists for split 'train'"):
        load_subset("train", "base")
    with pytest.raises(ValueError, match="unknown subset 'colour'"):
        load_subset("valid_seen", "colour")
    with pytest.raises(ValueError, match="no version '0' of subset base"):
        load_subset("valid_seen", "base@0")


@pytest.mark.parametrize("version", SUBSET_VERSIONS)
def test_a_stale_list_is_refused(tmp_path, monkeypatch, version):
    data = json.loads(subsets_path("valid_seen", version).read_text())
    data["subsets"]["base"][0]["name"] = "valid_seen/renamed/0"
    path = subsets_path("valid_seen", version, tmp_path / subsets.SUBSETS_DIR)
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps(data))
    monkeypatch.setattr(subsets, "assets_dir", lambda: tmp_path)
    remedy = "skills subsets" if version == SUBSET_LIST_VERSION else "frozen as shipped"
    with pytest.raises(ValueError, match=f"stale subset list .* names 'valid_seen/renamed/0'.*{remedy}"):
        load_subset("valid_seen", f"base@{version}")
    assert load_subset("valid_seen", f"spatial@{version}")  # the other lists of the file are unchanged
    data["version"] = 0
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="subset-list version 0"):
        load_subset("valid_seen", f"spatial@{version}")
    data["version"] = 3 - version  # the other version's number in this version's folder
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=f"expected {version}"):
        load_subset("valid_seen", f"spatial@{version}")


@pytest.mark.slow
@pytest.mark.parametrize("split", SUBSET_SPLITS)
def test_generation_is_byte_identical_to_the_shipped_file(split, tmp_path):
    runs = read_subsets(subsets_path(split)).expert_runs
    out = generate_subsets(split, lambda indices: {i: runs[i] for i in indices}, tmp_path / f"{split}.json")
    assert out.read_bytes() == subsets_path(split).read_bytes()


@pytest.mark.slow
def test_the_shipped_expert_runs_are_the_experts(env):
    """Two long-horizon entries of valid_seen replayed by the skill expert at the resolution the runs
    were recorded at (EB's 500; 30-60 s)."""
    from vsgm_bench.tasks.skills.demos import DEMO_RESOLUTION

    runs = read_subsets(subsets_path("valid_seen")).expert_runs
    skill_env = make_skill_env(split="valid_seen", resolution=DEMO_RESOLUTION)
    try:
        for entry in load_subset("valid_seen", "long_horizon")[:2]:
            result = evaluate_skill_episode(skill_env, make_agent("skill-expert"), entry.index)
            assert ExpertRun(result.steps, result.success) == runs[entry.index], entry
    finally:
        skill_env.close()


@pytest.mark.slow
def test_only_the_named_instance_solves_a_visual_entry():
    """The skill expert solves a visual_appearance entry with its target and fails it when told the
    twin counts instead (it acts on the planned instance): acting on the wrong instance fails."""
    from vsgm_bench.tasks.skills.demos import DEMO_RESOLUTION

    skill_env = make_skill_env(split="valid_seen", resolution=DEMO_RESOLUTION)
    try:
        entry = load_subset("valid_seen", "visual_appearance")[0]
        kept = evaluate_skill_episode(skill_env, make_agent("skill-expert"), entry.index, target=entry.target)
        world = skill_env.world
        cls = world.objects[entry.target].cls.name
        twin = next(o.object_id for o in world.active() if o.cls.name == cls and o.object_id != entry.target)
        swapped = evaluate_skill_episode(skill_env, make_agent("skill-expert"), entry.index, target=twin)
        assert kept.success and not swapped.success
    finally:
        skill_env.close()


def test_the_subsets_command_refuses_a_split_without_subsets():
    from typer.testing import CliRunner

    from vsgm_bench.cli import app

    result = CliRunner().invoke(app, ["skills", "subsets", "--split", "train"])
    assert result.exit_code == 2 and "no capability subsets for split 'train'" in result.output
