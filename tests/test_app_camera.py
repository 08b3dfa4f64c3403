"""Framing the map (app/camera.py) in CSS pixels whatever the screen's pixel ratio (issue 23), and a SLAM map's
known cells rather than its whole image, drawn with its unknown cells flat (issue 21, item 5)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import viser
from support import free_port, wait_for
from websockets.sync.client import connect
from websockets.typing import Subprotocol

from app import camera, landscape
from app.server import App
from app.wsclient import camera_message
from fds_core.energy import EnergyField
from fds_core.scenario import load_scenario, scenario_from_map

TB3 = Path(__file__).parent / "data" / "maps" / "tb3_sandbox.yaml"
FOV = math.radians(75)


def on_screen(sc, pos, look, w: int, h: int, z: float = 0.0) -> np.ndarray:
    """The drawn map's four corners at height ``z`` on a ``w`` × ``h`` view from ``pos`` towards ``look``."""
    b = landscape.drawn_bounds(sc)
    corners = np.array([[x, y, z] for x in (b.xmin, b.xmax) for y in (b.ymin, b.ymax)])
    return camera.project(pos, look, (0, 0, 1), FOV, w, h, corners)


def clear_of_the_panels(px: np.ndarray, w: int, h: int) -> bool:
    return bool(
        (px[:, 0] > 0).all()
        and (px[:, 0] < w - camera.PANEL_PX).all()
        and (px[:, 1] > 0).all()
        and (px[:, 1] < h - camera.VIEW_PANEL_PX[1]).all()
    )


# -- the page's size ---------------------------------------------------------------------------------------
def test_the_pages_cookie_is_read_and_anything_else_is_ignored() -> None:
    assert camera.parse_page_size("1280x800@2") == camera.PageSize(1280, 800, 2.0)
    assert camera.parse_page_size("1920x1080@1.25") == camera.PageSize(1920, 1080, 1.25)
    for bad in (None, "", "1280x800", "1280x800@", "x800@2", "1280x800@2; x", "50x800@1", "1280x800@9", "a@b"):
        assert camera.parse_page_size(bad) is None, bad


def test_the_canvas_scale_is_measured_and_falls_back_to_the_pages_ratio() -> None:
    page = camera.PageSize(1280, 800, 2.0)
    assert camera.canvas_scale(page, 2560, 1600) == 2.0  # a Retina screen at viser's full resolution
    assert camera.canvas_scale(page, 1920, 1200) == 1.5  # viser's adaptive factor already lowered
    assert camera.canvas_scale(camera.PageSize(1280, 800, 1.0), 1280, 800) == 1.0
    assert camera.canvas_scale(page, 3000, 1000) == 2.0, "another window's size (its aspect): the ratio"
    assert camera.canvas_scale(page, 0, 0) == 2.0
    assert camera.canvas_scale(None, 2560, 1600) == 1.0, "no page script (not a browser): as reported"


def test_a_retina_canvas_is_framed_as_its_css_size_and_a_lower_resolution_later_errs_inwards() -> None:
    sc = load_scenario("paper-static")
    css = camera.camera_pose(sc, 1280, 800, FOV)
    cam = type("Cam", (), {"image_width": 2560, "image_height": 1600, "fov": FOV})()
    assert camera.css_size(cam, 2.0) == (1280, 800)
    # Framed as the device pixels say, the map runs under the control panel of the real (CSS) window.
    dev = camera.camera_pose(sc, 2560, 1600, FOV)
    assert not clear_of_the_panels(on_screen(sc, *dev, 1280, 800), 1280, 800)
    assert clear_of_the_panels(on_screen(sc, *css, 1280, 800), 1280, 800)
    # viser lowers its resolution to 0.75 after the scale was measured: the map is framed smaller, still clear.
    cam.image_width, cam.image_height = 1920, 1200
    later = camera.camera_pose(sc, *camera.css_size(cam, 2.0), FOV)
    assert clear_of_the_panels(on_screen(sc, *later, 1280, 800), 1280, 800)


def test_a_session_frames_in_css_pixels_from_its_handshakes_cookie() -> None:
    app = App(load_scenario("paper-static"), "127.0.0.1", free_port(), max_sessions=2)
    ws = connect(
        f"ws://127.0.0.1:{app.port}",
        subprotocols=[Subprotocol(f"viser-v{viser.__version__}")],
        additional_headers={"Cookie": "other=1; fds_view=1280x800@2"},
        max_size=None,
    )
    try:
        ws.send(camera_message(width=2560, height=1600))
        assert wait_for(lambda: len(app.sessions) == 1)
        s = next(iter(app.sessions.values()))
        assert wait_for(lambda: hasattr(s, "canvas_scale"))
        assert s.canvas_scale == 2.0
        want, look = camera.camera_pose(s.scenario, 1280, 800, 1.0)  # camera_message's fov
        assert np.allclose(s.client.camera.position, want) and np.allclose(s.client.camera.look_at, look)
    finally:
        ws.close()
        app.stop()


# -- a SLAM map -------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tb3():
    return scenario_from_map(TB3)


def test_a_slam_maps_drawn_part_is_its_known_cells_with_a_margin(tb3) -> None:
    grid = tb3.map.grid
    b, d = tb3.bounds, landscape.drawn_bounds(tb3)
    known = ~(grid.unknown & grid.occupied)
    rows, cols = np.flatnonzero(known.any(axis=1)), np.flatnonzero(known.any(axis=0))
    x0, _, _, y1 = grid.cell_bounds(int(cols[0]), int(rows[0]))
    _, y0, x1, _ = grid.cell_bounds(int(cols[-1]), int(rows[-1]))
    assert d.xmin < x0 and d.ymin < y0 and d.xmax > x1 and d.ymax > y1, "every known cell drawn"
    assert d.width < 1.2 * (x1 - x0) and d.height < 1.2 * (y1 - y0), "a margin, not the whole image"
    assert d.size < 0.4 * b.size
    # Unknown cells free: nothing hidden, the whole map drawn; a map without unknown cells, and no map, too.
    free = scenario_from_map(TB3, unknown="free")
    assert landscape.drawn_bounds(free) == free.bounds
    for name in ("office", "paper-static"):
        sc = load_scenario(name)
        assert landscape.drawn_bounds(sc) is sc.bounds


def test_the_default_camera_frames_a_slam_maps_arena(tb3) -> None:
    whole = scenario_from_map(TB3, unknown="free")  # the same map drawn whole: the framing before

    def share(pos, look) -> float:
        """The arena's span on screen along the free view's fuller side, as a fraction of that side."""
        span = np.ptp(on_screen(tb3, pos, look, 1280, 800), axis=0)
        return float(max(span[0] / (1280 - camera.PANEL_PX), span[1] / (800 - camera.VIEW_PANEL_PX[1])))

    for elevation in (camera.ELEVATION, camera.TOP_DOWN):
        pos, look = camera.camera_pose(tb3, 1280, 800, FOV, elevation)
        assert clear_of_the_panels(on_screen(tb3, pos, look, 1280, 800), 1280, 800)
        assert share(pos, look) > 0.4
        assert share(pos, look) > 2.5 * share(*camera.camera_pose(whole, 1280, 800, FOV, elevation))
        for end in (tb3.start, tb3.goal):
            p = camera.project(pos, look, (0, 0, 1), FOV, 1280, 800, np.array([[*end, 0.0]]))[0]
            assert 0 < p[0] < 1280 - camera.PANEL_PX and 0 < p[1] < 800 - camera.VIEW_PANEL_PX[1]


def test_a_slam_maps_unknown_cells_are_drawn_flat_and_grey_and_the_planner_is_unchanged(tb3) -> None:
    field = EnergyField(tb3)
    X, Y, G = landscape.surface_grid(field)
    pts = np.stack([X.ravel(), Y.ravel()], axis=1)
    hidden = landscape.hidden_at(field, pts)
    assert 0.05 < hidden.mean() < 0.9
    assert (G.ravel()[hidden] == 0).all()
    true = field.node_energy(pts)
    assert np.allclose(G.ravel()[~hidden], true[~hidden], rtol=1e-6, atol=1e-9), "elsewhere: the energy"
    grid = tb3.map.grid
    assert all(grid.blocked_at(*p) for p in pts[hidden][::50]), "the planner still keeps out of them"
    mesh = landscape.surface_mesh(field)
    rgba = np.asarray(mesh.visual.vertex_colors)[: len(pts)]
    assert (rgba[hidden, :3] == landscape.UNKNOWN_RGB).all()
    assert np.asarray(mesh.vertices)[: len(pts)][hidden, 2].max() == 0.0
    assert landscape.height_scale(field) == pytest.approx(landscape.HEIGHT_FRACTION * landscape.drawn_bounds(tb3).size)
