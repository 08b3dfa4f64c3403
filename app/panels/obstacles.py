"""The Obstacles folder and the gizmos: an Add button per obstacle type, a folder of sliders per
obstacle (built from its type's :meth:`~fds_core.scenario.Shape.controls`, nothing per type here), and a
draggable gizmo on each obstacle, the start and the goal.

A new tab's folder and gizmos are made hidden (``held``) and shown by :meth:`ObstaclesPanel.release` once its
first plan has been drawn (:mod:`app.firstpaint`)."""

from __future__ import annotations

from collections.abc import Callable, Coroutine

import viser

from fds_core.scenario import OBSTACLE_TYPES, Bounds, Scenario

from .. import edits
from ..scene import obstacle_name
from ._common import Edit, EditFn, fit, is_user, set_value
from .boxes import Boxes

_Limits = tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
#: A gizmo's arrows are this fraction of the map's longer side.
GIZMO_SCALE = 0.12


class ObstaclesPanel:
    def __init__(
        self,
        client: viser.ClientHandle,
        sc: Scenario,
        edit: EditFn,
        on_drag_end: Callable[[], None],
        boxes: Boxes,
        held: bool = False,
    ) -> None:
        self._gui = client.gui
        self._boxes = boxes
        self._sc = sc
        self._scene = client.scene
        self._edit = edit
        self._on_drag_end = on_drag_end
        gui = self._gui
        self.outer = gui.add_folder("Obstacles", expand_by_default=False, visible=not held)
        with self.outer:
            self.add: viser.GuiButtonGroupHandle = gui.add_button_group("Add", tuple(OBSTACLE_TYPES))
            self.velocity_toggle: viser.GuiCheckboxHandle = gui.add_checkbox(
                "Velocities",
                initial_value=any(ob.moving for ob in sc.obstacles),
                hint="Show each obstacle's vx / vy sliders (map units per time step) for the Dynamic run",
            )
            self.folder: viser.GuiFolderHandle = gui.add_folder("Each obstacle", expand_by_default=True)
        self.add.on_click(self._on_add)
        self.velocity_toggle.on_update(lambda _: self.show_velocity_controls())
        #: Per obstacle (scenario order): its sliders by control key.
        self.controls: list[dict[str, viser.GuiSliderHandle[float]]] = []
        self._folders: list[viser.GuiFolderHandle] = []
        self._motion: list[viser.GuiSliderHandle[float]] = []  # the sliders the Velocities box shows
        #: "obstacle-i", "start", "goal": kept for the session's life (see :meth:`_rebuild`).
        self.gizmos: dict[str, viser.TransformControlsHandle] = {}
        #: The folder and gizmos are hidden until :meth:`release` (a new tab's, until its first plan shows).
        self.held = held
        self._structure: tuple[tuple[str, ...], Bounds] | None = None
        self.show(sc)

    def show(self, sc: Scenario, moving: bool | None = None) -> None:
        """Make every slider and gizmo show ``sc`` (rebuilt when obstacles come or go or the map changes);
        ``moving``: tick or untick the Velocities box (a whole new scenario)."""
        self._sc = sc
        if moving is not None:
            set_value(self.velocity_toggle, moving)
        structure = (tuple(ob.type for ob in sc.obstacles), sc.bounds)
        if structure != self._structure:
            self._structure = structure
            self._rebuild(sc)
        for ob, sliders in zip(sc.obstacles, self.controls, strict=True):
            for control in ob.controls():
                handle = sliders[control.key]
                set_value(handle, fit(control.value(ob), handle.min, handle.max))
        self.place_gizmos(sc)
        _place(self.gizmos["start"], *sc.start)
        _place(self.gizmos["goal"], *sc.goal)

    def release(self) -> None:
        """Show the folder and the gizmos held hidden: the start's, the goal's and one per obstacle (once)."""
        if not self.held:
            return
        self.held = False
        self.outer.visible = True
        for name, g in list(self.gizmos.items()):
            g.visible = not name.startswith("obstacle-") or int(name.split("-")[1]) < len(self._sc.obstacles)

    def hide_gizmos(self) -> list[str]:
        """Hide every gizmo (for a picture of the view); the names of those that showed."""
        shown = [name for name, g in self.gizmos.items() if g.visible]
        for name in shown:
            self.gizmos[name].visible = False
        return shown

    def show_gizmos(self, names: list[str]) -> None:
        for name in names:
            if name in self.gizmos:
                self.gizmos[name].visible = True

    def place_gizmos(self, sc: Scenario) -> None:
        """Put each obstacle's gizmo on its obstacle in ``sc`` (the Dynamic run's scenario at its time, or the
        scenario itself when the run is reset), the scenario unchanged."""
        for i, ob in enumerate(sc.obstacles[: len(self.controls)]):
            _place(self.gizmos[f"obstacle-{i}"], *ob.reference_point())

    def show_velocity_controls(self) -> None:
        """vx / vy sliders show when the Velocities box is ticked (ticked for a scenario that moves)."""
        show = bool(self.velocity_toggle.value)
        for handle in self._motion:
            handle.visible = show

    def _rebuild(self, sc: Scenario) -> None:
        """(Re)create the per-obstacle sliders, and fit the gizmos to the new structure.

        Gizmos are kept, not removed and re-added: the browser keeps a removed gizmo's pose for a new one
        of the same name, so a re-added gizmo at the origin would stay where the old one was.  Spare
        obstacle gizmos are hidden until an obstacle needs them again.
        """
        for folder in self._folders:
            folder.remove()
        self._folders, self.controls, self._motion = [], [], []
        b = sc.bounds
        show_v = bool(self.velocity_toggle.value)
        for i, ob in enumerate(sc.obstacles):
            with self.folder:
                folder = self._gui.add_folder(obstacle_name(i, ob))
            sliders: dict[str, viser.GuiSliderHandle[float]] = {}
            with folder:
                for control in ob.controls():
                    lo, hi, step = control.limits(b)
                    handle = self._gui.add_slider(
                        control.label,
                        min=lo,
                        max=hi,
                        step=step,
                        initial_value=fit(control.value(ob), lo, hi),
                        hint=control.hint,
                        visible=show_v or not control.motion,
                    )
                    handle.on_update(self._on_slider(i, control.key))
                    sliders[control.key] = handle
                    if control.motion:
                        self._motion.append(handle)
                remove = self._gui.add_button("Remove")
                remove.on_click(self._remover(i))
            self._folders.append(folder)
            self.controls.append(sliders)
            x, y = ob.reference_point()
            self._fit_gizmo(f"obstacle-{i}", (x, y), b, self._mover(i))
        for name, g in self.gizmos.items():
            if name.startswith("obstacle-") and int(name.split("-")[1]) >= len(sc.obstacles):
                g.visible = False
        self._fit_gizmo("start", sc.start, b, self._endpoint_mover("start"))
        self._fit_gizmo("goal", sc.goal, b, self._endpoint_mover("goal"))

    # -- events -> edits -----------------------------------------------------------------------
    def _edit_index(self, i: int, change: Edit, key: object) -> None:
        """An edit of obstacle ``i``, dropped if it has gone meanwhile (a late event after a Remove)."""

        def guarded(s: Scenario) -> Scenario:
            return change(s) if i < len(s.obstacles) else s

        self._edit(guarded, key)

    def _on_slider(
        self, i: int, key: str
    ) -> Callable[[viser.GuiEvent[viser.GuiSliderHandle[float]]], Coroutine[None, None, None]]:
        def in_force() -> float:
            ob = self._sc.obstacles[i] if i < len(self._sc.obstacles) else None
            control = next((c for c in ob.controls() if c.key == key), None) if ob is not None else None
            return control.value(ob) if control is not None else 0.0

        def apply(v: float) -> None:
            self._edit_index(i, lambda s: edits.set_control(s, i, key, v), (i, key))

        # async: run in order on the event loop, so a dragged slider's last value is the one kept
        async def on_update(event: viser.GuiEvent[viser.GuiSliderHandle[float]]) -> None:
            if is_user(event):
                self._boxes.take(event.target, in_force, apply, f"obstacles[{i}].{key}")

        return on_update

    def _on_add(self, event: viser.GuiEvent[viser.GuiButtonGroupHandle]) -> None:
        kind = event.target.value
        self._edit(lambda s: edits.add_obstacle(s, kind), None)

    def _remover(self, i: int) -> Callable[[viser.GuiEvent[viser.GuiButtonHandle]], None]:
        def remove(_: viser.GuiEvent[viser.GuiButtonHandle]) -> None:
            self._edit_index(i, lambda s: edits.remove_obstacle(s, i), None)

        return remove

    def _mover(self, i: int) -> Callable[[float, float], None]:
        def move(x: float, y: float) -> None:
            self._edit_index(i, lambda s: edits.move_obstacle(s, i, x, y), ("move", i))

        return move

    def _endpoint_mover(self, which: str) -> Callable[[float, float], None]:
        def move(x: float, y: float) -> None:
            self._edit(lambda s: edits.move_endpoint(s, which, x, y), ("move", which))

        return move

    # -- gizmos --------------------------------------------------------------------------------
    def _fit_gizmo(
        self, name: str, xy: tuple[float, float], b: Bounds, on_move: Callable[[float, float], None]
    ) -> None:
        limits: _Limits = ((b.xmin, b.xmax), (b.ymin, b.ymax), (0.0, 0.0))
        scale = GIZMO_SCALE * b.size
        g = self.gizmos.get(name)
        if g is None:
            self.gizmos[name] = self._gizmo(name, xy, limits, scale, on_move)
            return
        if g.scale != scale:
            g.scale = scale
        if tuple(map(tuple, g.translation_limits)) != limits:
            g.translation_limits = limits
        _place(g, *xy)
        g.visible = not self.held

    def _gizmo(
        self,
        name: str,
        xy: tuple[float, float],
        limits: _Limits,
        scale: float,
        on_move: Callable[[float, float], None],
    ) -> viser.TransformControlsHandle:
        g = self._scene.add_transform_controls(
            f"/gizmos/{name}",
            scale=scale,
            active_axes=(True, True, False),
            disable_rotations=True,
            translation_limits=limits,
            depth_test=False,
            position=(float(xy[0]), float(xy[1]), 0.0),
            visible=not self.held,
        )

        async def on_update(event: viser.TransformControlsEvent) -> None:
            if not is_user(event):
                return
            pos = event.target.position
            on_move(float(pos[0]), float(pos[1]))
            if event.phase == "end":
                self._on_drag_end()

        g.on_update(on_update)
        return g


def _place(gizmo: viser.TransformControlsHandle, x: float, y: float) -> None:
    p = gizmo.position
    if abs(p[0] - x) > 1e-12 or abs(p[1] - y) > 1e-12:
        gizmo.position = (float(x), float(y), 0.0)
