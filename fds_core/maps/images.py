"""A map image (PGM or PNG) to an occupancy grid, with nav2 map_server's reading of its pixels.

As nav2's ``map_io`` reads them (``loadMapFromFile`` in nav2_map_server, Jazzy and later): the image is
turned grey (a colour pixel by its Rec. 601 luma, as GraphicsMagick's grayscale conversion does; a
16-bit PGM scaled to 8 bits), a grey value ``v`` gives ``n = v/255`` and the occupancy ``p = 1 − n``
(``p = n`` with ``negate``), in single precision as nav2 computes it.  Then:

* ``trinary`` (the default): occupied if ``p ≥ occupied_thresh``, free if ``p ≤ free_thresh``, else
  unknown.
* ``scale``: as ``trinary``, except that a value between the thresholds becomes a cost
  ``round((p − free)/(occupied − free)·100)``.
* both: a pixel that is not fully opaque (alpha < 255) is unknown.
* ``raw``: the grey value is the cost itself; 0–100 is that cost, anything else unknown.

A cost of 100 is lethal and anything lower is free, as nav2's costmap static layer reads the map with its
defaults (``lethal_cost_threshold`` 100, ``trinary_costmap`` true).

(ROS 2 Humble's map_io differed: strict ``>``/``<`` comparisons, the plain mean of the red, green and
blue channels, and in trinary mode the alpha channel averaged in.  They agree on grey opaque images
except for a pixel exactly at a threshold.)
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
    free_thresh: float = 0.196
    negate: bool = False
    mode: Mode = "trinary"

    def __post_init__(self) -> None:
        if not (0.0 <= self.free_thresh < self.occupied_thresh <= 1.0):  # as nav2's map_saver requires
            raise ValueError("thresholds must satisfy 0 ≤ free_thresh < occupied_thresh ≤ 1")


#: The thresholds nav2's map_saver writes with a trinary map (occupied from 0.65, free up to 0.196, so
#: its unknown grey 205 stays unknown).
DEFAULT_THRESHOLDS = Thresholds()


def image_kind(data: bytes) -> str | None:
    """``"png"``, ``"pgm"`` or None, from the file's first bytes."""
    if data.startswith(PNG_SIGNATURE):
        return "png"
    if len(data) >= 3 and data[:2] in (b"P5", b"P2") and data[2:3].isspace():
        return "pgm"
    return None


def decode_image(data: bytes, source: str) -> tuple[np.ndarray, np.ndarray | None]:
    """The image as 8-bit grey values (H, W) and its 8-bit alpha (H, W) or None, as nav2 sees it."""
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
    return _grey(im)


def _reason(e: Exception) -> str:
    text = str(e).splitlines()[0] if str(e) else type(e).__name__
    return "".join(ch if ch.isprintable() else "?" for ch in text)[:120]


def _grey(im: Image.Image) -> tuple[np.ndarray, np.ndarray | None]:
    if im.mode in ("I", "I;16", "I;16B", "I;16L"):  # 16-bit grey, exported as 8 bits: round(v / 257)
        v = np.asarray(im, dtype=np.int64)
        return ((np.clip(v, 0, 65535) * 2 + 257) // 514).astype(np.uint8), None
    if im.mode == "P" or (im.mode in ("L", "RGB") and "transparency" in im.info):
        im = im.convert("RGBA")
    elif im.mode not in ("L", "LA", "RGB", "RGBA"):
        im = im.convert("RGBA" if "A" in im.getbands() else "RGB")
    a = np.asarray(im)
    alpha = a[:, :, -1] if im.mode in ("LA", "RGBA") else None
    if im.mode in ("L", "LA"):
        grey = a if a.ndim == 2 else a[:, :, 0]
        return np.ascontiguousarray(grey, dtype=np.uint8), alpha
    rgb = a[:, :, :3].astype(np.float64)
    luma = 0.299 * rgb[:, :, 0] + 0.587 * rgb[:, :, 1] + 0.114 * rgb[:, :, 2]
    return np.floor(luma + 0.5).astype(np.uint8), alpha


def classify(grey: np.ndarray, alpha: np.ndarray | None, t: Thresholds) -> tuple[np.ndarray, np.ndarray]:
    """(occupied, unknown) boolean grids from an image's grey values and alpha, as nav2 reads them."""
    if t.mode == "raw":
        unknown = grey > 100
        return grey == 100, unknown
    n = grey.astype(np.float32) / np.float32(255.0)
    p = n if t.negate else np.float32(1.0) - n
    occ_t, free_t = np.float32(t.occupied_thresh), np.float32(t.free_thresh)
    occupied = p >= occ_t
    free = p <= free_t
    occupied &= ~free  # nav2 writes free over occupied
    unknown = ~occupied & ~free
    if t.mode == "scale":
        between = (p > free_t) & (p < occ_t)
        cost = np.floor((p - free_t) / (occ_t - free_t) * np.float32(100.0) + np.float32(0.5))
        occupied |= between & (cost >= 100)
        unknown &= ~between
    if alpha is not None:
        transparent = alpha < 255
        occupied &= ~transparent
        unknown |= transparent
    return occupied, unknown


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
    grey, alpha = decode_image(data, source)
    occupied, unk = classify(grey, alpha, thresholds)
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
