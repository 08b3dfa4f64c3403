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

Numerics: ``exp`` is a vectorisable polynomial (range reduction by ``ln 2``,
degree 13, within 1 ulp of ``numpy.exp``; arguments clamped to ±700 where
the sigmoid is 0 or 1 to 1e-304).  Compiled with ``cache=True`` (the first
run compiles, in a few seconds, and later processes load the cache) and
``nogil=True`` so that the visualiser's planner thread does not hold the GIL.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from . import backend as _backend
from .geometry import Array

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

#: The compiled kernel is on; until fds_core.backend loads it, a placeholder whose truth loads it.
#: ``FDS_KERNEL=numpy`` forces the numpy fallback even with numba installed.
ENABLED: bool = _backend.enabled_flag(HAVE_NUMBA)

FORMS = {"boundary": 0, "literal": 1, "squared": 2}
MODES = {"segments": 0, "line": 0, "mean": 1, "sum": 2}  # 0: sampled along the segments
PATH_FORMS = {"normalized": 0, "raw": 1, "map": 2}

# Parameter vector layout (float64), one per field.  P_FLOOR and P_SCALE rescale each obstacle's second
# layer, ``max(o - floor, 0)·scale`` (the support; 0 and 1 without one); P_SEGSUM: the segments' means
# summed (1, "segments") or averaged (0, "line").
(
    P_T,
    P_TAU,
    P_UNIT,
    P_FORM,
    P_SLOPE,
    P_WEIGHT,
    P_MODE,
    P_SAMPLES,
    P_ENDS,
    P_CUT,
    P_PATHFORM,
    P_FLOOR,
    P_SCALE,
    P_SEGSUM,
) = range(14)
N_PAR = 14


def _jit(**kw: Any) -> Any:
    def wrap(fn: Any) -> Any:
        if not HAVE_NUMBA:
            return fn
        return numba.njit(cache=True, nogil=True, fastmath={"contract"}, error_model="numpy", **kw)(fn)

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


@_jit()
def _acc_circle(px: Array, py: Array, circ: Array, c: int, par: Array, slope: float, out: Array) -> None:
    """``out +=`` circle ``c``'s ``o`` (eqs. 3-4) plus ``slope`` times its interior ramp, at every point.

    (Loops run over ``range(len)``: numba then knows the index is never negative, and they vectorise.)
    """
    inv_T = 1.0 / par[P_T]
    inv_tau = 1.0 / par[P_TAU]
    lo = par[P_FLOOR]
    sc = par[P_SCALE]
    cx = circ[c, 0]
    cy = circ[c, 1]
    r = circ[c, 2]
    form = int(par[P_FORM])
    if form == 0:
        for i in range(px.shape[0]):
            dx = px[i] - cx
            dy = py[i] - cy
            depth = r - math.sqrt(dx * dx + dy * dy)
            u = _sig(depth * inv_T)
            o = max(_sig((u - 0.5) * inv_tau) - lo, 0.0) * sc
            out[i] += o + slope * max(1.0 + depth * inv_T, 0.0)
    else:
        unit = par[P_UNIT]
        a = r / unit if form == 1 else r * r / (unit * unit)
        b = 1.0 / (unit * unit)
        for i in range(px.shape[0]):
            dx = px[i] - cx
            dy = py[i] - cy
            d2 = dx * dx + dy * dy
            depth = r - math.sqrt(d2)
            o = max(_sig((a - d2 * b - 0.5) * inv_tau) - lo, 0.0) * sc
            out[i] += o + slope * max(1.0 + depth * inv_T, 0.0)


@_jit()
def _acc_poly(
    px: Array,
    py: Array,
    pn: Array,
    pb: Array,
    pk: Any,
    p: int,
    par: Array,
    slope: float,
    out: Array,
    su: Array,
    dep: Array,
    es: Any,
) -> None:
    """``out +=`` polygon ``p``'s ``o`` (eqs. 1, 2, 4) plus ``slope`` times its interior ramp, at every point.

    ``es[k]`` says how edge ``k``'s neuron is taken: 2 computed; 1 as 1 and 0 as 0 (saturated beyond the
    cutoff over every point: the neuron is then within ``e^-c`` of that value).
    """
    inv_T = 1.0 / par[P_T]
    inv_tau = 1.0 / par[P_TAU]
    K = pk[p]
    for i in range(px.shape[0]):
        su[i] = 0.0
        dep[i] = np.inf
    for k in range(K):
        nx = pn[p, k, 0]
        ny = pn[p, k, 1]
        b0 = pb[p, k]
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
    lo = par[P_FLOOR]
    sc = par[P_SCALE]
    for i in range(px.shape[0]):
        o = max(_sig((su[i] - bias) * inv_tau) - lo, 0.0) * sc
        out[i] += o + slope * max(1.0 + dep[i] * inv_T, 0.0)


@_jit()
def _density(
    px: Array,
    py: Array,
    npts: int,
    block: int,
    circ: Array,
    reach: Array,
    pn: Array,
    pb: Array,
    pk: Any,
    par: Array,
    slope: float,
    out: Array,
    su: Array,
    dep: Array,
) -> None:
    """``out[:npts]`` = the density over every obstacle: ``g`` plus ``slope`` times the ramps.

    Points go in blocks of ``block`` (a segment's samples, or single nodes); an obstacle whose support box
    (``reach``) misses a block's box adds exactly nothing there and is skipped (each point still sums its
    obstacles in scenario order).
    """
    for i in range(npts):
        out[i] = 0.0
    every = np.full(pn.shape[1], 2, dtype=np.int8)
    for b0 in range(0, npts, block):
        b1 = min(b0 + block, npts)
        _acc_block(px, py, b0, b1, circ, reach, pn, pb, pk, par, slope, out, su, dep, every)


@_jit()
def _acc_block(
    px: Array,
    py: Array,
    b0: int,
    b1: int,
    circ: Array,
    reach: Array,
    pn: Array,
    pb: Array,
    pk: Any,
    par: Array,
    slope: float,
    out: Array,
    su: Array,
    dep: Array,
    es: Any,
) -> None:
    """``out[b0:b1] +=`` every obstacle whose support box meets the points' box (``es``: polygon edge states)."""
    x0 = y0 = np.inf
    x1 = y1 = -np.inf
    for i in range(b0, b1):
        x0 = min(x0, px[i])
        x1 = max(x1, px[i])
        y0 = min(y0, py[i])
        y1 = max(y1, py[i])
    nc = circ.shape[0]
    for ob in range(nc + pk.shape[0]):
        if reach[ob, 1] > x1 or reach[ob, 3] < x0 or reach[ob, 2] > y1 or reach[ob, 4] < y0:
            continue
        if ob < nc:
            _acc_circle(px[b0:b1], py[b0:b1], circ, ob, par, slope, out[b0:b1])
        else:
            _acc_poly(px[b0:b1], py[b0:b1], pn, pb, pk, ob - nc, par, slope, out[b0:b1], su[b0:b1], dep[b0:b1], es)


@_jit(inline="always")
def _diag2(par: Array) -> float:
    return par[N_PAR]  # the map's diagonal squared, stored after the named parameters


@_jit(inline="always")
def _path_coef(n: int, par: Array) -> float:
    """The factor on ``Σ|Δp|²`` (as ``EnergyField.path_coefficient``)."""
    form = int(par[P_PATHFORM])
    if form == 1:
        return 1.0
    if form == 2:
        return 1.0 / (par[P_UNIT] * par[P_UNIT])
    return (n - 1) / _diag2(par)


@_jit()
def _refresh(
    path: Array,
    dirty: Any,
    circ: Array,
    reach: Array,
    pn: Array,
    pb: Array,
    pk: Any,
    par: Array,
    cache: Array,
    gnode: Array,
    rw: Array,
    idx: Any,
) -> None:
    """Recompute, exactly, every cached value ``dirty`` marks.

    ``gnode[i]`` is the paper's ``g`` at node ``i`` (for ``max(G)``), refreshed where ``dirty[i] & 1``;
    ``cache[i]`` is segment ``i``'s mean density (line; node ``i`` to ``i + 1``) or node ``i``'s density
    (mean, sum), refreshed where ``dirty[i] & 2``.
    """
    n = path.shape[0]
    if circ.shape[0] + pk.shape[0] == 0:
        return
    mode = int(par[P_MODE])
    m = int(par[P_SAMPLES]) if mode == 0 else 1
    slope = par[P_SLOPE]
    size = n * m
    px = rw[0:size]
    py = rw[size : 2 * size]
    d = rw[2 * size : 3 * size]
    su = rw[3 * size : 4 * size]
    dep = rw[4 * size : 5 * size]
    cnt = 0
    for i in range(n):
        if dirty[i] & 1:
            idx[cnt] = i
            px[cnt] = path[i, 0]
            py[cnt] = path[i, 1]
            cnt += 1
    if cnt:
        _density(px, py, cnt, 1, circ, reach, pn, pb, pk, par, 0.0, d, su, dep)
        for k in range(cnt):
            gnode[idx[k]] = d[k]
    cnt = 0
    last = n - 1 if mode == 0 else n
    for i in range(last):
        if dirty[i] & 2:
            idx[cnt] = i
            if mode == 0:
                for q in range(m):
                    t = (q + 0.5) / m
                    px[cnt * m + q] = path[i, 0] + t * (path[i + 1, 0] - path[i, 0])
                    py[cnt * m + q] = path[i, 1] + t * (path[i + 1, 1] - path[i, 1])
            else:
                px[cnt] = path[i, 0]
                py[cnt] = path[i, 1]
            cnt += 1
    if cnt:
        _density(px, py, cnt * m, m, circ, reach, pn, pb, pk, par, slope, d, su, dep)
        for k in range(cnt):
            acc = 0.0
            for q in range(m):
                acc += d[k * m + q]
            cache[idx[k]] = acc / m


@_jit()
def _refresh_size(n: int, par: Array) -> int:
    return 5 * n * (int(par[P_SAMPLES]) if int(par[P_MODE]) == 0 else 1)


@_jit()
def _totals(path: Array, cache: Array, gnode: Array, par: Array, has_obstacles: bool, out: Array) -> None:
    """(path, collision, total, max(G)) from the caches: ``out[0:4]``, summed as ``EnergyField.energies`` does."""
    n = path.shape[0]
    L = 0.0
    for i in range(n - 1):
        dx = path[i + 1, 0] - path[i, 0]
        dy = path[i + 1, 1] - path[i, 1]
        L += dx * dx + dy * dy
    L *= _path_coef(n, par)
    mode = int(par[P_MODE])
    ends = par[P_ENDS] != 0.0
    first = 0 if ends else 1
    last = n if ends else n - 1
    C = 0.0
    G = 0.0
    if has_obstacles and n >= 2:
        if mode == 0:
            n_seg = n - 1
            if par[P_SEGSUM] != 0.0:
                for s in range(n - 1):
                    C += cache[s]
            else:
                for s in range(n - 1):
                    C += cache[s] / n_seg
        elif last > first:
            acc = 0.0
            for i in range(first, last):
                acc += cache[i]
            C = acc if mode == 2 else acc / (last - first)
        if last > first:
            G = gnode[first]
            for i in range(first + 1, last):
                G = max(G, gnode[i])
    out[0] = L
    out[1] = C
    out[2] = L + par[P_WEIGHT] * C
    out[3] = G


@_jit()
def _energies(path: Array, circ: Array, reach: Array, pn: Array, pb: Array, pk: Any, par: Array, out: Array) -> None:
    """Exact (path, collision, total, max(G)) of ``path``: ``out[0:4]``."""
    n = path.shape[0]
    cache = np.zeros(n)
    gnode = np.zeros(n)
    dirty = np.full(n, 3, dtype=np.int8)
    _refresh(
        path, dirty, circ, reach, pn, pb, pk, par, cache, gnode, np.empty(_refresh_size(n, par)), np.empty(n, np.int64)
    )
    _totals(path, cache, gnode, par, circ.shape[0] + pk.shape[0] > 0, out)


@_jit()
def _keep(
    x0: float,
    y0: float,
    x1: float,
    y1: float,
    circ: Array,
    reach: Array,
    pn: Array,
    pb: Array,
    pk: Any,
    cut: float,
    slope: float,
    keep: Any,
    es: Any,
) -> None:
    """Which obstacles may vary over the box ``[x0, x1] x [y0, y1]`` (circles first, then polygons), and for
    each polygon's edge ``es[p, k]``: 0 or 1 where its neuron is saturated beyond ``cut`` over the box, else 2."""
    nc = circ.shape[0]
    for c in range(nc):
        ddx = max(max(x0 - circ[c, 0], circ[c, 0] - x1), 0.0)
        ddy = max(max(y0 - circ[c, 1], circ[c, 1] - y1), 0.0)
        keep[c] = ddx * ddx + ddy * ddy < reach[c, 0]
    cxm = 0.5 * (x0 + x1)
    cym = 0.5 * (y0 + y1)
    hw = 0.5 * (x1 - x0)
    hh = 0.5 * (y1 - y0)
    for p in range(pk.shape[0]):
        flat = True
        outside = False
        for k in range(pk[p]):
            nx = pn[p, k, 0]
            ny = pn[p, k, 1]
            ec = nx * cxm + ny * cym + pb[p, k]
            if abs(ec) - (abs(nx) * hw + abs(ny) * hh) < cut:
                flat = False
                es[p, k] = 2
            elif ec < 0.0:
                outside = True
                es[p, k] = 0
            else:
                es[p, k] = 1
        keep[nc + p] = not (flat and (outside or slope == 0.0))


@_jit()
def _eval_slots(
    px: Array,
    py: Array,
    per: int,
    ns: int,
    slots: Any,
    circ: Array,
    reach: Array,
    pn: Array,
    pb: Array,
    pk: Any,
    par: Array,
    slope: float,
    dens: Array,
    su: Array,
    dep: Array,
    keep: Any,
    estate: Any,
) -> None:
    """``dens`` at the ``per`` points of each of ``ns`` slots, over the obstacles the slot's node keeps.

    Slot ``s`` belongs to node ``slots[s, 0]`` (of the chunk); an obstacle is integrated over each run of
    consecutive slots whose nodes keep it (and, for a polygon, take its edges alike): one loop per run.
    """
    nc = circ.shape[0]
    for t in range(ns * per):
        dens[t] = 0.0
    if par[P_CUT] == np.inf:  # no cutoff: every obstacle whose support box meets the slot (estate all 2)
        every = np.full(pn.shape[1], 2, dtype=np.int8)
        for sl in range(ns):
            _acc_block(px, py, sl * per, (sl + 1) * per, circ, reach, pn, pb, pk, par, slope, dens, su, dep, every)
        return
    for ob in range(nc + pk.shape[0]):
        s = 0
        while s < ns:
            k = slots[s, 0]
            if not keep[k, ob]:
                s += 1
                continue
            s1 = s + 1
            while s1 < ns:
                k1 = slots[s1, 0]
                if not keep[k1, ob] or (ob >= nc and k1 != k and not _same_edges(estate, k, k1, ob - nc)):
                    break
                s1 += 1
            lo = s * per
            hi = s1 * per
            if ob < nc:
                _acc_circle(px[lo:hi], py[lo:hi], circ, ob, par, slope, dens[lo:hi])
            else:
                _acc_poly(
                    px[lo:hi],
                    py[lo:hi],
                    pn,
                    pb,
                    pk,
                    ob - nc,
                    par,
                    slope,
                    dens[lo:hi],
                    su[lo:hi],
                    dep[lo:hi],
                    estate[k, ob - nc],
                )
            s = s1


@_jit(inline="always")
def _put_position(
    px: Array,
    py: Array,
    o: int,
    m: int,
    line: bool,
    ax: float,
    ay: float,
    x: float,
    y: float,
    bx: float,
    by: float,
    ts: Array,
) -> None:
    """The sample points of a position: its two segments' ``m`` samples each (line), or the point itself."""
    if line:
        for q in range(m):
            t = ts[q]
            px[o + q] = ax + t * (x - ax)
            py[o + q] = ay + t * (y - ay)
            px[o + m + q] = x + t * (bx - x)
            py[o + m + q] = y + t * (by - y)
    else:
        px[o] = x
        py[o] = y


@_jit()
def _candidates(
    path: Array,
    active: Any,
    c0: int,
    C: int,
    step: float,
    bounds: Array,
    tol: float,
    circ: Array,
    reach: Array,
    pn: Array,
    pb: Array,
    pk: Any,
    par: Array,
    cache: Array,
    path_coef: float,
    coll_coef: float,
    px: Array,
    py: Array,
    dens: Array,
    su: Array,
    dep: Array,
    qx: Array,
    qy: Array,
    e: Array,
    coll: Array,
    ts: Array,
    slots: Any,
    keep: Any,
    estate: Any,
) -> None:
    """The five energies of nodes ``active[c0:c0 + C]``: ``e[k, 0..4]`` (current position, then +x, +y, -x, -y).

    The current position's collision terms come from the cache without a cutoff; with one, from the
    node's kept obstacles.  A candidate is only integrated if it can win: the collision energy is never
    negative, so one whose path term alone reaches ``e0 - tol``, or that leaves the bounds, cannot be
    accepted — it gets ``inf`` and no sample is taken.
    """
    mode = int(par[P_MODE])
    line = mode == 0
    m = int(par[P_SAMPLES]) if line else 1
    per = 2 * m if line else 1
    w = par[P_WEIGHT]
    slope = par[P_SLOPE]
    cut = par[P_CUT]
    exact = cut == np.inf
    dirx = (0.0, 1.0, 0.0, -1.0, 0.0)
    diry = (0.0, 0.0, 1.0, 0.0, -1.0)
    for k in range(C):
        i = active[c0 + k]
        ax = path[i - 1, 0]
        ay = path[i - 1, 1]
        bx = path[i + 1, 0]
        by = path[i + 1, 1]
        for j in range(5):
            x = path[i, 0] + step * dirx[j]
            y = path[i, 1] + step * diry[j]
            qx[k, j] = x
            qy[k, j] = y
            e[k, j] = path_coef * ((x - ax) ** 2 + (y - ay) ** 2 + (bx - x) ** 2 + (by - y) ** 2)
        if exact:
            if line:
                coll[k, 0] = cache[i - 1]
                coll[k, 1] = cache[i]
            else:
                coll[k, 0] = cache[i]
        else:
            # The box holding both neighbours and the five positions: every sample lies in it.
            _keep(
                min(min(ax, bx), qx[k, 3]),
                min(min(ay, by), qy[k, 4]),
                max(max(ax, bx), qx[k, 1]),
                max(max(ay, by), qy[k, 2]),
                circ,
                reach,
                pn,
                pb,
                pk,
                cut,
                slope,
                keep[k],
                estate[k],
            )
            _put_position(px, py, k * per, m, line, ax, ay, qx[k, 0], qy[k, 0], bx, by, ts)
            slots[k, 0] = k
            slots[k, 1] = 0
    if not exact:
        _eval_slots(px, py, per, C, slots, circ, reach, pn, pb, pk, par, slope, dens, su, dep, keep, estate)
        for k in range(C):
            o = k * per
            if line:
                s0 = 0.0
                s1 = 0.0
                for q in range(m):
                    s0 += dens[o + q]
                    s1 += dens[o + m + q]
                coll[k, 0] = s0 / m
                coll[k, 1] = s1 / m
            else:
                coll[k, 0] = dens[o]
    for k in range(C):
        if line:
            e[k, 0] += w * (coll[k, 0] * coll_coef + coll[k, 1] * coll_coef)
        else:
            e[k, 0] += w * coll_coef * coll[k, 0]
    ns = 0
    for k in range(C):
        i = active[c0 + k]
        bar = e[k, 0] - tol
        for j in range(1, 5):
            x = qx[k, j]
            y = qy[k, j]
            if not (bounds[0] <= x <= bounds[2] and bounds[1] <= y <= bounds[3]) or e[k, j] >= bar:
                e[k, j] = np.inf
                continue
            _put_position(
                px, py, ns * per, m, line, path[i - 1, 0], path[i - 1, 1], x, y, path[i + 1, 0], path[i + 1, 1], ts
            )
            slots[ns, 0] = k
            slots[ns, 1] = j
            ns += 1
    if ns == 0:
        return
    _eval_slots(px, py, per, ns, slots, circ, reach, pn, pb, pk, par, slope, dens, su, dep, keep, estate)
    for sl in range(ns):
        k = slots[sl, 0]
        j = slots[sl, 1]
        o = sl * per
        if line:
            s0 = 0.0
            s1 = 0.0
            for q in range(m):
                s0 += dens[o + q]
                s1 += dens[o + m + q]
            coll[k, 2 * j] = s0 / m
            coll[k, 2 * j + 1] = s1 / m
            e[k, j] += w * (coll[k, 2 * j] * coll_coef + coll[k, 2 * j + 1] * coll_coef)
        else:
            coll[k, j] = dens[o]
            e[k, j] += w * coll_coef * coll[k, j]


@_jit(inline="always")
def _same_edges(estate: Any, a: int, b: int, p: int) -> bool:
    for k in range(estate.shape[2]):
        if estate[a, p, k] != estate[b, p, k]:
            return False
    return True


@_jit()
def _sweep(
    path: Array,
    order: Any,
    gstart: Any,
    step: float,
    bounds: Array,
    tol: float,
    circ: Array,
    reach: Array,
    pn: Array,
    pb: Array,
    pk: Any,
    par: Array,
    cache: Array,
    dirty: Any,
    quiet: Any,
    qstep: Array,
    fw: Array,
    keep: Any,
    estate: Any,
    active: Any,
    slots: Any,
) -> int:
    """One FDS sweep: the groups of ``order`` (``gstart`` their bounds) one after the other, the nodes of a
    group (never two neighbours) evaluated together, then moved; the number of nodes moved.

    Without a cutoff the current position's terms come from ``cache`` and a move stores its new ones there;
    with one, each node evaluates its five positions on its own obstacles and a move marks it ``dirty``.
    A node is skipped when it was last evaluated at this step, did not move, and neither it nor a neighbour
    has moved since: its decision is a function of those three positions and the step, so it stays "no".
    """
    n = path.shape[0]
    nc = circ.shape[0]
    nob = nc + pk.shape[0]
    mode = int(par[P_MODE])
    m = int(par[P_SAMPLES]) if mode == 0 else 1
    w = par[P_WEIGHT]
    exact = par[P_CUT] == np.inf
    ends = par[P_ENDS] != 0.0
    n_seg = max(n - 1, 1)
    path_coef = _path_coef(n, par)
    if mode == 0:
        coll_coef = 1.0 if par[P_SEGSUM] != 0.0 else 1.0 / n_seg
    elif mode == 2:
        coll_coef = 1.0
    else:
        coll_coef = 1.0 / max(n if ends else n - 2, 1)
    use_coll = nob > 0 and w > 0.0
    per = 2 * m if mode == 0 else 1  # points per position
    CH = keep.shape[0]  # nodes evaluated together at most (a chunk of a group)
    L = 4 * CH * per  # the points of at most four candidates per node
    px = fw[0:L]
    py = fw[L : 2 * L]
    dens = fw[2 * L : 3 * L]
    su = fw[3 * L : 4 * L]
    dep = fw[4 * L : 5 * L]
    o5 = 5 * L
    qx = fw[o5 : o5 + 5 * CH].reshape((CH, 5))
    qy = fw[o5 + 5 * CH : o5 + 10 * CH].reshape((CH, 5))
    e = fw[o5 + 10 * CH : o5 + 15 * CH].reshape((CH, 5))
    coll = fw[o5 + 15 * CH : o5 + 25 * CH].reshape((CH, 10))
    ts = fw[o5 + 25 * CH : o5 + 25 * CH + m]
    for q in range(m):
        ts[q] = (q + 0.5) / m
    dirx = (0.0, 1.0, 0.0, -1.0, 0.0)
    diry = (0.0, 0.0, 1.0, 0.0, -1.0)
    moved = 0
    for g in range(gstart.shape[0] - 1):
        G = 0
        for oi in range(gstart[g], gstart[g + 1]):
            i = order[oi]
            if not (quiet[i] and qstep[i] == step):
                active[G] = i
                G += 1
        for c0 in range(0, G, CH):
            C = min(CH, G - c0)
            if use_coll:
                _candidates(
                    path,
                    active,
                    c0,
                    C,
                    step,
                    bounds,
                    tol,
                    circ,
                    reach,
                    pn,
                    pb,
                    pk,
                    par,
                    cache,
                    path_coef,
                    coll_coef,
                    px,
                    py,
                    dens,
                    su,
                    dep,
                    qx,
                    qy,
                    e,
                    coll,
                    ts,
                    slots,
                    keep,
                    estate,
                )
            else:
                for k in range(C):
                    i = active[c0 + k]
                    ax = path[i - 1, 0]
                    ay = path[i - 1, 1]
                    bx = path[i + 1, 0]
                    by = path[i + 1, 1]
                    for j in range(5):
                        x = path[i, 0] + step * dirx[j]
                        y = path[i, 1] + step * diry[j]
                        qx[k, j] = x
                        qy[k, j] = y
                        e[k, j] = path_coef * ((x - ax) ** 2 + (y - ay) ** 2 + (bx - x) ** 2 + (by - y) ** 2)
            for k in range(C):
                i = active[c0 + k]
                # As the paper's loop: each direction in turn must beat the best so far by ``tol``, so a
                # near tie goes to the earlier direction, whatever the rounding.
                best = e[k, 0]
                jb = -1
                for j in range(1, 5):
                    x = qx[k, j]
                    y = qy[k, j]
                    if bounds[0] <= x <= bounds[2] and bounds[1] <= y <= bounds[3] and e[k, j] < best - tol:
                        best = e[k, j]
                        jb = j
                if jb < 0:
                    quiet[i] = True
                    qstep[i] = step
                else:
                    path[i, 0] = qx[k, jb]
                    path[i, 1] = qy[k, jb]
                    moved += 1
                    quiet[i - 1] = False
                    quiet[i] = False
                    quiet[i + 1] = False
                    dirty[i] |= 1  # its g, for max(G)
                    if use_coll:
                        if mode == 0:
                            if exact:
                                cache[i - 1] = coll[k, 2 * jb]
                                cache[i] = coll[k, 2 * jb + 1]
                            else:
                                dirty[i - 1] |= 2
                                dirty[i] |= 2
                        elif exact:
                            cache[i] = coll[k, jb]
                        else:
                            dirty[i] |= 2
    return moved


@_jit()
def _iteration(
    path: Array,
    order: Any,
    gstart: Any,
    step: float,
    bounds: Array,
    tol: float,
    circ: Array,
    reach: Array,
    pn: Array,
    pb: Array,
    pk: Any,
    par: Array,
    par_t: Array,
    same: bool,
    cache_t: Array,
    gnode_t: Array,
    dirty_t: Any,
    cache: Array,
    gnode: Array,
    dirty: Any,
    quiet: Any,
    qstep: Array,
    out: Array,
    fw: Array,
    keep: Any,
    estate: Any,
    iw: Any,
    rw: Array,
    slots: Any,
) -> int:
    """A sweep at the stage's field ``par``, then exact energies: ``out[0:4]`` at ``T`` (``par_t``), ``out[4:8]``
    at the stage (path, collision, total, ``max(G)``)."""
    moved = 0
    for i in range(dirty.shape[0]):
        dirty[i] = 0
    if step > 0.0:
        moved = _sweep(
            path,
            order,
            gstart,
            step,
            bounds,
            tol,
            circ,
            reach,
            pn,
            pb,
            pk,
            par,
            cache,
            dirty,
            quiet,
            qstep,
            fw,
            keep,
            estate,
            iw,
            slots,
        )
    has = circ.shape[0] + pk.shape[0] > 0
    if not same:
        # The record's field (at T) keeps caches of its own: refresh what the moves changed.
        n = path.shape[0]
        line = int(par_t[P_MODE]) == 0
        for i in range(n):
            dirty_t[i] = 0
        for i in range(n):
            if dirty[i] & 1:  # a moved node: its segments (or its density); its g at T is never read
                dirty_t[i] |= 2
                if line and i > 0:
                    dirty_t[i - 1] |= 2
        _refresh(path, dirty_t, circ, reach, pn, pb, pk, par_t, cache_t, gnode_t, rw, iw)
        _totals(path, cache_t, gnode_t, par_t, has, out[0:4])
    _refresh(path, dirty, circ, reach, pn, pb, pk, par, cache, gnode, rw, iw)
    _totals(path, cache, gnode, par, has, out[4:8])
    if same:
        for k in range(4):
            out[k] = out[4 + k]
    return moved


#: Nodes of a group evaluated together at most (bounds the scratch memory).
CHUNK = 256
#: Stop when ten iterations together gained less than ``tolerance`` (as ``search.STALL_WINDOW``).
STALL_WINDOW = 10
C_FIXED, C_STEP, C_L0, C_MIN_STEP, C_ADAPTIVE, C_TOLERANCE, C_HALVINGS, C_MIN_G, C_MAX_STEP = range(9)


@_jit()
def _run(
    path: Array,
    order: Any,
    gstart: Any,
    bounds: Array,
    tol: float,
    circ: Array,
    reach: Array,
    pn: Array,
    pb: Array,
    pk: Any,
    par: Array,
    par_t: Array,
    same: bool,
    cache_t: Array,
    gnode_t: Array,
    dirty_t: Any,
    cache: Array,
    gnode: Array,
    dirty: Any,
    quiet: Any,
    qstep: Array,
    out: Array,
    ctl: Array,
    win: Array,
    nt: Any,
    snaps: Array,
    recs: Array,
) -> tuple[int, bool]:
    """Up to ``len(snaps)`` iterations of one stage, as ``search._Descent.descend`` runs them.

    Each leaves its path in ``snaps[k]`` and (total, path, collision at ``T``; step; moved) in ``recs[k]``.
    ``ctl`` holds the step rule and the halvings so far, ``win``/``nt`` the stage's last totals (a ring) and
    how many there have been.  Returns how many iterations ran and whether the stage converged.
    """
    W = STALL_WINDOW + 1
    n = path.shape[0]
    mode = int(par[P_MODE])
    m = int(par[P_SAMPLES]) if mode == 0 else 1
    CH = min(CHUNK, n)
    fw = np.empty(5 * CH * (10 * m if mode == 0 else 5) + 25 * CH + m)
    keep = np.ones((CH, circ.shape[0] + pk.shape[0]), dtype=np.bool_)
    estate = np.full((CH, pk.shape[0], pn.shape[1]), 2, dtype=np.int8)  # every edge computed (no cutoff)
    slots = np.empty((4 * CH, 2), dtype=np.int64)
    iw = np.empty(n, dtype=np.int64)
    rw = np.empty(_refresh_size(n, par))
    for k in range(snaps.shape[0]):
        if ctl[C_FIXED] != 0.0:
            step = min(ctl[C_STEP], ctl[C_MAX_STEP])
        else:
            step = min(max(out[7], ctl[C_MIN_G]) * ctl[C_L0] * 0.5 ** ctl[C_HALVINGS], ctl[C_MAX_STEP])
        moved = _iteration(
            path,
            order,
            gstart,
            step,
            bounds,
            tol,
            circ,
            reach,
            pn,
            pb,
            pk,
            par,
            par_t,
            same,
            cache_t,
            gnode_t,
            dirty_t,
            cache,
            gnode,
            dirty,
            quiet,
            qstep,
            out,
            fw,
            keep,
            estate,
            iw,
            rw,
            slots,
        )
        for i in range(path.shape[0]):
            snaps[k, i, 0] = path[i, 0]
            snaps[k, i, 1] = path[i, 1]
        recs[k, 0] = out[2]
        recs[k, 1] = out[0]
        recs[k, 2] = out[1]
        recs[k, 3] = step
        recs[k, 4] = moved
        win[nt[0] % W] = out[6]
        nt[0] += 1
        converged = False
        if moved == 0:
            if ctl[C_FIXED] == 0.0 and ctl[C_ADAPTIVE] != 0.0 and step >= ctl[C_MIN_STEP]:
                ctl[C_HALVINGS] += 1.0
            else:
                converged = True
        if not converged and ctl[C_TOLERANCE] > 0.0 and nt[0] > STALL_WINDOW:
            last = win[(nt[0] - 1) % W]
            converged = win[(nt[0] - 1 - STALL_WINDOW) % W] - last < ctl[C_TOLERANCE] * abs(last)
        if converged:
            return k + 1, True
    return snaps.shape[0], False


@_jit()
def astar(
    free: Any,
    nx: int,
    ny: int,
    cell: float,
    xs: Array,
    ys: Array,
    src: Any,
    d0: Array,
    is_target: Any,
    goal: Array,
    prev: Any,
) -> int:
    """The roadmap's search (:mod:`fds_core.roadmap`), compiled with the kernel.

    A* over the 8-connected free cells (flat index ``i·ny + j``) from ``src`` (costs ``d0``) to the first
    target cell popped; ``prev`` gets each reached cell's predecessor (-1 at a source).  The target's index,
    or -1.  A binary heap in arrays, so that numba compiles it (plain Python runs it the same)."""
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
            h = math.hypot(xs[c // ny] - gx, ys[c % ny] - gy)
            # push
            i = n
            n += 1
            hk[i] = d0[s] + h
            hv[i] = c
            while i > 0:
                p = (i - 1) // 2
                if hk[p] <= hk[i]:
                    break
                hk[p], hk[i] = hk[i], hk[p]
                hv[p], hv[i] = hv[i], hv[p]
                i = p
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
                    i = n
                    n += 1
                    hk[i] = nd + math.hypot(xs[a_i] - gx, ys[a_j] - gy)
                    hv[i] = q
                    while i > 0:
                        p = (i - 1) // 2
                        if hk[p] <= hk[i]:
                            break
                        hk[p], hk[i] = hk[i], hk[p]
                        hv[p], hv[i] = hv[i], hv[p]
                        i = p
    return -1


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
    """An :class:`EnergyField` as the kernel's arrays."""

    circ: Array  # (C, 3): centre x, y, radius
    reach: Array  # (M, 5): a circle's cutoff radius squared; each obstacle's support box x0, y0, x1, y1
    pn: Array  # (P, K, 2)
    pb: Array  # (P, K)
    pk: np.ndarray  # (P,) int64
    par: Array  # (N_PAR + 1,)

    def refresh(self, path: Array, dirty: Any, cache: Array, gnode: Array) -> None:
        """:func:`_refresh` on this field's arrays, with scratch memory of its own."""
        n = len(path)
        rw, iw = np.empty(_refresh_size(n, self.par)), np.empty(n, dtype=np.int64)
        _refresh(path, dirty, self.circ, self.reach, self.pn, self.pb, self.pk, self.par, cache, gnode, rw, iw)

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
        par = np.zeros(N_PAR + 1)
        par[P_T] = field.T
        par[P_TAU] = field.tau
        par[P_UNIT] = field.unit
        par[P_FORM] = FORMS[s.circle_form]
        par[P_SLOPE] = s.interior_slope
        par[P_WEIGHT] = s.collision_weight
        par[P_MODE] = MODES[s.collision_energy]
        par[P_SAMPLES] = field.samples
        par[P_ENDS] = 1.0 if s.endpoints_in_G else 0.0
        par[P_CUT] = cut
        par[P_PATHFORM] = PATH_FORMS[s.path_energy]
        par[P_FLOOR] = field.floor
        par[P_SCALE] = field.scale
        par[P_SEGSUM] = 1.0 if s.collision_energy == "segments" else 0.0
        par[N_PAR] = field.diagonal**2
        kf = cls(
            circ=circ,
            reach=_reach_table(field, cut_r2),
            pn=np.ascontiguousarray(sh.normals),
            pb=np.ascontiguousarray(sh.offsets),
            pk=np.ascontiguousarray(sh.edge_counts, dtype=np.int64),
            par=par,
        )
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
    kf = KernelField.of(field)
    sh = field.shapes
    cut = kf.par[P_CUT]
    slope = field.settings.interior_slope
    x0, y0, x1, y1 = (np.asarray(v, dtype=np.float64)[:, None] for v in (x0, y0, x1, y1))
    cx, cy = kf.circ[:, 0][None], kf.circ[:, 1][None]
    ddx = np.maximum(np.maximum(x0 - cx, cx - x1), 0.0)
    ddy = np.maximum(np.maximum(y0 - cy, cy - y1), 0.0)
    keep_c = ddx * ddx + ddy * ddy < kf.reach[: len(kf.circ), 0][None]
    nx, ny = sh.normals[..., 0][None], sh.normals[..., 1][None]  # (1, P, K)
    cxm, cym = (0.5 * (x0 + x1))[..., None], (0.5 * (y0 + y1))[..., None]
    hw, hh = (0.5 * (x1 - x0))[..., None], (0.5 * (y1 - y0))[..., None]
    with np.errstate(invalid="ignore", over="ignore"):
        ec = nx * cxm + ny * cym + sh.offsets[None]
        flat = np.abs(ec) - (np.abs(nx) * hw + np.abs(ny) * hh) >= cut
    es = np.where(flat, np.where(ec < 0.0, 0, 1), 2).astype(np.float64)
    outside = (flat & (ec < 0.0)).any(axis=-1)
    keep_p = ~(flat.all(axis=-1) & (outside | (slope == 0.0)))
    return sh.to_scenario_order(keep_c.astype(np.float64), keep_p.astype(np.float64)) > 0.5, es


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
        self,
        search: EnergyField,
        field: EnergyField,
        path: Array,
        bounds: Array,
        tol: float,
        min_step: float,
        max_step: float = np.inf,
    ) -> None:
        s = field.settings
        self.search = search
        self.field = field
        self.ks = KernelField.of(search)
        self.kt = KernelField.of(field)
        n = len(path)
        self.order, self.gstart = order_of(n, s.order)
        self.bounds = np.ascontiguousarray(bounds, dtype=np.float64)
        self.tol = float(tol)
        self.cache = np.zeros(n)
        self.gnode = np.zeros(n)
        self.dirty = np.full(n, 3, dtype=np.int8)
        self.quiet = np.zeros(n, dtype=np.bool_)
        self.qstep = np.zeros(n)
        self.out = np.zeros(8)
        self.ctl = np.array(
            [
                1.0 if s.step_mode == "fixed" else 0.0,
                search.step,
                search.l0,
                min_step,
                1.0 if s.adaptive_step else 0.0,
                s.tolerance,
                0.0,
                s.min_G,
                max_step,
            ]
        )
        self.win = np.zeros(STALL_WINDOW + 1)
        self.nt = np.zeros(1, dtype=np.int64)
        self.cache_t = np.zeros(n)
        self.gnode_t = np.zeros(n)
        self.dirty_t = np.full(n, 2, dtype=np.int8)  # the record's field needs no max(G)
        if search is not field:
            self.kt.refresh(path, self.dirty_t, self.cache_t, self.gnode_t)
        k = self.ks
        k.refresh(path, self.dirty, self.cache, self.gnode)
        _totals(path, self.cache, self.gnode, k.par, search.shapes.count > 0, self.out[4:8])
        self.win[0] = self.out[6]
        self.nt[0] = 1

    def run(self, path: Array, iterations: int) -> tuple[Array, Array, bool]:
        """Up to ``iterations`` iterations in place: the path after each, their records, whether it converged."""
        n = len(path)
        snaps = np.empty((iterations, n, 2))
        recs = np.empty((iterations, 5))
        ks = self.ks
        count, converged = _run(
            path,
            self.order,
            self.gstart,
            self.bounds,
            self.tol,
            ks.circ,
            ks.reach,
            ks.pn,
            ks.pb,
            ks.pk,
            ks.par,
            self.kt.par,
            self.search is self.field,
            self.cache_t,
            self.gnode_t,
            self.dirty_t,
            self.cache,
            self.gnode,
            self.dirty,
            self.quiet,
            self.qstep,
            self.out,
            self.ctl,
            self.win,
            self.nt,
            snaps,
            recs,
        )
        return snaps[:count], recs[:count], bool(converged)


@_jit()
def _records(
    paths: Array,
    prev: Array,
    circ: Array,
    reach: Array,
    pn: Array,
    pb: Array,
    pk: Any,
    par: Array,
    cache: Array,
    gnode: Array,
    out: Array,
) -> None:
    """Exact energies of each of ``paths`` in turn, each refreshing only what moved since the one before
    (``prev``, the caches ``cache``/``gnode``: a :class:`Recorder`'s); ``prev`` ends as the last path."""
    n = prev.shape[0]
    dirty = np.zeros(n, dtype=np.int8)
    rw = np.empty(_refresh_size(n, par))
    iw = np.empty(n, np.int64)
    line = int(par[P_MODE]) == 0
    has = circ.shape[0] + pk.shape[0] > 0
    for k in range(paths.shape[0]):
        for i in range(n):
            dirty[i] = 0
        for i in range(n):
            if paths[k, i, 0] != prev[i, 0] or paths[k, i, 1] != prev[i, 1]:
                dirty[i] |= 3  # its g, and its density (mean, sum) or the segment it starts (line)
                if line and i > 0:
                    dirty[i - 1] |= 2
                prev[i, 0] = paths[k, i, 0]
                prev[i, 1] = paths[k, i, 1]
        _refresh(prev, dirty, circ, reach, pn, pb, pk, par, cache, gnode, rw, iw)
        _totals(prev, cache, gnode, par, has, out[k])


class Recorder:
    """Exact energies of a sequence of full paths that change a little each time (the multilevel search's
    records): caches kept between calls, so each refreshes only the segments whose ends moved."""

    def __init__(self, field: EnergyField, path: Array) -> None:
        self.kf = KernelField.of(field)
        n = len(path)
        self.prev = np.ascontiguousarray(path, dtype=np.float64).copy()
        self.cache = np.zeros(n)
        self.gnode = np.zeros(n)
        self.kf.refresh(self.prev, np.full(n, 3, dtype=np.int8), self.cache, self.gnode)

    def many(self, paths: Array) -> Array:
        """(path, collision, total, max(G)) of each of ``paths`` (k, n, 2), in order: (k, 4)."""
        k = self.kf
        out = np.empty((len(paths), 4))
        _records(
            np.ascontiguousarray(paths, dtype=np.float64),
            self.prev,
            k.circ,
            k.reach,
            k.pn,
            k.pb,
            k.pk,
            k.par,
            self.cache,
            self.gnode,
            out,
        )
        return out


def energies(field: EnergyField, path: Array) -> tuple[float, float, float, float]:
    """(path, collision, total, max(G)) of ``path``, exact, by the kernel."""
    k = KernelField.of(field)
    out = np.empty(4)
    _energies(np.ascontiguousarray(path, dtype=np.float64), k.circ, k.reach, k.pn, k.pb, k.pk, k.par, out)
    return float(out[0]), float(out[1]), float(out[2]), float(out[3])


_compile_seconds: float | None = None


def warm_up() -> float:
    """Compile (or load from the cache) every kernel; the seconds it took, once per process."""
    global _compile_seconds
    if _compile_seconds is not None or not ENABLED:
        return _compile_seconds or 0.0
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
        State(f, f.with_temperature(0.5), path, bounds, 1e-12, 1e-4).run(path, 2)
        energies(f, path)
        Recorder(f, path).many(path[None] + 0.01)
    free = np.ones(9, dtype=np.bool_)
    goal = np.array([2.0, 2.0])
    target = np.zeros(9, dtype=np.bool_)
    target[8] = True
    xs = np.array([0.5, 1.5, 2.5])
    astar(free, 3, 3, 1.0, xs, xs, np.array([0], dtype=np.int64), np.zeros(1), target, goal, np.full(9, -2))
    _compile_seconds = time.perf_counter() - t0
    return _compile_seconds
