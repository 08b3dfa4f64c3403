"""Exact geometry, compiled: the clearance of :func:`fds_core.geometry.path_clearance` and
:func:`~fds_core.geometry.segment_clearance`, and the roadmap's grid search (:func:`astar`).

The same formulas as :mod:`fds_core.geometry`, which is their reference, written point by point and
compiled without fused multiply-adds (``jit(contract=False)``), so that each value is numpy's to the bit
(``tests/test_fast.py`` checks it): a clearance of 1e-17 is still a collision-free path, on either engine.
``EnergyField.clearance`` and the roadmap use them when a field's engine is the kernel.

Importing this module imports numba (see :mod:`.setup`).
"""

from __future__ import annotations

import math
import weakref
from typing import Any

import numpy as np

from ..geometry import Array, Shapes
from . import grid
from .layout import Exact
from .setup import jit

#: The roadmap's A* (:func:`fds_core.kernel.grid.astar`), compiled.
astar = jit()(grid.astar)


@jit(contract=False, inline="always")
def _point_segment(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    """Distance from a point to a segment (as :func:`fds_core.geometry._point_segment_distance`)."""
    abx, aby = bx - ax, by - ay
    denom = abx * abx + aby * aby
    t = ((px - ax) * abx + (py - ay) * aby) / (denom if denom > 0 else 1.0)
    t = min(max(t, 0.0), 1.0)
    dx = px - (ax + t * abx)
    dy = py - (ay + t * aby)
    return math.sqrt(dx * dx + dy * dy)


@jit(contract=False, inline="always")
def _orient(px: float, py: float, qx: float, qy: float, rx: float, ry: float) -> float:
    return (qx - px) * (ry - py) - (qy - py) * (rx - px)


@jit(contract=False, inline="always")
def _depth(ex: Exact, q: int, ax: float, ay: float, dx: float, dy: float, t: float) -> float:
    """How deep inside polygon ``q`` the point ``a + t·d`` lies (negative: outside), ``min_k e_k``."""
    pn, pb = ex.pn, ex.pb
    depth = math.inf
    for k in range(ex.pk[q]):
        e0 = pn[q, k, 0] * ax + pn[q, k, 1] * ay + pb[q, k]
        depth = min(depth, e0 + t * (pn[q, k, 0] * dx + pn[q, k, 1] * dy))
    return depth


@jit(contract=False)
def _polygon_clearance(ex: Exact, q: int, ax: float, ay: float, bx: float, by: float) -> float:
    """The exact signed clearance of segment ``a``–``b`` to polygon ``q`` (as
    :func:`fds_core.geometry.segment_clearance`): its distance outside, minus its deepest point's depth
    when it enters."""
    k_n = ex.pk[q]
    pv, pn, pb = ex.pv, ex.pn, ex.pb
    dx, dy = bx - ax, by - ay
    # Cyrus–Beck: the part of the segment inside every edge's half-plane; and whether an end lies inside.
    t_in, t_out = 0.0, 1.0
    blocked = False
    in_a, in_b = math.inf, math.inf
    for k in range(k_n):
        e0 = pn[q, k, 0] * ax + pn[q, k, 1] * ay + pb[q, k]
        e1 = pn[q, k, 0] * bx + pn[q, k, 1] * by + pb[q, k]
        in_a, in_b = min(in_a, e0), min(in_b, e1)
        s = pn[q, k, 0] * dx + pn[q, k, 1] * dy
        if s > 0:
            t_in = max(t_in, -e0 / s)
        elif s < 0:
            t_out = min(t_out, -e0 / s)
        elif e0 < 0:
            blocked = True
    length = math.sqrt(dx * dx + dy * dy)
    enters = (not blocked and (t_out - t_in) * length > 0) or in_a > 0 or in_b > 0
    if enters:  # the deepest point: an end, or where two edges' distances tie
        best = max(_depth(ex, q, ax, ay, dx, dy, 0.0), _depth(ex, q, ax, ay, dx, dy, 1.0))
        for i in range(k_n):
            ei = pn[q, i, 0] * ax + pn[q, i, 1] * ay + pb[q, i]
            si = pn[q, i, 0] * dx + pn[q, i, 1] * dy
            for j in range(i + 1, k_n):
                sj = pn[q, j, 0] * dx + pn[q, j, 1] * dy
                if si != sj:
                    t = (pn[q, j, 0] * ax + pn[q, j, 1] * ay + pb[q, j] - ei) / (si - sj)
                    if 0.0 < t < 1.0:
                        best = max(best, _depth(ex, q, ax, ay, dx, dy, t))
        return -max(best, 0.0)
    out = math.inf
    for k in range(k_n):
        k1 = k + 1 if k + 1 < k_n else 0
        cx, cy, ex_, ey = pv[q, k, 0], pv[q, k, 1], pv[q, k1, 0], pv[q, k1, 1]
        o1 = _orient(ax, ay, bx, by, cx, cy)
        o2 = _orient(ax, ay, bx, by, ex_, ey)
        o3 = _orient(cx, cy, ex_, ey, ax, ay)
        o4 = _orient(cx, cy, ex_, ey, bx, by)
        if o1 * o2 < 0 and o3 * o4 < 0:
            return 0.0
        d = min(
            min(_point_segment(ax, ay, cx, cy, ex_, ey), _point_segment(bx, by, cx, cy, ex_, ey)),
            min(_point_segment(cx, cy, ax, ay, bx, by), _point_segment(ex_, ey, ax, ay, bx, by)),
        )
        out = min(out, d)
    return out


@jit(contract=False)
def segment_clearance_min(
    ex: Exact, ax: float, ay: float, bx: float, by: float, floor: float, known: float = math.inf
) -> float:
    """The exact minimum signed clearance of segment ``a``–``b`` over every obstacle, or: once it falls to
    ``floor`` or below, some value at most ``floor`` (a ``> need`` test stops at the first obstacle too
    near); where ``known`` is finite, what exceeds it is not needed (a polyline's least clearance so far).
    A polygon is skipped when its bounding disc lies farther than the least of these: the segment can be
    no nearer to it."""
    best = math.inf
    circ = ex.circ
    for c in range(circ.shape[0]):
        best = min(best, _point_segment(circ[c, 0], circ[c, 1], ax, ay, bx, by) - circ[c, 2])
        if best <= floor:
            return best
    disc = ex.disc
    for q in range(disc.shape[0]):
        if _point_segment(disc[q, 0], disc[q, 1], ax, ay, bx, by) - disc[q, 2] >= min(best, known):
            continue
        best = min(best, _polygon_clearance(ex, q, ax, ay, bx, by))
        if best <= floor:
            return best
    return best


@jit(contract=False)
def polyline_clearance(ex: Exact, path: Array, floor: float) -> float:
    """:func:`segment_clearance_min` over the polyline's segments: the path's exact clearance (or, once
    it falls to ``floor``, a value at most ``floor``)."""
    best = math.inf
    for s in range(path.shape[0] - 1):
        d = segment_clearance_min(ex, path[s, 0], path[s, 1], path[s + 1, 0], path[s + 1, 1], floor, best)
        best = min(best, d)
        if best <= floor:
            return best
    return best


@jit(contract=False)
def segments_clear(ex: Exact, a: Array, b: Array, need: float) -> Any:
    """Whether each segment ``a[s]``–``b[s]`` keeps a clearance above ``need`` from every obstacle.

    A polygon whose bounding disc lies farther than ``need`` cannot decide the answer (the segment keeps
    more than ``need`` from it), so it is skipped (``known`` just above ``need``): the same answers, and on a
    map of hundreds of cells' rectangles a test measures only the few beside the segment."""
    out = np.empty(a.shape[0], dtype=np.bool_)
    known = np.nextafter(need, np.inf)
    for s in range(a.shape[0]):
        out[s] = segment_clearance_min(ex, a[s, 0], a[s, 1], b[s, 0], b[s, 1], need, known) > need
    return out


def exact_shapes(shapes: Shapes) -> Exact:
    """The kernel's copy of ``shapes`` for exact geometry."""
    circ = np.ascontiguousarray(np.column_stack([shapes.centers, shapes.radii]).reshape(-1, 3))
    centroid = shapes.polygon_centroids()
    radius = np.linalg.norm(shapes.vertices - centroid[:, None, :], axis=-1).max(axis=1, initial=0.0)
    return Exact(
        circ=circ,
        pv=np.ascontiguousarray(shapes.vertices),
        pn=np.ascontiguousarray(shapes.normals),
        pb=np.ascontiguousarray(shapes.offsets),
        pk=np.ascontiguousarray(shapes.edge_counts, dtype=np.int64),
        disc=np.ascontiguousarray(np.column_stack([centroid, radius]).reshape(-1, 3)),
    )


_EXACT: weakref.WeakKeyDictionary[Shapes, Exact] = weakref.WeakKeyDictionary()


def of(shapes: Shapes) -> Exact:
    """:func:`exact_shapes`, made once per :class:`~fds_core.geometry.Shapes` (kept while they live)."""
    ex = _EXACT.get(shapes)
    if ex is None:
        ex = _EXACT[shapes] = exact_shapes(shapes)
    return ex


def path_clearance(shapes: Shapes, path: Array) -> float:
    """The polyline's exact clearance (:func:`fds_core.geometry.path_clearance`'s value, to the bit)."""
    return float(polyline_clearance(of(shapes), np.ascontiguousarray(path, dtype=np.float64), -math.inf))
