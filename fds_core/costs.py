"""What a scenario will cost before it is planned: one iteration's seconds, and the memory a plan holds.

The visualiser asks :func:`assess` for every new scenario (an upload, a preset, an edit): it refuses one
whose plan would hold more than :data:`SESSION_MEMORY_BYTES`, or whose single iteration would take more than
:data:`REFUSE_SECONDS` (a third of the visualiser's CPU time budget per plan: fewer than three iterations),
with a message saying so, and warns, while planning it, when an iteration would take more than
:data:`WARN_SECONDS`.

The time is numpy's fitted cost per (sample, neuron) (:func:`fds_core.backend.numpy_ms_per_iteration`'s),
each of the path's samples counted with the most neurons it can meet (:func:`reach`: every obstacle's
without a support or on numpy, the fullest bucket's with the kernel's spatial index), divided by
:data:`KERNEL_SPEEDUP` on the kernel.  Counting every obstacle at every sample refused a 2048² room map
(110,000 rectangles) at 71 s an iteration where the kernel takes about 1 ms; a sample there meets at most
20 neurons (docs/robustness.md's table: estimate against measured on six scenes).  A map's global stage, once
before the first iteration, is not counted.  Measured on this project's 2-core machine on issue 22's scene
(500 convex 64-vertex polygons, ``support: null``, 40 nodes): numpy 6.3 s per iteration (the fit says 2.9),
the kernel 0.93 s; on light scenes the kernel is 25–140 times faster, so the factor is the cautious end.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import budget
from .backend import NUMPY_MS_PER_ITERATION, NUMPY_MS_PER_NEURON_SAMPLE
from .energy import EnergyField
from .engines import Engine
from .kernel.layout import CHUNK, MODES, chunk_nodes
from .scenario import DEFAULT_TIME_BUDGET, Scenario

#: The kernel's speed-up over numpy's fitted cost that the estimate assumes (see the module's doc).
KERNEL_SPEEDUP = 3.0
#: An iteration estimated to take longer than this (seconds) is worth a warning.
WARN_SECONDS = 0.5
#: An iteration estimated to take longer than this is refused: a plan could not make three of them.
REFUSE_SECONDS = DEFAULT_TIME_BUDGET / 3
#: The memory one session's plan may hold (the kernel's scratch and batches, numpy's chunk, the records).
SESSION_MEMORY_BYTES = 256 * 2**20
#: A batch of iterations keeps each one's path twice (the level's and the full one) at most this many.
_BATCH = 256
#: Bytes per iteration record kept in a run's history.
_RECORD_BYTES = 120


@dataclass(frozen=True)
class Cost:
    """A scenario's estimated cost: seconds per iteration (on ``engine``), bytes held, and what to say."""

    seconds: float
    memory: int
    engine: str
    refuse: str = ""  # why it cannot be planned here ("" when it can)
    warn: str = ""  # what the user should know while it plans ("" when nothing)


def reach(field: EnergyField, engine: Engine = "numba") -> int:
    """The most neurons one of the path's samples can meet on ``engine``: every obstacle's (a circle one, a
    polygon one per edge) without a spatial index; with one (:attr:`EnergyField.support_index`: a support and
    at least :data:`~fds_core.spatial.INDEX_MIN` obstacles), on the kernel, the most that any one bucket
    lists, since a sample sums only its bucket's obstacles (the others add exactly 0).  An upper bound
    wherever the path goes.  Numpy's iteration still meets every obstacle (a 256² random map with the index:
    about 15 s an iteration on numpy, 2 ms on the kernel), so it counts them all."""
    sh = field.shapes
    neurons = np.concatenate([np.ones(len(sh.radii), dtype=np.int64), sh.edge_counts.astype(np.int64)])
    index = field.support_index if engine == "numba" else None
    if index is None or index.geo[3] == 0 or not len(index.idx):
        return max(int(neurons.sum()), 1)
    buckets = len(index.start) - 1
    owner = np.repeat(np.arange(buckets), np.diff(index.start))
    listed = np.bincount(owner, weights=neurons[index.idx], minlength=buckets)
    return max(int(listed.max()), 1)


def iteration_seconds(scenario: Scenario, engine: Engine, field: EnergyField | None = None) -> float:
    """One iteration's estimated seconds on ``engine``: numpy's fitted cost per (sample, neuron) over the
    path's samples, each meeting at most :func:`reach` neurons.  ``field``: ``scenario``'s numpy field, if
    already made."""
    field = field or EnergyField(scenario, engine="numpy")  # its shapes: the obstacles and a map's occupied cells
    per_sample = NUMPY_MS_PER_NEURON_SAMPLE * reach(field, engine)
    ms = NUMPY_MS_PER_ITERATION + per_sample * scenario.planner.nodes * field.samples
    seconds = ms / 1000.0
    return seconds / KERNEL_SPEEDUP if engine == "numba" else seconds


def memory_bytes(scenario: Scenario, field: EnergyField | None = None) -> int:
    """The bytes a plan of ``scenario`` holds at its peak: numpy's evaluation chunk, or the kernel's scratch
    memory and batches, whichever is larger, and the run's records.  ``field``: as :func:`iteration_seconds`."""
    field = field or EnergyField(scenario, engine="numpy")
    s = scenario.planner
    n = s.nodes
    sh = field.shapes
    m = field.samples if MODES[s.collision_energy] == 0 else 1
    neurons = len(sh.radii) + int(sh.edge_counts.sum())
    ch = min(chunk_nodes(m, neurons), CHUNK, n)
    work = 2 * n * m * 5 * 8  # the exact energies' points, and the records' own
    scratch = 4 * ch * 2 * m * 5 * 8 + ch * (sh.count + sh.normals.shape[0] * sh.normals.shape[1])
    batches = min(_BATCH, s.max_iterations) * n * 2 * 16
    return int(max(budget.CHUNK_BYTES, work + scratch + batches) + s.max_iterations * _RECORD_BYTES)


def assess(scenario: Scenario, engine: Engine) -> Cost:
    """What planning ``scenario`` on ``engine`` would cost, and whether the visualiser takes it."""
    field = EnergyField(scenario, engine="numpy")  # made once: a large map's index takes a fraction of a second
    seconds = iteration_seconds(scenario, engine, field)
    memory = memory_bytes(scenario, field)
    mb = memory / 2**20
    if memory > SESSION_MEMORY_BYTES:
        why = (
            f"too large to plan here: it would hold about {mb:.0f} MB, more than a session's "
            f"{SESSION_MEMORY_BYTES / 2**20:.0f} MB (fewer nodes, segment_samples or max_iterations)"
        )
        return Cost(seconds, memory, engine, refuse=why)
    if seconds > REFUSE_SECONDS:
        why = (
            f"too slow to plan here: one iteration would take about {_secs(seconds)} (more than "
            f"{REFUSE_SECONDS:.0f} s; fewer obstacles, vertices, nodes or segment_samples, or a support)"
        )
        return Cost(seconds, memory, engine, refuse=why)
    if seconds > WARN_SECONDS:
        budget_s = scenario.planner.time_budget
        limit = DEFAULT_TIME_BUDGET if budget_s is None else min(budget_s, DEFAULT_TIME_BUDGET)
        warn = (
            f"a heavy scenario: each iteration takes about {_secs(seconds)}; "
            f"the plan stops after {limit:g} s of CPU (time_budget)"
        )
        return Cost(seconds, memory, engine, warn=warn)
    return Cost(seconds, memory, engine)


def _secs(seconds: float) -> str:
    return f"{seconds:.1f} s" if seconds < 100 else f"{seconds / 60:.0f} min"
