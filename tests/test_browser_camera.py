"""The default camera and Reset view in a real headless Chromium: the map framed clear of the panels on a
Retina screen (devicePixelRatio 2, viser drawing as it does for a user, no ``fixedDpr``) as at ratio 1 (issue
23).

Checked from pixels: the start and goal markers' colours where the browser's own camera puts them, left of the
control panel and above the View panel.
Screenshots (in CSS pixels) go to ``test-artifacts/``.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from PIL import Image
from support import ARTIFACTS, expect, need_chromium, open_tab, serving, session, settle
from test_browser_view import colour_near, show

from app.camera import PANEL_PX, VIEW_PANEL_PX, camera_pose, css_size, project
from app.colours import GOAL_RGB, START_RGB
from app.landscape import height_scale
from app.scene import MARKER_FRACTION
from app.server import App

W, H = 1280, 800

need_chromium()

from playwright.sync_api import Page  # noqa: E402


@pytest.fixture(scope="module")
def served() -> Iterator[App]:
    with serving("paper-static") as app:
        yield app


def css_shot(page: Page, name: str) -> np.ndarray:
    """A screenshot in CSS pixels (a Retina page's too), as RGB values (int16)."""
    path = ARTIFACTS / name
    page.screenshot(path=str(path), scale="css")
    return np.asarray(Image.open(path).convert("RGB"), dtype=np.int16)


def to_screen(s: Any, points: Any) -> np.ndarray:
    """World points to CSS pixels with the camera the browser reported."""
    cam = s.client.camera
    return project(cam.position, cam.look_at, cam.up_direction, cam.fov, W, H, np.atleast_2d(points))


def framed(s: Any) -> None:
    """Wait until the browser reports its camera where Reset view puts it, framed in CSS pixels."""
    cam = s.client.camera

    def there() -> bool:
        want, _ = camera_pose(s.scenario, *css_size(cam, s.canvas_scale), float(cam.fov))
        return bool(np.allclose(cam.position, want, atol=0.02 * s.scenario.bounds.size))

    expect(there, what="the framed view")


def clear_of_the_panels(p: np.ndarray) -> bool:
    x, y = p
    under_view_panel = x < 12 + VIEW_PANEL_PX[0] and y > H - 12 - VIEW_PANEL_PX[1]
    return bool(0 < x < W - PANEL_PX and 0 < y < H and not under_view_panel)


def assert_markers_show(s: Any, page: Page, name: str) -> None:
    page.mouse.move(W // 2, 30)
    settle(page)
    img = css_shot(page, name)
    assert img.shape[:2] == (H, W)
    field = s.latest.field
    r = MARKER_FRACTION * s.scenario.bounds.size
    for what, xy, rgb in (("start", s.scenario.start, START_RGB), ("goal", s.scenario.goal, GOAL_RGB)):
        z = max(float(field.node_energy(np.array([xy]))[0]) * height_scale(field), 0.0) + r
        centre = to_screen(s, [(xy[0], xy[1], z)])[0]
        assert clear_of_the_panels(centre), f"{name}: the {what} marker at {centre.round()} is under a panel"
        assert colour_near(img, centre, rgb, r=5, tol=70), f"{name}: the {what} marker's colour shows"


@pytest.mark.parametrize("scale", [2, 1])
def test_start_and_goal_show_clear_of_the_panels_at_every_pixel_ratio(browser: Any, served: App, scale: int) -> None:
    ctx = {"viewport": {"width": W, "height": H}, "device_scale_factor": scale}
    with open_tab(browser, served, fixed_dpr=False, **ctx) as tab:
        s = session(served)
        assert tab.evaluate("window.devicePixelRatio") == scale
        assert s.canvas_scale == pytest.approx(scale), "the canvas's pixels per CSS pixel, measured"
        show(s, tab, "paper-static")
        framed(s)  # as the tab opened
        assert_markers_show(s, tab, f"camera-dpr{scale}-load.png")
        s.client.camera.position = (30.0, -40.0, 5.0)  # turned away, then back
        tab.get_by_role("button", name="Reset view", exact=True).click()
        framed(s)
        assert_markers_show(s, tab, f"camera-dpr{scale}-reset.png")
