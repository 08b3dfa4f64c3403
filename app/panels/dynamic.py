"""The Dynamic folder: the paper's §3.3 run played step by step (Play / Step / Reset, its speed), who steers
(FDS or ORCA) and how the plan sees the obstacles (predicted, or where they are now), the crowd presets, the
step's readouts, the per-step chart, Table 1 (beside the paper's on its own scene) and the predicted
positions the plan was made against, drawn as ghosts."""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import numpy as np
import viser

from fds_core.dynamics import SimulationResult, StepRecord
from fds_core.energy import EnergyField
from fds_core.reproduce.common import PAPER_TABLE1
from fds_core.scenario import Scenario

from ..landscape import outlines_3d, polyline_segments
from ._common import set_value

#: The crowd presets the folder offers (static/presets), label -> preset name.
CROWD_PRESETS = {
    "corridor, oncoming traffic": "crowd-corridor",
    "crossing stream": "crowd-crossing",
    "dense plaza": "crowd-plaza",
}
CONTROLLERS = {"FDS (this planner)": "fds", "ORCA (pyrvo)": "orca"}
#: How the plan sees the moving obstacles (``simulation.predict``), label -> value.
PREDICTIONS: dict[str, Literal["time", "nearest"] | bool] = {
    "along the plan": "time",
    "at nearest approach": "nearest",
    "where they are now": False,
}
GHOST_RGB = (150, 150, 160)

IDLE = "Press Play or Step to run the robot among the moving obstacles."


class DynamicPanel:
    def __init__(
        self,
        gui: viser.GuiApi,
        on_play: Callable[[], None],
        on_step: Callable[[], None],
        on_reset: Callable[[], None],
        on_rate: Callable[[float], None],
        on_download: Callable[[], None],
        on_options: Callable[[str, Literal["time", "nearest"] | bool], None] | None = None,
        load_preset: Callable[[str], None] | None = None,
        held: bool = False,
    ) -> None:
        #: Hidden while ``held``, until the session shows it (a new tab's, after its first plan: app.firstpaint).
        self.outer = gui.add_folder("Dynamic", expand_by_default=False, visible=not held)
        with self.outer:
            self.controller: viser.GuiDropdownHandle[str] = gui.add_dropdown(
                "Controller", tuple(CONTROLLERS), initial_value=next(iter(CONTROLLERS)), hint="Who steers the robot"
            )
            self.predict: viser.GuiDropdownHandle[str] = gui.add_dropdown(
                "Obstacles seen",
                tuple(PREDICTIONS),
                initial_value=next(iter(PREDICTIONS)),
                hint="How the plan sees the moving obstacles: along the plan (each where it will be when the"
                " robot reaches each part of the path), at nearest approach (each at one place: where the robot"
                " comes nearest it), or where they are now (the paper's reading)",
            )
            self.crowd: viser.GuiDropdownHandle[str] = gui.add_dropdown(
                "Crowd preset", tuple(CROWD_PRESETS), initial_value=next(iter(CROWD_PRESETS))
            )
            self.load_crowd: viser.GuiButtonHandle = gui.add_button("Load crowd", hint="Load the crowd preset")
            self.play: viser.GuiButtonHandle = gui.add_button("Play")
            self.step: viser.GuiButtonHandle = gui.add_button("Step", hint="Advance the robot by one time step")
            self.reset: viser.GuiButtonHandle = gui.add_button("Reset run")
            self.rate: viser.GuiSliderHandle[float] = gui.add_slider(
                "Steps per second", min=0.5, max=20.0, step=0.5, initial_value=2.0, hint="Playback speed"
            )
            self.status_md: viser.GuiMarkdownHandle = gui.add_markdown(IDLE)
            self.chart: viser.GuiUplotHandle = gui.add_uplot(
                data=(np.zeros(1), np.zeros(1), np.zeros(1)),
                series=(
                    {"label": "time step"},
                    {"label": "iterations", "stroke": "#e8590c", "width": 2, "scale": "it"},
                    {"label": "final energy", "stroke": "#1c7ed6", "scale": "E"},
                ),
                scales={"x": {"time": False}, "it": {"auto": True}, "E": {"auto": True}},
                axes=(
                    {"label": "time step", "size": 34, "labelSize": 14},
                    {"scale": "it", "label": "iterations", "size": 46, "labelSize": 14, "stroke": "#e8590c"},
                    {
                        "scale": "E",
                        "side": 1,
                        "label": "final energy",
                        "size": 50,
                        "labelSize": 14,
                        "stroke": "#1c7ed6",
                        "grid": {"show": False},
                    },
                ),
                legend={"live": False},
                padding=(14, 0, 0, 0),
                aspect=1.6,
            )
            self.table_md: viser.GuiMarkdownHandle = gui.add_markdown("")
            self.download: viser.GuiButtonHandle = gui.add_button("Download Table 1 (CSV)")
        self.play.on_click(lambda _: on_play())
        self.step.on_click(lambda _: on_step())
        self.reset.on_click(lambda _: on_reset())
        self.rate.on_update(lambda e: on_rate(e.target.value))
        self.download.on_click(lambda _: on_download())
        if on_options is not None:

            def options(event: viser.GuiEvent) -> None:
                if event.client is not None:  # a user's change, not the scenario's value set here
                    on_options(CONTROLLERS[self.controller.value], PREDICTIONS[self.predict.value])

            self.controller.on_update(options)
            self.predict.on_update(options)
        if load_preset is not None:
            self.load_crowd.on_click(lambda _: load_preset(CROWD_PRESETS[self.crowd.value]))

    def show_scenario(self, sc: Scenario) -> None:
        """The prediction menu follows the scenario's own setting (the paper's scene plans against now)."""
        set_value(self.predict, next(k for k, v in PREDICTIONS.items() if v == sc.simulation.predict))

    def show_playing(self, playing: bool) -> None:
        self.play.label = "Pause" if playing else "Play"

    def show_idle(self) -> None:
        """A run not started (or started over): Play, and the hint."""
        self.play.label = "Play"
        self.status_md.content = IDLE

    def show_step(self, res: SimulationResult, rec: StepRecord) -> None:
        status = "reached the goal" if res.reached_goal else ("waiting" if rec.waited else "moving")
        if not rec.safe:
            status = "**touching an obstacle**"
        energy = (
            f"{rec.initial_energy:.4f} → {rec.final_energy:.4f}" if rec.planned else "no plan: walked on, clear ahead"
        )
        self.status_md.content = (
            f"| | |\n|---|---|\n| time step | {rec.step} |\n| status | {status} |\n"
            f"| robot | ({rec.robot[0]:.3f}, {rec.robot[1]:.3f}) |\n| iterations | {rec.iterations} |\n"
            f"| energy | {energy} |\n| clearance | {rec.clearance:.4f} |\n"
            f"| waits | {res.waits} |\n\n*waits*: time steps the robot stood still, because every step along"
            " its plan (the full one, half, a quarter) would have touched an obstacle"
        )
        self.table_md.content = table_markdown(res)
        x = np.array([st.step for st in res.steps], dtype=np.float64)
        self.chart.data = (
            x,
            np.array([st.iterations for st in res.steps], dtype=np.float64),
            np.array([st.final_energy for st in res.steps]),
        )
        if res.reached_goal:
            self.play.label = "Play"


def _paper(key: str, i: int) -> str:
    values = PAPER_TABLE1[key]
    v = values[i] if i < len(values) else None
    return "—" if v is None else (str(v) if key == "iterations" else f"{v:.4f}")


def _energy(st: StepRecord, which: str) -> str:
    """A step's energy for the table; "—" on a step that walked on without a plan (prediction's look-ahead)."""
    return f"{getattr(st, which):.4f}" if st.planned else "—"


def table_markdown(res: SimulationResult, rows: int = 12) -> str:
    """The run's last ``rows`` steps as Table 1; on the paper's own scene, the paper's figures beside ours."""
    steps = res.steps[-rows:]
    if res.scenario != "paper-dynamic":
        head = "| time step | iterations | initial E | final E |\n|---:|---:|---:|---:|\n"
        return head + "\n".join(
            f"| {st.step} | {st.iterations} | {_energy(st, 'initial_energy')} | {_energy(st, 'final_energy')} |"
            for st in steps
        )
    head = "| step | iterations paper / ours | initial E paper / ours | final E paper / ours |\n|---:|---:|---:|---:|\n"
    body = "\n".join(
        f"| {st.step} | {_paper('iterations', st.step - 1)} / {st.iterations}"
        f" | {_paper('initial_energy', st.step - 1)} / {_energy(st, 'initial_energy')}"
        f" | {_paper('final_energy', st.step - 1)} / {_energy(st, 'final_energy')} |"
        for st in steps
    )
    total = sum(st.iterations for st in res.steps)
    paper = PAPER_TABLE1["iterations"]
    return (
        head
        + body
        + f"\n\nIn all: the paper's {len(paper)} steps and {sum(paper)} iterations, ours {len(res.steps)} and {total}"
        " so far. Our energies are in the energy's map units, the paper's in units it does not give:"
        " compare the shapes, not the values."
    )


def show_ghosts(scene: viser.SceneApi, field: EnergyField, sc: Scenario, rec: StepRecord) -> None:
    """The obstacles where the plan predicted them (grey outlines); none when it planned against now.

    A time-indexed plan (``predict: "time"``) saw each obstacle at many places along it: a few of them each,
    where it passes near the plan at the moment the robot gets there (``rec.ghosts``); a plan against one
    position per obstacle (``"nearest"``) drew that one (``rec.predicted``)."""
    scene.remove_by_name("/dynamic/ghosts")
    if rec.ghosts:
        ghosts = [sc.obstacles[int(j)].moved_to(x, y) for j, _, x, y in rec.ghosts]
    elif rec.predicted:
        ghosts = [ob.moved_to(*c) for ob, c in zip(sc.obstacles, rec.predicted, strict=True) if ob.moving]
    else:
        return
    for k, pts in enumerate(outlines_3d(field, ghosts, None)):
        scene.add_line_segments(
            f"/dynamic/ghosts/{k}", polyline_segments(pts), colors=GHOST_RGB, thickness=0.003 * field.bounds.size
        )
