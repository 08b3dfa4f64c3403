"""Dynamic environments (paper §3.3): moving obstacles, a robot that advances and replans."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from fds_core.dynamics import advance, displacement, respace, simulate, swept_clearance
from fds_core.geometry import compile_shapes, signed_distance
from fds_core.scenario import Scenario, load_scenario


def _dense_swept(sc: Scenario, k: int, walked: np.ndarray, n: int = 4000) -> float:
    """The swept clearance by brute force: the robot and the obstacles at n instants of the step."""
    from fds_core.dynamics import obstacle_at

    seg = np.linalg.norm(np.diff(walked, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    best = np.inf
    for tau in np.linspace(0.0, 1.0, n):
        s = tau * cum[-1]
        p = np.array([np.interp(s, cum, walked[:, 0]), np.interp(s, cum, walked[:, 1])])
        shapes = compile_shapes([obstacle_at(ob, k + tau) for ob in sc.obstacles])
        best = min(best, float(signed_distance(shapes, p[None]).min()))
    return best


def _check_run(sc: Scenario) -> None:
    r = simulate(sc)
    assert r.reached_goal
    assert r.steps[-1].robot == list(map(float, sc.goal)), "the robot ends exactly at the goal"
    assert all(s.safe and s.clearance > 0 for s in r.steps), [round(s.clearance, 3) for s in r.steps]
    # Recheck every step's motion independently, by brute-force sampling in time.
    robot = np.array(sc.start, dtype=np.float64)
    for k, s in enumerate(r.steps):
        walked = np.array(s.walked)
        np.testing.assert_allclose(walked[0], robot, atol=1e-12)
        np.testing.assert_allclose(walked[-1], s.robot, atol=1e-12)
        if len(walked) == 1:
            walked = np.vstack([walked, walked])
        assert _dense_swept(sc, k, walked, n=400) > 0
        robot = np.array(s.robot)
    return r


def _scene(obstacles: list[dict], size: float = 4.0, speed: float = 0.25) -> Scenario:
    return Scenario.model_validate(
        {
            "name": "test",
            "bounds": {"xmin": 0, "xmax": size, "ymin": 0, "ymax": size},
            "start": [0, 0],
            "goal": [size, size],
            "obstacles": obstacles,
            "planner": {"nodes": 24},
            "simulation": {"robot_speed": speed, "max_steps": 80},
        }
    )


def test_paper_dynamic_reaches_the_goal_safely_at_every_step_and_between() -> None:
    sc = load_scenario("paper-dynamic")
    r = _check_run(sc)
    straight = math.dist(sc.start, sc.goal) / 0.16
    assert straight <= len(r.steps) <= 2 * straight, "at least the straight walk, and no aimless wandering"
    assert sum(s.iterations == 1 for s in r.steps) >= 5, "quiet steps (the obstacle far) take one iteration"
    # The crossing happens mid-run: the obstacle comes closest around the middle.
    closest = min(r.steps, key=lambda s: s.clearance).step
    assert 6 <= closest <= len(r.steps) - 2  # after the quiet start, before the last straight walk
    # Iterations peak while the obstacle crosses, and the energy falls at those steps.
    peak = max(r.steps, key=lambda s: s.iterations)
    busy = next(s.step for s in r.steps if s.iterations > 1)  # the obstacle's energy first reaches the path
    assert busy <= peak.step <= closest + 4
    assert peak.final_energy < peak.initial_energy


def test_a_head_on_obstacle_is_dodged() -> None:
    sc = _scene([{"type": "circle", "center": [3.6, 3.6], "radius": 0.35, "velocity": [-0.12, -0.12]}])
    _check_run(sc)


def test_an_obstacle_parked_on_the_goal_makes_the_robot_wait_then_arrive() -> None:
    park = [[4.0, 4.0]] * 30 + [[4.0, 1.0]]
    sc = _scene([{"type": "circle", "center": [4.0, 2.5], "radius": 0.4, "waypoints": park, "speed": 0.5}])
    r = _check_run(sc)
    assert r.waits >= 1, "the robot waited while the goal was taken"
    # It waits only until the obstacle has left.
    first_wait = next(s.step for s in r.steps if s.waited)
    assert r.steps[-1].step > first_wait


def test_two_obstacles_crossing() -> None:
    sc = _scene(
        [
            {"type": "circle", "center": [4.0, 0.8], "radius": 0.3, "velocity": [-0.15, 0.1]},
            {"type": "rectangle", "center": [0.5, 3.5], "size": [0.6, 0.4], "angle": 20, "velocity": [0.12, -0.12]},
        ]
    )
    _check_run(sc)


def test_swept_clearance_is_exact() -> None:
    sc = _scene(
        [
            {"type": "circle", "center": [2.0, 1.0], "radius": 0.3, "velocity": [0.0, 0.5]},
            {
                "type": "polygon",
                "vertices": [[1, 3], [2, 3], [1.5, 3.6]],
                "waypoints": [[1.5, 2.5], [3, 2.5]],
                "speed": 0.7,
            },
        ]
    )
    walked = np.array([[1.0, 1.6], [1.8, 1.9], [2.6, 2.0]])
    for k in (0, 1, 2):
        exact = swept_clearance(sc, float(k), walked)
        assert exact == pytest.approx(_dense_swept(sc, k, walked), abs=2e-3)


def test_motion_helpers() -> None:
    ob = _scene(
        [{"type": "circle", "center": [0, 0], "radius": 0.1, "waypoints": [[1, 0], [1, 0], [1, 2]], "speed": 0.5}]
    ).obstacles[0]
    np.testing.assert_allclose(displacement(ob, 1.0), [0.5, 0.0])
    np.testing.assert_allclose(displacement(ob, 2.5), [1.0, 0.0])  # waiting at the repeated waypoint
    np.testing.assert_allclose(displacement(ob, 4.0), [1.0, 0.5])
    np.testing.assert_allclose(displacement(ob, 100.0), [1.0, 2.0])
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    walked, rest = advance(path, 1.5)
    np.testing.assert_allclose(walked, [[0, 0], [1, 0], [1, 0.5]])
    np.testing.assert_allclose(rest, [[1, 0.5], [1, 1]])
    even = respace(path, 5)
    np.testing.assert_allclose(np.linalg.norm(np.diff(even, axis=0), axis=1), 0.5)


def test_simulate_cli_json_and_table() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "fds_core.cli", "simulate", "paper-dynamic", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    d = json.loads(out.stdout)
    assert d["reached_goal"] is True
    for i, st in enumerate(d["steps"], start=1):
        assert st["step"] == i
        assert isinstance(st["iterations"], int)
        assert {"initial_energy", "final_energy", "robot", "obstacle_centers", "path"} <= set(st)
        assert len(st["obstacle_centers"]) == 1
    # The obstacle moves (-0.1, 0.1) per step from (2, 0); the centres are after each step.
    np.testing.assert_allclose(d["steps"][0]["obstacle_centers"][0], [1.9, 0.1])
    assert d["steps"][-1]["robot"] == [2.0, 2.0]
    table = subprocess.run(
        [sys.executable, "-m", "fds_core.cli", "simulate", "paper-dynamic"], capture_output=True, text=True, timeout=120
    )
    assert table.returncode == 0
    assert "iterations" in table.stdout and f"reached the goal in {len(d['steps'])} steps" in table.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "fds_core.cli", "simulate", "paper-dynamic", "--speed", "0"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode == 2 and "simulation.robot_speed" in bad.stderr and "Traceback" not in bad.stderr
