"""The optimum of the FDS energy, for the bench's quality ratios: scipy's L-BFGS-B with the analytic gradient.

Not a planner of the registry (:mod:`fds_core.planners`): it yields no iterations to watch and needs scipy
(the ``bench`` extra); ``fds bench`` divides each energy planner's final energy by its result.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from .energy import EnergyField, energy_gradient
from .geometry import Array, path_clearance
from .scenario import Scenario
from .search import initial_path


def optimum(sc: Scenario) -> dict[str, Any] | None:
    """L-BFGS-B on the FDS planner's energy at ``T``, from its initial path, inside the bounds; None without scipy."""
    try:
        from scipy.optimize import minimize
    except ImportError:
        return None
    f = EnergyField(sc)
    start = initial_path(f, sc.planner.nodes)
    ends = start[[0, -1]]
    b = sc.bounds

    def fun(x: Array) -> tuple[float, Array]:
        path = np.vstack([ends[:1], x.reshape(-1, 2), ends[1:]])
        e, g = energy_gradient(f, path)
        return e, g[1:-1].ravel()

    bounds = [(b.xmin, b.xmax), (b.ymin, b.ymax)] * (len(start) - 2)
    t0 = time.perf_counter()
    res = minimize(fun, start[1:-1].ravel(), jac=True, method="L-BFGS-B", bounds=bounds, options={"maxiter": 20000})
    ms = (time.perf_counter() - t0) * 1000
    path = np.vstack([ends[:1], res.x.reshape(-1, 2), ends[1:]])
    return {
        "energy": float(f.total(path)),
        "ms": ms,
        "iterations": int(res.nit),
        "collision_free": bool(path_clearance(f.exact_shapes, path) > f.radius),
        "message": str(res.message),
    }
