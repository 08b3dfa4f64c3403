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
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BeforeValidator, Field, ValidationError, ValidationInfo, model_validator

from .inputs import Bool, Float, InputError, Int, ScenarioError, one_line, read_bounded
from .maps.scale import map_T
from .mapscene import MapSpec, default_endpoints, is_map_file
from .shapes import (
    MAX_COORDINATE,
    MAX_POLYGON_VERTICES,
    MIN_MAP_SIDE,
    MIN_MAP_SIDE_RELATIVE,
    OBSTACLE_TYPES,
    POSITION_CONTROLS,
    VELOCITY_CONTROLS,
    Array,
    Bounds,
    Circle,
    Control,
    Coordinate,
    Obstacle,
    Point,
    Polygon,
    Rectangle,
    Shape,
    _Centred,
    _Model,
)

__all__ = [
    "MAX_COORDINATE",
    "MAX_FILE_BYTES",
    "MAX_ITERATIONS",
    "MAX_NODES",
    "MAX_OBSTACLES",
    "MAX_POLYGON_VERTICES",
    "MIN_MAP_SIDE",
    "MIN_MAP_SIDE_RELATIVE",
    "MIN_OBSTACLE_FRACTION",
    "OBSTACLE_TYPES",
    "PAPER_READING",
    "POSITION_CONTROLS",
    "PRESET_DIR",
    "VELOCITY_CONTROLS",
    "Array",
    "Bounds",
    "Circle",
    "Control",
    "Coordinate",
    "MapSpec",
    "Obstacle",
    "PlannerSettings",
    "Point",
    "Polygon",
    "Rectangle",
    "ResolvedSettings",
    "Scenario",
    "ScenarioError",
    "Shape",
    "Simulation",
    "_Centred",
    "format_validation_error",
    "load_scenario",
    "parse_scenario_text",
    "preset_names",
    "revalidate",
    "scenario_from_map",
    "scenario_on_map",
    "scenario_schema",
]

#: Caps that keep a scenario (from a file, a flag or a browser upload) cheap to plan.
MAX_NODES = 5000
MAX_OBSTACLES = 500
MAX_ITERATIONS = 100_000
#: CPU seconds a plan may take by default (``PlannerSettings.time_budget``), and at most.
DEFAULT_TIME_BUDGET = 60.0
MAX_TIME_BUDGET = 86_400.0
MAX_FILE_BYTES = 1_000_000
#: The least width of an obstacle, as a fraction of the map's longer side (a thinner one's energy is NaN).
MIN_OBSTACLE_FRACTION = 1e-6


StepMode = Literal["fixed", "variable"]


class PlannerSettings(_Model):
    """Settings of the four-direction search and of the energy it minimises.

    The first block is the paper's own; the second holds the readings of the
    paper's ambiguous passages (documented in ``fds_core.energy`` and the
    README), each with the alternative available.
    """

    nodes: Int = Field(default=40, ge=2, le=MAX_NODES, description="path nodes, start and goal included")
    T: Float | None = Field(
        default=None, gt=0, le=MAX_COORDINATE, description="temperature (map units); null: S/50 (on a map: map_lengths)"
    )
    step_mode: StepMode = "variable"
    step: Float | None = Field(default=None, gt=0, le=MAX_COORDINATE, description="fixed step λ; null: S/200")
    l0: Float | None = Field(
        default=None, gt=0, le=MAX_COORDINATE, description="variable step l̂ = max(G)·l0; null: S/10"
    )
    max_iterations: Int = Field(default=2000, ge=1, le=MAX_ITERATIONS)
    tolerance: Float = Field(
        default=1e-3, ge=0, lt=1, description="stop when 10 iterations gain less than this fraction"
    )
    collision_weight: Float = Field(default=1.0, ge=0, le=1e6)
    time_budget: Float | None = Field(
        default=DEFAULT_TIME_BUDGET,
        gt=0,
        le=MAX_TIME_BUDGET,
        description="CPU seconds one plan may take (then stop_reason time_budget); null: no limit",
    )
    robot_radius: Float = Field(
        default=0.0,
        ge=0,
        le=MAX_COORDINATE,
        description="the robot's radius (map units): every planner keeps this disc clear of the obstacles, and"
        " min_clearance is the disc's (the distance to the nearest obstacle less the radius)",
    )

    # Readings of the paper, and what the default planner adds to it.
    circle_form: Literal["boundary", "literal", "squared"] = "boundary"
    second_layer: Literal["scaled", "unit"] = "scaled"
    energy_units: Literal["map", "raw"] = "map"
    path_energy: Literal["map", "normalized", "raw"] = "map"
    collision_energy: Literal["segments", "line", "mean", "sum"] = "segments"
    support: Float | None = Field(
        default=2.0,
        gt=0,
        le=50,
        description="each obstacle's energy is 0 beyond support·T outside it; null: the paper's far-field floor",
    )
    endpoints_in_G: Bool = False
    interior_slope: Float = Field(default=1.0, ge=0, le=1e6)
    segment_samples: Int | None = Field(
        default=None, ge=1, le=256, description="samples per segment (line); null: auto"
    )
    adaptive_step: Bool = False
    min_G: Float = Field(
        default=0.01, ge=0, le=1, description="the variable step takes max(G) as at least this: l̂ >= min_G·l0"
    )
    symmetry_break: Bool = True
    order: Literal["sequential", "red-black"] = "red-black"
    multilevel: Bool = Field(default=True, description="FDS on coarser copies of the path first, then finer")
    global_stage: Bool = Field(
        default=True, description="when the direct pass ends in collision: a roadmap's path seeds FDS again"
    )
    map_lengths: Literal["room", "cell", "extent"] = Field(
        default="room",
        description="on a map, an automatic T: 0.4 of the room a cell leaves the robot's radius (room: 0.4·(cell"
        " − 2·radius) below half a cell), 0.4 of a map cell (cell) or S/50 as off a map (extent)",
    )
    cutoff: Float | None = Field(
        default=None,
        ge=1,
        le=1000,
        description="leave out of a node's comparison the obstacles saturated beyond cutoff·T there; null: none",
    )

    def resolved(self, bounds: Bounds, cell: float | None = None) -> ResolvedSettings:
        """The settings with every automatic length filled in from the map: ``cell``, an occupancy map's
        cell (``None`` without one), sets ``T`` on a map (:mod:`fds_core.maps.scale`, with the robot's radius)."""
        s = bounds.size
        T = s / 50.0
        if cell is not None and self.map_lengths != "extent":
            T = map_T(cell, self.robot_radius, self.map_lengths)
        return ResolvedSettings(
            T=self.T if self.T is not None else T,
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


def _a_prediction(value: Any) -> Any:
    """``simulation.predict``: "time", "nearest" or false; true (an older scenario's "on") reads as "time"."""
    if isinstance(value, np.bool_):
        value = bool(value)
    if value is True:
        return "time"
    if value is False or value in ("time", "nearest"):
        return value
    raise ValueError(f'must be "time", "nearest", true or false, not {one_line(repr(value)[:40])}')


#: How a dynamic run's plan sees the moving obstacles (:mod:`fds_core.dynamics`).
Prediction = Annotated[Literal["time", "nearest"] | bool, BeforeValidator(_a_prediction)]  # true reads as "time"


class Simulation(_Model):
    """The dynamic run of ``fds simulate`` (paper §3.3)."""

    robot_speed: Float | None = Field(default=None, gt=0, le=MAX_COORDINATE, description="units per step; null: S/20")
    max_steps: Int = Field(default=200, ge=1, le=10_000)
    substeps: Int = Field(default=20, ge=1, le=1000, description="samples per step of the swept safety check")
    predict: Prediction = Field(
        default="time",
        description='how a plan sees the moving obstacles: "time", where each will be when the robot reaches each'
        ' part of the path (true reads as this); "nearest", each at one position, where it will be when the robot'
        " comes nearest it; false, where it is now (the paper's reading)",
    )


class Scenario(_Model):
    """A scene to plan in: bounds, start and goal, obstacles (and a map's), the planner's settings.

    ``map`` (optional) names an occupancy-grid map whose occupied cells are obstacles too, as disjoint
    rectangles (:mod:`fds_core.mapscene`); they do not count against the cap on ``obstacles``.  With a map,
    ``bounds`` may be left out: they are then the map's extent.
    """

    name: str = Field(default="untitled", max_length=200)
    description: str = Field(default="", max_length=2000)
    map: MapSpec | None = Field(
        default=None,
        description="an occupancy-grid map (ROS map.yaml, MovingAI .map, PGM/PNG image) whose occupied cells are"
        f" obstacles as well; they do not count against the cap of {MAX_OBSTACLES} obstacles",
    )
    bounds: Bounds = Field(description="the rectangle the path stays in; with a map, by default the map's extent")
    start: Point
    goal: Point
    obstacles: list[Obstacle] = Field(default_factory=list, max_length=MAX_OBSTACLES)
    planner: PlannerSettings = Field(default_factory=PlannerSettings)
    simulation: Simulation = Field(default_factory=Simulation)

    @model_validator(mode="before")
    @classmethod
    def _map_bounds(cls, data: Any, info: ValidationInfo) -> Any:
        """With a map and no bounds: the map's extent (a map that does not validate is reported as ``map``)."""
        if not isinstance(data, dict) or data.get("map") is None or "bounds" in data:
            return data
        spec = data["map"]
        if not isinstance(spec, MapSpec):
            try:
                spec = MapSpec.model_validate(spec, context=info.context)
            except ValidationError:
                # The map's own error is reported (under "map", when the field is validated), not as well a
                # missing "bounds" that only the map could have given: stand-in bounds, never used.
                return {**data, "bounds": {"xmin": 0.0, "xmax": 1.0, "ymin": 0.0, "ymax": 1.0}}
        x0, y0, x1, y1 = spec.grid.extent
        return {**data, "map": spec, "bounds": {"xmin": x0, "xmax": x1, "ymin": y0, "ymax": y1}}

    @model_validator(mode="after")
    def _inside(self) -> Scenario:
        for name in ("start", "goal"):
            p = getattr(self, name)
            if not self.bounds.contains(p):
                raise ValueError(f"{name} {list(p)} lies outside bounds")
        least = MIN_OBSTACLE_FRACTION * self.bounds.size
        for i, ob in enumerate(self.obstacles):
            if not ob.width() >= least:  # NaN included
                raise ValueError(
                    f"obstacles[{i}] is {ob.width():.3g} across: an obstacle must be at least {least:.3g} across"
                    " (a millionth of the map's longer side)"
                )
        v = self.simulation.robot_speed
        if v is not None and v > self.bounds.size:
            raise ValueError(
                f"simulation.robot_speed {v:g} is more than the map's size ({self.bounds.size:g}) per step"
            )
        return self

    def map_boxes(self) -> tuple[Array, Array]:
        """The map's occupied cells as disjoint axis-aligned rectangles (centres (R, 2), sizes (R, 2)); none
        without a map."""
        if self.map is None:
            return np.zeros((0, 2)), np.zeros((0, 2))
        return self.map.boxes()

    @property
    def obstacle_count(self) -> int:
        """Every obstacle the planner avoids: the scenario's own and the map's rectangles."""
        return len(self.obstacles) + len(self.map_boxes()[0])

    def with_planner(self, **update: Any) -> Scenario:
        """A copy with planner settings changed, validated."""
        data = self._dump()
        data["planner"] = {**data["planner"], **update}
        return revalidate(data)

    def with_endpoints(self, start: Point | None = None, goal: Point | None = None) -> Scenario:
        """A copy with the start and / or the goal moved, validated."""
        data = self._dump()
        for key, p in (("start", start), ("goal", goal)):
            if p is not None:
                data[key] = [float(p[0]), float(p[1])]
        return revalidate(data)

    def _dump(self) -> dict[str, Any]:
        """The fields as data, the map kept as it is (validated already: not read again)."""
        data = self.model_dump()
        data["map"] = self.map
        return data


def format_validation_error(err: ValidationError, root: str = "") -> str:
    """One line naming the first bad field (``root``: where the validated part sits, "obstacles[2]")."""
    first = err.errors()[0]
    loc = root
    for part in first["loc"]:
        if isinstance(part, int):
            loc += f"[{part}]"
        elif part in OBSTACLE_TYPES and loc.endswith("]"):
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


_one_line = one_line


def revalidate(data: Any, context: dict[str, Any] | None = None) -> Scenario:
    """``data`` validated as a :class:`Scenario`, or a one-line :class:`ScenarioError`.  ``context``:
    ``{"base_dir": folder}`` for a scenario read from a file (its map's relative name is taken from there),
    ``{"files": False}`` for one sent as text (it may not name a map file)."""
    try:
        return Scenario.model_validate(data, context=context)
    except ValidationError as e:
        raise ScenarioError(format_validation_error(e)) from None


def parse_scenario_text(
    text: str | bytes, source: str = "scenario", base_dir: str | os.PathLike[str] | None = None
) -> Scenario:
    """Parse and validate a scenario from JSON text.  ``base_dir``: the folder of the file it was read
    from, where its map's relative ``file`` is found; ``None`` (text from a client): no map file may be named."""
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
    except ValueError:  # an integer of more digits than Python converts
        limit = sys.get_int_max_str_digits()
        raise ScenarioError(f"{source}: not a usable number (an integer of more than {limit} digits)") from None
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: a scenario is a JSON object, not {type(data).__name__}")
    return revalidate(data, {"files": False} if base_dir is None else {"base_dir": os.fspath(base_dir)})


# Installed, the presets are fds_planner/static/presets beside fds_core/ (pyproject's package-dir);
# in a checkout, editable install or not, they are static/presets beside fds_core/.
_INSTALLED_PRESETS = Path(__file__).resolve().parent.parent / "fds_planner" / "static" / "presets"
_CHECKOUT_PRESETS = Path(__file__).resolve().parent.parent / "static" / "presets"
PRESET_DIR = _INSTALLED_PRESETS if _INSTALLED_PRESETS.is_dir() else _CHECKOUT_PRESETS


def preset_names() -> list[str]:
    return sorted(p.stem for p in PRESET_DIR.glob("*.json"))


def load_scenario(
    name_or_path: str, radius: float = 0.0, start: Point | None = None, goal: Point | None = None
) -> Scenario:
    """A preset by name (see ``fds presets``), a map preset by name (``office``, ``warehouse``), a scenario
    file by path, or a map file by path (``.yaml``, ``.map``, ``.pgm``, ``.png``: a scenario on that map,
    :func:`scenario_from_map`; ``radius``: the robot's, for its default start and goal).  ``start`` and
    ``goal``, given, replace the scenario's."""
    from .maps import map_presets

    if name_or_path in preset_names():
        path = PRESET_DIR / f"{name_or_path}.json"
    elif name_or_path in map_presets():
        return scenario_from_map(map_presets()[name_or_path], start, goal, radius=radius)
    else:
        path = Path(name_or_path)
        if not path.exists():
            names = ", ".join(preset_names() + sorted(map_presets()))
            raise ScenarioError(f"scenario: no preset or file named {name_or_path!r} (presets: {names})")
        if path.is_dir():
            raise ScenarioError(f"scenario: {name_or_path!r} is a folder, not a file")
        if is_map_file(path):
            return scenario_from_map(path, start, goal, radius=radius)
    try:  # at most the cap and one byte, of a regular file only: never /dev/zero's endless bytes or a FIFO's wait
        raw = read_bounded(path, MAX_FILE_BYTES, name=name_or_path)
    except InputError as e:
        raise ScenarioError(str(e)) from None
    sc = parse_scenario_text(raw, source=one_line(path.name), base_dir=path.resolve().parent)
    return sc.with_endpoints(start, goal) if start is not None or goal is not None else sc


def scenario_from_map(
    path: str | os.PathLike[str],
    start: Point | None = None,
    goal: Point | None = None,
    radius: float = 0.0,
    unknown: Literal["blocked", "free"] = "blocked",
) -> Scenario:
    """A scenario on the map file ``path`` (bounds: the map's extent; no obstacles of its own), from
    ``start`` to ``goal``; either left out: the free cell nearest the map's bottom-left corner (start)
    and top-right corner (goal), free at ``radius`` with a cell to spare where it can be
    (:func:`fds_core.mapscene.default_endpoints`)."""
    try:
        spec = MapSpec.model_validate({"file": os.fspath(path), "unknown": unknown})
    except ValidationError as e:
        raise ScenarioError(format_validation_error(e, "map")) from None
    return scenario_on_map(spec, Path(path).stem, start, goal, radius)


def scenario_on_map(
    spec: MapSpec, name: str, start: Point | None = None, goal: Point | None = None, radius: float = 0.0
) -> Scenario:
    """A scenario named ``name`` on the map ``spec`` (read from a file, or a grid held in memory), as
    :func:`scenario_from_map` makes one."""
    if start is None or goal is None:
        a, b = default_endpoints(spec, radius)
        start, goal = start or a, goal or b
    g = spec.grid
    data = {
        "name": one_line(name)[:200],
        "description": f"the map {one_line(spec.name)}: {g.width} × {g.height} cells of {g.resolution:g}",
        "map": spec,
        "start": [float(start[0]), float(start[1])],
        "goal": [float(goal[0]), float(goal[1])],
        "planner": {"robot_radius": float(radius)},
    }
    return revalidate(data)


def scenario_schema() -> dict[str, Any]:
    return Scenario.model_json_schema()
