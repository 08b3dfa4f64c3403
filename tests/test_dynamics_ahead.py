"""Prediction's check along the path: a path the robot has is walked on without planning while it keeps clear
of every obstacle where that obstacle will be (fds_core.motion.Motion.clearance_ahead)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fds_core import dynamics
from fds_core.crowds import crowd_scene
from fds_core.dynamics import Simulator, obstacle_at, simulate
from fds_core.geometry import compile_shapes, signed_distance
from fds_core.motion import Motion
from fds_core.scenario import Scenario


def _walk_clearance(sc: Scenario, t0: float, path: np.ndarray, speed: float, steps: float, n: int = 600) -> float:
    """Brute force: the robot walking ``path`` from ``t0`` at ``speed``, the exact obstacles at n instants."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    best = math.inf
    for tau in np.linspace(0.0, min(s[-1] / speed, steps), n):
        p = np.array([np.interp(tau * speed, s, path[:, 0]), np.interp(tau * speed, s, path[:, 1])])
        shapes = compile_shapes([obstacle_at(ob, t0 + tau) for ob in sc.obstacles])
        best = min(best, float(signed_distance(shapes, p[None]).min()))
    return best


def _circles(sc: Scenario) -> Scenario:
    return sc.model_copy(update={"obstacles": [ob for ob in sc.obstacles if ob.type == "circle"]})


@pytest.mark.parametrize("t0", [0.0, 7.5, 31.0])
def test_clearance_ahead_is_a_lower_bound_and_tight_for_circles(t0: float) -> None:
    sc = _circles(crowd_scene(12, 3))
    m = Motion(sc.obstacles)
    rng = np.random.default_rng(1)
    slack = 0.5 * 0.25 * (0.2 + float(m.top.max()))  # the bound's allowance between samples
    for _ in range(2):
        path = np.vstack([sc.start, rng.uniform(1, 9, size=(2, 2)), sc.goal])
        bound = m.clearance_ahead(t0, path, 0.2, 30.0)
        exact = _walk_clearance(sc, t0, path, 0.2, 30.0)
        assert bound <= exact + 1e-9
        assert bound >= exact - slack - 0.01  # the brute force samples too: a little of its own slack


def test_rectangles_are_held_to_their_bounding_disc() -> None:
    sc = crowd_scene(12, 3)
    m = Motion(sc.obstacles)
    path = np.array([sc.start, sc.goal])
    assert m.clearance_ahead(0.0, path, 0.2, 30.0) <= _walk_clearance(sc, 0.0, path, 0.2, 30.0) + 1e-9
    assert Motion([]).clearance_ahead(0.0, path, 0.2, 30.0) == math.inf


def _away_scene(obstacles: list[dict]) -> Scenario:
    return Scenario.model_validate(
        {
            "name": "away",
            "bounds": {"xmin": 0, "xmax": 4, "ymin": 0, "ymax": 4},
            "start": [0.2, 0.2],
            "goal": [3.8, 3.8],
            "obstacles": obstacles,
            "planner": {"nodes": 24},
            "simulation": {"robot_speed": 0.2, "max_steps": 60},
        }
    )


def test_a_clear_straight_line_is_walked_without_planning() -> None:
    sc = _away_scene([{"type": "circle", "center": [3.5, 0.5], "radius": 0.2, "velocity": [0.05, -0.02]}])
    r = simulate(sc)
    assert r.reached_goal and all(s.safe for s in r.steps)
    assert len(r.steps) == math.ceil(math.dist(sc.start, sc.goal) / 0.2)
    assert all(not s.planned and s.iterations == 0 and s.predicted == [] for s in r.steps)
    for s in r.steps:  # every step along the straight line
        x, y = s.robot
        assert x == pytest.approx(y, abs=1e-9)


def test_a_still_wall_across_the_line_is_planned_round() -> None:
    wall = {"type": "rectangle", "center": [2.0, 2.0], "size": [2.4, 0.3], "angle": -45}
    mover = {"type": "circle", "center": [3.5, 0.5], "radius": 0.2, "velocity": [0.05, -0.02]}
    r = simulate(_away_scene([wall, mover]))
    assert r.reached_goal and all(s.safe for s in r.steps)
    assert r.steps[0].planned and r.steps[0].iterations > 0


def test_a_path_is_walked_on_only_while_it_keeps_clear_ahead() -> None:
    sc = crowd_scene(30, 2, max_steps=150)
    sim = Simulator(sc)
    walked_on = 0
    while (st := sim.step()) is not None:
        if st.planned:
            continue
        walked_on += 1
        if walked_on % 6 == 1:  # a sample of them, by brute force
            path = np.array(st.path)
            assert _walk_clearance(sc, st.step - 1, path, sim.speed, dynamics.AHEAD_STEPS, n=240) > 0, st.step
    assert sim.result.reached_goal and all(s.safe for s in sim.result.steps)
    assert 0 < walked_on < len(sim.result.steps), "some steps plan, some walk on"


def test_the_paper_reading_plans_every_step() -> None:
    sc = crowd_scene(10, 0, predict=False, max_steps=40)
    sim = Simulator(sc)
    while (st := sim.step()) is not None:
        assert st.planned and st.predicted == []


def test_standing_is_looked_ahead_too() -> None:
    sc = _circles(crowd_scene(12, 3))
    m = Motion(sc.obstacles)
    at = np.array([[5.0, 5.0]])
    bound = m.clearance_ahead(4.0, at, 0.2, 10.0, hold=True)
    exact = _walk_clearance_standing(sc, 4.0, at[0], 10.0)
    assert exact - 0.5 * 0.25 * (0.2 + float(m.top.max())) - 0.01 <= bound <= exact + 1e-9
    # Without hold a path of no length ends at once: only the moment it starts counts.
    assert m.clearance_ahead(4.0, at, 0.2, 10.0) >= bound


def _walk_clearance_standing(sc: Scenario, t0: float, p: np.ndarray, steps: float, n: int = 400) -> float:
    best = math.inf
    for tau in np.linspace(0.0, steps, n):
        shapes = compile_shapes([obstacle_at(ob, t0 + tau) for ob in sc.obstacles])
        best = min(best, float(signed_distance(shapes, p[None]).min()))
    return best


@pytest.mark.parametrize(("count", "seed"), [(50, 20), (30, 30)])
def test_crowds_that_ran_into_a_waiting_robot_are_crossed_safely(count: int, seed: int) -> None:
    # Without the look past each move, in both the robot stood (its plan had no way through) or walked on
    # until an obstacle ran into it; looking EVADE_STEPS ahead, it steps aside in time.
    sc = crowd_scene(count, seed)
    r = simulate(sc)
    assert r.reached_goal and all(s.safe for s in r.steps)
    for k, s in enumerate(r.steps):  # every step again, by the module's own swept check on a fresh Motion
        assert dynamics.swept_clearance(sc, float(k), np.array(s.walked)) > 0
