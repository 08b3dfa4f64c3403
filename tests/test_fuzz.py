"""Fuzzing, by hypothesis: random input at the scenario loader, random valid scenarios at the planner.

* The loader (``parse_scenario_text``, ``load_scenario``) gets random JSON values (NaN and infinities among
  the numbers, keys close to the real ones), valid scenarios with one part broken, and random bytes: it
  either returns a :class:`Scenario` or raises :class:`ScenarioError` with one line naming the field, and
  nothing else ever escapes.
* The planner gets random valid scenarios (any map size and place, 0–4 obstacles of each kind, 3–30 nodes,
  at most 200 iterations, any reading of the paper): it never yields NaN, never leaves the bounds, stops
  within ``max_iterations``, and reports the clearance of exact geometry — checked against
  ``fds_core.geometry`` and against a separate computation written here.

Example counts follow the ``fds`` hypothesis profile (tests/conftest.py; the loader's cheap tests run more);
``FDS_HYPOTHESIS_PROFILE=stress`` runs many more.
"""

from __future__ import annotations

import itertools
import json
import math
import re
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, reject, settings
from hypothesis import strategies as st

from fds_core.geometry import compile_shapes, path_clearance
from fds_core.scenario import (
    MAX_FILE_BYTES,
    Circle,
    Polygon,
    Rectangle,
    Scenario,
    ScenarioError,
    load_scenario,
    parse_scenario_text,
)
from fds_core.search import plan

PROFILE_EXAMPLES = settings().max_examples  # the profile loaded by conftest.py
LOADER_EXAMPLES = max(150, PROFILE_EXAMPLES)
#: An error names where it is: ``field.sub[3].leaf: message`` (or the file / ``scenario`` itself).
ERROR_LINE = re.compile(r"^[^\x00-\x1f\x7f]+?: \S[^\x00-\x1f\x7f]*$")
#: Text without control characters (see test_control_characters_in_a_key_stay_out_of_the_error_line).
printable = st.text(st.characters(blacklist_categories=("Cc", "Cs")), max_size=12)

# -- random JSON --------------------------------------------------------------------------------------

REAL_KEYS = [
    "name",
    "description",
    "bounds",
    "xmin",
    "xmax",
    "ymin",
    "ymax",
    "start",
    "goal",
    "obstacles",
    "type",
    "circle",
    "rectangle",
    "polygon",
    "center",
    "radius",
    "size",
    "angle",
    "vertices",
    "velocity",
    "waypoints",
    "speed",
    "planner",
    "nodes",
    "T",
    "step_mode",
    "step",
    "l0",
    "max_iterations",
    "tolerance",
    "collision_weight",
    "circle_form",
    "simulation",
    "max_steps",
]


def near_keys() -> st.SearchStrategy[str]:
    """Real keys, near misses of them (case, a letter more or less), and any text."""
    real = st.sampled_from(REAL_KEYS)
    return st.one_of(
        real,
        real.map(str.upper),
        real.map(lambda k: k[:-1]),
        real.map(lambda k: k + "s"),
        real.map(lambda k: " " + k),
        printable,
    )


numbers = st.one_of(
    st.integers(-(10**30), 10**30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -0.0, 1e6, 1e6 + 1, -1e6 - 1, 1e308, 5e-324, 2**63, 5000, 5001, 100_000, 100_001]),
)
leaves = st.one_of(st.none(), st.booleans(), numbers, printable, st.sampled_from(REAL_KEYS))
json_values = st.recursive(
    leaves,
    lambda inner: st.one_of(
        st.lists(inner, max_size=6),
        st.dictionaries(near_keys(), inner, max_size=6),
    ),
    max_leaves=40,
)


def valid_dict() -> dict[str, Any]:
    return {
        "name": "fuzz",
        "bounds": {"xmin": 0, "xmax": 10, "ymin": 0, "ymax": 10},
        "start": [0, 0],
        "goal": [10, 10],
        "obstacles": [
            {"type": "circle", "center": [5, 5], "radius": 2, "velocity": [0, 0]},
            {"type": "rectangle", "center": [3, 7], "size": [2, 1], "angle": 30},
            {"type": "polygon", "vertices": [[6, 1], [8, 1], [7, 2.5]]},
        ],
        "planner": {"nodes": 40, "T": 1.0, "step_mode": "fixed", "step": 0.05, "l0": 1.0, "max_iterations": 2000},
        "simulation": {"max_steps": 10},
    }


def _paths(value: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every place in a JSON value (the root excluded)."""
    out = []
    if isinstance(value, dict):
        for k, v in value.items():
            out.append((*prefix, k))
            out += _paths(v, (*prefix, k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            out.append((*prefix, i))
            out += _paths(v, (*prefix, i))
    return out


@st.composite
def broken_scenarios(draw: st.DrawFn) -> Any:
    """A valid scenario with one to three places replaced by random JSON, deleted, or given a stray key."""
    data = valid_dict()
    for _ in range(draw(st.integers(1, 3))):
        places = _paths(data)
        where = draw(st.sampled_from(places))
        parent: Any = data
        for part in where[:-1]:
            parent = parent[part]
        action = draw(st.sampled_from(["replace", "delete", "extra"]))
        if action == "replace":
            parent[where[-1]] = draw(json_values)
        elif action == "delete":
            del parent[where[-1]]
        elif isinstance(parent, dict):
            parent[draw(near_keys())] = draw(json_values)
    return data


def check_outcome(text: str | bytes) -> Scenario | None:
    """The loader's contract: a Scenario, or a ScenarioError of one line naming where; nothing else."""
    try:
        sc = parse_scenario_text(text, source="fuzz.json")
    except ScenarioError as e:
        msg = str(e)
        assert msg and "\n" not in msg, repr(msg)
        assert ERROR_LINE.match(msg), repr(msg)
        assert "Traceback" not in msg
        return None
    assert isinstance(sc, Scenario)
    # What it accepted is within the caps and finite, and survives a round trip unchanged.
    again = parse_scenario_text(sc.model_dump_json())
    assert again == sc
    nums = [v for v in _numbers(sc.model_dump())]
    assert all(math.isfinite(v) and abs(v) <= 1e6 for v in nums if not isinstance(v, bool)), nums
    return sc


def _numbers(value: Any) -> list[float]:
    if isinstance(value, dict):
        return [x for v in value.values() for x in _numbers(v)]
    if isinstance(value, list | tuple):
        return [x for v in value for x in _numbers(v)]
    if isinstance(value, int | float) and not isinstance(value, bool):
        # Counts (nodes, max_iterations, max_steps, ...) are capped by their own fields; coordinates by 1e6.
        return [float(value)] if isinstance(value, float) else []
    return []


@settings(max_examples=LOADER_EXAMPLES)
@given(value=json_values)
@example(value=float("nan"))
@example(value=[1, 2])
@example(value={"bounds": {"xmin": float("nan"), "xmax": 1, "ymin": 0, "ymax": 1}, "start": [0, 0], "goal": [1, 1]})
def test_random_json_gives_a_scenario_or_a_scenario_error(value: Any) -> None:
    check_outcome(json.dumps(value))


@settings(max_examples=LOADER_EXAMPLES)
@given(value=broken_scenarios())
def test_a_valid_scenario_broken_in_places_gives_a_scenario_or_a_scenario_error(value: Any) -> None:
    check_outcome(json.dumps(value))


@settings(max_examples=LOADER_EXAMPLES)
@given(blob=st.binary(max_size=300), cut=st.integers(0, 400))
@example(blob=b"\xff\xfe", cut=0)
@example(blob=b"", cut=0)
def test_random_bytes_and_truncated_files_give_a_scenario_or_a_scenario_error(blob: bytes, cut: int) -> None:
    check_outcome(blob)
    good = json.dumps(valid_dict()).encode()
    check_outcome(good[:cut])  # a file cut short anywhere
    check_outcome(good[:cut] + blob)  # ... or with garbage after


@settings(max_examples=max(40, PROFILE_EXAMPLES), suppress_health_check=[HealthCheck.too_slow])
@given(value=st.one_of(json_values, broken_scenarios()), pad=st.integers(0, 3))
def test_random_files_through_load_scenario(value: Any, pad: int) -> None:
    """The same through ``load_scenario`` on a real file, the way ``fds plan FILE`` and ``--scenario`` read."""
    text = json.dumps(value) + " " * pad
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "random.json"
        path.write_text(text)
        try:
            load_scenario(str(path))
        except ScenarioError as e:
            assert ERROR_LINE.match(str(e)) and "\n" not in str(e), str(e)
            assert d not in str(e), "an error names the file, not the folder it is in"


@pytest.mark.parametrize("key", ["a\nb", "\x1b[2Jx", "tab\there"])
def test_control_characters_in_a_key_stay_out_of_the_error_line(key: str) -> None:
    data = valid_dict()
    data[key] = 1
    with pytest.raises(ScenarioError) as e:  # an unknown field is an error: it must be raised, on one line
        parse_scenario_text(json.dumps(data))
    assert ERROR_LINE.match(str(e.value)), repr(str(e.value))
    data = valid_dict()
    data["obstacles"][0]["type"] = key
    with pytest.raises(ScenarioError) as e:
        parse_scenario_text(json.dumps(data))
    assert ERROR_LINE.match(str(e.value)), repr(str(e.value))


def test_the_size_cap_holds_for_text_and_bytes() -> None:
    body = json.dumps(valid_dict())
    big = body[:-1] + ', "description": "' + "x" * MAX_FILE_BYTES + '"}'
    for blob in (big, big.encode()):
        try:
            parse_scenario_text(blob)
        except ScenarioError as e:
            assert "larger than" in str(e)
        else:
            raise AssertionError("a file over the cap was accepted")


# -- random valid scenarios at the planner ------------------------------------------------------------


@st.composite
def valid_scenarios(draw: st.DrawFn) -> Scenario:
    """A random valid scenario: any map size and place, 0-4 obstacles, 3-30 nodes, <= 200 iterations."""
    scale = draw(st.sampled_from([0.01, 1.0, 10.0, 1000.0]))
    xmin = draw(st.floats(-50.0, 50.0)) * scale
    ymin = draw(st.floats(-50.0, 50.0)) * scale
    W = draw(st.floats(0.5, 20.0)) * scale
    H = draw(st.floats(0.5, 20.0)) * scale
    S = max(W, H)

    def point() -> list[float]:
        return [xmin + draw(st.floats(0.0, 1.0)) * W, ymin + draw(st.floats(0.0, 1.0)) * H]

    obstacles: list[dict[str, Any]] = []
    for _ in range(draw(st.integers(0, 4))):
        kind = draw(st.sampled_from(["circle", "rectangle", "polygon"]))
        c = point()
        if kind == "circle":
            obstacles.append({"type": "circle", "center": c, "radius": draw(st.floats(0.01, 0.3)) * S})
        elif kind == "rectangle":
            size = [draw(st.floats(0.01, 0.5)) * S, draw(st.floats(0.01, 0.5)) * S]
            obstacles.append({"type": "rectangle", "center": c, "size": size, "angle": draw(st.floats(-360, 360))})
        else:
            k = draw(st.integers(3, 8))
            radius = draw(st.floats(0.02, 0.3)) * S
            turn = draw(st.floats(0.0, 2 * math.pi))
            squash = draw(st.floats(0.3, 1.0))
            ct, sn = math.cos(turn), math.sin(turn)
            pts = []
            for j in range(k):  # points on a turned ellipse: convex
                x, y = radius * math.cos(2 * math.pi * j / k), squash * radius * math.sin(2 * math.pi * j / k)
                pts.append([c[0] + ct * x - sn * y, c[1] + sn * x + ct * y])
            if draw(st.booleans()):
                pts.reverse()
            obstacles.append({"type": "polygon", "vertices": pts})
    planner: dict[str, Any] = {
        "nodes": draw(st.integers(3, 30)),
        "max_iterations": draw(st.integers(1, 200)),
        "step_mode": draw(st.sampled_from(["fixed", "variable"])),
        "collision_weight": draw(st.floats(0.0, 10.0)),
        "order": draw(st.sampled_from(["red-black", "sequential"])),
        "multilevel": draw(st.booleans()),
        "global_stage": draw(st.booleans()),
        "support": draw(st.sampled_from([None, 1.0, 2.0, 4.0])),
        "tolerance": draw(st.sampled_from([0.0, 1e-3, 1e-2])),
        "circle_form": draw(st.sampled_from(["boundary", "literal", "squared"])),
        "second_layer": draw(st.sampled_from(["scaled", "unit"])),
        "energy_units": draw(st.sampled_from(["map", "raw"])),
        "path_energy": draw(st.sampled_from(["map", "normalized", "raw"])),
        "collision_energy": draw(st.sampled_from(["segments", "line", "mean", "sum"])),
        "endpoints_in_G": draw(st.booleans()),
        "interior_slope": draw(st.floats(0.0, 2.0)),
        "adaptive_step": draw(st.booleans()),
        "symmetry_break": draw(st.booleans()),
    }
    for key, lo, hi in (("T", 0.002, 0.2), ("step", 0.0005, 0.05), ("l0", 0.005, 0.5)):
        if draw(st.booleans()):
            planner[key] = draw(st.floats(lo, hi)) * S
    data = {
        "bounds": {"xmin": xmin, "xmax": xmin + W, "ymin": ymin, "ymax": ymin + H},
        "start": point(),
        "goal": point(),
        "obstacles": obstacles,
        "planner": planner,
    }
    try:
        return Scenario.model_validate(data)
    except ValueError:  # a polygon squashed to a sliver, say: try another
        reject()


# An independent exact clearance: the polyline's minimum signed distance to the obstacles' boundaries.


def _point_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    L = float(ab @ ab)
    t = 0.0 if L == 0 else min(1.0, max(0.0, float((p - a) @ ab) / L))
    return float(np.hypot(*(a + t * ab - p)))


def _segments_cross(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> bool:
    def cross(o: np.ndarray, p: np.ndarray, q: np.ndarray) -> float:
        return float((p[0] - o[0]) * (q[1] - o[1]) - (p[1] - o[1]) * (q[0] - o[0]))

    d1, d2, d3, d4 = cross(c, d, a), cross(c, d, b), cross(a, b, c), cross(a, b, d)
    return ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and 0 not in (d1, d2, d3, d4)


def _outline(ob: Any) -> np.ndarray:
    """Counter-clockwise vertices, computed here from the scenario's own numbers."""
    if isinstance(ob, Rectangle):
        a = math.radians(ob.angle)
        u = np.array([math.cos(a), math.sin(a)])
        v = np.array([-math.sin(a), math.cos(a)])
        w, h = ob.size[0] / 2, ob.size[1] / 2
        c = np.array(ob.center, dtype=float)
        return np.array([c - w * u - h * v, c + w * u - h * v, c + w * u + h * v, c - w * u + h * v])
    V = np.array(ob.vertices, dtype=float)
    area2 = float(np.sum(V[:, 0] * np.roll(V[:, 1], -1) - np.roll(V[:, 0], -1) * V[:, 1]))
    return V if area2 > 0 else V[::-1]


def _segment_polygon_clearance(a: np.ndarray, b: np.ndarray, V: np.ndarray) -> float:
    k = len(V)
    edges = [(V[i], V[(i + 1) % k]) for i in range(k)]
    normals = []
    for p, q in edges:
        d = q - p
        normals.append((np.array([-d[1], d[0]]) / np.hypot(*d), p))

    def depth(t: float) -> float:  # distance inside (positive) to the nearest edge line
        x = a + t * (b - a)
        return min(float(n @ (x - p)) for n, p in normals)

    # depth is concave along the segment: golden-section search for its maximum.
    lo, hi = 0.0, 1.0
    g = (math.sqrt(5) - 1) / 2
    x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
    f1, f2 = depth(x1), depth(x2)
    for _ in range(90):
        if f1 < f2:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + g * (hi - lo)
            f2 = depth(x2)
        else:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - g * (hi - lo)
            f1 = depth(x1)
    deepest = max(depth(0.0), depth(1.0), f1, f2)
    if deepest > 0:
        return -deepest
    if any(_segments_cross(a, b, p, q) for p, q in edges):
        return 0.0
    return min(
        min(_point_segment(a, p, q), _point_segment(b, p, q), _point_segment(p, a, b), _point_segment(q, a, b))
        for p, q in edges
    )


def independent_clearance(sc: Scenario, path: np.ndarray) -> float:
    if not sc.obstacles:
        return math.inf
    best = math.inf
    for a, b in itertools.pairwise(path):
        for ob in sc.obstacles:
            if isinstance(ob, Circle):
                c = _point_segment(np.array(ob.center, dtype=float), a, b) - ob.radius
            else:
                assert isinstance(ob, Rectangle | Polygon)
                c = _segment_polygon_clearance(a, b, _outline(ob))
            best = min(best, c)
    return best


@given(sc=valid_scenarios())
def test_random_valid_scenarios_plan_finite_inside_bounds_within_max_iterations(sc: Scenario) -> None:
    result = plan(sc)
    p = sc.planner
    b = sc.bounds
    path = result.path
    # Terminates within max_iterations, with a reason.
    assert result.iterations <= p.max_iterations
    assert result.history[-1].iteration <= p.max_iterations
    assert result.stop_reason in ("converged", "max_iterations", "in_collision", "no_path")
    if result.stop_reason == "converged":
        assert result.collision_free, "a plan in collision never reads as converged"
    # Never NaN: the path, every energy and step recorded, the figures reported.
    assert path.shape == (p.nodes, 2)
    assert np.all(np.isfinite(path))
    for rec in result.history:
        assert all(math.isfinite(v) for v in (rec.total, rec.path, rec.collision, rec.step)), rec
    assert math.isfinite(result.path_length) and math.isfinite(result.elapsed_ms)
    assert not math.isnan(result.min_clearance)
    # Never outside the bounds; the ends are the start and the goal.  To the last bits only, for now: see
    # test_the_straight_line_stays_inside_the_bounds and test_the_rescue_bend_keeps_the_goal_exactly.
    ulp = 8 * float(np.spacing(max(abs(b.xmin), abs(b.xmax), abs(b.ymin), abs(b.ymax))))
    assert np.all(path[:, 0] >= b.xmin - ulp) and np.all(path[:, 0] <= b.xmax + ulp)
    assert np.all(path[:, 1] >= b.ymin - ulp) and np.all(path[:, 1] <= b.ymax + ulp)
    assert tuple(path[0]) == tuple(map(float, sc.start))
    np.testing.assert_allclose(path[-1], sc.goal, rtol=0, atol=1e-15 * (b.size + np.abs(sc.goal).max()))
    # The clearance is exact geometry's, not the energy's ...
    assert result.min_clearance == path_clearance(compile_shapes(sc.obstacles), path)
    # ... and agrees with a separate computation of it.
    mine = independent_clearance(sc, path)
    if math.isinf(mine):
        assert math.isinf(result.min_clearance)
    else:
        assert abs(result.min_clearance - mine) <= 1e-9 * b.size, (result.min_clearance, mine)
    assert result.collision_free == (result.min_clearance > 0)
    # The summary (``fds plan --json``) is JSON without NaN.
    json.dumps(result.summary(), allow_nan=False)


def test_the_rescue_bend_keeps_the_goal_exactly() -> None:
    """Found by the fuzzer above: a path along the map's edge, bent by the rescue pass."""
    sc = Scenario.model_validate(
        {
            "bounds": {"xmin": 0.0, "xmax": 0.01, "ymin": 0.0, "ymax": 0.01},
            "start": [0.0, 0.0],
            "goal": [0.01, 0.0],
            "obstacles": [{"type": "circle", "center": [0.005, 0.0], "radius": 0.0025}],
            "planner": {
                "nodes": 3,
                "step_mode": "fixed",
                "max_iterations": 1,
                "collision_energy": "mean",
                "collision_weight": 1.0,
                "interior_slope": 0.0,
                "symmetry_break": False,
                "global_stage": True,
            },
        }
    )
    path = plan(sc).path
    assert tuple(path[-1]) == (0.01, 0.0)
    assert path[:, 1].min() >= 0.0


def test_the_straight_line_stays_inside_the_bounds() -> None:
    """Found by the fuzzer above."""
    sc = Scenario.model_validate(
        {
            "bounds": {"xmin": 0.0, "xmax": 0.01, "ymin": 0.0, "ymax": 0.01},
            "start": [0.01, 0.0],
            "goal": [0.01, 0.0],
            "planner": {"nodes": 10, "step_mode": "fixed", "max_iterations": 1, "symmetry_break": False},
        }
    )
    path = plan(sc).path
    assert path[:, 0].max() <= 0.01
