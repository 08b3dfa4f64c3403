"""What every input passes before it is used: files read with a bound, numbers that are numbers, one-line text.

* :func:`read_bounded` reads at most ``cap + 1`` bytes of a regular file, whatever its reported size: a
  device (``/dev/zero``, ``/dev/urandom``), a FIFO or a socket is refused by its type before it is opened for
  reading, so nothing grows without bound or blocks for ever.
* :data:`Float`, :data:`Int` and :data:`Bool` are the scenario's number and yes/no types: ``"nodes": "40"``
  and ``"nodes": true`` are errors naming the field, not silently converted.
* :func:`one_line` escapes control characters (a newline, a terminal escape) so that text from a file or a
  client prints as one inert line.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BeforeValidator


class InputError(ValueError):
    """An input that cannot be read: ``str()`` is one line naming it."""


class ScenarioError(ValueError):
    """A scenario that cannot be used; ``str()`` is one line naming the field (also :mod:`fds_core.scenario`'s)."""


def one_line(text: str) -> str:
    """Control characters (a newline in a key, a terminal escape) shown escaped: the text stays one line."""
    return "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in text)


def _kind(mode: int) -> str:
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISDIR(mode):
        return "a folder"
    return "not a regular file"


def read_bounded(path: str | os.PathLike[str], cap: int, name: str | None = None) -> bytes:
    """The bytes of the regular file ``path``, at most ``cap`` of them.

    Raises :class:`InputError` (one line, naming ``name`` or the file's own name) for a file over ``cap``
    bytes (counted as read, not trusted from its size), for anything but a regular file (devices, FIFOs,
    sockets, folders), and for a file that cannot be opened or read.
    """
    p = Path(path)
    shown = one_line(name or p.name or str(p))
    try:
        mode = os.stat(p).st_mode  # follows links: a link to /dev/zero is a device
    except OSError as e:
        raise InputError(f"{shown}: cannot read ({e.strerror})") from None
    if not stat.S_ISREG(mode):
        raise InputError(f"{shown}: {_kind(mode)}, not a regular file")
    try:
        # O_NONBLOCK: should the path be swapped for a FIFO after the check, opening it does not wait.
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except OSError as e:
        raise InputError(f"{shown}: cannot read ({e.strerror})") from None
    with os.fdopen(fd, "rb") as f:
        if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
            raise InputError(f"{shown}: not a regular file")
        try:
            data = f.read(cap + 1)
        except OSError as e:
            raise InputError(f"{shown}: cannot read ({e.strerror})") from None
    if len(data) > cap:
        raise InputError(f"{shown}: file is larger than {size_text(cap)}")
    return data


def size_text(n: int) -> str:
    """A byte count as a user reads it: ``4 MB``, ``64 kB``."""
    return f"{n // 1_000_000} MB" if n >= 1_000_000 else f"{n // 1000} kB"


def _a_number(value: Any) -> Any:
    """Where a number is meant, text and booleans are errors, not converted."""
    if isinstance(value, (str, bytes)):
        raise ValueError(f"must be a number, not text ({one_line(repr(value)[:40])})")
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"must be a number, not {str(bool(value)).lower()}")
    return value


def _a_bool(value: Any) -> Any:
    """Where a yes/no is meant, only true and false."""
    if isinstance(value, np.bool_):
        return bool(value)
    if not isinstance(value, bool):
        raise ValueError(f"must be true or false, not {one_line(repr(value)[:40])}")
    return value


#: A number from a scenario: an int or a float, never text or a boolean (range checks are the field's).
Float = Annotated[float, BeforeValidator(_a_number)]
#: A whole number from a scenario: never text or a boolean (a float with no fraction is taken).
Int = Annotated[int, BeforeValidator(_a_number)]
#: true or false, never 0, 1 or "yes".
Bool = Annotated[bool, BeforeValidator(_a_bool)]
