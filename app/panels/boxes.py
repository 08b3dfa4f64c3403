"""Honest number boxes: every slider's box shows the value in force.

viser's slider sends what is typed in its box as it is typed, unclamped, and its box takes typing even while
the slider is disabled.  Each slider's events go through :meth:`Boxes.take` first:

* a value outside the slider's range is refused, with a message naming the range; once the typing stops
  (:data:`REVERT_S` without another value) the box goes back to the value in force.  Refused, not clamped:
  a value being typed passes through its prefixes ("0" on the way to "0.05"), and none of them may plan;
* a value that arrives at the end of the range just after one beyond it (the browser clamps a box it
  leaves) is applied, and the message says it was clamped;
* a value typed into a disabled control is refused at once, with the reason it is disabled.

The range a box allows is its slider's: the sliders cover what the planner accepts on the map (and widen
to show a value in force beyond it, a loaded file's).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

import viser

from ._common import fit, set_value

#: A refused value is put back this long after the last value typed into its box.
REVERT_S = 0.8
#: A value at the range's end this soon after one beyond it is the browser's clamp of that one.
CLAMP_S = 3.0


def number(v: float) -> str:
    """A value as a message shows it (no float noise, integers without a point)."""
    return f"{v:.6g}"


class Boxes:
    """One tab's number boxes: refusals, their messages, and the reverts they owe."""

    def __init__(self, show_error: Callable[[str], None]) -> None:
        self._show_error = show_error
        self._lock = threading.Lock()
        self._timers: dict[str, threading.Timer] = {}
        self._refused: dict[str, tuple[float, float]] = {}  # by handle: the value refused, when

    def take(
        self,
        handle: viser.GuiSliderHandle[float],
        in_force: Callable[[], float],
        apply: Callable[[float], object],
        field: str,
        disabled_why: str = "",
    ) -> None:
        """Apply the value a person set in ``handle`` if it may be; else show why not and put the box back to
        ``in_force()``.  ``field``: the scenario's field it sets (named in messages, after the label);
        ``disabled_why``: why a disabled control is."""
        v = float(handle.value)
        uid = _uid(handle)
        label = f"{handle.label} ({field})"
        if handle.disabled:
            self._show_error(f"{label} is not used now ({disabled_why or 'disabled'}): kept at {number(in_force())}")
            self._revert(handle, in_force)
            return
        lo, hi = float(handle.min), float(handle.max)
        with self._lock:
            timer = self._timers.pop(uid, None)
            refused = self._refused.pop(uid, None)
        if timer is not None:
            timer.cancel()
        if not (math.isfinite(v) and lo <= v <= hi):
            with self._lock:
                self._refused[uid] = (v, time.monotonic())
            self._show_error(
                f"{label} = {number(v)} is outside the allowed {number(lo)} … {number(hi)}: not applied,"
                f" kept at {number(in_force())}"
            )
            self._revert_later(handle, in_force)
            return
        apply(v)
        if refused is not None and time.monotonic() - refused[1] < CLAMP_S:
            was = refused[0]
            if (was > hi and v == hi) or (was < lo and v == lo):
                self._show_error(
                    f"{label} = {number(was)} clamped to {number(v)} (allowed {number(lo)} … {number(hi)})"
                )

    def _revert_later(self, handle: viser.GuiSliderHandle[float], in_force: Callable[[], float]) -> None:
        timer = threading.Timer(REVERT_S, self._revert, (handle, in_force))
        timer.daemon = True
        with self._lock:
            self._timers[_uid(handle)] = timer
        timer.start()

    def _revert(self, handle: viser.GuiSliderHandle[float], in_force: Callable[[], float]) -> None:
        with self._lock:
            self._timers.pop(_uid(handle), None)
        set_value(handle, fit(in_force(), handle.min, handle.max))

    def close(self) -> None:
        with self._lock:
            timers = list(self._timers.values())
            self._timers.clear()
        for t in timers:
            t.cancel()


def _uid(handle: viser.GuiSliderHandle[float]) -> str:
    return str(handle._impl.uuid)
