"""LS stops an iteration that wanders away from the goal (stratopt.planning.ls.WANDERING_ITERATIONS).

The LS iteration is run with a stand-in step and executor that reach prescribed distances to the
goal, so the rule is tested on its own: an error above the initial one for
``WANDERING_ITERATIONS`` iterations in a row ends the solve as diverged (its words are not run
any further); fewer such iterations followed by a recovery still converge, as the committed plans'
points do (at most 3 in a row, trailer_far).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from stratopt.plan import Segment
from stratopt.planning.ls import (
    DIVERGENCE_FACTOR,
    WANDERING_ITERATIONS,
    LafferriereSussmann,
    LSStep,
)


def _solve(distances: list[float], max_iterations: int = 20):
    """LS from x = (distances[0], 0) toward the origin; iteration k reaches (distances[k], 0)."""
    calls = {"steps": 0}

    def step(x, goal):
        calls["steps"] += 1
        return LSStep([0], np.zeros(1), [(0, 1.0)], 1, 0.0)

    def execute(x, word):
        k = calls["steps"]
        final = np.array([distances[min(k, len(distances) - 1)], 0.0])
        return SimpleNamespace(segments=[Segment("S", 1.0, (1.0,))], final=final)

    fake = SimpleNamespace(step=step)
    res = LafferriereSussmann.solve(
        fake,
        np.array([distances[0], 0.0]),
        np.zeros(2),
        SimpleNamespace(execute=execute),
        1e-9,
        max_iterations,
    )
    return res, calls["steps"]


def test_a_wandering_iteration_stops_as_diverged():
    distances = [1.0] + [2.0 + k for k in range(30)]
    res, steps = _solve(distances)
    assert res.status == "diverged"
    assert steps == WANDERING_ITERATIONS
    assert "stayed above the initial" in res.message
    assert res.segments == []  # the best point is the start


def test_a_recovery_after_fewer_wandering_iterations_converges():
    distances = [1.0] + [3.0] * (WANDERING_ITERATIONS - 1) + [0.1, 1e-5, 1e-12]
    res, steps = _solve(distances)
    assert res.status == "converged"
    assert steps == WANDERING_ITERATIONS + 2


def test_errors_below_the_initial_one_never_stop():
    distances = [1.0, 0.9, 0.95, 0.92, 0.97, 0.9, 0.99, 0.93, 0.91]
    res, steps = _solve(distances, max_iterations=8)
    assert res.status == "max_iterations" and steps == 8


def test_an_error_grown_past_the_divergence_factor_stops_at_once():
    distances = [1.0, 1.5 * DIVERGENCE_FACTOR, 1e-3, 1e-12]
    res, steps = _solve(distances)
    assert res.status == "diverged" and steps == 1


def test_growth_below_the_divergence_factor_can_still_converge():
    distances = [1.0, 0.5 * DIVERGENCE_FACTOR, 1e-3, 1e-12]
    res, steps = _solve(distances)
    assert res.status == "converged" and steps == 3
