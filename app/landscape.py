"""The energy landscape as geometry: the surface mesh of ``g`` over the map (its resolution, height scale and
skirt), heights on it, and the obstacles' outlines lifted just above it.  Pure functions of an energy
field; :mod:`app.scene` sends what they make.

On a map with unknown cells (a SLAM map: mostly unexplored space around the robot's arena) the landscape
is drawn over the :func:`drawn_bounds` only, the known cells' extent and a margin, and flat and grey where
the cells are unknown and blocked: the planner still keeps out of them (the grid and its energy are
untouched), but a tall saturated plateau over most of the map would leave the arena a speck in the middle
of the view.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence

import numpy as np
import trimesh

from fds_core import surface
from fds_core.energy import EnergyField
from fds_core.maps import OccupancyGrid
from fds_core.scenario import Bounds, Obstacle, Scenario

from .colours import ENERGY_TOP, viridis

SURFACE_MIN_CELLS = 40
SURFACE_MAX_CELLS = 160
#: The tallest energy peak stands this fraction of the map's longer side.
HEIGHT_FRACTION = 0.15
#: The surface is re-sent at most this often while an obstacle is dragged.
SURFACE_MIN_INTERVAL = 0.25
#: Around a map's known cells, the drawn extent reaches this fraction of their extent's longer side further
#: (and at least :data:`KNOWN_MARGIN_CELLS` cells), so the walls' outer faces show.
KNOWN_MARGIN = 0.06
KNOWN_MARGIN_CELLS = 3
#: The vertex colour of the flat, unknown part of a map (the map's texture greys it further).
UNKNOWN_RGB = (215, 215, 215)

_known: weakref.WeakKeyDictionary[OccupancyGrid, tuple[float, float, float, float] | None] = weakref.WeakKeyDictionary()


def hidden_cells(grid: OccupancyGrid) -> np.ndarray:
    """The cells drawn flat: unknown and blocked (unknown cells the planner may cross keep their energy)."""
    return grid.unknown & grid.occupied


def known_extent(grid: OccupancyGrid) -> tuple[float, float, float, float] | None:
    """(x_min, y_min, x_max, y_max) of the cells not :func:`hidden_cells`, with the margin, within the map;
    None when no cell is hidden (the whole map is drawn) or every cell is."""
    if grid in _known:
        return _known[grid]
    shown = ~hidden_cells(grid)
    out: tuple[float, float, float, float] | None = None
    if not shown.all() and shown.any():
        rows, cols = np.flatnonzero(shown.any(axis=1)), np.flatnonzero(shown.any(axis=0))
        x0, _, _, y1 = grid.cell_bounds(int(cols[0]), int(rows[0]))
        _, y0, x1, _ = grid.cell_bounds(int(cols[-1]), int(rows[-1]))
        m = max(KNOWN_MARGIN * max(x1 - x0, y1 - y0), KNOWN_MARGIN_CELLS * grid.resolution)
        ex0, ey0, ex1, ey1 = grid.extent
        out = (max(x0 - m, ex0), max(y0 - m, ey0), min(x1 + m, ex1), min(y1 + m, ey1))
    _known[grid] = out
    return out


def drawn_bounds(sc: Scenario) -> Bounds:
    """The part of the map the landscape is drawn over and the camera frames: the bounds, or on a map with
    unknown cells the known cells' extent (with a margin) within them."""
    b = sc.bounds
    extent = known_extent(sc.map.grid) if sc.map is not None else None
    if extent is None:
        return b
    x0, x1 = max(extent[0], b.xmin), min(extent[2], b.xmax)
    y0, y1 = max(extent[1], b.ymin), min(extent[3], b.ymax)
    if x1 - x0 < 0.02 * b.size or y1 - y0 < 0.02 * b.size:  # a sliver (or bounds elsewhere): the whole map
        return b
    return Bounds.model_construct(xmin=x0, xmax=x1, ymin=y0, ymax=y1)


def surface_resolution(field: EnergyField) -> tuple[int, int]:
    """Cells per side: fine enough to show the edge width T, within fixed bounds."""
    b = drawn_bounds(field.scenario)
    cell = max(field.T / 2.0, b.size / SURFACE_MAX_CELLS)
    nx = int(np.clip(math.ceil(b.width / cell), SURFACE_MIN_CELLS, SURFACE_MAX_CELLS))
    ny = int(np.clip(math.ceil(b.height / cell), SURFACE_MIN_CELLS, SURFACE_MAX_CELLS))
    return nx, ny


def height_scale(field: EnergyField) -> float:
    """z per unit of energy: a single obstacle's peak (g = 1) stands 15 % of the drawn map's side tall."""
    return HEIGHT_FRACTION * drawn_bounds(field.scenario).size


def surface_grid(field: EnergyField) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The drawn surface's height at the mesh's vertices, in units of g: (X, Y, G), each (ny + 1, nx + 1):
    the energy, and 0 over a map's hidden cells."""
    nx, ny = surface_resolution(field)
    b = drawn_bounds(field.scenario)
    if b == field.bounds:
        return surface.grid(field, nx + 1, ny + 1)  # on the kernel where it is loaded; in bounded memory
    X, Y = np.meshgrid(np.linspace(b.xmin, b.xmax, nx + 1), np.linspace(b.ymin, b.ymax, ny + 1))
    pts = np.stack([X.ravel(), Y.ravel()], axis=1)
    G = surface.energy(field, pts).reshape(X.shape)
    return X, Y, np.where(hidden_at(field, pts).reshape(X.shape), 0.0, G)


def hidden_at(field: EnergyField, points: np.ndarray) -> np.ndarray:
    """Whether each point (n, 2) lies in a map's hidden cell (none without a map)."""
    sc = field.scenario
    if sc.map is None:
        return np.zeros(len(points), dtype=bool)
    grid = sc.map.grid
    ox, oy = grid.origin
    col = np.clip(np.floor((points[:, 0] - ox) / grid.resolution).astype(int), 0, grid.width - 1)
    up = np.clip(np.floor((points[:, 1] - oy) / grid.resolution).astype(int), 0, grid.height - 1)
    return np.asarray(hidden_cells(grid)[grid.height - 1 - up, col])


def surface_mesh(field: EnergyField, grid: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> trimesh.Trimesh:
    nx, ny = surface_resolution(field)
    X, Y, G = grid if grid is not None else surface_grid(field)
    z = G * height_scale(field)
    verts = np.stack([X.ravel(), Y.ravel(), z.ravel()], axis=1)
    idx = np.arange((nx + 1) * (ny + 1)).reshape(ny + 1, nx + 1)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    colors = viridis(G.ravel() / ENERGY_TOP)
    colors[hidden_at(field, verts[:, :2])] = UNKNOWN_RGB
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
    return grid_height(X, Y, G, points) * height_scale(field)


def grid_height(X: np.ndarray, Y: np.ndarray, G: np.ndarray, points: np.ndarray) -> np.ndarray:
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
    b = drawn_bounds(field.scenario)
    polys = [densify(ob.outline(), min(b.width / nx, b.height / ny) / 2) for ob in obstacles]
    if not polys:
        return []
    pts = np.concatenate(polys)
    g = surface.energy(field, pts)  # on the kernel where it is loaded: 500 outlines are many points
    if grid is not None:
        g = np.maximum(g, grid_height(*grid, pts))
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
