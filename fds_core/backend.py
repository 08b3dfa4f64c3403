"""numpy or the compiled kernel for a one-off plan, by what each would cost (:func:`choose`, :func:`plan_once`).

Which engine a field and a process use, and loading the kernel, is :mod:`fds_core.engines`' (its names are
answered here too).  A one-off ``fds plan paper-static`` plans in ~40 ms with numpy, so for it the kernel
costs ten times what it saves: the ``fds plan`` command chooses by the size of the problem (:func:`choose`).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Any

from .energy import EnergyField
from .engines import Engine, default, installed, load, loaded, name, policy, resolve, use_numpy
from .kernel.setup import cache_present
from .scenario import Scenario

#: The engine's names (:mod:`fds_core.engines`) are answered here as well as this module's own.
__all__ = ["Engine", "cache_present", "default", "installed", "load", "loaded", "name", "policy", "resolve"]
__all__ += ["Choice", "choose", "numpy_ms_per_iteration", "plan_once", "process_ms", "use_numpy"]

_T_IMPORT = time.perf_counter()

#: What loading the kernel from numba's cache costs a process, in seconds (import and load; measured on
#: this project's 2-core machine: 0.5–0.7 s), and what compiling it costs when there is no cache yet.
LOAD_SECONDS = 0.6
COMPILE_SECONDS = 12.0
#: The numpy planner's cost per iteration, in ms: a constant plus a term per (node, segment sample,
#: obstacle neuron) — fitted on the same machine (0.45–25 ms per iteration over 20–400 nodes, 1–150
#: neurons; within 20 %).
NUMPY_MS_PER_ITERATION = 0.40
NUMPY_MS_PER_NEURON_SAMPLE = 0.00038
#: A plan whose first this-many iterations would cost numpy more than loading the kernel goes to the
#: kernel at once (few plans converge sooner).
MIN_ITERATIONS = 30


def numpy_ms_per_iteration(scenario: Scenario) -> float:
    """The numpy planner's estimated cost of one iteration on ``scenario`` (see the constants above)."""
    field = EnergyField(scenario, engine="numpy")
    neurons = 0
    for ob in scenario.obstacles:
        neurons += len(ob.polygon() or [ob])  # a neuron per edge; a circle is one
    neurons += 4 * len(scenario.map_boxes()[0])  # a map's rectangles
    n = scenario.planner.nodes
    return NUMPY_MS_PER_ITERATION + NUMPY_MS_PER_NEURON_SAMPLE * n * field.samples * max(neurons, 1)


@dataclass
class Choice:
    """What :func:`choose` decided: the engine, and for numpy the iterations it may take before the
    kernel would have been cheaper (``None``: no limit)."""

    backend: str
    budget: int | None = None
    reason: str = ""


def choose(scenario: Scenario) -> Choice:
    """numpy or the kernel for one plan of ``scenario`` in this process, by what each would cost.

    The kernel when it is loaded already; numpy when numba is missing or forced.  Otherwise the kernel
    costs its load (``LOAD_SECONDS``, or ``COMPILE_SECONDS`` without a cache) and numpy its iterations
    (:func:`numpy_ms_per_iteration`): if ``MIN_ITERATIONS`` of them cost more than the load, the kernel;
    else numpy, for as many iterations as the load would cost — a plan still running then is worth the
    kernel, and starts again on it (the same decisions, so the same result).  At worst that spends one
    load's worth of time twice; a small plan never pays for numba at all.
    """
    if loaded():
        return Choice("numba", reason="loaded")
    if policy() == "numpy" or not installed():
        return Choice("numpy", reason="numba not installed" if policy() != "numpy" else "FDS_KERNEL=numpy")
    if policy() == "numba":
        return Choice("numba", reason="FDS_KERNEL=numba")
    if scenario.map is not None:  # a map's many rectangles, and often its global stage, cost numpy seconds
        return Choice("numba", reason="a map")
    load_s = LOAD_SECONDS if cache_present() else COMPILE_SECONDS
    per_ms = numpy_ms_per_iteration(scenario)
    if per_ms * MIN_ITERATIONS > load_s * 1000.0:
        return Choice("numba", reason=f"{per_ms:.2f} ms per numpy iteration")
    return Choice("numpy", budget=max(int(load_s * 1000.0 / per_ms), MIN_ITERATIONS), reason="small problem")


def process_ms() -> float:
    """Milliseconds since this process started (Linux: from /proc; elsewhere since fds_core was imported)."""
    try:
        with open("/proc/self/stat", encoding="ascii") as f:
            after = f.read().rsplit(")", 1)[1].split()
        start = int(after[19]) / os.sysconf("SC_CLK_TCK")  # field 22: start time, clock ticks since boot
        now = time.clock_gettime(time.CLOCK_BOOTTIME)
        if now >= start:
            return (now - start) * 1000.0
    except (OSError, ValueError, IndexError, AttributeError):  # pragma: no cover - not Linux
        pass
    return (time.perf_counter() - _T_IMPORT) * 1000.0


def plan_once(scenario: Scenario, run: Any) -> tuple[Any, str, float]:
    """Plan ``scenario`` once with the engine :func:`choose` picks: ``run(scenario, cancel, on_iteration,
    engine)`` returns the result.  Returns the result, its engine and ``load_ms`` (from the process's start
    to the start of the plan returned: start-up, kernel loading, and a numpy start abandoned for the kernel).
    """
    choice = choose(scenario)
    if choice.backend == "numpy" and choice.budget is not None:
        count = [0]

        def seen(_st: Any) -> None:
            count[0] += 1

        budget = choice.budget
        load_ms = process_ms()
        result = run(scenario, lambda: count[0] >= budget, seen, "numpy")  # the default stays undecided
        if result.stop_reason != "cancelled":
            return result, "numpy", load_ms
        # a bigger plan than it looked: the kernel pays now
    elif choice.backend == "numpy":
        use_numpy()
    engine = default()
    load_ms = process_ms()
    return run(scenario, None, None, engine), engine, load_ms
