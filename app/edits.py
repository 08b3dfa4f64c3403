"""GUI and gizmo events as scenario edits: pure functions from a scenario to a new, validated one.

Each returns a new :class:`~fds_core.scenario.Scenario` (or raises
:class:`~fds_core.scenario.ScenarioError` naming the field, leaving the old
one untouched).  Positions are clamped into the bounds, as a dragged gizmo
or a slider would be.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from pydantic import ValidationError

from fds_core.mapscene import endpoint_problem
from fds_core.scenario import (
    OBSTACLE_TYPES,
    Obstacle,
    Scenario,
    ScenarioError,
    Shape,
    format_validation_error,
    revalidate,
)


def _with_obstacle(sc: Scenario, i: int, change: Callable[[Obstacle], Shape]) -> Scenario:
    """The scenario with obstacle ``i`` changed; a bad value raises ScenarioError naming its field."""
    try:
        new = change(sc.obstacles[i])
    except ValidationError as e:
        raise ScenarioError(format_validation_error(e, root=f"obstacles[{i}]")) from None
    data = sc.model_dump()
    data["obstacles"][i] = new.model_dump()
    return revalidate(data)


def move_obstacle(sc: Scenario, i: int, x: float, y: float) -> Scenario:
    """Obstacle ``i`` with its reference point (its gizmo) at (x, y), clamped into the bounds."""
    return _with_obstacle(sc, i, lambda ob: ob.moved_to(*sc.bounds.clamp(x, y)))


def set_control(sc: Scenario, i: int, key: str, value: float) -> Scenario:
    """Obstacle ``i`` with its slider ``key`` (one of its type's :meth:`~fds_core.scenario.Shape.controls`)
    at ``value``."""
    ob = sc.obstacles[i]
    control = next((c for c in ob.controls() if c.key == key), None)
    if control is None:
        raise ValueError(f"a {ob.type} has no control {key!r}")
    return _with_obstacle(sc, i, lambda ob: control.apply(ob, value, sc.bounds))


def new_obstacle(sc: Scenario, kind: str) -> Shape:
    """A default obstacle of ``kind``, a tenth of the map across, placed off the start–goal line."""
    if kind not in OBSTACLE_TYPES:
        raise ValueError(f"unknown obstacle type {kind!r}")
    b = sc.bounds
    k = len(sc.obstacles)
    # Walk round the map's centre so successive additions do not stack.
    offsets = [(0.25, -0.2), (-0.25, 0.2), (0.2, 0.25), (-0.2, -0.25), (0.0, 0.3), (0.3, 0.0)]
    ox, oy = offsets[k % len(offsets)]
    x, y = sc.bounds.clamp((b.xmin + b.xmax) / 2 + ox * b.width, (b.ymin + b.ymax) / 2 + oy * b.height)
    return OBSTACLE_TYPES[kind].example(x, y, 0.05 * b.size)


def add_obstacle(sc: Scenario, kind: str) -> Scenario:
    return add_shape(sc, new_obstacle(sc, kind))


def add_shape(sc: Scenario, shape: Shape) -> Scenario:
    """``sc`` with ``shape`` (a drawn obstacle, say) added last."""
    data = sc.model_dump()
    data["obstacles"].append(shape.model_dump())
    return revalidate(data)


def remove_obstacle(sc: Scenario, i: int) -> Scenario:
    data = sc.model_dump()
    del data["obstacles"][i]
    return revalidate(data)


def move_endpoint(sc: Scenario, which: str, x: float, y: float) -> Scenario:
    """The start or the goal at (x, y), clamped into the bounds; on a map, refused (ValueError) in an occupied
    or unknown cell or nearer to one than the robot's radius, naming the cell and where it stays."""
    if which not in ("start", "goal"):
        raise ValueError(which)
    p = sc.bounds.clamp(x, y)
    if sc.map is not None:
        problem = endpoint_problem(sc.map, which, p, sc.planner.robot_radius)
        if problem is not None:
            old = getattr(sc, which)
            raise ValueError(f"{problem}: it stays at ({old[0]:.4g}, {old[1]:.4g})")
    data = sc.model_dump()
    data[which] = list(p)
    return revalidate(data)


def set_planner(sc: Scenario, **fields: Any) -> Scenario:
    return sc.with_planner(**fields)


def set_velocity(sc: Scenario, i: int, vx: float, vy: float) -> Scenario:
    """An obstacle's constant velocity (units per time step) for the dynamic run; waypoints are dropped."""
    return _with_obstacle(sc, i, lambda ob: ob.with_velocity(vx, vy))
