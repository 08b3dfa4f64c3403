"""Framing the map: where a client's camera stands so the whole map shows left of the control panel and
above the View panel, and the projection that checks it (three.js's perspective camera)."""

from __future__ import annotations

import math

import numpy as np
import viser
from numpy.typing import ArrayLike

from fds_core.scenario import Scenario

from .landscape import HEIGHT_FRACTION

#: The control panel's width in pixels (viser's "large" panel), kept clear when framing the map.
PANEL_PX = 400
#: The floating View panel (colour bar, legend, camera buttons) at the canvas's bottom left: width, height.
VIEW_PANEL_PX = (400, 195)
#: The camera looks down at this angle above the horizon: steep enough that a peak seldom hides the path.
ELEVATION = math.radians(55)
#: The top-down (2-D) view: straight down, but not exactly, so "up" on screen stays +y.
TOP_DOWN = math.radians(89.9)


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
    """A camera position and aim that show the whole map, its energy peaks included, left of the panel."""
    b = sc.bounds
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


def frame_camera(camera: viser.CameraHandle, sc: Scenario, top_down: bool = False) -> None:
    """Point a client's camera so the whole map is in view left of the control panel, whatever its size
    (``top_down``: straight down on the map, a 2-D view)."""
    w = int(getattr(camera, "image_width", 0) or 1280)
    h = int(getattr(camera, "image_height", 0) or 720)
    fov = float(getattr(camera, "fov", 0) or math.radians(75))
    position, look_at = camera_pose(sc, w, h, fov, TOP_DOWN if top_down else ELEVATION)
    camera.up_direction = (0.0, 0.0, 1.0)
    camera.position = position
    camera.look_at = look_at
