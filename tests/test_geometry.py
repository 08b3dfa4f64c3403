"""Exact geometry: signed distances, penetration, clearance of segments and paths, minimum width."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import TypeAdapter

from fds_core.geometry import (
    compile_shapes,
    min_width,
    path_clearance,
    path_length,
    penetration_length,
    segment_clearance,
    segments_clear,
    signed_distance,
)
from fds_core.scenario import Obstacle

_OB = TypeAdapter(Obstacle)


def shapes(*obstacles: dict):
    return compile_shapes([_OB.validate_python(o) for o in obstacles])


CIRCLE = {"type": "circle", "center": [5.0, 5.0], "radius": 2.0}
BOX = {"type": "rectangle", "center": [2.0, 1.0], "size": [4.0, 2.0]}  # [0, 4] x [0, 2]
TRI_CW = {"type": "polygon", "vertices": [[0, 0], [0, 3], [4, 0]]}  # clockwise; hypotenuse 3x + 4y = 12


def box_sdf(p, center, size, angle_deg=0.0):
    """The exact signed distance to a turned box, by the textbook formula."""
    a = math.radians(angle_deg)
    dx, dy = p[0] - center[0], p[1] - center[1]
    x = math.cos(a) * dx + math.sin(a) * dy
    y = -math.sin(a) * dx + math.cos(a) * dy
    qx, qy = abs(x) - size[0] / 2, abs(y) - size[1] / 2
    outside = math.hypot(max(qx, 0.0), max(qy, 0.0))
    inside = min(max(qx, qy), 0.0)
    return outside + inside


# -- signed distance -------------------------------------------------------------------------------------


def test_signed_distance_circle():
    sh = shapes(CIRCLE)
    pts = [(5, 5), (6, 5), (7, 5), (8, 9), (5, 2.5), (0, 0)]
    want = [-2.0, -1.0, 0.0, 3.0, 0.5, math.sqrt(50) - 2]
    np.testing.assert_allclose(signed_distance(sh, np.array(pts, dtype=float))[:, 0], want, atol=1e-12)


def test_signed_distance_axis_aligned_rectangle():
    sh = shapes(BOX)
    cases = {
        (1.0, 0.5): -0.5,  # inside, nearest the bottom edge
        (2.0, 1.0): -1.0,  # centre
        (3.7, 1.0): -0.3,  # inside, nearest the right edge
        (5.0, 1.0): 1.0,  # beside the right edge
        (2.0, -0.25): 0.25,  # below
        (5.0, 3.0): math.sqrt(2.0),  # corner region (4, 2)
        (-3.0, -4.0): 5.0,  # corner region (0, 0)
        (4.0, 2.0): 0.0,  # the corner itself
        (4.0, 1.0): 0.0,  # on an edge
    }
    got = signed_distance(sh, np.array(list(cases), dtype=float))[:, 0]
    np.testing.assert_allclose(got, list(cases.values()), atol=1e-12)


@pytest.mark.parametrize("angle", [30.0, -45.0, 90.0, 123.0])
def test_signed_distance_rotated_rectangle(angle):
    c, size = (5.0, 4.0), (3.0, 1.0)
    sh = shapes({"type": "rectangle", "center": list(c), "size": list(size), "angle": angle})
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 10, size=(200, 2))
    want = [box_sdf(p, c, size, angle) for p in pts]
    np.testing.assert_allclose(signed_distance(sh, pts)[:, 0], want, atol=1e-12)
    # a corner of the turned rectangle: the point 1 beyond it along the half-diagonal is at distance 1
    a = math.radians(angle)
    hx, hy = 1.5, 0.5
    corner = np.array([c[0] + math.cos(a) * hx - math.sin(a) * hy, c[1] + math.sin(a) * hx + math.cos(a) * hy])
    out = corner + (corner - np.array(c)) / math.hypot(hx, hy)
    assert signed_distance(sh, out[None])[0, 0] == pytest.approx(1.0, abs=1e-12)


def test_signed_distance_clockwise_triangle():
    sh = shapes(TRI_CW)
    cases = {
        (1.0, 1.0): -min(1.0, 1.0, (12 - 3 - 4) / 5),  # inside: -1
        (0.5, 1.0): -0.5,  # nearest the edge x = 0
        (2.0, 1.4): -min(2.0, 1.4, (12 - 6 - 5.6) / 5),  # nearest the hypotenuse: -0.08
        (-2.0, 1.5): 2.0,  # beside the vertical edge
        (2.0, -3.0): 3.0,  # below the bottom edge
        (4.0 + 3.0, 4.0): 5.0,  # beside the hypotenuse: (12 - 3*7 - 4*4)/5 = -5; foot (4, 0)+... see below
        (6.0, -1.0): math.hypot(2.0, 1.0),  # vertex region of (4, 0)
        (-1.0, 5.0): math.hypot(1.0, 2.0),  # vertex region of (0, 3)
        (-1.0, -1.0): math.sqrt(2.0),  # vertex region of (0, 0)
    }
    # (7, 4): foot on the hypotenuse's line is (7, 4) - 5 * (3, 4)/5 = (4, 0): the vertex, so distance 5 either way
    got = signed_distance(sh, np.array(list(cases), dtype=float))[:, 0]
    np.testing.assert_allclose(got, list(cases.values()), atol=1e-12)
    # a point beside the middle of the hypotenuse
    mid = np.array([2.0, 1.5]) + 0.7 * np.array([3.0, 4.0]) / 5.0
    assert signed_distance(sh, mid[None])[0, 0] == pytest.approx(0.7, abs=1e-12)


def test_signed_distance_keeps_scenario_order():
    sh = shapes(BOX, CIRCLE, TRI_CW)
    got = signed_distance(sh, np.array([[5.0, 8.0]]))[0]
    np.testing.assert_allclose(
        got,
        [math.hypot(1.0, 6.0), 1.0, (3 * 5 + 4 * 8 - 12) / 5.0],
        atol=1e-12,
    )
    # (5, 8) against the triangle: the foot of (5, 8) on 3x + 4y = 12 is (5, 8) - 7 * (3, 4)/5 = (0.8, 2.4), on the edge


# -- penetration -------------------------------------------------------------------------------------------


def test_penetration_chord_of_circle():
    sh = shapes({"type": "circle", "center": [0.0, 0.0], "radius": 2.0})
    A = np.array([[-5.0, 1.0], [0.0, 0.0], [-5.0, 2.0], [-5.0, 3.0], [-1.0, 0.0], [3.0, -3.0]])
    B = np.array([[5.0, 1.0], [5.0, 0.0], [5.0, 2.0], [5.0, 3.0], [1.0, 0.0], [-3.0, 3.0]])
    got = penetration_length(sh, A, B)[:, 0]
    want = [2 * math.sqrt(3.0), 2.0, 0.0, 0.0, 2.0, 4.0]
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_penetration_through_rectangle():
    sh = shapes(BOX)  # [0, 4] x [0, 2]
    A = np.array([[-1.0, 1.0], [-1.0, -1.0], [-1.0, 3.0], [1.0, 0.5], [3.0, 3.0], [5.0, -1.0], [2.0, -1.0]])
    B = np.array([[5.0, 1.0], [5.0, 5.0], [5.0, 3.0], [3.0, 1.5], [5.0, 1.0], [5.0, 3.0], [5.0, 2.0]])
    want = [
        4.0,  # straight across
        2.0 * math.sqrt(2.0),  # the diagonal from (0, 0) to (2, 2)
        0.0,  # above it, missing
        math.hypot(2.0, 1.0),  # wholly inside
        0.0,  # touching the corner (4, 2) only
        0.0,  # beside it, parallel to the right edge
        math.sqrt(2.0),  # cutting the corner from (3, 0) to (4, 1)
    ]
    np.testing.assert_allclose(penetration_length(sh, A, B)[:, 0], want, atol=1e-12)


def test_penetration_triangle_and_order():
    sh = shapes(CIRCLE, TRI_CW)
    A = np.array([[-1.0, 1.0]])
    B = np.array([[9.0, 1.0]])
    got = penetration_length(sh, A, B)[0]
    # y = 1 crosses the triangle from x = 0 to 3x = 12 - 4 → x = 8/3; it misses the circle (5,5) r 2
    np.testing.assert_allclose(got, [0.0, 8.0 / 3.0], atol=1e-12)


# -- clearance of segments and paths ---------------------------------------------------------------------


def test_segment_clearance_outside_is_distance():
    sh = shapes(BOX, CIRCLE)
    A = np.array([[-1.0, 3.0], [6.0, 2.0], [0.0, 8.0]])
    B = np.array([[5.0, 3.0], [4.0, 4.0], [10.0, 8.0]])
    got = segment_clearance(sh, A, B)
    # row 0: 1 above the box; row 1: the line x + y = 8 passes the corner (4, 2) at sqrt(2), foot (5, 3) on it
    assert got[0, 0] == pytest.approx(1.0, abs=1e-12)
    assert got[1, 0] == pytest.approx(math.sqrt(2.0), abs=1e-12)
    # row 2 runs 3 above the circle's centre: 1 above the circle
    assert got[2, 1] == pytest.approx(1.0, abs=1e-12)
    # row 0 against the circle: nearest point of y = 3, x in [-1, 5], to (5, 5) is (5, 3): 2 - 2 = 0
    assert got[0, 1] == pytest.approx(0.0, abs=1e-12)


def test_segment_cutting_a_corner_has_negative_clearance():
    sh = shapes(BOX)
    A, B = np.array([[2.0, -1.0]]), np.array([[5.0, 2.0]])
    # both ends are outside...
    assert (signed_distance(sh, np.vstack([A, B]))[:, 0] > 0).all()
    # ...but x - y = 3 runs inside from (3, 0) to (4, 1), deepest at (3.5, 0.5), 0.5 from the edges
    assert segment_clearance(sh, A, B)[0, 0] == pytest.approx(-0.5, abs=1e-12)
    assert path_clearance(sh, np.vstack([A, B])) == pytest.approx(-0.5, abs=1e-12)


def test_path_jumping_a_thin_wall_has_negative_clearance():
    wall = {"type": "rectangle", "center": [5.0, 5.0], "size": [0.1, 6.0]}  # x in [4.95, 5.05]
    sh = shapes(wall)
    path = np.array([[0.0, 5.0], [4.5, 5.0], [5.5, 5.0], [10.0, 5.0]])
    assert (signed_distance(sh, path)[:, 0] > 0.4).all()
    assert path_clearance(sh, path) == pytest.approx(-0.05, abs=1e-12)


def test_path_jumping_a_rotated_thin_wall():
    wall = {"type": "rectangle", "center": [5.0, 5.0], "size": [3.0, 0.1], "angle": -45}
    sh = shapes(wall)
    path = np.array([[0.0, 0.0], [4.8, 4.8], [5.2, 5.2], [10.0, 10.0]])
    assert (signed_distance(sh, path)[:, 0] > 0.2).all()
    # the segment crosses the wall's centre line through (5, 5): half the thickness deep
    assert path_clearance(sh, path) == pytest.approx(-0.05, abs=1e-12)


def test_path_clearance_around_obstacles():
    sh = shapes(CIRCLE, BOX)
    # a path over the circle (1 above it) and well clear of the box
    path = np.array([[0.0, 8.0], [5.0, 8.0], [10.0, 8.0]])
    assert path_clearance(sh, path) == pytest.approx(1.0, abs=1e-12)
    # now via the point (4.5, 2.5): 0.5 beside the box's corner (4, 2) along x and y → hypot
    path = np.array([[10.0, 0.0], [4.5, 2.5], [4.5, 10.0]])
    d_box = math.hypot(0.5, 0.5)
    d_circle = 0.5 - 2.0  # the second segment runs x = 4.5 through the circle: depth 2 - 0.5
    assert path_clearance(sh, path) == pytest.approx(d_circle, abs=1e-12)
    assert segment_clearance(sh, path[:-1], path[1:])[:, 1].min() == pytest.approx(d_box, abs=1e-12)


def test_touching_is_zero_clearance():
    sh = shapes(BOX)
    path = np.array([[3.0, 3.0], [5.0, 1.0]])  # passes through the corner (4, 2)
    assert path_clearance(sh, path) == pytest.approx(0.0, abs=1e-12)
    sh = shapes(CIRCLE)
    path = np.array([[0.0, 7.0], [10.0, 7.0]])  # tangent at (5, 7)
    assert path_clearance(sh, path) == pytest.approx(0.0, abs=1e-12)


def test_path_clearance_single_point_and_no_obstacles():
    sh = shapes(CIRCLE)
    assert path_clearance(sh, np.array([[5.0, 9.0]])) == pytest.approx(2.0)
    assert path_clearance(compile_shapes([]), np.array([[0.0, 0.0], [1.0, 1.0]])) == math.inf


def test_path_length():
    assert path_length(np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 10.0]])) == pytest.approx(11.0)


def test_min_width():
    rot = {"type": "rectangle", "center": [5.0, 5.0], "size": [3.0, 0.4], "angle": 37}
    sh = shapes(TRI_CW, CIRCLE, BOX, rot)
    # triangle 3-4-5: the thinnest width is the least altitude, 2 * area / 5 = 12 / 5
    np.testing.assert_allclose(min_width(sh), [2.4, 4.0, 2.0, 0.4], atol=1e-12)


def test_segment_clearance_and_penetration_agree_with_dense_sampling():
    """Signed distance is 1-Lipschitz: the minimum over N+1 samples is within half a sample gap of the exact one."""
    obstacles = (
        CIRCLE,
        {"type": "rectangle", "center": [3.0, 6.0], "size": [2.5, 0.6], "angle": 30},
        {"type": "polygon", "vertices": [[6, 1], [9, 1.5], [8.5, 3.5], [6.5, 3]]},
        TRI_CW,
    )
    sh = shapes(*obstacles)
    rng = np.random.default_rng(11)
    A = rng.uniform(-1, 11, size=(150, 2))
    B = A + rng.normal(scale=3.0, size=(150, 2))
    exact = segment_clearance(sh, A, B)
    pen = penetration_length(sh, A, B)
    N = 2000
    t = np.linspace(0.0, 1.0, N + 1)
    for s in range(len(A)):
        pts = A[s] + t[:, None] * (B[s] - A[s])
        sd = signed_distance(sh, pts)  # (N+1, M)
        seg = float(np.linalg.norm(B[s] - A[s]))
        gap = seg / N
        sampled = sd.min(axis=0)
        assert np.all(sampled >= exact[s] - 1e-9)
        assert np.all(sampled <= exact[s] + gap / 2 + 1e-9)
        inside_fraction = (sd < 0).mean(axis=0)
        np.testing.assert_allclose(pen[s], inside_fraction * seg, atol=2 * gap + 1e-9)


@pytest.mark.parametrize("need", [0.0, 0.3, 1.5])
def test_segments_clear_answers_as_segment_clearance(need):
    """The roadmap's cheap yes/no test gives segment_clearance's answer, segment by segment: segments that
    cross, graze, lie inside or pass near every kind of obstacle, and zero-length ones."""
    sh = shapes(
        CIRCLE,
        {"type": "rectangle", "center": [3.0, 6.0], "size": [2.5, 0.6], "angle": 30},
        {"type": "polygon", "vertices": [[6, 1], [9, 1.5], [8.5, 3.5], [6.5, 3]]},
        TRI_CW,
    )
    rng = np.random.default_rng(5)
    A = rng.uniform(-1, 11, size=(400, 2))
    B = A + rng.normal(scale=2.0, size=(400, 2))
    B[:20] = A[:20]  # points
    expected = segment_clearance(sh, A, B).min(axis=1) > need
    assert 50 < expected.sum() < 350  # both answers are well represented
    np.testing.assert_array_equal(segments_clear(sh, A, B, need), expected)
