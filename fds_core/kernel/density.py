"""The kernel's densities and the exact energies of a whole path, compiled.

The energy of :class:`~fds_core.energy.EnergyField` point by point (eqs. 1-4: a circle's and a polygon's
first layer, the second layer, the interior ramp), the caches of a path's parts (:func:`_refresh`) and their
totals (:func:`_totals`), as the sweep (:mod:`.sweep`) and the records (:mod:`.runner`) use them.

Numerics: ``exp`` is a vectorisable polynomial (range reduction by ``ln 2``, degree 13, within 1 ulp of
``numpy.exp``; arguments clamped to ±700 where the sigmoid is 0 or 1 to 1e-304).

Importing this module imports numba (see :mod:`.setup`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..geometry import Array
from .layout import Caches, Obstacles, Params, Points, Work, new_points, node_box
from .setup import jit, numba_module

#: Whether the kernel's functions are compiled (numba there and wanted), else plain Python.
HAVE_NUMBA = numba_module() is not None


_i64_as_f64: Any
borrowed: Any
if HAVE_NUMBA:
    from numba import types
    from numba.extending import intrinsic

    @intrinsic
    def _i64_as_f64(typingctx: Any, x: Any) -> Any:
        """The float64 whose bits are the int64 ``x`` (free: a register reinterpretation)."""
        sig = types.float64(types.int64)

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            return builder.bitcast(args[0], context.get_value_type(types.float64))

        return sig, codegen

    from numba.core import cgutils

    def _lower_borrowed(context: Any, builder: Any, ty: Any, val: Any) -> Any:
        if isinstance(ty, types.Array):
            ary = cgutils.create_struct_proxy(ty)(context, builder, value=val)
            ary.meminfo = cgutils.get_null_value(ary.meminfo.type)
            ary.parent = cgutils.get_null_value(ary.parent.type)
            return ary._getvalue()
        if isinstance(ty, types.BaseTuple):
            for i, item in enumerate(ty.types):  # type: ignore[attr-defined]
                part = _lower_borrowed(context, builder, item, builder.extract_value(val, i))
                val = builder.insert_value(val, part, i)
        return val

    @intrinsic
    def borrowed(typingctx: Any, x: Any) -> Any:
        """``x`` (an array, or a named tuple of arrays and scalars, nested), its arrays without a reference.

        numba counts references to an array atomically each time a variable, a view or a call takes it, and
        in the kernel's short loops (a segment's 6 samples, a single node) those atomic operations cost
        several times the arithmetic.  A borrowed array has no reference count at all: its data and shape
        are the same, so every value computed from it is too.  Borrow only what outlives the function
        that borrows it: a compiled function's arguments, which its caller holds until it returns (never
        an array the function itself allocates, which would be freed under it).
        """

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            return _lower_borrowed(context, builder, signature.args[0], args[0])

        return x(x), codegen

else:  # pragma: no cover

    def _i64_as_f64(x: int) -> float:
        return float(np.array([x], dtype=np.int64).view(np.float64)[0])

    def borrowed(x: Any) -> Any:  # type: ignore[no-redef]
        return x


_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_C = [1.0 / math.factorial(i) for i in range(14)]
_C2, _C3, _C4, _C5, _C6, _C7, _C8, _C9, _C10, _C11, _C12, _C13 = _C[2:14]


@jit(inline="always")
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


@jit(inline="always")
def _sig(x: float) -> float:
    return 1.0 / (1.0 + _exp(-x))


# -- densities ----------------------------------------------------------------------------------------------


@jit()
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
    scale = par.scale
    cx, cy, r = circle
    form = par.form
    if form == 0:
        for i in range(px.shape[0]):
            dx = px[i] - cx
            dy = py[i] - cy
            depth = r - math.sqrt(dx * dx + dy * dy)
            u = _sig(depth * inv_T)
            o = max(_sig((u - 0.5) * inv_tau) - floor, 0.0) * scale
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
            o = max(_sig((a - d2 * b - 0.5) * inv_tau) - floor, 0.0) * scale
            out[i] += o + slope * max(1.0 + depth * inv_T, 0.0)


@jit()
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
    scale = par.scale
    for i in range(px.shape[0]):
        o = max(_sig((su[i] - bias) * inv_tau) - floor, 0.0) * scale
        out[i] += o + slope * max(1.0 + dep[i] * inv_T, 0.0)


@jit(inline="always")
def _circle(ob: Obstacles, c: int) -> tuple[float, float, float]:
    """Circle ``c``'s centre and radius, as scalars (a row of ``ob.circ`` would be one more array to count)."""
    return ob.circ[c, 0], ob.circ[c, 1], ob.circ[c, 2]


@jit(inline="always")
def _acc_one(p: Points, b0: int, b1: int, ob: Obstacles, par: Params, slope: float, es: Any, j: int, box: Any) -> None:
    """``p.dens[b0:b1] +=`` obstacle ``j``'s density, if its support box meets ``box`` (the points'); a timed
    obstacle is left to :func:`_acc_timed`."""
    if ob.mflag[j] != 0:
        return
    x0, y0, x1, y1 = box
    reach = ob.reach
    if reach[j, 1] > x1 or reach[j, 3] < x0 or reach[j, 2] > y1 or reach[j, 4] < y0:
        return
    nc = ob.circ.shape[0]
    if j < nc:
        _acc_circle(p, b0, b1, _circle(ob, j), par, slope)
    else:
        _acc_poly(p, b0, b1, ob, j - nc, par, slope, es)


@jit(inline="always")
def _listed(ob: Obstacles, box: Any, cand: Any) -> int:
    """The obstacles the index lists in the buckets ``box`` meets, ascending and each once, into ``cand``;
    how many, or -1 when a scan of every obstacle is cheaper (no index, or the buckets list as many)."""
    g = ob.geo
    nx = int(g[3])
    M = ob.reach.shape[0]
    if nx == 0:
        return -1
    ny = int(g[4])
    x0, y0, x1, y1 = box
    ix0 = int(min(max(math.floor((x0 - g[0]) * g[2]), 0.0), nx - 1.0))
    ix1 = int(min(max(math.floor((x1 - g[0]) * g[2]), 0.0), nx - 1.0))
    iy0 = int(min(max(math.floor((y0 - g[1]) * g[2]), 0.0), ny - 1.0))
    iy1 = int(min(max(math.floor((y1 - g[1]) * g[2]), 0.0), ny - 1.0))
    st = ob.bstart
    total = 0
    for iy in range(iy0, iy1 + 1):
        total += st[iy * nx + ix1 + 1] - st[iy * nx + ix0]
        if total >= M:
            return -1
    n = 0
    for iy in range(iy0, iy1 + 1):
        for e in range(st[iy * nx + ix0], st[iy * nx + ix1 + 1]):
            cand[n] = ob.bidx[e]
            n += 1
    if ix1 > ix0 or iy1 > iy0:  # several buckets: ascending, each once
        cand[:n].sort()
        k = 0
        for e in range(n):
            if e == 0 or cand[e] != cand[e - 1]:
                cand[k] = cand[e]
                k += 1
        n = k
    return n


@jit(inline="always")
def _acc_block(p: Points, b0: int, b1: int, ob: Obstacles, par: Params, slope: float, es: Any, cand: Any) -> None:
    """``p.dens[b0:b1] +=`` every obstacle whose support box meets the points' box (``es``: edge states).

    The obstacles come from the index (:func:`_listed`: those whose box may meet the points') or, without one,
    from a scan of all; either way each is tested against the points' box and they are summed in ascending
    ``j``, so the index changes no value.  ``cand``: scratch for the listed obstacles (one slot per obstacle).
    """
    x0 = y0 = np.inf
    x1 = y1 = -np.inf
    for i in range(b0, b1):
        x0 = min(x0, p.x[i])
        x1 = max(x1, p.x[i])
        y0 = min(y0, p.y[i])
        y1 = max(y1, p.y[i])
    box = (x0, y0, x1, y1)
    n = _listed(ob, box, cand)
    if n < 0:
        for j in range(ob.reach.shape[0]):
            _acc_one(p, b0, b1, ob, par, slope, es, j, box)
    else:
        for e in range(n):
            _acc_one(p, b0, b1, ob, par, slope, es, cand[e], box)
    if ob.mov.shape[0] > 0:
        _acc_timed(p, b0, b1, ob, par, slope, es)


@jit()
def _acc_timed(p: Points, b0: int, b1: int, ob: Obstacles, par: Params, slope: float, es: Any) -> None:
    """``p.dens[b0:b1] +=`` every timed obstacle's density, each at the points less its displacement at the
    points' parameters ``p.u`` (its track interpolated, as ``fds_core.timing.Timing.at``): the points in its
    own frame (``p.mx``, ``p.my``), where it is compiled.  Every edge computed (``es``: all 2); an obstacle
    whose support box misses the shifted points' box is skipped."""
    nc = ob.circ.shape[0]
    tr = ob.track
    k1 = tr.shape[1] - 1
    reach = ob.reach
    q = Points(p.mx, p.my, p.dens, p.su, p.dep, p.u, p.mx, p.my)
    bx0 = by0 = u0 = np.inf
    bx1 = by1 = u1 = -np.inf
    for i in range(b0, b1):
        bx0 = min(bx0, p.x[i])
        bx1 = max(bx1, p.x[i])
        by0 = min(by0, p.y[i])
        by1 = max(by1, p.y[i])
        u0 = min(u0, p.u[i])
        u1 = max(u1, p.u[i])
    ka = int(min(max(math.floor(u0 * k1), 0.0), k1 - 1.0))
    kb = int(min(max(math.floor(u1 * k1), 0.0), k1 - 1.0)) + 1
    for v in range(ob.mov.shape[0]):
        j = ob.mov[v]
        dx0 = dy0 = np.inf  # the displacements over the points' knots: the track is linear between them
        dx1 = dy1 = -np.inf
        for k in range(ka, kb + 1):
            dx0 = min(dx0, tr[v, k, 0])
            dx1 = max(dx1, tr[v, k, 0])
            dy0 = min(dy0, tr[v, k, 1])
            dy1 = max(dy1, tr[v, k, 1])
        if reach[j, 1] > bx1 - dx0 or reach[j, 3] < bx0 - dx1 or reach[j, 2] > by1 - dy0 or reach[j, 4] < by0 - dy1:
            continue  # its support misses the points wherever its track puts it meanwhile
        x0 = y0 = np.inf
        x1 = y1 = -np.inf
        for i in range(b0, b1):
            s = p.u[i] * k1
            k = int(min(max(math.floor(s), 0.0), k1 - 1.0))
            f = s - k
            mx = p.x[i] - (tr[v, k, 0] + f * (tr[v, k + 1, 0] - tr[v, k, 0]))
            my = p.y[i] - (tr[v, k, 1] + f * (tr[v, k + 1, 1] - tr[v, k, 1]))
            p.mx[i] = mx
            p.my[i] = my
            x0 = min(x0, mx)
            x1 = max(x1, mx)
            y0 = min(y0, my)
            y1 = max(y1, my)
        if reach[j, 1] > x1 or reach[j, 3] < x0 or reach[j, 2] > y1 or reach[j, 4] < y0:
            continue
        if j < nc:
            _acc_circle(q, b0, b1, _circle(ob, j), par, slope)
        else:
            _acc_poly(q, b0, b1, ob, j - nc, par, slope, es)


@jit()
def _density(p: Points, npts: int, block: int, ob: Obstacles, par: Params, slope: float) -> None:
    """``p.dens[:npts]`` = the density over every obstacle: ``g`` plus ``slope`` times the ramps.

    Points go in blocks of ``block`` (a segment's samples, or single nodes); an obstacle whose support box
    (``reach``) misses a block's box adds exactly nothing there and is skipped (each point still sums its
    obstacles in ascending ``j``; the index, :mod:`fds_core.spatial`, finds them).
    """
    every = np.full(ob.pn.shape[1], 2, dtype=np.int8)  # every edge's neuron computed (no cutoff)
    _density_in(p, npts, block, ob, par, slope, every, np.empty(ob.reach.shape[0], dtype=np.int64))


@jit()
def _density_in(
    p: Points, npts: int, block: int, ob: Obstacles, par: Params, slope: float, every: Any, cand: Any
) -> None:
    """:func:`_density` with its scratch given: ``every`` (edge states, all 2) and ``cand`` (one slot per
    obstacle); its arguments borrowed (:func:`borrowed`)."""
    p, ob, every, cand = borrowed(p), borrowed(ob), borrowed(every), borrowed(cand)
    for i in range(npts):
        p.dens[i] = 0.0
    for b0 in range(0, npts, block):
        _acc_block(p, b0, min(b0 + block, npts), ob, par, slope, every, cand)


@jit(inline="always")
def _mean(d: Array, o: int, m: int) -> float:
    """The mean of ``d[o:o + m]``: a segment's ``m`` samples."""
    acc = 0.0
    for q in range(m):
        acc += d[o + q]
    return acc / m


@jit(inline="always")
def _put_segment(p: Points, o: int, ts: Array, ax: float, ay: float, bx: float, by: float) -> None:
    """Points ``o:o + m`` of ``p``: the segment a→b sampled at ``ts``."""
    for q in range(ts.shape[0]):
        t = ts[q]
        p.x[o + q] = ax + t * (bx - ax)
        p.y[o + q] = ay + t * (by - ay)


@jit(inline="always")
def _put_u(p: Points, o: int, ts: Array, ua: float, ub: float) -> None:
    """The parameters ``u`` of points ``o:o + m``: a segment from ``ua`` to ``ub`` sampled at ``ts``."""
    for q in range(ts.shape[0]):
        p.u[o + q] = ua + ts[q] * (ub - ua)


@jit(inline="always")
def _spring(coef: float, a: Any, q: Any, b: Any) -> float:
    """Eq. (7)'s share of a node at ``q`` between neighbours ``a`` and ``b``: ``coef·(|q − a|² + |b − q|²)``."""
    x, y = q
    return coef * ((x - a[0]) ** 2 + (y - a[1]) ** 2 + (b[0] - x) ** 2 + (b[1] - y) ** 2)


_node_box = jit(inline="always")(node_box)


@jit(inline="always")
def _inside(bounds: Array, x: float, y: float) -> bool:
    return bounds[0] <= x <= bounds[2] and bounds[1] <= y <= bounds[3]


# -- exact energies of a whole path -------------------------------------------------------------------------


@jit(inline="always")
def _path_coef(n: int, par: Params) -> float:
    """The factor on ``Σ|Δp|²`` (as ``EnergyField.path_coefficient``)."""
    if par.path_form == 1:
        return 1.0
    if par.path_form == 2:
        return 1.0 / (par.unit * par.unit)
    return (n - 1) / par.diag2


@jit()
def _refresh(path: Array, ob: Obstacles, par: Params, ca: Caches, wk: Work) -> None:
    """Recompute, exactly, every cached value ``ca.dirty`` marks (see :class:`Caches`)."""
    path, ob, ca, wk = borrowed(path), borrowed(ob), borrowed(ca), borrowed(wk)
    n = path.shape[0]
    if ob.reach.shape[0] == 0:
        return
    line = par.mode == 0
    m = par.samples if line else 1
    p = wk.pts
    idx = wk.idx
    every = np.full(ob.pn.shape[1], 2, dtype=np.int8)  # _density_in's scratch (it borrows them; they live here)
    cand = np.empty(ob.reach.shape[0], dtype=np.int64)
    timed = ob.mov.shape[0] > 0
    nseg = max(n - 1, 1)
    cnt = 0
    for i in range(n):
        if ca.dirty[i] & 1:
            idx[cnt] = i
            p.x[cnt] = path[i, 0]
            p.y[cnt] = path[i, 1]
            p.u[cnt] = i / nseg
            cnt += 1
    if cnt:
        _density_in(p, cnt, 1, ob, par, 0.0, every, cand)
        for k in range(cnt):
            ca.gnode[idx[k]] = p.dens[k]
    cnt = 0
    for i in range(n - 1 if line else n):
        if ca.dirty[i] & 2:
            idx[cnt] = i
            if line:
                _put_segment(p, cnt * m, wk.ts, path[i, 0], path[i, 1], path[i + 1, 0], path[i + 1, 1])
                if timed:
                    _put_u(p, cnt * m, wk.ts, i / nseg, (i + 1) / nseg)
            else:
                p.x[cnt] = path[i, 0]
                p.y[cnt] = path[i, 1]
                p.u[cnt] = i / nseg
            cnt += 1
    if cnt:
        _density_in(p, cnt * m, m, ob, par, par.slope, every, cand)
        for k in range(cnt):
            ca.cache[idx[k]] = _mean(p.dens, k * m, m)


@jit()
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


@jit()
def _energies(path: Array, ob: Obstacles, par: Params, ca: Caches, wk: Work) -> None:
    """Exact (path, collision, total, max(G)) of ``path`` into ``ca.totals`` (every cached value refreshed)."""
    path, ca = borrowed(path), borrowed(ca)
    for i in range(path.shape[0]):
        ca.dirty[i] = 3
    _refresh(path, ob, par, ca, wk)
    _totals(path, ca, par, ob.reach.shape[0] > 0)


@jit()
def _records(paths: Array, prev: Array, ob: Obstacles, par: Params, ca: Caches, wk: Work, out: Array) -> None:
    """Exact energies of each of ``paths`` in turn into ``out[k]``, each refreshing only what moved since the
    one before (``prev``, and the caches ``ca``: a :class:`Recorder`'s); ``prev`` ends as the last path."""
    paths, prev, ca, out = borrowed(paths), borrowed(prev), borrowed(ca), borrowed(out)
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


_points = jit(inline="always")(new_points)


@jit()
def _work(n: int, par: Params) -> Work:
    """Scratch memory for :func:`_refresh` on a path of ``n`` nodes."""
    m = par.samples if par.mode == 0 else 1
    size = n * m
    pts = _points(size)
    return Work(pts, np.empty(n, dtype=np.int64), (np.arange(m) + 0.5) / m)


def _work_numpy(n: int, par: Params) -> Work:
    """:func:`_work` run by Python (the Python side's calls): numpy allocates as fast, and a compiled function
    that returns a named tuple of arrays pays ~14 µs to box it."""
    m = par.samples if par.mode == 0 else 1
    return Work(new_points(n * m), np.empty(n, dtype=np.int64), (np.arange(m) + 0.5) / m)
