"""The support boxes' index (fds_core.spatial): the same energies as the sum over every obstacle."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fds_core.energy import EnergyField
from fds_core.kernel.field import KernelField
from fds_core.scenario import Circle, Polygon, Rectangle, revalidate
from fds_core.spatial import INDEX_MIN, build_index, point_pairs


def _scene(seed: int, count: int, size: float, nodes: int = 30):
    rng = np.random.default_rng(seed)
    obs = []
    for k in range(count):
        c = (float(rng.uniform(0, size)), float(rng.uniform(0, size)))
        s = float(rng.uniform(0.005, 0.06)) * size
        kind = k % 3
        if kind == 0:
            obs.append(Circle(center=c, radius=s))
        elif kind == 1:
            obs.append(Rectangle(center=c, size=(s, 2 * s), angle=float(rng.uniform(-90, 90))))
        else:
            v = [(c[0] + s * np.cos(a), c[1] + s * np.sin(a)) for a in np.sort(rng.uniform(0, 2 * np.pi, 5))]
            obs.append(Polygon(vertices=[(float(x), float(y)) for x, y in v]))
    base = revalidate(
        {
            "bounds": {"xmin": 0, "xmax": size, "ymin": 0, "ymax": size},
            "start": [0, 0],
            "goal": [size, size],
            "planner": {"nodes": nodes},
        }
    )
    return base.model_copy(update={"obstacles": obs})


def _brute(field: EnergyField) -> KernelField:
    return KernelField.of(field).without_index()


def test_pairs_hold_every_box_that_meets_a_point() -> None:
    rng = np.random.default_rng(3)
    lo = rng.uniform(0, 100, (300, 2))
    boxes = np.concatenate([lo, lo + rng.uniform(0, 8, (300, 2))], axis=1)
    index = build_index(boxes)
    assert index.geo[3] > 1 and index.geo[4] > 1
    pts = rng.uniform(-10, 110, (2000, 2))
    pt, j = point_pairs(index, pts)
    listed = set(zip(pt.tolist(), j.tolist(), strict=True))
    inside = (pts[:, None, 0] >= boxes[None, :, 0]) & (pts[:, None, 0] <= boxes[None, :, 2])
    inside &= (pts[:, None, 1] >= boxes[None, :, 1]) & (pts[:, None, 1] <= boxes[None, :, 3])
    for p, q in zip(*np.nonzero(inside), strict=True):
        assert (int(p), int(q)) in listed
    assert len(listed) < 0.2 * inside.size  # and far fewer than all pairs
    assert build_index(boxes[: INDEX_MIN - 1]).geo[3] == 0


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), count=st.integers(INDEX_MIN, 160), size=st.sampled_from([10.0, 100.0]))
def test_the_index_gives_the_brute_sums(seed: int, count: int, size: float) -> None:
    from fds_core.kernel.density import _energies, _work
    from fds_core.kernel.layout import caches

    sc = _scene(seed, count, size)
    field = EnergyField(sc, engine="numba")
    kf = KernelField.of(field)
    assert kf.ob.geo[3] > 0  # indexed
    rng = np.random.default_rng(seed)
    path = np.clip(np.cumsum(rng.normal(0, 0.04 * size, (30, 2)), axis=0) + 0.5 * size, 0, size)
    out = []
    for k in (kf, _brute(field)):
        ca = caches(len(path))
        _energies(path, k.ob, k.par, ca, _work(len(path), k.par))
        out.append((ca.totals.copy(), ca.cache.copy(), ca.gnode.copy()))
    for a, b in zip(out[0], out[1], strict=True):
        assert np.array_equal(a, b)  # the kernel: the same obstacles in the same order, the same bits
    o_nodes, _ = field._layers(path)
    np.testing.assert_allclose(out[0][2], o_nodes.sum(axis=-1), rtol=1e-12, atol=1e-14)  # = the dense sum
    # numpy: the listed obstacles only, the others adding exactly 0 (only the order of the additions differs)
    pts = rng.uniform(-0.1 * size, 1.1 * size, (400, 2))
    o, depth = field._layers(pts)
    dense = o.sum(axis=-1) + field.settings.interior_slope * np.maximum(1.0 + depth / field.T, 0.0).sum(axis=-1)
    np.testing.assert_allclose(field.density(pts), dense, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(field.node_energy(pts), o.sum(axis=-1), rtol=1e-13, atol=1e-15)
    assert np.count_nonzero(dense) > 0


def test_the_far_scenes_share_the_obstacles_near_the_path() -> None:
    from fds_core.bench.scale import far_scene, far_section

    small, large = far_scene(10), far_scene(32)
    assert len(small.obstacles) == 100 and len(large.obstacles) == 1024
    near = [ob for ob in large.obstacles if max(ob.center) < 40]
    assert sorted(o.center for o in near) == sorted(o.center for o in small.obstacles)
    row = {
        "obstacles": 100,
        "kernel_indexed_ms": 1.0,
        "kernel_scan_ms": 2.0,
        "numpy_indexed_ms": 3.0,
        "numpy_dense_ms": 4.0,
    }
    out = {"nodes": 40, "samples": 8, "rounds": 1, "rows": [row, {**row, "obstacles": 1024, "numpy_dense_ms": None}]}
    assert far_section(out).rows[1][0] == "1,024"
