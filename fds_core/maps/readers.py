"""Map files to occupancy grids: ROS map_server YAML, MovingAI ``.map``, and a bare PGM/PNG image.

Every reader raises :class:`~fds_core.maps.grid.MapError` (a ScenarioError) with one line naming the
file and the field.  Files are read only if they are regular files under a size cap.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ._files import MAX_IMAGE_BYTES, MAX_MOVINGAI_BYTES, MAX_YAML_BYTES, read_bounded
from .grid import MAX_CELLS_PER_SIDE, MapError, OccupancyGrid, _too_large
from .images import DEFAULT_THRESHOLDS, Thresholds, Unknown, encode_pgm, grid_from_image, trinary_values

#: MovingAI's terrain letters: passable ('.', 'G', and 'S' swamp) and not ('@', 'O' out of bounds,
#: 'T' trees, 'W' water, which cannot be entered from ordinary terrain).
MOVINGAI_FREE = frozenset(".GS")
MOVINGAI_BLOCKED = frozenset("@OTW")

MODES = ("trinary", "scale", "raw")


@dataclass(frozen=True)
class RosMapMeta:
    """A map.yaml's fields: ``image`` as written (resolved against the YAML's folder by the reader)."""

    image: str
    resolution: float
    origin: tuple[float, float]
    thresholds: Thresholds


def parse_ros_yaml(text: str | bytes, source: str = "map.yaml") -> RosMapMeta:
    """The fields of a ROS map_server map.yaml, checked (``image``, ``resolution``, ``origin``,
    ``occupied_thresh``, ``free_thresh`` required; ``negate`` 0 and ``mode`` trinary by default)."""
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError:
            raise MapError(f"{source}: not UTF-8 text") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise MapError(f"{source}: not valid YAML{where}") from None
    if not isinstance(doc, dict):
        raise MapError(f"{source}: a map.yaml is a mapping of fields, not {type(doc).__name__}")
    image = doc.get("image")
    if not isinstance(image, str) or not image.strip():
        raise MapError(f"{source}: image: " + ("missing" if image is None else "must be a file name"))
    resolution = _number(doc, "resolution", source)
    if resolution <= 0:
        raise MapError(f"{source}: resolution must be > 0, not {resolution:g}")
    origin = _origin(doc, source)
    occ = _number(doc, "occupied_thresh", source)
    free = _number(doc, "free_thresh", source)
    for name, v in (("occupied_thresh", occ), ("free_thresh", free)):
        if not 0.0 <= v <= 1.0:
            raise MapError(f"{source}: {name} must be between 0 and 1, not {v:g}")
    if not free < occ:
        raise MapError(f"{source}: free_thresh ({free:g}) must be below occupied_thresh ({occ:g})")
    negate = doc.get("negate", 0)
    if negate not in (0, 1) or isinstance(negate, float):
        raise MapError(f"{source}: negate must be 0 or 1, not {negate!r}")
    mode = doc.get("mode", "trinary")
    if mode not in MODES:
        raise MapError(f"{source}: mode must be one of {', '.join(MODES)}, not {mode!r}")
    return RosMapMeta(image, resolution, origin, Thresholds(occ, free, bool(negate), mode))


def _number(doc: dict[str, Any], key: str, source: str) -> float:
    v = doc.get(key)
    if v is None:
        raise MapError(f"{source}: {key}: missing")
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise MapError(f"{source}: {key} must be a number, not {v!r}")
    return float(v)


def _origin(doc: dict[str, Any], source: str) -> tuple[float, float]:
    o = doc.get("origin")
    if o is None:
        raise MapError(f"{source}: origin: missing")
    ok = isinstance(o, list) and len(o) in (2, 3)
    ok = ok and all(not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v) for v in o)
    if not ok:
        raise MapError(f"{source}: origin must be [x, y, yaw], not {o!r}")
    if len(o) == 3 and o[2] != 0:
        raise MapError(f"{source}: origin: a rotated map (yaw {o[2]:g}) is not supported; yaw must be 0")
    return (float(o[0]), float(o[1]))


def read_ros_map(path: str | os.PathLike[str], unknown: Unknown = "blocked") -> OccupancyGrid:
    """A ROS map_server map: its map.yaml, and the image it names (relative to the YAML's folder)."""
    p = Path(path)
    meta = parse_ros_yaml(read_bounded(p, MAX_YAML_BYTES, "map.yaml"), p.name)
    image_path = Path(meta.image) if os.path.isabs(meta.image) else p.parent / meta.image
    if not image_path.exists():
        raise MapError(f"{p.name}: image: no file {meta.image!r} beside the YAML")
    data = read_bounded(image_path, MAX_IMAGE_BYTES, "image")
    return grid_from_image(data, image_path.name, meta.resolution, meta.origin, meta.thresholds, unknown)


def read_image_map(
    path: str | os.PathLike[str],
    resolution: float = 1.0,
    origin: tuple[float, float] = (0.0, 0.0),
    thresholds: Thresholds = DEFAULT_THRESHOLDS,
    unknown: Unknown = "blocked",
) -> OccupancyGrid:
    """A PGM or PNG image read as a map.yaml with these fields would read it (by default the
    thresholds nav2's map_saver writes: occupied from 0.65, free up to 0.196)."""
    p = Path(path)
    return grid_from_image(read_bounded(p, MAX_IMAGE_BYTES, "image"), p.name, resolution, origin, thresholds, unknown)


def parse_movingai(text: str | bytes, source: str = "map") -> OccupancyGrid:
    """A MovingAI benchmark map (``type octile``, ``height``, ``width``, ``map``, then the rows)."""
    if isinstance(text, bytes):
        try:
            text = text.decode("ascii")
        except UnicodeDecodeError:
            raise MapError(f"{source}: not a MovingAI map (not ASCII text)") from None
    lines = text.split("\n")
    header: dict[str, str] = {}
    i = 0
    while i < len(lines) and lines[i].strip() != "map":
        words = lines[i].split()
        if not words:  # a blank line
            i += 1
            continue
        if len(words) != 2 or words[0] not in ("type", "height", "width") or words[0] in header:
            raise MapError(
                f"{source}: line {i + 1}: expected 'type', 'height', 'width' or 'map', not {_show(lines[i])}"
            )
        header[words[0]] = words[1]
        i += 1
    for key in ("type", "height", "width"):
        if key not in header:
            raise MapError(f"{source}: header: '{key}' missing" + (" (file truncated?)" if i == len(lines) else ""))
    if i == len(lines):
        raise MapError(f"{source}: header: 'map' missing (file truncated?)")
    if header["type"] != "octile":
        raise MapError(f"{source}: type must be octile, not {_show(header['type'])}")
    h, w = (_size(header[k], k, source) for k in ("height", "width"))
    if h > MAX_CELLS_PER_SIDE or w > MAX_CELLS_PER_SIDE:
        raise MapError(_too_large(source, w, h))
    rows = [line.rstrip("\r") for line in lines[i + 1 :]]
    while rows and not rows[-1].strip():
        rows.pop()
    if len(rows) != h:
        what = "truncated" if len(rows) < h else "too long"
        raise MapError(f"{source}: map: {len(rows)} rows, height says {h} (file {what})")
    return OccupancyGrid(_cells(rows, w, source), 1.0, (0.0, 0.0), source, "cells")


def _size(word: str, key: str, source: str) -> int:
    if not word.isdigit() or int(word) < 1:
        raise MapError(f"{source}: {key} must be a whole number ≥ 1, not {_show(word)}")
    return int(word)


def _cells(rows: list[str], w: int, source: str) -> np.ndarray:
    for r, row in enumerate(rows):
        if len(row) != w:
            raise MapError(f"{source}: map row {r}: {len(row)} cells, width says {w}")
    a = np.frombuffer("".join(rows).encode("ascii"), dtype=np.uint8).reshape(len(rows), w)
    blocked = np.isin(a, np.frombuffer("".join(sorted(MOVINGAI_BLOCKED)).encode(), dtype=np.uint8))
    free = np.isin(a, np.frombuffer("".join(sorted(MOVINGAI_FREE)).encode(), dtype=np.uint8))
    bad = ~(blocked | free)
    if bad.any():
        r, c = (int(v[0]) for v in np.nonzero(bad))
        raise MapError(f"{source}: map row {r} column {c}: unknown terrain {_show(chr(a[r, c]))}")
    return blocked


def _show(s: str) -> str:
    s = s.strip()[:40]
    return repr("".join(ch if ch.isprintable() else "?" for ch in s))


def read_movingai(path: str | os.PathLike[str]) -> OccupancyGrid:
    """A MovingAI ``.map`` file."""
    p = Path(path)
    return parse_movingai(read_bounded(p, MAX_MOVINGAI_BYTES, ".map"), p.name)


def load_map(
    path: str | os.PathLike[str],
    unknown: Unknown = "blocked",
    resolution: float = 1.0,
    origin: tuple[float, float] = (0.0, 0.0),
) -> OccupancyGrid:
    """Any map file, by its extension: ``.yaml``/``.yml`` (ROS), ``.map`` (MovingAI), ``.pgm``/``.png``
    (an image, at ``resolution`` and ``origin``)."""
    ext = Path(path).suffix.lower()
    if ext in (".yaml", ".yml"):
        return read_ros_map(path, unknown)
    if ext == ".map":
        return read_movingai(path)
    if ext in (".pgm", ".png"):
        return read_image_map(path, resolution, origin, unknown=unknown)
    raise MapError(f"{Path(path).name}: not a map file (.yaml, .map, .pgm or .png)")


def write_ros_map(grid: OccupancyGrid, yaml_path: str | os.PathLike[str], values: np.ndarray | None = None) -> Path:
    """Write ``grid`` as map_saver does (trinary PGM: occupied 0, free 254, unknown 205, and its YAML);
    ``values`` (H, W uint8) replaces the image's pixels.  Returns the YAML's path."""
    yp = Path(yaml_path)
    pgm = yp.with_suffix(".pgm")
    pixels = trinary_values(grid) if values is None else values
    pgm.write_bytes(encode_pgm(pixels))
    ox, oy = grid.origin
    yp.write_text(
        f"image: {pgm.name}\nmode: trinary\nresolution: {grid.resolution!r}\n"
        f"origin: [{ox!r}, {oy!r}, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    return yp


def format_movingai(grid: OccupancyGrid) -> str:
    """The grid as a MovingAI map: '@' blocked, '.' free."""
    rows = ["".join("@" if b else "." for b in row) for row in grid.occupied]
    return f"type octile\nheight {grid.height}\nwidth {grid.width}\nmap\n" + "\n".join(rows) + "\n"


def write_movingai(grid: OccupancyGrid, path: str | os.PathLike[str]) -> Path:
    p = Path(path)
    p.write_text(format_movingai(grid))
    return p


# Installed, the map presets are fds_planner/static/maps beside fds_core/ (pyproject's package-dir); in a
# checkout they are static/maps (as scenario.PRESET_DIR finds the scenario presets).
_INSTALLED_MAPS = Path(__file__).resolve().parents[2] / "fds_planner" / "static" / "maps"
_CHECKOUT_MAPS = Path(__file__).resolve().parents[2] / "static" / "maps"
MAP_PRESET_DIR = _INSTALLED_MAPS if _INSTALLED_MAPS.is_dir() else _CHECKOUT_MAPS


def map_presets() -> dict[str, Path]:
    """The shipped map presets by name (file stem): their ``.yaml`` or ``.map`` file."""
    files = sorted(MAP_PRESET_DIR.glob("*.yaml")) + sorted(MAP_PRESET_DIR.glob("*.map"))
    return {p.stem: p for p in files}
