"""Save PNG: the 3-D view as a figure a student can paste into a report.

The browser renders the view as its camera shows it (the session hides the gizmos first); this module
crops the render to the map (its corners and its tallest peak, with a margin), and puts the colour bar
and the legend under it, on white.  Pillow (which viser's imageio brings) draws and writes it.
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike
from PIL import Image, ImageDraw, ImageFont

from fds_core.scenario import Scenario

from .camera import project
from .colours import ENERGY_TICKS, ENERGY_TOP, viridis
from .landscape import HEIGHT_FRACTION, drawn_bounds

#: Margin round the map in the crop, as a fraction of the map's size on screen.
MARGIN = 0.06
FONT_PX = 14
BAR_PX = 14


def map_box(
    sc: Scenario, position: ArrayLike, look_at: ArrayLike, fov: float, width: int, height: int
) -> tuple[int, int, int, int]:
    """The map's box on screen (left, top, right, bottom), peaks included, with a margin, inside the image
    (a map with unknown cells: its known part, as the view frames it)."""
    b = drawn_bounds(sc)
    top = HEIGHT_FRACTION * b.size * ENERGY_TOP
    corners = np.array([[x, y, z] for x in (b.xmin, b.xmax) for y in (b.ymin, b.ymax) for z in (0.0, top)])
    px = project(position, look_at, (0.0, 0.0, 1.0), fov, width, height, corners)
    (x0, y0), (x1, y1) = px.min(axis=0), px.max(axis=0)
    mx, my = MARGIN * (x1 - x0), MARGIN * (y1 - y0)
    left, upper = max(0, int(x0 - mx)), max(0, int(y0 - my))
    right, lower = min(width, int(np.ceil(x1 + mx))), min(height, int(np.ceil(y1 + my)))
    if right - left < 16 or lower - upper < 16:  # the map is off screen: keep the whole view
        return 0, 0, width, height
    return left, upper, right, lower


def figure_png(
    render: np.ndarray, box: tuple[int, int, int, int], legend: Sequence[tuple[str, tuple[int, int, int]]]
) -> bytes:
    """The render cropped to ``box``, on white, with the colour bar and ``legend`` (name, colour) under it."""
    img = Image.fromarray(np.ascontiguousarray(render))
    view = Image.new("RGB", img.size, "white")
    view.paste(img.convert("RGBA"), mask=img.convert("RGBA").split()[3])  # a transparent background is white
    view = view.crop(box)
    font = ImageFont.load_default(size=FONT_PX)
    width = max(view.width, 420)
    pad = 10
    # Pillow's own font has no en dash.
    rows = _legend_rows([(name.replace("–", "-"), rgb) for name, rgb in legend], font, width - 2 * pad)
    line = FONT_PX + 6
    keys_h = pad + line + BAR_PX + line + pad + len(rows) * line + pad
    out = Image.new("RGB", (width, view.height + keys_h), "white")
    out.paste(view, ((width - view.width) // 2, 0))
    draw = ImageDraw.Draw(out)
    y = view.height + pad
    draw.text((pad, y), f"collision energy g (colour and height; {ENERGY_TOP:g}+ saturates)", fill="black", font=font)
    y += line
    ramp = viridis(np.linspace(0.0, 1.0, width - 2 * pad))
    out.paste(Image.fromarray(np.repeat(ramp[None], BAR_PX, axis=0)), (pad, y))
    y += BAR_PX + 2
    for t in ENERGY_TICKS:
        label = f"{t:g}{'+' if t == ENERGY_TOP else ''}"
        x = pad + t / ENERGY_TOP * (width - 2 * pad)
        w = draw.textlength(label, font=font)
        draw.text((min(max(x - w / 2, pad), width - pad - w), y), label, fill="black", font=font)
    y += line + pad
    for row in rows:
        x = pad
        for name, rgb in row:
            r = FONT_PX // 2
            draw.ellipse((x, y + 2, x + 2 * r, y + 2 + 2 * r), fill=rgb, outline=(136, 136, 136))
            draw.text((x + 2 * r + 5, y), name, fill="black", font=font)
            x += 2 * r + 5 + int(draw.textlength(name, font=font)) + 16
        y += line
    buf = io.BytesIO()
    out.save(buf, format="PNG")
    return buf.getvalue()


def _legend_rows(
    legend: Sequence[tuple[str, tuple[int, int, int]]], font: ImageFont.FreeTypeFont | ImageFont.ImageFont, width: int
) -> list[list[tuple[str, tuple[int, int, int]]]]:
    """The legend's entries in rows that fit ``width`` pixels."""
    rows: list[list[tuple[str, tuple[int, int, int]]]] = [[]]
    used = 0
    for name, rgb in legend:
        w = FONT_PX + 5 + int(font.getlength(name)) + 16
        if rows[-1] and used + w > width:
            rows.append([])
            used = 0
        rows[-1].append((name, rgb))
        used += w
    return rows
