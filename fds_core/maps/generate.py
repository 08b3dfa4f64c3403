"""Seeded map generators: random obstacles, rooms, mazes, warehouses, and a SLAM-like ROS map on disk.

Each is deterministic in its seed (numpy's default generator) and works at any size from 8 × 8 up to
the reader's limit.  They return an :class:`OccupancyGrid` in cells (resolution 1, origin (0, 0))
unless told otherwise; the SLAM-like one writes a map.yaml and a PGM as a SLAM tool's map saver would.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .grid import OccupancyGrid
from .images import encode_pgm
from .readers import write_movingai, write_ros_map

MIN_SIDE = 8


def _check(width: int, height: int) -> None:
    if width < MIN_SIDE or height < MIN_SIDE:
        raise ValueError(f"a generated map is at least {MIN_SIDE} × {MIN_SIDE} cells, not {width} × {height}")


def random_map(width: int, height: int, density: float = 0.2, seed: int = 0) -> OccupancyGrid:
    """Each cell blocked with probability ``density`` (MovingAI's random maps)."""
    _check(width, height)
    rng = np.random.default_rng(seed)
    return OccupancyGrid(
        rng.random((height, width)) < density, source=f"random-{width}x{height}-s{seed}", frame="cells"
    )


def room_map(width: int, height: int, room: int = 8, door: int = 2, seed: int = 0) -> OccupancyGrid:
    """Square rooms ``room`` cells wide behind one-cell walls, joined by doors ``door`` cells wide:
    every room is reachable (the doors of a random spanning tree), a third of the other walls have one too."""
    _check(width, height)
    rng = np.random.default_rng(seed)
    pitch = room + 1
    nr, nc = max(1, (height - 1) // pitch), max(1, (width - 1) // pitch)
    occ = np.zeros((height, width), dtype=bool)
    occ[0 : nr * pitch : pitch, :] = True  # the last row and column of rooms reach the outer wall
    occ[:, 0 : nc * pitch : pitch] = True
    occ[-1, :] = occ[:, -1] = True
    for (r, c), (r2, c2) in _spanning_tree_and_extras(nr, nc, rng, extra=1 / 3):
        _open_door(occ, r, c, r2, c2, pitch, min(door, room), rng)
    return OccupancyGrid(occ, source=f"room-{width}x{height}-s{seed}", frame="cells")


def _spanning_tree_and_extras(
    nr: int, nc: int, rng: np.random.Generator, extra: float
) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """Pairs of neighbouring lattice cells: a random spanning tree (depth-first), plus a share of the rest."""
    n = nr * nc
    seen = bytearray(n)
    picks = rng.random(n).tolist()  # one draw per visit: the order of a cell's unvisited neighbours
    flat: list[tuple[int, int]] = []
    start = int(rng.integers(n))
    seen[start] = 1
    stack = [start]
    while stack:
        u = stack[-1]
        r, c = divmod(u, nc)
        nbrs = []
        if c + 1 < nc and not seen[u + 1]:
            nbrs.append(u + 1)
        if r + 1 < nr and not seen[u + nc]:
            nbrs.append(u + nc)
        if c > 0 and not seen[u - 1]:
            nbrs.append(u - 1)
        if r > 0 and not seen[u - nc]:
            nbrs.append(u - nc)
        if not nbrs:
            stack.pop()
            continue
        v = nbrs[int(picks[u] * len(nbrs)) % len(nbrs)]
        picks[u] = (picks[u] * 7.0) % 1.0
        seen[v] = 1
        flat.append((u, v))
        stack.append(v)
    links = [(divmod(u, nc), divmod(v, nc)) for u, v in flat]
    if extra <= 0:
        return links
    tree = {frozenset(pair) for pair in links}
    for r in range(nr):
        for c in range(nc):
            for r2, c2 in ((r, c + 1), (r + 1, c)):
                if r2 < nr and c2 < nc and frozenset(((r, c), (r2, c2))) not in tree and rng.random() < extra:
                    links.append(((r, c), (r2, c2)))
    return links


def _open_door(
    occ: np.ndarray, r: int, c: int, r2: int, c2: int, pitch: int, door: int, rng: np.random.Generator
) -> None:
    """Cut a door in the wall between lattice rooms (r, c) and (r2, c2)."""
    side_by_side = r == r2  # then the wall between them is a column
    r, c = min(r, r2), min(c, c2)
    span = pitch - 1
    at = 1 + int(rng.integers(0, max(1, span - door + 1)))
    if side_by_side:
        wall_c = (c + 1) * pitch
        occ[r * pitch + at : r * pitch + at + door, wall_c] = False
    else:
        wall_r = (r + 1) * pitch
        occ[wall_r, c * pitch + at : c * pitch + at + door] = False


def maze_map(width: int, height: int, corridor: int = 1, seed: int = 0) -> OccupancyGrid:
    """A perfect maze (recursive backtracker): corridors ``corridor`` cells wide between one-cell walls."""
    _check(width, height)
    rng = np.random.default_rng(seed)
    pitch = corridor + 1
    nr, nc = max(1, (height - 1) // pitch), max(1, (width - 1) // pitch)
    occ = np.ones((height, width), dtype=bool)
    rows = (1 + np.arange(nr)[:, None] * pitch + np.arange(corridor)).ravel()
    cols = (1 + np.arange(nc)[:, None] * pitch + np.arange(corridor)).ravel()
    occ[np.ix_(rows, cols)] = False
    links = np.array(_spanning_tree_and_extras(nr, nc, rng, extra=0.0), dtype=np.int64).reshape(-1, 4)
    r0 = 1 + np.minimum(links[:, 0], links[:, 2]) * pitch
    c0 = 1 + np.minimum(links[:, 1], links[:, 3]) * pitch
    across = links[:, 0] == links[:, 2]  # side by side: open the wall column between them
    for k in range(corridor):
        occ[r0[across] + k, c0[across] + corridor] = False
        occ[r0[~across] + corridor, c0[~across] + k] = False
    return OccupancyGrid(occ, source=f"maze-{width}x{height}-s{seed}", frame="cells")


def warehouse_map(width: int, height: int, seed: int = 0) -> OccupancyGrid:
    """An outer wall, racks two cells deep in rows with aisles between, cross aisles, and a few pallets."""
    _check(width, height)
    rng = np.random.default_rng(seed)
    occ = np.zeros((height, width), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    aisle = max(2, width // 24)
    margin = max(2, min(width, height) // 10)
    block = max(4, height // 5)  # rack length between cross aisles
    x = margin
    while x + 2 <= width - margin:
        y = margin
        while y + 2 <= height - margin:
            length = min(block - int(rng.integers(0, max(1, block // 4))), height - margin - y)
            occ[y : y + length, x : x + 2] = True
            y += length + aisle
        x += 2 + aisle
    free = np.argwhere(~occ[1:-1, 1:-1]) + 1
    for k in rng.choice(len(free), size=max(1, len(free) // 400), replace=False):
        r, c = free[k]
        occ[r : r + 1, c : c + 1] = True  # pallets in the aisles
    return OccupancyGrid(occ, source=f"warehouse-{width}x{height}-s{seed}", frame="cells")


def room_corridor_map(width: int, height: int, seed: int = 0, resolution: float = 1.0) -> OccupancyGrid:
    """A corridor along the middle with rooms on both sides, each room a door onto the corridor."""
    _check(width, height)
    rng = np.random.default_rng(seed)
    occ = np.zeros((height, width), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    corr = max(3, height // 8)
    top = (height - corr) // 2
    bottom = top + corr
    occ[top, :] = occ[bottom, :] = True
    x = 0
    while x < width - 1:
        room_w = int(rng.integers(max(4, width // 8), max(5, width // 4)))
        nxt = min(x + room_w, width - 1)
        if width - 1 - nxt < 4:  # no sliver of a room at the end
            nxt = width - 1
        occ[:top, nxt] = occ[bottom:, nxt] = True
        door = max(2, corr // 2)
        for wall_r in (top, bottom):
            d0 = x + 1 + int(rng.integers(0, max(1, nxt - x - door)))
            occ[wall_r, d0 : min(d0 + door, nxt)] = False
        x = nxt
    occ[:, -1] = True
    return OccupancyGrid(occ, resolution=resolution, source=f"room-corridor-{width}x{height}-s{seed}")


def slam_like_map(
    yaml_path: str | os.PathLike[str], width: int = 384, height: int = 384, seed: int = 0, resolution: float = 0.05
) -> Path:
    """Write a map as a SLAM run would leave it: the building of :func:`room_corridor_map` seen by a
    laser — walls ragged (one to three pixels thick, a few gaps), speckle, unknown (205) outside the walls
    and in pockets the scans missed, free 254, occupied 0 — as ``yaml_path`` and a PGM beside it."""
    _check(width, height)
    rng = np.random.default_rng(seed)
    iw, ih = int(width * 0.8), int(height * 0.7)
    inner = room_corridor_map(iw, ih, seed=seed).occupied
    x0, y0 = (width - iw) // 2, (height - ih) // 2
    walls = np.zeros((height, width), dtype=bool)
    walls[y0 : y0 + ih, x0 : x0 + iw] = inner
    ragged = walls.copy()
    for dr, dc in ((1, 0), (0, 1), (-1, 0), (0, -1)):
        grow = np.roll(walls, (dr, dc), axis=(0, 1)) & (rng.random(walls.shape) < 0.35)
        ragged |= grow
    ragged &= ~(walls & (rng.random(walls.shape) < 0.03))  # a few laser gaps
    explored = np.zeros_like(walls)
    explored[y0 + 1 : y0 + ih - 1, x0 + 1 : x0 + iw - 1] = True
    values = np.full((height, width), 205, dtype=np.uint8)
    values[explored] = 254
    for _ in range(max(1, (iw * ih) // 4000)):  # pockets behind furniture the scans never reached
        r, c, k = int(rng.integers(y0, y0 + ih)), int(rng.integers(x0, x0 + iw)), int(rng.integers(2, 6))
        rr, cc = np.ogrid[-k : k + 1, -k : k + 1]
        window = values[max(r - k, 0) : r + k + 1, max(c - k, 0) : c + k + 1]
        disc = (rr**2 + cc**2 <= k * k)[max(k - r, 0) :, max(k - c, 0) :][: window.shape[0], : window.shape[1]]
        window[disc] = 205
    speckle = explored & (rng.random(walls.shape) < 0.002)
    values[ragged | speckle] = 0
    grid = OccupancyGrid(values == 0, resolution, (-width * resolution / 2, -height * resolution / 2), "slam-like")
    out = write_ros_map(grid, yaml_path, values=values)
    return out


def write_pgm(path: str | os.PathLike[str], values: np.ndarray) -> Path:
    """An 8-bit binary PGM of ``values`` (H, W), row 0 at the top."""
    p = Path(path)
    p.write_bytes(encode_pgm(values))
    return p


#: The map presets shipped in static/maps/, as (file name, how it is made).
PRESETS = {
    "office.yaml": "a room-and-corridor office, 120 × 80 cells of 0.1 m (ROS map_server YAML + PGM)",
    "warehouse.map": "a warehouse, 128 × 96 cells (MovingAI)",
}


def write_presets(folder: str | os.PathLike[str]) -> list[Path]:
    """Write the map presets (:data:`PRESETS`) into ``folder``; the files in static/maps/ are these."""
    d = Path(folder)
    office = room_corridor_map(120, 80, seed=7, resolution=0.1)
    office = OccupancyGrid(office.occupied, 0.1, (0.0, 0.0), "office.yaml")
    yaml_path = write_ros_map(office, d / "office.yaml")
    warehouse = warehouse_map(128, 96, seed=7)
    return [yaml_path, yaml_path.with_suffix(".pgm"), write_movingai(warehouse, d / "warehouse.map")]
