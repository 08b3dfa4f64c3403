"""A map's occupied cells as few axis-aligned rectangles, and the map inflated by a robot's radius.

Each rectangle becomes the paper's eq. 4 rectangle obstacle, so the energy stays the paper's.  The
rectangles tile the occupied cells exactly — their union *is* the union of the occupied cells' squares
(:func:`covers_exactly` checks it) — so a collision or clearance computed against the rectangles is
exact against the cells.

The tiling merges runs: each row's runs of occupied cells, then runs with the same columns in
consecutive rows into one rectangle.  It is done both ways (rows, and columns of the transposed grid)
and the one with fewer rectangles is kept.
"""

from __future__ import annotations

import numpy as np

from .grid import MapError, OccupancyGrid


def _runs(occ: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(row, first column, last column + 1) of every run of True cells, sorted by row then column."""
    h, w = occ.shape
    padded = np.zeros((h, w + 2), dtype=np.int8)
    padded[:, 1:-1] = occ
    d = np.diff(padded, axis=1)
    r0, c0 = np.nonzero(d == 1)
    r1, c1 = np.nonzero(d == -1)
    # np.nonzero walks row-major, so starts and ends pair up in order.
    assert np.array_equal(r0, r1)
    return r0, c0, c1


def _merge_runs(occ: np.ndarray) -> np.ndarray:
    """Rectangles (row0, col0, row1, col1), half-open cell indices, from runs merged down the rows."""
    rows, c0, c1 = _runs(occ)
    n = rows.size
    if n == 0:
        return np.zeros((0, 4), dtype=np.int64)
    w1 = occ.shape[1] + 1
    key = (rows.astype(np.int64) * w1 + c0) * w1 + c1  # sorted, since runs are in row-major order
    # A run continues the rectangle of the run with the same columns in the row above.
    above = (rows.astype(np.int64) - 1) * w1 * w1 + c0 * w1 + c1
    j = np.searchsorted(key, above)
    j_ok = np.minimum(j, n - 1)
    pred = np.where((j < n) & (key[j_ok] == above), j_ok, -1)
    head = np.where(pred < 0, np.arange(n), pred)
    while True:  # pointer jumping: every run learns the first run of its rectangle
        nxt = head[head]
        if np.array_equal(nxt, head):
            break
        head = nxt
    heads = np.nonzero(pred < 0)[0]
    last_row = np.full(n, -1, dtype=np.int64)
    np.maximum.at(last_row, head, rows)
    return np.stack([rows[heads], c0[heads], last_row[heads] + 1, c1[heads]], axis=1).astype(np.int64)


def rectangle_cells(occupied: np.ndarray) -> np.ndarray:
    """The occupied cells as disjoint rectangles: (N, 4) ints (row0, col0, row1, col1), half-open,
    row 0 at the image's top."""
    occ = np.asarray(occupied, dtype=bool)
    by_rows = _merge_runs(occ)
    by_cols = _merge_runs(occ.T)[:, [1, 0, 3, 2]]
    return by_rows if len(by_rows) <= len(by_cols) else by_cols


def cells_to_world(grid: OccupancyGrid, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(centres (N, 2), sizes (N, 2)) in world units of cell rectangles (row0, col0, row1, col1)."""
    r = grid.resolution
    ox, oy = grid.origin
    c = np.asarray(cells, dtype=np.float64).reshape(-1, 4)
    x0 = ox + c[:, 1] * r
    x1 = ox + c[:, 3] * r
    y0 = oy + (grid.height - c[:, 2]) * r
    y1 = oy + (grid.height - c[:, 0]) * r
    return np.stack([(x0 + x1) / 2, (y0 + y1) / 2], axis=1), np.stack([x1 - x0, y1 - y0], axis=1)


def rectangles(grid: OccupancyGrid) -> tuple[np.ndarray, np.ndarray]:
    """The grid's blocked cells as few axis-aligned rectangles: (centres (N, 2), sizes (N, 2)), world units."""
    return cells_to_world(grid, rectangle_cells(grid.occupied))


def covers_exactly(grid: OccupancyGrid, centres: np.ndarray, sizes: np.ndarray, tol: float = 1e-9) -> bool:
    """Whether the rectangles' union is exactly the union of the grid's blocked cells' squares.

    Each rectangle's sides must lie on cell edges (within ``tol`` cells); then the cells it covers are
    painted and compared with ``grid.occupied``.
    """
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    sizes = np.asarray(sizes, dtype=np.float64).reshape(-1, 2)
    if len(centres) != len(sizes) or np.any(sizes <= 0):
        return False
    ox, oy = grid.origin
    r = grid.resolution
    cx0 = (centres[:, 0] - sizes[:, 0] / 2 - ox) / r
    cx1 = (centres[:, 0] + sizes[:, 0] / 2 - ox) / r
    up0 = (centres[:, 1] - sizes[:, 1] / 2 - oy) / r  # cells counted from the bottom
    up1 = (centres[:, 1] + sizes[:, 1] / 2 - oy) / r
    edges = np.stack([cx0, cx1, up0, up1], axis=1)
    snapped = np.rint(edges)
    if np.any(np.abs(edges - snapped) > tol):
        return False
    e = snapped.astype(np.int64)
    h, w = grid.occupied.shape
    if np.any(e[:, 0] < 0) or np.any(e[:, 1] > w) or np.any(e[:, 2] < 0) or np.any(e[:, 3] > h):
        return False
    row0, row1 = h - e[:, 3], h - e[:, 2]
    paint = np.zeros((h + 1, w + 1), dtype=np.int64)  # 2-D difference array, summed below
    np.add.at(paint, (row0, e[:, 0]), 1)
    np.add.at(paint, (row0, e[:, 1]), -1)
    np.add.at(paint, (row1, e[:, 0]), -1)
    np.add.at(paint, (row1, e[:, 1]), 1)
    covered = paint.cumsum(axis=0).cumsum(axis=1)[:h, :w] > 0
    return bool(np.array_equal(covered, grid.occupied))


def clearance_blocked(grid: OccupancyGrid, radius: float) -> np.ndarray:
    """Cells a disc of ``radius`` (world units) centred on the cell's centre cannot stand in.

    A cell is blocked if it is blocked in the grid, or if its centre is closer than ``radius`` to a blocked
    cell's square (the exact Euclidean distance from a point to a square; a disc that only touches a
    square fits).  (H, W) booleans like ``grid.occupied``; the map's outer edge is not an obstacle.
    """
    return blocked_within(grid, square_gaps(grid, radius), radius)


def square_gaps(grid: OccupancyGrid, radius: float) -> np.ndarray | None:
    """Each cell centre's squared distance (in cells²) to the nearest blocked cell's square, exact where it
    is below ``radius`` (world units) and at least ``radius²`` elsewhere; ``None`` when nothing is blocked or
    ``radius`` is 0.  :func:`blocked_within` reads it at any radius up to ``radius`` (the same cells as
    :func:`clearance_blocked` there), so several radii cost one pass."""
    return _gaps(grid, radius, 0.5)


def centre_gaps(grid: OccupancyGrid, radius: float) -> np.ndarray | None:
    """Each cell centre's squared distance (in cells²) to the nearest blocked cell's *centre*, exact where it
    is below ``radius`` (world units), as :func:`square_gaps` is.

    It bounds every point of the cell: the farthest point of a cell's square from another cell's square is one
    of its corners (the distance to a convex set is convex), and that corner is as far from the square as the
    two centres are from each other (one cell less on each axis, plus the cell's own width).  So no point of a
    cell whose centre lies within ``radius`` of a blocked cell's centre keeps a disc of ``radius`` clear: a
    path of the disc crosses only cells beyond it (:func:`~fds_core.maps.octile.disc_can_join`)."""
    return _gaps(grid, radius, 0.0)


def _gaps(grid: OccupancyGrid, radius: float, half: float) -> np.ndarray | None:
    """The squared distances of :func:`square_gaps` (``half`` = 0.5: to the squares) or of
    :func:`centre_gaps` (0: to the centres)."""
    if not (np.isfinite(radius) and radius >= 0):
        raise MapError(f"radius must be ≥ 0, not {radius}")
    occ = grid.occupied
    if radius == 0 or not occ.any():
        return None
    rc = radius / grid.resolution  # in cells
    h, w = occ.shape
    reach = int(np.floor(rc + half)) + 1  # offsets beyond this are ≥ rc away
    # Per column: the vertical distance (in cells) from each cell to the nearest blocked cell in it.
    big = h + w + reach + 2
    vert = np.where(occ, 0, big).astype(np.int64)
    for i in range(1, h):
        np.minimum(vert[i], vert[i - 1] + 1, out=vert[i])
    for i in range(h - 2, -1, -1):
        np.minimum(vert[i], vert[i + 1] + 1, out=vert[i])
    # A centre dk cells from a square's row (or column) is max(dk − ½, 0) cells from its side, dk from its centre.
    gap_v = np.maximum(vert - half, 0.0) ** 2
    best = gap_v.copy()
    for d in range(1, min(reach, w - 1) + 1):
        g = (d - half) ** 2
        np.minimum(best[:, d:], gap_v[:, :-d] + g, out=best[:, d:])
        np.minimum(best[:, :-d], gap_v[:, d:] + g, out=best[:, :-d])
    return best


def blocked_within(grid: OccupancyGrid, gaps: np.ndarray | None, radius: float) -> np.ndarray:
    """:func:`clearance_blocked` at ``radius`` from :func:`square_gaps` made at that radius or a larger one
    (offsets it left out are farther than either radius: the same cells)."""
    if not (np.isfinite(radius) and radius >= 0):
        raise MapError(f"radius must be ≥ 0, not {radius}")
    occ = grid.occupied
    if gaps is None or radius == 0:
        return occ.copy()
    rc = radius / grid.resolution
    return occ | (gaps < rc * rc)


def distance_to_blocked(grid: OccupancyGrid, x: float, y: float) -> float:
    """Exact distance from world point (x, y) to the nearest blocked cell's square (0 inside one; inf if
    none).  One point, all cells: for checking, not for planning loops."""
    rows, cols = np.nonzero(grid.occupied)
    if rows.size == 0:
        return float("inf")
    r = grid.resolution
    ox, oy = grid.origin
    x0 = ox + cols * r
    y0 = oy + (grid.height - 1 - rows) * r
    dx = np.maximum(np.maximum(x0 - x, x - (x0 + r)), 0.0)
    dy = np.maximum(np.maximum(y0 - y, y - (y0 + r)), 0.0)
    return float(np.sqrt(dx * dx + dy * dy).min())
