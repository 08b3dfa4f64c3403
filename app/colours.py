"""The visualiser's colours, one per thing drawn, shared by the scene, the legend and the help text; the
landscape's colour scale (viridis in units of g) and the View panel's colour bar and legend as HTML."""

from __future__ import annotations

import numpy as np

from fds_core.planners import REGISTRY

# viridis at 9 stops (matplotlib's), interpolated: no matplotlib needed at run time.
_VIRIDIS = np.array(
    [
        [68, 1, 84],
        [71, 44, 122],
        [59, 81, 139],
        [44, 113, 142],
        [33, 144, 141],
        [39, 173, 129],
        [92, 200, 99],
        [170, 220, 50],
        [253, 231, 37],
    ],
    dtype=np.float64,
)

#: The colour scale's top, in units of g: one obstacle's inside is about 1; more (overlaps, the interior
#: ramp) saturates at viridis' yellow.  Fixed, so two views (two scenes, two T) compare by colour.
ENERGY_TOP = 1.0
#: Ticks of the colour bar and the height axis, in units of g.
ENERGY_TICKS = (0.0, 0.25, 0.5, 0.75, 1.0)

# One colour per thing drawn, shared by the scene, the legend and the help text.
#: The gizmos' arrows (drei's PivotControls, which viser draws and does not let us colour): x, y, and the
#: x-y plane's square; no marker takes these.
GIZMO_RGB = ((255, 32, 96), (32, 223, 128), (32, 128, 255))
PATH_RGB = (255, 120, 20)
PATH_LINE_RGB = (255, 150, 40)
INITIAL_RGB = (180, 180, 200)
#: Start and goal: white and gold, apart from the gizmos' red, green and blue arrows drawn over them.
START_RGB = (255, 255, 255)
GOAL_RGB = (255, 200, 0)
OBSTACLE_RGB = (230, 60, 40)
ROBOT_RGB = (30, 90, 230)
TRAIL_RGB = (110, 170, 255)
VELOCITY_RGB = (255, 255, 255)
#: The Compare overlays, one colour per planner (fds_core.planners holds them, FDS's own orange aside).
COMPARE_RGB: dict[str, tuple[int, int, int]] = {p.label: p.color for p in REGISTRY.values() if p.name != "fds"}


def viridis(t: np.ndarray) -> np.ndarray:
    """RGB (uint8) for values in [0, 1]."""
    t = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0) * (len(_VIRIDIS) - 1)
    i = np.minimum(t.astype(int), len(_VIRIDIS) - 2)
    f = (t - i)[..., None]
    return ((1 - f) * _VIRIDIS[i] + f * _VIRIDIS[i + 1]).round().astype(np.uint8)


def rgb_hex(rgb: tuple[int, ...]) -> str:
    return "#{:02x}{:02x}{:02x}".format(*rgb)


def colour_bar_html() -> str:
    """The landscape's colour scale as HTML: viridis from g = 0 to g = ENERGY_TOP, ticks in units of g."""
    stops = ", ".join(
        f"{rgb_hex(tuple(int(c) for c in viridis(np.array([t]))[0]))} {t * 100:.0f}%" for t in np.linspace(0, 1, 9)
    )
    ticks = "".join(
        f'<span style="position:absolute;left:{t / ENERGY_TOP * 100:.0f}%;'
        f'transform:translateX(-{t / ENERGY_TOP * 100:.0f}%)">{t:g}{"+" if t == ENERGY_TOP else ""}</span>'
        for t in ENERGY_TICKS
    )
    return (
        '<div class="fds-colour-bar" style="font-size:0.75em;padding:0 0.6em">'
        f'<div style="margin-bottom:2px">collision energy <i>g</i> (colour and height; {ENERGY_TOP:g}+ saturates)</div>'
        '<div class="fds-colour-ramp" style="height:10px;border-radius:2px;'
        f'background:linear-gradient(to right, {stops})"></div>'
        f'<div style="position:relative;height:1.3em">{ticks}</div></div>'
    )


#: The Compare overlay's legend entry while no overlay shows.
OVERLAY_OFF_RGB = (150, 150, 150)


def legend_items(compare: str | None = None) -> list[tuple[str, tuple[int, int, int]]]:
    """What each colour in the view is, in words: ``compare`` names the overlay shown (``None``: none)."""
    overlay = (f"overlay: {compare}", COMPARE_RGB.get(compare, OVERLAY_OFF_RGB)) if compare else None
    return [
        ("path: FDS's nodes", PATH_RGB),
        ("start", START_RGB),
        ("goal", GOAL_RGB),
        ("obstacle outline", OBSTACLE_RGB),
        ("straight start–goal line", INITIAL_RGB),
        overlay or ("overlay: Compare is off", OVERLAY_OFF_RGB),
        ("robot (Dynamic)", ROBOT_RGB),
        ("robot's trail", TRAIL_RGB),
        ("velocity", VELOCITY_RGB),
    ]


def legend_html(compare: str | None = None) -> str:
    """What each colour in the view stands for, as HTML swatches."""
    cells = "".join(
        f'<span style="display:inline-flex;align-items:center;margin:0 0.7em 0.2em 0;white-space:nowrap">'
        f'<span style="display:inline-block;width:0.9em;height:0.9em;border-radius:50%;'
        f'border:1px solid #888;background:{rgb_hex(rgb)};margin-right:0.3em"></span>{name}</span>'
        for name, rgb in legend_items(compare)
    )
    return f'<div class="fds-legend" style="font-size:0.75em;padding:0 0.6em;line-height:1.3">{cells}</div>'
