"""What every energy planner records per iteration: the path's energies, the step and the nodes moved.

:class:`~fds_core.result.IterationRecord` is one entry of a run's history; :func:`record` measures a path
into one, with the compiled kernel when it is loaded (:mod:`fds_core.backend`) and with numpy otherwise
(the same value, to rounding).  FDS (:mod:`fds_core.search`) and gradient descent (:mod:`fds_core.gradient`) share it.
"""

from __future__ import annotations

from . import kernel
from .energy import EnergyField
from .geometry import Array
from .result import IterationRecord

__all__ = ["IterationRecord", "record"]


def record(field: EnergyField, path: Array, iteration: int, step: float, moved: int) -> IterationRecord:
    """``path``'s energies on ``field`` as the record of ``iteration`` (``step`` used, ``moved`` nodes)."""
    if field.engine == "numba":
        L, C, E, _ = kernel.energies(field, path)
        return IterationRecord(iteration, E, L, C, step, moved)
    e = field.energies(path)
    return IterationRecord(iteration, e.total, e.path, e.collision, step, moved)
