"""Model A on the geometry just outside the first rule (issue 28, item 4): legs against the
material, narrow treads, gaps, deep ramps down, drops in a row; on generated inputs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from benchmarks.relocation_suite.side import SHAPE_KINDS, generate_cases
from stratopt.config.relocation import load_manipulation_problem, load_relocation_run
from stratopt.manipulation.check import check_plan
from stratopt.manipulation.driver import RelocationDriver
from stratopt.plan import Segment

ROOT = Path(__file__).resolve().parents[1]
PROBLEM = ROOT / "problems" / "stair_climb.yaml"


def _profile_problem(tmp_path: Path, profile) -> Path:
    problem = yaml.safe_load(PROBLEM.read_text())
    man = problem["manipulation"]
    man.pop("surfaces"), man.pop("obstacles")
    man["terrain"] = {"profile": profile}
    path = tmp_path / "problem.yaml"
    path.write_text(yaml.safe_dump(problem, sort_keys=False))
    return path


def _solve_case(tmp_path: Path, case):
    (tmp_path / "problem.yaml").write_text(yaml.safe_dump(case.problem, sort_keys=False))
    (tmp_path / "run.yaml").write_text(yaml.safe_dump({**case.run, "problem": "problem.yaml"}))
    run = load_relocation_run(tmp_path / "run.yaml")
    res = RelocationDriver(run.model, run).plan()
    return run, res, check_plan(run.truth, run.true_start, res.segments)


def _shape(seed: int, kind: str):
    """The first case of ``kind`` among the suite's cases of ``seed``."""
    return next(c for c in generate_cases(seed, 20) if c.reason.startswith(f"{kind}:"))


# ---------------------------------------------------------------------- legs
def test_segment_clearance_is_the_exact_minimum(tmp_path):
    """The leg clearance of a straight obstacle (candidates t = 0, 1 and the crossings) is the
    minimum over the segment: never above a dense sampling's minimum, and within the sampling's
    resolution of it (random segments over a random stair)."""
    rng = np.random.default_rng(5)
    h = float(rng.uniform(0.1, 0.3))
    model = load_manipulation_problem(
        _profile_problem(tmp_path, [[0, 0], [1.0, 0], [1.0, h], [3.0, h]])
    )
    A = rng.uniform([0.4, -0.1], [1.6, 0.6], size=(200, 2))
    B = rng.uniform([0.4, -0.1], [1.6, 0.6], size=(200, 2))
    exact = model.segment_clearances(A, B).min(axis=1)
    t = np.linspace(0.0, 1.0, 2001)
    for a, b, e in zip(A, B, exact, strict=True):
        P = a + t[:, None] * (b - a)
        sampled = model.clearance_grid(P[:, 0], P[:, 1]).min()
        assert e <= sampled + 1e-12
        assert e >= sampled - np.linalg.norm(b - a) / 2000 - 1e-12


def test_check_reports_a_leg_through_the_material(tmp_path):
    """A posture with the body behind a step down and a tip on the lower surface near the riser
    cuts the step with the leg: the independent check reports it; the same tip with the body past
    the riser passes (random drops and postures)."""
    rng = np.random.default_rng(11)
    for _ in range(4):
        drop = float(rng.uniform(0.1, 0.28))
        model = load_manipulation_problem(
            _profile_problem(tmp_path, [[0, drop], [1.0, drop], [1.0, 0.0], [3.0, 0.0]])
        )
        c = drop + float(rng.uniform(0.25, 0.35))
        X2 = 1.0 + float(rng.uniform(0.03, 0.08))
        for b, cuts in ((float(rng.uniform(0.6, 0.8)), True), (X2 - 0.05, False)):
            x = np.array([b, c, 0.7 - b, drop, X2 - b, 0.0])
            stratum = model.check_system.bottom_stratum(x)
            seg = Segment(stratum, 0.1, (0.0,) * 6, "hold")
            chk = check_plan(model, x, [seg])
            legs = [v for v in chk.violations if "leg of finger 2" in v]
            assert bool(legs) == cuts, (drop, b, chk.violations)
            assert (chk.extras["min_leg_clearance"] < 0) == cuts


def test_committed_step_down_keeps_its_legs_out_of_the_step():
    """stair_down cut its step with a leg by 0.049 before the legs were checked: solved now with
    every leg clear, the plan passes the check (legs included)."""
    run = load_relocation_run(ROOT / "configs" / "stair_down.yaml")
    res = RelocationDriver(run.model, run).plan()
    assert res.success, res.message
    chk = check_plan(run.truth, run.true_start, res.segments)
    assert chk.ok, chk.violations[:3]
    assert chk.extras["min_leg_clearance"] >= -1e-9


# ---------------------------------------------------------------------- shapes
@pytest.mark.parametrize("seed", [0, 3])
def test_narrow_tread_is_climbed_one_finger_at_a_time(tmp_path, seed):
    """A tread shallower than both fingers need (< 0.46; seed 0: two steps down, seed 3: two
    steps up, 0.22 deep, where the leading finger strides on first): solved, the plan passes the
    independent check, and the two fingers never stand on the tread together."""
    case = _shape(seed, "narrow")
    assert case.feasible
    run, res, chk = _solve_case(tmp_path, case)
    assert res.success, res.message
    assert chk.ok, chk.violations[:3]
    tread = "2"  # the profile: ground, tread, last surface
    both = [
        s for s in res.bottom_sequence if run.model.assignment_of(s) == {"1": tread, "2": tread}
    ]
    assert not both


def test_gap_is_stepped_over_never_into(tmp_path):
    """A gap (a trench deeper than a leg reaches) narrower than a stride: solved by stepping
    over it, the far side found by touch (gap_found), no finger ever on the gap's floor, the plan
    passes the independent check."""
    case = _shape(0, "gap")
    assert case.feasible
    run, res, chk = _solve_case(tmp_path, case)
    assert res.success, res.message
    assert chk.ok, chk.violations[:3]
    assert "gap_found" in res.kinds()
    floor = "2"
    assert all(floor not in run.model.assignment_of(s.stratum).values() for s in res.segments)


def test_gap_wider_than_a_stride_is_refused_with_the_reason(tmp_path):
    """A gap wider than any stride: refused before any motion, the reason says so."""
    case = next(c for c in generate_cases(0, 20) if c.reason.startswith("wide_gap:"))
    assert not case.feasible
    _, res, _ = _solve_case(tmp_path, case)
    assert res.status == "refused" and not res.segments
    assert "wider than any stride" in res.message


@pytest.mark.parametrize("far_rise", [0.0, -0.06, 0.03], ids=["level", "lower", "below_the_lift"])
def test_gap_whose_far_side_lies_below_the_crossing_is_found_by_lowering_onto_it(
    tmp_path, far_rise
):
    """A gap narrower than a stride whose far side is level with the near side, lower, or
    higher by less than gait_lift (0.04): the probe crosses at the near side + gait_lift and
    touches no face, so it lowers onto the far side and feels back from above for its start
    edge. Solved, never a finger on the gap's floor, the far edge measured to 1e-6, the plan
    passes the independent check (before: a level far side was refused as two surfaces
    "meeting at the same height", a lower one stopped after moving)."""
    case = _shape(0, "gap")
    profile = case.problem["manipulation"]["terrain"]["profile"]
    for vertex in profile[-2:]:
        vertex[1] = far_rise
    run, res, chk = _solve_case(tmp_path, case)
    assert res.success, res.message
    assert chk.ok, chk.violations[:3]
    found = [d for d in res.decisions if d.kind == "gap_found"]
    assert found and all("touching nothing" in d.message for d in found)
    assert all(abs(d.data["far_edge"] - profile[-2][0]) <= 1e-6 for d in found)
    floor = "2"
    assert all(floor not in run.model.assignment_of(s.stratum).values() for s in res.segments)


@pytest.mark.parametrize("seed", range(3))
def test_generated_gaps_with_a_low_far_side_in_a_shifted_world(tmp_path, seed):
    """Seeded gaps (width 0.12-0.28, far side -0.08 to +0.02 from the near side, so the probe
    never touches a far face) in a world whose far side lies up to 1 cm higher or lower and whose
    far edge up to 2 cm later than the prior's: solved, the far edge felt where the world has it
    (1e-6), never a finger on the floor, the plan passes the independent check against the
    world."""
    rng = np.random.default_rng([seed, 15, 2])
    case = _shape(0, "gap")
    problem = yaml.safe_load(yaml.safe_dump(case.problem))
    prior = problem["manipulation"]["terrain"]["profile"]
    near_edge = prior[1][0]
    width, far = float(rng.uniform(0.12, 0.28)), float(rng.uniform(-0.08, 0.02))
    true_far = far + float(rng.uniform(-0.01, 0.01))
    true_width = width + float(rng.uniform(0.0, 0.02))

    def terrain(w: float, z: float) -> list[list[float]]:
        edge = near_edge + w
        return [p[:] for p in prior[:3]] + [[edge, prior[3][1]], [edge, z], [edge + 1.0, z]]

    problem["manipulation"]["terrain"]["profile"] = terrain(width, far)
    problem["world"] = {"manipulation": {"terrain": {"profile": terrain(true_width, true_far)}}}
    (tmp_path / "problem.yaml").write_text(yaml.safe_dump(problem, sort_keys=False))
    (tmp_path / "run.yaml").write_text(yaml.safe_dump({**case.run, "problem": "problem.yaml"}))
    run = load_relocation_run(tmp_path / "run.yaml")
    res = RelocationDriver(run.model, run).plan()
    chk = check_plan(run.truth, run.true_start, res.segments)
    assert res.success, res.message
    assert chk.ok, chk.violations[:3]
    found = [d for d in res.decisions if d.kind == "gap_found"]
    assert found, res.kinds()
    assert all(abs(d.data["far_edge"] - (near_edge + true_width)) <= 1e-6 for d in found)
    assert all("2" not in run.model.assignment_of(s.stratum).values() for s in res.segments)


@pytest.mark.parametrize("kind", ["ramp_down", "drops"])
def test_deep_ramp_down_and_drops_in_a_row_solve(tmp_path, kind):
    """A ramp down deeper than a step down may be, and two or three drops in a row: solved, the
    plan passes the independent check (legs included)."""
    assert kind in SHAPE_KINDS
    case = _shape(0, kind)
    assert case.feasible
    _, res, chk = _solve_case(tmp_path, case)
    assert res.success, res.message
    assert chk.ok, chk.violations[:3]
