"""The octile optimum: the shortest path on a map's 8-connected grid that cuts no corner.

Moves join cell centres: four straight moves of one cell, four diagonal ones of √2 cells, a diagonal
allowed only if both cells it passes between are free too (so the path never cuts a blocked cell's
corner).  At a robot radius the cells :func:`~fds_core.maps.rects.clearance_blocked` blocks are blocked;
then every move keeps the disc clear: along a straight move, or a diagonal whose four cells are free,
no point is closer to a blocked square than the move's cells' centres are.  The length is the
reference the maps bench measures planners' paths against (any-angle paths can be shorter).

A* with the octile distance as heuristic (consistent, so the first time the goal is taken its length is
optimal).  Compiled with numba when it is installed; the same code runs in Python otherwise.
"""

from __future__ import annotations

import heapq
import math
import os
from dataclasses import dataclass

import numpy as np

from .grid import MapError, OccupancyGrid
from .rects import centre_gaps, clearance_blocked

SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True)
class OctilePath:
    """``length``: world units, centre of the start cell to the centre of the goal cell (inf if none).
    ``cells``: (col, row) from start to goal (empty if there is no path)."""

    length: float
    cells: list[tuple[int, int]]

    @property
    def found(self) -> bool:
        return bool(self.cells)


def _astar_py(blocked: np.ndarray, start: int, goal: int) -> tuple[float, np.ndarray]:
    """A* over a flat row-major ``blocked`` grid of shape (h, w): (length in cells, parent array)."""
    h, w = blocked.shape
    free = (~blocked).ravel().tolist()
    n = h * w
    g = [math.inf] * n
    parent = [-1] * n
    closed = bytearray(n)
    gr, gc = divmod(goal, w)
    g[start] = 0.0
    heap = [(0.0, 0.0, start)]
    moves = ((0, 1, 1.0), (0, -1, 1.0), (1, 0, 1.0), (-1, 0, 1.0))
    diags = ((1, 1), (1, -1), (-1, 1), (-1, -1))
    pop, push = heapq.heappop, heapq.heappush
    while heap:
        _, gu, u = pop(heap)
        if closed[u]:
            continue
        if u == goal:
            break
        closed[u] = 1
        ur, uc = divmod(u, w)
        steps = []
        for dr, dc, cost in moves:
            r, c = ur + dr, uc + dc
            if 0 <= r < h and 0 <= c < w and free[r * w + c]:
                steps.append((r, c, cost))
        for dr, dc in diags:
            r, c = ur + dr, uc + dc
            if 0 <= r < h and 0 <= c < w and free[r * w + c] and free[ur * w + c] and free[r * w + uc]:
                steps.append((r, c, SQRT2))
        for r, c, cost in steps:
            v = r * w + c
            nv = gu + cost
            if nv < g[v]:
                g[v] = nv
                parent[v] = u
                dy, dx = abs(r - gr), abs(c - gc)
                hv = max(dx, dy) + (SQRT2 - 1.0) * min(dx, dy)
                push(heap, (nv + hv, nv, v))
    return g[goal], np.asarray(parent, dtype=np.int64)


def _cell(grid: OccupancyGrid, point: tuple[float, float], name: str) -> tuple[int, int]:
    cell = grid.cell_of(float(point[0]), float(point[1]))
    if cell is None:
        raise MapError(f"{name}: ({point[0]:g}, {point[1]:g}) is outside the map")
    return cell


def octile_path(
    grid: OccupancyGrid,
    start: tuple[float, float],
    goal: tuple[float, float],
    radius: float = 0.0,
) -> OctilePath:
    """The octile optimum between the cells holding world points ``start`` and ``goal`` for a disc of
    ``radius``.  A start or goal outside the map raises MapError; one in a blocked cell (at that radius)
    has no path."""
    s = _cell(grid, start, "start")
    t = _cell(grid, goal, "goal")
    return octile_path_cells(grid, s, t, radius)


def octile_path_cells(
    grid: OccupancyGrid, start: tuple[int, int], goal: tuple[int, int], radius: float = 0.0
) -> OctilePath:
    """The octile optimum between cells ``start`` and ``goal``, each (col, row)."""
    blocked = clearance_blocked(grid, radius)
    w = grid.width
    (sc, sr), (tc, tr) = start, goal
    if blocked[sr, sc] or blocked[tr, tc]:
        return OctilePath(math.inf, [])
    s, t = sr * w + sc, tr * w + tc
    length, parent = octile_search(blocked, s, t)
    if not math.isfinite(length):
        return OctilePath(math.inf, [])
    path = [t]
    while path[-1] != s:
        path.append(int(parent[path[-1]]))
    path.reverse()
    return OctilePath(length * grid.resolution, [(v % w, v // w) for v in path])


def octile_search(blocked: np.ndarray, s: int, t: int) -> tuple[float, np.ndarray]:
    """The octile A* over ``blocked`` (H, W) from flat cell ``s`` (``row·W + col``) to ``t``: the length in
    cells (inf: none) and each reached cell's parent (flat, -1 at the start).  Compiled when numba is there."""
    kernel = _compiled()
    if kernel is None:
        return _astar_py(blocked, s, t)
    length, parent = kernel(np.ascontiguousarray(blocked, dtype=np.bool_), s, t)
    return float(length), parent


def disc_can_join(grid: OccupancyGrid, radius: float, start: tuple[int, int], goal: tuple[int, int]) -> bool:
    """``False`` only when no path of a disc of ``radius`` > 0 (clearance above it) inside the map joins cells
    ``start`` and ``goal`` (col, row): they lie apart among the cells some point of which could hold the disc.

    A cell none of whose points could (its centre within ``radius`` of a blocked cell's centre,
    :func:`~fds_core.maps.rects.centre_gaps`, with 10⁻⁸ of it left to rounding: a disc that only touches
    is not let through) is dropped; a path moves between the others' squares through their
    edges and corners, so 8-connected moves, corners cut, over them hold every path.  ``True`` says nothing:
    the cell centres may still miss a way a disc fits through (a passage a hair wider than the disc, aslant).
    """
    if radius <= 0:
        raise MapError(f"radius must be > 0, not {radius}")
    gaps = centre_gaps(grid, radius)
    if gaps is None:
        return True
    rc = radius / grid.resolution
    maybe = ~grid.occupied & (gaps > rc * rc * (1.0 + 1e-8))
    (sc, sr), (tc, tr) = start, goal
    if not (maybe[sr, sc] and maybe[tr, tc]):  # rounding at the ends: no claim
        return True
    s, t = sr * grid.width + sc, tr * grid.width + tc
    if _compiled() is None:
        return _joined_py(maybe, s, t)
    from . import _octile_nb

    return bool(_octile_nb.joined(np.ascontiguousarray(maybe), s, t))


def _joined_py(free: np.ndarray, s: int, t: int) -> bool:
    """:func:`fds_core.maps._octile_nb.joined` in Python."""
    w = free.shape[1]
    seen = free.copy()
    seen.flat[s] = False
    todo = [s]
    while todo:
        u = todo.pop()
        if u == t:
            return True
        ur, uc = divmod(u, w)
        r0, c0 = max(ur - 1, 0), max(uc - 1, 0)
        rows, cols = np.nonzero(seen[r0 : ur + 2, c0 : uc + 2])
        for r, c in zip((rows + r0).tolist(), (cols + c0).tolist(), strict=True):
            seen[r, c] = False
            todo.append(r * w + c)
    return False


_KERNEL: list = []


def _compiled():  # type: ignore[no-untyped-def]
    """numba's compiled A* (:mod:`fds_core.maps._octile_nb`), or None without numba (or with
    ``FDS_KERNEL=numpy``, which keeps numba out of the process)."""
    if not _KERNEL:
        # FDS_KERNEL as fds_core.engines reads it (not imported: the engines read scenarios, which read maps)
        if os.environ.get("FDS_KERNEL", "").strip().lower() == "numpy":
            return None
        try:
            from . import _octile_nb

            _KERNEL.append(_octile_nb.astar)
        except ImportError:
            _KERNEL.append(None)
    return _KERNEL[0]
