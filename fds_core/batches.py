"""The four-direction search's iterations on the compiled kernel: a batch at a time, each batch bounded in
time, each stoppable between the chunks of a sweep (:func:`descend`, for :mod:`fds_core.search`).

A batch is sized to take about :data:`BATCH_SECONDS` at the last pace the kernel showed, measured per unit
of work (an iteration's nodes × samples per segment × first-layer neurons, kept across levels and plans:
a process re-plans much the same scenes, and a heavy scene after a light one is not given the light one's
batch); the process's first batch is one iteration.  While a batch runs, :func:`fds_core.budget.watch`
(from the level's first batch that needs it, :func:`needs_watcher`) sets the kernel's stop flag once the
run's ``stop_now`` says so (a cancel, a newer edit, Pause, the CPU time budget): the kernel stops before
its next chunk of nodes, the batch is undone (path, stage and caches as they were before it), and the run
ends (``cancelled``, ``time_budget``) or, after a pause, the batch runs again.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Generator
from typing import Any

import numpy as np

from . import budget
from .energy import EnergyField
from .geometry import Array
from .result import IterationRecord, PlanState

#: The kernel runs iterations in batches that take about this long (doubling from one), at most MAX_BATCH.
BATCH_SECONDS = 0.004
FIRST_BATCH = 1
MAX_BATCH = 256


class _Pace:
    #: The kernel's last measured seconds per unit of work (any run, any thread: a hint for batches).
    value: float | None = None


def work(field: EnergyField, n: int) -> float:
    """One iteration's work on a path of ``n`` nodes: nodes × samples per segment × first-layer neurons."""
    sh = field.shapes
    return float(n * max(field.samples, 1) * max(len(sh.radii) + int(sh.edge_counts.sum()), 1))


def batch_size(iterations: float) -> int:
    return int(min(max(iterations, 1), MAX_BATCH))


def needs_watcher(run: Any, units: float) -> bool:
    """Whether a batch of ``units`` of work needs :func:`fds_core.budget.watch`'s thread to stop it partway.

    Not when nothing can stop the run (no time budget, no interrupt), nor when only its time budget can and
    the batch, at the last pace, takes under a quarter of the watcher's poll (:data:`budget.POLL_SECONDS`)
    and of the budget left: the check between batches then sees the budget spent as soon.  Waking the
    watcher for every level costs a plan more than its iterations on a busy machine (the thread takes the
    GIL while the kernel runs, and the planner waits for it back: ``paper-static`` 6.6 ms of wall time
    against 1.3 ms unwatched, at load 10).  An interrupt (the visualiser's) is always watched.
    """
    if not run.watched:
        return False
    if run.interrupt is not None or _Pace.value is None:
        return True
    left = run.time_budget - (run.cpu() - run.cpu_start)
    return bool(_Pace.value * units > min(budget.POLL_SECONDS, left) / 4)


def descend(run: Any, level: EnergyField, path: Array, view: Any) -> Generator[PlanState, None, str]:
    """``search._Descent.descend`` by the compiled kernel: the same iterations, computed a batch at a time.

    ``run`` is the descent (its field, tolerance, steps, iteration count, ``cancel``, ``stop_now``,
    ``over_budget``); ``view`` maps the level's path to the full path (``None``: it is the full path).  A
    batch runs ahead of what has been yielded; ``cancel`` is still asked before every iteration is yielded,
    and a cancelled run puts ``path`` back to the last iteration it yielded.
    """
    from .kernel import runner  # numba's compiled kernel: only a process that plans on it

    s = run.field.settings
    bounds = np.concatenate([run.lo, run.hi])
    units = work(level, len(path))
    batch = FIRST_BATCH if _Pace.value is None else batch_size(BATCH_SECONDS / (_Pace.value * units))
    run.last_fine = None
    ks = runner.State(level, path, bounds, run.tol, run.min_step, run.max_step(path))
    recorder: runner.Recorder | None = None
    asked = False  # cancel was asked, and said go on, for the batch about to run (after a stopped one)
    with contextlib.ExitStack() as watching:
        watched = False  # the watcher thread asks stop_now for this level (from its first batch that needs it)
        while True:
            left = s.max_iterations - run.iteration
            if left <= 0:
                if run.cancel is not None and run.cancel():
                    return "cancelled"
                return "max_iterations"
            if run.over_budget():
                return "time_budget"
            if not watched and needs_watcher(run, min(batch, left) * units):
                watching.enter_context(budget.watch(run.stop_now, ks.stage.stop))
                watched = True
            before, saved = path.copy(), ks.save()
            ks.stage.stop[0] = 0  # a stop asked for while nothing ran (after the last batch, or while paused)
            t0 = time.perf_counter()
            snaps, recs, converged = ks.run(path, min(batch, left))
            spent = time.perf_counter() - t0
            if ks.stage.stop[0] == 2:  # stopped partway: undo the batch, then end or (after a pause) redo it
                path[:] = before
                ks.restore(saved)
                if run.over_budget():
                    return "time_budget"
                if run.stop_now():  # still asked (not withdrawn meanwhile): cancel says whether to go on
                    if run.cancel is not None and run.cancel():
                        return "cancelled"
                    asked = True
                continue
            if view is not None and len(snaps):  # the full paths and their energies, the batch at once
                fines = view.many(snaps)
                if recorder is None:
                    recorder = runner.Recorder(run.field, view.fine)
                full = recorder.many(fines)
            for k, (total, path_e, coll, step, moved) in enumerate(recs.tolist()):
                if not (asked and k == 0) and run.cancel is not None and run.cancel():
                    path[:] = snaps[k - 1] if k else before
                    return "cancelled"
                run.iteration += 1
                if view is None:
                    rec = IterationRecord(run.iteration, total, path_e, coll, step, int(moved))
                    run.last_record = rec
                    yield PlanState(run.iteration, snaps[k], rec)
                else:
                    L, C, E = full[k, :3].tolist()
                    rec = run.last_record = IterationRecord(run.iteration, E, L, C, step, int(moved))
                    yield PlanState(run.iteration, fines[k], rec)
            asked = False
            if view is not None and len(snaps):
                run.last_fine = (snaps[-1], fines[-1])  # the level's path now, and the full path it gives
            if converged:
                return "converged"
            if len(snaps):  # the next batch: about BATCH_SECONDS at the pace just measured
                _Pace.value = max(spent, 1e-9) / (len(snaps) * units)
                batch = batch_size(BATCH_SECONDS / (_Pace.value * units))
