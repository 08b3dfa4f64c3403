"""The 3-D view of one session: the energy landscape, the obstacles, the path riding on it.

Z is up.  The collision energy ``g`` (eq. 5) over the bounds is a height
surface coloured per vertex by a perceptual colormap (viridis); obstacles are
drawn at the floor as their true outlines; the path's nodes are spheres in
one batched mesh, sitting on the surface and joined by a line; the initial
straight path is a faint line on the floor.

Everything here turns data (a scenario, a snapshot) into handle updates on a
viser scene API (``client.scene``); nothing flows back.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import numpy as np
import trimesh

from fds_core.energy import EnergyField
from fds_core.geometry import polygon_vertices
from fds_core.scenario import Circle, Scenario

# viridis at 9 stops (matplotlib's), interpolated: no matplotlib needed at run time.
_VIRIDIS = np.array(
    [
        [68, 1, 84],
        [71, 44, 122],
        [59, 81, 139],
        [44, 113, 142],
        [33, 144, 141],
        [39, 173, 129],
        [92, 200, 99],
        [170, 220, 50],
        [253, 231, 37],
    ],
    dtype=np.float64,
)

SURFACE_MIN_CELLS = 40
SURFACE_MAX_CELLS = 160
#: The tallest energy peak stands this fraction of the map's longer side.
HEIGHT_FRACTION = 0.15
#: The surface is re-sent at most this often while an obstacle is dragged.
SURFACE_MIN_INTERVAL = 0.25


def viridis(t: np.ndarray) -> np.ndarray:
    """RGB (uint8) for values in [0, 1]."""
    t = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0) * (len(_VIRIDIS) - 1)
    i = np.minimum(t.astype(int), len(_VIRIDIS) - 2)
    f = (t - i)[..., None]
    return ((1 - f) * _VIRIDIS[i] + f * _VIRIDIS[i + 1]).round().astype(np.uint8)


def surface_resolution(field: EnergyField) -> tuple[int, int]:
    """Cells per side: fine enough to show the edge width T, within fixed bounds."""
    b = field.bounds
    cell = max(field.T / 2.0, b.size / SURFACE_MAX_CELLS)
    nx = int(np.clip(math.ceil(b.width / cell), SURFACE_MIN_CELLS, SURFACE_MAX_CELLS))
    ny = int(np.clip(math.ceil(b.height / cell), SURFACE_MIN_CELLS, SURFACE_MAX_CELLS))
    return nx, ny


def height_scale(field: EnergyField) -> float:
    """z per unit of energy: a single obstacle's peak (g = 1) stands 15 % of the map's side tall."""
    return HEIGHT_FRACTION * field.bounds.size


def surface_mesh(field: EnergyField) -> trimesh.Trimesh:
    nx, ny = surface_resolution(field)
    X, Y, G = field.field_grid(nx + 1, ny + 1)
    z = G * height_scale(field)
    verts = np.stack([X.ravel(), Y.ravel(), z.ravel()], axis=1)
    idx = np.arange((nx + 1) * (ny + 1)).reshape(ny + 1, nx + 1)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    top = max(float(G.max()), 1.0)
    colors = viridis(G.ravel() / top)
    rgba = np.concatenate([colors, np.full((len(colors), 1), 255, np.uint8)], axis=1)
    return trimesh.Trimesh(vertices=verts, faces=faces, vertex_colors=rgba, process=False)


def outline(ob: Any, segments: int = 64) -> np.ndarray:
    """The obstacle's boundary as a closed (k+1, 2) polyline."""
    if isinstance(ob, Circle):
        t = np.linspace(0.0, 2 * math.pi, segments + 1)
        return np.stack([ob.center[0] + ob.radius * np.cos(t), ob.center[1] + ob.radius * np.sin(t)], axis=1)
    v = np.array(polygon_vertices(ob))
    return np.vstack([v, v[:1]])


def obstacle_center(ob: Any) -> tuple[float, float]:
    if isinstance(ob, Circle) or hasattr(ob, "center"):
        return float(ob.center[0]), float(ob.center[1])
    v = np.array(ob.vertices, dtype=np.float64)
    return float(v[:, 0].mean()), float(v[:, 1].mean())


def polyline_segments(points: np.ndarray) -> np.ndarray:
    """(n, 3) points -> (n-1, 2, 3) segments for ``add_line_segments``."""
    return np.stack([points[:-1], points[1:]], axis=1)


def nice_step(span: float) -> float:
    """A round grid step giving about ten cells across ``span``."""
    raw = span / 10.0
    p = 10 ** math.floor(math.log10(raw))
    for m in (1, 2, 5, 10):
        if raw <= m * p:
            return m * p
    return 10 * p


_SPHERE = trimesh.creation.icosphere(subdivisions=2, radius=1.0)


class SceneView:
    """Owns one client's scene handles and updates them from scenarios and snapshots."""

    def __init__(self, scene: Any) -> None:
        self.scene = scene
        self._lock = threading.Lock()
        self._surface_key: Any = None
        self._surface_sent = 0.0
        self._surface_pending: EnergyField | None = None
        self._bounds_key: Any = None
        self._obstacles_key: Any = None
        self._nodes_handle: Any = None
        self._node_count = -1
        self._node_radius = 1.0
        self._line_handle: Any = None
        self._initial_key: np.ndarray | None = None
        self._field: EnergyField | None = None
        self.frames_sent = 0

    # -- the map ------------------------------------------------------------------
    def show_scenario(self, sc: Scenario, field: EnergyField, force_surface: bool = False) -> None:
        """Draw what depends on the scenario alone: grid, obstacles, markers, surface."""
        with self._lock:
            self._field = field
            b = sc.bounds
            if self._bounds_key != b:
                self._bounds_key = b
                step = nice_step(b.size)
                self.scene.add_grid(
                    "/grid",
                    width=b.width,
                    height=b.height,
                    cell_size=step,
                    section_size=step * 5,
                    position=((b.xmin + b.xmax) / 2, (b.ymin + b.ymax) / 2, -0.002 * b.size),
                )
                self.scene.add_label("/axes/origin", f"({b.xmin:g}, {b.ymin:g})", position=(b.xmin, b.ymin, 0.0))
                self.scene.add_label("/axes/xmax", f"x = {b.xmax:g}", position=(b.xmax, b.ymin, 0.0))
                self.scene.add_label("/axes/ymax", f"y = {b.ymax:g}", position=(b.xmin, b.ymax, 0.0))
            okey = (tuple(sc.obstacles), b, field.T, field.settings.circle_form)
            if self._obstacles_key != okey:
                self._obstacles_key = okey
                self.scene.remove_by_name("/obstacles")
                lift = 0.004 * b.size
                for i, ob in enumerate(sc.obstacles):
                    o = outline(ob)
                    # Drawn on the landscape, so the true outline shows through the energy it raises.
                    z = field.node_energy(o) * height_scale(field) + lift
                    pts = np.concatenate([o, z[:, None]], axis=1)
                    self.scene.add_line_segments(
                        f"/obstacles/{i}",
                        polyline_segments(pts),
                        colors=(230, 60, 40),
                        thickness=0.006 * b.size,
                    )
            r = 0.015 * b.size
            self.scene.add_icosphere("/markers/start", radius=r, color=(40, 200, 80), position=(*sc.start, r))
            self.scene.add_icosphere("/markers/goal", radius=r, color=(220, 50, 50), position=(*sc.goal, r))
            self._update_surface(field, force_surface)

    def flush_surface(self) -> None:
        """Send a surface held back by the rate limit (call when a drag ends or a run finishes)."""
        with self._lock:
            if self._surface_pending is not None:
                self._update_surface(self._surface_pending, force=True)

    def _update_surface(self, field: EnergyField, force: bool) -> None:
        s = field.settings
        key = (tuple(field.scenario.obstacles), field.bounds, field.T, s.circle_form, s.second_layer, s.energy_units)
        if key == self._surface_key:
            self._surface_pending = None
            return
        now = time.monotonic()
        if not force and now - self._surface_sent < SURFACE_MIN_INTERVAL:
            self._surface_pending = field
            return
        self.scene.add_mesh_trimesh("/surface", surface_mesh(field), cast_shadow=False, receive_shadow=False)
        self._surface_key = key
        self._surface_sent = now
        self._surface_pending = None

    # -- the path -----------------------------------------------------------------
    def show_path(self, field: EnergyField, path: np.ndarray, initial: np.ndarray) -> None:
        with self._lock:
            b = field.bounds
            hs = height_scale(field)
            g = field.node_energy(path)
            spacing = float(np.linalg.norm(np.diff(path, axis=0), axis=1).mean()) if len(path) > 1 else b.size
            r = min(0.008 * b.size, 0.35 * spacing) or 0.008 * b.size  # neighbours never merge into a tube
            pts = np.concatenate([path, (g * hs + r)[:, None]], axis=1)
            if self._node_count != len(path) or self._nodes_handle is None or not 0.8 < r / self._node_radius < 1.25:
                self._node_radius = r
                self._nodes_handle = self.scene.add_batched_meshes_simple(
                    "/path/nodes",
                    vertices=_SPHERE.vertices * r,
                    faces=_SPHERE.faces,
                    batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (len(path), 1)),
                    batched_positions=pts,
                    batched_colors=(255, 120, 20),
                    cast_shadow=False,
                    receive_shadow=False,
                )
                self._node_count = len(path)
            else:
                self._nodes_handle.batched_positions = pts
            segs = polyline_segments(pts)
            if self._line_handle is not None and self._line_handle.points.shape == segs.shape:
                self._line_handle.points = segs
            else:
                self._line_handle = self.scene.add_line_segments(
                    "/path/line", segs, colors=(255, 150, 40), thickness=0.003 * b.size
                )
            if self._initial_key is None or not np.array_equal(self._initial_key, initial):
                self._initial_key = initial.copy()
                floor = np.concatenate([initial, np.full((len(initial), 1), 0.002 * b.size)], axis=1)
                self.scene.add_line_segments(
                    "/path/initial", polyline_segments(floor), colors=(180, 180, 200), thickness=0.002 * b.size
                )
            self.frames_sent += 1

    def show_velocities(self, sc: Scenario) -> None:
        """Each moving obstacle's velocity as an arrow from its centre, five steps long."""
        with self._lock:
            self.scene.remove_by_name("/velocities")
            b = sc.bounds
            starts, ends = [], []
            for ob in sc.obstacles:
                if tuple(ob.velocity) == (0.0, 0.0):
                    continue
                x, y = obstacle_center(ob)
                starts.append((x, y, 0.01 * b.size))
                ends.append((x + 5 * ob.velocity[0], y + 5 * ob.velocity[1], 0.01 * b.size))
            if starts:
                self.scene.add_arrows(
                    "/velocities/arrows",
                    points=np.stack([np.array(starts), np.array(ends)], axis=1),
                    colors=(60, 60, 220),
                    shaft_radius=0.004 * b.size,
                    head_radius=0.012 * b.size,
                    head_length=0.03 * b.size,
                )

    def show_robot(self, field: EnergyField, trail: np.ndarray | None) -> None:
        """The robot of the dynamic run as a blue marker on the surface with its trail (``None`` hides both)."""
        with self._lock:
            if trail is None:
                self.scene.remove_by_name("/dynamic")
                return
            s = field.bounds.size
            r = 0.02 * s
            z = field.node_energy(trail) * height_scale(field)
            self.scene.add_icosphere("/dynamic/robot", radius=r, color=(30, 90, 230), position=(*trail[-1], z[-1] + r))
            if len(trail) > 1:
                pts = np.concatenate([trail, (z + 0.004 * s)[:, None]], axis=1)
                self.scene.add_line_segments(
                    "/dynamic/trail", polyline_segments(pts), colors=(30, 90, 230), thickness=0.005 * s
                )

    def show_compare(self, snap: Any, color: tuple[int, int, int] = (40, 110, 255)) -> None:
        """Another planner's path as a line over the surface in its own colour (``None`` hides it)."""
        with self._lock:
            if snap is None:
                self.scene.remove_by_name("/compare")
                return
            field = snap.field
            r = 0.008 * field.bounds.size
            z = field.node_energy(snap.path) * height_scale(field) + r
            pts = np.concatenate([snap.path, z[:, None]], axis=1)
            self.scene.add_line_segments(
                "/compare/line", polyline_segments(pts), colors=color, thickness=0.004 * field.bounds.size
            )


#: The control panel's width in pixels (viser's "large" panel), kept clear when framing the map.
PANEL_PX = 400
#: The camera looks down at this angle above the horizon.
ELEVATION = math.radians(42)


def project(
    position: Any, look_at: Any, up: Any, fov: float, width: int, height: int, points: np.ndarray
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


def camera_pose(sc: Scenario, width: int, height: int, fov: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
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
        pos = look + d * np.array([0.0, -math.cos(ELEVATION), math.sin(ELEVATION)])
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
            and px[:, 1].max() <= height - margin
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
    return tuple(pos.tolist()), tuple(look.tolist())


def frame_camera(camera: Any, sc: Scenario) -> None:
    """Point a client's camera so the whole map is in view left of the control panel, whatever its size."""
    w = int(getattr(camera, "image_width", 0) or 1280)
    h = int(getattr(camera, "image_height", 0) or 720)
    fov = float(getattr(camera, "fov", 0) or math.radians(75))
    position, look_at = camera_pose(sc, w, h, fov)
    camera.up_direction = (0.0, 0.0, 1.0)
    camera.position = position
    camera.look_at = look_at
