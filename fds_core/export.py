"""A plan as a file: CSV (``i,x,y``, one row per node) or JSON (the figures of ``fds plan --json``).

Used by ``fds plan S --out path.csv|path.json`` and by the visualiser's *Save path* buttons, so both
write the same formats.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .text import dumps

FORMATS = (".csv", ".json")


def path_csv(path: np.ndarray) -> str:
    """``i,x,y`` then one row per node, start first (``repr``-exact floats, so the file reads back exactly)."""
    p = np.asarray(path, dtype=np.float64)
    return "i,x,y\n" + "".join(f"{i},{float(x)!r},{float(y)!r}\n" for i, (x, y) in enumerate(p))


def path_json(summary: dict[str, Any]) -> str:
    """The plan's figures and its nodes (``nodes``: ``{"i", "x", "y"}`` per node, beside ``path``)."""
    out = dict(summary)
    out["nodes"] = [{"i": i, "x": float(x), "y": float(y)} for i, (x, y) in enumerate(summary["path"])]
    return dumps(out, indent=1)


def check_out(file: str | Path) -> Path:
    """The output file, if its name says a known format; ValueError naming ``--out`` otherwise."""
    p = Path(file)
    if p.suffix.lower() not in FORMATS:
        raise ValueError(f"--out: {p.name!r} must end in .csv or .json")
    if p.is_dir():
        raise ValueError(f"--out: {str(p)!r} is a folder, not a file")
    return p


def write_path(file: str | Path, summary: dict[str, Any]) -> Path:
    """Write the plan ``summary`` (with ``path``) as CSV or JSON, by the file's suffix."""
    p = check_out(file)
    text = path_csv(np.array(summary["path"])) if p.suffix.lower() == ".csv" else path_json(summary)
    try:
        p.write_text(text, encoding="utf-8")
    except OSError as e:
        raise ValueError(f"--out: cannot write {str(p)!r} ({e.strerror})") from None
    return p
