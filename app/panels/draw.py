"""The Draw tab of the View panel: draw obstacles on the ground with the mouse, and delete the selected one.

*Rectangle* and *Circle* lay an invisible plane over the map that takes left-drags (the camera still turns
with the right button and zooms with the wheel); *Polygon* takes clicks.  Each finished shape is one
scenario edit (undoable, validated, re-planned at once) and becomes the selected obstacle; the *Selected*
menu names obstacles as the Obstacles list does, and *Delete selected* removes that one.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import cast

import numpy as np
import viser

from fds_core.scenario import Scenario, ScenarioError, Shape

from .. import draw, edits
from ..scene import obstacle_name
from ._common import EditFn, is_user, set_value

OFF = "off"
MODES = (OFF, *draw.KINDS)
NONE = "none"
HINTS = {
    OFF: "Pick a shape, then draw it on the ground.",
    "rectangle": "Drag on the ground from one corner to the opposite one.",
    "circle": "Drag on the ground from the centre outwards.",
    "polygon": "Click each corner on the ground; double-click (or click the first corner) to close it.",
}
PREVIEW_RGB = (255, 255, 255)


class DrawPanel:
    def __init__(
        self,
        client: viser.ClientHandle,
        panel: viser.PanelHandle,
        sc: Scenario,
        edit: EditFn,
        show_error: Callable[[str], None],
    ) -> None:
        self._client = client
        self._scene = client.scene
        self._edit = edit
        self._show_error = show_error
        self._sc = sc
        self._ground: viser.MeshHandle | None = None
        self._drag_start: draw.Point | None = None
        self._polygon: draw.Drawing | None = None
        gui = client.gui
        with panel.add_tab("Draw"):
            self.mode: viser.GuiDropdownHandle[str] = gui.add_dropdown(
                "Draw", MODES, initial_value=OFF, hint="Draw a new obstacle on the ground with the mouse"
            )
            self.hint_md: viser.GuiMarkdownHandle = gui.add_markdown(HINTS[OFF])
            self.selected: viser.GuiDropdownHandle[str] = gui.add_dropdown(
                "Selected", (NONE,), initial_value=NONE, hint="The obstacle last drawn or chosen here"
            )
            self.delete: viser.GuiButtonHandle = gui.add_button("Delete selected", hint="Remove the selected obstacle")
        self.mode.on_update(self._on_mode)
        self.delete.on_click(lambda _: self._delete())
        self.show(sc)

    # -- the scenario ---------------------------------------------------------------------------------
    def show(self, sc: Scenario, select: int | None = None) -> None:
        """The Selected menu for ``sc``'s obstacles; ``select``: choose that one (else keep the choice)."""
        old = self._sc
        self._sc = sc
        names = (NONE, *(obstacle_name(i, ob) for i, ob in enumerate(sc.obstacles)))
        current = self.selected.value
        if select is not None:
            current = names[select + 1]
        elif current != NONE and current not in names:
            current = NONE
        elif len(sc.obstacles) != len(old.obstacles) and current != NONE:
            current = NONE  # the list changed under it: choose again
        if tuple(self.selected.options) != names:
            self.selected.options = names
        if self.selected.value != current:
            set_value(self.selected, current)
        if sc.bounds != old.bounds and self._ground is not None:
            self._lay_ground()

    def drawing_vertices(self) -> list[draw.Point]:
        """The corners of the polygon being drawn (none outside Polygon mode)."""
        return list(self._polygon.vertices) if self._polygon is not None else []

    def selected_index(self) -> int | None:
        value = self.selected.value
        if value == NONE:
            return None
        return int(value.split(":", 1)[0]) - 1

    def _delete(self) -> None:
        i = self.selected_index()
        if i is None:
            self._show_error("nothing is selected: draw an obstacle or pick one in Selected first")
            return
        self._edit(lambda s: edits.remove_obstacle(s, i) if i < len(s.obstacles) else s, None)
        self.show(self._sc, select=None)

    # -- the modes ------------------------------------------------------------------------------------
    def _on_mode(self, event: viser.GuiEvent[viser.GuiDropdownHandle[str]]) -> None:
        if not is_user(event):
            return
        mode = event.target.value
        self._polygon = None
        self._scene.remove_by_name("/draw/preview")
        self._scene.remove_click_callback("all")
        if mode in ("rectangle", "circle"):
            self._lay_ground()
        else:
            self._lift_ground()
        if mode == "polygon":
            self._polygon = draw.Drawing(self._sc.bounds)
            self._scene.on_click()(cast(Callable[[viser.SceneClickEvent], None], self._on_click))
        # Last: the page shows the hint once it has the plane and the click binding too (they were sent first).
        self.hint_md.content = HINTS.get(mode, HINTS[OFF])

    def _lay_ground(self) -> None:
        """An invisible plane over the map, just above the floor, that takes the drags."""
        self._lift_ground()
        b = self._sc.bounds
        pad = 0.05 * b.size
        x0, x1, y0, y1 = b.xmin - pad, b.xmax + pad, b.ymin - pad, b.ymax + pad
        z = self.ground_z()
        vertices = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], dtype=np.float32)
        faces = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32)
        ground = self._scene.add_mesh_simple(
            "/draw/ground", vertices, faces, opacity=0.0, side="double", cast_shadow=False, receive_shadow=False
        )
        ground.on_drag(self._on_drag)
        self._ground = ground

    def _lift_ground(self) -> None:
        if self._ground is not None:
            self._ground.remove()
            self._ground = None

    def ground_z(self) -> float:
        return 0.001 * self._sc.bounds.size

    # -- gestures ---------------------------------------------------------------------------------------
    async def _on_drag(self, event: viser.SceneNodeDragEvent[viser.MeshHandle]) -> None:
        mode = self.mode.value
        if event.phase == "start":
            self._drag_start = (float(event.start_position[0]), float(event.start_position[1]))
            return
        start = self._drag_start
        end = draw.ground_point(event.client.camera.position, event.end_position, self.ground_z())
        if start is None or end is None:
            return
        make = draw.rectangle if mode == "rectangle" else draw.circle
        try:
            shape: Shape = make(start, end, self._sc.bounds)
        except (ValueError, ScenarioError) as e:
            if event.phase == "end":
                self._drag_start = None
                self._scene.remove_by_name("/draw/preview")
                self._show_error(str(e))
            return
        if event.phase == "update":
            self._preview(shape.outline(64))
            return
        self._drag_start = None
        self._scene.remove_by_name("/draw/preview")
        self._add(shape, "")

    async def _on_click(self, event: viser.SceneClickEvent) -> None:  # in order: a double-click's two
        drawing = self._polygon
        p = draw.ray_ground(event.ray_origin, event.ray_direction, self.ground_z())
        if drawing is None or p is None:
            return
        if not drawing.click(p):
            pts = np.array(drawing.vertices)
            self._preview(pts if len(pts) > 1 else np.vstack([pts, pts]), closed=False)
            return
        self._scene.remove_by_name("/draw/preview")
        self._polygon = draw.Drawing(self._sc.bounds)  # ready for the next one
        try:
            shape, hull = drawing.shape()
        except (ValueError, ScenarioError) as e:
            self._show_error(str(e))
            return
        self._add(shape, "drawn as its convex hull: obstacles are convex" if hull else "")

    def _add(self, shape: Shape, note: str) -> None:
        before = len(self._sc.obstacles)
        if self._edit(lambda s: edits.add_shape(s, shape), None):
            self.show(self._sc, select=before)
            if note:
                self._show_error(note)

    def _preview(self, outline: np.ndarray, closed: bool = True) -> None:
        pts = np.asarray(outline, dtype=np.float64)
        if closed and len(pts) > 2:
            pts = np.vstack([pts, pts[:1]])
        z = np.full((len(pts), 1), 2 * self.ground_z())
        p3 = np.concatenate([pts, z], axis=1)
        segs = np.stack([p3[:-1], p3[1:]], axis=1)
        self._scene.add_line_segments("/draw/preview", segs, colors=PREVIEW_RGB, thickness=0.006 * self._sc.bounds.size)
