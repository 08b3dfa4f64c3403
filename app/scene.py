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
from collections.abc import Hashable, Sequence
from typing import TYPE_CHECKING

import numpy as np
import trimesh
import viser
from numpy.typing import ArrayLike

from fds_core import surface
from fds_core.energy import EnergyField
from fds_core.planners import REGISTRY
from fds_core.scenario import Bounds, Obstacle, Scenario

if TYPE_CHECKING:
    from .replanner import Snapshot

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

#: The colour scale's top, in units of g: one obstacle's inside is about 1; more (overlaps, the interior
#: ramp) saturates at viridis' yellow.  Fixed, so two views (two scenes, two T) compare by colour.
ENERGY_TOP = 1.0
#: Ticks of the colour bar and the height axis, in units of g.
ENERGY_TICKS = (0.0, 0.25, 0.5, 0.75, 1.0)

# One colour per thing drawn, shared by the scene, the legend and the help text.
PATH_RGB = (255, 120, 20)
PATH_LINE_RGB = (255, 150, 40)
INITIAL_RGB = (180, 180, 200)
START_RGB = (40, 200, 80)
GOAL_RGB = (220, 50, 50)
OBSTACLE_RGB = (230, 60, 40)
ROBOT_RGB = (30, 90, 230)
TRAIL_RGB = (110, 170, 255)
VELOCITY_RGB = (255, 255, 255)
#: The Compare overlays, one colour per planner (fds_core.planners holds them, FDS's own orange aside).
COMPARE_RGB: dict[str, tuple[int, int, int]] = {p.label: p.color for p in REGISTRY.values() if p.name != "fds"}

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


def surface_grid(field: EnergyField) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The energy at the surface mesh's vertices: (X, Y, G), each (ny + 1, nx + 1)."""
    nx, ny = surface_resolution(field)
    return surface.grid(field, nx + 1, ny + 1)  # on the kernel where it is loaded; in bounded memory


def surface_mesh(field: EnergyField, grid: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> trimesh.Trimesh:
    nx, ny = surface_resolution(field)
    X, Y, G = grid if grid is not None else surface_grid(field)
    z = G * height_scale(field)
    verts = np.stack([X.ravel(), Y.ravel(), z.ravel()], axis=1)
    idx = np.arange((nx + 1) * (ny + 1)).reshape(ny + 1, nx + 1)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    colors = viridis(G.ravel() / ENERGY_TOP)
    verts, faces, colors = _with_skirt(verts, faces, colors, nx + 1, ny + 1)
    rgba = np.concatenate([colors, np.full((len(colors), 1), 255, np.uint8)], axis=1)
    return trimesh.Trimesh(vertices=verts, faces=faces, vertex_colors=rgba, process=False)


def _with_skirt(
    verts: np.ndarray, faces: np.ndarray, colors: np.ndarray, nx: int, ny: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Close the surface's four edges down to the floor, so an obstacle on the map's border shows as a clean
    cut through its energy, not a sheet that bends away at the edge."""
    idx = np.arange(nx * ny).reshape(ny, nx)
    rim = np.concatenate([idx[0, :], idx[1:, -1], idx[-1, -2::-1], idx[-2:0:-1, 0], idx[:1, 0]])
    base = verts[rim].copy()
    base[:, 2] = 0.0
    k = len(verts)
    j = np.arange(len(rim) - 1)
    top0, top1, bot0, bot1 = rim[j], rim[j + 1], k + j, k + j + 1
    side = np.concatenate([np.stack([top0, bot0, bot1], -1), np.stack([top0, bot1, top1], -1)])
    return (
        np.concatenate([verts, base]),
        np.concatenate([faces, side]),
        np.concatenate([colors, colors[rim]]),
    )


def surface_height(field: EnergyField, points: np.ndarray) -> np.ndarray:
    """The drawn surface's height at ``points`` (n, 2): the mesh's own interpolation of its grid, which can
    stand above the true ``g`` between grid points."""
    X, Y, G = surface_grid(field)
    return _grid_height(X, Y, G, points) * height_scale(field)


def _grid_height(X: np.ndarray, Y: np.ndarray, G: np.ndarray, points: np.ndarray) -> np.ndarray:
    xs, ys = X[0], Y[:, 0]
    p = np.asarray(points, dtype=np.float64)
    fx = np.clip((p[:, 0] - xs[0]) / (xs[-1] - xs[0]) * (len(xs) - 1), 0, len(xs) - 1 - 1e-9)
    fy = np.clip((p[:, 1] - ys[0]) / (ys[-1] - ys[0]) * (len(ys) - 1), 0, len(ys) - 1 - 1e-9)
    i, j = fx.astype(int), fy.astype(int)
    u, v = fx - i, fy - j
    g00, g10, g01, g11 = G[j, i], G[j, i + 1], G[j + 1, i], G[j + 1, i + 1]
    # The mesh splits each cell along its diagonal; the larger of the two readings keeps a line on top.
    bilinear = (1 - u) * (1 - v) * g00 + u * (1 - v) * g10 + (1 - u) * v * g01 + u * v * g11
    tri = np.where(u >= v, g00 + u * (g10 - g00) + v * (g11 - g10), g00 + v * (g01 - g00) + u * (g11 - g01))
    return np.maximum(bilinear, tri)


def densify(poly: np.ndarray, spacing: float) -> np.ndarray:
    """A polyline with extra points so no piece is longer than ``spacing`` (its own points kept)."""
    poly = np.asarray(poly, dtype=np.float64)
    seg = np.diff(poly, axis=0)
    n = np.maximum(1, np.ceil(np.linalg.norm(seg, axis=1) / spacing).astype(int))
    idx = np.repeat(np.arange(len(seg)), n)
    first = np.repeat(np.cumsum(n) - n, n)
    t = (np.arange(int(n.sum())) - first) / np.repeat(n, n)
    return np.vstack([poly[idx] + t[:, None] * seg[idx], poly[-1:]])


def rgb_hex(rgb: tuple[int, ...]) -> str:
    return "#{:02x}{:02x}{:02x}".format(*rgb)


def colour_bar_html() -> str:
    """The landscape's colour scale as HTML: viridis from g = 0 to g = ENERGY_TOP, ticks in units of g."""
    stops = ", ".join(
        f"{rgb_hex(tuple(int(c) for c in viridis(np.array([t]))[0]))} {t * 100:.0f}%" for t in np.linspace(0, 1, 9)
    )
    ticks = "".join(
        f'<span style="position:absolute;left:{t / ENERGY_TOP * 100:.0f}%;'
        f'transform:translateX(-{t / ENERGY_TOP * 100:.0f}%)">{t:g}{"+" if t == ENERGY_TOP else ""}</span>'
        for t in ENERGY_TICKS
    )
    return (
        '<div class="fds-colour-bar" style="font-size:0.75em;padding:0 0.6em">'
        f'<div style="margin-bottom:2px">collision energy <i>g</i> (colour and height; {ENERGY_TOP:g}+ saturates)</div>'
        '<div class="fds-colour-ramp" style="height:10px;border-radius:2px;'
        f'background:linear-gradient(to right, {stops})"></div>'
        f'<div style="position:relative;height:1.3em">{ticks}</div></div>'
    )


def legend_items(compare: str | None = None) -> list[tuple[str, tuple[int, int, int]]]:
    items = [
        ("path", PATH_RGB),
        ("start", START_RGB),
        ("goal", GOAL_RGB),
        ("obstacle outline", OBSTACLE_RGB),
        ("straight line", INITIAL_RGB),
        ("overlay", COMPARE_RGB.get(compare or "", next(iter(COMPARE_RGB.values())))),
        ("robot", ROBOT_RGB),
        ("trail", TRAIL_RGB),
        ("velocity", VELOCITY_RGB),
    ]
    return items


def legend_html(compare: str | None = None) -> str:
    """What each colour in the view stands for, as HTML swatches."""
    cells = "".join(
        f'<span style="display:inline-flex;align-items:center;margin:0 0.7em 0.2em 0;white-space:nowrap">'
        f'<span style="display:inline-block;width:0.9em;height:0.9em;border-radius:50%;'
        f'border:1px solid #888;background:{rgb_hex(rgb)};margin-right:0.3em"></span>{name}</span>'
        for name, rgb in legend_items(compare)
    )
    return f'<div class="fds-legend" style="font-size:0.75em;padding:0 0.6em;line-height:1.3">{cells}</div>'


Grid = tuple[np.ndarray, np.ndarray, np.ndarray]


def outline_points(field: EnergyField, ob: Obstacle, grid: Grid | None = None) -> np.ndarray:
    """An obstacle's true outline in 3-D, riding just above the drawn surface wherever it is, whatever T is
    (so a thin wall or a steep rim never hides its outline inside the mesh).  ``grid``: the drawn surface's
    :func:`surface_grid` (default: computed here)."""
    return outlines_3d(field, [ob], grid if grid is not None else surface_grid(field))[0]


def outlines_3d(field: EnergyField, obstacles: Sequence[Obstacle], grid: Grid | None) -> list[np.ndarray]:
    """Every outline, densified to half a surface cell, lifted above the true energy and (given the drawn
    surface's ``grid``) above the mesh too: one energy evaluation for all of them."""
    nx, ny = surface_resolution(field)
    b = field.bounds
    polys = [densify(ob.outline(), min(b.width / nx, b.height / ny) / 2) for ob in obstacles]
    if not polys:
        return []
    pts = np.concatenate(polys)
    g = surface.energy(field, pts)  # on the kernel where it is loaded: 500 outlines are many points
    if grid is not None:
        g = np.maximum(g, _grid_height(*grid, pts))
    z = g * height_scale(field) + 0.006 * b.size
    out, k = [], 0
    for poly in polys:
        out.append(np.concatenate([poly, z[k : k + len(poly), None]], axis=1))
        k += len(poly)
    return out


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

    def __init__(self, scene: viser.SceneApi) -> None:
        self.scene = scene
        self._lock = threading.Lock()
        self._surface_key: Hashable = None
        self._surface_sent = 0.0
        self._surface_pending: EnergyField | None = None
        self._bounds_key: Bounds | None = None
        self._obstacles_key: Hashable = None
        self._nodes_handle: viser.BatchedMeshHandle | None = None
        self._node_count = -1
        self._node_radius = 1.0
        self._line_handle: viser.LineSegmentsHandle | None = None
        self._initial_key: np.ndarray | None = None
        self._field: EnergyField | None = None
        self.velocity_points: np.ndarray | None = None
        self._grid: Grid | None = None  # the drawn surface's grid (for _surface_key)
        self._outline_handles: dict[int, tuple[viser.LineSegmentsHandle, np.ndarray]] = {}
        self._markers_key: Hashable = None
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
                # Just outside the map, so a label never covers a gizmo's arrow at a corner.
                off = 0.04 * b.size
                self.scene.add_label(
                    "/axes/origin", f"({b.xmin:g}, {b.ymin:g})", position=(b.xmin - off, b.ymin - off, 0.0)
                )
                self.scene.add_label("/axes/xmax", f"x = {b.xmax:g}", position=(b.xmax, b.ymin - off, 0.0))
                self.scene.add_label("/axes/ymax", f"y = {b.ymax:g}", position=(b.xmin - off, b.ymax, 0.0))
                self._height_axis(field)
            self._update_surface(field, force_surface)
            # On the drawn surface's own grid once it shows this field; until then (a drag between surface
            # updates) on the true energy, and again when the surface catches up.
            grid = self._grid if self._surface_key == self._field_key(field) else None
            okey = (tuple(sc.obstacles), b, field.T, field.settings.circle_form, id(grid))
            if self._obstacles_key != okey:
                self._obstacles_key = okey
                self._draw_outlines(sc, field, grid)
            r = 0.015 * b.size
            ends = np.array([sc.start, sc.goal], dtype=np.float64)
            z = np.maximum(field.node_energy(ends) * height_scale(field), 0.0) + r  # on the surface, as the path
            mkey = (tuple(sc.start), tuple(sc.goal), r, float(z[0]), float(z[1]))
            if self._markers_key != mkey:  # only when they move: re-adding costs as much as the path
                self._markers_key = mkey
                start = (*sc.start, float(z[0]))
                goal = (*sc.goal, float(z[1]))
                self.scene.add_icosphere("/markers/start", radius=r, color=START_RGB, position=start)
                self.scene.add_icosphere("/markers/goal", radius=r, color=GOAL_RGB, position=goal)

    def _draw_outlines(self, sc: Scenario, field: EnergyField, grid: Grid | None) -> None:
        """Send only the outlines that moved (by more than a thousandth of the map) since last drawn."""
        b = field.bounds
        for i, pts in enumerate(outlines_3d(field, sc.obstacles, grid)):
            old = self._outline_handles.get(i)
            if old is not None and old[1].shape == pts.shape:
                if np.abs(old[1] - pts).max() < 1e-3 * b.size:
                    continue
                old[0].points = polyline_segments(pts)
                self._outline_handles[i] = (old[0], pts)
                continue
            handle = self.scene.add_line_segments(
                f"/obstacles/{i}", polyline_segments(pts), colors=OBSTACLE_RGB, thickness=0.008 * b.size
            )
            self._outline_handles[i] = (handle, pts)
        for i in [k for k in self._outline_handles if k >= len(sc.obstacles)]:
            self._outline_handles.pop(i)[0].remove()

    def _height_axis(self, field: EnergyField) -> None:
        """A vertical scale at the map's far corner: the landscape's height in units of g."""
        b = field.bounds
        hs = height_scale(field)
        x, y = b.xmax, b.ymax
        tick = 0.015 * b.size
        segs = [[(x, y, 0.0), (x, y, ENERGY_TOP * hs)]]
        for t in ENERGY_TICKS:
            segs.append([(x, y, t * hs), (x + tick, y, t * hs)])
        for t in (0.5 * ENERGY_TOP, ENERGY_TOP):
            self.scene.add_label(f"/axes/g/{t:g}", f"g = {t:g}", position=(x + tick, y, t * hs))
        self.scene.add_line_segments("/axes/g/line", np.array(segs), colors=(60, 60, 60), thickness=0.002 * b.size)

    def flush_surface(self) -> None:
        """Send a surface held back by the rate limit (call when a drag ends or a run finishes)."""
        with self._lock:
            pending = self._surface_pending
        if pending is not None:
            self.show_scenario(pending.scenario, pending, force_surface=True)

    @staticmethod
    def _field_key(field: EnergyField) -> Hashable:
        s = field.settings
        return (tuple(field.scenario.obstacles), field.bounds, field.T, s.circle_form, s.second_layer, s.energy_units)

    def _update_surface(self, field: EnergyField, force: bool) -> None:
        key = self._field_key(field)
        if key == self._surface_key:
            self._surface_pending = None
            return
        now = time.monotonic()
        if not force and now - self._surface_sent < SURFACE_MIN_INTERVAL:
            self._surface_pending = field
            return
        self._grid = surface_grid(field)
        self.scene.add_mesh_trimesh(
            "/surface", surface_mesh(field, self._grid), cast_shadow=False, receive_shadow=False
        )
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
                    batched_colors=PATH_RGB,
                    material="toon3",  # flat bands keep the orange of the legend under the scene light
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
                    "/path/line", segs, colors=PATH_LINE_RGB, thickness=0.003 * b.size
                )
            if self._initial_key is None or not np.array_equal(self._initial_key, initial):
                self._initial_key = initial.copy()
                floor = np.concatenate([initial, np.full((len(initial), 1), 0.002 * b.size)], axis=1)
                self.scene.add_line_segments(
                    "/path/initial", polyline_segments(floor), colors=INITIAL_RGB, thickness=0.002 * b.size
                )
            self.frames_sent += 1

    def show_velocities(self, sc: Scenario, field: EnergyField | None = None, t: float = 0.0) -> None:
        """Each moving obstacle's velocity as a white arrow from its centre, five steps long, riding above the
        landscape (``t``: the dynamic run's time, for obstacles that follow waypoints)."""
        from fds_core.dynamics import obstacle_at

        with self._lock:
            b = sc.bounds
            field = field if field is not None else EnergyField(sc)
            starts, ends = [], []
            for ob in sc.obstacles:
                if not ob.moving:
                    continue
                here, there = obstacle_at(ob, t), obstacle_at(ob, t + 5.0)
                x, y = here.reference_point()
                x1, y1 = there.reference_point()
                if (x1, y1) == (x, y):
                    continue
                starts.append((x, y))
                ends.append((x1, y1))
            if not starts:
                self.scene.remove_by_name("/velocities")
                self.velocity_points = None
                return
            xy = np.stack([np.array(starts), np.array(ends)], axis=1)  # (k, 2, 2)
            flat = xy.reshape(-1, 2)
            lift = 0.03 * b.size
            g = field.node_energy(flat)
            if self._grid is not None and self._surface_key == self._field_key(field):
                g = np.maximum(g, _grid_height(*self._grid, flat))
            top = g * height_scale(field) + lift
            # Level arrows, each above the highest point of the landscape under both its ends.
            z = np.maximum(top[0::2], top[1::2])
            pts = np.concatenate([xy, np.repeat(z[:, None, None], 2, axis=1)], axis=2)
            self.velocity_points = pts
            self.scene.add_arrows(
                "/velocities/arrows",
                points=pts,
                colors=VELOCITY_RGB,
                shaft_radius=0.006 * b.size,
                head_radius=0.018 * b.size,
                head_length=0.04 * b.size,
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
            self.scene.add_icosphere("/dynamic/robot", radius=r, color=ROBOT_RGB, position=(*trail[-1], z[-1] + r))
            if len(trail) > 1:
                pts = np.concatenate([trail, (z + 0.004 * s)[:, None]], axis=1)
                self.scene.add_line_segments(
                    "/dynamic/trail", polyline_segments(pts), colors=TRAIL_RGB, thickness=0.005 * s
                )

    def show_compare(self, snap: Snapshot | None, rgb: tuple[int, int, int] | None = None) -> None:
        """Another planner's path as a coloured line above the path's nodes (``None`` hides it)."""
        with self._lock:
            if snap is None:
                self.scene.remove_by_name("/compare")
                return
            field = snap.field
            s = field.bounds.size
            # Above the orange nodes (radius <= 0.008 S), so an overlay that agrees with FDS still shows.
            z = field.node_energy(snap.path) * height_scale(field) + 0.022 * s
            pts = np.concatenate([snap.path, z[:, None]], axis=1)
            self.scene.add_line_segments(
                "/compare/line",
                polyline_segments(pts),
                colors=rgb or next(iter(COMPARE_RGB.values())),
                thickness=0.005 * s,
            )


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
