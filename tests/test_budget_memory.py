"""Every evaluation works in bounded memory (issue 22, F1): on 500 convex 64-vertex polygons no temporary
exceeds fds_core.budget.CHUNK_BYTES, measured as the peak that tracemalloc sees (numpy reports its arrays).

Unchunked, the 101 × 101 surface of that scene made 2.43 GiB per temporary; a 41 × 41 grid 440 MB."""

from __future__ import annotations

import tracemalloc
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from budget_scenes import polygons

from fds_core import budget, engines, surface
from fds_core.energy import EnergyField, energy_gradient
from fds_core.search import _move_group, straight_path

#: The temporaries of one chunk together, and the arrays the caller keeps (results, the scene's own).
LIMIT = budget.CHUNK_BYTES + 16 * 2**20


@pytest.fixture(scope="module")
def f1() -> EnergyField:
    return EnergyField(polygons(500, 64), engine="numpy")


def peak(fn: Callable[[], Any]) -> tuple[Any, int]:
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        out = fn()
        return out, tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()


def test_f1_edges_would_need_gigabytes(f1: EnergyField) -> None:
    """The scene is the finding's: one (points, polygons, edges) temporary over the 101 × 101 grid is 2.43 GiB."""
    assert f1.shapes.normals.shape[:2] == (500, 64)
    assert 101 * 101 * 500 * 64 * 8 > 2.4 * 2**30


def test_grid_numpy_stays_within_the_budget(f1: EnergyField) -> None:
    (X, Y, G), used = peak(lambda: f1.field_grid(41, 41))
    assert used < LIMIT, f"{used / 2**20:.0f} MB"
    assert G.shape == (41, 41) and np.isfinite(G).all()
    # the same values as unchunked, point by point (a few points: each alone is a chunk's worth)
    some = np.stack([X.ravel()[::97], Y.ravel()[::97]], axis=1)
    direct = np.array([f1._layers(p[None])[0].sum() for p in some])
    np.testing.assert_allclose(G.ravel()[::97], direct, rtol=1e-12, atol=1e-15)


def test_grid_on_the_kernel_stays_within_the_budget() -> None:
    if not engines.installed() or engines.policy() == "numpy":
        pytest.skip("the kernel is not available here")
    field = EnergyField(polygons(500, 64), engine="numba")
    small = surface.grid(field, 9, 9)[2]
    (_, _, G), used = peak(lambda: surface.grid(field, 101, 101))
    assert used < LIMIT, f"{used / 2**20:.0f} MB"
    assert G.shape == (101, 101)
    np.testing.assert_allclose(small, EnergyField(polygons(500, 64), engine="numpy").field_grid(9, 9)[2], atol=1e-9)


def test_path_energies_and_gradient_stay_within_the_budget(f1: EnergyField) -> None:
    path = straight_path(np.array([1.0, 1.0]), np.array([99.0, 99.0]), 40)
    energies, used = peak(lambda: f1.energies(path))
    assert used < LIMIT, f"{used / 2**20:.0f} MB"
    assert np.isfinite(energies.total)
    (total, grad), used = peak(lambda: energy_gradient(f1, path))
    assert used < LIMIT, f"{used / 2**20:.0f} MB"
    assert total == pytest.approx(energies.total, rel=1e-9) and grad.shape == path.shape


def test_a_numpy_move_stays_within_the_budget(f1: EnergyField) -> None:
    """One colour of one iteration on the full path (the numpy planner's widest evaluation)."""
    path = straight_path(np.array([1.0, 1.0]), np.array([99.0, 99.0]), 40)
    b = f1.bounds
    lo, hi = np.array([b.xmin, b.ymin]), np.array([b.xmax, b.ymax])
    idx = np.arange(1, 39, 2)
    moved, used = peak(lambda: _move_group(f1, path, idx, f1.step, lo, hi, 1e-12))
    assert used < LIMIT, f"{used / 2**20:.0f} MB"
    assert 0 <= moved <= len(idx)


def test_chunks_change_no_decision() -> None:
    """A move computed in many small chunks equals the move computed at once (the same floating point)."""
    sc = polygons(16, 8)
    path = straight_path(np.array([1.0, 1.0]), np.array([99.0, 99.0]), 30)
    b = sc.bounds
    lo, hi = np.array([b.xmin, b.ymin]), np.array([b.xmax, b.ymax])
    f = EnergyField(sc, engine="numpy")
    idx = np.arange(1, 29, 2)
    whole = path.copy()
    _move_group(f, whole, idx, f.l0 * 0.2, lo, hi, 1e-12)
    tiny = EnergyField(sc, engine="numpy")
    tiny.point_bytes = budget.CHUNK_BYTES  # one point, one segment, one node per chunk
    parts = path.copy()
    _move_group(tiny, parts, idx, f.l0 * 0.2, lo, hi, 1e-12)
    np.testing.assert_array_equal(whole, parts)
    assert not np.array_equal(whole, path)
    np.testing.assert_allclose(tiny.field_grid(7, 7)[2], f.field_grid(7, 7)[2], rtol=1e-12, atol=1e-15)
