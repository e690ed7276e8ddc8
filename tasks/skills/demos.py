"""Skill-level expert demonstrations: what ``skill-expert`` chose, and what the env said, per episode.

The data a skill-level behaviour-cloning baseline learns from (issue 17, item 5; ``agents/skills/bc.py``).
This module is their format and reader; the recorder (``vsgm_bench.data.skill_demos``) runs
``skill-expert`` on listed episodes of a split with the skill level's episode loop
(``vsgm_bench.evaluation.skill``, EB-ALFRED's ``evaluator/eb_alfred_evaluator.py``), keeping its
trace, and writes one JSON file per episode, ``skilldemo_{index}.json`` (``index``: the episode's
index in the split's list, ``tasks.episodes.select_episodes``' index space)::

    {"format": "vsgm-bench-skill-demos", "version": 1, "split", "episode_index", "episode_name",
     "task_type", "goal", "skills": [the episode's skill texts],
     "steps": [{"skill", "feedback", "success"} per skill run], "success"}

Each file is written atomically (``vsgm_bench.core.files``) once its episode has ended, so a file of its
final name is always complete; a rerun skips the episodes whose file exists, so a run killed at any
point (``kill -9`` included) loses at most the episode in flight, and resuming ends with the same
files as an uninterrupted run: the expert is deterministic and every episode is reset with seed 0.
``files.exclusive_lock`` keeps two recorders out of one folder.

No recorded field is an image, but the resolution still matters: an interaction needs its target on
at least 10 pixels of the head camera (docs/SKILLS.md), so at 64 pixels the expert's finds and
pick-ups fail where they succeed at EB's 500. Demos are therefore recorded at the resolution the
skill level is evaluated at (``EB_RESOLUTION``).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from vsgm_bench.tasks.skills.env import EB_RESOLUTION

FORMAT_NAME = "vsgm-bench-skill-demos"
FORMAT_VERSION = 1
DEMO_FILES = "skilldemo_*.json"
"""The glob pattern of a folder's demo files."""
DEMO_RESOLUTION = EB_RESOLUTION
"""The head camera's side in pixels while recording: the evaluation's, since sight depends on it."""
DEMO_SEED = 0
"""The reset seed of every recorded episode (``evaluate_skill_agent``'s default)."""
EXPERT = "skill-expert"


def demo_file(index: int) -> str:
    """The file name of the demo of the split's episode ``index``."""
    return f"skilldemo_{index}.json"


@dataclass(frozen=True)
class SkillDemoStep:
    """One skill the expert ran."""

    skill: str
    """Its text (``obs["skills"][action]``)."""
    feedback: str
    """EB-ALFRED's feedback text about it."""
    success: bool
    """Whether it succeeded (EB's ``last_action_success``)."""


@dataclass(frozen=True)
class SkillDemo:
    """The skill expert's run of one listed episode."""

    split: str
    episode_index: int
    """The episode's index in the split's list."""
    episode_name: str
    """Its listed name (``Episode.id``)."""
    task_type: str
    goal: str
    """The instruction (``obs["goal"]``)."""
    skills: tuple[str, ...]
    """The episode's skill list (``obs["skills"]``)."""
    steps: tuple[SkillDemoStep, ...]
    success: bool
    """Every goal condition held at the end."""

    def __post_init__(self):
        unknown = [step.skill for step in self.steps if step.skill not in self.skills]
        if unknown:
            raise ValueError(f"demo of {self.episode_name}: skill {unknown[0]!r} is not in the episode's skill list")

    def to_dict(self) -> dict[str, Any]:
        return {"format": FORMAT_NAME, "version": FORMAT_VERSION, **asdict(self)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SkillDemo:
        if data.get("format") != FORMAT_NAME or data.get("version") != FORMAT_VERSION:
            raise ValueError(
                f"not a {FORMAT_NAME} version {FORMAT_VERSION} record "
                f"(format {data.get('format')!r}, version {data.get('version')!r})"
            )
        return cls(
            split=data["split"],
            episode_index=int(data["episode_index"]),
            episode_name=data["episode_name"],
            task_type=data["task_type"],
            goal=data["goal"],
            skills=tuple(data["skills"]),
            steps=tuple(SkillDemoStep(s["skill"], s["feedback"], bool(s["success"])) for s in data["steps"]),
            success=bool(data["success"]),
        )


class SkillDemoFolderError(ValueError):
    """A demo folder that cannot be recorded into or read."""


def read_skill_demo(path: str | Path) -> SkillDemo:
    """The demo in ``path``; SkillDemoFolderError naming the file when it is not a whole record."""
    path = Path(path)
    try:
        return SkillDemo.from_dict(json.loads(path.read_text()))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError, ValueError) as err:
        raise SkillDemoFolderError(f"{path} is not a readable skill demo ({err}); delete it and record again") from err


def load_skill_demos(demo_dir: str | Path) -> list[SkillDemo]:
    """Every demo of a folder, in episode order; SkillDemoFolderError when the folder has none."""
    demo_dir = Path(demo_dir)
    if not demo_dir.is_dir():
        raise SkillDemoFolderError(f"skill demo folder {demo_dir} does not exist")
    demos = [read_skill_demo(path) for path in demo_dir.glob(DEMO_FILES)]
    if not demos:
        raise SkillDemoFolderError(f"{demo_dir} holds no skill demos ({DEMO_FILES}); record them first")
    return sorted(demos, key=lambda demo: (demo.split, demo.episode_index))
