"""Finger relocation (issue 6, demo a): multi-surface strata, the section-5 algorithm, checks."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
import yaml

from stratopt.config import ConfigError
from stratopt.config.relocation import load_manipulation_problem, load_relocation_run
from stratopt.manipulation import PalmPlanner, RelocationDriver, display_label
from stratopt.manipulation.check import check_plan
from stratopt.planning.ls import ForwardHallLS
from stratopt.systems.driftless import DriftlessSystem

from .manipulation_fixtures import STAIR_GROUP

ROOT = Path(__file__).resolve().parents[1]
PROBLEM = ROOT / "problems" / "stair_climb.yaml"
CONFIG = ROOT / "configs" / "stair_climb.yaml"
pytestmark = pytest.mark.xdist_group(STAIR_GROUP)
ESTIMATE_TOLERANCE = 1e-6
NO_SLIP = 1e-9


@pytest.fixture(scope="module")
def run():
    return load_relocation_run(CONFIG)


@pytest.fixture(scope="module")
def demo(run, stair_demo):
    """The stair demo (solved once per test run by ``stratopt solve``): planner, result, check."""
    _, result, check = stair_demo.triple
    return None, result, check


# ---------------------------------------------------------------------- strata enumeration
@pytest.mark.parametrize(
    ("name", "contacts"),
    [
        ("S12_11", {"f1@s1", "f2@s1"}),
        ("S12_12", {"f1@s1", "f2@s2"}),
        ("S12_21", {"f1@s2", "f2@s1"}),
        ("S12_22", {"f1@s2", "f2@s2"}),
        ("S1_1", {"f1@s1"}),
        ("S1_2", {"f1@s2"}),
        ("S2_1", {"f2@s1"}),
        ("S2_2", {"f2@s2"}),
    ],
)
def test_strata_enumerated(run, name, contacts):
    system = run.model.system
    assert set(system.strata) == {
        "S12_11",
        "S12_12",
        "S12_21",
        "S12_22",
        "S1_1",
        "S1_2",
        "S2_1",
        "S2_2",
    }
    assert system.strata[name].contacts == frozenset(contacts)


def test_display_label():
    assert display_label("S12_11") == "S_{12}^{11}"
    assert display_label("S2_2") == "S_{2}^{2}"


@pytest.mark.parametrize("stratum", ["S12_11", "S12_22", "S1_1", "S2_2"])
def test_no_slip_dynamics(run, stratum):
    """In contact the tip is fixed: b' + s_i' = 0 and z_i' = 0 (RELOCATION.md model A)."""
    m = run.model
    st = m.system.strata[stratum]
    b, s1, z1, s2, z2 = (m.states[i] for i in (0, 2, 3, 4, 5))
    f = dict(zip(m.states, st.dynamics, strict=True))
    held = m.assignment_of(stratum)
    if "1" in held:
        assert sp.simplify(f[b] + f[s1]) == 0 and f[z1] == 0
    if "2" in held:
        assert sp.simplify(f[b] + f[s2]) == 0 and f[z2] == 0


def test_min_contacts_zero_adds_free_stratum(run):
    model = replace(run.model, min_contacts=0, _strata_cache={})
    assert "S0" in model.system.strata


def test_loader_reports_file_and_line(tmp_path):
    data = yaml.safe_load(PROBLEM.read_text())
    data["manipulation"]["surfaces"]["2"]["level"] = "Z - Hh"
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data, sort_keys=False))
    with pytest.raises(ConfigError) as err:
        load_manipulation_problem(bad)
    assert "bad.yaml:" in str(err.value) and "Hh" in str(err.value)


# ---------------------------------------------------------------------- the stair demo
def test_demo_reaches_final_bottom_stratum(run, demo):
    planner, result, _ = demo
    assert result.success, result.message
    assert result.bottom_sequence == ["S12_11", "S12_12", "S12_22"]
    final = run.model.check_system.bottom_stratum(result.final)
    assert final == "S12_22"
    x_s = run.model.parameter("x_s")
    assert all(run.model.tips(result.final)[:, 0] > x_s)
    # the common strata of the relocations are S_1^1 then S_2^2 (paper's sequence)
    common = [d.data["common"] for d in result.decisions if d.kind == "target"]
    assert common == ["S1_1", "S2_2"]
    del planner


def test_resimulation_no_slip_clearance_limits(demo):
    _, result, check = demo
    assert check.ok, check.violations[:5]
    assert check.max_slip < NO_SLIP
    assert check.min_clearance >= -1e-9
    assert check.min_transfer_clearance > 0.04
    assert check.worst_limit[1] >= 0
    assert np.max(np.abs(check.simulation.final - result.final)) < 1e-9


def test_no_slip_tip_constant_in_contact(run, demo):
    """Tip world position constant to 1e-9 over every sample of every segment where it holds."""
    _, result, check = demo
    for seg, (_, ys) in zip(result.segments, check.simulation.samples, strict=True):
        for f in run.model.assignment_of(seg.stratum):
            tips = np.array([run.model.tip(y, f) for y in ys])
            assert np.max(np.abs(tips - tips[0])) < NO_SLIP


def test_step5_obstacle_branch_taken(demo):
    _, result, _ = demo
    smaller = [d for d in result.decisions if d.kind == "obstacle_smaller_steps"]
    assert len(smaller) == 2
    assert all(d.data["direct_clearance"] < 0 for d in smaller)
    labels = [s.label for s in result.segments]
    assert "relocation: lift" in labels and "relocation: reach" in labels
    assert "relocation (direct)" not in labels


def test_step5_body_rises_before_finger1(demo):
    _, result, _ = demo
    raises = [d for d in result.decisions if d.kind == "move_other_part_first"]
    assert [d.finger for d in raises] == ["2", "1"]


def test_surface_estimates(run, demo):
    _, result, _ = demo
    est = result.estimates["estimates"]
    assert abs(est["1"]["height"] - 0.0) < ESTIMATE_TOLERANCE
    assert abs(est["2"]["height"] - run.model.parameter("H")) < ESTIMATE_TOLERANCE
    assert abs(est["1"]["edge"] - run.model.parameter("x_s")) < ESTIMATE_TOLERANCE
    lo, hi = est["1"]["edge_bracket"]
    assert lo < run.model.parameter("x_s") <= hi + ESTIMATE_TOLERANCE


def test_plan_cutting_riser_is_rejected(run):
    """The checker must fail: a finger dragged through the riser at Z = 0.04."""
    from stratopt.plan import Segment

    m = run.model
    x0 = run.start.copy()
    segs = [
        Segment("S1_1", 0.04, (0, 0, 0, 0, 0, 1.0), "lift"),
        Segment("S1_1", 0.6, (0, 0, 0, 0, 1.0, 0), "relocation: reach"),
    ]
    check = check_plan(m, x0, segs)
    assert not check.ok
    assert check.min_clearance < 0


# ---------------------------------------------------------------------- collision by alternation
def test_collision_handled_by_alternation(run):
    """Without scanning, finger 2 stays at the first target point on the stair; finger 1's target
    would cross it, so the planner moves finger 2 ahead first (alternation)."""
    # the fingers are forced to cross: no scans after the first loop
    driver = RelocationDriver(run.model, run)
    calls = {"n": 0}
    original = driver.steps.step2

    def scan_once(goal):
        calls["n"] += 1
        if calls["n"] == 1:
            original(goal)

    driver.steps.step2 = scan_once
    res2 = driver.plan()
    assert res2.success, res2.message
    alt = [d for d in res2.decisions if d.kind == "collision_alternate"]
    assert alt and alt[0].finger == "1" and alt[0].data["other"] == "2"
    check = check_plan(run.truth, run.true_start, res2.segments)
    assert check.ok, check.violations[:3]
    assert (
        min(
            run.model.limit_values(y)["no_crossing"]
            for _, ys in check.simulation.samples
            for y in ys
        )
        >= 0
    )


# ---------------------------------------------------------------------- step 1: palm, LARC
def test_palm_larc_failure_reports_directions(tmp_path):
    """A body without height input: the palm system has rank 1 of 2; d/dc is missing."""
    data = yaml.safe_load(PROBLEM.read_text())
    data["inputs"].remove("u_c")
    data["dynamics"].pop("c")
    path = tmp_path / "no_height.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    model = load_manipulation_problem(path)
    planner = PalmPlanner(model.system, "S12_11", model.palm, 3)
    x0 = np.array([0.35, 0.4, -0.25, 0.0, 0.25, 0.0])
    res = planner.plan(x0, np.array([0.5, 0.5]))
    assert res.status == "not_controllable"
    assert res.ranks == [1, 1, 1]
    assert res.reachable == ["1*d/db"]
    assert res.missing == ["1*d/dc"]
    assert "LARC fails" in res.message and not res.segments


@pytest.mark.parametrize("goal", [(0.0, 0.2, 0.0), (0.1, -0.1, 0.2)])
def test_forward_hall_ls_nonholonomic_palm(goal):
    """A unicycle carrier as palm: forward-Hall LS reaches a sideways goal (needs [g1, g2])."""
    x, y, th = sp.symbols("x y th", real=True)
    system = DriftlessSystem(
        [x, y, th], [sp.Matrix([sp.cos(th), sp.sin(th), 0]), sp.Matrix([0, 0, 1])]
    )
    ls = ForwardHallLS(system, 2)

    class Exec:
        def execute(self, p, word):
            from scipy.integrate import solve_ivp

            from stratopt.planning.ls import Execution

            for letter, t in word:
                sign = float(np.sign(t))

                def f(_t, q, letter=letter, s=sign):
                    return s * (
                        np.array([np.cos(q[2]), np.sin(q[2]), 0.0])
                        if letter == 0
                        else np.array([0, 0, 1.0])
                    )

                p = solve_ivp(f, (0, abs(t)), p, rtol=1e-12, atol=1e-12).y[:, -1]
            return Execution([], p)

    res = ls.solve(np.zeros(3), np.array(goal), Exec(), 1e-8, 12)
    assert res.success, res.message
    assert ls.forward_coordinates and len(ls.forward_coordinates[0]) == 3
    # first step: forward coordinate of [X1, X2] is the sideways component
    if goal == (0.0, 0.2, 0.0):
        assert abs(abs(ls.forward_coordinates[0][2]) - 0.2) < 1e-9


def test_palm_motion_keeps_tips_fixed(run):
    planner = PalmPlanner(run.model.system, "S12_11", run.model.palm, 2)
    res = planner.plan(run.start, np.array([0.6, 0.45]))
    assert res.success
    assert np.allclose(res.final[:2], [0.6, 0.45], atol=1e-10)
    assert np.allclose(run.model.tips(res.final), run.model.tips(run.start), atol=1e-12)


def test_surface_plane_normals(demo):
    """Step 4: each surface's plane normal from a line fit through its contacts (both (0, 1))."""
    _, result, _ = demo
    for s in ("1", "2"):
        e = result.estimates["estimates"][s]
        assert e["normal"] is not None and e["points"] >= 2
        assert np.allclose(e["normal"], (0.0, 1.0), atol=1e-9)
        assert e["line_residual"] < 1e-9


def _short_legs_run(tmp_path, l_max: float):
    """The stair run with a shorter maximal leg length ``l_max`` (problem and run in tmp_path)."""
    data = yaml.safe_load(PROBLEM.read_text())
    data["parameters"]["l_max"] = l_max
    (tmp_path / "stair.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    cfg = yaml.safe_load(CONFIG.read_text())
    cfg["problem"] = "stair.yaml"
    path = tmp_path / "run.yaml"
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return path


def test_step5_failure_when_the_body_cannot_rise(tmp_path):
    """Lifting finger 2 over the riser (Z = H + clearance = 0.30) needs the body at c >= 0.44,
    but finger 1 on the ground allows c - z_1 <= l_max = 0.43: no body height works, so the run
    is refused before any motion (issue 15, item 6) with a message naming a blocking limit."""
    run = load_relocation_run(_short_legs_run(tmp_path, 0.43))
    res = RelocationDriver(run.model, run).plan()
    assert res.status == "refused"
    assert "out of reach of every posture" in res.message and "length_" in res.message
    assert not res.segments
    assert res.kinds()[-1] == "stop" and res.decisions[-1].message.startswith("refused")


# ---------------------------------------------------------------------- outputs (issue 13)
def test_report_html_embeds_the_figures(stair_demo):
    """report.md links every figure the run wrote; report.html embeds them as data URIs."""
    report = (stair_demo.directory / "report.md").read_text()
    assert "![side view](side_view.png)" in report and "![strata sequence](strata.png)" in report
    html = (stair_demo.directory / "report.html").read_text()
    assert html.count('src="data:image/png;base64,') == 2
    assert 'src="side_view.png"' not in html


def test_solve_reports_progress(stair_demo):
    """The relocation solve tells the progress callback about setup, every decision (a spinner:
    total 0, counting up), the end of planning and the re-simulation."""
    from stratopt.manipulation.driver import PROGRESS_STEP
    from stratopt.report.progress import STEP_RESIMULATION, STEP_SETUP

    calls = stair_demo.progress
    steps = [step for step, _, _ in calls]
    assert steps[:2] == [STEP_SETUP, STEP_SETUP]
    decisions = [done for step, done, total in calls if step == PROGRESS_STEP and total == 0]
    n = len(stair_demo.outcome.result.decisions)
    assert decisions == list(range(1, n + 1))
    assert (PROGRESS_STEP, n, n) in calls
    assert calls[-2:] == [(STEP_RESIMULATION, 0, 0), (STEP_RESIMULATION, 1, 1)]
