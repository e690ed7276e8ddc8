"""``vsgm-bench skills ...``: the skill level's capability subsets, skill demonstrations and the
skill-bc baseline (docs/SKILLS.md)."""

from __future__ import annotations

from pathlib import Path

import typer

from vsgm_bench.cli.common import Splits, check_split, fail, writable_dir

app = typer.Typer(
    help="The skill level (docs/SKILLS.md): capability subsets, skill demonstrations, the skill-bc baseline.",
    no_args_is_help=True,
)


@app.command("record")
def skills_record(
    split: str = typer.Option("train", help="The split whose listed episodes the skill expert plays."),
    out: Path = typer.Option(Path("skilldemos"), help="Demo folder: one skilldemo_<index>.json per episode."),
    resolution: int | None = typer.Option(
        None, min=32, help="Head-camera size (default EB-ALFRED's 500; skills need 10 pixels of a target in sight)."
    ),
) -> None:
    """Records the skill expert's skills and EB's feedback on every listed episode of a split, the
    skill-bc baseline's training data; resumable (recorded episodes are kept and skipped)."""
    from tqdm import tqdm

    import vsgm_bench.agents  # noqa: F401
    from vsgm_bench.core.runtime import configure_threads
    from vsgm_bench.data.skill_demos import record_skill_demos
    from vsgm_bench.tasks.episodes import load_episodes
    from vsgm_bench.tasks.skills.demos import DEMO_FILES, DEMO_RESOLUTION, SkillDemoFolderError

    check_split(split)
    writable_dir(out)
    configure_threads()
    total = len(load_episodes(split))
    done = len(list(out.glob(DEMO_FILES)))
    with tqdm(total=total, initial=min(done, total), desc=f"skill demos of {split}", unit="episode") as bar:
        try:
            demos = record_skill_demos(
                split, out, resolution=resolution or DEMO_RESOLUTION, progress=lambda demo: bar.update()
            )
        except SkillDemoFolderError as err:
            fail(str(err))
    typer.echo(f"{out}: {len(demos)} skill demos of {split}, {sum(d.success for d in demos)} solved")


@app.command("train")
def skills_train(
    demos: Path = typer.Option(..., help="A `vsgm-bench skills record` folder."),
    out: Path = typer.Option(..., help="Run folder: last.pt, best.pt, skill_bc.pt and training_log.json."),
    epochs: int = typer.Option(12, min=1),
    seed: int = typer.Option(0),
) -> None:
    """Trains the skill-bc baseline by behaviour cloning on skill demos (resumes from OUT/last.pt);
    OUT/skill_bc.pt is the checkpoint to ship or pass as --checkpoint."""
    import vsgm_bench.agents  # noqa: F401
    from vsgm_bench.agents.skills.bc import train_skill_bc
    from vsgm_bench.core.runtime import configure_threads

    if not demos.is_dir():
        fail(f"{demos} is not a folder of skill demos (make one with `vsgm-bench skills record`)")
    writable_dir(out)
    configure_threads()
    try:
        log = train_skill_bc(demos, out, epochs=epochs, seed=seed)
    except ValueError as err:
        fail(str(err))
    best = log["history"][log["best_epoch"] - 1]
    typer.echo(f"wrote {out / 'skill_bc.pt'} (epoch {best['epoch']}, validation loss {best['valid_loss']:.3f})")


@app.command("subsets")
def skills_subsets(
    split: Splits = ("valid_seen", "valid_unseen", "tests_seen", "tests_unseen"),
    demos: Path = typer.Option(
        Path("subset-demos"),
        help="Folder of the skill expert's runs of the long-horizon candidates, one subfolder per split "
        "(`skills record`'s files; resumable: recorded runs are kept and reused).",
    ),
) -> None:
    """Writes the six capability subsets of each split at the current subset version (EB-ALFRED's
    base, common_sense, complex_instruction, spatial, visual_appearance, long_horizon) from its
    episode list and the skill expert's runs of the long-horizon candidates (recorded first, at EB's
    500 pixels); deterministic: the same list gives a byte-identical file."""
    from tqdm import tqdm

    import vsgm_bench.agents  # noqa: F401
    from vsgm_bench.core.runtime import configure_threads
    from vsgm_bench.data.skill_demos import record_skill_demos
    from vsgm_bench.tasks.skills.demos import SkillDemoFolderError, demo_file
    from vsgm_bench.tasks.skills.subsets import SUBSET_SPLITS, ExpertRun, generate_subsets, read_subsets

    for name in split:
        if name not in SUBSET_SPLITS:
            fail(f"no capability subsets for split {name!r}; they are made for {', '.join(SUBSET_SPLITS)}")
    configure_threads()
    for name in split:
        folder = writable_dir(demos / name)

        def expert(indices, name=name, folder=folder):
            kept = sum((folder / demo_file(i)).exists() for i in indices)
            with tqdm(total=len(indices), initial=kept, desc=f"skill-expert runs of {name}", unit="episode") as bar:
                runs = record_skill_demos(name, folder, indices, progress=lambda demo: bar.update())
            return {d.episode_index: ExpertRun.of(d) for d in runs}

        try:
            path = generate_subsets(name, expert)
        except SkillDemoFolderError as err:
            fail(str(err))
        counts = ", ".join(f"{subset} {len(entries)}" for subset, entries in read_subsets(path).subsets.items())
        typer.echo(f"wrote {path}: {counts}")
