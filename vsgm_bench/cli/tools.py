"""``vsgm-bench list``, ``bench`` and ``tour``: what the benchmark holds, how fast its world runs, a
room rendered stop by stop."""

from __future__ import annotations

from pathlib import Path

import typer

from vsgm_bench.cli.common import (
    Checkpoint,
    Height,
    PerceptionName,
    TrackName,
    Width,
    fail,
    track_and_perception,
    writable_dir,
)

app = typer.Typer()


@app.command("list")
def list_everything() -> None:
    """Task types (each env id with its task description), splits with their floor plans and episode
    counts, and the registered agents."""
    from vsgm_bench.agents import AGENTS
    from vsgm_bench.envs.floor_plans import SPLITS, split_floor_plans
    from vsgm_bench.tasks.definitions import TASK_TYPES
    from vsgm_bench.tasks.env import TASK_ENVS
    from vsgm_bench.tasks.episodes import MIXED_ENV_ID, load_episodes

    def description(env_id: str) -> str:
        return TASK_ENVS[env_id].__doc__.splitlines()[0]

    typer.echo("task types:")
    for name, kind in TASK_TYPES.items():
        typer.echo(f"  {kind.env_id:22s} {name:36s} rooms: {', '.join(sorted(kind.rooms))}")
        typer.echo(f"  {'':22s} {description(kind.env_id)}")
    typer.echo(f"  {MIXED_ENV_ID:22s} {description(MIXED_ENV_ID)}")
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


@app.command("bench")
def bench(
    steps: int = typer.Option(200, min=10, help="Actions timed per floor plan (and PickCube steps)."),
    floor_plans: list[int] = typer.Option([1, 201, 301, 401], "--floor-plan", help="Floor plans to time (repeat)."),
    width: Width = 300,
    height: Height = 300,
    seed: int = typer.Option(0),
    out: Path | None = typer.Option(None, help="Write the report as JSON here."),
    agent: str | None = typer.Option(None, help="Also time this registered agent's act() on real episodes."),
    checkpoint: Checkpoint = None,
    episodes: int = typer.Option(1, min=1, help="With --agent: valid_seen pick_and_place_simple episodes to run."),
    track: TrackName = "oracle",
    perception: PerceptionName = None,
    remote: bool = typer.Option(
        False,
        "--remote",
        help="With --agent: also play its episodes served on 127.0.0.1 (`serve-agent`), each in turn with the "
        "in-process agent, and report the per-step overhead (ratio measured in the same run).",
    ),
    throughput: bool = typer.Option(
        False,
        "--throughput",
        help="Also measure items/min with 1 and 2 workers: expert and VSGM evaluation, demos, episode generation.",
    ),
    expert_per_type: int | None = typer.Option(
        None, min=1, help="--throughput's valid_seen episodes per type, expert."
    ),
    vsgm_episodes: int | None = typer.Option(
        None, min=1, help="--throughput's valid_seen pick & place episodes, VSGM."
    ),
    demos_per_type: int | None = typer.Option(None, min=1, help="--throughput's trajectories per type recorded."),
    generated_per_type: int | None = typer.Option(None, min=1, help="--throughput's episodes per type generated."),
    training: bool = typer.Option(
        False, "--training", help="Also time MOCA and VSGM training (s per 1,000 frames, one thread) in turn."
    ),
    training_data: Path | None = typer.Option(
        None, help="--training's demo folder (default: a few train demos per type, recorded for it)."
    ),
    training_epochs: int | None = typer.Option(None, min=1, help="--training's epochs per run."),
    training_rounds: int | None = typer.Option(None, min=1, help="--training's runs of each agent, alternating."),
    training_demos_per_type: int | None = typer.Option(
        None, min=1, help="--training's train demos per type recorded when no --training-data is given."
    ),
    training_batch_size: list[int] | None = typer.Option(
        None, min=1, help="--training's batch size; repeat it to time each in turn (default: the configurations')."
    ),
    training_batching: list[str] | None = typer.Option(
        None,
        help="--training's batching, random or length (batches of similar lengths); repeat it to time each in "
        "turn (default: the configurations').",
    ),
) -> None:
    """Times the world's steps and resets against ManiSkill's PickCube-v1 in the same run."""
    from tqdm import tqdm

    from vsgm_bench.bench import (
        THROUGHPUT_RUNS,
        AgentBench,
        ThroughputSizes,
        TrainingSizes,
        bench_agent,
        bench_remote,
        bench_throughput,
        bench_training,
        report_table,
        run_benchmark,
    )
    from vsgm_bench.core.files import write_json
    from vsgm_bench.core.runtime import configure_threads
    from vsgm_bench.envs.floor_plans import room_type_of

    for number in floor_plans:
        try:
            room_type_of(number)
        except ValueError as err:
            fail(str(err))
    if agent is not None:
        chosen_track, perception = track_and_perception(agent, checkpoint, track, perception)
    elif track != "oracle" or perception is not None:
        fail("--track and --perception are options of --agent")
    elif remote:
        fail("--remote is an option of --agent: the agent it serves")
    if training_data is not None and not (training_data / "trajectories.json").is_file():
        fail(f"--training-data {training_data} is not a demo folder (no trajectories.json; `vsgm-bench generate`)")
    given_training = (
        training_data,
        training_epochs,
        training_rounds,
        training_demos_per_type,
        training_batch_size,
        training_batching,
    )
    if not training and any(given_training):
        fail(
            "--training-data, --training-epochs, --training-rounds, --training-demos-per-type, "
            "--training-batch-size and --training-batching go with --training"
        )
    if training:
        given = {
            "epochs": training_epochs,
            "rounds": training_rounds,
            "demos_per_type": training_demos_per_type,
            "batch_sizes": tuple(training_batch_size or ()),
            "batchings": tuple(training_batching or ()),
        }
        try:
            training_sizes = TrainingSizes(**{name: value for name, value in given.items() if value is not None})
        except ValueError as err:
            fail(str(err))
    if out is not None:
        writable_dir(out.parent)
    configure_threads()
    report = run_benchmark(floor_plans, steps, width, height, seed)
    if agent is not None:
        timed = AgentBench(
            agent, str(checkpoint) if checkpoint else None, episodes, width, height, chosen_track, perception
        )
        with tqdm(total=episodes, desc=f"{agent} act()", unit="episode") as bar:
            report["agent"] = bench_agent(timed, progress=bar.update)
        if remote:
            with tqdm(total=episodes, desc=f"{agent} served and in process", unit="episode") as bar:
                try:
                    report["remote"] = bench_remote(timed, progress=bar.update)
                except ValueError as err:
                    fail(str(err))
    if throughput:
        given = {
            "expert_per_type": expert_per_type,
            "vsgm_episodes": vsgm_episodes,
            "demos_per_type": demos_per_type,
            "generated_per_type": generated_per_type,
        }
        sizes = ThroughputSizes(**{name: value for name, value in given.items() if value is not None})
        with tqdm(total=THROUGHPUT_RUNS, desc="throughput", unit="run") as bar:
            report["throughput"] = bench_throughput(sizes, progress=bar.update)
    if training:
        with tqdm(total=training_sizes.runs, desc="training", unit="run") as bar:
            try:
                report["training"] = bench_training(training_sizes, training_data, progress=bar.update)
            except ValueError as err:
                fail(str(err))
    typer.echo(report_table(report))
    if out is not None:
        write_json(out, report)
        typer.echo(f"wrote {out}")


@app.command("tour")
def tour(
    floor_plan: int = typer.Option(1, help="Floor plan to tour."),
    out: Path = typer.Option(Path("runs/tour"), help="Folder for the frames, tour.gif and tour.png."),
    rooms: Path | None = typer.Option(None, help="Also write one head/third-person PNG per room type here."),
    seed: int = typer.Option(0),
) -> None:
    """Renders a tour of a floor plan: every piece of furniture, opened and switched on."""
    import gymnasium as gym
    from tqdm import tqdm

    import vsgm_bench  # noqa: F401
    from vsgm_bench.core.runtime import configure_threads
    from vsgm_bench.envs.floor_plans import load_floor_plan
    from vsgm_bench.tour import render_rooms, tour_frames, write_tour

    try:
        layout = load_floor_plan(floor_plan)
    except ValueError as err:
        fail(str(err))
    writable_dir(out)
    if rooms is not None:
        writable_dir(rooms)
    configure_threads()
    env = gym.make("VSGM-Household-v0", floor_plan=floor_plan, render_mode="rgb_array").unwrapped
    try:
        stops = sum(1 for p in layout.furniture)
        with tqdm(total=stops, desc=f"touring FloorPlan{floor_plan}", unit="stop") as bar:
            frames = tour_frames(env, floor_plan, seed, progress=bar.update)
        written = write_tour(frames, out)
        typer.echo(f"{len(frames)} frames; {written['gif']}, {written['overview']}")
        if rooms is not None:
            for path in render_rooms(env, rooms, seed=seed):
                typer.echo(f"wrote {path}")
    finally:
        env.close()
