"""Drawing obstacles with the mouse: where a pointer ray meets the ground, and the obstacle a gesture makes.

Pure functions and one small state machine (:class:`Drawing`), no viser: :mod:`app.panels.draw` feeds them
the scene's pointer events and turns what they return into scenario edits.

* **rectangle**: drag from one corner to the opposite one (axis-aligned);
* **circle**: drag from the centre outwards (the radius is the drag's length);
* **polygon**: click each vertex; a double-click (two clicks close together in time and place) or a click
  on the first vertex closes it.  Obstacles are convex: a polygon drawn otherwise becomes its convex hull.

Points are clamped into the map's bounds, as a dragged gizmo's are.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from fds_core.scenario import Bounds, Circle, Polygon, Rectangle, Shape

KINDS = ("rectangle", "circle", "polygon")
#: Two clicks this close in time (seconds) ...
DOUBLE_CLICK_S = 0.5
#: ... and in place (a fraction of the map's longer side) are a double-click.
DOUBLE_CLICK_SPAN = 0.02
#: The smallest obstacle a drag makes, as a fraction of the map's longer side (a shorter drag is a slip).
MIN_FRACTION = 1 / 200

Point = tuple[float, float]


def ground_point(origin: ArrayLike, through: ArrayLike, z: float = 0.0) -> Point | None:
    """Where the ray from ``origin`` through ``through`` meets the plane at height ``z`` (``None``: never, it
    runs parallel or away)."""
    o = np.asarray(origin, dtype=np.float64)
    d = np.asarray(through, dtype=np.float64) - o
    if abs(d[2]) < 1e-12:
        return None
    t = (z - o[2]) / d[2]
    if t <= 0:
        return None
    p = o + t * d
    return float(p[0]), float(p[1])


def ray_ground(origin: ArrayLike, direction: ArrayLike, z: float = 0.0) -> Point | None:
    """Where the ray from ``origin`` along ``direction`` meets the plane at height ``z``."""
    o = np.asarray(origin, dtype=np.float64)
    return ground_point(o, o + np.asarray(direction, dtype=np.float64), z)


def rectangle(a: Point, b: Point, bounds: Bounds) -> Rectangle:
    """The axis-aligned rectangle with opposite corners ``a`` and ``b`` (clamped into ``bounds``)."""
    (x0, y0), (x1, y1) = bounds.clamp(*a), bounds.clamp(*b)
    low = MIN_FRACTION * bounds.size
    if abs(x1 - x0) < low or abs(y1 - y0) < low:
        raise ValueError(f"too small to draw: drag at least {low:g} map units across, corner to corner")
    return Rectangle(center=((x0 + x1) / 2, (y0 + y1) / 2), size=(abs(x1 - x0), abs(y1 - y0)), angle=0.0)


def circle(centre: Point, rim: Point, bounds: Bounds) -> Circle:
    """The circle centred on ``centre`` (clamped into ``bounds``) through ``rim``."""
    c = bounds.clamp(*centre)
    r = math.dist(c, rim)
    low = MIN_FRACTION * bounds.size
    if r < low:
        raise ValueError(f"too small to draw: drag at least {low:g} map units out from the centre")
    return Circle(center=c, radius=r)


def convex_hull(points: Sequence[Point]) -> list[Point]:
    """The convex hull, counter-clockwise, without collinear points (Andrew's monotone chain)."""
    pts = sorted(set(points))
    if len(pts) < 3:
        return list(pts)

    def cross(o: Point, a: Point, b: Point) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[Point] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[Point] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def polygon(vertices: Sequence[Point], bounds: Bounds) -> tuple[Polygon, bool]:
    """The polygon through ``vertices`` (clamped into ``bounds``), and whether it had to become its convex
    hull (an obstacle is convex)."""
    pts = [bounds.clamp(*v) for v in vertices]
    hull = convex_hull(pts)
    if len(hull) < 3:
        raise ValueError("a polygon needs three corners not in one line: click at least three")
    ring = _dedupe(pts)
    try:
        return Polygon(vertices=ring), False
    except ValueError:
        return Polygon(vertices=hull), True


def _dedupe(pts: list[Point]) -> list[Point]:
    out: list[Point] = []
    for p in pts:
        if not out or math.dist(out[-1], p) > 1e-9:
            out.append(p)
    if len(out) > 1 and math.dist(out[0], out[-1]) <= 1e-9:
        out.pop()
    return out


@dataclass
class Drawing:
    """A polygon being drawn: its vertices so far and the last click, to tell a double-click."""

    bounds: Bounds
    vertices: list[Point] = field(default_factory=list)
    _last: tuple[float, Point] | None = None

    def click(self, p: Point, now: float | None = None) -> bool:
        """A click on the ground at ``p``: a new vertex, or the end of the polygon (True) for a double-click
        or a click on its first vertex."""
        now = time.monotonic() if now is None else now
        near = DOUBLE_CLICK_SPAN * self.bounds.size
        last, self._last = self._last, (now, p)
        if last is not None and now - last[0] < DOUBLE_CLICK_S and math.dist(last[1], p) < near:
            return len(self.vertices) >= 3  # the double-click's second click: close (its first placed a vertex)
        if len(self.vertices) >= 3 and math.dist(self.vertices[0], p) < near:
            return True
        self.vertices.append(self.bounds.clamp(*p))
        return False

    def shape(self) -> tuple[Shape, bool]:
        return polygon(self.vertices, self.bounds)
