"""The roadmap's grid search (:mod:`fds_core.roadmap`): A* over a grid's free cells, in plain Python.

The same function runs as written (the numpy engine) and compiled by numba (:data:`fds_core.kernel.exact.astar`,
the kernel): it calls nothing but ``math`` and numpy, so numba can compile it from outside this module, which
therefore never imports numba.  Both take the same steps (a binary heap in arrays, ties broken alike), so
they return the same path.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from ..geometry import Array


class Grid(NamedTuple):
    """The roadmap's grid: ``nx × ny`` cells of side ``cell``, flat index ``i·ny + j``."""

    free: np.ndarray  # bool (nx·ny,): the cells a path may use
    nx: int
    ny: int
    cell: float
    xs: Array  # (nx,): the cells' centres' x
    ys: Array  # (ny,): and y


def astar(grid: Grid, src: Any, d0: Array, is_target: Any, goal: Array, prev: Any) -> int:
    """A* over the 8-connected free cells of ``grid`` from ``src`` (costs ``d0``) to the first target cell
    popped; ``prev`` gets each reached cell's predecessor (-1 at a source).  The target's index, or -1.

    Cells reached go to a pending list (``pk``, ``pv``: the sources first, then each popped cell's
    neighbours), pushed onto the heap (``hk``, ``hv``) in that order before the next pop."""
    free, nx, ny, cell, xs, ys = grid
    size = nx * ny
    dist = np.full(size, np.inf)
    done = np.zeros(size, dtype=np.bool_)
    hk = np.empty(8 * size + len(src) + 1)
    hv = np.empty(8 * size + len(src) + 1, dtype=np.int64)
    pk = np.empty(max(len(src), 8))
    pv = np.empty(max(len(src), 8), dtype=np.int64)
    n = npend = 0
    gx, gy = goal[0], goal[1]
    diag = cell * math.sqrt(2.0)
    for s in range(len(src)):
        c = src[s]
        if d0[s] < dist[c]:
            dist[c] = d0[s]
            prev[c] = -1
            pk[npend], pv[npend] = d0[s] + math.hypot(xs[c // ny] - gx, ys[c % ny] - gy), c
            npend += 1
    while True:
        for p in range(npend):  # push
            i = n
            hk[i], hv[i] = pk[p], pv[p]
            while i > 0 and hk[(i - 1) // 2] > hk[i]:
                a = (i - 1) // 2
                hk[a], hk[i] = hk[i], hk[a]
                hv[a], hv[i] = hv[i], hv[a]
                i = a
            n += 1
        npend = 0
        if n == 0:
            return -1
        c = hv[0]  # pop
        n -= 1
        hk[0], hv[0] = hk[n], hv[n]
        i = 0
        while 2 * i + 1 < n:
            a = 2 * i + 1
            if a + 1 < n and hk[a + 1] < hk[a]:
                a += 1
            if hk[i] <= hk[a]:
                break
            hk[a], hk[i] = hk[i], hk[a]
            hv[a], hv[i] = hv[i], hv[a]
            i = a
        if done[c]:
            continue
        done[c] = True
        if is_target[c]:
            return int(c)
        for di in range(-1, 2):
            for dj in range(-1, 2):
                a_i, a_j = c // ny + di, c % ny + dj
                if (di == 0 and dj == 0) or a_i < 0 or a_i >= nx or a_j < 0 or a_j >= ny:
                    continue
                q = a_i * ny + a_j
                nd = dist[c] + (diag if di != 0 and dj != 0 else cell)
                if free[q] and not done[q] and nd < dist[q]:
                    dist[q] = nd
                    prev[q] = c
                    pk[npend], pv[npend] = nd + math.hypot(xs[a_i] - gx, ys[a_j] - gy), q
                    npend += 1
