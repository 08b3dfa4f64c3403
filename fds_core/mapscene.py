"""A scenario's map: the ``"map"`` key, the occupancy grid it reads, and the grid's occupied cells as the
scenario's static rectangles.

``"map": {"file": "office.yaml", "unknown": "blocked"}`` names a ROS ``map.yaml``, a MovingAI ``.map`` or a
bare PGM/PNG image (``resolution`` and ``origin`` only for a bare image).  A relative ``file`` is taken
from the scenario file's folder and stored resolved, so a scenario copied and validated again reads the
same map.  The grid is read once per file (a small cache keyed by the file's name, size and time) with
the bounded readers of :mod:`fds_core.maps`.

The occupied cells become the disjoint axis-aligned rectangles of :func:`fds_core.maps.rectangles`,
each the paper's eq. 4 rectangle for the energy; their union is exactly the occupied cells' squares, so
the exact collision and clearance against them are exact against the cells.  They do not count against
the scenario's 500-obstacle cap (a map brings hundreds or thousands).
"""

from __future__ import annotations

import itertools
import os
import weakref
from collections import OrderedDict
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import Field, PrivateAttr, ValidationInfo, field_validator, model_validator

from .inputs import Float
from .maps import MapError, OccupancyGrid, clearance_blocked, distance_to_blocked, load_map, rectangles
from .shapes import MAX_COORDINATE, Array, Point, _Model

#: The files a map can be read from, by extension.
MAP_SUFFIXES = (".yaml", ".yml", ".map", ".pgm", ".png")
IMAGE_SUFFIXES = (".pgm", ".png")
#: Grids kept in memory: read from files (by name, size and time), and given directly without an owner
#: (:meth:`MapSpec.of_grid`), the most recent of each.
_CACHE_SIZE = 8
_files: OrderedDict[tuple[Any, ...], tuple[tuple[int, int, int], OccupancyGrid]] = OrderedDict()
#: Every grid given directly, by its ``grid:`` name, held weakly: a name resolves while something holds its
#: grid (a scenario on it, its :class:`MapHolder`, or :data:`_recent`) and not after.
_given: weakref.WeakValueDictionary[str, OccupancyGrid] = weakref.WeakValueDictionary()
_recent: OrderedDict[str, OccupancyGrid] = OrderedDict()
_given_ids = itertools.count(1)
_boxes: weakref.WeakKeyDictionary[OccupancyGrid, tuple[Array, Array]] = weakref.WeakKeyDictionary()
#: The prefix of a grid given directly (no file behind it).
GIVEN_PREFIX = "grid:"


def is_map_file(name: str | os.PathLike[str]) -> bool:
    """Whether ``name`` has a map file's extension (``.yaml``, ``.yml``, ``.map``, ``.pgm``, ``.png``)."""
    return Path(name).suffix.lower() in MAP_SUFFIXES


def _remember(cache: OrderedDict[Any, Any], key: Any, value: Any) -> None:
    cache[key] = value
    cache.move_to_end(key)
    while len(cache) > _CACHE_SIZE:
        cache.popitem(last=False)


def _read_grid(file: str, unknown: str, resolution: float, origin: tuple[float, float]) -> OccupancyGrid:
    """The grid of ``file`` (absolute), read once while the file stays the same."""
    key = (file, unknown, resolution, origin)
    try:
        st = os.stat(file)
        stamp = (st.st_mtime_ns, st.st_size, st.st_ino)
    except OSError:
        stamp = (-1, -1, -1)  # the reader says what is wrong with it
    hit = _files.get(key)
    if hit is not None and hit[0] == stamp:
        _files.move_to_end(key)
        return hit[1]
    grid = load_map(file, "free" if unknown == "free" else "blocked", resolution, origin)
    _remember(_files, key, (stamp, grid))
    return grid


class MapSpec(_Model):
    """The scenario's map (see the module's docstring)."""

    file: str = Field(
        min_length=1,
        max_length=4096,
        description="a ROS map.yaml, a MovingAI .map, or a PGM/PNG image; relative to the scenario file's folder",
    )
    unknown: Literal["blocked", "free"] = Field(
        default="blocked", description="cells the map leaves unknown: blocked (default) or free"
    )
    resolution: Float | None = Field(
        default=None, gt=0, le=MAX_COORDINATE, description="a bare image only: map units per cell (default 1)"
    )
    origin: Point | None = Field(
        default=None, description="a bare image only: the world (x, y) of its bottom-left corner (default [0, 0])"
    )

    _grid: OccupancyGrid | None = PrivateAttr(default=None)

    @field_validator("file")
    @classmethod
    def _resolve(cls, v: str, info: ValidationInfo) -> str:
        ctx = info.context if isinstance(info.context, dict) else {}
        if v.startswith(GIVEN_PREFIX):
            holder = ctx.get("maps")
            if ctx.get("files") is False and not (isinstance(holder, MapHolder) and v in holder):
                raise ValueError("a scenario sent as text cannot name a map held in memory; load the map itself")
            if v not in _given:
                raise ValueError(f"{v!r}: no such map in memory (it was given directly and is gone)")
            return v
        if ctx.get("files") is False:
            raise ValueError("a scenario sent as text cannot name a map file; load the map itself")
        if not is_map_file(v):
            raise ValueError(f"{Path(v).name!r} is not a map file (.yaml, .yml, .map, .pgm or .png)")
        base = ctx.get("base_dir")
        p = Path(v)
        if not p.is_absolute():
            p = Path(base if base is not None else os.getcwd()) / p
        return os.path.abspath(p)

    @model_validator(mode="after")
    def _load(self) -> MapSpec:
        image = Path(self.file).suffix.lower() in IMAGE_SUFFIXES
        if not image and (self.resolution is not None or self.origin is not None):
            raise ValueError("resolution and origin are for a bare image (.pgm, .png); a map file sets its own")
        if self.file.startswith(GIVEN_PREFIX):
            grid = _given.get(self.file)
            if grid is None:
                raise ValueError(f"{self.file!r}: no such map in memory (it was given directly and is gone)")
            self._grid = grid.with_unknown_free() if self.unknown == "free" else grid
            return self
        res = 1.0 if self.resolution is None else float(self.resolution)
        origin = (0.0, 0.0) if self.origin is None else (float(self.origin[0]), float(self.origin[1]))
        self._grid = _read_grid(self.file, self.unknown, res, origin)
        return self

    @classmethod
    def of_grid(cls, grid: OccupancyGrid, unknown: Literal["blocked", "free"] = "blocked") -> MapSpec:
        """A map given as a grid (generated, read by a program), kept in memory under a ``grid:`` name.

        A scenario on it holds the grid; besides, the few most recent such grids are kept (``_CACHE_SIZE``).
        A name whose grid has gone no longer validates.  A grid one owner must keep, whatever others give
        (a browser session's upload), is given through a :class:`MapHolder` instead."""
        name = _give(grid)
        _remember(_recent, name, grid)
        return cls(file=name, unknown=unknown)

    @property
    def grid(self) -> OccupancyGrid:
        """The occupancy grid, unknown cells blocked or free as :attr:`unknown` says."""
        assert self._grid is not None
        return self._grid

    @property
    def name(self) -> str:
        """The file's name (without its folder), for messages."""
        return Path(self.file).name if not self.file.startswith(GIVEN_PREFIX) else self.grid.source

    def boxes(self) -> tuple[Array, Array]:
        """The occupied cells as disjoint axis-aligned rectangles: (centres (R, 2), sizes (R, 2))."""
        grid = self.grid
        boxes = _boxes.get(grid)
        if boxes is None:  # once per grid, however often a scenario on it is validated again
            centres, sizes = rectangles(grid)
            centres.setflags(write=False)
            sizes.setflags(write=False)
            boxes = _boxes[grid] = (centres, sizes)
        return boxes


def _give(grid: OccupancyGrid) -> str:
    source = "".join(ch if ch.isprintable() else "?" for ch in grid.source)[:200]
    name = f"{GIVEN_PREFIX}{next(_given_ids)}:{source}"
    _given[name] = grid
    return name


class MapHolder:
    """The grids one owner (a browser session) has given, kept alive until it closes.

    Each owner's grids are its own: no other owner's uploads evict them (as :meth:`MapSpec.of_grid`'s few
    process-wide places would), and a scenario sent as text names one of them only when it is validated with
    ``context={"files": False, "maps": holder}`` of the holder that owns it.  It keeps its ``keep`` most
    recent grids; an older one stays while a scenario (the owner's undo history) still refers to it.
    :meth:`close` lets them all go."""

    def __init__(self, keep: int = 4) -> None:
        self._grids: OrderedDict[str, OccupancyGrid] = OrderedDict()
        self._keep = keep

    def spec(self, grid: OccupancyGrid, unknown: Literal["blocked", "free"] = "blocked") -> MapSpec:
        """A map on ``grid`` under a ``grid:`` name this holder keeps."""
        name = _give(grid)
        self._grids[name] = grid
        while len(self._grids) > self._keep:
            self._grids.popitem(last=False)
        return MapSpec(file=name, unknown=unknown)

    def __contains__(self, name: object) -> bool:
        return name in self._grids

    def __len__(self) -> int:
        return len(self._grids)

    def close(self) -> None:
        self._grids.clear()


def endpoint_problem(spec: MapSpec, name: str, p: tuple[float, float], radius: float = 0.0) -> str | None:
    """Why the start or goal ``p`` cannot be used on the map (outside it, in an occupied or unknown cell,
    nearer than ``radius`` to one), or ``None``."""
    grid = spec.grid
    where = f"{name} ({p[0]:g}, {p[1]:g})"
    cell = grid.cell_of(p[0], p[1])
    if cell is None:
        x0, y0, x1, y1 = grid.extent
        return f"{where} lies outside the map {spec.name} (x {x0:g} to {x1:g}, y {y0:g} to {y1:g})"
    col, row = cell
    if grid.occupied[row, col]:
        kind = "an unknown" if grid.unknown[row, col] else "an occupied"
        return f"{where} is in {kind} cell of {spec.name} (column {col}, row {row})"
    if radius > 0:
        d = distance_to_blocked(grid, p[0], p[1])
        if d < radius:
            return f"{where} is {d:.4g} from a blocked cell of {spec.name}, nearer than the robot radius {radius:g}"
    return None


def default_endpoints(spec: MapSpec, radius: float = 0.0) -> tuple[tuple[float, float], tuple[float, float]]:
    """The start and goal a map opens on when none are given: the centres of the free cells nearest the
    map's bottom-left and top-right corners (free with a cell to spare beyond ``radius`` where there are
    such cells, else free at ``radius``).  :class:`MapError` when no cell is free."""
    grid = spec.grid
    free = ~clearance_blocked(grid, radius + grid.resolution)
    if not free.any():
        free = ~clearance_blocked(grid, radius)
    if not free.any():
        raise MapError(f"{spec.name}: no free cell for a robot of radius {radius:g}")
    rows, cols = np.nonzero(free)
    up = grid.height - 1 - rows  # rows counted from the bottom
    a = int(np.argmin(np.hypot(cols, up)))
    b = int(np.argmin(np.hypot(grid.width - 1 - cols, grid.height - 1 - up)))
    return grid.cell_center(int(cols[a]), int(rows[a])), grid.cell_center(int(cols[b]), int(rows[b]))
