"""Model B on a general convex polygon and the issue-15 model-B failures (refused or solved).

Each failure of issue 15 that concerns the regrasp is one test: the goal on adjacent faces is
refused before any motion (exit 4, status ``refused``), the carrier with one input is refused as
not controllable with the reachable directions (exit 3), the fingers that swap sides stop with a
clear reason and a plan that keeps its own checks; a seeded polygon of the suite's generator
solves and re-simulates clean.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from stratopt.config.errors import ConfigError
from stratopt.errors import EXIT_NOT_CONTROLLABLE, EXIT_NOT_CONVERGED, ModelError
from stratopt.manipulation.regrasp import Polygon

from .manipulation_fixtures import REGRASP_GROUP, invoke_cli

ROOT = Path(__file__).resolve().parent.parent
PROBLEM = ROOT / "problems" / "regrasp.yaml"
DEMO = ROOT / "configs" / "regrasp.yaml"


def _config(tmp_path: Path, name: str, *, goal=None, problem=None, **changes) -> Path:
    """The committed demo run with ``goal`` (and a problem file) replaced."""
    run = yaml.safe_load(DEMO.read_text())
    run["name"] = name
    run["problem"] = str(problem or PROBLEM)
    if goal is not None:
        run["goal"] = goal
    run.update(changes)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(run))
    return path


# ---------------------------------------------------------------------- the polygon
def test_rectangle_faces_match_the_documented_numbering():
    P = Polygon.rectangle(0.05, 0.035)
    assert P.faces == ("1", "2", "3", "4")
    assert np.allclose([P.normal(a) for a in P.faces], [(1, 0), (0, 1), (-1, 0), (0, -1)])
    assert [P.offset(a) for a in P.faces] == [0.05, 0.035, 0.05, 0.035]
    assert np.allclose(P.corner("12"), (0.05, 0.035))
    assert P.centrally_symmetric and P.area == pytest.approx(4 * 0.05 * 0.035)


def test_pentagon_signed_distance_and_adjacency():
    angles = 2 * np.pi * np.arange(5) / 5
    P = Polygon(tuple((0.05 * np.cos(a), 0.05 * np.sin(a)) for a in angles))
    inner = 0.05 * np.cos(np.pi / 5)  # the apothem
    assert P.signed_distance((0.0, 0.0)) == pytest.approx(-inner)
    mid = (P.corner("51") + P.corner("12")) / 2  # midpoint of face 1
    assert P.signed_distance(mid + 0.01 * P.normal("1")) == pytest.approx(0.01)
    assert P.signed_distance(P.corner("12") * 1.2) == pytest.approx(0.01)
    assert P.adjacent("1", "5") and not P.adjacent("1", "3")
    assert not P.centrally_symmetric


def test_non_convex_or_clockwise_vertices_are_refused():
    with pytest.raises(ModelError, match="convex"):
        Polygon(((0, 0), (0.05, 0.0), (0.01, 0.01), (0.0, 0.05)))
    with pytest.raises(ModelError, match="convex"):
        Polygon(((0.0, 0.0), (0.0, 0.05), (0.05, 0.0)))
    with pytest.raises(ModelError, match="origin must lie inside"):
        Polygon(((0.1, 0.0), (0.2, 0.0), (0.15, 0.05)))


def test_triangle_problem_compiles(tmp_path):
    """A triangle from ``manipulation.vertices``: 3 faces, 9 + 6 + 1 strata, levels and domains
    compile and every stratum keeps its contacts (the model's own validation)."""
    from stratopt.config.relocation import load_manipulation_problem

    problem = yaml.safe_load(PROBLEM.read_text())
    del problem["parameters"]["A"], problem["parameters"]["B"]
    problem["manipulation"]["vertices"] = [[0.05, 0.0], [-0.03, 0.04], [-0.03, -0.04]]
    path = tmp_path / "triangle.yaml"
    path.write_text(yaml.safe_dump(problem))
    model = load_manipulation_problem(path)
    assert model.surface_names == ("1", "2", "3")
    assert len(model.system.strata) == 16
    x = np.zeros(len(model.states))
    x[model.state_index("h_1")] = -0.01
    q = model.geometry.polygon
    p = (q.corner("31") + q.corner("12")) / 2
    x[model.state_index("x_1") : model.state_index("x_1") + 2] = p
    assert model.on_face(x, "1", "1")


def test_belief_with_another_face_count_is_refused(tmp_path):
    from stratopt.config.relocation import load_regrasp_run

    cfg = _config(
        tmp_path, "bad_belief", belief={"vertices": [[0.05, -0.03], [0, 0.05], [-0.05, -0.03]]}
    )
    with pytest.raises(ConfigError, match="3 faces"):
        load_regrasp_run(cfg)


# ---------------------------------------------------------------------- issue 15, model B
@pytest.mark.xdist_group(REGRASP_GROUP)
def test_adjacent_goal_is_refused_before_any_motion(tmp_path):
    cfg = _config(tmp_path, "adjacent", goal={"1": "1", "2": "2"})
    res = invoke_cli("solve", str(cfg), "-o", str(tmp_path / "out"))
    assert res.returncode == EXIT_NOT_CONVERGED
    assert "refused before any motion: no force closure" in res.stdout
    assert "adjacent faces 1 and 2" in res.stdout
    plan = yaml.safe_load((tmp_path / "out" / "plan.json").read_text())
    assert plan["segments"] == [] and plan["status"] == "refused"


@pytest.mark.xdist_group(REGRASP_GROUP)
def test_one_input_carrier_is_not_controllable_exit_3(tmp_path):
    problem = yaml.safe_load(PROBLEM.read_text())
    problem["manipulation"]["carrier_inputs"] = ["v"]
    ppath = tmp_path / "one_input_problem.yaml"
    ppath.write_text(yaml.safe_dump(problem))
    cfg = _config(tmp_path, "one_input", problem=ppath)
    res = invoke_cli("solve", str(cfg), "-o", str(tmp_path / "out"))
    assert res.returncode == EXIT_NOT_CONTROLLABLE
    assert "not controllable" in res.stdout and "reachable directions" in res.stdout
    assert (tmp_path / "out" / "top_view.png").exists()


@pytest.mark.xdist_group(REGRASP_GROUP)
def test_swapping_fingers_never_write_a_violating_plan(tmp_path):
    """Issue 15: the scan and corner probes brought the fingers 0.023 apart (gap 0.04) and the
    plan was written with 275 violations; now every motion is checked as planned."""
    from stratopt.relocation import run_relocation

    cfg = _config(tmp_path, "swap", goal={"1": "3", "2": "1"})
    rel = run_relocation(cfg, tmp_path / "out")
    assert rel.check.status == "ok", rel.check.violations[:3]
    assert rel.result.status == "converged", rel.result.message
    assert "relocation_order" in rel.result.kinds()
    out = invoke_cli("simulate", str(tmp_path / "out" / "plan.json"))
    assert out.returncode == 0, out.stdout


def _solve_case(tmp_path: Path, case):
    from stratopt.relocation import run_relocation

    (tmp_path / "problem.yaml").write_text(yaml.safe_dump(case.problem))
    (tmp_path / "run.yaml").write_text(yaml.safe_dump({**case.run, "problem": "problem.yaml"}))
    return run_relocation(tmp_path / "run.yaml", tmp_path / "out")


@pytest.mark.xdist_group(REGRASP_GROUP)
@pytest.mark.parametrize("faces", [5, 6])
def test_generated_polygon_solves_and_resimulates_clean(tmp_path, faces):
    """The first feasible seeded pentagon and hexagon of the suite's generator (seed 1; the
    two-finger stream, as drawn before the thin and passing kinds were added)."""
    from benchmarks.relocation_suite.top import draw_kind

    case = next(
        c
        for c in draw_kind("two", 1, 9)
        if c.feasible and len(c.problem["manipulation"]["vertices"]) == faces
    )
    rel = _solve_case(tmp_path, case)
    assert rel.result.status == "converged", rel.result.message
    assert rel.check.status == "ok"
    assert rel.result.estimates["pose_estimate"]["values"]["th_o"] is not None


@pytest.mark.xdist_group(REGRASP_GROUP)
def test_generated_adjacent_goal_is_refused(tmp_path):
    from benchmarks.relocation_suite.top import draw_kind

    case = next(c for c in draw_kind("two", 1, 9) if not c.feasible)
    rel = _solve_case(tmp_path, case)
    assert rel.result.status == "refused" and not rel.result.segments


def test_goal_face_out_of_reach_is_refused_before_any_motion():
    """No point of the goal face lies within ``reach`` of the palm (the object does not move in
    the palm during a relocation): refused at step 0 with the nearest distance."""
    from dataclasses import replace

    from stratopt.config.relocation import load_regrasp_run
    from stratopt.manipulation.driver import plan_relocation

    run = load_regrasp_run(DEMO)
    run.object_twist = None
    run.model.geometry = replace(run.model.geometry, reach=0.04)
    res = plan_relocation(run)
    assert res.status == "refused" and "out of reach of every posture" in res.message
    assert res.segments == []


def test_pose_estimate_of_a_pentagon_gives_orientation_and_lines():
    """A polygon without a centre of symmetry: ``th_o`` and the palm-frame line offsets ``e_k``
    from exact contacts; the position is reported as not determined."""
    from stratopt.manipulation.estimate import estimate_pose
    from stratopt.manipulation.regrasp import rotation

    angles = 2 * np.pi * np.arange(5) / 5 + np.array([0.0, 0.1, -0.05, 0.08, 0.02])
    P = Polygon(tuple((0.05 * np.cos(a), 0.04 * np.sin(a)) for a in angles))
    th, o = 0.2, np.array([0.1, -0.03])
    R = rotation(th)
    pts = {}
    for a in P.faces:
        lo, hi = P.interval(a)
        base = P.normal(a) * P.offset(a)
        pts[a] = [o + R @ (base + P.tangent(a) * s) for s in np.linspace(lo, hi, 4)[1:3]]
    est = estimate_pose(pts, {}, th + 0.05, P)
    assert set(est.unobservable) == {"x_o", "y_o"}
    assert est.values["th_o"] == pytest.approx(th, abs=1e-9)
    for a in P.faces:
        e_true = float((R @ P.normal(a)) @ o) + P.offset(a)
        assert est.values[f"e_{a}"] == pytest.approx(e_true, abs=1e-9)


@pytest.mark.xdist_group(REGRASP_GROUP)
def test_tip_beside_a_slanted_neighbour_is_no_penetration(tmp_path):
    """Seed 2's first case (a quadrilateral): scanning face 4, finger 2 passes through face 1's
    strip outside the object; the contact domains exclude it (it was a penetration of 0.031)."""
    from benchmarks.relocation_suite.top import generate_cases

    case = generate_cases(2, 1)[0]
    assert len(case.problem["manipulation"]["vertices"]) == 4 and case.feasible
    rel = _solve_case(tmp_path, case)
    assert rel.check.status == "ok", rel.check.violations[:2]
    assert rel.result.status == "converged", rel.result.message
