"""One LS step's contract: the formal ODE's convergence is checked before a word is executed."""

from __future__ import annotations

import numpy as np
import sympy as sp

from stratopt.planning.ls import Execution, LafferriereSussmann
from stratopt.systems.driftless import DriftlessSystem


class _RecordingExecutor:
    """Executes words as straight moves to the goal and counts how often it was asked to."""

    def __init__(self, goal: np.ndarray):
        self.goal = goal
        self.calls = 0

    def execute(self, x, word) -> Execution:
        self.calls += 1
        return Execution(self.goal.copy(), [])


def _rank_drop_system() -> DriftlessSystem:
    """``f1 = (1, 0)``, ``f2 = (0, x1^2)``: rank 2 except on the line ``x1 = 0``, where it is 1.

    On the segment from (-1, 0) to (1, 1) LS's inputs are ``v = F(x(t))^+ (2, 1)``, whose second
    component ``1 / x1(t)^2`` is unbounded at t = 1/2: no polynomial (Chebyshev) approximation of
    the formal ODE converges.
    """
    x1, x2 = sp.symbols("x1 x2")
    return DriftlessSystem([x1, x2], [sp.Matrix([1, 0]), sp.Matrix([0, x1**2])], name="rank_drop")


def test_step_across_a_rank_drop_is_not_executed():
    planner = LafferriereSussmann(_rank_drop_system(), 2)
    start, goal = np.array([-1.0, 0.0]), np.array([1.0, 1.0])
    step = planner.step(start, goal)
    assert not step.ode_converged and step.ode_error > 1e-6
    executor = _RecordingExecutor(goal)
    res = planner.solve(start, goal, executor, 1e-9, 5)
    assert res.status == "ode_not_converged" and not res.success
    assert executor.calls == 0 and res.segments == []
    assert "formal ODE did not converge" in res.message
    np.testing.assert_array_equal(res.final, start)


def test_smooth_step_reports_convergence():
    planner = LafferriereSussmann(_rank_drop_system(), 2)
    step = planner.step(np.array([1.0, 0.0]), np.array([2.0, 1.0]))
    assert step.ode_converged and step.ode_error < 1e-10
