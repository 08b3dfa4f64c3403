"""The paper's four-direction search, literally, in plain Python.

This is the reference the default planner (:mod:`fds_core.search`) is tested
against and timed against.  It reads top to bottom like §2.2 of the paper and
does nothing clever:

1. the initial path is the straight line from start to goal, cut into
   ``nodes - 1`` equal segments;
2. each iteration computes the step — ``λ``, or ``l̂ = max(G)·l0`` with ``G``
   the node energies of eq. (5) — then visits the free nodes ``i = 1 .. N-2``
   in order; for each it builds the four candidate paths of eq. (6)
   (``j = 0..3``: +x, +y, -x, -y; first wins a tie), computes each whole
   path's total energy, and keeps the lowest if it is lower than the current
   path's and inside the bounds;
3. it stops when an iteration moves no node, or after ``max_iterations``.

The energy is whatever :class:`~fds_core.energy.EnergyField` the settings
describe, so the reference and the default planner can be compared on the
same energy; :meth:`PlannerSettings.paper` gives the literal reading.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator

import numpy as np

from . import budget
from .energy import EnergyField
from .geometry import Array
from .records import IterationRecord
from .result import PlanResult, PlanState, collect
from .scenario import PlannerSettings, Scenario
from .search import TIE_TOLERANCE, straight_path


def reference_iterate(
    field: EnergyField, path: Array | None = None, cancel: Callable[[], bool] | None = None
) -> Iterator[PlanState]:
    """The literal loop, yielding the state after the initial path and after every iteration.

    A :class:`fds_core.planners.Planner`: it starts from the straight line, as the paper's loop does, and
    takes no warm start (``path`` is not read).  It is held to ``time_budget`` CPU seconds as FDS is
    (:func:`fds_core.budget.held_to`: ``stop_reason`` ``"time_budget"``, the last whole iteration's path).
    """
    del path  # the literal loop always starts from the straight line
    return budget.held_to(_loop(field, cancel), field.settings.time_budget)


def _loop(field: EnergyField, cancel: Callable[[], bool] | None) -> Iterator[PlanState]:
    s = field.settings
    b = field.bounds
    sc = field.scenario
    path = straight_path(np.array(sc.start), np.array(sc.goal), s.nodes)

    def state(iteration: int, step: float, moved: int, stop: str = "") -> PlanState:
        e = field.energies(path)
        rec = IterationRecord(iteration, e.total, e.path, e.collision, step, moved)
        return PlanState(iteration, path.copy(), rec, done=bool(stop), stop_reason=stop)

    first = state(0, 0.0, 0, "converged" if len(path) < 3 else "")
    yield first
    if len(path) < 3:
        return  # no free node: the straight line is the path
    tol = TIE_TOLERANCE * max(1.0, abs(first.record.total))
    for iteration in range(1, s.max_iterations + 1):
        if cancel is not None and cancel():
            yield state(iteration - 1, 0.0, 0, "cancelled")
            return
        step = field.step if s.step_mode == "fixed" else max(field.max_G(path), s.min_G) * field.l0
        moved = 0
        for i in range(1, len(path) - 1):
            best_energy = field.total(path)
            best_point = None
            for j in range(4):
                dx, dy = round(math.cos(j * math.pi / 2)), round(math.sin(j * math.pi / 2))
                x, y = path[i, 0] + step * dx, path[i, 1] + step * dy
                if not (b.xmin <= x <= b.xmax and b.ymin <= y <= b.ymax):
                    continue
                candidate = path.copy()
                candidate[i] = (x, y)
                energy = field.total(candidate)
                if energy < best_energy - tol:
                    best_energy, best_point = energy, (x, y)
            if best_point is not None:
                path[i] = best_point
                moved += 1
        stop = "converged" if moved == 0 else ("max_iterations" if iteration == s.max_iterations else "")
        yield state(iteration, step, moved, stop)
        if stop:
            return


def reference_plan(scenario: Scenario, settings: PlannerSettings | None = None) -> PlanResult:
    t0 = time.perf_counter()
    field = EnergyField(scenario, settings)
    return collect(field, reference_iterate(field), t0, "reference")
