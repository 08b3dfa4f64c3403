"""What every panel shares: the edit callable's type, and telling a person's events from the server's."""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import Protocol, TypeVar

import viser

from fds_core.scenario import Scenario

T = TypeVar("T")

#: A change to the scenario: old -> new, validated (raises ScenarioError or ValueError on a bad value).
Edit = Callable[[Scenario], Scenario]
#: The session's ``edit(change, key)``: ``key`` names the control, so a drag undoes as one step.
EditFn = Callable[[Edit, Hashable], bool]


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
