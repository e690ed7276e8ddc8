"""The skill expert's demonstrations recorded (``vsgm-bench skills record``), in the format of
``tasks.skills.demos``: one atomically written file per listed episode, resumable, one recorder per
folder."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from vsgm_bench.agents.base import make_agent
from vsgm_bench.core.files import exclusive_lock, temp_pattern, write_json
from vsgm_bench.evaluation.skill import evaluate_skill_episode
from vsgm_bench.tasks.episodes import MIXED_ENV_ID, load_episodes
from vsgm_bench.tasks.skills.demos import (
    DEMO_FILES,
    DEMO_RESOLUTION,
    DEMO_SEED,
    EXPERT,
    SkillDemo,
    SkillDemoFolderError,
    SkillDemoStep,
    demo_file,
    read_skill_demo,
)
from vsgm_bench.tasks.skills.env import make_skill_env


def record_skill_demos(
    split: str = "train",
    out_dir: str | Path = "skilldemos",
    indices: Sequence[int] | None = None,
    resolution: int = DEMO_RESOLUTION,
    progress: Callable[[SkillDemo], None] | None = None,
) -> list[SkillDemo]:
    """Records ``skill-expert`` on the listed episodes ``indices`` of ``split`` (all when None) into
    ``out_dir`` (created), one file per episode, in one skill env; episodes whose
    file exists are skipped (read back, not rerun). Returns the demos of ``indices`` in order;
    ``progress`` is called after each newly recorded one.

    Raises:
        SkillDemoFolderError: another recorder holds the folder, or an existing file of the split
            is not a whole record of it.
    """
    episodes = load_episodes(split)
    selected = list(range(len(episodes))) if indices is None else [int(i) for i in indices]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    demos: list[SkillDemo] = []
    env = None
    with exclusive_lock(out, SkillDemoFolderError(f"another skill demo recorder is writing to {out}")):
        for path in out.glob(temp_pattern(DEMO_FILES)):
            path.unlink(missing_ok=True)  # left by a recorder killed mid-write
        try:
            for index in selected:
                path = out / demo_file(index)
                if path.exists():
                    demo = read_skill_demo(path)
                    if demo.split != split or demo.episode_name != episodes[index].id:
                        raise SkillDemoFolderError(
                            f"{path} holds {demo.split} episode {demo.episode_name}, not {split} episode "
                            f"{index} ({episodes[index].id}); record each split into its own folder"
                        )
                    demos.append(demo)
                    continue
                if env is None:
                    env = make_skill_env(MIXED_ENV_ID, resolution=resolution, split=split)
                demo = _record(env, split, index)
                write_json(path, demo.to_dict())
                demos.append(demo)
                if progress is not None:
                    progress(demo)
        finally:
            if env is not None:
                env.close()
    return demos


def _record(env, split: str, index: int) -> SkillDemo:
    """The expert's run of episode ``index`` (``evaluation.evaluate_skill_episode``'s trace)."""
    result = evaluate_skill_episode(env, make_agent(EXPERT), index, DEMO_SEED)
    return SkillDemo(
        split,
        index,
        result.episode_name,
        result.task_type,
        result.instruction,
        tuple(skill.text for skill in env.skills),
        tuple(SkillDemoStep(s.skill, s.feedback, s.success) for s in result.trace if s.skill is not None),
        result.success,
    )
