"""numba's compiled octile A* (the same search as :func:`fds_core.maps.octile._astar_py`).

Importing this module imports numba (ImportError without it).  A binary heap of (f, node) in arrays;
an entry whose node is already closed is skipped, as in the Python search.
"""

from __future__ import annotations

import math

import numba
import numpy as np

SQRT2 = math.sqrt(2.0)


@numba.njit(cache=True)
def _push(hf, hn, size, f, v):  # type: ignore[no-untyped-def]
    i = size
    hf[i] = f
    hn[i] = v
    while i > 0:
        p = (i - 1) // 2
        if hf[p] <= hf[i]:
            break
        hf[p], hf[i] = hf[i], hf[p]
        hn[p], hn[i] = hn[i], hn[p]
        i = p
    return size + 1


@numba.njit(cache=True)
def _pop(hf, hn, size):  # type: ignore[no-untyped-def]
    v = hn[0]
    size -= 1
    hf[0] = hf[size]
    hn[0] = hn[size]
    i = 0
    while True:
        a, b, m = 2 * i + 1, 2 * i + 2, i
        if a < size and hf[a] < hf[m]:
            m = a
        if b < size and hf[b] < hf[m]:
            m = b
        if m == i:
            break
        hf[m], hf[i] = hf[i], hf[m]
        hn[m], hn[i] = hn[i], hn[m]
        i = m
    return v, size


@numba.njit(cache=True)
def astar(blocked, start, goal):  # type: ignore[no-untyped-def]
    h, w = blocked.shape
    free = ~blocked.ravel()
    n = h * w
    g = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.bool_)
    hf = np.empty(1024)
    hn = np.empty(1024, dtype=np.int64)
    gr, gc = goal // w, goal % w
    g[start] = 0.0
    size = _push(hf, hn, 0, 0.0, start)
    drs = np.array([0, 0, 1, -1, 1, 1, -1, -1])
    dcs = np.array([1, -1, 0, 0, 1, -1, 1, -1])
    while size > 0:
        u, size = _pop(hf, hn, size)
        if closed[u]:
            continue
        if u == goal:
            break
        closed[u] = True
        ur, uc = u // w, u % w
        for k in range(8):
            r, c = ur + drs[k], uc + dcs[k]
            if r < 0 or r >= h or c < 0 or c >= w or not free[r * w + c]:
                continue
            cost = 1.0
            if k >= 4:
                if not (free[ur * w + c] and free[r * w + uc]):
                    continue
                cost = SQRT2
            v = r * w + c
            nv = g[u] + cost
            if nv < g[v]:
                g[v] = nv
                parent[v] = u
                dy, dx = abs(r - gr), abs(c - gc)
                hv = max(dx, dy) + (SQRT2 - 1.0) * min(dx, dy)
                if size == hf.size:  # grow the heap's arrays
                    hf2 = np.empty(2 * size)
                    hn2 = np.empty(2 * size, dtype=np.int64)
                    hf2[:size] = hf
                    hn2[:size] = hn
                    hf, hn = hf2, hn2
                size = _push(hf, hn, size, nv + hv, v)
    return g[goal], parent


@numba.njit(cache=True)
def joined(free, start, goal):  # type: ignore[no-untyped-def]
    """Whether 8-connected moves over ``free`` (corners cut) lead from flat cell ``start`` to ``goal``."""
    h, w = free.shape
    flat = free.ravel()
    seen = np.zeros(h * w, dtype=np.bool_)
    todo = np.empty(h * w, dtype=np.int64)
    todo[0] = start
    seen[start] = True
    size = 1
    while size > 0:
        size -= 1
        u = todo[size]
        if u == goal:
            return True
        ur, uc = u // w, u % w
        for r in range(max(ur - 1, 0), min(ur + 2, h)):
            for c in range(max(uc - 1, 0), min(uc + 2, w)):
                v = r * w + c
                if flat[v] and not seen[v]:
                    seen[v] = True
                    todo[size] = v
                    size += 1
    return False
