"""Crowds: generated scenes of many moving obstacles, and ORCA driving the robot through the same scenes.

:func:`crowd_scene` draws a scene from a seed: a square map, the robot from one corner to the other, and
``count`` circles and rectangles shuttling between two random points at 0.25–1.5 times the robot's
speed.  No obstacle's track comes within :data:`KEEP_CLEAR` of the start or the goal, so every scene can
be solved (the robot can always wait at the start) and a failure is the controller's.

:class:`OrcaSimulator` is the same run as :class:`fds_core.dynamics.Simulator` with ORCA (RVO2, PyPI
``pyrvo``, the ``peers`` extra) choosing the robot's velocity each step instead of FDS: the robot is the one
agent ORCA steers toward the goal; each moving obstacle is an agent of its bounding radius whose position
and velocity are set from its script before every step, so it never reacts; still polygons are ORCA
obstacles.  Its steps are checked by the same exact swept clearance (:func:`fds_core.dynamics.swept_clearance`).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from .dynamics import SimulationResult, SteppedRun, StepRecord, disc_clearance, robot_speed
from .geometry import box_vertices, compile_shapes
from .motion import Motion
from .scenario import Obstacle, Scenario, ScenarioError, revalidate

#: No obstacle's track comes nearer than this (map units, beside its own size) to the start or the goal.
KEEP_CLEAR = 1.0
#: Obstacle speeds are drawn in this range of multiples of the robot's speed.
SPEED_RANGE = (0.25, 1.5)
#: The robot's disc in ORCA (a point robot gets this margin), as a fraction of its speed per step.
ORCA_RADIUS = 0.5


def _point_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    d = b - a
    t = 0.0 if not d.any() else float(np.clip(np.dot(p - a, d) / np.dot(d, d), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * d)))


def crowd_scene(
    count: int,
    seed: int,
    size: float = 10.0,
    speed: float = 0.2,
    max_steps: int = 200,
    predict: bool | str = "time",
) -> Scenario:
    """A generated crowd: ``count`` moving circles and rectangles on a ``size`` square, the robot corner to
    corner at ``speed`` per step.  The same arguments give the same scene."""
    if count < 1:
        raise ScenarioError(f"count: a crowd needs at least one obstacle, got {count}")
    if not 0 < speed < size:
        raise ScenarioError(f"speed: must lie in (0, {size:g}) (the map's size), got {speed:g}")
    rng = np.random.default_rng(seed)
    start, goal = np.array([0.05 * size] * 2), np.array([0.95 * size] * 2)
    obstacles: list[dict[str, Any]] = []
    while len(obstacles) < count:
        circle = rng.random() < 0.6
        r = float(rng.uniform(0.025, 0.05) * size)
        half = r if circle else r * math.sqrt(2)
        a, b = rng.uniform(half, size - half, size=(2, 2))
        if min(_point_segment(p, a, b) for p in (start, goal)) < KEEP_CLEAR * size / 10 + half:
            continue
        v = float(rng.uniform(*SPEED_RANGE) * speed)
        legs = math.ceil(max_steps * v / max(float(np.linalg.norm(b - a)), 1e-9)) + 2
        track = [(b if i % 2 == 0 else a).tolist() for i in range(min(legs, 1000))]
        shape: dict[str, Any] = (
            {"type": "circle", "center": a.tolist(), "radius": r}
            if circle
            else {
                "type": "rectangle",
                "center": a.tolist(),
                "size": [1.4 * r, 1.4 * r],
                "angle": float(rng.uniform(0, 90)),
            }
        )
        obstacles.append({**shape, "waypoints": track, "speed": v})
    return revalidate(
        {
            "name": f"crowd-{count}-{seed}",
            "description": f"{count} moving obstacles shuttling between random points (seed {seed})",
            "bounds": {"xmin": 0, "xmax": size, "ymin": 0, "ymax": size},
            "start": start.tolist(),
            "goal": goal.tolist(),
            "obstacles": obstacles,
            "planner": {"nodes": 24},
            "simulation": {"robot_speed": speed, "max_steps": max_steps, "predict": predict},
        }
    )


def _bounding(ob: Obstacle) -> float:
    r = getattr(ob, "radius", None)
    return float(r) if r is not None else ob.extent()


def orca_available() -> bool:
    """Whether ORCA (PyPI ``pyrvo``, the ``peers`` extra) can be imported."""
    import importlib.util

    return importlib.util.find_spec("pyrvo") is not None


def _orca() -> Any:
    try:
        import pyrvo
    except ImportError as e:  # the peers extra
        raise RuntimeError("ORCA needs the 'peers' extra: pip install 'fds-planner[peers]' (PyPI pyrvo)") from e
    return pyrvo


class OrcaSimulator(SteppedRun):
    """The dynamic run with ORCA steering the robot (see the module's docstring); the API of
    :class:`fds_core.dynamics.Simulator`."""

    def __init__(self, sc: Scenario) -> None:
        rvo = _orca()
        self.scenario = sc
        self.speed = robot_speed(sc)
        self.goal = np.array(sc.goal, dtype=np.float64)
        self.robot = np.array(sc.start, dtype=np.float64)
        self.result = SimulationResult(sc.name, self.speed)
        self.result.reached_goal = bool(np.array_equal(self.robot, self.goal))
        v = self.speed
        # time step 1 (the scene's step), neighbours within 10 steps of travel, horizons of 5 steps.
        self._sim = rvo.RVOSimulator(1.0, 10 * v, 20, 5.0, 2.0, ORCA_RADIUS * v, v)
        self._robot = self._sim.add_agent(self.robot.tolist())
        if sc.planner.robot_radius:  # a robot with a size: its disc and the same margin beyond it
            self._sim.set_agent_radius(self._robot, ORCA_RADIUS * v + sc.planner.robot_radius)
        self._moving: list[tuple[int, int]] = []  # (ORCA agent, obstacle index)
        for j, ob in enumerate(sc.obstacles):
            if ob.moving or ob.polygon() is None:
                aid = self._sim.add_agent(list(ob.reference_point()))
                self._sim.set_agent_radius(aid, _bounding(ob))
                self._sim.set_agent_max_speed(aid, 1e9)
                self._moving.append((aid, j))
            else:
                self._sim.add_obstacle([list(p) for p in ob.polygon() or ()])
        for corners in box_vertices(*sc.map_boxes()):  # a map's cells: still obstacles, counter-clockwise
            self._sim.add_obstacle(corners.tolist())
        self._sim.process_obstacles()
        self.motion = Motion(sc.obstacles)
        self._cells = compile_shapes([], sc.map_boxes()) if sc.map is not None else None

    def step(self) -> StepRecord | None:
        if self.done:
            return None
        t0, c0 = time.perf_counter(), time.thread_time()
        sc, k, sim = self.scenario, self.time, self._sim
        for aid, j in self._moving:  # each obstacle where its script has it, moving as its script says
            d0, d1 = self.motion.at(j, np.array([k, k + 1.0]))
            at, vel = self.motion.ref[j] + d0, d1 - d0
            sim.set_agent_position(aid, at.tolist())
            sim.set_agent_velocity(aid, vel.tolist())
            sim.set_agent_pref_velocity(aid, vel.tolist())
        to_goal = self.goal - self.robot
        dist = float(np.linalg.norm(to_goal))
        pref = to_goal if dist <= self.speed else to_goal * (self.speed / dist)
        sim.set_agent_position(self._robot, self.robot.tolist())
        sim.set_agent_pref_velocity(self._robot, pref.tolist())
        sim.do_step()
        spent = (time.perf_counter() - t0) * 1000.0  # ORCA's decision; the check below is the bench's
        cpu = (time.thread_time() - c0) * 1000.0
        p = sim.get_agent_position(self._robot)
        b = sc.bounds
        move = np.array([p.x, p.y]) - self.robot
        length = float(np.linalg.norm(move))
        if length > self.speed:  # RVO2 computes in single precision: no step longer than the robot's speed
            move *= self.speed / length
        new = np.array(
            [min(max(self.robot[0] + move[0], b.xmin), b.xmax), min(max(self.robot[1] + move[1], b.ymin), b.ymax)]
        )
        if float(np.linalg.norm(new - self.goal)) <= 1e-9 * max(b.size, 1.0):
            new = self.goal.copy()
        walked = np.array([self.robot, new])
        walk = walked if np.any(new != self.robot) else self.robot[None, :]
        clearance = disc_clearance(sc, self.motion.swept(float(k), walk), self._cells, walk)
        centres = self.motion.centres(k + 1.0).tolist()
        record = StepRecord(
            step=k + 1,
            iterations=0,
            initial_energy=0.0,
            final_energy=0.0,
            robot=new.tolist(),
            obstacle_centers=centres,
            path=[new.tolist(), self.goal.tolist()],
            walked=walked.tolist(),
            waited=bool(np.array_equal(new, self.robot)),
            clearance=clearance,
            safe=clearance > 0,
            planning_ms=spent,
            cpu_ms=cpu,
        )
        self.robot = new
        self.result.steps.append(record)
        self.result.reached_goal = bool(np.array_equal(new, self.goal))
        self.result.elapsed_ms += record.planning_ms
        return record


def run(sc: Scenario, controller: str = "fds") -> SimulationResult:
    """The whole run of ``sc`` by ``controller`` (``fds`` or ``orca``)."""
    from .dynamics import Simulator

    if controller not in ("fds", "orca"):
        raise ScenarioError(f"controller: 'fds' or 'orca', got {controller!r}")
    sim: Simulator | OrcaSimulator = Simulator(sc) if controller == "fds" else OrcaSimulator(sc)
    if np.array_equal(sim.robot, sim.goal):
        sim.result.reached_goal = True
    while sim.step() is not None:
        pass
    return sim.result
