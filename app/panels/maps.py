"""The Scenario folder's *Map and robot* sub-folder, collapsed so the Run readouts stay in view at 1280 × 800:
the robot's radius (``planner.robot_radius``, on any scenario), a bare image's resolution for the next upload,
whether the map's unknown cells are free, and a line saying which map is loaded."""

from __future__ import annotations

import math

import viser

from fds_core.mapscene import MapSpec
from fds_core.scenario import Scenario, revalidate

from ._common import EditFn, escape, fit, is_user, set_value
from .boxes import Boxes

#: The radius slider reaches this fraction of the map's longer side.
RADIUS_MAX_FRACTION = 1 / 20


def radius_limits(S: float) -> tuple[float, float, float]:
    """The radius slider's range and a round step (about a thousandth of ``S``)."""
    raw = S / 1000
    p = 10 ** math.floor(math.log10(raw))
    step = next(m * p for m in (1, 2, 5, 10) if raw <= m * p)
    return 0.0, round(math.ceil(RADIUS_MAX_FRACTION * S / step) * step, 12), step


def map_line(sc: Scenario) -> str:
    """What the loaded map is, in one line ("" without a map)."""
    if sc.map is None:
        return "No map: load a ROS map (.yaml and its image, or a .zip of both), a MovingAI .map or an image."
    g = sc.map.grid
    return (
        f"**{escape(sc.map.name)}**: {g.width} × {g.height} cells of {g.resolution:g},"
        f" {len(sc.map_boxes()[0])} rectangles; unknown cells {sc.map.unknown}"
    )


def with_unknown(sc: Scenario, unknown: str) -> Scenario:
    """``sc`` with its map's unknown cells ``"free"`` or ``"blocked"`` (a scenario without a map: an error)."""
    if sc.map is None:
        raise ValueError("map.unknown: no map is loaded")
    data = sc.model_dump()
    data["map"] = MapSpec.model_validate({**sc.map.model_dump(exclude_none=True), "unknown": unknown})
    return revalidate(data)


class MapControls:
    def __init__(self, gui: viser.GuiApi, sc: Scenario, edit: EditFn, boxes: Boxes) -> None:
        self._edit = edit
        self._sc = sc
        self._radius_in_force = sc.planner.robot_radius
        lo, hi, step = radius_limits(sc.bounds.size)
        with gui.add_folder("Map and robot", expand_by_default=False):
            self.info_md: viser.GuiMarkdownHandle = gui.add_markdown(map_line(sc))
            self.radius: viser.GuiSliderHandle[float] = gui.add_slider(
                "Robot radius",
                min=lo,
                max=hi,
                step=step,
                initial_value=fit(sc.planner.robot_radius, lo, hi),
                hint="The robot is a disc of this radius (map units, planner.robot_radius): every planner keeps"
                " it clear of the obstacles and the map's blocked cells",
            )
            self.resolution: viser.GuiNumberHandle[float] = gui.add_number(
                "Image resolution",
                initial_value=1.0,
                min=1e-4,
                max=1e4,
                step=1e-4,
                hint="Map units per cell of the next bare PNG/PGM image loaded (a .yaml or .map sets its own)",
            )
            self.unknown_free: viser.GuiCheckboxHandle = gui.add_checkbox(
                "Unknown cells free",
                initial_value=sc.map is not None and sc.map.unknown == "free",
                hint="Let the planner cross the cells the map leaves unknown (blocked by default)",
            )

        def apply_radius(v: float) -> None:
            self._edit(lambda s: s.with_planner(robot_radius=float(v)), ("planner", "robot_radius"))

        async def on_radius(event: viser.GuiEvent[viser.GuiSliderHandle[float]]) -> None:  # in order
            if is_user(event):
                boxes.take(self.radius, lambda: self._radius_in_force, apply_radius, "planner.robot_radius")

        async def on_unknown(event: viser.GuiEvent[viser.GuiCheckboxHandle]) -> None:
            if is_user(event):
                unknown = "free" if event.target.value else "blocked"
                if not self._edit(lambda s: with_unknown(s, unknown), ("map", "unknown")):
                    set_value(self.unknown_free, self._sc.map is not None and self._sc.map.unknown == "free")

        self.radius.on_update(on_radius)
        self.unknown_free.on_update(on_unknown)

    @property
    def image_resolution(self) -> float:
        v = float(self.resolution.value)
        return v if math.isfinite(v) and v > 0 else 1.0

    def show(self, sc: Scenario) -> None:
        """Show ``sc``'s map and radius (the slider's range that of its size, widened to a radius beyond it)."""
        self._sc = sc
        self.info_md.content = map_line(sc)
        r = sc.planner.robot_radius
        self._radius_in_force = r
        lo, hi, step = radius_limits(sc.bounds.size)
        hi = max(hi, r)
        if (self.radius.min, self.radius.max, self.radius.step) != (lo, hi, step):
            self.radius.min, self.radius.max, self.radius.step = lo, hi, step
        set_value(self.radius, fit(r, lo, hi))
        free = sc.map is not None and sc.map.unknown == "free"
        if bool(self.unknown_free.value) != free:
            set_value(self.unknown_free, free)
        self.unknown_free.disabled = sc.map is None
