"""The session's GUI, one panel per folder, each built the way viser's own examples build GUIs: handles
made once in ``__init__``, typed with viser's handle classes, updated by assigning their properties.

A panel owns its widgets and shows what it is given (a scenario, a snapshot, a step); a person's input
goes out through the callables the session passes in (``edit``, ``load_preset``, ...).  Nothing a panel
shows flows back: the session builds a new Scenario from the event and submits it.
"""

from collections.abc import Callable

from ._common import ExtraPanel, PanelContext
from .compare import ComparePanel
from .dynamic import DynamicPanel
from .obstacles import ObstaclesPanel
from .planner import PlannerPanel
from .run import RunPanel, readout_table
from .scenario import ScenarioPanel
from .view import ViewPanel

#: Panels beyond the built-in ones, in the order they show (after Compare, before Help): each is called with
#: a :class:`PanelContext` once per tab and returns an :class:`ExtraPanel` (docs/extending.md: a new panel).
EXTRA: list[Callable[[PanelContext], ExtraPanel]] = []

__all__ = [
    "EXTRA",
    "ComparePanel",
    "DynamicPanel",
    "ExtraPanel",
    "ObstaclesPanel",
    "PanelContext",
    "PlannerPanel",
    "RunPanel",
    "ScenarioPanel",
    "ViewPanel",
    "readout_table",
]
