"""One browser tab: its scenario, its replanner, its scene and its GUI.

Data flow, one way::

    GUI / gizmo event -> edit (pure: old scenario -> new, validated)
                      -> Session.scenario, GUI synced to it
                      -> Replanner.submit (latest wins)
                      -> Snapshot -> SceneView (surface, obstacles, path) and readouts

A bad edit (a file that does not validate, an impossible value) shows its
message in the GUI and changes nothing.  Values set by the session itself
(syncing a slider to a dragged gizmo) come back as events with no client,
and are ignored.
"""

from __future__ import annotations

import json
import threading
import time
from collections import deque
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from fds_core import peers
from fds_core import planners as planner_registry
from fds_core.dynamics import Simulator, StepRecord, scenario_at, table1_csv
from fds_core.energy import EnergyField
from fds_core.export import path_csv, path_json
from fds_core.scenario import (
    OBSTACLE_TYPES,
    Scenario,
    ScenarioError,
    load_scenario,
    parse_scenario_text,
    preset_names,
)

from . import edits
from .dynamic import DynamicPlayer
from .replanner import Failure, Planner, Replanner, Snapshot
from .scene import COMPARE_RGB, VIEW_PANEL_PX, SceneView, colour_bar_html, frame_camera, legend_html

Edit = Callable[[Scenario], Scenario]

#: What the Compare folder can overlay: every planner of fds_core.planners but FDS itself: the literal
#: loop of the paper, gradient descent (refs. [6, 7]) and, with the peers extra, OMPL's four.
COMPARE: dict[str, Planner] = {p.label: p.iterate for p in planner_registry.available() if p.name != "fds"}
#: Adding a planner is one entry in fds_core.planners: the menu, the overlay, its colour and readouts follow.

#: Undo steps kept per session (and as many redo steps).
HISTORY_LIMIT = 50
#: Edits from one control closer together than this (a slider or gizmo being dragged) undo as one step.
UNDO_COALESCE_S = 1.0
#: The energy chart's height: with the readouts above it, in view at 1280 x 800.
CHART_PX = 118
#: Points the energy chart keeps across the session's runs (the oldest drop off).
CHART_POINTS = 2000
HELP_FILE = Path(__file__).resolve().parent.parent / "static" / "help.md"


def compare_colour(name: str) -> tuple[int, int, int]:
    """The overlay colour of a Compare planner: its own, or the first one's for a planner without one."""
    return COMPARE_RGB.get(name, next(iter(COMPARE_RGB.values())))


def help_text() -> str:
    try:
        return HELP_FILE.read_text(encoding="utf-8")
    except OSError:
        return "The help text (static/help.md) is missing from this installation."


def _is_user(event: Any) -> bool:
    """True for an event a person caused in the browser; False for one the server caused."""
    return getattr(event, "client", None) is not None


class Session:
    """Everything one client sees and does."""

    def __init__(self, client: Any, scenario: Scenario, rate_hz: float = 30.0) -> None:
        self.client = client
        self.gui = client.gui
        self._lock = threading.RLock()
        self.scenario = scenario
        self.preset = scenario.name
        self.source = "preset" if scenario.name in preset_names() else "file"
        self.initial = scenario
        self.undo_stack: deque[Scenario] = deque(maxlen=HISTORY_LIMIT)
        self.redo_stack: deque[Scenario] = deque(maxlen=HISTORY_LIMIT)
        self._last_edit: tuple[Any, float] = (None, 0.0)
        self._chart_done: list[np.ndarray] = []  # (k, 4) rows per finished run: x, total, path, collision
        self._chart_run = -1
        self._chart_next_x = 0.0
        self.latest: Snapshot | None = None
        self.error = ""
        self._closed = False
        self.compare: Replanner | None = None
        self.compare_latest: Snapshot | None = None
        self.compare_name = ""
        self.view = SceneView(client.scene)
        self._obstacle_controls: list[dict[str, Any]] = []
        self._gizmos: dict[str, Any] = {}
        self._structure: Any = None
        self.replanner = Replanner(
            self._on_snapshot, self._on_failure, rate_hz=rate_hz, name=f"replanner-{client.client_id}"
        )
        self.dynamic_active = False  # the view shows the dynamic run, not the static plan
        self.player = DynamicPlayer(self._on_dynamic_step, self._show_error, name=f"dynamic-{client.client_id}")
        self._build_gui()
        self._rebuild_structure(scenario)
        self._sync_controls(scenario)
        self._show_scenario_name(scenario)
        frame_camera(client.camera, scenario)
        self.player.reset(scenario)
        self.view.show_velocities(scenario)
        self.replanner.submit(scenario)

    # -- edits ------------------------------------------------------------------------
    def edit(self, change: Edit, key: Any = None) -> bool:
        """Apply ``change`` to the current scenario; on a bad edit show the error and keep the scenario.

        ``key`` names the control making the edit: edits from one control in quick succession (a drag)
        undo as one step; ``None`` makes every edit its own step.
        """
        with self._lock:
            try:
                new = change(self.scenario)
            except (ScenarioError, ValueError) as e:
                self._show_error(str(e))
                return False
            old = self.scenario
            if not self._apply(new):
                return False
            self._remember(old, key)
            return True

    def replace(self, new: Scenario, reframe: bool = False, source: str | None = None) -> None:
        """A whole new scenario (preset, upload, reset), planned from its straight line; undoable.

        ``source``: where it came from, as the Scenario folder names it ("preset", "file x.json");
        ``None`` keeps the current one.
        """
        with self._lock:
            old = self.scenario
            if source is not None:  # a new scenario from outside: Reset comes back to it
                self.source = source
                self.initial = new
            self._apply(new, force=True)
            self._remember(old, None)
            if reframe or old.bounds != new.bounds:
                frame_camera(self.client.camera, new)

    # -- undo / redo ----------------------------------------------------------------
    def _remember(self, old: Scenario, key: Any) -> None:
        now = time.monotonic()
        last_key, last_time = self._last_edit
        self._last_edit = (key, now)
        if key is not None and key == last_key and now - last_time < UNDO_COALESCE_S and self.undo_stack:
            return  # the same drag goes on: one undo step for all of it
        if self.undo_stack and self.undo_stack[-1] == old:
            return
        self.undo_stack.append(old)
        self.redo_stack.clear()

    def undo(self) -> bool:
        """Go back one edit (False when there is none)."""
        return self._travel(self.undo_stack, self.redo_stack)

    def redo(self) -> bool:
        """Redo the last undone edit (False when there is none)."""
        return self._travel(self.redo_stack, self.undo_stack)

    def _travel(self, back: deque[Scenario], forth: deque[Scenario]) -> bool:
        with self._lock:
            if not back:
                return False
            target = back.pop()
            forth.append(self.scenario)
            self._last_edit = (None, 0.0)
            old = self.scenario
            self._apply(target, force=False)
            if old.bounds != target.bounds:
                frame_camera(self.client.camera, target)
            return True

    def replan_cold(self) -> None:
        """Plan the current scenario again from its straight line, keeping every setting and obstacle."""
        with self._lock:
            self.replanner.submit(self.scenario, warm=False)
            if self.compare is not None:
                self.compare.submit(self.scenario, warm=False)

    def _apply(self, new: Scenario, force: bool = False) -> bool:
        """``force``: a whole new scenario (preset, upload, reset), planned from its straight line."""
        if new == self.scenario and not force:
            return False
        self.scenario = new
        self._clear_error()
        if self._structure_key(new) != self._structure:
            self._rebuild_structure(new)
        if force:
            self.velocity_toggle.value = any(ob.moving for ob in new.obstacles)
        self._sync_controls(new)
        self._show_scenario_name(new)
        self._stop_dynamic(new)
        self.replanner.submit(new, warm=not force)
        if self.compare is not None:
            self.compare.submit(new, warm=not force)
        return True

    # -- replanner -> view --------------------------------------------------------------
    def _on_snapshot(self, snap: Snapshot) -> None:
        if self._closed:
            return
        if self.dynamic_active:  # the dynamic run owns the view; keep the plan for when it stops
            self.latest = snap
            return
        self.view.show_scenario(snap.scenario, snap.field, force_surface=snap.done)
        self.view.show_path(snap.field, snap.path, snap.initial_path)
        self._show_readouts(snap)
        self.latest = snap  # last: whoever sees it finds the view and readouts already showing it

    def _on_failure(self, failure: Failure) -> None:
        self._show_error(f"planning failed: {failure.message}")

    def close(self) -> None:
        self._closed = True
        self.replanner.close()
        self.player.close()
        if self.compare is not None:
            self.compare.close()

    # -- dynamic mode -----------------------------------------------------------------
    def _stop_dynamic(self, sc: Scenario) -> None:
        """A changed scenario starts the dynamic run over, and gives the view back to the static plan."""
        self.player.reset(sc)
        self.dyn_play.label = "Play"
        self.dyn_md.content = "Press Play or Step to run the robot among the moving obstacles."
        self.view.show_velocities(sc)
        if self.dynamic_active:
            self.dynamic_active = False
            self.view.show_robot(EnergyField(sc), None)
            self.table_md.content = ""
            if self.compare_latest is not None:  # the overlay comes back with the static plan
                self.view.show_compare(self.compare_latest, compare_colour(self.compare_name))

    def _on_dyn_play(self, event: Any) -> None:
        if self.player.playing:
            self.player.pause()
            self.dyn_play.label = "Play"
        else:
            self.player.play()
            self.dyn_play.label = "Pause"

    def _on_dyn_reset(self, event: Any) -> None:
        with self._lock:
            sc = self.scenario
        self._stop_dynamic(sc)
        if self.latest is not None:
            self._on_snapshot(self.latest)

    def _on_dynamic_step(self, sim: Simulator, rec: StepRecord) -> None:
        if self._closed:
            return
        if not self.dynamic_active:
            self.dynamic_active = True
            self.view.show_compare(None)  # a static plan's overlay means nothing among moving obstacles
        base = sim.scenario
        now = scenario_at(base, float(sim.time))
        field = EnergyField(now)
        self.view.show_scenario(now, field, force_surface=True)
        self.view.show_velocities(base, field, t=float(sim.time))
        first = np.array(sim.result.steps[0].path)
        self.view.show_path(field, np.array(rec.path), first)
        trail = np.array([base.start] + [st.robot for st in sim.result.steps], dtype=np.float64)
        self.view.show_robot(field, trail)
        res = sim.result
        status = "reached the goal" if res.reached_goal else ("waiting" if rec.waited else "moving")
        if not rec.safe:
            status = "**touching an obstacle**"
        self.dyn_md.content = (
            f"| | |\n|---|---|\n| time step | {rec.step} |\n| status | {status} |\n"
            f"| robot | ({rec.robot[0]:.3f}, {rec.robot[1]:.3f}) |\n| iterations | {rec.iterations} |\n"
            f"| energy | {rec.initial_energy:.4f} → {rec.final_energy:.4f} |\n| clearance | {rec.clearance:.4f} |\n"
            f"| waits | {res.waits} |"
        )
        rows = res.steps[-12:]
        self.table_md.content = "| time step | iterations | initial E | final E |\n|---:|---:|---:|---:|\n" + "\n".join(
            f"| {st.step} | {st.iterations} | {st.initial_energy:.4f} | {st.final_energy:.4f} |" for st in rows
        )
        x = np.array([st.step for st in res.steps], dtype=np.float64)
        self.dyn_chart.data = (
            x,
            np.array([st.iterations for st in res.steps], dtype=np.float64),
            np.array([st.final_energy for st in res.steps]),
        )
        if res.reached_goal:
            self.dyn_play.label = "Play"

    def _on_download_table(self, event: Any) -> None:
        sim = self.player.simulator
        if sim is None or not sim.result.steps:
            self._show_error("the dynamic run has no steps yet: press Play or Step")
            return
        name = "".join(ch if ch.isalnum() or ch in "-_" else "-" for ch in sim.scenario.name) or "scenario"
        self.client.send_file_download(f"{name}-table1.csv", table1_csv(sim.result).encode(), save_immediately=True)

    # -- compare ----------------------------------------------------------------------
    def set_compare(self, choice: str) -> None:
        """Overlay another planner's path ("off", or a key of COMPARE), planned on every change too."""
        with self._lock:
            if self.compare is not None:
                self.compare.close()
                self.compare = None
            self.compare_latest = None
            self.view.show_compare(None)
            if choice not in COMPARE:
                self.compare_md.content = ""
                return
            self.compare_name = choice
            self.legend_html.content = legend_html(choice)
            self.compare_md.content = f"{choice}: planning…"
            self.compare = Replanner(
                self._on_compare_snapshot,
                self._on_failure,
                rate_hz=10.0,
                name=f"replanner-{self.client.client_id}-compare",
                planner=COMPARE[choice],
            )
            self.compare.submit(self.scenario, warm=False)

    def _on_compare_snapshot(self, snap: Snapshot) -> None:
        if self._closed or self.compare is None:
            return
        if not self.dynamic_active:
            self.view.show_compare(snap, compare_colour(self.compare_name))
        self.compare_md.content = _readout_table(snap, self.compare_name, paused=False)
        self.compare_latest = snap

    # -- GUI --------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.gui
        sc = self.scenario
        # The view's own panel, floating at the canvas's bottom left: its scale, its legend, its camera.
        self.view_panel = gui.add_panel()
        with self.view_panel.add_tab("View"):
            self.colour_bar = gui.add_html(colour_bar_html())
            self.legend_html = gui.add_html(legend_html())
            view = gui.add_button_group(
                "Camera",
                ("Reset view", "Top-down", "Save PNG"),
                hint="Frame the map, look straight down, or download the 3-D view as a PNG at its size on screen",
            )
            view.on_click(self._on_view_group)
            files = gui.add_button_group(
                "Save", ("scenario", "path CSV", "path JSON"), hint="Download the scenario or the path as a file"
            )
            files.on_click(self._on_save_group)
        self.view_panel.float(x=12, y=-12, width=VIEW_PANEL_PX[0], height=VIEW_PANEL_PX[1])
        with gui.add_folder("Scenario"):
            names = preset_names()
            self.preset_dropdown = gui.add_dropdown(
                "Preset",
                names,
                initial_value=sc.name if sc.name in names else names[0],
                hint="A built-in scenario; a loaded file shows here by its name.",
            )
            self.preset_dropdown.on_update(self._on_preset)
            self.scenario_md = gui.add_markdown("")
            history = gui.add_button_group("Edits", ("Undo", "Redo", "Reset"), hint="Undo / redo scenario edits")
            history.on_click(self._on_history)
            self.upload = gui.add_upload_button(
                "Load scenario", mime_type="application/json", hint="Upload a scenario JSON file (see fds schema)"
            )
            self.upload.on_upload(self._on_upload)
            self.error_md = gui.add_markdown("")
        with gui.add_folder("Planner"):
            self.planner_controls = self._build_planner_controls(sc)
        with gui.add_folder("Run"):
            run = gui.add_button_group(
                "Run",
                ("Pause", "Step", "From straight line"),
                hint=(
                    "Pause / play the planner; Step: one iteration while paused; From straight line: re-plan"
                    " from the straight start–goal line, keeping every setting and obstacle"
                ),
            )
            run.on_click(self._on_run_group)
            self.run_group = run
            self.readout_md = gui.add_markdown("planning…")
            self.chart = gui.add_uplot(
                data=(np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1)),
                series=(
                    {"label": "iteration"},
                    {"label": "total", "stroke": "#e8590c", "width": 2},
                    {"label": "path", "stroke": "#1c7ed6"},
                    {"label": "collision", "stroke": "#2f9e44"},
                ),
                scales={"x": {"time": False}},
                axes=(
                    {"label": "iteration (all runs, newest right)", "size": 34, "labelSize": 14},
                    {"label": "energy", "size": 46, "labelSize": 14, "space": 16},
                ),
                legend={"live": False},
                padding=(12, 16, 0, 0),
                height=CHART_PX,
            )
        with gui.add_folder("Obstacles", expand_by_default=False):
            row = gui.add_button_group("Add", tuple(OBSTACLE_TYPES))
            row.on_click(lambda e: self.edit(lambda s: edits.add_obstacle(s, e.target.value)))
            self.velocity_toggle = gui.add_checkbox(
                "Velocities",
                initial_value=any(ob.moving for ob in sc.obstacles),
                hint="Show each obstacle's vx / vy sliders (map units per time step) for the Dynamic run",
            )
            self.velocity_toggle.on_update(lambda _: self._sync_velocity_controls())
            self.obstacle_folder = gui.add_folder("Each obstacle", expand_by_default=True)
        with gui.add_folder("Dynamic", expand_by_default=False):
            self.dyn_play = gui.add_button("Play")
            self.dyn_play.on_click(self._on_dyn_play)
            dyn_step = gui.add_button("Step", hint="Advance the robot by one time step")
            dyn_step.on_click(lambda _: self.player.step())
            dyn_reset = gui.add_button("Reset run")
            dyn_reset.on_click(self._on_dyn_reset)
            rate = gui.add_slider(
                "Steps per second", min=0.5, max=20.0, step=0.5, initial_value=2.0, hint="Playback speed"
            )
            rate.on_update(lambda e: self.player.set_rate(e.target.value))
            self.dyn_md = gui.add_markdown("Press Play or Step to run the robot among the moving obstacles.")
            self.dyn_chart = gui.add_uplot(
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
            self.table_md = gui.add_markdown("")
            table_csv = gui.add_button("Download Table 1 (CSV)")
            table_csv.on_click(self._on_download_table)
        with gui.add_folder("Compare", expand_by_default=False):
            self.compare_dropdown = gui.add_dropdown(
                "Overlay", ("off", *COMPARE), initial_value="off", hint="Overlay another planner's path"
            )
            self.compare_dropdown.on_update(lambda e: self.set_compare(e.target.value) if _is_user(e) else None)
            self.compare_md = gui.add_markdown("")
            if not peers.available():
                gui.add_markdown(f"*{peers.INSTALL_HINT}*")
        with gui.add_folder("Help", expand_by_default=False):
            self.help_md = gui.add_markdown(help_text())

    def _build_planner_controls(self, sc: Scenario) -> dict[str, Any]:
        gui = self.gui
        p = sc.planner
        r = p.resolved(sc.bounds)
        S = sc.bounds.size
        c: dict[str, Any] = {}
        c["T"] = gui.add_slider(
            "T",
            min=S / 1000,
            max=S / 5,
            step=S / 1000,
            initial_value=_fit(r.T, S / 1000, S / 5),
            hint="Edge width T of the collision energy, in map units: larger is softer and reaches farther",
        )
        c["step_mode"] = gui.add_dropdown(
            "Step mode",
            ("fixed", "variable"),
            initial_value=p.step_mode,
            hint="fixed: every move is λ; variable: moves of max(G)·l0, shrinking as the energy falls",
        )
        c["step"] = gui.add_slider(
            "λ",
            min=S / 2000,
            max=S / 20,
            step=S / 2000,
            initial_value=_fit(r.step, S / 2000, S / 20),
            hint="Fixed step λ, in map units (used in fixed step mode)",
        )
        c["l0"] = gui.add_slider(
            "l0",
            min=S / 200,
            max=S / 2,
            step=S / 200,
            initial_value=_fit(r.l0, S / 200, S / 2),
            hint="Variable step l̂ = max(G)·l0, l0 in map units (used in variable step mode)",
        )
        c["nodes"] = gui.add_slider(
            "Nodes",
            min=3,
            max=400,
            step=1,
            initial_value=int(_fit(p.nodes, 3, 400)),
            hint="Path nodes, start and goal included",
        )
        c["collision_weight"] = gui.add_slider(
            "Collision weight",
            min=0.0,
            max=20.0,
            step=0.1,
            initial_value=_fit(p.collision_weight, 0, 20),
            hint="Weight of the collision energy against the path's length term (no unit)",
        )
        for key, handle in c.items():
            handle.on_update(self._planner_callback(key))
        return c

    def _planner_callback(self, key: str) -> Callable[[Any], Any]:
        async def cb(event: Any) -> None:
            if not _is_user(event):
                return
            value = event.target.value
            if key == "nodes":
                value = int(value)
            self.edit(lambda s: edits.set_planner(s, **{key: value}), key=("planner", key))

        return cb

    def _structure_key(self, sc: Scenario) -> Any:
        return (tuple(type(ob).__name__ for ob in sc.obstacles), sc.bounds)

    def _rebuild_structure(self, sc: Scenario) -> None:
        """(Re)create the per-obstacle controls when obstacles come or go or the map changes, and fit the
        gizmos to the new structure.

        Gizmos are kept, not removed and re-added: the browser keeps a removed gizmo's pose for a new one
        of the same name, so a re-added gizmo at the origin would stay where the old one was.  Spare
        obstacle gizmos are hidden until an obstacle needs them again.
        """
        self._structure = self._structure_key(sc)
        for controls in self._obstacle_controls:
            controls["folder"].remove()
        self._obstacle_controls = []
        b = sc.bounds
        S = b.size
        limits = ((b.xmin, b.xmax), (b.ymin, b.ymax), (0.0, 0.0))
        show_v = bool(self.velocity_toggle.value)
        for i, ob in enumerate(sc.obstacles):
            x, y = ob.reference_point()
            with self.obstacle_folder:
                folder = self.gui.add_folder(f"{i + 1}: {ob.type}")
            with folder:
                ctl: dict[str, Any] = {"folder": folder}
                for control in ob.controls():
                    lo, hi, step = control.limits(b)
                    handle = self.gui.add_slider(
                        control.label,
                        min=lo,
                        max=hi,
                        step=step,
                        initial_value=_fit(control.value(ob), lo, hi),
                        hint=control.hint,
                        visible=show_v or not control.motion,
                    )
                    handle.on_update(self._obstacle_callback(i, control.key))
                    ctl[control.key] = handle
                remove = self.gui.add_button("Remove")
                remove.on_click(self._remove_callback(i))
            self._obstacle_controls.append(ctl)
            self._fit_gizmo(f"obstacle-{i}", (x, y), limits, S, partial(self._move_obstacle, i))
        for name in [n for n in self._gizmos if n.startswith("obstacle-")]:
            if int(name.split("-")[1]) >= len(sc.obstacles):
                self._gizmos[name].visible = False
        self._fit_gizmo("start", sc.start, limits, S, partial(self._move_endpoint, "start"))
        self._fit_gizmo("goal", sc.goal, limits, S, partial(self._move_endpoint, "goal"))

    def _fit_gizmo(
        self, name: str, xy: Any, limits: Any, S: float, on_move: Callable[[], Callable[[float, float], None]]
    ) -> None:
        g = self._gizmos.get(name)
        if g is None:
            self._gizmos[name] = self._gizmo(f"/gizmos/{name}", xy, limits, on_move(), key=name)
            return
        if g.scale != 0.12 * S:
            g.scale = 0.12 * S
        if tuple(map(tuple, g.translation_limits)) != limits:
            g.translation_limits = limits
        _place(g, *xy)
        g.visible = True

    def _gizmo(self, name: str, xy: Any, limits: Any, on_move: Callable[[float, float], None], key: str) -> Any:
        S = self.scenario.bounds.size
        g = self.client.scene.add_transform_controls(
            name,
            scale=0.12 * S,
            active_axes=(True, True, False),
            disable_rotations=True,
            translation_limits=limits,
            depth_test=False,
            position=(float(xy[0]), float(xy[1]), 0.0),
        )

        async def cb(event: Any) -> None:
            if not _is_user(event):
                return
            pos = event.target.position
            on_move(float(pos[0]), float(pos[1]))
            if getattr(event, "phase", "") == "end":
                self._last_edit = (None, 0.0)  # the drag is over: the next one is its own undo step
                self.view.flush_surface()

        g.on_update(cb)
        return g

    def _move_obstacle(self, i: int) -> Callable[[float, float], None]:
        return lambda x, y: self._edit_index(i, lambda s: edits.move_obstacle(s, i, x, y), key=("move", i))

    def _move_endpoint(self, which: str) -> Callable[[float, float], None]:
        def move(x: float, y: float) -> None:
            self.edit(lambda s: edits.move_endpoint(s, which, x, y), key=("move", which))

        return move

    def _edit_index(self, i: int, change: Edit, key: Any = None) -> None:
        with self._lock:
            if i < len(self.scenario.obstacles):
                self.edit(change, key=key)

    def _obstacle_callback(self, i: int, key: str) -> Callable[[Any], Any]:
        async def cb(event: Any) -> None:
            if not _is_user(event):
                return
            v = float(event.target.value)
            self._edit_index(i, lambda s: edits.set_control(s, i, key, v), key=(i, key))

        return cb

    def _remove_callback(self, i: int) -> Callable[[Any], None]:
        def cb(_: Any) -> None:
            self._edit_index(i, lambda s: edits.remove_obstacle(s, i))

        return cb

    def _sync_controls(self, sc: Scenario) -> None:
        """Make every control show ``sc`` (values set here fire callbacks with no client: ignored)."""
        p = sc.planner
        r = p.resolved(sc.bounds)
        c = self.planner_controls
        values = {
            "T": r.T,
            "step_mode": p.step_mode,
            "step": r.step,
            "l0": r.l0,
            "nodes": p.nodes,
            "collision_weight": p.collision_weight,
        }
        for key, v in values.items():
            handle = c[key]
            if isinstance(v, str):
                handle.value = v
            else:
                handle.value = _fit(v, handle.min, handle.max)
        # Each step size matters in its own mode only.
        c["step"].disabled = p.step_mode != "fixed"
        c["l0"].disabled = p.step_mode != "variable"
        for i, ob in enumerate(sc.obstacles):
            ctl = self._obstacle_controls[i]
            for control in ob.controls():
                handle = ctl[control.key]
                handle.value = _fit(control.value(ob), handle.min, handle.max)
            x, y = ob.reference_point()
            _place(self._gizmos[f"obstacle-{i}"], x, y)
        _place(self._gizmos["start"], *sc.start)
        _place(self._gizmos["goal"], *sc.goal)

    def _sync_velocity_controls(self) -> None:
        """vx / vy sliders show when the Velocities box is ticked (ticked for a scenario that moves)."""
        show = bool(self.velocity_toggle.value)
        for ctl in self._obstacle_controls:
            ctl["vx"].visible = show
            ctl["vy"].visible = show

    def _show_scenario_name(self, sc: Scenario) -> None:
        """The Preset box and the line under it name the scenario shown, wherever it came from."""
        names = preset_names()
        if self.source == "preset" and sc.name in names:
            options: tuple[str, ...] = tuple(names)
            value = sc.name
            where = "preset" if sc == self.initial else "preset, edited"
        else:
            file = self.source.removeprefix("file").strip()
            value = f"{sc.name} (file)"
            options = (*names, value)
            where = f"from file {file}" if file else "from a file"
            if sc != self.initial:
                where += ", edited"
        if tuple(self.preset_dropdown.options) != options:
            self.preset_dropdown.options = options
        if self.preset_dropdown.value != value:
            self.preset_dropdown.value = value  # fires _on_preset with no client: ignored
        self.scenario_md.content = f"**{_escape(sc.name)}** ({_escape(where)})"

    # -- scenario files --------------------------------------------------------------
    def _on_preset(self, event: Any) -> None:
        if not _is_user(event) or event.target.value not in preset_names():
            return
        try:
            sc = load_scenario(event.target.value)
        except ScenarioError as e:
            self._show_error(str(e))
            return
        self.replace(sc, reframe=True, source="preset")

    def _on_history(self, event: Any) -> None:
        choice = event.target.value
        if choice == "Undo":
            self.undo()
        elif choice == "Redo":
            self.redo()
        elif choice == "Reset":
            self.replace(self.initial, reframe=True)

    def _on_save_group(self, event: Any) -> None:
        {"scenario": self._on_save, "path CSV": self._on_download_path_csv, "path JSON": self._on_download_path_json}[
            event.target.value
        ](event)

    def _file_stem(self) -> str:
        return "".join(ch if ch.isalnum() or ch in "-_" else "-" for ch in self.scenario.name) or "scenario"

    def _on_save(self, event: Any) -> None:
        with self._lock:
            sc = self.scenario
        body = json.dumps(sc.model_dump(mode="json", exclude_defaults=False), indent=2).encode()
        self.client.send_file_download(f"{self._file_stem()}.json", body, save_immediately=True)

    def path_summary(self) -> dict[str, Any] | None:
        """The plan on screen as ``fds plan --json`` would give it (``None`` before the first plan)."""
        snap = self.latest
        if snap is None:
            return None
        r = snap.field.settings
        return {
            "scenario": snap.scenario.name,
            "planner": "fds",
            "iterations": snap.iteration,
            "stop_reason": snap.stop_reason or "planning",
            "initial_energy": snap.history[0].total if snap.history else snap.record.total,
            "final_energy": snap.record.total,
            "final_path_energy": snap.record.path,
            "final_collision_energy": snap.record.collision,
            "energy_history": [h.total for h in snap.history],
            "path": snap.path.tolist(),
            "path_length": snap.path_length,
            "min_clearance": snap.min_clearance if np.isfinite(snap.min_clearance) else None,
            "collision_free": snap.collision_free,
            "elapsed_ms": snap.elapsed_ms,
            "T": r.T,
            "step_mode": snap.scenario.planner.step_mode,
            "step": r.step,
            "l0": r.l0,
            "nodes": len(snap.path),
        }

    def _on_download_path_csv(self, event: Any) -> None:
        summary = self.path_summary()
        if summary is None:
            self._show_error("no plan yet: wait for the first plan")
            return
        body = path_csv(np.array(summary["path"])).encode()
        self.client.send_file_download(f"{self._file_stem()}-path.csv", body, save_immediately=True)

    def _on_download_path_json(self, event: Any) -> None:
        summary = self.path_summary()
        if summary is None:
            self._show_error("no plan yet: wait for the first plan")
            return
        body = path_json(summary).encode()
        self.client.send_file_download(f"{self._file_stem()}-path.json", body, save_immediately=True)

    def _on_upload(self, event: Any) -> None:
        f = event.target.value
        name = _safe_name(f.name)
        try:
            sc = parse_scenario_text(f.content, source=name)
        except ScenarioError as e:
            self._show_error(f"not loaded: {e}")
            return
        self.replace(sc, reframe=True, source=f"file {name}")

    def _on_run_group(self, event: Any) -> None:
        choice = event.target.value
        if choice in ("Pause", "Play"):
            self._on_play(event)
        elif choice == "Step":
            self.replanner.step()
        else:
            self.replan_cold()

    def _on_play(self, event: Any) -> None:
        if self.replanner.paused:
            self.replanner.resume()
            self.run_group.options = ("Pause", "Step", "From straight line")
        else:
            self.replanner.pause()
            self.run_group.options = ("Play", "Step", "From straight line")

    # -- the view ----------------------------------------------------------------------
    def _on_view_group(self, event: Any) -> None:
        if event.target.value == "Save PNG":
            self._on_save_png(event)
        else:
            frame_camera(self.client.camera, self.scenario, top_down=event.target.value == "Top-down")

    def _on_save_png(self, event: Any) -> None:
        """The 3-D view as the browser renders it, at the canvas's size, as a PNG download."""
        import imageio.v3 as iio

        cam = self.client.camera
        w, h = int(cam.image_width or 0), int(cam.image_height or 0)
        if w <= 0 or h <= 0:
            self._show_error("the view has no size yet: try again once the page has drawn")
            return
        try:
            img = self.client.get_render(height=h, width=w, transport_format="png", timeout=20.0)
        except Exception as e:  # the tab went away or never answered
            self._show_error(f"the view could not be rendered ({type(e).__name__})")
            return
        img = np.asarray(img)
        if img.shape[:2] != (h, w):  # the browser renders below its canvas's size while frames are slow
            rows = np.minimum((np.arange(h) * img.shape[0]) // h, img.shape[0] - 1)
            cols = np.minimum((np.arange(w) * img.shape[1]) // w, img.shape[1] - 1)
            img = img[rows][:, cols]
        body = iio.imwrite("<bytes>", img, extension=".png")
        self.client.send_file_download(f"{self._file_stem()}-view.png", bytes(body), save_immediately=True)

    # -- messages --------------------------------------------------------------------
    def _show_error(self, message: str) -> None:
        self.error = message
        self.error_md.content = f"**Error:** {_escape(message)}"

    def _clear_error(self) -> None:
        if self.error:
            self.error = ""
            self.error_md.content = ""

    def _show_readouts(self, snap: Snapshot) -> None:
        self.readout_md.content = _readout_table(snap, "FDS", paused=self.replanner.paused)
        self.chart.data = self.chart_series(snap)

    def chart_series(self, snap: Snapshot) -> tuple[np.ndarray, ...]:
        """The energy chart: every run this session has shown, one after another (x counts iterations
        across runs), the newest last, so a warm-started re-plan's few points do not hide the first
        plan's curve.  At most :data:`CHART_POINTS` points; the oldest drop off."""
        if snap.run != self._chart_run:
            if self.latest is not None and self.latest.run == self._chart_run and self.latest.history:
                done = _history_rows(self.latest.history, self._chart_next_x)
                self._chart_done.append(done)
                self._chart_next_x = float(done[-1, 0]) + 1.0
                total = sum(len(d) for d in self._chart_done)
                while total > CHART_POINTS and len(self._chart_done) > 1:
                    total -= len(self._chart_done.pop(0))
            self._chart_run = snap.run
        rows = np.concatenate([*self._chart_done, _history_rows(snap.history, self._chart_next_x)])[-CHART_POINTS:]
        return tuple(np.ascontiguousarray(rows[:, k]) for k in range(4))


def _history_rows(history: tuple[Any, ...], x0: float) -> np.ndarray:
    """(k, 4) rows of x, total, path and collision energy for one run's history, x from ``x0``."""
    if not history:
        return np.zeros((0, 4))
    x = x0 + np.arange(len(history), dtype=np.float64)
    return np.stack([x, [r.total for r in history], [r.path for r in history], [r.collision for r in history]], 1)


def _readout_table(snap: Snapshot, planner: str, paused: bool) -> str:
    """The readouts as a two-pair table (``planner`` heads it)."""
    rec = snap.record
    state = snap.stop_reason or "planning"
    if paused and not snap.done:
        state = "paused"
    safe = "yes" if snap.collision_free else "**no**"
    rows = [
        ("status", state.replace("_", " ")),
        ("iteration", str(snap.iteration)),
        ("energy", f"{rec.total:.4f}"),
        ("path energy", f"{rec.path:.4f}"),
        ("collision energy", f"{rec.collision:.4f}"),
        ("step size", f"{rec.step:.4g}"),
        ("path length", f"{snap.path_length:.4f}"),
        ("clearance", f"{snap.min_clearance:.4f}"),
        ("collision-free", safe),
        ("planning ms", f"{snap.elapsed_ms:.1f}"),
    ]
    cells = list(rows)
    if len(cells) % 2:
        cells.append(("", ""))
    half = len(cells) // 2  # two pairs of columns: the readouts fit beside the chart at 1280 x 800
    lines = [f"| {a} | {b} | {c} | {d} |" for (a, b), (c, d) in zip(cells[:half], cells[half:], strict=True)]
    return f"| {_escape(planner)} | | | |\n|---|---|---|---|\n" + "\n".join(lines)


def _fit(v: float, lo: float, hi: float) -> float:
    return float(min(max(v, lo), hi))


def _place(gizmo: Any, x: float, y: float) -> None:
    p = gizmo.position
    if abs(p[0] - x) > 1e-12 or abs(p[1] - y) > 1e-12:
        gizmo.position = (float(x), float(y), 0.0)


def _safe_name(name: str) -> str:
    """An uploaded file's own name, never a path."""
    return (name or "upload").replace("\\", "/").rsplit("/", 1)[-1][:80] or "upload"


def _escape(text: str) -> str:
    return "".join("\\" + ch if ch in "\\`*_{}[]<>#|" else ch for ch in text)
