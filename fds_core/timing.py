"""A time-indexed collision energy: each moving obstacle seen where it will be when the robot reaches each
part of the path (``simulation.predict: "time"``, :mod:`fds_core.dynamics`).

A plan of ``n`` nodes is walked from its start at a known time and speed, so every point of it has a time.
We attach that time to the path's parameter ``u`` (node ``i`` at ``u = i/(n − 1)``, a sample at the fraction
``f`` of segment ``i`` at ``(i + f)/(n − 1)``), taken from the path the plan starts from (its warm start,
whose nodes are evenly spaced by arc length, as the plan's stay by its springs): ``t(u) = t0 + u·L/v``.  A
moving obstacle's energy at a point of parameter ``u`` is its density at ``point − d(u)``, ``d(u)`` its
displacement from where the planning scene has it (where it stands now) at time ``t(u)``.  Obstacles only
translate, so that is the same density in the obstacle's own frame: the kernel and numpy evaluate the
obstacle as compiled, at shifted points.

Why the time is held by ``u`` for a whole plan rather than refreshed from the path at every iteration: the
energy then stays one function during a descent, so its exact caches, the stall rule's totals and the
multilevel search's coarser copies (another node count, the same ``u``) all stay valid, and the kernel's
control flow is unchanged.  The dynamic run re-times once from the plan it got when that plan's own
timing would move an obstacle by more than ``T`` (``PREDICTION_PASSES``), and every step plans anew from
the robot's real position and time.

``d(u)`` is tabulated at :data:`KNOTS` values of ``u`` and interpolated linearly: exact for an obstacle at
a constant velocity (``d`` is then linear in ``u``), and within a small part of a step's motion for one
turning a waypoint between two knots.  Both engines interpolate the same table.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from . import engines
from .engines import Engine
from .geometry import Array, Shapes, _point_segment_distance, segment_clearance

#: Values of the path's parameter ``u`` at which the moving obstacles' displacements are tabulated.
KNOTS = 65


@dataclass(frozen=True, eq=False)
class Timing:
    """The moving obstacles' displacements along a plan: ``index`` their scenario positions (V,), ``table``
    (V, K, 2) each one's displacement from where the scene has it at ``u = k/(K − 1)``, ``k = 0..K−1``."""

    index: NDArray[np.int64]
    table: Array
    #: (V, 2) or ``None``: where the global stage's roadmap sees each (its displacement from the scene's).
    seen: Array | None = None
    #: The time from ``u = 0`` to ``u = 1`` (steps): the path's length over the robot's speed.
    span: float = 0.0

    def __post_init__(self) -> None:
        if self.table.ndim != 3 or self.table.shape[0] != len(self.index) or self.table.shape[1] < 2:
            raise ValueError("timing: the table must be (obstacles, at least 2 knots, 2)")

    def at(self, u: Array) -> Array:
        """Each moving obstacle's displacement at the parameters ``u`` (n,): (V, n, 2), as the kernel does it."""
        u = np.asarray(u, dtype=np.float64).reshape(-1)
        k1 = self.table.shape[1] - 1
        s = u * k1
        k = np.clip(np.floor(s), 0, k1 - 1).astype(np.int64)
        f = (s - k)[None, :, None]
        a, b = self.table[:, k], self.table[:, k + 1]
        return a + f * (b - a)  # type: ignore[no-any-return]


def node_parameters(n: int) -> Array:
    """``u`` of each of ``n`` nodes: ``i/(n − 1)``."""
    return np.arange(n, dtype=np.float64) / max(n - 1, 1)


def table(track: Array, now: Array) -> Array:
    """A :class:`Timing` table from the obstacles' displacements (V, K, 2) at the knots' times, less their
    displacement now (V, 2): where each will be relative to where the planning scene has it."""
    return np.ascontiguousarray(track - now[:, None, :])


def moving_clearance(
    timing: Timing, shapes: Sequence[Shapes] | OneEach, reach: Array, centres: Array, path: Array
) -> float:
    """The path's exact clearance to the moving obstacles where the timing puts them: in each obstacle's own
    frame the robot's walk is the polyline of ``path[i] − d(u_i)`` (exact for a constant velocity), whose
    exact clearance to the obstacle as compiled (``shapes[v]``, within ``reach[v]`` of ``centres[v]``, where
    the scene has it) is measured on the segments that can beat the best found: a segment farther from the
    obstacle's centre than its reach plus the best is left out, and the obstacles are visited nearest first."""
    if not len(timing.index):
        return math.inf
    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    rel = path[None] - timing.at(node_parameters(len(path)))  # (V, n, 2)
    if len(path) == 1:
        rel = np.concatenate([rel, rel], axis=1)
    A, B = rel[:, :-1], rel[:, 1:]
    bound = _point_segment_distance(centres[:, None, :], A, B) - reach[:, None]  # (V, n − 1): lower bounds
    best = math.inf
    for v in np.argsort(bound.min(axis=1)).tolist():
        near = np.flatnonzero(bound[v] < best)
        if not len(near):
            continue
        best = min(best, float(segment_clearance(shapes[v], A[v, near], B[v, near]).min()))
    return best


def subset(shapes: Shapes, keep: NDArray[np.bool_]) -> Shapes:
    """The obstacles of ``shapes`` that ``keep`` (scenario order) holds, in their order."""
    rank = np.cumsum(keep) - 1
    c, q = keep[shapes.circle_index], keep[shapes.polygon_index]
    return shapes.take(c, q, rank[shapes.circle_index[c]], rank[shapes.polygon_index[q]])


def shifted(shapes: Shapes, shift: Array) -> Shapes:
    """``shapes`` with each obstacle translated by ``shift`` (scenario order, (M, 2))."""
    dc, dq = shift[shapes.circle_index], shift[shapes.polygon_index]
    return Shapes(
        centers=shapes.centers + dc,
        radii=shapes.radii,
        normals=shapes.normals,
        offsets=shapes.offsets - (shapes.normals * dq[:, None, :]).sum(axis=-1),  # n·(p − d) + b
        vertices=shapes.vertices + dq[:, None, :],
        edge_counts=shapes.edge_counts,
        circle_index=shapes.circle_index,
        polygon_index=shapes.polygon_index,
    )


class OneEach:
    """Each of the obstacles ``index`` of ``shapes`` alone, cut out when first asked for (a clearance
    measures only the few that come near)."""

    def __init__(self, shapes: Shapes, index: NDArray[np.int64]) -> None:
        self.shapes, self.index = shapes, index
        self._cut: dict[int, Shapes] = {}

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, v: int) -> Shapes:
        if v not in self._cut:
            one = np.zeros(self.shapes.count, dtype=np.bool_)
            one[self.index[v]] = True
            self._cut[v] = subset(self.shapes, one)
        return self._cut[v]


@dataclass(frozen=True, eq=False)
class Placement:
    """A timed field's obstacles sorted for it: the timed circles and polygons among the field's arrays
    (their position there, their row of the timing), the still obstacles' exact shapes, and each timed
    one's exact shape, reach and reference point (for the clearance)."""

    circles: list[tuple[int, int]]
    polygons: list[tuple[int, int]]
    still: Shapes
    moving: OneEach
    reach: Array
    ref: Array

    @classmethod
    def of(cls, timing: Timing, exact: Shapes, shapes: Shapes) -> Placement:
        """The placement of ``timing``'s obstacles among a field's ``shapes`` (grown) and ``exact`` (its
        obstacles themselves, in the same order)."""
        circle = {int(j): c for c, j in enumerate(shapes.circle_index)}
        polygon = {int(j): q for q, j in enumerate(shapes.polygon_index)}
        timed = np.zeros(exact.count, dtype=np.bool_)
        timed[timing.index] = True
        centre = exact.to_scenario_order(exact.centers.T, exact.polygon_centroids().T).T
        radius = exact.bounding_radius()
        return cls(
            circles=[(circle[int(j)], r) for r, j in enumerate(timing.index) if int(j) in circle],
            polygons=[(polygon[int(j)], r) for r, j in enumerate(timing.index) if int(j) in polygon],
            still=subset(exact, ~timed),
            moving=OneEach(exact, timing.index),
            reach=radius[timing.index],
            ref=centre[timing.index],
        )

    def seen(self, timing: Timing, shapes: Shapes) -> Shapes:
        """The obstacles ``shapes`` (exact, scenario order), the timed ones moved by ``timing.seen``: the
        global stage's roadmap sees them there (the energy's stay where the scene has them); without it,
        ``shapes``."""
        if timing.seen is None:
            return shapes
        shift = np.zeros((shapes.count, 2))
        shift[timing.index] = timing.seen
        return shifted(shapes, shift)

    def clearance(self, engine: Engine, timing: Timing, path: Array) -> float:
        """The path's exact clearance: to the still obstacles as they stand, to the moving ones where the
        timing puts them (:func:`moving_clearance`)."""
        d = engines.path_clearance(engine, self.still, path) if self.still.count else math.inf
        return min(d, moving_clearance(timing, self.moving, self.reach, self.ref, path))
