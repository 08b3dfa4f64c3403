"""Draw mode's geometry and gestures (app/draw.py): where a pointer ray meets the ground, the shape each
gesture makes, a double-click, the convex hull.  The browser test (test_browser_newcomer.py) draws each kind
with the mouse."""

from __future__ import annotations

import pytest

from app import draw
from fds_core.scenario import Bounds, Polygon

B = Bounds(xmin=0, xmax=10, ymin=0, ymax=10)


def test_a_ray_meets_the_ground_where_it_crosses_the_plane() -> None:
    assert draw.ray_ground((5.0, -5.0, 10.0), (0.0, 0.5, -0.5)) == pytest.approx((5.0, 5.0))
    assert draw.ground_point((1.0, 1.0, 4.0), (2.0, 3.0, 2.0)) == pytest.approx((3.0, 5.0))
    assert draw.ray_ground((0.0, 0.0, 1.0), (1.0, 0.0, 0.0)) is None, "parallel: never"
    assert draw.ray_ground((0.0, 0.0, 1.0), (0.0, 0.0, 1.0)) is None, "away from the ground"


def test_a_drag_makes_a_rectangle_corner_to_corner_or_a_circle_from_its_centre() -> None:
    r = draw.rectangle((3.0, 8.0), (1.0, 6.5), B)
    assert r.center == (2.0, 7.25) and r.size == (2.0, 1.5) and r.angle == 0.0
    assert draw.rectangle((9.0, 9.0), (12.0, 12.0), B).size == (1.0, 1.0), "clamped into the map"
    c = draw.circle((7.0, 3.0), (7.0, 4.5), B)
    assert c.center == (7.0, 3.0) and c.radius == pytest.approx(1.5)
    with pytest.raises(ValueError, match="too small to draw"):
        draw.rectangle((1.0, 1.0), (1.01, 3.0), B)
    with pytest.raises(ValueError, match="too small to draw"):
        draw.circle((1.0, 1.0), (1.0, 1.01), B)


def test_clicks_place_corners_and_a_double_click_or_the_first_corner_closes_the_polygon() -> None:
    d = draw.Drawing(B)
    assert not d.click((1.0, 1.0), now=0.0)
    assert not d.click((4.0, 1.0), now=1.0)
    assert not d.click((2.0, 4.0), now=2.0)  # the double-click's first click places the last corner ...
    assert d.click((2.01, 4.0), now=2.2)  # ... its second, close in time and place, closes the polygon
    shape, hull = d.shape()
    assert isinstance(shape, Polygon) and shape.vertices == [(1.0, 1.0), (4.0, 1.0), (2.0, 4.0)] and not hull
    # Slower than a double-click: another corner.  A click on the first corner closes it.
    d = draw.Drawing(B)
    for t, p in enumerate([(1.0, 1.0), (4.0, 1.0), (4.0, 4.0)]):
        assert not d.click(p, now=float(t))
    assert not d.click((4.01, 4.0), now=3.6), "0.6 s later: a new click, not a double-click"
    assert d.click((1.05, 1.0), now=5.0), "the first corner again"
    # Two clicks are not a polygon: a double-click then only says so.
    d = draw.Drawing(B)
    d.click((1.0, 1.0), now=0.0)
    d.click((3.0, 1.0), now=1.0)
    assert not d.click((3.0, 1.0), now=1.1)


def test_a_drawn_outline_that_is_not_convex_becomes_its_convex_hull() -> None:
    shape, hull = draw.polygon([(1.0, 1.0), (5.0, 1.0), (3.0, 2.0), (5.0, 5.0), (1.0, 5.0)], B)
    assert hull and sorted(shape.vertices) == [(1.0, 1.0), (1.0, 5.0), (5.0, 1.0), (5.0, 5.0)]
    with pytest.raises(ValueError, match="three corners not in one line"):
        draw.polygon([(1.0, 1.0), (2.0, 2.0), (3.0, 3.0)], B)
