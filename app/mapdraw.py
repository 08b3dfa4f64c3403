"""A map's cells drawn on the energy landscape: one texture draped over the surface mesh, not a scene node
per cell.

The texture is the occupancy grid as grey levels — free white, occupied near black, unknown grey — that
multiplies the surface's viridis vertex colours: free cells keep the landscape's colours, walls show black on
their energy plateau, and unknown cells kept blocked, drawn flat and light grey by :mod:`app.landscape`, a
mid grey floor round the arena.  A map larger than :data:`TEXTURE_MAX_SIDE` cells a side is decimated by whole blocks,
a block taking its darkest cell (occupied over unknown over free), so a wall one cell thick still shows.
The surface itself stays :mod:`app.landscape`'s (at most 161 × 161 vertices whatever the map's size).
"""

from __future__ import annotations

import math
import weakref

import numpy as np
import trimesh
from PIL import Image

from fds_core.maps import OccupancyGrid

#: The texture's longer side at most, in pixels (a 2048 × 2048 map is drawn 2 × 2 cells a pixel).
TEXTURE_MAX_SIDE = 1024
#: Grey levels multiplying the landscape's colours.
FREE_GREY = 255
UNKNOWN_FREE_GREY = 200  # unknown cells the planner may cross (the map's unknown: free)
UNKNOWN_GREY = 170  # unknown cells kept blocked (flat, on the landscape's light grey: a mid grey floor)
OCCUPIED_GREY = 30

_textures: weakref.WeakKeyDictionary[OccupancyGrid, tuple[Image.Image, int]] = weakref.WeakKeyDictionary()


def decimation(grid: OccupancyGrid) -> int:
    """Cells a texture pixel spans along each side (1 up to :data:`TEXTURE_MAX_SIDE` cells a side)."""
    return max(1, math.ceil(max(grid.width, grid.height) / TEXTURE_MAX_SIDE))


def occupancy_grey(grid: OccupancyGrid) -> np.ndarray:
    """The texture's pixels: (h + 2, w + 2) uint8 grey levels, row 0 the map's top, with a one-pixel white
    border (where the surface reaches beyond the map)."""
    k = decimation(grid)
    h, w = -(-grid.height // k), -(-grid.width // k)
    known = grid.occupied & ~grid.unknown
    unknown_blocked = grid.unknown & grid.occupied
    unknown_free = grid.unknown & ~grid.occupied
    grey = np.full((h, w), FREE_GREY, np.uint8)
    for cells, level in ((unknown_free, UNKNOWN_FREE_GREY), (unknown_blocked, UNKNOWN_GREY), (known, OCCUPIED_GREY)):
        grey[_any_in_block(cells, k, h, w)] = level  # darker levels last: a block takes its darkest cell
    return np.pad(grey, 1, constant_values=FREE_GREY)


def _any_in_block(cells: np.ndarray, k: int, h: int, w: int) -> np.ndarray:
    if k == 1:
        return cells
    padded = np.zeros((h * k, w * k), dtype=bool)
    padded[: cells.shape[0], : cells.shape[1]] = cells
    return np.asarray(padded.reshape(h, k, w, k).any(axis=(1, 3)))


def texture(grid: OccupancyGrid) -> tuple[Image.Image, int]:
    """The grid's texture image and its decimation, made once per grid."""
    hit = _textures.get(grid)
    if hit is None:
        hit = _textures[grid] = (Image.fromarray(occupancy_grey(grid), mode="L"), decimation(grid))
    return hit


def texture_uv(grid: OccupancyGrid, xy: np.ndarray) -> np.ndarray:
    """Texture coordinates of world points ``xy`` (n, 2): u right, v up (glTF's v runs down the image, which
    trimesh flips on export), points off the map clamped to the white border."""
    image, k = texture(grid)
    pw, ph = image.size
    x0, _, _, y1 = grid.extent
    # Pixel 1 .. pw - 1 spans the map (k cells a pixel; the last block may overhang the map's far edge).
    span_x, span_y = (pw - 2) * k * grid.resolution, (ph - 2) * k * grid.resolution
    u = (1.0 + (xy[:, 0] - x0) / span_x * (pw - 2)) / pw
    top = y1 - span_y  # the bottom of the last row of blocks (at or below the map's bottom edge)
    v = (1.0 + (xy[:, 1] - top) / span_y * (ph - 2)) / ph
    return np.stack([np.clip(u, 0.5 / pw, 1 - 0.5 / pw), np.clip(v, 0.5 / ph, 1 - 0.5 / ph)], axis=1)


def drape(mesh: trimesh.Trimesh, grid: OccupancyGrid) -> trimesh.Trimesh:
    """``mesh`` (the landscape, vertex-coloured) with the map's texture over it, its vertex colours kept."""
    image, _ = texture(grid)
    assert isinstance(mesh.visual, trimesh.visual.ColorVisuals)
    colors = np.asarray(mesh.visual.vertex_colors, dtype=np.uint8)
    out = trimesh.Trimesh(vertices=mesh.vertices, faces=mesh.faces, process=False)
    # glTF's default factors, as the landscape without a map is drawn (it has no material of its own).
    material = trimesh.visual.material.PBRMaterial(baseColorTexture=image, metallicFactor=1.0, roughnessFactor=1.0)
    visual = trimesh.visual.TextureVisuals(uv=texture_uv(grid, np.asarray(mesh.vertices)[:, :2]), material=material)
    visual.vertex_attributes["color"] = colors
    out.visual = visual
    return out
