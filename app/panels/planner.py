"""The Planner folder: the settings a person tunes while watching the plan (T, the step, the nodes, the
collision weight), their slider ranges following the map's size S."""

from __future__ import annotations

from dataclasses import dataclass

import viser

from fds_core.scenario import Scenario

from .. import edits
from ._common import EditFn, fit, is_user, set_value
from .boxes import Boxes


@dataclass(frozen=True)
class _Slider:
    key: str  # the PlannerSettings field
    label: str
    low: float
    high: float
    step: float
    hint: str
    per_S: bool = True  # low / high / step are fractions of the map's longer side S

    def limits(self, S: float) -> tuple[float, float, float]:
        if not self.per_S:
            return self.low, self.high, self.step
        return self.low * S, self.high * S, self.step * S


_T = _Slider(
    "T",
    "T",
    1 / 1000,
    1 / 5,
    1 / 1000,
    "Edge width T of the collision energy, in map units: larger is softer and reaches farther",
)
_AFTER_MODE = (
    _Slider(
        "step",
        "λ",
        1 / 2000,
        1 / 20,
        1 / 2000,
        "Fixed step λ (the scenario's step), in map units, in fixed step mode; a node moves at most a quarter"
        " of its segment, and the readouts say when that cap cuts λ",
    ),
    _Slider(
        "l0",
        "l0",
        1 / 200,
        1 / 2,
        1 / 200,
        "Variable step l̂ = max(G)·l0, l0 in map units (used in variable step mode)",
    ),
    _Slider("nodes", "Nodes", 2, 400, 1, "Path nodes, start and goal included", per_S=False),
    _Slider(
        "collision_weight",
        "Collision weight",
        0.0,
        20.0,
        0.1,
        "Weight of the collision energy against the path's length term (no unit)",
        per_S=False,
    ),
)


#: Why a step size's control is disabled, by the mode it is not used in.
_UNUSED = {
    "step": "λ is the fixed step: Step mode is variable",
    "l0": "l0 sets the variable step: Step mode is fixed",
}


class PlannerPanel:
    def __init__(self, gui: viser.GuiApi, sc: Scenario, edit: EditFn, boxes: Boxes) -> None:
        self._edit = edit
        self._boxes = boxes
        self._in_force: dict[str, float] = {}
        S = sc.bounds.size
        with gui.add_folder("Planner"):
            self.sliders: dict[str, viser.GuiSliderHandle[float]] = {}
            self._add_slider(gui, _T, S)
            self.step_mode: viser.GuiDropdownHandle[str] = gui.add_dropdown(
                "Step mode",
                ("fixed", "variable"),
                initial_value=sc.planner.step_mode,
                hint="fixed: every move is λ; variable: moves of max(G)·l0, shrinking as the energy falls",
            )
            for spec in _AFTER_MODE:
                self._add_slider(gui, spec, S)
        self.step_mode.on_update(self._on_step_mode)
        #: Every control by its PlannerSettings field, in the order they show.
        self.controls: dict[str, viser.GuiSliderHandle[float] | viser.GuiDropdownHandle[str]] = {
            "T": self.sliders["T"],
            "step_mode": self.step_mode,
            **{k: v for k, v in self.sliders.items() if k != "T"},
        }
        self.sync(sc)

    def _add_slider(self, gui: viser.GuiApi, spec: _Slider, S: float) -> None:
        lo, hi, step = spec.limits(S)
        handle = gui.add_slider(spec.label, min=lo, max=hi, step=step, initial_value=lo, hint=spec.hint)

        def apply(v: float) -> None:
            value = int(v) if spec.key == "nodes" else float(v)
            self._edit(lambda s: edits.set_planner(s, **{spec.key: value}), ("planner", spec.key))

        async def on_update(event: viser.GuiEvent[viser.GuiSliderHandle[float]]) -> None:  # in order
            if is_user(event):
                in_force = self._in_force.__getitem__
                self._boxes.take(
                    handle, lambda: in_force(spec.key), apply, f"planner.{spec.key}", _UNUSED.get(spec.key, "")
                )

        handle.on_update(on_update)
        self.sliders[spec.key] = handle

    async def _on_step_mode(self, event: viser.GuiEvent[viser.GuiDropdownHandle[str]]) -> None:
        if is_user(event):
            mode = event.target.value
            self._edit(lambda s: edits.set_planner(s, step_mode=mode), ("planner", "step_mode"))

    def sync(self, sc: Scenario) -> None:
        """Show ``sc``'s settings (automatic lengths as the values they resolve to on this map), each slider's
        range that of this map, widened to hold a value in force beyond it (a loaded file's), so a slider
        never shows another value than the one planned with."""
        p = sc.planner
        r = p.resolved(sc.bounds, sc.map.grid.resolution if sc.map is not None else None)
        values = {"T": r.T, "step": r.step, "l0": r.l0, "nodes": p.nodes, "collision_weight": p.collision_weight}
        self._in_force = values
        for spec in (_T, *_AFTER_MODE):
            handle = self.sliders[spec.key]
            v = values[spec.key]
            lo, hi, _ = spec.limits(sc.bounds.size)
            lo, hi = min(lo, v), max(hi, v)
            if (handle.min, handle.max) != (lo, hi):
                handle.min, handle.max = lo, hi
            set_value(handle, fit(v, handle.min, handle.max))
        set_value(self.step_mode, p.step_mode)
        # Each step size matters in its own mode only.
        self.sliders["step"].disabled = p.step_mode != "fixed"
        self.sliders["l0"].disabled = p.step_mode != "variable"
