"""The Dynamic folder: the paper's §3.3 run played step by step (Play / Step / Reset, its speed), the
step's readouts, the per-step chart and Table 1."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import viser

from fds_core.dynamics import SimulationResult, StepRecord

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
    ) -> None:
        with gui.add_folder("Dynamic", expand_by_default=False):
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
        self.status_md.content = (
            f"| | |\n|---|---|\n| time step | {rec.step} |\n| status | {status} |\n"
            f"| robot | ({rec.robot[0]:.3f}, {rec.robot[1]:.3f}) |\n| iterations | {rec.iterations} |\n"
            f"| energy | {rec.initial_energy:.4f} → {rec.final_energy:.4f} |\n| clearance | {rec.clearance:.4f} |\n"
            f"| waits | {res.waits} |\n\n*waits*: time steps the robot stood still, because every step along"
            " its plan (the full one, half, a quarter) would have touched an obstacle"
        )
        rows = res.steps[-12:]
        self.table_md.content = "| time step | iterations | initial E | final E |\n|---:|---:|---:|---:|\n" + "\n".join(
            f"| {st.step} | {st.iterations} | {st.initial_energy:.4f} | {st.final_energy:.4f} |" for st in rows
        )
        x = np.array([st.step for st in res.steps], dtype=np.float64)
        self.chart.data = (
            x,
            np.array([st.iterations for st in res.steps], dtype=np.float64),
            np.array([st.final_energy for st in res.steps]),
        )
        if res.reached_goal:
            self.play.label = "Play"
