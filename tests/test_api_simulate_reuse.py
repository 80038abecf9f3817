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


def test_refine_reusing_the_plans_simulation_equals_a_refined_solve():
    """plan.refine() starts from the plan's own re-simulation of the LS plan (residual_before,
    the node guesses); the refined plan is that of a solve with refinement on, bit for bit."""
    goal = [0.1, 0.7, -0.2]
    plan = stratopt.Planner("configs/unicycle.yaml").plan(goal)
    refined = plan.refine(objective="effort")
    direct = stratopt.Planner(
        "configs/unicycle.yaml", refine={"enabled": True, "objective": "effort"}
    ).plan(goal)
    assert refined.success and direct.success
    assert refined.segments == direct.segments
    assert refined.outcome.refinement.residual_before == direct.outcome.refinement.residual_before
