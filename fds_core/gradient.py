"""Gradient descent on the same energy: the approach of the paper's refs. [6, 7], for comparison.

Every free node moves at once along minus the energy's gradient with respect
to its own position, ``p_i <- p_i - α ∇_i E``.  The gradient is taken by
central differences of :meth:`EnergyField.local_energy` (a node's share of
the total, so the difference is that of the total), all nodes in one array
operation.  The step ``α`` adapts: it grows by 1.2 after an iteration that
lowered the energy and halves (the move undone) after one that did not.
It stops when ten iterations together gain less than ``tolerance``, when
``α`` becomes negligible, after ``max_iterations``, or once it has spent
``time_budget`` CPU seconds.  Nodes stay inside the
bounds.  Start, initial path and energy are those of the FDS planner, so the
two are compared on equal terms.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

import numpy as np

from . import budget
from .backend import Engine
from .energy import EnergyField
from .geometry import Array
from .records import IterationRecord, record
from .result import PlanResult, PlanState, collect
from .scenario import PlannerSettings, Scenario
from .search import STALL_WINDOW, initial_path

#: Central-difference spacing, as a fraction of the map's longer side.
H_FRACTION = 1e-6


def gradient(field: EnergyField, path: Array) -> Array:
    """d(total energy)/d(node position) for every free node: (n - 2, 2)."""
    h = H_FRACTION * field.bounds.size
    q = path[1:-1]
    prev, nxt = path[:-2], path[2:]
    offsets = np.array([[h, 0.0], [-h, 0.0], [0.0, h], [0.0, -h]])
    cand = q[:, None, :] + offsets[None]  # (m, 4, 2)
    e = field.local_energy(cand, prev[:, None, :], nxt[:, None, :], len(path))
    return np.stack([(e[:, 0] - e[:, 1]) / (2 * h), (e[:, 2] - e[:, 3]) / (2 * h)], axis=1)


def gradient_iterate(
    field: EnergyField, path: Array | None = None, cancel: Callable[[], bool] | None = None
) -> Iterator[PlanState]:
    """Gradient descent's run, a :class:`fds_core.planners.Planner`, held to ``time_budget`` CPU seconds as
    FDS is (:func:`fds_core.budget.held_to`: ``stop_reason`` ``"time_budget"``, the last whole iteration's path)."""
    return budget.held_to(_descend(field, path, cancel), field.settings.time_budget)


def _descend(field: EnergyField, path: Array | None, cancel: Callable[[], bool] | None) -> Iterator[PlanState]:
    s = field.settings
    path = np.array(initial_path(field, s.nodes) if path is None else path, dtype=np.float64)
    b = field.bounds
    lo, hi = np.array([b.xmin, b.ymin]), np.array([b.xmax, b.ymax])
    rec = record(field, path, 0, 0.0, 0)
    yield PlanState(0, path.copy(), rec, done=len(path) < 3, stop_reason="converged" if len(path) < 3 else "")
    if len(path) < 3:
        return
    energy = rec.total
    totals = [energy]
    alpha = field.step  # a length: the first move is about one FDS step
    min_alpha = 1e-9 * b.size
    tol = s.tolerance if s.tolerance > 0 else 1e-6
    for it in range(1, s.max_iterations + 1):
        if cancel is not None and cancel():
            yield PlanState(
                it - 1, path.copy(), record(field, path, it - 1, 0.0, 0), done=True, stop_reason="cancelled"
            )
            return
        g = gradient(field, path)
        norm = float(np.abs(g).max())
        moved = 0
        step = 0.0
        if norm > 0:
            trial = path.copy()
            trial[1:-1] = np.clip(path[1:-1] - (alpha / norm) * g, lo, hi)
            e_trial = field.total(trial)
            if e_trial < energy:
                step = alpha
                moved = int(np.any(trial != path, axis=1).sum())
                path, energy = trial, e_trial
                alpha *= 1.2
            else:
                alpha *= 0.5
        rec = record(field, path, it, step, moved)
        totals.append(rec.total)
        stop = ""
        if norm == 0 or alpha < min_alpha:
            stop = "converged"
        elif len(totals) > STALL_WINDOW and totals[-STALL_WINDOW - 1] - totals[-1] < tol * abs(totals[-1]):
            stop = "converged"
        elif it == s.max_iterations:
            stop = "max_iterations"
        yield PlanState(it, path.copy(), rec, done=bool(stop), stop_reason=stop)
        if stop:
            return


def gradient_plan(
    scenario: Scenario, settings: PlannerSettings | None = None, engine: Engine | None = None
) -> PlanResult:
    t0 = time.perf_counter()
    field = EnergyField(scenario, settings, engine)
    return collect(field, gradient_iterate(field), t0, "gradient")


__all__ = ["IterationRecord", "gradient", "gradient_iterate", "gradient_plan"]
