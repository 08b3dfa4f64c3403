"""A uniform grid of buckets over the obstacles' support boxes: which obstacles can reach a point.

With a support (``PlannerSettings.support``) each obstacle's energy, and its interior ramp, is exactly 0
outside its support box (:func:`support_boxes`: the obstacle grown by ``support·T``, its box).
A point therefore needs only the obstacles whose support box meets it.  This module lays a grid of square
buckets over the boxes (built once per field) and lists, in each bucket, the obstacles whose box meets it,
in ascending order; a point or a small box looks up its buckets instead of every obstacle, so the cost of an
evaluation grows with the obstacles near it, not with all of them.

Both engines use it and keep their values: the kernel (:func:`fds_core.kernel.density._acc_block`) still
tests each listed obstacle's box and sums the same obstacles in the same order as without the index (the
same bits); the numpy engine (:func:`sparse_density`) sums each point's listed obstacles in scenario order,
the others adding exactly 0, so its values differ from the dense sum only in the order of the additions
(numpy's pairwise sum over all ``M`` columns against a sequential sum over the listed ones).

Nothing here imports numba.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any, NamedTuple

import numpy as np

from . import budget
from .geometry import Array, Shapes

#: Fewer obstacles than this: no index (a scan of every box costs less than the look-up).
INDEX_MIN = 32
#: Buckets per obstacle aimed at, and at most this many buckets in all.
BUCKETS_PER_OBSTACLE = 2.0
MAX_BUCKETS = 1 << 18
#: The buckets' lists hold at most this many entries per obstacle (larger buckets otherwise).
MAX_ENTRIES_PER_OBSTACLE = 24


class Index(NamedTuple):
    """Buckets over the plane: bucket ``(ix, iy)`` (flat ``iy·nx + ix``) is the square
    ``[x0 + ix/inv, x0 + (ix+1)/inv) × [y0 + iy/inv, …)``, the outer ones reaching to infinity; its
    obstacles are ``idx[start[b]:start[b + 1]]``, ascending.  ``geo = (x0, y0, inv, nx, ny)``; no index:
    ``nx = 0`` (and ``start`` one entry)."""

    geo: Array  # (5,) float64
    start: np.ndarray  # int64 (nx·ny + 1,)
    idx: np.ndarray  # int64 entries


def support_boxes(
    shapes: Shapes,
    T: float,
    unit: float,
    support: float,
    slope: float,
    circle_form: str,
    size: float,
    mitred: bool = False,
) -> Array:
    """Each obstacle's support box (M, 4: x0, y0, x1, y1; circles first, then polygons, as the kernel counts
    them): outside it the obstacle's density is 0 (the support's rescaled second layer, and the interior
    ramp beyond ``T``), grown by a hair more than the support so that rounding never leaves a point outside
    with a positive value.

    A polygon's box is its vertices' box grown by the support, which is what the kernel sums over.  With
    ``mitred`` it also holds the polygon grown with mitred corners (:func:`_mitred_box`): the numpy formula's
    interior ramp (``max(0, 1 + min_k e_k / T)``, the least edge distance) stays positive past an acute
    corner farther than that, up to ``T / sin(θ/2)`` from the vertex, so the index's boxes are these (a
    superset: the kernel still tests its own box)."""
    sh = shapes
    nc, npoly = len(sh.radii), len(sh.edge_counts)
    boxes = np.empty((nc + npoly, 4))
    pad = (1.0 + 1e-6) * max(support, 1.0 if slope > 0 else 0.0) * T + 1e-9 * size
    r = sh.radii
    if circle_form == "boundary":
        radius = r + pad
    else:  # u = a − d²·b falls below σ(−support) beyond this distance
        a = unit * r if circle_form == "literal" else r * r
        radius = np.sqrt(np.maximum(a - unit * unit * (1.0 / (1.0 + math.exp(support))), 0.0)) * (1 + 1e-6)
        if slope > 0:
            radius = np.maximum(radius, r + (1.0 + 1e-6) * T)
        radius = radius + 1e-9 * size
    boxes[:nc, 0:2] = sh.centers - radius[:, None]
    boxes[:nc, 2:4] = sh.centers + radius[:, None]
    if npoly:  # (padding repeats a polygon's last vertex: it changes neither bound)
        boxes[nc:, 0:2] = sh.vertices.min(axis=1) - pad
        boxes[nc:, 2:4] = sh.vertices.max(axis=1) + pad
        if mitred:
            lo, hi = _mitred_box(sh, pad)
            boxes[nc:, 0:2] = np.minimum(boxes[nc:, 0:2], lo)
            boxes[nc:, 2:4] = np.maximum(boxes[nc:, 2:4], hi)
    return boxes


def _mitred_box(sh: Shapes, pad: float) -> tuple[Array, Array]:
    """Each polygon's box once its edge lines are moved ``pad`` outwards: (P, 2) lower and upper corners.

    A polygon's energy and ramp are positive only where every edge's signed distance exceeds ``−pad``
    (``o > 0`` needs each ``u_k > σ(−support)``; the ramp, the least distance above ``−T``): inside the
    polygon grown by ``pad`` with mitred corners, which at an acute corner reaches ``pad / sin(θ/2)`` past the
    vertex, beyond the vertices' box grown by ``pad``.
    """
    n = sh.normals
    n_prev = np.roll(n, 1, axis=1)  # edge k − 1 meets edge k at vertex k (vertex k starts edge k)
    n_prev[:, 0] = n[np.arange(len(n)), np.clip(sh.edge_counts - 1, 0, None)]
    cos = 1.0 + (n_prev * n).sum(axis=-1)
    real = (np.arange(n.shape[1])[None, :] < sh.edge_counts[:, None]) & (cos > 1e-12)
    # the mitred corner: t with n_prev·t = n·t = −pad
    t = -pad * (n_prev + n) / np.where(real, cos, 1.0)[..., None]
    w = sh.vertices + np.where(real[..., None], t, 0.0)
    lo, hi = w.min(axis=1), w.max(axis=1)
    return lo - 1e-12 * (np.abs(lo) + pad), hi + 1e-12 * (np.abs(hi) + pad)


def no_index() -> Index:
    return Index(np.zeros(5), np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64))


def _ranges(lo: Array, hi: Array, x0: float, inv: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The first and last bucket (clamped) each interval ``[lo, hi]`` meets along one axis."""
    a = np.clip(np.floor((lo - x0) * inv), 0, n - 1).astype(np.int64)
    b = np.clip(np.floor((hi - x0) * inv), 0, n - 1).astype(np.int64)
    return a, b


def build_index(boxes: Array, least: int = INDEX_MIN) -> Index:
    """The index of ``boxes`` (M, 4: x0, y0, x1, y1, obstacle ``j`` in row ``j``); :func:`no_index` for fewer
    than ``least`` boxes (:data:`INDEX_MIN`; a map's field asks for one whatever its count) or any box
    unbounded (no support: every obstacle reaches everywhere)."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    M = len(boxes)
    if M < max(least, 1) or not np.isfinite(boxes).all():
        return no_index()
    x0, y0 = float(boxes[:, 0].min()), float(boxes[:, 1].min())
    w = max(float(boxes[:, 2].max()) - x0, 1e-300)
    h = max(float(boxes[:, 3].max()) - y0, 1e-300)
    target = min(BUCKETS_PER_OBSTACLE * M, MAX_BUCKETS)
    side = math.sqrt(w * h / target)
    side = max(side, max(w, h) / math.sqrt(MAX_BUCKETS))
    while True:
        inv = 1.0 / side
        nx = min(max(math.ceil(w * inv), 1), 1 << 15)
        ny = min(max(math.ceil(h * inv), 1), 1 << 15)
        ax, bx = _ranges(boxes[:, 0], boxes[:, 2], x0, inv, nx)
        ay, by = _ranges(boxes[:, 1], boxes[:, 3], y0, inv, ny)
        cx, cy = bx - ax + 1, by - ay + 1
        total = int((cx * cy).sum())
        if total <= MAX_ENTRIES_PER_OBSTACLE * M or (nx == 1 and ny == 1):
            break
        side *= 1.5
    per = cx * cy
    owner = np.repeat(np.arange(M, dtype=np.int64), per)
    k = np.arange(total, dtype=np.int64) - np.repeat(np.cumsum(per) - per, per)  # rank within its obstacle
    ix = ax[owner] + k % cx[owner]
    iy = ay[owner] + k // cx[owner]
    bucket = iy * nx + ix
    order = np.lexsort((owner, bucket))  # by bucket, then obstacle ascending
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    np.cumsum(np.bincount(bucket, minlength=nx * ny), out=start[1:])
    geo = np.array([x0, y0, inv, float(nx), float(ny)])
    return Index(geo, start, np.ascontiguousarray(owner[order]))


def point_buckets(index: Index, pts: Array) -> np.ndarray:
    """Each point's bucket (flat index)."""
    x0, y0, inv, nx, ny = index.geo
    ix = np.clip(np.floor((pts[:, 0] - x0) * inv), 0, nx - 1).astype(np.int64)  # as _ranges, once a point
    iy = np.clip(np.floor((pts[:, 1] - y0) * inv), 0, ny - 1).astype(np.int64)
    return iy * int(nx) + ix


def point_pairs(index: Index, pts: Array) -> tuple[np.ndarray, np.ndarray]:
    """Every (point, obstacle) pair whose obstacle's box may hold the point: two int64 arrays, by point and
    then obstacle ascending."""
    b = point_buckets(index, pts)
    lo, hi = index.start[b], index.start[b + 1]
    count = hi - lo
    total = int(count.sum())
    pt = np.repeat(np.arange(len(pts), dtype=np.int64), count)
    at = np.arange(total, dtype=np.int64) + np.repeat(lo - (np.cumsum(count) - count), count)  # lo[pt] + rank
    return pt, index.idx[at]


def _sigmoid(x: Array) -> Array:
    with np.errstate(over="ignore"):
        return 1.0 / (1.0 + np.exp(-x))  # type: ignore[no-any-return]


def sparse_layers(field: Any, pts: Array, index: Index) -> tuple[np.ndarray, Array, Array]:
    """Each (point, obstacle) pair the index lists whose box holds the point: its point, its second layer's
    ``o`` (support rescaled) and its depth — the values :meth:`EnergyField._layers` gives that pair; the
    obstacles are numbered as the kernel's (circles, then polygons).  A listed obstacle whose box misses the
    point would add exactly 0 and is left out.  ``field``: an :class:`~fds_core.energy.EnergyField` (its
    ``index_boxes``, the boxes ``index`` was built of)."""
    sh = field.shapes
    nc = len(sh.radii)
    pt, j = point_pairs(index, pts)
    box = field.index_boxes
    px, py = pts[pt, 0], pts[pt, 1]
    inside = (box[:, 0][j] <= px) & (px <= box[:, 2][j]) & (box[:, 1][j] <= py) & (py <= box[:, 3][j])
    pt, j, px, py = pt[inside], j[inside], px[inside], py[inside]
    if nc == 0:  # polygons alone (a map's rectangles): no masks
        o, depth = _polygon_pairs(field, j, px, py)
        return pt, o, depth
    o = np.empty(len(pt))
    depth = np.empty(len(pt))
    is_c = j < nc
    if is_c.any():
        o[is_c], depth[is_c] = _circle_pairs(field, j[is_c], px[is_c], py[is_c])
    is_p = ~is_c
    if is_p.any():
        o[is_p], depth[is_p] = _polygon_pairs(field, j[is_p] - nc, px[is_p], py[is_p])
    return pt, o, depth


def _circle_pairs(field: Any, c: np.ndarray, px: Array, py: Array) -> tuple[Array, Array]:
    """Circle ``c[i]``'s ``o`` and depth at ``(px[i], py[i])``."""
    sh = field.shapes
    d2 = (px - sh.centers[c, 0]) ** 2 + (py - sh.centers[c, 1]) ** 2
    d = np.sqrt(d2)
    form = field.settings.circle_form
    if form == "boundary":
        u = _sigmoid((sh.radii[c] - d) / field.T)
    elif form == "literal":
        u = sh.radii[c] / field.unit - d2 / field.unit**2
    else:
        u = (sh.radii[c] ** 2 - d2) / field.unit**2
    return field._rescale(_sigmoid((u - 0.5) / field.tau)), sh.radii[c] - d


def _polygon_pairs(field: Any, q: np.ndarray, px: Array, py: Array) -> tuple[Array, Array]:
    """Polygon ``q[i]``'s ``o`` and depth at ``(px[i], py[i])``."""
    sh = field.shapes
    nx, ny, off = sh.normals[..., 0], sh.normals[..., 1], sh.offsets
    usum = depth = np.zeros(len(q))
    for k in range(nx.shape[1]):  # edge by edge (a reduction over a short last axis costs more)
        e = nx[q, k] * px + ny[q, k] * py + off[q, k]
        u = _sigmoid(e / field.T)
        usum, depth = (u, e) if k == 0 else (usum + u, np.minimum(depth, e))
    return field._rescale(_sigmoid((usum - field._sigma_o_poly) / field.tau)), depth


def sparse_density(field: Any, points: Array, slope: float) -> Array | None:
    """``Σ_j o_j + slope·Σ_j ramp_j`` at each point over the obstacles the field's index lists there (the
    others add exactly 0), or ``None`` when the field has no index (few obstacles, or no support).
    ``field``: an :class:`~fds_core.energy.EnergyField` (its ``support_index``).

    In chunks of whole points whose (point, obstacle) pairs stay within :mod:`fds_core.budget`'s bound (a
    point's pairs are summed in the same order whatever the chunks, so they change no bit)."""
    index = field.support_index
    if index.geo[3] == 0:
        return None
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    g = np.zeros(len(pts))
    for part in _pair_chunks(index, pts, pair_bytes(field)):
        p = pts[part]
        pt, o, depth = sparse_layers(field, p, index)
        g[part] = np.bincount(pt, weights=o, minlength=len(p))
        if slope > 0:
            ramp = np.maximum(1.0 + depth / field.T, 0.0)
            g[part] += slope * np.bincount(pt, weights=ramp, minlength=len(p))
    return g


def pair_bytes(field: Any) -> float:
    """The widest temporary per (point, obstacle) pair of :func:`sparse_layers`: a polygon's edge values."""
    return 8.0 * (field.shapes.normals.shape[1] + 4)


def _pair_chunks(index: Index, pts: Array, per_pair: float) -> Iterator[slice]:
    """Slices of whole points, each with at most :func:`budget.rows` pairs (at least one point), asking
    :func:`budget.checkpoint` before each as :func:`budget.chunks` does."""
    b = point_buckets(index, pts)
    cum = np.cumsum(index.start[b + 1] - index.start[b])
    cap = budget.rows(per_pair)
    lo = 0
    while lo < len(pts):
        budget.checkpoint()
        before = cum[lo - 1] if lo else 0
        hi = max(int(np.searchsorted(cum, before + cap, side="right")), lo + 1)
        yield slice(lo, hi)
        lo = hi
