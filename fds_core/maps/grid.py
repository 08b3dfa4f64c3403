"""The occupancy grid every map reader returns, and its world frame.

The frame is the one ROS's ``map_server`` and nav2 use: x to the right, y up.  The grid is stored as
the image is drawn: ``occupied[row, col]`` with row 0 the image's *top* row.  So cell (col, row) of a
grid ``H`` rows high spans

    x ∈ origin_x + [col, col + 1]·resolution
    y ∈ origin_y + [H − 1 − row, H − row]·resolution

(the image's bottom-left corner is at ``origin``).  ROS maps are in metres; MovingAI maps in cells
(resolution 1, origin (0, 0)).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..inputs import ScenarioError

#: The largest map read, in cells along either side.
MAX_CELLS_PER_SIDE = 2048


class MapError(ScenarioError):
    """A map that cannot be used; ``str()`` is one line naming the file and the field."""


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """A map as boolean cells, with where it sits in the world.

    ``occupied``: (H, W) booleans, True where the planner must not go (occupied cells, and unknown
    ones unless the map was read with ``unknown="free"``), indexed ``[row, col]``, row 0 at the top.
    ``unknown``: (H, W) booleans, the cells the file left unknown (whether or not they are blocked).
    ``resolution``: the side of one cell in map units.  ``origin``: the world (x, y) of the grid's
    bottom-left corner.  ``source``: the file's name (or a generator's).  ``frame``: ``"map"`` (metres,
    a ROS map or an image) or ``"cells"`` (a MovingAI map: one unit per cell).
    """

    occupied: np.ndarray
    resolution: float = 1.0
    origin: tuple[float, float] = (0.0, 0.0)
    source: str = "grid"
    frame: str = "map"
    unknown: np.ndarray = field(default=None)  # type: ignore[arg-type]

    def __post_init__(self) -> None:
        occ = np.ascontiguousarray(self.occupied, dtype=bool)
        if occ.ndim != 2 or occ.shape[0] < 1 or occ.shape[1] < 1:
            raise MapError(f"{self.source}: a map is a non-empty 2-D grid, not shape {occ.shape}")
        if occ.shape[0] > MAX_CELLS_PER_SIDE or occ.shape[1] > MAX_CELLS_PER_SIDE:
            raise MapError(_too_large(self.source, occ.shape[1], occ.shape[0]))
        if not (np.isfinite(self.resolution) and self.resolution > 0):
            raise MapError(f"{self.source}: resolution must be > 0, not {self.resolution}")
        unk = np.zeros_like(occ) if self.unknown is None else np.ascontiguousarray(self.unknown, dtype=bool)
        if unk.shape != occ.shape:
            raise MapError(f"{self.source}: unknown cells' shape {unk.shape} is not the grid's {occ.shape}")
        object.__setattr__(self, "occupied", occ)
        object.__setattr__(self, "unknown", unk)
        object.__setattr__(self, "resolution", float(self.resolution))
        object.__setattr__(self, "origin", (float(self.origin[0]), float(self.origin[1])))

    @property
    def height(self) -> int:
        """Rows (cells along y)."""
        return int(self.occupied.shape[0])

    @property
    def width(self) -> int:
        """Columns (cells along x)."""
        return int(self.occupied.shape[1])

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of the whole grid in world units."""
        ox, oy = self.origin
        return (ox, oy, ox + self.width * self.resolution, oy + self.height * self.resolution)

    def cell_bounds(self, col: int, row: int) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of cell (col, row), row counted from the image's top."""
        ox, oy = self.origin
        r = self.resolution
        return (ox + col * r, oy + (self.height - 1 - row) * r, ox + (col + 1) * r, oy + (self.height - row) * r)

    def cell_center(self, col: int, row: int) -> tuple[float, float]:
        """World (x, y) of cell (col, row)'s centre."""
        x0, y0, x1, y1 = self.cell_bounds(col, row)
        return ((x0 + x1) / 2, (y0 + y1) / 2)

    def cell_of(self, x: float, y: float) -> tuple[int, int] | None:
        """The (col, row) holding world point (x, y), or None outside the grid.

        A point on a shared edge belongs to the cell to its right / above it (the grid's top and right
        edges belong to the last column / the top row).
        """
        ox, oy = self.origin
        cx = (x - ox) / self.resolution
        cy = (y - oy) / self.resolution
        if not (0 <= cx <= self.width and 0 <= cy <= self.height):
            return None
        col = min(int(np.floor(cx)), self.width - 1)
        up = min(int(np.floor(cy)), self.height - 1)  # rows counted from the bottom
        return (col, self.height - 1 - up)

    def blocked_at(self, x: float, y: float) -> bool | None:
        """Whether world point (x, y) is in a blocked cell (None outside the grid)."""
        cell = self.cell_of(x, y)
        return None if cell is None else bool(self.occupied[cell[1], cell[0]])

    def with_unknown_free(self) -> OccupancyGrid:
        """The same map with its unknown cells free (occupied cells stay occupied)."""
        return OccupancyGrid(
            self.occupied & ~self.unknown, self.resolution, self.origin, self.source, self.frame, self.unknown
        )


def _too_large(source: str, width: int, height: int) -> str:
    n = MAX_CELLS_PER_SIDE
    return f"{source}: map is {width} × {height} cells, larger than {n} × {n}"
