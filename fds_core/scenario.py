"""The scenario: a map, its obstacles, start and goal, and the planner's settings.

A scenario is a validated, immutable pydantic model; changes are made with
``model_copy(update=...)`` followed by :func:`revalidate`, so a half-valid
scenario never exists. Every length is in the scenario's own map units.

Planner lengths ``T``, ``step`` and ``l0`` may be left out (``null``): they then
follow the map, as fractions of its longer side ``S`` (see
:meth:`PlannerSettings.resolved`), so a 1 x 1 map and a 100 x 100 map plan
alike.  On the paper's 10 x 10 map the automatic values are the paper's own
(``step`` 0.05, ``l0`` 1).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

#: Caps that keep a scenario (from a file, a flag or a browser upload) cheap to plan.
MAX_NODES = 5000
MAX_OBSTACLES = 500
MAX_POLYGON_VERTICES = 64
MAX_ITERATIONS = 100_000
MAX_COORDINATE = 1.0e6
MAX_FILE_BYTES = 1_000_000

Coordinate = Annotated[float, Field(ge=-MAX_COORDINATE, le=MAX_COORDINATE)]
Point = tuple[Coordinate, Coordinate]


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


class _Moving(_Model):
    """How an obstacle moves in ``fds simulate``: a constant ``velocity`` (units per time step), or
    ``waypoints`` its reference point (centre, or a polygon's vertex mean) visits in order at ``speed``
    units per step, stopping at the last (a waypoint repeated: it waits there one step).  Neither: it
    stands still."""

    velocity: Point = (0.0, 0.0)
    waypoints: list[Point] | None = Field(default=None, min_length=1, max_length=1000)
    speed: float | None = Field(default=None, gt=0, le=MAX_COORDINATE)

    @model_validator(mode="after")
    def _one_motion(self) -> _Moving:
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


class Circle(_Moving):
    type: Literal["circle"] = "circle"
    center: Point
    radius: float = Field(gt=0, le=MAX_COORDINATE)


class Rectangle(_Moving):
    """A rectangle of ``size`` = (width, height), turned ``angle`` degrees counter-clockwise."""

    type: Literal["rectangle"] = "rectangle"
    center: Point
    size: tuple[
        Annotated[float, Field(gt=0, le=MAX_COORDINATE)],
        Annotated[float, Field(gt=0, le=MAX_COORDINATE)],
    ]
    angle: float = Field(default=0.0, ge=-360_000, le=360_000)

    def corners(self) -> list[tuple[float, float]]:
        """Corners counter-clockwise, starting bottom-left before rotation."""
        a = math.radians(self.angle)
        c, s = math.cos(a), math.sin(a)
        hw, hh = self.size[0] / 2, self.size[1] / 2
        out = []
        for dx, dy in ((-hw, -hh), (hw, -hh), (hw, hh), (-hw, hh)):
            out.append((self.center[0] + c * dx - s * dy, self.center[1] + s * dx + c * dy))
        return out


class Polygon(_Moving):
    """A convex polygon, vertices in either winding."""

    type: Literal["polygon"] = "polygon"
    vertices: list[Point] = Field(min_length=3, max_length=MAX_POLYGON_VERTICES)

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


Obstacle = Annotated[Circle | Rectangle | Polygon, Field(discriminator="type")]

StepMode = Literal["fixed", "variable"]


class PlannerSettings(_Model):
    """Settings of the four-direction search and of the energy it minimises.

    The first block is the paper's own; the second holds the readings of the
    paper's ambiguous passages (documented in ``fds_core.energy`` and the
    README), each with the alternative available.
    """

    nodes: int = Field(default=40, ge=2, le=MAX_NODES, description="path nodes, start and goal included")
    T: float | None = Field(default=None, gt=0, le=MAX_COORDINATE, description="temperature (map units); null: S/50")
    step_mode: StepMode = "variable"
    step: float | None = Field(default=None, gt=0, le=MAX_COORDINATE, description="fixed step λ; null: S/200")
    l0: float | None = Field(
        default=None, gt=0, le=MAX_COORDINATE, description="variable step l̂ = max(G)·l0; null: S/10"
    )
    max_iterations: int = Field(default=2000, ge=1, le=MAX_ITERATIONS)
    tolerance: float = Field(
        default=1e-3, ge=0, lt=1, description="stop when 10 iterations gain less than this fraction"
    )
    collision_weight: float = Field(default=1.0, ge=0, le=1e6)

    # Readings of the paper, and what the default planner adds to it.
    circle_form: Literal["boundary", "literal", "squared"] = "boundary"
    second_layer: Literal["scaled", "unit"] = "scaled"
    energy_units: Literal["map", "raw"] = "map"
    path_energy: Literal["map", "normalized", "raw"] = "map"
    collision_energy: Literal["segments", "line", "mean", "sum"] = "segments"
    support: float | None = Field(
        default=2.0,
        gt=0,
        le=50,
        description="each obstacle's energy is 0 beyond support·T outside it; null: the paper's far-field floor",
    )
    endpoints_in_G: bool = False
    interior_slope: float = Field(default=1.0, ge=0, le=1e6)
    segment_samples: int | None = Field(
        default=None, ge=1, le=256, description="samples per segment (line); null: auto"
    )
    adaptive_step: bool = False
    min_G: float = Field(
        default=0.01, ge=0, le=1, description="the variable step takes max(G) as at least this: l̂ >= min_G·l0"
    )
    symmetry_break: bool = True
    order: Literal["sequential", "red-black"] = "red-black"
    multilevel: bool = Field(default=True, description="FDS on coarser copies of the path first, then finer")
    global_stage: bool = Field(
        default=True, description="when the direct pass ends in collision: a roadmap's path seeds FDS again"
    )
    cutoff: float | None = Field(
        default=None,
        ge=1,
        le=1000,
        description="leave out of a node's comparison the obstacles saturated beyond cutoff·T there; null: none",
    )

    def resolved(self, bounds: Bounds) -> ResolvedSettings:
        """The settings with every automatic length filled in from the map."""
        s = bounds.size
        return ResolvedSettings(
            T=self.T if self.T is not None else s / 50.0,
            step=self.step if self.step is not None else s / 200.0,
            l0=self.l0 if self.l0 is not None else s / 10.0,
        )

    @classmethod
    def paper(cls, **update: Any) -> PlannerSettings:
        """The literal reading: eq. (7) raw, eq. (5) summed over nodes, no additions."""
        return cls.model_validate({**PAPER_READING, **update})


#: Every reading setting at the paper's literal value (``fds plan --literal``).
PAPER_READING: dict[str, Any] = dict(
    circle_form="literal",
    energy_units="raw",
    path_energy="raw",
    support=None,
    collision_energy="sum",
    collision_weight=1.0,
    interior_slope=0.0,
    adaptive_step=False,
    min_G=0.0,
    tolerance=0.0,
    symmetry_break=False,
    order="sequential",
    multilevel=False,
    global_stage=False,
)


@dataclass(frozen=True)
class ResolvedSettings:
    T: float
    step: float
    l0: float


class Simulation(_Model):
    """The dynamic run of ``fds simulate`` (paper §3.3)."""

    robot_speed: float | None = Field(default=None, gt=0, le=MAX_COORDINATE, description="units per step; null: S/20")
    max_steps: int = Field(default=200, ge=1, le=10_000)
    substeps: int = Field(default=20, ge=1, le=1000, description="samples per step of the swept safety check")


class Scenario(_Model):
    name: str = Field(default="untitled", max_length=200)
    description: str = Field(default="", max_length=2000)
    bounds: Bounds
    start: Point
    goal: Point
    obstacles: list[Obstacle] = Field(default_factory=list, max_length=MAX_OBSTACLES)
    planner: PlannerSettings = Field(default_factory=PlannerSettings)
    simulation: Simulation = Field(default_factory=Simulation)

    @model_validator(mode="after")
    def _inside(self) -> Scenario:
        for name in ("start", "goal"):
            p = getattr(self, name)
            if not self.bounds.contains(p):
                raise ValueError(f"{name} {list(p)} lies outside bounds")
        return self

    def with_planner(self, **update: Any) -> Scenario:
        """A copy with planner settings changed, validated."""
        data = self.model_dump()
        data["planner"] = {**data["planner"], **update}
        return revalidate(data)


class ScenarioError(ValueError):
    """A scenario that cannot be used; ``str()`` is one line naming the field."""


def format_validation_error(err: ValidationError) -> str:
    first = err.errors()[0]
    loc = ""
    for part in first["loc"]:
        if isinstance(part, int):
            loc += f"[{part}]"
        elif part in ("circle", "rectangle", "polygon") and loc.endswith("]"):
            continue  # the tagged-union branch pydantic adds to the path
        else:
            name = str(part) or "''"
            loc += f".{name}" if loc else name
    msg = first["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    if first["type"] == "extra_forbidden":
        msg = "unknown field"
    more = len(err.errors()) - 1
    tail = f" (and {more} more)" if more else ""
    return _one_line(f"{loc or 'scenario'}: {msg}{tail}")


def _one_line(text: str) -> str:
    """Control characters (a newline in a key, a terminal escape) shown escaped: the error stays one line."""
    return "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in text)


def revalidate(data: Any) -> Scenario:
    try:
        return Scenario.model_validate(data)
    except ValidationError as e:
        raise ScenarioError(format_validation_error(e)) from None


def parse_scenario_text(text: str | bytes, source: str = "scenario") -> Scenario:
    """Parse and validate a scenario from JSON text."""
    if len(text) > MAX_FILE_BYTES:
        raise ScenarioError(f"{source}: file is larger than {MAX_FILE_BYTES // 1000} kB")
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError:
            raise ScenarioError(f"{source}: not UTF-8 text") from None
    if not text.strip():
        raise ScenarioError(f"{source}: empty file")
    try:
        # NaN and Infinity parse as floats here so that validation can name their field.
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise ScenarioError(f"{source}: not valid JSON ({e.msg}, line {e.lineno} column {e.colno})") from None
    except RecursionError:
        raise ScenarioError(f"{source}: JSON nested too deeply") from None
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: a scenario is a JSON object, not {type(data).__name__}")
    return revalidate(data)


# Installed, the presets are fds_planner/static/presets beside fds_core/ (pyproject's package-dir);
# in a checkout, editable install or not, they are static/presets beside fds_core/.
_INSTALLED_PRESETS = Path(__file__).resolve().parent.parent / "fds_planner" / "static" / "presets"
_CHECKOUT_PRESETS = Path(__file__).resolve().parent.parent / "static" / "presets"
PRESET_DIR = _INSTALLED_PRESETS if _INSTALLED_PRESETS.is_dir() else _CHECKOUT_PRESETS


def preset_names() -> list[str]:
    return sorted(p.stem for p in PRESET_DIR.glob("*.json"))


def load_scenario(name_or_path: str) -> Scenario:
    """A preset by name (see ``fds presets``) or a scenario file by path."""
    if name_or_path in preset_names():
        path = PRESET_DIR / f"{name_or_path}.json"
    else:
        path = Path(name_or_path)
        if not path.exists():
            names = ", ".join(preset_names())
            raise ScenarioError(f"scenario: no preset or file named {name_or_path!r} (presets: {names})")
        if path.is_dir():
            raise ScenarioError(f"scenario: {name_or_path!r} is a folder, not a file")
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ScenarioError(f"{path.name}: file is larger than {MAX_FILE_BYTES // 1000} kB")
        raw = path.read_bytes()
    except OSError as e:
        raise ScenarioError(f"{path.name}: cannot read ({e.strerror})") from None
    return parse_scenario_text(raw, source=path.name)


def scenario_schema() -> dict[str, Any]:
    return Scenario.model_json_schema()
