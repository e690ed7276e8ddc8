"""``vsgm-bench results ...``: the paper's tables from run folders (``results tables RUNS``, also
``results RUNS``), and the check of a results.json that a leaderboard row is made from
(``results verify FILE``), and the modular agent's failure taxonomy per track and type
(``results failures RUNS``)."""

from __future__ import annotations

from pathlib import Path

import typer
from typer.core import TyperGroup

from vsgm_bench.cli.common import fail, writable_dir

DEFAULT_COMMAND = "tables"


class _TablesByDefault(TyperGroup):
    """``vsgm-bench results RUNS`` is ``vsgm-bench results tables RUNS``, as it was before ``verify``."""

    def parse_args(self, ctx: typer.Context, args: list[str]) -> list[str]:
        if args and args[0] not in self.commands and not args[0].startswith("-"):
            args = [DEFAULT_COMMAND, *args]
        return super().parse_args(ctx, args)


app = typer.Typer(
    cls=_TablesByDefault,
    help="The paper's tables from run folders (results RUNS), the check of a results.json (results verify), "
    "the failure taxonomy (results failures).",
    no_args_is_help=True,
)


@app.command("tables")
def results_tables(
    runs: Path = typer.Argument(..., help="Folder of <config>-s<seed>/<split>/results.json runs."),
    out: Path = typer.Option(Path("docs/results"), help="Folder for results.md, results.json and results.png."),
    resamples: int = typer.Option(2000, min=100, help="Bootstrap resamples for the 95% intervals."),
    paired: str | None = typer.Option(
        None, help="A row (config) to compare every other row with, paired on the episodes both evaluated."
    ),
) -> None:
    """The paper's tables from every configuration and seed: mean and 95% CI, beside the paper."""
    from vsgm_bench.core.files import write_json, write_text
    from vsgm_bench.results import plot_results, results_markdown, summarise

    if not runs.is_dir():
        fail(f"{runs} is not a folder")
    try:
        summary = summarise(runs, resamples, paired)
    except ValueError as err:
        fail(f"{runs}: {err}")
    if not summary:
        fail(f"{runs} holds no <config>-s<seed>/<split>/results.json runs")
    writable_dir(out)
    text = results_markdown(summary)
    write_text(out / "results.md", text)
    write_json(out / "results.json", summary)
    plot_results(summary, out / "results.png")
    typer.echo(text)
    typer.echo(f"wrote {out / 'results.md'}, {out / 'results.json'} and {out / 'results.png'}")


@app.command("verify")
def results_verify(
    results: list[Path] = typer.Argument(..., help="results.json files (or run folders) to check."),
    complete: bool = typer.Option(
        False, "--complete", help="Also require every listed episode of every type under every annotation."
    ),
) -> None:
    """Checks results.json files against this installation: the manifest against the config and
    versions, the episode list's (and subset's) SHA-256, every selected evaluation present once, and
    every aggregate recomputed from the rows; exits 2 naming each problem."""
    from vsgm_bench.evaluation.verify import verify_results

    failed = []
    for path in results:
        verification = verify_results(path, complete)
        if verification.passed:
            typer.echo(f"{path}: ok, {verification.evaluations} evaluations")
            continue
        failed.append(str(path))
        for problem in verification.problems:
            typer.echo(f"{path}: {problem}", err=True)
    if failed:
        fail(f"{len(failed)} of {len(results)} results files do not verify: {', '.join(failed)}")


@app.command("merge")
def results_merge(
    shards: list[Path] = typer.Argument(
        ..., help="The shards' results.json files (or run folders): `run --shard I/N`."
    ),
    out: Path = typer.Option(..., "--out", help="Folder for the whole run's results.json and episodes.csv."),
) -> None:
    """Joins the N shards of one run (`run --shard I/N`) into the results.json and episodes.csv that
    the unsharded run writes; refuses shards of other settings, digests or versions, a shard twice
    or a shard missing."""
    from vsgm_bench.evaluation.runner import EPISODES_NAME, RESULTS_NAME
    from vsgm_bench.evaluation.shards import MergeError, merge_shards
    from vsgm_bench.results import table

    writable_dir(out)
    try:
        report = merge_shards(shards, out)
    except MergeError as err:
        fail(str(err))
    typer.echo(table(report))
    typer.echo(f"merged {len(shards)} shards: wrote {out / RESULTS_NAME} and {out / EPISODES_NAME}")


@app.command("failures")
def results_failures(
    results: list[Path] = typer.Argument(..., help="results.json files, or folders searched for them."),
) -> None:
    """The failure taxonomy per track and task type: each failed evaluation sorted by cause
    (wrong program, target not found, navigation or interaction failed, limit) from the agent's own
    account in its row, judged against the episode's true parameters (the modular agent's
    ``classify_failure``)."""
    import json

    from vsgm_bench.agents.modular.failures import Evaluated, failure_table
    from vsgm_bench.evaluation.metrics import EpisodeResult
    from vsgm_bench.evaluation.runner import RESULTS_NAME
    from vsgm_bench.tasks.episodes import load_episodes

    files = [p for path in results for p in ([path] if path.is_file() else sorted(path.rglob(RESULTS_NAME)))]
    if not files:
        fail(f"no {RESULTS_NAME} in {', '.join(map(str, results))}")
    evaluations = []
    for path in files:
        try:
            report = json.loads(path.read_text())
            config = report["config"]
            truth = {e.id: e.params for e in load_episodes(config["split"], config.get("episode_list"))}
            rows = [EpisodeResult.from_dict(row) for row in report["episodes"]]
            evaluations += [
                Evaluated(config.get("track", "oracle"), r.task_type, r.success, r.agent_summary, truth[r.episode_name])
                for r in rows
            ]
        except (OSError, ValueError, KeyError, TypeError) as err:
            fail(f"{path} is not a low-level results.json of a listed split ({err!r})")
    typer.echo(failure_table(evaluations), nl=False)
