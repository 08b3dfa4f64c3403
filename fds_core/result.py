"""What every planner returns, and the one JSON form of a plan.

A planner's run is a sequence of :class:`PlanState` (one per iteration, each with its
:class:`IterationRecord`, measured by :func:`fds_core.records.record`); :func:`collect` runs it to the
end and packages it as a :class:`PlanResult`: the path, its exact clearance, its energies, why it stopped,
and the planner's own settings in force (:attr:`PlanResult.settings`: ``T``, ``step`` and ``l0`` for the
energy planners, nothing for OMPL's, which have none of them).  :func:`summary` is the JSON object of
``fds plan --json``; the visualiser's *path JSON* download is the same object (:func:`plan_document`), so
the two cannot disagree; :func:`fds_core.text.dumps` writes it strictly (no NaN, no infinity).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np

from .energy import EnergyField
from .geometry import Array, path_length, signed_distance
from .scenario import Scenario


@dataclass(frozen=True)
class IterationRecord:
    """One entry of a run's history: the path's energies after an iteration, the step used, the nodes moved."""

    iteration: int  # 0 is the initial path
    total: float
    path: float
    collision: float
    step: float  # the step used in this iteration (0 for the initial path)
    moved: int  # nodes moved in this iteration

    def as_dict(self) -> dict[str, float | int]:
        return dict(self.__dict__)


@dataclass
class PlanState:
    """What a planner publishes after each iteration."""

    iteration: int
    path: Array
    record: IterationRecord
    done: bool = False
    stop_reason: str = ""
    clearance: float | None = None  # the path's exact clearance, when the planner already measured it
    note: str = ""  # why, when the stop reason needs it (e.g. no_path: the start lies inside an obstacle)


def energy_settings(f: EnergyField) -> dict[str, float]:
    """The energy planners' settings in force (resolved, never None): ``T``, ``step`` and ``l0``."""
    return {"T": f.T, "step": f.step, "l0": f.l0}


@dataclass
class PlanResult:
    """One planner's run: its path judged by exact geometry, its energies, why it stopped."""

    path: Array
    initial_path: Array
    history: list[IterationRecord]
    stop_reason: (
        str  # "converged", "max_iterations", "time_budget", "cancelled", "in_collision", "no_path", or OMPL's status
    )
    elapsed_ms: float
    path_length: float
    min_clearance: float
    collision_free: bool
    planner: str
    note: str = ""  # why, when the stop reason needs it
    #: The planner's own settings in force, by name (``T``, ``step``, ``l0`` for the energy planners); a
    #: planner without a setting has no entry for it, and none is taken from another planner's.
    settings: dict[str, float] = field(default_factory=dict)

    @property
    def iterations(self) -> int:
        return len(self.history) - 1

    @property
    def reported_iterations(self) -> int | None:
        """The iterations the planner reports (``None`` where it counts none): its history's, here."""
        return self.iterations

    @property
    def initial_energy(self) -> float:
        return self.history[0].total

    @property
    def final_energy(self) -> float:
        return self.history[-1].total

    @property
    def energy_history(self) -> list[float]:
        return [r.total for r in self.history]

    def summary(self) -> dict[str, object]:
        """The JSON object of ``fds plan --json`` (without the scenario's name, the engine and start-up)."""
        return summary(
            planner=self.planner,
            iterations=self.reported_iterations,
            stop_reason=self.stop_reason,
            note=self.note,
            history=self.history,
            path=self.path,
            path_length=self.path_length,
            min_clearance=self.min_clearance,
            collision_free=self.collision_free,
            elapsed_ms=self.elapsed_ms,
            settings=self.settings,
        )


def summary(
    *,
    planner: str,
    iterations: int | None,
    stop_reason: str,
    note: str,
    history: Sequence[IterationRecord],
    path: Array,
    path_length: float,
    min_clearance: float,
    collision_free: bool,
    elapsed_ms: float,
    settings: dict[str, float],
) -> dict[str, object]:
    """A plan as one JSON object, finished or not: the figures, then the planner's settings in force."""
    last = history[-1]
    return {
        "planner": planner,
        "iterations": iterations,
        "stop_reason": stop_reason,
        "note": note,
        "initial_energy": history[0].total,
        "final_energy": last.total,
        "final_path_energy": last.path,
        "final_collision_energy": last.collision,
        "energy_history": [r.total for r in history],
        "step_history": [r.step for r in history],
        "path": np.asarray(path).tolist(),
        "path_length": path_length,
        "min_clearance": min_clearance if math.isfinite(min_clearance) else None,  # no obstacle: no clearance
        "collision_free": collision_free,
        "elapsed_ms": elapsed_ms,
        **settings,
    }


def scenario_facts(sc: Scenario) -> dict[str, object]:
    """What a plan's document says of its scene beyond the planner's figures: the robot's radius; on a map,
    the map's file and its rectangles' count (``fds plan --json`` and the visualiser's path download alike)."""
    facts: dict[str, object] = {"robot_radius": sc.planner.robot_radius}
    if sc.map is not None:
        facts.update(map=sc.map.name, map_rectangles=len(sc.map_boxes()[0]))
    return facts


def plan_document(scenario: str, figures: dict[str, object], backend: str, **more: object) -> dict[str, object]:
    """``fds plan --json``'s object: the scenario's name, :func:`summary`'s figures, the engine that planned
    (``numba``, ``numpy`` or ``ompl``), then ``more`` (``load_ms`` in the CLI)."""
    return {"scenario": scenario, **figures, **more, "backend": backend}


def finish(field: EnergyField, states: list[PlanState], initial: Array, elapsed_ms: float, planner: str) -> PlanResult:
    """Measure the last state with exact geometry and package the run of an energy planner."""
    history = [st.record for st in states]
    last = states[-1]
    clearance = last.clearance if last.clearance is not None else field.clearance(last.path)
    reason = last.stop_reason
    note = last.note
    if clearance <= 0 and reason == "converged":
        reason = "in_collision"  # a plan that ends in collision has failed, whatever stopped it
    if clearance <= 0 and reason in ("in_collision", "max_iterations") and not note:
        blocked = _no_way(field, last.path)
        if blocked:  # no path can exist: say so, whichever planner ran
            reason, note = "no_path", blocked
    return PlanResult(
        path=last.path,
        initial_path=initial,
        history=history,
        stop_reason=reason,
        elapsed_ms=elapsed_ms,
        path_length=path_length(last.path),
        min_clearance=clearance,
        collision_free=bool(clearance > 0),
        planner=planner,
        note=note,
        settings=energy_settings(field),
    )


def _blocked_end(field: EnergyField, path: Array) -> str:
    """Why no path can exist when the start or the goal itself is inside an obstacle or nearer to one than
    the robot's radius; "" when both ends are clear."""
    ends = signed_distance(field.exact_shapes, np.asarray(path, dtype=np.float64)[[0, -1]])
    r = field.radius
    for name, d in zip(("start", "goal"), ends.min(axis=1, initial=math.inf), strict=True):
        if d <= 0:
            return f"the {name} lies inside an obstacle"
        if d <= r:
            return f"the {name} lies within the robot radius {r:g} of an obstacle"
    return ""


def _no_way(field: EnergyField, path: Array) -> str:
    """Why no path exists (an end blocked, or no way through at the robot's radius: the global stage's
    roadmap finds none), or "" when one may.  Asked only of a path that ends in collision."""
    blocked = _blocked_end(field, path)
    if blocked or field.shapes.count == 0:
        return blocked
    from .maproute import field_seeds

    ends = np.asarray(path, dtype=np.float64)[[0, -1]]
    seeds = field_seeds(field, ends[0], ends[1])
    return seeds[0].reason if seeds[0].path is None else ""


def collect(
    field: EnergyField,
    states: Iterator[PlanState],
    t0: float,
    planner: str,
    on_iteration: Callable[[PlanState], None] | None = None,
) -> PlanResult:
    """Run a planner's states to the end and package them; ``elapsed_ms`` from ``t0``, planning only.

    Every state's record is kept, but only the first and the last path: 100,000 iterations of 5,000 nodes
    would otherwise hold 8 GB of paths."""
    kept: list[PlanState] = []
    initial: Array | None = None
    for st in states:
        if initial is None:
            initial = st.path
        if st.done and kept and kept[-1].iteration == st.iteration:
            kept.pop()  # the final state restates the last iteration, with the best path found
        if kept:
            kept[-1] = _without_path(kept[-1])
        kept.append(st)
        if on_iteration is not None:
            on_iteration(st)
    elapsed = (time.perf_counter() - t0) * 1000.0
    assert initial is not None
    return finish(field, kept, initial, elapsed, planner)


_NO_PATH = np.empty((0, 2))


def _without_path(st: PlanState) -> PlanState:
    """``st`` with its path let go (its record kept: the run's history)."""
    if st.path is _NO_PATH:
        return st
    return PlanState(st.iteration, _NO_PATH, st.record, st.done, st.stop_reason, st.clearance, st.note)
