"""The paper's neural-network collision energy, eqs. (1)–(5), and the path energy, eq. (7).

Collision energy of a point (per obstacle, always in (0, 1)):

* a polygon (rectangles included) is ``k`` first-layer neurons, one per edge
  ``w·p + σ_u >= 0`` (eq. 1), each ``u_k = 1 / (1 + exp(-(w·p + σ_u)/T))``
  (eq. 2).  We take ``w`` as the edge's unit inward normal, so ``w·p + σ_u``
  is the signed distance to the edge's line and ``T`` is a length: the width
  of the energy's soft edge;
* the second layer (eq. 4) is ``o = 1 / (1 + exp(-(Σ u_k - σ_o)/T))`` with
  ``σ_o = k - 0.5``: about 1 inside, 0.5 on an edge, falling outside.  The
  paper prints the exponent as ``-Σu - σ_o`` with ``/T`` outside it, which
  would make ``o`` about 1 everywhere; we read the shifted, scaled sigmoid
  (``second_layer="scaled"``).  ``second_layer="unit"`` drops the second
  layer's temperature instead: ``o = σ(Σ u_k - σ_o)``;
* a circle has one first-layer neuron (eq. 3) and ``σ_o = 0.5``.  Eq. (3) is
  printed ``u = r - d²`` (``circle_form="literal"``): it mixes a length with
  an area, and for ``r = 2`` puts the energy's 0.5-contour at ``d ≈ 1.22``,
  well inside the obstacle.  ``"squared"`` reads ``u = r² - d²``.  The
  default, ``"boundary"``, reads the circle like a polygon's edge:
  ``u = σ((r - d)/T)``, so ``o = 0.5`` exactly on the circle;
* the energy of a point is the sum over obstacles (eq. 5).

Units (``energy_units``).  The second layer's argument is a pure number, so
the same ``T`` cannot be a length there without making the field depend on
the map's scale.  With ``"map"`` (default) every length inside the energy is
measured in tenths of the map's longer side ``S`` — the paper's 10 x 10 map is
left exactly as printed, and any map behaves like it: scaling a whole
scenario (``T`` and steps included) scales the field and the path with it.
``"raw"`` uses the scenario's coordinates as they are, as the paper does.

Path energy, eq. (7): ``L = Σ |p_{i+1} - p_i|²``.  Raw, it weighs a 100 x 100
map's length ten thousand times more than a 1 x 1 map's, so on a large map
the cheapest path runs straight through the obstacle.  The default
(``path_energy="map"``) measures it in the energy's units, tenths of the map's
longer side: ``L = Σ|Δp|² / U²`` with ``U = S/10``, so the paper's 10 x 10 map
is left as printed and any map weighs its path as that one does.
``"normalized"`` divides by the map's diagonal squared and multiplies by the
number of segments: ``L̃ = n_seg·Σ|Δp|² / D²``, which for an evenly spaced
path is ``(length / D)²`` — 1 for the paper's diagonal, whatever the map's
size or the number of nodes.

Interior slope (not in the paper): inside an obstacle the energy above
saturates — deep inside a large obstacle it is flat to the last digit — so
a node there has nothing to follow, and the 0.5-contour of a polygon cuts
inside its corners.  The default adds, for every obstacle,
``interior_slope · max(0, 1 + depth / T)``: a ramp that starts at distance
``T`` outside the boundary, is 1 on it and keeps rising inside, with
``depth`` the exact distance to the boundary.  It always points out, keeps a
margin of about ``T`` and leaves the paper's field untouched farther than
``T`` from any obstacle.  ``interior_slope = 0`` is the literal field.
``max(G)`` for the variable step uses the paper's ``g`` alone.

Collision energy of a path: the paper sums ``g_i`` over the nodes
(``collision_energy="sum"``), which grows with the number of nodes and cannot
see a segment that cuts a corner or jumps a thin wall between two nodes
standing outside.  The default (``"segments"``) samples the density along
the whole polyline, ``segment_samples`` points evenly spaced in each segment
(midpoints of equal parts; automatic: spaced at most half of ``T`` and half
of the thinnest obstacle on an evenly split straight path), and sums the
segments' means: the paper's node sum refined onto the segments, each
segment counting as a node does.  ``"line"`` divides that sum by the number
of segments — ``Σ g(p_i)`` is a Riemann sum of ``∫ g(p(t)) dt`` over the
path's parameter, and this its mean — so it does not grow with the number
of nodes.  Neither is weighted by arc length:
that would charge a node's sideways move inside an obstacle for the length
it adds there, and trap it; the path energy's springs keep the spacing even
instead.
``"mean"`` averages ``g`` over the nodes.  Whether start and goal count in
``G`` (the node sum or mean, and ``max(G)``) is ``endpoints_in_G`` (default
no: they never move).

Total energy: ``E = L + collision_weight · C``.

Time-indexed (``timing``): a moving obstacle's density at the point less its displacement then (:mod:`.timing`).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from . import budget, engines
from .engines import Engine
from .geometry import Array, Shapes, edge_values, grown, min_width, scenario_shapes
from .scenario import Bounds, PlannerSettings, Scenario
from .spatial import INDEX_MIN, Index, build_index, no_index, sparse_density, support_boxes
from .timing import Placement, Timing, node_parameters

#: The automatic number of samples per segment stops here; refinement may go further.
MAX_AUTO_SAMPLES = 32


def support_levels(support: float | None, tau: float) -> tuple[float, float]:
    """The second layer's output at ``support·T`` outside an edge, and deep inside: ``(floor, peak)``.

    With every other edge's neuron saturated at 1, the second layer's argument is ``(u − 0.5)/τ`` for the
    edge neuron ``u``; at ``support·T`` outside, ``u = σ(−support)``.  ``(0, 1)`` without a support.
    """
    if support is None:
        return 0.0, 1.0
    floor = float(sigmoid(np.array((sigmoid(np.array(-support)) - 0.5) / tau)))
    return floor, float(sigmoid(np.array(0.5 / tau)))


def sigmoid(x: Array) -> Array:
    """The logistic function, without overflow warnings for large ``|x|``."""
    with np.errstate(over="ignore"):
        return 1.0 / (1.0 + np.exp(-x))


@dataclass(frozen=True)
class Energies:
    total: float
    path: float
    collision: float


class EnergyField:
    """The energy of one scenario's obstacles under one set of planner settings.

    Compiled once (obstacle arrays, temperature, weights); evaluating it is a
    pure function of the points or the path.  ``engine`` says who evaluates and
    searches it for a planner: ``"numba"`` (the compiled kernel, the same values
    to rounding) or ``"numpy"``; ``None``: the process's default, chosen at first
    use (:func:`fds_core.engines.default`).
    """

    def __init__(
        self,
        scenario: Scenario,
        settings: PlannerSettings | None = None,
        engine: Engine | None = None,
        timing: Timing | None = None,
    ) -> None:
        self._engine = engine
        self._engine_ready = False
        self.scenario = scenario
        self.settings = settings if settings is not None else scenario.planner
        self.bounds: Bounds = scenario.bounds
        s = self.settings
        #: The robot's radius; :attr:`exact_shapes` the obstacles themselves (what the clearance is measured
        #: on), :attr:`shapes` the same grown by the radius (what the energy and the kernel see).
        self.radius = float(s.robot_radius)
        self.exact_shapes: Shapes = scenario_shapes(scenario)
        self.shapes: Shapes = grown(self.exact_shapes, self.radius)
        resolved = s.resolved(self.bounds, scenario.map.grid.resolution if scenario.map is not None else None)
        self.T = resolved.T
        self.step = resolved.step
        self.l0 = resolved.l0
        self.unit = self.bounds.size / 10.0 if s.energy_units == "map" else 1.0
        self.tau = self.T / self.unit if s.second_layer == "scaled" else 1.0
        self.diagonal = self.bounds.diagonal
        self._sigma_o_poly = self.shapes.normals.shape[1] - 0.5  # padded edges add exactly 1 each
        self.floor, self.peak = support_levels(s.support, self.tau)
        self.scale = 1.0 / (self.peak - self.floor)
        self.samples = s.segment_samples if s.segment_samples is not None else self._auto_samples()
        sh = self.shapes
        #: Bytes of the widest temporary one point's evaluation makes (its polygons' edges, its obstacles):
        #: evaluations take as many points at once as keep each temporary within :mod:`fds_core.budget`'s.
        self.point_bytes = 8.0 * (sh.normals.shape[0] * sh.normals.shape[1] + 2 * len(sh.radii) + 2 * sh.count + 4)
        #: The field this one copies for another node count (:meth:`for_nodes`), else ``None``: the same
        #: obstacles and settings but the nodes and the samples per segment.
        self.base: EnergyField | None = None
        #: The moving obstacles' displacements along the path (:mod:`fds_core.timing`), else ``None``.
        self.timing = timing if timing is not None and len(timing.index) else None
        if self.timing is not None:
            self.placed = Placement.of(self.timing, self.exact_shapes, self.shapes)
            self.exact_shapes = self.placed.seen(self.timing, self.exact_shapes)  # the roadmap's view

    @property
    def engine(self) -> Engine:
        """``numba`` or ``numpy``: the engine a planner runs this field on (see the class)."""
        if not self._engine_ready:
            self._engine = engines.resolve(self._engine)
            self._engine_ready = True
        assert self._engine is not None
        return self._engine

    def _boxes(self, mitred: bool) -> Array | None:
        s = self.settings
        if s.support is None:
            return None
        args = (self.shapes, self.T, self.unit, s.support, s.interior_slope, s.circle_form, self.bounds.size)
        return support_boxes(*args, mitred=mitred)

    @property
    def support_boxes(self) -> Array | None:
        """Each obstacle's support box (circles first, then polygons), outside which its density is 0 and
        the kernel skips it (:func:`fds_core.spatial.support_boxes`); ``None`` without a support."""
        if "_support_boxes" not in self.__dict__:  # made once (copies for other N share it)
            self._support_boxes = self._boxes(mitred=False)
        return self._support_boxes

    @property
    def support_index(self) -> Index:
        """The index of the support boxes, polygons' with mitred corners (:func:`fds_core.spatial.build_index`),
        made once: which obstacles can reach a point; :attr:`index_boxes` holds the boxes it was built of."""
        if "_support_index" not in self.__dict__:
            boxes = self._boxes(mitred=True)
            self.index_boxes: Array | None = boxes
            least = 1 if self.scenario.map is not None else INDEX_MIN  # a map's cells are small: indexed
            self._support_index = no_index() if boxes is None else build_index(boxes, least)
        return self._support_index

    @property
    def sampled(self) -> bool:
        """Whether the collision term integrates along the segments (``segments``, ``line``)."""
        return self.settings.collision_energy in ("segments", "line")

    def _auto_samples(self) -> int:
        """Samples per segment spaced at most half of ``T`` and of the thinnest obstacle."""
        if self.shapes.count == 0:
            return 1
        if "_thinnest" not in self.__dict__:  # the obstacles' thinnest width (copies for other N share it)
            self._thinnest = float(min_width(self.shapes).min())
        spacing = 0.5 * min(self.T, self._thinnest)
        sc = self.scenario
        seg = (
            1.5 * float(np.hypot(sc.goal[0] - sc.start[0], sc.goal[1] - sc.start[1])) / max(self.settings.nodes - 1, 1)
        )
        return int(np.clip(np.ceil(seg / spacing), 1, MAX_AUTO_SAMPLES))

    def clearance(self, path: Array) -> float:
        """The robot's exact clearance along the path: :func:`~fds_core.geometry.path_clearance` on the
        obstacles themselves, less the robot's radius (> 0: the disc keeps clear), by the field's engine
        (:func:`fds_core.engines.path_clearance`: the same value to the bit)."""
        path = np.asarray(path, dtype=np.float64)
        if self.timing is not None:  # the still ones now, the moving ones where the timing puts them
            return self.placed.clearance(self.engine, self.timing, path) - self.radius
        d = engines.path_clearance(self.engine, self.exact_shapes, path)
        return d - self.radius

    def for_nodes(self, nodes: int, samples: int | None) -> EnergyField:
        """The same energy for a path of ``nodes`` nodes (a multilevel search's coarser copy), each segment
        sampled ``samples`` times (``None``: automatic for that many nodes); the obstacles are not recompiled."""
        other = copy.copy(self)
        other.settings = self.settings.model_copy(update={"nodes": nodes, "segment_samples": samples})
        other.samples = samples if samples is not None else other._auto_samples()
        other.base = self.base if self.base is not None else self
        return other

    # -- per point -------------------------------------------------------------
    def _layers(self, points: Array, edge_state: Array | None = None, u: Array | None = None) -> tuple[Array, Array]:
        """Each obstacle's ``o_j`` and signed depth at each point: two (n, M) arrays.

        The depth is exact inside (the distance to the boundary) and, outside a
        polygon, the distance beyond its farthest edge line — a lower bound of
        the true distance, exact off the edges and short of it near a corner.
        ``edge_state`` (n, P, K), from the planner's cutoff: 2 computes an edge
        neuron, 0 and 1 take it as that value (saturated there).  ``u`` (n,), with a timing: the points'
        parameters along the path, each moving obstacle taken where the timing puts it there.
        """
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        sh = self.shapes
        form = self.settings.circle_form
        shift = None if self.timing is None or u is None else self.timing.at(u)  # (V, n, 2)
        if shift is None:
            d2 = ((pts[:, None, :] - sh.centers[None]) ** 2).sum(axis=-1)  # (n, C)
        else:
            rel = pts[:, None, :] - sh.centers[None]
            for c, r in self.placed.circles:
                rel[:, c] -= shift[r]
            d2 = (rel**2).sum(axis=-1)
        d = np.sqrt(d2)
        if form == "boundary":
            u_c = sigmoid((sh.radii[None] - d) / self.T)
        elif form == "literal":
            u_c = sh.radii[None] / self.unit - d2 / self.unit**2
        else:  # squared
            u_c = (sh.radii[None] ** 2 - d2) / self.unit**2
        o_c = self._rescale(sigmoid((u_c - 0.5) / self.tau))
        depth_c = sh.radii[None] - d
        if len(sh.edge_counts):
            e = edge_values(sh, pts)  # (n, P, K): signed distance to each edge line
            if shift is not None:  # n·(p − d) + b: the polygon where the timing puts it
                for q, r in self.placed.polygons:
                    e[:, q] -= shift[r] @ sh.normals[q].T
            un = sigmoid(e / self.T)
            if edge_state is not None:
                un = np.where(edge_state == 2, un, edge_state)
            o_p = self._rescale(sigmoid((un.sum(axis=-1) - self._sigma_o_poly) / self.tau))
            depth_p = e.min(axis=-1)
        else:
            o_p = depth_p = np.zeros((len(pts), 0))
        return sh.to_scenario_order(o_c, o_p), sh.to_scenario_order(depth_c, depth_p)

    def _rescale(self, o: Array) -> Array:
        """The second layer's output with its far-field floor taken off (``support``): 0 beyond the support."""
        if self.floor == 0.0:
            return o
        return np.maximum(o - self.floor, 0.0) * self.scale

    def point_chunk(self, per_row: int = 1) -> int:
        """How many points (or rows of ``per_row`` points) one chunk of an evaluation takes."""
        return budget.rows(self.point_bytes * per_row)

    def obstacle_energy(self, points: Array) -> Array:
        """Each obstacle's energy ``o_j`` (eqs. 2–4) at each point: (n, M), in scenario order."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        out = np.empty((len(pts), self.shapes.count))
        for part in budget.chunks(len(pts), self.point_chunk()):
            out[part] = self._layers(pts[part])[0]
        return out

    def node_energy(self, points: Array, u: Array | None = None) -> Array:
        """``g`` of eq. (5): the sum over obstacles, at each point: (n,); in chunks of points.  ``u``: the
        points' parameters along the path (a timing's; none: the moving obstacles where the scene has them)."""
        timed = self.timing is not None and u is not None
        g = None if timed else sparse_density(self, points, 0.0)  # many obstacles: those reaching each point
        if g is not None:
            return g
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        out = np.zeros(len(pts))
        if self.shapes.count == 0:
            return out
        for part in budget.chunks(len(pts), self.point_chunk()):
            up = None if u is None else np.asarray(u).reshape(-1)[part]
            out[part] = self._layers(pts[part], None, up)[0].sum(axis=-1)
        return out

    def density(
        self, points: Array, keep: Array | None = None, edge_state: Array | None = None, u: Array | None = None
    ) -> Array:
        """What the planner integrates: ``g`` plus the interior slope: (n,).

        ``keep`` (n, M) and ``edge_state`` (n, P, K) apply the planner's
        cutoff (see :mod:`fds_core.kernel`): obstacles not kept are left out.
        ``u`` (n,): the points' parameters along the path, for a timing.
        """
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if self.shapes.count == 0:
            return np.zeros(len(pts))
        timed = self.timing is not None and u is not None
        if keep is None and edge_state is None and not timed:  # many obstacles: those whose support reaches
            sparse = sparse_density(self, pts, self.settings.interior_slope)
            if sparse is not None:
                return sparse
        out = np.empty(len(pts))
        for part in budget.chunks(len(pts), self.point_chunk()):
            k = None if keep is None else keep[part]
            es = None if edge_state is None else edge_state[part]
            out[part] = self._density(pts[part], k, es, None if u is None else np.asarray(u).reshape(-1)[part])
        return out

    def _density(self, pts: Array, keep: Array | None, edge_state: Array | None, u: Array | None = None) -> Array:
        """:meth:`density` of one chunk of points."""
        o, depth = self._layers(pts, edge_state, u)
        if keep is not None:
            o = np.where(keep, o, 0.0)
        g = o.sum(axis=-1)
        if self.settings.interior_slope > 0:
            ramp = np.maximum(1.0 + depth / self.T, 0.0)
            if keep is not None:
                ramp = np.where(keep, ramp, 0.0)
            g = g + self.settings.interior_slope * ramp.sum(axis=-1)
        return g

    def density_gradient(self, points: Array) -> tuple[Array, Array]:
        """:meth:`density` at each point and its gradient, analytic: (n,), (n, 2) (for the L-BFGS optimum)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        dens = np.zeros(len(pts))
        grad = np.zeros((len(pts), 2))
        for part in budget.chunks(len(pts), self.point_chunk(2)):
            dens[part], grad[part] = self._density_gradient(pts[part])
        return dens, grad

    def _density_gradient(self, pts: Array) -> tuple[Array, Array]:
        """:meth:`density_gradient` of one chunk of points."""
        s = self.settings
        sh = self.shapes
        dens = np.zeros(len(pts))
        grad = np.zeros((len(pts), 2))
        slope = s.interior_slope
        T, U = self.T, self.unit
        if len(sh.radii):
            diff = pts[:, None, :] - sh.centers[None]  # (n, C, 2)
            d2 = (diff**2).sum(-1)
            d = np.sqrt(d2)
            unit_dir = diff / np.where(d > 0, d, 1.0)[..., None]  # ∇d
            r = sh.radii[None]
            if s.circle_form == "boundary":
                u = sigmoid((r - d) / T)
                du = (-u * (1 - u) / T)[..., None] * unit_dir
            else:
                u = r / U - d2 / U**2 if s.circle_form == "literal" else (r**2 - d2) / U**2
                du = (-2.0 / U**2) * diff
            o = sigmoid((u - 0.5) / self.tau)
            dens += self._rescale(o).sum(-1)
            grad += ((self._rescale_slope(o) * o * (1 - o) / self.tau)[..., None] * du).sum(1)
            if slope > 0:
                ramp = 1.0 + (r - d) / T
                on = ramp > 0
                dens += slope * np.where(on, ramp, 0.0).sum(-1)
                grad += (np.where(on, -slope / T, 0.0)[..., None] * unit_dir).sum(1)
        if len(sh.edge_counts):
            e = edge_values(sh, pts)  # (n, P, K)
            u = sigmoid(e / T)
            o = sigmoid((u.sum(-1) - self._sigma_o_poly) / self.tau)  # (n, P)
            du = np.einsum("npk,pkd->npd", u * (1 - u) / T, sh.normals)
            dens += self._rescale(o).sum(-1)
            grad += ((self._rescale_slope(o) * o * (1 - o) / self.tau)[..., None] * du).sum(1)
            if slope > 0:
                k = e.argmin(-1)  # the edge that sets the depth
                depth = np.take_along_axis(e, k[..., None], -1)[..., 0]
                ramp = 1.0 + depth / T
                on = ramp > 0
                dens += slope * np.where(on, ramp, 0.0).sum(-1)
                nk = sh.normals[np.arange(len(sh.edge_counts))[None], k]  # (n, P, 2)
                grad += (np.where(on, slope / T, 0.0)[..., None] * nk).sum(1)
        return dens, grad

    def _rescale_slope(self, o: Array) -> Array:
        """The derivative of :meth:`_rescale` with respect to ``o``."""
        return np.ones_like(o) if self.floor == 0.0 else np.where(o > self.floor, self.scale, 0.0)

    # -- path terms --------------------------------------------------------------
    def path_coefficient(self, n_nodes: int) -> float:
        """Factor on ``Σ|Δp|²``: ``1/U²`` (map units), 1 (eq. 7 raw) or ``n_seg / D²`` (normalised)."""
        form = self.settings.path_energy
        if form == "raw":
            return 1.0
        if form == "map":
            return 1.0 / self.unit**2
        return (n_nodes - 1) / self.diagonal**2

    def collision_coefficient(self, n_nodes: int) -> float:
        """Factor on each counted node's ``g``: 1 (sum) or 1/count (mean)."""
        if self.settings.collision_energy == "sum":
            return 1.0
        counted = n_nodes if self.settings.endpoints_in_G else max(n_nodes - 2, 1)
        return 1.0 / counted

    def _segment_collision(
        self,
        A: Array,
        B: Array,
        n_nodes: int,
        keep: Array | None = None,
        edge_state: Array | None = None,
        ua: Array | None = None,
        ub: Array | None = None,
    ) -> Array:
        """Each segment's collision term: the mean density over its samples (segments), / n_seg (line): (s,).

        ``keep`` (s, M) and ``edge_state`` (s, P, K), per segment, apply the planner's cutoff; ``ua``, ``ub``
        (s,) the parameters of its ends along the path, for a timing (its samples' in between).
        """
        m = self.samples
        t = (np.arange(m) + 0.5) / m
        timed = self.timing is not None and ua is not None and ub is not None
        us = (ua[:, None] + t[None, :] * (ub - ua)[:, None]) if timed else None  # type: ignore[index,operator]
        if keep is None and edge_state is None and not timed and self.support_index.geo[3] > 0:  # the index's
            pts = (A[:, None, :] + t[None, :, None] * (B - A)[:, None, :]).reshape(-1, 2)  # (s·m, 2)
            sparse = sparse_density(self, pts, self.settings.interior_slope)  # chunks of its own
            assert sparse is not None
            mean = sparse.reshape(len(A), m).mean(axis=1) if len(pts) else np.zeros(len(A))
            return mean if self.settings.collision_energy == "segments" else mean / max(n_nodes - 1, 1)
        mean = np.empty(len(A))
        for part in budget.chunks(len(A), self.point_chunk(m)):  # whole segments, their samples together
            a, b = A[part], B[part]
            pts = (a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]).reshape(-1, 2)  # (s·m, 2)
            k = None if keep is None else np.repeat(keep[part], m, axis=0)
            es = None if edge_state is None else np.repeat(edge_state[part], m, axis=0)
            up = None if us is None else us[part].reshape(-1)
            mean[part] = self._density(pts, k, es, up).reshape(len(a), m).mean(axis=1) if len(pts) else 0.0
        return mean if self.settings.collision_energy == "segments" else mean / max(n_nodes - 1, 1)

    def energies(self, path: Array) -> Energies:
        """Path and collision energies of a whole path, and their weighted total."""
        path = np.asarray(path, dtype=np.float64)
        n = len(path)
        L = self.path_coefficient(n) * float((np.diff(path, axis=0) ** 2).sum())
        if self.shapes.count == 0 or n < 2:
            C = 0.0
        elif self.settings.collision_energy in ("segments", "line"):
            u = node_parameters(n) if self.timing is not None else None
            ua, ub = (None, None) if u is None else (u[:-1], u[1:])
            C = float(self._segment_collision(path[:-1], path[1:], n, None, None, ua, ub).sum())
        else:
            lo, hi = (0, n) if self.settings.endpoints_in_G else (1, n - 1)
            counted = path[lo:hi]
            u = node_parameters(n)[lo:hi] if self.timing is not None else None
            C = self.collision_coefficient(n) * float(self.density(counted, u=u).sum()) if len(counted) else 0.0
        return Energies(total=L + self.settings.collision_weight * C, path=L, collision=C)

    def total(self, path: Array) -> float:
        return self.energies(path).total

    def max_G(self, path: Array) -> float:
        """``max(G)`` for the variable step ``l̂ = max(G)·l0``."""
        lo, hi = (0, len(path)) if self.settings.endpoints_in_G else (1, len(path) - 1)
        counted = path[lo:hi]
        if len(counted) == 0 or self.shapes.count == 0:
            return 0.0
        u = node_parameters(len(path))[lo:hi] if self.timing is not None else None
        return float(self.node_energy(counted, u).max())

    def local_energy(
        self,
        q: Array,
        prev: Array,
        nxt: Array,
        n_nodes: int,
        keep: Array | None = None,
        edge_state: Array | None = None,
        nodes: Array | None = None,
    ) -> NDArray[np.float64]:
        """The part of the total energy that depends on a free node at ``q``.

        ``q``: (..., 2) candidate positions; ``prev``/``nxt``: the node's
        neighbours, broadcast against ``q``.  Moving one node changes only its
        two segments and its own ``g``, so comparing this is comparing totals.
        ``keep`` (..., M) and ``edge_state`` (..., P, K), broadcast against
        ``q``'s leading axes, apply the planner's cutoff (left-out obstacles
        contribute nothing; see :mod:`fds_core.kernel`).  ``nodes``, broadcast against ``q``'s leading axes:
        each candidate's node index, for a timing (its time is its node's).
        """
        s = self.settings
        q, prev, nxt = np.broadcast_arrays(
            np.asarray(q, dtype=np.float64), np.asarray(prev, dtype=np.float64), np.asarray(nxt, dtype=np.float64)
        )
        shape = q.shape[:-1]
        qf, pf, nf = q.reshape(-1, 2), prev.reshape(-1, 2), nxt.reshape(-1, 2)
        kf = esf = None
        count = len(qf)
        if keep is not None:
            kf = np.broadcast_to(keep, (*shape, keep.shape[-1])).reshape(count, keep.shape[-1])
        if edge_state is not None:
            tail = edge_state.shape[-2:]
            esf = np.broadcast_to(edge_state, (*shape, *tail)).reshape(count, *tail)
        e = self.path_coefficient(n_nodes) * (((qf - pf) ** 2).sum(-1) + ((nf - qf) ** 2).sum(-1))
        uq = None
        if self.timing is not None and nodes is not None:
            uq = np.broadcast_to(np.asarray(nodes, dtype=np.float64), shape).reshape(-1) / max(n_nodes - 1, 1)
        if self.shapes.count and s.collision_weight > 0:
            if s.collision_energy in ("segments", "line"):
                k2 = None if kf is None else np.concatenate([kf, kf])
                e2 = None if esf is None else np.concatenate([esf, esf])
                ua = ub = None
                if uq is not None:
                    du = 1.0 / max(n_nodes - 1, 1)
                    ua, ub = np.concatenate([uq - du, uq]), np.concatenate([uq, uq + du])
                A, B = np.concatenate([pf, qf]), np.concatenate([qf, nf])
                both = self._segment_collision(A, B, n_nodes, k2, e2, ua, ub)
                m = len(qf)
                c = both[:m] + both[m:]
            else:
                c = self.collision_coefficient(n_nodes) * self.density(qf, kf, esf, uq)
            e = e + s.collision_weight * c
        return e.reshape(shape)

    def field_grid(self, nx: int, ny: int) -> tuple[Array, Array, Array]:
        """The collision energy ``g`` on a grid over the bounds: (X, Y, G), each (ny, nx), by numpy in chunks
        (:func:`fds_core.surface.grid` evaluates it on the kernel where that is loaded)."""
        b = self.bounds
        X, Y = np.meshgrid(np.linspace(b.xmin, b.xmax, nx), np.linspace(b.ymin, b.ymax, ny))
        pts = np.stack([X.ravel(), Y.ravel()], axis=1)
        return X, Y, self.node_energy(pts).reshape(X.shape)


def energy_gradient(f: EnergyField, path: Array) -> tuple[float, Array]:
    """The total energy of ``path`` and its gradient with respect to every node: (float, (n, 2)).

    Analytic: eq. (7)'s springs, and the collision energy's samples (line: each sample's density gradient
    shared between its segment's two ends by its position ``t``; mean and sum: at the counted nodes).
    """
    s = f.settings
    n = len(path)
    coef = f.path_coefficient(n)
    dp = np.diff(path, axis=0)
    L = coef * float((dp**2).sum())
    grad = np.zeros_like(path)
    grad[:-1] -= 2 * coef * dp
    grad[1:] += 2 * coef * dp
    C = 0.0
    if f.shapes.count and n >= 2:
        w = s.collision_weight
        if f.sampled:
            m = f.samples
            t = (np.arange(m) + 0.5) / m
            A, B = path[:-1], path[1:]
            pts = (A[:, None, :] + t[None, :, None] * (B - A)[:, None, :]).reshape(-1, 2)
            dens, g = f.density_gradient(pts)
            scale = 1.0 / m if s.collision_energy == "segments" else 1.0 / (m * (n - 1))
            C = float(dens.sum() * scale)
            g = g.reshape(n - 1, m, 2) * scale
            grad[:-1] += w * ((1 - t)[None, :, None] * g).sum(1)
            grad[1:] += w * (t[None, :, None] * g).sum(1)
        else:
            lo, hi = (0, n) if s.endpoints_in_G else (1, n - 1)
            if hi > lo:
                dens, g = f.density_gradient(path[lo:hi])
                cc = f.collision_coefficient(n)
                C = cc * float(dens.sum())
                grad[lo:hi] += w * cc * g
    return L + s.collision_weight * C, grad
