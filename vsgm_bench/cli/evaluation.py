"""``vsgm-bench run``, ``report`` and ``replay``: agents evaluated on the fixed episodes,
their tables and plots, and the Rerun viewer on an episode."""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from vsgm_bench.cli.common import (
    AgentOptions,
    Checkpoint,
    LlmBackoff,
    LlmExamples,
    LlmImages,
    LlmJsonSchema,
    LlmMaxFailures,
    LlmMaxTokens,
    LlmRetries,
    LlmTemperature,
    LlmTimeout,
    PerceptionName,
    RayAddress,
    Tasks,
    TrackName,
    Workers,
    check_llm_server,
    check_ray,
    check_split,
    fail,
    llm_agent_for,
    llm_options,
    parse_accounting,
    parse_agent_options,
    parse_level,
    task_names,
    track_and_perception,
    writable_dir,
)
from vsgm_bench.cli.serving import check_remote_flags, remote_agent_options
from vsgm_bench.core.workers import DEFAULT_RETRIES, Limits

if TYPE_CHECKING:
    from vsgm_bench.evaluation.runner import RunSettings

app = typer.Typer()


@app.command("run")
def run(
    agent: str = typer.Option("expert", help="Registered agent name."),
    checkpoint: Checkpoint = None,
    tasks: Tasks = ("all",),
    split: str = typer.Option("valid_seen"),
    episodes: int | None = typer.Option(None, min=1, help="Episodes per task type (default: all listed)."),
    annotations: int | None = typer.Option(
        None,
        "--annotations",
        min=1,
        help="Evaluate each episode once per annotation, its first N (default: all listed, 3: ALFRED's repeat_idx).",
    ),
    workers: Workers = 1,
    out: Path = typer.Option(Path("runs/latest")),
    subgoals: bool = typer.Option(False, "--subgoals", help="Also run ALFRED's subgoal evaluation."),
    replay: Path | None = typer.Option(None, "--replay", help="Write one Rerun replay (.rrd) per episode here."),
    ray: RayAddress = None,
    accounting: str = typer.Option(
        "benchmark",
        "--accounting",
        metavar="benchmark|alfred",
        help="How t is counted: benchmark (every executed action; t = 0 scored as t = 1) or alfred "
        "(eval_task.py exactly: the 10th failed action is not in t, an episode whose first action is Stop "
        "is dropped). docs/TASKS.md, 'The evaluator'.",
    ),
    overwrite: bool = typer.Option(
        False,
        "--overwrite",
        help="Replace the run in --out (its records, results and replays) instead of resuming it or "
        "refusing a command with other settings.",
    ),
    level: str = typer.Option(
        "low",
        "--level",
        metavar="low|skill|text",
        help="The interface the agent acts through: ALFRED's 13 actions (low), EB-ALFRED's skills (skill) or "
        "ALFWorld's text commands (text); docs/SKILLS.md.",
    ),
    subset: str | None = typer.Option(
        None,
        "--subset",
        help="Skill/text level: a capability subset's entries (docs/SKILLS.md) instead of the list; NAME for the "
        "current version, NAME@VERSION for an older one (long_horizon@1); run.json records NAME@VERSION.",
    ),
    resolution: int | None = typer.Option(
        None,
        "--resolution",
        min=32,
        help="Skill/text level: head-camera size in pixels (square; default EB-ALFRED's 500, ALFWorld's 300).",
    ),
    llm_base_url: str | None = typer.Option(
        None, "--llm-base-url", help="The llm agent: an OpenAI-compatible server, e.g. http://127.0.0.1:8000/v1."
    ),
    llm_model: str | None = typer.Option(None, "--llm-model", help="The llm agent: the model name the server serves."),
    llm_api_key_env: str | None = typer.Option(
        None,
        "--llm-api-key-env",
        metavar="NAME",
        help="The llm agent: the environment variable that holds the server's API key (default OPENAI_API_KEY, "
        "sent only over https or to a loopback host; a named one that cannot be sent is an error).",
    ),
    llm_images: LlmImages = None,
    llm_json_schema: LlmJsonSchema = None,
    llm_timeout: LlmTimeout = None,
    llm_max_tokens: LlmMaxTokens = None,
    llm_temperature: LlmTemperature = None,
    llm_examples: LlmExamples = None,
    llm_max_failures: LlmMaxFailures = None,
    llm_retries: LlmRetries = None,
    llm_backoff: LlmBackoff = None,
    track: TrackName = "oracle",
    perception: PerceptionName = None,
    agent_option: AgentOptions = None,
    agent_url: str | None = typer.Option(
        None,
        "--agent-url",
        help="--agent remote: the agent server's URL (`vsgm-bench serve-agent`), e.g. http://127.0.0.1:8765.",
    ),
    agent_token_env: str | None = typer.Option(
        None,
        "--agent-token-env",
        metavar="NAME",
        help="--agent remote: the environment variable holding the server's token (run.json keeps the name only).",
    ),
    episode_list: Path | None = typer.Option(
        None,
        "--list",
        help="A list file of --split to evaluate on instead of the shipped list (a private test list: "
        "`vsgm-bench episodes generate --split private`).",
    ),
    shard: str | None = typer.Option(
        None,
        "--shard",
        metavar="I/N",
        help="Evaluate shard I (from 0) of N: a fixed share of the episodes by name and annotation; join "
        "the N shards' results with `vsgm-bench results merge`.",
    ),
    episode_timeout: float | None = typer.Option(
        None,
        "--episode-timeout",
        min=1,
        metavar="SECONDS",
        help="Wall-clock limit of an episode (a worker's first one includes building its env): its worker "
        "process is replaced and the episode tried again; also serially, in one worker process.",
    ),
    episode_retries: int = typer.Option(
        DEFAULT_RETRIES,
        "--episode-retries",
        min=0,
        help="Tries after the first when an episode's worker passes --episode-timeout or dies; then the "
        "episode is an error row (counted as a failure).",
    ),
) -> None:
    """Evaluates an agent on a split's fixed episodes; writes results.json and episodes.csv. Resumes
    the interrupted run of the same command in --out, skipping the episodes already done."""
    from vsgm_bench.agents.base import ActionLevel, Track
    from vsgm_bench.agents.remote import AGENT_NAME as REMOTE_AGENT
    from vsgm_bench.agents.remote import RemoteAgentError
    from vsgm_bench.core.runtime import configure_threads
    from vsgm_bench.core.workers import RayAddressError
    from vsgm_bench.evaluation.runner import (
        RunFolderError,
        RunSettings,
        RunSpec,
        Shard,
        replay_folder_lock,
        run_folder_lock,
    )

    check_split(split)
    if episode_list is not None:
        check_list_file(episode_list, split, subset)
    agent = llm_agent_for(agent, level)
    check_remote_flags(agent, agent_url, agent_token_env, checkpoint)
    chosen_track, perception = track_and_perception(agent, checkpoint, track, perception)
    chosen_accounting = parse_accounting(accounting)
    chosen_level = parse_level(level, agent, split, subset, subgoals, chosen_accounting, resolution)
    if chosen_level != ActionLevel.LOW and chosen_track != Track.ORACLE:
        fail(f"--track is the low level's; the {chosen_level} level has its own observation")
    from vsgm_bench.tasks.skills.subsets import SubsetRef

    subset_ref = None if subset is None else SubsetRef.parse(subset)
    long_chains = "long_horizon" if agent == "llm" and subset_ref and subset_ref.name == "long_horizon" else None
    agent_options = llm_options(
        agent,
        llm_base_url,
        llm_model,
        llm_api_key_env,
        images=llm_images,
        json_schema=llm_json_schema,
        timeout_s=llm_timeout,
        max_tokens=llm_max_tokens,
        temperature=llm_temperature,
        examples=llm_examples,
        example_set=long_chains,
        max_failures=llm_max_failures,
        retries=llm_retries,
        backoff_s=llm_backoff,
    ) | ({"perception": perception} if perception else {})
    if agent == REMOTE_AGENT:
        agent_options |= remote_agent_options(agent_url, agent_token_env, chosen_track)
    agent_options |= parse_agent_options(agent, agent_option or [], agent_options)
    check_ray(ray)
    try:
        chosen_shard = None if shard is None else Shard.parse(shard)
    except ValueError as err:
        fail(f"--shard: {err}")
    chosen = task_names(tasks)
    if "base_url" in agent_options:
        check_llm_server(agent, agent_options)
    writable_dir(out)
    if replay is not None:
        writable_dir(replay)
    configure_threads()
    spec = RunSpec(
        agent=agent,
        checkpoint=str(checkpoint) if checkpoint else None,
        split=split,
        tasks=tuple(chosen),
        episodes_per_type=episodes,
        annotations=annotations,
        subgoals=subgoals,
        replay=str(replay) if replay is not None else None,
        accounting=chosen_accounting,
        level=chosen_level,
        subset=None if subset_ref is None else str(subset_ref),
        resolution=resolution,
        agent_options=agent_options,
        track=chosen_track,
        episode_list=str(episode_list) if episode_list is not None else None,
        shard=chosen_shard,
    )
    settings = RunSettings.create(spec)
    out.mkdir(parents=True, exist_ok=True)
    try:
        with run_folder_lock(out), replay_folder_lock(replay, out):
            _evaluate_in(out, settings, overwrite, workers, ray, Limits(episode_timeout, episode_retries))
    except (RunFolderError, RayAddressError, RemoteAgentError) as err:
        fail(str(err))


def check_list_file(path: Path, split: str, subset: str | None) -> None:
    """``--list``: a readable episode list of ``split``, and no capability subset (subsets are
    drawn from the shipped lists); a one-line error otherwise."""
    from vsgm_bench.tasks.episodes import load_episodes

    if subset is not None:
        fail("--subset selects entries of the shipped list; it does not go with --list")
    try:
        load_episodes(split, str(path))
    except (FileNotFoundError, ValueError, KeyError) as err:
        fail(f"--list {path}: {err}")


def _evaluate_in(
    out: Path, settings: RunSettings, overwrite: bool, workers: int, ray: str | None, limits: Limits
) -> None:
    """``run``'s work under the folder's lock: resume or start, evaluate, write the results."""
    from tqdm import tqdm

    from vsgm_bench.agents.base import ActionLevel
    from vsgm_bench.evaluation.metrics import aggregate
    from vsgm_bench.evaluation.runner import (
        EPISODES_NAME,
        RESULTS_NAME,
        RunTiming,
        run_in_folder,
        start_run,
        write_results,
        written_timing,
    )
    from vsgm_bench.evaluation.skill import aggregate_skill_results, unusable_replies_problem
    from vsgm_bench.results import table

    earlier = None if overwrite else written_timing(out)  # start_run removes the results of a run it resumes
    jobs, finished = start_run(out, settings, overwrite)
    if finished:
        typer.echo(f"resuming the run in {out}: {len(finished)} of {len(jobs)} episodes already done")
    done = [result.episode for result in finished.values()]
    with tqdm(
        total=len(jobs), initial=len(done), desc=f"{settings.spec.agent} on {settings.spec.split}", unit="episode"
    ) as bar:

        def show_scores():
            if settings.spec.level != ActionLevel.LOW:
                so_far = aggregate_skill_results(done)["all"]
                bar.set_postfix(SR=f"{so_far['success']:.2f}", progress=f"{so_far['progress']:.2f}")
                return
            so_far = aggregate(done)
            bar.set_postfix(SR=f"{so_far['sr']:.2f}", GC=f"{so_far['gc']:.2f}")

        def progress(result):
            done.append(result)
            bar.update()
            show_scores()

        if done:
            show_scores()
        started = time.monotonic()
        results = run_in_folder(out, jobs, finished, workers, progress, ray_address=ray, limits=limits)
    timing = RunTiming(time.monotonic() - started, workers, len(jobs) - len(finished)).after(earlier)
    report = write_results(out, settings.config(workers, ray), results, settings.manifest(), timing=timing)
    typer.echo(table(report))
    typer.echo(f"wrote {out / RESULTS_NAME} and {out / EPISODES_NAME}")
    if settings.spec.replay is not None:
        typer.echo(f"wrote {len(jobs)} replays to {settings.spec.replay} (open one with `vsgm-bench replay FILE.rrd`)")
    if settings.spec.level != ActionLevel.LOW:
        problem = unusable_replies_problem([result.episode for result in results])
        if problem is not None:
            fail(f"{problem}; the results in {out / RESULTS_NAME} measure the server, not the planner")


@app.command("report")
def report(
    results: list[Path] = typer.Argument(..., help="results.json files (or run folders) to merge."),
    out: Path = typer.Option(Path("docs/report"), help="Folder for report.md and report.png."),
) -> None:
    """Merges several runs into one markdown table and a PNG bar plot."""
    import json

    from vsgm_bench.core.files import write_text
    from vsgm_bench.evaluation.runner import RESULTS_NAME
    from vsgm_bench.results import (
        is_skill_report,
        merge_reports,
        merge_skill_reports,
        plot_reports,
        plot_skill_reports,
        run_label,
    )

    reports, labels = [], []
    for path in results:
        file = path / RESULTS_NAME if path.is_dir() else path
        if not file.exists():
            fail(f"{file} does not exist")
        try:
            data = json.loads(file.read_text())
            data["aggregates"]["all"]
        except (json.JSONDecodeError, KeyError):
            fail(f"{file} is not a vsgm-bench results.json")
        reports.append(data)
        labels.append(run_label(data["config"]))
    skill = {is_skill_report(r) for r in reports}
    if len(skill) > 1:
        fail("these runs mix the low level with the skill or text level; report each level on its own")
    writable_dir(out)
    merge, plot = (merge_skill_reports, plot_skill_reports) if skill == {True} else (merge_reports, plot_reports)
    table_text = merge(reports, labels)
    write_text(out / "report.md", table_text)
    plot(reports, labels, out / "report.png")
    typer.echo(table_text)
    typer.echo(f"wrote {out / 'report.md'} and {out / 'report.png'}")


@app.command("replay")
def replay(
    recording: Path = typer.Argument(..., help="An episode's .rrd (written by `run --replay`)."),
    screenshot: Path | None = typer.Option(None, help="Render the viewer headless into this PNG and exit."),
    step: int | None = typer.Option(None, min=0, help="With --screenshot: show this step (default: the last)."),
    window_size: str = typer.Option("1600x900", help="With --screenshot: the PNG's size, WIDTHxHEIGHT."),
    web: bool = typer.Option(False, "--web", help="Serve the web viewer instead of opening a window."),
    bind: str = typer.Option("127.0.0.1", help="Address the viewer's servers listen on."),
) -> None:
    """Opens the Rerun viewer on an episode's replay, or renders a screenshot of it headless."""
    import os
    import subprocess

    from vsgm_bench.replay import recording_error, viewer_command
    from vsgm_bench.replay import screenshot as render_screenshot

    error = recording_error(recording)
    if error:
        fail(error)
    if screenshot is None:
        if not (web or os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            fail("no display to open the viewer on; use --web (the web viewer on --bind) or --screenshot PNG")
        try:
            code = subprocess.run(viewer_command(recording, bind, web)).returncode
        except KeyboardInterrupt:
            code = 0
        if code != 0:
            fail(f"the Rerun viewer exited with status {code}")
        return
    if screenshot.suffix.lower() != ".png":
        fail(f"{screenshot} must end in .png")
    try:
        size = tuple(int(v) for v in window_size.lower().split("x"))
    except ValueError:
        size = ()
    if len(size) != 2 or min(size) < 200:
        fail(f"--window-size {window_size!r} must be WIDTHxHEIGHT, each at least 200, e.g. 1600x900")
    writable_dir(screenshot.parent)
    try:
        render_screenshot(recording, screenshot, size, step, bind)
    except RuntimeError as err:
        fail(str(err))
    typer.echo(f"wrote {screenshot}")


LEADERBOARD_HEADER = """# Leaderboard

Rendered by `vsgm-bench leaderboard {collections}` from the committed run folders; do not edit by
hand. Every cell is mean [95% CI] in %, the interval a hierarchical bootstrap over seeds and over
listed episodes with all their annotations. "not run": the row has no evaluation on that list (the
rows still to measure are said in the issue tracker). A row's list digests and its version come
from its results.json manifests; files written before manifests say so, and are of version 0.1.0
(CHANGELOG.md). Its checkpoint digests come from the manifests or, in files written before them,
from results.json's config ("-": the row evaluated no checkpoint). How to submit a row:
[SUBMITTING.md](SUBMITTING.md). Task success per type: [leaderboard/per_type.md](leaderboard/per_type.md).
Below the table: what the cost columns (and any skill- or text-level row's cells) mean.

![Task SR per row and list](leaderboard/leaderboard.png)

"""


@app.command("leaderboard")
def leaderboard(
    collections: list[Path] = typer.Argument(
        ..., help="Run collections: folders of <row>-s<seed>/<split>/results.json."
    ),
    out: Path = typer.Option(
        Path("docs/LEADERBOARD.md"), help="The board's markdown; per_type.md and the plot beside it."
    ),
    html: Path | None = typer.Option(None, "--html", help="Also write the board as a static web page in this folder."),
    resamples: int = typer.Option(2000, min=100, help="Bootstrap resamples for the 95% intervals."),
    replays: list[str] = typer.Option(
        [],
        "--replay",
        help="With --html: a sample replay (.rrd) to link, a path from the page (repeat).",
    ),
) -> None:
    """The benchmark's board: a row per agent, track, level and training, Task SR, GC and PLW SR on
    the four lists with their 95% intervals, each row's manifest; a per-type page and a plot."""
    from vsgm_bench.core.files import write_text
    from vsgm_bench.leaderboard import board_markdown, load_board, per_type_markdown, plot_board, write_html

    for root in collections:
        if not root.is_dir():
            fail(f"{root} is not a folder")
    try:
        rows = load_board(collections, resamples)
    except ValueError as err:
        fail(str(err))
    if not rows:
        fail("these folders hold no <row>-s<seed>/<split>/results.json runs")
    pages = out.parent / "leaderboard"
    writable_dir(pages)
    named = " ".join(str(root) for root in collections)
    per_type = per_type_markdown(rows)
    write_text(out, LEADERBOARD_HEADER.format(collections=named) + board_markdown(rows))
    write_text(pages / "per_type.md", "# Task success per task type\n\n" + per_type)
    plot_board(rows, pages / "leaderboard.png")
    typer.echo(board_markdown(rows))
    typer.echo(f"wrote {out}, {pages / 'per_type.md'} and {pages / 'leaderboard.png'}")
    if html is not None:
        typer.echo(f"wrote {write_html(rows, per_type, writable_dir(html), replays)}")
