"""The default camera and Reset view in a real headless Chromium: the map framed clear of the panels on a
Retina screen (devicePixelRatio 2, viser drawing as it does for a user, no ``fixedDpr``) as at ratio 1 (issue
23), and a SLAM map's arena framed rather than its whole, mostly unknown image (issue 21, item 5).

Checked from pixels: the start and goal markers' colours where the browser's own camera puts them, left of the
control panel and above the View panel; the share of the free view the arena's coloured landscape fills.
Screenshots (in CSS pixels) go to ``test-artifacts/``.
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image
from support import ARTIFACTS, expect, need_chromium, open_tab, session, settle
from test_browser_maps import wait_drawn
from test_browser_view import colour_near, show

from app.camera import PANEL_PX, VIEW_PANEL_PX, camera_pose, css_size, project
from app.colours import GOAL_RGB, START_RGB
from app.landscape import drawn_bounds, grid_height, height_scale, surface_grid
from app.scene import MARKER_FRACTION
from app.server import App

W, H = 1280, 800
TB3 = Path(__file__).parent / "data" / "maps" / "tb3_sandbox"

need_chromium()

from playwright.sync_api import Page  # noqa: E402


def css_shot(page: Page, name: str) -> np.ndarray:
    """A screenshot in CSS pixels (a Retina page's too), as RGB values (int16)."""
    path = ARTIFACTS / name
    page.screenshot(path=str(path), scale="css", timeout=90_000)  # a Retina frame in software WebGL is slow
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


# -- a SLAM map -------------------------------------------------------------------------------------------
def test_a_slam_maps_arena_fills_the_view_and_its_unknown_cells_are_a_grey_floor(
    browser: Any, served: App, tmp_path: Path
) -> None:
    f = tmp_path / "tb3_sandbox.zip"
    with zipfile.ZipFile(f, "w") as z:
        z.write(TB3.with_suffix(".yaml"), "tb3_sandbox.yaml")
        z.write(TB3.with_suffix(".pgm"), "tb3_sandbox.pgm")
    with open_tab(browser, served, viewport={"width": W, "height": H}) as tab:
        s = session(served)
        tab.locator("input[type=file]").set_input_files(str(f))
        expect(lambda: s.scenario.map is not None and s.scenario.map.name == "tb3_sandbox.pgm", what="the upload")
        wait_drawn(s, tab)
        framed(s)
        tab.mouse.move(W // 2, 30)
        settle(tab)
        img = css_shot(tab, "camera-slam-map.png")
        free_view = img[: H - VIEW_PANEL_PX[1] - 12, : W - PANEL_PX]
        saturation = free_view.max(axis=-1) - free_view.min(axis=-1)
        # The arena's floor (the landscape's purple; the unknown floor, the sky and the walls are grey or dark):
        # 9 % of the free view as measured, about 0.8 % when the whole image was framed (its span 0.14 × the
        # free view's width, against 0.48 now).
        coloured = float((saturation > 40).mean())
        assert coloured > 0.05, f"the arena fills {coloured:.1%} of the free view"
        # The known part's floor corners, as the browser's camera shows them, span a good part of the free view.
        b = drawn_bounds(s.scenario)
        corners = to_screen(s, [(x, y, 0.0) for x in (b.xmin, b.xmax) for y in (b.ymin, b.ymax)])
        assert (corners[:, 0] > 0).all() and (corners[:, 0] < W - PANEL_PX).all()
        assert np.ptp(corners[:, 0]) > 0.4 * (W - PANEL_PX)
        # Unknown cells inside the drawn part show as a grey floor, not the walls' saturated plateau: those a
        # surface vertex away from any known cell (off the slope down from a wall) and in sight of the camera.
        grid = s.scenario.map.grid
        hidden = grid.unknown & grid.occupied
        away = hidden.copy()
        for _ in range(4):  # 4 cells: more than a surface vertex's spacing (6.4 m / 160 = 2 cells)
            away[1:] &= away[:-1]
            away[:-1] &= away[1:]
            away[:, 1:] &= away[:, :-1]
            away[:, :-1] &= away[:, 1:]
        cells = np.argwhere(away)
        xy = np.array([grid.cell_center(int(c), int(r)) for r, c in cells[:: max(1, len(cells) // 4000)]])
        inside = (xy[:, 0] > b.xmin) & (xy[:, 0] < b.xmax) & (xy[:, 1] > b.ymin) & (xy[:, 1] < b.ymax)
        xy = xy[inside]
        surface = surface_grid(s.latest.field)
        xy = xy[[in_sight(s, surface, p) for p in xy]]
        px = np.rint(to_screen(s, np.concatenate([xy, np.zeros((len(xy), 1))], axis=1))).astype(int)
        px = px[(px[:, 0] > 0) & (px[:, 0] < W - PANEL_PX) & (px[:, 1] > 0) & (px[:, 1] < H - 250)]
        assert len(px) > 30
        rgb = img[px[:, 1], px[:, 0]]
        grey = (rgb.max(axis=1) - rgb.min(axis=1) < 25) & (rgb.max(axis=1) > 70)
        assert grey.mean() > 0.8, f"{grey.mean():.0%} of the unknown cells in view drawn grey"


def in_sight(s: Any, surface: Any, xy: np.ndarray) -> bool:
    """Whether the floor point ``xy`` is in sight of the camera, no part of the drawn ``surface`` in between."""
    cam = np.asarray(s.client.camera.position, dtype=np.float64)
    t = np.linspace(0.0, 0.97, 200)[:, None]
    line = cam + t * (np.array([xy[0], xy[1], 0.0]) - cam)
    under = grid_height(*surface, line[:, :2]) * height_scale(s.latest.field)
    return bool((line[:, 2] > under + 1e-6).all())
