"""LS planning on smooth systems: exact in one pass when nilpotent, super-linear otherwise.

Every plan is written to plan.json and re-simulated from the file with SciPy DOP853 (rtol 1e-12),
an integrator independent of the planner's CasADi RK4.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from stratopt.config import load_problem, load_run
from stratopt.pipeline import build_system, solve_run, write_outputs
from stratopt.plan import Plan
from stratopt.simulate import HybridSimulator

from .conftest import PROBLEMS, write_run

EXACT = 1e-9
CONVERGENCE_SLACK = 0.05


def resimulate(plan_path):
    plan = Plan.load(plan_path)
    system, _ = build_system(load_problem(plan_path.parent / plan.problem))
    sim = HybridSimulator(system).run(plan.x0, plan.segments)
    return plan, sim


def solve_goal(tmp_path, problem, start, goal, order, max_iterations):
    cfg = write_run(
        tmp_path,
        problem,
        start,
        [goal],
        planner={"order": order, "tolerance": EXACT, "max_iterations": max_iterations},
    )
    run = load_run(cfg)
    out = tmp_path / "out"
    outcome = solve_run(run, out)
    write_outputs(outcome, out)
    return outcome, out / "plan.json"


@pytest.mark.parametrize(("problem", "order"), [("brockett", 2), ("chained4", 3), ("chained5", 4)])
@pytest.mark.parametrize("seed", range(3))
def test_nilpotent_exact_in_one_step(tmp_path, problem, order, seed):
    n = len(load_problem(PROBLEMS / f"{problem}.yaml").states)
    rng = np.random.default_rng(seed)
    start = rng.uniform(-0.5, 0.5, n)
    goal = start + rng.uniform(-0.6, 0.6, n)
    outcome, plan_path = solve_goal(tmp_path, problem, start, goal, order, max_iterations=1)
    assert outcome.plan.info["iterations"] == [1]
    plan, sim = resimulate(plan_path)
    end = sim.boundary_states[plan.waypoints[-1].segment_end]
    assert np.linalg.norm(end - goal) < EXACT
    assert np.max(np.abs(end - np.array(plan.reached[-1]))) < EXACT
    assert plan.status == "converged"


@pytest.mark.parametrize(
    ("problem", "order"), [("unicycle", 2), ("unicycle", 3), ("kinematic_car", 3)]
)
@pytest.mark.parametrize("seed", range(3))
def test_non_nilpotent_converges_superlinearly(tmp_path, problem, order, seed):
    n = len(load_problem(PROBLEMS / f"{problem}.yaml").states)
    rng = np.random.default_rng(100 + seed)
    direction = rng.normal(size=n)
    distance = rng.uniform(0.3, 1.0)
    goal = direction / np.linalg.norm(direction) * distance
    outcome, plan_path = solve_goal(tmp_path, problem, np.zeros(n), goal, order, max_iterations=25)
    errors = outcome.plan.info["iteration_errors"][0]
    assert errors[-1] < EXACT, errors
    # Super-linear: in the convergent tail the contraction ratio e_{i+1}/e_i decreases, and each
    # error is below the previous one to the power (k+1)/k (a word of order k leaves an O(t^(k+1))
    # error for segments of length t, and a degree-k direction needs t ~ e^(1/k)).
    tail = [e for e in errors if 1e-11 < e < 0.1]
    exponent = (order + 1) / order - CONVERGENCE_SLACK
    for a, b in zip(tail[:-1], tail[1:], strict=False):
        assert b <= a**exponent, errors
    ratios = [b / a for a, b in zip(tail[:-1], tail[1:], strict=False)]
    assert all(r2 < r1 for r1, r2 in zip(ratios[:-1], ratios[1:], strict=False)), errors
    plan, sim = resimulate(plan_path)
    end = sim.boundary_states[plan.waypoints[-1].segment_end]
    assert np.linalg.norm(end - goal) < EXACT
    data = json.loads(plan_path.read_text())
    assert data["info"]["iteration_errors"][0] == errors


def test_plan_json_contract(tmp_path):
    outcome, plan_path = solve_goal(tmp_path, "unicycle", [0, 0, 0], [0, 0.5, 0], 2, 20)
    data = json.loads(plan_path.read_text())
    for key in (
        "schema_version",
        "problem",
        "state_names",
        "input_names",
        "x0",
        "segments",
        "waypoints",
        "reached",
        "errors",
    ):
        assert key in data
    assert data["state_names"] == ["x", "y", "th"]
    seg = data["segments"][0]
    assert set(seg) >= {"stratum", "duration", "u"}
    assert len(seg["u"]) == 2
    assert all(s["duration"] >= 0 for s in data["segments"])
    assert (plan_path.parent / "trajectory.csv").exists()
    assert (plan_path.parent / "path.png").stat().st_size > 1000
