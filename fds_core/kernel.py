"""The compiled FDS kernel: one whole iteration of the four-direction search in machine code.

This is the default planner's engine when numba is installed (``pip install
.[fast]``); without numba, :mod:`fds_core.search` runs the same iteration in
vectorised numpy, and ``FDS_KERNEL=numpy`` forces that fallback.  Both compute
the same energy — :class:`~fds_core.energy.EnergyField`'s — and take the same
decisions: the tests run the two side by side.

What one call does (:func:`iteration`):

1. visit the free nodes in the planner's order (red-black: odd nodes, then
   even; sequential: one by one) and, for each, compute only what a move
   changes: its two segments, sampled, for the current position and the four
   candidates of eq. (6) — never the whole path;
2. leave out of a node's comparison the obstacles whose energy is flat there
   (the cutoff, below);
3. then measure the path exactly (no cutoff): the energies at ``T`` that the
   iteration record holds, the stage's total for the stall rule and, for the
   variable step, ``max(G)`` at the stage's temperature.

The cutoff (``PlannerSettings.cutoff = c``, a multiple of ``T``; ``None``: no
cutoff).  Around each node take the box holding its neighbours and its four
moves: every point any of its ten segments samples lies inside it.  An
obstacle is left out of that node's comparison when each of its neurons is
saturated beyond ``c`` over the whole box:

* a circle (``boundary`` form) when the box lies farther than ``r + c·T``
  from its centre: there ``u = σ((r − d)/T) < e^{−c}``, so its ``o`` is the
  far-field constant ``σ(−0.5/τ)`` to within ``e^{−c}/(4τ)``; the literal and
  squared forms when ``(u − 0.5)/τ < −c`` on the box, so ``o < e^{−c}``;
* a polygon when the box lies farther than ``c·T`` from every one of its edge
  lines and outside at least one of them.  The paper's polygon energy does
  *not* vanish far away: beyond an edge, where that edge's neuron is ~0 and
  the others ~1, it tends to ``σ(−0.5/τ)`` (≈ 0.076 at τ = 0.2), beyond a
  corner to ``σ(−1.5/τ)``, and it changes across every edge's line however far
  from the polygon.  What is constant is the band: with each ``|e_k| ≥ c·T``
  on the box, ``Σu_k`` is an integer to within ``K·e^{−c}``, so ``o`` is its
  band's value ``σ((0.5 − j)/τ)`` to within ``K·e^{−c}/(4τ)``;
* the interior ramp is exactly zero farther than ``T`` outside, and an
  obstacle is only left out where the box lies outside it (``c ≥ 1``).

An obstacle left out contributes, to each of the five energies the node
compares, the same constant to within ``ε_j = e^{−c}·K_j/(4τ)`` per sample
(``K_j`` its first-layer neurons: 1 for a circle; ``e^{−c}`` for the literal
and squared circle forms), so the constant cancels and each compared energy
is off by at most ``2·w·Σ_j ε_j / n_seg`` (line) or ``w·coef·Σ_j ε_j``
(mean, sum) — :func:`comparison_bound`.  Energies that are reported (records,
``final_energy``) never use the cutoff.

Beside the sweep, two pieces the planner's Python side calls: :func:`astar`, the global stage's grid
search (:mod:`fds_core.roadmap`), and exact geometry (:class:`Exact`, :func:`polyline_clearance`,
:func:`segment_clearance_min`, :func:`segments_clear`): the clearance of :func:`fds_core.geometry.path_clearance`
and :func:`~fds_core.geometry.segment_clearance`, the same formulas compiled without fused multiply-adds, so
equal to numpy's to the bit (``EnergyField.clearance`` and the roadmap use it where the kernel is loaded).

Numerics: ``exp`` is a vectorisable polynomial (range reduction by ``ln 2``,
degree 13, within 1 ulp of ``numpy.exp``; arguments clamped to ±700 where
the sigmoid is 0 or 1 to 1e-304).  Compiled with ``cache=True`` and
``nogil=True`` (the visualiser's planner thread does not hold the GIL).  The
first run compiles every function: 25–28 s of CPU on this project's 2-core
machine (30–60 s wall when it is busy); later processes load numba's cache
in well under a second.

Names.  The compiled functions take named tuples (numba passes them as it
passes arrays): ``ob`` (:class:`Obstacles`, the field's arrays), ``par``
(:class:`Params`, its settings), ``ca`` (:class:`Caches`, the exact energies of
the path's parts), ``st`` (:class:`Stage`, the sweep's order and the state kept
between iterations), ``sc`` (:class:`Scratch`, a sweep's scratch memory),
``wk`` (:class:`Work`, :func:`_refresh`'s), ``loc`` (:class:`Local`, what a
node's comparison needs).  Obstacles count circles first, then polygons:
``j`` runs over both, ``c`` over circles, ``q`` over polygons and ``k`` over a
polygon's edges.  In a sweep ``k`` is a node of the chunk being evaluated
(``i`` its index in the path) and ``j`` its position (0 current, then +x, +y,
−x, −y); ``m`` is the samples per segment, ``per`` the points per position
(``2m`` sampled, else 1), ``CH`` the chunk's size.  ``su``/``dep``: a
polygon's ``Σu_k`` and depth at each point; ``es``: its edges' states (2
computed, 0/1 saturated beyond the cutoff); ``g``: the paper's density at a
node, ``G`` its max over the counted nodes.

Speed.  A compiled function takes a reference on every array it is passed, at entry, and drops it at exit:
two atomic operations per array per call, and a named tuple passes all of its arrays.  So the sweep's
helpers (:func:`_springs`, :func:`_current`, :func:`_move`, :func:`_iteration`) and :func:`_acc_block` are
inlined, the per-obstacle ones take only the arrays they read (a circle as three scalars), and
:func:`_refresh`'s :class:`Work` travels apart from the sweep's :class:`Scratch`.  Measured on
``paper-static`` (median ms per plan, runs interleaved on a busy 2-core machine): 2.3–2.5 with positional
arrays, 3.3–3.6 with the named tuples as first written, 2.8–3.0 now.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from . import backend as _backend
from .geometry import Array, Shapes

if TYPE_CHECKING:
    from .energy import EnergyField

numba: Any = None
try:  # numba is optional: the `fast` extra; fds_core.backend says when a process imports it
    if not _backend.numba_wanted():
        raise ImportError("numba not wanted yet")
    import numba as _numba
    from numba import types
    from numba.extending import intrinsic

    numba = _numba
    HAVE_NUMBA = True
    _config: Any = numba.config
    if _config.CPU_FEATURES is None and os.environ.get("FDS_WIDE_VECTORS", "1") != "0":
        # LLVM prefers 256-bit vectors even where AVX-512 exists; the kernel's loops run ~30 % faster at 512.
        # Set before anything is compiled (the cache keys on these features, so caches never mix).
        import llvmlite.binding as _ll

        _features = _ll.get_host_cpu_features().flatten()
        if "+avx512f" in _features.split(","):
            _config.CPU_FEATURES = _features + ",-prefer-256-bit"
except ImportError:  # pragma: no cover - exercised when numba is absent
    HAVE_NUMBA = False

FORMS = {"boundary": 0, "literal": 1, "squared": 2}
MODES = {"segments": 0, "line": 0, "mean": 1, "sum": 2}  # 0: sampled along the segments
PATH_FORMS = {"normalized": 0, "raw": 1, "map": 2}

#: Nodes of a group evaluated together at most (bounds the scratch memory).
CHUNK = 256
#: Stop when ten iterations together gained less than ``tolerance``.
STALL_WINDOW = 10


def _jit(contract: bool = True, **kw: Any) -> Any:
    """numba's ``njit`` as the kernel uses it.  ``contract``: let LLVM fuse ``a·b + c`` into one rounding (the
    sweep's loops); off, every operation rounds as numpy's do (exact geometry, which must give numpy's
    values to the bit: a clearance of 1e-17 is still a collision-free path)."""

    def wrap(fn: Any) -> Any:
        if not HAVE_NUMBA:
            return fn
        fastmath = {"contract"} if contract else False
        return numba.njit(cache=True, nogil=True, fastmath=fastmath, error_model="numpy", **kw)(fn)

    return wrap


_i64_as_f64: Any
if HAVE_NUMBA:

    @intrinsic
    def _i64_as_f64(typingctx: Any, x: Any) -> Any:
        """The float64 whose bits are the int64 ``x`` (free: a register reinterpretation)."""
        sig = types.float64(types.int64)

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            return builder.bitcast(args[0], context.get_value_type(types.float64))

        return sig, codegen

else:  # pragma: no cover

    def _i64_as_f64(x: int) -> float:
        return float(np.array([x], dtype=np.int64).view(np.float64)[0])


_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_C = [1.0 / math.factorial(i) for i in range(14)]
_C2, _C3, _C4, _C5, _C6, _C7, _C8, _C9, _C10, _C11, _C12, _C13 = _C[2:14]


@_jit(inline="always")
def _exp(x: float) -> float:
    """``e^x`` within 1 ulp, branch-free so that loops over it vectorise."""
    x = min(max(x, -700.0), 700.0)
    kf = math.floor(x * _LOG2E + 0.5)
    r = (x - kf * _LN2_HI) - kf * _LN2_LO
    p = _C13
    p = p * r + _C12
    p = p * r + _C11
    p = p * r + _C10
    p = p * r + _C9
    p = p * r + _C8
    p = p * r + _C7
    p = p * r + _C6
    p = p * r + _C5
    p = p * r + _C4
    p = p * r + _C3
    p = p * r + _C2
    p = p * r + 1.0
    p = p * r + 1.0
    return p * _i64_as_f64((np.int64(kf) + 1023) << 52)


@_jit(inline="always")
def _sig(x: float) -> float:
    return 1.0 / (1.0 + _exp(-x))


# -- the arrays the compiled functions take, by name (numba passes NamedTuples of arrays and scalars) ------


class Obstacles(NamedTuple):
    """The field's obstacles: circles first, then polygons (the kernel's order; ``j`` counts through both)."""

    circ: Array  # (C, 3): centre x, y, radius
    reach: Array  # (C + P, 5): [c, 0] circle c's cutoff radius squared; [j, 1:5] obstacle j's support box
    pn: Array  # (P, K, 2): each polygon edge's unit inward normal (zero for padding)
    pb: Array  # (P, K): its offset, ``pn·p + pb >= 0`` inside (+huge for padding)
    pk: Array  # (P,) int64: each polygon's edge count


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


class Points(NamedTuple):
    """Sample points and their working columns (one row per point)."""

    x: Array
    y: Array
    dens: Array  # the density there
    su: Array  # a polygon's Σu_k there (working column)
    dep: Array  # a polygon's depth there (working column)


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
    bounds: Array
    tol: float


# -- densities ----------------------------------------------------------------------------------------------


@_jit()
def _acc_circle(p: Points, lo: int, hi: int, circle: Any, par: Params, slope: float) -> None:
    """``p.dens[lo:hi] +=`` the ``circle``'s ``o`` (eqs. 3-4) plus ``slope`` times its interior ramp, at each
    point (``circle``: centre x, y and radius, as :func:`_circle`).

    (Loops run over ``range(len)`` of views: numba then knows the index is never negative, and they vectorise.
    Only the columns used are cut: each view costs a reference count.)
    """
    px, py, out = p.x[lo:hi], p.y[lo:hi], p.dens[lo:hi]
    inv_T = 1.0 / par.T
    inv_tau = 1.0 / par.tau
    floor = par.floor
    sc = par.scale
    cx, cy, r = circle
    form = par.form
    if form == 0:
        for i in range(px.shape[0]):
            dx = px[i] - cx
            dy = py[i] - cy
            depth = r - math.sqrt(dx * dx + dy * dy)
            u = _sig(depth * inv_T)
            o = max(_sig((u - 0.5) * inv_tau) - floor, 0.0) * sc
            out[i] += o + slope * max(1.0 + depth * inv_T, 0.0)
    else:
        unit = par.unit
        a = r / unit if form == 1 else r * r / (unit * unit)
        b = 1.0 / (unit * unit)
        for i in range(px.shape[0]):
            dx = px[i] - cx
            dy = py[i] - cy
            d2 = dx * dx + dy * dy
            depth = r - math.sqrt(d2)
            o = max(_sig((a - d2 * b - 0.5) * inv_tau) - floor, 0.0) * sc
            out[i] += o + slope * max(1.0 + depth * inv_T, 0.0)


@_jit()
def _acc_poly(p: Points, lo: int, hi: int, ob: Obstacles, q: int, par: Params, slope: float, es: Any) -> None:
    """``p.dens[lo:hi] +=`` polygon ``q``'s ``o`` (eqs. 1, 2, 4) plus ``slope`` times its interior ramp, at each
    point.

    ``es[k]`` says how edge ``k``'s neuron is taken: 2 computed; 1 as 1 and 0 as 0 (saturated beyond the
    cutoff over every point: the neuron is then within ``e^-c`` of that value).
    """
    px, py, su, dep, out = p.x[lo:hi], p.y[lo:hi], p.su[lo:hi], p.dep[lo:hi], p.dens[lo:hi]
    inv_T = 1.0 / par.T
    inv_tau = 1.0 / par.tau
    K = ob.pk[q]
    for i in range(px.shape[0]):
        su[i] = 0.0
        dep[i] = np.inf
    for k in range(K):
        nx = ob.pn[q, k, 0]
        ny = ob.pn[q, k, 1]
        b0 = ob.pb[q, k]
        if es[k] == 2:
            for i in range(px.shape[0]):
                e = nx * px[i] + ny * py[i] + b0
                su[i] += _sig(e * inv_T)
                dep[i] = min(dep[i], e)
        else:
            flat = float(es[k])
            for i in range(px.shape[0]):
                su[i] += flat
                dep[i] = min(dep[i], nx * px[i] + ny * py[i] + b0)
    bias = K - 0.5
    floor = par.floor
    sc = par.scale
    for i in range(px.shape[0]):
        o = max(_sig((su[i] - bias) * inv_tau) - floor, 0.0) * sc
        out[i] += o + slope * max(1.0 + dep[i] * inv_T, 0.0)


@_jit(inline="always")
def _circle(ob: Obstacles, c: int) -> tuple[float, float, float]:
    """Circle ``c``'s centre and radius, as scalars (a row of ``ob.circ`` would be one more array to count)."""
    return ob.circ[c, 0], ob.circ[c, 1], ob.circ[c, 2]


@_jit(inline="always")
def _acc_block(p: Points, b0: int, b1: int, ob: Obstacles, par: Params, slope: float, es: Any) -> None:
    """``p.dens[b0:b1] +=`` every obstacle whose support box meets the points' box (``es``: edge states)."""
    x0 = y0 = np.inf
    x1 = y1 = -np.inf
    for i in range(b0, b1):
        x0 = min(x0, p.x[i])
        x1 = max(x1, p.x[i])
        y0 = min(y0, p.y[i])
        y1 = max(y1, p.y[i])
    reach = ob.reach
    nc = ob.circ.shape[0]
    for j in range(reach.shape[0]):
        if reach[j, 1] > x1 or reach[j, 3] < x0 or reach[j, 2] > y1 or reach[j, 4] < y0:
            continue
        if j < nc:
            _acc_circle(p, b0, b1, _circle(ob, j), par, slope)
        else:
            _acc_poly(p, b0, b1, ob, j - nc, par, slope, es)


@_jit()
def _density(p: Points, npts: int, block: int, ob: Obstacles, par: Params, slope: float) -> None:
    """``p.dens[:npts]`` = the density over every obstacle: ``g`` plus ``slope`` times the ramps.

    Points go in blocks of ``block`` (a segment's samples, or single nodes); an obstacle whose support box
    (``reach``) misses a block's box adds exactly nothing there and is skipped (each point still sums its
    obstacles in scenario order).
    """
    for i in range(npts):
        p.dens[i] = 0.0
    every = np.full(ob.pn.shape[1], 2, dtype=np.int8)
    for b0 in range(0, npts, block):
        _acc_block(p, b0, min(b0 + block, npts), ob, par, slope, every)


@_jit(inline="always")
def _mean(d: Array, o: int, m: int) -> float:
    """The mean of ``d[o:o + m]``: a segment's ``m`` samples."""
    acc = 0.0
    for q in range(m):
        acc += d[o + q]
    return acc / m


@_jit(inline="always")
def _put_segment(p: Points, o: int, ts: Array, ax: float, ay: float, bx: float, by: float) -> None:
    """Points ``o:o + m`` of ``p``: the segment a→b sampled at ``ts``."""
    for q in range(ts.shape[0]):
        t = ts[q]
        p.x[o + q] = ax + t * (bx - ax)
        p.y[o + q] = ay + t * (by - ay)


@_jit(inline="always")
def _spring(coef: float, a: Any, q: Any, b: Any) -> float:
    """Eq. (7)'s share of a node at ``q`` between neighbours ``a`` and ``b``: ``coef·(|q − a|² + |b − q|²)``."""
    x, y = q
    return coef * ((x - a[0]) ** 2 + (y - a[1]) ** 2 + (b[0] - x) ** 2 + (b[1] - y) ** 2)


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


_node_box = _jit(inline="always")(node_box)


@_jit(inline="always")
def _inside(bounds: Array, x: float, y: float) -> bool:
    return bounds[0] <= x <= bounds[2] and bounds[1] <= y <= bounds[3]


# -- exact energies of a whole path -------------------------------------------------------------------------


@_jit(inline="always")
def _path_coef(n: int, par: Params) -> float:
    """The factor on ``Σ|Δp|²`` (as ``EnergyField.path_coefficient``)."""
    if par.path_form == 1:
        return 1.0
    if par.path_form == 2:
        return 1.0 / (par.unit * par.unit)
    return (n - 1) / par.diag2


@_jit()
def _refresh(path: Array, ob: Obstacles, par: Params, ca: Caches, wk: Work) -> None:
    """Recompute, exactly, every cached value ``ca.dirty`` marks (see :class:`Caches`)."""
    n = path.shape[0]
    if ob.reach.shape[0] == 0:
        return
    line = par.mode == 0
    m = par.samples if line else 1
    p = wk.pts
    idx = wk.idx
    cnt = 0
    for i in range(n):
        if ca.dirty[i] & 1:
            idx[cnt] = i
            p.x[cnt] = path[i, 0]
            p.y[cnt] = path[i, 1]
            cnt += 1
    if cnt:
        _density(p, cnt, 1, ob, par, 0.0)
        for k in range(cnt):
            ca.gnode[idx[k]] = p.dens[k]
    cnt = 0
    for i in range(n - 1 if line else n):
        if ca.dirty[i] & 2:
            idx[cnt] = i
            if line:
                _put_segment(p, cnt * m, wk.ts, path[i, 0], path[i, 1], path[i + 1, 0], path[i + 1, 1])
            else:
                p.x[cnt] = path[i, 0]
                p.y[cnt] = path[i, 1]
            cnt += 1
    if cnt:
        _density(p, cnt * m, m, ob, par, par.slope)
        for k in range(cnt):
            ca.cache[idx[k]] = _mean(p.dens, k * m, m)


@_jit()
def _totals(path: Array, ca: Caches, par: Params, has_obstacles: bool) -> None:
    """``ca.totals`` = (path, collision, total, max(G)) from the caches, summed as ``EnergyField.energies``."""
    n = path.shape[0]
    L = 0.0
    for i in range(n - 1):
        dx = path[i + 1, 0] - path[i, 0]
        dy = path[i + 1, 1] - path[i, 1]
        L += dx * dx + dy * dy
    L *= _path_coef(n, par)
    first = 0 if par.ends else 1
    last = n if par.ends else n - 1
    cache = ca.cache
    C = 0.0
    G = 0.0
    if has_obstacles and n >= 2:
        if par.mode == 0:
            n_seg = n - 1
            if par.segsum:
                for s in range(n - 1):
                    C += cache[s]
            else:
                for s in range(n - 1):
                    C += cache[s] / n_seg
        elif last > first:
            acc = 0.0
            for i in range(first, last):
                acc += cache[i]
            C = acc if par.mode == 2 else acc / (last - first)
        if last > first:
            G = ca.gnode[first]
            for i in range(first + 1, last):
                G = max(G, ca.gnode[i])
    ca.totals[0] = L
    ca.totals[1] = C
    ca.totals[2] = L + par.weight * C
    ca.totals[3] = G


@_jit()
def _energies(path: Array, ob: Obstacles, par: Params, ca: Caches, wk: Work) -> None:
    """Exact (path, collision, total, max(G)) of ``path`` into ``ca.totals`` (every cached value refreshed)."""
    for i in range(path.shape[0]):
        ca.dirty[i] = 3
    _refresh(path, ob, par, ca, wk)
    _totals(path, ca, par, ob.reach.shape[0] > 0)


@_jit()
def _records(paths: Array, prev: Array, ob: Obstacles, par: Params, ca: Caches, wk: Work, out: Array) -> None:
    """Exact energies of each of ``paths`` in turn into ``out[k]``, each refreshing only what moved since the
    one before (``prev``, and the caches ``ca``: a :class:`Recorder`'s); ``prev`` ends as the last path."""
    n = prev.shape[0]
    line = par.mode == 0
    has = ob.reach.shape[0] > 0
    for k in range(paths.shape[0]):
        for i in range(n):
            ca.dirty[i] = 0
        for i in range(n):
            if paths[k, i, 0] != prev[i, 0] or paths[k, i, 1] != prev[i, 1]:
                ca.dirty[i] |= 3  # its g, and its density (mean, sum) or the segment it starts (sampled)
                if line and i > 0:
                    ca.dirty[i - 1] |= 2
                prev[i, 0] = paths[k, i, 0]
                prev[i, 1] = paths[k, i, 1]
        _refresh(prev, ob, par, ca, wk)
        _totals(prev, ca, par, has)
        for q in range(4):
            out[k, q] = ca.totals[q]


# -- one sweep ------------------------------------------------------------------------------------------------


@_jit()
def _keep(box: Any, ob: Obstacles, par: Params, keep: Any, es: Any) -> None:
    """Which obstacles may vary over ``box`` = (x0, y0, x1, y1) (``keep[j]``), and for each polygon's edge
    ``es[q, k]``: 0 or 1 where its neuron is saturated beyond the cutoff over the box, else 2."""
    x0, y0, x1, y1 = box
    circ = ob.circ
    nc = circ.shape[0]
    for c in range(nc):
        ddx = max(max(x0 - circ[c, 0], circ[c, 0] - x1), 0.0)
        ddy = max(max(y0 - circ[c, 1], circ[c, 1] - y1), 0.0)
        keep[c] = ddx * ddx + ddy * ddy < ob.reach[c, 0]
    cxm = 0.5 * (x0 + x1)
    cym = 0.5 * (y0 + y1)
    hw = 0.5 * (x1 - x0)
    hh = 0.5 * (y1 - y0)
    for q in range(ob.pk.shape[0]):
        flat = True
        outside = False
        for k in range(ob.pk[q]):
            nx = ob.pn[q, k, 0]
            ny = ob.pn[q, k, 1]
            ec = nx * cxm + ny * cym + ob.pb[q, k]
            if abs(ec) - (abs(nx) * hw + abs(ny) * hh) < par.cut:
                flat = False
                es[q, k] = 2
            elif ec < 0.0:
                outside = True
                es[q, k] = 0
            else:
                es[q, k] = 1
        keep[nc + q] = not (flat and (outside or par.slope == 0.0))


@_jit(inline="always")
def _same_edges(estate: Any, a: int, b: int, q: int) -> bool:
    for k in range(estate.shape[2]):
        if estate[a, q, k] != estate[b, q, k]:
            return False
    return True


@_jit(inline="always")
def _run_end(sc: Scratch, s: int, ns: int, j: int, nc: int) -> int:
    """The end of the run of slots from ``s`` whose nodes keep obstacle ``j`` (and take its edges alike)."""
    k = sc.slots[s, 0]
    s1 = s + 1
    while s1 < ns:
        k1 = sc.slots[s1, 0]
        if not sc.keep[k1, j] or (j >= nc and k1 != k and not _same_edges(sc.estate, k, k1, j - nc)):
            break
        s1 += 1
    return s1


@_jit()
def _eval_slots(sc: Scratch, ns: int, per: int, ob: Obstacles, par: Params) -> None:
    """``sc.pts.dens`` at the ``per`` points of each of ``ns`` slots, over the obstacles the slot's node keeps.

    Slot ``s`` belongs to node ``slots[s, 0]`` (of the chunk); an obstacle is integrated over each run of
    consecutive slots whose nodes keep it (and, for a polygon, take its edges alike): one loop per run.
    """
    p = sc.pts
    nc = ob.circ.shape[0]
    for t in range(ns * per):
        p.dens[t] = 0.0
    if par.cut == np.inf:  # no cutoff: every obstacle whose support box meets the slot (edges all computed)
        every = np.full(ob.pn.shape[1], 2, dtype=np.int8)
        for sl in range(ns):
            _acc_block(p, sl * per, (sl + 1) * per, ob, par, par.slope, every)
        return
    for j in range(ob.reach.shape[0]):
        s = 0
        while s < ns:
            k = sc.slots[s, 0]
            if not sc.keep[k, j]:
                s += 1
                continue
            s1 = _run_end(sc, s, ns, j, nc)
            if j < nc:
                _acc_circle(p, s * per, s1 * per, _circle(ob, j), par, par.slope)
            else:
                _acc_poly(p, s * per, s1 * per, ob, j - nc, par, par.slope, sc.estate[k, j - nc])
            s = s1


@_jit(inline="always")
def _put_position(sc: Scratch, loc: Local, o: int, a: Any, q: Any, b: Any) -> None:
    """The sample points of a node at ``q`` between ``a`` and ``b``: its two segments' (sampled), or ``q``."""
    if loc.line:
        _put_segment(sc.pts, o, sc.ts, a[0], a[1], q[0], q[1])
        _put_segment(sc.pts, o + loc.m, sc.ts, q[0], q[1], b[0], b[1])
    else:
        sc.pts.x[o] = q[0]
        sc.pts.y[o] = q[1]


@_jit(inline="always")
def _take(sc: Scratch, loc: Local, k: int, j: int, o: int) -> None:
    """Position ``j`` of node ``k``: its collision terms from the densities at points ``o``, added to its energy."""
    if loc.line:
        sc.coll[k, 2 * j] = _mean(sc.pts.dens, o, loc.m)
        sc.coll[k, 2 * j + 1] = _mean(sc.pts.dens, o + loc.m, loc.m)
    else:
        sc.coll[k, j] = sc.pts.dens[o]
    _add_collision(sc, loc, k, j)


@_jit(inline="always")
def _add_collision(sc: Scratch, loc: Local, k: int, j: int) -> None:
    if loc.line:
        sc.e[k, j] += loc.weight * (sc.coll[k, 2 * j] * loc.coll_coef + sc.coll[k, 2 * j + 1] * loc.coll_coef)
    else:
        sc.e[k, j] += loc.weight * loc.coll_coef * sc.coll[k, j]


@_jit(inline="always")
def _springs(path: Array, nodes: Any, step: float, loc: Local, sc: Scratch) -> None:
    """Each node's five positions (current, then +x, +y, -x, -y: ``sc.qx``, ``sc.qy``) and their springs
    (``sc.e``)."""
    dirx = (0.0, 1.0, 0.0, -1.0, 0.0)
    diry = (0.0, 0.0, 1.0, 0.0, -1.0)
    for k in range(nodes.shape[0]):
        i = nodes[k]
        a = (path[i - 1, 0], path[i - 1, 1])
        b = (path[i + 1, 0], path[i + 1, 1])
        for j in range(5):
            x = path[i, 0] + step * dirx[j]
            y = path[i, 1] + step * diry[j]
            sc.qx[k, j] = x
            sc.qy[k, j] = y
            sc.e[k, j] = _spring(loc.path_coef, a, (x, y), b)


@_jit(inline="always")
def _current(path: Array, nodes: Any, ob: Obstacles, par: Params, loc: Local, cache: Array, sc: Scratch) -> None:
    """The current position's collision terms, added to ``sc.e[:, 0]``: from the cache without a cutoff;
    with one, from each node's kept obstacles (``sc.keep``, ``sc.estate``, set here for the candidates)."""
    C = nodes.shape[0]
    if loc.exact:
        for k in range(C):
            i = nodes[k]
            if loc.line:
                sc.coll[k, 0] = cache[i - 1]
                sc.coll[k, 1] = cache[i]
            else:
                sc.coll[k, 0] = cache[i]
            _add_collision(sc, loc, k, 0)
        return
    for k in range(C):
        i = nodes[k]
        a = (path[i - 1, 0], path[i - 1, 1])
        b = (path[i + 1, 0], path[i + 1, 1])
        box = _node_box(a[0], a[1], b[0], b[1], sc.qx[k, 3], sc.qy[k, 4], sc.qx[k, 1], sc.qy[k, 2])
        _keep(box, ob, par, sc.keep[k], sc.estate[k])
        _put_position(sc, loc, k * loc.per, a, (sc.qx[k, 0], sc.qy[k, 0]), b)
        sc.slots[k, 0] = k
        sc.slots[k, 1] = 0
    _eval_slots(sc, C, loc.per, ob, par)
    for k in range(C):
        _take(sc, loc, k, 0, k * loc.per)


@_jit()
def _candidates(path: Array, nodes: Any, ob: Obstacles, par: Params, loc: Local, cache: Array, sc: Scratch) -> None:
    """The five energies of ``nodes``: ``sc.e[k, 0..4]`` (current position, then +x, +y, -x, -y).

    :func:`_springs` first.  A candidate is only integrated if it can win: the collision energy is never
    negative, so one whose path term alone reaches ``e0 - tol``, or that leaves the bounds, cannot be
    accepted — it gets ``inf`` and no sample is taken.
    """
    _current(path, nodes, ob, par, loc, cache, sc)
    ns = 0
    for k in range(nodes.shape[0]):
        i = nodes[k]
        bar = sc.e[k, 0] - loc.tol
        for j in range(1, 5):
            x = sc.qx[k, j]
            y = sc.qy[k, j]
            if not _inside(loc.bounds, x, y) or sc.e[k, j] >= bar:
                sc.e[k, j] = np.inf
                continue
            a = (path[i - 1, 0], path[i - 1, 1])
            b = (path[i + 1, 0], path[i + 1, 1])
            _put_position(sc, loc, ns * loc.per, a, (x, y), b)
            sc.slots[ns, 0] = k
            sc.slots[ns, 1] = j
            ns += 1
    if ns == 0:
        return
    _eval_slots(sc, ns, loc.per, ob, par)
    for sl in range(ns):
        _take(sc, loc, sc.slots[sl, 0], sc.slots[sl, 1], sl * loc.per)


@_jit(inline="always")
def _best(sc: Scratch, loc: Local, k: int) -> int:
    """Node ``k``'s move (1..4), or -1 to stay.  As the paper's loop: each direction in turn must beat the
    best so far by ``tol``, so a near tie goes to the earlier direction, whatever the rounding."""
    best = sc.e[k, 0]
    jb = -1
    for j in range(1, 5):
        if _inside(loc.bounds, sc.qx[k, j], sc.qy[k, j]) and sc.e[k, j] < best - loc.tol:
            best = sc.e[k, j]
            jb = j
    return jb


@_jit(inline="always")
def _moved_terms(ca: Caches, sc: Scratch, loc: Local, k: int, i: int, jb: int) -> None:
    """After node ``i`` (chunk's ``k``) took move ``jb``: store its new collision terms (no cutoff), or mark
    them stale (with one: they were computed over its kept obstacles only)."""
    if loc.line:
        if loc.exact:
            ca.cache[i - 1] = sc.coll[k, 2 * jb]
            ca.cache[i] = sc.coll[k, 2 * jb + 1]
        else:
            ca.dirty[i - 1] |= 2
            ca.dirty[i] |= 2
    elif loc.exact:
        ca.cache[i] = sc.coll[k, jb]
    else:
        ca.dirty[i] |= 2


@_jit(inline="always")
def _move(path: Array, nodes: Any, step: float, loc: Local, st: Stage, ca: Caches, sc: Scratch) -> int:
    """Move each of ``nodes`` to its best position, if it beats staying; the number moved."""
    moved = 0
    for k in range(nodes.shape[0]):
        i = nodes[k]
        jb = _best(sc, loc, k)
        if jb < 0:
            st.quiet[i] = True
            st.qstep[i] = step
            continue
        path[i, 0] = sc.qx[k, jb]
        path[i, 1] = sc.qy[k, jb]
        moved += 1
        st.quiet[i - 1] = False
        st.quiet[i] = False
        st.quiet[i + 1] = False
        ca.dirty[i] |= 1  # its g, for max(G)
        if loc.use_coll:
            _moved_terms(ca, sc, loc, k, i, jb)
    return moved


@_jit()
def _local(n: int, ob: Obstacles, par: Params, st: Stage) -> Local:
    """The coefficients of a local comparison on a path of ``n`` nodes (as ``EnergyField.local_energy``)."""
    line = par.mode == 0
    m = par.samples if line else 1
    n_seg = max(n - 1, 1)
    if line:
        coll_coef = 1.0 if par.segsum else 1.0 / n_seg
    elif par.mode == 2:
        coll_coef = 1.0
    else:
        coll_coef = 1.0 / max(n if par.ends else n - 2, 1)
    use_coll = ob.reach.shape[0] > 0 and par.weight > 0.0
    per = 2 * m if line else 1
    exact = par.cut == np.inf
    return Local(_path_coef(n, par), coll_coef, par.weight, line, m, per, exact, use_coll, st.bounds, st.tol)


@_jit()
def _sweep(path: Array, step: float, st: Stage, ob: Obstacles, par: Params, ca: Caches, sc: Scratch) -> int:
    """One FDS sweep: the groups of ``st.order`` one after the other, the nodes of a group (never two
    neighbours) evaluated together, a chunk at a time, then moved; the number of nodes moved.

    Without a cutoff the current position's terms come from ``ca.cache`` and a move stores its new ones
    there; with one, each node evaluates its five positions on its own obstacles and a move marks it
    ``dirty``.  A node is skipped when it was last evaluated at this step, did not move, and neither it nor
    a neighbour has moved since: its decision is a function of those three positions and the step, so it
    stays "no".
    """
    loc = _local(path.shape[0], ob, par, st)
    CH = sc.keep.shape[0]
    moved = 0
    for g in range(st.gstart.shape[0] - 1):
        G = 0
        for oi in range(st.gstart[g], st.gstart[g + 1]):
            i = st.order[oi]
            if not (st.quiet[i] and st.qstep[i] == step):
                sc.active[G] = i
                G += 1
        for c0 in range(0, G, CH):
            nodes = sc.active[c0 : min(c0 + CH, G)]
            _springs(path, nodes, step, loc, sc)
            if loc.use_coll:
                _candidates(path, nodes, ob, par, loc, ca.cache, sc)
            moved += _move(path, nodes, step, loc, st, ca, sc)
    return moved


@_jit(inline="always")
def _iteration(
    path: Array, step: float, st: Stage, ob: Obstacles, par: Params, ca: Caches, sc: Scratch, wk: Work
) -> int:
    """A sweep, then the exact energies into ``ca.totals``; the number of nodes moved."""
    moved = 0
    for i in range(ca.dirty.shape[0]):
        ca.dirty[i] = 0
    if step > 0.0:
        moved = _sweep(path, step, st, ob, par, ca, sc)
    _refresh(path, ob, par, ca, wk)
    _totals(path, ca, par, ob.reach.shape[0] > 0)
    return moved


@_jit(inline="always")
def _step(rule: StepRule, max_G: float, halvings: float) -> float:
    if rule.fixed:
        return min(rule.step, rule.max_step)
    return min(max(max_G, rule.min_G) * rule.l0 * 0.5**halvings, rule.max_step)


@_jit()
def _stopped(st: Stage, total: float, moved: int, step: float) -> bool:
    """Record an iteration's total; whether the stage has converged (and halve the variable step instead
    when that is the rule)."""
    rule = st.rule
    W = STALL_WINDOW + 1
    st.win[st.seen[0] % W] = total
    st.seen[0] += 1
    if moved == 0:
        if not rule.fixed and rule.adaptive and step >= rule.min_step:
            st.halvings[0] += 1.0
        else:
            return True
    if rule.tolerance > 0.0 and st.seen[0] > STALL_WINDOW:
        last = st.win[(st.seen[0] - 1) % W]
        return st.win[(st.seen[0] - 1 - STALL_WINDOW) % W] - last < rule.tolerance * abs(last)
    return False


@_jit()
def _work(n: int, par: Params) -> Work:
    """Scratch memory for :func:`_refresh` on a path of ``n`` nodes."""
    m = par.samples if par.mode == 0 else 1
    size = n * m
    pts = Points(np.empty(size), np.empty(size), np.empty(size), np.empty(size), np.empty(size))
    return Work(pts, np.empty(n, dtype=np.int64), (np.arange(m) + 0.5) / m)


#: :func:`_work` run by Python (the Python side's calls): numpy allocates as fast, and a compiled function that
#: returns a named tuple of arrays pays ~14 µs to box it.
_work_numpy: Any = getattr(_work, "py_func", _work)


@_jit()
def _scratch(n: int, ob: Obstacles, par: Params) -> Scratch:
    """A sweep's scratch memory for a path of ``n`` nodes (see :class:`Scratch`)."""
    CH = min(CHUNK, n)
    line = par.mode == 0
    m = par.samples if line else 1
    size = 4 * CH * (2 * m if line else 1)  # the points of at most four candidates per node
    return Scratch(
        Points(np.empty(size), np.empty(size), np.empty(size), np.empty(size), np.empty(size)),
        (np.arange(m) + 0.5) / m,
        np.empty((CH, 5)),
        np.empty((CH, 5)),
        np.empty((CH, 5)),
        np.empty((CH, 10)),
        np.empty((4 * CH, 2), dtype=np.int64),
        np.ones((CH, ob.reach.shape[0]), dtype=np.bool_),
        np.full((CH, ob.pk.shape[0], ob.pn.shape[1]), 2, dtype=np.int8),  # every edge computed
        np.empty(n, dtype=np.int64),
    )


@_jit()
def _run(path: Array, st: Stage, ob: Obstacles, par: Params, ca: Caches, snaps: Array, recs: Array) -> tuple[int, bool]:
    """Up to ``len(snaps)`` iterations of one stage, as ``search._Descent.descend`` runs them.

    Each leaves its path in ``snaps[k]`` and (total, path, collision; step; moved) in ``recs[k]``.  Returns
    how many iterations ran and whether the stage converged.
    """
    sc = _scratch(path.shape[0], ob, par)
    wk = _work(path.shape[0], par)
    t = ca.totals
    for k in range(snaps.shape[0]):
        step = _step(st.rule, t[3], st.halvings[0])
        moved = _iteration(path, step, st, ob, par, ca, sc, wk)
        for i in range(path.shape[0]):
            snaps[k, i, 0] = path[i, 0]
            snaps[k, i, 1] = path[i, 1]
        recs[k, 0] = t[2]
        recs[k, 1] = t[0]
        recs[k, 2] = t[1]
        recs[k, 3] = step
        recs[k, 4] = moved
        if _stopped(st, t[2], moved, step):
            return k + 1, True
    return snaps.shape[0], False


class Grid(NamedTuple):
    """The roadmap's grid (:mod:`fds_core.roadmap`): ``nx × ny`` cells of side ``cell``, flat index ``i·ny + j``."""

    free: np.ndarray  # bool (nx·ny,): the cells a path may use
    nx: int
    ny: int
    cell: float
    xs: Array  # (nx,): the cells' centres' x
    ys: Array  # (ny,): and y


@_jit(inline="always")
def _heap_push(hk: Array, hv: Any, n: int, key: float, value: int) -> int:
    """Push ``value`` with ``key`` onto the binary heap in ``hk``/``hv`` of ``n`` entries; the new size."""
    i = n
    hk[i] = key
    hv[i] = value
    while i > 0:
        p = (i - 1) // 2
        if hk[p] <= hk[i]:
            break
        hk[p], hk[i] = hk[i], hk[p]
        hv[p], hv[i] = hv[i], hv[p]
        i = p
    return n + 1


@_jit()
def astar(grid: Grid, src: Any, d0: Array, is_target: Any, goal: Array, prev: Any) -> int:
    """The roadmap's search, compiled with the kernel.

    A* over the 8-connected free cells of ``grid`` from ``src`` (costs ``d0``) to the first target cell
    popped; ``prev`` gets each reached cell's predecessor (-1 at a source).  The target's index, or -1.  A
    binary heap in arrays, so that numba compiles it (plain Python runs it the same)."""
    free, nx, ny, cell, xs, ys = grid
    size = nx * ny
    dist = np.full(size, np.inf)
    done = np.zeros(size, dtype=np.bool_)
    cap = 8 * size + len(src) + 1
    hk = np.empty(cap)
    hv = np.empty(cap, dtype=np.int64)
    n = 0
    gx, gy = goal[0], goal[1]
    diag = cell * math.sqrt(2.0)
    for s in range(len(src)):
        c = src[s]
        if d0[s] < dist[c]:
            dist[c] = d0[s]
            prev[c] = -1
            n = _heap_push(hk, hv, n, d0[s] + math.hypot(xs[c // ny] - gx, ys[c % ny] - gy), c)
    while n > 0:
        c = hv[0]
        # pop
        n -= 1
        hk[0] = hk[n]
        hv[0] = hv[n]
        i = 0
        while True:
            a = 2 * i + 1
            if a >= n:
                break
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
            return c
        ci = c // ny
        cj = c % ny
        for di in range(-1, 2):
            for dj in range(-1, 2):
                if di == 0 and dj == 0:
                    continue
                a_i = ci + di
                a_j = cj + dj
                if a_i < 0 or a_i >= nx or a_j < 0 or a_j >= ny:
                    continue
                q = a_i * ny + a_j
                if not free[q] or done[q]:
                    continue
                nd = dist[c] + (diag if di != 0 and dj != 0 else cell)
                if nd < dist[q]:
                    dist[q] = nd
                    prev[q] = c
                    n = _heap_push(hk, hv, n, nd + math.hypot(xs[a_i] - gx, ys[a_j] - gy), q)
    return -1


# -- exact geometry, compiled: the roadmap's and the planner's clearance tests ---------------------------


class Exact(NamedTuple):
    """Obstacles for exact geometry (:func:`exact_shapes`): circles, then convex polygons."""

    circ: Array  # (C, 3): centre x, y, radius
    pv: Array  # (P, K, 2): each polygon's vertices, counter-clockwise, padded with the last
    pn: Array  # (P, K, 2): its edges' unit inward normals (zero for padding)
    pb: Array  # (P, K): their offsets, ``pn·p + pb >= 0`` inside (+huge for padding)
    pk: Array  # (P,) int64: its edge count
    disc: Array  # (P, 3): its vertex mean x, y and the radius of the disc about it that holds it


@_jit(contract=False, inline="always")
def _point_segment(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    """Distance from a point to a segment (as :func:`fds_core.geometry._point_segment_distance`)."""
    abx, aby = bx - ax, by - ay
    denom = abx * abx + aby * aby
    t = ((px - ax) * abx + (py - ay) * aby) / (denom if denom > 0 else 1.0)
    t = min(max(t, 0.0), 1.0)
    dx = px - (ax + t * abx)
    dy = py - (ay + t * aby)
    return math.sqrt(dx * dx + dy * dy)


@_jit(contract=False, inline="always")
def _orient(px: float, py: float, qx: float, qy: float, rx: float, ry: float) -> float:
    return (qx - px) * (ry - py) - (qy - py) * (rx - px)


@_jit(contract=False, inline="always")
def _depth(ex: Exact, q: int, ax: float, ay: float, dx: float, dy: float, t: float) -> float:
    """How deep inside polygon ``q`` the point ``a + t·d`` lies (negative: outside), ``min_k e_k``."""
    pn, pb = ex.pn, ex.pb
    depth = math.inf
    for k in range(ex.pk[q]):
        e0 = pn[q, k, 0] * ax + pn[q, k, 1] * ay + pb[q, k]
        depth = min(depth, e0 + t * (pn[q, k, 0] * dx + pn[q, k, 1] * dy))
    return depth


@_jit(contract=False)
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


@_jit(contract=False)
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


@_jit(contract=False)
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


@_jit(contract=False)
def segments_clear(ex: Exact, a: Array, b: Array, need: float) -> Any:
    """Whether each segment ``a[s]``–``b[s]`` keeps a clearance above ``need`` from every obstacle."""
    out = np.empty(a.shape[0], dtype=np.bool_)
    for s in range(a.shape[0]):
        out[s] = segment_clearance_min(ex, a[s, 0], a[s, 1], b[s, 0], b[s, 1], need) > need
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


# -- the Python side ------------------------------------------------------------------------------------


def comparison_bound(field: EnergyField, n_nodes: int) -> float:
    """Largest error the cutoff can put into one compared (local) energy; 0 without a cutoff.

    Every obstacle counted as if it were left out of the comparison: ``2·w·Σ_j ε_j / n_seg`` for the
    line integral, ``w·coef·Σ_j ε_j`` for the node mean or sum.
    """
    s = field.settings
    c = s.cutoff
    if c is None or field.shapes.count == 0:
        return 0.0
    per_sample = float(obstacle_bounds(field).sum())
    if s.collision_energy == "segments":
        return 2.0 * s.collision_weight * per_sample
    if s.collision_energy == "line":
        return 2.0 * s.collision_weight * per_sample / max(n_nodes - 1, 1)
    return s.collision_weight * field.collision_coefficient(n_nodes) * per_sample


def obstacle_bounds(field: EnergyField) -> Array:
    """``ε_j`` per obstacle (scenario order): how much its density can vary over a box it is left out of."""
    s = field.settings
    sh = field.shapes
    c = s.cutoff if s.cutoff is not None else np.inf
    tail = math.exp(-c) if np.isfinite(c) else 0.0
    per_circle = tail / (4 * field.tau) if s.circle_form == "boundary" else tail
    eps_c = np.full(len(sh.radii), per_circle)
    eps_p = sh.edge_counts.astype(np.float64) * tail / (4 * field.tau)
    return sh.to_scenario_order(eps_c, eps_p) * field.scale  # the support's rescaling (its clip only narrows)


@dataclass
class KernelField:
    """An :class:`EnergyField` as the kernel's arrays and settings."""

    ob: Obstacles
    par: Params

    @property
    def has_obstacles(self) -> bool:
        return len(self.ob.reach) > 0

    def caches(self, n: int) -> Caches:
        """Empty caches for a path of ``n`` nodes, every value stale."""
        return Caches(np.zeros(n), np.zeros(n), np.full(n, 3, dtype=np.int8), np.zeros(4))

    def work(self, n: int) -> Work:
        """Scratch memory for :func:`_refresh` on a path of ``n`` nodes."""
        return _work_numpy(n, self.par)  # type: ignore[no-any-return]

    def refresh(self, path: Array, ca: Caches) -> None:
        """:func:`_refresh` on this field's arrays, with scratch memory of its own."""
        _refresh(path, self.ob, self.par, ca, self.work(len(path)))

    @classmethod
    def of(cls, field: EnergyField) -> KernelField:
        cached = getattr(field, "_kernel_field", None)
        if cached is not None:
            return cached  # type: ignore[no-any-return]
        s = field.settings
        sh = field.shapes
        circ = np.ascontiguousarray(np.column_stack([sh.centers, sh.radii]).reshape(-1, 3))
        c = s.cutoff if s.cutoff is not None else np.inf
        cut = c * field.T
        r = sh.radii
        U, tau = field.unit, field.tau
        if not np.isfinite(c):
            reach = np.full(len(r), np.inf)
        elif s.circle_form == "boundary":
            reach = r + cut
        else:
            # (u - 0.5)/tau <= -c  <=>  d^2 >= U r - U^2 (0.5 - c tau)   (literal)
            #                       <=>  d^2 >= r^2 - U^2 (0.5 - c tau)  (squared)
            a = U * r if s.circle_form == "literal" else r * r
            reach = np.sqrt(np.maximum(a - U * U * (0.5 - c * tau), 0.0))
            if s.interior_slope > 0:
                reach = np.maximum(reach, r + field.T)  # the ramp is exactly zero farther than T outside
        cut_r2 = np.where(np.isfinite(reach), reach * reach, np.inf)
        par = Params(
            T=float(field.T),
            tau=float(field.tau),
            unit=float(field.unit),
            form=FORMS[s.circle_form],
            slope=float(s.interior_slope),
            weight=float(s.collision_weight),
            mode=MODES[s.collision_energy],
            samples=int(field.samples),
            ends=bool(s.endpoints_in_G),
            cut=float(cut),
            path_form=PATH_FORMS[s.path_energy],
            floor=float(field.floor),
            scale=float(field.scale),
            segsum=s.collision_energy == "segments",
            diag2=float(field.diagonal**2),
        )
        ob = Obstacles(
            circ=circ,
            reach=_reach_table(field, cut_r2),
            pn=np.ascontiguousarray(sh.normals),
            pb=np.ascontiguousarray(sh.offsets),
            pk=np.ascontiguousarray(sh.edge_counts, dtype=np.int64),
        )
        kf = cls(ob, par)
        field._kernel_field = kf  # type: ignore[attr-defined]
        return kf


def _reach_table(field: EnergyField, cut_r2: Array) -> Array:
    """The kernel's ``reach`` (M, 5): circles' cutoff radius squared, then every obstacle's support box.

    Outside its support box an obstacle's density is exactly 0 (the support's rescaled second layer, and the
    interior ramp beyond ``T``); the box is grown by a hair more than the support so that rounding never
    leaves a skipped point with a positive value.  Without a support every box is the whole plane.
    """
    s = field.settings
    sh = field.shapes
    nc, npoly = len(sh.radii), len(sh.edge_counts)
    table = np.full((nc + npoly, 5), np.inf)
    table[:nc, 0] = cut_r2
    table[:, 1:3] = -np.inf
    if s.support is not None:
        pad = (1.0 + 1e-6) * max(s.support, 1.0 if s.interior_slope > 0 else 0.0) * field.T + 1e-9 * field.bounds.size
        r = sh.radii
        if s.circle_form == "boundary":
            radius = r + pad
        else:  # u = a − d²·b falls below σ(−support) beyond this distance
            U = field.unit
            a = U * r if s.circle_form == "literal" else r * r
            radius = np.sqrt(np.maximum(a - U * U * (1.0 / (1.0 + math.exp(s.support))), 0.0)) * (1 + 1e-6)
            if s.interior_slope > 0:
                radius = np.maximum(radius, r + (1.0 + 1e-6) * field.T)
            radius = radius + 1e-9 * field.bounds.size
        table[:nc, 1:3] = sh.centers - radius[:, None]
        table[:nc, 3:5] = sh.centers + radius[:, None]
        if npoly:  # (padding repeats a polygon's last vertex: it changes neither bound)
            table[nc:, 1:3] = sh.vertices.min(axis=1) - pad
            table[nc:, 3:5] = sh.vertices.max(axis=1) + pad
    return np.ascontiguousarray(table)


def keep_masks(field: EnergyField, x0: Array, y0: Array, x1: Array, y1: Array) -> tuple[np.ndarray, Array]:
    """The cutoff in numpy, box by box, as the kernel applies it: which obstacles each box keeps (g, M; scenario
    order) and each polygon edge's state there (g, P, K: 2 computed, 0/1 saturated)."""
    ob = KernelField.of(field).ob
    sh = field.shapes
    cut = KernelField.of(field).par.cut
    slope = field.settings.interior_slope
    x0, y0, x1, y1 = (np.asarray(v, dtype=np.float64)[:, None] for v in (x0, y0, x1, y1))
    cx, cy = ob.circ[:, 0][None], ob.circ[:, 1][None]
    ddx = np.maximum(np.maximum(x0 - cx, cx - x1), 0.0)
    ddy = np.maximum(np.maximum(y0 - cy, cy - y1), 0.0)
    keep_c = ddx * ddx + ddy * ddy < ob.reach[: len(ob.circ), 0][None]
    nx, ny = sh.normals[..., 0][None], sh.normals[..., 1][None]  # (1, P, K)
    cxm, cym = (0.5 * (x0 + x1))[..., None], (0.5 * (y0 + y1))[..., None]
    hw, hh = (0.5 * (x1 - x0))[..., None], (0.5 * (y1 - y0))[..., None]
    with np.errstate(invalid="ignore", over="ignore"):
        ec = nx * cxm + ny * cym + sh.offsets[None]
        flat = np.abs(ec) - (np.abs(nx) * hw + np.abs(ny) * hh) >= cut
    es = np.where(flat, np.where(ec < 0.0, 0, 1), 2).astype(np.float64)
    outside = (flat & (ec < 0.0)).any(axis=-1)
    keep_p = ~(flat.all(axis=-1) & (outside | (slope == 0.0)))
    return sh.to_scenario_order(keep_c.astype(np.float64), np.asarray(keep_p, dtype=np.float64)) > 0.5, es


def order_of(n: int, order: str) -> tuple[np.ndarray, np.ndarray]:
    """The free nodes in the order a sweep visits them, and where each group starts (and the last ends)."""
    free = np.arange(1, n - 1, dtype=np.int64)
    if order == "red-black":
        odd, even = free[0::2], free[1::2]
        return np.ascontiguousarray(np.concatenate([odd, even])), np.array([0, len(odd), len(free)], dtype=np.int64)
    return free, np.arange(len(free) + 1, dtype=np.int64)


class State:
    """One stage of a descent in the kernel: the field's arrays, exact caches and the step rule's state."""

    def __init__(
        self, field: EnergyField, path: Array, bounds: Array, tol: float, min_step: float, max_step: float = np.inf
    ) -> None:
        s = field.settings
        self.kf = kf = KernelField.of(field)
        n = len(path)
        order, gstart = order_of(n, s.order)
        rule = StepRule(
            fixed=s.step_mode == "fixed",
            step=float(field.step),
            l0=float(field.l0),
            min_step=float(min_step),
            adaptive=bool(s.adaptive_step),
            tolerance=float(s.tolerance),
            min_G=float(s.min_G),
            max_step=float(max_step),
        )
        self.stage = Stage(
            order=order,
            gstart=gstart,
            bounds=np.ascontiguousarray(bounds, dtype=np.float64),
            tol=float(tol),
            quiet=np.zeros(n, dtype=np.bool_),
            qstep=np.zeros(n),
            rule=rule,
            win=np.zeros(STALL_WINDOW + 1),
            seen=np.ones(1, dtype=np.int64),
            halvings=np.zeros(1),
        )
        self.caches = kf.caches(n)
        kf.refresh(path, self.caches)
        _totals(path, self.caches, kf.par, kf.has_obstacles)
        self.stage.win[0] = self.caches.totals[2]

    def run(self, path: Array, iterations: int) -> tuple[Array, Array, bool]:
        """Up to ``iterations`` iterations in place: the path after each, their records, whether it converged."""
        n = len(path)
        snaps = np.empty((iterations, n, 2))
        recs = np.empty((iterations, 5))
        kf = self.kf
        count, converged = _run(path, self.stage, kf.ob, kf.par, self.caches, snaps, recs)
        return snaps[:count], recs[:count], bool(converged)


class Recorder:
    """Exact energies of a sequence of full paths that change a little each time (the multilevel search's
    records): caches kept between calls, so each refreshes only the segments whose ends moved."""

    def __init__(self, field: EnergyField, path: Array) -> None:
        self.kf = KernelField.of(field)
        n = len(path)
        self.prev = np.ascontiguousarray(path, dtype=np.float64).copy()
        self.caches = self.kf.caches(n)
        self.work = self.kf.work(n)
        _refresh(self.prev, self.kf.ob, self.kf.par, self.caches, self.work)

    def many(self, paths: Array) -> Array:
        """(path, collision, total, max(G)) of each of ``paths`` (k, n, 2), in order: (k, 4)."""
        kf = self.kf
        out = np.empty((len(paths), 4))
        _records(np.ascontiguousarray(paths, dtype=np.float64), self.prev, kf.ob, kf.par, self.caches, self.work, out)
        return out


def energies(field: EnergyField, path: Array) -> tuple[float, float, float, float]:
    """(path, collision, total, max(G)) of ``path``, exact, by the kernel."""
    kf = KernelField.of(field)
    n = len(path)
    ca = kf.caches(n)
    _energies(np.ascontiguousarray(path, dtype=np.float64), kf.ob, kf.par, ca, kf.work(n))
    L, C, E, G = ca.totals.tolist()
    return L, C, E, G


_compile_seconds: float | None = None


def warm_up() -> float:
    """Compile (or load from the cache) every kernel; the seconds it took, once per process.

    In a process that has not loaded numba yet this loads it (:func:`fds_core.backend.load`, which comes
    back here); 0 where the process plans with numpy."""
    global _compile_seconds
    if _compile_seconds is not None:
        return _compile_seconds
    if not HAVE_NUMBA:
        return _backend.load() or 0.0
    from .scenario import Scenario

    t0 = time.perf_counter()
    sc = Scenario.model_validate(
        {
            "bounds": {"xmin": 0, "xmax": 10, "ymin": 0, "ymax": 10},
            "start": [0, 0],
            "goal": [10, 10],
            "obstacles": [
                {"type": "circle", "center": [5, 5], "radius": 1},
                {"type": "rectangle", "center": [2, 7], "size": [1, 1]},
            ],
            "planner": {"nodes": 6},
        }
    )
    from .energy import EnergyField

    bounds = np.array([0.0, 0.0, 10.0, 10.0])
    for mode in ("line", "mean"):
        f = EnergyField(sc, sc.planner.model_copy(update={"collision_energy": mode}))
        path = np.linspace([0.0, 0.0], [10.0, 10.0], 6)
        State(f, path, bounds, 1e-12, 1e-4).run(path, 2)
        energies(f, path)
        Recorder(f, path).many(path[None] + 0.01)
    xs = np.array([0.5, 1.5, 2.5])
    target = np.zeros(9, dtype=np.bool_)
    target[8] = True
    grid = Grid(np.ones(9, dtype=np.bool_), 3, 3, 1.0, xs, xs)
    astar(grid, np.array([0], dtype=np.int64), np.zeros(1), target, np.array([2.0, 2.0]), np.full(9, -2))
    ex = exact_shapes(f.shapes)  # the exact geometry, as EnergyField.clearance and the roadmap call it
    polyline_clearance(ex, path, -math.inf)
    segments_clear(ex, path[:-1], np.ascontiguousarray(path[1:]), 0.0)
    segment_clearance_min(ex, 0.0, 0.0, 10.0, 10.0, -math.inf)
    _compile_seconds = time.perf_counter() - t0
    return _compile_seconds
