"""The re-simulation has a step budget: an iterate whose solution blows up or turns stiff ends in
a NumericalError naming the segment, not in a run that steps (and grows its dense output) forever."""

from __future__ import annotations

import numpy as np
import pytest

from stratopt import simulate
from stratopt.errors import NumericalError
from stratopt.simulate import Dop853Runner, dop853_end, dop853_samples


def _spiral(_t: float, y: np.ndarray) -> np.ndarray:
    """A fast rotation: DOP853 needs many steps at rtol 1e-12 over a long time."""
    return np.array([-50.0 * y[1], 50.0 * y[0]])


def test_one_integration_stops_at_its_step_budget(monkeypatch):
    monkeypatch.setattr(simulate, "MAX_STEPS_PER_INTEGRATION", 50)
    with pytest.raises(NumericalError, match=r"segment 3: .*more than 50 integrator steps"):
        dop853_end(
            _spiral, 0.0, 100.0, np.array([1.0, 0.0]), rtol=1e-12, atol=1e-12, context="segment 3"
        )
    with pytest.raises(NumericalError, match="more than 50 integrator steps"):
        dop853_samples(
            _spiral,
            0.0,
            100.0,
            np.array([1.0, 0.0]),
            np.array([50.0]),
            rtol=1e-12,
            atol=1e-12,
            context="segment 3",
        )


def test_a_simulation_stops_at_its_total_step_budget():
    runner = Dop853Runner(1e-12, 1e-12, step_budget=120)
    y = np.array([1.0, 0.0])
    with pytest.raises(NumericalError, match="more than 120 integrator steps in one simulation"):
        for k in range(100):  # each integration alone is within its own budget
            y = dop853_end(
                _spiral, 0.0, 1.0, y, rtol=1e-12, atol=1e-12, context=f"segment {k}", runner=runner
            )
    assert runner.steps == 121


def test_the_budgets_leave_the_committed_plans_room():
    """The longest committed plan (trailer_far, 5350 segments) takes 11,656 steps."""
    assert simulate.MAX_STEPS_PER_SIMULATION >= 50 * 11_656
    assert simulate.MAX_STEPS_PER_INTEGRATION >= 1000
