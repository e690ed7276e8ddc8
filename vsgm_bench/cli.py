"""The ``vsgm-bench`` command line.

Sub-commands are grouped by what they act on; ``vsgm-bench assets ...`` regenerates, checks and
shows the asset library. Errors a user can cause (a bad path, a missing file) print one line and
exit non-zero; they never end in a traceback.
"""

from __future__ import annotations

import filecmp
import tempfile
from pathlib import Path
from typing import Optional

import typer

app = typer.Typer(help="vsgm-bench: ALFRED-style household benchmark on ManiSkill 3 / SAPIEN.",
                  no_args_is_help=True, pretty_exceptions_enable=False)
assets_app = typer.Typer(help="Build, check and show the household asset library.", no_args_is_help=True)
app.add_typer(assets_app, name="assets")


def fail(message: str) -> None:
    """Prints a one-line error and exits with status 2."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code=2)


def _default_meshes_dir() -> Path:
    from vsgm_bench.envs.objects import meshes_dir

    return meshes_dir()


def _writable_dir(path: Path) -> Path:
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".vsgm-write-test"
        probe.touch()
        probe.unlink()
    except OSError as err:
        fail(f"cannot write to {path}: {err.strerror}")
    return path


@assets_app.command("build")
def assets_build(out: Optional[Path] = typer.Option(None, help="Output folder (default: the package's assets/meshes).")) -> None:
    """Regenerates every mesh of the catalog, deterministically."""
    from vsgm_bench.envs.catalog import load_catalog
    from vsgm_bench.envs.geometry import build_assets

    target = _writable_dir(out or _default_meshes_dir())
    manifest = build_assets(load_catalog(), target)
    files = sum(1 for _ in target.glob("*.obj"))
    typer.echo(f"built {len(manifest)} classes, {files} mesh files in {target}")


def stale_asset_files(reference: Path) -> list[str]:
    """Files under ``reference`` that differ from a fresh build (missing, extra or changed)."""
    from vsgm_bench.envs.catalog import load_catalog
    from vsgm_bench.envs.geometry import build_assets

    with tempfile.TemporaryDirectory() as tmp:
        fresh = Path(tmp)
        build_assets(load_catalog(), fresh)
        names = sorted({p.name for p in fresh.iterdir()} | {p.name for p in reference.iterdir() if p.is_file()})
        return [n for n in names if not ((reference / n).exists() and (fresh / n).exists()
                                         and filecmp.cmp(reference / n, fresh / n, shallow=False))]


@assets_app.command("check")
def assets_check(path: Optional[Path] = typer.Option(None, help="Mesh folder to check (default: the package's).")) -> None:
    """Checks that the committed meshes equal a fresh build of the catalog."""
    reference = path or _default_meshes_dir()
    if not reference.is_dir():
        fail(f"{reference} is not a folder")
    stale = stale_asset_files(reference)
    if stale:
        fail(f"{len(stale)} mesh files differ from a fresh build (run `vsgm-bench assets build`): {', '.join(stale[:5])}")
    typer.echo(f"{reference}: up to date with the catalog")


@assets_app.command("sheet")
def assets_sheet(out: Path = typer.Option(Path("docs/contact_sheet.png"), help="PNG to write."),
                 columns: int = typer.Option(10, min=1, help="Tiles per row."),
                 tile: int = typer.Option(256, min=64, max=1024, help="Tile side in pixels.")) -> None:
    """Renders every class (and its visible states) through SAPIEN into one PNG."""
    from vsgm_bench.contact_sheet import render_contact_sheet
    from vsgm_bench.runtime import configure_threads

    configure_threads()
    if out.suffix.lower() != ".png":
        fail(f"{out} must end in .png")
    _writable_dir(out.parent)
    render_contact_sheet(out, columns=columns, tile=tile)
    typer.echo(f"wrote {out}")


@app.command("bench")
def bench(steps: int = typer.Option(200, min=10, help="Actions timed per floor plan (and PickCube steps)."),
          floor_plans: list[int] = typer.Option([1, 201, 301, 401], "--floor-plan", help="Floor plans to time (repeat)."),
          width: int = typer.Option(300, min=16), height: int = typer.Option(300, min=16),
          seed: int = typer.Option(0), out: Optional[Path] = typer.Option(None, help="Write the report as JSON here.")) -> None:
    """Times the world's steps and resets against ManiSkill's PickCube-v1 in the same run."""
    import json

    from vsgm_bench.bench import report_table, run_benchmark
    from vsgm_bench.envs.floor_plans import room_type_of
    from vsgm_bench.runtime import configure_threads

    for number in floor_plans:
        try:
            room_type_of(number)
        except ValueError as err:
            fail(str(err))
    if out is not None:
        _writable_dir(out.parent)
    configure_threads()
    report = run_benchmark(floor_plans, steps, width, height, seed)
    typer.echo(report_table(report))
    if out is not None:
        out.write_text(json.dumps(report, indent=1) + "\n")
        typer.echo(f"wrote {out}")


@app.command("tour")
def tour(floor_plan: int = typer.Option(1, help="Floor plan to tour."),
         out: Path = typer.Option(Path("runs/tour"), help="Folder for the frames, tour.gif and tour.png."),
         rooms: Optional[Path] = typer.Option(None, help="Also write one head/third-person PNG per room type here."),
         seed: int = typer.Option(0)) -> None:
    """Renders a tour of a floor plan: every piece of furniture, opened and switched on."""
    import gymnasium as gym
    from tqdm import tqdm

    import vsgm_bench  # noqa: F401
    from vsgm_bench.envs.floor_plans import floor_plan as build_plan
    from vsgm_bench.runtime import configure_threads
    from vsgm_bench.tour import render_rooms, tour_frames, write_tour

    try:
        plan = build_plan(floor_plan)
    except ValueError as err:
        fail(str(err))
    _writable_dir(out)
    if rooms is not None:
        _writable_dir(rooms)
    configure_threads()
    env = gym.make("VSGM-Household-v0", floor_plan=floor_plan, render_mode="rgb_array").unwrapped
    try:
        stops = sum(1 for p in plan.furniture)
        with tqdm(total=stops, desc=f"touring FloorPlan{floor_plan}", unit="stop") as bar:
            frames = tour_frames(env, floor_plan, seed, progress=bar.update)
        written = write_tour(frames, out)
        typer.echo(f"{len(frames)} frames; {written['gif']}, {written['overview']}")
        if rooms is not None:
            for path in render_rooms(env, rooms, seed=seed):
                typer.echo(f"wrote {path}")
    finally:
        env.close()


@app.command("list")
def list_everything() -> None:
    """Task types, splits with their floor plans and episode counts, and the registered agents."""
    from vsgm_bench.agents import AGENTS
    from vsgm_bench.envs.floor_plans import SPLITS, split_floor_plans
    from vsgm_bench.tasks.definitions import TASK_TYPES
    from vsgm_bench.tasks.episodes import load_episodes

    typer.echo("task types:")
    for name, kind in TASK_TYPES.items():
        typer.echo(f"  {kind.env_id:22s} {name:36s} rooms: {', '.join(sorted(kind.rooms))}")
    typer.echo("splits:")
    for split in SPLITS:
        plans = split_floor_plans(split)
        try:
            count = len(load_episodes(split))
        except FileNotFoundError:
            count = 0
        shown = ", ".join(map(str, plans)) if len(plans) <= 8 else f"{len(plans)} floor plans"
        typer.echo(f"  {split:13s} {count:4d} episodes  {shown}")
    typer.echo(f"agents: {', '.join(sorted(AGENTS))}")


@app.command("run")
def run(agent: str = typer.Option("expert", help="Registered agent name."),
        checkpoint: Optional[Path] = typer.Option(None, help="Agent checkpoint (learned agents)."),
        tasks: list[str] = typer.Option(["all"], "--tasks", help="Task types (ALFRED names or env ids), or all."),
        split: str = typer.Option("valid_seen"), episodes: Optional[int] = typer.Option(None, min=1, help="Episodes per task type (default: all listed)."),
        workers: int = typer.Option(1, min=1), out: Path = typer.Option(Path("runs/latest")),
        subgoals: bool = typer.Option(False, "--subgoals", help="Also run ALFRED's subgoal evaluation.")) -> None:
    """Evaluates an agent on a split's fixed episodes; writes results.json and episodes.csv."""
    from tqdm import tqdm

    from vsgm_bench.agents import AGENTS
    from vsgm_bench.runner import run_jobs, select_jobs, table, write_results
    from vsgm_bench.runtime import configure_threads
    from vsgm_bench.tasks.definitions import TASK_TYPES

    _check_split(split)
    if agent not in AGENTS:
        fail(f"unknown agent {agent!r}; registered agents: {', '.join(sorted(AGENTS))}")
    if checkpoint is not None and not checkpoint.exists():
        fail(f"checkpoint {checkpoint} does not exist")
    by_id = {t.env_id: name for name, t in TASK_TYPES.items()}
    chosen = []
    for name in tasks:
        if name == "all":
            chosen.extend(TASK_TYPES)
        elif name in TASK_TYPES or name in by_id:
            chosen.append(by_id.get(name, name))
        else:
            fail(f"unknown task {name!r}; choose ALFRED names or env ids: {', '.join(by_id)}")
    _writable_dir(out)
    configure_threads()
    jobs = select_jobs(list(dict.fromkeys(chosen)), split, episodes, agent, str(checkpoint) if checkpoint else None, subgoals)
    done = []
    with tqdm(total=len(jobs), desc=f"{agent} on {split}", unit="episode") as bar:
        def progress(result):
            done.append(result)
            bar.update()
            bar.set_postfix(SR=f"{sum(r.success for r in done) / len(done):.2f}",
                            GC=f"{sum(r.conditions_met for r in done) / sum(r.conditions_total for r in done):.2f}")
        results = run_jobs(jobs, workers, progress)
    config = {"agent": agent, "checkpoint": str(checkpoint) if checkpoint else None, "split": split,
              "tasks": list(dict.fromkeys(chosen)), "episodes_per_type": episodes, "workers": workers, "subgoals": subgoals}
    report = write_results(out, config, results)
    typer.echo(table(report))
    typer.echo(f"wrote {out / 'results.json'} and {out / 'episodes.csv'}")


@app.command("report")
def report(results: list[Path] = typer.Argument(..., help="results.json files (or run folders) to merge."),
           out: Path = typer.Option(Path("docs/report"), help="Folder for report.md and report.png.")) -> None:
    """Merges several runs into one markdown table and a PNG bar plot."""
    import json

    from vsgm_bench.runner import merge_reports, plot_reports

    reports, labels = [], []
    for path in results:
        file = path / "results.json" if path.is_dir() else path
        if not file.exists():
            fail(f"{file} does not exist")
        try:
            data = json.loads(file.read_text())
            data["aggregates"]["all"]
        except (json.JSONDecodeError, KeyError):
            fail(f"{file} is not a vsgm-bench results.json")
        reports.append(data)
        labels.append(f"{data['config']['agent']} ({data['config']['split']})")
    _writable_dir(out)
    table_text = merge_reports(reports, labels)
    (out / "report.md").write_text(table_text)
    plot_reports(reports, labels, out / "report.png")
    typer.echo(table_text)
    typer.echo(f"wrote {out / 'report.md'} and {out / 'report.png'}")


episodes_app = typer.Typer(help="Build and show the splits' fixed episode lists.", no_args_is_help=True)
app.add_typer(episodes_app, name="episodes")


def _check_split(split: str) -> None:
    from vsgm_bench.envs.floor_plans import SPLITS

    if split not in SPLITS:
        fail(f"unknown split {split!r}; choose from {', '.join(SPLITS)}")


@episodes_app.command("generate")
def episodes_generate(split: str = typer.Option(..., help="train, valid_seen, valid_unseen, tests_seen, tests_unseen."),
                      per_type: int = typer.Option(10, min=1, help="Expert-solved episodes per task type."),
                      seed: int = typer.Option(0), out: Optional[Path] = typer.Option(None, help="List file (default: the shipped one).")) -> None:
    """(Re)builds a split's episode list deterministically; resumes an interrupted run."""
    from tqdm import tqdm

    from vsgm_bench.runtime import configure_threads
    from vsgm_bench.tasks.definitions import TASK_TYPES
    from vsgm_bench.tasks.episodes import episodes_path, generate_split

    _check_split(split)
    path = out or episodes_path(split)
    _writable_dir(path.parent)
    configure_threads()
    with tqdm(total=per_type * len(TASK_TYPES), desc=f"{split} episodes", unit="episode") as bar:
        episodes = generate_split(split, per_type, seed, out=path, progress=lambda e: bar.update())
    typer.echo(f"{len(episodes)} episodes in {path}")


@episodes_app.command("strips")
def episodes_strips(split: str = typer.Option("valid_seen"), out: Path = typer.Option(Path("docs/episodes")),
                    tile: int = typer.Option(200, min=64, max=600)) -> None:
    """Renders one expert demonstration per task type as a PNG strip (a frame per subgoal)."""
    from vsgm_bench.runtime import configure_threads
    from vsgm_bench.strips import write_strips

    _check_split(split)
    _writable_dir(out)
    configure_threads()
    for path in write_strips(split, out, tile):
        typer.echo(f"wrote {path}")


@episodes_app.command("verify")
def episodes_verify(split: list[str] = typer.Option(["valid_seen"], "--split", help="Splits to verify (repeat).")) -> None:
    """Replays every listed expert demonstration and checks that it solves its episode."""
    import gymnasium as gym
    from tqdm import tqdm

    import vsgm_bench  # noqa: F401
    from vsgm_bench.runtime import configure_threads
    from vsgm_bench.tasks.episodes import load_episodes, verify

    for name in split:
        _check_split(name)
    configure_threads()
    env = gym.make("VSGM-Household-v0").unwrapped
    try:
        for name in split:
            episodes = list(load_episodes(name))
            with tqdm(total=len(episodes), desc=f"verify {name}", unit="episode") as bar:
                failed = verify(env, episodes, progress=lambda e, ok: bar.update())
            typer.echo(f"{name}: {len(episodes) - len(failed)}/{len(episodes)} solved by the expert replay")
            if failed:
                fail(f"{len(failed)} {name} episodes are not solved: {', '.join(failed[:5])}")
    finally:
        env.close()


@episodes_app.command("list")
def episodes_list(split: str = typer.Option("valid_seen")) -> None:
    """Counts a split's listed episodes per task type, sliced or not."""
    from collections import Counter

    from vsgm_bench.tasks.episodes import load_episodes

    _check_split(split)
    try:
        episodes = load_episodes(split)
    except FileNotFoundError as err:
        fail(str(err))
    counts = Counter((e.params.task_type, e.params.object_sliced) for e in episodes)
    for (kind, sliced), count in sorted(counts.items()):
        typer.echo(f"{kind:38s} {'sliced' if sliced else 'whole ':6s} {count}")
    typer.echo(f"{len(episodes)} episodes, mean expert length {sum(e.expert_length for e in episodes) / len(episodes):.1f}")


@assets_app.command("list")
def assets_list() -> None:
    """Lists the catalog's classes by kind, with their affordances."""
    from vsgm_bench.envs.catalog import KINDS, load_catalog

    catalog = load_catalog()
    for kind in KINDS:
        names = catalog.names(kind)
        typer.echo(f"{kind} ({len(names)}):")
        for name in names:
            typer.echo(f"  {name:15s} {', '.join(sorted(catalog[name].affordances))}")


if __name__ == "__main__":
    app()
