"""The visualiser's view and controls, on a real viser server with real websocket clients (no browser):
what a session draws (scene state), what its controls say, what it exports."""

from __future__ import annotations

import csv
import io
import json
import os
import re
import subprocess
import sys
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from support import free_port, wait_for
from viser import UploadedFile

from app import camera, colours, edits, landscape
from app.scene import MARKER_FRACTION
from app.server import App
from app.session import COMPARE, HISTORY_LIMIT, compare_colour, help_text
from app.wsclient import RawClient
from fds_core.energy import EnergyField
from fds_core.geometry import path_length
from fds_core.scenario import load_scenario
from fds_core.search import plan


@pytest.fixture
def session():
    app = App(load_scenario("paper-static"), "127.0.0.1", free_port(), max_sessions=2)
    c = RawClient(app.port).connect()
    try:
        assert wait_for(lambda: len(app.sessions) == 1)
        s = next(iter(app.sessions.values()))
        assert wait_for(lambda: s.latest is not None and s.latest.done)
        yield s
    finally:
        c.close()
        app.stop()


def converged(s: Any) -> bool:
    return s.latest is not None and s.latest.done and s.latest.scenario == s.scenario


# -- 2: velocity arrows --------------------------------------------------------------------------
def test_velocity_arrows_stand_above_the_landscape_and_follow_the_dynamic_run(session) -> None:
    s = session
    dyn = load_scenario("paper-dynamic")
    s.replace(dyn, reframe=True, source="preset")
    pts = s.view.velocity_points
    assert pts is not None and pts.shape == (1, 2, 3)
    field = EnergyField(dyn)
    hs = landscape.height_scale(field)
    # Above the true energy and the drawn mesh everywhere along the arrow, not buried in the dome.
    along = np.linspace(pts[0, 0, :2], pts[0, 1, :2], 50)
    surface = np.maximum(field.node_energy(along) * hs, landscape.surface_height(field, along))
    assert (pts[0, :, 2].min() > surface).all()
    # From the obstacle's centre, along its velocity.
    np.testing.assert_allclose(pts[0, 0, :2], dyn.obstacles[0].center)
    d = pts[0, 1, :2] - pts[0, 0, :2]
    np.testing.assert_allclose(d / np.linalg.norm(d), np.array([-1.0, 1.0]) / np.sqrt(2), atol=1e-12)
    s.player.step()
    s.player.step()
    assert wait_for(lambda: s.player.simulator.time >= 2 and s.dynamic_active)
    assert wait_for(lambda: s.view.velocity_points is not None and s.view.velocity_points[0, 0, 0] < 2.0 - 0.15)
    # A still scenario has none.
    s.replace(load_scenario("paper-static"), source="preset")
    assert s.view.velocity_points is None


# -- 3: the scenario's name -----------------------------------------------------------------------
def test_a_loaded_file_is_named_in_the_preset_box_and_under_it(session) -> None:
    s = session
    data = load_scenario("two-obstacles").model_dump(mode="json")
    data["name"] = "my-field"
    s.load_file(UploadedFile("mine.json", json.dumps(data).encode()))
    assert s.scenario.name == "my-field"
    assert s.scenario_panel.preset_dropdown.value == "my-field (file)"
    assert "my-field (file)" in s.scenario_panel.preset_dropdown.options
    assert "my-field" in s.scenario_panel.name_md.content and "mine.json" in s.scenario_panel.name_md.content
    s.edit(lambda sc: edits.move_obstacle(sc, 0, 2.0, 7.0))
    assert "edited" in s.scenario_panel.name_md.content
    # Choosing a preset again puts the box back to the presets alone.
    s.load_preset("rectangle")
    assert s.scenario.name == "rectangle" and s.scenario_panel.preset_dropdown.value == "rectangle"
    assert "my-field (file)" not in s.scenario_panel.preset_dropdown.options
    assert "**rectangle** (preset)" in s.scenario_panel.name_md.content


# -- 6: a fixed colour scale ----------------------------------------------------------------------
def test_the_colour_scale_is_fixed_in_units_of_g() -> None:
    # The same energy gets the same colour in any scene and at any T: colours are viridis(g / 1), clipped.
    for name, T in (("paper-static", 0.2), ("paper-static", 1.5), ("polygon", 0.6)):
        field = EnergyField(load_scenario(name).with_planner(T=T))
        mesh = landscape.surface_mesh(field)
        nx, ny = landscape.surface_resolution(field)
        _, _, G = field.field_grid(nx + 1, ny + 1)
        rgb = np.asarray(mesh.visual.vertex_colors)[: G.size, :3]
        np.testing.assert_array_equal(rgb, colours.viridis(np.clip(G.ravel(), 0.0, 1.0)))
    assert colours.ENERGY_TOP == 1.0
    bar = colours.colour_bar_html()
    for tick in ("0", "0.25", "0.5", "0.75", "1+"):
        assert f">{tick}</span>" in bar
    assert "saturates" in bar and "<i>g</i>" in bar
    legend = colours.legend_html()
    items = ("path: FDS's nodes", "start", "goal", "obstacle outline", "straight start–goal line")
    for item in (*items, "overlay: Compare is off", "robot (Dynamic)", "robot's trail", "velocity"):
        assert f"</span>{item}</span>" in legend
    assert "</span>overlay: gradient descent</span>" in colours.legend_html("gradient descent")


def test_the_surface_is_closed_down_to_the_floor_at_the_map_edges() -> None:
    field = EnergyField(load_scenario("paper-dynamic"))  # the obstacle starts on the map's corner
    mesh = landscape.surface_mesh(field)
    v = np.asarray(mesh.vertices)
    b = field.bounds
    on_edge = np.isclose(v[:, 0], b.xmin) | np.isclose(v[:, 0], b.xmax)
    on_edge |= np.isclose(v[:, 1], b.ymin) | np.isclose(v[:, 1], b.ymax)
    raised = on_edge & (v[:, 2] > 0.01)
    floor = on_edge & (v[:, 2] == 0.0)
    assert raised.any(), "the obstacle on the corner raises the edge"
    # Every raised edge vertex has a floor vertex under it.
    under = {(round(x, 9), round(y, 9)) for x, y in v[floor, :2]}
    assert all((round(x, 9), round(y, 9)) in under for x, y in v[raised, :2])


# -- 7: ends on the surface, views ---------------------------------------------------------------
def test_start_and_goal_sit_on_the_surface_as_the_path_ends_do(session) -> None:
    s = session
    sc = load_scenario("paper-static").with_planner()
    data = sc.model_dump()
    data["start"] = [3.2, 5.0]  # on the obstacle's flank, where g is well above 0
    s.replace(type(sc).model_validate(data), source="preset")
    assert wait_for(lambda: converged(s))
    start = s.client.scene._handle_from_node_name["/markers/start"]
    nodes = s.view._nodes_handle.batched_positions
    marker_r = MARKER_FRACTION * s.scenario.bounds.size
    # Both touch the surface at the start: the marker's bottom is the first node's bottom.
    assert start.position[2] - marker_r > 0.05
    assert start.position[2] - marker_r == pytest.approx(nodes[0][2] - s.view._node_radius, abs=1e-5)


def test_top_down_looks_straight_down_and_reset_view_comes_back() -> None:
    sc = load_scenario("paper-static")
    fov = np.radians(75)
    pos, look = camera.camera_pose(sc, 1280, 800, fov, camera.TOP_DOWN)
    d = np.subtract(look, pos)
    assert d[2] < 0 and np.hypot(d[0], d[1]) < 1e-2 * abs(d[2]), "straight down"
    corners = np.array([[x, y, 0.0] for x in (0, 10) for y in (0, 10)])
    px = camera.project(pos, look, (0, 0, 1), fov, 1280, 800, corners)
    assert (px[:, 0] > 0).all() and (px[:, 0] < 1280 - camera.PANEL_PX).all()
    assert (px[:, 1] > 0).all() and (px[:, 1] < 800 - camera.VIEW_PANEL_PX[1]).all(), "clear of the View panel"
    pos2, _ = camera.camera_pose(sc, 1280, 800, fov)
    e = np.subtract(pos2, look)
    assert np.degrees(np.arctan2(e[2], np.hypot(e[0], e[1]))) == pytest.approx(np.degrees(camera.ELEVATION), abs=1)


# -- 8: outlines ----------------------------------------------------------------------------------
@pytest.mark.parametrize("T", [0.01, 0.2, 2.0])
def test_every_outline_rides_above_the_drawn_surface_at_any_T(T: float) -> None:
    for name in ("thin-wall", "polygon", "narrow-passage"):
        field = EnergyField(load_scenario(name).with_planner(T=T))
        for ob in field.scenario.obstacles:
            pts = landscape.outline_points(field, ob)
            below = landscape.surface_height(field, pts[:, :2])
            assert (pts[:, 2] > below).all(), f"{name}: the outline is above the mesh everywhere"
            assert (pts[:, 2] > field.node_energy(pts[:, :2]) * landscape.height_scale(field)).all()
            # Dense enough to follow the mesh: no piece longer than half a cell.
            nx, _ = landscape.surface_resolution(field)
            steps = np.linalg.norm(np.diff(pts[:, :2], axis=0), axis=1)
            assert steps.max() <= field.bounds.width / nx / 2 + 1e-9


# -- 9: controls ----------------------------------------------------------------------------------
def test_controls_have_units_and_only_the_relevant_ones_are_enabled(session) -> None:
    s = session
    c = s.planner_panel.controls
    for key in ("T", "step", "l0"):
        assert "map units" in (c[key].hint or ""), key
    assert all(h.hint for h in c.values())
    assert s.scenario.planner.step_mode == "variable"
    assert c["step"].disabled and not c["l0"].disabled
    s.edit(lambda sc: edits.set_planner(sc, step_mode="fixed"))
    assert not c["step"].disabled and c["l0"].disabled
    # vx / vy only for a scenario that moves (or when asked for).
    ctl = s.obstacles_panel.controls[0]
    assert not ctl["vx"].visible and not ctl["vy"].visible
    s.replace(load_scenario("paper-dynamic"), source="preset")
    ctl = s.obstacles_panel.controls[0]
    assert ctl["vx"].visible and ctl["vy"].visible
    s.replace(load_scenario("paper-static"), source="preset")
    assert not s.obstacles_panel.controls[0]["vx"].visible
    s.obstacles_panel.velocity_toggle.value = True
    assert s.obstacles_panel.controls[0]["vx"].visible
    # "step" no longer names two things.
    assert "step size" in s.run_panel.readout_md.content and "| step |" not in s.run_panel.readout_md.content


def test_the_lambda_slider_is_the_step_in_force_and_a_capped_step_says_so(session) -> None:
    s = session
    lam = s.planner_panel.controls["step"]
    assert lam.label == "λ" and "step" in (lam.hint or "")
    # Fixed λ = 0.2 on paper-static's 40 nodes: a quarter of a segment (|goal - start| / 39 / 4) is less.
    s.edit(lambda sc: edits.set_planner(sc, step_mode="fixed", step=0.2))
    assert wait_for(lambda: converged(s))
    assert lam.value == pytest.approx(0.2) and s.latest.field.step == pytest.approx(0.2)
    cap = 0.25 * np.hypot(10.0, 10.0) / 39
    assert s.latest.record.step == pytest.approx(cap)
    text = s.run_panel.readout_md.content
    assert f"| step size | {cap:.4g}* |" in text
    assert f"\\* Step size capped at a quarter segment ({cap:.4g}): λ = 0.2 is longer." in text
    # A λ under the cap is the step, and nothing says capped.
    s.edit(lambda sc: edits.set_planner(sc, step=0.05))
    assert wait_for(lambda: converged(s))
    text = s.run_panel.readout_md.content
    assert "| step size | 0.05 |" in text and "capped" not in text
    # A value beyond the slider's range (a loaded file's) widens the slider: it shows the value in force.
    s.edit(lambda sc: edits.set_planner(sc, T=7.5))
    t = s.planner_panel.controls["T"]
    assert t.value == pytest.approx(7.5) and t.max >= 7.5


# -- 10: re-plan from the straight line -----------------------------------------------------------
def test_replan_from_the_straight_line_keeps_the_settings_and_starts_over(session) -> None:
    s = session
    s.edit(lambda sc: edits.set_planner(sc, step_mode="fixed", step=0.1))
    assert wait_for(lambda: converged(s))
    warm = s.latest
    assert not np.allclose(warm.initial_path[1:-1, 1], warm.initial_path[1:-1, 0]), "warm: from the last path"
    before = s.scenario
    s.replan_cold()
    assert wait_for(lambda: converged(s) and s.latest.run > warm.run)
    assert s.scenario == before
    cold = plan(before)  # from the straight line
    np.testing.assert_allclose(s.latest.initial_path, cold.initial_path, atol=1e-12)
    np.testing.assert_allclose(s.latest.path, cold.path, atol=1e-12)
    assert s.latest.iteration == cold.iterations


# -- 11: the chart keeps the session's runs -------------------------------------------------------
def test_the_energy_chart_keeps_earlier_runs(session) -> None:
    s = session
    first = s.latest
    s.edit(lambda sc: edits.move_obstacle(sc, 0, 5.3, 5.0))
    assert wait_for(lambda: converged(s))
    x, total, path, collision = s.run_panel.chart.data
    n1 = len(first.history)
    assert len(x) == n1 + len(s.latest.history), "the first run's curve stays, the new run follows it"
    np.testing.assert_allclose(total[:n1], [h.total for h in first.history])
    np.testing.assert_allclose(total[n1:], [h.total for h in s.latest.history])
    assert (np.diff(x) > 0).all()
    np.testing.assert_allclose(path + collision * 0, path)
    props = s.run_panel.chart
    assert props.axes[0]["label"] and props.axes[1]["label"] == "energy"
    assert props.legend == {"live": False}
    assert all(a.get("label") for a in s.dynamic_panel.chart.axes), "both per-step axes are labelled"


# -- 13: colours ----------------------------------------------------------------------------------
def test_overlays_trail_and_path_have_their_own_colours_and_the_overlay_sits_above(session) -> None:
    overlay = {name: compare_colour(name) for name in COMPARE}
    assert len(set(overlay.values())) == len(COMPARE), "each planner its own colour"
    others = {colours.PATH_RGB, colours.PATH_LINE_RGB, colours.TRAIL_RGB, colours.ROBOT_RGB, colours.OBSTACLE_RGB}
    assert not set(overlay.values()) & others
    s = session
    s.set_compare("gradient descent")
    assert wait_for(lambda: s.compare_latest is not None and s.compare_latest.done)
    line = s.client.scene._handle_from_node_name["/compare/line"]
    assert tuple(np.asarray(line.colors).reshape(-1, 3)[0]) == overlay["gradient descent"]
    nodes = np.asarray(s.view._nodes_handle.batched_positions)
    field = s.compare_latest.field
    # Above the orange nodes wherever it runs (their tops: centre + radius).
    over = line.points[:, 0, 2] - (field.node_energy(line.points[:, 0, :2]) * landscape.height_scale(field))
    assert over.min() > 2 * s.view._node_radius
    assert nodes.shape[0] == s.scenario.planner.nodes
    # Dynamic mode hides the overlay; resetting the run brings it back.
    s.player.step()
    assert wait_for(lambda: s.dynamic_active and "/compare/line" not in s.client.scene._handle_from_node_name)
    s.reset_dynamic()
    assert wait_for(lambda: "/compare/line" in s.client.scene._handle_from_node_name)


def test_compare_sets_both_plans_side_by_side_every_energy_on_fds_field(session) -> None:
    from app.panels.compare import energy_on

    s = session
    s.set_compare("gradient descent")
    assert wait_for(lambda: s.compare_latest is not None and s.compare_latest.done and converged(s))
    assert wait_for(
        lambda: (
            "| energy † |" in s.compare_panel.readout_md.content
            and "planning…" not in s.compare_panel.readout_md.content
        )
    )
    text = s.compare_panel.readout_md.content
    other, fds = s.compare_latest, s.latest
    field = EnergyField(s.scenario)  # the field FDS plans on
    assert f"| energy † | {fds.record.total:.4f} | {energy_on(field, other.path, 40):.4f} |" in text
    assert text.startswith("| | FDS | gradient descent |")
    assert "† each path as 40 nodes on FDS's field (T = 0.2, collision weight 1)" in text
    # A path of a few long segments is weighed as 40 nodes along it: the same line, the same energy.
    line = np.array([[0.0, 0.0], [10.0, 10.0]])
    assert energy_on(field, line, 40) == pytest.approx(field.total(np.linspace(line[0], line[1], 40)))
    s.set_compare("off")


# -- 15: export -----------------------------------------------------------------------------------
def test_the_path_downloads_as_csv_and_json(session) -> None:
    s = session
    sent: list[tuple[str, bytes]] = []
    s.client.send_file_download = lambda name, body, **kw: sent.append((name, body))
    s._on_save("path CSV")
    s._on_save("path JSON")
    (csv_name, csv_body), (json_name, json_body) = sent
    assert csv_name == "paper-static-path.csv" and json_name == "paper-static-path.json"
    rows = list(csv.reader(io.StringIO(csv_body.decode())))
    assert rows[0] == ["i", "x", "y"]
    got = np.array([[float(x), float(y)] for _, x, y in rows[1:]])
    np.testing.assert_array_equal(got, s.latest.path)
    assert [int(r[0]) for r in rows[1:]] == list(range(len(got)))
    doc = json.loads(json_body)
    np.testing.assert_array_equal(np.array(doc["path"]), s.latest.path)
    assert [n["i"] for n in doc["nodes"]] == list(range(len(got)))
    assert doc["path_length"] == pytest.approx(path_length(got))
    assert doc["collision_free"] is True and doc["iterations"] == s.latest.iteration
    assert doc["step_mode"] == "variable"


#: The keys that time a run: they differ from one run to the next.
TIMINGS = ("elapsed_ms", "load_ms")


def test_the_path_json_download_equals_fds_plan_json_value_by_value(session) -> None:
    """The download is ``fds plan --json``'s object: every key of the CLI's (but its timings) is there with
    the same value, the settings in force resolved (paper-static's automatic lengths: T 0.2, λ 0.05, l0 1),
    never null."""
    s = session
    sent: list[bytes] = []
    s.client.send_file_download = lambda name, body, **kw: sent.append(body)
    s._on_save("path JSON")
    doc = json.loads(sent[0])
    engine = s.latest.field.engine  # the CLI picks its engine per run: ask it for the session's
    env = {**os.environ, "FDS_KERNEL": engine}
    out = subprocess.run(
        [sys.executable, "-m", "fds_core.cli", "plan", "paper-static", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert out.returncode == 0, out.stderr
    cli = json.loads(out.stdout)
    assert cli["backend"] == engine
    assert (doc["T"], doc["step"], doc["l0"]) == (0.2, 0.05, 1.0)
    for key, value in cli.items():
        if key in TIMINGS:
            assert key == "load_ms" or isinstance(doc[key], float)
            continue
        assert key in doc, key
        assert doc[key] == value, key
    assert set(doc) - set(cli) == {"nodes", "step_mode"}, "the download adds its nodes (as i, x, y) and step mode"


# -- 16: undo / redo ------------------------------------------------------------------------------
def test_undo_and_redo_walk_the_edits_and_the_history_is_bounded(session) -> None:
    s = session
    a = s.scenario
    s.edit(lambda sc: edits.move_obstacle(sc, 0, 6.0, 5.0))
    b = s.scenario
    s.edit(lambda sc: edits.set_planner(sc, nodes=30))
    c = s.scenario
    assert s.undo() and s.scenario == b
    assert s.undo() and s.scenario == a
    assert not s.undo() and s.scenario == a, "nothing left to undo"
    assert s.redo() and s.scenario == b
    assert s.redo() and s.scenario == c and not s.redo()
    # A drag is one step: edits from one control in quick succession coalesce.
    for k in range(10):
        s.edit(lambda sc, k=k: edits.move_obstacle(sc, 0, 4.0 + 0.1 * k, 5.0), key=("move", 0))
    assert s.undo() and s.scenario == c
    # A new edit after an undo drops the redo branch.
    s.edit(lambda sc: edits.add_obstacle(sc, "circle"))
    assert not s.redo()
    for k in range(HISTORY_LIMIT + 20):
        s.edit(lambda sc, k=k: edits.move_obstacle(sc, 0, 1.0 + 0.01 * k, 5.0))
    assert len(s.undo_stack) == HISTORY_LIMIT
    n = 0
    while s.undo():
        n += 1
    assert n == HISTORY_LIMIT
    # Presets are undoable too.
    s.replace(load_scenario("rectangle"), source="preset")
    assert s.undo() and s.scenario.name != "rectangle"
    assert wait_for(lambda: converged(s))


# -- 18: help -------------------------------------------------------------------------------------
def test_the_help_names_every_control_and_colour(session) -> None:
    text = help_text()
    assert s_in(text, "landscape") and "colour bar" in text
    s = session
    labels = [h.label for h in s.planner_panel.controls.values()]
    labels += ["Undo", "Redo", "Reset", "Load scenario", "From straight line", "Top-down", "Reset view"]
    labels += ["Save PNG", "Velocities", "Reset run", "Compare", "path"]
    for label in labels:
        assert label.split(" (")[0] in text, label
    for name, _ in colours.legend_items():
        word = re.sub(r"\W+$", "", name.split()[0]).removesuffix("'s")
        assert re.search(rf"\b{word}", text, flags=re.IGNORECASE), name
    assert s.help_md.content == text


def s_in(text: str, word: str) -> bool:
    return word in text.lower()


# -- 15: fds plan --out -----------------------------------------------------------------------------
def test_fds_plan_writes_the_path_as_csv_or_json(tmp_path) -> None:
    from conftest import assert_usage_error, run_fds

    out = run_fds("plan", "paper-static", "--json", "--out", str(tmp_path / "p.csv"))
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    rows = (tmp_path / "p.csv").read_text().splitlines()
    assert rows[0] == "i,x,y" and len(rows) == 1 + len(summary["path"])
    got = np.array([[float(v) for v in r.split(",")[1:]] for r in rows[1:]])
    np.testing.assert_array_equal(got, np.array(summary["path"]))
    out = run_fds("plan", "paper-static", "--out", str(tmp_path / "p.json"))
    assert out.returncode == 0, out.stderr
    doc = json.loads((tmp_path / "p.json").read_text())
    assert doc["scenario"] == "paper-static" and doc["collision_free"] is True
    assert [n["i"] for n in doc["nodes"]] == list(range(len(doc["path"])))
    assert doc["path_length"] == pytest.approx(path_length(np.array(doc["path"])))
    assert_usage_error(run_fds("plan", "paper-static", "--out", str(tmp_path / "p.txt")), "--out", ".csv or .json")
    assert_usage_error(run_fds("plan", "paper-static", "--out", str(tmp_path / "no" / "p.csv")), "--out")
    assert not (tmp_path / "p.txt").exists()


# -- 4: the reproduction report's sentence ----------------------------------------------------------
def test_the_report_never_says_iteration_none() -> None:
    from fds_core.reproduce import check_static_claims

    def run(final: float, history: list[float], iterations: int) -> Any:
        return SimpleNamespace(
            final_energy=final, energy_history=history, iterations=iterations, collision_free=True, min_clearance=0.1
        )

    # The variable step ends above λ = 0.03's final energy: it never passes it.
    runs = {
        "fixed_0.05": run(0.74, [2.0, 0.74], 70),
        "fixed_0.03": run(0.60, [2.0, 0.60], 110),
        "variable": run(0.65, [2.0, 0.9, 0.65], 80),
    }
    claim = next(c for c in check_static_claims(runs) if "fewer iterations than λ = 0.03" in c["claim"])
    assert "None" not in claim["evidence"] and "never passes" in claim["evidence"]
    runs["variable"] = run(0.55, [2.0, 0.9, 0.58, 0.55], 80)
    claim = next(c for c in check_static_claims(runs) if "fewer iterations than λ = 0.03" in c["claim"])
    assert "at iteration 2" in claim["evidence"]
