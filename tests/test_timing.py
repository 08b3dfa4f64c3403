"""The time-indexed collision energy (``simulation.predict: "time"``): each moving obstacle seen where it will
be when the robot reaches each part of the path, the same on both engines, and what a plan does with it."""

from __future__ import annotations

import numpy as np
import pytest

from fds_core import kernel
from fds_core.dynamics import Simulator, _planning_scene
from fds_core.energy import EnergyField
from fds_core.motion import Motion
from fds_core.scenario import ScenarioError, Simulation, revalidate
from fds_core.search import plan
from fds_core.timing import KNOTS, Placement, Timing, moving_clearance, node_parameters

ENGINES = ["numpy"] + (["numba"] if kernel.HAVE_NUMBA else [])  # the kernel's side only where numba is


def _scene(obstacles: list[dict], **planner: object) -> object:
    return revalidate(
        {
            "name": "timed",
            "bounds": {"xmin": 0, "xmax": 10, "ymin": 0, "ymax": 10},
            "start": [0.5, 0.5],
            "goal": [9.5, 9.5],
            "obstacles": obstacles,
            "planner": {"nodes": 24, **planner},
        }
    )


MIXED = [
    {"type": "circle", "center": [8, 2], "radius": 0.6, "velocity": [-0.1, 0.1]},
    {
        "type": "rectangle",
        "center": [2, 8],
        "size": [1, 0.8],
        "angle": 20,
        "waypoints": [[5, 5], [8, 8]],
        "speed": 0.15,
    },
    {"type": "circle", "center": [3, 6], "radius": 0.5},
]


def _bent(sc: object, n: int = 24) -> np.ndarray:
    path = np.linspace(sc.start, sc.goal, n)  # type: ignore[attr-defined]
    path[1:-1, 0] += 0.4 * np.sin(np.linspace(0, np.pi, n - 2))
    return path


def _reference(sc: object, motion: Motion, t0: float, timing: Timing, path: np.ndarray) -> float:
    """The collision energy sample by sample: each sample's density in the scene with every moving obstacle
    translated to where the timing puts it at that sample's parameter (a static field per sample)."""
    field = EnergyField(sc)  # type: ignore[arg-type]
    m, n = field.samples, len(path)
    t = (np.arange(m) + 0.5) / m
    u = node_parameters(n)
    total = 0.0
    for i in range(n - 1):
        for q in range(m):
            p = path[i] + t[q] * (path[i + 1] - path[i])
            shift = np.zeros((len(motion.obstacles), 2))
            shift[timing.index] = timing.at(np.array([u[i] + t[q] * (u[i + 1] - u[i])]))[:, 0]
            still = [
                ob.model_copy(update={"velocity": (0.0, 0.0), "waypoints": None, "speed": None}) for ob in sc.obstacles
            ]  # type: ignore[attr-defined]
            moved = _planning_scene(sc, still, shift, np.array(sc.start))  # type: ignore[arg-type,attr-defined]
            total += float(EnergyField(moved, None, "numpy").density(p[None])[0]) / m
    return total


def test_time_indexed_energy_is_each_obstacle_where_it_will_be_on_both_engines() -> None:
    sc = _scene(MIXED)
    motion = Motion(sc.obstacles)  # type: ignore[attr-defined]
    path = _bent(sc)
    timing = motion.timing(0.0, path, 0.2)
    assert list(timing.index) == [0, 1] and timing.table.shape == (2, KNOTS, 2)
    want = _reference(sc, motion, 0.0, timing, path)
    assert want > 1.0  # the bent path meets the moving obstacles where they will be
    static = EnergyField(sc, None, "numpy").energies(path).collision  # type: ignore[arg-type]
    assert abs(static - want) > 0.5  # ... and not where they are now
    for engine in ENGINES:
        f = EnergyField(sc, None, engine, timing)  # type: ignore[arg-type]
        assert f.energies(path).collision == pytest.approx(want, rel=1e-9)
    if "numba" in ENGINES:
        from fds_core.kernel import runner

        kf = EnergyField(sc, None, "numba", timing)  # type: ignore[arg-type]
        _, C, _, G = runner.energies(kf, path)
        np_field = EnergyField(sc, None, "numpy", timing)  # type: ignore[arg-type]
        assert C == pytest.approx(want, rel=1e-9) and G == pytest.approx(np_field.max_G(path), rel=1e-9)


def test_local_energies_are_the_path_energy_differences_and_the_engines_plan_alike() -> None:
    sc = _scene(MIXED)
    motion = Motion(sc.obstacles)  # type: ignore[attr-defined]
    path = _bent(sc)
    timing = motion.timing(0.0, path, 0.2)
    f = EnergyField(sc, None, "numpy", timing)  # type: ignore[arg-type]
    i, moved = 9, path.copy()
    moved[i] += [0.05, -0.03]
    local = f.local_energy(np.array([path[i], moved[i]]), path[i - 1], path[i + 1], len(path), nodes=np.array(i))
    assert local[1] - local[0] == pytest.approx(f.total(moved) - f.total(path), rel=1e-9, abs=1e-12)
    results = [plan(sc, path=path, engine=e, timing=timing) for e in ENGINES]  # type: ignore[arg-type]
    for r in results[1:]:
        assert r.iterations == results[0].iterations
        assert np.allclose(r.path, results[0].path, atol=1e-9)
        assert r.final_energy == pytest.approx(results[0].final_energy, rel=1e-9)


def _twice_crossing() -> object:
    """The robot walks (0.5, 5) → (9.5, 5) at 0.2 a step; a circle crosses its line at x = 3 when the robot
    gets there (t ≈ 12.5), loops below it and crosses again at x = 7 when the robot gets there (t ≈ 32.5)."""
    h = float(np.sqrt(5.0))
    return revalidate(
        {
            "name": "twice",
            "bounds": {"xmin": 0, "xmax": 10, "ymin": 0, "ymax": 10},
            "start": [0.5, 5.0],
            "goal": [9.5, 5.0],
            "obstacles": [
                {
                    "type": "circle",
                    "center": [3.0, 8.75],
                    "radius": 0.5,
                    "waypoints": [[3.0, 5.0], [5.0, 5.0 - h], [7.0, 5.0], [7.0, 9.0]],
                    "speed": 0.3,
                }
            ],
            "planner": {"nodes": 32},
            "simulation": {"robot_speed": 0.2},
        }
    )


def test_a_plan_keeps_clear_of_where_the_obstacle_will_be_at_both_crossings() -> None:
    sc = _twice_crossing()
    motion = Motion(sc.obstacles)  # type: ignore[attr-defined]
    straight = np.linspace(sc.start, sc.goal, 32)  # type: ignore[attr-defined]
    shapes, reach, ref = [EnergyField(sc).exact_shapes], motion.reach, motion.ref  # type: ignore[arg-type]
    timing = motion.timing(0.0, straight, 0.2)
    assert moving_clearance(timing, shapes, reach, ref, straight) < 0  # the straight walk is hit
    timed = plan(sc, path=straight, timing=timing)  # type: ignore[arg-type]
    walked = motion.timing(0.0, timed.path, 0.2)
    assert moving_clearance(walked, shapes, reach, ref, timed.path) > 0
    assert timed.collision_free  # measured where the timing puts the obstacle
    # The old reading, one position per obstacle (where the robot comes nearest it): one crossing only.
    shift, _ = motion.predicted(0.0, straight, 0.2)
    still = [ob.model_copy(update={"waypoints": None, "speed": None}) for ob in sc.obstacles]  # type: ignore[attr-defined]
    nearest = plan(_planning_scene(sc, still, shift, np.array(sc.start)), path=straight)  # type: ignore[arg-type,attr-defined]
    walked = motion.timing(0.0, nearest.path, 0.2)
    assert moving_clearance(walked, shapes, reach, ref, nearest.path) < 0


def test_simulation_predict_reads_time_nearest_and_the_old_booleans() -> None:
    assert Simulation().predict == "time"
    assert Simulation(predict=True).predict == "time" and Simulation(predict=False).predict is False
    assert Simulation(predict="nearest").predict == "nearest"
    with pytest.raises(ScenarioError, match="predict"):
        revalidate({**_twice_crossing().model_dump(), "simulation": {"predict": "yes"}})  # type: ignore[attr-defined]


def test_a_timed_run_records_ghosts_along_its_plans() -> None:
    sc = _twice_crossing()
    sim = Simulator(sc)  # type: ignore[arg-type]
    planned = []
    while (st := sim.step()) is not None and len(planned) < 3:
        if st.planned:
            planned.append(st)
    assert planned and all(st.ghosts for st in planned)
    for st in planned:
        assert len(st.predicted) == 1
        for j, t, x, y in st.ghosts:
            assert j == 0 and t >= st.step - 1
            d = Motion(sc.obstacles).centres(t)[0]  # type: ignore[attr-defined]
            assert np.allclose([x, y], d, atol=1e-6)  # where the obstacle will be at that moment


def test_placement_sorts_the_timed_obstacles_among_circles_and_polygons() -> None:
    sc = _scene(MIXED)
    timing = Motion(sc.obstacles).timing(0.0, _bent(sc), 0.2)  # type: ignore[attr-defined]
    f = EnergyField(sc, None, "numpy", timing)  # type: ignore[arg-type]
    placed = Placement.of(timing, f.exact_shapes, f.shapes)
    assert placed.circles == [(0, 0)] and placed.polygons == [(0, 1)] and placed.still.count == 1
    assert np.allclose(placed.still.centers, [[3, 6]]) and placed.moving[1].count == 1
    assert np.allclose(placed.ref, [[8, 2], [2, 8]]) and placed.reach[0] == 0.6
    far = np.array([[0.5, 9.5], [9.5, 0.5]])  # a walk far from both: the clearance against their own shapes
    exact = [EnergyField(_scene([ob])).exact_shapes for ob in MIXED[:2]]  # type: ignore[arg-type]
    from fds_core.geometry import segment_clearance

    want = min(
        float(segment_clearance(e, far[:1] - d[:1], far[1:] - d[1:]).min())
        for e, d in zip(exact, timing.at(np.array([0.0, 1.0])), strict=True)
    )
    assert moving_clearance(timing, placed.moving, placed.reach, placed.ref, far) == pytest.approx(want, rel=1e-12)


class _Scene:
    """Records what :func:`app.panels.dynamic.show_ghosts` draws."""

    def __init__(self) -> None:
        self.drawn: list[str] = []

    def remove_by_name(self, name: str) -> None:
        self.drawn = [d for d in self.drawn if not d.startswith(name)]

    def add_line_segments(self, name: str, *args: object, **kw: object) -> None:
        self.drawn.append(name)


def test_the_browser_draws_a_timed_plans_ghosts_along_it() -> None:
    from app.panels.dynamic import show_ghosts

    sc = _twice_crossing()
    sim = Simulator(sc)  # type: ignore[arg-type]
    st = sim.step()
    assert st is not None and st.planned and len(st.ghosts) >= 2  # the obstacle seen at several moments
    scene = _Scene()
    show_ghosts(scene, EnergyField(sc), sc, st)  # type: ignore[arg-type]
    assert len(scene.drawn) == len(st.ghosts)
    nearest = Simulator(sc.model_copy(update={"simulation": sc.simulation.model_copy(update={"predict": "nearest"})}))  # type: ignore[attr-defined]
    first = nearest.step()
    assert first is not None and first.ghosts == [] and len(first.predicted) == 1
    show_ghosts(scene, EnergyField(sc), sc, first)  # type: ignore[arg-type]
    assert len(scene.drawn) == 1  # one ghost per moving obstacle


@pytest.mark.parametrize(
    "planner",
    [{"cutoff": 4.0}, {"collision_energy": "mean"}, {"collision_energy": "line", "cutoff": 3.0, "support": None}],
    ids=["cutoff", "node-mean", "line-no-support"],
)
def test_the_engines_plan_alike_under_the_cutoff_and_the_other_energies(planner: dict) -> None:
    """Timed obstacles are never left out by the cutoff (the node's box says nothing of where they will be),
    and node energies take their node's time: both engines agree whatever the energy's form."""
    sc = _scene(MIXED, **planner)
    path = _bent(sc)
    timing = Motion(sc.obstacles).timing(0.0, path, 0.2)  # type: ignore[attr-defined]
    f = EnergyField(sc, None, "numpy", timing)  # type: ignore[arg-type]
    assert f.energies(path).collision != pytest.approx(EnergyField(sc, None, "numpy").energies(path).collision)  # type: ignore[arg-type]
    results = [plan(sc, path=path, engine=e, timing=timing) for e in ENGINES]  # type: ignore[arg-type]
    for r in results[1:]:
        assert r.iterations == results[0].iterations
        assert np.allclose(r.path, results[0].path, atol=1e-9)
        assert r.final_energy == pytest.approx(results[0].final_energy, rel=1e-9)
