"""Shared helpers: scenario builders and a runner for the ``fds`` command."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, settings

from fds_core import backend
from fds_core.scenario import Scenario

# The tests plan with the compiled kernel wherever numba is installed, as a long-lived process does
# (fds_core.backend defers it until a planner asks; test_fast passes engine="numpy" for the numpy side).
backend.load()

# Property tests: modest by default; FDS_HYPOTHESIS_PROFILE=stress runs many more examples.
settings.register_profile("fds", max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("stress", max_examples=500, deadline=None, suppress_health_check=list(HealthCheck))
settings.load_profile(os.environ.get("FDS_HYPOTHESIS_PROFILE", "fds"))

TESTS = Path(__file__).resolve().parent
BAD_DIR = TESTS / "bad_scenarios"


def sig(x: float) -> float:
    """The logistic function, written out independently of fds_core."""
    if x >= 0:
        return 1.0 / (1.0 + math.exp(-x))
    z = math.exp(x)
    return z / (1.0 + z)


def scenario(
    obstacles: Sequence[dict[str, Any]] = (),
    bounds: tuple[float, float, float, float] = (0.0, 10.0, 0.0, 10.0),
    start: tuple[float, float] | None = None,
    goal: tuple[float, float] | None = None,
    **extra: Any,
) -> Scenario:
    xmin, xmax, ymin, ymax = bounds
    data: dict[str, Any] = {
        "bounds": {"xmin": xmin, "xmax": xmax, "ymin": ymin, "ymax": ymax},
        "start": list(start) if start is not None else [xmin, ymin],
        "goal": list(goal) if goal is not None else [xmax, ymax],
        "obstacles": list(obstacles),
        **extra,
    }
    return Scenario.model_validate(data)


@pytest.fixture(params=["compiled", "python"])
def octile_engine(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """The maps' octile search both ways: compiled (numba) and in Python."""
    from fds_core.maps import octile

    if request.param == "python":
        monkeypatch.setattr(octile, "_compiled", lambda: None)
    elif octile._compiled() is None:
        pytest.skip("the compiled search is not in use (numba missing, or FDS_KERNEL=numpy)")
    return str(request.param)


@pytest.fixture(scope="module")
def served() -> Iterator[Any]:
    """The visualiser on paper-static for a module's browser tests (a module may serve another scene)."""
    from support import serving

    with serving("paper-static") as app:
        yield app


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    """Debian's Chromium for one browser test module (:func:`support.chromium`)."""
    from support import chromium

    with chromium() as b:
        yield b


def run_fds(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    """Run ``fds ARGS`` in a fresh interpreter (works in any venv)."""
    return subprocess.run(
        [sys.executable, "-m", "fds_core.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=str(TESTS),
    )


def assert_usage_error(proc: subprocess.CompletedProcess[str], *needles: str) -> str:
    """Exit 2, exactly one line on stderr naming the field, nothing on stdout, no traceback."""
    err = proc.stderr
    assert proc.returncode == 2, f"exit {proc.returncode}, stderr={err!r}"
    assert "Traceback" not in err and "Traceback" not in proc.stdout
    assert proc.stdout == "", f"stdout should be empty, got {proc.stdout!r}"
    lines = err.splitlines()
    assert len(lines) == 1, f"expected one line on stderr, got {len(lines)}: {err!r}"
    assert err.endswith("\n") and lines[0].strip()
    for needle in needles:
        assert needle in lines[0], f"{needle!r} not in {lines[0]!r}"
    return lines[0]
