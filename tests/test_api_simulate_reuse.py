"""PlanResult.simulate() reuses the plan's own independent re-simulation (one per plan).

The reused check is the one a fresh integration gives: the same integrator on the same segments
from the same start, so the same states and checks bit for bit; ``fresh=True`` integrates again.
"""

from __future__ import annotations

import numpy as np

import stratopt


def test_simulate_reuses_the_plans_resimulation_and_equals_a_fresh_one():
    planner = stratopt.Planner("configs/unicycle.yaml")
    plan = planner.plan([0.2, 0.6, 0.1])
    reused = plan.simulate()
    assert reused.simulation is plan.outcome.simulation
    fresh = plan.simulate(fresh=True)
    assert fresh.simulation is not plan.outcome.simulation
    np.testing.assert_array_equal(
        reused.simulation.boundary_states, fresh.simulation.boundary_states
    )
    assert reused.gap == fresh.gap and reused.violations == fresh.violations
    np.testing.assert_array_equal(reused.errors, fresh.errors)
    refined = plan.refine(objective="effort")
    check = refined.simulate()
    assert check.simulation is refined.outcome.simulation
    again = refined.simulate(fresh=True)
    np.testing.assert_array_equal(
        check.simulation.boundary_states, again.simulation.boundary_states
    )
    assert check.ok and again.ok
