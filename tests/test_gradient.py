"""Gradient descent on the FDS energy (the paper's refs. [6, 7]), used by Compare and the benchmark."""

from __future__ import annotations

import numpy as np
import pytest

from fds_core.energy import EnergyField
from fds_core.gradient import gradient, gradient_plan
from fds_core.scenario import load_scenario
from fds_core.search import straight_path


@pytest.mark.parametrize("name", ["paper-static", "rectangle", "polygon"])
def test_gradient_matches_differences_of_the_total_energy(name: str) -> None:
    sc = load_scenario(name)
    f = EnergyField(sc)
    rng = np.random.default_rng(3)
    path = straight_path(np.array(sc.start), np.array(sc.goal), 15)
    path[1:-1] += rng.normal(scale=0.3, size=(13, 2))
    g = gradient(f, path)
    h = 1e-6
    for i in (1, 5, 9, 13):
        for d in (0, 1):
            up, down = path.copy(), path.copy()
            up[i, d] += h
            down[i, d] -= h
            assert g[i - 1, d] == pytest.approx((f.total(up) - f.total(down)) / (2 * h), rel=1e-4, abs=1e-6)


def test_gradient_descent_lowers_the_energy_and_avoids_the_paper_obstacle() -> None:
    sc = load_scenario("paper-static")
    r = gradient_plan(sc)
    assert r.final_energy < 0.5 * r.initial_energy
    assert all(b <= a + 1e-12 for a, b in zip(r.energy_history, r.energy_history[1:], strict=False))
    assert r.collision_free and r.stop_reason == "converged"
    assert r.planner == "gradient"
