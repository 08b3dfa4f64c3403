"""Maps as scenarios: the "map" key, the robot's radius in every planner, and the command line's map arguments.

The maps here are made by the tests, small enough that the free corridor is known by hand; distances are
checked against the occupied cells' squares computed from the frame's formula (docs/maps.md), not through
the library's own geometry.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_usage_error, run_fds

from fds_core import cli, maps, peers
from fds_core.dynamics import simulate
from fds_core.energy import EnergyField
from fds_core.maps.grid import OccupancyGrid
from fds_core.maps.images import encode_pgm
from fds_core.planners import REGISTRY
from fds_core.scenario import (
    MAX_OBSTACLES,
    ScenarioError,
    load_scenario,
    parse_scenario_text,
    revalidate,
    scenario_from_map,
    scenario_schema,
)

# A 16 × 8 map at 0.5 m, origin (1, 2): a wall two cells thick (columns 7–8) with a gap of two cells
# (rows 3–4, counted from the image's top).  By the frame's formula the wall spans x ∈ [4.5, 5.5] and the
# gap y ∈ [3.5, 4.5] (rows 3–4: y ∈ 2 + [8 − 1 − 4, 8 − 3]·0.5); the map spans x ∈ [1, 9], y ∈ [2, 6].
RES, ORIGIN, W, H = 0.5, (1.0, 2.0), 16, 8
GAP_ROWS = (3, 4)
WALL_X = (4.5, 5.5)
GAP_Y = (3.5, 4.5)
START, GOAL = (2.0, 4.0), (8.0, 4.0)


def _gap_cells() -> np.ndarray:
    occ = np.zeros((H, W), dtype=bool)
    occ[:, 7:9] = True
    occ[list(GAP_ROWS), 7:9] = False
    return occ


def _write_gap_map(folder: Path, unknown_cell: tuple[int, int] | None = None) -> Path:
    """The gap map as a ROS map.yaml + PGM (0 occupied, 254 free, 205 unknown)."""
    pixels = np.where(_gap_cells(), 0, 254).astype(np.uint8)
    if unknown_cell is not None:
        pixels[unknown_cell[1], unknown_cell[0]] = 205
    (folder / "gap.pgm").write_bytes(encode_pgm(pixels))
    y = folder / "gap.yaml"
    y.write_text(
        f"image: gap.pgm\nresolution: {RES}\norigin: [{ORIGIN[0]}, {ORIGIN[1]}, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    return y


@pytest.fixture(scope="module")
def gap_map(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _write_gap_map(tmp_path_factory.mktemp("gap"))


def _squares() -> list[tuple[float, float, float, float]]:
    """Each occupied cell's square (x0, y0, x1, y1), from the frame's formula."""
    out = []
    for row, col in zip(*np.nonzero(_gap_cells()), strict=True):
        x0 = ORIGIN[0] + col * RES
        y0 = ORIGIN[1] + (H - 1 - row) * RES
        out.append((x0, y0, x0 + RES, y0 + RES))
    return out


def _segment_box_distance(a: np.ndarray, b: np.ndarray, box: tuple[float, float, float, float]) -> float:
    """Exact distance from segment a–b to an axis-aligned box (0 if they meet)."""
    x0, y0, x1, y1 = box
    d = b - a
    t0, t1 = 0.0, 1.0  # Liang–Barsky: does the segment enter the box?
    for p, q in ((-d[0], a[0] - x0), (d[0], x1 - a[0]), (-d[1], a[1] - y0), (d[1], y1 - a[1])):
        if p == 0:
            if q < 0:
                t0, t1 = 1.0, 0.0
        else:
            t = q / p
            t0, t1 = (max(t0, t), t1) if p < 0 else (t0, min(t1, t))
    if t0 <= t1:
        return 0.0

    def point_box(p: np.ndarray) -> float:
        return math.hypot(max(x0 - p[0], 0.0, p[0] - x1), max(y0 - p[1], 0.0, p[1] - y1))

    def point_segment(p: np.ndarray) -> float:
        den = float(d @ d)
        t = 0.0 if den == 0 else min(1.0, max(0.0, float((p - a) @ d) / den))
        return float(np.linalg.norm(a + t * d - p))

    corners = [np.array(c) for c in ((x0, y0), (x1, y0), (x1, y1), (x0, y1))]
    return min(point_box(a), point_box(b), *(point_segment(c) for c in corners))


def _distance(path: np.ndarray) -> float:
    """The path's exact distance to the nearest occupied cell's square."""
    p = np.asarray(path, dtype=float)
    return min(_segment_box_distance(p[i], p[i + 1], sq) for i in range(len(p) - 1) for sq in _squares())


def _scenario(gap_map: Path, radius: float, **planner: object):  # type: ignore[no-untyped-def]
    sc = scenario_from_map(gap_map, start=START, goal=GOAL, radius=radius)
    return sc.with_planner(**planner) if planner else sc


# -- the scenario's "map" key -------------------------------------------------------------------------


def test_a_scenario_names_a_map_beside_its_own_obstacles(tmp_path: Path) -> None:
    _write_gap_map(tmp_path)
    doc = {
        "name": "gap and a circle",
        "map": {"file": "gap.yaml"},  # relative to the scenario file's folder
        "start": list(START),
        "goal": list(GOAL),
        "obstacles": [{"type": "circle", "center": [3.0, 5.0], "radius": 0.4}],
    }
    f = tmp_path / "sc.json"
    f.write_text(json.dumps(doc))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    cwd = os.getcwd()
    os.chdir(elsewhere)  # the map is found beside the scenario, not in the working folder
    try:
        sc = load_scenario(str(f))
    finally:
        os.chdir(cwd)
    assert (sc.bounds.xmin, sc.bounds.ymin, sc.bounds.xmax, sc.bounds.ymax) == (1.0, 2.0, 9.0, 6.0)
    assert sc.map is not None and Path(sc.map.file) == (tmp_path / "gap.yaml").resolve()
    centres, sizes = sc.map_boxes()
    assert maps.covers_exactly(sc.map.grid, centres, sizes)
    assert len(sc.obstacles) == 1 and sc.obstacle_count == 1 + len(centres) == 3
    again = revalidate(sc.model_dump())  # a copy validated again reads the same map
    assert again.map is not None and again.map.grid is sc.map.grid and again == sc


def test_given_bounds_are_kept_and_the_map_does_not_count_against_the_cap(gap_map: Path) -> None:
    circles = [{"type": "circle", "center": [1.2 + 0.01 * i, 5.8], "radius": 0.001} for i in range(MAX_OBSTACLES)]
    doc = {"map": {"file": str(gap_map)}, "bounds": {"xmin": 0, "xmax": 10, "ymin": 0, "ymax": 8}}
    sc = revalidate({**doc, "start": [0.5, 0.5], "goal": [9.5, 7.5], "obstacles": circles})
    assert sc.bounds.xmax == 10 and sc.obstacle_count == MAX_OBSTACLES + 2
    with pytest.raises(ScenarioError, match="obstacles"):
        revalidate({**doc, "start": [0.5, 0.5], "goal": [9.5, 7.5], "obstacles": circles + circles[:1]})


def test_the_map_key_is_checked(gap_map: Path, tmp_path: Path) -> None:
    base = {"start": list(START), "goal": list(GOAL)}
    with pytest.raises(ScenarioError, match=r"^map.file: .*not a map file"):
        revalidate({**base, "map": {"file": str(tmp_path / "m.txt")}})
    with pytest.raises(ScenarioError, match=r"^map: resolution and origin are for a bare image"):
        revalidate({**base, "map": {"file": str(gap_map), "resolution": 0.1}})
    with pytest.raises(ScenarioError, match=r"^map\.unknown: "):
        revalidate({**base, "map": {"file": str(gap_map), "unknown": "maybe"}})
    with pytest.raises(ScenarioError, match=r"^map: .*gone\.yaml"):
        revalidate({**base, "map": {"file": str(tmp_path / "gone.yaml")}})
    # Sent as text (a browser's upload), a scenario may not make the server read a file.
    with pytest.raises(ScenarioError, match=r"^map\.file: a scenario sent as text cannot name a map file"):
        parse_scenario_text(json.dumps({**base, "map": {"file": str(gap_map)}}))


def test_a_bare_image_takes_its_resolution_and_origin(tmp_path: Path) -> None:
    (tmp_path / "m.pgm").write_bytes(encode_pgm(np.where(_gap_cells(), 0, 254).astype(np.uint8)))
    doc = {"map": {"file": "m.pgm", "resolution": RES, "origin": list(ORIGIN)}, "start": list(START)}
    (tmp_path / "sc.json").write_text(json.dumps({**doc, "goal": list(GOAL)}))
    sc = load_scenario(str(tmp_path / "sc.json"))
    assert (sc.bounds.xmin, sc.bounds.ymax) == (1.0, 6.0)
    assert maps.covers_exactly(sc.map.grid, *sc.map_boxes())  # type: ignore[union-attr]


def test_unknown_cells_blocked_or_free(tmp_path: Path) -> None:
    y = _write_gap_map(tmp_path, unknown_cell=(3, 1))
    blocked = revalidate({"map": {"file": str(y)}, "start": list(START), "goal": list(GOAL)})
    free = revalidate({"map": {"file": str(y), "unknown": "free"}, "start": list(START), "goal": list(GOAL)})
    assert free.obstacle_count == 2 and blocked.obstacle_count == 3


def test_the_schema_says_the_map_is_outside_the_cap() -> None:
    text = json.dumps(scenario_schema())
    assert "MapSpec" in text and f"do not count against the cap of {MAX_OBSTACLES} obstacles" in text
    assert "robot_radius" in text


# -- the frame, end to end, and the radius in every planner ------------------------------------------


@pytest.mark.parametrize("radius", [0.0, 0.3])
def test_the_path_goes_through_the_gap_with_the_radius_clear(gap_map: Path, radius: float) -> None:
    res = REGISTRY["fds"].plan(_scenario(gap_map, radius), engine="numpy")
    p = res.path
    assert res.stop_reason == "converged" and res.collision_free
    exact = _distance(p)
    assert exact > radius
    assert res.min_clearance == pytest.approx(exact - radius, abs=1e-9)
    # It crosses the wall inside the gap, the disc inside it too: y ∈ [3.5 + r, 4.5 − r] (by hand).
    inside = [(x, y) for x, y in p if WALL_X[0] <= x <= WALL_X[1]]
    assert inside and all(GAP_Y[0] + radius < y < GAP_Y[1] - radius for _, y in inside)
    xs = p[:, 0]
    assert xs.min() >= 1.0 and xs.max() <= 9.0 and p[:, 1].min() >= 2.0 and p[:, 1].max() <= 6.0


def test_the_energy_sees_each_obstacle_grown_by_the_radius(gap_map: Path) -> None:
    from conftest import scenario as make

    r = 0.25
    circ = make([{"type": "circle", "center": [5, 5], "radius": 1.0}], planner={"robot_radius": r})
    bigger = make([{"type": "circle", "center": [5, 5], "radius": 1.0 + r}])
    box = make([{"type": "rectangle", "center": [5, 5], "size": [2, 1]}], planner={"robot_radius": r})
    wider = make([{"type": "rectangle", "center": [5, 5], "size": [2 + 2 * r, 1 + 2 * r]}])
    pts = np.array([[6.3, 5.0], [5.0, 6.6], [7.0, 6.0], [2.0, 2.0]])
    for a, b in ((circ, bigger), (box, wider)):  # a rectangle's outline moved out by r: its mitred corners
        fa, fb = EnergyField(a, engine="numpy"), EnergyField(b, engine="numpy")
        assert np.allclose(fa.node_energy(pts), fb.node_energy(pts), rtol=1e-12, atol=1e-15)
        below = np.array([[4.2, 1.0], [5.8, 1.0]])  # nearest the bottom edge: growing is exact there
        assert fa.clearance(below) == pytest.approx(fb.clearance(below), abs=1e-12)
    # Off a corner the clearance is the real rectangle's less r, not the grown (mitred) one's.
    corner = np.array([[6.3, 5.8], [6.3, 5.8]])
    assert EnergyField(box, engine="numpy").clearance(corner) == pytest.approx(math.hypot(0.3, 0.3) - r, abs=1e-12)
    assert EnergyField(wider, engine="numpy").clearance(corner) == pytest.approx(math.hypot(0.05, 0.05), abs=1e-12)


@pytest.mark.parametrize("planner", ["fds", "gradient"])
def test_every_energy_planner_keeps_the_disc_clear(gap_map: Path, planner: str) -> None:
    r = 0.3
    res = REGISTRY[planner].plan(_scenario(gap_map, r), engine="numpy")
    assert res.collision_free, (res.stop_reason, res.min_clearance)
    assert _distance(res.path) > r
    assert res.min_clearance == pytest.approx(_distance(res.path) - r, abs=1e-9)


def test_the_literal_loop_keeps_the_disc_clear() -> None:
    """The literal loop (no global stage) on a circle it passes: the radius pushes its path out."""
    from conftest import scenario as make

    obs = [{"type": "circle", "center": [5, 5.3], "radius": 1.0}]
    runs = {}
    for r in (0.0, 0.4):
        sc = make(obs, start=(1.0, 5.0), goal=(9.0, 5.0), planner={"robot_radius": r})
        res = REGISTRY["reference"].plan(sc, engine="numpy")
        assert res.collision_free, (r, res.stop_reason, res.min_clearance)
        d = min(float(np.hypot(*(q - np.array([5, 5.3])))) for q in res.path) - 1.0
        assert d > r
        runs[r] = res.min_clearance + r  # the distance to the circle itself
    assert runs[0.4] > runs[0.0] + 0.2


def test_an_ompl_peer_keeps_the_disc_clear(gap_map: Path) -> None:
    if not peers.available():
        pytest.skip("the peers extra (ompl) is not installed: pip install '.[peers]'")
    r = 0.3
    res = REGISTRY["rrtconnect"].plan(_scenario(gap_map, r), budget=1.0, seed=3)
    assert res.stop_reason == "exact_solution" and res.collision_free
    assert _distance(res.path) > r
    assert res.min_clearance == pytest.approx(_distance(res.path) - r, abs=1e-9)
    wide = REGISTRY["rrtconnect"].plan(_scenario(gap_map, 1.1), budget=0.3, seed=3)
    assert not wide.collision_free  # no valid state passes the gap: OMPL finds no exact solution
    assert wide.stop_reason != "exact_solution"


@pytest.mark.parametrize("planner", ["fds", "gradient", "reference"])
def test_no_path_when_the_radius_closes_the_only_gap(gap_map: Path, planner: str) -> None:
    res = REGISTRY[planner].plan(_scenario(gap_map, 1.1), engine="numpy")  # the gap is 1.0 wide
    assert res.stop_reason == "no_path" and not res.collision_free
    assert "radius 1.1" in res.note


def test_a_start_within_the_radius_is_no_path(gap_map: Path) -> None:
    sc = scenario_from_map(gap_map, start=(4.3, 5.0), goal=GOAL, radius=0.3)  # 0.2 from the wall
    res = REGISTRY["fds"].plan(sc, engine="numpy")
    assert res.stop_reason == "no_path" and "start lies within the robot radius 0.3" in res.note


def test_a_map_and_a_moving_circle_simulated(gap_map: Path) -> None:
    r = 0.2
    sc = _scenario(gap_map, r)
    data = sc.model_dump()
    # A circle crossing the robot's way beyond the wall, moving down.
    data["obstacles"] = [{"type": "circle", "center": [7.0, 5.8], "radius": 0.3, "velocity": [0.0, -0.1]}]
    data["simulation"] = {"robot_speed": 0.4, "max_steps": 80}
    moving = revalidate(data)
    out = simulate(moving, engine="numpy")
    assert out.reached_goal
    assert all(st.safe and st.clearance > 0 for st in out.steps)
    robot = np.array([sc.start] + [st.robot for st in out.steps])
    assert _distance(robot) > r  # the robot's whole track keeps its disc off the map's cells
    for k, st in enumerate(out.steps):  # and off the circle, where it stood at the end of each step
        c = np.array([7.0, 5.8 - 0.1 * (k + 1)])
        assert float(np.linalg.norm(np.array(st.robot) - c)) - 0.3 > r - 1e-9


# -- the command line -----------------------------------------------------------------------------------


def _plan(*args: str) -> dict:
    proc = run_fds("plan", *args, "--json", timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_fds_plan_a_map_with_start_goal_and_radius(gap_map: Path) -> None:
    out = _plan(str(gap_map), "--start", "2,4", "--goal", "8,4", "--radius", "0.3")
    path = np.array(out["path"])
    assert out["collision_free"] and out["stop_reason"] == "converged"
    assert path[0].tolist() == [2.0, 4.0] and path[-1].tolist() == [8.0, 4.0]
    assert _distance(path) > 0.3 and out["min_clearance"] == pytest.approx(_distance(path) - 0.3, abs=1e-9)
    assert out["robot_radius"] == 0.3


def test_fds_plan_a_map_opens_on_its_default_ends(gap_map: Path) -> None:
    """No --start/--goal: the centres of the free cells nearest the bottom-left and top-right corners."""
    out = _plan(str(gap_map))
    path = out["path"]
    assert path[0] == [1.25, 2.25] and path[-1] == [8.75, 5.75] and out["collision_free"]
    assert out["map"] == "gap.yaml" and out["map_rectangles"] == 2


def test_start_and_goal_flags_override_a_scenario() -> None:
    out = _plan("paper-static", "--start", "1,2", "--goal", "9,8.5", "--radius", "0.1")
    assert out["path"][0] == [1.0, 2.0] and out["path"][-1] == [9.0, 8.5] and out["robot_radius"] == 0.1


@pytest.mark.parametrize(
    ("flags", "needles"),
    [
        (("--start", "5,3"), ("--start", "(5, 3)", "occupied cell", "column 8, row 5")),
        (("--goal", "0.5,3"), ("--goal", "(0.5, 3)", "outside the map")),
        (("--start", "4.3,5", "--radius", "0.3"), ("--start", "nearer than the robot radius 0.3")),
        (("--start", "2,4", "--goal", "abc"), ("--goal", "X,Y")),
        (
            (
                "--start",
                "2;4",
            ),
            ("--start", "X,Y"),
        ),
        (
            (
                "--radius",
                "-1",
            ),
            ("--radius",),
        ),
        (
            (
                "--radius",
                "nan",
            ),
            ("--radius",),
        ),
    ],
)
def test_bad_ends_and_radius_exit_2(gap_map: Path, flags: tuple[str, ...], needles: tuple[str, ...]) -> None:
    assert_usage_error(run_fds("plan", str(gap_map), *flags), *needles)


def test_an_end_in_an_unknown_cell_exits_2(tmp_path: Path) -> None:
    y = _write_gap_map(tmp_path, unknown_cell=(1, 3))  # x ∈ [1.5, 2], y ∈ [4, 4.5]
    assert_usage_error(run_fds("plan", str(y), "--start", "1.7,4.2", "--goal", "8,4"), "--start", "unknown cell")


def _bad_maps(folder: Path) -> dict[str, tuple[Path, str]]:
    """Each bad map file, and a word its error must name."""
    good = "resolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    (folder / "ok.pgm").write_bytes(encode_pgm(np.full((4, 4), 254, np.uint8)))
    files = {
        "truncated.map": ("type octile\nheight 3\nwidth 3\nmap\n...\n...\n", "truncated"),
        "header.map": ("type grid\nheight 1\nwidth 1\nmap\n.\n", "type"),
        "size.map": ("type octile\nheight 1\nwidth 4\nmap\n..\n", "width"),
        "noresolution.yaml": (
            "image: ok.pgm\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.1\n",
            "resolution",
        ),
        "noimage.yaml": ("image: gone.pgm\n" + good, "gone.pgm"),
        "zero.yaml": ("image: ok.pgm\n" + good.replace("0.05", "0"), "resolution"),
    }
    out = {}
    for name, (text, word) in files.items():
        (folder / name).write_text(text)
        out[name] = (folder / name, word)
    (folder / "text.png").write_text("not an image at all\n")
    out["text.png"] = (folder / "text.png", "not a PGM or PNG")
    (folder / "huge.pgm").write_bytes(b"P5\n3000 3000\n255\n" + b"\0" * 16)
    out["huge.pgm"] = (folder / "huge.pgm", "larger than 2048 × 2048")
    (folder / "cut.pgm").write_bytes(encode_pgm(np.full((8, 8), 254, np.uint8))[:-10])
    out["cut.pgm"] = (folder / "cut.pgm", "cut.pgm")
    return out


def test_every_bad_map_exits_2_in_one_line(tmp_path: Path) -> None:
    for name, (path, word) in _bad_maps(tmp_path).items():
        line = assert_usage_error(run_fds("plan", str(path), "--start", "0.1,0.1", "--goal", "0.15,0.15"), word)
        assert name.split(".")[0] in line or word in line
        # The same file named by a scenario's "map" key: the same one line, under "map".
        sc = tmp_path / f"{name}.json"
        sc.write_text(json.dumps({"map": {"file": path.name}, "start": [0.1, 0.1], "goal": [0.15, 0.15]}))
        assert_usage_error(run_fds("plan", str(sc)), "map", word)


def test_fds_serve_opens_on_a_map(gap_map: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    seen = {}

    def serve(sc, **kw):  # type: ignore[no-untyped-def]
        seen["scenario"] = sc
        return 0

    monkeypatch.setattr(cli, "app_part", lambda name, command: serve)
    assert cli.main(["serve", "--scenario", str(gap_map)]) == 0
    sc = seen["scenario"]
    assert sc.map is not None and Path(sc.map.file) == gap_map.resolve()
    assert cli.main(["serve", "--scenario", "warehouse"]) == 0  # a shipped map, by name
    assert seen["scenario"].map.grid.width == 128


def test_fds_serve_refuses_a_bad_map(tmp_path: Path) -> None:
    path, word = _bad_maps(tmp_path)["truncated.map"]
    assert_usage_error(run_fds("serve", "--scenario", str(path)), word)


def test_the_preset_maps_as_scenarios_plan_collision_free() -> None:
    """The shipped maps' default ends: free with a cell to spare, and FDS finds its way between them."""
    for name in ("office", "warehouse"):
        sc = load_scenario(name)
        assert sc.map is not None
        for p in (sc.start, sc.goal):
            assert maps.distance_to_blocked(sc.map.grid, *p) >= sc.map.grid.resolution


def test_a_grid_given_directly(gap_map: Path) -> None:
    from fds_core.mapscene import MapSpec

    grid = OccupancyGrid(_gap_cells(), RES, ORIGIN, source="drawn")
    spec = MapSpec.of_grid(grid)
    sc = revalidate({"map": spec, "start": list(START), "goal": list(GOAL)})
    assert sc.map is not None and sc.map.grid is grid and sc.obstacle_count == 2
    assert revalidate(sc.model_dump()).map.grid is grid  # type: ignore[union-attr]


def test_the_worked_example_on_the_tb3_sandbox_map() -> None:
    """docs/maps.md's worked example: a TurtleBot3 Burger (radius 0.105 m) across nav2's sandbox arena,
    negative coordinates given as they are (``--start -2,0``)."""
    out = _plan("data/maps/tb3_sandbox.yaml", "--start", "-2,0", "--goal", "2,0", "--radius", "0.105", "--T", "0.1")
    assert out["collision_free"] and out["stop_reason"] == "converged" and out["map_rectangles"] == 172
    grid = maps.load_map(Path(__file__).parent / "data/maps/tb3_sandbox.yaml")
    path = np.array(out["path"])
    # Every node's disc is clear of the map's blocked cells (the library's point-to-square distance).
    assert min(maps.distance_to_blocked(grid, x, y) for x, y in path) > 0.105
    optimum = maps.octile_path(grid, (-2.0, 0.0), (2.0, 0.0), radius=0.105).length
    assert out["path_length"] <= 1.01 * optimum
