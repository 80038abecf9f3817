"""Model B with three fingers (issue 15): two fingers in force closure hold the object while the
third relocates, all three hold it while the palm moves; the YAML schema; a seeded generated case.

Every case is planned, re-simulated independently (:func:`check_plan`) and checked for force
closure on every re-simulated sample of every segment (the fingers in contact, true geometry).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from stratopt.config import ConfigError
from stratopt.config.relocation import load_manipulation_problem, load_regrasp_run
from stratopt.manipulation.check import check_plan
from stratopt.manipulation.driver import plan_relocation
from stratopt.manipulation.regrasp import Polygon, grasp_closure_margin

from .manipulation_fixtures import REGRASP_GROUP, invoke_cli

pytestmark = pytest.mark.xdist_group(REGRASP_GROUP)
ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "configs" / "regrasp_three_fingers.yaml"
CENTRE = np.array([0.05, 0.0])
"""The object's origin in the palm frame at the start."""
PARAMETERS = {"clearance": 0.02, "corner_margin": 0.008, "finger_gap": 0.04, "reach": 0.2}


def _regular(m: int, R: float) -> tuple[tuple[float, float], ...]:
    """A regular m-gon of circumradius R with face 1 normal to +x."""
    angles = np.pi / m * (2 * np.arange(m) - 1)
    return tuple((R * float(np.cos(a)), R * float(np.sin(a))) for a in angles)


def _write_case(tmp_path: Path, vertices, mu: float, start: dict, goal: dict) -> Path:
    """Problem and run files: fingers ``f`` on faces ``start[f] = (face, s)`` (tangential
    coordinate ``s`` from the face's centre), the goal faces ``goal``."""
    P = Polygon(tuple(vertices))
    problem = {
        "name": "three",
        "parameters": {"mu": mu, **PARAMETERS},
        "manipulation": {
            "kind": "regrasp",
            "fingers": 3,
            "vertices": [list(v) for v in P.vertices],
        },
    }
    x0 = {"x_p": 0.0, "y_p": 0.0, "th_p": 0.0, "x_o": float(CENTRE[0]), "y_o": 0.0, "th_o": 0.0}
    for f, (a, s) in start.items():
        p = CENTRE + P.point(a, P.centre(a) + s)
        x0.update({f"x_{f}": float(p[0]), f"y_{f}": float(p[1]), f"h_{f}": -0.01})
    run = {
        "name": "three",
        "problem": "problem.yaml",
        "start": x0,
        "start_faces": {f: a for f, (a, _) in start.items()},
        "goal": goal,
        "belief": {"vertices": [[1.03 * x, 1.03 * y] for x, y in P.vertices]},
        "options": {"scan_spacing": 0.01, "scan_points": 2, "corner_probes": 8},
    }
    (tmp_path / "problem.yaml").write_text(yaml.safe_dump(problem))
    path = tmp_path / "run.yaml"
    path.write_text(yaml.safe_dump(run))
    return path


def _closure_everywhere(model, segments, chk) -> float:
    """The smallest force-closure margin of the fingers in contact over every re-simulated sample
    of every segment (true normals)."""
    worst = np.inf
    for seg, (_, ys) in zip(segments, chk.simulation.samples, strict=True):
        faces = model.assignment_of(seg.stratum)
        for y in ys:
            worst = min(worst, model.grasp_margin(y, faces))
    return float(worst)


CASES = {
    # triangle, mu 0.8: any two faces close (normals 60 deg from opposite < 2 atan(0.8));
    # finger 3 crosses corner 31 onto face 1 beside finger 1
    "triangle": (_regular(3, 0.08), 0.8, {"1": ("1", 0.0), "2": ("2", 0.0), "3": ("3", 0.0)},
                 {"1": "1", "2": "2", "3": "1"}, 1),
    # square, mu 0.5: fingers 1 and 2 on the opposite faces 1 and 3, finger 3 from face 2 to 1
    "square": (_regular(4, 0.085), 0.5, {"1": ("1", -0.02), "2": ("3", 0.02), "3": ("2", 0.0)},
               {"1": "1", "2": "3", "3": "1"}, 1),
    # pentagon, mu 0.6: finger 3 walks 4 -> 5 -> 1 across two corners (faces 1 and 3 hold)
    "pentagon": (_regular(5, 0.09), 0.6, {"1": ("1", 0.012), "2": ("3", 0.0), "3": ("4", 0.0)},
                 {"1": "1", "2": "3", "3": "1"}, 2),
}  # fmt: skip


@pytest.mark.parametrize("name", list(CASES))
def test_two_fingers_hold_in_force_closure_while_the_third_relocates(tmp_path, name):
    vertices, mu, start, goal, corners = CASES[name]
    run = load_regrasp_run(_write_case(tmp_path, vertices, mu, start, goal))
    assert run.model.finger_names == ("1", "2", "3")
    assert len(run.model.system.strata) == (len(vertices) + 1) ** 3
    res = plan_relocation(run)
    assert res.success, res.message
    assert res.final_assignment == dict(sorted(goal.items()))
    relocated = [d for d in res.decisions if d.kind == "relocated"]
    assert [d.finger for d in relocated] == ["3"] * corners
    chk = check_plan(run.truth, run.true_start, res.segments)
    assert chk.ok, chk.violations
    assert chk.forces["infeasible"] == 0 and chk.forces["samples"] > 0
    assert _closure_everywhere(run.model, res.segments, chk) > 0
    # every segment keeps at least two fingers in contact: the object is never let go
    assert min(len(run.model.assignment_of(s.stratum)) for s in res.segments) == 2


def test_the_demo_moves_the_palm_with_three_fingers_and_resimulates(tmp_path):
    """configs/regrasp_three_fingers.yaml: solve and ``stratopt simulate`` exit 0."""
    out = tmp_path / "out"
    solved = invoke_cli("solve", str(DEMO), "-o", str(out))
    assert solved.returncode == 0, solved.stdout + solved.stderr
    plan = yaml.safe_load((out / "plan.json").read_text())
    kinds = [d["kind"] for d in plan["info"]["decisions"]]
    assert kinds.count("palm") == 2 and kinds.count("relocated") == 2
    palm = [d for d in plan["info"]["decisions"] if d["kind"] == "palm"]
    assert all(d["stratum"].startswith("S123_") for d in palm)
    assert plan["info"]["final_assignment"] == {"1": "1", "2": "3", "3": "1"}
    simulated = invoke_cli("simulate", str(out / "plan.json"))
    assert simulated.returncode == 0, simulated.stdout + simulated.stderr


def test_grasp_closure_margin_is_the_best_pair():
    mu = 0.5
    pts = [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0)]
    inward = [(-1.0, 0.0), (1.0, 0.0), (0.0, -1.0)]
    assert grasp_closure_margin(pts, inward, mu) == pytest.approx(np.arctan(mu))
    assert grasp_closure_margin(pts[1:], inward[1:], mu) < 0  # adjacent faces of a square
    assert grasp_closure_margin(pts[:1], inward[:1], mu) == -np.pi


def _problem(tmp_path: Path, fingers) -> Path:
    text = (
        "name: bad\nparameters: {A: 0.05, B: 0.035, mu: 0.5, clearance: 0.02,\n"
        "  corner_margin: 0.008, finger_gap: 0.04, reach: 0.2}\n"
        f"manipulation:\n  kind: regrasp\n  fingers: {fingers}\n"
    )
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("fingers", [1, 4, "three"])
def test_finger_count_is_validated_with_file_and_line(tmp_path, fingers):
    with pytest.raises(ConfigError) as exc:
        load_manipulation_problem(_problem(tmp_path, fingers))
    assert "bad.yaml:6" in str(exc.value) and "fingers" in str(exc.value)


def test_a_three_finger_run_needs_a_face_for_every_finger(tmp_path):
    vertices, mu, start, goal, _ = CASES["square"]
    path = _write_case(tmp_path, vertices, mu, start, goal)
    run = yaml.safe_load(path.read_text())
    del run["goal"]["3"]
    path.write_text(yaml.safe_dump(run))
    with pytest.raises(ConfigError) as exc:
        load_regrasp_run(path)
    assert "goal" in str(exc.value) and "['1', '2', '3']" in str(exc.value)


def test_seeded_generated_three_finger_case_solves(tmp_path):
    """The first three-finger case of the suite's top-view generator (seed 1)."""
    from benchmarks.relocation_suite.top import generate_cases
    from stratopt.relocation import run_relocation

    case = next(c for c in generate_cases(1, 12) if c.problem["manipulation"].get("fingers") == 3)
    (tmp_path / "problem.yaml").write_text(yaml.safe_dump(case.problem))
    (tmp_path / "run.yaml").write_text(yaml.safe_dump({**case.run, "problem": "problem.yaml"}))
    rel = run_relocation(tmp_path / "run.yaml", tmp_path / "out")
    assert rel.result.status == "converged", rel.result.message
    assert rel.check.status == "ok", rel.check.violations
    assert _closure_everywhere(rel.run.model, rel.result.segments, rel.check) > 0


def test_step4_loop_moves_the_object_towards_the_palm_when_a_probe_is_out_of_reach(tmp_path):
    """The demo with the object 0.05 further from the palm: the probes of corner 51 stop at the
    reach limit, so step 4 records ``need_information``, step 1 translates the held object towards
    the palm (in-hand twist, all three fingers holding) and the face is scanned again: the corner
    is then bisected and the run converges with a clean re-simulation."""
    run = yaml.safe_load(DEMO.read_text())
    run["problem"] = str(ROOT / "problems" / "regrasp_three_fingers.yaml")
    for k in ("x_o", "x_1", "x_2", "x_3"):
        run["start"][k] += 0.05
    path = tmp_path / "far.yaml"
    path.write_text(yaml.safe_dump(run))
    loaded = load_regrasp_run(path)
    res = plan_relocation(loaded)
    assert res.success, res.message
    kinds = res.kinds()
    k = kinds.index("need_information")
    assert kinds[k - 2 : k + 4] == [
        "probe_stop",
        "loop",
        "need_information",
        "loop",
        "manipulate",
        "scan",
    ]
    assert "reach" in res.decisions[k - 2].message
    rescan = res.decisions[k + 3]
    assert rescan.kind == "scan" and rescan.data["corner"] == "51"
    assert "bisection" in res.estimates["corners"]["51"]  # probed after the move
    chk = check_plan(loaded.truth, loaded.true_start, res.segments)
    assert chk.ok, chk.violations
    assert _closure_everywhere(loaded.model, res.segments, chk) > 0


def test_step5_alternate_moves_the_blocking_finger_of_three(tmp_path):
    """Finger 3's target past corner 12 is within the gap of finger 1 (near that corner): step 5
    moves finger 1 (the finger nearest to the target, not finger 2) away along face 1 first."""
    vertices, mu, _, goal, _ = CASES["square"]
    start = {"1": ("1", 0.03), "2": ("3", -0.02), "3": ("2", 0.0)}
    run = load_regrasp_run(_write_case(tmp_path, vertices, mu, start, goal))
    res = plan_relocation(run)
    assert res.success, res.message
    alternate = next(d for d in res.decisions if d.kind == "collision_alternate")
    assert alternate.finger == "1" and "finger 3" in alternate.message
    chk = check_plan(run.truth, run.true_start, res.segments)
    assert chk.ok, chk.violations
    assert chk.worst_limit[1] >= 0
