"""``fds bench``: how fast and how well the planners do, measured, never asserted.

Parts, each a module returning one JSON object with its ``"markdown"``:

* :mod:`~fds_core.bench.speed` (with :mod:`~fds_core.bench.speed_tables`): the planners' speed on the
  paper's scene, a sweep over N nodes x M obstacles, the cutoff, the optimum's quality ratios;
* :mod:`~fds_core.bench.success` (``--success``): FDS on generated solvable scenes, against N and M;
* :mod:`~fds_core.bench.peers` (``--peers``): every planner, OMPL's included, on the same scenes;
* the visualiser's figures (``app.bench``, found through its entry point) and the start-up
  (:func:`fds_core.startup.startup`).

Every table is a :class:`~fds_core.bench.report.Section`, rendered by :func:`~fds_core.bench.report.render`;
:func:`~fds_core.bench.report.write` is the one writer of ``bench.md`` and ``bench.json``.
"""

from .common import Bar
from .peers import clearance_ratios, peers_bench, peers_targets, plot_peers
from .report import Part, Section, render, target, write
from .speed import cases, run, sweep_cases
from .speed_tables import Run, compared, plot
from .success import Attempt, _ratios, attempt, best_known, certify, plot_success, success, summarise

__all__ = [
    "Attempt",
    "Bar",
    "Part",
    "Run",
    "Section",
    "_ratios",
    "attempt",
    "best_known",
    "cases",
    "certify",
    "clearance_ratios",
    "compared",
    "peers_bench",
    "peers_targets",
    "plot",
    "plot_peers",
    "plot_success",
    "render",
    "run",
    "success",
    "summarise",
    "sweep_cases",
    "target",
    "write",
]
