"""Shared fixtures. Rendering tests share one SAPIEN scene: the first render set-up costs seconds."""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import pytest

from vsgm_bench.envs.catalog import load_catalog
from vsgm_bench.runtime import configure_threads

configure_threads()


@pytest.fixture(scope="session")
def catalog():
    return load_catalog()


@pytest.fixture(scope="session")
def sheet_renderer(catalog):
    from vsgm_bench.contact_sheet import SheetRenderer

    return SheetRenderer(catalog, tile=128)
