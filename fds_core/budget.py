"""What one evaluation may take: memory (temporaries of at most :data:`CHUNK_BYTES`), and a way to stop it.

Memory.  The energy of ``n`` points over ``P`` polygons of ``K`` edges is an ``(n, P, K)`` array at some
step; on 500 polygons of 64 edges over the visualiser's 101 × 101 grid that is 2.4 GiB for each temporary.
Every evaluation in :mod:`fds_core.energy` (the surface, a plan's iterations, a figure) therefore runs in
chunks of points (:func:`rows`): no temporary exceeds :data:`CHUNK_BYTES`, whatever the scenario.

Stopping.  A long evaluation asks :func:`checkpoint` between its chunks; inside :func:`interruptible`
(per thread), that raises :class:`Interrupted` as soon as the predicate given says so.  The numpy planner
turns it into the end of the run (``cancelled``, ``time_budget``) or a retried iteration (Pause), and the
visualiser drops a surface a newer edit has made stale.  The compiled kernel cannot call Python; it reads a
flag between its chunks instead, which :func:`watch`'s thread sets from the same predicate.

Time.  :func:`cpu_clock` measures a thread's CPU seconds, which the planner's ``time_budget`` counts.
FDS's search keeps its own; :func:`held_to` holds any other planner's states to the same budget (gradient
descent, the literal loop: the Compare folder runs them beside FDS, on the same session's budget).
"""

from __future__ import annotations

import contextlib
import copy
import threading
import time
from collections.abc import Callable, Iterator
from typing import ClassVar, Protocol, TypeVar

import numpy as np

#: The largest temporary array an evaluation makes, in bytes (a few live at once: see :func:`rows`).
CHUNK_BYTES = 64 * 2**20
#: What each chunk's temporaries may hold together: a chunk's rows are sized so that one array of them is
#: a quarter of :data:`CHUNK_BYTES` (an evaluation keeps at most about four of them alive).
_PER_ARRAY = CHUNK_BYTES // 4


def rows(bytes_per_row: float, cap: int | None = None) -> int:
    """How many rows (points, segments, nodes) an evaluation takes at once when each row's widest temporary
    is ``bytes_per_row``: at least one, at most ``cap``."""
    n = max(1, int(_PER_ARRAY // max(bytes_per_row, 1.0)))
    return n if cap is None else min(n, max(cap, 1))


def chunks(total: int, size: int) -> Iterator[slice]:
    """``slice``s of ``size`` over ``range(total)``, asking :func:`checkpoint` before each."""
    for start in range(0, total, size):
        checkpoint()
        yield slice(start, min(start + size, total))


class Interrupted(Exception):
    """An evaluation was stopped between two chunks (see :func:`interruptible`)."""


_local = threading.local()


def checkpoint() -> None:
    """Raise :class:`Interrupted` if this thread's innermost :func:`interruptible` predicate says stop."""
    stop = getattr(_local, "stop", None)
    if stop is not None and stop():
        raise Interrupted


@contextlib.contextmanager
def interruptible(stop: Callable[[], bool] | None) -> Iterator[None]:
    """Within the block, this thread's evaluations stop at their next chunk once ``stop()`` is true
    (``None``: as outside the block)."""
    before = getattr(_local, "stop", None)
    _local.stop = stop if stop is not None else before
    try:
        yield
    finally:
        _local.stop = before


def cpu_clock() -> Callable[[], float]:
    """The calling thread's CPU seconds, as a function any thread may call (a watcher reads the planner's)."""
    try:
        clock = time.pthread_getcpuclockid(threading.get_ident())
    except (AttributeError, OSError):  # pragma: no cover - not POSIX: this thread's own clock
        return time.thread_time
    return lambda: time.clock_gettime(clock)


class State(Protocol):
    """What :func:`held_to` needs of a planner's state (:class:`fds_core.result.PlanState` has it)."""

    done: bool
    stop_reason: str


S = TypeVar("S", bound=State)

#: The stop reason of a run that spent its CPU time budget (FDS's, gradient descent's, OMPL's).
TIME_BUDGET = "time_budget"


def held_to(states: Iterator[S], seconds: float | None) -> Iterator[S]:
    """``states`` (a planner's run, consumed on this thread) held to ``seconds`` of this thread's CPU time.

    Once the run has spent them, the iteration under way stops at its next chunk (:func:`checkpoint`) and
    the last whole state is yielded again, ``done`` with ``stop_reason`` ``"time_budget"``; a run over budget
    between two states ends on the later.  The first state (the initial path) is never cut short: a run
    always has a path.  An outer :func:`interruptible` predicate still stops the run as before (its
    :class:`Interrupted` passes through).  ``None``: no limit."""
    if seconds is None:
        yield from states
        return
    cpu = cpu_clock()
    start = cpu()

    def over() -> bool:
        return cpu() - start > seconds

    def over_or(outer: Callable[[], bool] | None) -> Callable[[], bool]:
        return over if outer is None else lambda: over() or bool(outer())

    last: S | None = None
    while True:
        try:
            with interruptible(None if last is None else over_or(getattr(_local, "stop", None))):
                state = next(states)
        except StopIteration:
            return
        except Interrupted:
            if last is None or not over():
                raise
            yield _ended(last)
            return
        if not state.done and over():
            yield _ended(state)
            return
        last = state
        yield state
        if state.done:
            return


def _ended(state: S) -> S:
    out = copy.copy(state)
    out.done, out.stop_reason = True, TIME_BUDGET
    return out


#: How often the watcher thread asks each watched predicate.
POLL_SECONDS = 0.02


class _Watched:
    cond = threading.Condition()
    entries: ClassVar[dict[int, tuple[Callable[[], bool], np.ndarray]]] = {}
    thread: threading.Thread | None = None


def _poll() -> None:
    w = _Watched
    while True:
        with w.cond:
            while not w.entries:
                w.cond.wait()
            entries = list(w.entries.values())
        for stop, flag in entries:
            if flag[0] == 0 and stop():
                flag[0] = 1
        with w.cond:
            w.cond.wait(POLL_SECONDS)


@contextlib.contextmanager
def watch(stop: Callable[[], bool] | None, flag: np.ndarray) -> Iterator[None]:
    """Within the block, one thread of the process sets ``flag[0] = 1`` (a numpy array the compiled kernel
    reads between its chunks) whenever it is 0 and ``stop()`` is true, asking every :data:`POLL_SECONDS`
    (``stop`` must not block).  ``None``: nothing is watched."""
    if stop is None:
        yield
        return
    w = _Watched
    key = id(flag)
    with w.cond:
        if w.thread is None:
            w.thread = threading.Thread(target=_poll, name="fds-stop-watcher", daemon=True)
            w.thread.start()
        w.entries[key] = (stop, flag)
        w.cond.notify_all()
    try:
        yield
    finally:
        with w.cond:
            w.entries.pop(key, None)
