"""Every planner the project offers, in one registry: ``fds plan --planner``, ``fds bench`` and the
browser's Compare menu all read it.

Each :class:`PlannerSpec` plans a scenario into a :class:`~fds_core.search.PlanResult` (``plan``), and
yields its states for the visualiser's background replanner (``iterate``: per iteration for the
energy-based planners, one final state for OMPL's).  OMPL's four are listed only when the ``peers``
extra is installed (:func:`available`); :func:`names` lists them all, :func:`get` says how to install the
extra when one of them is asked for without it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from . import peers
from .energy import EnergyField
from .geometry import Array
from .gradient import gradient_iterate
from .reference import reference_iterate
from .scenario import Scenario
from .search import PlanResult, PlanState, collect, iterate

Cancel = Callable[[], bool]
#: As the replanner runs a planner: states from a field, a cancel flag and an optional warm-start path.
Iterate = Callable[[EnergyField, Cancel, "Array | None"], Iterator[PlanState]]


@dataclass(frozen=True)
class PlannerSpec:
    name: str  # the CLI's --planner value
    label: str  # what the browser and the tables show
    color: tuple[int, int, int]  # the path's colour in the browser
    iterate: Iterate
    ompl: bool = False  # needs the peers extra

    def plan(
        self,
        scenario: Scenario,
        cancel: Cancel | None = None,
        budget: float | None = None,
        seed: int | None = None,
    ) -> PlanResult:
        """Plan ``scenario``; ``budget`` (seconds) and ``seed`` apply to OMPL's planners only."""
        if self.ompl:
            return peers.ompl_plan(
                scenario,
                self.name,
                budget=peers.DEFAULT_BUDGET_S if budget is None else budget,
                seed=peers.DEFAULT_SEED if seed is None else seed,
                cancel=cancel,
            )
        t0 = time.perf_counter()
        f = EnergyField(scenario)
        return collect(f, self.iterate(f, cancel or _never, None), t0, self.name)


def _never() -> bool:
    return False


def _fds(f: EnergyField, cancel: Cancel, path: Array | None) -> Iterator[PlanState]:
    return iterate(f, path=path, cancel=cancel)


def _reference(f: EnergyField, cancel: Cancel, path: Array | None) -> Iterator[PlanState]:
    return reference_iterate(f, cancel)  # the literal loop always starts from the straight line, as the paper's


def _gradient(f: EnergyField, cancel: Cancel, path: Array | None) -> Iterator[PlanState]:
    return gradient_iterate(f, path=path, cancel=cancel)


def _ompl_iterate(name: str) -> Iterate:
    def run(f: EnergyField, cancel: Cancel, path: Array | None) -> Iterator[PlanState]:
        r = peers.ompl_plan(f.scenario, name, cancel=cancel)
        yield PlanState(0, r.path, r.history[-1], done=True, stop_reason=r.stop_reason, clearance=r.min_clearance)

    return run


_ENERGY: list[PlannerSpec] = [
    PlannerSpec("fds", "FDS", (255, 150, 40), _fds),  # the visualiser's own path colour
    # Cyan and magenta: apart from the robot's blue and its trail's light blue in Dynamic mode.
    PlannerSpec("reference", "reference (literal loop)", (0, 230, 230), _reference),
    PlannerSpec("gradient", "gradient descent", (255, 60, 200), _gradient),
]
#: Apart from FDS's orange, the obstacles' red, the markers and the surface's colour map.
_OMPL_COLORS = {
    "rrtconnect": (150, 90, 255),
    "rrtstar": (255, 255, 255),
    "bitstar": (25, 25, 25),
    "prmstar": (140, 70, 20),
}
_OMPL: list[PlannerSpec] = [
    PlannerSpec(name, f"OMPL {label}", _OMPL_COLORS[name], _ompl_iterate(name), ompl=True)
    for name, label in peers.OMPL_PLANNERS.items()
]
REGISTRY: dict[str, PlannerSpec] = {p.name: p for p in [*_ENERGY, *_OMPL]}


def names() -> list[str]:
    """Every planner's name, OMPL's included whether or not the extra is installed."""
    return list(REGISTRY)


def available() -> list[PlannerSpec]:
    """The planners this installation can run."""
    return [p for p in REGISTRY.values() if not p.ompl or peers.available()]


def get(name: str) -> PlannerSpec:
    """The planner called ``name``; ValueError naming the field if unknown, PeersUnavailable without OMPL."""
    spec = REGISTRY.get(name)
    if spec is None:
        raise ValueError(f"planner: unknown planner {name!r} (choose from {', '.join(REGISTRY)})")
    if spec.ompl and not peers.available():
        raise peers.PeersUnavailable(f"planner {name}: {peers.INSTALL_HINT}")
    return spec
