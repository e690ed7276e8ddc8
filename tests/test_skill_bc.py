"""The learned skill-level baseline ``skill-bc`` and its demonstrations (``tasks/skills/demos.py``)."""

from __future__ import annotations

import json
import os
import shutil

import pytest
import torch

from vsgm_bench.agents.base import AgentTask, make_agent
from vsgm_bench.agents.learned import shipped_checkpoint_path
from vsgm_bench.agents.skills.bc import (
    FAILED,
    FINAL_CHECKPOINT,
    SUCCEEDED,
    TRAINING_LOG,
    SkillBCAgent,
    encode_skills,
    load_skill_bc,
    parse_skill,
    split_target,
    train_skill_bc,
    type_words,
)
from vsgm_bench.agents.training import LAST_CHECKPOINT
from vsgm_bench.core.files import temp_path
from vsgm_bench.data.skill_demos import record_skill_demos
from vsgm_bench.evaluation.skill import evaluate_skill_episode
from vsgm_bench.tasks.skills.demos import (
    SkillDemoFolderError,
    demo_file,
    load_skill_demos,
    read_skill_demo,
)
from vsgm_bench.tasks.skills.env import make_skill_env
from vsgm_bench.tasks.skills.executor import SUCCESS_FEEDBACK
from vsgm_bench.tasks.skills.names import EB_SKILLS, Skill, Verb

RESOLUTION = 64
"""A small camera: these tests check the recording and training mechanics, not the expert's success."""
EPISODES = (0, 2, 5, 6)
"""Four train episodes (pick & place), recorded once for the module."""
MAX_SKILLS = 3
"""Skills per episode when the agent acts on a real episode."""


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("skilldemos")
    record_skill_demos("train", out, EPISODES, resolution=RESOLUTION)
    return out


@pytest.fixture(scope="module")
def trained(demo_dir, tmp_path_factory):
    """A run of 6 epochs, split as 3 + 3 (resumed), and the same run uninterrupted."""
    split_run, whole_run = tmp_path_factory.mktemp("split"), tmp_path_factory.mktemp("whole")
    kwargs = {"success_only": False, "progress": False}
    first = train_skill_bc(demo_dir, split_run, epochs=3, **kwargs)
    resumed = train_skill_bc(demo_dir, split_run, epochs=6, **kwargs)
    whole = train_skill_bc(demo_dir, whole_run, epochs=6, **kwargs)
    return split_run, first, resumed, whole


def test_recording_writes_one_typed_record_per_episode(demo_dir):
    demos = load_skill_demos(demo_dir)
    assert [d.episode_index for d in demos] == list(EPISODES)
    for demo in demos:
        assert demo.split == "train" and demo.task_type == "pick_and_place_simple" and demo.goal
        assert demo.skills[:162] == tuple(s.text for s in EB_SKILLS)
        assert demo.steps and all(step.skill in demo.skills for step in demo.steps)
        assert all(step.success == (step.feedback == SUCCESS_FEEDBACK) for step in demo.steps)


def test_recording_resumes_a_partial_folder_and_leaves_existing_files_alone(demo_dir, tmp_path):
    for index in EPISODES[:-1]:
        shutil.copy(demo_dir / demo_file(index), tmp_path / demo_file(index))
    before = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in tmp_path.iterdir()}
    stale = temp_path(tmp_path / demo_file(99))
    stale.write_text("{")  # what a recorder killed mid-write leaves
    recorded = []
    demos = record_skill_demos("train", tmp_path, EPISODES, resolution=RESOLUTION, progress=recorded.append)
    assert [d.episode_index for d in recorded] == [EPISODES[-1]]
    assert [d.episode_index for d in demos] == list(EPISODES)
    assert not stale.exists()
    for name, (data, mtime) in before.items():
        assert (tmp_path / name).read_bytes() == data and (tmp_path / name).stat().st_mtime_ns == mtime
    # deterministic: the resumed episode's file is the uninterrupted run's
    last = demo_file(EPISODES[-1])
    assert (tmp_path / last).read_bytes() == (demo_dir / last).read_bytes()


def test_recording_refuses_another_splits_file(demo_dir, tmp_path):
    shutil.copy(demo_dir / demo_file(0), tmp_path / demo_file(0))
    with pytest.raises(SkillDemoFolderError, match="record each split into its own folder"):
        record_skill_demos("valid_seen", tmp_path, [0], resolution=RESOLUTION)


def test_a_damaged_demo_file_is_a_clear_error(tmp_path):
    (tmp_path / demo_file(3)).write_text('{"format": "vsgm-bench-skill-demos"')
    with pytest.raises(SkillDemoFolderError, match="skilldemo_3.json is not a readable skill demo"):
        read_skill_demo(tmp_path / demo_file(3))
    with pytest.raises(SkillDemoFolderError, match="does not exist"):
        load_skill_demos(tmp_path / "missing")


def test_training_lowers_the_loss_and_resumes_exactly(trained):
    out, first, resumed, whole = trained
    losses = [epoch["train_loss"] for epoch in resumed["history"]]
    assert len(losses) == 6 and losses[-1] < losses[0]
    assert resumed["history"][:3] == first["history"]
    assert resumed["train_episodes"] == 3 and resumed["valid_episodes"] == 1
    assert all(epoch["valid_loss"] is not None for epoch in resumed["history"])
    # resuming from last.pt gives the uninterrupted run's losses
    strip = [{k: v for k, v in e.items() if k != "seconds"} for e in resumed["history"]]
    assert strip == [{k: v for k, v in e.items() if k != "seconds"} for e in whole["history"]]
    assert (out / LAST_CHECKPOINT).is_file() and (out / FINAL_CHECKPOINT).is_file()
    valid = [epoch["valid_loss"] for epoch in resumed["history"]]
    assert resumed["best_epoch"] == 1 + valid.index(min(valid))
    assert load_skill_bc(out / FINAL_CHECKPOINT)[2]["state"]["epoch"] == resumed["best_epoch"]
    assert json.loads((out / TRAINING_LOG).read_text())["history"] == json.loads(json.dumps(resumed["history"]))


def test_resuming_with_another_configuration_is_refused(trained, demo_dir):
    out = trained[0]
    with pytest.raises(ValueError, match="trained with another configuration"):
        train_skill_bc(demo_dir, out, epochs=7, lr=0.5, success_only=False, progress=False)


def test_skill_texts_are_parsed_into_their_parts():
    for skill in EB_SKILLS:
        assert parse_skill(skill.text) == skill
    assert parse_skill("find a Cabinet_12") == Skill(Verb.FIND, "Cabinet_12")
    assert split_target("Cabinet_12") == ("Cabinet", 12) and split_target("Cabinet") == ("Cabinet", 1)
    assert type_words("CellPhone") == ["cellphone", "cell", "phone"]
    with pytest.raises(ValueError, match="is not a skill text"):
        parse_skill("fly to the Moon")


def test_the_model_scores_a_list_it_never_saw(trained):
    model, vocab, _ = load_skill_bc(trained[0] / FINAL_CHECKPOINT)
    skills = ["find a Ottoman_7", "pick up the Vase", "put down the object in hand", "open the Safe_3", "find a Vase"]
    encoded = encode_skills(skills, vocab, model.config.max_instance)
    assert encoded.instances.tolist() == [7, 1, 0, 3, 1]
    with torch.no_grad():
        logits = model(vocab.goal("Put a vase on the ottoman."), encoded, [(4, SUCCEEDED), (0, FAILED)])
    assert logits.shape == (3, len(skills)) and torch.isfinite(logits).all()
    assert logits.std(dim=1).min() > 0  # the skills' parts make their scores differ


def test_the_agent_acts_on_a_real_episode(trained):
    agent = make_agent("skill-bc", checkpoint=trained[0] / FINAL_CHECKPOINT)
    assert not agent.requirements.privileged
    env = make_skill_env(split="valid_seen", resolution=RESOLUTION, max_steps=MAX_SKILLS)
    try:
        result = evaluate_skill_episode(env, agent, 0)
        skills = [skill.text for skill in env.skills]
    finally:
        env.close()
    assert 1 <= result.steps <= MAX_SKILLS
    assert all(step.skill in skills for step in result.trace)


def test_the_agent_does_not_retry_failed_skills_before_a_success(trained):
    agent = SkillBCAgent(trained[0] / FINAL_CHECKPOINT)
    skills = tuple(s.text for s in EB_SKILLS)
    agent.reset(AgentTask("Put a mug in the cabinet.", ()))
    first = agent.act({"goal": "", "skills": skills, "feedback": ""})
    second = agent.act({"goal": "", "skills": skills, "feedback": "Last action is invalid. Cannot find Mug"})
    assert 0 <= first < len(skills) and 0 <= second < len(skills) and second != first
    assert torch.isfinite(agent.scores).sum() == len(skills) - 1
    third = agent.act({"goal": "", "skills": skills, "feedback": "Last action is invalid. Cannot find Cabinet"})
    assert third not in (first, second)  # no alternating between failing skills
    assert torch.isfinite(agent.scores).sum() == len(skills) - 2
    # a success lifts the mask: what failed may work now
    agent.act({"goal": "", "skills": skills, "feedback": SUCCESS_FEEDBACK})
    assert torch.isfinite(agent.scores).all()


def test_a_bad_checkpoint_is_a_clear_value_error(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        make_agent("skill-bc", checkpoint=tmp_path / "missing.pt")
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="is not a vsgm-bench checkpoint"):
        SkillBCAgent(garbage)
    other = tmp_path / "moca.pt"
    torch.save({"agent": "moca", "policy_config": {}}, other)
    with pytest.raises(ValueError, match="was trained for agent 'moca', not 'skill-bc'"):
        SkillBCAgent(other)


def test_the_shipped_checkpoint_loads_by_default_and_is_small():
    path = shipped_checkpoint_path("skill-bc")
    assert os.path.getsize(path) < 5 * 2**20
    agent = SkillBCAgent()
    assert "optimizer" not in load_skill_bc(path)[2] and len(agent.vocab) > 4


@pytest.mark.slow
def test_longer_training_imitates_the_demos(demo_dir, tmp_path):
    """Trained longer on the four demos, the model picks the expert's skill at most teacher-forced steps."""
    train_skill_bc(demo_dir, tmp_path, epochs=40, valid_fraction=0.0, success_only=False, progress=False)
    model, vocab, _ = load_skill_bc(tmp_path / FINAL_CHECKPOINT)
    right = total = 0
    for demo in load_skill_demos(demo_dir):
        index = {text: i for i, text in enumerate(demo.skills)}
        steps = [index[step.skill] for step in demo.steps]
        flags = [SUCCEEDED if step.success else FAILED for step in demo.steps]
        with torch.no_grad():
            logits = model(
                vocab.goal(demo.goal),
                encode_skills(demo.skills, vocab, model.config.max_instance),
                list(zip(steps, flags))[:-1],
            )
        right += int((logits.argmax(1) == torch.tensor(steps)).sum())
        total += len(steps)
    assert right / total >= 0.8
