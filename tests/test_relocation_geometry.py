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
    return run, res, check_plan(run.truth, run.true_start, res.segments)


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
def test_step_down_is_planned_and_simulates(tmp_path):
    """Issue 15: a step down walked a finger off the edge (exit 2, "stratum S0 is not
    generated"); now the scan finds no contact ahead, probes down onto the lower surface (the body
    lowered first for the leg length), and both fingers end below: solve and simulate exit 0, the
    report has the riser's row from surface 1's own domain bound."""
    profile = [[0, 0.2], [1.0, 0.2], [1.0, 0.0], [3.0, 0.0]]
    path = _variant(
        tmp_path,
        manipulation={"surfaces": None, "obstacles": None, "terrain": {"profile": profile}},
        start={"z1": 0.2, "z2": 0.2, "c": 0.6},
    )
    proc = invoke_cli("solve", str(path), "-o", str(tmp_path / "out"))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    plan = json.loads((tmp_path / "out" / "plan.json").read_text())
    assert plan["status"] == "converged"
    kinds = [d["kind"] for d in plan["info"]["decisions"]]
    assert "step_down_found" in kinds and "move_other_part_first" in kinds
    sim = invoke_cli("simulate", str(tmp_path / "out" / "plan.json"))
    assert sim.returncode == 0, sim.stdout + sim.stderr
    report = (tmp_path / "out" / "report.md").read_text()
    row = next(r for r in report.splitlines() if r.startswith("| edge of surface 1"))
    assert float(row.split("|")[3]) == pytest.approx(1.0) and float(row.split("|")[2]) == (
        pytest.approx(1.0, abs=1e-9)
    )


def test_step_down_deeper_than_a_leg_is_refused(tmp_path):
    """A drop no body height lets a finger reach down to: refused before any motion."""
    profile = [[0, 0.45], [1.0, 0.45], [1.0, 0.0], [3.0, 0.0]]
    path = _variant(
        tmp_path,
        manipulation={"surfaces": None, "obstacles": None, "terrain": {"profile": profile}},
        start={"z1": 0.45, "z2": 0.45, "c": 0.85},
    )
    _, res, _ = _solve(path)
    assert res.status == "refused" and not res.segments
    assert "out of reach of every posture: lowering finger" in res.message


BUMP = {"label": "bump", "inside": ["X - 0.8", "0.9 - X", "0.08 - Z", "Z"]}


def test_bump_is_lifted_over_not_taken_for_an_edge(tmp_path):
    """Issue 15: a bump on the ground taller than the lift was taken for the surface's edge; it
    is an obstacle: the leading finger slides up its face, is lifted over it and lowered past it
    on the ground, and the stair's riser (X = 1) is the only edge found."""
    problem_obstacles = yaml.safe_load(PROBLEM.read_text())["manipulation"]["obstacles"]
    path = _variant(tmp_path, manipulation={"obstacles": {**problem_obstacles, "bump": BUMP}})
    _, res, chk = _solve(path)
    assert res.success, res.message
    assert chk.ok, chk.violations[:3]
    crossed = [d for d in res.decisions if d.kind == "obstacle_crossed"]
    # the leading finger probes it; the trailing one may pass it in its relocation instead (its
    # scan stops where its leg would come within leg_clearance of the material)
    assert "2" in {d.finger for d in crossed}
    assert crossed[0].data["obstacle"] == pytest.approx([0.8, 0.9, 0.08])
    edges = [e["edge"] for e in res.estimates["estimates"].values() if e["edge"] is not None]
    assert edges and all(abs(x - 1.0) < 1e-9 for x in edges)


def test_bump_too_tall_to_lift_over_is_refused(tmp_path):
    """A bump no body height lets a finger be lifted over: refused before any motion."""
    problem_obstacles = yaml.safe_load(PROBLEM.read_text())["manipulation"]["obstacles"]
    tall = {**BUMP, "inside": ["X - 0.8", "0.9 - X", "0.36 - Z", "Z"]}
    path = _variant(tmp_path, manipulation={"obstacles": {**problem_obstacles, "bump": tall}})
    _, res, _ = _solve(path)
    assert res.status == "refused" and not res.segments
    assert "not a surface" in res.message and "out of reach of every posture" in res.message


def _profile_run(tmp_path, profile, goal, z0=0.0):
    return _variant(
        tmp_path,
        manipulation={"surfaces": None, "obstacles": None, "terrain": {"profile": profile}},
        start={"z1": z0, "z2": z0, "c": z0 + 0.4},
        goal=goal,
    )


@pytest.mark.parametrize(
    ("profile", "z0", "slope"),
    [
        ([[0, 0], [1.0, 0], [1.5, 0.1], [3.5, 0.1]], 0.0, 0.2),  # a ramp up
        ([[0, 0.15], [1.0, 0.15], [1.5, 0.05], [3.5, 0.05]], 0.15, -0.2),  # a ramp down
    ],
)
def test_ramp_is_climbed_standing_on_the_slope(tmp_path, profile, z0, slope):
    """Issue 15, slopes: a ramp between two horizontal parts (no riser): each finger lands on
    the slope (the joint probed, its edge where the estimated lines cross), stands and scans on
    it, and ends on the far part; the slope's fitted line is the true one and the plan keeps its
    checks."""
    _, res, chk = _solve(_profile_run(tmp_path, profile, {"1": "3", "2": "3"}, z0))
    assert res.success, res.message
    assert chk.ok, chk.violations[:3]
    # each finger stood on the slope (surface 2): S12_ab has finger 1 on a, finger 2 on b
    assert any(b[4] == "2" for b in res.bottom_sequence if b.startswith("S12_"))
    assert any(b[5] == "2" for b in res.bottom_sequence if b.startswith("S12_"))
    joints = [d for d in res.decisions if d.kind == "joint_found"]
    assert [d.data["edge"] for d in joints][:2] == pytest.approx([1.0, 1.5], abs=1e-9)
    est = res.estimates["estimates"]["2"]
    assert est["points"] >= 2 and est["slope"] == pytest.approx(slope, abs=1e-9)
    on_ramp = [c for c in res.contacts if c.surface == "2"]
    assert all(abs(c.point[1] - (z0 + slope * (c.point[0] - 1.0))) < 1e-9 for c in on_ramp)


def test_bottom_generators_relative_to_the_bottom_contacts(tmp_path):
    """With a slope in the terrain, finger 2's horizontal field on S1_1 changes its distance to
    the slope's line (a contact outside the bottom S12_11), so the strict moving-on test drops
    it; relative to the bottom's own contacts it is a generator (it keeps finger 2 on the
    ground's level), and the relative set spans the bottom's tangent space."""
    from stratopt.systems.driftless import numerical_rank

    path = _profile_run(tmp_path, [[0, 0], [1.0, 0], [1.5, 0.1], [3.5, 0.1]], {"1": "3", "2": "3"})
    run = load_relocation_run(path)
    system = run.model.system
    strict = {g.name for g in system.bottom_generators("S12_11")}
    relative = {g.name for g in system.bottom_generators("S12_11", relative=True)}
    assert strict < relative and "S1_1:w2" in relative - strict
    dsys, _ = system.bottom_system("S12_11", relative=True)
    x = np.array([0.35, 0.4, -0.25, 0.0, 0.25, 0.0])
    vals = dsys.evaluate_fields(x, 1, list(range(dsys.m)))
    assert numerical_rank(vals) == system.tangent_space("S12_11", x).shape[1]


def test_ramp_then_riser_is_planned(tmp_path):
    """The profile refused before slopes were planned (a ramp, then a riser up): the fingers
    stand on the ramp, the riser at its top end is touched and probed from the slope, and both
    end on the top; the plan keeps its checks."""
    profile = [[0, 0], [1.0, 0], [1.6, 0.1], [1.6, 0.2], [3.6, 0.2]]
    _, res, chk = _solve(_profile_run(tmp_path, profile, {"1": "3", "2": "3"}))
    assert res.success, res.message
    assert chk.ok, chk.violations[:3]
    kinds = [d.kind for d in res.decisions]
    assert "joint_found" in kinds and "obstacle_found" in kinds
    assert res.estimates["estimates"]["2"]["edge"] == pytest.approx(1.6, abs=1e-9)


def test_too_steep_slope_is_refused_with_the_reason(tmp_path):
    """A slope steeper than max_slope on the route: refused before any motion (status refused,
    exit 4), naming the friction cone."""
    profile = [[0, 0], [1.0, 0], [1.2, 0.1], [3.2, 0.1]]  # dZ/dX = 0.5 > 0.3
    path = _profile_run(tmp_path, profile, {"1": "3", "2": "3"})
    _, res, _ = _solve(path)
    assert res.status == "refused" and not res.segments
    assert "surface 2 is a slope of +0.5000" in res.message
    assert "max_slope 0.3" in res.message and "friction cone" in res.message
    proc = invoke_cli("solve", str(path), "-o", str(tmp_path / "out"))
    assert proc.returncode == 4, proc.stdout + proc.stderr


def test_ramp_demo_solves_and_simulates(tmp_path):
    """The committed ramp demo (configs/stair_ramp.yaml): solve and simulate exit 0, both
    fingers stand on each of the two slopes on the way (each finger in turn on the ramp up)."""
    out = tmp_path / "out"
    proc = invoke_cli("solve", str(ROOT / "configs" / "stair_ramp.yaml"), "-o", str(out))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    plan = json.loads((out / "plan.json").read_text())
    assert plan["status"] == "converged"
    # finger 2 on the ramp up (S12_12), then finger 1 (S12_23); both on the ramp down (S12_44)
    assert {"S12_12", "S12_23", "S12_44"} <= set(plan["info"]["bottom_sequence"])
    sim = invoke_cli("simulate", str(out / "plan.json"))
    assert sim.returncode == 0, sim.stdout + sim.stderr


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
    from benchmarks.relocation_suite.side import RANGES, SHAPE_KINDS, generate_cases

    a, b = generate_cases(3, 10), generate_cases(3, 10)
    assert [c.problem for c in a] == [c.problem for c in b]
    assert sum(not c.feasible for c in a) == 2
    for c in a:
        prof = c.problem["manipulation"]["terrain"]["profile"]
        rises = [q[1] - p[1] for p, q in zip(prof, prof[1:], strict=False) if q[0] == p[0]]
        shape = c.reason.split(":")[0] in SHAPE_KINDS  # the shapes have their own ranges
        if c.feasible and not shape:
            assert all(
                RANGES["rise"][0] - 1e-9 <= abs(r) <= RANGES["rise"][1] + 1e-9 for r in rises
            )
    # step downs are drawn among the feasible cases (issue 15: planned now)
    assert any(
        q[1] < p[1]
        for c in a
        if c.feasible
        for p, q in zip(
            c.problem["manipulation"]["terrain"]["profile"],
            c.problem["manipulation"]["terrain"]["profile"][1:],
            strict=False,
        )
    )


@pytest.mark.parametrize("index", [3, 12, 1, 11])
def test_suite_feasible_case_solves(tmp_path, index):
    """Feasible generated cases (index 3: one step up; 12: a step up, then a step down; 1: a
    step up, then a ramp of slope 0.26; 11: two drops, then a ramp of slope 0.298, whose probe
    lift past the joint needs the body raised first: it stopped on the motion check before)
    are solved and their plans re-simulate."""
    from benchmarks.relocation_suite.side import generate_cases

    case = generate_cases(0, index + 1)[index]
    assert case.feasible
    _, res, chk = _solve(_write(tmp_path, case.problem, case.run))
    assert res.success, res.message
    assert chk.ok, chk.violations[:3]


@pytest.mark.parametrize(
    ("index", "reason"), [(4, "out of reach of every posture"), (14, "too steep")]
)
def test_suite_runner_refuses_and_simulates(tmp_path, index, reason):
    """The runner on an infeasible generated case (index 4: a rise too high; 14: a ramp steeper
    than max_slope): refused with its reason, the written plan passes `stratopt simulate`
    (exit 0)."""
    from benchmarks.relocation_suite.__main__ import run_case
    from benchmarks.relocation_suite.side import generate_cases

    case = generate_cases(0, index + 1)[index]
    row = run_case(case, "side", tmp_path, 120.0)
    assert not case.feasible
    assert row.outcome == "refused" and row.reason == reason
    assert row.simulate_exit == 0


def test_suite_table_written_atomically(tmp_path):
    from benchmarks.relocation_suite.__main__ import Row, write

    rows = [
        Row("side-000", "side", True, "rule", "solved", "", "converged", 0, 1.0, 10, ""),
        Row("side-001", "side", False, "rule", "refused", "slope", "refused", 0, 0.5, 0, "m"),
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
        (
            "not supported: at X = 1.0, ahead of finger 2, surface 2 is a slope of +0.5000 "
            "(dZ/dX), steeper than max_slope 0.3",
            "too steep",
        ),
        (
            "not supported: at X = 0.9, ahead of finger 2, there is no straight surface",
            "no straight surface (gap)",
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
