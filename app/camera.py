"""Framing the map: where a client's camera stands so the whole map shows left of the control panel and
above the View panel, and the projection that checks it (three.js's perspective camera).

Framing is in CSS pixels, the panels' unit.  viser's client reports its canvas in drawing pixels: CSS pixels
× devicePixelRatio × its adaptive factor (0.75–1, lowered when frames come slowly).  The page's
``static/view.js`` keeps the window's CSS size in a cookie that the websocket's handshake carries; with the
first camera report of the same connection it gives the canvas's pixels per CSS pixel (:func:`canvas_scale`),
which later framings divide the canvas's size by.  The adaptive factor only falls below its value at
connection (1), so a later framing errs towards a smaller part of the view, never under the panels.

On a map with unknown cells the camera frames the known cells (:func:`app.landscape.drawn_bounds`).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
import viser
from numpy.typing import ArrayLike

from fds_core.scenario import Scenario

from . import viser_adapter
from .landscape import HEIGHT_FRACTION, drawn_bounds

#: The control panel's width in pixels (viser's "large" panel), kept clear when framing the map.
PANEL_PX = 400
#: The floating View panel (colour bar, legend, camera buttons) at the canvas's bottom left: width, height.
VIEW_PANEL_PX = (400, 195)
#: The camera looks down at this angle above the horizon: steep enough that a peak seldom hides the path.
ELEVATION = math.radians(55)
#: The top-down (2-D) view: straight down, but not exactly, so "up" on screen stays +y.
TOP_DOWN = math.radians(89.9)
#: The cookie ``static/view.js`` keeps: ``<width>x<height>@<ratio>``, the window in CSS pixels and the drawing's
#: pixels per CSS pixel (viser's ``fixedDpr`` when the address sets it, else devicePixelRatio).
VIEW_COOKIE = "fds_view"
_VIEW_RE = re.compile(r"(\d{2,5})x(\d{2,5})@(\d{1,2}(?:\.\d{1,6})?)")
#: How far the canvas's aspect may stray from the window's for the cookie to be this tab's (it is shared
#: by a browser's tabs, and a tab that reconnects may carry another window's size).
ASPECT_TOLERANCE = 0.03


@dataclass(frozen=True)
class PageSize:
    """A browser window as ``static/view.js`` reports it: CSS pixels, and drawing pixels per CSS pixel."""

    width: int
    height: int
    ratio: float


def parse_page_size(text: str | None) -> PageSize | None:
    """The cookie's value read, or None when absent or not of its form (100–20000 px a side, ratio 0.25–8)."""
    m = _VIEW_RE.fullmatch(text or "")
    if m is None:
        return None
    w, h, r = int(m[1]), int(m[2]), float(m[3])
    if not (100 <= w <= 20000 and 100 <= h <= 20000 and 0.25 <= r <= 8):
        return None
    return PageSize(w, h, r)


def canvas_scale(page: PageSize | None, image_width: int, image_height: int) -> float:
    """The canvas's drawing pixels per CSS pixel: measured (the canvas's width over the window's) when the two
    agree in aspect, else the page's ratio; 1 without a page (a client that is not a browser)."""
    if page is None:
        return 1.0
    if image_width > 0 and image_height > 0:
        aspect, page_aspect = image_width / image_height, page.width / page.height
        scale = image_width / page.width
        if abs(aspect / page_aspect - 1) <= ASPECT_TOLERANCE and 0.2 <= scale <= 8:
            return scale
    return page.ratio


def client_scale(client: viser.ClientHandle) -> float:
    """:func:`canvas_scale` of a client at its connection (its handshake's cookie, its first camera report)."""
    page = parse_page_size(viser_adapter.client_cookie(client, VIEW_COOKIE))
    cam = client.camera
    return canvas_scale(page, int(getattr(cam, "image_width", 0) or 0), int(getattr(cam, "image_height", 0) or 0))


def project(
    position: ArrayLike, look_at: ArrayLike, up: ArrayLike, fov: float, width: int, height: int, points: np.ndarray
) -> np.ndarray:
    """World points (n, 3) to pixel coordinates (n, 2) for a three.js perspective camera (vertical fov)."""
    pos, look, upv = (np.asarray(v, dtype=np.float64) for v in (position, look_at, up))
    f = look - pos
    f /= np.linalg.norm(f)
    r = np.cross(f, upv)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    d = np.asarray(points, dtype=np.float64) - pos
    xc, yc, zc = d @ r, d @ u, d @ f
    t = math.tan(fov / 2)
    px = (xc / (zc * t * width / height) + 1) / 2 * width
    py = (1 - yc / (zc * t)) / 2 * height
    return np.stack([px, py], axis=1)


Vec3 = tuple[float, float, float]


def camera_pose(sc: Scenario, width: int, height: int, fov: float, elevation: float = ELEVATION) -> tuple[Vec3, Vec3]:
    """A camera position and aim that show the whole map (its :func:`~app.landscape.drawn_bounds`), its energy
    peaks included, left of the panel; ``width`` and ``height`` in CSS pixels."""
    b = drawn_bounds(sc)
    s = b.size
    cx, cy = (b.xmin + b.xmax) / 2, (b.ymin + b.ymax) / 2
    top = HEIGHT_FRACTION * s
    corners = np.array([[x, y, z] for x in (b.xmin, b.xmax) for y in (b.ymin, b.ymax) for z in (0.0, top)])
    free = max(width - PANEL_PX, 0.45 * width)
    margin = 0.06 * min(free, height)
    up = (0.0, 0.0, 1.0)

    def pose(d: float, shift: float) -> tuple[np.ndarray, np.ndarray]:
        look = np.array([cx + shift, cy, 0.0])
        pos = look + d * np.array([0.0, -math.cos(elevation), math.sin(elevation)])
        return pos, look

    def fit(d: float) -> tuple[bool, float]:
        shift = 0.0
        for _ in range(6):  # centre the map in the free part of the view
            pos, look = pose(d, shift)
            px = project(pos, look, up, fov, width, height, corners)
            centre = (px[:, 0].min() + px[:, 0].max()) / 2
            per_unit = (
                project(pos, look, up, fov, width, height, np.array([look, look + np.array([1.0, 0.0, 0.0])]))[1, 0]
                - width / 2
            )
            shift += (centre - free / 2) / per_unit
        pos, look = pose(d, shift)
        px = project(pos, look, up, fov, width, height, corners)
        ok = bool(
            px[:, 0].min() >= margin
            and px[:, 0].max() <= free - margin
            and px[:, 1].min() >= margin
            and px[:, 1].max() <= height - max(margin, VIEW_PANEL_PX[1] + 45)  # clear of the View panel
        )
        return ok, shift

    lo, hi = 0.3 * s, 20.0 * s
    for _ in range(30):  # the nearest distance at which the map fits
        mid = (lo + hi) / 2
        if fit(mid)[0]:
            hi = mid
        else:
            lo = mid
    pos, look = pose(hi, fit(hi)[1])
    return _vec3(pos), _vec3(look)


def _vec3(v: np.ndarray) -> Vec3:
    return float(v[0]), float(v[1]), float(v[2])


def css_size(camera: viser.CameraHandle, scale: float = 1.0) -> tuple[int, int]:
    """A client's canvas in CSS pixels, given its drawing pixels per CSS pixel (1280 × 720 before it reports)."""
    w, h = int(getattr(camera, "image_width", 0) or 0), int(getattr(camera, "image_height", 0) or 0)
    if w <= 0 or h <= 0:
        return 1280, 720
    return max(1, round(w / scale)), max(1, round(h / scale))


def frame_camera(camera: viser.CameraHandle, sc: Scenario, top_down: bool = False, scale: float = 1.0) -> None:
    """Point a client's camera so the whole map is in view left of the control panel, whatever its size
    (``top_down``: straight down on the map, a 2-D view; ``scale``: the canvas's pixels per CSS pixel)."""
    w, h = css_size(camera, scale)
    fov = float(getattr(camera, "fov", 0) or math.radians(75))
    position, look_at = camera_pose(sc, w, h, fov, TOP_DOWN if top_down else ELEVATION)
    camera.up_direction = (0.0, 0.0, 1.0)
    camera.position = position
    camera.look_at = look_at
