"""Compiling the kernel before a plan needs it: :func:`warm_up` loads every compiled function from numba's
cache, or compiles it (25–28 s of CPU on this project's 2-core machine the first time; later processes load
the cache in well under a second).

It runs each function once on a small problem built here, from arrays of the same types as a field's
(:mod:`.field`), so that a plan afterwards finds every function ready.  :func:`fds_core.engines.load` calls
it when a process chooses the kernel.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..geometry import compile_shapes
from ..scenario import Circle, Rectangle
from . import density, exact, sweep
from .grid import Grid
from .layout import MODES, Caches, Obstacles, Params, StepRule, caches, new_stage, obstacles
from .setup import numba_module


class _Done:
    seconds: float | None = None


def seconds() -> float | None:
    """What :func:`warm_up` took, once it has run in this process (else ``None``)."""
    return _Done.seconds


def _params(mode: str) -> Params:
    return Params(
        T=0.5, tau=0.5, unit=1.0, form=0, slope=1.0, weight=1.0, mode=MODES[mode], samples=3, ends=False,
        cut=math.inf, path_form=0, floor=0.0, scale=1.0, segsum=mode == "segments", diag2=200.0, chunk=2,
    )  # fmt: skip


def _plan_once(ob: Obstacles, par: Params, path: np.ndarray) -> None:
    """A stage of two iterations, the exact energies and the records, on ``path`` (6 nodes)."""
    rule = StepRule(
        fixed=False, step=0.1, l0=1.0, min_step=1e-4, adaptive=True, tolerance=0.0, min_G=0.1, max_step=math.inf
    )
    stage = new_stage(len(path), "red-black", np.array([0.0, 0.0, 10.0, 10.0]), 1e-12, rule)
    n = len(path)
    wk = density._work_numpy(n, par)
    ca: Caches = caches(n)
    density._refresh(path, ob, par, ca, wk)
    density._totals(path, ca, par, True)
    density._density(wk.pts, n, 1, ob, par, 0.0)  # a grid's energy (fds_core.surface)
    sweep._run(path.copy(), stage, ob, par, ca, np.empty((2, n, 2)), np.empty((2, 5)))
    density._energies(path, ob, par, caches(n), wk)
    density._records((path + 0.01)[None], path.copy(), ob, par, caches(n), wk, np.empty((1, 4)))


def warm_up() -> float:
    """Compile (or load from the cache) every function of the kernel; the seconds it took, once per process
    (plain Python without numba: then it only checks that they run)."""
    if _Done.seconds is not None:
        return _Done.seconds
    t0 = time.perf_counter()
    numba_module()
    shapes = compile_shapes([Circle(center=(5, 5), radius=1), Rectangle(center=(2, 7), size=(1, 1))])
    reach = np.full((2, 5), np.inf)
    reach[:, 1:3] = -np.inf
    ob = obstacles(shapes, reach)
    path = np.linspace([0.0, 0.0], [10.0, 10.0], 6)
    for mode in ("segments", "mean"):
        _plan_once(ob, _params(mode), path)
    xs = np.array([0.5, 1.5, 2.5])
    target = np.zeros(9, dtype=np.bool_)
    target[8] = True
    grid = Grid(np.ones(9, dtype=np.bool_), 3, 3, 1.0, xs, xs)
    exact.astar(grid, np.array([0], dtype=np.int64), np.zeros(1), target, np.array([2.0, 2.0]), np.full(9, -2))
    ex = exact.exact_shapes(shapes)  # the exact geometry, as EnergyField.clearance and the roadmap call it
    exact.polyline_clearance(ex, path, -math.inf)
    exact.segments_clear(ex, path[:-1], np.ascontiguousarray(path[1:]), 0.0)
    exact.segment_clearance_min(ex, 0.0, 0.0, 10.0, 10.0, -math.inf)
    _Done.seconds = time.perf_counter() - t0
    return _Done.seconds
