"""The view's own panel, floating at the canvas's bottom left: its colour scale, its legend, its camera
and the downloads."""

from __future__ import annotations

from collections.abc import Callable

import viser

from ..camera import VIEW_PANEL_PX
from ..colours import colour_bar_html, legend_html

CAMERA = ("Reset view", "Top-down", "Save PNG")
SAVE = ("scenario", "path CSV", "path JSON")


class ViewPanel:
    def __init__(self, gui: viser.GuiApi, on_camera: Callable[[str], None], on_save: Callable[[str], None]) -> None:
        self.panel: viser.PanelHandle = gui.add_panel()
        with self.panel.add_tab("View"):
            self.colour_bar: viser.GuiHtmlHandle = gui.add_html(colour_bar_html())
            self.legend_html: viser.GuiHtmlHandle = gui.add_html(legend_html())
            self.camera: viser.GuiButtonGroupHandle = gui.add_button_group(
                "Camera",
                CAMERA,
                hint="Frame the map, look straight down, or download the 3-D view as a PNG at its size on screen",
            )
            self.save: viser.GuiButtonGroupHandle = gui.add_button_group(
                "Save", SAVE, hint="Download the scenario or the path as a file"
            )
        self.camera.on_click(lambda e: on_camera(e.target.value))
        self.save.on_click(lambda e: on_save(e.target.value))
        self.panel.float(x=12, y=-12, width=VIEW_PANEL_PX[0], height=VIEW_PANEL_PX[1])

    def show_legend(self, compare: str | None) -> None:
        self.legend_html.content = legend_html(compare)
