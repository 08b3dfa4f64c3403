"""Maps as planning scenes: ROS map_server maps, MovingAI benchmark maps and images, read into an
:class:`OccupancyGrid`; its occupied cells as few rectangles; a robot radius; the octile optimum.

See docs/maps.md for the formats, the world frame and the limits.
"""

from .grid import MAX_CELLS_PER_SIDE, MapError, OccupancyGrid
from .images import Thresholds
from .octile import OctilePath, disc_can_join, octile_path, octile_path_cells, octile_search
from .readers import (
    MAP_PRESET_DIR,
    format_movingai,
    load_map,
    map_presets,
    parse_movingai,
    parse_ros_yaml,
    read_image_map,
    read_movingai,
    read_ros_map,
    write_movingai,
    write_ros_map,
)
from .rects import cells_to_world, clearance_blocked, covers_exactly, distance_to_blocked, rectangle_cells, rectangles

__all__ = [
    "MAP_PRESET_DIR",
    "MAX_CELLS_PER_SIDE",
    "MapError",
    "OccupancyGrid",
    "OctilePath",
    "Thresholds",
    "cells_to_world",
    "clearance_blocked",
    "covers_exactly",
    "disc_can_join",
    "distance_to_blocked",
    "format_movingai",
    "load_map",
    "map_presets",
    "octile_path",
    "octile_path_cells",
    "octile_search",
    "parse_movingai",
    "parse_ros_yaml",
    "read_image_map",
    "read_movingai",
    "read_ros_map",
    "rectangle_cells",
    "rectangles",
    "write_movingai",
    "write_ros_map",
]
