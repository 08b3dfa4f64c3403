"""The scenario model: parsing, defaults, immutability, presets and the JSON Schema."""

from __future__ import annotations

import json
import math

import pydantic
import pytest
from conftest import run_fds, scenario

from fds_core.scenario import (
    Circle,
    PlannerSettings,
    Polygon,
    Rectangle,
    Scenario,
    ScenarioError,
    load_scenario,
    parse_scenario_text,
    preset_names,
    revalidate,
)

# The example scenario file of INTERFACE.md, verbatim.
INTERFACE_EXAMPLE = """
{
  "name": "paper-static",
  "bounds": {"xmin": 0, "xmax": 10, "ymin": 0, "ymax": 10},
  "start": [0, 0],
  "goal": [10, 10],
  "obstacles": [
    {"type": "circle", "center": [5, 5], "radius": 2, "velocity": [0, 0]},
    {"type": "rectangle", "center": [3, 7], "size": [2, 1], "angle": 30},
    {"type": "polygon", "vertices": [[6, 1], [8, 1], [7, 2.5]]}
  ],
  "planner": {"nodes": 40, "T": 1.0, "step_mode": "fixed", "step": 0.05, "l0": 1.0, "max_iterations": 2000}
}
"""


def test_interface_example_parses():
    sc = parse_scenario_text(INTERFACE_EXAMPLE)
    assert sc.name == "paper-static"
    assert (sc.bounds.xmin, sc.bounds.xmax, sc.bounds.ymin, sc.bounds.ymax) == (0, 10, 0, 10)
    assert sc.start == (0, 0) and sc.goal == (10, 10)
    c, r, p = sc.obstacles
    assert isinstance(c, Circle) and c.center == (5, 5) and c.radius == 2 and c.velocity == (0, 0)
    assert isinstance(r, Rectangle) and r.size == (2, 1) and r.angle == 30 and r.velocity == (0, 0)
    assert isinstance(p, Polygon) and p.vertices == [(6, 1), (8, 1), (7, 2.5)]
    pl = sc.planner
    assert (pl.nodes, pl.T, pl.step_mode, pl.step, pl.l0, pl.max_iterations) == (40, 1.0, "fixed", 0.05, 1.0, 2000)


def test_bytes_and_text_parse_alike():
    assert parse_scenario_text(INTERFACE_EXAMPLE.encode()) == parse_scenario_text(INTERFACE_EXAMPLE)


def test_round_trip_through_json():
    sc = parse_scenario_text(INTERFACE_EXAMPLE)
    again = parse_scenario_text(sc.model_dump_json())
    assert again == sc


def test_optional_fields_take_their_defaults():
    sc = parse_scenario_text(
        json.dumps(
            {
                "bounds": {"xmin": -1, "xmax": 1, "ymin": -2, "ymax": 2},
                "start": [-1, -2],
                "goal": [1, 2],
            }
        )
    )
    assert sc.name == "untitled" and sc.description == ""
    assert sc.obstacles == []
    assert sc.planner == PlannerSettings()
    sc = parse_scenario_text(
        json.dumps(
            {
                "bounds": {"xmin": 0, "xmax": 10, "ymin": 0, "ymax": 10},
                "start": [0, 0],
                "goal": [10, 10],
                "obstacles": [
                    {"type": "rectangle", "center": [5, 5], "size": [1, 1]},
                    {"type": "polygon", "vertices": [[1, 1], [2, 1], [1, 2]]},
                ],
                "planner": {"nodes": 12},
            }
        )
    )
    rect, poly = sc.obstacles
    assert rect.angle == 0 and rect.velocity == (0, 0) and poly.velocity == (0, 0)
    # a planner object with one field keeps every other field at its default
    assert sc.planner == PlannerSettings().model_copy(update={"nodes": 12})


def test_start_and_goal_on_the_bounds_are_inside():
    sc = scenario([], bounds=(0, 4, 0, 3), start=(4, 0), goal=(0, 3))
    assert sc.bounds.contains(sc.start) and sc.bounds.contains(sc.goal)
    assert sc.bounds.width == 4 and sc.bounds.height == 3 and sc.bounds.size == 4 and sc.bounds.diagonal == 5


def test_resolved_lengths_follow_the_map():
    explicit = PlannerSettings(T=0.3, step=0.02, l0=0.7)
    small = scenario([], bounds=(0, 1, 0, 1)).bounds
    big = scenario([], bounds=(0, 100, 0, 40)).bounds
    r = explicit.resolved(big)
    assert (r.T, r.step, r.l0) == (0.3, 0.02, 0.7)
    auto = PlannerSettings(T=None, step=None, l0=None)
    a, b = auto.resolved(small), auto.resolved(big)
    for name in ("T", "step", "l0"):
        assert getattr(a, name) > 0
        assert getattr(b, name) == pytest.approx(100 * getattr(a, name), rel=1e-12)


def test_paper_map_gets_the_papers_step_lengths():
    """The scenario module promises the paper's own λ = 0.05 and l0 = 1 on a 10 x 10 map."""
    r = PlannerSettings(step=None, l0=None).resolved(scenario([]).bounds)
    assert r.step == pytest.approx(0.05) and r.l0 == pytest.approx(1.0)


def test_scenario_is_frozen():
    sc = parse_scenario_text(INTERFACE_EXAMPLE)
    with pytest.raises(pydantic.ValidationError):
        sc.start = (1.0, 1.0)
    with pytest.raises(pydantic.ValidationError):
        sc.planner.nodes = 3
    with pytest.raises(pydantic.ValidationError):
        sc.obstacles[0].radius = 3.0
    with pytest.raises(pydantic.ValidationError):
        sc.bounds.xmax = 20.0


def test_model_copy_leaves_the_original():
    sc = parse_scenario_text(INTERFACE_EXAMPLE)
    before = sc.model_dump()
    other = sc.model_copy(update={"goal": (9.0, 9.0)})
    assert other.goal == (9.0, 9.0) and sc.goal == (10, 10)
    assert sc.model_dump() == before


def test_revalidate_rejects_an_invalid_copy():
    sc = parse_scenario_text(INTERFACE_EXAMPLE)
    data = sc.model_copy(update={"goal": (11.0, 9.0)}).model_dump()
    with pytest.raises(ScenarioError, match="goal"):
        revalidate(data)


def test_with_planner_validates_and_copies():
    sc = parse_scenario_text(INTERFACE_EXAMPLE)
    other = sc.with_planner(nodes=12, step_mode="variable", T=0.5)
    assert (other.planner.nodes, other.planner.step_mode, other.planner.T) == (12, "variable", 0.5)
    assert other.planner.step == 0.05 and other.planner.l0 == 1.0  # untouched fields kept
    assert (sc.planner.nodes, sc.planner.step_mode, sc.planner.T) == (40, "fixed", 1.0)
    assert other.obstacles == sc.obstacles
    with pytest.raises(ScenarioError) as e:
        sc.with_planner(nodes=1)
    assert "planner.nodes" in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(ScenarioError, match=r"planner\.T"):
        sc.with_planner(T=-1.0)
    with pytest.raises(ScenarioError, match=r"planner\.T"):
        sc.with_planner(T=math.nan)
    with pytest.raises(ScenarioError, match="unknown field"):
        sc.with_planner(temperature=1.0)


def test_paper_settings_are_the_literal_reading():
    p = PlannerSettings.paper(nodes=12, T=0.28)
    assert p.nodes == 12 and p.T == 0.28
    assert p.circle_form == "literal" and p.energy_units == "raw" and p.path_energy == "raw"
    assert p.collision_energy == "sum" and p.collision_weight == 1.0 and p.interior_slope == 0.0
    assert p.order == "sequential" and p.tolerance == 0.0
    assert not p.adaptive_step and not p.symmetry_break


def test_rectangle_corners_counter_clockwise():
    r = Rectangle(center=(1.0, 2.0), size=(2.0, 4.0), angle=90)
    # turned a quarter: width along y, height along x
    want = [(3.0, 1.0), (3.0, 3.0), (-1.0, 3.0), (-1.0, 1.0)]
    for (x, y), (wx, wy) in zip(r.corners(), want, strict=True):
        assert x == pytest.approx(wx, abs=1e-12) and y == pytest.approx(wy, abs=1e-12)


def test_polygon_accepts_either_winding():
    ccw = Polygon(vertices=[(0, 0), (4, 0), (0, 3)])
    cw = Polygon(vertices=[(0, 0), (0, 3), (4, 0)])
    assert ccw.counter_clockwise() == [(0, 0), (4, 0), (0, 3)]

    def shoelace(v):
        return sum(v[i - 1][0] * v[i][1] - v[i][0] * v[i - 1][1] for i in range(len(v)))

    assert shoelace(cw.vertices) < 0 < shoelace(ccw.vertices)
    assert shoelace(cw.counter_clockwise()) == pytest.approx(12.0)  # twice the area of the 3-4-5 triangle
    assert shoelace(ccw.counter_clockwise()) == pytest.approx(12.0)  # twice the area of the 3-4-5 triangle


# -- what every shape does -------------------------------------------------------------------------------

SHAPES = [
    Circle(center=(2.0, 3.0), radius=1.5),
    Rectangle(center=(2.0, 3.0), size=(2.0, 1.0), angle=30),
    Polygon(vertices=[(1.0, 1.0), (4.0, 1.0), (4.0, 3.0), (1.0, 4.0)]),
]


def test_reference_points_by_hand():
    assert SHAPES[0].reference_point() == (2.0, 3.0)
    assert SHAPES[1].reference_point() == (2.0, 3.0)
    assert SHAPES[2].reference_point() == pytest.approx((10 / 4, 9 / 4))  # the vertex mean


@pytest.mark.parametrize("ob", SHAPES, ids=lambda ob: ob.type)
def test_translated_moves_the_outline_and_the_reference_point(ob):
    moved = ob.translated(1.5, -2.0)
    assert type(moved) is type(ob)
    x, y = ob.reference_point()
    assert moved.reference_point() == pytest.approx((x + 1.5, y - 2.0))
    for (ax, ay), (bx, by) in zip(ob.outline(16), moved.outline(16), strict=True):
        assert (bx - ax, by - ay) == pytest.approx((1.5, -2.0))
    assert ob.moved_to(7.0, 8.0).reference_point() == pytest.approx((7.0, 8.0))


@pytest.mark.parametrize("ob", SHAPES, ids=lambda ob: ob.type)
def test_scaled_keeps_the_reference_point_and_scales_the_extent(ob):
    big = ob.scaled(2.0)
    assert big.reference_point() == pytest.approx(ob.reference_point())
    assert big.extent() == pytest.approx(2 * ob.extent())
    with pytest.raises(pydantic.ValidationError):
        ob.scaled(0.0)  # a copy is validated like a file: no shape of size 0


def test_outlines_are_closed_and_convex_polygons_counter_clockwise():
    c = SHAPES[0].outline(8)
    assert len(c) == 9 and c[0] == pytest.approx(c[-1])
    assert [math.hypot(x - 2.0, y - 3.0) for x, y in c] == pytest.approx([1.5] * 9)
    assert SHAPES[0].polygon() is None  # compiled as a circle
    for ob in SHAPES[1:]:
        v = ob.polygon()
        assert v is not None
        area2 = sum(v[i - 1][0] * v[i][1] - v[i][0] * v[i - 1][1] for i in range(len(v)))
        assert area2 > 0
        assert [tuple(p) for p in ob.outline()] == [*v, v[0]]
    assert SHAPES[1].extent() == pytest.approx(math.hypot(1.0, 0.5))  # half the rectangle's diagonal


@pytest.mark.parametrize("ob", SHAPES, ids=lambda ob: ob.type)
def test_each_control_shows_its_value_and_makes_the_copy_it_says(ob):
    from fds_core.scenario import Bounds

    b = Bounds(xmin=0, xmax=10, ymin=0, ymax=10)
    keys = [c.key for c in ob.controls()]
    assert keys[:2] == ["x", "y"] and keys[-2:] == ["vx", "vy"] and len(set(keys)) == len(keys)
    for control in ob.controls():
        lo, hi, step = control.limits(b)
        assert lo < hi and 0 < step < hi - lo and control.hint
        v = min(max(control.value(ob) + 3 * step, lo), hi)
        changed = control.apply(ob, v, b)
        assert type(changed) is type(ob) and control.value(changed) == pytest.approx(v)
    # A position is clamped into the bounds, as a dragged gizmo is.
    x = next(c for c in ob.controls() if c.key == "x")
    assert x.apply(ob, 50.0, b).reference_point()[0] == pytest.approx(10.0)


def test_obstacle_types_list_every_member_of_the_union():
    from fds_core.scenario import OBSTACLE_TYPES

    assert OBSTACLE_TYPES == {"circle": Circle, "rectangle": Rectangle, "polygon": Polygon}
    for kind, cls in OBSTACLE_TYPES.items():
        ob = cls.example(5.0, 5.0, 1.0)
        assert ob.type == kind and ob.reference_point() == pytest.approx((5.0, 5.0), abs=0.5)


# -- presets ---------------------------------------------------------------------------------------------


def test_preset_names_include_the_papers():
    names = preset_names()
    assert "paper-static" in names and "paper-dynamic" in names
    assert names == sorted(names)


@pytest.mark.parametrize("name", preset_names())
def test_every_preset_loads(name):
    sc = load_scenario(name)
    assert isinstance(sc, Scenario) and sc.name == name
    assert sc.bounds.contains(sc.start) and sc.bounds.contains(sc.goal)


def test_paper_static_preset_is_the_papers_scene():
    sc = load_scenario("paper-static")
    b = sc.bounds
    assert (b.xmin, b.xmax, b.ymin, b.ymax) == (0, 10, 0, 10)
    assert sc.start == (0, 0) and sc.goal == (10, 10)
    (c,) = sc.obstacles
    assert isinstance(c, Circle) and c.center == (5, 5) and c.radius == 2


def test_paper_dynamic_preset_is_the_papers_scene():
    sc = load_scenario("paper-dynamic")
    b = sc.bounds
    assert (b.xmin, b.xmax, b.ymin, b.ymax) == (0, 2, 0, 2)
    (c,) = sc.obstacles
    assert isinstance(c, Circle) and c.center == (2, 0) and c.radius == pytest.approx(0.2)
    # it moves along the diagonal from (2, 0) towards (0, 2)
    vx, vy = c.velocity
    assert vx < 0 < vy and vx == pytest.approx(-vy)
    # the paper's T = 0.28 in the energy's unit (a tenth of the map's side), its l̂ = max(G)·0.02
    assert sc.planner.energy_units == "map" and sc.planner.T == pytest.approx(0.28 * b.size / 10)
    assert sc.planner.l0 == pytest.approx(0.02)
    assert sc.planner.step_mode == "variable"


def test_load_scenario_from_a_path(tmp_path):
    f = tmp_path / "mine.json"
    f.write_text(INTERFACE_EXAMPLE)
    assert load_scenario(str(f)) == parse_scenario_text(INTERFACE_EXAMPLE)


def test_load_scenario_unknown_name():
    with pytest.raises(ScenarioError) as e:
        load_scenario("no-such-preset-or-file")
    assert "no-such-preset-or-file" in str(e.value) and "paper-static" in str(e.value)


# -- schema ------------------------------------------------------------------------------------------------


def test_fds_schema_prints_a_json_schema():
    proc = run_fds("schema")
    assert proc.returncode == 0, proc.stderr
    schema = json.loads(proc.stdout)
    assert schema["type"] == "object"
    props = schema["properties"]
    for key in ("name", "bounds", "start", "goal", "obstacles", "planner"):
        assert key in props
    assert set(schema["required"]) >= {"bounds", "start", "goal"}
    assert schema.get("additionalProperties") is False
    defs = schema["$defs"]
    planner = defs["PlannerSettings"]["properties"]
    for key in ("nodes", "T", "step_mode", "step", "l0", "max_iterations"):
        assert key in planner
    assert set(defs) >= {"Bounds", "Circle", "Rectangle", "Polygon", "PlannerSettings"}
    assert defs["Polygon"]["properties"]["vertices"]["minItems"] == 3
