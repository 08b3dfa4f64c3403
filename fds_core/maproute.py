"""The global stage on a map: the map's own cells as the roadmap's grid.

:mod:`fds_core.roadmap` lays a grid of its own over any obstacles (96, then 256 cells along the longer side)
and calls a cell free when its centre keeps ``0.75`` of a cell from every obstacle.  On an occupancy map that
grid neither matches the map's cells nor passes a corridor one cell wide (its centre keeps half a cell), and on a
large map its cells are several map cells wide, so a door of two cells is shut.  A map brings its own grid,
exact for its obstacles, so on a map the roadmap is that grid (:func:`map_seeds`):

1. for each margin ``m`` (``T``, ``T/2`` and ``0``, beyond the robot radius ``r``), a map cell is free when its
   centre lies at least ``r + m`` from every occupied cell's square (:func:`~fds_core.maps.clearance_blocked`),
   its square lies inside the bounds, and it keeps ``r + m`` plus half its diagonal from the scenario's own
   obstacles (a map may have moving circles beside it);
2. the start and the goal are joined to the nearest free cell (of the 5 × 5 round their own) they see by a
   segment whose exact clearance exceeds ``r``;
3. the octile A* of the maps bench (:func:`fds_core.maps.octile_search`: 8-connected, no corner cut): every
   move between free centres then keeps the disc ``r + m`` clear of the map's cells;
4. string pulling with exact segments (:func:`fds_core.roadmap._pull`), each distinct route a seed;
5. the narrowest margin's route pulled tight through its turns (:func:`fds_core.roadmap.tighten`), every
   segment still clear by what the pull kept (``r + m/2``, and a thousandth of a cell more).

Why 5: octile moves cut no corner, so in a corridor one cell wide the route keeps to the cells' centres, and
an any-angle path cuts across each turn's corner cell: on ``fds bench --maps``'s 32² maze RRTConnect's paths
were 0.86–0.91 × the octile optimum, the route 1.000 × (1.21 × the shortest known path).  FDS does not find
that shortcut from the centres: its shaping of a maze route puts a segment through a one-cell wall (the
energy of crossing a wall that thin is less than the length saved) and the plan falls back to the seed
itself.  Pulled tight, the maze's routes are 0.87–0.89 × the octile optimum.  Sliding the route's own
vertices (bisection toward the chord of their neighbours, with the exact tests the pull uses, batched) rather
than a search of its own: Theta* on the cells keeps its vertices at cell centres, which is where a one-cell
corridor's turn already is; a visibility graph over the occupied cells' corners is exact only at radius 0
(a disc's shortest path wraps arcs round them) and has a corner for every few cells of a large map.  Sliding
stays in the route A* chose, takes any radius and clearance, and costs a few dozen calls of the kernel's
tests (0.4–0.7 ms on a 32² random map's route, about 3 ms on the maze's 60 turns).  Only the narrowest margin's
route: it is the shortest, and each wider one would cost as much again for a seed FDS shapes anyway.

At margin 0 the free cells are the octile optimum's own: with no obstacles beside the map's, bounds that hold
the map, and radius 0, a pair it does not join has no path (the maps bench's ``connected``), and the stage says
so at once.  At a radius the cell centres are not the disc's whole room (a passage a hair wider than the
disc, aslant, may hold no centre it keeps clear), so the stage says ``no_path`` at once only when no disc can
join the pair (:func:`~fds_core.maps.disc_can_join`: every cell that could hold the disc, corners cut, leaves
them apart).  Otherwise, on a map alone (no obstacles of the scenario's own beside it: a moving one's
replans should not pay for this), it searches again over the map's cells split :data:`FINER` a side
(margin 0, the route pulled tight): on ``fds bench --maps``'s SLAM map at 0.3 m (6 cells) one pair the cell
centres cannot join has a passage 0.3048 m of room a side, aslant, which the generic grid had missed
(``no_path``).  Only a pair neither finds goes to the generic grid of :mod:`fds_core.roadmap`.  (Its
clearances over the SLAM map's 1,483 rectangles took 150 of a no_path pair's 160 ms of CPU; the pair no disc
joins takes 20 ms now, the aslant passage's 250, most of it the split map's distances and A*.)
"""

from __future__ import annotations

import math
import weakref
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

from .geometry import Array, Shapes, compile_shapes, segments_clear
from .maps import MAX_CELLS_PER_SIDE, OccupancyGrid, disc_can_join, octile_search
from .maps.rects import blocked_within, square_gaps
from .roadmap import TIGHT_SAFETY, Seed, _clearance, _pull, same_route, seed_paths, tighten
from .scenario import Bounds

if TYPE_CHECKING:
    from .energy import EnergyField

#: The cells round the start's (and the goal's) own tried for joining it to the grid: ``2·ATTACH + 1`` a side.
ATTACH = 2
_BOXES: weakref.WeakKeyDictionary[Shapes, tuple[Array, Array, Array, Array]] = weakref.WeakKeyDictionary()
#: Up to this many obstacles :func:`_near` keeps them all: a test of each costs less than copying a few out.
NEAR_ALL = 256
#: At a radius, a pair the map's cell centres cannot join is searched again over cells split this many a side,
#: while the split map keeps within :data:`FINER_CELLS` cells.
FINER = 3
FINER_CELLS = 1_500_000


class _Exact:
    """Exact segment tests against every obstacle, as :func:`fds_core.roadmap._pull` asks them."""

    def __init__(self, shapes: Shapes, compiled: ModuleType | None, radius: float) -> None:
        self.shapes = shapes
        self.radius = radius
        self.compiled = compiled
        self.exact = compiled.of(shapes) if compiled is not None else None

    def clears(self, a: Array, b: Array, need: float) -> np.ndarray:
        b = np.atleast_2d(np.asarray(b, dtype=np.float64))
        if self.compiled is not None and len(b) == 1:  # the pull's single segment: the kernel's test, no arrays
            known = math.nextafter(need, math.inf)  # as its segments_clear: the same answer
            d = self.compiled.segment_clearance_min(self.exact, float(a[0]), float(a[1]), b[0, 0], b[0, 1], need, known)
            return np.array([d > need])
        return self.pairs(np.repeat(np.asarray(a, dtype=np.float64)[None], len(b), axis=0), b, need)

    def pairs(self, a: Array, b: Array, need: float) -> np.ndarray:
        """Whether each segment ``a[s]``–``b[s]`` keeps a clearance above ``need`` (for :func:`tighten`)."""
        a, b = np.ascontiguousarray(a, dtype=np.float64), np.ascontiguousarray(b, dtype=np.float64)
        if self.compiled is not None:
            return np.asarray(self.compiled.segments_clear(self.exact, a, b, need))
        ends = np.concatenate([a, b])
        pad = need + 1e-9 * (1.0 + float(np.abs(ends).max()) + need)
        return segments_clear(_near(self.shapes, ends.min(axis=0) - pad, ends.max(axis=0) + pad), a, b, need)


def _near(shapes: Shapes, lo: Array, hi: Array) -> Shapes:
    """The obstacles whose bounding box meets the box ``lo``–``hi``: a segment inside that box keeps from the
    others at least its distance to the box's outside, so tests of such segments against a ``need`` up to the
    box's margin give the same answers on these alone (and a map's thousands of cells are not each visited)."""
    if shapes.count <= NEAR_ALL:  # the same Shapes, whose exact copy the field has made already
        return shapes
    boxes = _BOXES.get(shapes)
    if boxes is None:  # once per obstacles
        c = (shapes.centers - shapes.radii[:, None], shapes.centers + shapes.radii[:, None])
        boxes = _BOXES[shapes] = (*c, shapes.vertices.min(axis=1), shapes.vertices.max(axis=1))
    c_lo, c_hi, p_lo, p_hi = boxes
    keep_c = np.all((c_hi >= lo) & (c_lo <= hi), axis=1)
    keep_p = np.all((p_hi >= lo) & (p_lo <= hi), axis=1)
    return shapes.take(keep_c, keep_p)


def _tests(shapes: Shapes, points: Array, reach: float, compiled: ModuleType | None, radius: float) -> _Exact:
    """Exact tests of segments among ``points`` with a ``need`` below ``reach``, on the obstacles near them."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    return _Exact(_near(shapes, pts.min(axis=0) - reach, pts.max(axis=0) + reach), compiled, radius)


class _MapCells:
    """The map's cell centres and what blocks them, beside the map's own occupied cells."""

    def __init__(self, grid: OccupancyGrid, bounds: Bounds, extra: Shapes | None, reach: float) -> None:
        self.grid = grid
        h, w, res = grid.height, grid.width, grid.resolution
        ox, oy = grid.origin
        self.cx = ox + (np.arange(w) + 0.5) * res  # by column
        self.cy = oy + (h - 1 - np.arange(h) + 0.5) * res  # by row (row 0 at the top)
        x0, y0 = ox + np.arange(w) * res, oy + (h - 1 - np.arange(h)) * res
        tol = 1e-9 * max(bounds.size, res)
        inside_x = (x0 >= bounds.xmin - tol) & (x0 + res <= bounds.xmax + tol)
        inside_y = (y0 >= bounds.ymin - tol) & (y0 + res <= bounds.ymax + tol)
        self.outside = ~(inside_y[:, None] & inside_x[None, :])
        ex0, ey0, ex1, ey1 = grid.extent
        self.holds_bounds = ex0 <= bounds.xmin + tol and ey0 <= bounds.ymin + tol
        self.holds_bounds &= ex1 >= bounds.xmax - tol and ey1 >= bounds.ymax - tol
        self.gaps = square_gaps(grid, reach)  # once, for every margin up to the widest
        self.extra_clear: Array | None = None
        self._attach_tests: dict[tuple[float, float], _Exact] = {}
        if extra is not None and extra.count:
            up = self.cy[::-1]  # ascending y, as the roadmap's clearance wants it
            X, Y = np.meshgrid(self.cx, up, indexing="ij")
            clear = _clearance(extra, self.cx, up, np.stack([X, Y], axis=-1), reach + res)
            self.extra_clear = clear.T[::-1]  # back to [row, col]

    def blocked(self, need: float) -> np.ndarray:
        """Cells a disc of radius ``need`` centred on the cell's centre cannot stand in, or that leave the
        bounds."""
        out = blocked_within(self.grid, self.gaps, need) | self.outside
        if self.extra_clear is not None:
            out |= self.extra_clear <= need + 0.5 * math.sqrt(2.0) * self.grid.resolution
        return out

    def centre(self, v: int) -> Array:
        row, col = divmod(v, self.grid.width)
        return np.array([self.cx[col], self.cy[row]])

    def attach(self, p: Array, free: np.ndarray, shapes: Shapes, compiled: ModuleType | None, r: float) -> int | None:
        """The free cell nearest ``p`` (among the 5 × 5 round its own) that it sees with clearance above the
        radius, as a flat index, or ``None``."""
        g = self.grid
        col = int(np.clip(np.floor((p[0] - g.origin[0]) / g.resolution), 0, g.width - 1))
        up = int(np.clip(np.floor((p[1] - g.origin[1]) / g.resolution), 0, g.height - 1))
        row = g.height - 1 - up
        r0, r1 = max(row - ATTACH, 0), min(row + ATTACH + 1, g.height)
        c0, c1 = max(col - ATTACH, 0), min(col + ATTACH + 1, g.width)
        rows, cols = np.nonzero(free[r0:r1, c0:c1])
        if not len(rows):
            return None
        rows, cols = rows + r0, cols + c0
        pts = np.stack([self.cx[cols], self.cy[rows]], axis=1)
        d = np.hypot(pts[:, 0] - p[0], pts[:, 1] - p[1])
        order = np.lexsort((rows * g.width + cols, d))
        key = (float(p[0]), float(p[1]))
        test = self._attach_tests.get(key)
        if test is None:  # the whole block's, once for every margin
            block = np.array([[self.cx[c0], self.cy[r1 - 1]], [self.cx[c1 - 1], self.cy[r0]], p])
            test = self._attach_tests[key] = _tests(shapes, block, r + g.resolution, compiled, r)
        ok = test.clears(p, pts[order], r)
        hit = np.nonzero(ok)[0]
        if not len(hit):
            return None
        k = order[hit[0]]
        return int(rows[k] * g.width + cols[k])


def map_seeds(
    grid: OccupancyGrid,
    shapes: Shapes,
    extra: Shapes | None,
    bounds: Bounds,
    start: Array,
    goal: Array,
    T: float,
    radius: float,
    compiled: ModuleType | None,
) -> list[Seed] | None:
    """The map's seeds (see the module's doc), widest margin first; a single :class:`Seed` without a path
    when the map's cells show there is none; ``None`` when they cannot tell (the generic grid decides).

    ``shapes``: every obstacle (the scenario's own and the map's rectangles), exact; ``extra``: the scenario's
    own alone (or ``None``)."""
    margins = sorted({T, 0.5 * T, 0.0}, reverse=True)
    cells = _MapCells(grid, bounds, extra, radius + margins[0])
    found: list[Seed] = []
    tests: list[_Exact] = []
    points: list[Array] | None = None
    last_free: np.ndarray | None = None
    for margin in margins:
        free = ~cells.blocked(radius + margin)
        if last_free is None or not np.array_equal(free, last_free):  # else the same cells, the same route
            points, last_free = _cell_route(cells, free, start, goal, shapes, compiled, radius), free
        if points is None:
            continue
        test = _tests(shapes, np.array(points), radius + margin + grid.resolution, compiled, radius)
        poly = _pull(test, points, margin)  # type: ignore[arg-type]
        if not any(sd.path is not None and same_route(shapes, sd.path, poly) for sd in found):
            found.append(Seed(poly, "", margin))
            tests.append(test)
    if found:  # the narrowest margin's route pulled tight, at the clearance its pull kept
        last = found[-1]
        assert last.path is not None
        need = 0.5 * last.margin + radius + TIGHT_SAFETY * grid.resolution
        found[-1] = Seed(tighten(tests[-1], last.path, need), "", last.margin)
        return found
    if radius == 0 and cells.extra_clear is None and cells.holds_bounds:
        return [Seed(None, "no collision-free path: the map's free cells do not join the start to the goal")]
    if radius > 0 and cells.holds_bounds and not _disc_joins(grid, radius, start, goal):
        why = f"no collision-free path at robot radius {radius:g}: no way between the map's cells is wide enough"
        return [Seed(None, why)]
    if radius > 0 and extra is None:  # beside moving obstacles a replan does not pay for the split map
        return _finer_seed(grid, shapes, bounds, start, goal, radius, compiled)
    return None


def _finer_seed(
    grid: OccupancyGrid,
    shapes: Shapes,
    bounds: Bounds,
    start: Array,
    goal: Array,
    radius: float,
    compiled: ModuleType | None,
) -> list[Seed] | None:
    """At a radius, the route over the map's cells split :data:`FINER` a side (margin 0), pulled tight, for a
    passage whose room no cell centre holds; ``None`` when it finds none or the split map is too large.  Only
    on a map alone (no obstacles of the scenario's own beside it)."""
    f = FINER
    if max(grid.width, grid.height) * f > MAX_CELLS_PER_SIDE or grid.width * grid.height * f * f > FINER_CELLS:
        return None
    fine = OccupancyGrid(np.kron(grid.occupied, np.ones((f, f), dtype=bool)), grid.resolution / f, grid.origin)
    need = radius + TIGHT_SAFETY * fine.resolution  # every move between the free centres keeps above the radius
    cells = _MapCells(fine, bounds, None, need)
    points = _cell_route(cells, ~cells.blocked(need), start, goal, shapes, compiled, radius)
    if points is None:
        return None
    test = _tests(shapes, np.array(points), radius + grid.resolution, compiled, radius)
    poly = _pull(test, points, 0.0)  # type: ignore[arg-type]
    return [Seed(tighten(test, poly, need), "", 0.0)]


def _disc_joins(grid: OccupancyGrid, radius: float, start: Array, goal: Array) -> bool:
    """:func:`~fds_core.maps.disc_can_join` for the cells holding ``start`` and ``goal`` (``True``: no claim)."""
    s, t = grid.cell_of(float(start[0]), float(start[1])), grid.cell_of(float(goal[0]), float(goal[1]))
    return s is None or t is None or disc_can_join(grid, radius, s, t)


def _cell_route(
    cells: _MapCells, free: np.ndarray, start: Array, goal: Array, shapes: Shapes, compiled: ModuleType | None, r: float
) -> list[Array] | None:
    """The octile A*'s route over the ``free`` cells, from ``start`` to ``goal`` by the cells they join, or
    ``None``."""
    s = cells.attach(start, free, shapes, compiled, r)
    t = cells.attach(goal, free, shapes, compiled, r)
    if s is None or t is None:
        return None
    length, parent = octile_search(~free, s, t)
    if not math.isfinite(length):
        return None
    chain = [t]
    while chain[-1] != s:
        chain.append(int(parent[chain[-1]]))
    points = [start] + [cells.centre(v) for v in reversed(chain)] + [goal]
    return [q for i, q in enumerate(points) if i == 0 or not np.array_equal(q, points[i - 1])]


def field_seeds(field: EnergyField, start: Array, goal: Array) -> list[Seed]:
    """:func:`~fds_core.roadmap.seed_paths` for a field's scenario: its obstacles, bounds, ``T``, engine and
    robot radius; on a map, the map's own cells first (:func:`map_seeds`), with the scenario's own obstacles
    beside the map's."""
    sc = field.scenario
    stage = None
    if sc.map is not None:
        extra = compile_shapes(sc.obstacles) if sc.obstacles else None
        grid, shapes, bounds, T, r = sc.map.grid, field.exact_shapes, field.bounds, field.T, field.radius
        start, goal = np.asarray(start, dtype=np.float64), np.asarray(goal, dtype=np.float64)

        def stage(compiled: ModuleType | None) -> list[Seed] | None:
            return map_seeds(grid, shapes, extra, bounds, start, goal, T, r, compiled)

    return seed_paths(field.exact_shapes, field.bounds, start, goal, field.T, field.engine, field.radius, stage)
