"""The capability subsets (tasks/skills/subsets.py): shipped lists, their determinism and checks, and
the skill env's instruction option."""

from __future__ import annotations

import json

import pytest

from vsgm_bench.agents.base import ActionLevel, AgentDebug, AgentRequirements
from vsgm_bench.envs.floor_plans import SPLITS
from vsgm_bench.evaluation.skill import evaluate_skill_episode
from vsgm_bench.tasks.episodes import load_episodes
from vsgm_bench.tasks.language import UNSEEN_SPLITS
from vsgm_bench.tasks.skills import subsets
from vsgm_bench.tasks.skills.env import make_skill_env
from vsgm_bench.tasks.skills.subsets import (
    COLOUR_WORDS,
    COMPLEX_CLOSINGS,
    COMPLEX_OPENINGS,
    ENTRIES_PER_SUBSET,
    LONG_HORIZON_TYPES,
    SUBSET_SPLITS,
    SUBSETS,
    USES,
    WORLD_SUBSETS,
    dominant_colour,
    generate_subsets,
    load_subset,
    read_subsets,
    subset_entries,
    subset_instruction,
    subsets_path,
)

EB_SUBSETS = ("base", "common_sense", "complex_instruction", "spatial", "visual_appearance", "long_horizon")
"""EmbodiedBench's ``ValidEvalSets`` (``embodiedbench/envs/eb_alfred/EBAlfEnv.py``), in its order."""

RESOLUTION = 64
"""A small head camera: these tests read the world and the goal text, not the image."""


def no_world(index: int):
    raise AssertionError(f"a subset outside {WORLD_SUBSETS} read the world of episode {index}")


@pytest.fixture(scope="module")
def env():
    skill_env = make_skill_env(split="valid_seen", resolution=RESOLUTION)
    yield skill_env
    skill_env.close()


def test_the_subsets_are_eb_alfreds_six():
    assert tuple(SUBSETS) == EB_SUBSETS


@pytest.mark.parametrize("split", SUBSET_SPLITS)
def test_world_free_subsets_regenerate_as_shipped(split):
    shipped = read_subsets(subsets_path(split))
    assert tuple(shipped) == EB_SUBSETS
    for name in SUBSETS:
        if name not in WORLD_SUBSETS:
            assert subset_entries(split, name, no_world) == shipped[name], name


def test_spatial_entries_follow_the_start_state(env):
    def world(index):
        env.reset(options={"episode": index})
        return env.world

    entries = load_subset("valid_seen", "spatial")
    for entry in entries[:2]:
        assert subset_instruction("valid_seen", "spatial", entry.index, world) == entry.instruction
    sliced = next(i for i, e in enumerate(load_episodes("valid_seen")) if e.params.object_sliced)
    assert subset_instruction("valid_seen", "spatial", sliced, no_world) is None


@pytest.mark.parametrize("split", SUBSET_SPLITS)
def test_counts_per_subset(split):
    episodes = load_episodes(split)
    long_horizon = sum(e.params.task_type in LONG_HORIZON_TYPES for e in episodes)
    visual = sum(dominant_colour(e.params.object_class) is not None for e in episodes)
    expected = {
        "base": min(ENTRIES_PER_SUBSET, len(episodes)),
        "common_sense": min(ENTRIES_PER_SUBSET, len(episodes)),
        "complex_instruction": min(ENTRIES_PER_SUBSET, len(episodes)),
        "visual_appearance": min(ENTRIES_PER_SUBSET, visual),
        "long_horizon": min(ENTRIES_PER_SUBSET, long_horizon),
    }
    for name, count in expected.items():
        assert len(load_subset(split, name)) == count, name
    spatial = load_subset(split, "spatial")
    assert 0 < len(spatial) <= ENTRIES_PER_SUBSET
    assert not any(episodes[e.index].params.object_sliced for e in spatial)


@pytest.mark.parametrize("split", SUBSET_SPLITS)
def test_every_entry_names_its_listed_episode(split):
    episodes = load_episodes(split)
    for name in SUBSETS:
        entries = load_subset(split, name)
        indices = [e.index for e in entries]
        assert indices == sorted(set(indices)), name
        assert all(e.name == episodes[e.index].id and e.instruction for e in entries), name
    base = load_subset(split, "base")
    assert all(e.instruction == episodes[e.index].goal for e in base)
    assert all(episodes[e.index].params.task_type in LONG_HORIZON_TYPES for e in load_subset(split, "long_horizon"))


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
    assert sorted(set(COLOUR_WORDS) - set(catalog.palette)) == []


def test_dominant_colour_needs_a_majority_and_a_word():
    assert dominant_colour("Apple") == COLOUR_WORDS["red"]  # red covers nearly all of its surface
    assert dominant_colour("Book") is None  # red cover and white pages: neither over half
    assert dominant_colour("PotatoSliced") is None  # all crumb, which has no colour word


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


def test_a_stale_list_is_refused(tmp_path, monkeypatch):
    data = json.loads(subsets_path("valid_seen").read_text())
    data["subsets"]["base"][0]["name"] = "valid_seen/renamed/0"
    folder = tmp_path / subsets.SUBSETS_DIR
    folder.mkdir(parents=True)
    (folder / "valid_seen.json").write_text(json.dumps(data))
    monkeypatch.setattr(subsets, "assets_dir", lambda: tmp_path)
    with pytest.raises(ValueError, match="stale subset list .* names 'valid_seen/renamed/0'"):
        load_subset("valid_seen", "base")
    assert load_subset("valid_seen", "spatial")  # the other lists of the file are unchanged
    data["version"] = 0
    (folder / "valid_seen.json").write_text(json.dumps(data))
    with pytest.raises(ValueError, match="subset-list version 0"):
        load_subset("valid_seen", "spatial")


@pytest.mark.slow
@pytest.mark.parametrize("split", SUBSET_SPLITS)
def test_generation_is_byte_identical_to_the_shipped_file(split, tmp_path):
    out = generate_subsets(split, tmp_path / f"{split}.json")
    assert out.read_bytes() == subsets_path(split).read_bytes()
