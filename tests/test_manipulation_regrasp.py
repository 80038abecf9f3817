"""Model B (regrasp across an edge): carrier LARC, no slip, force closure, the demos (b) and (c)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stratopt.config import ConfigError
from stratopt.manipulation.loader import load_manipulation_problem
from stratopt.manipulation.palm import PalmPlanner
from stratopt.manipulation.regrasp import RegraspModel, force_closure_margin
from stratopt.manipulation.regrasp_planner import (
    RegraspPlanner,
    check_regrasp_plan,
    load_regrasp_run,
)

ROOT = Path(__file__).resolve().parents[1]
ESTIMATE_TOLERANCE = 1e-4
"""Bisected corners are within the bracket (about 3e-5); fitted lines are exact to rounding."""


@pytest.fixture(scope="module")
def demo():
    run = load_regrasp_run(ROOT / "configs" / "regrasp.yaml")
    res = RegraspPlanner(run).plan()
    return run, res, check_regrasp_plan(run.model, run.start, res.segments)


@pytest.fixture(scope="module")
def collision():
    run = load_regrasp_run(ROOT / "configs" / "regrasp_collision.yaml")
    res = RegraspPlanner(run).plan()
    return run, res, check_regrasp_plan(run.model, run.start, res.segments)


def test_palm_planner_reaches_sideways_pose(demo):
    run, _, _ = demo
    planner = PalmPlanner(run.model.system, "S12_13", run.model.palm, 2)
    res = planner.plan(run.start, np.array([0.0, 0.3, 0.0]), 1e-9)
    assert res.success, res.message
    assert "[1,2]" in res.elements
    assert np.max(np.abs(res.final[:3] - [0.0, 0.3, 0.0])) < 1e-8
    # the object and the tips do not move in the palm frame
    assert np.max(np.abs(res.final[3:] - run.start[3:])) < 1e-12


def test_one_input_carrier_fails_larc_with_reachable_directions():
    full = load_manipulation_problem(ROOT / "problems" / "regrasp.yaml")
    model = RegraspModel(full.geometry, ("v",), "no_turn")
    x0 = np.zeros(len(model.states))
    x0[model.state_index("x_1")], x0[model.state_index("h_1")] = 0.05, -0.01
    x0[model.state_index("x_2")], x0[model.state_index("h_2")] = -0.05, -0.01
    res = PalmPlanner(model.system, "S12_13", model.palm, 2).plan(x0, np.array([0, 0.3, 0]))
    assert res.status == "not_controllable"
    assert res.reachable == ["1*d/dx_p"]
    assert len(res.missing) == 2 and "LARC fails" in res.message


def test_no_slip_and_clean_resimulation(demo):
    _, res, chk = demo
    assert chk.ok, chk.violations
    assert chk.max_slip <= 1e-9
    assert chk.min_clearance >= -1e-9
    assert not chk.simulation.violations
    assert float(np.max(np.abs(chk.simulation.final - res.final))) < 1e-9


def test_force_closure_where_held_and_adjacent_faces_not(demo):
    _, res, chk = demo
    assert chk.held_samples > 0 and chk.min_held_margin > 0
    assert chk.resting_margins and max(chk.resting_margins) < 0
    mu = 0.5
    # opposite faces, aligned: margin atan(mu); adjacent faces (1 and 2) never for mu < 1
    assert force_closure_margin([1, 0], [-1, 0], [-1, 0], [1, 0], mu) == pytest.approx(
        np.arctan(mu)
    )
    assert force_closure_margin([1, 0.2], [-1, 0], [0.3, 1], [0, -1], mu) < 0
    adjacent = [d for d in res.decisions if d.kind == "relocated" and d.data["adjacent"]]
    assert adjacent and all(d.data["margin"] < 0 for d in adjacent)


def test_plan_claiming_held_without_force_closure_is_rejected(demo):
    run, res, _ = demo
    from stratopt.simulate import Segment

    k = next(i for i, s in enumerate(res.segments) if s.stratum == "S12_12")
    bad = [*res.segments[: k + 1]]
    bad[-1] = Segment(bad[-1].stratum, bad[-1].duration, bad[-1].u, "held: grasp")
    chk = check_regrasp_plan(run.model, run.start, bad)
    assert not chk.ok and any("not in force closure" in v for v in chk.violations)


def test_demo_ends_on_faces_2_and_4_in_force_closure(demo):
    run, res, _ = demo
    assert res.success, res.message
    assert res.final_faces == {"1": "4", "2": "2"}
    assert run.model.grasp_margin(res.final, res.final_faces) > 0.4
    assert res.bottom_sequence == ["S12_13", "S12_12", "S12_42"]
    kinds = [d.kind for d in res.decisions]
    assert "force_closure_repair" in kinds and "obstacle_go_around" in kinds


def test_estimates_close_to_truth(demo):
    run, res, _ = demo
    g = run.model.geometry
    for a, e in res.faces.items():
        assert abs(e.offset - g.offset(a)) < ESTIMATE_TOLERANCE
    assert set(res.corners) == {"12", "23", "34", "41"}
    for c, e in res.corners.items():
        assert np.linalg.norm(np.array(e["estimate"]) - g.corner(c)) < ESTIMATE_TOLERANCE
        if "bisection" in e:
            assert np.linalg.norm(np.array(e["bisection"]) - g.corner(c)) < ESTIMATE_TOLERANCE


def test_collision_case_takes_step5_branch(collision):
    _, res, chk = collision
    assert res.success, res.message
    assert chk.ok, chk.violations
    kinds = [d.kind for d in res.decisions]
    assert "collision_alternate" in kinds and "obstacle_lift_over" in kinds
    assert kinds.index("collision_alternate") < kinds.index("relocated")
    assert chk.worst_limit[1] >= 0 and chk.min_over_height >= 0.02


def test_bad_mu_reports_file_and_line(tmp_path):
    text = (ROOT / "problems" / "regrasp.yaml").read_text().replace("mu: 0.5", "mu: -0.2")
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    line = next(i for i, s in enumerate(text.splitlines(), 1) if s.strip().startswith("mu:"))
    with pytest.raises(ConfigError) as exc:
        load_manipulation_problem(p)
    msg = str(exc.value)
    assert f"bad.yaml:{line}" in msg and "mu" in msg and "non-negative" in msg
