"""One sweep of the four-direction search, compiled: a whole iteration in machine code (:func:`_run`).

Each free node, in the planner's order (red-black: odd nodes, then even; sequential: one by one), computes
only what a move changes: its two segments, sampled, for the current position and the four candidates of
eq. (6); obstacles whose energy is flat over the node's box are left out of its comparison (the cutoff, see
:mod:`fds_core.kernel`).  Then the path is measured exactly (no cutoff): the energies the iteration record
holds, the stage's total for the stall rule and, for the variable step, ``max(G)``.

Importing this module imports numba (see :mod:`.setup`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..geometry import Array
from .density import (
    _acc_block,
    _acc_circle,
    _acc_poly,
    _acc_timed,
    _circle,
    _inside,
    _mean,
    _node_box,
    _path_coef,
    _points,
    _put_segment,
    _put_u,
    _refresh,
    _spring,
    _totals,
    _work,
    borrowed,
)
from .layout import CHUNK, STALL_WINDOW, Caches, Local, Obstacles, Params, Scratch, Stage, StepRule, Work
from .setup import jit


@jit()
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
    for v in range(ob.mov.shape[0]):  # a timed obstacle is integrated apart (_eval_slots), every edge computed
        keep[ob.mov[v]] = False


@jit(inline="always")
def _same_edges(estate: Any, a: int, b: int, q: int) -> bool:
    for k in range(estate.shape[2]):
        if estate[a, q, k] != estate[b, q, k]:
            return False
    return True


@jit(inline="always")
def _run_end(scr: Scratch, s: int, ns: int, j: int, nc: int) -> int:
    """The end of the run of slots from ``s`` whose nodes keep obstacle ``j`` (and take its edges alike)."""
    k = scr.slots[s, 0]
    s1 = s + 1
    while s1 < ns:
        k1 = scr.slots[s1, 0]
        if not scr.keep[k1, j] or (j >= nc and k1 != k and not _same_edges(scr.estate, k, k1, j - nc)):
            break
        s1 += 1
    return s1


@jit()
def _eval_slots(scr: Scratch, ns: int, per: int, ob: Obstacles, par: Params) -> None:
    """``scr.pts.dens`` at the ``per`` points of each of ``ns`` slots, over the obstacles the slot's node keeps.

    Slot ``s`` belongs to node ``slots[s, 0]`` (of the chunk); an obstacle is integrated over each run of
    consecutive slots whose nodes keep it (and, for a polygon, take its edges alike): one loop per run.
    """
    p = scr.pts
    nc = ob.circ.shape[0]
    for t in range(ns * per):
        p.dens[t] = 0.0
    if par.cut == np.inf:  # no cutoff: every obstacle whose support box meets the slot (edges all computed)
        for sl in range(ns):
            _acc_block(p, sl * per, (sl + 1) * per, ob, par, par.slope, scr.every, scr.cand)
        return
    for j in range(ob.reach.shape[0]):
        s = 0
        while s < ns:
            k = scr.slots[s, 0]
            if not scr.keep[k, j]:
                s += 1
                continue
            s1 = _run_end(scr, s, ns, j, nc)
            if j < nc:
                _acc_circle(p, s * per, s1 * per, _circle(ob, j), par, par.slope)
            else:
                _acc_poly(p, s * per, s1 * per, ob, j - nc, par, par.slope, scr.estate[k, j - nc])
            s = s1
    if ob.mov.shape[0] > 0:
        for sl in range(ns):
            _acc_timed(p, sl * per, (sl + 1) * per, ob, par, par.slope, scr.every)


@jit(inline="always")
def _put_position(scr: Scratch, loc: Local, o: int, a: Any, q: Any, b: Any, i: int) -> None:
    """The sample points of node ``i`` at ``q`` between ``a`` and ``b``: its two segments' (sampled), or ``q``
    (and, timed, their parameters: the node's time is its own wherever it moves)."""
    if loc.line:
        _put_segment(scr.pts, o, scr.ts, a[0], a[1], q[0], q[1])
        _put_segment(scr.pts, o + loc.m, scr.ts, q[0], q[1], b[0], b[1])
        if loc.timed:
            _put_u(scr.pts, o, scr.ts, (i - 1) / loc.nseg, i / loc.nseg)
            _put_u(scr.pts, o + loc.m, scr.ts, i / loc.nseg, (i + 1) / loc.nseg)
    else:
        scr.pts.x[o] = q[0]
        scr.pts.y[o] = q[1]
        scr.pts.u[o] = i / loc.nseg


@jit(inline="always")
def _take(scr: Scratch, loc: Local, k: int, j: int, o: int) -> None:
    """Position ``j`` of node ``k``: its collision terms from the densities at points ``o``, added to its energy."""
    if loc.line:
        scr.coll[k, 2 * j] = _mean(scr.pts.dens, o, loc.m)
        scr.coll[k, 2 * j + 1] = _mean(scr.pts.dens, o + loc.m, loc.m)
    else:
        scr.coll[k, j] = scr.pts.dens[o]
    _add_collision(scr, loc, k, j)


@jit(inline="always")
def _add_collision(scr: Scratch, loc: Local, k: int, j: int) -> None:
    if loc.line:
        scr.e[k, j] += loc.weight * (scr.coll[k, 2 * j] * loc.coll_coef + scr.coll[k, 2 * j + 1] * loc.coll_coef)
    else:
        scr.e[k, j] += loc.weight * loc.coll_coef * scr.coll[k, j]


@jit(inline="always")
def _springs(path: Array, nodes: Any, step: float, loc: Local, scr: Scratch) -> None:
    """Each node's five positions (current, then +x, +y, -x, -y: ``scr.qx``, ``scr.qy``) and their springs
    (``scr.e``)."""
    dirx = (0.0, 1.0, 0.0, -1.0, 0.0)
    diry = (0.0, 0.0, 1.0, 0.0, -1.0)
    for k in range(nodes.shape[0]):
        i = nodes[k]
        a = (path[i - 1, 0], path[i - 1, 1])
        b = (path[i + 1, 0], path[i + 1, 1])
        for j in range(5):
            x = path[i, 0] + step * dirx[j]
            y = path[i, 1] + step * diry[j]
            scr.qx[k, j] = x
            scr.qy[k, j] = y
            scr.e[k, j] = _spring(loc.path_coef, a, (x, y), b)


@jit(inline="always")
def _current(path: Array, nodes: Any, ob: Obstacles, par: Params, loc: Local, cache: Array, scr: Scratch) -> None:
    """The current position's collision terms, added to ``scr.e[:, 0]``: from the cache without a cutoff;
    with one, from each node's kept obstacles (``scr.keep``, ``scr.estate``, set here for the candidates)."""
    C = nodes.shape[0]
    if loc.exact:
        for k in range(C):
            i = nodes[k]
            if loc.line:
                scr.coll[k, 0] = cache[i - 1]
                scr.coll[k, 1] = cache[i]
            else:
                scr.coll[k, 0] = cache[i]
            _add_collision(scr, loc, k, 0)
        return
    for k in range(C):
        i = nodes[k]
        a = (path[i - 1, 0], path[i - 1, 1])
        b = (path[i + 1, 0], path[i + 1, 1])
        box = _node_box(a[0], a[1], b[0], b[1], scr.qx[k, 3], scr.qy[k, 4], scr.qx[k, 1], scr.qy[k, 2])
        _keep(box, ob, par, scr.keep[k], scr.estate[k])
        _put_position(scr, loc, k * loc.per, a, (scr.qx[k, 0], scr.qy[k, 0]), b, i)
        scr.slots[k, 0] = k
        scr.slots[k, 1] = 0
    _eval_slots(scr, C, loc.per, ob, par)
    for k in range(C):
        _take(scr, loc, k, 0, k * loc.per)


@jit()
def _candidates(path: Array, nodes: Any, ob: Obstacles, par: Params, loc: Local, cache: Array, scr: Scratch) -> None:
    """The five energies of ``nodes``: ``scr.e[k, 0..4]`` (current position, then +x, +y, -x, -y).

    :func:`_springs` first.  A candidate is only integrated if it can win: the collision energy is never
    negative, so one whose path term alone reaches ``e0 - tol``, or that leaves the bounds, cannot be
    accepted — it gets ``inf`` and no sample is taken.
    """
    _current(path, nodes, ob, par, loc, cache, scr)
    ns = 0
    for k in range(nodes.shape[0]):
        i = nodes[k]
        bar = scr.e[k, 0] - loc.tol
        for j in range(1, 5):
            x = scr.qx[k, j]
            y = scr.qy[k, j]
            if not _inside(loc.bounds, x, y) or scr.e[k, j] >= bar:
                scr.e[k, j] = np.inf
                continue
            a = (path[i - 1, 0], path[i - 1, 1])
            b = (path[i + 1, 0], path[i + 1, 1])
            _put_position(scr, loc, ns * loc.per, a, (x, y), b, i)
            scr.slots[ns, 0] = k
            scr.slots[ns, 1] = j
            ns += 1
    if ns == 0:
        return
    _eval_slots(scr, ns, loc.per, ob, par)
    for sl in range(ns):
        _take(scr, loc, scr.slots[sl, 0], scr.slots[sl, 1], sl * loc.per)


@jit(inline="always")
def _best(scr: Scratch, loc: Local, k: int) -> int:
    """Node ``k``'s move (1..4), or -1 to stay.  As the paper's loop: each direction in turn must beat the
    best so far by ``tol``, so a near tie goes to the earlier direction, whatever the rounding."""
    best = scr.e[k, 0]
    jb = -1
    for j in range(1, 5):
        if _inside(loc.bounds, scr.qx[k, j], scr.qy[k, j]) and scr.e[k, j] < best - loc.tol:
            best = scr.e[k, j]
            jb = j
    return jb


@jit(inline="always")
def _moved_terms(ca: Caches, scr: Scratch, loc: Local, k: int, i: int, jb: int) -> None:
    """After node ``i`` (chunk's ``k``) took move ``jb``: store its new collision terms (no cutoff), or mark
    them stale (with one: they were computed over its kept obstacles only)."""
    if loc.line:
        if loc.exact:
            ca.cache[i - 1] = scr.coll[k, 2 * jb]
            ca.cache[i] = scr.coll[k, 2 * jb + 1]
        else:
            ca.dirty[i - 1] |= 2
            ca.dirty[i] |= 2
    elif loc.exact:
        ca.cache[i] = scr.coll[k, jb]
    else:
        ca.dirty[i] |= 2


@jit(inline="always")
def _move(path: Array, nodes: Any, step: float, loc: Local, st: Stage, ca: Caches, scr: Scratch) -> int:
    """Move each of ``nodes`` to its best position, if it beats staying; the number moved."""
    moved = 0
    for k in range(nodes.shape[0]):
        i = nodes[k]
        jb = _best(scr, loc, k)
        if jb < 0:
            st.quiet[i] = True
            st.qstep[i] = step
            continue
        path[i, 0] = scr.qx[k, jb]
        path[i, 1] = scr.qy[k, jb]
        moved += 1
        st.quiet[i - 1] = False
        st.quiet[i] = False
        st.quiet[i + 1] = False
        ca.dirty[i] |= 1  # its g, for max(G)
        if loc.use_coll:
            _moved_terms(ca, scr, loc, k, i, jb)
    return moved


@jit()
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
    timed = ob.mov.shape[0] > 0
    return Local(
        _path_coef(n, par), coll_coef, par.weight, line, m, per, exact, use_coll, timed, float(n_seg), st.bounds, st.tol
    )


@jit()
def _sweep(path: Array, step: float, st: Stage, ob: Obstacles, par: Params, ca: Caches, scr: Scratch) -> int:
    """One FDS sweep: the groups of ``st.order`` one after the other, the nodes of a group (never two
    neighbours) evaluated together, a chunk at a time, then moved; the number of nodes moved.

    Without a cutoff the current position's terms come from ``ca.cache`` and a move stores its new ones
    there; with one, each node evaluates its five positions on its own obstacles and a move marks it
    ``dirty``.  A node is skipped when it was last evaluated at this step, did not move, and neither it nor
    a neighbour has moved since: its decision is a function of those three positions and the step, so it
    stays "no".
    """
    loc = _local(path.shape[0], ob, par, st)
    CH = scr.keep.shape[0]
    moved = 0
    for g in range(st.gstart.shape[0] - 1):
        G = 0
        for oi in range(st.gstart[g], st.gstart[g + 1]):
            i = st.order[oi]
            if not (st.quiet[i] and st.qstep[i] == step):
                scr.active[G] = i
                G += 1
        for c0 in range(0, G, CH):
            if st.stop[0] != 0:  # asked to stop: the sweep is left partial (the caller restores its state)
                st.stop[0] = 2
                return -1
            nodes = scr.active[c0 : min(c0 + CH, G)]
            _springs(path, nodes, step, loc, scr)
            if loc.use_coll:
                _candidates(path, nodes, ob, par, loc, ca.cache, scr)
            moved += _move(path, nodes, step, loc, st, ca, scr)
    return moved


@jit(inline="always")
def _iteration(
    path: Array, step: float, st: Stage, ob: Obstacles, par: Params, ca: Caches, scr: Scratch, wk: Work
) -> int:
    """A sweep, then the exact energies into ``ca.totals``; the number of nodes moved (-1: stopped partway)."""
    moved = 0
    for i in range(ca.dirty.shape[0]):
        ca.dirty[i] = 0
    if step > 0.0:
        moved = _sweep(path, step, st, ob, par, ca, scr)
        if moved < 0:
            return moved
    _refresh(path, ob, par, ca, wk)
    _totals(path, ca, par, ob.reach.shape[0] > 0)
    return moved


@jit(inline="always")
def _step(rule: StepRule, max_G: float, halvings: float) -> float:
    if rule.fixed:
        return min(rule.step, rule.max_step)
    return min(max(max_G, rule.min_G) * rule.l0 * 0.5**halvings, rule.max_step)


@jit()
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


@jit()
def _scratch(n: int, ob: Obstacles, par: Params) -> Scratch:
    """A sweep's scratch memory for a path of ``n`` nodes (see :class:`Scratch`)."""
    CH = min(par.chunk, CHUNK, n)
    line = par.mode == 0
    m = par.samples if line else 1
    size = 4 * CH * (2 * m if line else 1)  # the points of at most four candidates per node
    return Scratch(
        _points(size),
        (np.arange(m) + 0.5) / m,
        np.empty((CH, 5)),
        np.empty((CH, 5)),
        np.empty((CH, 5)),
        np.empty((CH, 10)),
        np.empty((4 * CH, 2), dtype=np.int64),
        np.ones((CH, ob.reach.shape[0]), dtype=np.bool_),
        np.full((CH, ob.pk.shape[0], ob.pn.shape[1]), 2, dtype=np.int8),  # every edge computed
        np.empty(n, dtype=np.int64),
        np.full(ob.pn.shape[1], 2, dtype=np.int8),
        np.empty(ob.reach.shape[0], dtype=np.int64),
    )


@jit()
def _run(path: Array, st: Stage, ob: Obstacles, par: Params, ca: Caches, snaps: Array, recs: Array) -> tuple[int, bool]:
    """Up to ``len(snaps)`` iterations of one stage, as ``search._Descent.descend`` runs them.

    Each leaves its path in ``snaps[k]`` and (total, path, collision; step; moved) in ``recs[k]``.  Returns
    how many iterations ran and whether the stage converged.  ``st.stop[0]`` set (from another thread) stops
    it before the next iteration or between two chunks of a sweep: it becomes 2, and the stage's state (the
    path, ``st``, ``ca``) is then partial.
    """
    n = path.shape[0]
    return _stage(path, st, ob, par, ca, snaps, recs, _scratch(n, ob, par), _work(n, par))


@jit()
def _stage(
    path: Array, st: Stage, ob: Obstacles, par: Params, ca: Caches, snaps: Array, recs: Array, scr: Scratch, wk: Work
) -> tuple[int, bool]:
    """:func:`_run` in its scratch memory ``scr`` and ``wk`` (which :func:`_run` holds until this returns), every
    argument borrowed (:func:`~.density.borrowed`)."""
    path, st, ob, ca = borrowed(path), borrowed(st), borrowed(ob), borrowed(ca)
    snaps, recs, scr, wk = borrowed(snaps), borrowed(recs), borrowed(scr), borrowed(wk)
    t = ca.totals
    for k in range(snaps.shape[0]):
        if st.stop[0] != 0:
            st.stop[0] = 2
            return k, False
        step = _step(st.rule, t[3], st.halvings[0])
        moved = _iteration(path, step, st, ob, par, ca, scr, wk)
        if moved < 0:
            return k, False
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
