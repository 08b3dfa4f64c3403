"""The 3-D view of one session: the energy landscape, the obstacles, the path riding on it.

Z is up.  The collision energy ``g`` (eq. 5) over the bounds is a height
surface coloured per vertex by a perceptual colormap (viridis); obstacles are
drawn at the floor as their true outlines; the path's nodes are spheres in
one batched mesh, sitting on the surface and joined by a line; the straight
start-goal line is a faint line on the floor.

Everything here turns data (a scenario, a snapshot) into handle updates on a
viser scene API (``client.scene``); nothing flows back.  The geometry is
:mod:`app.landscape`'s, the colours :mod:`app.colours`', the camera :mod:`app.camera`'s.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Hashable
from typing import TYPE_CHECKING

import numpy as np
import trimesh
import viser

from fds_core.energy import EnergyField
from fds_core.scenario import Bounds, Obstacle, Scenario

from .colours import (
    COMPARE_RGB,
    ENERGY_TICKS,
    ENERGY_TOP,
    GOAL_RGB,
    INITIAL_RGB,
    OBSTACLE_RGB,
    PATH_LINE_RGB,
    PATH_RGB,
    ROBOT_RGB,
    START_RGB,
    TRAIL_RGB,
    VELOCITY_RGB,
)
from .landscape import (
    SURFACE_MIN_INTERVAL,
    Grid,
    drawn_bounds,
    grid_height,
    height_scale,
    nice_step,
    outlines_3d,
    polyline_segments,
    surface_grid,
    surface_mesh,
)
from .mapdraw import drape

if TYPE_CHECKING:
    from .replanner import Snapshot

#: The start and goal markers' radius, as a fraction of the map's longer side.
MARKER_FRACTION = 0.02
#: Obstacles are labelled in the scene up to this many.
LABELLED_MAX = 12


_SPHERE = trimesh.creation.icosphere(subdivisions=2, radius=1.0)


def obstacle_name(i: int, ob: Obstacle) -> str:
    """Obstacle ``i`` as the Obstacles list and its label in the scene both name it."""
    return f"{i + 1}: {ob.type}"


def far_corner(sc: Scenario) -> tuple[float, float]:
    """The far corner (seen from the default camera, south of the map) farther from the start and the goal:
    where the height scale stands, clear of both markers (on a map with unknown cells, of its drawn part)."""
    b = drawn_bounds(sc)
    ends = np.array([sc.start, sc.goal], dtype=np.float64)

    def room(c: tuple[float, float]) -> float:
        return float(np.linalg.norm(ends - np.array(c), axis=1).min())

    return max(((b.xmin, b.ymax), (b.xmax, b.ymax)), key=room)


class SceneView:
    """Owns one client's scene handles and updates them from scenarios and snapshots."""

    def __init__(self, scene: viser.SceneApi) -> None:
        self.scene = scene
        self._lock = threading.Lock()
        self._surface_key: Hashable = None
        self._surface_sent = 0.0
        self._surface_pending: EnergyField | None = None
        self._bounds_key: Bounds | None = None
        self._axis_key: Hashable = None
        self._obstacles_key: Hashable = None
        self._nodes_handle: viser.BatchedMeshHandle | None = None
        self._node_count = -1
        self._node_radius = 1.0
        self._line_handle: viser.LineSegmentsHandle | None = None
        self._straight_key: np.ndarray | None = None
        self._field: EnergyField | None = None
        self.velocity_points: np.ndarray | None = None
        self._grid: Grid | None = None  # the drawn surface's grid (for _surface_key)
        self._outline_handles: dict[int, tuple[viser.LineSegmentsHandle, np.ndarray]] = {}
        self.obstacle_labels: dict[int, viser.LabelHandle] = {}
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
            corner = far_corner(sc)
            if self._axis_key != (b, corner):
                self._axis_key = (b, corner)
                self._height_axis(field, corner)
            self._update_surface(field, force_surface)
            # On the drawn surface's own grid once it shows this field; until then (a drag between surface
            # updates) on the true energy, and again when the surface catches up.
            grid = self._grid if self._surface_key == self._field_key(field) else None
            okey = (tuple(sc.obstacles), b, field.T, field.settings.circle_form, id(grid))
            if self._obstacles_key != okey:
                self._obstacles_key = okey
                self._draw_outlines(sc, field, grid)
            self._draw_markers(sc, field)

    def _draw_markers(self, sc: Scenario, field: EnergyField) -> None:
        """Start and goal as spheres on the surface where the path meets them, each named by a label above
        it, so neither hides under its gizmo."""
        b = sc.bounds
        r = MARKER_FRACTION * b.size
        ends = np.array([sc.start, sc.goal], dtype=np.float64)
        z = np.maximum(field.node_energy(ends) * height_scale(field), 0.0) + r  # on the surface, as the path
        mkey = (tuple(sc.start), tuple(sc.goal), r, float(z[0]), float(z[1]))
        if self._markers_key == mkey:  # only when they move: re-adding costs as much as the path
            return
        self._markers_key = mkey
        for name, xy, zz, rgb in (("start", sc.start, z[0], START_RGB), ("goal", sc.goal, z[1], GOAL_RGB)):
            position = (float(xy[0]), float(xy[1]), float(zz))
            self.scene.add_icosphere(f"/markers/{name}", radius=r, color=rgb, position=position)
            self.scene.add_label(
                f"/markers/{name}-label",
                name,
                position=(position[0], position[1], position[2] + 1.5 * r),
                anchor="bottom-center",
            )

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
        self._label_obstacles(sc)

    def _label_obstacles(self, sc: Scenario) -> None:
        """Each obstacle named as the Obstacles list names it ("1: circle"), above its reference point and
        its outline's highest point; a crowd (more than :data:`LABELLED_MAX`) goes unlabelled, its labels
        would hide the map."""
        if len(sc.obstacles) > LABELLED_MAX:
            for i in list(self.obstacle_labels):
                self.obstacle_labels.pop(i).remove()
            return
        for i, ob in enumerate(sc.obstacles):
            x, y = ob.reference_point()
            z = float(self._outline_handles[i][1][:, 2].max()) + 0.03 * sc.bounds.size
            text = obstacle_name(i, ob)
            old = self.obstacle_labels.get(i)
            if old is not None and old.text == text:
                if not np.allclose(old.position, (x, y, z)):
                    old.position = (x, y, z)
                continue
            self.obstacle_labels[i] = self.scene.add_label(
                f"/obstacle-labels/{i}", text, position=(x, y, z), anchor="bottom-center"
            )
        for i in [k for k in self.obstacle_labels if k >= len(sc.obstacles)]:
            self.obstacle_labels.pop(i).remove()

    def _height_axis(self, field: EnergyField, corner: tuple[float, float]) -> None:
        """A vertical scale at the map's far ``corner``: the landscape's height in units of g."""
        b = drawn_bounds(field.scenario)
        hs = height_scale(field)
        x, y = corner
        tick = (0.015 if x == b.xmax else -0.015) * b.size  # outward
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
        sc = field.scenario
        shapes = (tuple(sc.obstacles), sc.map, field.radius)
        return (*shapes, field.bounds, field.T, s.circle_form, s.second_layer, s.energy_units)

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
        mesh = surface_mesh(field, self._grid)
        if field.scenario.map is not None:  # the map's cells drawn on the landscape, one texture
            mesh = drape(mesh, field.scenario.map.grid)
        self.scene.add_mesh_trimesh("/surface", mesh, cast_shadow=False, receive_shadow=False)
        self._surface_key = key
        self._surface_sent = now
        self._surface_pending = None

    # -- the path -----------------------------------------------------------------
    def show_path(self, field: EnergyField, path: np.ndarray) -> None:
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
            # The straight start-goal line, whatever the run started from (a warm start begins at the last path).
            straight = np.stack([path[0], path[-1]])
            if self._straight_key is None or not np.array_equal(self._straight_key, straight):
                self._straight_key = straight
                floor = np.concatenate([straight, np.full((2, 1), 0.002 * b.size)], axis=1)
                self.scene.add_line_segments(
                    "/path/straight", polyline_segments(floor), colors=INITIAL_RGB, thickness=0.002 * b.size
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
                g = np.maximum(g, grid_height(*self._grid, flat))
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
