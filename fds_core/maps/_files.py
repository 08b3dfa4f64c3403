"""Reading a map's files: :func:`fds_core.inputs.read_bounded` (regular files only, never more than a cap + 1
byte), its errors as :class:`MapError`, and the caps of each kind of map file."""

from __future__ import annotations

import os
from pathlib import Path

from ..inputs import InputError
from ..inputs import read_bounded as _read_bounded
from .grid import MapError

#: A map.yaml is a few lines; this is generous.
MAX_YAML_BYTES = 64_000
#: A 2048 × 2048 16-bit PGM is 8.4 MB; a PNG or a .map of that size is smaller.
MAX_IMAGE_BYTES = 9_000_000
#: A 2048 × 2048 MovingAI map: its header and 2048 lines of 2048 cells plus CR LF.
MAX_MOVINGAI_BYTES = 4_300_000


def read_bounded(path: str | os.PathLike[str], cap: int, what: str = "map") -> bytes:
    """The bytes of ``path``, a non-empty regular file of at most ``cap`` bytes, or a MapError naming it."""
    p = Path(path)
    name = p.name or str(p)
    if not os.path.lexists(p):
        raise MapError(f"{name}: no such {what} file")
    try:
        data = _read_bounded(p, cap, name=name)
    except InputError as e:
        raise MapError(str(e)) from None
    if not data:
        raise MapError(f"{name}: empty file")
    return data
