"""``vsgm-bench episodes ...``: build, verify, repair, annotate and show the splits' fixed episode lists."""

from __future__ import annotations

from pathlib import Path

import typer

from vsgm_bench.cli.common import (
    RayAddress,
    Splits,
    Tasks,
    Workers,
    check_ray,
    check_split,
    clocked_progress,
    fail,
    task_names,
    writable_dir,
)

app = typer.Typer(help="Build and show the splits' fixed episode lists.", no_args_is_help=True)


@app.command("generate")
def episodes_generate(
    split: str = typer.Option(
        ...,
        help="train, valid_seen, valid_unseen, tests_seen, tests_unseen, or private: a fresh tests_unseen list "
        "drawn from --seed (a seed only you know) into --out, with tests_unseen's ALFRED counts by default.",
    ),
    per_type: int | None = typer.Option(None, min=1, help="Expert-solved episodes per task type [default: 10]."),
    alfred_sizes: bool = typer.Option(
        False, "--alfred-sizes", help="ALFRED's episodes per task type of the split instead of --per-type."
    ),
    seed: int = typer.Option(0),
    out: Path | None = typer.Option(None, help="List file (default: the shipped one)."),
    tasks: Tasks = ("all",),
    workers: Workers = 1,
) -> None:
    """(Re)builds a split's episode list deterministically; resumes an interrupted run; grows a
    list when --per-type is raised or --alfred-sizes given (new episodes are appended). With
    --split private, draws a maintainer's private test list (docs/SUBMITTING.md)."""
    from tqdm import tqdm

    from vsgm_bench.core.runtime import configure_threads
    from vsgm_bench.tasks import episodes as lists

    if split == lists.PRIVATE_SPLIT:
        if out is None:
            fail("--split private writes a list that only its holder keeps: give --out FILE")
        if out.resolve() == lists.episodes_path(lists.PRIVATE_OF).resolve():
            fail(f"--out {out} is the shipped {lists.PRIVATE_OF} list; a private list goes elsewhere")
        if seed == lists.list_seed(lists.episodes_path(lists.PRIVATE_OF)):
            fail(f"--seed {seed} is the shipped {lists.PRIVATE_OF} list's: it would draw that list again")
        split, alfred_sizes = lists.PRIVATE_OF, per_type is None
    check_split(split)
    per_type = 10 if per_type is None else per_type
    path = out or lists.episodes_path(split)
    writable_dir(path.parent)
    configure_threads()
    chosen = task_names(tasks)
    sizes = lists.alfred_sizes(split) if alfred_sizes else dict.fromkeys(chosen, per_type)
    targets = {name: sizes[name] for name in chosen}
    listed = lists.listed_per_type(path)
    done = sum(min(listed[name], target) for name, target in targets.items())
    with tqdm(total=sum(targets.values()), initial=done, desc=f"{split} episodes", unit="episode") as bar:
        episodes = lists.generate_split(
            split, targets, seed, out=path, progress=lambda _: bar.update(), workers=workers
        )
    typer.echo(f"{len(episodes)} episodes in {path}")


@app.command("strips")
def episodes_strips(
    split: str = typer.Option("valid_seen"),
    out: Path = typer.Option(Path("docs/episodes")),
    tile: int = typer.Option(200, min=64, max=600),
) -> None:
    """Renders one expert demonstration per task type as a PNG strip (a frame per subgoal)."""
    from vsgm_bench.core.runtime import configure_threads
    from vsgm_bench.strips import write_strips

    check_split(split)
    writable_dir(out)
    configure_threads()
    for path in write_strips(split, out, tile):
        typer.echo(f"wrote {path}")


@app.command("verify")
def episodes_verify(
    split: Splits = ("valid_seen",),
    record: Path = typer.Option(
        Path("runs/verify"),
        help="Folder of each split's record (<split>.jsonl, resumed by the next run) and summary (<split>.json).",
    ),
    workers: Workers = 1,
    ray: RayAddress = None,
    list_file: Path | None = typer.Option(
        None, "--list", help="List file to verify instead of the shipped one (one --split: its split)."
    ),
) -> None:
    """Replays every listed expert demonstration and checks that it solves its episode; an interrupted
    run resumes from its record, replaying only what it had not verified (or the list changed since)."""
    from tqdm import tqdm

    from vsgm_bench.core.runtime import configure_threads
    from vsgm_bench.core.workers import RayAddressError, WorkerFailed
    from vsgm_bench.tasks.verification import verify_split

    for name in split:
        check_split(name)
    if list_file is not None and len(split) != 1:
        fail(f"--list verifies one split's list; got {len(split)} --split")
    if list_file is not None and not list_file.is_file():
        fail(f"no list file at {list_file}")
    writable_dir(record)
    check_ray(ray)
    configure_threads()
    unsolved = []
    for name in split:
        with tqdm(desc=f"verify {name}", unit="episode") as bar:
            try:  # the clock (rate, ETA) starts after what the record already held
                verification = verify_split(
                    name, record, workers, progress=clocked_progress(bar), path=list_file, ray_address=ray
                )
            except (ValueError, RayAddressError, WorkerFailed) as err:
                fail(str(err))
        typer.echo(
            f"{name}: {verification.solved}/{verification.listed} solved by the expert replay "
            f"({verification.resumed} from the record in {record})"
        )
        if verification.failed:
            unsolved.append(f"{len(verification.failed)} {name} ({', '.join(verification.failed[:5])})")
    if unsolved:
        fail(f"episodes not solved: {'; '.join(unsolved)}")


def _over_lists(splits: list[str], verb: str, work):
    """``work(split, progress=...)`` on each split's list in turn, with a progress bar per list;
    yields (split, what ``work`` returned). The splits are checked before any work starts."""
    from tqdm import tqdm

    import vsgm_bench  # noqa: F401
    from vsgm_bench.core.runtime import configure_threads
    from vsgm_bench.tasks.episodes import load_episodes

    for name in splits:
        check_split(name)
    configure_threads()
    for name in splits:
        with tqdm(total=len(load_episodes(name)), desc=f"{verb} {name}", unit="episode") as bar:
            done = work(name, progress=lambda episode: bar.update())
        load_episodes.cache_clear()
        yield name, done


@app.command("repair")
def episodes_repair(
    split: Splits = ("valid_seen",),
) -> None:
    """Brings listed episodes up to today's sampling and world rules, slot by slot: an expert
    replay that fails is planned again, a slot whose parameters break a rule (or whose task the
    expert no longer solves) is drawn again; every other episode stays byte-identical.
    docs/TASKS.md, 'Sampler and fixed episode lists'."""

    import vsgm_bench  # noqa: F401
    from vsgm_bench.tasks.episodes import repair

    for name, done in _over_lists(split, "repair", repair):
        typer.echo(
            f"{name}: {len(done.replanned)} planned again, {len(done.redrawn)} drawn again, "
            f"{len(done.unsolved)} left unsolved"
        )
        for label, ids in (("planned again", done.replanned), ("drawn again", done.redrawn)):
            for episode_id in ids:
                typer.echo(f"  {label}: {episode_id}")
        if done.unsolved:
            fail(f"{len(done.unsolved)} {name} episodes could not be repaired: {', '.join(done.unsolved)}")


@app.command("annotate")
def episodes_annotate(
    split: Splits = ("valid_seen",),
) -> None:
    """Gives every listed episode ALFRED's three language annotations (goal and step-by-step
    instructions, each from its own seed), keeping those it has; resumable. docs/TASKS.md,
    'Language'."""

    import vsgm_bench  # noqa: F401
    from vsgm_bench.tasks.episodes import annotate

    for name, done in _over_lists(split, "annotate", annotate):
        typer.echo(f"{name}: {len(done.annotated)} episodes annotated")
        for episode_id in done.first_differs:
            typer.echo(f"  first annotation written again differs (the listed one is kept): {episode_id}")


@app.command("list")
def episodes_list(split: str = typer.Option("valid_seen")) -> None:
    """Counts a split's listed episodes per task type, sliced or not."""
    from collections import Counter

    from vsgm_bench.tasks.episodes import load_episodes

    check_split(split)
    try:
        episodes = load_episodes(split)
    except FileNotFoundError as err:
        fail(str(err))
    counts = Counter((e.params.task_type, e.params.object_sliced) for e in episodes)
    for (kind, sliced), count in sorted(counts.items()):
        typer.echo(f"{kind:38s} {'sliced' if sliced else 'whole ':6s} {count}")
    typer.echo(
        f"{len(episodes)} episodes, mean expert length {sum(e.expert_length for e in episodes) / len(episodes):.1f}"
    )
