"""OMPL's planners on a scenario, judged by the same exact geometry as FDS.

The Open Motion Planning Library (the optional ``peers`` extra: ``pip install '.[peers]'``) plans in a
2-D real-vector state space over the scenario's bounds.  A state is valid when its exact signed
distance to every obstacle exceeds the robot's radius (``planner.robot_radius``, 0 by default), and a
motion (a straight segment between two states) when the segment's exact clearance exceeds it: OMPL's own
motion validator samples a segment at a resolution and can clip a corner between samples, this one cannot,
so "collision-free" means the same for every planner here.  Each peer gets its fastest exact checker
(:mod:`fds_core.validity`: shapely's STRtree with exact predicates, a few µs a check on a map of thousands
of cells; numpy's formulas, one obstacle at a time, where shapely is missing).

Four planners, each with a time budget:

* ``rrtconnect``: RRT-Connect, stopping at its first solution, then OMPL's path simplification
  (shortcutting, smoothing) for the rest of the budget;
* ``rrtstar``, ``bitstar``, ``prmstar``: RRT*, BIT* and PRM*, asymptotically optimal for path length,
  using the whole budget (or stopping early once a path shorter than ``target_length`` is found).

Seeds are fixed: OMPL's one random seed generator is reseeded before every run (``ompl.util.RNG``), so a
run with the same seed, scenario and planner samples the same states; the budget still decides how many
(a run that ends on a time budget is only as repeatable as the machine's speed).  Runs in parallel
threads share that generator.

The result is a :class:`~fds_core.result.PlanResult` like FDS's: the path (OMPL's waypoints, start to
goal), its exact clearance, and its energy on the scenario's own landscape (one record, the path
returned), ``iterations`` the planner's own count where OMPL reports one (BIT*) and ``None`` otherwise,
with the seed, the budget and OMPL's status in ``info``.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import validity
from .budget import cpu_clock as budget_clock
from .energy import EnergyField
from .geometry import Array, path_clearance, path_length
from .records import IterationRecord
from .result import PlanResult, PlanState
from .scenario import Scenario

_ob: Any = None
_og: Any = None
_ou: Any = None
_LOADED = False

#: The OMPL planners the adapter offers, by the name the CLI, the bench and the browser use.
OMPL_PLANNERS: dict[str, str] = {
    "rrtconnect": "RRTConnect + simplify",
    "rrtstar": "RRT*",
    "bitstar": "BIT*",
    "prmstar": "PRM*",
}
DEFAULT_BUDGET_S = 0.2
DEFAULT_SEED = 1
MAX_BUDGET_S = 600.0
INSTALL_HINT = "OMPL's planners need the peers extra: pip install '.[peers]' (or pip install ompl)"

#: The exact validity checks of a run (:mod:`fds_core.validity`: shapely's, or numpy's without shapely).
Checks = validity.NumpyChecks | validity.ShapelyChecks

#: OMPL's seed generator and log level are process-wide.
_LOCK = threading.Lock()


class PeersUnavailable(RuntimeError):
    """OMPL is not installed; ``str()`` says how to get it."""


def _load() -> bool:
    """Import OMPL on first use (it is optional, and the CLI should start without paying for it)."""
    global _ob, _og, _ou, _LOADED
    if not _LOADED:
        with _LOCK:
            if not _LOADED:
                try:
                    from ompl import base, geometric, util

                    _ob, _og, _ou = base, geometric, util
                except ImportError:  # the peers extra is not installed
                    pass
                _LOADED = True
    return _ob is not None


def available() -> bool:
    return _load()


@dataclass
class PeerResult(PlanResult):
    """A :class:`PlanResult` from OMPL: its own iteration count (or None) and its run's facts."""

    planner_iterations: int | None = None
    info: dict[str, object] = dataclasses.field(default_factory=dict)

    @property
    def reported_iterations(self) -> int | None:
        return self.planner_iterations

    def summary(self) -> dict[str, object]:
        """``fds plan --json``: the plan's figures, ``iterations`` the planner's own count (or null), then
        its run's facts (no ``T``, ``step`` or ``l0``: OMPL has none)."""
        return {**super().summary(), **self.info}


def ompl_version() -> str | None:
    if not available():
        return None
    try:
        from importlib.metadata import version

        return version("ompl")
    except Exception:
        return "unknown"


def _quiet() -> None:
    """OMPL logs progress at INFO; keep its warnings and errors only."""
    assert _ou is not None
    _ou.setLogLevel(_ou.LOG_WARN)


def _set_seed(seed: int) -> None:
    assert _ou is not None
    with _LOCK:
        level = _ou.getLogLevel()
        # Reseeding after the first run is what makes each run repeatable; OMPL logs it as an error.
        _ou.setLogLevel(_ou.LOG_NONE)
        try:
            _ou.RNG.setSeed(seed)
        finally:
            _ou.setLogLevel(level)


def _motion_validator(si: Any, checks: Checks) -> Any:
    assert _ob is not None

    class ExactMotionValidator(_ob.MotionValidator):  # type: ignore[misc, name-defined]
        """A segment is valid iff its exact clearance to every obstacle exceeds the robot's radius."""

        def checkMotion(self, a: Any, b: Any) -> bool:
            return checks.motion(a, b)

    return ExactMotionValidator(si)


def _allocate(name: str, si: Any) -> Any:
    assert _og is not None
    if name == "rrtconnect":
        return _og.RRTConnect(si)
    if name == "rrtstar":
        return _og.RRTstar(si)
    if name == "bitstar":
        return _og.BITstar(si)
    if name == "prmstar":
        return _og.PRMstar(si)
    raise ValueError(f"planner: unknown OMPL planner {name!r} (choose from {', '.join(OMPL_PLANNERS)})")


def _status_reason(status: Any) -> str:
    assert _ob is not None
    T = _ob.PlannerStatus.PlannerStatusType
    return {
        T.EXACT_SOLUTION: "exact_solution",
        T.APPROXIMATE_SOLUTION: "approximate_solution",
        T.TIMEOUT: "timeout",
        T.INVALID_START: "invalid_start",
        T.INVALID_GOAL: "invalid_goal",
        T.INFEASIBLE: "infeasible",
    }.get(status.getStatus(), "timeout")


def check_arguments(planner: str, budget: float, seed: int) -> None:
    """Raise ValueError naming the field for a planner, budget or seed the adapter cannot use."""
    if planner not in OMPL_PLANNERS:
        raise ValueError(f"planner: unknown OMPL planner {planner!r} (choose from {', '.join(OMPL_PLANNERS)})")
    if not (budget > 0 and budget <= MAX_BUDGET_S):
        raise ValueError(f"budget: must be a number of seconds in (0, {MAX_BUDGET_S:g}], got {budget}")
    if not (isinstance(seed, int) and 1 <= seed < 2**32):
        raise ValueError(f"seed: must be an integer from 1 to 2^32 - 1 (OMPL has no seed 0), got {seed}")


def ompl_plan(
    scenario: Scenario,
    planner: str = "rrtconnect",
    budget: float = DEFAULT_BUDGET_S,
    seed: int = DEFAULT_SEED,
    cancel: Callable[[], bool] | None = None,
    target_length: float | None = None,
    time_budget: float | None = None,
) -> PeerResult:
    """Plan ``scenario`` with one of OMPL's planners (see the module's docstring).

    ``budget`` is in seconds; ``cancel`` is polled while OMPL plans (``stop_reason == "cancelled"``; PRM*
    polls it only once its budget is spent, see :func:`_terminate`); ``target_length`` stops an optimising
    planner as soon as its path is shorter.  ``time_budget`` (CPU seconds of this thread, as FDS's
    ``planner.time_budget``; ``None``: no limit) stops the solve and the simplifier too: then
    ``stop_reason == "time_budget"`` and the path is the best found so far.  Raises :class:`PeersUnavailable`
    without OMPL, ``ValueError`` (naming the field) for a bad argument.
    """
    check_arguments(planner, budget, seed)
    if not available():
        raise PeersUnavailable(INSTALL_HINT)
    assert _ob is not None and _og is not None
    t0 = time.perf_counter()
    _quiet()
    _set_seed(seed)
    checks = validity.checker(scenario)
    run = _Run(scenario, planner, checks, target_length)
    spent = _cpu_spent(time_budget)
    cancelled = [False]

    def stop() -> bool:
        if cancel is not None and cancel():
            cancelled[0] = True
        return cancelled[0] or spent()

    status = run.ss.solve(_terminate(planner, t0 + budget, stop))
    solve_ms = (time.perf_counter() - t0) * 1000.0
    reason = "cancelled" if cancelled[0] else "time_budget" if spent() else _status_reason(status)
    simplify_ms = 0.0
    have = bool(run.ss.haveSolutionPath()) and reason != "cancelled"
    if have and planner == "rrtconnect" and reason == "exact_solution":
        t1 = time.perf_counter()
        # OMPL's rounds of shortcutting and smoothing until no round gains (its simplifyMax): no clock in it,
        # so a seed gives one path whatever the machine's speed; only the CPU time budget ends it sooner.
        run.ss.simplifySolution(_ob.PlannerTerminationCondition(spent))
        simplify_ms = (time.perf_counter() - t1) * 1000.0
        reason = "time_budget" if spent() else reason
    path = _reaching_path(scenario, run.ss if have else None)
    iterations = int(run.algorithm.numIterations()) if planner == "bitstar" else None
    states = _vertex_count(run.ss) if planner != "bitstar" else None  # BIT*'s planner data would keep its setup alive
    elapsed = (time.perf_counter() - t0) * 1000.0
    facts = {
        "seed": seed,
        "budget_s": budget,
        "time_budget": time_budget,
        "ompl": ompl_version(),
        "status": status.asString(),
        "solve_ms": solve_ms,
        "simplify_ms": simplify_ms,
        "states": states,
        "state_checks": checks.states,
        "motion_checks": checks.motions,
        "checker": type(checks).__name__,
        "target_length": target_length,
        "reached_target": bool(
            target_length is not None and reason == "exact_solution" and path_length(path) < target_length
        ),
    }
    del run  # OMPL's objects hold Python callbacks: let them go now
    return _result(scenario, planner, path, reason, elapsed, iterations, facts)


def _cpu_spent(seconds: float | None) -> Callable[[], bool]:
    """Whether this thread has spent ``seconds`` of CPU time from now (``None``: never)."""
    if seconds is None:
        return lambda: False
    cpu = budget_clock()
    start = cpu()
    return lambda: cpu() - start > seconds


class _Run:
    """OMPL's set-up for one plan: the state space over the bounds, the exact checks, the planner."""

    def __init__(self, scenario: Scenario, planner: str, checks: Checks, target_length: float | None) -> None:
        assert _ob is not None and _og is not None
        b = scenario.bounds
        space = _ob.RealVectorStateSpace(2)
        bounds = _ob.RealVectorBounds(2)
        bounds.setLow(0, b.xmin)
        bounds.setHigh(0, b.xmax)
        bounds.setLow(1, b.ymin)
        bounds.setHigh(1, b.ymax)
        space.setBounds(bounds)
        si = _ob.SpaceInformation(space)
        si.setStateValidityChecker(checks.state)
        self.validator = _motion_validator(si, checks)
        si.setMotionValidator(self.validator)
        si.setup()
        ss = _og.SimpleSetup(si)
        start, goal = space.allocState(), space.allocState()
        start[0], start[1] = float(scenario.start[0]), float(scenario.start[1])
        goal[0], goal[1] = float(scenario.goal[0]), float(scenario.goal[1])
        ss.setStartAndGoalStates(start, goal)
        objective = _ob.PathLengthOptimizationObjective(si)
        # The default threshold (0) is never met: an optimising planner uses its whole budget.
        objective.setCostThreshold(_ob.Cost(target_length if target_length is not None else 0.0))
        ss.setOptimizationObjective(objective)
        self.algorithm = _allocate(planner, si)
        ss.setPlanner(self.algorithm)
        ss.setup()
        self.si, self.ss = si, ss


def _terminate(planner: str, until: float, stop: Callable[[], bool]) -> Any:
    """OMPL's termination condition: the budget's end, or ``stop`` answering true."""
    assert _ob is not None
    timed = _ob.timedPlannerTerminationCondition(max(until - time.perf_counter(), 0.0))
    if planner == "prmstar":
        # PRM* asks the condition from a second thread of its own, which it joins holding the GIL: a
        # condition written in Python would deadlock there.  PRM* stops at its budget only.
        return timed
    return _ob.plannerOrTerminationCondition(timed, _ob.PlannerTerminationCondition(stop))


def _reaching_path(scenario: Scenario, ss: Any) -> Array:
    """OMPL's solution (``ss`` None: none) from the start to the goal; the straight line when none."""
    path = np.zeros((0, 2))
    if ss is not None:
        path = np.array([[s[0], s[1]] for s in ss.getSolutionPath().getStates()], dtype=np.float64)
    sg = np.array([scenario.start, scenario.goal], dtype=np.float64)
    if len(path) == 0:
        return sg.copy()  # nothing found: the straight line, judged like any other path
    if not np.array_equal(path[0], sg[0]):
        path = np.vstack([sg[:1], path])
    if not np.array_equal(path[-1], sg[1]):
        path = np.vstack([path, sg[1:]])  # an approximate solution stops short; the path must reach the goal
    return path


def _result(
    scenario: Scenario,
    planner: str,
    path: Array,
    reason: str,
    elapsed: float,
    iterations: int | None,
    facts: dict[str, object],
) -> PeerResult:
    """OMPL's path judged by exact geometry, its energy measured on the scenario's own field (one record).

    OMPL's planners have no ``T``, step or ``l0``: the result's :attr:`~PlanResult.settings` are empty,
    not the energy field's."""
    energy = EnergyField(scenario)
    clearance = path_clearance(energy.exact_shapes, path) - energy.radius  # the robot's disc's
    e = energy.energies(path)
    return PeerResult(
        path=path,
        initial_path=np.array([scenario.start, scenario.goal], dtype=np.float64),
        history=[IterationRecord(0, e.total, e.path, e.collision, 0.0, 0)],
        stop_reason=reason,
        elapsed_ms=elapsed,
        path_length=path_length(path),
        min_clearance=clearance,
        collision_free=bool(clearance > 0),
        planner=planner,
        planner_iterations=iterations,
        info=facts,
    )


@dataclass(frozen=True)
class OmplPlanner:
    """One of OMPL's planners as a :class:`fds_core.planners.Planner`: it has no iterations to show, so a
    run yields one state, the path it returns.  It plans afresh (``path`` is not read) for ``budget``
    seconds with ``seed``; ``cancel`` is polled as :func:`ompl_plan` says, and the run is held to the field's
    ``time_budget`` CPU seconds, as FDS is (the Compare folder's runs: the session's budget).
    """

    name: str
    budget: float = DEFAULT_BUDGET_S
    seed: int = DEFAULT_SEED

    def __call__(
        self, field: EnergyField, path: Array | None = None, cancel: Callable[[], bool] | None = None
    ) -> Iterator[PlanState]:
        r = ompl_plan(
            field.scenario,
            self.name,
            budget=self.budget,
            seed=self.seed,
            cancel=cancel,
            time_budget=field.settings.time_budget,
        )
        yield PlanState(0, r.path, r.history[-1], done=True, stop_reason=r.stop_reason, clearance=r.min_clearance)


def _vertex_count(ss: Any) -> int | None:
    assert _ob is not None
    try:
        data = _ob.PlannerData(ss.getSpaceInformation())
        ss.getPlannerData(data)
        return int(data.numVertices())
    except Exception:  # not every planner fills planner data
        return None
