"""``vsgm-bench results ...``: the paper's tables from run folders (``results tables RUNS``, also
``results RUNS``), and the check of a results.json that a leaderboard row is made from
(``results verify FILE``)."""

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
    help="The paper's tables from run folders (results RUNS), and the check of a results.json (results verify).",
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
