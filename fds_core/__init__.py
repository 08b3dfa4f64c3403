"""fds_core: the four-direction search (FDS) path planner and its neural-network collision energy.

The library knows nothing of the visualiser.  Its data flow is one-way::

    Scenario -> EnergyField -> FDS search (yields per-iteration states) -> PlanResult
"""

from .energy import Energies, EnergyField
from .records import IterationRecord
from .reference import reference_plan
from .result import PlanResult, PlanState
from .scenario import PlannerSettings, Scenario, ScenarioError, load_scenario, parse_scenario_text, preset_names
from .search import iterate, plan, straight_path

__all__ = [
    "Energies",
    "EnergyField",
    "IterationRecord",
    "PlanResult",
    "PlanState",
    "PlannerSettings",
    "Scenario",
    "ScenarioError",
    "iterate",
    "load_scenario",
    "parse_scenario_text",
    "plan",
    "preset_names",
    "reference_plan",
    "straight_path",
]
