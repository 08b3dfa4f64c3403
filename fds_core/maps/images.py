"""A map image (PGM or PNG) to an occupancy grid, with nav2 map_server's reading of its pixels.

nav2's ``map_io`` (``loadMapFromFile``) reads a pixel as the mean of its red, green and blue channels —
and, in ``trinary`` mode when the image has an alpha channel, of its alpha too (opaque = 255) — scaled
to a *shade* in [0, 1].  Its occupancy is ``p = 1 − shade`` (``p = shade`` with ``negate``).  Then:

* ``trinary`` (the default): occupied if ``p > occupied_thresh``, free if ``p < free_thresh``, else
  unknown.
* ``scale``: a pixel that is not fully opaque is unknown; otherwise as ``trinary``, except that a value
  between the thresholds becomes a cost ``rint((p − free)/(occupied − free)·100)``.
* ``raw``: the cost is ``round(shade·255)``; 0–100 is that cost, anything else unknown.

A cost of 100 is lethal and anything lower is free, as nav2's costmap static layer reads the map with its
defaults (``lethal_cost_threshold`` 100, ``trinary_costmap`` true).  A grey PGM has one channel, so its
shade is the pixel's value over the image's maximum (255, or 65535 for a 16-bit PGM).
"""

from __future__ import annotations

import io
import warnings
from dataclasses import dataclass
from typing import Literal

import numpy as np
from PIL import Image

from .grid import MAX_CELLS_PER_SIDE, MapError, OccupancyGrid, _too_large

Mode = Literal["trinary", "scale", "raw"]
Unknown = Literal["blocked", "free"]

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@dataclass(frozen=True)
class Thresholds:
    """How pixels become cells (the map.yaml fields of the same names)."""

    occupied_thresh: float = 0.65
    free_thresh: float = 0.25
    negate: bool = False
    mode: Mode = "trinary"

    def __post_init__(self) -> None:
        if not (0.0 <= self.free_thresh < self.occupied_thresh <= 1.0):
            raise ValueError("thresholds must satisfy 0 ≤ free_thresh < occupied_thresh ≤ 1")


#: nav2 map_saver's defaults: occupied above 0.65, free below 0.25, trinary.
DEFAULT_THRESHOLDS = Thresholds()


def image_kind(data: bytes) -> str | None:
    """``"png"``, ``"pgm"`` or None, from the file's first bytes."""
    if data.startswith(PNG_SIGNATURE):
        return "png"
    if len(data) >= 3 and data[:2] in (b"P5", b"P2") and data[2:3].isspace():
        return "pgm"
    return None


def decode_image(data: bytes, source: str) -> tuple[np.ndarray, np.ndarray | None]:
    """The image's colour channels as floats in [0, 1], shape (H, W, C), and its alpha (H, W) or None."""
    if image_kind(data) is None:
        raise MapError(f"{source}: not a PGM or PNG image")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            im = Image.open(io.BytesIO(data))
            w, h = im.size
            if w > MAX_CELLS_PER_SIDE or h > MAX_CELLS_PER_SIDE:
                raise MapError(_too_large(source, w, h))
            if w < 1 or h < 1:
                raise MapError(f"{source}: image has no pixels")
            im.load()
    except MapError:
        raise
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError, Image.DecompressionBombWarning) as e:
        raise MapError(f"{source}: cannot read the image ({_reason(e)})") from None
    return _channels(im)


def _reason(e: Exception) -> str:
    text = str(e).splitlines()[0] if str(e) else type(e).__name__
    return "".join(ch if ch.isprintable() else "?" for ch in text)[:120]


def _channels(im: Image.Image) -> tuple[np.ndarray, np.ndarray | None]:
    if im.mode in ("I", "I;16", "I;16B", "I;16L"):
        grey = np.asarray(im, dtype=np.float64) / 65535.0
        return grey[:, :, None], None
    if im.mode == "P" or (im.mode in ("L", "RGB") and "transparency" in im.info):
        im = im.convert("RGBA")
    elif im.mode not in ("L", "LA", "RGB", "RGBA"):
        im = im.convert("RGBA" if "A" in im.getbands() else "RGB")
    a = np.asarray(im, dtype=np.float64) / 255.0
    if a.ndim == 2:
        return a[:, :, None], None
    if im.mode in ("LA", "RGBA"):
        return a[:, :, :-1], a[:, :, -1]
    return a, None


def classify(colour: np.ndarray, alpha: np.ndarray | None, t: Thresholds) -> tuple[np.ndarray, np.ndarray]:
    """(occupied, unknown) boolean grids from an image's channels, as nav2 reads them."""
    # nav2 averages red, green and blue; a grey image has them equal, so its one channel is the mean.
    rgb_sum = colour.sum(axis=2) * (3.0 / colour.shape[2])
    if t.mode == "trinary":
        shade = (rgb_sum + alpha) / 4.0 if alpha is not None else rgb_sum / 3.0
        p = shade if t.negate else 1.0 - shade
        occupied = t.occupied_thresh < p
        free = p < t.free_thresh
        return occupied, ~occupied & ~free
    shade = rgb_sum / 3.0
    if t.mode == "scale":
        p = shade if t.negate else 1.0 - shade
        opaque = np.ones(shade.shape, dtype=bool) if alpha is None else alpha >= 1.0
        cost = np.rint((p - t.free_thresh) / (t.occupied_thresh - t.free_thresh) * 100.0)
        occupied = opaque & ((t.occupied_thresh < p) | ((p >= t.free_thresh) & (cost >= 100)))
        return occupied, ~opaque
    value = np.floor(shade * 255.0 + 0.5)  # std::round; raw: the cost itself, negate not applied (as nav2)
    unknown = (value < 0) | (value > 100)
    return ~unknown & (value >= 100), unknown


def grid_from_image(
    data: bytes,
    source: str,
    resolution: float,
    origin: tuple[float, float] = (0.0, 0.0),
    thresholds: Thresholds = DEFAULT_THRESHOLDS,
    unknown: Unknown = "blocked",
    frame: str = "map",
) -> OccupancyGrid:
    """An occupancy grid from an image file's bytes (PGM or PNG)."""
    _check_resolution(resolution, source, "resolution")
    colour, alpha = decode_image(data, source)
    occupied, unk = classify(colour, alpha, thresholds)
    blocked = occupied | unk if unknown == "blocked" else occupied
    return OccupancyGrid(blocked, resolution, origin, source, frame, unk)


def _check_resolution(resolution: object, source: str, field: str) -> None:
    if isinstance(resolution, bool) or not isinstance(resolution, (int, float)):
        raise MapError(f"{source}: {field} must be a number, not {type(resolution).__name__}")
    if not (np.isfinite(resolution) and resolution > 0):
        raise MapError(f"{source}: {field} must be > 0, not {resolution}")


def encode_pgm(values: np.ndarray) -> bytes:
    """A binary (P5) 8-bit PGM of ``values`` (H, W uint8), row 0 at the top."""
    v = np.ascontiguousarray(values, dtype=np.uint8)
    h, w = v.shape
    return f"P5\n{w} {h}\n255\n".encode() + v.tobytes()


def trinary_values(grid: OccupancyGrid) -> np.ndarray:
    """The grid as map_saver writes a trinary map: occupied 0, free 254, unknown 205."""
    out = np.full(grid.occupied.shape, 254, dtype=np.uint8)
    out[grid.unknown] = 205
    out[grid.occupied & ~grid.unknown] = 0
    return out
