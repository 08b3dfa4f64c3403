"""The planners beside FDS (gradient descent, the literal loop, OMPL's) are held to the same CPU time budget:
in the library, and in the Compare folder, where the session's budget applies (at most 60 s)."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass

import pytest
from budget_scenes import polygons

from app.panels.compare import compare_table
from app.replanner import Replanner, Snapshot, session_settings
from fds_core import budget, peers, planners
from fds_core.energy import EnergyField
from fds_core.scenario import DEFAULT_TIME_BUDGET, load_scenario


@dataclass
class _State:
    i: int
    done: bool = False
    stop_reason: str = ""


def _spin(seconds: float) -> None:
    """Spend ``seconds`` of this thread's CPU time, asking :func:`budget.checkpoint` as an evaluation does."""
    t = time.thread_time()
    while time.thread_time() - t < seconds:
        budget.checkpoint()


def _run(count: int, cost: float, done_last: bool = True) -> Iterator[_State]:
    for i in range(count):
        if i:
            _spin(cost)
        yield _State(i, done=done_last and i == count - 1, stop_reason="converged" if i == count - 1 else "")


def test_held_to_passes_a_run_within_its_budget_through() -> None:
    assert [s.i for s in budget.held_to(_run(4, 0.0), 10.0)] == [0, 1, 2, 3]
    assert [s.stop_reason for s in budget.held_to(_run(3, 0.0), None)] == ["", "", "converged"]


def test_held_to_stops_an_iteration_under_way_and_ends_on_the_last_whole_state() -> None:
    out = list(budget.held_to(_run(1000, 1.0), 0.05))  # each iteration 1 s: the second is cut at 0.05 s
    assert [s.i for s in out] == [0, 0]
    assert out[-1].done and out[-1].stop_reason == budget.TIME_BUDGET
    assert not out[0].done  # the state yielded before is not changed


def test_held_to_ends_a_run_that_goes_over_between_two_states() -> None:
    def run() -> Iterator[_State]:
        yield _State(0)
        time_spent = time.thread_time()
        while time.thread_time() - time_spent < 0.06:  # no checkpoint: the budget is seen at the state
            pass
        yield _State(1)
        yield _State(2, done=True, stop_reason="converged")

    out = list(budget.held_to(run(), 0.05))
    assert [(s.i, s.done, s.stop_reason) for s in out] == [(0, False, ""), (1, True, "time_budget")]


def test_held_to_lets_an_outer_stop_through() -> None:
    stop = threading.Event()
    states = budget.held_to(_run(1000, 0.01), 60.0)
    with budget.interruptible(stop.is_set), pytest.raises(budget.Interrupted):
        for s in states:
            if s.i == 3:
                stop.set()


@pytest.mark.parametrize("name", ["gradient", "reference"])
def test_gradient_descent_and_the_literal_loop_stop_at_the_time_budget(name: str) -> None:
    sc = polygons(60, 64, support=None, time_budget=0.05, max_iterations=100_000, tolerance=0.0)
    result = planners.get(name).plan(sc, engine="numpy")
    assert result.stop_reason == "time_budget"
    assert 1 <= len(result.history) < 100_000
    free = planners.get(name).plan(sc.with_planner(time_budget=None, max_iterations=2), engine="numpy")
    assert free.stop_reason != "time_budget"  # no budget: the run goes on (here to its two iterations)


needs_ompl = pytest.mark.skipif(not peers.available(), reason="OMPL (the peers extra) is not installed")


@needs_ompl
def test_an_ompl_run_stops_at_its_cpu_time_budget_and_keeps_its_path() -> None:
    sc = load_scenario("thin-wall")
    r = peers.ompl_plan(sc, "rrtstar", budget=60.0, seed=3, time_budget=0.05)  # RRT* would use its 60 s
    assert r.stop_reason == "time_budget" and r.info["time_budget"] == 0.05
    unlimited = peers.ompl_plan(sc, "rrtconnect", budget=1.0, seed=3)
    assert unlimited.stop_reason == "exact_solution" and unlimited.info["time_budget"] is None


@needs_ompl
def test_the_compare_planners_read_the_fields_time_budget() -> None:
    sc = load_scenario("thin-wall").with_planner(time_budget=0.05)
    states = list(peers.OmplPlanner("rrtstar", budget=60.0)(EnergyField(sc)))
    assert len(states) == 1 and states[0].done and states[0].stop_reason == "time_budget"


def _compare_run(planner: planners.Planner, sc: object) -> Snapshot:
    got: list[Snapshot] = []
    done = threading.Event()

    def publish(snap: Snapshot) -> None:
        got.append(snap)
        if snap.done:
            done.set()

    r = Replanner(publish, name="test-compare", planner=planner)
    try:
        r.submit(sc, warm=False)  # type: ignore[arg-type]
        assert done.wait(120), "the compare run never ended"
    finally:
        r.close()
    return got[-1]


def test_compare_holds_gradient_descent_to_the_sessions_budget_and_says_so() -> None:
    sc = polygons(60, 64, support=None, time_budget=0.05, max_iterations=100_000, tolerance=0.0)
    snap = _compare_run(planners.get("gradient").iterate, sc)
    assert snap.stop_reason == "time_budget"
    table = compare_table(snap, "gradient descent", None)
    assert "stopped at its CPU time budget (0.05 s)" in table
    # A scenario asking for no limit is held to the visualiser's.
    assert session_settings(sc.with_planner(time_budget=None)).planner.time_budget == DEFAULT_TIME_BUDGET


@needs_ompl
def test_compare_holds_an_ompl_planner_to_the_sessions_budget() -> None:
    sc = load_scenario("thin-wall").with_planner(time_budget=0.05)
    snap = _compare_run(peers.OmplPlanner("rrtstar", budget=60.0), sc)
    assert snap.stop_reason == "time_budget"
    assert "stopped at its CPU time budget" in compare_table(snap, "OMPL RRT*", None)
