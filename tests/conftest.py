"""Shared fixtures. Rendering tests share one SAPIEN scene: the first render set-up costs seconds."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import pytest
from hypothesis import HealthCheck, settings

from vsgm_bench.core.runtime import configure_threads
from vsgm_bench.envs.catalog import load_catalog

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


KILL_DEADLINE_S = 240
"""How long ``kill_9`` waits for its moment before the test fails."""


@pytest.fixture
def kill_9(tmp_path):
    """``kill_9(code, ready, moment)``: runs Python ``code`` in a fresh process (one thread) and
    sends it SIGKILL as soon as ``ready()`` holds, a writer interrupted mid-write; fails when the
    process ends first or ``moment`` (what ``ready`` waits for) does not come in time."""

    def run(code: str, ready: Callable[[], bool], moment: str) -> None:
        log = tmp_path / "killed.log"
        with log.open("w") as stderr:
            process = subprocess.Popen(
                [sys.executable, "-c", code],
                stdout=subprocess.DEVNULL,
                stderr=stderr,
                env={**os.environ, "OMP_NUM_THREADS": "1"},
            )
        try:
            deadline = time.monotonic() + KILL_DEADLINE_S
            while not ready():
                assert process.poll() is None, f"the process ended before it could be killed: {log.read_text()[-2000:]}"
                assert time.monotonic() < deadline, f"{moment} did not happen in {KILL_DEADLINE_S} s"
                time.sleep(0.01)
            os.kill(process.pid, signal.SIGKILL)
        finally:
            if process.poll() is None:
                os.kill(process.pid, signal.SIGKILL)
            process.wait()
        assert process.returncode == -signal.SIGKILL

    return run


@pytest.fixture(scope="session")
def recorded_demos(tmp_path_factory) -> Path:
    """One demo folder holding valid_seen's first pick & place episode (11 steps), 32x32, recorded
    once for the tests that damage demo folders (each damages its own copy: ``demos``)."""
    from vsgm_bench.data.demos import generate_demos

    folder = tmp_path_factory.mktemp("demos") / "demos"
    generate_demos("valid_seen", folder, ["pick_and_place_simple"], 1, progress=False, width=32, height=32)
    return folder


@pytest.fixture
def demos(recorded_demos, tmp_path) -> Path:
    """A copy of ``recorded_demos`` to damage."""
    return Path(shutil.copytree(recorded_demos, tmp_path / "demos"))
