"""The neural collision energy (eqs. 1-5) and the path energy (eq. 7), at hand-computed points.

Every setting the energy depends on is given explicitly; no test relies on a default.
Expected values are written out here with ``math``, never taken from fds_core.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from conftest import scenario, sig

from fds_core.energy import EnergyField
from fds_core.scenario import PlannerSettings

# A 20 x 8 map: its longer side is 20, so a "map" unit is 2 (and "raw" is 1).
BOUNDS = (0.0, 20.0, 0.0, 8.0)
MAP_UNIT = 2.0


def settings(**kw) -> PlannerSettings:
    base = dict(
        T=0.7,
        circle_form="boundary",
        energy_units="map",
        second_layer="scaled",
        interior_slope=0.0,
        collision_weight=1.0,
        path_energy="raw",
        collision_energy="sum",
        endpoints_in_G=False,
        segment_samples=4,
        support=None,
    )
    base.update(kw)
    return PlannerSettings(**base)


def rot_local(p, center, angle_deg):
    """Coordinates of ``p`` in the frame of a shape turned ``angle_deg`` about ``center``."""
    a = math.radians(angle_deg)
    dx, dy = p[0] - center[0], p[1] - center[1]
    return (math.cos(a) * dx + math.sin(a) * dy, -math.sin(a) * dx + math.cos(a) * dy)


def rect_edge_distances(p, center, size, angle_deg=0.0):
    x, y = rot_local(p, center, angle_deg)
    w, h = size[0] / 2, size[1] / 2
    return [w - x, w + x, h - y, h + y]


def polygon_energy(edge_distances, T, tau):
    k = len(edge_distances)
    s = sum(sig(e / T) for e in edge_distances)
    return sig((s - (k - 0.5)) / tau)


def circle_energy(p, center, r, T, form, unit, tau):
    d2 = (p[0] - center[0]) ** 2 + (p[1] - center[1]) ** 2
    d = math.sqrt(d2)
    if form == "boundary":
        u = sig((r - d) / T)
    elif form == "literal":
        u = r / unit - d2 / unit**2
    else:
        u = (r * r - d2) / unit**2
    return sig((u - 0.5) / tau)


CIRCLE = {"type": "circle", "center": [6.0, 4.0], "radius": 2.5}
CIRCLE_POINTS = [(6.0, 4.0), (7.0, 4.0), (8.5, 4.0), (6.0, 1.5), (9.0, 8.0), (1.0, 1.0), (7.2, 5.1), (19.0, 0.5)]


@pytest.mark.parametrize("form", ["boundary", "literal", "squared"])
@pytest.mark.parametrize("units", ["raw", "map"])
@pytest.mark.parametrize("layer", ["scaled", "unit"])
@pytest.mark.parametrize("T", [0.3, 1.7])
def test_circle_energy_every_reading(form, units, layer, T):
    sc = scenario([CIRCLE], bounds=BOUNDS)
    field = EnergyField(sc, settings(T=T, circle_form=form, energy_units=units, second_layer=layer))
    unit = MAP_UNIT if units == "map" else 1.0
    tau = T / unit if layer == "scaled" else 1.0
    got = field.obstacle_energy(np.array(CIRCLE_POINTS))
    assert got.shape == (len(CIRCLE_POINTS), 1)
    want = [circle_energy(p, (6.0, 4.0), 2.5, T, form, unit, tau) for p in CIRCLE_POINTS]
    np.testing.assert_allclose(got[:, 0], want, rtol=1e-12, atol=1e-300)


def test_circle_boundary_reading_is_one_half_on_the_circle():
    sc = scenario([CIRCLE], bounds=BOUNDS)
    for units in ("raw", "map"):
        field = EnergyField(sc, settings(T=0.4, circle_form="boundary", energy_units=units))
        on = [(6.0 + 2.5 * math.cos(a), 4.0 + 2.5 * math.sin(a)) for a in np.linspace(0, 2 * math.pi, 13)]
        np.testing.assert_allclose(field.obstacle_energy(np.array(on))[:, 0], 0.5, atol=1e-12)
        inside = field.obstacle_energy(np.array([[6.0, 4.0]]))[0, 0]
        outside = field.obstacle_energy(np.array([[6.0, 7.0]]))[0, 0]
        assert inside > 0.5 > outside


def test_literal_circle_half_contour_lies_at_sqrt_one_and_a_half():
    """The paper's own circle, r = 2, raw units: u = 2 - d², so o = 0.5 where d² = 1.5 (d ≈ 1.22)."""
    sc = scenario([{"type": "circle", "center": [5, 5], "radius": 2}])
    for T in (0.28, 1.0, 3.0):
        field = EnergyField(sc, settings(T=T, circle_form="literal", energy_units="raw"))
        d = math.sqrt(1.5)
        assert abs(d - 1.2247) < 1e-4
        ring = np.array([(5 + d * math.cos(a), 5 + d * math.sin(a)) for a in np.linspace(0, 2 * math.pi, 9)])
        np.testing.assert_allclose(field.obstacle_energy(ring)[:, 0], 0.5, atol=1e-12)
        o_in, o_out, o_edge = field.obstacle_energy(np.array([[5 + 1.20, 5], [5 + 1.25, 5], [7, 5]]))[:, 0]
        assert o_in > 0.5 > o_out
        # well inside the obstacle's own boundary (d = 2) the energy is already low
        assert o_edge == pytest.approx(sig((2 - 4 - 0.5) / T), rel=1e-12)
        assert o_edge < 0.5


def test_axis_aligned_rectangle_four_edge_neurons():
    rect = {"type": "rectangle", "center": [12.0, 4.0], "size": [4.0, 2.0]}
    sc = scenario([rect], bounds=BOUNDS)
    pts = [(12.0, 4.0), (11.0, 3.5), (10.0, 4.0), (14.5, 4.0), (15.0, 6.0), (12.0, 5.0), (3.0, 7.0), (13.9, 3.1)]
    for units, layer, T in [("raw", "scaled", 0.5), ("map", "scaled", 0.5), ("map", "unit", 1.3), ("raw", "unit", 0.2)]:
        field = EnergyField(sc, settings(T=T, energy_units=units, second_layer=layer))
        unit = MAP_UNIT if units == "map" else 1.0
        tau = T / unit if layer == "scaled" else 1.0
        got = field.obstacle_energy(np.array(pts))[:, 0]
        want = []
        for x, y in pts:
            # x in [10, 14], y in [3, 5]: signed distances to the four edge lines, positive inside
            e = [x - 10.0, 14.0 - x, y - 3.0, 5.0 - y]
            want.append(sig((sum(sig(v / T) for v in e) - 3.5) / tau))
        np.testing.assert_allclose(got, want, rtol=1e-12)


def test_rotated_rectangle_30_degrees():
    c, size, angle = (8.0, 4.0), (3.0, 1.0), 30.0
    rect = {"type": "rectangle", "center": list(c), "size": list(size), "angle": angle}
    sc = scenario([rect], bounds=BOUNDS)
    T = 0.35
    field = EnergyField(sc, settings(T=T, energy_units="raw", second_layer="scaled"))
    ca, sa = math.cos(math.radians(30)), math.sin(math.radians(30))
    # the end of the long axis, the end of the short axis, centre, and points off the corners
    pts = [
        (8.0 + 1.5 * ca, 4.0 + 1.5 * sa),
        (8.0 - 0.5 * sa, 4.0 + 0.5 * ca),
        c,
        (9.5, 4.0),
        (8.0, 5.0),
        (6.0, 2.0),
        (8.0 + 2.5 * ca, 4.0 + 2.5 * sa),
    ]
    got = field.obstacle_energy(np.array(pts))[:, 0]
    want = [polygon_energy(rect_edge_distances(p, c, size, angle), T, T) for p in pts]
    np.testing.assert_allclose(got, want, rtol=1e-12)
    # the end of the long axis is on an edge: that neuron is 0.5, the others about 1
    e = rect_edge_distances(pts[0], c, size, angle)
    assert min(abs(v) for v in e) < 1e-12
    # the point (9.5, 4) lies outside the turned rectangle though inside its unturned one
    _x, y = rot_local((9.5, 4.0), c, angle)
    assert abs(y) > 0.5 and got[3] < 0.5


def test_clockwise_triangle():
    # (2,1) -> (2,4) -> (6,1) is clockwise; inside: x >= 2, y >= 1, 3(x-2) + 4(y-1) <= 12
    tri = {"type": "polygon", "vertices": [[2, 1], [2, 4], [6, 1]]}
    sc = scenario([tri], bounds=BOUNDS)
    T = 0.6
    pts = [(3.0, 2.0), (2.0, 2.0), (4.0, 2.5), (1.0, 0.0), (7.0, 4.0), (2.5, 1.2), (10.0, 6.0)]
    for units in ("raw", "map"):
        field = EnergyField(sc, settings(T=T, energy_units=units, second_layer="scaled"))
        tau = T / (MAP_UNIT if units == "map" else 1.0)
        got = field.obstacle_energy(np.array(pts))[:, 0]
        want = []
        for x, y in pts:
            e = [x - 2.0, y - 1.0, (12.0 - 3.0 * (x - 2.0) - 4.0 * (y - 1.0)) / 5.0]
            want.append(sig((sum(sig(v / T) for v in e) - 2.5) / tau))
        np.testing.assert_allclose(got, want, rtol=1e-12)


def test_mixed_edge_counts_and_scenario_order():
    """A triangle, a circle, a hexagon and a rectangle together: each keeps its own σ_o = k - 0.5."""
    tri = {"type": "polygon", "vertices": [[2, 1], [2, 4], [6, 1]]}
    apothem, hc = 1.0, (15.0, 4.0)
    R = apothem / math.cos(math.pi / 6)
    hexagon = {
        "type": "polygon",
        "vertices": [
            [hc[0] + R * math.cos(math.radians(30 + 60 * k)), hc[1] + R * math.sin(math.radians(30 + 60 * k))]
            for k in range(6)
        ],
    }
    rect = {"type": "rectangle", "center": [10.0, 6.0], "size": [2.0, 1.0], "angle": 30}
    circ = {"type": "circle", "center": [9.0, 2.0], "radius": 1.0}
    sc = scenario([tri, circ, hexagon, rect], bounds=BOUNDS)
    T = 0.5
    field = EnergyField(sc, settings(T=T, energy_units="raw", circle_form="squared", second_layer="unit"))
    pts = [(3.0, 2.0), (9.2, 2.3), (15.2, 3.9), (10.0, 6.0), (12.0, 4.0), (15.0, 5.0), (0.5, 7.5)]
    got = field.obstacle_energy(np.array(pts))
    assert got.shape == (len(pts), 4)
    for i, (x, y) in enumerate(pts):
        e_tri = [x - 2.0, y - 1.0, (12.0 - 3.0 * (x - 2.0) - 4.0 * (y - 1.0)) / 5.0]
        e_hex = [
            apothem - ((x - hc[0]) * math.cos(math.radians(60 * k)) + (y - hc[1]) * math.sin(math.radians(60 * k)))
            for k in range(6)
        ]
        e_rect = rect_edge_distances((x, y), (10.0, 6.0), (2.0, 1.0), 30.0)
        want = [
            polygon_energy(e_tri, T, 1.0),
            sig((1.0 - ((x - 9) ** 2 + (y - 2) ** 2)) - 0.5),
            polygon_energy(e_hex, T, 1.0),
            polygon_energy(e_rect, T, 1.0),
        ]
        np.testing.assert_allclose(got[i], want, rtol=1e-11)
    # eq. (5): a point's energy is the sum over obstacles
    np.testing.assert_allclose(field.node_energy(np.array(pts)), got.sum(axis=1), rtol=1e-14)


def test_node_energy_sums_obstacles_by_hand():
    circ = {"type": "circle", "center": [5.0, 5.0], "radius": 2.0}
    rect = {"type": "rectangle", "center": [8.0, 2.0], "size": [2.0, 2.0]}
    sc = scenario([circ, rect])
    T = 1.0
    field = EnergyField(sc, settings(T=T, energy_units="raw", circle_form="boundary"))
    p = (6.0, 3.0)  # distance sqrt(5) from the circle's centre; 1 left of the square's left edge x = 7
    d = math.sqrt(5.0)
    o_c = sig((sig((2.0 - d) / T) - 0.5) / T)
    # edges of the square [7, 9] x [1, 3] at (6, 3): x-7 = -1, 9-x = 3, y-1 = 2, 3-y = 0
    o_r = sig((sig(-1.0) + sig(3.0) + sig(2.0) + sig(0.0) - 3.5) / T)
    assert field.node_energy(np.array([p]))[0] == pytest.approx(o_c + o_r, rel=1e-13)


def test_no_obstacles_no_collision_energy():
    sc = scenario([])
    field = EnergyField(sc, settings(collision_energy="line"))
    path = np.array([[0, 0], [3, 4], [10, 10]], dtype=float)
    e = field.energies(path)
    assert e.collision == 0.0
    assert e.path == pytest.approx(25 + 49 + 36)
    assert e.total == pytest.approx(110)


# -- path energy, eq. (7) ---------------------------------------------------------------------------------

PATH = np.array([[0.0, 0.0], [1.0, 2.0], [3.0, 3.0], [20.0, 8.0]])
SUM_SQ = (1 + 4) + (4 + 1) + (17**2 + 5**2)  # 324


def test_path_energy_raw_is_sum_of_squared_segments():
    sc = scenario([CIRCLE], bounds=BOUNDS)
    field = EnergyField(sc, settings(path_energy="raw"))
    assert field.energies(PATH).path == pytest.approx(324.0, rel=1e-14)
    assert SUM_SQ == 324


def test_path_energy_normalized():
    sc = scenario([CIRCLE], bounds=BOUNDS)
    field = EnergyField(sc, settings(path_energy="normalized"))
    diag2 = 20.0**2 + 8.0**2
    assert field.energies(PATH).path == pytest.approx(3 * 324.0 / diag2, rel=1e-14)


def test_normalized_path_energy_of_the_diagonal_is_one():
    sc = scenario([], bounds=(0, 10, 0, 10))
    field = EnergyField(sc, settings(path_energy="normalized"))
    for n in (2, 5, 40):
        t = np.linspace(0, 1, n)[:, None]
        assert field.energies(t * np.array([10.0, 10.0])).path == pytest.approx(1.0, rel=1e-12)


# -- collision energy of a path and the total -----------------------------------------------------------

TWO = [
    {"type": "circle", "center": [5.0, 4.0], "radius": 2.0},
    {"type": "rectangle", "center": [12.0, 4.0], "size": [2.0, 4.0]},
]
PATH2 = np.array([[0.0, 0.0], [4.0, 3.5], [8.0, 4.5], [12.5, 3.0], [20.0, 8.0]])


def g_by_hand(p, T, tau, unit=1.0):
    x, y = p
    o_c = circle_energy(p, (5.0, 4.0), 2.0, T, "boundary", unit, tau)
    o_r = polygon_energy([x - 11.0, 13.0 - x, y - 2.0, 6.0 - y], T, tau)
    return o_c + o_r


@pytest.mark.parametrize("endpoints", [False, True])
def test_collision_energy_sum_and_mean(endpoints):
    sc = scenario(TWO, bounds=BOUNDS)
    T, w = 0.8, 3.0
    counted = PATH2 if endpoints else PATH2[1:-1]
    g = [g_by_hand(p, T, T) for p in counted]
    for mode, C in [("sum", sum(g)), ("mean", sum(g) / len(g))]:
        field = EnergyField(
            sc, settings(T=T, energy_units="raw", collision_energy=mode, endpoints_in_G=endpoints, collision_weight=w)
        )
        e = field.energies(PATH2)
        assert e.collision == pytest.approx(C, rel=1e-12)
        assert e.path == pytest.approx(float((np.diff(PATH2, axis=0) ** 2).sum()), rel=1e-14)
        assert e.total == pytest.approx(e.path + w * C, rel=1e-12)
        assert field.max_G(PATH2) == pytest.approx(max(g), rel=1e-12)


@pytest.mark.parametrize("m", [1, 3, 8])
def test_collision_energy_line_is_mean_over_segment_samples(m):
    sc = scenario(TWO, bounds=BOUNDS)
    T = 0.8
    field = EnergyField(sc, settings(T=T, energy_units="map", collision_energy="line", segment_samples=m))
    tau = T / MAP_UNIT
    n_seg = len(PATH2) - 1
    C = 0.0
    for a, b in itertools.pairwise(PATH2):
        ts = [(k + 0.5) / m for k in range(m)]
        C += sum(g_by_hand(a + t * (b - a), T, tau, MAP_UNIT) for t in ts) / m
    C /= n_seg
    assert field.energies(PATH2).collision == pytest.approx(C, rel=1e-12)


@pytest.mark.parametrize("mode", ["line", "mean", "sum"])
@pytest.mark.parametrize("slope", [0.0, 1.5])
@pytest.mark.parametrize("path_mode", ["raw", "normalized"])
def test_local_energy_difference_equals_total_difference(mode, slope, path_mode):
    sc = scenario(TWO, bounds=BOUNDS)
    field = EnergyField(
        sc,
        settings(
            T=0.5,
            collision_energy=mode,
            interior_slope=slope,
            path_energy=path_mode,
            collision_weight=2.5,
            segment_samples=5,
        ),
    )
    rng = np.random.default_rng(7)
    path = np.array(PATH2)
    n = len(path)
    base_total = field.total(path)
    for _ in range(40):
        i = int(rng.integers(1, n - 1))
        q = path[i] + rng.normal(scale=1.5, size=2)
        moved = path.copy()
        moved[i] = q
        d_total = field.total(moved) - base_total
        d_local = field.local_energy(q, path[i - 1], path[i + 1], n) - field.local_energy(
            path[i], path[i - 1], path[i + 1], n
        )
        assert float(d_local) == pytest.approx(d_total, rel=1e-9, abs=1e-12)


def test_local_energy_broadcasts_over_candidates():
    sc = scenario(TWO, bounds=BOUNDS)
    field = EnergyField(sc, settings(T=0.5, collision_energy="line", segment_samples=3))
    prev, nxt = PATH2[1], PATH2[3]
    q = PATH2[2] + 0.3 * np.array([[0, 0], [1, 0], [0, 1], [-1, 0], [0, -1]], dtype=float)
    batch = field.local_energy(q, prev, nxt, len(PATH2))
    assert batch.shape == (5,)
    one_by_one = [float(field.local_energy(qq, prev, nxt, len(PATH2))) for qq in q]
    np.testing.assert_allclose(batch, one_by_one, rtol=1e-13)


def test_larger_T_is_smoother():
    """§2.1: the larger T, the smoother the energy: the jump across the boundary shrinks."""
    sc = scenario([{"type": "rectangle", "center": [10, 4], "size": [4, 4]}], bounds=BOUNDS)
    jumps = []
    for T in (0.1, 0.5, 2.0):
        f = EnergyField(sc, settings(T=T, energy_units="raw"))
        o_in, o_out = f.obstacle_energy(np.array([[11.8, 4.0], [12.2, 4.0]]))[:, 0]
        jumps.append(o_in - o_out)
    assert jumps[0] > jumps[1] > jumps[2] > 0
