"""The kernel's Python side: a descent's stage (:class:`State`), the records' energies (:class:`Recorder`,
:func:`energies`), on a field's arrays (:class:`~fds_core.kernel.field.KernelField`).

Importing this module imports numba (see :mod:`.setup`).
"""

from __future__ import annotations

import numpy as np

from .. import budget
from ..energy import EnergyField
from ..geometry import Array
from .density import _density, _energies, _records, _work_numpy
from .field import KernelField, neurons
from .layout import StepRule, Work, caches, new_points, new_stage
from .sweep import _run

#: :func:`point_energy` takes points in chunks of about this many (point, neuron) evaluations, between 16
#: and 4,096 points (between two chunks, a stale surface may be dropped), in blocks of this many neighbours
#: (an obstacle whose support misses a block's box is skipped there).
GRID_WORK = 4_000_000
GRID_BLOCK = 16


def work(kf: KernelField, n: int) -> Work:
    """Scratch memory for :func:`~.density._refresh` on a path of ``n`` nodes."""
    return _work_numpy(n, kf.par)  # type: ignore[no-any-return]


class State:
    """One stage of a descent in the kernel: the field's arrays, exact caches and the step rule's state."""

    def __init__(
        self, field: EnergyField, path: Array, bounds: Array, tol: float, min_step: float, max_step: float = np.inf
    ) -> None:
        s = field.settings
        self.kf = kf = KernelField.of(field)
        n = len(path)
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
        self.stage = new_stage(n, s.order, bounds, tol, rule)
        self.caches = caches(n)
        _energies(path, kf.ob, kf.par, self.caches, work(kf, n))  # the caches, then the totals: one call
        self.stage.win[0] = self.caches.totals[2]

    def _kept(self) -> tuple[Array, ...]:
        st, ca = self.stage, self.caches
        return st.quiet, st.qstep, st.win, st.seen, st.halvings, ca.cache, ca.gnode, ca.dirty, ca.totals

    def save(self) -> tuple[Array, ...]:
        """A copy of what a batch changes besides the path (the stage's and the caches' arrays)."""
        return tuple(a.copy() for a in self._kept())

    def restore(self, saved: tuple[Array, ...]) -> None:
        """Back to :meth:`save`'s copy (a batch stopped partway: ``stage.stop[0] == 2``)."""
        for a, b in zip(self._kept(), saved, strict=True):
            a[...] = b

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
        # No path seen yet: every node of the first differs from NaN, so the first call refreshes every
        # value (the same function on the same points as a refresh here would be: the same values).
        self.prev = np.full((n, 2), np.nan)
        self.caches = caches(n)
        self.work = work(self.kf, n)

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
    ca = caches(n)
    _energies(np.ascontiguousarray(path, dtype=np.float64), kf.ob, kf.par, ca, work(kf, n))
    L, C, E, G = ca.totals.tolist()
    return L, C, E, G


def point_energy(field: EnergyField, pts: Array) -> Array:
    """``g`` at each of ``pts`` (n, 2) by the kernel (``EnergyField.node_energy``'s values, to rounding), in
    chunks (:data:`GRID_WORK`), asking :func:`fds_core.budget.checkpoint` before each."""
    kf = KernelField.of(field)
    out = np.zeros(len(pts))
    if not kf.has_obstacles or not len(pts):
        return out
    size = min(int(np.clip(GRID_WORK // max(neurons(field), 1), 16, 4096)), len(pts))
    p = new_points(size)
    for part in budget.chunks(len(pts), size):
        n = part.stop - part.start
        p.x[:n] = pts[part, 0]
        p.y[:n] = pts[part, 1]
        _density(p, n, GRID_BLOCK, kf.ob, kf.par, 0.0)
        out[part] = p.dens[:n]
    return out
