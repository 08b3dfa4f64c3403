"""Map-scale lengths: the planner's automatic ``T`` on a map, from the map's cell rather than its extent.

Off a map, an automatic ``T`` is the map's longer side ``S`` / 50 (:meth:`fds_core.scenario.PlannerSettings.resolved`):
the paper's 10 × 10 map and its 0.2.  On an occupancy map that ties the energy's soft edge to the map's extent,
not to its passages: on a 384² SLAM map of 0.05 m cells ``T`` is 0.38 m, 7.7 cells, and the energy's support
(``support·T`` beyond each cell, 15 cells) closes every door a few cells wide; on a 2048² map it is 41 cells.
A map's narrowest passage is one cell, whatever its extent, so on a map (``map_lengths = "cell"``, the default)
an automatic ``T`` is :data:`MAP_T_CELLS` of a cell: the support of two ``T`` reaches 0.8 of a cell beyond a
wall, short of the wall opposite across a one-cell corridor.  (Measured on ``fds bench --maps``'s 32², 64² and
384² maps: at 0.5 of a cell the paths are a few per cent longer, the worst 1.05 × the octile optimum, at 0.3
shorter still and nearer the walls; docs/performance.md.)

The robot's radius (``map_lengths = "room"``, the default): the energy sees the obstacles grown by the radius
(:func:`fds_core.geometry.grown`), so the room a corridor of ``k`` cells leaves is ``k`` cells less the robot's
width, and a cell's centre beside a wall is half a cell less the radius from the grown wall.  With ``T`` still
0.4 of a whole cell, an end there sits inside the soft edge and the plan kinks toward the corridor's middle
(1.185 × the octile optimum at a radius of 0.3 cell).  So ``T`` is :data:`MAP_T_CELLS` of the room left in the
narrowest corridor the robot fits through (:func:`room`): ``0.4·(c − 2r)`` below half a cell; at radius 0 the
cell itself.  ``map_lengths = "cell"`` keeps 0.4 of a cell whatever the radius (the reading before), and
``"extent"`` keeps ``S`` / 50 on a map too.
"""

from __future__ import annotations

import math

#: An automatic ``T`` on a map, in cells.
MAP_T_CELLS = 0.4


#: The room :func:`room` gives at least, in cells (a radius just short of a whole number of half cells).
ROOM_FLOOR = 0.05


def room(resolution: float, radius: float = 0.0) -> float:
    """The free width of the narrowest corridor (a whole number of cells ``resolution`` wide) that a disc of
    ``radius`` fits through, less the disc's width: ``k·c − 2r`` for the least ``k`` with ``k·c > 2r``, and
    at least :data:`ROOM_FLOOR` of a cell (map units)."""
    c, r = float(resolution), max(float(radius), 0.0)
    k = math.floor(2.0 * r / c * (1.0 + 1e-9)) + 1  # a radius of whole half cells in rounding: the next room
    return max(k * c - 2.0 * r, ROOM_FLOOR * c)


def map_T(resolution: float, radius: float = 0.0, reading: str = "room") -> float:
    """The automatic ``T`` on a map of cells ``resolution`` wide (map units): :data:`MAP_T_CELLS` of the
    :func:`room` a robot of ``radius`` has (``reading = "room"``) or of the cell (``"cell"``)."""
    return MAP_T_CELLS * (room(resolution, radius) if reading == "room" else resolution)
