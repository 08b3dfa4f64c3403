"""Every input read with a bound, every number a number, every result finite (issue 22's F5, F7, F8).

The server's own limits (uploads, message sizes, the log, the full tab, the port) are in
``tests/test_server_limits.py``.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_usage_error, run_fds

from fds_core import geometry
from fds_core.inputs import InputError, read_bounded
from fds_core.scenario import (
    MAX_FILE_BYTES,
    MIN_OBSTACLE_FRACTION,
    Scenario,
    ScenarioError,
    load_scenario,
    parse_scenario_text,
)
from fds_core.search import plan

BASE = {"bounds": {"xmin": 0, "xmax": 10, "ymin": 0, "ymax": 10}, "start": [0, 0], "goal": [10, 10]}


# -- files read with a bound (F5) ------------------------------------------------------------------------


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom", "/dev/null"])
def test_fds_plan_refuses_a_device_at_once(device: str) -> None:
    if not os.path.exists(device):
        pytest.skip(f"{device} does not exist here")
    assert_usage_error(run_fds("plan", device, timeout=30), device, "device", "not a regular file")


def test_fds_plan_refuses_a_fifo_without_waiting_on_it(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)  # nothing ever writes to it: reading it would block for ever
    assert_usage_error(run_fds("plan", str(fifo), timeout=30), "pipe.json", "FIFO")


def test_a_link_to_a_device_is_a_device(tmp_path: Path) -> None:
    link = tmp_path / "zero.json"
    link.symlink_to("/dev/zero")
    with pytest.raises(ScenarioError, match="device"):
        load_scenario(str(link))


def test_fds_serve_refuses_a_device_before_it_serves() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "fds_core.cli", "serve", "--scenario", "/dev/zero", "--port", "1"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert_usage_error(proc, "/dev/zero", "device")


def test_a_file_growing_past_its_reported_size_is_read_to_the_cap_and_one_byte(tmp_path: Path) -> None:
    """The bound is on bytes read, not on the size the file system reports: a file of exactly the cap reads whole,
    one byte more is refused, and no more than cap + 1 bytes are ever asked for."""
    exact = tmp_path / "exact.json"
    exact.write_bytes(b" " * MAX_FILE_BYTES)
    assert len(read_bounded(exact, MAX_FILE_BYTES)) == MAX_FILE_BYTES
    over = tmp_path / "over.json"
    over.write_bytes(b" " * (MAX_FILE_BYTES + 1))
    with pytest.raises(InputError, match="larger than"):
        read_bounded(over, MAX_FILE_BYTES)


def test_a_folder_and_a_missing_file_are_named(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="folder"):
        read_bounded(tmp_path, 10)
    with pytest.raises(InputError, match="cannot read"):
        read_bounded(tmp_path / "nothing.json", 10)


# -- numbers that are numbers (F8) -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("planner", "field"),
    [
        ({"nodes": "40"}, "planner.nodes"),
        ({"nodes": True}, "planner.nodes"),
        ({"nodes": False}, "planner.nodes"),
        ({"T": "1.0"}, "planner.T"),
        ({"T": True}, "planner.T"),
        ({"max_iterations": "10"}, "planner.max_iterations"),
        ({"multilevel": "yes"}, "planner.multilevel"),
        ({"multilevel": 0}, "planner.multilevel"),
    ],
)
def test_numbers_and_booleans_are_not_coerced(planner: dict[str, object], field: str) -> None:
    with pytest.raises(ScenarioError) as e:
        parse_scenario_text(json.dumps({**BASE, "planner": planner}))
    assert str(e.value).startswith(field + ":"), str(e.value)


def test_numbers_in_every_form_json_has_still_load() -> None:
    sc = parse_scenario_text(json.dumps({**BASE, "planner": {"nodes": 40.0, "T": 1, "multilevel": False}}))
    assert sc.planner.nodes == 40 and sc.planner.T == 1.0 and sc.planner.multilevel is False
    # A scenario written out and read back is the same scenario, and so is a copy made by an edit.
    for name in ("paper-static", "paper-dynamic"):
        sc = load_scenario(name)
        assert parse_scenario_text(sc.model_dump_json()) == sc
        assert sc.with_planner(nodes=np.int64(30)).planner.nodes == 30


def test_a_number_of_more_digits_than_python_converts_is_one_line() -> None:
    text = json.dumps(BASE).replace('"xmax": 10', '"xmax": 1' + "0" * 5000)
    with pytest.raises(ScenarioError, match="usable number"):
        parse_scenario_text(text)


@pytest.mark.parametrize("value", ["abc", "0", "-3", "1.5", "1e3", "99999999999999999999"])
def test_fds_serve_refuses_a_bad_session_cap_in_one_line(value: str) -> None:
    env = {**os.environ, "FDS_MAX_SESSIONS": value}
    proc = subprocess.run(
        [sys.executable, "-m", "fds_core.cli", "serve", "--port", "1"],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
    )
    assert_usage_error(proc, "FDS_MAX_SESSIONS", "whole number")


def test_the_session_cap_setting() -> None:
    from app.server import DEFAULT_MAX_SESSIONS, session_cap

    assert session_cap(None) == session_cap("") == session_cap("  ") == DEFAULT_MAX_SESSIONS
    assert session_cap(" 40 ") == 40
    with pytest.raises(ValueError, match="--max-sessions"):
        session_cap("x", field="--max-sessions")


# -- no NaN in a result (F7) -----------------------------------------------------------------------------


def _with_square(side: float) -> str:
    return json.dumps({**BASE, "obstacles": [{"type": "rectangle", "center": [5, 5], "size": [side, side]}]})


@pytest.mark.parametrize("side", [1e-17, 1e-16, 1e-12, 0.5 * MIN_OBSTACLE_FRACTION * 10])
def test_a_degenerate_obstacle_is_refused_at_validation(side: float) -> None:
    with pytest.raises(ScenarioError, match=r"obstacles\[0\] is .* across"):
        parse_scenario_text(_with_square(side))


def test_the_straight_path_through_the_least_obstacle_is_not_collision_free() -> None:
    """The smallest square accepted sits on the straight line from start to goal: that line is a collision by
    exact geometry, and planning from it gives finite energies and a verdict that agrees with exact geometry."""
    side = MIN_OBSTACLE_FRACTION * 10
    sc: Scenario = parse_scenario_text(_with_square(side)).with_planner(
        max_iterations=1, multilevel=False, global_stage=False
    )
    shapes = geometry.compile_shapes(sc.obstacles)
    straight = np.linspace(sc.start, sc.goal, sc.planner.nodes)
    assert geometry.path_clearance(shapes, straight) < 0
    result = plan(sc, path=straight)
    assert all(math.isfinite(h.total) for h in result.history), [h.total for h in result.history]
    assert math.isfinite(result.min_clearance)
    exact = geometry.path_clearance(shapes, result.path)
    assert result.collision_free == (exact > 0)
    if geometry.path_clearance(shapes, result.path) < 0:
        assert not result.collision_free and result.stop_reason != "converged"
