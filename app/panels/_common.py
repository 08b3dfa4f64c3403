"""What every panel shares: the edit callable's type, telling a person's events from the server's, and the
protocol of a panel added through :data:`app.panels.EXTRA`."""

from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, TypeVar

import viser

from fds_core.scenario import Scenario

if TYPE_CHECKING:
    from ..replanner import Snapshot

T = TypeVar("T")

#: A change to the scenario: old -> new, validated (raises ScenarioError or ValueError on a bad value).
Edit = Callable[[Scenario], Scenario]
#: The session's ``edit(change, key)``: ``key`` names the control, so a drag undoes as one step.
EditFn = Callable[[Edit, Hashable], bool]


@dataclass(frozen=True)
class PanelContext:
    """What the session hands a panel of :data:`app.panels.EXTRA` when it builds it."""

    gui: viser.GuiApi  #: build the panel's folder and widgets here
    edit: EditFn  #: change the scenario: ``edit(lambda sc: new_scenario, key)``; undo, validation, re-planning follow
    show_error: Callable[[str], None]  #: a one-line message under the Scenario folder


class ExtraPanel(Protocol):
    """A panel of :data:`app.panels.EXTRA`: built with a :class:`PanelContext`, shown every scenario and plan."""

    def show_scenario(self, sc: Scenario) -> None:
        """The scenario changed (an edit, undo, a preset, an upload)."""

    def show_plan(self, snap: Snapshot) -> None:
        """A plan streamed in: every published iteration, then the converged one (``snap.done``)."""


class _Event(Protocol):
    @property
    def client(self) -> object: ...


def is_user(event: _Event) -> bool:
    """True for an event a person caused in the browser; False for one the server caused (a value the
    session set itself comes back as an event with no client)."""
    return event.client is not None


def fit(v: float, lo: float, hi: float) -> float:
    return float(min(max(v, lo), hi))


def escape(text: str) -> str:
    """Text shown verbatim in markdown."""
    return "".join("\\" + ch if ch in "\\`*_{}[]<>#|" else ch for ch in text)


def set_value(handle: viser.GuiInputHandle[T], value: T) -> None:
    """``handle.value = value`` (a value set here comes back as an event with no client)."""
    # viser's value setter does not follow its getter directly, which mypy reads as a read-only property.
    handle.value = value  # type: ignore[misc]
