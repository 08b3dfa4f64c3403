"""Exact geometry of the obstacles: signed distances, clearance and penetration of a path.

Obstacles are compiled once into arrays (:class:`Shapes`): circles as centres
and radii, rectangles and convex polygons as padded arrays of half-planes
``n·p + b >= 0`` (unit inward normals ``n``) and of their vertices.  Every
function here is vectorised over points or segments and over obstacles, and is
exact: the planner's ``min_clearance`` and ``collision_free`` come from here,
never from the neural energy.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .scenario import Circle, Obstacle, Scenario

Array = NDArray[np.float64]

#: Offset of the padding half-planes: always satisfied, never the nearest edge.
_PAD_OFFSET = 1.0e300


@dataclass(frozen=True, eq=False)
class Shapes:
    """Obstacles as arrays, in two groups; ``order`` maps them back to scenario order.

    Compared and hashed by identity (the kernel keeps its copy of a ``Shapes`` in a weak dictionary)."""

    centers: Array  # (C, 2)
    radii: Array  # (C,)
    normals: Array  # (P, K, 2) unit inward normals, zero for padding
    offsets: Array  # (P, K) so that n·p + b >= 0 inside; +huge for padding
    vertices: Array  # (P, K, 2) counter-clockwise, padded with the last vertex
    edge_counts: NDArray[np.int64]  # (P,)
    circle_index: NDArray[np.int64]  # scenario position of each circle
    polygon_index: NDArray[np.int64]  # scenario position of each polygon

    @property
    def count(self) -> int:
        return len(self.radii) + len(self.edge_counts)

    def take(
        self,
        c: NDArray[np.bool_],
        q: NDArray[np.bool_],
        circle_index: NDArray[np.int64] | None = None,
        polygon_index: NDArray[np.int64] | None = None,
    ) -> Shapes:
        """The circles ``c`` and polygons ``q`` (masks) of these obstacles, at the scenario positions
        ``circle_index``/``polygon_index`` (default: the positions they have here)."""
        return Shapes(
            centers=self.centers[c],
            radii=self.radii[c],
            normals=self.normals[q],
            offsets=self.offsets[q],
            vertices=self.vertices[q],
            edge_counts=self.edge_counts[q],
            circle_index=self.circle_index[c] if circle_index is None else circle_index,
            polygon_index=self.polygon_index[q] if polygon_index is None else polygon_index,
        )

    def to_scenario_order(self, circle_part: Array, polygon_part: Array) -> Array:
        """Join per-circle and per-polygon columns (last axis) in scenario order."""
        shape = (*circle_part.shape[:-1], self.count)
        out = np.empty(shape, dtype=np.float64)
        out[..., self.circle_index] = circle_part
        out[..., self.polygon_index] = polygon_part
        return out

    def bounding_radius(self) -> Array:
        """Per obstacle (scenario order): a centre and the radius of a disc holding it."""
        rc = self.radii
        if len(self.edge_counts):
            centroid = self.polygon_centroids()
            d = np.linalg.norm(self.vertices - centroid[:, None, :], axis=-1).max(axis=1)
        else:
            d = np.zeros(0)
        return self.to_scenario_order(rc, d)

    def polygon_centroids(self) -> Array:
        """Each polygon's vertex mean (its padding left out)."""
        real = np.arange(self.vertices.shape[1])[None, :] < self.edge_counts[:, None]
        return (self.vertices * real[..., None]).sum(axis=1) / np.maximum(self.edge_counts, 1)[:, None]


def min_width(shapes: Shapes) -> Array:
    """Each obstacle's thinnest extent (scenario order): a circle's diameter, a polygon's minimum width."""
    # (polygon, vertex, edge) distances; padding vertices repeat the last one, padding edges are left out.
    e = shapes.vertices @ shapes.normals.transpose(0, 2, 1) + shapes.offsets[:, None, :]
    real = np.arange(shapes.normals.shape[1])[None, :] < shapes.edge_counts[:, None]
    widths = np.where(real, e.max(axis=1), np.inf).min(axis=1) if len(e) else np.zeros(0)
    return shapes.to_scenario_order(2 * shapes.radii, widths)


def box_vertices(centres: Array, sizes: Array) -> Array:
    """Axis-aligned rectangles as (R, 4, 2) vertices, counter-clockwise from the bottom-left corner."""
    c = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    h = np.asarray(sizes, dtype=np.float64).reshape(-1, 2) / 2
    signs = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    return c[:, None, :] + signs[None] * h[:, None, :]  # type: ignore[no-any-return]


def compile_shapes(obstacles: Sequence[Obstacle], boxes: tuple[Array, Array] | None = None) -> Shapes:
    """Circles as circles; every other shape as the convex polygon it gives (:meth:`Shape.polygon`);
    ``boxes`` (centres, sizes: a map's rectangles) as polygons after them, in that order."""
    circles = [(i, ob) for i, ob in enumerate(obstacles) if isinstance(ob, Circle)]
    polys = [(i, v) for i, ob in enumerate(obstacles) if (v := ob.polygon()) is not None]
    if len(circles) + len(polys) != len(obstacles):
        raise TypeError("an obstacle is neither a circle nor a convex polygon: compile_shapes has no arrays for it")
    box_v = box_vertices(*boxes) if boxes is not None else np.zeros((0, 4, 2))
    R = len(box_v)
    k_max = max(max((len(v) for _, v in polys), default=3), 4 if R else 3)
    P = len(polys) + R
    verts = np.zeros((P, k_max, 2))
    counts = np.array([len(v) for _, v in polys] + [4] * R, dtype=np.int64)
    for j, (_, v) in enumerate(polys):
        verts[j, : counts[j]] = v
        verts[j, counts[j] :] = v[-1]
    if R:
        verts[len(polys) :, :4] = box_v
        verts[len(polys) :, 4:] = box_v[:, 3:4]
    normals = np.zeros((P, k_max, 2))
    offsets = np.full((P, k_max), _PAD_OFFSET)
    if P:  # every polygon's edges at once: edge k runs from vertex k to vertex k + 1 (mod its count)
        real = np.arange(k_max)[None, :] < counts[:, None]
        nxt = (np.arange(k_max)[None, :] + 1) % counts[:, None]
        E = verts[np.arange(P)[:, None], nxt] - verts  # edge vectors, counter-clockwise
        n = np.stack([-E[..., 1], E[..., 0]], axis=-1)  # left of each edge: inward
        length = np.sqrt(n[..., 0] * n[..., 0] + n[..., 1] * n[..., 1])
        normals = np.where(real[..., None], n / np.where(real, length, 1.0)[..., None], 0.0)
        offsets = np.where(real, -(normals[..., 0] * verts[..., 0] + normals[..., 1] * verts[..., 1]), _PAD_OFFSET)
    M = len(obstacles)
    return Shapes(
        centers=np.array([ob.center for _, ob in circles], dtype=np.float64).reshape(-1, 2),
        radii=np.array([ob.radius for _, ob in circles], dtype=np.float64),
        normals=normals,
        offsets=offsets,
        vertices=verts,
        edge_counts=counts,
        circle_index=np.array([i for i, _ in circles], dtype=np.int64),
        polygon_index=np.array([i for i, _ in polys] + list(range(M, M + R)), dtype=np.int64),
    )


def scenario_shapes(scenario: Scenario) -> Shapes:
    """Everything ``scenario`` asks the robot to avoid, compiled: its own obstacles (in their order), then
    its map's rectangles (:meth:`Scenario.map_boxes`)."""
    return compile_shapes(scenario.obstacles, scenario.map_boxes() if scenario.map is not None else None)


def grown(shapes: Shapes, r: float) -> Shapes:
    """Every obstacle grown by ``r``, as the energy sees them for a robot of radius ``r``: a circle's radius
    plus ``r``; a polygon's edges moved out by ``r``, its vertices where the moved edges meet (the mitred
    outline, which holds the rounded Minkowski sum: conservative at the corners, exact along the edges).
    The exact clearance is measured on the obstacles themselves, less ``r`` (docs/maps.md)."""
    if r == 0:
        return shapes
    P, K = shapes.normals.shape[:2]
    offsets = shapes.offsets.copy()
    verts = shapes.vertices.copy()
    if P:
        counts = shapes.edge_counts
        real = np.arange(K)[None, :] < counts[:, None]
        offsets = np.where(real, shapes.offsets + r, _PAD_OFFSET)
        prev = (np.arange(K)[None, :] - 1) % counts[:, None]  # vertex k joins edges k - 1 and k
        n_k = shapes.normals
        n_p = shapes.normals[np.arange(P)[:, None], prev]
        dot = n_k[..., 0] * n_p[..., 0] + n_k[..., 1] * n_p[..., 1]
        move = -(n_k + n_p) / np.where(real, 1.0 + dot, 1.0)[..., None]
        verts = np.where(real[..., None], shapes.vertices + r * move, 0.0)
        last = verts[np.arange(P), counts - 1]
        verts = np.where(real[..., None], verts, last[:, None, :])
    return Shapes(
        centers=shapes.centers,
        radii=shapes.radii + r,
        normals=shapes.normals,
        offsets=offsets,
        vertices=verts,
        edge_counts=shapes.edge_counts,
        circle_index=shapes.circle_index,
        polygon_index=shapes.polygon_index,
    )


def edge_values(shapes: Shapes, points: Array) -> Array:
    """``n·p + b`` for every point, polygon and edge: (n, P, K); the signed distance to each edge line."""
    return np.einsum("nd,pkd->npk", points, shapes.normals) + shapes.offsets[None]


def _point_segment_distance(p: Array, a: Array, b: Array) -> Array:
    """Distance from points ``p`` to segments ``a``–``b`` (broadcasting, last axis 2).

    Written out per coordinate (no einsum or norm over the short last axis: several times faster on the
    large broadcasts :func:`path_clearance` makes).
    """
    px, py = p[..., 0], p[..., 1]
    ax, ay = a[..., 0], a[..., 1]
    abx, aby = b[..., 0] - ax, b[..., 1] - ay
    denom = abx * abx + aby * aby
    t = ((px - ax) * abx + (py - ay) * aby) / np.where(denom > 0, denom, 1.0)
    t = np.clip(t, 0.0, 1.0)
    dx = px - (ax + t * abx)
    dy = py - (ay + t * aby)
    return np.sqrt(dx * dx + dy * dy)  # type: ignore[no-any-return]


def signed_distance(shapes: Shapes, points: Array) -> Array:
    """Exact signed distance from each point to each obstacle's boundary: (n, M), negative inside."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    dc = np.linalg.norm(points[:, None, :] - shapes.centers[None], axis=-1) - shapes.radii[None]
    if len(shapes.edge_counts):
        a, b = _polygon_edges(shapes)
        dp = _polygon_signed(points, shapes.normals, shapes.offsets, a, b)
    else:
        dp = np.zeros((len(points), 0))
    return shapes.to_scenario_order(dc, dp)


def polygon_distance(shapes: Shapes, k: int, points: Array) -> Array:
    """Exact signed distance from ``points`` (n, 2) to polygon ``k`` alone (negative inside): (n,), the same
    values as its column of :func:`signed_distance`."""
    m = int(shapes.edge_counts[k])
    a = shapes.vertices[k : k + 1, :m]
    b = np.roll(a, -1, axis=1)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    return _polygon_signed(pts, shapes.normals[k : k + 1, :m], shapes.offsets[k : k + 1, :m], a, b)[:, 0]


def _polygon_signed(points: Array, normals: Array, offsets: Array, a: Array, b: Array) -> Array:
    """The polygon signed distance: (n, P) from points (n, 2) to polygons given by their edges' normals
    (P, K, 2) and offsets (P, K) and their edges as segments ``a``–``b`` (P, K, 2).  Inside, minus the depth
    (the least distance to an edge line); outside, the distance to the nearest edge."""
    e = np.einsum("nd,pkd->npk", points, normals) + offsets[None]  # (n, P, K): each edge line's distance
    inside_depth = e.min(axis=-1)  # >= 0 inside
    outside = _point_segment_distance(points[:, None, None, :], a[None], b[None]).min(axis=-1)
    return np.where(inside_depth >= 0, -inside_depth, outside)  # type: ignore[no-any-return]


def _polygon_edges(shapes: Shapes) -> tuple[Array, Array]:
    """Each polygon's edges as segments ``a[k]``–``b[k]``; padding edges have zero length."""
    a = shapes.vertices
    b = np.roll(shapes.vertices, -1, axis=1)
    for j, k in enumerate(shapes.edge_counts):
        b[j, k - 1] = a[j, 0]
        b[j, k:] = a[j, k - 1]
    return a, b


def penetration_length(shapes: Shapes, A: Array, B: Array) -> Array:
    """Length of each segment ``A[s]``–``B[s]`` that lies inside each obstacle: (s, M).

    Circles by the chord of the segment's line; polygons by Cyrus–Beck clipping
    against their half-planes.  Zero exactly when the segment stays outside (it
    may touch).
    """
    A = np.asarray(A, dtype=np.float64).reshape(-1, 2)
    B = np.asarray(B, dtype=np.float64).reshape(-1, 2)
    D = B - A
    seg_len = np.linalg.norm(D, axis=-1)
    # Circles: |A + tD - c|^2 = r^2.
    F = A[:, None, :] - shapes.centers[None]  # (s, C, 2)
    a = np.einsum("sd,sd->s", D, D)[:, None]
    bq = 2 * np.einsum("scd,sd->sc", F, D)
    c = np.einsum("scd,scd->sc", F, F) - shapes.radii[None] ** 2
    disc = bq * bq - 4 * a * c
    safe_a = np.where(a > 0, a, 1.0)
    root = np.sqrt(np.maximum(disc, 0.0))
    t0 = np.clip((-bq - root) / (2 * safe_a), 0.0, 1.0)
    t1 = np.clip((-bq + root) / (2 * safe_a), 0.0, 1.0)
    circ = np.where((disc > 0) & (a > 0), (t1 - t0), 0.0) * seg_len[:, None]
    # A zero-length segment inside a circle has no length inside it either.
    if len(shapes.edge_counts):
        eA = edge_values(shapes, A)  # (s, P, K): value at t=0
        slope = np.einsum("sd,pkd->spk", D, shapes.normals)  # d/dt of n·p + b
        poly = _inside_fraction(eA, slope) * seg_len[:, None]
    else:
        poly = np.zeros((len(A), 0))
    return shapes.to_scenario_order(circ, poly)


def _inside_fraction(e0: Array, slope: Array) -> Array:
    """Cyrus–Beck clipping: the fraction of a segment ``A + t(B - A)``, ``t`` in [0, 1], inside a convex
    polygon, from each edge's value at ``A`` (``e0 = n·A + b``, inside where positive) and its slope in
    ``t`` (``n·(B - A)``); the edges along the last axis.  The segment is inside where
    ``e0 + t·slope >= 0`` for every edge."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t_cross = -e0 / slope
    enter = np.where(slope > 0, t_cross, -np.inf)  # becomes inside after t_cross
    leave = np.where(slope < 0, t_cross, np.inf)  # stops being inside after t_cross
    blocked = ((slope == 0) & (e0 < 0)).any(axis=-1)  # parallel to an edge, outside it
    t_in = np.maximum(enter.max(axis=-1), 0.0)
    t_out = np.minimum(leave.min(axis=-1), 1.0)
    return np.where(blocked, 0.0, np.maximum(t_out - t_in, 0.0))


def _segment_segment_distance(a0: Array, a1: Array, b0: Array, b1: Array) -> Array:
    """Distance between segments (broadcasting); zero when they cross."""
    d = np.minimum(
        np.minimum(_point_segment_distance(a0, b0, b1), _point_segment_distance(a1, b0, b1)),
        np.minimum(_point_segment_distance(b0, a0, a1), _point_segment_distance(b1, a0, a1)),
    )

    def orient(p: Array, q: Array, r: Array) -> Array:
        return (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])

    o1, o2 = orient(a0, a1, b0), orient(a0, a1, b1)
    o3, o4 = orient(b0, b1, a0), orient(b0, b1, a1)
    crossing = (o1 * o2 < 0) & (o3 * o4 < 0)
    return np.where(crossing, 0.0, d)


def segment_clearance(shapes: Shapes, A: Array, B: Array) -> Array:
    """Exact minimum signed distance over each segment to each obstacle: (s, M).

    Positive: the distance between the segment and the obstacle.  Negative: the
    segment enters the obstacle, and the value is minus the greatest depth it
    reaches (signed distance is convex on a convex obstacle, so its minimum
    over a segment is found at an end or where two edge distances tie).
    """
    A = np.asarray(A, dtype=np.float64).reshape(-1, 2)
    B = np.asarray(B, dtype=np.float64).reshape(-1, 2)
    dc = _point_segment_distance(shapes.centers[None], A[:, None], B[:, None]) - shapes.radii[None]
    S = len(A)
    if len(shapes.edge_counts):
        a, b = _polygon_edges(shapes)
        out = _segment_segment_distance(A[:, None, None], B[:, None, None], a[None], b[None]).min(axis=-1)
        pen = penetration_length(shapes, A, B)[:, shapes.polygon_index]
        dp = out.copy()
        hit_s, hit_p = np.nonzero((pen > 0) | _end_inside(shapes, A, B))
        for s, p in zip(hit_s.tolist(), hit_p.tolist(), strict=False):
            dp[s, p] = -_max_depth_on_segment(shapes, p, A[s], B[s])
    else:
        dp = np.zeros((S, 0))
    return shapes.to_scenario_order(dc, dp)


def segments_clear(shapes: Shapes, A: Array, B: Array, need: float = 0.0) -> NDArray[np.bool_]:
    """Whether each segment ``A[s]``–``B[s]`` keeps a distance above ``need`` (≥ 0) from every obstacle: the same
    answer as ``segment_clearance(shapes, A, B).min(axis=1) > need``, for less.

    Only distances are needed (a segment that enters an obstacle is at distance 0), and only to the polygons
    whose bounding disc (about the vertex mean) the segment comes within ``need`` of.
    """
    A = np.asarray(A, dtype=np.float64).reshape(-1, 2)
    B = np.asarray(B, dtype=np.float64).reshape(-1, 2)
    ok = np.ones(len(A), dtype=np.bool_)
    if len(shapes.radii):
        dc = _point_segment_distance(shapes.centers[None], A[:, None], B[:, None]) - shapes.radii[None]
        ok &= (dc > need).all(axis=1)
    if len(shapes.edge_counts) == 0:
        return ok
    centroid = shapes.polygon_centroids()
    R = np.linalg.norm(shapes.vertices - centroid[:, None, :], axis=-1).max(axis=1)
    d = _point_segment_distance(centroid[None], A[:, None], B[:, None])  # (s, P)
    s_idx, p_idx = np.nonzero(ok[:, None] & (d - R[None] <= need))
    if len(s_idx) == 0:
        return ok
    a, b = _polygon_edges(shapes)
    As, Bs = A[s_idx], B[s_idx]
    dist = _segment_segment_distance(As[:, None], Bs[:, None], a[p_idx], b[p_idx]).min(axis=-1)
    inside = (np.einsum("hd,hkd->hk", As, shapes.normals[p_idx]) + shapes.offsets[p_idx]).min(axis=-1) >= 0
    bad = inside | (dist <= need)
    ok[s_idx[bad]] = False
    return ok


def _end_inside(shapes: Shapes, A: Array, B: Array) -> NDArray[np.bool_]:
    """Whether an end of each segment lies strictly inside each polygon: (s, P)."""
    eA = edge_values(shapes, A).min(axis=-1)
    eB = edge_values(shapes, B).min(axis=-1)
    return (eA > 0) | (eB > 0)


def _max_depth_on_segment(shapes: Shapes, p: int, a: Array, b: Array) -> float:
    """max over t in [0, 1] of min_k e_k(a + t(b - a)) for polygon ``p``: the deepest point's depth."""
    k = int(shapes.edge_counts[p])
    n = shapes.normals[p, :k]
    off = shapes.offsets[p, :k]
    d = b - a
    e0 = n[:, 0] * a[0] + n[:, 1] * a[1] + off  # written out, not n @ a: a BLAS may fuse it, and the kernel
    s = n[:, 0] * d[0] + n[:, 1] * d[1]  # computes the same sums operation by operation (to the bit)
    ts = [0.0, 1.0]
    for i in range(k):
        for j in range(i + 1, k):
            if s[i] != s[j]:
                t = (e0[j] - e0[i]) / (s[i] - s[j])
                if 0.0 < t < 1.0:
                    ts.append(float(t))
    t_arr = np.array(ts)
    depth = (e0[None, :] + t_arr[:, None] * s[None, :]).min(axis=1)
    return float(max(depth.max(), 0.0))


def path_clearance(shapes: Shapes, path: Array) -> float:
    """The path polyline's exact minimum signed distance to any obstacle (inf with none).

    The same value as ``segment_clearance(...).min()``, computed only where it can be attained: a polygon
    lies in the disc of radius ``R`` about its centroid ``c``, so a segment's clearance to it is at least
    ``dist(segment, c) - R`` and at most ``dist(segment, c)``; segments whose lower bound exceeds the
    smallest upper bound over the path cannot hold the minimum and are left out.
    """
    path = np.asarray(path, dtype=np.float64)
    if shapes.count == 0:
        return float("inf")
    if len(path) == 1:
        return float(signed_distance(shapes, path).min())
    A, B = path[:-1], path[1:]
    best = np.inf
    if len(shapes.radii):
        dc = _point_segment_distance(shapes.centers[None], A[:, None], B[:, None]) - shapes.radii[None]
        best = float(dc.min())  # exact for circles
    if len(shapes.edge_counts) == 0:
        return best
    centroid = shapes.polygon_centroids()
    R = np.linalg.norm(shapes.vertices - centroid[:, None, :], axis=-1).max(axis=1)
    d = _point_segment_distance(centroid[None], A[:, None], B[:, None])  # (s, P)
    upper = min(best, float(d.min()))
    s_idx, p_idx = np.nonzero((d - R[None]) <= upper)
    if len(s_idx) == 0:
        return best  # a circle is nearer than any polygon can be
    return min(best, float(_pair_polygon_clearance(shapes, A, B, s_idx, p_idx).min()))


def _pair_polygon_clearance(shapes: Shapes, A: Array, B: Array, s_idx: np.ndarray, p_idx: np.ndarray) -> Array:
    """:func:`segment_clearance` of segment ``s_idx[h]`` to polygon ``p_idx[h]``, pair by pair: (pairs,)."""
    a, b = _polygon_edges(shapes)
    As, Bs = A[s_idx], B[s_idx]
    out = _segment_segment_distance(As[:, None], Bs[:, None], a[p_idx], b[p_idx]).min(axis=-1)
    n, off = shapes.normals[p_idx], shapes.offsets[p_idx]  # (h, K, 2), (h, K)
    eA = np.einsum("hd,hkd->hk", As, n) + off
    eB = np.einsum("hd,hkd->hk", Bs, n) + off
    slope = np.einsum("hd,hkd->hk", Bs - As, n)
    pen = _inside_fraction(eA, slope) * np.linalg.norm(Bs - As, axis=-1)
    hit = (pen > 0) | (eA.min(axis=-1) > 0) | (eB.min(axis=-1) > 0)
    for h in np.nonzero(hit)[0].tolist():
        out[h] = -_max_depth_on_segment(shapes, int(p_idx[h]), As[h], Bs[h])
    return out


def path_length(path: Array) -> float:
    path = np.asarray(path, dtype=np.float64)
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
