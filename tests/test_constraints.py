"""The user's constraints and cost terms (issue 25, part 3): YAML and API, enforced in the
refinement at every node, checked densely on the independent re-simulation, exit code 5."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import stratopt
from stratopt.config.errors import ConfigError
from stratopt.config.run import load_run
from stratopt.errors import EXIT_BAD_INPUT, EXIT_CHECK_FAILED, EXIT_OK
from stratopt.plan import Segment
from stratopt.refine import CostTerm, RefinementOptions, refine
from stratopt.refine.constraints import (
    CHECK_TOLERANCE,
    DENSE_SAMPLES_PER_SEGMENT,
    Bound,
    ConstraintError,
    ConstraintSet,
    PathSpec,
    check_constraints,
)
from stratopt.simulate import HybridSimulator

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
EXACT = 1e-9
"""The refined plans meet their goals to this (re-simulated, Euclidean)."""
POLE = (0.0, 0.5, 0.3)
"""configs/unicycle_obstacle.yaml's pole: centre (x, y) and radius."""
CAR_GOALS = 20
CAR_SEED = 0
CAR_RADIUS = 0.5
STEERING_BOUND = 1.2


def _pole_distance(states: np.ndarray) -> np.ndarray:
    cx, cy, r = POLE
    return np.hypot(states[:, 0] - cx, states[:, 1] - cy) - r


def _dense_states(plan: stratopt.PlanResult, per_segment: int = 200) -> np.ndarray:
    """The plan's re-simulated states, ``per_segment`` samples per segment (denser than the
    check itself), from the re-simulation's dense output."""
    sim = plan.outcome.simulation
    out = [
        sim.states_at(k, np.linspace(0.0, s.duration, per_segment))
        for k, s in enumerate(plan.segments)
        if s.duration > 0
    ]
    return np.vstack(out)


# --------------------------------------------------------------------------- the dense check
@pytest.mark.parametrize("radius", [0.2, 0.5, 0.9])
def test_the_dense_check_counts_every_sample_inside_an_obstacle(radius):
    """A straight drive x: 0 -> 2 through a disc of radius r at (1, 0): the violating samples are
    exactly the samples of the 50 per segment with |x - 1| < r."""
    planner = stratopt.Planner("configs/unicycle.yaml")
    system = planner.system
    x, y, _ = system.states
    segs = [Segment("S0", 2.0, (1.0, 0.0))]
    sim = HybridSimulator(system).run([0.0, 0.0, 0.0], segs)
    disc = ConstraintSet(path=(PathSpec("disc", ((x - 1) ** 2 + y**2 - radius**2,)),))
    check = check_constraints(system, segs, sim, disc)
    xs = np.linspace(0.0, 2.0, DENSE_SAMPLES_PER_SEGMENT)
    expected = int(np.count_nonzero((xs - 1) ** 2 - radius**2 < -CHECK_TOLERANCE))
    assert check.samples == DENSE_SAMPLES_PER_SEGMENT
    assert check.counts == {"disc": expected} and expected > 0
    assert check.violated and check.total == expected
    assert math.isclose(
        check.minimum["disc"], float(np.min((xs - 1) ** 2)) - radius**2, rel_tol=1e-9
    )
    assert "disc at" in check.message()


@pytest.mark.parametrize(
    ("bound", "violating"),
    [(Bound("v", -1.0, 1.0), 0), (Bound("v", -0.5, 0.5), 1), (Bound("w", 0.1, 2.0), 2)],
)
def test_input_bounds_are_checked_per_segment(bound, violating):
    planner = stratopt.Planner("configs/unicycle.yaml")
    system = planner.system
    segs = [Segment("S0", 1.0, (1.0, 0.0)), Segment("S0", 1.0, (0.0, -0.5))]
    sim = HybridSimulator(system).run([0.0, 0.0, 0.0], segs)
    check = check_constraints(system, segs, sim, ConstraintSet(input_bounds=(bound,)))
    assert check.counts[bound.describe()] == violating


def test_cost_terms_are_integrated_densely():
    """∫ th^2 dt while turning at w = 1 for 1 s from th = 0 is 1/3; ∫ v^2 dt with v = 2 is 4."""
    planner = stratopt.Planner("configs/unicycle.yaml")
    system = planner.system
    _, _, th = system.states
    v, _ = system.inputs
    segs = [Segment("S0", 1.0, (0.0, 1.0)), Segment("S0", 1.0, (2.0, 0.0))]
    sim = HybridSimulator(system).run([0.0, 0.0, 0.0], segs)
    cost = (CostTerm("th2", th**2, 3.0), CostTerm("v2", v**2, 0.5))
    check = check_constraints(system, segs[:1], sim, ConstraintSet(), cost)
    assert math.isclose(check.costs["th2"], 3.0 / 3.0, rel_tol=1e-3)
    check = check_constraints(system, segs, sim, ConstraintSet(), cost)
    assert math.isclose(check.costs["v2"], 0.5 * 4.0, rel_tol=1e-9)


def test_fewer_than_fifty_samples_are_refused():
    planner = stratopt.Planner("configs/unicycle.yaml")
    with pytest.raises(ConstraintError, match="at least 50"):
        check_constraints(planner.system, [], None, ConstraintSet(), samples_per_segment=8)


# --------------------------------------------------------------------------- MUST SHOW: configs
def test_the_unicycle_goes_round_the_pole_the_ls_plan_crosses():
    """configs/unicycle_obstacle.yaml: the LS plan (the warm start) drives through the pole; the
    effort-refined plan is exact to 1e-9 and clears it at every dense sample."""
    run = load_run(CONFIGS / "unicycle_obstacle.yaml")
    ls = stratopt.Planner(run, refine={"enabled": False}).plan()
    assert ls.status == "converged"
    assert ls.constraints.violated and ls.constraints.counts["pole"] > 0
    assert float(np.min(_pole_distance(_dense_states(ls)))) < -0.05  # well inside
    assert "pole at" in ls.message

    plan = stratopt.Planner(run).plan()
    check = plan.constraints
    assert plan.status == "converged" and plan.outcome.refinement.success
    assert float(plan.described_errors.max()) < EXACT
    assert not check.violated and check.enforced
    assert check.samples_per_segment >= DENSE_SAMPLES_PER_SEGMENT
    assert check.samples == DENSE_SAMPLES_PER_SEGMENT * len(plan.segments)
    assert float(np.min(_pole_distance(_dense_states(plan)))) >= -CHECK_TOLERANCE
    # the pole matters: the refinement without it drives through it
    free = stratopt.Planner(run, constraints={"path": []}).plan()
    assert float(np.min(_pole_distance(_dense_states(free)))) < -0.05


def test_the_car_keeps_its_steering_bound():
    """configs/kinematic_car_bounded.yaml: |phi| <= 1.2 at every dense sample, exact to 1e-9."""
    plan = stratopt.Planner(load_run(CONFIGS / "kinematic_car_bounded.yaml")).plan()
    assert plan.status == "converged" and plan.outcome.refinement.success
    assert float(plan.described_errors.max()) < EXACT
    assert not plan.constraints.violated
    phi = _dense_states(plan)[:, 2]
    assert float(np.max(np.abs(phi))) <= STEERING_BOUND + CHECK_TOLERANCE


@pytest.mark.slow
def test_the_bounded_car_converges_on_twenty_seeded_goals():
    """Through the API, the car's effort refinement with |phi| <= 1.2 on 20 seeded goals (the
    first waypoint plus uniform noise of half-width 0.5 in every state): every one converges,
    exact to 1e-9, the bound held densely. Without the bound 10 of the 20 converge (issue 25)."""
    planner = stratopt.Planner(
        "configs/kinematic_car.yaml",
        refine={"enabled": True, "objective": "effort"},
        constraints={"state_bounds": {"phi": [-STEERING_BOUND, STEERING_BOUND]}},
    )
    rng = np.random.default_rng(CAR_SEED)
    centre = np.asarray(planner.run.waypoints[0].state, dtype=float)
    results = []
    for _ in range(CAR_GOALS):
        goal = centre + rng.uniform(-CAR_RADIUS, CAR_RADIUS, centre.size)
        plan = planner.plan(goal)
        phi = _dense_states(plan)[:, 2]
        results.append(
            (
                plan.status,
                plan.outcome.refinement.success,
                float(plan.described_errors.max()),
                plan.constraints.violated,
                float(np.max(np.abs(phi))),
            )
        )
    converged = [r for r in results if r[0] == "converged" and r[1]]
    assert len(converged) == CAR_GOALS, results
    assert all(r[2] < EXACT and not r[3] for r in results), results
    assert max(r[4] for r in results) <= STEERING_BOUND + CHECK_TOLERANCE


# --------------------------------------------------------------------------- NLP rows and costs
@pytest.mark.parametrize("bound", [0.1, 0.15])
def test_per_input_bounds_hold_in_the_refined_plan(bound):
    plan = stratopt.Planner("configs/unicycle.yaml").plan()
    refined = plan.refine(objective="effort", constraints={"input_bounds": {"w": [-bound, bound]}})
    assert refined.outcome.refinement.success and float(refined.described_errors.max()) < EXACT
    w = np.array([s.u[1] for s in refined.segments])
    assert float(np.max(np.abs(w))) <= bound + 1e-9
    free = plan.refine(objective="effort")
    assert float(np.max(np.abs([s.u[1] for s in free.segments]))) > bound  # the bound acts


@pytest.mark.parametrize("weight", [1.0, 10.0])
def test_a_cost_term_moves_the_optimum(weight):
    """effort + w ∫ th^2 dt keeps the heading smaller than effort alone (dense integral)."""
    plan = stratopt.Planner("configs/unicycle.yaml").plan()
    plain = plan.refine(objective="effort", cost=[{"name": "th2", "expr": "th**2", "weight": 0.0}])
    heavy = plan.refine(
        objective="effort", cost=[{"name": "th2", "expr": "th**2", "weight": weight}]
    )
    assert plain.outcome.refinement.success and heavy.outcome.refinement.success
    assert float(heavy.described_errors.max()) < EXACT
    th2_plain = plain.constraints.costs["th2"]  # weight 0: reported as 0
    assert th2_plain == 0.0
    states_plain = _dense_states(plain)[:, 2]
    states_heavy = _dense_states(heavy)[:, 2]
    assert float(np.mean(states_heavy**2)) < 0.8 * float(np.mean(states_plain**2))
    assert heavy.constraints.costs["th2"] > 0


def test_the_nlp_cost_is_the_trapezoid_rule_at_the_nodes():
    """The refined objective with a cost term equals effort + w sum dt (c_i + c_{i+1}) / 2 at the
    returned plan's node states (closeness weights 0 for a clean read)."""
    planner = stratopt.Planner("configs/unicycle.yaml")
    plan = planner.plan()
    system = planner.system
    _, _, th = system.states
    weight = 2.0
    opts = RefinementOptions(
        objective="effort",
        regularisation=0.0,
        compact=False,
        coarse_start=None,
        cost=(CostTerm("th2", th**2, weight),),
    )
    res = refine(plan.segments, system, planner.start, plan.plan.waypoints, opts)
    assert res.success
    sim = res.simulation
    th_nodes = sim.boundary_states[:, 2]
    dt = np.array([s.duration for s in res.segments])
    trapezoid = weight * float(np.sum(dt * (th_nodes[:-1] ** 2 + th_nodes[1:] ** 2) / 2))
    assert math.isclose(res.objective, res.effort + trapezoid, rel_tol=1e-6)


# --------------------------------------------------------------------------- infeasible sets
@pytest.mark.parametrize(
    ("constraints", "named"),
    [
        ({"path": [{"name": "pole", "expr": "x**2 + (y - 1)**2 - 0.1**2"}]}, "pole"),  # goal in it
        ({"state_bounds": {"x": [0.5, 2.0]}}, "x >= 0.5"),  # excludes the start
        ({"state_bounds": {"y": [-1.0, 0.5]}}, "y <= 0.5"),  # excludes the goal
    ],
)
def test_points_outside_the_constraints_are_refused_before_planning(constraints, named):
    with pytest.raises(ConstraintError, match=re_escape(named)):
        stratopt.Planner("configs/unicycle.yaml", constraints=constraints).plan()
    plan = stratopt.Planner("configs/unicycle.yaml").plan()
    with pytest.raises(ConstraintError, match=re_escape(named)):
        plan.refine(constraints=constraints)


def re_escape(text: str) -> str:
    import re

    return re.escape(text)


def test_an_infeasible_nlp_names_the_constraint_and_stops():
    """A goal inside a moat (free inside a small disc or outside a ring): the node pieces are
    fixed at the warm start, IPOPT reports infeasibility, the message names the constraint."""
    plan = stratopt.Planner("configs/unicycle.yaml").plan()
    moat = {
        "path": [
            {"name": "moat", "expr": ["0.05**2 - x**2 - (y-1)**2", "x**2 + (y-1)**2 - 0.2**2"]}
        ]
    }
    refined = plan.refine(objective="effort", constraints=moat)
    assert refined.status == "refine_failed"
    assert "moat" in refined.outcome.refinement.message
    assert refined.constraints.violated  # the LS plan kept is checked and reported
    # the message says the refinement ran and failed, not that the plan was never refined
    assert "did not converge from this plan" in refined.constraints.message()
    assert "an unrefined plan" not in refined.constraints.message()


# --------------------------------------------------------------------------- YAML errors
BASE = """name: bad
problem: {problem}
start: {{x: 0, y: 0, th: 0}}
waypoints:
  - {{x: 0, y: 1, th: 0}}
"""


@pytest.mark.parametrize(
    ("section", "field", "reason"),
    [
        (
            "constraints:\n  state_bounds: {nope: 1.0}\n",
            "constraints.state_bounds.nope",
            "not a state",
        ),
        ("constraints:\n  input_bounds: {x: 1.0}\n", "constraints.input_bounds.x", "not an input"),
        ("constraints:\n  state_bounds: {x: [2, 1]}\n", "constraints.state_bounds.x", "lo < hi"),
        (
            "constraints:\n  state_bounds: {x: [1, 2, 3]}\n",
            "constraints.state_bounds.x",
            "two values",
        ),
        (
            "constraints:\n  path:\n    - {name: p, expr: 'q**2 - 1'}\n",
            "constraints.path[0].expr",
            "q",
        ),
        (
            "constraints:\n  path:\n    - {name: p, expr: \"__import__('os').system('true')\"}\n",
            "constraints.path[0].expr",
            "",
        ),
        (
            "constraints:\n  path:\n    - {name: p, expr: 'v - 1'}\n",
            "constraints.path[0].expr",
            "v",
        ),
        ("refine:\n  cost:\n    - {expr: 'zz**2'}\n", "refine.cost[0].expr", "zz"),
        ("refine:\n  cost:\n    - {expr: 'th**2', weight: -1}\n", "refine.cost.0.weight", ""),
        ("constraints:\n  walls: []\n", "constraints", "unknown key 'walls'"),
    ],
)
def test_bad_constraints_name_file_line_and_field(tmp_path, section, field, reason):
    path = tmp_path / "bad.yaml"
    text = BASE.format(problem=ROOT / "problems" / "unicycle.yaml") + section
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_run(path)
    err = info.value
    assert err.file is not None and Path(err.file).name == "bad.yaml"
    assert err.line is not None and err.line >= 6  # in the section, not at the top
    assert field.split(".")[0] in (err.field or "")
    assert reason in str(err)


def test_constraints_in_yaml_and_in_the_api_agree():
    """The same constraint set through the config file and through Planner(constraints=)."""
    run = load_run(CONFIGS / "kinematic_car_bounded.yaml")
    assert dict(run.constraints.state_bounds) == {"phi": (-1.2, 1.2)}
    api = stratopt.Planner("configs/kinematic_car.yaml", constraints={"state_bounds": {"phi": 1.2}})
    assert api.run.constraints.state_bounds == run.constraints.state_bounds


def test_compare_state_bounds_are_the_constraint_rows():
    """compare.state_bounds is the symmetric shorthand of constraints.state_bounds: the same
    rows, and the run's constraints: join them in a comparison."""
    from stratopt.compare.runner import comparison_constraints, state_bound_constraints
    from stratopt.config.constraints import build_constraints

    run = load_run(CONFIGS / "compare" / "kinematic_car.yaml")
    system = stratopt.Planner(run).system
    rows = state_bound_constraints(system, {"phi": 1.2})
    own = build_constraints(
        stratopt.Planner(run, constraints={"state_bounds": {"phi": [-1.2, 1.2]}}).run.constraints,
        run.problem,
    ).path_constraints(system)
    assert [(r.name, r.pieces, r.lower) for r in rows] == [(r.name, r.pieces, r.lower) for r in own]
    merged = comparison_constraints(run, system)
    assert [b.describe() for b in merged.state_bounds] == ["|phi| <= 1.2"]
    phi = system.states[2]
    assert rows[0].pieces == (sp.Float(1.2) - phi,)


# --------------------------------------------------------------------------- the command line
def _solve(config: Path, out: Path, *extra: str) -> tuple[int, dict]:
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "stratopt",
            "solve",
            str(config),
            "-o",
            str(out),
            "--outputs",
            "plan",
            "--json",
            *extra,
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=600,
    )
    return proc.returncode, json.loads(proc.stdout)


@pytest.mark.parametrize(("refined", "code"), [(False, EXIT_CHECK_FAILED), (True, EXIT_OK)])
def test_solve_exits_5_on_a_violated_constraint(tmp_path, refined, code):
    text = (CONFIGS / "unicycle_obstacle.yaml").read_text()
    text = text.replace("problem: ../problems/", f"problem: {ROOT / 'problems'}/")
    if not refined:
        text = text.replace("refine: {enabled: true, objective: effort}", "")
    config = tmp_path / "obstacle.yaml"
    config.write_text(text)
    got, report = _solve(config, tmp_path / "out")
    assert got == code, report
    record = report["summary"]["runs"][0]["constraints"]
    assert record["samples_per_segment"] >= DENSE_SAMPLES_PER_SEGMENT
    assert record["violated"] is (not refined)
    assert (record["counts"]["pole"] > 0) is (not refined)
    if not refined:
        assert "violate their constraints" in report["error"]
    plan = json.loads((tmp_path / "out" / "plan.json").read_text())
    assert plan["info"]["constraints"]["counts"] == record["counts"]


def test_solve_refuses_a_goal_inside_an_obstacle(tmp_path):
    text = (CONFIGS / "unicycle_obstacle.yaml").read_text()
    text = text.replace("problem: ../problems/", f"problem: {ROOT / 'problems'}/")
    text = text.replace("(y - 0.5)**2 - 0.3**2", "(y - 1)**2 - 0.3**2")
    config = tmp_path / "inside.yaml"
    config.write_text(text)
    got, report = _solve(config, tmp_path / "out")
    assert got == EXIT_BAD_INPUT
    assert "pole" in report["error"] and "waypoints[0]" in report["error"]
