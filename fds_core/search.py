"""The four-direction search (FDS), the default planner.

One iteration is one sweep over the free nodes (start and goal stay fixed).
For a node ``p_i`` the four candidates of eq. (6) are ``p_i + l·(cos jπ/2,
sin jπ/2)``, ``j = 0..3`` — eq. (6) prints the step as ``1``; it is the step
``l`` — each linked to ``p_{i-1}`` and ``p_{i+1}``.  The candidate of lowest
energy replaces the node only if it lowers the total energy and stays inside
the bounds.  The step is either fixed (``λ``) or variable,
``l̂ = max(G)·l0``, recomputed at the start of every iteration.

Readings and additions (each an option of :class:`PlannerSettings`):

* **order** — the paper moves node ``i`` against its neighbours, one after
  another (``"sequential"``, Gauss–Seidel).  ``"red-black"`` moves every odd
  node at once, then every even node: each node's energy depends only on its
  neighbours, so within a colour the moves are independent and this is the
  same sequential rule visiting the nodes in another order — in two array
  operations instead of ``N``.
* **stopping rule** — the paper does not give one.  An iteration that moves
  no node has converged at that step; with a fixed step that ends the run,
  as it would the paper's.  With the variable step the paper's method can
  stall (``l̂`` too large for any move to lower the energy);
  ``adaptive_step`` then halves the step's multiplier and goes on, and stops
  once ``l̂`` falls below ``S·1e-5``.  Any run also stops once ten
  iterations together lowered the energy by less than ``tolerance`` (a
  fraction of it; 0 in the literal reading), and ``max_iterations`` caps it.
* **symmetry** — on the paper's own scene the straight path runs through the
  circle's centre: moves to either side are tied, and a node can sit on a
  balanced energy for ever.  ``symmetry_break`` starts from the straight line
  bent by a half-sine of amplitude ``BUMP_FRACTION·|goal − start|`` (5 %) to whichever side
  has the lower energy (left of start→goal on an exact tie), so every node
  leaves the same way.
* A decrease smaller than ``1e-12·max(1, E₀)`` counts as none, so decisions
  do not hang on rounding.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Generator, Iterator

import numpy as np

from . import batches, budget, engines
from .energy import EnergyField
from .engines import Engine
from .geometry import Array
from .kernel.field import keep_masks
from .kernel.layout import STALL_WINDOW, node_box
from .maproute import field_seeds
from .records import IterationRecord
from .records import record as _record
from .result import PlanResult, PlanState, collect
from .roadmap import Seed, resample
from .scenario import PlannerSettings, Scenario
from .timing import Timing

#: The four directions of eq. (6): j = 0, 1, 2, 3 -> +x, +y, -x, -y.
DIRECTIONS = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
MIN_STEP_FRACTION = 1e-5
BUMP_FRACTION = 0.05
TIE_TOLERANCE = 1e-12
#: The multilevel search's coarsest level has at most about this many nodes.
COARSEST = 9
#: Each coarser level has about this many times fewer segments.
LEVEL_RATIO = 2
#: At most this fraction of a level's segment length is its step.
STEP_PER_SEGMENT = 0.25


def straight_path(start: Array, goal: Array, nodes: int) -> Array:
    """The initial path: the straight line from start to goal in ``nodes - 1`` equal segments."""
    a, b = np.asarray(start, dtype=np.float64), np.asarray(goal, dtype=np.float64)
    t = np.linspace(0.0, 1.0, nodes)[:, None]
    # Rounding may step an ulp outside the segment's box (off the map, along its edge): clip back in.
    path = np.clip((1 - t) * a + t * b, np.minimum(a, b), np.maximum(a, b))
    path[0], path[-1] = a, b
    return path


def initial_path(field: EnergyField, nodes: int) -> Array:
    """The straight line, bent a hair to its cheaper side when ``symmetry_break`` is on."""
    return _initial(field, nodes)[0]


def _initial(field: EnergyField, nodes: int) -> tuple[Array, IterationRecord]:
    """:func:`initial_path` and its record (iteration 0), each path measured once."""
    sc = field.scenario
    path = straight_path(np.array(sc.start), np.array(sc.goal), nodes)
    if not field.settings.symmetry_break or nodes < 3 or field.shapes.count == 0:
        return path, _record(field, path, 0, 0.0, 0)
    if field.settings.support is not None:
        straight = _record(field, path, 0, 0.0, 0)
        if straight.collision == 0.0:
            return path, straight  # no obstacle's energy reaches the straight line: nothing to break
    amp = BUMP_FRACTION * float(np.linalg.norm(path[-1] - path[0]))
    d = path[-1] - path[0]
    norm = float(np.linalg.norm(d))
    if norm == 0:
        left = right = _clip(field, path)
    else:
        # A half-sine of amplitude amp to the left of start→goal; its mirror, -bump, to the right.
        bump = amp * np.sin(np.pi * np.linspace(0.0, 1.0, len(path)))[:, None] * (np.array([-d[1], d[0]]) / norm)
        bump[0] = bump[-1] = 0.0  # sin(π) is 1e-16, not 0: the ends stay exactly put
        left, right = _clip(field, path + bump), _clip(field, path - bump)
    r_left, r_right = _record(field, left, 0, 0.0, 0), _record(field, right, 0, 0.0, 0)
    tol = TIE_TOLERANCE * max(1.0, abs(r_left.total))
    return (right, r_right) if r_right.total < r_left.total - tol else (left, r_left)


def _clip(field: EnergyField, path: Array) -> Array:
    b = field.bounds
    out = path.copy()
    out[1:-1, 0] = np.clip(out[1:-1, 0], b.xmin, b.xmax)
    out[1:-1, 1] = np.clip(out[1:-1, 1], b.ymin, b.ymax)
    return out


def _total(field: EnergyField, path: Array) -> float:
    """The path's total energy, by the field's engine (the same value, to rounding)."""
    if field.engine == "numba":
        from .kernel import runner  # numba's compiled kernel: only a process that plans on it

        return runner.energies(field, path)[2]
    return field.total(path)


def iterate(
    field: EnergyField,
    path: Array | None = None,
    cancel: Callable[[], bool] | None = None,
    interrupt: Callable[[], bool] | None = None,
) -> Iterator[PlanState]:
    """Run FDS, yielding the state after the initial path and after every iteration.

    ``path`` warm-starts the search (its ends are the start and goal); by
    default it is :func:`initial_path`.  ``cancel`` is asked before every
    iteration; when it answers true the run ends with ``stop_reason ==
    "cancelled"``.  The last state yielded has ``done`` set and holds the
    best path found.

    An iteration under way stops within a chunk of its work (tens of ms,
    on either engine) once ``interrupt`` (asked from any thread, often;
    it must not block) answers true or the run has spent
    ``PlannerSettings.time_budget`` CPU seconds: it is undone, then
    ``cancel`` is asked (it may block, as a paused visualiser's does, and
    the iteration runs again after it) and the budget checked
    (``stop_reason == "time_budget"``, with the last whole iteration's
    path).

    With ``multilevel`` the search runs on coarser copies of the path first
    (:func:`level_counts`; each level's moves carried to the full path by
    interpolation), then on the path itself.  If that ends on a path that
    enters an obstacle (exact geometry) and ``global_stage`` is on, each of
    a roadmap's collision-free paths (:mod:`fds_core.roadmap`, one per
    distinct route) seeds the search again (:func:`_shape_seeds`); the run ends on
    the best path found: collision-free first, then lowest energy.  Every
    energy recorded is the full path's, at its ``N``.
    """
    s = field.settings
    if path is None:
        start_path, first = _initial(field, s.nodes)
    else:
        start_path = np.array(path, dtype=np.float64)
        first = _record(field, start_path, 0, 0.0, 0)
    if len(start_path) < 3:
        yield PlanState(0, start_path, first, done=True, stop_reason="converged")
        return
    yield PlanState(0, start_path.copy(), first)
    run = _Descent(field, cancel, TIE_TOLERANCE * max(1.0, abs(first.total)), interrupt)
    current = start_path.copy()
    reason = "converged" if _straight_to_roadmap(field, current, path) else (yield from run.levels(current))
    best = (current, run.last_record or first, field.clearance(current))
    note = ""
    if reason == "blocked":
        reason = "converged"
    if reason == "converged" and best[2] <= 0 and s.global_stage:
        ends = (current[0], current[-1])
        seeds = field_seeds(field, *ends)
        if seeds[0].path is None:
            reason, note = "no_path", seeds[0].reason
        else:
            reason, shaped = yield from _shape_seeds(run, seeds, len(current))
            if shaped is not None and _better(shaped, best):
                best = shaped
    if best[2] <= 0 and reason == "converged":
        reason = "in_collision"
    yield PlanState(run.iteration, best[0].copy(), best[1], done=True, stop_reason=reason, clearance=best[2], note=note)


def _straight_to_roadmap(field: EnergyField, initial: Array, given: Array | None) -> bool:
    """Whether the run skips the direct pass for the global stage: on a map, from its own initial path (no
    warm start), when that crosses a blocked cell.  From a straight line through a map's walls the direct
    pass ends at the route level still in collision, or on a path the global stage's seeds equal: measured
    on ``fds bench --maps``'s 32², 64² and 384² maps, skipping it left every length within 0.4 % (the median
    and the worst unchanged) and halved the median time on 32² and 64² (docs/performance.md)."""
    if given is not None or not field.settings.global_stage or field.scenario.map is None:
        return False
    return field.clearance(initial) <= 0


def level_counts(n: int) -> list[int]:
    """The node counts of the multilevel search, coarsest first, ending at ``n``: segments halved down to
    at most ``2·(COARSEST − 1)``."""
    counts = [n]
    seg = n - 1
    while seg > 2 * (COARSEST - 1):
        seg = (seg + LEVEL_RATIO - 1) // LEVEL_RATIO
        counts.append(seg + 1)
    return counts[::-1]


def sample_path(path: Array, n: int) -> Array:
    """The path at ``n`` evenly spaced values of its node index (its ends kept): a coarser copy of it."""
    t = np.linspace(0.0, len(path) - 1, n)
    idx = np.arange(len(path))
    out = np.stack([np.interp(t, idx, path[:, 0]), np.interp(t, idx, path[:, 1])], axis=1)
    out[0], out[-1] = path[0], path[-1]
    return out


class _Prolongation:
    """Carries a coarse copy's moves to the full path: ``fine + W·(coarse − base)``, with ``W`` (n, m) the
    linear interpolation over the node index, the result clipped into the bounds.  ``W`` has two entries
    per row, so it is applied as the weights ``1 − w``, ``w`` on the coarse nodes ``i0``, ``i0 + 1``."""

    def __init__(self, field: EnergyField, fine: Array, base: Array) -> None:
        n, m = len(fine), len(base)
        t = np.linspace(0.0, m - 1, n)
        self.i0 = np.minimum(np.floor(t).astype(np.int64), m - 2)
        self.i1 = self.i0 + 1
        w = (t - self.i0)[:, None]
        self.w0, self.w1 = 1.0 - w, w
        self.fine, self.base = fine, base
        b = field.bounds
        self.lo, self.hi = np.array([b.xmin, b.ymin]), np.array([b.xmax, b.ymax])

    def __call__(self, coarse: Array) -> Array:
        return self.many(coarse[None])[0]

    def many(self, coarse: Array) -> Array:
        """(k, m, 2) coarse paths -> (k, n, 2) full paths."""
        d = coarse - self.base[None]
        out = self.fine[None] + self.w0 * d[:, self.i0] + self.w1 * d[:, self.i1]
        inner = out[:, 1:-1]
        np.minimum(np.maximum(inner, self.lo, out=inner), self.hi, out=inner)
        out[:, 0], out[:, -1] = self.fine[0], self.fine[-1]
        return out


#: The global stage compares its seeds' routes at the last level of fewer than ``ROUTE_NODES`` nodes (40 is
#: the paper's node count), and the direct pass ends there if its route is settled in collision.
ROUTE_NODES = 40

#: A seed with more vertices than the path has nodes is shaped at one node per vertex (:func:`_route_nodes`),
#: at most this many.
MAX_ROUTE_NODES = 2000

Candidate = tuple[Array, IterationRecord, float]  # a path, its full record, its exact clearance


def _better(a: Candidate, b: Candidate) -> bool:
    """Collision-free first, then lower energy."""
    safe_a = a[2] > 0
    safe_b = b[2] > 0
    if safe_a != safe_b:
        return safe_a
    return a[1].total < b[1].total


def _shape_seeds(run: _Descent, seeds: list[Seed], n: int) -> Generator[PlanState, None, tuple[str, Candidate | None]]:
    """The global stage's FDS: every seed shaped at the route level, then the best route through the rest.

    The routes are compared at the route level (:meth:`_Descent.route_level`), collision-free first,
    then by that level's energy: which way round a cluster the path goes is settled where the paper's
    node counts settle it, whatever N is.  (At the full path's N the energy's balance tilts toward
    clearance as N grows, since its collision term sums over segments while its path term falls as
    ``1/(N − 1)``: at 320 nodes a detour 11 % longer would win.)  Returns why the last pass stopped and
    the shaped path (or its seed, should FDS have left it in collision).
    """
    n = _route_nodes(run, seeds, n)
    field = run.field
    counts = level_counts(n) if field.settings.multilevel else [n]
    # The route level, or the first level with as many nodes as the longest seed has vertices: a seed's
    # coarse copy there keeps every vertex (resample), so it cannot cut a corner through a thin wall.
    level = run.route_level(n)
    while level < len(counts) - 1 and counts[level] < max(len(sd.path) for sd in seeds if sd.path is not None):
        level += 1
    routes: list[tuple[Candidate, float, Candidate]] = []
    reason = "converged"
    for seed in seeds:
        assert seed.path is not None
        seeded = _clip(field, resample(seed.path, n))
        run.iteration += 1
        rec = _record(field, seeded, run.iteration, 0.0, n - 2)
        yield PlanState(run.iteration, seeded.copy(), rec)
        start: Candidate = (seeded.copy(), rec, field.clearance(seeded))
        base = _clip(field, resample(seed.path, counts[level])) if counts[level] < n else None
        reason = yield from run.levels(seeded, direct=False, first=level, last=level, base=base)
        shaped_rec = run.last_record or rec
        if base is not None:  # the full path is the level's polyline itself (resample keeps its vertices)
            seeded[:] = _clip(field, resample(run.level_path, n))
            shaped_rec = _record(field, seeded, run.iteration, shaped_rec.step, shaped_rec.moved)
        routes.append(((seeded, shaped_rec, field.clearance(seeded)), run.level_total, start))
        if reason != "converged":
            break
    shaped, _, start = min(routes, key=lambda r: (r[0][2] <= 0, r[1]))
    if reason == "converged":
        before = run.iteration
        reason = yield from run.levels(shaped[0], direct=False, first=level + 1)
        if run.iteration > before and run.last_record is not None:
            shaped = (shaped[0], run.last_record, field.clearance(shaped[0]))
    return reason, shaped if _better(shaped, start) or shaped[2] > 0 else start


def _route_nodes(run: _Descent, seeds: list[Seed], n: int) -> int:
    """The node count the seeds are shaped at: ``n``, or, when a seed has more vertices than that (a route
    through a maze turns more often than the path has nodes), its vertices' count, so
    that :func:`~fds_core.roadmap.resample` keeps every corner (evenly spaced nodes would cut them through the
    walls).  The run's field then becomes the same energy at that count, each segment sampled as densely
    along the route as the straight line's were (:meth:`EnergyField.for_nodes`)."""
    vertices = max(len(sd.path) for sd in seeds if sd.path is not None)
    if vertices <= n:
        return n
    field = run.field
    m = min(vertices, MAX_ROUTE_NODES)
    route = max(float(np.linalg.norm(np.diff(sd.path, axis=0), axis=1).sum()) for sd in seeds if sd.path is not None)
    straight = float(np.linalg.norm(seeds[0].path[-1] - seeds[0].path[0])) if seeds[0].path is not None else 0.0
    stretch = route / straight if straight > 0 else 1.0
    samples = int(np.clip(math.ceil(field.samples * stretch * (n - 1) / (m - 1)), 1, 256))
    run.field = field.for_nodes(m, samples)
    run._level_fields = {}
    return m


class _Descent:
    """The FDS iterations proper, over the levels of one pass; counts iterations across passes."""

    def __init__(
        self,
        field: EnergyField,
        cancel: Callable[[], bool] | None,
        tol: float,
        interrupt: Callable[[], bool] | None = None,
    ) -> None:
        self.field = field
        self.cancel = cancel
        self.interrupt = interrupt
        self.time_budget = field.settings.time_budget
        self.cpu = budget.cpu_clock()  # the planning thread's CPU seconds (the budget's clock)
        self.cpu_start = self.cpu()
        #: Whether anything can stop an iteration under way (a budget, a cancel or an interrupt).
        self.watched = self.time_budget is not None or self.interrupt is not None
        self.tol = tol
        self.iteration = 0
        b = field.bounds
        self.lo = np.array([b.xmin, b.ymin])
        self.hi = np.array([b.xmax, b.ymax])
        self.min_step = MIN_STEP_FRACTION * b.size
        self.last_record: IterationRecord | None = None
        self.level_path: Array = np.empty((0, 2))  # the last level's own path (its nodes; see :meth:`levels`)
        self._level: tuple[EnergyField, float | None] = (field, math.inf)  # its field, and energy once known
        self._level_fields: dict[int, EnergyField] = {}
        self.last_fine: tuple[Array, Array] | None = None  # see fds_core.batches.descend

    def level_field(self, n: int) -> EnergyField:
        """The field a level of ``n`` nodes searches: the same energy, each segment sampled as finely."""
        f = self.field
        if n == f.settings.nodes and f.settings.segment_samples is None:
            return f
        if n not in self._level_fields:
            s = f.settings
            samples = s.segment_samples
            if samples is not None:
                samples = int(min(np.ceil(samples * (s.nodes - 1) / max(n - 1, 1)), 256))
            self._level_fields[n] = f.for_nodes(n, samples)
        return self._level_fields[n]

    @property
    def level_total(self) -> float:
        """The last level's energy of its own path (:attr:`level_path`), measured when first asked."""
        field, total = self._level
        if total is None:
            total = _total(field, self.level_path)
            self._level = (field, total)
        return total

    def route_level(self, n: int) -> int:
        """The index, in :func:`level_counts`, of the last level of fewer than ``ROUTE_NODES`` nodes (the
        path itself when it has fewer)."""
        if not self.field.settings.multilevel:
            return 0
        counts = level_counts(n)
        return max(0, sum(1 for m in counts if m < ROUTE_NODES) - 1)

    def levels(
        self, path: Array, direct: bool = True, first: int = 0, last: int | None = None, base: Array | None = None
    ) -> Generator[PlanState, None, str]:
        """Move ``path`` in place through the levels ``first`` to ``last`` (default: every level, see
        :func:`iterate`); return why it stopped.  :attr:`level_total` is then the last level's energy of
        its own path, and :attr:`level_path` that path.  ``base`` is the coarse copy the level ``first``
        starts from (default: the path sampled at that level's node count, :func:`sample_path`).

        On the ``direct`` pass (from the initial or a warm-start path), two early endings:

        * a first coarsest iteration that moves nothing ends the pass at once (a warm start that is
          already settled: a quiet dynamic step);
        * with ``global_stage`` on, a pass whose route is settled in collision ends with ``"blocked"``:
          after the route level (:meth:`route_level`), if the full path still enters an obstacle.  Finer
          levels would only push the path out node by node (at 1600 nodes they do, into a fold 1.2
          times the length); the roadmap's routes serve better.

        Other passes (a roadmap's seeds, from :func:`_shape_seeds`) have neither: a seed is not settled,
        and it is in collision only if FDS put it there."""
        n = len(path)
        counts = level_counts(n) if self.field.settings.multilevel else [n]
        route = self.route_level(n)
        reason = "converged"
        for level, m in enumerate(counts):
            if level < first:
                continue
            if last is not None and level > last:
                break
            if m == n:
                reason = yield from self.descend(self.field, path, None)
                self.level_path = path
                self._level = (self.field, self.last_record.total if self.last_record else None)
                return reason
            coarse = base.copy() if base is not None and level == first else sample_path(path, m)
            view = _Prolongation(self.field, path.copy(), coarse.copy())
            start = self.iteration
            coarse_field = self.level_field(m)
            reason = yield from self.descend(coarse_field, coarse, view)
            done = self.last_fine
            path[:] = done[1] if done is not None and np.array_equal(done[0], coarse) else view(coarse)
            self.level_path, self._level = coarse, (coarse_field, None)
            if reason != "converged":
                return reason
            if not direct:
                continue
            settled = self.iteration == start + 1 and self.last_record is not None and self.last_record.moved == 0
            if level == 0 and settled:
                return reason  # the run's first iteration moved nothing: it ends at once
            blocked = level == route and self.field.settings.global_stage
            if blocked and self.field.clearance(path) <= 0:
                return "blocked"
        return reason

    def max_step(self, path: Array) -> float:
        """The largest step at a level: its segments' length on the straight line (``inf`` for a single
        level), so that no node of a finely split path jumps past its neighbours."""
        if not self.field.settings.multilevel:
            return math.inf
        return STEP_PER_SEGMENT * float(np.linalg.norm(path[-1] - path[0])) / max(len(path) - 1, 1) or math.inf

    def _iteration(
        self,
        level: EnergyField,
        path: Array,
        view: _Prolongation | None,
        groups: list[np.ndarray],
        halvings: int,
        max_step: float,
    ) -> tuple[PlanState, float, int, float]:
        """One numpy iteration on ``path`` in place: its state (the full path's record), the level's total,
        the nodes moved and the step."""
        s = self.field.settings
        step = variable_step(level, path, halvings) if s.step_mode == "variable" else level.step
        step = min(step, max_step)
        moved = 0
        if step > 0:
            for idx in groups:
                moved += _move_group(level, path, idx, step, self.lo, self.hi, self.tol)
        full = path.copy() if view is None else view(path)
        rec = _record(self.field, full, self.iteration + 1, step, moved)
        total = rec.total if view is None else level.total(path)
        return PlanState(self.iteration + 1, full, rec), total, moved, step

    def over_budget(self) -> bool:
        """Whether the run has spent its CPU time budget (``PlannerSettings.time_budget``)."""
        return self.time_budget is not None and self.cpu() - self.cpu_start > self.time_budget

    def stop_now(self) -> bool:
        """Whether an iteration under way should stop (never blocks): over budget, or ``interrupt`` says so."""
        return self.over_budget() or (self.interrupt is not None and bool(self.interrupt()))

    def descend(self, level: EnergyField, path: Array, view: _Prolongation | None) -> Generator[PlanState, None, str]:
        """Move ``path`` in place, yielding after every iteration; return why it stopped.

        ``level`` is the level's field; ``view`` maps the level's path to the full path (``None``: it is
        the full path), whose energies the records hold.
        """
        if self.field.engine == "numba":
            return (yield from batches.descend(self, level, path, view))
        s = self.field.settings
        groups = _groups(len(path), s.order)
        max_step = self.max_step(path)
        halvings = 0
        totals = [level.total(path)]
        while True:
            if self.cancel is not None and self.cancel():
                return "cancelled"
            if self.over_budget():
                return "time_budget"
            if self.iteration >= s.max_iterations:
                return "max_iterations"
            before = path.copy()
            try:  # stopped between two chunks (cancel, Pause, the time budget): undone, then asked above
                with budget.interruptible(self.stop_now if self.watched else None):
                    state, total, moved, step = self._iteration(level, path, view, groups, halvings, max_step)
            except budget.Interrupted:
                path[:] = before
                continue
            self.iteration, self.last_record = state.iteration, state.record
            yield state
            totals.append(total)
            if moved == 0:
                if s.step_mode == "variable" and s.adaptive_step and step >= self.min_step:
                    halvings += 1
                else:
                    return "converged"
            if s.tolerance > 0 and len(totals) > STALL_WINDOW:
                if totals[-STALL_WINDOW - 1] - totals[-1] < s.tolerance * abs(totals[-1]):
                    return "converged"


def variable_step(field: EnergyField, path: Array, halvings: int = 0) -> float:
    """The paper's variable step ``l̂ = max(G)·l0`` (halved ``halvings`` times), ``max(G)`` at least
    ``min_G`` so that a path no obstacle's energy reaches still moves."""
    return max(field.max_G(path), field.settings.min_G) * field.l0 * 0.5**halvings


def _groups(n: int, order: str) -> list[np.ndarray]:
    free = np.arange(1, n - 1)
    if order == "red-black":
        return [g for g in (free[0::2], free[1::2]) if len(g)]
    return [free[i : i + 1] for i in range(len(free))]


def _move_group(field: EnergyField, path: Array, idx: np.ndarray, step: float, lo: Array, hi: Array, tol: float) -> int:
    """Try the four moves on nodes ``idx`` (no two adjacent) at once; apply those that lower the energy.

    In chunks of nodes whose per-node arrays (the cutoff's edge states) stay within :mod:`fds_core.budget`'s
    bound: each node's move depends on its neighbours alone, none of them in ``idx``, so chunks change nothing.
    """
    size = budget.rows(2 * field.point_bytes)
    if len(idx) <= size:
        return _move_chunk(field, path, idx, step, lo, hi, tol)
    return sum(_move_chunk(field, path, idx[part], step, lo, hi, tol) for part in budget.chunks(len(idx), size))


def _move_chunk(field: EnergyField, path: Array, idx: np.ndarray, step: float, lo: Array, hi: Array, tol: float) -> int:
    """:func:`_move_group` on one chunk of its nodes."""
    cur = path[idx]  # (g, 2)
    cand = cur[:, None, :] + step * DIRECTIONS[None]  # (g, 4, 2)
    allq = np.concatenate([cur[:, None, :], cand], axis=1)  # (g, 5, 2)
    prev = path[idx - 1][:, None, :]
    nxt = path[idx + 1][:, None, :]
    keep = edge_state = None
    if field.settings.cutoff is not None and field.shapes.count:
        a, b = path[idx - 1], path[idx + 1]
        box = node_box(a[:, 0], a[:, 1], b[:, 0], b[:, 1], cand[:, 2, 0], cand[:, 3, 1], cand[:, 0, 0], cand[:, 1, 1])
        k, es = keep_masks(field, *box)
        keep, edge_state = k[:, None, :], es[:, None]
    nodes = idx[:, None] if field.timing is not None else None  # a timing's: each candidate's time its node's
    e = field.local_energy(allq, prev, nxt, len(path), keep, edge_state, nodes)  # (g, 5)
    inside = np.all((cand >= lo) & (cand <= hi), axis=-1)
    e_c = np.where(inside, e[:, 1:], np.inf)
    # Each direction in turn must beat the best so far by ``tol`` (as the paper's loop and the kernel).
    best = e[:, 0].copy()
    j = np.full(len(idx), -1)
    for d in range(4):
        better = e_c[:, d] < best - tol
        best = np.where(better, e_c[:, d], best)
        j = np.where(better, d, j)
    accept = j >= 0
    if accept.any():
        path[idx[accept]] = cand[accept, j[accept]]
    return int(accept.sum())


def plan(
    scenario: Scenario,
    settings: PlannerSettings | None = None,
    path: Array | None = None,
    cancel: Callable[[], bool] | None = None,
    on_iteration: Callable[[PlanState], None] | None = None,
    engine: Engine | None = None,
    timing: Timing | None = None,
) -> PlanResult:
    """Plan a path for ``scenario`` with the default FDS planner; ``elapsed_ms`` counts planning only.

    ``engine``: ``"numba"`` or ``"numpy"`` (the same decisions); ``None``, the process's default.  ``timing``:
    the moving obstacles seen where they will be along the path (:mod:`fds_core.timing`)."""
    engine = engines.resolve(engine)  # a first plan may load the kernel here, before the clock starts
    t0 = time.perf_counter()
    field = EnergyField(scenario, settings, engine, timing)
    return collect(field, iterate(field, path, cancel), t0, "fds", on_iteration)
