"""ALFRED's annotations: every listed episode has three (goal and step-by-step instructions, each
from its own seed), the first being the language the lists had before; they are written again
exactly from the episode (determinism); the seen splits never use the held-out phrasings; the task
env gives the annotation ``repeat_idx`` names, and results rows carry it."""

from __future__ import annotations

import json

import gymnasium as gym
import pytest

import vsgm_bench  # noqa: F401
from vsgm_bench.agents import make_agent
from vsgm_bench.envs.floor_plans import SPLITS
from vsgm_bench.evaluation.low import evaluate_episode
from vsgm_bench.tasks.definitions import TASK_TYPES
from vsgm_bench.tasks.episodes import LIST_VERSION, MIXED_ENV_ID, Episode, annotate, episodes_path, load_episodes
from vsgm_bench.tasks.language import ANNOTATIONS, HELD_OUT, UNSEEN_SPLITS, annotation_seed


def test_every_listed_episode_has_alfreds_three_annotations():
    for split in SPLITS:
        data = json.loads(episodes_path(split).read_text())
        assert data["version"] == LIST_VERSION, split
        for episode in load_episodes(split):
            assert len(episode.annotations) == ANNOTATIONS, episode.id
            for annotation in episode.annotations:
                assert annotation.goal and len(annotation.instructions) == len(episode.subgoals), episode.id
        goals = [{a.goal for a in e.annotations} for e in load_episodes(split)]
        assert sum(len(g) > 1 for g in goals) > len(goals) / 2, f"{split}: the annotations should mostly differ"


def test_annotation_seeds_are_distinct_and_the_first_is_the_episode_seed():
    for seed in (0, 7, 123456):
        seeds = [annotation_seed(seed, k) for k in range(ANNOTATIONS)]
        assert seeds[0] == seed and len(set(seeds)) == ANNOTATIONS


def _held_out_stems(task_type: str) -> list[str]:
    """The opening words of the type's held-out goal templates that no other template shares."""
    templates = TASK_TYPES[task_type].goal_templates
    kept = [t.split("{")[0] for t in templates[:-HELD_OUT]]
    return [s for s in (t.split("{")[0] for t in templates[-HELD_OUT:]) if s and not any(k.startswith(s) for k in kept)]


def test_held_out_phrasings_stay_in_the_unseen_splits():
    for split in SPLITS:
        used = 0
        for episode in load_episodes(split):
            stems = _held_out_stems(episode.params.task_type)
            used += sum(a.goal.startswith(stem) for a in episode.annotations for stem in stems)
        if split in UNSEEN_SPLITS:
            assert used > 0, f"{split} should draw held-out goal phrasings"
        else:
            assert used == 0, f"{split} uses held-out goal phrasings"


def test_annotate_writes_the_listed_annotations_again(tmp_path):
    """Two episodes cut back to their first annotation get the listed others back, byte for byte."""
    for split in ("valid_seen", "valid_unseen"):
        data = json.loads(episodes_path(split).read_text())
        listed = data["episodes"][:1]
        cut = {**data, "version": 1, "episodes": [e | {"annotations": e["annotations"][:1]} for e in listed]}
        path = tmp_path / f"{split}.json"
        path.write_text(json.dumps(cut))
        done = annotate(split, out=path)
        assert done.annotated == (listed[0]["id"],) and done.first_differs == ()
        rewritten = json.loads(path.read_text())
        assert rewritten["version"] == LIST_VERSION and rewritten["episodes"] == listed
        assert annotate(split, out=path).annotated == (), "a second run has nothing to do"


def test_a_version_1_entry_reads_as_one_annotation():
    entry = load_episodes("valid_seen")[0].to_dict()
    old = {key: value for key, value in entry.items() if key != "annotations"}
    old |= {"goal": "Put it away.", "instructions": ["Go.", "Take it.", "Go on.", "Put it."]}
    episode = Episode.from_dict(old)
    assert len(episode.annotations) == 1 and episode.goal == "Put it away."
    assert episode.instructions == ("Go.", "Take it.", "Go on.", "Put it.")


@pytest.fixture(scope="module")
def env():
    env = gym.make(MIXED_ENV_ID, split="valid_seen").unwrapped
    yield env
    env.close()


def test_the_task_env_gives_the_annotation_repeat_idx_names(env):
    episode = load_episodes("valid_seen")[0]
    for repeat_idx, annotation in enumerate(episode.annotations):
        obs, info = env.reset(options={"episode": 0, "repeat_idx": repeat_idx})
        assert obs["goal"] == annotation.goal and obs["instructions"] == annotation.instructions
        assert info["repeat_idx"] == repeat_idx
    obs, info = env.reset(options={"episode": 0})
    assert obs["goal"] == episode.goal and info["repeat_idx"] == 0
    for bad, message in ((3, "repeat_idx 3 is out of range: .* has 3 annotation"), ("1", "repeat_idx is an integer")):
        with pytest.raises(ValueError, match=message):
            env.reset(options={"episode": 0, "repeat_idx": bad})


def test_results_rows_carry_the_repeat_idx(env):
    result = evaluate_episode(env, make_agent("expert"), 0, repeat_idx=2)
    assert result.success and result.repeat_idx == 2
    assert result.to_dict()["repeat_idx"] == 2


def test_annotate_cli_checks_every_split_first():
    from typer.testing import CliRunner

    from vsgm_bench.cli import app

    result = CliRunner().invoke(app, ["episodes", "annotate", "--split", "valid_seen", "--split", "nope"])
    assert result.exit_code == 2 and "unknown split 'nope'" in result.output and "Traceback" not in result.output
