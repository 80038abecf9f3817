"""Model A on the terrain a user brings (issue 15): profiles, the step-4 loop, the target search,
what is met while sensing, plans that keep their limits, early refusals, the generated suite.

Each of the issue's model-A failures is a test here: the same input now solves, or is refused
before any motion with the documented status (``refused``, exit code 4).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
import yaml

from stratopt.config.relocation import load_manipulation_problem, load_relocation_run
from stratopt.errors import EXIT_NOT_CONVERGED
from stratopt.manipulation import RelocationDriver
from stratopt.manipulation.check import check_plan

from .manipulation_fixtures import invoke_cli

ROOT = Path(__file__).resolve().parents[1]
PROBLEM = ROOT / "problems" / "stair_climb.yaml"
CONFIG = ROOT / "configs" / "stair_climb.yaml"
STAIR_PROFILE = "[[0, 0], [x_s, 0], [x_s, H], [x_s + 2, H]]"


def _write(tmp_path: Path, problem: dict, run: dict) -> Path:
    (tmp_path / "problem.yaml").write_text(yaml.safe_dump(problem, sort_keys=False))
    path = tmp_path / "run.yaml"
    path.write_text(yaml.safe_dump({**run, "problem": "problem.yaml"}, sort_keys=False))
    return path


def _variant(tmp_path, params=None, start=None, options=None, manipulation=None, goal=None):
    """The committed stair run with the given changes (problem and run written to tmp_path)."""
    problem = yaml.safe_load(PROBLEM.read_text())
    run = yaml.safe_load(CONFIG.read_text())
    problem["parameters"].update(params or {})
    run["start"].update(start or {})
    run["options"].update(options or {})
    run["goal"] = goal or run["goal"]
    for k, v in (manipulation or {}).items():
        if v is None:
            problem["manipulation"].pop(k, None)
        else:
            problem["manipulation"][k] = v
    return _write(tmp_path, problem, run)


def _solve(path: Path):
    run = load_relocation_run(path)
    res = RelocationDriver(run.model, run).plan()
    return run, res, check_plan(run.model, run.start, res.segments)


# ---------------------------------------------------------------------- 1. geometry
def test_profile_gives_the_explicit_stair():
    """The stair as `terrain.profile` derives the committed explicit surfaces and obstacles."""
    problem = yaml.safe_load(PROBLEM.read_text())
    explicit = load_manipulation_problem(PROBLEM)
    man = problem["manipulation"]
    man.pop("surfaces"), man.pop("obstacles")
    man["terrain"] = {"profile": yaml.safe_load(STAIR_PROFILE)}
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "stair.yaml"
        p.write_text(yaml.safe_dump(problem, sort_keys=False))
        derived = load_manipulation_problem(p)
    for a, b in zip(explicit.surfaces, derived.surfaces, strict=True):
        assert sp.simplify(a.level - b.level) == 0
        assert [sp.simplify(x - y) for x, y in zip(a.domain, b.domain, strict=True)] == [0] * len(
            a.domain
        )
    for a, b in zip(explicit.obstacles, derived.obstacles, strict=True):
        assert {sp.simplify(e) for e in a.inside} == {sp.simplify(e) for e in b.inside}


def test_profile_with_slopes_and_steps_compiles(tmp_path):
    """Any profile: steps up and down and a slope; each surface its own domain (two
    inequalities inside), the obstacles below; the check system's domain-aware levels (SymPy
    And/Or conditions) compile and evaluate."""
    profile = [[0, 0], [1, 0], [1, 0.2], [1.5, 0.3], [1.5, 0.1], [2.2, 0.1], [2.2, 0.25], [3, 0.25]]
    path = _variant(
        tmp_path,
        manipulation={"surfaces": None, "obstacles": None, "terrain": {"profile": profile}},
        goal={"1": "4", "2": "4"},
    )
    model = load_relocation_run(path).model
    assert model.surface_names == ("1", "2", "3", "4")
    assert [len(s.domain) for s in model.surfaces] == [1, 2, 2, 1]
    assert model.surface_height("2") is None and model.surface_height("3") == pytest.approx(0.1)
    # the slope's level is the signed distance above its line
    assert model.surface_level("2", (1.25, 0.25 + 0.1)) == pytest.approx(0.1 / np.hypot(1, 0.2))
    assert model.point_clearance((1.2, 0.1)) < 0 < model.point_clearance((1.8, 0.2))
    x = np.array([0.35, 0.4, -0.25, 0.0, 0.25, 0.0])
    assert model.check_system.bottom_stratum(x) == "S12_11"


def test_profile_errors_name_the_field(tmp_path):
    """An X that decreases along the profile is an input error naming the field."""
    from stratopt.config import ConfigError

    profile = [[0, 0], [1, 0], [0.5, 0.2]]
    path = _variant(
        tmp_path,
        manipulation={"surfaces": None, "obstacles": None, "terrain": {"profile": profile}},
    )
    with pytest.raises(ConfigError, match="terrain.*X decreases"):
        load_relocation_run(path)


# ---------------------------------------------------------------------- 2. the step-4 loop
@pytest.mark.parametrize(
    ("change", "kwargs"),
    [
        ("the stair 0.3 further", {"params": {"x_s": 1.3}}),
        ("the finger spacing at the start", {"start": {"s1": -0.2, "s2": 0.2}}),
    ],
)
def test_scan_short_of_the_riser_loops_back_to_step_1(tmp_path, change, kwargs):
    """Issue 15: these ended in "surface not estimated yet"; now the scan that does not reach the
    riser is a recorded step-4 decision, the body moves and scans again, and the run converges."""
    run, res, chk = _solve(_variant(tmp_path, **kwargs))
    assert res.success, (change, res.message)
    assert "need_information" in res.kinds()
    assert chk.ok, chk.violations[:3]


def test_loop_bound_is_the_runs(tmp_path):
    """With max_loops 1 the same run stops at its bound with the reason."""
    _, res, chk = _solve(_variant(tmp_path, params={"x_s": 1.3}, options={"max_loops": 1}))
    assert res.status == "failed" and "max_loops = 1" in res.message
    assert chk.ok


# ---------------------------------------------------------------------- 3. target search
def test_higher_stair_raises_the_body_for_the_length_limit(tmp_path):
    """Issue 15: H = 0.27 failed with a length limit at the target; the body height moves."""
    _, res, chk = _solve(_variant(tmp_path, params={"H": 0.27}))
    assert res.success, res.message
    assert any(
        d.kind == "move_other_part_first" and "height_change" in d.data for d in res.decisions
    )
    assert chk.ok, chk.violations[:3]


def test_two_step_stair_solves():
    """A two-step stair (terrain profile, bounded middle step): both fingers end on step 2."""
    run, res, chk = _solve(ROOT / "configs" / "stair_two_steps.yaml")
    assert res.success, res.message
    assert res.bottom_sequence[-1] == "S12_33"
    assert {"S12_22", "S12_23"} <= set(res.bottom_sequence)
    assert chk.ok, chk.violations[:3]


# ---------------------------------------------------------------------- 4. sensed geometry
def test_step_down_is_refused_up_front_with_exit_4(tmp_path):
    """Issue 15: a step down ended with exit 2 "stratum S0 is not generated"; now it is refused
    before any motion, "not supported", exit 4, and the plan is still written (0 segments)."""
    profile = [[0, 0.2], [1.0, 0.2], [1.0, 0.0], [3.0, 0.0]]
    path = _variant(
        tmp_path,
        manipulation={"surfaces": None, "obstacles": None, "terrain": {"profile": profile}},
        start={"z1": 0.2, "z2": 0.2, "c": 0.6},
    )
    proc = invoke_cli("solve", str(path), "-o", str(tmp_path / "out"))
    assert proc.returncode == EXIT_NOT_CONVERGED, proc.stdout + proc.stderr
    assert "not supported" in proc.stdout and "steps down" in proc.stdout
    assert "is not generated" not in proc.stdout + proc.stderr
    plan = json.loads((tmp_path / "out" / "plan.json").read_text())
    assert plan["status"] == "refused" and plan["segments"] == []


def test_bump_is_not_taken_for_an_edge(tmp_path):
    """Issue 15: a bump on the ground taller than the lift was taken for the surface's edge; it is
    an obstacle that is not a surface, refused before any motion with that reason."""
    problem_obstacles = yaml.safe_load(PROBLEM.read_text())["manipulation"]["obstacles"]
    bump = {"label": "bump", "inside": ["X - 0.8", "0.9 - X", "0.08 - Z", "Z"]}
    path = _variant(tmp_path, manipulation={"obstacles": {**problem_obstacles, "bump": bump}})
    _, res, _ = _solve(path)
    assert res.status == "refused" and not res.segments
    assert "obstacle that is not a surface" in res.message and "at X = 0.8" in res.message


# ---------------------------------------------------------------------- 5. plans keep their limits
def test_riser_probe_keeps_the_leg_limits(tmp_path):
    """Issue 15: with H = 0.30 the riser probe slid the tip past length_2_min (7 violations, exit
    5 on simulate); now the body rises before the slide and the written plan has none."""
    _, res, chk = _solve(_variant(tmp_path, params={"H": 0.30}))
    assert res.success, res.message
    assert chk.ok and not chk.violations
    assert any(d.kind == "move_other_part_first" and "raise_by" in d.data for d in res.decisions)


# ---------------------------------------------------------------------- 6. refuse early
def test_surface_out_of_reach_of_every_posture_is_refused(tmp_path):
    """A stair higher than any leg-length posture oversteps: refused before any motion."""
    _, res, _ = _solve(_variant(tmp_path, params={"H": 0.4}))
    assert res.status == "refused" and not res.segments
    assert "out of reach of every posture" in res.message


# ---------------------------------------------------------------------- 7. the generated suite
def test_suite_cases_are_seeded_and_follow_the_rule():
    from benchmarks.relocation_suite.side import RANGES, generate_cases

    a, b = generate_cases(3, 10), generate_cases(3, 10)
    assert [c.problem for c in a] == [c.problem for c in b]
    assert sum(not c.feasible for c in a) == 2
    for c in a:
        prof = c.problem["manipulation"]["terrain"]["profile"]
        rises = [q[1] - p[1] for p, q in zip(prof, prof[1:], strict=False) if q[0] == p[0]]
        if c.feasible:
            assert all(RANGES["rise"][0] <= r <= RANGES["rise"][1] + 1e-9 for r in rises)


def test_suite_feasible_case_solves(tmp_path):
    """A feasible generated case (index 3: one step) is solved and its plan re-simulates."""
    from benchmarks.relocation_suite.side import generate_cases

    case = generate_cases(0, 4)[3]
    assert case.feasible
    _, res, chk = _solve(_write(tmp_path, case.problem, case.run))
    assert res.success, res.message
    assert chk.ok, chk.violations[:3]


def test_suite_runner_refuses_and_simulates(tmp_path):
    """The runner on an infeasible generated case (index 4: a rise too high): refused with its
    reason, the written plan passes `stratopt simulate` (exit 0)."""
    from benchmarks.relocation_suite.__main__ import run_case
    from benchmarks.relocation_suite.side import generate_cases

    case = generate_cases(0, 5)[4]
    row = run_case(case, "side", tmp_path, 120.0)
    assert not case.feasible
    assert row.outcome == "refused" and row.reason == "out of reach of every posture"
    assert row.simulate_exit == 0


def test_suite_table_written_atomically(tmp_path):
    from benchmarks.relocation_suite.__main__ import Row, write

    rows = [
        Row("side-000", "side", True, "rule", "solved", "", "converged", 0, 1.0, 10, ""),
        Row("side-001", "side", False, "rule", "refused", "step down", "refused", 0, 0.5, 0, "m"),
    ]
    write(rows, tmp_path / "suite", 0, 60.0)
    table = (tmp_path / "suite" / "table.md").read_text()
    assert "| side | 2 | 1 | 1 | 0 |" in table and "1/1 (100 %)" in table
    assert "solve time mean / max" in table
    assert len((tmp_path / "suite" / "cases.csv").read_text().splitlines()) == 3


def test_uncontrollable_body_is_refused_with_exit_3(tmp_path):
    """A body without a height input: the palm system fails the rank condition; the run stops
    before any motion, status not_controllable with the reachable directions, exit code 3."""
    from stratopt.errors import EXIT_NOT_CONTROLLABLE

    problem = yaml.safe_load(PROBLEM.read_text())
    problem["inputs"].remove("u_c")
    problem["dynamics"].pop("c")
    problem["limits"]["velocity"].pop("u_c")
    problem["limits"]["acceleration"].pop("u_c")
    path = _write(tmp_path, problem, yaml.safe_load(CONFIG.read_text()))
    proc = invoke_cli("solve", str(path), "-o", str(tmp_path / "out"))
    assert proc.returncode == EXIT_NOT_CONTROLLABLE, proc.stdout + proc.stderr
    assert "not_controllable" in proc.stdout and "reachable directions" in proc.stdout
    plan = json.loads((tmp_path / "out" / "plan.json").read_text())
    assert plan["segments"] == []


@pytest.mark.parametrize(
    ("message", "key"),
    [
        ("not supported: finger 2's route steps down from surface 2", "step down"),
        (
            "not supported: at X = 0.9, ahead of finger 2, there is no horizontal surface",
            "no horizontal surface (gap, slope, bump)",
        ),
        (
            "surface 2 (Z = 0.4) is out of reach of every posture: lifting",
            "out of reach of every posture",
        ),
    ],
)
def test_suite_reason_keys(message, key):
    from benchmarks.relocation_suite.__main__ import reason_key

    assert reason_key(message) == key
