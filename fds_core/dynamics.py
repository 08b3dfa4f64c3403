"""Dynamic environments (paper §3.3): obstacles move, the robot advances and replans each time step.

Time is counted in steps.  At step ``k`` (from 0) the obstacles stand where
their motion puts them at time ``k`` (:func:`obstacle_at`).  The robot plans
from where it stands to the goal — warm-started from the rest of its
previous plan, re-spaced to the same number of nodes, so a step where little
changed costs few iterations — then moves along the new plan by
``robot_speed`` (arc length), or reaches the goal exactly if it is nearer
than that, while the obstacles move on to where they are at time ``k + 1``.

With prediction (``simulation.predict``, the default) the robot first looks
along the paths it has: the straight line to the goal, then the rest of its
last plan.  The first that, walked at its speed, keeps clear of every moving
obstacle where that obstacle will be at each moment of the next
:data:`AHEAD_STEPS` steps (a time-indexed check, :meth:`Motion.clearance_ahead`)
is walked on without planning (the step records 0 iterations and
``planned: false``).  Only when neither is clear does it plan, against the
obstacles predicted along the plan.  This keeps the robot on one route
instead of switching side at every step, and most steps cost no plan.
After choosing its move it also looks :data:`EVADE_STEPS` steps past it: if
an obstacle would run into it there, whether it walks on or stands, it steps
aside instead, to whichever clear side step stays clearest.

Safety is exact geometry, swept between steps: obstacles only translate, so
in an obstacle's own frame the robot's motion during a step is a polyline
(breaking where the robot turns a corner of its plan or the obstacle a
corner of its waypoints), and its clearance is the exact clearance of that
polyline.  If the full step would touch an obstacle the robot tries half and
a quarter of it; if none is safe, or the new plan itself runs through an
obstacle (no way through: one parked on the goal), the robot waits, and the
step says so.  Cornered — no move along the plan and no wait is safe, an
obstacle running into it — it steps aside, in whichever of eight directions
keeps the largest clearance; a step that is still not clear is reported
unsafe.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .engines import Engine
from .geometry import Array, Shapes, compile_shapes, segment_clearance
from .motion import Motion, obstacle_at
from .motion import displacement as displacement  # re-exported: where callers look
from .motion import displacements as displacements
from .result import PlanResult
from .scenario import Obstacle, Scenario, revalidate
from .search import plan
from .text import Progress
from .timing import Timing, node_parameters


def scenario_at(sc: Scenario, t: float, start: Array | None = None) -> Scenario:
    """The scenario with every obstacle where it is at time ``t``, planning from ``start``."""
    data = sc.model_dump()
    data["obstacles"] = [obstacle_at(ob, t).model_dump() for ob in sc.obstacles]
    if start is not None:
        data["start"] = [float(start[0]), float(start[1])]
    return revalidate(data)


def _planning_scene(sc: Scenario, still: list[Obstacle], shift: Array, start: Array) -> Scenario:
    """``sc`` with each obstacle (``still``: its copy without motion) moved by ``shift``, planning from
    ``start``: what the planner sees (built without validating again: every value comes from ``sc``'s)."""
    obstacles = [
        ob if not d.any() else ob.translated(float(d[0]), float(d[1])) for ob, d in zip(still, shift, strict=True)
    ]
    return sc.model_copy(update={"obstacles": obstacles, "start": (float(start[0]), float(start[1]))})


def respace(path: Array, nodes: int) -> Array:
    """``nodes`` points evenly spaced by arc length along the polyline ``path`` (ends kept)."""
    path = np.asarray(path, dtype=np.float64)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] == 0:
        return np.repeat(path[:1], nodes, axis=0)
    target = np.linspace(0.0, s[-1], nodes)
    out = np.stack([np.interp(target, s, path[:, 0]), np.interp(target, s, path[:, 1])], axis=1)
    out[0], out[-1] = path[0], path[-1]
    return out


def advance(path: Array, distance: float) -> tuple[Array, Array]:
    """Walk ``distance`` along ``path``: (the polyline walked, from path[0] to the end point; the rest of the path)."""
    path = np.asarray(path, dtype=np.float64)
    walked = [path[0]]
    left = distance
    for i in range(len(path) - 1):
        a, b = path[i], path[i + 1]
        leg = float(np.linalg.norm(b - a))
        if left < leg:
            end = a + (b - a) * (left / leg)
            walked.append(end)
            return np.array(walked), np.vstack([end, path[i + 1 :]])
        left -= leg
        walked.append(b)
    return np.array(walked), path[-1:].copy()


def swept_clearance(sc: Scenario, t0: float, walked: Array) -> float:
    """Exact minimum clearance between the robot walking ``walked`` during [t0, t0 + 1] and every obstacle
    (:meth:`fds_core.motion.Motion.swept`) and the map's cells, less the robot's radius: > 0 when its disc
    keeps clear."""
    cells = compile_shapes([], sc.map_boxes()) if sc.map is not None else None
    return disc_clearance(sc, Motion(sc.obstacles).swept(t0, walked), cells, walked)


def disc_clearance(sc: Scenario, moving: float, cells: Shapes | None, walked: Array) -> float:
    """The robot's clearance over a step: ``moving`` (the moving obstacles' swept clearance) and the map's
    ``cells``, which stand still (the walked polyline against them), less the robot's radius."""
    best = moving
    if cells is not None:
        w = np.asarray(walked, dtype=np.float64).reshape(-1, 2)
        pts = w if len(w) > 1 else np.vstack([w, w])
        best = min(best, float(segment_clearance(cells, pts[:-1], pts[1:]).min()))
    return best - sc.planner.robot_radius


@dataclass
class StepRecord:
    step: int  # from 1
    iterations: int
    initial_energy: float
    final_energy: float
    robot: list[float]  # after the step
    obstacle_centers: list[list[float]]  # after the step
    path: list[list[float]]  # the plan made at this step
    walked: list[list[float]]  # the robot's motion during this step, a polyline
    waited: bool
    clearance: float  # swept, during this step
    safe: bool
    planning_ms: float
    predicted: list[list[float]] = field(default_factory=list)  # the centres planned against (prediction)
    #: With ``predict: "time"``: where the plan saw the obstacles along it, [obstacle, time, x, y] rows.
    ghosts: list[list[float]] = field(default_factory=list)
    planned: bool = True  # False: the robot walked on along a path it had, found clear ahead (prediction)
    cpu_ms: float = 0.0  # planning_ms in the stepping thread's CPU time


@dataclass
class SimulationResult:
    scenario: str
    robot_speed: float
    steps: list[StepRecord] = field(default_factory=list)
    reached_goal: bool = False
    elapsed_ms: float = 0.0

    @property
    def min_clearance(self) -> float:
        return min((s.clearance for s in self.steps), default=math.inf)

    @property
    def waits(self) -> int:
        return sum(s.waited for s in self.steps)

    def summary(self) -> dict[str, Any]:
        """The JSON object of ``fds simulate --json``."""
        return {
            "scenario": self.scenario,
            "reached_goal": self.reached_goal,
            "robot_speed": self.robot_speed,
            "min_clearance": self.min_clearance if math.isfinite(self.min_clearance) else None,
            "collision_free": all(s.safe for s in self.steps),
            "waits": self.waits,
            "elapsed_ms": self.elapsed_ms,
            "steps": [s.__dict__ for s in self.steps],
        }


#: How many times a step's plan may be made against the obstacles predicted from its own timing.
PREDICTION_PASSES = 2
#: With prediction, a path the robot has already (the straight line to the goal, else the rest of its last
#: plan) is walked on without planning while, walked at the robot's speed for this many steps, it keeps
#: clear of every obstacle where it will be then (:meth:`Motion.clearance_ahead`) ...
AHEAD_STEPS = 30.0
#: ... by at least this fraction of ``T``.
AHEAD_MARGIN = 0.25
#: A plan is made again against its own timing only if, walked, it comes nearer than that within this
#: many steps (the robot replans at the next step anyway).
RECHECK_STEPS = 5.0
#: A time-indexed plan is timed as if the robot walked it at this fraction of its speed: it seldom makes all
#: of it along a plan (shorter steps, side steps, waits, plans that bend as the crowd moves), and an
#: obstacle it reaches a little later than a full-speed walk would is one the plan must still avoid.
#: Measured on 36 crowd scenes of 50 obstacles (seeds 0-35): median steps 77.5 at 1.0 (one unsafe run), 76 at
#: 0.9 (none); the nearest reading 83.  (The roadmap's view at 0.9 as well: 76.5, and more steps planning.)
TIMING_PACE = 0.9
#: With prediction, a move after which the robot would be run into within this many steps, whether it
#: walks on along its plan or stands, gives way to the side step that keeps it clearest over them.
EVADE_STEPS = 3.0


def _clamp(sc: Scenario, p: Array) -> Array:
    b = sc.bounds
    return np.array([min(max(p[0], b.xmin), b.xmax), min(max(p[1], b.ymin), b.ymax)])


def robot_speed(sc: Scenario) -> float:
    return sc.simulation.robot_speed if sc.simulation.robot_speed is not None else sc.bounds.size / 20.0


class SteppedRun:
    """What a dynamic run answers whoever steers the robot (FDS here, ORCA in :mod:`fds_core.crowds`)."""

    scenario: Scenario
    result: SimulationResult

    @property
    def time(self) -> int:
        """Steps taken so far: the obstacles stand where they are at this time."""
        return len(self.result.steps)

    @property
    def done(self) -> bool:
        return self.result.reached_goal or self.time >= self.scenario.simulation.max_steps


class Simulator(SteppedRun):
    """The dynamic run one step at a time (the visualiser plays it; :func:`simulate` runs it through)."""

    def __init__(self, sc: Scenario, engine: Engine | None = None) -> None:
        self.scenario = sc
        self.engine = engine  # every step's plan runs on it (None: the process's default)
        self.speed = robot_speed(sc)
        self.goal = np.array(sc.goal, dtype=np.float64)
        self.robot = np.array(sc.start, dtype=np.float64)
        self.ahead: Array | None = None  # the rest of the previous plan, from the robot on
        self.result = SimulationResult(sc.name, self.speed)
        self.motion = Motion(sc.obstacles)
        self._cells = compile_shapes([], sc.map_boxes()) if sc.map is not None else None  # the map's, still
        self._still = [
            ob.model_copy(update={"velocity": (0.0, 0.0), "waypoints": None, "speed": None}) for ob in sc.obstacles
        ]
        fixed = [ob for ob in sc.obstacles if not ob.moving]
        self._fixed = compile_shapes(fixed, sc.map_boxes()) if fixed or sc.map is not None else None
        self._predicting = bool(sc.simulation.predict) and any(self.motion.moving)
        self._margin = AHEAD_MARGIN * sc.planner.resolved(sc.bounds).T
        self._ghosts: tuple[list[list[float]], list[list[float]]] = ([], [])

    def _swept(self, t0: float, walked: Array) -> float:
        """The robot's exact clearance walking ``walked`` during [t0, t0 + 1]: the moving obstacles' swept
        clearance and the map's cells, less its radius (:func:`swept_clearance`)."""
        return disc_clearance(self.scenario, self.motion.swept(t0, walked), self._cells, walked)

    def _clear_ahead(self, k: float, path: Array, steps: float) -> float:
        """How clear the robot keeps walking ``path`` from time ``k`` at its speed for ``steps`` steps: a lower
        bound against the moving obstacles where they will be (:meth:`Motion.clearance_ahead`), the exact
        clearance of the whole path against the still ones and the map's cells, less the robot's radius."""
        best = self.motion.clearance_ahead(k, path, self.speed, steps)
        if self._fixed is not None:
            best = min(best, float(segment_clearance(self._fixed, path[:-1], path[1:]).min(initial=math.inf)))
        return best - self.scenario.planner.robot_radius

    def _walk_on(self, k: float, robot: Array) -> Array | None:
        """With prediction, the path the robot walks on without planning: the straight line to the goal, else
        the rest of its last plan, the first that keeps :data:`AHEAD_MARGIN`·T clear for :data:`AHEAD_STEPS`
        steps (:meth:`_clear_ahead`); ``None``: plan."""
        if not self._predicting:
            return None
        options = [np.array([robot, self.goal])]
        if self.ahead is not None and len(self.ahead) >= 2:
            options.append(self.ahead)
        for path in options:
            if self._clear_ahead(k, path, AHEAD_STEPS) > self._margin:
                return path
        return None

    def _plan(self, k: float, robot: Array, warm: Array | None) -> tuple[PlanResult, int, float, list[list[float]]]:
        """The step's plan from ``robot`` at time ``k``: (the plan, its iterations, its initial energy, the
        predicted centres it planned against — empty when it planned against the obstacles now).

        With prediction, each moving obstacle stands where it will be when the robot, walking the warm
        start (or the straight line) at its speed, comes nearest it (:meth:`Motion.predicted`); if the
        plan's own timing moves any of them by more than ``T`` and, walked, it would not keep clear for
        :data:`RECHECK_STEPS` steps, the plan is made again from itself.
        """
        sc, motion = self.scenario, self.motion
        if not self._predicting:
            now = motion.shifts(np.array([k]))[:, 0]
            result = plan(_planning_scene(sc, self._still, now, robot), path=warm, engine=self.engine)
            return result, result.iterations, result.initial_energy, []
        guide = warm if warm is not None else np.array([robot, self.goal])
        if sc.simulation.predict == "time":
            return self._plan_timed(k, robot, warm, guide)
        shift, _ = motion.predicted(k, guide, self.speed)
        result = plan(_planning_scene(sc, self._still, shift, robot), path=warm, engine=self.engine)
        iterations, initial = result.iterations, result.initial_energy
        for _ in range(PREDICTION_PASSES - 1):
            if result.collision_free and self._clear_ahead(k, result.path, RECHECK_STEPS) > 0:
                break
            again, _ = motion.predicted(k, result.path, self.speed)
            if float(np.linalg.norm(again - shift, axis=1).max()) <= result.settings["T"]:
                break
            shift = again
            result = plan(_planning_scene(sc, self._still, shift, robot), path=result.path, engine=self.engine)
            iterations += result.iterations
        return result, iterations, initial, (motion.ref + shift).tolist()

    def _plan_timed(
        self, k: float, robot: Array, warm: Array | None, guide: Array
    ) -> tuple[PlanResult, int, float, list[list[float]]]:
        """:meth:`_plan` with a time-indexed energy: each moving obstacle seen where it will be when the robot,
        walking the path at its speed from time ``k``, reaches each part of it (:meth:`Motion.timing`), timed
        on the warm start (or the straight line); if the plan's own timing moves any of them by more than
        ``T`` and, walked, it would not keep clear for :data:`RECHECK_STEPS` steps, made again timed on itself."""
        sc, motion = self.scenario, self.motion
        now = motion.shifts(np.array([k]))[:, 0]
        scene = _planning_scene(sc, self._still, now, robot)
        timing = self._timing(k, guide, now)
        result = plan(scene, path=warm, engine=self.engine, timing=timing)
        iterations, initial = result.iterations, result.initial_energy
        for _ in range(PREDICTION_PASSES - 1):
            if result.collision_free and self._clear_ahead(k, result.path, RECHECK_STEPS) > 0:
                break
            again = self._timing(k, result.path, now)
            if float(np.linalg.norm(again.table - timing.table, axis=-1).max()) <= result.settings["T"]:
                break
            timing = again
            result = plan(scene, path=result.path, engine=self.engine, timing=timing)
            iterations += result.iterations
        self._ghosts = ghosts_along(motion, k, now, timing, result.path, result.settings["T"])
        return result, iterations, initial, self._ghosts[0]

    def _timing(self, k: float, path: Array, now: Array) -> Timing:
        """The moving obstacles along ``path`` from time ``k`` (:meth:`Motion.timing`); the global stage's
        roadmap, should the plan need it, sees each where the robot, at its speed, comes nearest it
        (:meth:`Motion.predicted`); the energy's timing is at :data:`TIMING_PACE` of that speed."""
        pace = TIMING_PACE * self.speed
        timing = self.motion.timing(k, path, pace)
        shift, _ = self.motion.predicted(k, path, self.speed)
        return Timing(timing.index, timing.table, (shift - now)[timing.index], timing.span)

    def _move(self, k: float, robot: Array, path: Array, usable: bool) -> tuple[bool, float, Array, Array]:
        """The step's move along ``path`` from ``robot`` at time ``k``: (waited, its swept clearance, the
        polyline walked, the rest of the path)."""
        sc, speed = self.scenario, self.speed
        # The full step along the plan; if it would touch an obstacle, a shorter one; else wait.  Never
        # follow a plan that has no way through (an obstacle parked on the goal): wait if that is safe.
        best: tuple[float, float, Array, Array] | None = None
        for fraction in [1.0, 0.5, 0.25] if usable else []:
            w, r_ = advance(path, fraction * speed)
            c = self._swept(k, w)
            if best is None or c > best[1]:
                best = (fraction, c, w, r_)
            if c > 0:
                break
        staying = self._swept(k, robot[None, :])
        if best is None or (best[1] <= 0 and staying > best[1]):
            waited, clearance, walked, rest = True, staying, robot[None, :], path.copy()
        else:
            waited, clearance, walked, rest = False, best[1], best[2], best[3]
        if clearance <= 0:  # cornered: step aside, in whichever of eight directions keeps clearest
            for angle in np.arange(8) * np.pi / 4:
                to = _clamp(sc, robot + speed * np.array([np.cos(angle), np.sin(angle)]))
                w = np.array([robot, to])
                c = self._swept(k, w)
                if c > clearance:
                    waited, clearance, walked, rest = False, c, w, np.vstack([to, path[1:]])
        if self._predicting:
            waited, clearance, walked, rest = self._evade(k, robot, path, (waited, clearance, walked, rest))
        return waited, clearance, walked, rest

    def _after(self, k: float, walked: Array, rest: Array) -> float:
        """How clear the robot stays for :data:`EVADE_STEPS` steps after the move ``walked`` during step
        ``k``: walking on along ``rest`` or standing, whichever keeps clearer (moving obstacles)."""
        at = walked[-1:]
        stand = self.motion.clearance_ahead(k + 1.0, at, self.speed, EVADE_STEPS, hold=True)
        if len(rest) < 2:
            return stand
        on = np.vstack([at, rest[1:]])
        return max(stand, self.motion.clearance_ahead(k + 1.0, on, self.speed, EVADE_STEPS))

    def _evade(
        self, k: float, robot: Array, path: Array, move: tuple[bool, float, Array, Array]
    ) -> tuple[bool, float, Array, Array]:
        """``move``, or a side step if after ``move`` an obstacle would run into the robot within
        :data:`EVADE_STEPS` steps (:meth:`_after`): of the moves in eight directions, at full and half speed,
        that keep clear during this step, the one that stays clearest after it (none better: ``move``)."""
        radius = self.scenario.planner.robot_radius
        score = self._after(k, move[2], move[3])
        if move[1] <= 0 or score - radius > 0:
            return move
        best = move
        for reach in (1.0, 0.5):
            for angle in np.arange(8) * np.pi / 4:
                to = _clamp(self.scenario, robot + reach * self.speed * np.array([np.cos(angle), np.sin(angle)]))
                w = np.array([robot, to])
                c = self._swept(k, w)
                if c <= 0:
                    continue
                rest = np.vstack([to, path[1:]]) if len(path) > 1 else to[None, :]
                after = self._after(k, w, rest)
                if after > score:
                    best, score = (False, c, w, rest), after
        return best

    def step(self) -> StepRecord | None:
        """Plan (or, with prediction, walk on along a path found clear ahead), move, record; ``None`` once
        the goal is reached or the steps run out."""
        if self.done:
            return None
        t0, c0 = time.perf_counter(), time.thread_time()
        sc, goal, robot, k = self.scenario, self.goal, self.robot, self.time
        warm = respace(self.ahead, sc.planner.nodes) if self.ahead is not None and len(self.ahead) >= 2 else None
        on = self._walk_on(float(k), robot)
        ghosts: list[list[float]] = []
        self._ghosts = ([], [])
        if on is not None:
            path, usable, iterations, initial_energy, final_energy = on, True, 0, 0.0, 0.0
        else:
            result, iterations, initial_energy, ghosts = self._plan(float(k), robot, warm)
            path, usable, final_energy = result.path, result.collision_free, result.final_energy
        waited, clearance, walked, rest = self._move(float(k), robot, path, usable)
        if not waited:
            robot = walked[-1].copy()
            if len(rest) == 1:  # the plan's end: the goal, exactly
                robot = goal.copy()
        self.robot = robot
        self.ahead = np.vstack([robot, rest[1:]]) if len(rest) > 1 else np.array([robot, goal])
        record = StepRecord(
            step=k + 1,
            iterations=iterations,
            initial_energy=initial_energy,
            final_energy=final_energy,
            robot=robot.tolist(),
            obstacle_centers=self.motion.centres(k + 1.0).tolist(),
            path=np.asarray(path).tolist(),
            walked=np.asarray(walked).tolist(),
            waited=waited,
            clearance=clearance,
            safe=clearance > 0,
            planning_ms=(time.perf_counter() - t0) * 1000.0,
            predicted=ghosts,
            ghosts=self._ghosts[1],
            planned=on is None,
            cpu_ms=(time.thread_time() - c0) * 1000.0,
        )
        self.result.steps.append(record)
        self.result.reached_goal = bool(np.linalg.norm(goal - robot) == 0)
        self.result.elapsed_ms += (time.perf_counter() - t0) * 1000.0
        return record


#: With ``predict: "time"``, the record keeps at most this many ghosts of an obstacle along the plan, of
#: those where it comes within :data:`GHOST_NEAR`·T of the robot's place on the plan at that moment.
GHOSTS_PER_OBSTACLE = 3
GHOST_NEAR = 6.0


def ghosts_along(
    motion: Motion, k: float, now: Array, timing: Timing, path: Array, T: float
) -> tuple[list[list[float]], list[list[float]]]:
    """Where a timed plan saw the obstacles: (each one's centre at the node where it comes nearest the robot,
    as ``predicted``; [obstacle, time, x, y] rows at the nodes' times where it comes near, thinned to
    :data:`GHOSTS_PER_OBSTACLE` per obstacle)."""
    u = node_parameters(len(path))
    when = k + u * timing.span
    rows = timing.index
    centres = (motion.ref + now)[rows][:, None, :] + timing.at(u)  # (V, n, 2)
    gap = np.linalg.norm(centres - path[None], axis=-1) - motion.reach[rows][:, None]
    predicted = (motion.ref + now).copy()
    nearest = gap.argmin(axis=1)
    predicted[rows] = centres[np.arange(len(rows)), nearest]
    out: list[list[float]] = []
    for v, j in enumerate(rows.tolist()):
        near = np.flatnonzero(gap[v] < GHOST_NEAR * T)
        if len(near) > GHOSTS_PER_OBSTACLE:
            near = near[np.linspace(0, len(near) - 1, GHOSTS_PER_OBSTACLE).round().astype(int)]
        out.extend([float(j), float(when[i]), *centres[v, i].tolist()] for i in near)
    return predicted.tolist(), out


def simulate(sc: Scenario, progress: Progress = None, engine: Engine | None = None) -> SimulationResult:
    """Run the robot from start to goal among the moving obstacles (see the module's docstring); each step
    plans on ``engine`` (``None``: the process's default).  ORCA steering instead: :func:`fds_core.crowds.run`."""
    sim = Simulator(sc, engine)
    if np.linalg.norm(sim.goal - sim.robot) == 0:
        sim.result.reached_goal = True
    while (st := sim.step()) is not None:
        if progress is not None:
            progress(f"simulate: step {st.step}: {st.iterations} iterations, clearance {st.clearance:.3f}")
    return sim.result


def table1_csv(result: SimulationResult) -> str:
    """The run as the paper's Table 1, plus where the robot was and how clear: CSV text."""
    lines = ["step,iterations,initial_energy,final_energy,robot_x,robot_y,clearance,waited"]
    for s in result.steps:
        lines.append(
            f"{s.step},{s.iterations},{s.initial_energy:.6f},{s.final_energy:.6f},"
            f"{s.robot[0]:.6f},{s.robot[1]:.6f},{s.clearance:.6f},{int(s.waited)}"
        )
    return "\n".join(lines) + "\n"
