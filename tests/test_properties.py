"""Properties, by hypothesis: the energy's range, and the planner's invariance under translation and mirroring."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import scenario
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from fds_core.energy import EnergyField
from fds_core.geometry import compile_shapes, penetration_length, signed_distance
from fds_core.scenario import PlannerSettings, Scenario
from fds_core.search import plan, straight_path

# -- obstacles -------------------------------------------------------------------------------------------

coord = st.floats(0.0, 10.0, allow_nan=False)


@st.composite
def circles(draw, grid: float | None = None):
    if grid:
        c = [draw(st.integers(int(1 / grid), int(9 / grid))) * grid for _ in range(2)]
        r = draw(st.integers(int(0.3 / grid), int(2.0 / grid))) * grid
    else:
        c = [draw(coord), draw(coord)]
        r = draw(st.floats(0.05, 3.0))
    return {"type": "circle", "center": c, "radius": r}


@st.composite
def rectangles(draw, grid: float | None = None):
    if grid:
        c = [draw(st.integers(int(1 / grid), int(9 / grid))) * grid for _ in range(2)]
        size = [draw(st.integers(int(0.25 / grid), int(3.0 / grid))) * grid for _ in range(2)]
        angle = float(draw(st.integers(-179, 180)))
    else:
        c = [draw(coord), draw(coord)]
        size = [draw(st.floats(0.05, 4.0)), draw(st.floats(0.05, 4.0))]
        angle = draw(st.floats(-360.0, 360.0))
    return {"type": "rectangle", "center": c, "size": size, "angle": angle}


@st.composite
def polygons(draw, grid: float | None = None):
    """A convex polygon: points on an ellipse, turned, in either winding."""
    k = draw(st.integers(3, 8))
    gaps = draw(st.lists(st.floats(0.3, 1.0), min_size=k, max_size=k))
    total = sum(gaps)
    angles = np.cumsum([0.0, *gaps[:-1]]) / total * 2 * math.pi
    ax, ay = draw(st.floats(0.3, 2.5)), draw(st.floats(0.3, 2.5))
    turn = draw(st.floats(0.0, 2 * math.pi))
    cx, cy = draw(st.floats(1.0, 9.0)), draw(st.floats(1.0, 9.0))
    ct, swing = math.cos(turn), math.sin(turn)
    pts = []
    for a in angles:
        x, y = ax * math.cos(a), ay * math.sin(a)
        px, py = cx + ct * x - swing * y, cy + swing * x + ct * y
        if grid:
            px, py = round(px / grid) * grid, round(py / grid) * grid
        pts.append([px, py])
    if draw(st.booleans()):
        pts.reverse()
    return {"type": "polygon", "vertices": pts}


def valid_polygon(ob) -> bool:
    try:
        scenario([ob], bounds=(-20, 30, -20, 30))
    except ValidationError:
        return False
    return True


def obstacles(grid: float | None = None):
    return st.one_of(circles(grid), rectangles(grid), polygons(grid).filter(valid_polygon))


# -- 1. each obstacle's energy lies strictly in (0, 1) -------------------------------------------------


@given(
    obs=st.lists(obstacles(), min_size=1, max_size=4),
    T=st.floats(0.05, 5.0),
    units=st.sampled_from(["map", "raw"]),
    layer=st.sampled_from(["scaled", "unit"]),
    pts=st.lists(st.tuples(st.floats(-5.0, 15.0), st.floats(-5.0, 15.0)), min_size=1, max_size=30),
)
def test_obstacle_energy_lies_strictly_between_zero_and_one(obs, T, units, layer, pts):
    sc = scenario(obs)
    field = EnergyField(
        sc,
        PlannerSettings(
            T=T, circle_form="boundary", energy_units=units, second_layer=layer, interior_slope=0.0, support=None
        ),
    )
    o = field.obstacle_energy(np.array(pts))
    assert o.shape == (len(pts), len(obs))
    assert np.all(o > 0.0) and np.all(o < 1.0)
    # the paper's g (eq. 5) is their sum, so less than the number of obstacles
    g = field.node_energy(np.array(pts))
    assert np.all(g > 0) and np.all(g < len(obs))
    # on the 10 x 10 map a map unit is 1, so with the scaled layer tau = T and o = 0.5 + ... bounded by sigmoid(0.5/tau)
    tau = T if layer == "scaled" else 1.0
    assert np.all(o <= 1.0 / (1.0 + math.exp(-0.5 / tau)) + 1e-15)


@given(
    obs=st.lists(obstacles(), min_size=1, max_size=4),
    T=st.floats(0.05, 5.0),
    support=st.floats(0.5, 6.0),
    pts=st.lists(st.tuples(st.floats(-5.0, 15.0), st.floats(-5.0, 15.0)), min_size=1, max_size=30),
)
def test_supported_energy_is_zero_beyond_its_support_and_at_most_one(obs, T, support, pts):
    """The default field: each obstacle's energy in [0, 1], 0.5 on its boundary's flat parts, exactly 0
    farther than ``support·T`` outside it (measured by exact geometry), however far.  (Below 1 in exact
    arithmetic; 48 T deep inside a circle the sigmoid rounds to 1.0, as hypothesis found.)"""
    sc = scenario(obs)
    field = EnergyField(sc, PlannerSettings(T=T, interior_slope=0.0, support=support))
    P = np.array(pts)
    o = field.obstacle_energy(P)
    assert np.all(o >= 0.0) and np.all(o <= 1.0)
    far = signed_distance(compile_shapes(sc.obstacles), P) > support * field.T * (1 + 1e-9)
    assert np.all(o[far] == 0.0)


@given(obs=st.lists(obstacles(), min_size=1, max_size=3), T=st.floats(0.05, 2.0))
def test_energy_above_one_half_deep_inside_and_below_it_outside(obs, T):
    """Deep inside (beyond several T) an obstacle's energy is above 0.5; far outside, below."""
    sc = scenario(obs)
    field = EnergyField(sc, PlannerSettings(T=T, circle_form="boundary", energy_units="raw", interior_slope=0.0))
    rng = np.random.default_rng(0)
    pts = rng.uniform(-5, 15, size=(300, 2))
    sd = signed_distance(field.shapes, pts)
    o = field.obstacle_energy(pts)
    deep = sd < -6 * T
    far = sd > 6 * T
    assert np.all(o[deep] > 0.5)
    assert np.all(o[far] < 0.5)


# -- 2. invariance of the planned path ----------------------------------------------------------------

GRID = 1.0 / 16.0
FINE = 1.0 / 64.0


def snap(x: float, grid: float = GRID) -> float:
    return round(x / grid) * grid


@st.composite
def blocking_obstacle(draw, start, goal):
    """An obstacle across the straight path, a little off-centre, clear of start and goal."""
    s = draw(st.floats(0.35, 0.65))
    d = np.subtract(goal, start)
    length = float(np.linalg.norm(d))
    normal = np.array([-d[1], d[0]]) / length
    P = np.asarray(start) + s * d
    room = min(s, 1 - s) * length - 0.75  # what is left before start or goal, less a margin
    kind = draw(st.sampled_from(["circle", "rectangle", "polygon"]))
    if kind == "circle":
        r = snap(draw(st.floats(0.3, min(room, 2.5))))
        c = P + draw(st.floats(-0.6, 0.6)) * r * normal
        return {"type": "circle", "center": [snap(c[0]), snap(c[1])], "radius": r}
    if kind == "rectangle":
        w, h = (snap(draw(st.floats(0.25, min(room, 3.5)))) for _ in range(2))
        c = P + draw(st.floats(-0.3, 0.3)) * min(w, h) * normal
        angle = float(draw(st.integers(-179, 180)))
        return {"type": "rectangle", "center": [snap(c[0]), snap(c[1])], "size": [w, h], "angle": angle}
    k = draw(st.integers(3, 8))
    angles = np.sort(np.array(draw(st.lists(st.floats(0, 2 * math.pi), min_size=k, max_size=k, unique=True))))
    assume(np.min(np.diff(np.concatenate([angles, [angles[0] + 2 * math.pi]]))) > 0.3)
    ax, ay = draw(st.floats(0.4, min(room, 2.5))), draw(st.floats(0.4, min(room, 2.5)))
    turn = draw(st.floats(0.0, 2 * math.pi))
    c = P + draw(st.floats(-0.2, 0.2)) * min(ax, ay) * normal
    ct, sn = math.cos(turn), math.sin(turn)
    pts = [
        [
            snap(c[0] + ct * ax * math.cos(a) - sn * ay * math.sin(a), FINE),
            snap(c[1] + sn * ax * math.cos(a) + ct * ay * math.sin(a), FINE),
        ]
        for a in angles
    ]
    if draw(st.booleans()):
        pts.reverse()
    ob = {"type": "polygon", "vertices": pts}
    assume(valid_polygon(ob))
    return ob


@st.composite
def planning_scenes(draw):
    """A generic 10 x 10 scene on a dyadic grid whose straight path runs into an obstacle."""
    q = st.integers(0, 10).map(lambda i: i * 0.25)
    start = [0.5 + draw(q), 0.5 + draw(st.integers(0, 36)) * 0.25]  # x in [0.5, 3]
    goal = [7.0 + draw(q), 0.5 + draw(st.integers(0, 36)) * 0.25]  # x in [7, 9.5]
    if draw(st.booleans()):  # run mostly up or down instead of across
        start, goal = start[::-1], goal[::-1]
    if draw(st.booleans()):
        start, goal = goal, start
    obs = [draw(blocking_obstacle(start, goal))]
    for ob in draw(st.lists(obstacles(GRID), max_size=2)):
        sh = compile_shapes(scenario([ob], bounds=(-20, 30, -20, 30)).obstacles)
        if signed_distance(sh, np.array([start, goal])).min() > 0.5:
            obs.append(ob)
    if draw(st.booleans()):
        obs.reverse()
    sc = scenario(obs, start=tuple(start), goal=tuple(goal))
    sh = compile_shapes(sc.obstacles)
    assume(signed_distance(sh, np.array([start, goal])).min() > 0.5)
    assume(penetration_length(sh, np.array([start]), np.array([goal])).max() > 0.2)
    return sc


PLAN_UPDATE = {"nodes": 12, "max_iterations": 300}


def plan_scene(sc: Scenario):
    return plan(sc, sc.planner.model_copy(update=PLAN_UPDATE))


def transform_scene(sc: Scenario, fx, mirror_x: bool = False, mirror_y: bool = False) -> Scenario:
    """Apply a point map ``fx`` to every coordinate of the scene; mirror rectangles' angles and bounds too."""
    data = sc.model_dump()
    b = sc.bounds
    (x0, y0), (x1, y1) = fx((b.xmin, b.ymin)), fx((b.xmax, b.ymax))
    data["bounds"] = {"xmin": min(x0, x1), "xmax": max(x0, x1), "ymin": min(y0, y1), "ymax": max(y0, y1)}
    data["start"], data["goal"] = fx(sc.start), fx(sc.goal)
    for ob in data["obstacles"]:
        if "center" in ob:
            ob["center"] = fx(ob["center"])
        if "vertices" in ob:
            ob["vertices"] = [fx(v) for v in ob["vertices"]]
        if "angle" in ob and (mirror_x != mirror_y):
            ob["angle"] = -ob["angle"]
    return Scenario.model_validate(data)


@given(sc=planning_scenes(), i=st.integers(-40, 40), j=st.integers(-40, 40))
def test_translating_the_scene_translates_the_path(sc, i, j):
    t = np.array([0.25 * i, 0.25 * j])
    moved = transform_scene(sc, lambda p: (p[0] + t[0], p[1] + t[1]))
    a, b = plan_scene(sc), plan_scene(moved)
    if _seeded(a) or _seeded(b):
        # The roadmap's grid search breaks ties between equally short ways by rounding, which a translation
        # changes: both plans are then collision-free and about as good, not translates of each other.
        assert a.collision_free == b.collision_free
        assert b.final_energy == pytest.approx(a.final_energy, rel=0.1)
        return
    assert a.iterations == b.iterations and a.stop_reason == b.stop_reason
    np.testing.assert_allclose(b.path, a.path + t, atol=1e-6)


#: How far the tie test bends the straight path (a fraction of start-goal), as the planner's symmetry break does.
BEND = 0.05


def _bend_tie(sc: Scenario) -> bool:
    """Whether the initial path's two bends are tied in energy: the tie goes left, which no mirror keeps."""
    field = EnergyField(sc, sc.planner.model_copy(update=PLAN_UPDATE))
    path = straight_path(np.array(sc.start), np.array(sc.goal), PLAN_UPDATE["nodes"])
    d = path[-1] - path[0]
    left = np.array([-d[1], d[0]]) / np.linalg.norm(d)
    bump = BEND * np.linalg.norm(d) * np.sin(np.pi * np.linspace(0, 1, len(path)))[:, None] * left
    b = sc.bounds
    e = []
    for side in (1.0, -1.0):
        p = path + side * bump
        p[1:-1, 0] = np.clip(p[1:-1, 0], b.xmin, b.xmax)
        p[1:-1, 1] = np.clip(p[1:-1, 1], b.ymin, b.ymax)
        e.append(field.total(p))
    return abs(e[0] - e[1]) <= 1e-9 * max(1.0, abs(e[0]))


# Found by hypothesis: the direct pass collides with the thin wall, and the left and right rescue bends
# both end collision-free but on different paths; the planner keeps the first (left of start→goal).
MIRROR_RESCUE_CASE = scenario(
    [{"type": "rectangle", "center": [4.125, 0.625], "size": [2.0, 0.25], "angle": -24.0}],
    start=(0.5, 0.5),
    goal=(7.0, 0.75),
)


# Found by hypothesis: both runs converge, not seeded, but rounding sends them 0.02 apart (energy 2e-5 apart).
MIRROR_ROUNDING_CASE = scenario(
    [{"type": "circle", "center": [4.4375, 3.0625], "radius": 2.0}], start=(7.0, 7.0), goal=(0.5, 0.5)
)


def check_mirror(sc: Scenario, axes: str, update: dict) -> None:
    b = sc.bounds
    mx, my = "x" in axes, "y" in axes

    def fx(p):
        return (b.xmin + b.xmax - p[0] if mx else p[0], b.ymin + b.ymax - p[1] if my else p[1])

    mirrored = transform_scene(sc, fx, mirror_x=mx, mirror_y=my)
    a = plan(sc, sc.planner.model_copy(update=update))
    m = plan(mirrored, mirrored.planner.model_copy(update=update))
    # A run cut short by max_iterations need not mirror: its budget is shared by passes taken in a fixed
    # order (the rescue tries the bend to the left of start→goal first, which the mirror turns right).
    assume(a.stop_reason == m.stop_reason == "converged")
    if _seeded(a) or _seeded(m):
        # The roadmap's grid search breaks ties between equally short ways in a fixed order, which a mirror
        # does not keep: both plans are collision-free and about as good, not mirror images.
        assert a.collision_free and m.collision_free
        assert m.final_energy == pytest.approx(a.final_energy, rel=0.1)
        return
    want = np.array([fx(p) for p in a.path])
    if np.allclose(m.path, want, atol=1e-6, rtol=0):
        assert m.final_energy == pytest.approx(a.final_energy, rel=1e-9)
        return
    # A mirror is exact in the scene but not in every rounding of the iteration (10 - x is not always
    # representable), and a tie decided by the last bit can send the two runs on different, equally good
    # trajectories (MIRROR_ROUNDING_CASE: 21 and 23 iterations).  A converged run is fixed only up to the
    # stopping rule's tolerance, so that is what must hold: the same energy to within it, the same route.
    tol = sc.planner.tolerance
    assert m.final_energy == pytest.approx(a.final_energy, rel=tol)
    assert np.abs(m.path - want).max() <= 0.01 * sc.bounds.diagonal


def _seeded(r) -> bool:
    """Whether the global stage's seed entered the run (its jump is the one record after the first with step 0)."""
    return any(h.step == 0.0 for h in r.history[1:])


@example(sc=MIRROR_RESCUE_CASE, axes="x")
@example(sc=MIRROR_ROUNDING_CASE, axes="x")
@given(sc=planning_scenes(), axes=st.sampled_from(["x", "y", "xy"]))
def test_mirroring_the_scene_mirrors_the_path(sc, axes):
    assume(not _bend_tie(sc))
    check_mirror(sc, axes, PLAN_UPDATE)


@example(sc=MIRROR_RESCUE_CASE, axes="x")
@given(sc=planning_scenes(), axes=st.sampled_from(["x", "y", "xy"]))
def test_mirroring_without_the_rescue_passes_mirrors_the_path(sc, axes):
    """The same with ``multilevel`` and ``global_stage`` off: only the direct pass, which has no preferred side."""
    assume(not _bend_tie(sc))
    check_mirror(sc, axes, {**PLAN_UPDATE, "multilevel": False, "global_stage": False})


# -- 3. the reference and the default planner agree on invariance too (literal reading) ------------------


@settings(max_examples=max(10, settings.default.max_examples // 2))
@given(sc=planning_scenes(), i=st.integers(-20, 20), j=st.integers(-20, 20))
def test_literal_reading_translates(sc, i, j):
    t = np.array([0.25 * i, 0.25 * j])
    moved = transform_scene(sc, lambda p: (p[0] + t[0], p[1] + t[1]))
    s = PlannerSettings.paper(nodes=10, T=0.5, step_mode="fixed", step=0.25, max_iterations=60)
    a = plan(sc, s).path
    b = plan(moved, s).path
    np.testing.assert_allclose(b, a + t, atol=1e-6)
