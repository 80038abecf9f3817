"""Refinement inside `solve`: exact described points on the warm start's stratum sequence."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stratopt.config import load_run
from stratopt.pipeline import solve_run
from stratopt.refine import stratum_sequence
from stratopt.simulate import HybridSimulator

from .conftest import CONFIGS, run_cli, write_run

EXACT = 1e-9


def test_paper_style_hexapod_path_becomes_exact(tmp_path):
    goals = [[0.25, 0.23, 0.0, 0, 0, 0, 0], [0.5, 0.42, 0.0, 0, 0, 0, 0]]
    common = {
        "planner": {"order": 2, "tolerance": 1e-2, "max_iterations": 1},
        "segmenter": {"distance_correction": False, "bisection": False},
        "gait": {"avoid_strata": ["S0"]},
    }
    ls = solve_run(
        load_run(write_run(tmp_path, "hexapod", np.zeros(7), goals, **common)), tmp_path / "a"
    )
    cfg = write_run(tmp_path, "hexapod", np.zeros(7), goals, refine={"enabled": True}, **common)
    out = solve_run(load_run(cfg), tmp_path / "b")
    assert max(ls.plan.errors) > 1e-6  # the one-pass plan misses its points
    assert out.plan.status == "converged", out.plan.message
    assert max(out.plan.errors) < EXACT  # from the independent re-simulation
    assert out.simulation.violations == []
    assert stratum_sequence(out.plan.segments) == stratum_sequence(ls.plan.segments)
    assert out.plan.info["refine"]["same_stratum_sequence"] is True
    # solve reuses refine's verification re-simulation; it is the DOP853 run of the final plan
    assert out.simulation is out.refinement.simulation
    fresh = HybridSimulator(out.system).run(np.zeros(7), out.plan.segments)
    np.testing.assert_allclose(out.simulation.boundary_states, fresh.boundary_states, atol=1e-12)


def test_infeasible_refinement_keeps_ls_plan_and_exits_6(tmp_path):
    cfg = write_run(
        tmp_path,
        "brockett",
        [0, 0, 0],
        [[0.4, -0.3, 0.5]],
        planner={"order": 2, "tolerance": 1e-9, "max_iterations": 2},
        refine={
            "enabled": True,
            "durations": "free",
            "duration_bounds": [0.05, 0.1],
            "input_bound": 1.0,
        },
    )
    out_dir = tmp_path / "out"
    proc = run_cli("solve", str(cfg), "-o", str(out_dir))
    assert proc.returncode == 6, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    plan = json.loads((out_dir / "plan.json").read_text())
    assert plan["status"] == "refine_failed"
    assert plan["info"]["refine"]["status"] == "failed"
    assert plan["errors"][-1] < EXACT  # the LS plan, which meets the point, is kept


@pytest.mark.parametrize("objective", ["effort", "smooth"])
def test_a_non_closeness_objective_keeps_the_gaits_lift_on_a_legged_robot(objective):
    """Without a lift clearance the effort optimum keeps lifted contacts a hair above the ground
    (4e-6 on the hexapod, where the LS gait lifts them 0.05); unless the run sets one, the gait's
    lift height is used and said, and every air phase's mid node clears it in the re-simulation."""
    from stratopt.api import Planner, load_run

    planner = Planner(load_run(CONFIGS / "hexapod_constant.yaml"), timing={"mode": "computed"})
    goal = [0.05, 0.02, 0.0, 0.0, 0.0, 0.0, 0.0]
    plan = planner.plan(goal).refine(objective=objective)
    assert plan.success, plan.message
    assert any("lift_clearance set to the gait's lift height 0.05" in w for w in plan.warnings)
    heights = plan.boundary_states[:, 5:7]
    assert heights.max() >= 0.05 - 1e-9  # a tripod is lifted at least as high as the gait lifts it
    flat = planner.plan(goal).refine(objective=objective, lift_clearance=0.0)
    assert not any("lift_clearance set" in w for w in flat.warnings)
