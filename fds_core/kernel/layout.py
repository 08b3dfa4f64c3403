"""The arrays and settings the compiled kernel takes, by name, and the helpers that build them.

numba passes a named tuple of arrays and scalars as it passes an array, so the compiled functions take these
(see the names in :mod:`fds_core.kernel`).  Nothing here imports numba: the numpy planner shares
:func:`node_box` and :func:`order_of`, and :mod:`.warm` builds small instances to compile the kernel with.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from ..geometry import Array, Shapes
from ..spatial import Index, no_index

FORMS = {"boundary": 0, "literal": 1, "squared": 2}
MODES = {"segments": 0, "line": 0, "mean": 1, "sum": 2}  # 0: sampled along the segments
PATH_FORMS = {"normalized": 0, "raw": 1, "map": 2}

#: Nodes of a group evaluated together at most (bounds the scratch memory).
CHUNK = 256
#: A sweep's chunk holds at most this many (position, sample, neuron) evaluations, so that a stop asked for
#: is seen within about that much work (tens of ms), however heavy one node's evaluation is.
CHUNK_WORK = 2_000_000


def chunk_nodes(samples: int, neurons: int) -> int:
    """The nodes of a sweep's chunk for ``samples`` points per segment and ``neurons`` first-layer neurons."""
    per_node = 5 * 2 * max(samples, 1) * max(neurons, 1)
    return int(min(CHUNK, max(1, CHUNK_WORK // per_node)))


#: Stop when ten iterations together gained less than ``tolerance``.
STALL_WINDOW = 10


class Obstacles(NamedTuple):
    """The field's obstacles: circles first, then polygons (the kernel's order; ``j`` counts through both)."""

    circ: Array  # (C, 3): centre x, y, radius
    reach: Array  # (C + P, 5): [c, 0] circle c's cutoff radius squared; [j, 1:5] obstacle j's support box
    pn: Array  # (P, K, 2): each polygon edge's unit inward normal (zero for padding)
    pb: Array  # (P, K): its offset, ``pn·p + pb >= 0`` inside (+huge for padding)
    pk: Array  # (P,) int64: each polygon's edge count
    geo: Array  # (5,): the support boxes' bucket grid, x0, y0, 1/side, nx, ny (nx = 0: none; fds_core.spatial)
    bstart: Array  # int64 (nx·ny + 1,): where each bucket's obstacles start in ``bidx``
    bidx: Array  # int64: each bucket's obstacles (``j``), ascending
    mov: Array  # int64 (V,): the timed obstacles (``j``): each taken where the path's time puts it (.density)
    mflag: Array  # int8 (C + P,): 1 for a timed obstacle (the index's and the cutoff's loops leave it out)
    track: Array  # (V, Kt, 2): each timed obstacle's displacement at ``u = k/(Kt − 1)`` (fds_core.timing)


class Params(NamedTuple):
    """The field's settings as the kernel reads them (:meth:`KernelField.of` fills them)."""

    T: float
    tau: float
    unit: float  # the energy's length unit (``EnergyField.unit``)
    form: int  # FORMS: the circle's first layer
    slope: float  # the interior ramp's slope
    weight: float  # the collision weight ``w``
    mode: int  # MODES: 0 sampled along the segments, 1 node mean, 2 node sum
    samples: int  # samples per segment (``m`` when sampled)
    ends: bool  # start and goal count in G
    cut: float  # the cutoff, ``c·T`` (inf: none)
    path_form: int  # PATH_FORMS
    floor: float  # the support's rescaling of the second layer, ``max(o − floor, 0)·scale`` (0 and 1: none)
    scale: float
    segsum: bool  # the segments' means summed ("segments") rather than averaged ("line")
    diag2: float  # the map's diagonal squared
    chunk: int  # nodes of a group a sweep evaluates together at most (CHUNK, fewer on heavy fields)


class Points(NamedTuple):
    """Sample points and their working columns (one row per point)."""

    x: Array
    y: Array
    dens: Array  # the density there
    su: Array  # a polygon's Σu_k there (working column)
    dep: Array  # a polygon's depth there (working column)
    u: Array  # the point's parameter along the path (a timed field's; fds_core.timing)
    mx: Array  # the point in a timed obstacle's frame (working columns)
    my: Array


class Work(NamedTuple):
    """Scratch memory for :func:`_refresh` on a path of ``n`` nodes."""

    pts: Points  # n·m points
    idx: Array  # (n,) int64: the node or segment each refreshed value belongs to
    ts: Array  # (m,): the sample parameters ``(q + 0.5)/m`` along a segment


class Caches(NamedTuple):
    """Exact energies of the path's parts, and which are stale."""

    cache: Array  # [i]: segment i's mean density (sampled; node i to i + 1) or node i's density (mean, sum)
    gnode: Array  # [i]: the paper's g at node i (for max(G))
    dirty: Array  # int8 [i]: bit 1, gnode[i] is stale; bit 2, cache[i] is stale
    totals: Array  # (4,): path, collision, total and max(G), from the caches (:func:`_totals`)


class StepRule(NamedTuple):
    """The step of each iteration and the stopping rule (as ``search._Descent.descend``)."""

    fixed: bool  # the fixed step λ, else the variable l̂ = max(G)·l0 (halved ``halvings`` times)
    step: float
    l0: float
    min_step: float  # below this the variable step stops halving
    adaptive: bool
    tolerance: float  # the stall rule's fraction
    min_G: float
    max_step: float


class Stage(NamedTuple):
    """One stage of a descent: the sweep's order and bounds, and the state kept between iterations."""

    order: Array  # int64: the free nodes in the order a sweep visits them
    gstart: Array  # int64: where each group of ``order`` starts (and the last ends)
    bounds: Array  # (4,): x0, y0, x1, y1
    tol: float  # a decrease must exceed this to count
    quiet: Array  # bool [i]: node i's last evaluation said "stay", and nothing near it moved since
    qstep: Array  # [i]: the step of that evaluation
    rule: StepRule
    win: Array  # (STALL_WINDOW + 1,): the last totals, a ring
    seen: Array  # int64 (1,): totals seen so far
    halvings: Array  # (1,): the variable step's halvings so far
    stop: Array  # int8 (1,): set to 1 from outside to stop; 2 once a stage stopped for it (its state partial)


class Scratch(NamedTuple):
    """Scratch memory of a sweep: ``CH`` nodes of a group (a chunk) evaluated together."""

    pts: Points  # the sample points of up to four positions per node: 4·CH·per
    ts: Array  # (m,): the sample parameters along a segment
    qx: Array  # (CH, 5): a node's current position (j = 0), then +x, +y, -x, -y
    qy: Array
    e: Array  # (CH, 5): their local energies
    coll: Array  # (CH, 10): their collision terms, two per position when sampled (its two segments)
    slots: Array  # (4·CH, 2) int64: the chunk's node and the direction of each position evaluated
    keep: Array  # bool (CH, C + P): the obstacles each node keeps (the cutoff)
    estate: Array  # int8 (CH, P, K): each polygon edge's state there (2 computed, 0/1 saturated)
    active: Array  # int64 (n,): the nodes of the current group to evaluate
    every: Array  # int8 (K,): edge states computing every edge (2), without a cutoff
    cand: Array  # int64 (C + P,): the obstacles the index lists for a slot


class Local(NamedTuple):
    """What comparing a node's positions needs, for one sweep of a path of ``n`` nodes."""

    path_coef: float  # the factor on Σ|Δp|²
    coll_coef: float  # the factor on each segment's mean (sampled) or each node's density
    weight: float
    line: bool  # sampled along the segments
    m: int  # samples per segment (1 at the nodes)
    per: int  # points per position: its two segments' samples (2m), or the node itself (1)
    exact: bool  # no cutoff: the current position's terms come from the caches
    use_coll: bool  # there are obstacles, and a weight on them
    timed: bool  # some obstacles are timed: the points carry their parameter ``u``
    nseg: float  # segments of the path (``u`` of node i is i/nseg)
    bounds: Array
    tol: float


class Exact(NamedTuple):
    """Obstacles for exact geometry (:func:`exact_shapes`): circles, then convex polygons."""

    circ: Array  # (C, 3): centre x, y, radius
    pv: Array  # (P, K, 2): each polygon's vertices, counter-clockwise, padded with the last
    pn: Array  # (P, K, 2): its edges' unit inward normals (zero for padding)
    pb: Array  # (P, K): their offsets, ``pn·p + pb >= 0`` inside (+huge for padding)
    pk: Array  # (P,) int64: its edge count
    disc: Array  # (P, 3): its vertex mean x, y and the radius of the disc about it that holds it


def new_points(size: int) -> Points:
    """Scratch :class:`Points` for ``size`` points, their parameters ``u`` 0 (a timed obstacle where it is)."""
    x, y, dens, su, dep, mx, my = (
        np.empty(size),
        np.empty(size),
        np.empty(size),
        np.empty(size),
        np.empty(size),
        np.empty(size),
        np.empty(size),
    )
    return Points(x, y, dens, su, dep, np.zeros(size), mx, my)


def node_box(ax: Any, ay: Any, bx: Any, by: Any, x0: Any, y0: Any, x1: Any, y1: Any) -> tuple[Any, Any, Any, Any]:
    """The cutoff's box around a node: it holds both neighbours ``a``, ``b`` and the node's moves (their
    extremes ``x0`` = its -x move, ``y0`` -y, ``x1`` +x, ``y1`` +y), so every sample of its ten segments lies in
    it.  Scalars (the kernel) or arrays, one box per node (the numpy planner)."""
    return (
        np.minimum(np.minimum(ax, bx), x0),
        np.minimum(np.minimum(ay, by), y0),
        np.maximum(np.maximum(ax, bx), x1),
        np.maximum(np.maximum(ay, by), y1),
    )


def order_of(n: int, order: str) -> tuple[np.ndarray, np.ndarray]:
    """The free nodes in the order a sweep visits them, and where each group starts (and the last ends)."""
    free = np.arange(1, n - 1, dtype=np.int64)
    if order == "red-black":
        odd, even = free[0::2], free[1::2]
        return np.ascontiguousarray(np.concatenate([odd, even])), np.array([0, len(odd), len(free)], dtype=np.int64)
    return free, np.arange(len(free) + 1, dtype=np.int64)


def obstacles(
    shapes: Shapes, reach: Array, index: Index | None = None, timed: tuple[Any, Array] | None = None
) -> Obstacles:
    """``shapes`` as the kernel's :class:`Obstacles`, with their ``reach`` table (see :mod:`.field`), the
    index of their support boxes (:func:`fds_core.spatial.build_index`; ``None``: none) and the timed
    obstacles (``j`` (V,), track (V, Kt, 2); ``None``: none)."""
    if index is None:
        index = no_index()
    M = len(shapes.radii) + len(shapes.edge_counts)
    mov, track = timed if timed is not None else (np.zeros(0, dtype=np.int64), np.zeros((0, 2, 2)))
    mflag = np.zeros(M, dtype=np.int8)
    mflag[mov] = 1
    return Obstacles(
        circ=np.ascontiguousarray(np.column_stack([shapes.centers, shapes.radii]).reshape(-1, 3)),
        reach=np.ascontiguousarray(reach),
        pn=np.ascontiguousarray(shapes.normals),
        pb=np.ascontiguousarray(shapes.offsets),
        pk=np.ascontiguousarray(shapes.edge_counts, dtype=np.int64),
        geo=index.geo,
        bstart=index.start,
        bidx=index.idx,
        mov=np.ascontiguousarray(mov, dtype=np.int64),
        mflag=np.ascontiguousarray(mflag),
        track=np.ascontiguousarray(track, dtype=np.float64),
    )


def caches(n: int) -> Caches:
    """Empty caches for a path of ``n`` nodes, every value stale."""
    return Caches(np.zeros(n), np.zeros(n), np.full(n, 3, dtype=np.int8), np.zeros(4))


def new_stage(n: int, order: str, bounds: Array, tol: float, rule: StepRule) -> Stage:
    """A fresh :class:`Stage` for a path of ``n`` nodes swept in ``order`` (``red-black``, ``sequential``)."""
    visit, gstart = order_of(n, order)
    return Stage(
        order=visit,
        gstart=gstart,
        bounds=np.ascontiguousarray(bounds, dtype=np.float64),
        tol=float(tol),
        quiet=np.zeros(n, dtype=np.bool_),
        qstep=np.zeros(n),
        rule=rule,
        win=np.zeros(STALL_WINDOW + 1),
        seen=np.ones(1, dtype=np.int64),
        halvings=np.zeros(1),
        stop=np.zeros(1, dtype=np.int8),
    )
