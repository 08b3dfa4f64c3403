"""The obstacles a scenario holds (circles, rectangles, convex polygons), the bounds they lie in, and each
shape's sliders in the browser.

Re-exported by :mod:`fds_core.scenario`, so ``from fds_core.scenario import Circle`` keeps working.
Every length is in the scenario's own map units.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated, Any, ClassVar, Literal, Self, get_args

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from .inputs import Float

MAX_POLYGON_VERTICES = 64
MAX_COORDINATE = 1.0e6
#: The least side of a map, and of a map against its coordinates (below: sizes vanish in rounding).
MIN_MAP_SIDE = 1e-6
MIN_MAP_SIDE_RELATIVE = 1e-9

Coordinate = Annotated[Float, Field(ge=-MAX_COORDINATE, le=MAX_COORDINATE)]
Point = tuple[Coordinate, Coordinate]
Array = NDArray[np.float64]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Bounds(_Model):
    """The rectangle the robot and its path stay inside."""

    xmin: Coordinate
    xmax: Coordinate
    ymin: Coordinate
    ymax: Coordinate

    @model_validator(mode="after")
    def _ordered(self) -> Bounds:
        if not self.xmax > self.xmin:
            raise ValueError("xmax must be greater than xmin")
        if not self.ymax > self.ymin:
            raise ValueError("ymax must be greater than ymin")
        least = max(
            MIN_MAP_SIDE, MIN_MAP_SIDE_RELATIVE * max(abs(self.xmin), abs(self.xmax), abs(self.ymin), abs(self.ymax))
        )
        for side, length in (("xmax - xmin", self.width), ("ymax - ymin", self.height)):
            if length < least:
                raise ValueError(f"{side} is {length:.3g}: a map's side must be at least {least:.3g}")
        return self

    @property
    def width(self) -> float:
        return self.xmax - self.xmin

    @property
    def height(self) -> float:
        return self.ymax - self.ymin

    @property
    def size(self) -> float:
        """The map's longer side ``S``: the scale every automatic setting follows."""
        return max(self.width, self.height)

    @property
    def diagonal(self) -> float:
        return math.hypot(self.width, self.height)

    def contains(self, p: tuple[float, float]) -> bool:
        return self.xmin <= p[0] <= self.xmax and self.ymin <= p[1] <= self.ymax

    def clamp(self, x: float, y: float) -> tuple[float, float]:
        """The nearest point inside the bounds (a dragged gizmo or a slider stops at the edge)."""
        return min(max(float(x), self.xmin), self.xmax), min(max(float(y), self.ymin), self.ymax)


@dataclass(frozen=True)
class Control:
    """One slider an obstacle shows in the browser's Obstacles folder, and the edit it makes.

    The app builds its per-obstacle sliders from :meth:`Shape.controls` and nothing else, so a shape's
    controls live with the shape.  ``limits(bounds)``: (min, max, step) on that map; ``value(ob)``: what
    the slider shows; ``apply(ob, v, bounds)``: the obstacle with the slider at ``v`` (validated;
    positions clamped into the bounds, as a dragged gizmo is).  ``motion``: a velocity, shown only while
    the Velocities box is ticked.
    """

    key: str
    label: str
    hint: str
    limits: Callable[[Bounds], tuple[float, float, float]]
    # Any: a type's own controls take that type (a Circle's reads .radius), which Shape cannot spell.
    value: Callable[[Any], float]
    apply: Callable[[Any, float, Bounds], Shape]
    motion: bool = False


def _fraction(low: float, high: float, step: float) -> Callable[[Bounds], tuple[float, float, float]]:
    """Slider limits as fractions of the map's longer side S."""
    return lambda b: (low * b.size, high * b.size, step * b.size)


def _length(
    key: str, label: str, hint: str, high: float, value: Callable[[Any], float], apply: Callable[..., Shape]
) -> Control:
    """A length slider: from S/200 to ``high``·S in steps of S/500."""
    return Control(key, label, hint, _fraction(1 / 200, high, 1 / 500), value, apply)


def _wrap_degrees(a: float) -> float:
    return float((a + 180.0) % 360.0 - 180.0)


class Shape(_Model):
    """What every obstacle is and does, whatever its outline: how it moves in ``fds simulate``, its
    reference point, its outline, its copies moved or scaled, and its sliders in the browser.

    Motion: a constant ``velocity`` (units per time step), or ``waypoints`` its reference point visits
    in order at ``speed`` units per step, stopping at the last (a waypoint repeated: it waits there one
    step).  Neither: it stands still.

    A subclass gives :meth:`reference_point`, :meth:`polygon` (its convex outline, or ``None`` for a
    primitive the energy compiles itself: the circle), :meth:`translated`, :meth:`scaled`,
    :meth:`example` and its own :attr:`CONTROLS`; the rest follows.  docs/extending.md walks through it.
    """

    velocity: Point = (0.0, 0.0)
    waypoints: list[Point] | None = Field(default=None, min_length=1, max_length=1000)
    speed: Float | None = Field(default=None, gt=0, le=MAX_COORDINATE)

    #: The sliders of this type, between the common x / y and vx / vy (see :meth:`controls`).
    CONTROLS: ClassVar[tuple[Control, ...]] = ()

    @model_validator(mode="after")
    def _one_motion(self) -> Self:
        if self.waypoints is not None:
            if tuple(self.velocity) != (0.0, 0.0):
                raise ValueError("give either velocity or waypoints, not both")
            if self.speed is None:
                raise ValueError("waypoints need a speed (units per time step)")
        elif self.speed is not None:
            raise ValueError("speed goes with waypoints")
        return self

    @property
    def moving(self) -> bool:
        return self.waypoints is not None or tuple(self.velocity) != (0.0, 0.0)

    # -- what a shape gives ------------------------------------------------------------------
    def reference_point(self) -> tuple[float, float]:
        """The point that stands for the obstacle: where its gizmo sits, what waypoints move, what
        ``fds simulate`` reports as its centre."""
        raise NotImplementedError

    def polygon(self) -> list[tuple[float, float]] | None:
        """The outline as a convex polygon, counter-clockwise (what the energy and the exact geometry
        compile); ``None`` for a shape compiled as its own primitive (a circle)."""
        raise NotImplementedError

    def translated(self, dx: float, dy: float) -> Self:
        """A copy moved by (dx, dy), validated (its waypoints stay where they are)."""
        raise NotImplementedError

    def scaled(self, k: float) -> Self:
        """A copy ``k`` times the size about its reference point, validated."""
        raise NotImplementedError

    @classmethod
    def example(cls, x: float, y: float, r: float) -> Self:
        """A default obstacle of this type about ``r`` in radius at (x, y): what the Add button adds."""
        raise NotImplementedError

    # -- what follows -------------------------------------------------------------------------
    def outline(self, segments: int = 64) -> Array:
        """The boundary as a closed polyline (k + 1, 2), first point repeated last."""
        v = np.array(self.polygon(), dtype=np.float64)
        return np.vstack([v, v[:1]])

    def extent(self) -> float:
        """The largest distance from the reference point to the outline."""
        cx, cy = self.reference_point()
        return max(math.hypot(vx - cx, vy - cy) for vx, vy in self.polygon() or ())

    def width(self) -> float:
        """The least width across: the shortest edge, or the outline's height over its longest edge."""
        v = np.array(self.polygon(), dtype=np.float64)
        edges = np.hypot(*(np.roll(v, -1, axis=0) - v).T)
        area2 = abs(float(np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1])))
        longest = float(edges.max())
        return float(min(edges.min(), area2 / longest)) if longest > 0 else 0.0

    def moved_to(self, x: float, y: float) -> Self:
        """A copy with its reference point at (x, y)."""
        cx, cy = self.reference_point()
        return self.translated(x - cx, y - cy)

    def with_velocity(self, vx: float, vy: float) -> Self:
        """A copy moving at a constant (vx, vy) units per time step (its waypoints dropped)."""
        return self._replace(velocity=(float(vx), float(vy)), waypoints=None, speed=None)

    @classmethod
    def controls(cls) -> tuple[Control, ...]:
        """Every slider an obstacle of this type shows: x, y, its own, then vx, vy."""
        return (*POSITION_CONTROLS, *cls.CONTROLS, *VELOCITY_CONTROLS)

    def _replace(self, **update: Any) -> Self:
        return type(self).model_validate({**self.model_dump(), **update})


class _Centred(Shape):
    """A shape placed by its ``center``, the reference point."""

    center: Point

    def reference_point(self) -> tuple[float, float]:
        return float(self.center[0]), float(self.center[1])

    def translated(self, dx: float, dy: float) -> Self:
        return self._replace(center=(self.center[0] + dx, self.center[1] + dy))

    def moved_to(self, x: float, y: float) -> Self:
        return self._replace(center=(float(x), float(y)))


def _position_control(axis: int) -> Control:
    """The x (axis 0) or y (1) slider: the reference point, clamped into the bounds."""
    name = "xy"[axis]

    def limits(b: Bounds) -> tuple[float, float, float]:
        lo, hi = (b.xmin, b.xmax) if axis == 0 else (b.ymin, b.ymax)
        return lo, hi, b.size / 500

    def apply(ob: Shape, v: float, b: Bounds) -> Shape:
        p = list(ob.reference_point())
        p[axis] = v
        return ob.moved_to(*b.clamp(p[0], p[1]))

    return Control(name, name, f"Centre {name}, map units", limits, lambda ob: ob.reference_point()[axis], apply)


def _velocity_control(axis: int) -> Control:
    """The vx (axis 0) or vy (1) slider: a constant velocity, up to a tenth of the map per step."""
    name = "v" + "xy"[axis]

    def apply(ob: Shape, v: float, b: Bounds) -> Shape:
        vel = list(ob.velocity)
        vel[axis] = v
        return ob.with_velocity(vel[0], vel[1])

    hint = f"Velocity {'xy'[axis]}, map units per time step (Dynamic run)"
    return Control(name, name, hint, _fraction(-0.1, 0.1, 0.001), lambda ob: ob.velocity[axis], apply, motion=True)


#: Every shape's first and last sliders (see :meth:`Shape.controls`).
POSITION_CONTROLS = (_position_control(0), _position_control(1))
VELOCITY_CONTROLS = (_velocity_control(0), _velocity_control(1))


class Circle(_Centred):
    type: Literal["circle"] = "circle"
    radius: Float = Field(gt=0, le=MAX_COORDINATE)

    CONTROLS = (
        _length("radius", "radius", "Map units", 1 / 2, lambda ob: ob.radius, lambda ob, v, b: ob._replace(radius=v)),
    )

    def polygon(self) -> None:
        return None  # the energy and the geometry compile circles as circles

    def outline(self, segments: int = 64) -> Array:
        t = np.linspace(0.0, 2 * math.pi, segments + 1)
        return np.stack([self.center[0] + self.radius * np.cos(t), self.center[1] + self.radius * np.sin(t)], axis=1)

    def extent(self) -> float:
        return float(self.radius)

    def width(self) -> float:
        return 2.0 * float(self.radius)

    def scaled(self, k: float) -> Circle:
        return self._replace(radius=self.radius * k)

    @classmethod
    def example(cls, x: float, y: float, r: float) -> Circle:
        return cls(center=(x, y), radius=r)


class Rectangle(_Centred):
    """A rectangle of ``size`` = (width, height), turned ``angle`` degrees counter-clockwise."""

    type: Literal["rectangle"] = "rectangle"
    size: tuple[
        Annotated[Float, Field(gt=0, le=MAX_COORDINATE)],
        Annotated[Float, Field(gt=0, le=MAX_COORDINATE)],
    ]
    angle: Float = Field(default=0.0, ge=-360_000, le=360_000)

    CONTROLS = (
        _length(
            "width", "width", "Map units", 1, lambda ob: ob.size[0], lambda ob, v, b: ob._replace(size=(v, ob.size[1]))
        ),
        _length(
            "height",
            "height",
            "Map units",
            1,
            lambda ob: ob.size[1],
            lambda ob, v, b: ob._replace(size=(ob.size[0], v)),
        ),
        Control(
            "angle",
            "angle",
            "Degrees, counter-clockwise",
            lambda b: (-180.0, 180.0, 1.0),
            lambda ob: _wrap_degrees(ob.angle),
            lambda ob, v, b: ob._replace(angle=v),
        ),
    )

    def corners(self) -> list[tuple[float, float]]:
        """Corners counter-clockwise, starting bottom-left before rotation."""
        a = math.radians(self.angle)
        c, s = math.cos(a), math.sin(a)
        hw, hh = self.size[0] / 2, self.size[1] / 2
        out = []
        for dx, dy in ((-hw, -hh), (hw, -hh), (hw, hh), (-hw, hh)):
            out.append((self.center[0] + c * dx - s * dy, self.center[1] + s * dx + c * dy))
        return out

    def polygon(self) -> list[tuple[float, float]]:
        return self.corners()

    def width(self) -> float:
        return float(min(self.size))

    def scaled(self, k: float) -> Rectangle:
        return self._replace(size=(self.size[0] * k, self.size[1] * k))

    @classmethod
    def example(cls, x: float, y: float, r: float) -> Rectangle:
        return cls(center=(x, y), size=(2 * r, r), angle=0.0)


class Polygon(Shape):
    """A convex polygon, vertices in either winding; its reference point is its vertex mean."""

    type: Literal["polygon"] = "polygon"
    vertices: list[Point] = Field(min_length=3, max_length=MAX_POLYGON_VERTICES)

    CONTROLS = (
        _length(
            "extent",
            "size",
            "Largest distance from the centre to a vertex, map units",
            1 / 2,
            lambda ob: ob.extent(),
            lambda ob, v, b: ob.scaled(v / ob.extent()),
        ),
    )

    @field_validator("vertices")
    @classmethod
    def _convex(cls, v: list[Point]) -> list[Point]:
        n = len(v)
        scale = max(max(abs(x), abs(y)) for x, y in v) or 1.0
        eps = 1e-12 * scale * scale
        signs = set()
        for i in range(n):
            (x0, y0), (x1, y1), (x2, y2) = v[i], v[(i + 1) % n], v[(i + 2) % n]
            cross = (x1 - x0) * (y2 - y1) - (y1 - y0) * (x2 - x1)
            if abs(cross) <= eps:
                raise ValueError(
                    f"vertices {(i + 1) % n} is repeated or collinear with its neighbours; "
                    "a polygon needs a strictly convex outline"
                )
            signs.add(cross > 0)
        if len(signs) != 1:
            raise ValueError("polygon must be convex (its vertices turn both ways)")
        # A star outline turns one way at every vertex yet winds twice round.
        turning = 0.0
        for i in range(n):
            (x0, y0), (x1, y1), (x2, y2) = v[i], v[(i + 1) % n], v[(i + 2) % n]
            a0 = math.atan2(y1 - y0, x1 - x0)
            a1 = math.atan2(y2 - y1, x2 - x1)
            turning += (a1 - a0 + math.pi) % (2 * math.pi) - math.pi
        if abs(abs(turning) - 2 * math.pi) > 1e-6:
            raise ValueError("polygon must be convex (its outline crosses itself)")
        return v

    def counter_clockwise(self) -> list[tuple[float, float]]:
        v = [(float(x), float(y)) for x, y in self.vertices]
        area2 = sum(v[i][0] * v[(i + 1) % len(v)][1] - v[(i + 1) % len(v)][0] * v[i][1] for i in range(len(v)))
        return v if area2 > 0 else v[::-1]

    def reference_point(self) -> tuple[float, float]:
        cx, cy = np.array(self.vertices, dtype=np.float64).mean(axis=0)
        return float(cx), float(cy)

    def polygon(self) -> list[tuple[float, float]]:
        return self.counter_clockwise()

    def translated(self, dx: float, dy: float) -> Polygon:
        return self._replace(vertices=[(x + dx, y + dy) for x, y in self.vertices])

    def scaled(self, k: float) -> Polygon:
        cx, cy = self.reference_point()
        return self._replace(vertices=[(cx + k * (x - cx), cy + k * (y - cy)) for x, y in self.vertices])

    @classmethod
    def example(cls, x: float, y: float, r: float) -> Polygon:
        return cls(vertices=[(x - r, y - r), (x + r, y - r), (x + 0.3 * r, y + r)])


#: Every obstacle type, told apart by ``type``.  A new shape is a class above and one more member here.
Obstacle = Annotated[Circle | Rectangle | Polygon, Field(discriminator="type")]
#: The obstacle types by their ``type`` tag, in the union's order (the app's Add buttons list them).
OBSTACLE_TYPES: dict[str, type[Shape]] = {
    cls.model_fields["type"].default: cls for cls in get_args(get_args(Obstacle)[0])
}
