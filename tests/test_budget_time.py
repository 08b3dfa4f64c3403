"""A plan's CPU time budget and a prompt stop (issue 22, F9): an iteration under way on a heavy scene stops
within a chunk of its work, on either engine, and the run says why.  Events and counts, no timings."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from budget_scenes import polygons

from fds_core import engines
from fds_core.energy import EnergyField
from fds_core.result import collect
from fds_core.scenario import DEFAULT_TIME_BUDGET, load_scenario
from fds_core.search import iterate, plan

ENGINES = ["numpy"] + (["numba"] if engines.installed() and engines.policy() != "numpy" else [])


@pytest.fixture(scope="module")
def heavy() -> object:
    """Issue 22's F1 scene: one iteration costs seconds on numpy, a large part of one on the kernel."""
    return polygons(500, 64, max_iterations=50_000, time_budget=None, support=None)


@pytest.mark.parametrize("engine", ENGINES)
def test_an_interrupt_stops_the_iteration_under_way(heavy: object, engine: str) -> None:
    """The interrupt answers true from its second question on; the run ends cancelled without finishing
    the iteration it was in, its path the last whole one (here the initial path)."""
    field = EnergyField(heavy, engine=engine)  # type: ignore[arg-type]
    asked = {"interrupt": 0, "cancel": 0}
    stop = threading.Event()

    def interrupt() -> bool:
        asked["interrupt"] += 1
        if asked["interrupt"] >= 2:
            stop.set()
        return stop.is_set()

    def cancel() -> bool:
        asked["cancel"] += 1
        return stop.is_set()

    result = collect(field, iterate(field, cancel=cancel, interrupt=interrupt), 0.0, "fds")
    assert result.stop_reason == "cancelled"
    assert stop.is_set() and result.iterations == 0
    np.testing.assert_array_equal(result.path, result.initial_path)
    # numpy asks between chunks (a few asked of the ~160 a full iteration has); the kernel's watcher a few times
    assert asked["interrupt"] <= 10


@pytest.mark.parametrize("engine", ENGINES)
def test_a_paused_iteration_runs_again_after_resume(engine: str) -> None:
    """Pause: the interrupt stops the iteration under way, ``cancel`` blocks until resumed (here: answers
    go on), and the run then makes the same iterations as one never paused."""
    # heavy enough that an iteration outlasts the kernel's watcher's poll (20 ms), light enough to run twice
    sc = polygons(60, 64, support=None, max_iterations=3, multilevel=False)
    field = EnergyField(sc, engine=engine)  # type: ignore[arg-type]
    plain = [st.path for st in iterate(field)]
    paused = threading.Event()
    paused.set()
    stops = {"n": 0}

    def interrupt() -> bool:
        if paused.is_set():
            stops["n"] += 1
        return paused.is_set()

    def cancel() -> bool:
        if stops["n"]:
            paused.clear()  # "resumed" once a pause has stopped an iteration: it runs again
        return False

    again = [st.path for st in iterate(field, cancel=cancel, interrupt=interrupt)]
    assert stops["n"] >= 1 and not paused.is_set()
    assert len(again) == len(plain)
    for a, b in zip(again, plain, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("engine", ENGINES)
def test_the_time_budget_ends_a_heavy_plan(heavy: object, engine: str) -> None:
    sc = heavy.with_planner(time_budget=0.05)  # type: ignore[attr-defined]
    result = plan(sc, engine=engine)  # type: ignore[arg-type]
    assert result.stop_reason == "time_budget"
    assert result.iterations < sc.planner.max_iterations
    assert np.isfinite(result.final_energy)


def test_a_light_plan_is_inside_the_default_budget() -> None:
    sc = load_scenario("paper-static")
    assert sc.planner.time_budget == DEFAULT_TIME_BUDGET
    assert plan(sc).stop_reason != "time_budget"


def test_the_budget_is_a_validated_setting() -> None:
    from fds_core.scenario import ScenarioError, parse_scenario_text

    text = '{"bounds": {"xmin": 0, "xmax": 10, "ymin": 0, "ymax": 10}, "start": [1, 1], "goal": [9, 9]'
    with pytest.raises(ScenarioError, match="time_budget"):
        parse_scenario_text(text + ', "planner": {"time_budget": -1}}', source="x.json")
    sc = parse_scenario_text(text + ', "planner": {"time_budget": null}}', source="x.json")
    assert sc.planner.time_budget is None


@pytest.mark.parametrize("engine", ENGINES)
def test_a_surface_stops_between_chunks(heavy: object, engine: str) -> None:
    """The landscape's grid asks before each chunk: a stale one is dropped after the chunk under way."""
    from fds_core import budget, surface

    field = EnergyField(heavy, engine=engine)  # type: ignore[arg-type]
    asked = {"n": 0}

    def stale() -> bool:
        asked["n"] += 1
        return asked["n"] > 2

    with budget.interruptible(stale), pytest.raises(budget.Interrupted):
        surface.grid(field, 101, 101)
    assert asked["n"] == 3  # two chunks evaluated, the third not begun
    with budget.interruptible(lambda: False):
        assert surface.grid(field, 5, 5)[2].shape == (5, 5)


def test_a_new_scenario_and_pause_stop_a_heavy_plan_in_the_visualiser(heavy: object) -> None:
    """The replanner on the F1 scene: Pause holds it (Step lets exactly one iteration through), and a new
    scenario ends it: the light one is planned to the end, the heavy one never finishes."""
    from app.replanner import Replanner, Snapshot

    seen: list[Snapshot] = []
    cond = threading.Condition()

    def publish(snap: Snapshot) -> None:
        with cond:
            seen.append(snap)
            cond.notify_all()

    def wait_for(pred: object) -> bool:
        with cond:
            return cond.wait_for(lambda: any(pred(s) for s in seen), timeout=60)  # type: ignore[operator]

    r = Replanner(publish, rate_hz=1000.0)
    try:
        heavy_run = r.submit(heavy.with_planner(time_budget=30.0))  # type: ignore[attr-defined]
        assert wait_for(lambda s: s.run == heavy_run)
        r.pause()
        r.step()
        assert wait_for(lambda s: s.run == heavy_run and s.iteration >= 1)
        light = load_scenario("paper-static")
        light_run = r.submit(light)
        r.resume()
        assert wait_for(lambda s: s.run == light_run and s.done)
        assert r.wait_idle(60)
        assert not any(s.done for s in seen if s.run == heavy_run)
        assert max(s.iteration for s in seen if s.run == heavy_run) < 50
    finally:
        r.close()
