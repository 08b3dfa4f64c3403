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
from collections.abc import Callable
from typing import Any

import numpy as np

from fds_core import peers
from fds_core import planners as planner_registry
from fds_core.dynamics import Simulator, StepRecord, scenario_at, table1_csv
from fds_core.energy import EnergyField
from fds_core.scenario import (
    Circle,
    Polygon,
    Rectangle,
    Scenario,
    ScenarioError,
    load_scenario,
    parse_scenario_text,
    preset_names,
)

from . import edits
from .dynamic import DynamicPlayer
from .replanner import Failure, Planner, Replanner, Snapshot
from .scene import SceneView, frame_camera

Edit = Callable[[Scenario], Scenario]

#: What the Compare folder can overlay: every planner of fds_core.planners but FDS itself: the literal
#: loop of the paper, gradient descent (refs. [6, 7]) and, with the peers extra, OMPL's four.
COMPARE: dict[str, Planner] = {p.label: p.iterate for p in planner_registry.available() if p.name != "fds"}
#: Each overlay's own colour.
COMPARE_COLORS: dict[str, tuple[int, int, int]] = {p.label: p.color for p in planner_registry.REGISTRY.values()}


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
        self.initial = scenario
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
        frame_camera(client.camera, scenario)
        self.player.reset(scenario)
        self.view.show_velocities(scenario)
        self.replanner.submit(scenario)

    # -- edits ------------------------------------------------------------------------
    def edit(self, change: Edit) -> bool:
        """Apply ``change`` to the current scenario; on a bad edit show the error and keep the scenario."""
        with self._lock:
            try:
                new = change(self.scenario)
            except (ScenarioError, ValueError) as e:
                self._show_error(str(e))
                return False
            return self._apply(new)

    def replace(self, new: Scenario, reframe: bool = False) -> None:
        """A whole new scenario (preset, upload, reset)."""
        with self._lock:
            old = self.scenario
            self._apply(new, force=True)
            if reframe or old.bounds != new.bounds:
                frame_camera(self.client.camera, new)

    def _apply(self, new: Scenario, force: bool = False) -> bool:
        """``force``: a whole new scenario (preset, upload, reset), planned from its straight line."""
        if new == self.scenario and not force:
            return False
        self.scenario = new
        self._clear_error()
        if self._structure_key(new) != self._structure:
            self._rebuild_structure(new)
        self._sync_controls(new)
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
        self.dynamic_active = True
        base = sim.scenario
        now = scenario_at(base, float(sim.time))
        field = EnergyField(now)
        self.view.show_scenario(now, field, force_surface=True)
        first = np.array(sim.result.steps[0].path)
        self.view.show_path(field, np.array(rec.path), first)
        trail = np.array([base.start] + [st.robot for st in sim.result.steps], dtype=np.float64)
        self.view.show_robot(field, trail)
        res = sim.result
        status = "reached the goal" if res.reached_goal else ("waiting" if rec.waited else "moving")
        if not rec.safe:
            status = "**touching an obstacle**"
        self.dyn_md.content = (
            f"| | |\n|---|---|\n| step | {rec.step} |\n| status | {status} |\n"
            f"| robot | ({rec.robot[0]:.3f}, {rec.robot[1]:.3f}) |\n| iterations | {rec.iterations} |\n"
            f"| energy | {rec.initial_energy:.4f} → {rec.final_energy:.4f} |\n| clearance | {rec.clearance:.4f} |\n"
            f"| waits | {res.waits} |"
        )
        rows = res.steps[-12:]
        self.table_md.content = "| step | iterations | initial E | final E |\n|---:|---:|---:|---:|\n" + "\n".join(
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
        self.view.show_compare(snap, COMPARE_COLORS.get(self.compare_name, (40, 110, 255)))
        self.compare_md.content = _readout_table(snap, self.compare_name, paused=False)
        self.compare_latest = snap

    # -- GUI --------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.gui
        sc = self.scenario
        with gui.add_folder("Scenario"):
            names = preset_names()
            self.preset_dropdown = gui.add_dropdown(
                "Preset", names, initial_value=sc.name if sc.name in names else names[0]
            )
            self.preset_dropdown.on_update(self._on_preset)
            reset = gui.add_button("Reset")
            reset.on_click(lambda _: self.replace(self.initial, reframe=True))
            save = gui.add_button("Save scenario")
            save.on_click(self._on_save)
            self.upload = gui.add_upload_button("Load scenario", mime_type="application/json")
            self.upload.on_upload(self._on_upload)
            self.error_md = gui.add_markdown("")
        with gui.add_folder("Planner"):
            self.planner_controls = self._build_planner_controls(sc)
        with gui.add_folder("Run"):
            self.play = gui.add_button("Pause")
            self.play.on_click(self._on_play)
            step = gui.add_button("Step one iteration")
            step.on_click(lambda _: self.replanner.step())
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
                title="energy vs iteration",
                aspect=1.6,
            )
        with gui.add_folder("Dynamic", expand_by_default=False):
            self.dyn_play = gui.add_button("Play")
            self.dyn_play.on_click(self._on_dyn_play)
            dyn_step = gui.add_button("Step")
            dyn_step.on_click(lambda _: self.player.step())
            dyn_reset = gui.add_button("Reset run")
            dyn_reset.on_click(self._on_dyn_reset)
            rate = gui.add_slider("Steps per second", min=0.5, max=20.0, step=0.5, initial_value=2.0)
            rate.on_update(lambda e: self.player.set_rate(e.target.value))
            self.dyn_md = gui.add_markdown("Press Play or Step to run the robot among the moving obstacles.")
            self.dyn_chart = gui.add_uplot(
                data=(np.zeros(1), np.zeros(1), np.zeros(1)),
                series=(
                    {"label": "step"},
                    {"label": "iterations", "stroke": "#e8590c", "width": 2, "scale": "it"},
                    {"label": "final energy", "stroke": "#1c7ed6", "scale": "E"},
                ),
                scales={"x": {"time": False}, "it": {"auto": True}, "E": {"auto": True}},
                axes=({}, {"scale": "it"}, {"scale": "E", "side": 1}),
                title="per step",
                aspect=1.6,
            )
            self.table_md = gui.add_markdown("")
            table_csv = gui.add_button("Download Table 1 (CSV)")
            table_csv.on_click(self._on_download_table)
        with gui.add_folder("Compare", expand_by_default=False):
            self.compare_dropdown = gui.add_dropdown("Overlay", ("off", *COMPARE), initial_value="off")
            self.compare_dropdown.on_update(lambda e: self.set_compare(e.target.value) if _is_user(e) else None)
            self.compare_md = gui.add_markdown("")
            if not peers.available():
                gui.add_markdown(f"*{peers.INSTALL_HINT}*")
        with gui.add_folder("Obstacles"):
            row = gui.add_button_group("Add", ("circle", "rectangle", "polygon"))
            row.on_click(lambda e: self.edit(lambda s: edits.add_obstacle(s, e.target.value)))
            self.obstacle_folder = gui.add_folder("Each obstacle", expand_by_default=True)

    def _build_planner_controls(self, sc: Scenario) -> dict[str, Any]:
        gui = self.gui
        p = sc.planner
        r = p.resolved(sc.bounds)
        S = sc.bounds.size
        c: dict[str, Any] = {}
        c["T"] = gui.add_slider("T", min=S / 1000, max=S / 5, step=S / 1000, initial_value=_fit(r.T, S / 1000, S / 5))
        c["step_mode"] = gui.add_dropdown("Step mode", ("fixed", "variable"), initial_value=p.step_mode)
        c["step"] = gui.add_slider(
            "λ", min=S / 2000, max=S / 20, step=S / 2000, initial_value=_fit(r.step, S / 2000, S / 20)
        )
        c["l0"] = gui.add_slider("l0", min=S / 200, max=S / 2, step=S / 200, initial_value=_fit(r.l0, S / 200, S / 2))
        c["nodes"] = gui.add_slider("Nodes", min=3, max=400, step=1, initial_value=int(_fit(p.nodes, 3, 400)))
        c["collision_weight"] = gui.add_slider(
            "Collision weight", min=0.0, max=20.0, step=0.1, initial_value=_fit(p.collision_weight, 0, 20)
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
            self.edit(lambda s: edits.set_planner(s, **{key: value}))

        return cb

    def _structure_key(self, sc: Scenario) -> Any:
        return (tuple(type(ob).__name__ for ob in sc.obstacles), sc.bounds)

    def _rebuild_structure(self, sc: Scenario) -> None:
        """(Re)create the per-obstacle controls and every gizmo: when obstacles come or go, or the map changes."""
        self._structure = self._structure_key(sc)
        for controls in self._obstacle_controls:
            controls["folder"].remove()
        self._obstacle_controls = []
        for g in self._gizmos.values():
            g.remove()
        self._gizmos = {}
        b = sc.bounds
        S = b.size
        limits = ((b.xmin, b.xmax), (b.ymin, b.ymax), (0.0, 0.0))
        for i, ob in enumerate(sc.obstacles):
            x, y = edits.obstacle_position(ob)
            with self.obstacle_folder:
                folder = self.gui.add_folder(f"{i + 1}: {type(ob).__name__.lower()}")
            with folder:
                ctl: dict[str, Any] = {"folder": folder}
                ctl["x"] = self.gui.add_slider("x", min=b.xmin, max=b.xmax, step=S / 500, initial_value=x)
                ctl["y"] = self.gui.add_slider("y", min=b.ymin, max=b.ymax, step=S / 500, initial_value=y)
                if isinstance(ob, Circle):
                    ctl["radius"] = self.gui.add_slider(
                        "radius", min=S / 200, max=S / 2, step=S / 500, initial_value=_fit(ob.radius, S / 200, S / 2)
                    )
                elif isinstance(ob, Rectangle):
                    ctl["width"] = self.gui.add_slider(
                        "width", min=S / 200, max=S, step=S / 500, initial_value=_fit(ob.size[0], S / 200, S)
                    )
                    ctl["height"] = self.gui.add_slider(
                        "height", min=S / 200, max=S, step=S / 500, initial_value=_fit(ob.size[1], S / 200, S)
                    )
                    ctl["angle"] = self.gui.add_slider(
                        "angle", min=-180.0, max=180.0, step=1.0, initial_value=_angle(ob.angle)
                    )
                elif isinstance(ob, Polygon):
                    ctl["extent"] = self.gui.add_slider(
                        "size",
                        min=S / 200,
                        max=S / 2,
                        step=S / 500,
                        initial_value=_fit(edits.polygon_extent(ob), S / 200, S / 2),
                    )
                vmax = S / 10
                ctl["vx"] = self.gui.add_slider(
                    "vx", min=-vmax, max=vmax, step=S / 1000, initial_value=_fit(ob.velocity[0], -vmax, vmax)
                )
                ctl["vy"] = self.gui.add_slider(
                    "vy", min=-vmax, max=vmax, step=S / 1000, initial_value=_fit(ob.velocity[1], -vmax, vmax)
                )
                remove = self.gui.add_button("Remove")
                remove.on_click(self._remove_callback(i))
            for key in ("x", "y", "radius", "width", "height", "angle", "extent", "vx", "vy"):
                if key in ctl:
                    ctl[key].on_update(self._obstacle_callback(i, key))
            self._obstacle_controls.append(ctl)
            self._gizmos[f"obstacle-{i}"] = self._gizmo(f"/gizmos/obstacle-{i}", (x, y), limits, self._move_obstacle(i))
        self._gizmos["start"] = self._gizmo("/gizmos/start", sc.start, limits, self._move_endpoint("start"))
        self._gizmos["goal"] = self._gizmo("/gizmos/goal", sc.goal, limits, self._move_endpoint("goal"))

    def _gizmo(self, name: str, xy: Any, limits: Any, on_move: Callable[[float, float], None]) -> Any:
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
                self.view.flush_surface()

        g.on_update(cb)
        return g

    def _move_obstacle(self, i: int) -> Callable[[float, float], None]:
        return lambda x, y: self._edit_index(i, lambda s: edits.move_obstacle(s, i, x, y))

    def _move_endpoint(self, which: str) -> Callable[[float, float], None]:
        def move(x: float, y: float) -> None:
            self.edit(lambda s: edits.move_endpoint(s, which, x, y))

        return move

    def _edit_index(self, i: int, change: Edit) -> None:
        with self._lock:
            if i < len(self.scenario.obstacles):
                self.edit(change)

    def _obstacle_callback(self, i: int, key: str) -> Callable[[Any], Any]:
        async def cb(event: Any) -> None:
            if not _is_user(event):
                return
            v = float(event.target.value)
            if key in ("x", "y"):
                with self._lock:
                    if i >= len(self.scenario.obstacles):
                        return
                    x, y = edits.obstacle_position(self.scenario.obstacles[i])
                x, y = (v, y) if key == "x" else (x, v)
                self._edit_index(i, lambda s: edits.move_obstacle(s, i, x, y))
            elif key in ("vx", "vy"):
                with self._lock:
                    if i >= len(self.scenario.obstacles):
                        return
                    vx, vy = self.scenario.obstacles[i].velocity
                vx, vy = (v, vy) if key == "vx" else (vx, v)
                self._edit_index(i, lambda s: edits.set_velocity(s, i, vx, vy))
            elif key == "extent":

                def scale(s: Scenario) -> Scenario:
                    return edits.resize_obstacle(s, i, scale=v / edits.polygon_extent(s.obstacles[i]))

                self._edit_index(i, scale)
            else:
                self._edit_index(i, lambda s: edits.resize_obstacle(s, i, **{key: v}))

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
        for i, ob in enumerate(sc.obstacles):
            ctl = self._obstacle_controls[i]
            x, y = edits.obstacle_position(ob)
            ctl["x"].value, ctl["y"].value = x, y
            if isinstance(ob, Circle):
                ctl["radius"].value = _fit(ob.radius, ctl["radius"].min, ctl["radius"].max)
            elif isinstance(ob, Rectangle):
                ctl["width"].value = _fit(ob.size[0], ctl["width"].min, ctl["width"].max)
                ctl["height"].value = _fit(ob.size[1], ctl["height"].min, ctl["height"].max)
                ctl["angle"].value = _angle(ob.angle)
            elif isinstance(ob, Polygon):
                ctl["extent"].value = _fit(edits.polygon_extent(ob), ctl["extent"].min, ctl["extent"].max)
            ctl["vx"].value = _fit(ob.velocity[0], ctl["vx"].min, ctl["vx"].max)
            ctl["vy"].value = _fit(ob.velocity[1], ctl["vy"].min, ctl["vy"].max)
            _place(self._gizmos[f"obstacle-{i}"], x, y)
        _place(self._gizmos["start"], *sc.start)
        _place(self._gizmos["goal"], *sc.goal)

    # -- scenario files --------------------------------------------------------------
    def _on_preset(self, event: Any) -> None:
        if not _is_user(event):
            return
        try:
            sc = load_scenario(event.target.value)
        except ScenarioError as e:
            self._show_error(str(e))
            return
        self.initial = sc
        self.replace(sc, reframe=True)

    def _on_save(self, event: Any) -> None:
        with self._lock:
            sc = self.scenario
        name = "".join(ch if ch.isalnum() or ch in "-_" else "-" for ch in sc.name) or "scenario"
        body = json.dumps(sc.model_dump(mode="json", exclude_defaults=False), indent=2).encode()
        self.client.send_file_download(f"{name}.json", body, save_immediately=True)

    def _on_upload(self, event: Any) -> None:
        f = event.target.value
        try:
            sc = parse_scenario_text(f.content, source=_safe_name(f.name))
        except ScenarioError as e:
            self._show_error(f"not loaded: {e}")
            return
        self.initial = sc
        self.replace(sc, reframe=True)

    def _on_play(self, event: Any) -> None:
        if self.replanner.paused:
            self.replanner.resume()
            self.play.label = "Pause"
        else:
            self.replanner.pause()
            self.play.label = "Play"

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
        h = snap.history
        it = np.array([r.iteration for r in h], dtype=np.float64)
        it = np.arange(len(h), dtype=np.float64) if len(set(it.tolist())) != len(it) else it
        self.chart.data = (
            it,
            np.array([r.total for r in h]),
            np.array([r.path for r in h]),
            np.array([r.collision for r in h]),
        )


def _readout_table(snap: Snapshot, planner: str, paused: bool) -> str:
    rec = snap.record
    state = snap.stop_reason or "planning"
    if paused and not snap.done:
        state = "paused"
    safe = "yes" if snap.collision_free else "**no**"
    rows = [
        ("planner", planner),
        ("status", state.replace("_", " ")),
        ("iteration", str(snap.iteration)),
        ("energy", f"{rec.total:.4f}"),
        ("path energy", f"{rec.path:.4f}"),
        ("collision energy", f"{rec.collision:.4f}"),
        ("step", f"{rec.step:.4g}"),
        ("path length", f"{snap.path_length:.4f}"),
        ("clearance", f"{snap.min_clearance:.4f}"),
        ("collision-free", safe),
        ("planning ms", f"{snap.elapsed_ms:.1f}"),
    ]
    return "| | |\n|---|---|\n" + "\n".join(f"| {k} | {_escape(v) if k == 'planner' else v} |" for k, v in rows)


def _fit(v: float, lo: float, hi: float) -> float:
    return float(min(max(v, lo), hi))


def _angle(a: float) -> float:
    return float((a + 180.0) % 360.0 - 180.0)


def _place(gizmo: Any, x: float, y: float) -> None:
    p = gizmo.position
    if abs(p[0] - x) > 1e-12 or abs(p[1] - y) > 1e-12:
        gizmo.position = (float(x), float(y), 0.0)


def _safe_name(name: str) -> str:
    """An uploaded file's own name, never a path."""
    return (name or "upload").replace("\\", "/").rsplit("/", 1)[-1][:80] or "upload"


def _escape(text: str) -> str:
    return "".join("\\" + ch if ch in "\\`*_{}[]<>#|" else ch for ch in text)
