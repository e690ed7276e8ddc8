"""Shared fixtures. Rendering tests share one SAPIEN scene: the first render set-up costs seconds."""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import pytest
from hypothesis import HealthCheck, settings

from vsgm_bench.envs.catalog import load_catalog
from vsgm_bench.runtime import configure_threads

configure_threads()

# Property-based tests (tests/test_fuzz.py): few examples by default; ``VSGM_HYPOTHESIS_PROFILE=long``
# or pytest's ``--hypothesis-profile long`` runs many, as the slow fuzz tests always do. Env steps take
# milliseconds to seconds, so no deadline; shared env fixtures are module-scoped on purpose.
settings.register_profile(
    "fast", max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large]
)
settings.register_profile(
    "long", max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large]
)
settings.load_profile(os.environ.get("VSGM_HYPOTHESIS_PROFILE", "fast"))


@pytest.fixture(scope="session")
def catalog():
    return load_catalog()


@pytest.fixture(scope="session")
def sheet_renderer(catalog):
    from vsgm_bench.contact_sheet import SheetRenderer

    return SheetRenderer(catalog, tile=128)
