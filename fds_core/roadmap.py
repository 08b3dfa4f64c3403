"""The global stage: a collision-free seed path for FDS when its direct pass ends in collision.

FDS is a local method: a path that meets a long wall at its middle, or a cluster of obstacles, can settle
in a local minimum that still crosses an obstacle.  This module finds, by exact geometry alone, a path
that avoids every obstacle with a margin, for FDS to start from again; FDS then shapes it (smooths it,
spaces its nodes and keeps its clearance).

How (:func:`seed_paths`):

1. a grid of ``resolution`` cells along the map's longer side; a cell is free when the exact signed
   distance from its centre to every obstacle exceeds the margin (at least half the cell's diagonal, so
   the straight segment between two free neighbouring centres is collision-free);
2. the start and the goal are joined to the nearest free cells that they see by a collision-free
   segment (exact :func:`~fds_core.geometry.segment_clearance`);
3. A* (straight-line distance to the goal as its heuristic: the shortest path) over the 8-connected free
   cells (:mod:`fds_core.kernel.grid`);
4. string pulling: from each kept vertex, the farthest later vertex reachable by one segment whose
   exact clearance is at least the margin;
5. the margins ``T`` (the width of the energy's soft edge, so FDS starts where the energy is low),
   ``T/2`` and the grid's own each give a path where one exists, and FDS shapes every distinct one; a
   finer grid is tried only when the first finds none.

No path at any of these: the start or the goal lies inside an obstacle, or is enclosed (or the only
passage is narrower than the finest grid's margin); :func:`seed_paths` then says why.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from .engines import Engine
from .geometry import (
    Array,
    Shapes,
    _point_segment_distance,
    segment_clearance,
    segments_clear,
    signed_distance,
)
from .kernel.grid import Grid, astar
from .kernel.layout import Exact
from .scenario import Bounds

#: Grid cells along the map's longer side: the first try, then the finer last one.
RESOLUTIONS = (96, 256)
#: :func:`tighten`: passes at most, bisection steps a slide, the least gain a pass (of the length) to go on,
#: and the clearance kept beyond a seed's own (a fraction of a cell: a corner is grazed, never touched).
TIGHT_PASSES = 12
TIGHT_STEPS = 6
TIGHT_GAIN = 1e-4
TIGHT_SAFETY = 1e-3


@dataclass(frozen=True)
class Seed:
    """A collision-free polyline from start to goal, or why there is none."""

    path: Array | None
    reason: str  # "" with a path; else why none was found
    margin: float = 0.0


def seed_paths(
    shapes: Shapes,
    bounds: Bounds,
    start: Array,
    goal: Array,
    T: float,
    engine: Engine = "numpy",
    radius: float = 0.0,
    map_stage: Callable[[ModuleType | None], list[Seed] | None] | None = None,
) -> list[Seed]:
    """Collision-free polylines from ``start`` to ``goal``, one per margin that finds a distinct one, widest
    margin first (see the module's doc); or a single :class:`Seed` without a path that says why none.

    Every margin is tried on the grid that first finds a path, not only the widest: a wide margin can
    force a long detour round a cluster that a narrower one threads, and which of them FDS turns into the
    better path is for the energy to decide (:func:`fds_core.search.iterate` shapes each and keeps the
    best).  A narrower margin's path that takes the same route as a wider one's (:func:`same_route`) is
    left out: FDS would shape both into the same path.

    ``engine``: the field's; on the kernel, the exact tests and the search are its compiled ones (the same
    values to the bit, the same steps).  ``radius``: the robot's; every clearance here is then the disc's
    (the exact distance to ``shapes``, the obstacles themselves, less ``radius``), every margin beyond it.
    ``map_stage``: on a map, its own search (:func:`fds_core.maproute.map_seeds`, given the kernel's exact
    geometry or ``None``), asked once the direct segment is blocked; its answer stands unless it is ``None``.
    """
    start = np.asarray(start, dtype=np.float64)
    goal = np.asarray(goal, dtype=np.float64)
    if shapes.count == 0:
        return [Seed(np.stack([start, goal]), "", math.inf)]
    ends = signed_distance(shapes, np.stack([start, goal])).min(axis=1) - radius
    for end, name in zip(ends, ("start", "goal"), strict=True):
        if end <= 0 and radius > 0:
            return [Seed(None, f"the {name} lies within the robot radius {radius:g} of an obstacle")]
        if end <= 0:
            return [Seed(None, f"the {name} lies inside an obstacle")]
    # Exact tests by the compiled kernel on its engine (microseconds a segment, numpy's values to the bit),
    # else by numpy (the grid's bound first, exact geometry where it cannot vouch).
    compiled = _compiled() if engine == "numba" else None
    if compiled is not None:
        direct = float(compiled.segment_clearance_min(compiled.of(shapes), *start, *goal, -math.inf))
    else:
        direct = float(segment_clearance(shapes, start[None], goal[None]).min())
    if direct > radius:
        return [Seed(np.stack([start, goal]), "", direct - radius)]
    if map_stage is not None:
        on_map = map_stage(compiled)
        if on_map is not None:
            return on_map
    for res in RESOLUTIONS:
        cell = bounds.size / res
        floor = 0.75 * cell  # > half the diagonal (0.707 cell): neighbouring free centres see each other
        margins = sorted({max(T, floor), max(T / 2, floor), floor}, reverse=True)
        grid = _Grid(shapes, bounds, res, margins[0] + radius, compiled, radius)
        found: list[Seed] = []
        for margin in margins:
            cells = grid.search(start, goal, margin)
            if cells is not None:
                poly = _pull(grid, cells, margin)
                if not any(s.path is not None and same_route(shapes, s.path, poly) for s in found):
                    found.append(Seed(poly, "", margin))
        if found:
            return found
    if radius > 0:
        why = f"no path keeps a robot of radius {radius:g} clear: every way from the start to the goal is narrower"
        return [Seed(None, why)]
    return [Seed(None, "no collision-free path: the start or the goal is enclosed by obstacles")]


def same_route(shapes: Shapes, a: Array, b: Array) -> bool:
    """Whether two collision-free paths with the same ends pass every obstacle on the same side.

    They do when the closed loop ``a`` then ``b`` backwards winds round no obstacle: each obstacle is
    connected and neither path enters it, so the loop's winding number about any of its points is that
    about its reference point (a circle's centre, a convex polygon's vertex mean).
    """
    n_p = shapes.vertices.shape[0]
    refs = [shapes.centers]
    if n_p:
        counts = shapes.edge_counts.astype(np.float64)
        mask = np.arange(shapes.vertices.shape[1])[None, :] < shapes.edge_counts[:, None]
        refs.append((shapes.vertices * mask[..., None]).sum(axis=1) / counts[:, None])
    q = np.concatenate(refs)
    loop = np.concatenate([np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)[::-1]])
    q = q[np.all((q >= loop.min(axis=0)) & (q <= loop.max(axis=0)), axis=1)]  # the loop winds round no other
    if len(q) == 0:
        return True
    ang = np.arctan2(loop[None, :, 1] - q[:, None, 1], loop[None, :, 0] - q[:, None, 0])
    turn = np.diff(np.concatenate([ang, ang[:, :1]], axis=1), axis=1)
    turn = (turn + np.pi) % (2 * np.pi) - np.pi
    return bool(np.all(np.abs(turn.sum(axis=1)) < np.pi))


class _Grid:
    """Cell centres over the bounds and their exact clearance (computed once per grid)."""

    def __init__(
        self, shapes: Shapes, bounds: Bounds, res: int, reach: float, compiled: ModuleType | None, radius: float = 0.0
    ) -> None:
        self.shapes = shapes
        self.radius = radius  # the robot's: a margin is kept beyond it
        self.cell = bounds.size / res
        self.nx = max(math.ceil(bounds.width / self.cell), 1)
        self.ny = max(math.ceil(bounds.height / self.cell), 1)
        xs: Array = bounds.xmin + (np.arange(self.nx, dtype=np.float64) + 0.5) * (bounds.width / self.nx)
        ys: Array = bounds.ymin + (np.arange(self.ny, dtype=np.float64) + 0.5) * (bounds.height / self.ny)
        self.xs, self.ys = xs, ys
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        self.pts = np.stack([X, Y], axis=-1)
        self.clear = _clearance(shapes, xs, ys, self.pts, reach)
        self.reach = reach
        self.lo = np.array([bounds.xmin, bounds.ymin])
        self.pitch = np.array([bounds.width / self.nx, bounds.height / self.ny])
        self.floor = np.minimum(self.clear, reach)  # what the grid vouches for at each centre
        self.compiled = compiled  # the kernel's exact geometry and search (see seed_paths), or None: numpy's
        self.exact: Exact | None = compiled.of(shapes) if compiled is not None else None  # its obstacles
        self._dist: dict[tuple[float, float], Array] = {}

    def clears(self, a: Array, b: Array, need: float) -> NDArray[np.bool_]:
        """Whether each segment from ``a`` to a row of ``b`` keeps a clearance above ``need`` (exact)."""
        b = np.atleast_2d(b)
        if self.compiled is not None:
            a_rows = np.repeat(a[None], len(b), axis=0)
            return self.compiled.segments_clear(self.exact, a_rows, np.ascontiguousarray(b), need)
        ok = self.segment_lower(a, b) > need
        if not ok.all():  # the grid cannot vouch for these: exact geometry decides
            ok[~ok] = segments_clear(self.shapes, np.repeat(a[None], int((~ok).sum()), axis=0), b[~ok], need)
        return ok

    def segment_lower(self, a: Array, b: Array) -> Array:
        """Lower bounds on the exact clearance of the segments from ``a`` to each row of ``b``, from the grid
        alone.

        Clearance is 1-Lipschitz, so a point ``x`` clears at least the clearance of its nearest centre ``c``
        less ``|x − c|``; samples ``h`` apart leave no point farther than ``h/2`` from one.  Much cheaper than
        :func:`~fds_core.geometry.segment_clearance` on a crowded map, and never above it.  All segments take
        the longest one's sample count (more samples only tighten a bound), so one array operation does all.
        """
        b = np.atleast_2d(b)
        length = np.linalg.norm(b - a[None], axis=1)
        h = 0.5 * float(self.pitch.min())
        k = max(math.ceil(float(length.max(initial=0.0)) / h), 1)
        t = np.linspace(0.0, 1.0, k + 1)[None, :, None]
        x = a[None, None] + t * (b - a[None])[:, None]  # (segments, k + 1, 2)
        ij = np.floor((x - self.lo) / self.pitch).astype(np.int64)
        i = np.clip(ij[..., 0], 0, self.nx - 1)
        j = np.clip(ij[..., 1], 0, self.ny - 1)
        c = self.pts[i, j]
        lb = self.floor[i, j] - np.hypot(x[..., 0] - c[..., 0], x[..., 1] - c[..., 1])
        return lb.min(axis=1) - 0.5 * length / k

    def _attach(self, p: Array, free: np.ndarray, margin: float) -> list[tuple[int, int]]:
        """Free cells near ``p`` that it sees by a collision-free segment, nearest first (at most 24 tried)."""
        d = np.where(free, self._distances(p), np.inf).ravel()
        k = min(24, d.size)
        near = np.argpartition(d, k - 1)[:k]
        near = near[np.lexsort((near, d[near]))]  # nearest first; equal distances by cell index
        near = near[np.isfinite(d[near])]
        if not len(near):
            return []
        ok = self.clears(p, self.pts.reshape(-1, 2)[near], self.radius)
        return [(int(c) // self.ny, int(c) % self.ny) for c in near[ok]]

    def _distances(self, p: Array) -> Array:
        """Each cell centre's distance from ``p`` (kept for the next margin's search)."""
        key = (float(p[0]), float(p[1]))
        if key not in self._dist:
            self._dist[key] = np.hypot(self.pts[..., 0] - p[0], self.pts[..., 1] - p[1])
        return self._dist[key]

    def search(self, start: Array, goal: Array, margin: float) -> list[Array] | None:
        """The shortest 8-connected path of free cells (start and goal at its ends), or ``None``."""
        free = self.clear > margin + self.radius
        sources = self._attach(start, free, margin)
        targets = set(self._attach(goal, free, margin))
        if not sources or not targets:
            return None
        src = np.array([c[0] * self.ny + c[1] for c in sources], dtype=np.int64)
        d0 = np.array([float(np.linalg.norm(self.pts[c] - start)) for c in sources])
        is_target = np.zeros(self.nx * self.ny, dtype=np.bool_)
        for c in targets:
            is_target[c[0] * self.ny + c[1]] = True
        prev = np.full(self.nx * self.ny, -2, dtype=np.int64)
        grid = Grid(free.ravel(), self.nx, self.ny, self.cell, self.xs, self.ys)
        search = self.compiled.astar if self.compiled is not None else astar
        found = search(grid, src, d0, is_target, goal, prev)
        if found < 0:
            return None
        chain: list[Array] = [goal]
        node = int(found)
        while node >= 0:
            chain.append(self.pts[node // self.ny, node % self.ny])
            node = int(prev[node])
        chain.append(start)
        return chain[::-1]


def _clearance(shapes: Shapes, xs: Array, ys: Array, pts: Array, reach: float) -> Array:
    """Each cell centre's exact clearance (min over obstacles), where it is at most ``reach``; ``inf`` where
    every obstacle lies farther.  Each obstacle is measured only on the cells of its box grown by ``reach``:
    circles one by one, polygons in batches of (cell, polygon) pairs (:func:`_polygon_pairs`; a map brings
    thousands of rectangles, each a few cells)."""
    clear = np.full(pts.shape[:2], np.inf)
    lo = np.concatenate([shapes.centers - shapes.radii[:, None], shapes.vertices.min(axis=1)]) - reach
    hi = np.concatenate([shapes.centers + shapes.radii[:, None], shapes.vertices.max(axis=1)]) + reach
    i0, i1 = np.searchsorted(xs, lo[:, 0]), np.searchsorted(xs, hi[:, 0], side="right")
    j0, j1 = np.searchsorted(ys, lo[:, 1]), np.searchsorted(ys, hi[:, 1], side="right")
    n_c = len(shapes.radii)
    for j in range(n_c):
        if i0[j] >= i1[j] or j0[j] >= j1[j]:
            continue
        block = clear[i0[j] : i1[j], j0[j] : j1[j]]
        p = pts[i0[j] : i1[j], j0[j] : j1[j]].reshape(-1, 2)
        d = np.hypot(p[:, 0] - shapes.centers[j, 0], p[:, 1] - shapes.centers[j, 1]) - shapes.radii[j]
        np.minimum(block, d.reshape(block.shape), out=block)
    if len(shapes.edge_counts):
        nx = np.maximum(i1[n_c:] - i0[n_c:], 0)
        ny = np.maximum(j1[n_c:] - j0[n_c:], 0)
        _polygon_pairs(shapes, pts, clear, i0[n_c:], j0[n_c:], nx, ny)
    return clear


def _polygon_pairs(
    shapes: Shapes, pts: Array, clear: Array, i0: np.ndarray, j0: np.ndarray, nx: np.ndarray, ny: np.ndarray
) -> None:
    """``clear`` lowered to each polygon's exact signed distance on its block of cells (``nx × ny`` from
    ``(i0, j0)``), as :func:`~fds_core.geometry.polygon_distance` computes it, in batches of pairs."""
    a = shapes.vertices
    b = np.roll(a, -1, axis=1)
    last = shapes.edge_counts - 1
    rows = np.arange(len(a))
    b[rows, last] = a[rows, 0]  # each polygon's closing edge; padding edges (beyond it) have zero length
    pad = np.arange(a.shape[1])[None, :] > last[:, None]
    b[pad] = a[pad]
    per = nx * ny
    flat = clear.reshape(-1)
    ncol = clear.shape[1]
    q_all = np.nonzero(per)[0]
    start = 0
    while start < len(q_all):  # about 200,000 pairs a batch
        cum = np.cumsum(per[q_all[start:]])
        stop = start + max(int(np.searchsorted(cum, 200_000, side="right")), 1)
        q = np.repeat(q_all[start:stop], per[q_all[start:stop]])
        k = np.arange(len(q)) - np.repeat(
            np.cumsum(per[q_all[start:stop]]) - per[q_all[start:stop]], per[q_all[start:stop]]
        )
        ci = i0[q] + k // ny[q]
        cj = j0[q] + k % ny[q]
        p = pts[ci, cj]
        e = np.einsum("nd,nkd->nk", p, shapes.normals[q]) + shapes.offsets[q]
        depth = e.min(axis=-1)
        out = _point_segment_distance(p[:, None, :], a[q], b[q]).min(axis=-1)
        np.minimum.at(flat, ci * ncol + cj, np.where(depth >= 0, -depth, out))
        start = stop


def _pull(grid: _Grid, points: list[Array], margin: float) -> Array:
    """String pulling: keep a vertex only where the segment from the last kept one would lose the margin."""
    P = np.array(points)
    out = [P[0]]
    i = 0
    n = len(P)
    while i < n - 1:
        # The farthest j whose segment from P[i] keeps the margin, found by doubling then bisection.
        lo, hi = i + 1, i + 1
        stride = 1
        while hi < n - 1:
            j = min(i + stride * 2, n - 1)
            if _clear(grid, P[i], P[j], margin):
                lo = hi = j
                stride *= 2
            else:
                hi = j
                break
        if hi != lo:
            while hi - lo > 1:
                mid = (lo + hi) // 2
                if _clear(grid, P[i], P[mid], margin):
                    lo = mid
                else:
                    hi = mid
        out.append(P[lo])
        i = lo
    return np.array(out)


class PairTests(Protocol):
    """Exact segment tests, pair by pair: whether each ``a[s]``–``b[s]`` keeps a clearance above ``need``."""

    def pairs(self, a: Array, b: Array, need: float) -> NDArray[np.bool_]: ...


def tighten(test: PairTests, path: Array, need: float) -> Array:
    """The polyline pulled tight through its turns: every segment it makes keeps an exact clearance above
    ``need`` (a segment it leaves as it was keeps what it had).

    Each pass drops the interior vertices whose neighbours see each other, then slides every other
    interior vertex (its neighbours held) toward the nearest point of the segment between its neighbours:
    bisection of the slide for the farthest point both its segments clear (:data:`TIGHT_STEPS` steps).
    The path through a vertex is never longer than before (the length along a slide is convex and no
    longer at its end), so passes go on while the path gets shorter by more than :data:`TIGHT_GAIN` of
    its length, at most :data:`TIGHT_PASSES`; a pass visits only the vertices that moved in the last one
    or whose neighbours did.  A vertex stops where a segment grazes a corner at ``need``: the any-angle
    path through a one-cell corridor's turns, which a grid route (cell centres, no corner cut) cannot
    take.  Every point tested lies in the convex hull of ``path``, so tests made for the obstacles near
    ``path`` answer for them all.
    """
    P = np.array(path, dtype=np.float64)
    active = np.ones(len(P), dtype=np.bool_)
    length = _length(P)
    for _ in range(TIGHT_PASSES):
        P, active = _drop(test, P, active, need)
        moved = np.zeros(len(P), dtype=np.bool_)
        for first in (1, 2):
            i = np.arange(first, len(P) - 1, 2)
            i = i[active[i]]
            if len(i):
                P[i], moved[i] = _slide(test, P[i - 1], P[i], P[i + 1], need)
        active = moved.copy()
        active[1:] |= moved[:-1]
        active[:-1] |= moved[1:]
        now = _length(P)
        if not moved.any() or length - now <= TIGHT_GAIN * now:
            break
        length = now
    return _drop(test, P, np.ones(len(P), dtype=np.bool_), need)[0]


def _drop(test: PairTests, P: Array, active: NDArray[np.bool_], need: float) -> tuple[Array, NDArray[np.bool_]]:
    """``P`` without the active interior vertices whose neighbours see each other (every other one, then
    the rest's), and which vertices are active after it (a dropped vertex's neighbours become so)."""
    for first in (1, 2):
        i = np.arange(first, len(P) - 1, 2)
        i = i[active[i]]
        if len(i):
            gone = i[test.pairs(P[i - 1], P[i + 1], need)]
            active = active.copy()
            active[gone - 1] = active[gone + 1] = True
            keep = np.ones(len(P), dtype=np.bool_)
            keep[gone] = False
            P, active = P[keep], active[keep]
    return P, active


def _slide(test: PairTests, a: Array, v: Array, b: Array, need: float) -> tuple[Array, NDArray[np.bool_]]:
    """Each vertex ``v`` moved toward the nearest point of segment ``a``–``b`` as far as bisection finds both
    its segments clear (``v`` itself when no step is), and whether it moved."""
    ab = b - a
    t = np.einsum("ij,ij->i", v - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    d = a + np.clip(t, 0.0, 1.0)[:, None] * ab - v
    lo, hi = np.zeros(len(v)), np.ones(len(v))
    n = len(v)
    for _ in range(TIGHT_STEPS):
        mid = 0.5 * (lo + hi)
        q = v + mid[:, None] * d
        ok = test.pairs(np.concatenate([a, q]), np.concatenate([q, b]), need)
        ok = ok[:n] & ok[n:]
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    return v + lo[:, None] * d, lo > 0


def _length(P: Array) -> float:
    return float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum())


def _clear(grid: _Grid, a: Array, b: Array, margin: float) -> bool:
    """Whether segment ``a``–``b`` keeps half the margin (the grid's own hops keep at least that, less a
    cell)."""
    return bool(grid.clears(a, b, 0.5 * margin + grid.radius)[0])


def resample(poly: Array, nodes: int) -> Array:
    """``nodes`` points along the polyline, its ends kept exactly.

    With at most ``nodes`` vertices, every vertex is kept and the other nodes are shared out among the
    segments by length (largest remainders), evenly spaced in each: the result *is* the polyline, so it
    keeps its clearance.  With more, ``nodes`` points evenly spaced by arc length.
    """
    poly = np.asarray(poly, dtype=np.float64)
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if cum[-1] == 0:
        return np.repeat(poly[:1], nodes, axis=0)
    if len(poly) <= nodes:
        extra = nodes - len(poly)
        share = extra * seg / cum[-1]
        counts = np.floor(share).astype(int)
        for i in np.argsort(-(share - counts))[: extra - int(counts.sum())]:
            counts[i] += 1
        parts = [poly[:1]]
        for i, c in enumerate(counts.tolist()):
            t = np.arange(1, c + 2)[:, None] / (c + 1)
            parts.append(poly[i] + t * (poly[i + 1] - poly[i]))
        out = np.concatenate(parts)
        out[-1] = poly[-1]
        return out
    s = np.linspace(0.0, cum[-1], nodes)
    out = np.stack([np.interp(s, cum, poly[:, 0]), np.interp(s, cum, poly[:, 1])], axis=1)
    out[0], out[-1] = poly[0], poly[-1]
    return out


def _compiled() -> ModuleType:
    """The kernel's compiled exact geometry and A* (imports numba: only for a field on the kernel)."""
    from .kernel import exact

    return exact
