"""The paper's §3.3 run on `paper-dynamic` (issue 24's targets), and prediction of the obstacles' motion."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from fds_core import dynamics
from fds_core.dynamics import simulate
from fds_core.motion import Motion, displacement
from fds_core.reproduce.common import PAPER_TABLE1
from fds_core.scenario import Scenario, load_scenario, revalidate


@pytest.fixture(scope="module")
def paper_run() -> tuple[Scenario, Any, list[list[float]]]:
    """The run, and each step's plan's step sizes (l̂ of every iteration)."""
    sc = load_scenario("paper-dynamic")
    sizes: list[list[float]] = []
    plan = dynamics.plan

    def recording(*a: Any, **kw: Any) -> Any:
        r = plan(*a, **kw)
        sizes.append([h.step for h in r.history[1:]])
        return r

    dynamics.plan = recording  # type: ignore[assignment]
    try:
        r = simulate(sc)
    finally:
        dynamics.plan = plan
    return sc, r, sizes


def test_paper_dynamic_reaches_the_goal_in_few_steps_without_running_to_the_edge(paper_run: Any) -> None:
    sc, r, _ = paper_run
    assert r.reached_goal and all(s.safe for s in r.steps)
    assert len(r.steps) <= 21
    a, b = np.array(sc.start), np.array(sc.goal)
    for s in r.steps:
        p = np.array(s.robot)
        if min(np.linalg.norm(p - a), np.linalg.norm(p - b)) > 2 * r.robot_speed:  # away from start and goal
            edge = min(p[0] - sc.bounds.xmin, sc.bounds.xmax - p[0], p[1] - sc.bounds.ymin, sc.bounds.ymax - p[1])
            assert edge > 0.1, f"step {s.step} at {s.robot}: a run along the map's edge"


def test_paper_dynamic_iterations_one_peak_then_declining(paper_run: Any) -> None:
    _, r, sizes = paper_run
    its = [s.iterations for s in r.steps]
    busy = [i for i, n in enumerate(its) if n > 1]
    assert busy, "the obstacle's crossing makes the robot replan"
    assert all(n == 1 for n in its[: busy[0]]), "quiet steps before the crossing take one iteration"
    assert all(n == 1 for n in its[busy[-1] + 1 :]), "and after it"
    peak = int(np.argmax(its))
    assert all(its[i] >= its[i + 1] for i in range(peak, len(its) - 1)), f"declining after the peak: {its}"
    assert all(its[i] <= its[i + 1] for i in range(busy[0], peak)), f"one peak: {its}"
    assert sum(its) <= 2 * sum(PAPER_TABLE1["iterations"])
    # No step spends its iterations at a floor step: a step with more than one iteration never runs at
    # min_G·l0 (here 0: the paper's l̂ = max(G)·l0 exactly, and a path no energy reaches stays put).
    pl = load_scenario("paper-dynamic").planner
    floor = pl.min_G * (pl.l0 or 0.0)
    for n, steps in zip(its, sizes, strict=True):
        if n > 1:
            assert not any(math.isclose(x, floor, abs_tol=1e-15) for x in steps)


def _cross_scene(predict: bool, y0: float = 0.2) -> Scenario:
    return revalidate(
        {
            "name": "cross",
            "bounds": {"xmin": 0, "xmax": 4, "ymin": 0, "ymax": 4},
            "start": [0, 2],
            "goal": [4, 2],
            "obstacles": [{"type": "circle", "center": [2.0, y0], "radius": 0.3, "velocity": [0.0, 0.1]}],
            "planner": {"nodes": 24},
            "simulation": {"robot_speed": 0.2, "max_steps": 80, "predict": predict},
        }
    )


def test_prediction_places_each_obstacle_where_it_is_when_the_robot_comes_nearest() -> None:
    sc = _cross_scene(True)
    m = Motion(sc.obstacles)
    path = np.array([[0.0, 2.0], [4.0, 2.0]])
    shift, when = m.predicted(3.0, path, 0.2)
    # Brute force: the robot at x = 0.2·t along y = 2, the obstacle at (2, 0.2 + 0.1·(3 + t)).
    ts = np.linspace(0, 20, 20001)
    d = np.hypot(0.2 * ts - 2.0, 2.0 - (0.2 + 0.1 * (3 + ts)))
    t_best = 3 + ts[np.argmin(d)]
    assert when[0] == pytest.approx(t_best, abs=0.05)
    np.testing.assert_allclose(shift[0], displacement(sc.obstacles[0], when[0]), atol=1e-12)


def test_predicted_runs_record_their_ghosts_and_the_paper_reading_none() -> None:
    # Started at y = 1 the obstacle reaches the robot's line (y = 2) just as the robot does (t = 10).
    on, off = simulate(_cross_scene(True, 1.0)), simulate(_cross_scene(False, 1.0))
    for r in (on, off):
        assert r.reached_goal and all(s.safe for s in r.steps)
    assert on.steps[0].planned, "the straight line meets the obstacle: the first step plans"
    assert any(s.planned for s in on.steps)
    assert all(len(s.predicted) == (1 if s.planned else 0) for s in on.steps)
    assert all(s.predicted == [] and s.planned for s in off.steps)


def test_motion_tables_match_the_motion_of_each_obstacle() -> None:
    from fds_core.crowds import crowd_scene

    sc = crowd_scene(12, 4)
    m = Motion(sc.obstacles)
    ts = np.array([0.0, 0.3, 7.7, 19.0, 150.5, 4000.0])
    expect = np.array([[displacement(ob, t) for t in ts] for ob in sc.obstacles])
    np.testing.assert_allclose(m.shifts(ts), expect, atol=1e-12)


def test_swept_check_visiting_the_nearest_first_is_the_minimum_over_all() -> None:
    from fds_core.crowds import crowd_scene

    sc = crowd_scene(30, 2)
    m = Motion(sc.obstacles)
    rng = np.random.default_rng(0)
    for k in range(12):
        walked = rng.uniform(0, 10, size=(3, 2))
        each = min(Motion([ob]).swept(float(k), walked) for ob in sc.obstacles)
        assert m.swept(float(k), walked) == each


def test_motion_tables_at_few_times_match_too() -> None:
    """Few times go through the one-lookup table, many through one interpolation per obstacle."""
    from fds_core.crowds import crowd_scene
    from fds_core.motion import FLAT_UP_TO

    sc = crowd_scene(20, 9)
    m = Motion(sc.obstacles)
    for ts in (
        np.array([-1.0, 0.0, 3.25]),
        np.linspace(0.0, 400.0, FLAT_UP_TO),
        np.linspace(0.0, 400.0, 3 * FLAT_UP_TO),
    ):
        expect = np.array([[displacement(ob, t) for t in ts] for ob in sc.obstacles])
        np.testing.assert_allclose(m.shifts(ts), expect, atol=1e-12)
