"""``python -m vsgm_bench.cli``: the ``vsgm-bench`` command."""

from vsgm_bench.cli import app

app()
