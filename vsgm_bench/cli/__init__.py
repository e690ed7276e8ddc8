"""The ``vsgm-bench`` command line: one module per command group, assembled here.

| module | commands |
|---|---|
| ``evaluation`` | ``run``, ``report``, ``replay`` |
| ``results`` | ``results tables`` (also ``results RUNS``), ``results verify`` |
| ``training`` | ``generate``, ``export-demos``, ``train``, ``export`` |
| ``tools`` | ``list``, ``bench``, ``tour`` |
| ``serving`` | ``serve-agent`` (and ``run --agent remote``'s checks) |
| ``episodes`` | ``episodes generate / strips / verify / repair / annotate / list`` |
| ``skills`` | ``skills record / train / subsets`` |
| ``llm`` | ``llm serve-local / local-options`` (the llm agents' local model) |
| ``sgg`` | ``sgg data / train / export / eval`` |
| ``assets`` | ``assets build / check / sheet / vectors / list`` |

``common`` holds what they share: ``fail`` (errors a user can cause print one line and exit 2,
never a traceback), the checks of common values, and the option types declared once. Each group
imports the layers it drives inside its commands, so ``vsgm-bench --help`` loads none of them.
"""

from __future__ import annotations

import typer
from typer.core import TyperGroup

from vsgm_bench.cli import assets, episodes, evaluation, llm, results, serving, sgg, skills, tools, training
from vsgm_bench.cli.common import fail


class _OneLineBadParameters(TyperGroup):
    """The app's group: a bad option value (``--workers 0``, ``--width 8``, a missing required option)
    prints one ``error: ...`` line and exits 2, as ``fail()`` does, instead of typer's usage box."""

    def invoke(self, ctx: typer.Context):
        try:
            return super().invoke(ctx)
        except typer.BadParameter as err:
            fail(err.format_message())


app = typer.Typer(
    cls=_OneLineBadParameters,
    help="vsgm-bench: ALFRED-style household benchmark on ManiSkill 3 / SAPIEN.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)
for commands in (evaluation, training, tools, serving):
    app.add_typer(commands.app)
for group in (results, episodes, skills, llm, sgg, assets):
    app.add_typer(group.app, name=group.__name__.rpartition(".")[2])
