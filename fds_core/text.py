"""How the commands speak: progress messages, numbers in their Markdown tables, and strict JSON.

``fds bench``, ``fds reproduce``, ``fds simulate`` and the visualiser's bench take a :data:`Progress`
(a callable given each message, or ``None`` for silence) and write table cells with :func:`fmt`.  Every
JSON the project writes goes through :func:`dumps`: a NaN or an infinity is an error naming the field
(:class:`NotFinite`), never a bare ``NaN``, which JSON parsers refuse.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from typing import Any

#: Where progress messages go: ``fds`` prints them to stderr; ``None`` keeps quiet.
Progress = Callable[[str], None] | None


def say(progress: Progress, message: str) -> None:
    """Tell ``progress`` the ``message``, if anyone listens."""
    if progress is not None:
        progress(message)


def fmt(x: float | None, spec: str = ".2f", missing: str = "–") -> str:
    """A table cell: ``x`` formatted by ``spec``, or ``missing`` where there is no number (None, NaN, inf)."""
    return missing if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


class NotFinite(ValueError):
    """A figure to be written as JSON is NaN or infinite; ``str()`` names it."""


def _first_not_finite(obj: Any, where: str) -> str | None:
    if isinstance(obj, float) and not math.isfinite(obj):
        return f"{where} is {obj}"
    if isinstance(obj, dict):
        for k, v in obj.items():
            found = _first_not_finite(v, f"{where}.{k}" if where else str(k))
            if found:
                return found
    elif isinstance(obj, list | tuple):
        for i, v in enumerate(obj):
            found = _first_not_finite(v, f"{where}[{i}]")
            if found:
                return found
    return None


def dumps(obj: Any, **kw: Any) -> str:
    """``json.dumps`` strictly (no NaN, no infinity); :class:`NotFinite` naming the first such field."""
    try:
        return json.dumps(obj, allow_nan=False, **kw)
    except ValueError:
        found = _first_not_finite(obj, "")
        if found is None:
            raise
        raise NotFinite(f"{found}: not a finite number, so not written as JSON") from None


class MissingPart(Exception):
    """An optional part of the project is not installed; ``str()`` names the command that installs it, for an
    installed package and for a checkout (the CLI prints it on one line and exits 2)."""

    def __init__(self, what: str, module: str, extra: str) -> None:
        super().__init__(
            f"{what} needs {module}, which is not installed: pip install {module}"
            f" (in a checkout: pip install '.[{extra}]')"
        )
        self.module = module
