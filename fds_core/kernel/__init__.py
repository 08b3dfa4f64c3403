"""The compiled FDS kernel: one whole iteration of the four-direction search in machine code.

This is the default planner's engine when numba is installed (``pip install
.[fast]``); without numba, :mod:`fds_core.search` runs the same iteration in
vectorised numpy, and ``FDS_KERNEL=numpy`` forces that fallback.  Both compute
the same energy — :class:`~fds_core.energy.EnergyField`'s — and take the same
decisions: the tests run the two side by side.

What one call of the sweep does (:func:`.sweep._run`, an iteration at a time):

1. visit the free nodes in the planner's order (red-black: odd nodes, then
   even; sequential: one by one) and, for each, compute only what a move
   changes: its two segments, sampled, for the current position and the four
   candidates of eq. (6) — never the whole path;
2. leave out of a node's comparison the obstacles whose energy is flat there
   (the cutoff, below);
3. then measure the path exactly (no cutoff): the energies at ``T`` that the
   iteration record holds, the stage's total for the stall rule and, for the
   variable step, ``max(G)`` at the stage's temperature.

The cutoff (``PlannerSettings.cutoff = c``, a multiple of ``T``; ``None``: no
cutoff).  Around each node take the box holding its neighbours and its four
moves: every point any of its ten segments samples lies inside it.  An
obstacle is left out of that node's comparison when each of its neurons is
saturated beyond ``c`` over the whole box:

* a circle (``boundary`` form) when the box lies farther than ``r + c·T``
  from its centre: there ``u = σ((r − d)/T) < e^{−c}``, so its ``o`` is the
  far-field constant ``σ(−0.5/τ)`` to within ``e^{−c}/(4τ)``; the literal and
  squared forms when ``(u − 0.5)/τ < −c`` on the box, so ``o < e^{−c}``;
* a polygon when the box lies farther than ``c·T`` from every one of its edge
  lines and outside at least one of them.  The paper's polygon energy does
  *not* vanish far away: beyond an edge, where that edge's neuron is ~0 and
  the others ~1, it tends to ``σ(−0.5/τ)`` (≈ 0.076 at τ = 0.2), beyond a
  corner to ``σ(−1.5/τ)``, and it changes across every edge's line however far
  from the polygon.  What is constant is the band: with each ``|e_k| ≥ c·T``
  on the box, ``Σu_k`` is an integer to within ``K·e^{−c}``, so ``o`` is its
  band's value ``σ((0.5 − j)/τ)`` to within ``K·e^{−c}/(4τ)``;
* the interior ramp is exactly zero farther than ``T`` outside, and an
  obstacle is only left out where the box lies outside it (``c ≥ 1``).

An obstacle left out contributes, to each of the five energies the node
compares, the same constant to within ``ε_j = e^{−c}·K_j/(4τ)`` per sample
(``K_j`` its first-layer neurons: 1 for a circle; ``e^{−c}`` for the literal
and squared circle forms), so the constant cancels and each compared energy
is off by at most ``2·w·Σ_j ε_j / n_seg`` (line) or ``w·coef·Σ_j ε_j``
(mean, sum) — :func:`.field.comparison_bound`.  Energies that are reported (records,
``final_energy``) never use the cutoff.

The package (each module's doc says more):

* :mod:`.setup` — the compile set-up: whether numba is there, when it is imported (the first compiled
  module's import, never with ``FDS_KERNEL=numpy``), and :func:`~.setup.jit`'s flags (fused multiply-adds
  in the sweep; none in exact geometry);
* :mod:`.layout` — the named tuples the compiled functions take, and the helpers that build them;
* :mod:`.field` — an ``EnergyField`` as those arrays (kept by the kernel per field, in a weak dictionary),
  and the cutoff's bounds and masks, which the numpy planner shares (no numba);
* :mod:`.density` — the densities and a path's exact energies, compiled;
* :mod:`.sweep` — one sweep and a stage's iterations, compiled (:func:`~.sweep._run`);
* :mod:`.runner` — the Python side: :class:`~.runner.State`, :class:`~.runner.Recorder`,
  :func:`~.runner.energies`;
* :mod:`.grid` — the roadmap's A*, plain Python (numpy's engine runs it as written);
* :mod:`.exact` — exact geometry compiled without fused multiply-adds, numpy's values to the bit
  (``EnergyField.clearance`` and the roadmap use it on the kernel), and the A* compiled;
* :mod:`.warm` — :func:`~.warm.warm_up`, every function loaded from numba's cache or compiled.

Which engine a field runs on is the field's (``EnergyField.engine``); :mod:`fds_core.engines` chooses a
process's default and loads the kernel, once, by importing these modules: nothing is executed twice.
Compiled with ``cache=True`` and ``nogil=True`` (the visualiser's planner thread does not hold the GIL).

Names.  The compiled functions take named tuples (numba passes them as it
passes arrays): ``ob`` (:class:`Obstacles`, the field's arrays), ``par``
(:class:`Params`, its settings), ``ca`` (:class:`Caches`, the exact energies of
the path's parts), ``st`` (:class:`Stage`, the sweep's order and the state kept
between iterations), ``scr`` (:class:`Scratch`, a sweep's scratch memory),
``wk`` (:class:`Work`, :func:`_refresh`'s), ``loc`` (:class:`Local`, what a
node's comparison needs).  Obstacles count circles first, then polygons:
``j`` runs over both, ``c`` over circles, ``q`` over polygons and ``k`` over a
polygon's edges.  In a sweep ``k`` is a node of the chunk being evaluated
(``i`` its index in the path) and ``j`` its position (0 current, then +x, +y,
−x, −y); ``m`` is the samples per segment, ``per`` the points per position
(``2m`` sampled, else 1), ``CH`` the chunk's size.  ``su``/``dep``: a
polygon's ``Σu_k`` and depth at each point; ``es``: its edges' states (2
computed, 0/1 saturated beyond the cutoff); ``g``: the paper's density at a
node, ``G`` its max over the counted nodes.

Speed.  A compiled function takes a reference on every array it is passed, at entry, and drops it at exit:
two atomic operations per array per call, and a named tuple passes all of its arrays.  So the sweep's
helpers (:func:`_springs`, :func:`_current`, :func:`_move`, :func:`_iteration`) and :func:`_acc_block` are
inlined, the per-obstacle ones take only the arrays they read (a circle as three scalars), and
:func:`_refresh`'s :class:`Work` travels apart from the sweep's :class:`Scratch`.  Measured on
``paper-static`` (median ms per plan, runs interleaved on a busy 2-core machine): 2.3–2.5 with positional
arrays, 3.3–3.6 with the named tuples as first written, 2.8–3.0 then.  Even so, those counts cost ~400 ns
per block of points (a segment's 6 samples, a single node), several times the arithmetic.  So each compiled
entry point (:func:`.sweep._run`'s :func:`.sweep._stage`, :func:`.density._refresh`, ``_energies``,
``_records``, ``_density_in``) takes its arguments :func:`.density.borrowed`: the same arrays without a
reference count, which no later view or call touches.  The arithmetic is unchanged (every plan's JSON is
byte-identical), and the kernel's share of a ``paper-static`` plan fell from ~2.0 to ~0.9 ms (load 7–10).
"""

from __future__ import annotations

import importlib
from typing import Any

from .setup import numba_module

#: Names this package answered before it was split into modules, and the module that holds each now.  They
#: are looked up when first asked for (importing this package imports no numba; most of them do).  The
#: structure test (``tests/test_structure.py``) reads this table as the package's imports.
_MOVED = {
    "HAVE_NUMBA": "density",
    "CHUNK": "layout",
    "STALL_WINDOW": "layout",
    "node_box": "layout",
    "order_of": "layout",
    "KernelField": "field",
    "comparison_bound": "field",
    "obstacle_bounds": "field",
    "keep_masks": "field",
    "State": "runner",
    "Recorder": "runner",
    "energies": "runner",
    "Grid": "grid",
    "Exact": "exact",
    "astar": "exact",
    "exact_shapes": "exact",
    "polyline_clearance": "exact",
    "segment_clearance_min": "exact",
    "segments_clear": "exact",
}


def __getattr__(name: str) -> Any:
    if name == "numba":
        return numba_module()
    if name == "warm_up":  # as it always meant: load the kernel where this process plans on it
        from .. import engines

        return engines.warm_up
    where = _MOVED.get(name)
    if where is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    module = importlib.import_module(f"{__name__}.{where}")  # only the module asked for (most import numba)
    value = getattr(module, name)
    globals()[name] = value  # found here directly next time
    return value
