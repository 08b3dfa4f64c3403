"""Every planner the project offers, in one registry: ``fds plan --planner``, ``fds bench`` and the
browser's Compare menu all read it.

A planner is a function of one shape, :class:`Planner`: the states of one run on an energy field, from an
optional warm-start path, stopping when asked.  Each planner's own module provides one
(:func:`fds_core.search.iterate`, :func:`fds_core.reference.reference_iterate`,
:func:`fds_core.gradient.gradient_iterate`, :class:`fds_core.peers.OmplPlanner`), and the registry holds
it as it is.  A :class:`PlannerSpec` adds the name, the label and the colour the CLI, the bench and the
browser show, and plans a scenario into a :class:`~fds_core.result.PlanResult` (:meth:`PlannerSpec.plan`).

Adding a planner: write its module with a function of :class:`Planner`'s shape, and give it one
:class:`PlannerSpec` below; the CLI's choices, the bench's tables and the Compare menu follow.

OMPL's four are listed only when the ``peers`` extra is installed (:func:`available`); :func:`names`
lists them all, :func:`get` says how to install the extra when one of them is asked for without it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Protocol

from . import backend, peers
from .backend import Engine
from .energy import EnergyField
from .geometry import Array
from .gradient import gradient_iterate
from .reference import reference_iterate
from .result import PlanResult, PlanState, collect
from .scenario import Scenario
from .search import iterate

Cancel = Callable[[], bool]


class Planner(Protocol):
    """One run of a planner on ``field``, as the CLI, the bench and the visualiser's replanner run it.

    Yields the state of the initial path first, then one per iteration; the last state has ``done`` set
    and holds the path the run returns.  ``path`` is a warm start (its ends are the start and goal), which
    a planner may take (FDS, gradient descent) or not (the literal loop and OMPL's start afresh);
    ``None``: the planner's own initial path.  ``cancel`` is asked before every iteration: when it
    answers true the run ends with ``stop_reason == "cancelled"``.
    """

    def __call__(
        self, field: EnergyField, path: Array | None = None, cancel: Cancel | None = None
    ) -> Iterator[PlanState]: ...


@dataclass(frozen=True)
class PlannerSpec:
    name: str  # the CLI's --planner value
    label: str  # what the browser and the tables show
    color: tuple[int, int, int]  # the path's colour in the browser
    iterate: Planner
    ompl: bool = False  # needs the peers extra

    def plan(
        self,
        scenario: Scenario,
        cancel: Cancel | None = None,
        on_iteration: Callable[[PlanState], None] | None = None,
        engine: Engine | None = None,
        *,
        budget: float | None = None,
        seed: int | None = None,
    ) -> PlanResult:
        """Plan ``scenario``; ``elapsed_ms`` counts planning only.

        ``on_iteration`` sees every state (the energy planners'); ``budget`` (seconds) and ``seed`` apply
        to OMPL's planners only, whose result is OMPL's own (:class:`~fds_core.peers.PeerResult`).
        """
        if self.ompl:
            return peers.ompl_plan(
                scenario,
                self.name,
                budget=peers.DEFAULT_BUDGET_S if budget is None else budget,
                seed=peers.DEFAULT_SEED if seed is None else seed,
                cancel=cancel,
            )
        engine = backend.resolve(engine)  # a first plan loads the kernel here, before the clock starts
        t0 = time.perf_counter()
        f = EnergyField(scenario, engine=engine)
        return collect(f, self.iterate(f, None, cancel), t0, self.name, on_iteration)


_ENERGY: list[PlannerSpec] = [
    PlannerSpec("fds", "FDS", (255, 150, 40), iterate),  # the visualiser's own path colour
    # Cyan and magenta: apart from the robot's blue and its trail's light blue in Dynamic mode.
    PlannerSpec("reference", "reference (literal loop)", (0, 230, 230), reference_iterate),
    PlannerSpec("gradient", "gradient descent", (255, 60, 200), gradient_iterate),
]
#: Apart from FDS's orange, the obstacles' red, the markers and the surface's colour map.
_OMPL_COLORS = {
    "rrtconnect": (150, 90, 255),
    "rrtstar": (255, 255, 255),
    "bitstar": (25, 25, 25),
    "prmstar": (140, 70, 20),
}
_OMPL: list[PlannerSpec] = [
    PlannerSpec(name, f"OMPL {label}", _OMPL_COLORS[name], peers.OmplPlanner(name), ompl=True)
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
