"""One browser tab: its scenario, its replanner, its scene and its GUI.

Data flow, one way::

    GUI / gizmo event -> edit (pure: old scenario -> new, validated)
                      -> Session.scenario, the panels shown it
                      -> Replanner.submit (latest wins)
                      -> Snapshot -> SceneView (surface, obstacles, path) and the Run panel's readouts

The GUI is one panel per folder (:mod:`app.panels`): each owns its widgets and reports a person's input
through the callables given here; the session owns the scenario, its history and the planners.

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
from collections.abc import Hashable
from pathlib import Path
from typing import Any, Literal

import numpy as np
import viser

from fds_core import costs, engines
from fds_core import planners as planner_registry
from fds_core.dynamics import StepRecord, scenario_at, table1_csv
from fds_core.energy import EnergyField
from fds_core.export import path_csv, path_json
from fds_core.mapscene import MapHolder
from fds_core.result import energy_settings, plan_document, scenario_facts
from fds_core.result import summary as plan_summary
from fds_core.scenario import Scenario, ScenarioError, load_scenario, parse_scenario_text, scenario_on_map

from . import gui_guard, viser_adapter
from .camera import client_scale, frame_camera
from .colours import COMPARE_RGB, legend_items
from .dynamic import DynamicPlayer, Runner
from .figure import figure_png, map_box
from .firstpaint import Held
from .mapload import MapUploads, Waiting, is_map_upload
from .panels import (
    EXTRA,
    ComparePanel,
    DynamicPanel,
    ObstaclesPanel,
    PanelContext,
    PlannerPanel,
    RunPanel,
    ScenarioPanel,
    ViewPanel,
)
from .panels._common import Edit
from .panels.boxes import Boxes
from .panels.draw import DrawPanel
from .panels.dynamic import show_ghosts
from .panels.scenario import all_presets
from .replanner import Failure, Planner, Replanner, Snapshot
from .scene import SceneView

#: What the Compare folder can overlay: every planner of fds_core.planners but FDS itself: the literal
#: loop of the paper, gradient descent (refs. [6, 7]) and, with the peers extra, OMPL's four.
COMPARE: dict[str, Planner] = {p.label: p.iterate for p in planner_registry.available() if p.name != "fds"}
#: Adding a planner is one entry in fds_core.planners: the menu, the overlay, its colour and readouts follow.

#: Undo steps kept per session (and as many redo steps).
HISTORY_LIMIT = 50
#: Edits from one control closer together than this (a slider or gizmo being dragged) undo as one step.
UNDO_COALESCE_S = 1.0
HELP_FILE = Path(__file__).resolve().parent.parent / "static" / "help.md"


def compare_colour(name: str) -> tuple[int, int, int]:
    """The overlay colour of a Compare planner: its own, or the first one's for a planner without one."""
    return COMPARE_RGB.get(name, next(iter(COMPARE_RGB.values())))


def help_text() -> str:
    try:
        return HELP_FILE.read_text(encoding="utf-8")
    except OSError:
        return "The help text (static/help.md) is missing from this installation."


class Session:
    """Everything one client sees and does."""

    def __init__(self, client: viser.ClientHandle, scenario: Scenario, rate_hz: float = 30.0) -> None:
        self.client = client
        self.gui = client.gui
        self._lock = threading.RLock()
        self.scenario = scenario
        self.source = "preset" if scenario.name in all_presets() else "file"
        self.initial = scenario  # what Reset comes back to
        self.undo_stack: deque[Scenario] = deque(maxlen=HISTORY_LIMIT)
        self.redo_stack: deque[Scenario] = deque(maxlen=HISTORY_LIMIT)
        self._last_edit: tuple[Hashable, float] = (None, 0.0)
        self.latest: Snapshot | None = None
        self.error = ""
        self._closed = False
        self.compare: Replanner | None = None
        self.compare_latest: Snapshot | None = None
        self.compare_name = ""
        self.dynamic_active = False  # the view shows the dynamic run, not the static plan
        self.maps = MapHolder()  # the maps this tab uploaded: its own, whatever other tabs load
        self.map_uploads = MapUploads()
        self.view = SceneView(client.scene)
        self.replanner = Replanner(
            self._on_snapshot, self._on_failure, rate_hz=rate_hz, name=f"replanner-{client.client_id}"
        )
        self.player = DynamicPlayer(self._on_dynamic_step, self._show_error, name=f"dynamic-{client.client_id}")
        try:
            self._build(client, scenario)
        except BaseException:  # e.g. the tab left, or the server stopped, while its panels were being built
            self.replanner.close()  # the threads started above must not outlive a session never kept
            self.player.close()
            raise

    def _build(self, client: viser.ClientHandle, scenario: Scenario) -> None:
        """The panels, the camera and the first plan (after the planner's threads: the panels drive them)."""
        gui = self.gui
        self.view_panel = ViewPanel(gui, on_camera=self._on_camera, on_save=self._on_save)
        self.draw_panel = DrawPanel(client, self.view_panel.panel, scenario, self.edit, self._show_error)
        self.boxes = Boxes(self._show_error)
        self.scenario_panel = ScenarioPanel(
            gui,
            scenario,
            load_preset=self.load_preset,
            history=self._on_history,
            load_file=self.load_file,
            edit=self.edit,
            boxes=self.boxes,
        )
        self.planner_panel = PlannerPanel(gui, scenario, self.edit, self.boxes)
        self.run_panel = RunPanel(gui, on_run=self._on_run)
        # Below Run, the folders (and the gizmos) show just after the first plan is drawn (app.firstpaint).
        self.obstacles_panel = ObstaclesPanel(
            client, scenario, self.edit, on_drag_end=self._on_drag_end, boxes=self.boxes, held=True
        )
        self.dynamic_panel = DynamicPanel(
            gui,
            on_play=self._on_dynamic_play,
            on_step=self.player.step,
            on_reset=self.reset_dynamic,
            on_rate=self.player.set_rate,
            on_download=self._download_table,
            on_options=self._on_dynamic_options,
            load_preset=self.load_preset,
            held=True,
        )
        self.dynamic_panel.show_scenario(scenario)
        self.compare_panel = ComparePanel(gui, tuple(COMPARE), self.set_compare, held=True)
        self.extra_panels = [make(PanelContext(gui, self.edit, self._show_error)) for make in EXTRA]
        for panel in self.extra_panels:
            panel.show_scenario(scenario)
        with gui.add_folder("Help", expand_by_default=False, visible=False) as help_folder:
            self.help_md: viser.GuiMarkdownHandle = gui.add_markdown(help_text())
        late = (self.dynamic_panel.outer, self.compare_panel.outer, help_folder)

        def show_late() -> None:
            self.obstacles_panel.release()
            for folder in late:
                folder.visible = True

        self.first_paint = Held(client, show_late, self._lock)
        self.scenario_panel.show_name(scenario, self.source, self.initial)
        gui_guard.watch(client, self._show_error)
        self.canvas_scale = client_scale(client)  # drawing pixels per CSS pixel, for framing in CSS pixels
        frame_camera(client.camera, scenario, scale=self.canvas_scale)
        self.player.reset(scenario)
        self.view.show_velocities(scenario)
        self.first_paint.start()  # before the plan: its snapshots bring the showing forward
        self.replanner.submit(scenario)

    # -- edits ------------------------------------------------------------------------
    def edit(self, change: Edit, key: Hashable = None) -> bool:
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
            old, was = self.scenario, (self.source, self.initial)
            if source is not None:  # a new scenario from outside: Reset comes back to it
                self.source = source
                self.initial = new
            if not self._apply(new, force=True):
                self.source, self.initial = was  # refused: nothing changed
                return
            self._remember(old, None)
            if reframe or old.bounds != new.bounds:
                frame_camera(self.client.camera, new, scale=self.canvas_scale)

    def load_preset(self, name: str) -> None:
        try:
            sc = load_scenario(name)
        except ScenarioError as e:
            self._show_error(str(e))
            return
        self.replace(sc, reframe=True, source="preset")

    def load_file(self, f: viser.UploadedFile) -> None:
        """An uploaded scenario file or map (a bad one: its message shows, the scenario stays)."""
        name = _safe_name(f.name)
        if is_map_upload(name):
            self.load_map(name, f.content)
            return
        try:
            sc = parse_scenario_text(f.content, source=name)
        except ScenarioError as e:
            self._show_error(f"not loaded: {e}")
            return
        self.replace(sc, reframe=True, source=f"file {name}")

    def load_map(self, name: str, content: bytes) -> None:
        """An uploaded map (:mod:`app.mapload`): a scenario on it, held by this tab, at the robot's radius; a
        ``map.yaml`` alone waits for its image."""
        with self._lock:
            radius = self.scenario.planner.robot_radius
        waiting = self.map_uploads.waiting
        try:
            got = self.map_uploads.read(name, content, self.scenario_panel.maps.image_resolution)
            if isinstance(got, Waiting):
                self.scenario_panel.show_note(got.message())
                return
            sc = scenario_on_map(self.maps.spec(got), Path(got.source).stem, radius=radius)
        except ScenarioError as e:  # a MapError is one
            self._show_error(f"not loaded: {e}")
            return
        files = f"{waiting.yaml} and {name}" if waiting is not None and waiting.image == name else name
        self.replace(sc, reframe=True, source=f"file {files}")

    # -- undo / redo ----------------------------------------------------------------
    def _remember(self, old: Scenario, key: Hashable) -> None:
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
                frame_camera(self.client.camera, target, scale=self.canvas_scale)
            return True

    def _on_history(self, choice: str) -> None:
        if choice == "Undo":
            self.undo()
        elif choice == "Redo":
            self.redo()
        elif choice == "Reset":
            self.replace(self.initial, reframe=True)

    def _on_drag_end(self) -> None:
        self._last_edit = (None, 0.0)  # the drag is over: the next one is its own undo step
        for which in ("start", "goal"):  # a drop refused (in an occupied cell): back where the scenario has it
            gizmo, xy = self.obstacles_panel.gizmos[which], getattr(self.scenario, which)
            if not np.allclose(gizmo.position[:2], xy, rtol=0.0, atol=1e-9 * self.scenario.bounds.size):
                gizmo.position = (float(xy[0]), float(xy[1]), 0.0)
        self.view.flush_surface()

    def replan_cold(self) -> None:
        """Plan the current scenario again from its straight line, keeping every setting and obstacle."""
        with self._lock:
            self.replanner.submit(self.scenario, warm=False)
            if self.compare is not None:
                self.compare.submit(self.scenario, warm=False)

    def _apply(self, new: Scenario, force: bool = False) -> bool:
        """``force``: a whole new scenario (preset, upload, reset), planned from its straight line.  One that
        would cost more than a session may spend (:func:`fds_core.costs.assess`) is refused with a message."""
        if new == self.scenario and not force:
            return False
        cost = costs.assess(new, engines.name())
        if cost.refuse:
            self._show_error(f"not planned: {cost.refuse}")
            return False
        self.replanner.supersede()  # the plan and surface under way stop now, not after the panels' updates
        if self.compare is not None:
            self.compare.supersede()
        self.scenario = new
        self._clear_error()
        if cost.warn:
            self._show_error(cost.warn)
        self.obstacles_panel.show(new, moving=any(ob.moving for ob in new.obstacles) if force else None)
        self.planner_panel.sync(new)
        self.draw_panel.show(new)
        self.scenario_panel.show_name(new, self.source, self.initial)
        for panel in self.extra_panels:
            panel.show_scenario(new)
        if force:  # a whole new scenario: the Dynamic folder shows its own reading of the obstacles
            self.player.configure(self.player.controller, None)
            self.dynamic_panel.show_scenario(new)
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
        self.view.show_path(snap.field, snap.path)
        self.run_panel.show(snap, paused=self.replanner.paused, previous=self.latest)
        if snap.field.engine == "numpy" and engines.loading():  # the first start, numba compiling
            self.run_panel.readout_md.content += f"\n\n*{LOADING_NOTE}*"
        with self._lock:  # not while the overlay is being switched
            other = self.compare_latest
            if snap.done and self.compare is not None and other is not None and other.scenario == snap.scenario:
                self.compare_panel.show(other, self.compare_name, snap)
        for panel in self.extra_panels:
            panel.show_plan(snap)
        if snap.done:
            self.first_paint.plan_sent()
        self.latest = snap  # last: whoever sees it finds the view and readouts already showing it

    def _on_failure(self, failure: Failure) -> None:
        self._show_error(f"planning failed: {failure.message}")

    def close(self) -> None:
        self._closed = True
        self.first_paint.cancel()
        self.maps.close()  # this tab's uploaded grids: gone with it (a plan under way keeps its own)
        gui_guard.forget(self.client.client_id)
        self.boxes.close()
        self.replanner.close()
        self.player.close()
        if self.compare is not None:
            self.compare.close()

    def _on_run(self, choice: str) -> None:
        if choice in ("Pause", "Play"):
            if self.replanner.paused:
                self.replanner.resume()
            else:
                self.replanner.pause()
            self.run_panel.show_paused(self.replanner.paused)
        elif choice == "Step":
            self.replanner.step()
        else:
            self.replan_cold()

    # -- dynamic mode -----------------------------------------------------------------
    def _stop_dynamic(self, sc: Scenario) -> None:
        """A changed scenario starts the dynamic run over, and gives the view back to the static plan."""
        self.player.reset(sc)
        self.dynamic_panel.show_idle()
        self.view.show_velocities(sc)
        self.obstacles_panel.place_gizmos(sc)  # back where the scenario has them
        if self.dynamic_active:
            self.dynamic_active = False
            self.view.show_robot(EnergyField(sc), None)
            self.dynamic_panel.table_md.content = ""
            if self.compare_latest is not None:  # the overlay comes back with the static plan
                self.view.show_compare(self.compare_latest, compare_colour(self.compare_name))

    def _on_dynamic_play(self) -> None:
        if self.player.playing:
            self.player.pause()
        else:
            self.player.play()
        self.dynamic_panel.show_playing(self.player.playing)

    def _on_dynamic_options(self, controller: str, predict: Literal["time", "nearest"] | bool) -> None:
        """The Dynamic folder's controller or prediction changed: the run starts over with them."""
        self.player.configure(controller, predict)
        try:
            self.reset_dynamic()
        except RuntimeError as e:  # ORCA without its package: say so, and steer with FDS
            self.player.configure("fds", predict)
            self._show_error(str(e))

    def reset_dynamic(self) -> None:
        """Start the dynamic run over and show the static plan again."""
        with self._lock:
            sc = self.scenario
        self._stop_dynamic(sc)
        if self.latest is not None:
            self._on_snapshot(self.latest)

    def _on_dynamic_step(self, sim: Runner, rec: StepRecord) -> None:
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
        self.view.show_path(field, np.array(rec.path))
        self.obstacles_panel.place_gizmos(now)  # each gizmo rides on its moving obstacle
        trail = np.array([base.start] + [st.robot for st in sim.result.steps], dtype=np.float64)
        self.view.show_robot(field, trail)
        show_ghosts(self.client.scene, field, base, rec)
        self.dynamic_panel.show_step(sim.result, rec)

    def _download_table(self) -> None:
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
                self.compare_panel.show_planning(None)
                self.view_panel.show_legend(None)
                return
            self.compare_name = choice
            self.view_panel.show_legend(choice)
            self.compare_panel.show_planning(choice)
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
        self.compare_panel.show(snap, self.compare_name, self._fds_for(snap))
        self.compare_latest = snap  # last: whoever sees it finds the readouts already showing it

    def _fds_for(self, other: Snapshot) -> Snapshot | None:
        """FDS's plan of the scenario ``other`` planned (``None`` while FDS is still at it)."""
        fds = self.latest
        return fds if fds is not None and fds.scenario == other.scenario else None

    # -- files and the view ------------------------------------------------------------
    def _on_save(self, what: str) -> None:
        """The Save buttons: "scenario", "path CSV" or "path JSON" as a download."""
        if what == "scenario":
            with self._lock:
                sc = self.scenario
            body = json.dumps(sc.model_dump(mode="json", exclude_defaults=False), indent=2).encode()
            self.client.send_file_download(f"{self._file_stem()}.json", body, save_immediately=True)
            return
        summary = self.path_summary()
        if summary is None:
            self._show_error("no plan yet: wait for the first plan")
            return
        if what == "path CSV":
            body = path_csv(np.array(summary["path"])).encode()
            self.client.send_file_download(f"{self._file_stem()}-path.csv", body, save_immediately=True)
        else:
            body = path_json(summary).encode()
            self.client.send_file_download(f"{self._file_stem()}-path.json", body, save_immediately=True)

    def _file_stem(self) -> str:
        return "".join(ch if ch.isalnum() or ch in "-_" else "-" for ch in self.scenario.name) or "scenario"

    def path_summary(self) -> dict[str, Any] | None:
        """The plan on screen as ``fds plan --json`` gives it (:func:`fds_core.result.plan_document`: the same
        keys and values, the settings in force resolved), then its step mode (``None`` before the first plan)."""
        snap = self.latest
        if snap is None:
            return None
        figures = plan_summary(
            planner="fds",
            iterations=snap.iteration,
            stop_reason=snap.stop_reason or "planning",
            note="",
            history=snap.history or (snap.record,),
            path=snap.path,
            path_length=snap.path_length,
            min_clearance=snap.min_clearance,
            collision_free=snap.collision_free,
            elapsed_ms=snap.elapsed_ms,
            settings=energy_settings(snap.field),
        )
        doc = plan_document(snap.scenario.name, figures, snap.field.engine, **scenario_facts(snap.scenario))
        return {**doc, "step_mode": snap.scenario.planner.step_mode}

    def _on_camera(self, choice: str) -> None:
        if choice == "Save PNG":
            self._save_png()
        else:
            frame_camera(self.client.camera, self.scenario, choice == "Top-down", self.canvas_scale)

    def _save_png(self) -> None:
        """The map as the 3-D view shows it, gizmos hidden, cropped to the map, with the colour bar and the
        legend under it, as a PNG download."""
        cam = self.client.camera
        w, h = viser_adapter.render_size(int(cam.image_width or 0), int(cam.image_height or 0))  # <= 4096 a side
        if w <= 0 or h <= 0:
            self._show_error("the view has no size yet: try again once the page has drawn")
            return
        shown = self.obstacles_panel.hide_gizmos()
        try:
            with viser_adapter.larger_messages(self.client, viser_adapter.RENDER_MESSAGE_BYTES):
                img = self.client.get_render(height=h, width=w, transport_format="png", timeout=20.0)
        except Exception as e:  # the tab went away or never answered
            self._show_error(f"the view could not be rendered ({type(e).__name__})")
            return
        finally:
            self.obstacles_panel.show_gizmos(shown)
        img = np.asarray(img)
        if img.shape[:2] != (h, w):  # the browser renders below its canvas's size while frames are slow
            rows = np.minimum((np.arange(h) * img.shape[0]) // h, img.shape[0] - 1)
            cols = np.minimum((np.arange(w) * img.shape[1]) // w, img.shape[1] - 1)
            img = img[rows][:, cols]
        box = map_box(self.scenario, cam.position, cam.look_at, float(cam.fov), w, h)
        legend = legend_items(self.compare_name if self.compare is not None else None)
        body = figure_png(img, box, legend)
        self.client.send_file_download(f"{self._file_stem()}-view.png", body, save_immediately=True)

    # -- messages --------------------------------------------------------------------
    def _show_error(self, message: str) -> None:
        self.error = message
        self.scenario_panel.show_error(message)

    def _clear_error(self) -> None:
        if self.error:
            self.error = ""
            self.scenario_panel.show_error("")


#: Said under the readouts while a plan runs on numpy because the kernel is still loading or compiling.
LOADING_NOTE = "loading the fast planner (first start only): planning with numpy meanwhile"


def _safe_name(name: str) -> str:
    """An uploaded file's own name, never a path."""
    return (name or "upload").replace("\\", "/").rsplit("/", 1)[-1][:80] or "upload"
