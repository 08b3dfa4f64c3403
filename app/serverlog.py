"""The server's log, bounded whatever a client sends.

Every event has a *kind* (a refused Host, a bad frame, a bad GUI value...): a short fixed word, never a
value a client chose, so 40,000 different ``Host`` headers are one kind.  Of each kind, one line is written
at most every ``quiet`` seconds; the rest are counted and their number is added to the next line of that
kind, or written as a summary by :meth:`ServerLog.flush` (which the server calls every second or so).  On top
of that, at most ``per_minute`` lines a minute in all; what is held back is counted the same way.  Every
line is one line: control characters in it are escaped.
"""

from __future__ import annotations

import sys
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

from fds_core.inputs import one_line


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


@dataclass
class _Kind:
    last: float = -1e18  # when a line of this kind was last written
    held: int = 0  # events of this kind since, not written
    since: float = 0.0  # when the first of those happened


class ServerLog:
    """One line per kind per ``quiet`` seconds and ``per_minute`` lines a minute at most; the rest counted.

    ``quiet = 0`` writes every event (the tests' setting).  :attr:`counts` holds every event by kind.
    """

    def __init__(
        self,
        write: Callable[[str], None] | None = None,
        quiet: float = 10.0,
        per_minute: int = 60,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._write = write or _stderr
        self.quiet = quiet
        self.per_minute = per_minute
        self._clock = clock
        self._kinds: dict[str, _Kind] = {}
        self._minute: list[float] = []  # when the lines of the last minute were written
        self._lock = threading.Lock()
        self.counts: Counter[str] = Counter()
        self.lines = 0

    def note(self, kind: str, line: str) -> bool:
        """An event of ``kind``, described by ``line``; True if the line was written."""
        now = self._clock()
        with self._lock:
            self.counts[kind] += 1
            k = self._kinds.setdefault(kind, _Kind())
            if self.quiet > 0 and (now - k.last < self.quiet or not self._budget(now)):
                if k.held == 0:
                    k.since = now
                k.held += 1
                return False
            held, k.held, k.last = k.held, 0, now
            self._minute.append(now)
            self.lines += 1
        more = f" ({held} more like it not logged)" if held else ""
        self._write(one_line(line) + more)
        return True

    def flush(self) -> int:
        """Write a summary for every kind with events held back for ``quiet`` seconds; how many lines."""
        now = self._clock()
        out = []
        with self._lock:
            for kind, k in self._kinds.items():
                if k.held and now - k.last >= self.quiet and self._budget(now):
                    out.append(f"fds: {k.held} more {kind} in the last {now - k.since:.0f} s, not logged one by one")
                    k.held, k.last = 0, now
                    self._minute.append(now)
                    self.lines += 1
        for line in out:
            self._write(line)
        return len(out)

    def _budget(self, now: float) -> bool:
        """Is a line allowed now under ``per_minute``?  (Called with the lock held.)"""
        self._minute = [t for t in self._minute if now - t < 60.0]
        return len(self._minute) < self.per_minute
