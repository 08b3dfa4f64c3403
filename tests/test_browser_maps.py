"""Maps in a real headless Chromium (issue 21, item 5) at 1280 x 800: the shipped maps from the Preset menu
with their walls drawn, a MovingAI map through the real upload button, a bad upload's message.

Walls are checked by colour where the browser's own camera puts them: each wall cell's centre, on the drawn
surface, projected with the camera the browser reported, must be near-black (the map's texture multiplies the
landscape's colours), while free cells away from the walls keep the landscape's purple.  Sampled over many
cells, so a marker or the path over a few of them does not matter.  Screenshots go to ``test-artifacts/``.
"""

from __future__ import annotations

import time
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from support import expect, need_chromium, open_tab, session, settle, shot
from test_browser import readout
from test_browser_view import dropdown_value, to_screen
from viser import UploadedFile

from app.landscape import surface_height
from app.server import App
from fds_core.maps import clearance_blocked
from fds_core.maps.images import encode_pgm

W, H = 1280, 800

need_chromium()

from playwright.sync_api import Page  # noqa: E402

# A 40 × 24 MovingAI map: a thick wall (columns 18–21) with a door in rows 10–13, counted from the top.
ROWS = ["." * 18 + ("." if r in (10, 11, 12, 13) else "@") * 4 + "." * 18 for r in range(24)]
DOOR_MAP = "type octile\nheight 24\nwidth 40\nmap\n" + "\n".join(ROWS) + "\n"


@pytest.fixture(scope="module")
def tab(browser: Any, served: App) -> Iterator[Page]:
    with open_tab(browser, served, viewport={"width": W, "height": H}) as pg:
        yield pg


def pick_preset(page: Page, name: str) -> None:
    """Choose ``name`` in the Scenario folder's Preset menu, as a user does (the Dynamic folder's menu is hidden)."""
    box = page.locator(
        'xpath=//label[normalize-space(text())="Preset"]/ancestor::div[contains(@class, "mantine-Flex-root")][1]//input'
    ).locator("visible=true")
    settle(page)  # a page still fading in takes no click
    box.first.click()
    page.get_by_role("option", name=name, exact=True).click()


def error_line(page: Page) -> str:
    lines = [ln for ln in page.inner_text("body").splitlines() if ln.startswith("Error:")]
    return lines[0] if lines else ""


def wait_drawn(s: Any, page: Page) -> None:
    """The plan converged and shown, and the browser's camera reported where the new map framed it."""
    expect(lambda: s.latest is not None and s.latest.done and s.latest.scenario == s.scenario, 90, "the plan")
    expect(lambda: readout(page, "iteration") == str(s.latest.iteration), what="the readouts")
    settle(page)
    expect(lambda: camera_still(s), what="the browser's camera on the new map")


def camera_still(s: Any) -> bool:
    """The camera the browser reports aims inside the map and stays put for half a second."""
    cam = s.client.camera
    before = np.array([*cam.position, *cam.look_at])
    time.sleep(0.5)
    b = s.scenario.bounds
    x, y = cam.look_at[0], cam.look_at[1]
    return bool(np.allclose(before, [*cam.position, *cam.look_at]) and b.contains((x, y)))


def on_screen(s: Any, cells: np.ndarray) -> np.ndarray:
    """Pixel positions of the centres of ``cells`` ((row, col) pairs) on the drawn surface."""
    grid = s.scenario.map.grid
    xy = np.array([grid.cell_center(int(c), int(r)) for r, c in cells])
    z = surface_height(s.latest.field, xy)
    return to_screen(s, np.concatenate([xy, z[:, None]], axis=1))


def darkness(img: np.ndarray, px: np.ndarray, r: int = 1) -> np.ndarray:
    """The darkest brightness (the largest of r, g, b) in a small patch round each pixel position."""
    out = []
    for x, y in np.rint(px).astype(int):
        patch = img[max(0, y - r) : y + r + 1, max(0, x - r) : x + r + 1]
        out.append(patch.max(axis=-1).min() if patch.size else 255)
    return np.array(out)


def sample(cells: np.ndarray, n: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return cells[rng.choice(len(cells), size=min(n, len(cells)), replace=False)]


def assert_walls_drawn(s: Any, img: np.ndarray, name: str) -> None:
    grid = s.scenario.map.grid
    occ = grid.occupied
    # Wall cells off the map's rim (where the surface's skirt drops to the floor) and free cells well away
    # from every wall.
    rim = np.zeros_like(occ)
    rim[[0, -1], :] = rim[:, [0, -1]] = True
    walls = np.argwhere(occ & ~rim)
    far = np.argwhere(~clearance_blocked(grid, 4 * grid.resolution))
    w_px, f_px = on_screen(s, sample(walls, 60)), on_screen(s, sample(far, 60))
    inside = (w_px[:, 0] > 0) & (w_px[:, 0] < 860) & (w_px[:, 1] > 0) & (w_px[:, 1] < 580)  # left of the panels
    assert inside.mean() > 0.8, f"{name}: the map is in view"
    # A wall is drawn near-black from above; where the map-scale T makes it a tall ridge of the energy
    # surface, its lit sides take the landscape's teal-to-yellow: either way not the floor's purple.
    w_rgb = np.array([img[int(y), int(x)] for x, y in np.rint(w_px[inside])])
    walls_drawn = (darkness(img, w_px[inside], r=2) < 60) | (w_rgb[:, 2] <= w_rgb[:, 1] + 40)
    dark_free = (darkness(img, f_px, r=0) < 60).mean()
    assert walls_drawn.mean() > 0.8, f"{name}: {walls_drawn.mean():.0%} of wall cells drawn as walls"
    assert dark_free < 0.2, f"{name}: {dark_free:.0%} of free cells near-black"
    free_rgb = np.array([img[int(y), int(x)] for x, y in np.rint(f_px)])
    purple = (free_rgb[:, 2] > free_rgb[:, 1] + 40).mean()
    assert purple > 0.6, f"{name}: the free floor keeps the landscape's colour ({purple:.0%} purple)"


@pytest.mark.parametrize("name", ["office", "warehouse"])
def test_a_map_preset_from_the_menu_shows_its_walls(tab: Page, served: App, name: str) -> None:
    s = session(served)
    pick_preset(tab, name)
    expect(lambda: s.scenario.name == name and s.scenario.map is not None, what="the preset")
    wait_drawn(s, tab)
    assert dropdown_value(tab, "Preset") == name
    img = shot(tab, f"map-{name}.png")
    assert_walls_drawn(s, img, name)
    assert readout(tab, "collision-free") == "yes"


def test_a_movingai_map_through_the_upload_button(tab: Page, served: App, tmp_path: Path) -> None:
    s = session(served)
    f = tmp_path / "door.map"
    f.write_text(DOOR_MAP)
    tab.locator("input[type=file]").set_input_files(str(f))
    expect(lambda: s.scenario.map is not None and s.scenario.map.name == "door.map", what="the upload")
    wait_drawn(s, tab)
    assert "from file door.map" in tab.inner_text("body")
    assert dropdown_value(tab, "Preset") == "door (file)"
    img = shot(tab, "map-upload.png")
    assert_walls_drawn(s, img, "door.map")
    assert readout(tab, "collision-free") == "yes", "through the door"


def test_a_ros_map_zip_through_the_upload_button(tab: Page, served: App, tmp_path: Path) -> None:
    s = session(served)
    px = np.full((24, 40), 254, np.uint8)
    px[:, 18:22] = 0
    px[10:14, 18:22] = 254  # the door
    yaml = "image: door.pgm\nresolution: 0.1\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    f = tmp_path / "door-ros.zip"
    with zipfile.ZipFile(f, "w") as z:
        z.writestr("door.yaml", yaml)
        z.writestr("door.pgm", encode_pgm(px))
    tab.locator("input[type=file]").set_input_files(str(f))
    expect(lambda: s.scenario.map is not None and s.scenario.map.name == "door.pgm", what="the upload")
    assert s.scenario.map.grid.resolution == 0.1 and s.scenario.bounds.xmax == pytest.approx(4.0)
    wait_drawn(s, tab)
    assert "from file door-ros.zip" in tab.inner_text("body")
    assert_walls_drawn(s, shot(tab, "map-upload-zip.png"), "door-ros.zip")


def test_a_start_dragged_into_a_wall_stops_short_and_its_gizmo_comes_back(tab: Page, served: App) -> None:
    s = session(served)
    s.load_file(UploadedFile("door.map", DOOR_MAP.encode()))
    wait_drawn(s, tab)
    sx, sy = s.scenario.start
    arm = 0.6 * 0.12 * s.scenario.bounds.size  # a point on the start gizmo's x arrow
    a = to_screen(s, (sx + arm, sy, 0.0))[0]
    b = to_screen(s, (20.0 + arm, sy, 0.0))[0]  # the gizmo's centre dropped at x = 20: in the wall
    tab.mouse.move(*a)
    tab.mouse.down()
    for k in range(1, 13):
        tab.mouse.move(*(a + (b - a) * k / 12))
    tab.mouse.up()
    expect(lambda: "is in an occupied cell of door.map" in error_line(tab), what="the refusal")
    x, y = s.scenario.start
    assert sx < x < 18.0 and y == pytest.approx(sy, abs=0.05), "moved up to the wall, not into it"
    gizmo = s.obstacles_panel.gizmos["start"]
    expect(lambda: np.allclose(gizmo.position[:2], (x, y)), what="the gizmo back at the start")
    expect(lambda: s.latest.done and s.latest.scenario == s.scenario, what="the plan from there")
    shot(tab, "map-start-refused.png")


def test_a_bad_map_upload_shows_its_message_and_keeps_the_map(tab: Page, served: App, tmp_path: Path) -> None:
    s = session(served)
    before = s.scenario
    f = tmp_path / "cut.map"
    f.write_text(DOOR_MAP[: DOOR_MAP.index("\n", 400)])  # cut off after a few rows
    tab.locator("input[type=file]").set_input_files(str(f))
    expect(lambda: "not loaded: cut.map: map:" in error_line(tab), what="the message")
    assert "(file truncated)" in error_line(tab)
    assert s.scenario is before
    shot(tab, "map-bad-upload.png")
