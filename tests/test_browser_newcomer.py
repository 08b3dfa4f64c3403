"""A newcomer's first ten minutes (issue 23), in a real headless Chromium at 1280 x 800: what the page shows
when a number box is given bad text, a disabled box is typed into, a step is capped, ...

The server runs in this process: each test checks what the page shows against the server's state.
Screenshots go to ``test-artifacts/``.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from support import ARTIFACTS, expect, need_chromium, open_tab, session, settle, shot
from test_browser import number_input, open_folder, set_number
from test_browser_view import choose, colour_near, drag, framed, show, to_screen

from app import edits
from app.colours import GIZMO_RGB, GOAL_RGB, OBSTACLE_RGB, PATH_RGB, START_RGB
from app.landscape import height_scale, surface_height
from app.scene import LABELLED_MAX, MARKER_FRACTION
from fds_core.dynamics import obstacle_at
from fds_core.scenario import preset_names

W, H = 1280, 800

need_chromium()

from playwright.sync_api import Page  # noqa: E402


@pytest.fixture(scope="module")
def tab(browser: Any, served: Any) -> Iterator[Page]:
    with open_tab(browser, served, viewport={"width": W, "height": H}, accept_downloads=True) as pg:
        yield pg


def error_line(page: Page) -> str:
    """The Scenario folder's error line as the page shows it ("" when there is none)."""
    lines = [ln for ln in page.inner_text("body").splitlines() if ln.startswith("Error:")]
    return lines[0] if lines else ""


# -- 4: every number box honest -------------------------------------------------------------------
def test_an_out_of_range_number_is_refused_named_and_the_box_shows_the_value_in_force(tab: Page, served: Any) -> None:
    s = session(served)
    show(s, tab, "paper-static")
    before = s.scenario
    set_number(tab, "T", "1e9")  # the box drops the "e": 19 reaches the server
    expect(lambda: "T (planner.T) = 19 is outside the allowed 0.01 … 2" in error_line(tab), what="the message")
    expect(lambda: number_input(tab, "T").input_value() == "0.2", what="the box back at the value in force")
    assert s.scenario == before
    shot(tab, "box-refused.png")
    set_number(tab, "T", 0.5)
    expect(lambda: s.scenario.planner.T == 0.5, what="a good value")
    expect(lambda: error_line(tab) == "", what="the message to go")


def test_a_disabled_box_takes_no_input(tab: Page, served: Any) -> None:
    s = session(served)
    show(s, tab, "paper-static")
    assert s.scenario.planner.step_mode == "variable"
    set_number(tab, "λ", 0.3)
    expect(lambda: "λ (planner.step) is not used now" in error_line(tab), what="the message")
    expect(lambda: number_input(tab, "λ").input_value() == "0.05", what="the box back at the value in force")
    assert s.scenario.planner.step is None


def test_a_capped_step_says_so_in_the_readouts(tab: Page, served: Any) -> None:
    s = session(served)
    show(s, tab, "paper-static")
    choose(tab, "Step mode", "fixed")
    expect(lambda: s.scenario.planner.step_mode == "fixed", what="fixed step mode")
    set_number(tab, "λ", 0.2)
    expect(lambda: s.latest.done and s.latest.scenario.planner.step == 0.2, what="the plan at λ = 0.2")
    expect(lambda: "step size\t0.09065*" in tab.inner_text("body"), what="the step size readout")
    body = tab.inner_text("body")
    assert "* Step size capped at a quarter segment (0.09065): λ = 0.2 is longer." in body
    shot(tab, "step-capped.png")
    s.edit(lambda sc: edits.set_planner(sc, step=0.05))
    expect(lambda: s.latest.done and s.latest.scenario.planner.step == 0.05, what="the plan at λ = 0.05")
    expect(lambda: "capped" not in tab.inner_text("body"), what="no cap")


# -- 3: start and goal visible, gizmos in colours of their own -----------------------------------------------
def label_above(img: np.ndarray, xy: np.ndarray) -> bool:
    """A scene label (a light box with dark text, drawn in WebGL) just above the screen point ``xy``."""
    x, y = int(np.rint(xy[0])), int(np.rint(xy[1]))
    patch = img[max(0, y - 34) : max(0, y - 6), max(0, x - 30) : x + 31].reshape(-1, 3)
    light = (patch.min(axis=1) > 180).sum()
    dark = (patch.max(axis=1) < 110).sum()
    return bool(light > 40 and dark > 5)


def hidden_by_the_landscape(s: Any, field: Any, top: tuple[float, float, float]) -> bool:
    """Whether the drawn surface stands between the camera and the point ``top`` somewhere along the sight line."""
    cam = np.asarray(s.client.camera.position, dtype=np.float64)
    t = np.linspace(0.02, 0.98, 200)[:, None]
    line = cam + t * (np.asarray(top) - cam)
    inside = (line[:, 0] >= field.bounds.xmin) & (line[:, 0] <= field.bounds.xmax)
    inside &= (line[:, 1] >= field.bounds.ymin) & (line[:, 1] <= field.bounds.ymax)
    if not inside.any():
        return False
    under = surface_height(field, line[inside, :2])
    return bool((line[inside, 2] < under).any())


def on_screen(s: Any, name: str) -> np.ndarray:
    """Where the scene node ``name`` is on the page."""
    return to_screen(s, [tuple(s.client.scene._handle_from_node_name[name].position)])[0]


@pytest.mark.parametrize("preset", preset_names())
def test_start_and_goal_show_from_the_default_camera_at_every_preset(tab: Page, served: Any, preset: str) -> None:
    s = session(served)
    show(s, tab, preset)
    tab.get_by_role("button", name="Reset view", exact=True).click()
    framed(s)
    tab.mouse.move(W // 2, 30)
    settle(tab)
    img = shot(tab, f"markers-{preset}.png")
    r = MARKER_FRACTION * s.scenario.bounds.size
    field = s.latest.field
    for name, xy, rgb in (("start", s.scenario.start, START_RGB), ("goal", s.scenario.goal, GOAL_RGB)):
        z = max(float(field.node_energy(np.array([xy]))[0]) * height_scale(field), 0.0) + r
        centre = to_screen(s, [(xy[0], xy[1], z)])[0]
        if not hidden_by_the_landscape(s, field, (xy[0], xy[1], z + r)):  # a crowd's hill may stand in front
            assert colour_near(img, centre, rgb, r=5, tol=70), f"{preset}: the {name} marker's colour shows"
        assert label_above(img, centre), f"{preset}: the {name} label stands above its marker"
        assert s.client.scene._handle_from_node_name[f"/markers/{name}-label"].text == name
    # The height scale's labels stand clear of both markers.
    for label in ("/axes/g/1", "/axes/g/0.5"):
        for name in ("/markers/start", "/markers/goal"):
            gap = np.hypot(*(on_screen(s, label) - on_screen(s, name)))
            assert gap > 60, f"{preset}: {label} is {gap:.0f} px from {name}"
    # Each obstacle is labelled as the Obstacles list names it, above it (a crowd goes unlabelled).
    labelled = s.scenario.obstacles if len(s.scenario.obstacles) <= LABELLED_MAX else []
    assert len(s.view.obstacle_labels) == len(labelled)
    for i, ob in enumerate(labelled):
        handle = s.client.scene._handle_from_node_name[f"/obstacle-labels/{i}"]
        assert handle.text == f"{i + 1}: {ob.type}"
        assert tab.get_by_text(handle.text, exact=True).count(), "the list names it the same"
        assert label_above(img, on_screen(s, f"/obstacle-labels/{i}") + np.array([0, 10])), f"{preset}: {handle.text}"


def test_no_marker_takes_a_gizmo_colour() -> None:
    for marker in (START_RGB, GOAL_RGB):
        for arrow in GIZMO_RGB:
            assert np.abs(np.array(marker) - np.array(arrow)).max() > 100, (marker, arrow)


# -- 6: the legend says what each line is; Compare's table fits -------------------------------------------
def test_the_legend_names_each_line_and_the_grey_line_is_the_straight_one(tab: Page, served: Any) -> None:
    s = session(served)
    show(s, tab, "paper-static")
    s.edit(lambda sc: edits.move_obstacle(sc, 0, 4.0, 6.0))  # a warm start: the run begins at the old path
    expect(lambda: s.latest.done and s.latest.scenario == s.scenario, what="the warm plan")
    straight = s.client.scene._handle_from_node_name["/path/straight"].points
    np.testing.assert_allclose(straight[:, :, :2].reshape(-1, 2)[[0, -1]], [s.scenario.start, s.scenario.goal])
    legend = tab.locator(".fds-legend").inner_text()
    for item in ("path: FDS's nodes", "straight start–goal line", "overlay: Compare is off", "robot (Dynamic)"):
        assert item in legend, item


def test_compare_sets_the_plans_side_by_side_and_fits_the_panel(tab: Page, served: Any) -> None:
    s = session(served)
    show(s, tab, "paper-static")
    open_folder(tab, "Compare", "Overlay")
    choose(tab, "Overlay", "gradient descent")
    expect(lambda: s.compare_latest is not None and s.compare_latest.done, what="the overlay's plan")
    expect(lambda: "overlay: gradient descent" in tab.locator(".fds-legend").inner_text(), what="the legend")
    table = tab.locator("table", has_text="energy †").first
    table.scroll_into_view_if_needed()
    expect(lambda: "planning…" not in table.inner_text(), what="both columns")
    box = table.bounding_box()
    assert box is not None and box["y"] >= 0 and box["y"] + box["height"] <= H, "the table is in view whole"
    panel = tab.locator(".fds-legend").bounding_box()
    assert panel is not None
    heights = [r.bounding_box()["height"] for r in table.locator("tr").all()]  # type: ignore[index]
    assert max(heights) < 1.5 * min(heights), f"no cell wraps: row heights {heights}"
    assert box["x"] + box["width"] <= W, "inside the panel"
    text = tab.inner_text("body")
    assert "† each path as 40 nodes on FDS's field (T = 0.2, collision weight 1)" in text
    shot(tab, "compare-table.png")
    choose(tab, "Overlay", "off")
    expect(lambda: s.compare is None, what="the overlay off")


# -- 8: the Dynamic run's gizmos ride on their obstacles, and come back with Reset --------------------------
def gizmo_arrow_shows(img: np.ndarray, s: Any, xy: tuple[float, float]) -> bool:
    """The gizmo's red x arrow on screen to the right of ``xy`` (its centre)."""
    arm = 0.12 * s.scenario.bounds.size
    pts = to_screen(s, [(xy[0] + f * arm, xy[1], 0.0) for f in (0.4, 0.55, 0.7)])
    return sum(colour_near(img, p, GIZMO_RGB[0], r=3, tol=70) for p in pts) >= 2


def test_in_dynamic_mode_the_gizmo_follows_its_obstacle_and_returns_with_reset(tab: Page, served: Any) -> None:
    s = session(served)
    show(s, tab, "paper-dynamic")
    home = s.scenario.obstacles[0].reference_point()
    gizmo = s.obstacles_panel.gizmos["obstacle-0"]
    open_folder(tab, "Dynamic", "Reset run")
    for _ in range(6):
        tab.get_by_role("button", name="Step", exact=True).last.click()
    expect(lambda: s.player.simulator is not None and s.player.simulator.time >= 6, what="six time steps")
    expect(lambda: s.dynamic_panel.status_md.content.count("| time step | 6 |") == 1, what="step 6 shown")
    now = obstacle_at(s.scenario.obstacles[0], float(s.player.simulator.time)).reference_point()
    assert np.hypot(now[0] - home[0], now[1] - home[1]) > 0.1, "the obstacle moved"
    expect(lambda: np.allclose(gizmo.position[:2], now), what="the gizmo on the moved obstacle")
    settle(tab)
    img = shot(tab, "dynamic-gizmo.png")
    assert gizmo_arrow_shows(img, s, now), "the gizmo shows where the obstacle is now"
    assert "waits: time steps the robot stood still" in tab.inner_text("body"), "waits explained"
    tab.get_by_role("button", name="Reset run", exact=True).click()
    expect(lambda: np.allclose(gizmo.position[:2], home), what="the gizmo back home")
    assert s.scenario.obstacles[0].reference_point() == home, "the scenario never moved"
    settle(tab)
    img = shot(tab, "dynamic-gizmo-reset.png")
    assert gizmo_arrow_shows(img, s, home), "the gizmo shows at the obstacle's start again"


# -- 9: Help says what FDS does and what its words mean --------------------------------------------------
def test_help_says_what_fds_does_and_what_its_terms_mean(tab: Page, served: Any) -> None:
    open_folder(tab, "Help", "Terms.")
    body = tab.inner_text("body")
    what = body.split("What FDS does.", 1)[1].split("Terms.", 1)[0]
    sentences = [x for x in re.split(r"(?<=[.])\s+", what.strip()) if x]
    assert len(sentences) == 3, sentences
    assert "four-direction search" in what and "+x, +y, −x and −y" in what and "total" in what
    terms = body.split("Terms.", 1)[1].split("The landscape.", 1)[0]
    for term in ("Step size:", "Warm start:", "Waits (Dynamic):"):
        assert term in terms, term
    assert "quarter of a segment" in terms and "from the path on screen" in terms and "stood still" in terms
    help_box = tab.get_by_text("What FDS does.", exact=True).first.bounding_box()
    assert help_box is not None and help_box["x"] > W - 420, "in the control panel"
    shot(tab, "help.png")


# -- 5: Save PNG: the map as the view shows it, with its keys, no gizmos ---------------------------------
def test_save_png_frames_the_map_with_colour_bar_and_legend_and_no_gizmos(tab: Page, served: Any) -> None:
    from PIL import Image

    s = session(served)
    show(s, tab, "paper-static")
    tab.get_by_role("button", name="Reset view", exact=True).click()
    framed(s)
    settle(tab)
    view = shot(tab, "save-png-page.png")
    showing = sorted(name for name, g in s.obstacles_panel.gizmos.items() if g.visible)
    with tab.expect_download(timeout=60_000) as d:
        tab.get_by_role("button", name="Save PNG", exact=True).click()
    img = np.asarray(Image.open(d.value.path()).convert("RGB"), dtype=np.int16)
    Image.fromarray(img.astype(np.uint8)).save(ARTIFACTS / "save-png.png")
    assert sorted(name for name, g in s.obstacles_panel.gizmos.items() if g.visible) == showing, "shown again"
    h, w = img.shape[:2]
    # The map: cropped to it and centred, about as large as on the page (it is the same view).
    b = s.scenario.bounds
    corners = to_screen(s, [(x, y, 0.0) for x in (b.xmin, b.xmax) for y in (b.ymin, b.ymax)])
    map_w = corners[:, 0].max() - corners[:, 0].min()
    assert map_w < w < 1.5 * map_w, f"cropped to the map: {w} px wide, the map {map_w:.0f}"
    purple = (img[..., 2] > img[..., 0] + 20) & (img[..., 0] > img[..., 1] + 20)
    cols = np.nonzero(purple.any(axis=0))[0]
    assert abs((cols.min() + cols.max()) / 2 - w / 2) < 0.08 * w, "the map is centred"

    # No gizmo: none of their arrows' colours anywhere (the page itself shows them).
    def arrows(a: np.ndarray) -> int:
        return sum(int((np.abs(a - np.array(rgb)).max(axis=-1) < 40).sum()) for rgb in GIZMO_RGB)

    # Under the map: the colour bar (viridis from purple to yellow across one row) and the legend's swatches.
    ramp_rows = [
        y
        for y in range(h)
        if colour_near(img, np.array([12, y]), (68, 1, 84), r=1, tol=30)
        and colour_near(img, np.array([w - 12, y]), (253, 231, 37), r=1, tol=30)
    ]
    assert ramp_rows, "the colour bar"
    assert arrows(view[:, : W - 400]) > 100, "the page shows the gizmos"
    assert arrows(img[: ramp_rows[0]]) < 20, "the picture of the map has none"
    below = img[ramp_rows[-1] + 1 :]
    for rgb in (PATH_RGB, GOAL_RGB, OBSTACLE_RGB):
        assert (np.abs(below - np.array(rgb)).max(axis=-1) < 12).sum() > 20, f"the legend's {rgb} swatch"


# -- 7: draw mode -------------------------------------------------------------------------------------
def ground(s: Any, x: float, y: float) -> np.ndarray:
    """The page pixel of the ground point (x, y)."""
    return to_screen(s, [(x, y, s.draw_panel.ground_z())])[0]


def test_draw_a_rectangle_a_circle_and_a_polygon_then_delete_one(tab: Page, served: Any) -> None:
    s = session(served)
    show(s, tab, "paper-static")
    tab.get_by_role("button", name="Top-down", exact=True).click()
    cam = s.client.camera
    expect(lambda: abs(cam.position[1] - cam.look_at[1]) < 0.05, what="top-down")
    settle(tab)
    tab.get_by_role("tab", name="Draw", exact=True).click()
    # A rectangle: drag corner to corner.
    choose(tab, "Draw", "rectangle")
    expect(lambda: "Drag on the ground from one corner" in tab.inner_text("body"), what="the rectangle hint")
    drag(tab, ground(s, 1.0, 6.0), ground(s, 3.0, 8.5))
    expect(lambda: len(s.scenario.obstacles) == 2, what="the rectangle")
    rect = s.scenario.obstacles[1]
    assert rect.type == "rectangle" and rect.angle == 0.0
    np.testing.assert_allclose(rect.center, (2.0, 7.25), atol=0.1)
    np.testing.assert_allclose(rect.size, (2.0, 2.5), atol=0.15)
    expect(lambda: s.latest.done and s.latest.scenario == s.scenario, what="the re-plan")
    assert s.latest.collision_free
    expect(lambda: s.draw_panel.selected.value == "2: rectangle", what="the new one selected")
    # A circle: drag from the centre outwards.
    choose(tab, "Draw", "circle")
    expect(lambda: "Drag on the ground from the centre" in tab.inner_text("body"), what="the circle hint")
    drag(tab, ground(s, 7.5, 2.5), ground(s, 8.7, 2.5))
    expect(lambda: len(s.scenario.obstacles) == 3, what="the circle")
    circ = s.scenario.obstacles[2]
    assert circ.type == "circle"
    np.testing.assert_allclose(circ.center, (7.5, 2.5), atol=0.1)
    assert circ.radius == pytest.approx(1.2, abs=0.1)
    expect(lambda: s.latest.done and s.latest.scenario == s.scenario, what="the re-plan")
    # A polygon: click its corners (each arriving before the next: the page sends one click per 20 ms), then
    # the first again to close it (a double-click closes it too: see tests/test_app_draw.py).
    choose(tab, "Draw", "polygon")
    expect(lambda: "Click each corner on the ground" in tab.inner_text("body"), what="the polygon hint")
    corners = ((6.0, 7.0), (8.5, 7.0), (7.2, 9.2))
    for k, (x, y) in enumerate(corners, start=1):
        tab.mouse.click(*ground(s, x, y))
        expect(lambda k=k: len(s.draw_panel.drawing_vertices()) == k, what=f"corner {k}")
    tab.mouse.click(*ground(s, *corners[0]))
    expect(lambda: len(s.scenario.obstacles) == 4, what="the polygon")
    poly = s.scenario.obstacles[3]
    assert poly.type == "polygon" and len(poly.vertices) == 3
    np.testing.assert_allclose(sorted(poly.vertices), sorted([(6.0, 7.0), (8.5, 7.0), (7.2, 9.2)]), atol=0.1)
    expect(lambda: s.latest.done and s.latest.scenario == s.scenario, what="the re-plan")
    settle(tab)
    img = shot(tab, "drawn.png")
    # Each drawn outline shows in red, and each is labelled as the list names it.
    for i, ob in enumerate(s.scenario.obstacles[1:], start=1):
        edge = to_screen(s, [(x, y, 0.05) for x, y in ob.outline(16)[::4]])
        seen = sum(colour_near(img, p, OBSTACLE_RGB, r=4, tol=70) for p in edge)
        assert seen >= len(edge) - 1, f"{ob.type}'s outline shows ({seen} of {len(edge)})"
        assert s.client.scene._handle_from_node_name[f"/obstacle-labels/{i}"].text == f"{i + 1}: {ob.type}"
    # Delete the selected one (the polygon, drawn last), with the button.
    assert s.draw_panel.selected.value == "4: polygon"
    tab.get_by_role("button", name="Delete selected", exact=True).click()
    expect(lambda: len(s.scenario.obstacles) == 3, what="the polygon deleted")
    assert [ob.type for ob in s.scenario.obstacles] == ["circle", "rectangle", "circle"]
    s.undo()
    expect(lambda: len(s.scenario.obstacles) == 4, what="undo brings it back")
    choose(tab, "Draw", "off")
    expect(lambda: "/draw/ground" not in s.client.scene._handle_from_node_name, what="no drawing plane")
    tab.get_by_role("tab", name="View", exact=True).click()
    tab.get_by_role("button", name="Reset view", exact=True).click()


# -- 4: a box left without a number (static/controls.js) -----------------------------------------------------
def box_note(page: Page) -> str:
    """The note static/controls.js shows under a number box ("" when none shows)."""
    note = page.locator("#fds-box-note")
    return note.inner_text() if note.count() and note.is_visible() else ""


def test_bad_text_in_a_number_box_shows_the_value_in_force_again(tab: Page, served: Any) -> None:
    s = session(served)
    show(s, tab, "paper-static")
    before, run = s.scenario, s.latest.run
    box = number_input(tab, "T")
    box.select_text()
    box.press_sequentially("abc")  # letters never get into the box: it is left empty
    assert box.input_value() == "", "the box took none of it"
    box.press("Enter")
    expect(lambda: box.input_value() == "0.2", what="the box back at the value in force")
    assert box_note(tab) == "T: An empty box is not a number: 0.2 is in force (allowed 0.01 … 2)."
    shot(tab, "box-not-a-number.png")
    for text in ("", "-", "."):  # emptied, or only a sign or a point, and then left (Tab)
        box.fill(text)
        box.press("Tab")
        expect(lambda: box.input_value() == "0.2", what=f"the box back after {text!r}")
    assert s.scenario == before and s.latest.run == run, "nothing was sent that changed the scenario"
    # After a good value, a bad one goes back to the new value in force.
    set_number(tab, "T", 0.5)
    expect(lambda: s.scenario.planner.T == 0.5, what="a good value")
    box.fill("")
    box.press("Enter")
    expect(lambda: box.input_value() == "0.5", what="the box at the new value in force")
    assert "0.5 is in force" in box_note(tab)
    assert s.scenario.planner.T == 0.5
    # The restore re-sends the value in force (0.5) through the box's own input handling; let that land
    # before the server's own edit, or it can arrive after it and put 0.5 back (a full run saw this once).
    box.blur()
    tab.wait_for_timeout(1500)
    assert s.scenario.planner.T == 0.5
    s.edit(lambda sc: edits.set_planner(sc, T=0.2))
    expect(lambda: box.input_value() == "0.2", what="back to the preset's T")
    # Every number box: an obstacle's x in the Obstacles folder too.
    open_folder(tab, "Obstacles", "Each obstacle")
    mid = s.scenario
    x_box = number_input(tab, "x")
    x_now = x_box.input_value()
    x_box.fill("")
    x_box.press("Tab")
    expect(lambda: x_box.input_value() == x_now, what="the x box back at the value in force")
    assert box_note(tab).startswith(f"x: An empty box is not a number: {x_now} is in force (allowed ")
    assert s.scenario == mid


def test_the_delete_key_removes_the_selected_obstacle_but_not_while_typing(tab: Page, served: Any) -> None:
    s = session(served)
    show(s, tab, "two-obstacles")
    n = len(s.scenario.obstacles)
    tab.get_by_role("tab", name="Draw", exact=True).click()
    choose(tab, "Selected", f"{n}: {s.scenario.obstacles[-1].type}")
    expect(lambda: s.draw_panel.selected_index() == n - 1, what="the last obstacle selected")
    # The menu just used has the focus. Backspace edits its text (it is searchable): nothing is deleted.
    menu = tab.locator("input:focus")
    assert "mantine-Select-input" in (menu.get_attribute("class") or ""), "the menu has the focus"
    tab.keyboard.press("Backspace")
    tab.wait_for_timeout(300)  # the server's answer to a key, had one been sent, arrives in milliseconds
    assert len(s.scenario.obstacles) == n, "Backspace in the menu deleted nothing"
    tab.keyboard.press("Escape")
    # Typing in a number box: Backspace and Delete edit the box, never the scenario.
    box = number_input(tab, "T")
    box.click()
    box.press("Home")
    box.press("Backspace")
    box.press("Delete")  # ".2": the same T (which the server may echo back as "0.2" meanwhile)
    assert box.input_value() in (".2", "0.2"), "the keys edited the box, and only in ways that keep T"
    box.press("Tab")
    tab.wait_for_timeout(300)
    assert len(s.scenario.obstacles) == n, "typing deleted nothing"
    # In the menu just used, Delete at the end of its text would change nothing there: it deletes the obstacle.
    choose(tab, "Selected", f"{n}: {s.scenario.obstacles[-1].type}")
    expect(lambda: s.draw_panel.selected_index() == n - 1, what="selected again")
    tab.keyboard.press("Delete")
    expect(lambda: len(s.scenario.obstacles) == n - 1, what="the selected obstacle deleted by the key")
    expect(lambda: s.latest.done and s.latest.scenario == s.scenario, what="the re-plan")
    # Backspace too, with the focus on the page (nothing selected now: the page says so, nothing goes).
    tab.evaluate("document.activeElement && document.activeElement.blur()")
    tab.keyboard.press("Backspace")
    expect(lambda: "nothing is selected" in error_line(tab), what="the message")
    assert len(s.scenario.obstacles) == n - 1
    choose(tab, "Selected", "1: " + s.scenario.obstacles[0].type)
    tab.evaluate("document.activeElement && document.activeElement.blur()")
    tab.keyboard.press("Backspace")
    expect(lambda: len(s.scenario.obstacles) == n - 2, what="deleted by Backspace")
    s.undo()
    s.undo()
    expect(lambda: len(s.scenario.obstacles) == n, what="undo brings both back")
    tab.get_by_role("tab", name="View", exact=True).click()
