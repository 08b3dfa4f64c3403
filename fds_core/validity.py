"""Exact validity of a robot's states and straight motions among a scenario's obstacles, for OMPL's planners.

A state (a point) is valid when its exact distance to every obstacle exceeds the robot's radius
(``planner.robot_radius``), and a motion (the straight segment between two states) when the segment's
exact clearance does; touching counts as a collision, so at radius 0 an obstacle's boundary is not free.

Two checkers give the same answers:

* :class:`NumpyChecks`, the reference: each obstacle lies in a disc, and only the obstacles whose discs a
  state or segment meets are measured, one at a time, with :mod:`fds_core.geometry`'s formulas.  It costs
  tens of µs a check among a few obstacles, and ms on a map of thousands of cells.
* :class:`ShapelyChecks`, what the peers use: every convex polygon (rectangles, polygons, a map's occupied
  cells merged into rectangles) in one shapely ``STRtree``, asked with an exact predicate (``intersects``
  at radius 0, ``dwithin`` the radius otherwise: GEOS's exact point- and segment-to-polygon distance, on
  the very vertices :func:`fds_core.geometry.compile_shapes` gives the planner); circles, which shapely
  holds only as polygons, by :mod:`fds_core.geometry`'s formulas, all at once.  A few µs a check, whatever
  the map's size (figures in ``docs/performance.md``).

Both count their checks (``states``, ``motions``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .geometry import Array, Shapes, compile_shapes, scenario_shapes, segment_clearance, signed_distance
from .scenario import Scenario

#: Up to this many circles, a check asks them one by one in plain Python; more, all at once in numpy.
FEW_CIRCLES = 16


class NumpyChecks:
    """Exact validity by :mod:`fds_core.geometry`, one obstacle at a time (the reference; see the module).

    Each obstacle lies in a disc (:meth:`Shapes.bounding_radius`); a state or segment farther from every
    disc than its radius is valid at once, and only the obstacles whose discs it meets are measured
    exactly, one compiled obstacle each.
    """

    def __init__(self, scenario: Scenario) -> None:
        centres, sizes = scenario.map_boxes()
        self.each = [compile_shapes([ob]) for ob in scenario.obstacles]
        self.each += [compile_shapes([], (centres[i : i + 1], sizes[i : i + 1])) for i in range(len(centres))]
        self.centers = np.array(
            [sh.polygon_centroids()[0] if len(sh.edge_counts) else sh.centers[0] for sh in self.each]
        )
        self.radius = float(scenario.planner.robot_radius)  # valid: the robot's disc keeps clear
        self.radii = np.array([float(sh.bounding_radius()[0]) for sh in self.each])
        self.states = 0
        self.motions = 0

    def _near(self, a: Array, b: Array) -> NDArray[np.int64]:
        """Indices of the obstacles whose bounding discs the segment a–b meets."""
        if len(self.radii) == 0:
            return np.zeros(0, dtype=np.int64)
        ab = b - a
        denom = float(ab @ ab)
        rel = self.centers - a
        t = np.clip(rel @ ab / denom, 0.0, 1.0) if denom > 0 else np.zeros(len(rel))
        d = np.linalg.norm(rel - t[:, None] * ab, axis=1)
        return np.nonzero(d <= self.radii + self.radius)[0].astype(np.int64)

    def state(self, s: Any) -> bool:
        self.states += 1
        p = np.array([s[0], s[1]], dtype=np.float64)
        for i in self._near(p, p):
            if signed_distance(self.each[i], p[None]).min() <= self.radius:
                return False
        return True

    def motion(self, a: Any, b: Any) -> bool:
        self.motions += 1
        A = np.array([a[0], a[1]], dtype=np.float64)
        B = np.array([b[0], b[1]], dtype=np.float64)
        for i in self._near(A, B):
            if segment_clearance(self.each[i], A[None], B[None]).min() <= self.radius:
                return False
        return True


class ShapelyChecks:
    """Exact validity by shapely (GEOS) for the polygons and geometry's formulas for the circles (see the
    module); the same answers as :class:`NumpyChecks`, a few µs a check.  Needs shapely (the peers extra).

    Circles are measured in plain Python, with :mod:`fds_core.geometry`'s operations in its order (the same
    floats): every one of them when there are few (:data:`FEW_CIRCLES`), otherwise only those whose box,
    grown by the radius, a second ``STRtree`` finds on the state or the segment's box."""

    def __init__(self, scenario: Scenario) -> None:
        import shapely

        self._shapely = shapely
        shapes = scenario_shapes(scenario)
        self.radius = r = float(scenario.planner.robot_radius)
        self.circles = list(
            zip(shapes.centers[:, 0].tolist(), shapes.centers[:, 1].tolist(), shapes.radii.tolist(), strict=True)
        )
        self.circle_tree = None
        if len(self.circles) > FEW_CIRCLES:
            grow = shapes.radii + r + 1e-9 * max(scenario.bounds.size, 1.0)  # a margin over the boxes' rounding
            c = shapes.centers
            self.circle_tree = shapely.STRtree(
                shapely.box(c[:, 0] - grow, c[:, 1] - grow, c[:, 0] + grow, c[:, 1] + grow)
            )
        polygons = _polygons(shapely, shapes)
        self.tree = shapely.STRtree(polygons) if len(polygons) else None
        # Touching is a collision: at radius 0 any contact, otherwise a distance of at most the radius.
        self._ask: dict[str, Any] = {"predicate": "intersects"} if r == 0 else {"predicate": "dwithin", "distance": r}
        self.states = 0
        self.motions = 0

    def state(self, s: Any) -> bool:
        self.states += 1
        x, y = float(s[0]), float(s[1])
        return self._free(x, y, x, y)

    def motion(self, a: Any, b: Any) -> bool:
        self.motions += 1
        return self._free(float(a[0]), float(a[1]), float(b[0]), float(b[1]))

    def _free(self, ax: float, ay: float, bx: float, by: float) -> bool:
        """Whether the segment a–b (the point a when b = a) keeps more than the radius from every obstacle."""
        if self.tree is None and self.circle_tree is None:
            return self._clear_of_circles(ax, ay, bx, by, None)
        shapely = self._shapely
        geom = shapely.Point(ax, ay) if ax == bx and ay == by else shapely.LineString([(ax, ay), (bx, by)])
        if not self._clear_of_circles(ax, ay, bx, by, geom):
            return False
        return self.tree is None or len(self.tree.query(geom, **self._ask)) == 0

    def _clear_of_circles(self, ax: float, ay: float, bx: float, by: float, geom: Any) -> bool:
        """Whether the segment a–b (a point when a = b) keeps more than the radius from every circle:
        geometry's ``_point_segment_distance`` (a point: ``signed_distance``'s norm), one circle at a time."""
        circles = self.circles
        if self.circle_tree is not None:
            near = self.circle_tree.query(geom).tolist()
            if not near:
                return True
            circles = [self.circles[i] for i in near]
        r = self.radius
        if ax == bx and ay == by:
            for px, py, R in circles:
                dx, dy = ax - px, ay - py
                if math.sqrt(dx * dx + dy * dy) - R <= r:
                    return False
            return True
        abx, aby = bx - ax, by - ay
        denom = abx * abx + aby * aby
        d = denom if denom > 0 else 1.0
        for px, py, R in circles:
            t = min(max(((px - ax) * abx + (py - ay) * aby) / d, 0.0), 1.0)
            dx, dy = px - (ax + t * abx), py - (ay + t * aby)
            if math.sqrt(dx * dx + dy * dy) - R <= r:
                return False
        return True


def _polygons(shapely: Any, shapes: Shapes) -> list[Any]:
    """Every convex polygon of ``shapes`` as a shapely polygon on its own vertices, built a vertex count at a
    time (a map's thousands of rectangles in one call)."""
    out: list[Any] = []
    counts = shapes.edge_counts
    for k in np.unique(counts).tolist():
        idx = np.nonzero(counts == k)[0]
        out.extend(shapely.polygons(shapes.vertices[idx, :k]).tolist())
    return out


def checker(scenario: Scenario) -> NumpyChecks | ShapelyChecks:
    """The fastest exact checker this installation has: shapely's, or numpy's without shapely."""
    try:
        import shapely  # noqa: F401
    except ImportError:  # the peers extra brings it; OMPL alone works, more slowly
        return NumpyChecks(scenario)
    return ShapelyChecks(scenario)
