"""Heavy scenarios for the memory and time budget tests: issue 22's F1 (500 convex 64-vertex polygons) and
F9 (500 circles with ``support: null``)."""

from __future__ import annotations

import math
from typing import Any

from fds_core.scenario import Scenario


def polygons(count: int = 500, vertices: int = 64, **planner: Any) -> Scenario:
    """``count`` regular ``vertices``-gons on a grid over a 100 × 100 map, the start and goal in its corners."""
    side = math.ceil(math.sqrt(count))
    pitch = 90.0 / side
    obstacles = []
    for i in range(count):
        cx, cy = 5.0 + pitch * (i % side + 0.5), 5.0 + pitch * (i // side + 0.5)
        r = 0.3 * pitch
        ring = [
            (cx + r * math.cos(2 * math.pi * k / vertices), cy + r * math.sin(2 * math.pi * k / vertices))
            for k in range(vertices)
        ]
        obstacles.append({"type": "polygon", "vertices": ring})
    return Scenario.model_validate(
        {
            "name": f"{count} polygons",
            "bounds": {"xmin": 0, "xmax": 100, "ymin": 0, "ymax": 100},
            "start": [1, 1],
            "goal": [99, 99],
            "obstacles": obstacles,
            "planner": planner,
        }
    )


def circles(count: int = 500, **planner: Any) -> Scenario:
    """``count`` circles on a grid over a 100 × 100 map, the paper's far-field floor (``support: null``)."""
    side = math.ceil(math.sqrt(count))
    pitch = 90.0 / side
    obstacles = [
        {
            "type": "circle",
            "center": [5.0 + pitch * (i % side + 0.5), 5.0 + pitch * (i // side + 0.5)],
            "radius": 0.3 * pitch,
        }
        for i in range(count)
    ]
    return Scenario.model_validate(
        {
            "name": f"{count} circles",
            "bounds": {"xmin": 0, "xmax": 100, "ymin": 0, "ymax": 100},
            "start": [1, 1],
            "goal": [99, 99],
            "obstacles": obstacles,
            "planner": {"support": None, **planner},
        }
    )
