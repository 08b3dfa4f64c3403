"""The energy landscape over a grid, for the visualiser's surface and the figures: on the compiled kernel
where this process has it loaded, else numpy's chunked evaluation; either way in bounded memory and
stoppable between chunks (:mod:`fds_core.budget`)."""

from __future__ import annotations

import numpy as np

from . import engines
from .energy import EnergyField
from .geometry import Array


def on_kernel(field: EnergyField) -> bool:
    """Whether the kernel evaluates ``field``'s grid: the field plans on it, or has no engine of its own and
    the process's kernel is loaded already (a grid never waits for the kernel to load)."""
    if field._engine_ready or field._engine is not None:
        return field.engine == "numba"
    return engines.loaded()


def energy(field: EnergyField, points: Array) -> Array:
    """``g`` at each of ``points`` (n, 2): :meth:`EnergyField.node_energy`, on the kernel where it is loaded."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if not on_kernel(field):
        return field.node_energy(pts)
    from .kernel import runner  # numba's compiled kernel: only a process that plans on it

    return runner.point_energy(field, pts)


def grid(field: EnergyField, nx: int, ny: int) -> tuple[Array, Array, Array]:
    """The collision energy ``g`` on an ``nx`` × ``ny`` grid over the bounds: (X, Y, G), each (ny, nx), the
    values of :meth:`EnergyField.field_grid` (to rounding on the kernel)."""
    if not on_kernel(field):
        return field.field_grid(nx, ny)
    from .kernel import runner  # numba's compiled kernel: only a process that plans on it

    b = field.bounds
    X, Y = np.meshgrid(np.linspace(b.xmin, b.xmax, nx), np.linspace(b.ymin, b.ymax, ny))
    G = runner.point_energy(field, np.stack([X.ravel(), Y.ravel()], axis=1))
    return X, Y, G.reshape(X.shape)
