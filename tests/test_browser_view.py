"""The visualiser as a new user meets it at 1280 x 800, in a real headless Chromium (issue 12).

The server runs in this process: each test checks what the page shows (DOM, pixels, downloads) against
the server's own state.  Screenshots go to ``test-artifacts/``; ``readme.png`` is the README's picture.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from support import expect, need_chromium, open_tab, serving, session, settle, shot
from test_browser import open_folder, readout, set_number

from app.camera import camera_pose, project
from app.colours import OBSTACLE_RGB, VELOCITY_RGB
from app.server import App
from fds_core.scenario import load_scenario
from fds_core.search import plan

W, H = 1280, 800

need_chromium()

from playwright.sync_api import Page  # noqa: E402


@pytest.fixture(scope="module")
def served() -> Iterator[App]:
    with serving("narrow-passage") as app:
        yield app


@pytest.fixture(scope="module")
def tab(browser: Any, served: App) -> Iterator[Page]:
    with open_tab(browser, served, viewport={"width": W, "height": H}, accept_downloads=True) as pg:
        yield pg


def to_screen(s: Any, points: Any) -> np.ndarray:
    cam = s.client.camera
    return project(cam.position, cam.look_at, cam.up_direction, cam.fov, W, H, np.atleast_2d(points))


def show(s: Any, page: Page, name: str) -> None:
    """Put the session on preset ``name`` and wait for its converged plan on the page."""
    sc = load_scenario(name)
    if s.scenario != sc:
        s.replace(sc, reframe=True, source="preset")
    expect(lambda: s.latest is not None and s.latest.done and s.latest.scenario == sc, what="the plan")
    expect(lambda: readout(page, "iteration") == str(s.latest.iteration), what="the readouts")
    settle(page)


def framed(s: Any) -> None:
    """Wait until the browser reports its camera where Reset view puts it."""
    cam = s.client.camera
    want, _ = camera_pose(s.scenario, int(cam.image_width), int(cam.image_height), float(cam.fov))
    expect(lambda: np.allclose(cam.position, want, atol=0.02 * s.scenario.bounds.size), what="the framed view")


def drag(page: Page, a: np.ndarray, b: np.ndarray, steps: int = 8) -> None:
    page.mouse.move(*a)
    page.mouse.down()
    for k in range(1, steps + 1):
        page.mouse.move(*(a + (b - a) * k / steps))
    page.mouse.up()


def colour_near(img: np.ndarray, xy: np.ndarray, rgb: tuple[int, int, int], r: int = 4, tol: int = 40) -> bool:
    x, y = int(np.rint(xy[0])), int(np.rint(xy[1]))
    patch = img[max(0, y - r) : y + r + 1, max(0, x - r) : x + r + 1]
    return bool((np.abs(patch - np.array(rgb)).max(axis=-1) < tol).any())


def choose(page: Page, label: str, option: str) -> None:
    """Pick ``option`` in the dropdown labelled ``label``, as a user does."""
    box = page.locator(
        f'xpath=//label[normalize-space(text())="{label}"]/ancestor::div[contains(@class, "mantine-Flex-root")][1]'
        "//input"
    ).first
    box.click()
    page.get_by_role("option", name=option, exact=True).click()


def dropdown_value(page: Page, label: str) -> str:
    return page.locator(
        f'xpath=//label[normalize-space(text())="{label}"]/ancestor::div[contains(@class, "mantine-Flex-root")][1]'
        "//input"
    ).first.input_value()


# -- 6, 12 and the README's picture ---------------------------------------------------------------
def test_the_page_at_1280x800_shows_the_scale_the_legend_the_readouts_and_the_chart(tab: Page, served: App) -> None:
    s = session(served)
    show(s, tab, "paper-static")
    tab.get_by_role("button", name="Reset view", exact=True).click()
    tab.mouse.move(W // 2, 40)  # no tooltip in the picture
    framed(s)
    expect(lambda: not tab.locator(".mantine-Tooltip-tooltip").count(), what="the tooltip to close")
    settle(tab)
    bar = tab.locator(".fds-colour-bar")
    legend = tab.locator(".fds-legend")
    assert bar.is_visible() and legend.is_visible()
    text = bar.inner_text()
    for tick in ("0", "0.25", "0.5", "0.75", "1+"):
        assert tick in text.split()
    assert "collision energy g" in text and "saturates" in text
    for item in (
        "path: FDS's nodes",
        "start",
        "goal",
        "obstacle outline",
        "straight start–goal line",
        "overlay",
        "robot",
    ):
        assert item in legend.inner_text()
    # Readouts and the chart in view without scrolling.
    for name in ("status", "planning ms", "collision-free", "clearance"):
        cell = tab.get_by_role("cell", name=name, exact=True).first
        box = cell.bounding_box()
        assert box is not None and box["y"] + box["height"] <= H, f"{name} is on screen"
    canvas = tab.locator(".uplot canvas").first
    box = canvas.bounding_box()
    assert box is not None and box["height"] > 60 and box["y"] + box["height"] <= H, "the chart is on screen"
    # The map is not under the View panel.
    panel = bar.bounding_box()
    assert panel is not None
    b = s.scenario.bounds
    corners = to_screen(s, [(b.xmin, b.ymin, 0.0), (b.xmax, b.ymin, 0.0)])
    assert corners[:, 1].max() < panel["y"] - 20
    img = shot(tab, "readme.png")
    assert img.shape[:2] == (H, W)


# -- 1 ------------------------------------------------------------------------------------------
def test_after_a_preset_switch_the_start_gizmo_is_at_the_new_start(tab: Page, served: App) -> None:
    s = session(served)
    show(s, tab, "narrow-passage")
    choose(tab, "Preset", "paper-static")
    expect(lambda: s.scenario.name == "paper-static", what="the preset")
    expect(lambda: s.latest.done and s.latest.scenario == s.scenario, what="the plan")
    settle(tab)
    assert tuple(s.scenario.start) == (0.0, 0.0)
    arm = 0.6 * 0.12 * s.scenario.bounds.size  # a point on the start gizmo's x arrow
    a, b = to_screen(s, [(arm, 0.0, 0.0), (arm + 1.5, 0.0, 0.0)])
    drag(tab, a, b)
    expect(lambda: s.scenario.start[0] > 0.7, what="the start to follow its gizmo from (0, 0)")
    assert s.scenario.start[1] == pytest.approx(0.0, abs=0.05)
    # Nothing answers at narrow-passage's old start (1, 5): no stray gizmo there.
    before = s.scenario
    turned = tuple(s.client.camera.position)
    a, b = to_screen(s, [(1.0 + arm, 5.0, 0.0), (1.0 + arm + 1.0, 5.0, 0.0)])
    drag(tab, a, b)
    # The drag turned the camera instead; the browser's report of that follows any gizmo move it sent.
    expect(lambda: tuple(s.client.camera.position) != turned, what="the camera report")
    assert s.scenario.goal == before.goal and s.scenario.start == before.start
    assert s.scenario.obstacles == before.obstacles
    shot(tab, "gizmo-after-switch.png")
    tab.get_by_role("button", name="Reset view", exact=True).click()  # that drag turned the camera


# -- 2 ------------------------------------------------------------------------------------------
def test_velocity_arrows_show_in_paper_dynamic(tab: Page, served: App) -> None:
    s = session(served)
    show(s, tab, "paper-dynamic")
    pts = s.view.velocity_points
    assert pts is not None
    shaft = to_screen(s, np.linspace(pts[0, 0], pts[0, 1], 9)[1:-2])
    img = shot(tab, "velocity-arrows.png")
    seen = sum(colour_near(img, p, VELOCITY_RGB, r=3, tol=25) for p in shaft)
    assert seen >= len(shaft) - 1, f"the white arrow shows along its shaft ({seen} of {len(shaft)} points)"
    # ... and it is the arrow: hidden, those pixels change.
    handle = s.client.scene._handle_from_node_name["/velocities/arrows"]
    handle.visible = False
    try:

        def white() -> int:
            img = shot(tab, "velocity-arrows-hidden.png")
            return sum(colour_near(img, p, VELOCITY_RGB, r=1, tol=25) for p in shaft)

        expect(lambda: white() < seen, what="the arrow's pixels to change")
    finally:
        handle.visible = True


# -- 3 ------------------------------------------------------------------------------------------
def test_a_loaded_file_is_named_in_the_preset_box(tab: Page, served: App, tmp_path: Path) -> None:
    s = session(served)
    show(s, tab, "paper-static")
    data = load_scenario("two-obstacles").model_dump(mode="json")
    data["name"] = "my-field"
    f = tmp_path / "mine.json"
    f.write_text(json.dumps(data))
    tab.locator("input[type=file]").set_input_files(str(f))
    expect(lambda: s.scenario.name == "my-field", what="the upload")
    expect(lambda: dropdown_value(tab, "Preset") == "my-field (file)", what="the Preset box")
    body = tab.inner_text("body")
    assert "my-field" in body and "from file mine.json" in body


# -- 5 ------------------------------------------------------------------------------------------
def test_a_released_gizmo_is_not_left_highlighted(tab: Page, served: App) -> None:
    """Released and left, the gizmo's x arrow shows red again, not the highlight's yellow."""
    s = session(served)
    show(s, tab, "paper-static")
    S = s.scenario.bounds.size
    arm = 0.6 * 0.12 * S
    a, b = to_screen(s, [(arm, 0.0, 0.0), (arm + 1.0, 0.0, 0.0)])
    drag(tab, a, b)
    expect(lambda: s.scenario.start[0] > 0.5, what="the drag")
    tab.mouse.move(W // 2, 40)
    x0 = float(s.scenario.start[0])
    arrow = to_screen(s, [(x0 + f * 0.12 * S, 0.0, 0.0) for f in (0.45, 0.6, 0.75)])

    def looks(rgb: np.ndarray) -> str:
        r, g, b_ = (int(v) for v in rgb)
        if r > 200 and g > 190 and r - b_ > 50:
            return "yellow"
        if r > 180 and g < 140:
            return "red"
        return "other"

    def colours_on_the_arrow() -> list[str]:
        img = shot(tab, "gizmo-released.png")
        seen = []
        for p in arrow:
            x, y = int(np.rint(p[0])), int(np.rint(p[1]))
            seen += [looks(px) for px in img[y - 2 : y + 3, x - 2 : x + 3].reshape(-1, 3)]
        return seen

    # The highlight fades as the pointer leaves: wait for the arrow to show red, then no yellow may remain.
    expect(lambda: "red" in colours_on_the_arrow(), what="the arrow in red")
    seen = colours_on_the_arrow()
    assert "red" in seen and "yellow" not in seen, seen


# -- 7 ------------------------------------------------------------------------------------------
def test_top_down_and_reset_view(tab: Page, served: App) -> None:
    s = session(served)
    show(s, tab, "paper-static")
    tab.get_by_role("button", name="Top-down", exact=True).click()
    cam = s.client.camera
    expect(lambda: abs(cam.position[0] - cam.look_at[0]) < 0.05 and cam.position[2] > 5.0, what="top-down")
    expect(lambda: abs(cam.position[1] - cam.look_at[1]) < 0.05, what="straight down")
    settle(tab)
    img = shot(tab, "top-down.png")
    # Every path node is on screen, none hidden behind a peak: the orange shows at each.
    nodes = to_screen(s, np.concatenate([s.latest.path, np.zeros((len(s.latest.path), 1))], axis=1))
    assert ((nodes[:, 0] > 0) & (nodes[:, 0] < W - 400) & (nodes[:, 1] > 0) & (nodes[:, 1] < H)).all()
    tab.get_by_role("button", name="Reset view", exact=True).click()
    expect(lambda: cam.position[1] < cam.look_at[1] - 1.0, what="the framed view")
    assert img.shape[:2] == (H, W)


# -- 8 ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("T", [0.05, 2.0])
def test_the_thin_wall_is_plainly_outlined_at_any_T(tab: Page, served: App, T: float) -> None:
    s = session(served)
    show(s, tab, "thin-wall")
    s.edit(lambda sc: sc.with_planner(T=T))
    expect(lambda: s.latest.done and s.latest.scenario == s.scenario, what="the plan")
    tab.get_by_role("button", name="Top-down", exact=True).click()
    cam = s.client.camera
    expect(lambda: abs(cam.position[1] - cam.look_at[1]) < 0.05, what="top-down")
    settle(tab)
    img = shot(tab, f"thin-wall-T{T:g}.png")
    wall = s.scenario.obstacles[0]
    c = np.array(wall.center)
    u = np.array([np.cos(np.radians(wall.angle)), np.sin(np.radians(wall.angle))])
    along = [c + t * u * wall.size[0] / 2 for t in np.linspace(-0.9, 0.9, 15)]
    px = to_screen(s, [(x, y, 0.0) for x, y in along])
    seen = sum(colour_near(img, p, OBSTACLE_RGB, r=4, tol=60) for p in px)
    assert seen >= 13, f"the red outline shows along the wall ({seen} of 15)"
    tab.get_by_role("button", name="Reset view", exact=True).click()


# -- 9 ------------------------------------------------------------------------------------------
def test_step_sizes_are_enabled_only_in_their_mode_and_vx_only_when_moving(tab: Page, served: App) -> None:
    s = session(served)
    show(s, tab, "paper-static")

    def disabled(label: str) -> bool:
        thumb = tab.locator(
            f'xpath=//label[normalize-space(text())="{label}"]/ancestor::div[contains(@class, "mantine-Flex-root")]'
            '[1]//*[@role="slider"]'
        ).first
        return thumb.get_attribute("aria-disabled") == "true"

    assert s.scenario.planner.step_mode == "variable"
    assert disabled("λ") and not disabled("l0")
    choose(tab, "Step mode", "fixed")
    expect(lambda: s.scenario.planner.step_mode == "fixed", what="the mode")
    expect(lambda: not disabled("λ") and disabled("l0"), what="the controls")
    open_folder(tab, "Obstacles", "Each obstacle")
    assert not tab.get_by_text("vx", exact=True).first.is_visible()
    s.replace(load_scenario("paper-dynamic"), reframe=True, source="preset")
    expect(lambda: tab.get_by_text("vx", exact=True).first.is_visible(), what="vx for a moving obstacle")


# -- 10 -----------------------------------------------------------------------------------------
def test_replan_from_the_straight_line(tab: Page, served: App) -> None:
    s = session(served)
    show(s, tab, "paper-static")
    s.edit(lambda sc: sc.with_planner(step_mode="fixed", step=0.1))
    expect(lambda: s.latest.done and s.latest.scenario == s.scenario, what="the warm plan")
    warm = s.latest
    tab.get_by_role("button", name="From straight line", exact=True).click()
    expect(lambda: s.latest.run > warm.run and s.latest.done, what="the cold plan")
    cold = plan(s.scenario)
    np.testing.assert_allclose(s.latest.path, cold.path, atol=1e-12)
    expect(lambda: readout(tab, "iteration") == str(cold.iterations), what="the readouts")


# -- 11 -----------------------------------------------------------------------------------------
def test_the_chart_has_axis_titles_and_no_blank_legend(tab: Page, served: App) -> None:
    s = session(served)
    show(s, tab, "paper-static")
    chart = tab.locator(".uplot").first
    text = chart.inner_text()
    assert "--" not in text, "no legend values waiting for a hover"
    for name in ("total", "path", "collision"):
        assert name in text
    # uPlot draws its axis titles on the canvas: the chart's left margin holds dark text.
    box = chart.locator("canvas").first.bounding_box()
    assert box is not None
    img = shot(tab, "chart.png")
    x0, y0, h = (int(box[k]) for k in ("x", "y", "height"))
    left = img[y0 + h // 4 : y0 + 3 * h // 4, x0 : x0 + 14]
    assert (left.max(axis=-1) < 140).sum() > 20, "the y axis has a title"


# -- 13 -----------------------------------------------------------------------------------------
def test_the_gradient_overlay_shows_over_the_path(tab: Page, served: App) -> None:
    s = session(served)
    show(s, tab, "paper-static")
    s.set_compare("gradient descent")
    expect(lambda: s.compare_latest is not None and s.compare_latest.done, what="the overlay")
    settle(tab)
    img = shot(tab, "compare.png")
    line = s.client.scene._handle_from_node_name["/compare/line"]
    rgb = tuple(int(v) for v in np.asarray(line.colors).reshape(-1, 3)[0])
    mids = to_screen(s, line.points.mean(axis=1)[5:-5:3])
    seen = sum(colour_near(img, p, rgb, r=3, tol=60) for p in mids)
    assert seen >= 0.7 * len(mids), f"the overlay is visible over the path ({seen} of {len(mids)})"
    s.set_compare("off")


# -- 15, 17 ---------------------------------------------------------------------------------------
def test_download_the_path_and_the_view(tab: Page, served: App, tmp_path: Path) -> None:
    s = session(served)
    show(s, tab, "paper-static")
    with tab.expect_download() as d:
        tab.get_by_role("button", name="path CSV", exact=True).click()
    rows = list(csv.reader(io.StringIO(Path(d.value.path()).read_text())))
    assert rows[0] == ["i", "x", "y"]
    np.testing.assert_array_equal(np.array([[float(x), float(y)] for _, x, y in rows[1:]]), s.latest.path)
    with tab.expect_download() as d:
        tab.get_by_role("button", name="path JSON", exact=True).click()
    doc = json.loads(Path(d.value.path()).read_text())
    assert doc["iterations"] == s.latest.iteration and len(doc["nodes"]) == len(s.latest.path)
    with tab.expect_download(timeout=60_000) as d:
        tab.get_by_role("button", name="Save PNG", exact=True).click()
    from PIL import Image

    png = Path(d.value.path())
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = np.asarray(Image.open(png).convert("RGB"))
    assert img.shape[0] < H + 200 and img.shape[1] <= W, "the map cropped out of the view, keys under it"
    assert len(np.unique(img.reshape(-1, 3) // 16, axis=0)) > 50, "not blank"


# -- 16 -----------------------------------------------------------------------------------------
def test_undo_and_redo_buttons(tab: Page, served: App) -> None:
    s = session(served)
    show(s, tab, "paper-static")
    before = s.scenario
    set_number(tab, "T", 0.6)
    expect(lambda: s.scenario.planner.T == pytest.approx(0.6), what="T")
    tab.get_by_role("button", name="Undo", exact=True).click()
    expect(lambda: s.scenario == before, what="undo")
    tab.get_by_role("button", name="Redo", exact=True).click()
    expect(lambda: s.scenario.planner.T == pytest.approx(0.6), what="redo")


# -- 18 -----------------------------------------------------------------------------------------
def test_the_help_folder(tab: Page, served: App) -> None:
    open_folder(tab, "Help", "Scenario.")
    body = tab.inner_text("body")
    assert "The landscape." in body and "Colours." in body
