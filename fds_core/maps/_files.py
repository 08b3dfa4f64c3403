"""Reading a map's files: regular files only, never more than a cap (+ 1 byte, to tell it was over)."""

from __future__ import annotations

import os
import stat
from pathlib import Path

from .grid import MapError

#: A map.yaml is a few lines; this is generous.
MAX_YAML_BYTES = 64_000
#: A 2048 × 2048 16-bit PGM is 8.4 MB; a PNG or a .map of that size is smaller.
MAX_IMAGE_BYTES = 9_000_000
#: A 2048 × 2048 MovingAI map: its header and 2048 lines of 2048 cells plus CR LF.
MAX_MOVINGAI_BYTES = 4_300_000


def read_bounded(path: str | os.PathLike[str], cap: int, what: str = "map") -> bytes:
    """The bytes of ``path``, a regular file of at most ``cap`` bytes, or a MapError naming it."""
    p = Path(path)
    name = p.name or str(p)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise MapError(f"{name}: no such {what} file") from None
    except OSError as e:
        raise MapError(f"{name}: cannot read ({e.strerror})") from None
    if not stat.S_ISREG(st.st_mode):
        kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file"
        raise MapError(f"{name}: {kind}, not a {what} file")
    if st.st_size > cap:
        raise MapError(f"{name}: file is larger than {_kb(cap)}")
    try:
        # O_NONBLOCK: were the path swapped for a FIFO after the check, opening it does not hang.
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as e:
        raise MapError(f"{name}: cannot read ({e.strerror})") from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise MapError(f"{name}: not a regular file, not a {what} file")
        chunks: list[bytes] = []
        left = cap + 1
        while left > 0:
            chunk = os.read(fd, min(left, 1 << 20))
            if not chunk:
                break
            chunks.append(chunk)
            left -= len(chunk)
    except OSError as e:
        raise MapError(f"{name}: cannot read ({e.strerror})") from None
    finally:
        os.close(fd)
    data = b"".join(chunks)
    if len(data) > cap:
        raise MapError(f"{name}: file is larger than {_kb(cap)}")
    if not data:
        raise MapError(f"{name}: empty file")
    return data


def _kb(n: int) -> str:
    return f"{n // 1_000_000} MB" if n >= 1_000_000 else f"{n // 1000} kB"
