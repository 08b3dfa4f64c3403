"""A session's background planner: the newest scenario wins, stale runs stop within one iteration.

The GUI thread calls :meth:`Replanner.submit` with an immutable scenario and
returns at once.  One worker thread plans it with :func:`fds_core.iterate`;
before every iteration the run asks whether a newer scenario is waiting and,
if so, stops.  Snapshots go to ``publish`` at most ``rate_hz`` times a
second — one budget for the session, across runs, so a drag that starts a
run per event still streams at that rate — and always for the last state of
a run (and every state while paused), so the view watches the path settle
and always ends on the converged plan.  Play / pause / step gate the iterations, as in PathFinding.js.

Nothing here knows about viser: the session turns snapshots into handle
updates.
"""

from __future__ import annotations

import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fds_core import budget, engines
from fds_core.energy import EnergyField
from fds_core.geometry import path_length
from fds_core.planners import Planner
from fds_core.scenario import DEFAULT_TIME_BUDGET, Scenario
from fds_core.search import IterationRecord, iterate


def session_settings(scenario: Scenario) -> Scenario:
    """``scenario`` with its plan's CPU time budget at most the visualiser's, ``DEFAULT_TIME_BUDGET`` (a
    scenario file may ask for less, not more: one session never holds a core longer than that per plan)."""
    asked = scenario.planner.time_budget
    if asked is not None and asked <= DEFAULT_TIME_BUDGET:
        return scenario
    return scenario.with_planner(time_budget=DEFAULT_TIME_BUDGET)


@dataclass(frozen=True)
class Snapshot:
    """One published state of one run."""

    run: int  # increases with every submitted scenario
    scenario: Scenario
    field: EnergyField
    iteration: int
    path: np.ndarray
    initial_path: np.ndarray
    record: IterationRecord
    history: tuple[IterationRecord, ...]
    done: bool
    stop_reason: str
    elapsed_ms: float  # planning time of this run so far (excludes time paused and time publishing)
    path_length: float
    min_clearance: float
    collision_free: bool


@dataclass(frozen=True)
class Failure:
    run: int
    scenario: Scenario
    message: str


class Replanner:
    """Plans the newest submitted scenario in a background thread."""

    def __init__(
        self,
        publish: Callable[[Snapshot], None],
        on_error: Callable[[Failure], None] | None = None,
        rate_hz: float = 30.0,
        name: str = "replanner",
        planner: Planner = iterate,
    ) -> None:
        self._planner = planner
        self._publish = publish
        self._on_error = on_error
        self._interval = 1.0 / rate_hz
        self._cond = threading.Condition()
        self._pending: Scenario | None = None
        self._run = 0
        self._closed = False
        self._paused = False
        self._steps = 0  # iterations allowed while paused
        self._busy = False
        self._held = False  # the worker waits at the pause gate
        self._last_sent = 0.0
        self._pending_warm = True
        self._last_path: np.ndarray | None = None
        self._last_scenario: Scenario | None = None  # the last one planned
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    # -- called from GUI threads ------------------------------------------------
    def submit(self, scenario: Scenario, warm: bool = True) -> int:
        """Plan ``scenario`` next; any run in progress stops within one iteration. Returns its run number.

        ``warm``: start from the last path shown, when it still fits (same
        node count, start and goal), so a dragged obstacle pushes the path it
        meets instead of the plan starting over from the straight line.
        """
        with self._cond:
            self._run += 1
            self._pending = scenario
            self._pending_warm = warm
            self._cond.notify_all()
            return self._run

    def supersede(self) -> None:
        """Stop the run in progress now (between two chunks of its work): a newer scenario is on its way."""
        with self._cond:
            self._run += 1
            self._cond.notify_all()

    def pause(self) -> None:
        with self._cond:
            self._paused = True

    def resume(self) -> None:
        with self._cond:
            self._paused = False
            self._cond.notify_all()

    def step(self) -> None:
        """While paused, let the current run make one more iteration."""
        with self._cond:
            self._steps += 1
            self._cond.notify_all()

    @property
    def paused(self) -> bool:
        return self._paused

    def close(self, timeout: float = 2.0) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def wait_idle(self, timeout: float = 10.0) -> bool:
        """Block until no run is in progress or waiting (for tests and benchmarks)."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._busy or self._pending is not None:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
        return True

    def wait_held(self, timeout: float = 10.0) -> bool:
        """Block until the run waits at the pause gate: paused, its steps used, every iteration it made
        published, and none more until Step or Play (for tests)."""
        with self._cond:
            return self._cond.wait_for(lambda: self._held, timeout)

    # -- the worker -------------------------------------------------------------------
    def _loop(self) -> None:
        while True:
            with self._cond:
                while self._pending is None and not self._closed:
                    self._cond.wait()
                if self._closed:
                    return
                scenario, run, warm = self._pending, self._run, self._pending_warm
                self._pending = None
                self._busy = True
            assert scenario is not None
            try:
                self._plan(scenario, run, self._warm_start(scenario) if warm else None)
            except Exception as e:  # a failing run is reported to its session, never fatal
                if self._on_error is not None:
                    detail = traceback.format_exception_only(type(e), e)[-1].strip()
                    self._on_error(Failure(run, scenario, detail))
            finally:
                with self._cond:
                    self._busy = False
                    self._cond.notify_all()

    def _kernel_ready(self) -> None:
        """The kernel has loaded: plan the scenario shown again on it, unless a newer one is on its way."""
        with self._cond:
            again = self._last_scenario
            if self._closed or again is None or self._pending is not None or not engines.loaded():
                return
        self.submit(again)

    def _stale(self, run: int) -> bool:
        return self._closed or self._run != run

    def _gate(self, run: int) -> bool:
        """Wait while paused; return False if the run should stop."""
        with self._cond:
            while self._paused and self._steps == 0 and not self._stale(run):
                self._held = True
                self._cond.notify_all()
                self._cond.wait()
            self._held = False
            if self._stale(run):
                return False
            if self._paused:
                self._steps -= 1
            return True

    def _warm_start(self, scenario: Scenario) -> np.ndarray | None:
        p = self._last_path
        if p is None or len(p) != scenario.planner.nodes:
            return None
        if tuple(p[0]) != tuple(map(float, scenario.start)) or tuple(p[-1]) != tuple(map(float, scenario.goal)):
            return None
        b = scenario.bounds
        inside = (p[:, 0] >= b.xmin) & (p[:, 0] <= b.xmax) & (p[:, 1] >= b.ymin) & (p[:, 1] <= b.ymax)
        return p.copy() if bool(inside.all()) else None

    def _plan(self, scenario: Scenario, run: int, warm: np.ndarray | None = None) -> None:
        try:  # a newer scenario stops any evaluation between two chunks (fds_core.budget)
            with budget.interruptible(lambda: self._stale(run)):
                self._run_plan(scenario, run, warm)
        except budget.Interrupted:
            return  # superseded: a newer run will publish

    def _field_for(self, scenario: Scenario) -> EnergyField:
        """The field to plan ``scenario`` on: the kernel once it is loaded; numpy while it loads or compiles
        (a first tab gets its path at once), and this scenario planned again on the kernel when it is ready."""
        field = EnergyField(session_settings(scenario), engine=engines.available())
        self._last_scenario = scenario
        if field.engine == "numpy" and engines.loading():
            engines.load_in_background(then=self._kernel_ready)
        return field

    def _run_plan(self, scenario: Scenario, run: int, warm: np.ndarray | None) -> None:
        t0 = time.perf_counter()
        field = self._field_for(scenario)
        paused_time = 0.0
        publish_time = 0.0  # the view's time, not the planner's
        history: list[IterationRecord] = []
        initial: np.ndarray | None = None

        granted = [False]  # the iteration under way was let through while paused (Step)

        def cancel() -> bool:
            nonlocal paused_time
            granted[0] = False
            if self._stale(run):
                return True
            if self._paused:
                t = time.perf_counter()
                ok = self._gate(run)
                paused_time += time.perf_counter() - t
                granted[0] = ok and self._paused
                return not ok
            return False

        def interrupt() -> bool:  # asked from any thread, never blocks: Pause, a newer scenario, Close
            return self._stale(run) or (self._paused and not granted[0])

        if self._planner is iterate:
            states = iterate(field, warm, cancel, interrupt)
        else:
            states = self._planner(field, warm, cancel)
        for state in states:
            if initial is None:
                initial = state.path
            if state.done and history and history[-1].iteration == state.iteration:
                history.pop()
            history.append(state.record)
            if state.stop_reason == "cancelled" and self._stale(run):
                return  # superseded: a newer run will publish
            now = time.perf_counter()
            # One rate for the session, across runs: a drag that starts a run per event still streams ~30 Hz.
            if not (state.done or self._paused or now - self._last_sent >= self._interval):
                continue
            if state.done and not self._paused:
                # Even converged plans keep to the rate: hold this one back for the rest of the
                # interval, and drop it if a newer change arrives meanwhile.
                hold = self._interval - (now - self._last_sent)
                if hold > 0:
                    with self._cond:
                        self._cond.wait_for(lambda: self._stale(run), timeout=hold)
                    if self._stale(run):
                        return
                    held = time.perf_counter() - now
                    publish_time += held  # the view's wait, not planning
                    now += held
            self._last_sent = now
            clearance = field.clearance(state.path)
            snap = Snapshot(
                run=run,
                scenario=scenario,
                field=field,
                iteration=state.iteration,
                path=state.path,
                initial_path=initial,
                record=state.record,
                history=tuple(history),
                done=state.done,
                stop_reason=state.stop_reason,
                elapsed_ms=(now - t0 - paused_time - publish_time) * 1000.0,
                path_length=path_length(state.path),
                min_clearance=clearance,
                collision_free=bool(clearance > 0),
            )
            if self._stale(run):
                return
            self._last_path = state.path
            self._publish(snap)
            publish_time += time.perf_counter() - now
