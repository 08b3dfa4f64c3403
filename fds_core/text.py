"""How the long-running commands speak: progress messages, and numbers in their Markdown tables.

``fds bench``, ``fds reproduce``, ``fds simulate`` and the visualiser's bench take a :data:`Progress`
(a callable given each message, or ``None`` for silence) and write table cells with :func:`fmt`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

#: Where progress messages go: ``fds`` prints them to stderr; ``None`` keeps quiet.
Progress = Callable[[str], None] | None


def say(progress: Progress, message: str) -> None:
    """Tell ``progress`` the ``message``, if anyone listens."""
    if progress is not None:
        progress(message)


def fmt(x: float | None, spec: str = ".2f", missing: str = "–") -> str:
    """A table cell: ``x`` formatted by ``spec``, or ``missing`` where there is no number (None, NaN, inf)."""
    return missing if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)
