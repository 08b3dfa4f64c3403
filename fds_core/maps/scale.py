"""Map-scale lengths: the planner's automatic ``T`` on a map, from the map's cell rather than its extent.

Off a map, an automatic ``T`` is the map's longer side ``S`` / 50 (:meth:`fds_core.scenario.PlannerSettings.resolved`):
the paper's 10 × 10 map and its 0.2.  On an occupancy map that ties the energy's soft edge to the map's extent,
not to its passages: on a 384² SLAM map of 0.05 m cells ``T`` is 0.38 m, 7.7 cells, and the energy's support
(``support·T`` beyond each cell, 15 cells) closes every door a few cells wide; on a 2048² map it is 41 cells.
A map's narrowest passage is one cell, whatever its extent, so on a map (``map_lengths = "cell"``, the default)
an automatic ``T`` is :data:`MAP_T_CELLS` of a cell: the support of two ``T`` reaches 0.8 of a cell beyond a
wall, short of the wall opposite across a one-cell corridor.  (Measured on ``fds bench --maps``'s 32², 64² and
384² maps: at 0.5 of a cell the paths are a few per cent longer, the worst 1.05 × the octile optimum, at 0.3
shorter still and nearer the walls; docs/performance.md.)  The robot's radius does not enter: the energy sees the
obstacles grown by it (:func:`fds_core.geometry.grown`), so a passage the robot fits through is still a whole
number of cells less the robot's width, and ``T`` stays the scale of the cells.  ``map_lengths = "extent"``
keeps ``S`` / 50 on a map too (the reading before this one).
"""

from __future__ import annotations

#: An automatic ``T`` on a map, in cells.
MAP_T_CELLS = 0.4


def map_T(resolution: float) -> float:
    """The automatic ``T`` on a map of cells ``resolution`` wide (map units)."""
    return MAP_T_CELLS * resolution
