"""Model B (regrasp across an edge): carrier LARC, no slip, force closure, the demos (b) and (c)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stratopt.config import ConfigError
from stratopt.config.relocation import load_manipulation_problem, load_regrasp_run
from stratopt.manipulation.check import check_plan
from stratopt.manipulation.driver import plan_relocation
from stratopt.manipulation.estimate import (
    POSE_NAMES,
    PoseEstimate,
    estimate_pose,
    force_normal_check,
    pose_errors,
    pose_truth,
)
from stratopt.manipulation.forces import (
    min_norm_contact_forces,
    normal_interval_from_forces,
    palm_friction_wrench,
)
from stratopt.manipulation.palm import PalmPlanner
from stratopt.manipulation.regrasp import Polygon, RegraspModel, force_closure_margin

from .manipulation_fixtures import REGRASP_GROUP

pytestmark = pytest.mark.xdist_group(REGRASP_GROUP)
ROOT = Path(__file__).resolve().parents[1]
ESTIMATE_TOLERANCE = 1e-4
"""Bisected corners are within the bracket (about 3e-5); fitted lines are exact to rounding."""


@pytest.fixture(scope="module")
def demo(regrasp_demo):
    """(run, result, check) of configs/regrasp.yaml, solved once per test run."""
    return regrasp_demo.triple


@pytest.fixture(scope="module")
def collision():
    """(run, result, check) of configs/regrasp_collision.yaml (planned here only: no figures)."""
    run = load_regrasp_run(ROOT / "configs" / "regrasp_collision.yaml")
    res = plan_relocation(run)
    return run, res, check_plan(run.truth, run.true_start, res.segments)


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
    from stratopt.plan import Segment

    k = next(i for i, s in enumerate(res.segments) if s.stratum == "S12_12")
    bad = [*res.segments[: k + 1]]
    bad[-1] = Segment(bad[-1].stratum, bad[-1].duration, bad[-1].u, "held: grasp")
    chk = check_plan(run.truth, run.true_start, bad)
    assert not chk.ok and any("held but force_closure_margin" in v for v in chk.violations)


def test_demo_ends_on_faces_2_and_4_in_force_closure(demo):
    run, res, _ = demo
    assert res.success, res.message
    assert res.final_assignment == {"1": "4", "2": "2"}
    assert run.truth.grasp_margin(res.final, res.final_assignment) > 0.4
    assert res.bottom_sequence == ["S12_13", "S12_12", "S12_42"]
    kinds = [d.kind for d in res.decisions]
    assert "force_closure_repair" in kinds and "obstacle_go_around" in kinds


def test_estimates_close_to_truth(demo):
    run, res, _ = demo
    g = run.truth.geometry
    for a, e in res.estimates["faces"].items():
        assert abs(e["offset"] - g.polygon.offset(a)) < ESTIMATE_TOLERANCE
    corners = res.estimates["corners"]
    assert set(corners) == {"12", "23", "34", "41"}
    for c, e in corners.items():
        assert np.linalg.norm(np.array(e["estimate"]) - g.polygon.corner(c)) < ESTIMATE_TOLERANCE
        if "bisection" in e:
            assert (
                np.linalg.norm(np.array(e["bisection"]) - g.polygon.corner(c)) < ESTIMATE_TOLERANCE
            )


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


# ---------------------------------------------------------------------- step 4: forces, pose
def _opposite_grasp(A=0.05):
    return np.array([[A, 0.0], [-A, 0.0]]), np.array([[-1.0, 0.0], [1.0, 0.0]])


def test_min_norm_forces_unloaded_grasp_is_the_preload():
    pts, ns = _opposite_grasp()
    cf = min_norm_contact_forces(pts, ns, 0.5, [0, 0, 0], 0.5, [0, 0])
    assert cf.feasible
    assert np.allclose(cf.forces, [[-0.5, 0.0], [0.5, 0.0]], atol=1e-12)
    assert np.allclose(cf.utilisation, 0.0) and cf.squeeze[0] == pytest.approx(0.5)


def test_min_norm_forces_torque_load_closed_form():
    """A torque tau about the centre is balanced by tangential forces tau / (2A) on x = +-A."""
    pts, ns = _opposite_grasp(0.05)
    tau, f_min, mu = 0.01, 0.5, 0.5
    cf = min_norm_contact_forces(pts, ns, mu, [0, 0, tau], f_min, [0, 0])
    assert cf.feasible and cf.residual < 1e-12
    assert np.allclose(np.abs(cf.tangential), tau / 0.1, atol=1e-12)
    assert np.allclose(cf.normal, f_min, atol=1e-12)
    assert cf.max_utilisation == pytest.approx(tau / 0.1 / (mu * f_min))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_min_norm_forces_match_an_independent_qp(seed):
    """The exact 1-D solution agrees with SLSQP on the full 4-variable QP (random loads)."""
    from scipy.optimize import minimize

    from stratopt.manipulation.forces import grasp_matrix

    rng = np.random.default_rng(seed)
    pts = np.array([[0.05, rng.uniform(-0.02, 0.02)], [-0.05, rng.uniform(-0.02, 0.02)]])
    ns = np.array([[-1.0, 0.0], [1.0, 0.0]])
    w = rng.uniform(-0.05, 0.05, 3)
    mu, f_min = 0.6, 0.4
    cf = min_norm_contact_forces(pts, ns, mu, w, f_min, [0, 0])
    G = grasp_matrix(pts, [0, 0])
    cons = [{"type": "eq", "fun": lambda f: G @ f + w}]
    for i in range(2):
        n, t = ns[i], np.array([-ns[i][1], ns[i][0]])
        sl = slice(2 * i, 2 * i + 2)
        cons += [
            {"type": "ineq", "fun": lambda f, n=n, sl=sl: n @ f[sl] - f_min},
            {"type": "ineq", "fun": lambda f, n=n, t=t, sl=sl: mu * n @ f[sl] - t @ f[sl]},
            {"type": "ineq", "fun": lambda f, n=n, t=t, sl=sl: mu * n @ f[sl] + t @ f[sl]},
        ]
    ref = minimize(lambda f: f @ f, np.array([-1.0, 0, 1.0, 0]), constraints=cons, tol=1e-14)
    assert ref.success and cf.feasible
    assert np.allclose(cf.forces.ravel(), ref.x, atol=1e-6)


def test_adjacent_faces_cannot_balance_with_preload():
    pts = np.array([[0.05, 0.0], [0.0, 0.035]])
    ns = np.array([[-1.0, 0.0], [0.0, -1.0]])
    cf = min_norm_contact_forces(pts, ns, 0.5, [0, 0, 0], 0.5, [0, 0])
    assert not cf.feasible and "friction cone" in cf.message


def test_palm_friction_wrench_translation_and_rotation():
    """Translation: f = -mu_p W v/|v|, no torque; rotation: tau = -mu_p W/(4AB) int |r| dA."""
    from scipy.integrate import dblquad

    A, B, mu_p, W = 0.05, 0.035, 0.3, 2.0
    w = palm_friction_wrench([0, 0], 0.4, Polygon.rectangle(A, B), [0.3, -0.4, 0.0], mu_p, W)
    assert np.allclose(w[:2], -mu_p * W * np.array([0.6, -0.8]), atol=1e-12)
    assert abs(w[2]) < 1e-12
    w = palm_friction_wrench(
        [0, 0], 0.0, Polygon.rectangle(A, B), [0.0, 0.0, 0.2], mu_p, W, grid=200
    )
    integral, _ = dblquad(lambda y, x: np.hypot(x, y), -A, A, -B, B)
    assert np.allclose(w[:2], 0.0, atol=1e-12)
    assert w[2] == pytest.approx(-mu_p * W / (4 * A * B) * integral, rel=1e-4)


def test_normal_interval_from_forces():
    iv = normal_interval_from_forces([[1.0, 0.0], [1.0, 0.2]], 0.5)
    half = np.arctan(0.5)
    assert iv == pytest.approx((np.arctan2(0.2, 1.0) - half, half))
    assert normal_interval_from_forces([[1.0, 0.0], [0.0, 1.0]], 0.5) is None


def test_pose_estimate_exact_points_and_unobservable():
    from stratopt.manipulation.regrasp import rotation

    A, B, th, o = 0.05, 0.035, 0.3, np.array([0.08, -0.02])
    R = rotation(th)
    pts = {
        "1": [o + R @ [A, y] for y in (-0.01, 0.0, 0.02)],
        "2": [o + R @ [x, B] for x in (-0.02, 0.01)],
        "3": [o + R @ [-A, y] for y in (-0.02, 0.01)],
        "4": [o + R @ [x, -B] for x in (0.0, 0.03)],
    }
    rect = Polygon.rectangle(A, B)
    est = estimate_pose(pts, {}, th + 0.05, rect)
    assert est.unobservable == []
    for name, truth in zip((*POSE_NAMES, "A", "B"), (*o, th, A, B), strict=True):
        assert abs(est.values[name] - truth) < 1e-9
    only = estimate_pose({"1": pts["1"], "3": pts["3"]}, {}, th, rect)
    assert {"B"} <= set(only.unobservable) and only.values["B"] is None
    assert only.values["A"] == pytest.approx(A, abs=1e-9)


def test_demo_estimates_pose_and_forces(demo):
    run, res, chk = demo
    truth = pose_truth(run.truth, res.final)
    pose = PoseEstimate(**res.estimates["pose_estimate"])
    errors = pose_errors(pose, truth)
    assert pose.unobservable == []
    assert max(errors[n] for n in ("x_o", "y_o", "A", "B")) < 1e-5
    assert errors["th_o"] < 1e-4
    F = chk.forces
    assert F["samples"] > 0 and F["infeasible"] == 0
    assert 0 < F["max_utilisation"] < 1
    assert F["min_normal_force"] >= run.truth.load.min_normal_force - 1e-9
    fitted = {a: e["normal"] for a, e in res.estimates["faces"].items()}
    poly = run.truth.geometry.polygon
    check = force_normal_check(F["face_forces"], fitted, run.truth.geometry.mu, poly)
    assert set(check) == set(poly.faces)
    assert all(r["consistent_fitted"] and r["consistent_true"] for r in check.values())


def test_load_section_error_reports_line(tmp_path):
    text = (ROOT / "problems" / "regrasp.yaml").read_text()
    text = text.replace("palm_friction: 0.3", "palm_friction: -1")
    p = tmp_path / "bad_load.yaml"
    p.write_text(text)
    line = next(i for i, s in enumerate(text.splitlines(), 1) if "palm_friction:" in s)
    with pytest.raises(ConfigError) as exc:
        load_manipulation_problem(p)
    assert f"bad_load.yaml:{line}" in str(exc.value) and "palm_friction" in str(exc.value)


# ---------------------------------------------------------------------- step 5 branches
SEQUENCE_PROBLEM = """name: regrasp_sequence
parameters: {A: 0.05, B: 0.06, mu: 0.5, clearance: 0.02, corner_margin: 0.008,
             finger_gap: 0.04, reach: 0.2}
manipulation: {kind: regrasp, carrier_inputs: [v, w]}
"""
SEQUENCE_RUN = """name: regrasp_sequence
problem: problem.yaml
start: {x_p: 0.0, y_p: 0.0, th_p: 0.0, x_o: 0.08, y_o: 0.0, th_o: 0.0,
        x_1: 0.13, y_1: -0.03, h_1: -0.01, x_2: 0.13, y_2: 0.03, h_2: -0.01}
start_faces: {"1": "1", "2": "1"}
goal: {"1": "1", "2": "3"}
relocation_order: ["2"]
belief: {A: 0.05, B: 0.06}
options: {scan_spacing: 0.01, scan_points: 1, corner_probes: 6}
"""
BLOCKED_PROBLEM = """name: regrasp_blocked
parameters: {A: 0.05, B: 0.02, mu: 3.0, clearance: 0.02, corner_margin: 0.008,
             finger_gap: 0.088, reach: 0.2}
manipulation: {kind: regrasp, carrier_inputs: [v, w]}
"""
BLOCKED_RUN = """name: regrasp_blocked
problem: problem.yaml
start: {x_p: 0.0, y_p: 0.0, th_p: 0.0, x_o: 0.06, y_o: 0.0, th_o: 0.0,
        x_1: 0.11, y_1: 0.01, h_1: -0.01, x_2: 0.01, y_2: 0.01, h_2: -0.01}
start_faces: {"1": "1", "2": "3"}
goal: {"1": "4", "2": "2"}
relocation_order: ["2", "1"]
belief: {A: 0.05, B: 0.02}
options: {scan_spacing: 0.004, scan_points: 1, corner_probes: 6, obstacle_strategy: over,
          collision_strategy: STRATEGY}
"""
"""Face 1 is 0.04 long and the gap 0.088: finger 1 cannot make room for finger 2's target on face
2 (alternate), and no point of face 4 keeps the gap from that target (simultaneous). With mu = 3
the goal faces 2 and 4 (0.04 apart) admit a force-closure pair 0.088 apart (offset 0.078 along
them: 63 deg from the normals < atan(3) = 71.6 deg); with mu = 0.5 they do not (issue 28: refused
before any motion, :func:`test_goal_closing_only_closer_than_the_gap_is_refused`)."""


def _write_run(tmp_path, problem: str, run: str):
    (tmp_path / "problem.yaml").write_text(problem)
    path = tmp_path / "run.yaml"
    path.write_text(run)
    return path


@pytest.fixture(scope="module")
def simultaneous(regrasp_simultaneous_demo):
    """(run, result, check) of configs/regrasp_simultaneous.yaml, solved once per test run."""
    return regrasp_simultaneous_demo.triple


def test_simultaneous_relocation(simultaneous):
    run, res, chk = simultaneous
    assert res.success, res.message
    assert chk.ok, chk.violations
    kinds = [d.kind for d in res.decisions]
    assert "collision_simultaneous" in kinds and "collision_alternate" not in kinds
    d = next(d for d in res.decisions if d.kind == "collision_simultaneous")
    gap = run.model.geometry.finger_gap + run.options.collision_margin
    assert d.data["min_distance"] >= gap
    assert kinds.index("collision_simultaneous") < kinds.index("relocated")
    # both fingers free at once: the no-contact stratum S_0, with both fingers' inputs moving
    both = [s for s in res.segments if s.stratum == "S0" and s.label.startswith("relocation")]
    u1 = [run.model.input_index(n) for n in ("u_1x", "u_1y", "u_1h")]
    u2 = [run.model.input_index(n) for n in ("u_2x", "u_2y", "u_2h")]
    assert any(any(s.u[i] != 0 for i in u1) and any(s.u[i] != 0 for i in u2) for s in both)
    assert chk.worst_limit[1] >= 0 and chk.min_held_margin > 0
    assert res.final_assignment == {"1": "4", "2": "2"}


def test_auto_prefers_simultaneous_when_both_fingers_relocate(simultaneous):
    run0, _, _ = simultaneous
    run = load_regrasp_run(ROOT / "configs" / "regrasp_simultaneous.yaml", model=run0.truth)
    run.options.collision_strategy = "auto"
    res = plan_relocation(run)
    assert res.success, res.message
    assert "collision_simultaneous" in [d.kind for d in res.decisions]


def test_auto_falls_back_to_alternate(simultaneous, monkeypatch):
    from stratopt.manipulation import regrasp_steps as rp

    def blocked(self, first, second, problems):
        raise rp.RelocationError("simultaneous: blocked for the test")

    monkeypatch.setattr(rp.RegraspSteps, "_simultaneous", blocked)
    run0, _, _ = simultaneous
    run = load_regrasp_run(ROOT / "configs" / "regrasp_simultaneous.yaml", model=run0.truth)
    run.options.collision_strategy = "auto"
    res = plan_relocation(run)
    assert res.success, res.message
    kinds = [d.kind for d in res.decisions]
    assert kinds.index("collision_simultaneous_failed") < kinds.index("collision_alternate")


def test_sequence_of_relocations(tmp_path):
    run = load_regrasp_run(_write_run(tmp_path, SEQUENCE_PROBLEM, SEQUENCE_RUN))
    res = plan_relocation(run)
    assert res.success, res.message
    seq = next(d for d in res.decisions if d.kind == "relocation_sequence")
    assert seq.data["sequence"] == ["1", "2", "3"]
    relocated = [d for d in res.decisions if d.kind == "relocated"]
    assert [d.finger for d in relocated] == ["2", "2"]
    assert res.final_assignment == {"1": "1", "2": "3"}
    assert res.bottom_sequence == ["S12_11", "S12_12", "S12_13"]
    assert run.truth.grasp_margin(res.final, res.final_assignment) > 0.4
    chk = check_plan(run.truth, run.true_start, res.segments)
    assert chk.ok, chk.violations
    assert chk.min_transfer_clearance > 0 and chk.worst_limit[1] >= 0


@pytest.mark.parametrize(
    ("strategy", "expected"),
    [
        ("auto", ["simultaneous: no point of face 4", "alternate: finger 1 cannot move"]),
        ("alternate", ["alternate: finger 1 cannot move far enough along face 1"]),
        ("simultaneous", ["simultaneous: no point of face 4 keeps finger 1"]),
    ],
)
def test_no_collision_strategy_works(tmp_path, strategy, expected):
    run = load_regrasp_run(
        _write_run(tmp_path, BLOCKED_PROBLEM, BLOCKED_RUN.replace("STRATEGY", strategy))
    )
    res = plan_relocation(run)
    assert res.status == "failed"
    for text in expected:
        assert text in res.message
    assert res.decisions[-1].kind == "stop" and res.decisions[-1].message.startswith("failed")
    assert "relocated" not in [d.kind for d in res.decisions]


def test_goal_closing_only_closer_than_the_gap_is_refused(tmp_path):
    """The blocked case with mu = 0.5: the goal faces close a grasp only straight across (0.04
    apart), closer than finger_gap 0.088: refused before any motion, naming the gap."""
    problem = BLOCKED_PROBLEM.replace("mu: 3.0", "mu: 0.5")
    text = BLOCKED_RUN.replace("STRATEGY", "auto")
    res = plan_relocation(load_regrasp_run(_write_run(tmp_path, problem, text)))
    assert res.status == "refused" and res.segments == []
    assert "no force closure at the goal keeping finger_gap" in res.message
    assert "finger_gap 0.088" in res.message


def test_adjacent_goal_is_refused_before_the_simultaneous_branch(tmp_path):
    """Finger 1 staying on face 1 and finger 2 going to face 2 (the former test of the
    simultaneous branch's "finger 1 has no relocation") is a goal on adjacent faces of a
    rectangle: no force closure is possible, so it is refused before any motion (issue 15)."""
    text = BLOCKED_RUN.replace("STRATEGY", "simultaneous").replace(
        'goal: {"1": "4", "2": "2"}', 'goal: {"1": "1", "2": "2"}'
    )
    problem = BLOCKED_PROBLEM.replace("mu: 3.0", "mu: 0.5")  # atan(3) > 45 deg: corners close
    res = plan_relocation(load_regrasp_run(_write_run(tmp_path, problem, text)))
    assert res.status == "refused" and "adjacent faces 1 and 2" in res.message
    assert res.segments == [] and res.decisions[1].kind == "refused"


def test_collision_strategy_option_validated(tmp_path):
    text = BLOCKED_RUN.replace("STRATEGY", "sideways")
    path = _write_run(tmp_path, BLOCKED_PROBLEM, text)
    line = next(i for i, s in enumerate(text.splitlines(), 1) if "collision_strategy" in s)
    with pytest.raises(ConfigError) as exc:
        load_regrasp_run(path)
    msg = str(exc.value)
    assert f"run.yaml:{line}" in msg and "collision_strategy" in msg and "simultaneous" in msg


def test_regrasp_report_html_embeds_the_figures_and_the_animation(regrasp_demo):
    html = (regrasp_demo.directory / "report.html").read_text()
    assert html.count('src="data:image/png;base64,') == 3
    assert html.count('src="data:image/gif;base64,') == 1
