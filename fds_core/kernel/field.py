"""An :class:`~fds_core.energy.EnergyField` as the kernel's arrays (:class:`KernelField`), and the cutoff's
bounds and masks, which the numpy planner shares.

Nothing here imports numba.  The arrays of a field are made once and kept, by this module, for as long as
the field lives (a weak dictionary keyed by field).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..energy import EnergyField
from ..geometry import Array
from ..spatial import no_index
from .layout import FORMS, MODES, PATH_FORMS, Obstacles, Params, chunk_nodes, obstacles


def comparison_bound(field: EnergyField, n_nodes: int) -> float:
    """Largest error the cutoff can put into one compared (local) energy; 0 without a cutoff.

    Every obstacle counted as if it were left out of the comparison: ``2·w·Σ_j ε_j / n_seg`` for the
    line integral, ``w·coef·Σ_j ε_j`` for the node mean or sum.
    """
    s = field.settings
    c = s.cutoff
    if c is None or field.shapes.count == 0:
        return 0.0
    per_sample = float(obstacle_bounds(field).sum())
    if s.collision_energy == "segments":
        return 2.0 * s.collision_weight * per_sample
    if s.collision_energy == "line":
        return 2.0 * s.collision_weight * per_sample / max(n_nodes - 1, 1)
    return s.collision_weight * field.collision_coefficient(n_nodes) * per_sample


def obstacle_bounds(field: EnergyField) -> Array:
    """``ε_j`` per obstacle (scenario order): how much its density can vary over a box it is left out of."""
    s = field.settings
    sh = field.shapes
    c = s.cutoff if s.cutoff is not None else np.inf
    tail = math.exp(-c) if np.isfinite(c) else 0.0
    per_circle = tail / (4 * field.tau) if s.circle_form == "boundary" else tail
    eps_c = np.full(len(sh.radii), per_circle)
    eps_p = sh.edge_counts.astype(np.float64) * tail / (4 * field.tau)
    return sh.to_scenario_order(eps_c, eps_p) * field.scale  # the support's rescaling (its clip only narrows)


def neurons(field: EnergyField) -> int:
    """The field's first-layer neurons: one per circle, one per polygon edge."""
    return int(len(field.shapes.radii) + field.shapes.edge_counts.sum())


_FIELDS: weakref.WeakKeyDictionary[EnergyField, KernelField] = weakref.WeakKeyDictionary()


@dataclass(frozen=True)
class KernelField:
    """An :class:`EnergyField` as the kernel's arrays and settings."""

    ob: Obstacles
    par: Params

    @property
    def has_obstacles(self) -> bool:
        return len(self.ob.reach) > 0

    def without_index(self) -> KernelField:
        """The same arrays with no index: each evaluation scans every obstacle's box (the same values)."""
        none = no_index()
        return KernelField(self.ob._replace(geo=none.geo, bstart=none.start, bidx=none.idx), self.par)

    @classmethod
    def of(cls, field: EnergyField) -> KernelField:
        """The field's arrays, made once per field (kept while it lives); a copy of another field for another
        node count (``field.base``) shares that one's, with its own samples per segment."""
        kf = _FIELDS.get(field)
        if kf is None:
            if field.base is not None:
                base = cls.of(field.base)
                samples = int(field.samples)
                kf = cls(base.ob, base.par._replace(samples=samples, chunk=chunk_nodes(samples, neurons(field))))
            else:
                kf = cls._build(field)
            _FIELDS[field] = kf
        return kf

    @classmethod
    def _build(cls, field: EnergyField) -> KernelField:
        s = field.settings
        sh = field.shapes
        c = s.cutoff if s.cutoff is not None else np.inf
        cut = c * field.T
        r = sh.radii
        U, tau = field.unit, field.tau
        if not np.isfinite(c):
            reach = np.full(len(r), np.inf)
        elif s.circle_form == "boundary":
            reach = r + cut
        else:
            # (u - 0.5)/tau <= -c  <=>  d^2 >= U r - U^2 (0.5 - c tau)   (literal)
            #                       <=>  d^2 >= r^2 - U^2 (0.5 - c tau)  (squared)
            a = U * r if s.circle_form == "literal" else r * r
            reach = np.sqrt(np.maximum(a - U * U * (0.5 - c * tau), 0.0))
            if s.interior_slope > 0:
                reach = np.maximum(reach, r + field.T)  # the ramp is exactly zero farther than T outside
        cut_r2 = np.where(np.isfinite(reach), reach * reach, np.inf)
        par = Params(
            T=float(field.T),
            tau=float(field.tau),
            unit=float(field.unit),
            form=FORMS[s.circle_form],
            slope=float(s.interior_slope),
            weight=float(s.collision_weight),
            mode=MODES[s.collision_energy],
            samples=int(field.samples),
            ends=bool(s.endpoints_in_G),
            cut=float(cut),
            path_form=PATH_FORMS[s.path_energy],
            floor=float(field.floor),
            scale=float(field.scale),
            segsum=s.collision_energy == "segments",
            diag2=float(field.diagonal**2),
            chunk=chunk_nodes(int(field.samples), neurons(field)),
        )
        return cls(obstacles(sh, _reach_table(field, cut_r2), field.support_index, _timed(field)), par)


def _timed(field: EnergyField) -> tuple[Any, Array] | None:
    """The field's timed obstacles as the kernel counts them (``j``: circles, then polygons) and their tracks."""
    if field.timing is None:
        return None
    nc = len(field.shapes.radii)
    pairs = [(c, r) for c, r in field.placed.circles] + [(nc + q, r) for q, r in field.placed.polygons]
    mov = np.array([j for j, _ in pairs], dtype=np.int64)
    return mov, np.ascontiguousarray(field.timing.table[[r for _, r in pairs]])


def _reach_table(field: EnergyField, cut_r2: Array) -> Array:
    """The kernel's ``reach`` (M, 5): circles' cutoff radius squared, then every obstacle's support box
    (:func:`fds_core.spatial.support_boxes`; without a support every box is the whole plane)."""
    sh = field.shapes
    nc, npoly = len(sh.radii), len(sh.edge_counts)
    table = np.full((nc + npoly, 5), np.inf)
    table[:nc, 0] = cut_r2
    table[:, 1:3] = -np.inf
    boxes = field.support_boxes
    if boxes is not None:
        table[:, 1:5] = boxes
    return np.ascontiguousarray(table)


def keep_masks(field: EnergyField, x0: Array, y0: Array, x1: Array, y1: Array) -> tuple[np.ndarray, Array]:
    """The cutoff in numpy, box by box, as the kernel applies it: which obstacles each box keeps (g, M; scenario
    order) and each polygon edge's state there (g, P, K: 2 computed, 0/1 saturated)."""
    ob = KernelField.of(field).ob
    sh = field.shapes
    cut = KernelField.of(field).par.cut
    slope = field.settings.interior_slope
    x0, y0, x1, y1 = (np.asarray(v, dtype=np.float64)[:, None] for v in (x0, y0, x1, y1))
    cx, cy = ob.circ[:, 0][None], ob.circ[:, 1][None]
    ddx = np.maximum(np.maximum(x0 - cx, cx - x1), 0.0)
    ddy = np.maximum(np.maximum(y0 - cy, cy - y1), 0.0)
    keep_c = ddx * ddx + ddy * ddy < ob.reach[: len(ob.circ), 0][None]
    nx, ny = sh.normals[..., 0][None], sh.normals[..., 1][None]  # (1, P, K)
    cxm, cym = (0.5 * (x0 + x1))[..., None], (0.5 * (y0 + y1))[..., None]
    hw, hh = (0.5 * (x1 - x0))[..., None], (0.5 * (y1 - y0))[..., None]
    with np.errstate(invalid="ignore", over="ignore"):
        ec = nx * cxm + ny * cym + sh.offsets[None]
        flat = np.abs(ec) - (np.abs(nx) * hw + np.abs(ny) * hh) >= cut
    es = np.where(flat, np.where(ec < 0.0, 0, 1), 2).astype(np.float64)
    outside = (flat & (ec < 0.0)).any(axis=-1)
    keep_p = np.asarray(~(flat.all(axis=-1) & (outside | (slope == 0.0))), dtype=np.bool_)
    if field.timing is not None:  # a timed obstacle is never left out: the box says nothing of where it will be
        for c, _ in field.placed.circles:
            keep_c[:, c] = True
        for q, _ in field.placed.polygons:
            keep_p[:, q] = True
            es[:, q] = 2
    return sh.to_scenario_order(keep_c.astype(np.float64), np.asarray(keep_p, dtype=np.float64)) > 0.5, es
